//! Action conditioning: the class embedding changes G's output and is a pure function of (latent,
//! labels); the projection critic reads the labels; an unconditional model is unchanged by the
//! option's existence; conditional training trains, resumes exactly and refuses unlabelled data; an
//! InfoGAN code trains on unlabelled data.

mod common;

use std::fs;

use anyhow::Result;
use common::{TempDir, tiny_config};
use csgn_graph::{GraphPyramid, Skeleton};
use csgn_nn::nn::Module;
use csgn_nn::{Tensor, ThreadGroup, no_grad};
use csgn_train::config::TrainConfig;
use csgn_train::data::DataSource;
use csgn_train::generate::{Model, Request};
use csgn_train::labels::window_labels;
use csgn_train::model::{
    CriticConditioning, Encoder, EncoderHead, Generator, ModelConfig, one_hot, pool_labels,
    step_cross_entropy,
};
use csgn_train::run_folder::files;
use csgn_train::script::Script;
use csgn_train::trainer::Trainer;
use ndarray::{Array2, array};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn conditional_model(classes: usize) -> ModelConfig {
    ModelConfig { classes, ..ModelConfig::preset("tiny").unwrap() }
}

fn labels(n: usize, steps: usize, class: usize) -> Tensor<f32> {
    one_hot(Array2::from_elem((n, steps), class).view(), 12).unwrap()
}

fn values(t: &Tensor<f32>) -> Vec<u32> {
    t.to_vec().iter().map(|v| v.to_bits()).collect()
}

#[test]
fn the_label_changes_the_motion_and_the_output_is_a_function_of_latent_and_label() {
    let pyramid = GraphPyramid::build(&Skeleton::ntu25());
    let mut generator =
        Generator::new(&conditional_model(12), &pyramid, &mut ChaCha8Rng::seed_from_u64(3)).unwrap();
    generator.set_training(false);
    let z = Tensor::<f32>::randn(&[2, 16, 2], &mut ChaCha8Rng::seed_from_u64(4));
    let wave = no_grad(|| generator.forward_labelled(&z, &labels(2, 2, 0)));
    let squat = no_grad(|| generator.forward_labelled(&z, &labels(2, 2, 2)));
    let wave_again = no_grad(|| generator.forward_labelled(&z, &labels(2, 2, 0)));
    assert_eq!(wave.shape(), &[2, 3, 32, 25]);
    assert_eq!(values(&wave), values(&wave_again), "same latent and label, same motion");
    let difference: f32 = wave.to_vec().iter().zip(squat.to_vec()).map(|(a, b)| (a - b).abs()).sum();
    assert!(difference > 1e-3, "two labels gave the same motion (total difference {difference})");

    // A label per latent step: changing only the second step's label leaves the frames far from
    // it closer to the first motion than the frames near it.
    let mixed = one_hot(array![[0, 2], [0, 2]].view(), 12).unwrap();
    let switched = no_grad(|| generator.forward_labelled(&z, &mixed)).to_array();
    let (wave, squat) = (wave.to_array(), squat.to_array());
    let distance = |a: &ndarray::ArrayD<f32>, frames: std::ops::Range<usize>| -> f32 {
        frames
            .map(|t| {
                (a.slice(ndarray::s![.., .., t, ..]).to_owned() - switched.slice(ndarray::s![.., .., t, ..]))
                    .mapv(f32::abs)
                    .sum()
            })
            .sum()
    };
    assert!(distance(&wave, 0..4) < distance(&wave, 28..32), "the first frames follow the first label");
    assert!(distance(&squat, 28..32) < distance(&squat, 0..4), "the last frames follow the last label");
}

#[test]
fn conditional_batch_norm_starts_as_the_plain_one_and_then_follows_each_steps_label() {
    let pyramid = GraphPyramid::build(&Skeleton::ntu25());
    let mut plain =
        Generator::new(&conditional_model(12), &pyramid, &mut ChaCha8Rng::seed_from_u64(3)).unwrap();
    let config = ModelConfig { label_norm: true, ..conditional_model(12) };
    let mut normed = Generator::new(&config, &pyramid, &mut ChaCha8Rng::seed_from_u64(3)).unwrap();
    // Evaluation mode: batch norm's running statistics, so that sequences do not affect each other.
    plain.set_training(false);
    normed.set_training(false);
    // One gain and one shift embedding per block, drawn after everything else and zero.
    assert_eq!(normed.parameters().len(), plain.parameters().len() + 2 * config.channels.len());
    let z = Tensor::<f32>::randn(&[2, 16, 2], &mut ChaCha8Rng::seed_from_u64(4));
    let y = one_hot(array![[0, 2], [5, 5]].view(), 12).unwrap();
    let a = no_grad(|| plain.forward_labelled(&z, &y));
    let b = no_grad(|| normed.forward_labelled(&z, &y));
    assert_eq!(values(&a), values(&b), "zero gains and shifts: the plain batch norm, bit for bit");
    // A shift for class 2 in the first block moves the frames of the steps labelled 2 only: the first
    // sequence's second half, not the second sequence (class 5 throughout).
    let (name, shift) =
        normed.parameters().into_iter().find(|(n, _)| n == "label_norms.0.shift.weight").unwrap();
    let mut w = shift.tensor().to_array();
    w.slice_mut(ndarray::s![.., 2]).fill(3.0);
    shift.set(w);
    let moved = no_grad(|| normed.forward_labelled(&z, &y)).to_array();
    let before = a.to_array();
    let change = |n: usize| {
        (moved.index_axis(ndarray::Axis(0), n).to_owned() - before.index_axis(ndarray::Axis(0), n))
            .mapv(f32::abs)
            .sum()
    };
    assert!(change(0) > 1e-2, "{name}: the shift of class 2 moves the first sequence");
    assert_eq!(change(1), 0.0, "{name}: nothing labelled 2 in the second sequence");
    let mut unconditional = ModelConfig::preset("tiny").unwrap();
    unconditional.label_norm = true;
    assert!(unconditional.validate().unwrap_err().to_string().contains("model.label_norm"));
}

#[test]
fn an_unconditional_model_is_what_it_was() {
    // Conditioning's weights are drawn last, so every other weight of a conditional model equals the
    // unconditional model's of the same seed, and the unconditional model has no label weights.
    let pyramid = GraphPyramid::build(&Skeleton::ntu25());
    let plain = Generator::new(&conditional_model(0), &pyramid, &mut ChaCha8Rng::seed_from_u64(5)).unwrap();
    let labelled =
        Generator::new(&conditional_model(12), &pyramid, &mut ChaCha8Rng::seed_from_u64(5)).unwrap();
    let (p, l) = (plain.parameters(), labelled.parameters());
    assert_eq!(l.len(), p.len() + 1);
    assert_eq!(l.last().unwrap().0, "labels.weight");
    assert_eq!(l.last().unwrap().1.shape(), vec![16, 12]);
    for ((name_p, a), (name_l, b)) in p.iter().zip(&l) {
        assert_eq!(name_p, name_l);
        assert_eq!(values(&a.tensor()), values(&b.tensor()), "{name_p} depends on conditioning");
    }
    assert!(!plain.is_conditional() && labelled.is_conditional());
    let text = TrainConfig::example().to_toml_string();
    assert!(!text.contains("classes"), "an unconditional configuration serialises as before");
}

#[test]
fn the_projection_critic_reads_the_labels() {
    let pyramid = GraphPyramid::build(&Skeleton::ntu25());
    let head = EncoderHead::Critic { seq_len: 32, minibatch_group: 0 };
    let critic =
        Encoder::new(&conditional_model(12), &pyramid, head, &mut ChaCha8Rng::seed_from_u64(6)).unwrap();
    let plain =
        Encoder::new(&conditional_model(0), &pyramid, head, &mut ChaCha8Rng::seed_from_u64(6)).unwrap();
    let x = Tensor::<f32>::randn(&[3, 3, 32, 25], &mut ChaCha8Rng::seed_from_u64(7));
    let a = no_grad(|| critic.forward_labelled(&x, &labels(3, 2, 1))).to_vec();
    let b = no_grad(|| critic.forward_labelled(&x, &labels(3, 2, 5))).to_vec();
    let unconditional = no_grad(|| plain.forward(&x)).to_vec();
    assert_eq!(a.len(), 3);
    assert!(a.iter().zip(&b).all(|(u, v)| (u - v).abs() > 1e-7), "{a:?} against {b:?}");
    // The projection is added to the unconditional value: its weights at zero give that value.
    critic.parameters().last().unwrap().1.set(ndarray::ArrayD::zeros(ndarray::IxDyn(&[32, 12])));
    let zeroed = no_grad(|| critic.forward_labelled(&x, &labels(3, 2, 1))).to_vec();
    for (z, u) in zeroed.iter().zip(&unconditional) {
        assert!((z - u).abs() <= 1e-6 * u.abs().max(1.0), "{z} against {u}");
    }
}

#[test]
fn the_auxiliary_critic_classifies_every_latent_step_and_its_value_ignores_labels() {
    let pyramid = GraphPyramid::build(&Skeleton::ntu25());
    let head = EncoderHead::Critic { seq_len: 32, minibatch_group: 0 };
    let config = ModelConfig { critic_conditioning: CriticConditioning::Auxiliary, ..conditional_model(12) };
    let critic = Encoder::new(&config, &pyramid, head, &mut ChaCha8Rng::seed_from_u64(6)).unwrap();
    let plain =
        Encoder::new(&conditional_model(0), &pyramid, head, &mut ChaCha8Rng::seed_from_u64(6)).unwrap();
    assert!(critic.is_conditional() && critic.has_classifier() && !critic.takes_labels());
    let x = Tensor::<f32>::randn(&[3, 3, 32, 25], &mut ChaCha8Rng::seed_from_u64(7));
    let (value, logits) = no_grad(|| critic.forward_with_logits(&x));
    assert_eq!(logits.shape(), &[3, 12, 2], "K logits per latent step");
    // The head is drawn last and adds nothing to the value: the unconditional critic's value, bit for bit.
    assert_eq!(values(&value), values(&no_grad(|| plain.forward(&x))));
    assert_eq!(values(&value), values(&no_grad(|| critic.forward(&x))));

    // The cross-entropy per step: zero logits give ln K; a large logit on the label gives about 0;
    // the steps are averaged over sequences and steps.
    let steps = array![[1, 4], [0, 0], [11, 3]];
    let zeros = Tensor::<f32>::from_array(ndarray::ArrayD::zeros(ndarray::IxDyn(&[3, 12, 2])));
    let uniform = step_cross_entropy(&zeros, steps.view()).unwrap().to_vec()[0];
    assert!((f64::from(uniform) - 12f64.ln()).abs() < 1e-6, "{uniform}");
    let mut sure = ndarray::ArrayD::<f32>::zeros(ndarray::IxDyn(&[3, 12, 2]));
    for ((n, t), &label) in steps.indexed_iter() {
        sure[[n, label, t]] = 30.0;
    }
    let confident = step_cross_entropy(&Tensor::from_array(sure), steps.view()).unwrap().to_vec()[0];
    assert!(confident < 1e-6, "{confident}");
    // One step wrong out of six: its loss is ln(1 + 11) + ... averaged with five near-zero ones.
    let mut one_wrong = ndarray::ArrayD::<f32>::zeros(ndarray::IxDyn(&[3, 12, 2]));
    for ((n, t), &label) in steps.indexed_iter() {
        one_wrong[[n, label, t]] = 30.0;
    }
    one_wrong[[2, 3, 1]] = 0.0;
    let partial = step_cross_entropy(&Tensor::from_array(one_wrong), steps.view()).unwrap().to_vec()[0];
    assert!((f64::from(partial) - 12f64.ln() / 6.0).abs() < 1e-5, "{partial}");
    let error = step_cross_entropy(&zeros, array![[0, 1]].view()).unwrap_err().to_string();
    assert!(error.contains("step labels"), "{error}");
}

#[test]
fn an_auxiliary_classifier_critic_trains_and_logs_its_class_losses() -> Result<()> {
    let tmp = TempDir::new("conditional-auxiliary");
    let mut config = conditional_config(&tmp.0, "auxiliary");
    config.model.critic_conditioning = Some(CriticConditioning::Auxiliary);
    config.training.steps = 3;
    let mut trainer = Trainer::new(config.clone(), Some(tmp.0.join("auxiliary")), &[])?;
    let logs = trainer.run(false)?;
    for log in &logs {
        let (d, g) = (log.critic_class_loss.unwrap(), log.generator_class_loss.unwrap());
        assert!(d.is_finite() && g.is_finite() && d > 0.0 && g > 0.0, "{log:?}");
    }
    assert!(trainer.critic().has_classifier());
    let mut projection_config = conditional_config(&tmp.0, "projection");
    projection_config.training.steps = 2;
    let projection = Trainer::new(projection_config, None, &[])?.run(false)?;
    assert!(projection.iter().all(|l| l.critic_class_loss.is_none() && l.generator_class_loss.is_none()));

    // The weights need the auxiliary critic, which needs a conditional model.
    let mut weighted = conditional_config(&tmp.0, "weighted");
    weighted.training.aux_weight = Some(0.5);
    let error = weighted.validate().unwrap_err().to_string();
    assert!(error.contains("training.aux_weight") && error.contains("auxiliary"), "{error}");
    let mut unconditional = tiny_config(&tmp.0, "unconditional");
    unconditional.model.critic_conditioning = Some(CriticConditioning::Auxiliary);
    let error = unconditional.validate().unwrap_err().to_string();
    assert!(error.contains("model.critic_conditioning"), "{error}");
    config.training.aux_generator_weight = Some(f64::NAN);
    let error = config.validate().unwrap_err().to_string();
    assert!(error.contains("training.aux_generator_weight"), "{error}");
    Ok(())
}

/// An InfoGAN model of 3 codes on unlabelled clips (a `.npy` without a label file).
fn info_config(out: &std::path::Path, name: &str) -> TrainConfig {
    let mut config = tiny_config(out, name);
    let path = out.join(format!("{name}-clips.npy"));
    let clips: Vec<f32> = (0..16 * 3 * 32 * 25).map(|i| (i as f32 * 0.013).sin() * 0.5).collect();
    csgn_data::npy::write_npy(&path, &[16, 3, 32, 25], &clips).unwrap();
    config.data.source = DataSource::Npy { path, labels: None };
    config.model.classes = Some(3);
    config.model.critic_conditioning = Some(CriticConditioning::Info);
    config
}

#[test]
fn an_infogan_code_trains_on_unlabelled_data_and_both_players_learn_to_read_it() -> Result<()> {
    let tmp = TempDir::new("conditional-info");
    let mut config = info_config(&tmp.0, "info");
    config.training.steps = 2;
    config.training.checkpoint_every = 2;
    let run = tmp.0.join("info");
    let mut trainer = Trainer::new(config.clone(), Some(run.clone()), &[])?;
    assert_eq!(trainer.class_names(), ["code-1", "code-2", "code-3"]);
    assert!(trainer.critic().has_classifier() && !trainer.critic().takes_labels());
    for log in trainer.run(false)? {
        let (d, g) = (log.critic_class_loss.unwrap(), log.generator_class_loss.unwrap());
        assert!(d.is_finite() && g.is_finite() && d > 0.0 && g > 0.0, "{log:?}");
    }
    // The saved model samples each code by name, like a conditional model its classes.
    let model = Model::load(&run, None)?;
    assert_eq!(model.classes(), ["code-1", "code-2", "code-3"]);
    let code_2 = model.sample_class(5, 0, 48, 1)?;
    let code_3 = model.sample_class(5, 0, 48, 2)?;
    assert_eq!(code_2.shape(), &[3, 48, 25]);
    let difference: f32 = code_2.iter().zip(&code_3).map(|(a, b)| (a - b).abs()).sum();
    assert!(difference > 1e-3, "two codes gave the same motion (total difference {difference})");

    // The code's cross-entropy on G's clips trains the critic's reader (`aux_weight`) and G
    // (`aux_generator_weight`); G's term leaves the critic of the first step as it was (the critic
    // moves first, so its own term changes G's gradient too).
    let first_step = |aux: f64, aux_g: f64| -> Result<Trainer> {
        let mut c = info_config(&tmp.0, "weights");
        c.training.steps = 1;
        c.training.aux_weight = Some(aux);
        c.training.aux_generator_weight = Some(aux_g);
        let mut t = Trainer::new(c, None, &[])?;
        t.run(false)?;
        Ok(t)
    };
    let params = |m: &dyn Module<f32>| -> Vec<Vec<u32>> {
        m.parameters().iter().map(|(_, p)| values(&p.tensor())).collect()
    };
    let (base, reader, writer) = (first_step(0.0, 0.0)?, first_step(1.0, 0.0)?, first_step(0.0, 1.0)?);
    assert!(params(base.critic()) != params(reader.critic()), "the critic's code loss did not train it");
    assert!(params(base.critic()) == params(writer.critic()), "G's code loss moved the critic");
    assert!(params(base.generator()) != params(writer.generator()), "G's code loss did not train G");

    // A code is not a data label: the data cycle and packed critic inputs are refused, and the
    // reader needs codes to read.
    let mut cycle = info_config(&tmp.0, "cycle");
    cycle.training.data_cycle_weight = 1.0;
    let error = cycle.validate().unwrap_err().to_string();
    assert!(error.contains("training.data_cycle_weight") && error.contains("info"), "{error}");
    let mut packed = info_config(&tmp.0, "packed");
    packed.training.pack = 2;
    let error = packed.validate().unwrap_err().to_string();
    assert!(error.contains("training.pack") && error.contains("info"), "{error}");
    let mut no_codes = info_config(&tmp.0, "no-codes");
    no_codes.model.classes = None;
    let error = no_codes.validate().unwrap_err().to_string();
    assert!(error.contains("model.critic_conditioning") && error.contains("InfoGAN"), "{error}");
    Ok(())
}

#[test]
fn frame_labels_pool_to_latent_steps_by_majority() {
    let pooled = pool_labels(array![[3, 3, 1, 1, 1, 2, 2, 4], [0, 1, 1, 0, 5, 5, 5, 5]].view(), 4).unwrap();
    // A tie (3, 3, 1, 1) goes to the label that comes first.
    assert_eq!(pooled, array![[3, 2], [0, 5]]);
    assert!(pool_labels(array![[0, 0, 0]].view(), 2).unwrap_err().to_string().contains("3 frame labels"));
    let error = one_hot(array![[0, 12]].view(), 12).unwrap_err().to_string();
    assert!(error.contains("label 12") && error.contains("12 classes"), "{error}");
}

fn conditional_config(out: &std::path::Path, name: &str) -> TrainConfig {
    let mut config = tiny_config(out, name);
    config.model.classes = Some(12);
    config.data.source =
        DataSource::SyntheticLong { n_clips: 32, seed: 7, noise: false, choreography_frames: 256 };
    config
}

#[test]
fn conditional_training_trains_and_resumes_exactly() -> Result<()> {
    let tmp = TempDir::new("conditional");
    let mut straight_config = conditional_config(&tmp.0, "straight");
    straight_config.training.steps = 4;
    straight_config.training.checkpoint_every = 2;
    let mut straight = Trainer::new(straight_config, Some(tmp.0.join("straight")), &[])?;
    let logs = straight.run(false)?;
    assert!(logs.iter().all(|l| l.critic_loss.is_finite() && l.generator_loss.is_finite()));
    assert!(straight.generator().is_conditional() && straight.critic().is_conditional());

    let dir = tmp.0.join("split");
    let mut first_config = conditional_config(&tmp.0, "split");
    first_config.training.steps = 2;
    first_config.training.checkpoint_every = 2;
    Trainer::new(first_config, Some(dir.clone()), &[])?.run(false)?;
    let config_path = dir.join(files::CONFIG);
    let mut config = TrainConfig::load(&config_path)?;
    assert_eq!(config.model.classes, Some(12), "the run's configuration keeps the classes");
    config.training.steps = 4;
    fs::write(&config_path, config.to_toml_string())?;
    let mut resumed = Trainer::resume(&dir)?;
    resumed.run(false)?;
    for ((name, a), (_, b)) in straight.generator().parameters().iter().zip(resumed.generator().parameters())
    {
        assert_eq!(values(&a.tensor()), values(&b.tensor()), "{name} differs after the resume");
    }
    for ((name, a), (_, b)) in straight.critic().parameters().iter().zip(resumed.critic().parameters()) {
        assert_eq!(values(&a.tensor()), values(&b.tensor()), "critic {name} differs after the resume");
    }
    // Diagnostics run with the fixed labels of the diagnostic sequences.
    assert!(straight.diagnostics()?.speed_mean.is_finite());
    assert!(straight.eval_wasserstein(8)?.is_finite());
    Ok(())
}

#[test]
fn conditioning_needs_labelled_data_of_as_many_classes() {
    let tmp = TempDir::new("conditional-errors");
    let mut npy = conditional_config(&tmp.0, "npy");
    let path = tmp.0.join("clips.npy");
    let clips: Vec<f32> = (0..4 * 3 * 32 * 25).map(|i| (i as f32 * 0.01).sin()).collect();
    csgn_data::npy::write_npy(&path, &[4, 3, 32, 25], &clips).unwrap();
    npy.data.source = DataSource::Npy { path, labels: None };
    let error = Trainer::new(npy, None, &[]).unwrap_err().to_string();
    assert!(error.contains("model.classes") && error.contains("no action labels"), "{error}");

    let mut wrong = conditional_config(&tmp.0, "wrong");
    wrong.model.classes = Some(5);
    let error = Trainer::new(wrong, None, &[]).unwrap_err().to_string();
    assert!(error.contains("12 action classes") && error.contains("the model 5"), "{error}");

    let mut one = conditional_config(&tmp.0, "one");
    one.model.classes = Some(1);
    let error = Trainer::new(one, None, &[]).unwrap_err().to_string();
    assert!(error.contains("model.classes"), "{error}");

    let mut packed = conditional_config(&tmp.0, "packed");
    packed.training.pack = 2;
    let error = Trainer::new(packed, None, &[]).unwrap_err().to_string();
    assert!(error.contains("training.pack"), "{error}");
}

#[test]
fn scripts_parse_in_seconds_frames_and_json_and_errors_name_the_segment() {
    let classes: Vec<String> =
        ["wave", "walk_in_place", "squat", "jump"].iter().map(|s| s.to_string()).collect();
    let script = Script::parse("wave:5s, squat:3s,jump:40", 30.0, &classes).unwrap();
    let lengths: Vec<(usize, usize)> = script.segments.iter().map(|s| (s.label, s.frames)).collect();
    assert_eq!(lengths, [(0, 150), (2, 90), (3, 40)]);
    assert_eq!(script.starts(), [0, 150, 240]);
    assert_eq!(script.frames(), 280);
    let json = Script::parse(
        r#"[{"class": "wave", "seconds": 5}, {"class": "2", "frames": 90}, {"class": "jump", "frames": 40}]"#,
        30.0,
        &classes,
    )
    .unwrap();
    assert_eq!(json, script);

    for (text, expected) in [
        ("wave:5s,fly:2s", "unknown class \"fly\""),
        ("wave:5s,squat", "segment 2 (\"squat\") is not CLASS:LENGTH"),
        ("wave:0", "segment 1 (wave) has no frames"),
        ("wave:xs", "segment 1: \"xs\" is not a duration"),
        ("wave:5s,squat:99999999s", "segment 2"),
        ("[{\"class\": \"wave\"}]", "exactly one of"),
        ("", "not CLASS:LENGTH"),
    ] {
        let error = Script::parse(text, 30.0, &classes).unwrap_err().to_string();
        assert!(error.contains(expected), "{text:?}: {error}");
    }
}

#[test]
fn a_script_blends_its_transitions_over_the_steps_asked() {
    let classes: Vec<String> = ["a", "b", "c"].iter().map(|s| s.to_string()).collect();
    let script = Script::parse("a:64,b:64,c:32", 30.0, &classes).unwrap();
    let hard = script.step_weights(3, 16, 0);
    assert_eq!(hard.shape(), &[3, 10]);
    let hard_labels: Vec<usize> =
        hard.columns().into_iter().map(|c| c.iter().position(|&w| w == 1.0).unwrap()).collect();
    assert_eq!(hard_labels, [0, 0, 0, 0, 1, 1, 1, 1, 2, 2]);
    let blended = script.step_weights(3, 16, 4);
    for column in blended.columns() {
        assert!((column.sum() - 1.0).abs() < 1e-6, "weights sum to one");
    }
    // Four steps around the boundary at step 4: 1/8, 3/8, 5/8, 7/8 of the next class.
    let next: Vec<f32> = (2..6).map(|j| blended[[1, j]]).collect();
    assert_eq!(next, [0.125, 0.375, 0.625, 0.875]);
    assert_eq!((blended[[0, 0]], blended[[0, 1]]), (1.0, 1.0));
}

#[test]
fn a_conditional_model_samples_a_class_and_follows_a_script_frame_for_frame() -> Result<()> {
    let tmp = TempDir::new("conditional-model");
    let mut config = conditional_config(&tmp.0, "run");
    config.training.steps = 2;
    let mut trainer = Trainer::new(config.clone(), Some(tmp.0.join("run")), &[])?;
    trainer.run(false)?;
    let model = Model::load(&tmp.0.join("run"), None)?;
    assert!(model.is_conditional());
    assert_eq!(model.classes().len(), 12);
    assert_eq!(model.classes()[0], "wave");

    let wave = model.sample_class(3, 0, 80, 0)?;
    let squat = model.sample_class(3, 0, 80, 2)?;
    assert_eq!(wave.shape(), &[3, 80, 25]);
    assert_eq!(wave, model.sample_class(3, 0, 80, 0)?, "a pure function of (seed, index, label)");
    assert!((&wave - &squat).mapv(f32::abs).sum() > 1e-3, "two classes, the same motion");
    assert_eq!(
        model.sample_one(3, 2, 80)?,
        model.sample_class(3, 2, 80, 2)?,
        "sequence i shows class i mod K"
    );

    let script = Script::parse("wave:50,squat:30,jump:45", 30.0, model.classes())?;
    let request = Request::Script { script: script.clone(), blend_steps: 2 };
    let path = tmp.0.join("scripted.npy");
    model.sample_requested_to_npy(&path, 2, 999, 5, &request, |_| {})?;
    let written = csgn_data::npy::read_npy(&path)?;
    assert_eq!(written.0, [2, 3, 125, 25], "the script sets the length: 50 + 30 + 45 frames");
    assert_eq!(model.requested_labels(3, &Request::Class(4)), Some(vec![4, 4, 4]));
    assert_eq!(model.requested_labels(3, &Request::Any), Some(vec![0, 1, 2]));
    assert_eq!(model.requested_labels(3, &request), None);
    let error = model.sample_class(3, 0, 80, 12).unwrap_err().to_string();
    assert!(error.contains("label 12"), "{error}");
    Ok(())
}

#[test]
fn sampling_split_over_ranks_writes_the_bytes_of_one_process_in_every_mode() -> Result<()> {
    let tmp = TempDir::new("sample-ranks");
    let mut config = conditional_config(&tmp.0, "run");
    config.training.steps = 1;
    Trainer::new(config, Some(tmp.0.join("run")), &[])?.run(false)?;
    let run = tmp.0.join("run");
    let model = Model::load(&run, None)?;
    let script = Script::parse("wave:20,squat:30", 30.0, model.classes())?;
    let requests = [Request::Any, Request::Class(3), Request::Script { script, blend_steps: 1 }];
    for (mode, request) in requests.iter().enumerate() {
        // Five sequences over 2 and 3 ranks (blocks of 2 + 3 and 1 + 2 + 2), two over 3 (one empty).
        for (n, size) in [(5, 2), (5, 3), (2, 3)] {
            let one = tmp.0.join(format!("one-{mode}-{n}.npy"));
            model.sample_requested_to_npy(&one, n, 40, 9, request, |_| {})?;
            let split = tmp.0.join(format!("split-{mode}-{n}-{size}.npy"));
            let reported: Vec<Vec<usize>> = std::thread::scope(|s| {
                let handles: Vec<_> = ThreadGroup::ranks(size)
                    .into_iter()
                    .map(|comm| {
                        let (run, split) = (&run, &split);
                        s.spawn(move || -> Result<Vec<usize>> {
                            let model = Model::load(run, None)?;
                            let mut done = Vec::new();
                            model.sample_requested_to_npy_on(
                                comm.as_ref(),
                                split,
                                n,
                                40,
                                9,
                                request,
                                |d| done.push(d),
                            )?;
                            Ok(done)
                        })
                    })
                    .collect();
                handles.into_iter().map(|h| h.join().expect("rank thread")).collect::<Result<_>>()
            })?;
            assert_eq!(fs::read(&split)?, fs::read(&one)?, "mode {mode}, {n} sequences on {size} ranks");
            assert_eq!(reported[0].last(), Some(&n), "rank 0 counts every rank's sequences");
            assert!(reported[1..].iter().all(Vec::is_empty), "only rank 0 reports progress");
        }
    }
    // Rank 0 cannot write: every rank stops, the others naming it.
    let missing = tmp.0.join("no-such-folder/out.npy");
    let errors: Vec<String> = std::thread::scope(|s| {
        let handles: Vec<_> = ThreadGroup::ranks(2)
            .into_iter()
            .map(|comm| {
                let (run, missing) = (&run, &missing);
                s.spawn(move || {
                    let model = Model::load(run, None).expect("the model loads");
                    let result = model.sample_requested_to_npy_on(
                        comm.as_ref(),
                        missing,
                        3,
                        40,
                        9,
                        &Request::Any,
                        |_| {},
                    );
                    result.expect_err("no rank succeeds").to_string()
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().expect("rank thread")).collect()
    });
    assert!(errors[0].contains("no-such-folder"), "{}", errors[0]);
    assert!(errors[1].contains("rank(s) 0 of 2 failed"), "{}", errors[1]);
    assert!(!missing.exists());
    Ok(())
}

#[test]
fn an_unconditional_model_refuses_classes_and_a_wrong_checkpoint_is_named() -> Result<()> {
    let tmp = TempDir::new("unconditional-model");
    let mut config = tiny_config(&tmp.0, "plain");
    config.training.steps = 1;
    Trainer::new(config, Some(tmp.0.join("plain")), &[])?.run(false)?;
    let model = Model::load(&tmp.0.join("plain"), None)?;
    assert!(!model.is_conditional() && model.requested_labels(2, &Request::Any).is_none());
    // The synthetic data has labels, but an unconditional run's checkpoint records no classes.
    let checkpoint =
        csgn_nn::io::NpzBundle::load(csgn_train::run_folder::latest_checkpoint(&tmp.0.join("plain"))?)?;
    assert!(checkpoint.get(csgn_train::checkpoint::CLASSES).is_none());
    let error = model.sample_class(0, 0, 32, 0).unwrap_err().to_string();
    assert!(error.contains("unconditional"), "{error}");

    // A conditional run's configuration pointed at an unconditional checkpoint: named, not loaded.
    let mut conditional = TrainConfig::load(&tmp.0.join("plain").join(files::CONFIG))?;
    conditional.model.classes = Some(12);
    fs::write(tmp.0.join("plain").join(files::CONFIG), conditional.to_toml_string())?;
    let error = Model::load(&tmp.0.join("plain"), None).unwrap_err().to_string();
    assert!(error.contains("action classes"), "{error}");
    Ok(())
}

#[test]
fn label_files_beside_a_npy_label_its_training_windows() -> Result<()> {
    let tmp = TempDir::new("label-files");
    let synth = tmp.0.join("train_label.json");
    let frame_labels: Vec<Vec<usize>> = vec![(0..40).map(|f| usize::from(f >= 20)).collect(), vec![2; 70]];
    let file = serde_json::json!({
        "format": "csgn-synth/1", "seed": 1, "clean": true, "long": true, "fps": 30.0,
        "classes": ["wave", "walk", "squat"], "names": ["a", "b"], "labels": [0, 2], "frame_labels": frame_labels,
    });
    fs::write(&synth, file.to_string())?;
    // Samples of 40 and 70 frames make 1 + 2 windows of 32 frames.
    let labels = window_labels(&synth, &[40, 70], 32)?;
    assert_eq!(labels.classes, ["wave", "walk", "squat"]);
    assert_eq!(labels.labels.dim(), (3, 32));
    assert_eq!(labels.labels.row(0).iter().filter(|&&l| l == 1).count(), 12, "frames 20..32 are walking");
    assert!(labels.labels.row(2).iter().all(|&l| l == 2));

    let ntu = tmp.0.join("ntu_label.json");
    let file = serde_json::json!({
        "format": "csgn-ntu/1", "benchmark": "xsub", "part": "train", "max_frames": 300, "max_bodies": 2,
        "body_order": "file", "names": ["S001C001P001R001A004", "S018C001P001R001A062"], "labels": [3, 61],
        "frames": [40, 70], "bodies": [1, 1],
    });
    fs::write(&ntu, file.to_string())?;
    let labels = window_labels(&ntu, &[40, 70], 32)?;
    assert_eq!((labels.classes.len(), labels.classes[61].as_str()), (120, "A062"));
    assert_eq!(labels.labels.column(0).to_vec(), [3, 61, 61]);

    let error = window_labels(&ntu, &[40, 70, 50], 32).unwrap_err().to_string();
    assert!(error.contains("ntu_label.json") && error.contains("2 labels for 3 samples"), "{error}");
    fs::write(tmp.0.join("other.json"), r#"{"format": "other"}"#)?;
    let error = window_labels(&tmp.0.join("other.json"), &[40], 32).unwrap_err().to_string();
    assert!(error.contains("neither a csgn-ntu/1 nor a csgn-synth/1"), "{error}");

    // A conditional run on a .npy file with its label file.
    let path = tmp.0.join("clips.npy");
    let values: Vec<f32> = (0..2 * 3 * 64 * 25).map(|i| ((i % 997) as f32 * 0.013).sin() * 0.3).collect();
    csgn_data::npy::write_npy(&path, &[2, 3, 64, 25], &values)?;
    let synth_file = serde_json::json!({
        "format": "csgn-synth/1", "seed": 1, "clean": true, "long": false, "fps": 30.0,
        "classes": ["wave", "walk", "squat"], "names": ["a", "b"], "labels": [0, 2],
    });
    fs::write(&synth, synth_file.to_string())?;
    let mut config = tiny_config(&tmp.0, "npy");
    config.model.classes = Some(3);
    config.data.source = DataSource::Npy { path, labels: Some(synth.clone()) };
    config.training.batch_size = 4;
    config.training.steps = 1;
    let mut trainer = Trainer::new(config, Some(tmp.0.join("npy")), &[])?;
    trainer.run(false)?;
    assert_eq!(trainer.class_names(), ["wave", "walk", "squat"]);
    assert_eq!(Model::load(&tmp.0.join("npy"), None)?.classes(), ["wave", "walk", "squat"]);
    Ok(())
}
