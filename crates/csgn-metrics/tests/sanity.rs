//! Sanity checks of FID that can fail, on synthetic NTU-25 motion with a fixed random-projection
//! feature model (the same checks with the trained classifier are in `classifier.rs`).

use csgn_data::synth::{SynthConfig, SynthGenerator};
use csgn_metrics::{
    EvalConfig, FeatureStats, Protocol, RandomProjection, evaluate, frechet_distance, real_stats,
};
use ndarray::{Array4, Axis, s};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

const LEN: usize = 32;

/// Real snippets `(n, 3, 32, 25)`: one 32-frame clip per index.
fn real_snippets(generator: &SynthGenerator, first: u64, n: usize) -> Array4<f32> {
    let mut out = Array4::<f32>::zeros((n, 3, LEN, 25));
    for i in 0..n {
        out.index_axis_mut(Axis(0), i).assign(&generator.clip_with_len(first + i as u64, LEN).data);
    }
    out
}

fn model() -> RandomProjection {
    RandomProjection::new(3, LEN, 25, 12, 8, 2024)
}

fn stats(model: &RandomProjection, snippets: &Array4<f32>) -> FeatureStats {
    real_stats(model, snippets.view(), 128).unwrap()
}

#[test]
fn two_halves_of_real_data_are_far_closer_than_real_and_noise() {
    let generator = SynthGenerator::new(SynthConfig::default(), 11);
    let model = model();
    let real = real_snippets(&generator, 0, 480);
    let half_a = stats(&model, &real.slice(s![..240, .., .., ..]).to_owned());
    let half_b = stats(&model, &real.slice(s![240.., .., .., ..]).to_owned());
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    // Noise of the same per-coordinate mean and scale as the data.
    let mean = real.mean().unwrap();
    let std = real.std(0.0);
    let noise = Array4::from_shape_fn(real.raw_dim(), |_| {
        let z: f64 = StandardNormal.sample(&mut rng);
        mean + std * z as f32
    });
    let noise_stats = stats(&model, &noise.slice(s![..240, .., .., ..]).to_owned());
    let fid_halves = frechet_distance(&half_a, &half_b).unwrap();
    let fid_noise = frechet_distance(&half_a, &noise_stats).unwrap();
    assert!(fid_halves * 20.0 < fid_noise, "halves {fid_halves}, noise {fid_noise}");
}

#[test]
fn fid_grows_monotonically_with_added_noise() {
    let generator = SynthGenerator::new(SynthConfig::default(), 12);
    let model = model();
    let real = real_snippets(&generator, 0, 300);
    let reference = stats(&model, &real);
    let other = real_snippets(&generator, 1000, 300);
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let base_noise = Array4::from_shape_fn(other.raw_dim(), |_| {
        let z: f64 = StandardNormal.sample(&mut rng);
        z as f32
    });
    // Noise in metres; below ~5 cm the change is lost in the sampling noise of this projection.
    let levels = [0.0f32, 0.1, 0.2, 0.4, 0.8];
    let fids: Vec<f64> = levels
        .iter()
        .map(|&sigma| {
            let noisy = &other + &(&base_noise * sigma);
            frechet_distance(&stats(&model, &noisy), &reference).unwrap()
        })
        .collect();
    for pair in fids.windows(2) {
        assert!(pair[1] > pair[0], "FID not increasing with noise: {fids:?}");
    }
    assert!(fids[fids.len() - 1] > 10.0 * fids[0], "{fids:?}");
}

#[test]
fn repeating_one_snippet_forever_ruins_mean_time_but_not_mean_ensemble_fid() {
    let generator = SynthGenerator::new(SynthConfig::default(), 13);
    let model = model();
    let real = real_snippets(&generator, 0, 400);
    let reference = stats(&model, &real);
    let (n_sequences, n_snippets) = (60, 20);
    // A "looping" generator: sequence n repeats real snippet n forever.
    let looping = Array4::from_shape_fn((n_sequences, 3, LEN * n_snippets, 25), |(n, c, t, v)| {
        real[[n, c, t % LEN, v]]
    });
    // A generator that moves on: real long synthetic sequences.
    let mut moving = Array4::<f32>::zeros((n_sequences, 3, LEN * n_snippets, 25));
    for n in 0..n_sequences {
        moving.index_axis_mut(Axis(0), n).assign(&generator.sequence(n as u64, LEN * n_snippets).data);
    }
    let config = EvalConfig { protocols: vec![Protocol::Ensemble, Protocol::Time], ..EvalConfig::default() };
    let looping_report = evaluate(&model, &reference, looping.view(), &config).unwrap();
    let moving_report = evaluate(&model, &reference, moving.view(), &config).unwrap();
    let fid = |r: &csgn_metrics::Report, p| r.score(p).unwrap().fid;
    let (loop_e, loop_t) = (fid(&looping_report, Protocol::Ensemble), fid(&looping_report, Protocol::Time));
    let (move_e, move_t) = (fid(&moving_report, Protocol::Ensemble), fid(&moving_report, Protocol::Time));
    assert!(loop_t > 3.0 * loop_e, "looping: ensemble {loop_e}, time {loop_t}");
    assert!(loop_t > 1.5 * move_t, "looping time {loop_t} vs moving time {move_t}");
    // Every snippet of the looping generator is a real snippet, so its ensemble FID is that of a
    // set of N real snippets (small-sample bias only).
    let fresh = stats(&model, &real_snippets(&generator, 5000, n_sequences));
    let fid_real_n = frechet_distance(&fresh, &reference).unwrap();
    assert!(loop_e < 2.0 * fid_real_n, "looping ensemble {loop_e}, {n_sequences} real snippets {fid_real_n}");
    assert!(move_e < loop_t, "moving ensemble {move_e}, looping time {loop_t}");
    // IS over one repeated snippet: a single prediction, so IS = 1 exactly.
    let is_t = looping_report.score(Protocol::Time).unwrap().inception;
    assert!((is_t - 1.0).abs() < 1e-6, "time IS of a loop {is_t}");
}
