//! Fréchet distance and inception score against the SciPy/NumPy references of
//! `tests/fixtures/make_fixtures.py`, plus error cases.

use csgn_metrics::MetricsError;
use csgn_metrics::stats::{FeatureStats, frechet_distance, inception_score, trace_sqrt_product};
use ndarray::{Array2, array};
use proptest::prelude::*;
use serde_json::Value;

fn load(name: &str) -> Value {
    let path = format!("{}/tests/fixtures/{name}", env!("CARGO_MANIFEST_DIR"));
    serde_json::from_str(&std::fs::read_to_string(&path).expect("fixture file")).expect("fixture JSON")
}

fn matrix(value: &Value) -> Array2<f64> {
    let rows: Vec<Vec<f64>> = serde_json::from_value(value.clone()).expect("matrix");
    let n_cols = rows[0].len();
    Array2::from_shape_vec((rows.len(), n_cols), rows.into_iter().flatten().collect()).expect("rectangular")
}

fn vector(value: &Value) -> Vec<f64> {
    serde_json::from_value(value.clone()).expect("vector")
}

fn relative(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

#[test]
fn fid_matches_scipy_sqrtm_on_every_fixture() {
    let cases = load("fid_fixtures.json");
    let cases = cases.as_array().expect("list of cases");
    assert_eq!(cases.len(), 4);
    for case in cases {
        let name = case["name"].as_str().unwrap();
        let a = FeatureStats::from_features(matrix(&case["a"]).view()).unwrap();
        let b = FeatureStats::from_features(matrix(&case["b"]).view()).unwrap();
        let expected = case["fid_sqrtm"].as_f64().unwrap();
        let fid = frechet_distance(&a, &b).unwrap();
        assert!(relative(fid, expected) < 1e-6, "{name}: FID {fid} vs SciPy {expected}");
        // The distance is symmetric.
        let swapped = frechet_distance(&b, &a).unwrap();
        assert!(relative(swapped, expected) < 1e-6, "{name}: swapped FID {swapped} vs {expected}");
    }
}

#[test]
fn mean_and_unbiased_covariance_match_numpy() {
    let cases = load("fid_fixtures.json");
    for case in cases.as_array().unwrap() {
        let stats = FeatureStats::from_features(matrix(&case["a"]).view()).unwrap();
        for (got, want) in stats.mu.iter().zip(vector(&case["mu_a"])) {
            assert!((got - want).abs() < 1e-12 * want.abs().max(1.0));
        }
        for (got, want) in stats.sigma.diag().iter().zip(vector(&case["cov_a_diag"])) {
            assert!(relative(*got, want) < 1e-10, "variance {got} vs np.cov {want}");
        }
        let want = case["cov_a_01"].as_f64().unwrap();
        assert!((stats.sigma[[0, 1]] - want).abs() < 1e-10 * want.abs().max(1e-3));
        assert_eq!(stats.sigma, stats.sigma.t());
    }
}

#[test]
fn fewer_samples_than_dims_has_singular_covariance_and_finite_fid() {
    let cases = load("fid_fixtures.json");
    let case = &cases.as_array().unwrap()[2];
    assert_eq!(case["name"], "fewer_samples_than_dims");
    let a = FeatureStats::from_features(matrix(&case["a"]).view()).unwrap();
    assert!(a.n_samples < a.dim());
    let eigenvalues = csgn_linalg::eigvalsh(a.sigma.view()).unwrap();
    let n_zero = eigenvalues.iter().filter(|w| w.abs() < 1e-10).count();
    assert_eq!(n_zero, a.dim() - (a.n_samples - 1), "rank of the covariance is n - 1");
}

#[test]
fn inception_score_matches_numpy_for_every_split_count() {
    let fixture = load("is_fixtures.json");
    let probabilities = matrix(&fixture["probabilities"]);
    for (splits, expected) in fixture["splits"].as_object().unwrap() {
        let splits: usize = splits.parse().unwrap();
        let score = inception_score(probabilities.view(), splits).unwrap();
        let (mean, std) = (expected["mean"].as_f64().unwrap(), expected["std"].as_f64().unwrap());
        assert!(relative(score.mean, mean) < 1e-10, "splits {splits}: mean {} vs {mean}", score.mean);
        assert!((score.std - std).abs() < 1e-10 * mean, "splits {splits}: std {} vs {std}", score.std);
    }
}

#[test]
fn identical_sets_have_zero_fid_and_shifted_sets_the_squared_shift() {
    let x = array![[0.3, 1.0, -2.0], [1.5, 0.2, 0.0], [2.0, -1.0, 1.0], [0.0, 0.5, 0.7], [1.1, 1.1, -0.4]];
    let a = FeatureStats::from_features(x.view()).unwrap();
    assert!(frechet_distance(&a, &a).unwrap() < 1e-10);
    let shifted = &x + &array![[1.0, -2.0, 0.5]];
    let b = FeatureStats::from_features(shifted.view()).unwrap();
    assert!((frechet_distance(&a, &b).unwrap() - 5.25).abs() < 1e-9);
}

#[test]
fn trace_sqrt_product_of_commuting_diagonals_is_exact() {
    let s1 = Array2::from_diag(&array![4.0, 9.0, 0.0, 1.0]);
    let s2 = Array2::from_diag(&array![1.0, 4.0, 5.0, 16.0]);
    // sqrt(4*1) + sqrt(9*4) + sqrt(0*5) + sqrt(1*16) = 2 + 6 + 0 + 4.
    assert!((trace_sqrt_product(s1.view(), s2.view()).unwrap() - 12.0).abs() < 1e-12);
}

#[test]
fn uniform_predictions_score_one_and_confident_balanced_score_k() {
    let uniform = Array2::from_elem((8, 4), 0.25);
    assert!((inception_score(uniform.view(), 1).unwrap().mean - 1.0).abs() < 1e-12);
    let confident = Array2::from_shape_fn((8, 4), |(i, k)| if i % 4 == k { 1.0 } else { 0.0 });
    let score = inception_score(confident.view(), 2).unwrap();
    assert!((score.mean - 4.0).abs() < 1e-12 && score.std.abs() < 1e-12);
}

#[test]
fn errors_name_the_problem() {
    let one = array![[1.0, 2.0]];
    assert!(matches!(
        FeatureStats::from_features(one.view()),
        Err(MetricsError::TooFewSamples { needed: 2, got: 1, .. })
    ));
    let with_nan = array![[1.0, 2.0], [f64::NAN, 0.0], [0.0, 0.0]];
    match FeatureStats::from_features(with_nan.view()) {
        Err(MetricsError::NonFinite { index, what, .. }) => assert_eq!((index, what), (2, "features")),
        other => panic!("expected NonFinite, got {other:?}"),
    }
    let a = FeatureStats::from_features(array![[1.0, 2.0], [0.0, 1.0], [3.0, 1.0]].view()).unwrap();
    let b = FeatureStats::from_features(array![[1.0, 2.0, 3.0], [0.0, 1.0, 0.0]].view()).unwrap();
    let err = frechet_distance(&a, &b).unwrap_err();
    assert!(matches!(err, MetricsError::DimensionMismatch { expected: 2, got: 3, .. }));
    assert!(err.to_string().contains("frechet_distance"));

    let probabilities = array![[0.5, 0.5], [0.9, 0.1]];
    assert!(matches!(inception_score(probabilities.view(), 3), Err(MetricsError::TooFewSamples { .. })));
    assert!(matches!(inception_score(probabilities.view(), 0), Err(MetricsError::InvalidValue { .. })));
    let not_normalised = array![[0.5, 0.6], [0.9, 0.1]];
    assert!(inception_score(not_normalised.view(), 1).unwrap_err().to_string().contains("row 0 sums to"));
    let negative = array![[1.5, -0.5], [0.9, 0.1]];
    assert!(inception_score(negative.view(), 1).unwrap_err().to_string().contains("negative"));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    /// FID is symmetric, non-negative, zero from a set to itself, and translating one set by `delta`
    /// adds exactly `||delta||^2` (the covariance terms do not move).
    #[test]
    fn fid_properties(
        values in proptest::collection::vec(-3.0f64..3.0, 5 * 12),
        others in proptest::collection::vec(-3.0f64..3.0, 5 * 9),
        delta in proptest::collection::vec(-2.0f64..2.0, 5),
    ) {
        let a = Array2::from_shape_vec((12, 5), values).unwrap();
        let b = Array2::from_shape_vec((9, 5), others).unwrap();
        let (sa, sb) = (FeatureStats::from_features(a.view()).unwrap(), FeatureStats::from_features(b.view()).unwrap());
        let ab = frechet_distance(&sa, &sb).unwrap();
        let ba = frechet_distance(&sb, &sa).unwrap();
        prop_assert!(ab >= 0.0);
        prop_assert!((ab - ba).abs() <= 1e-8 * ab.max(1.0));
        prop_assert!(frechet_distance(&sa, &sa).unwrap() <= 1e-9 * sa.sigma.diag().sum().max(1.0));
        let shifted = &a + &ndarray::Array1::from(delta.clone());
        let moved = frechet_distance(&sa, &FeatureStats::from_features(shifted.view()).unwrap()).unwrap();
        let norm2: f64 = delta.iter().map(|d| d * d).sum();
        prop_assert!((moved - norm2).abs() <= 1e-8 * norm2.max(1.0) + 1e-9, "{} vs {}", moved, norm2);
    }

    /// IS lies between 1 and the number of classes.
    #[test]
    fn inception_score_is_between_one_and_k(raw in proptest::collection::vec(0.0f64..1.0, 20 * 6)) {
        let mut p = Array2::from_shape_vec((20, 6), raw).unwrap();
        for mut row in p.rows_mut() {
            row.mapv_inplace(|x| x + 1e-3);
            let total = row.sum();
            row.mapv_inplace(|x| x / total);
        }
        let score = inception_score(p.view(), 2).unwrap();
        prop_assert!(score.mean >= 1.0 - 1e-12 && score.mean <= 6.0 + 1e-12);
    }
}
