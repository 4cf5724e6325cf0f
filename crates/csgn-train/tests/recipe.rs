//! The training recipe's pieces: the kinematic output head, the training edge margin, the critic's
//! own learning rate and training to a milestone.

mod common;

use anyhow::Result;
use common::{TempDir, tiny_config};
use csgn_graph::{GraphPyramid, Skeleton};
use csgn_nn::Tensor;
use csgn_nn::nn::Module;
use csgn_train::diagnostics::{bone_mean_directions, bone_mean_lengths};
use csgn_train::model::{Generator, ModelConfig, OutputHead, bone_parents};
use csgn_train::run_folder::{files, latest_checkpoint};
use csgn_train::trainer::Trainer;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn bone_pairs(parents: &[Option<usize>]) -> Vec<(usize, usize)> {
    parents.iter().enumerate().filter_map(|(j, p)| p.map(|p| (p, j))).collect()
}

#[test]
fn bone_parents_is_the_breadth_first_tree_of_the_skeleton() {
    let skeleton = Skeleton::ntu25();
    let parents = bone_parents(25, skeleton.edges(), 0);
    assert_eq!(parents[0], None);
    assert_eq!(parents.iter().filter(|p| p.is_none()).count(), 1, "one root");
    // NTU-25 is a tree: its 24 bones are exactly the spanning tree's edges.
    let mut tree: Vec<(usize, usize)> =
        bone_pairs(&parents).iter().map(|&(a, b)| (a.min(b), a.max(b))).collect();
    let mut edges: Vec<(usize, usize)> =
        skeleton.edges().iter().map(|&(a, b)| (a.min(b), a.max(b))).collect();
    tree.sort();
    edges.sort();
    assert_eq!(tree, edges);
    // On a cycle the tree leaves one edge out and every vertex still has a path to the root.
    let cycle = bone_parents(4, &[(0, 1), (1, 2), (2, 3), (3, 0)], 0);
    assert_eq!(cycle, vec![None, Some(0), Some(1), Some(0)]);
}

#[test]
fn the_kinematic_head_gives_every_bone_its_length_in_every_frame() {
    let pyramid = GraphPyramid::build(&Skeleton::ntu25());
    let config = ModelConfig { output: OutputHead::Bones, ..ModelConfig::preset("tiny").unwrap() };
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let generator = Generator::new(&config, &pyramid, &mut rng).unwrap();
    let parents = generator.bone_parents().expect("the kinematic head has a tree").to_vec();
    let lengths: Vec<f32> = (0..25).map(|j| 0.02 + 0.01 * j as f32).collect();
    assert!(generator.set_bone_lengths(&lengths));
    let z = Tensor::<f32>::randn(&[3, 16, 2], &mut rng);
    let x = generator.forward(&z).to_array();
    assert_eq!(x.shape(), &[3, 3, 32, 25]);
    for (parent, joint) in bone_pairs(&parents) {
        for n in 0..3 {
            for t in 0..32 {
                let length: f32 =
                    (0..3).map(|c| (x[[n, c, t, joint]] - x[[n, c, t, parent]]).powi(2)).sum::<f32>().sqrt();
                assert!(
                    (length - lengths[joint]).abs() < 1e-5,
                    "bone {parent}-{joint} at ({n}, {t}) is {length}, not {}",
                    lengths[joint]
                );
            }
        }
    }
    // The root moves freely inside tanh's range.
    assert!(x.iter().all(|v| v.is_finite()));
    let coordinates = Generator::new(&ModelConfig::preset("tiny").unwrap(), &pyramid, &mut rng).unwrap();
    assert!(coordinates.bone_parents().is_none() && !coordinates.set_bone_lengths(&lengths));
}

#[test]
fn the_rest_pose_head_starts_near_the_data_mean_pose_and_keeps_the_bone_lengths() -> Result<()> {
    let tmp = TempDir::new("recipe-rest");
    let mut config = tiny_config(&tmp.0, "rest-bones");
    config.model.output = Some(OutputHead::RestBones);
    let trainer = Trainer::new(config, Some(tmp.0.join("rest-bones")), &[])?;
    let generator = trainer.generator();
    let pairs = bone_pairs(generator.bone_parents().expect("a kinematic tree"));
    let clips = trainer.pool().clips();
    let lengths = bone_mean_lengths(clips, &pairs);
    let rest = bone_mean_directions(clips, &pairs);
    // The rest buffer holds the data's mean unit directions, of length at most 1.
    let buffers = generator.buffers();
    let (_, stored) = buffers.iter().find(|(name, _)| name == "out.bone_rest").expect("a rest buffer");
    let stored = stored.get();
    for (&(_, joint), mean) in pairs.iter().zip(&rest) {
        let norm = mean.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!(norm <= 1.0 + 1e-9, "bone to {joint}: mean direction of length {norm}");
        for (c, &v) in mean.iter().enumerate() {
            assert!((f64::from(stored[[0, c, 0, joint]]) - v).abs() < 1e-6);
        }
    }
    // The untrained G's bones point along the rest directions wherever those are well defined, and
    // have the data's mean lengths everywhere.
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let z = Tensor::<f32>::randn(&[4, 16, 2], &mut rng);
    let x = generator.forward(&z).to_array();
    let mut cosines = Vec::new();
    for ((&(parent, joint), mean), &length) in pairs.iter().zip(&rest).zip(&lengths) {
        let norm = mean.iter().map(|v| v * v).sum::<f64>().sqrt();
        for n in 0..4 {
            for t in 0..x.shape()[2] {
                let d: Vec<f64> =
                    (0..3).map(|c| f64::from(x[[n, c, t, joint]] - x[[n, c, t, parent]])).collect();
                let l = d.iter().map(|v| v * v).sum::<f64>().sqrt();
                assert!((l - length).abs() < 1e-4, "bone {parent}-{joint}: {l} against {length}");
                if norm > 0.5 {
                    cosines.push(d.iter().zip(mean).map(|(a, b)| a * b).sum::<f64>() / (l * norm));
                }
            }
        }
    }
    assert!(!cosines.is_empty());
    let mean_cosine = cosines.iter().sum::<f64>() / cosines.len() as f64;
    assert!(mean_cosine > 0.9, "untrained bones against the rest directions: mean cosine {mean_cosine}");
    // The plain kinematic head has no rest buffer and starts far from the mean pose.
    let plain = Generator::new(
        &ModelConfig { output: OutputHead::Bones, ..ModelConfig::preset("tiny").unwrap() },
        &GraphPyramid::build(&Skeleton::ntu25()),
        &mut rng,
    )
    .unwrap();
    assert!(!plain.set_bone_rest_directions(&[[0.0; 3]; 25]));
    assert!(plain.buffers().iter().all(|(name, _)| name != "out.bone_rest"));
    Ok(())
}

#[test]
fn the_kinematic_head_needs_positions() {
    let config =
        ModelConfig { output: OutputHead::Bones, out_channels: 4, ..ModelConfig::preset("tiny").unwrap() };
    let error = config.validate().unwrap_err().to_string();
    assert!(error.contains("model.output") && error.contains("out_channels = 3"), "{error}");
}

#[test]
fn a_bones_run_takes_the_data_bone_lengths_and_trains_with_a_margin_to_a_milestone() -> Result<()> {
    let tmp = TempDir::new("recipe");
    let mut config = tiny_config(&tmp.0, "bones-margin");
    config.model.output = Some(OutputHead::Bones);
    config.training.edge_margin = 2;
    config.training.critic_lr = Some(5e-4);
    config.training.steps = 6;
    config.training.checkpoint_every = 100;
    config.training.diagnostics_every = 2;
    config.training.diagnostics_batch = 4;
    let dir = tmp.0.join("bones-margin");
    let mut trainer = Trainer::new(config, Some(dir.clone()), &[])?;
    // The head's lengths are the training clips' mean bone lengths (network units).
    let parents = trainer.generator().bone_parents().expect("bones").to_vec();
    let pairs = bone_pairs(&parents);
    let means = bone_mean_lengths(trainer.pool().clips(), &pairs);
    let buffers = trainer.generator().buffers();
    let (_, stored) = buffers.iter().find(|(name, _)| name == "out.bone_lengths").expect("a lengths buffer");
    let stored = stored.get();
    for (&(_, joint), &mean) in pairs.iter().zip(&means) {
        assert!((f64::from(stored[[0, 0, 0, joint]]) - mean).abs() < 1e-6);
    }
    // Training to a milestone stops there and checkpoints it.
    let logs = trainer.run_until(3, false)?;
    assert_eq!((logs.len(), trainer.step()), (3, 3));
    assert!(latest_checkpoint(&dir)?.ends_with("step-00000003.npz"));
    assert!(logs.iter().all(|l| l.critic_loss.is_finite() && l.cpu_time_s.is_none_or(|c| c >= 0.0)));
    // The diagnostics clips are the run's clip length, cut out of the margin, with exact bones.
    let samples = trainer.diagnostic_samples()?;
    assert_eq!(samples.shape(), &[4, 3, 32, 25]);
    let diagnostics = trainer.diagnostics()?;
    assert!(diagnostics.bone_rel_std_mean < 1e-4, "{diagnostics:?}");
    // The rest of the run resumes from the milestone to its end.
    drop(trainer);
    let mut resumed = Trainer::resume(&dir)?;
    assert_eq!(resumed.step(), 3);
    resumed.run(false)?;
    assert_eq!(resumed.step(), 6);
    let log = std::fs::read_to_string(dir.join(files::LOG))?;
    assert_eq!(log.lines().count(), 6);
    Ok(())
}

#[test]
fn the_learning_rates_halve_every_halflife_steps_and_resume_on_schedule() -> Result<()> {
    let tmp = TempDir::new("recipe-halflife");
    let mut config = tiny_config(&tmp.0, "halflife");
    config.training.lr = 1e-3;
    config.training.critic_lr = Some(4e-3);
    config.training.lr_halflife = Some(2);
    config.training.steps = 4;
    config.training.checkpoint_every = 100;
    let dir = tmp.0.join("halflife");
    let mut trainer = Trainer::new(config, Some(dir.clone()), &[])?;
    let close = |a: [f64; 3], b: [f64; 3]| a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-12 * y);
    trainer.train_step()?;
    assert!(close(trainer.learning_rates(), [1e-3, 4e-3, 1e-3]), "{:?}", trainer.learning_rates());
    trainer.run_until(3, false)?;
    // Step 3 (t = 2) runs at half the rates.
    assert!(close(trainer.learning_rates(), [5e-4, 2e-3, 5e-4]), "{:?}", trainer.learning_rates());
    drop(trainer);
    // A resumed run continues the schedule from its step: t = 3 gives 0.5^1.5.
    let mut resumed = Trainer::resume(&dir)?;
    resumed.train_step()?;
    let f = 0.5f64.powf(1.5);
    assert!(
        close(resumed.learning_rates(), [1e-3 * f, 4e-3 * f, 1e-3 * f]),
        "{:?}",
        resumed.learning_rates()
    );
    Ok(())
}

#[test]
fn bad_recipe_fields_are_named() {
    let tmp = TempDir::new("recipe-errors");
    let mut config = tiny_config(&tmp.0, "x");
    config.training.edge_margin = 1000;
    let error = config.validate().unwrap_err().to_string();
    assert!(error.contains("training.edge_margin"), "{error}");
    let mut config = tiny_config(&tmp.0, "x");
    config.training.critic_lr = Some(f64::NAN);
    let error = config.validate().unwrap_err().to_string();
    assert!(error.contains("critic_lr"), "{error}");
    let mut config = tiny_config(&tmp.0, "x");
    config.training.lr_halflife = Some(0);
    let error = config.validate().unwrap_err().to_string();
    assert!(error.contains("lr_halflife"), "{error}");
    for pack in [0, 3, 9] {
        let mut config = tiny_config(&tmp.0, "x");
        config.training.pack = pack;
        let error = config.validate().unwrap_err().to_string();
        assert!(error.contains("training.pack") && error.contains(&format!("got {pack}")), "{error}");
    }
}

#[test]
fn a_packed_critic_reads_pairs_of_clips_and_trains() -> Result<()> {
    let tmp = TempDir::new("recipe-pack");
    let single = tiny_config(&tmp.0, "single");
    // An unpacked configuration does not mention the field, so older run hashes stay.
    assert!(!single.to_toml_string().contains("pack ="), "{}", single.to_toml_string());
    let mut config = tiny_config(&tmp.0, "pack");
    config.training.pack = 2;
    assert!(config.to_toml_string().contains("pack = 2"));
    let mut trainer = Trainer::new(config, Some(tmp.0.join("pack")), &[])?;
    let first_weight = |t: &Trainer| {
        t.critic().parameters().first().map(|(name, p)| (name.clone(), p.tensor().shape().to_vec())).unwrap()
    };
    let unpacked = Trainer::new(single, None, &[])?;
    let (name, packed_shape) = first_weight(&trainer);
    let (_, single_shape) = first_weight(&unpacked);
    // The input convolution's weight reads 2 x 3 channels instead of 3.
    let axis = single_shape.iter().position(|&d| d == 3).expect("a 3-channel input axis");
    assert_eq!(packed_shape[axis], 6, "{name}: {packed_shape:?} against {single_shape:?}");
    for _ in 0..3 {
        let log = trainer.train_step()?;
        assert!(log.critic_loss.is_finite() && log.generator_loss.is_finite(), "{log:?}");
        assert!(log.grad_norm > 0.0, "{log:?}");
    }
    // Odd sample counts are scored on whole packs.
    let samples = trainer.pool().clips().slice(ndarray::s![..5, .., .., ..]).to_owned();
    assert!(trainer.eval_wasserstein_of(samples, 5).is_finite());

    // Velocity channels double every clip's channels, packed or not.
    for (pack, channels) in [(1, 6), (2, 12)] {
        let mut config = tiny_config(&tmp.0, &format!("velocities-{pack}"));
        config.training.pack = pack;
        config.training.critic_velocities = true;
        assert!(config.to_toml_string().contains("critic_velocities = true"));
        let mut trainer = Trainer::new(config, None, &[])?;
        let (name, shape) = first_weight(&trainer);
        assert_eq!(shape[axis], channels, "{name}: {shape:?}");
        let log = trainer.train_step()?;
        assert!(log.critic_loss.is_finite() && log.grad_norm > 0.0, "{log:?}");
    }
    // Clips that do not move have no velocity to scale.
    let mut still = tiny_config(&tmp.0, "still");
    still.training.critic_velocities = true;
    let clips = ndarray::Array4::<f32>::from_shape_fn((8, 3, 32, 25), |(n, c, _, v)| (n + c + v) as f32);
    let path = tmp.0.join("still.npy");
    csgn_data::npy::write_npy(&path, clips.shape(), clips.as_slice().unwrap())?;
    still.data.source = csgn_train::data::DataSource::Npy { path, labels: None };
    let error = Trainer::new(still, None, &[]).unwrap_err().to_string();
    assert!(error.contains("critic_velocities") && error.contains("do not move"), "{error}");
    Ok(())
}

#[test]
fn a_minibatch_std_critic_scores_each_input_with_its_groups_spread() -> Result<()> {
    use csgn_train::model::{Encoder, EncoderHead};
    let pyramid = GraphPyramid::build(&Skeleton::ntu25());
    let config = ModelConfig::preset("tiny").unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let head = EncoderHead::Critic { seq_len: 32, minibatch_group: 2 };
    let critic = Encoder::new(&config, &pyramid, head, &mut rng)?;
    let x = Tensor::<f32>::randn(&[4, 3, 32, 25], &mut rng);
    let before = critic.forward(&x).to_array();
    // Groups of 2: samples 0 and 2 share a group, 1 and 3 the other. Changing sample 2 moves the
    // critic's value of sample 0 (its spread changed) but not of samples 1 and 3.
    let mut moved = x.to_array();
    moved.slice_mut(ndarray::s![2, .., .., ..]).mapv_inplace(|v| 100.0 * v + 5.0);
    let after = critic.forward(&Tensor::from_array(moved)).to_array();
    assert_ne!(before[0], after[0]);
    assert_eq!((before[1], before[3]), (after[1], after[3]));
    // The last layer reads one more channel per temporal position.
    let plain =
        Encoder::new(&config, &pyramid, EncoderHead::Critic { seq_len: 32, minibatch_group: 0 }, &mut rng)?;
    let fc_inputs =
        |e: &Encoder| e.parameters().into_iter().find(|(n, _)| n == "fc.weight").unwrap().1.shape()[1];
    assert_eq!(fc_inputs(&critic), fc_inputs(&plain) + 2, "2 temporal positions at 32 frames");

    // Through the configuration: serialised only when on, bounded, and a training step runs.
    let tmp = TempDir::new("minibatch-std");
    let mut config = tiny_config(&tmp.0, "mbstd");
    assert!(!config.to_toml_string().contains("critic_minibatch_std"));
    config.training.critic_minibatch_std = 4;
    assert!(config.to_toml_string().contains("critic_minibatch_std = 4"));
    let mut trainer = Trainer::new(config.clone(), None, &[])?;
    let log = trainer.train_step()?;
    assert!(log.critic_loss.is_finite() && log.grad_norm > 0.0, "{log:?}");
    config.training.critic_minibatch_std = 65;
    let error = config.validate().unwrap_err().to_string();
    assert!(error.contains("training.critic_minibatch_std"), "{error}");
    Ok(())
}

#[test]
fn mode_seeking_and_the_generator_cycle_change_only_gs_loss_and_are_checked() -> Result<()> {
    let tmp = TempDir::new("diversity-terms");
    let plain = tiny_config(&tmp.0, "plain");
    let text = plain.to_toml_string();
    for field in ["mode_seeking", "generator_cycle_weight"] {
        assert!(!text.contains(field), "{field} is serialised when off");
    }
    let mut with_terms = plain.clone();
    with_terms.training.mode_seeking = 1.0;
    with_terms.training.mode_seeking_window = 16;
    with_terms.training.generator_cycle_weight = 0.5;
    let text = with_terms.to_toml_string();
    for line in ["mode_seeking = 1.0", "mode_seeking_window = 16", "generator_cycle_weight = 0.5"] {
        assert!(text.contains(line), "{line} missing from\n{text}");
    }
    // The first critic updates are the plain run's; G's loss differs by the two terms.
    let mut a = Trainer::new(plain.clone(), None, &[])?;
    let mut b = Trainer::new(with_terms.clone(), None, &[])?;
    let (log_a, log_b) = (a.train_step()?, b.train_step()?);
    assert_eq!(log_a.critic_loss, log_b.critic_loss);
    assert!(
        log_b.generator_loss.is_finite() && log_b.generator_loss > log_a.generator_loss,
        "{log_a:?} {log_b:?}"
    );

    let refused = |edit: fn(&mut csgn_train::config::TrainConfig), field: &str| {
        let mut config = plain.clone();
        edit(&mut config);
        let error = config.validate().unwrap_err().to_string();
        assert!(error.contains(field), "{error}");
    };
    refused(|c| c.training.mode_seeking = -1.0, "training.mode_seeking");
    refused(|c| c.training.mode_seeking = f64::NAN, "training.mode_seeking");
    refused(|c| c.training.mode_seeking = 1e3, "training.mode_seeking");
    refused(|c| c.training.mode_seeking_window = 0, "training.mode_seeking_window");
    refused(|c| c.training.mode_seeking_window = 5, "training.mode_seeking_window");
    refused(|c| c.training.generator_cycle_weight = f64::INFINITY, "training.generator_cycle_weight");
    refused(
        |c| {
            c.training.generator_cycle_weight = 1.0;
            c.training.inverse = csgn_train::config::InverseSchedule::After;
        },
        "training.generator_cycle_weight",
    );
    Ok(())
}
