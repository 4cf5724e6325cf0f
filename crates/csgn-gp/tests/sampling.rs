//! Prior and sampler tests: Table 3 rules, eq. (2), determinism, the Auto rule, jitter, and the
//! empirical covariance of many samples against the kernel with tolerances derived from the sample
//! count (tests/common).

mod common;

use csgn_gp::{
    CHOLESKY_JITTERS, ChannelMethod, GpError, GpPrior, GpSampler, LengthScaleRule, SamplerMethod,
    SamplerOptions,
};
use ndarray::{Array1, Array2, Axis, s};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Rows of one channel of a batch, `(batch, n_steps)`.
fn channel_rows(batch: &ndarray::Array3<f64>, channel: usize) -> Array2<f64> {
    batch.index_axis(Axis(1), channel).to_owned()
}

#[test]
fn every_row_of_table3_is_expressible() {
    let rows = [
        LengthScaleRule::Independent,
        LengthScaleRule::Constant,
        LengthScaleRule::Single(1.0),
        LengthScaleRule::Single(10.0),
        LengthScaleRule::Single(100.0),
        LengthScaleRule::Single(1000.0),
        LengthScaleRule::Spectrum { base_scale: 1.0 },
        LengthScaleRule::Spectrum { base_scale: 10.0 },
        LengthScaleRule::Spectrum { base_scale: 100.0 },
        LengthScaleRule::Spectrum { base_scale: 1000.0 },
    ];
    for rule in rows {
        let prior = GpPrior::new(1024, rule).unwrap();
        assert_eq!(prior.n_channels(), 1024);
        assert_eq!(prior.rule(), rule);
    }
    let independent = GpPrior::new(3, LengthScaleRule::Independent).unwrap();
    assert_eq!(independent.length_scales(), &[0.0; 3]);
    let constant = GpPrior::new(3, LengthScaleRule::Constant).unwrap();
    assert!(constant.length_scales().iter().all(|s| s.is_infinite()));
    // The paper's spectrum: sigma_c = c / C0 * 100 for c = 1..=C0.
    let paper = GpPrior::paper(1024);
    assert_eq!(paper.length_scales().len(), 1024);
    assert!((paper.length_scales()[0] - 100.0 / 1024.0).abs() < 1e-15);
    assert!((paper.length_scales()[511] - 50.0).abs() < 1e-12);
    assert_eq!(paper.length_scales()[1023], 100.0);
    assert_eq!(GpPrior::new(1024, LengthScaleRule::Spectrum { base_scale: 100.0 }).unwrap(), paper);
}

#[test]
fn invalid_priors_are_rejected() {
    assert_eq!(GpPrior::new(0, LengthScaleRule::Single(1.0)), Err(GpError::NoChannels));
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            GpPrior::new(4, LengthScaleRule::Single(bad)),
            Err(GpError::InvalidLengthScale { field: "Single", .. })
        ));
        assert!(matches!(
            GpPrior::new(4, LengthScaleRule::Spectrum { base_scale: bad }),
            Err(GpError::InvalidLengthScale { field: "Spectrum.base_scale", .. })
        ));
    }
}

#[test]
fn kernel_is_eq2_with_its_limits() {
    assert_eq!(GpPrior::kernel(2.0, 3.0, 3.0), 1.0);
    assert!((GpPrior::kernel(2.0, 0.0, 2.0) - (-0.5_f64).exp()).abs() < 1e-15);
    assert!((GpPrior::kernel(10.0, 7.0, 2.0) - (-25.0_f64 / 200.0).exp()).abs() < 1e-15);
    assert_eq!(GpPrior::kernel(0.0, 1.0, 1.0), 1.0);
    assert_eq!(GpPrior::kernel(0.0, 1.0, 2.0), 0.0);
    assert_eq!(GpPrior::kernel(f64::INFINITY, 0.0, 500.0), 1.0);
    let prior = GpPrior::new(2, LengthScaleRule::Spectrum { base_scale: 8.0 }).unwrap();
    let k = prior.covariance(1, 12);
    for i in 0..12 {
        for j in 0..12 {
            assert_eq!(k[(i, j)], GpPrior::kernel(8.0, i as f64, j as f64));
        }
    }
}

#[test]
fn same_seed_same_numbers_and_stream_layout() {
    for method in [SamplerMethod::Auto, SamplerMethod::Cholesky, SamplerMethod::Circulant] {
        let sampler = GpSampler::with_method(
            GpPrior::new(5, LengthScaleRule::Spectrum { base_scale: 20.0 }).unwrap(),
            method,
        );
        let a = sampler.sample_batch(3, 70, 11).unwrap();
        assert_eq!(a, sampler.sample_batch(3, 70, 11).unwrap(), "{method:?}");
        assert_ne!(a, sampler.sample_batch(3, 70, 12).unwrap(), "{method:?}");
        // A fresh sampler (cold cache) gives the same numbers.
        let fresh = GpSampler::with_method(sampler.prior().clone(), method);
        assert_eq!(a, fresh.sample_batch(3, 70, 11).unwrap());
        // The first samples do not depend on the batch size.
        let longer = sampler.sample_batch(5, 70, 11).unwrap();
        assert_eq!(a, longer.slice(s![..3, .., ..]));
        // f32 batches are the f64 numbers rounded.
        let single = sampler.sample_f32_batch(3, 70, 11).unwrap();
        assert_eq!(single, a.mapv(|x| x as f32));
        // `sample` takes one u64 from the generator as the batch seed.
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let one = sampler.sample(70, &mut rng).unwrap();
        let seed = ChaCha8Rng::seed_from_u64(5).next_u64();
        assert_eq!(one, sampler.sample_batch(1, 70, seed).unwrap().index_axis(Axis(0), 0));
    }
}

#[test]
fn empty_shapes_are_fine() {
    let sampler = GpSampler::new(GpPrior::paper(4));
    assert_eq!(sampler.sample_batch(0, 10, 1).unwrap().dim(), (0, 4, 10));
    assert_eq!(sampler.sample_batch(2, 0, 1).unwrap().dim(), (2, 4, 0));
    let one = sampler.sample_batch(200, 1, 3).unwrap();
    common::assert_gaussian("T = 1", one.index_axis(Axis(2), 0), Array1::zeros(4).view(), &Array2::eye(4));
}

#[test]
fn auto_rule_picks_the_documented_method() {
    let paper = GpSampler::new(GpPrior::paper(1024));
    // Short sequences: Cholesky for every channel.
    for m in paper.methods(64).unwrap() {
        assert!(matches!(m, ChannelMethod::Cholesky { .. }), "{m:?}");
    }
    // Long sequences: circulant embedding for every channel of the spectrum up to base 100.
    for n_steps in [65, 563, 4096] {
        let methods = paper.methods(n_steps).unwrap();
        for (c, m) in methods.iter().enumerate() {
            match m {
                ChannelMethod::Circulant { embedding_len, min_eigen_ratio } => {
                    assert!(*embedding_len >= 2 * (n_steps - 1) && embedding_len.is_power_of_two());
                    assert!(*min_eigen_ratio >= -1e-12 && *min_eigen_ratio <= 0.0);
                }
                other => panic!("T = {n_steps}, channel {c}: {other:?}"),
            }
        }
    }
    // sigma = 100 needs m of about 16 sigma: 2048 at T = 65, the minimal 8192 at T = 4096.
    let m_65 = match paper.methods(65).unwrap()[1023] {
        ChannelMethod::Circulant { embedding_len, .. } => embedding_len,
        other => panic!("{other:?}"),
    };
    assert_eq!(m_65, 2048);
    // A very long scale for a moderate length: the embedding would need 64x the minimal length.
    let long = GpSampler::new(GpPrior::new(2, LengthScaleRule::Single(1000.0)).unwrap());
    assert!(matches!(long.methods(100).unwrap()[0], ChannelMethod::Cholesky { .. }));
    // Forced circulant takes the long embedding instead.
    let forced = GpSampler::with_method(long.prior().clone(), SamplerMethod::Circulant);
    match forced.methods(100).unwrap()[0] {
        ChannelMethod::Circulant { embedding_len, .. } => assert_eq!(embedding_len, 16384),
        other => panic!("{other:?}"),
    }
    // Singular rules are closed-form under every method.
    for method in [SamplerMethod::Auto, SamplerMethod::Cholesky, SamplerMethod::Circulant] {
        let s0 = GpSampler::with_method(GpPrior::new(2, LengthScaleRule::Independent).unwrap(), method);
        assert_eq!(s0.methods(300).unwrap(), vec![ChannelMethod::Independent; 2]);
        let s_inf = GpSampler::with_method(GpPrior::new(2, LengthScaleRule::Constant).unwrap(), method);
        assert_eq!(s_inf.methods(300).unwrap(), vec![ChannelMethod::Constant; 2]);
    }
}

#[test]
fn circulant_falls_back_to_cholesky_when_the_embedding_is_indefinite() {
    let prior = GpPrior::new(1, LengthScaleRule::Single(100.0)).unwrap();
    let options = SamplerOptions {
        method: SamplerMethod::Circulant,
        max_embedding_len: 512,
        ..SamplerOptions::default()
    };
    let sampler = GpSampler::with_options(prior, options);
    // Embeddings of length 256 and 512 have eigenvalues near -1e-2 lambda_max for sigma = 100.
    assert!(matches!(sampler.methods(100).unwrap()[0], ChannelMethod::Cholesky { .. }));
    let batch = sampler.sample_batch(3000, 100, 9).unwrap();
    common::assert_gaussian(
        "fallback",
        batch.index_axis(Axis(1), 0),
        Array1::zeros(100).view(),
        &sampler.prior().covariance(0, 100),
    );
}

#[test]
fn cholesky_uses_the_smallest_jitter_that_succeeds() {
    let prior = GpPrior::new(1, LengthScaleRule::Single(1000.0)).unwrap();
    let sampler = GpSampler::with_method(prior.clone(), SamplerMethod::Cholesky);
    let jitter = match sampler.methods(200).unwrap()[0] {
        ChannelMethod::Cholesky { jitter } => jitter,
        other => panic!("{other:?}"),
    };
    assert!(jitter > 0.0, "an RBF matrix with sigma = 1000 over 200 steps is numerically singular");
    let k = prior.covariance(0, 200);
    let idx = CHOLESKY_JITTERS.iter().position(|&j| j == jitter).unwrap();
    for &smaller in &CHOLESKY_JITTERS[..idx] {
        let shifted = &k + &(Array2::<f64>::eye(200) * smaller);
        let failed = match csgn_linalg::cholesky(shifted.view()) {
            Err(_) => true,
            Ok(l) => l.iter().any(|x| !x.is_finite()),
        };
        assert!(failed, "jitter {smaller} < {jitter} would have worked");
    }
    // A short scale needs none.
    let short = GpSampler::with_method(
        GpPrior::new(1, LengthScaleRule::Single(1.0)).unwrap(),
        SamplerMethod::Cholesky,
    );
    assert_eq!(short.methods(200).unwrap()[0], ChannelMethod::Cholesky { jitter: 0.0 });
}

/// Checks every channel of `n` samples against its kernel, and channels against each other (their
/// cross-covariance is zero, Var = C_ii C_jj / n).
fn check_prior(label: &str, sampler: &GpSampler, n_steps: usize, n: usize, seed: u64) {
    let batch = sampler.sample_batch(n, n_steps, seed).unwrap();
    let zero = Array1::zeros(n_steps);
    for c in 0..sampler.n_channels() {
        let k = sampler.prior().covariance(c, n_steps);
        let rows = channel_rows(&batch, c);
        common::assert_gaussian(&format!("{label} channel {c}"), rows.view(), zero.view(), &k);
    }
    // Cross-channel independence on the first steps of neighbouring channels.
    let width = n_steps.min(16);
    for c in 1..sampler.n_channels() {
        let a = batch.slice(s![.., c - 1, ..width]).to_owned();
        let b = batch.slice(s![.., c, ..width]).to_owned();
        let cross = csgn_linalg::matmul(a.t(), b.view()) / n as f64;
        let bound = common::bonferroni_z(width * width, common::ALPHA);
        let worst = cross.iter().fold(0.0_f64, |w, &x| w.max(x.abs() * (n as f64).sqrt()));
        assert!(worst <= bound, "{label}: channels {} and {c} correlate: z {worst:.2} > {bound:.2}", c - 1);
    }
}

#[test]
fn short_single_prior_matches_kernel_for_both_samplers() {
    let prior = GpPrior::new(2, LengthScaleRule::Single(3.0)).unwrap();
    for method in [SamplerMethod::Cholesky, SamplerMethod::Circulant] {
        let sampler = GpSampler::with_method(prior.clone(), method);
        check_prior(&format!("short {method:?}"), &sampler, 24, 20_000, 1);
    }
}

#[test]
fn long_single_prior_matches_kernel_for_both_samplers() {
    let prior = GpPrior::new(1, LengthScaleRule::Single(30.0)).unwrap();
    for method in [SamplerMethod::Cholesky, SamplerMethod::Circulant, SamplerMethod::Auto] {
        let sampler = GpSampler::with_method(prior.clone(), method);
        check_prior(&format!("long {method:?}"), &sampler, 300, 4000, 2);
    }
}

#[test]
fn spectrum_prior_matches_kernel_for_both_samplers() {
    let prior = GpPrior::new(6, LengthScaleRule::Spectrum { base_scale: 40.0 }).unwrap();
    for method in [SamplerMethod::Cholesky, SamplerMethod::Circulant] {
        let sampler = GpSampler::with_method(prior.clone(), method);
        check_prior(&format!("spectrum {method:?}"), &sampler, 80, 8000, 3);
    }
}

#[test]
fn very_long_scale_prior_matches_kernel_for_both_samplers() {
    // sigma = 1000 over 48 steps: numerically rank-deficient kernel, jittered Cholesky against an
    // embedding of length 16384.
    let prior = GpPrior::new(1, LengthScaleRule::Single(1000.0)).unwrap();
    for method in [SamplerMethod::Cholesky, SamplerMethod::Circulant] {
        let sampler = GpSampler::with_method(prior.clone(), method);
        check_prior(&format!("sigma 1000 {method:?}"), &sampler, 48, 4000, 4);
    }
}

#[test]
fn singular_priors_are_white_noise_and_constants() {
    let white = GpSampler::new(GpPrior::new(3, LengthScaleRule::Independent).unwrap());
    check_prior("independent", &white, 40, 5000, 5);
    let constant = GpSampler::new(GpPrior::new(3, LengthScaleRule::Constant).unwrap());
    let batch = constant.sample_batch(5000, 40, 6).unwrap();
    for row in batch.lanes(Axis(2)) {
        assert!(row.iter().all(|&x| x == row[0]), "a constant channel varies over time");
    }
    common::assert_gaussian(
        "constant value",
        batch.index_axis(Axis(2), 0),
        Array1::zeros(3).view(),
        &Array2::eye(3),
    );
}

#[test]
fn the_covariance_check_detects_a_wrong_length_scale() {
    // The tolerance is not so loose that a 30% wrong length scale passes.
    let sampler = GpSampler::new(GpPrior::new(1, LengthScaleRule::Single(3.0)).unwrap());
    let batch = sampler.sample_batch(20_000, 24, 1).unwrap();
    let rows = channel_rows(&batch, 0);
    let wrong = GpPrior::new(1, LengthScaleRule::Single(3.9)).unwrap().covariance(0, 24);
    assert!(!common::passes_gaussian(rows.view(), Array1::zeros(24).view(), &wrong));
    let right = sampler.prior().covariance(0, 24);
    assert!(common::passes_gaussian(rows.view(), Array1::zeros(24).view(), &right));
}
