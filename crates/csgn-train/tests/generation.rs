//! Generation of any length, windowed decoding, prediction, completion and interpolation.

mod common;

use anyhow::Result;
use common::{TempDir, tiny_config};
use csgn_train::generate::{Model, read_sequence_npy};
use csgn_train::trainer::Trainer;
use ndarray::{Axis, s};

/// A tiny model trained for a few steps, saved in a run folder.
fn trained_run(tmp: &TempDir) -> Result<std::path::PathBuf> {
    let mut config = tiny_config(&tmp.0, "run");
    config.training.steps = 4;
    config.training.checkpoint_every = 4;
    let dir = tmp.0.join("run");
    Trainer::new(config, Some(dir.clone()), &[])?.run(false)?;
    Ok(dir)
}

#[test]
fn windowed_decoding_equals_one_pass() -> Result<()> {
    let tmp = TempDir::new("window");
    let model = Model::load(&trained_run(&tmp)?, None)?;
    // Long enough for several windows (core 64 latent steps plus halos).
    let z = model.sampler().sample_f32_batch(1, 200, 5)?;
    let whole = model.decode_whole(z.view());
    let windowed = model.decode(z.view());
    assert_eq!(whole.shape(), &[1, 3, 3200, 25]);
    assert_eq!(whole.shape(), windowed.shape());
    let max_diff = whole.iter().zip(windowed.iter()).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(max_diff < 1e-5, "windowed and one-pass decoding differ by {max_diff}");
    Ok(())
}

#[test]
fn sampling_writes_any_length_deterministically() -> Result<()> {
    let tmp = TempDir::new("sample");
    let model = Model::load(&trained_run(&tmp)?, None)?;
    let path = tmp.0.join("samples.npy");
    model.sample_to_npy(&path, 3, 100, 11, |_| {})?;
    let first = read_sequence_npy(&path, 0)?;
    assert_eq!(first.shape(), &[3, 100, 25]);
    let again = model.sample_one(11, 0, 100)?;
    assert_eq!(first, again, "same seed, same sequence");
    let second = read_sequence_npy(&path, 1)?;
    assert_ne!(first, second, "sequences of one file differ");
    // Data units: the tanh range times the normaliser's scale bounds every value.
    let bound = model.normalizer().scale;
    assert!(first.iter().all(|v| v.abs() <= bound));
    // A prefix of a longer sample is not the same as a short sample (the GP latent depends on the
    // length), but both are finite.
    assert!(model.sample_one(11, 0, 16)?.iter().all(|v| v.is_finite()));
    Ok(())
}

#[test]
fn the_edge_margin_cuts_the_ends_off_a_longer_draw() -> Result<()> {
    let tmp = TempDir::new("margin");
    let model = Model::load(&trained_run(&tmp)?, None)?;
    assert_eq!(model.edge_margin(), csgn_train::generate::DEFAULT_EDGE_MARGIN);
    let (margin, n_frames) = (3, 48);
    let model = model.with_edge_margin(margin);
    let sample = model.sample_one(4, 2, n_frames)?;
    assert_eq!(sample.shape(), &[3, n_frames, 25]);
    // Without a margin, a draw longer by the margin on both sides is the same latent draw; its middle
    // frames are the margined sample.
    let model = model.with_edge_margin(0);
    let long = model.sample_one(4, 2, n_frames + 2 * margin * 16)?;
    let middle = long.slice(s![.., margin * 16..margin * 16 + n_frames, ..]);
    let max_diff = sample.iter().zip(middle.iter()).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(
        max_diff < 1e-5,
        "the margined sample is the middle of the longer draw (max difference {max_diff})"
    );
    assert_ne!(sample, model.sample_one(4, 2, n_frames)?, "the margin changes the sample");
    Ok(())
}

#[test]
fn prediction_and_completion_report_the_observed_error() -> Result<()> {
    let tmp = TempDir::new("predict");
    let model = Model::load(&trained_run(&tmp)?, None)?;
    let clip = csgn_data::synth::SynthGenerator::new(csgn_data::synth::SynthConfig::clean(), 7)
        .clip_with_len(3, 64)
        .data;

    let prediction = model.predict(clip.slice(s![.., ..32, ..]), 96, 3, 1)?;
    assert_eq!(prediction.samples.shape(), &[3, 3, 96, 25]);
    assert_eq!(prediction.observed_frames, (0..32).collect::<Vec<_>>());
    assert!(prediction.observed_error.is_finite() && prediction.observed_error > 0.0);
    // The continuations differ from each other after the observed part.
    let tail = |k: usize| prediction.samples.slice(s![k, .., 64.., ..]).to_owned();
    assert_ne!(tail(0), tail(1));

    let completion = model.complete(clip.view(), &[0..16, 48..64], 2, 2)?;
    assert_eq!(completion.samples.shape(), &[2, 3, 64, 25]);
    assert_eq!(completion.observed_frames, (0..16).chain(48..64).collect::<Vec<_>>());
    assert!(completion.observed_error.is_finite());
    assert!(
        model.complete(clip.view(), std::slice::from_ref(&(3..12)), 1, 0).is_err(),
        "a range covering no aligned block"
    );
    assert!(model.complete(clip.view(), &[0..16, 8..32], 1, 0).is_err(), "overlapping ranges");
    assert!(model.predict(clip.slice(s![.., ..8, ..]), 64, 1, 0).is_err(), "fewer than 16 observed frames");
    Ok(())
}

#[test]
fn interpolation_ends_at_the_decoded_encodings() -> Result<()> {
    let tmp = TempDir::new("interp");
    let model = Model::load(&trained_run(&tmp)?, None)?;
    let synth = csgn_data::synth::SynthGenerator::new(csgn_data::synth::SynthConfig::clean(), 7);
    let (a, b) = (synth.clip_with_len(0, 32).data, synth.clip_with_len(1, 32).data);
    let path = model.interpolate(a.view(), b.view(), 4)?;
    assert_eq!(path.shape(), &[4, 3, 32, 25]);
    let decoded_a = {
        let z = model.encode(&model.normalizer().normalize(a.view())?.0.insert_axis(Axis(0)));
        let mut x = model.decode(z.view());
        model.normalizer().denormalize_in_place(&mut x);
        x
    };
    let diff = path
        .slice(s![0, .., .., ..])
        .iter()
        .zip(decoded_a.iter())
        .map(|(p, q)| (p - q).abs())
        .fold(0.0f32, f32::max);
    assert!(diff < 1e-5, "alpha = 0 gives G(H(a)) (max difference {diff})");
    assert_ne!(path.slice(s![1, .., .., ..]), path.slice(s![2, .., .., ..]));
    Ok(())
}
