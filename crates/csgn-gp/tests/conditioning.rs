//! Conditioning tests: observed entries reproduced exactly, mean and covariance against the dense
//! closed form (an eigendecomposition here, LU in NumPy for the fixture), Matheron samples against the
//! reference sampler in distribution, and the errors.

mod common;

use std::path::PathBuf;

use csgn_gp::{Conditional, GpError, GpPrior, GpSampler, LengthScaleRule, Observations, SamplerMethod};
use ndarray::{Array1, Array2, Axis, s};
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Dense closed form by an eigendecomposition of `A = K_KK + delta I` (independent of the crate's
/// Cholesky path): mean and covariance on the whole grid, and the condition number of `A`.
fn closed_form(
    sigma: f64,
    n_steps: usize,
    steps: &[usize],
    values: &[f64],
    delta: f64,
) -> (Array1<f64>, Array2<f64>, f64) {
    let k = Array2::from_shape_fn((n_steps, n_steps), |(i, j)| GpPrior::kernel(sigma, i as f64, j as f64));
    let unknown: Vec<usize> = (0..n_steps).filter(|t| !steps.contains(t)).collect();
    let a = Array2::from_shape_fn((steps.len(), steps.len()), |(i, j)| {
        k[(steps[i], steps[j])] + if i == j { delta } else { 0.0 }
    });
    let (w, q) = csgn_linalg::eigh(a.view()).unwrap();
    let a_inv = {
        let scaled = &q / &w.view().insert_axis(Axis(0));
        csgn_linalg::matmul(scaled.view(), q.t())
    };
    let k_uk = Array2::from_shape_fn((unknown.len(), steps.len()), |(a, j)| k[(unknown[a], steps[j])]);
    let z = Array1::from(values.to_vec());
    let mean_u = k_uk.dot(&a_inv.dot(&z));
    let cov_u = Array2::from_shape_fn((unknown.len(), unknown.len()), |(a, b)| k[(unknown[a], unknown[b])])
        - csgn_linalg::matmul(csgn_linalg::matmul(k_uk.view(), a_inv.view()).view(), k_uk.t());
    let mut mean = Array1::zeros(n_steps);
    let mut cov = Array2::zeros((n_steps, n_steps));
    for (j, &s) in steps.iter().enumerate() {
        mean[s] = values[j];
    }
    for (a, &t) in unknown.iter().enumerate() {
        mean[t] = mean_u[a];
        for (b, &t2) in unknown.iter().enumerate() {
            cov[(t, t2)] = cov_u[(a, b)];
        }
    }
    let cond = w[w.len() - 1] / w[0];
    (mean, cov, cond)
}

fn max_abs_diff(a: ndarray::ArrayView2<'_, f64>, b: ndarray::ArrayView2<'_, f64>) -> f64 {
    a.iter().zip(b).fold(0.0, |m, (x, y)| m.max((x - y).abs()))
}

fn seeded_values(n_channels: usize, n_obs: usize, seed: u64) -> Array2<f64> {
    use rand::RngExt;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    Array2::from_shape_fn((n_channels, n_obs), |_| rng.random_range(-2.0..2.0))
}

fn assert_reproduces(conditional: &Conditional, observed: &Observations, field: &Array2<f64>, label: &str) {
    for (j, &s) in observed.steps().iter().enumerate() {
        for c in 0..observed.values().nrows() {
            assert_eq!(field[(c, s)], observed.values()[(c, j)], "{label}: channel {c}, step {s}");
        }
    }
    assert_eq!(field.ncols(), conditional.n_steps());
}

#[test]
fn observed_entries_are_reproduced_exactly() {
    let prior = GpPrior::new(4, LengthScaleRule::Spectrum { base_scale: 40.0 }).unwrap();
    for method in [SamplerMethod::Cholesky, SamplerMethod::Circulant] {
        let sampler = GpSampler::with_method(prior.clone(), method);
        let prefix = Observations::prefix(seeded_values(4, 12, 1)).unwrap();
        let ranges = Observations::from_ranges(&[0..5, 30..40, 70..72], seeded_values(4, 17, 2)).unwrap();
        let scattered = Observations::new(vec![50, 3, 77, 20], seeded_values(4, 4, 3)).unwrap();
        for observed in [prefix, ranges, scattered] {
            let conditional = sampler.condition(80, &observed).unwrap();
            let mut rng = ChaCha8Rng::seed_from_u64(4);
            assert_reproduces(&conditional, &observed, conditional.mean(), "mean");
            assert_reproduces(&conditional, &observed, &conditional.sample(&mut rng), "Matheron sample");
            assert_reproduces(
                &conditional,
                &observed,
                &conditional.sample_reference(&mut rng).unwrap(),
                "reference",
            );
            let batch = conditional.sample_batch(3, 9);
            for i in 0..3 {
                assert_reproduces(&conditional, &observed, &batch.index_axis(Axis(0), i).to_owned(), "batch");
            }
            assert_eq!(batch, conditional.sample_batch(3, 9), "same seed, same numbers");
            let n_unknown = conditional.unknown_steps().len();
            assert_eq!(n_unknown + observed.steps().len(), 80);
        }
    }
}

#[test]
fn mean_and_covariance_match_the_dense_closed_form() {
    // Well-conditioned observed blocks (cond(A) <= 1e8): agreement to 1e-8.
    let cases: Vec<(f64, Vec<usize>)> = vec![
        (0.5, (0..10).collect()),
        (2.0, (0..8).collect()),
        (1.5, (0..5).chain(14..18).chain([29]).collect()),
        (4.0, vec![27, 3, 11, 19]),
        (3.0, vec![0, 5, 10, 15, 20, 25]),
    ];
    for (sigma, steps) in cases {
        let sampler = GpSampler::new(GpPrior::new(2, LengthScaleRule::Single(sigma)).unwrap());
        let values = seeded_values(2, steps.len(), 7);
        let observed = Observations::new(steps.clone(), values.clone()).unwrap();
        let conditional = sampler.condition(30, &observed).unwrap();
        for c in 0..2 {
            let delta = conditional.noise_variance(c);
            assert_eq!(delta, 1e-10);
            let (mean, cov, cond) = closed_form(sigma, 30, &steps, values.row(c).as_slice().unwrap(), delta);
            assert!(cond < 1e8, "sigma {sigma}: cond {cond:e}");
            let mean_err =
                conditional.mean().row(c).iter().zip(&mean).fold(0.0_f64, |m, (a, b)| m.max((a - b).abs()));
            let cov_err = max_abs_diff(conditional.covariance(c).view(), cov.view());
            assert!(
                mean_err < 1e-8 && cov_err < 1e-8,
                "sigma {sigma}: mean err {mean_err:e}, cov err {cov_err:e}"
            );
        }
    }
}

#[test]
fn ill_conditioned_blocks_agree_within_the_rounding_bound() {
    // Long scales make A = K_KK + 1e-10 I nearly singular; two backward-stable solvers then differ by
    // about cond(A) * eps * |z| in the mean and far less in the covariance. The bound checked is
    // 10 * k * cond(A) * eps * max|z|.
    for (sigma, steps) in [(10.0, (0..16).collect::<Vec<_>>()), (30.0, (0..6).chain(40..44).collect())] {
        let sampler = GpSampler::new(GpPrior::new(1, LengthScaleRule::Single(sigma)).unwrap());
        // Observations from a prior sample: smooth, as the inverse network would recover.
        let z = sampler.sample_batch(1, 60, 3).unwrap().index_axis(Axis(0), 0).to_owned();
        let values = Array2::from_shape_fn((1, steps.len()), |(_, j)| z[(0, steps[j])]);
        let observed = Observations::new(steps.clone(), values.clone()).unwrap();
        let conditional = sampler.condition(60, &observed).unwrap();
        let delta = conditional.noise_variance(0);
        let (mean, cov, cond) = closed_form(sigma, 60, &steps, values.row(0).as_slice().unwrap(), delta);
        let z_max = values.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
        let bound = 10.0 * steps.len() as f64 * cond * f64::EPSILON * z_max.max(1.0);
        let mean_err =
            conditional.mean().row(0).iter().zip(&mean).fold(0.0_f64, |m, (a, b)| m.max((a - b).abs()));
        let cov_err = max_abs_diff(conditional.covariance(0).view(), cov.view());
        assert!(cond > 1e9, "the case is meant to be ill-conditioned, cond {cond:e}");
        assert!(
            mean_err <= bound && cov_err <= bound,
            "sigma {sigma}: mean {mean_err:e}, cov {cov_err:e}, bound {bound:e}"
        );
    }
}

#[test]
fn mean_and_covariance_match_the_numpy_fixture() -> anyhow::Result<()> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/conditional_reference.json");
    let cases: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path)?)?;
    for case in cases.as_array().ok_or_else(|| anyhow::anyhow!("{}: not a list", path.display()))? {
        let name = case["name"].as_str().unwrap_or("?");
        let sigma = case["sigma"].as_f64().ok_or_else(|| anyhow::anyhow!("{name}: sigma"))?;
        let n_steps = case["n_steps"].as_u64().ok_or_else(|| anyhow::anyhow!("{name}: n_steps"))? as usize;
        let steps: Vec<usize> = serde_json::from_value(case["steps"].clone())?;
        let values: Vec<f64> = serde_json::from_value(case["values"].clone())?;
        let mean: Vec<f64> = serde_json::from_value(case["mean"].clone())?;
        let cov: Vec<Vec<f64>> = serde_json::from_value(case["covariance"].clone())?;
        let sampler = GpSampler::new(GpPrior::new(1, LengthScaleRule::Single(sigma))?);
        let observed = Observations::new(steps, Array2::from_shape_vec((1, values.len()), values)?)?;
        let conditional = sampler.condition(n_steps, &observed)?;
        assert_eq!(conditional.noise_variance(0), case["delta"].as_f64().unwrap_or(f64::NAN), "{name}");
        let mean_err =
            conditional.mean().row(0).iter().zip(&mean).fold(0.0_f64, |m, (a, b)| m.max((a - b).abs()));
        let ours = conditional.covariance(0);
        let cov_err = cov.iter().enumerate().fold(0.0_f64, |m, (i, row)| {
            row.iter().enumerate().fold(m, |m, (j, &x)| m.max((ours[(i, j)] - x).abs()))
        });
        assert!(mean_err < 1e-8 && cov_err < 1e-8, "{name}: mean err {mean_err:e}, cov err {cov_err:e}");
    }
    Ok(())
}

/// Matheron and reference samples of every channel against the closed form, and against each other
/// (difference of two independent empirical covariances: Var = 2 (S_ii S_jj + S_ij^2) / n).
fn check_in_distribution(
    label: &str,
    sampler: &GpSampler,
    n_steps: usize,
    observed: &Observations,
    n: usize,
) {
    let conditional = sampler.condition(n_steps, observed).unwrap();
    let matheron = conditional.sample_batch(n, 21);
    let mut rng = ChaCha8Rng::seed_from_u64(22);
    let reference = conditional.sample_reference_batch(n, &mut rng).unwrap();
    for c in 0..sampler.n_channels() {
        let mean = conditional.mean().row(c).to_owned();
        let cov = conditional.covariance(c);
        let fast = matheron.index_axis(Axis(1), c).to_owned();
        let slow = reference.index_axis(Axis(1), c).to_owned();
        common::assert_gaussian(&format!("{label} Matheron channel {c}"), fast.view(), mean.view(), &cov);
        common::assert_gaussian(&format!("{label} reference channel {c}"), slow.view(), mean.view(), &cov);
        let diff =
            common::second_moment(fast.view(), mean.view()) - common::second_moment(slow.view(), mean.view());
        let mut worst = 0.0_f64;
        let mut count = 0;
        for i in 0..n_steps {
            for j in i..n_steps {
                let var = 2.0 * (cov[(i, i)] * cov[(j, j)] + cov[(i, j)] * cov[(i, j)]) / n as f64;
                if var > 1e-24 {
                    worst = worst.max(diff[(i, j)].abs() / var.sqrt());
                    count += 1;
                }
            }
        }
        let bound = common::bonferroni_z(count, common::ALPHA);
        assert!(worst <= bound, "{label} channel {c}: Matheron vs reference z {worst:.2} > {bound:.2}");
    }
}

#[test]
fn matheron_and_reference_agree_in_distribution() {
    let spectrum = GpPrior::new(2, LengthScaleRule::Spectrum { base_scale: 8.0 }).unwrap();
    let ranges = Observations::from_ranges(&[0..6, 20..24, 39..40], seeded_values(2, 11, 5)).unwrap();
    for method in [SamplerMethod::Cholesky, SamplerMethod::Circulant] {
        let sampler = GpSampler::with_method(spectrum.clone(), method);
        check_in_distribution(&format!("spectrum {method:?}"), &sampler, 40, &ranges, 4000);
    }
}

#[test]
fn matheron_is_exact_for_long_scales_with_jittered_priors() {
    // sigma = 30 over 60 steps: the prior needs a Cholesky jitter and the observed block the noise
    // floor; Matheron's explicit noise term keeps the conditional covariance exact.
    let sampler = GpSampler::with_method(
        GpPrior::new(1, LengthScaleRule::Single(30.0)).unwrap(),
        SamplerMethod::Cholesky,
    );
    let z = sampler.sample_batch(1, 60, 8).unwrap().index_axis(Axis(0), 0).to_owned();
    let observed = Observations::prefix(z.slice(s![.., ..20]).to_owned()).unwrap();
    check_in_distribution("sigma 30 prefix", &sampler, 60, &observed, 4000);
    let circulant = GpSampler::with_method(sampler.prior().clone(), SamplerMethod::Circulant);
    check_in_distribution("sigma 30 prefix circulant", &circulant, 60, &observed, 4000);
}

#[test]
fn singular_priors_condition_sensibly() {
    // Independent noise: the observations say nothing about other steps.
    let white = GpSampler::new(GpPrior::new(1, LengthScaleRule::Independent).unwrap());
    let observed = Observations::new(vec![2, 5], Array2::from_elem((1, 2), 1.5)).unwrap();
    let conditional = white.condition(8, &observed).unwrap();
    for t in [0, 1, 3, 4, 6, 7] {
        assert_eq!(conditional.mean()[(0, t)], 0.0);
        assert_eq!(conditional.covariance(0)[(t, t)], 1.0);
    }
    // Constant channel: one observation fixes the whole sequence.
    let constant = GpSampler::new(GpPrior::new(1, LengthScaleRule::Constant).unwrap());
    let conditional = constant.condition(8, &observed).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let sample = conditional.sample(&mut rng);
    assert!(sample.iter().all(|&x| (x - 1.5).abs() < 1e-4), "{sample:?}");
    assert!(conditional.mean().iter().all(|&x| (x - 1.5).abs() < 1e-9));
}

#[test]
fn no_observations_is_the_prior() {
    let sampler = GpSampler::new(GpPrior::paper(8));
    let observed = Observations::prefix(Array2::zeros((8, 0))).unwrap();
    let conditional = sampler.condition(100, &observed).unwrap();
    assert_eq!(conditional.sample_batch(3, 4), sampler.sample_batch(3, 100, 4).unwrap());
    assert!(conditional.mean().iter().all(|&x| x == 0.0));
    let full = Observations::prefix(seeded_values(8, 10, 1)).unwrap();
    let all = sampler.condition(10, &full).unwrap();
    assert_eq!(all.sample_batch(2, 1).index_axis(Axis(0), 1), full.values());
}

#[test]
fn invalid_observations_are_errors() {
    let sampler = GpSampler::new(GpPrior::paper(3));
    let ok = Observations::prefix(Array2::zeros((3, 5))).unwrap();
    assert_eq!(
        sampler.condition(4, &ok).unwrap_err(),
        GpError::ObservationOutOfRange { step: 4, n_steps: 4 }
    );
    let far = Observations::new(vec![1, 100], Array2::zeros((3, 2))).unwrap();
    assert_eq!(
        sampler.condition(50, &far).unwrap_err(),
        GpError::ObservationOutOfRange { step: 100, n_steps: 50 }
    );
    assert_eq!(
        Observations::new(vec![1, 7, 1], Array2::zeros((3, 3))).unwrap_err(),
        GpError::DuplicateStep { step: 1 }
    );
    assert_eq!(
        Observations::from_ranges(&[0..5, 4..8], Array2::zeros((3, 9))).unwrap_err(),
        GpError::DuplicateStep { step: 4 }
    );
    let wrong_channels = Observations::prefix(Array2::zeros((2, 5))).unwrap();
    assert_eq!(
        sampler.condition(10, &wrong_channels).unwrap_err(),
        GpError::ChannelMismatch { expected: 3, got: 2 }
    );
    let mut nan = Array2::zeros((3, 4));
    nan[(2, 1)] = f64::NAN;
    match Observations::new(vec![10, 11, 12, 13], nan) {
        Err(GpError::NonFiniteObservation { channel: 2, step: 11, value }) => assert!(value.is_nan()),
        other => panic!("{other:?}"),
    }
    let mut inf = Array2::zeros((3, 2));
    inf[(0, 0)] = f64::INFINITY;
    assert!(matches!(
        Observations::prefix(inf),
        Err(GpError::NonFiniteObservation { channel: 0, step: 0, .. })
    ));
    assert_eq!(
        Observations::new(vec![0, 1], Array2::zeros((3, 3))).unwrap_err(),
        GpError::ObservationShape { n_steps_listed: 2, n_value_columns: 3 }
    );
    let message = GpError::ObservationOutOfRange { step: 100, n_steps: 50 }.to_string();
    assert!(message.contains("100") && message.contains("50"), "{message}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    /// Random observation sets on a 24-step grid, values from a prior sample (smooth, as the inverse
    /// network recovers them): observations reproduced, covariance symmetric with a non-negative
    /// diagonal, mean and covariance equal to the dense closed form to 1e-8 where cond(A) < 1e6 and
    /// within the rounding bound `100 k cond(A) eps max|z|` beyond.
    #[test]
    fn random_observation_sets_condition_exactly(
        mask in proptest::collection::vec(any::<bool>(), 24),
        sigma_idx in 0usize..3,
        seed in 0u64..1000,
    ) {
        let sigma = [0.7, 1.5, 3.0][sigma_idx];
        let steps: Vec<usize> = mask.iter().enumerate().filter(|(_, m)| **m).map(|(t, _)| t).collect();
        let sampler = GpSampler::new(GpPrior::new(1, LengthScaleRule::Single(sigma)).unwrap());
        let z = sampler.sample_batch(1, 24, seed).unwrap();
        let values = Array2::from_shape_fn((1, steps.len()), |(_, j)| z[(0, 0, steps[j])]);
        let observed = Observations::new(steps.clone(), values.clone()).unwrap();
        let conditional = sampler.condition(24, &observed).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let sample = conditional.sample(&mut rng);
        for (j, &t) in steps.iter().enumerate() {
            prop_assert_eq!(sample[(0, t)], values[(0, j)]);
            prop_assert_eq!(conditional.mean()[(0, t)], values[(0, j)]);
        }
        let cov = conditional.covariance(0);
        for i in 0..24 {
            prop_assert!(cov[(i, i)] >= -1e-12);
            for j in 0..24 {
                prop_assert!((cov[(i, j)] - cov[(j, i)]).abs() < 1e-12);
            }
        }
        if !steps.is_empty() {
            let (mean, dense_cov, cond) =
                closed_form(sigma, 24, &steps, values.row(0).as_slice().unwrap(), conditional.noise_variance(0));
            let z_max = values.iter().fold(1.0_f64, |m, x| m.max(x.abs()));
            let tol = if cond < 1e6 { 1e-8 } else { 1e-8_f64.max(100.0 * steps.len() as f64 * cond * f64::EPSILON * z_max) };
            let mean_err = conditional.mean().row(0).iter().zip(&mean).fold(0.0_f64, |m, (a, b)| m.max((a - b).abs()));
            prop_assert!(mean_err < tol, "mean err {:e}, tol {:e}, cond {:e}", mean_err, tol, cond);
            let cov_err = max_abs_diff(cov.view(), dense_cov.view());
            prop_assert!(cov_err < tol, "cov err {:e}, tol {:e}, cond {:e}", cov_err, tol, cond);
        }
    }
}
