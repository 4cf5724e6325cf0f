//! The classifier on csgn-nn against the hand-written engine it replaced: the weights of
//! `tests/fixtures/equivalence/` (written by that engine; see the README there) loaded into today's
//! classifier give the same features, logits, probabilities, FID and IS within 1e-6 relative.

use std::path::{Path, PathBuf};

use csgn_graph::Skeleton;
use csgn_metrics::{EvalConfig, Report, StgcnClassifier, StgcnConfig, evaluate, real_stats};
use csgn_nn::io::{NpzArray, NpzBundle};
use csgn_nn::nn::Module;
use ndarray::{Array2, Array4, ArrayD, Ix2, Ix4, IxDyn};

/// The largest relative difference allowed (of an array: largest difference over largest magnitude).
const TOLERANCE: f64 = 1e-6;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/equivalence").join(name)
}

fn npy<D: ndarray::Dimension>(name: &str) -> ndarray::Array<f32, D> {
    let (shape, values) = csgn_data::npy::read_npy(fixture(name)).unwrap();
    ArrayD::from_shape_vec(IxDyn(&shape), values).unwrap().into_dimensionality().unwrap()
}

fn f32_array(bundle: &mut NpzBundle, name: &str) -> ArrayD<f32> {
    match bundle.take_any(name).unwrap() {
        NpzArray::F32(a) => a,
        other => panic!("{name}: not float32 but {}", other.dtype_name()),
    }
}

/// The new name of an old array and its value in the new layout.
fn renamed(old: &str, value: ArrayD<f32>) -> (String, ArrayD<f32>) {
    let name = old
        .replace(".gamma", ".weight")
        .replace(".beta", ".bias")
        .replace(".importance", ".gcn.edge_importance")
        .replace("residual.weight", "residual.conv.weight");
    let name = match name.strip_prefix("block") {
        Some(rest) => format!("blocks.{rest}"),
        None => name,
    };
    let value = if old.ends_with(".tcn.weight") {
        // (K_t, C_out, C_in) -> (C_out, C_in, K_t).
        value.permuted_axes(IxDyn(&[1, 2, 0])).as_standard_layout().into_owned()
    } else if old.ends_with("residual.weight") {
        let shape = [value.shape(), &[1]].concat();
        value.into_shape_with_order(IxDyn(&shape)).unwrap()
    } else {
        value
    };
    (name, value)
}

/// The fixture's classifier, loaded into today's engine.
fn classifier() -> StgcnClassifier {
    let mut bundle = NpzBundle::load(fixture("weights.npz")).unwrap();
    let config: StgcnConfig = serde_json::from_str(&bundle.take_text("config.json").unwrap()).unwrap();
    let skeleton = Skeleton::ntu25();
    let classifier = StgcnClassifier::new(config, &skeleton, 0).unwrap();
    let partition = f32_array(&mut bundle, "partition");
    assert_eq!(partition, classifier.partition().clone().into_dyn(), "NTU-25's partition is unchanged");
    let centre = bundle.take::<i64>("centre_joint", &[1]).unwrap();
    assert_eq!(centre[[0]] as usize, classifier.centre_joint());
    let names: Vec<String> = bundle.names().map(str::to_string).collect();
    let mut assigned = 0;
    for old in names {
        let (name, value) = renamed(&old, f32_array(&mut bundle, &old));
        let parameter = classifier.parameters().into_iter().find(|(n, _)| *n == name);
        let buffer = classifier.buffers().into_iter().find(|(n, _)| *n == name);
        match (parameter, buffer) {
            (Some((_, p)), None) => p.set(value),
            (None, Some((_, b))) => b.set(value),
            _ => panic!("old array {old} maps to {name}, which is not one parameter or buffer"),
        }
        assigned += 1;
    }
    bundle.finish().unwrap();
    assert_eq!(assigned, classifier.parameters().len() + classifier.buffers().len(), "every tensor set");
    classifier
}

/// `max |a - b| / max |b|`.
fn relative_difference<D: ndarray::Dimension>(a: &ndarray::Array<f32, D>, b: &ndarray::Array<f32, D>) -> f64 {
    assert_eq!(a.shape(), b.shape());
    let scale = b.iter().fold(0.0f64, |m, &x| m.max(f64::from(x).abs()));
    let diff = a.iter().zip(b).fold(0.0f64, |m, (&x, &y)| m.max((f64::from(x) - f64::from(y)).abs()));
    diff / scale
}

#[test]
fn features_logits_and_probabilities_match_the_old_engine() {
    let classifier = classifier();
    let input: Array4<f32> = npy::<Ix4>("input.npy");
    let out = classifier.infer(input.view()).unwrap();
    let (features, logits, probabilities): (Array2<f32>, Array2<f32>, Array2<f32>) =
        (npy::<Ix2>("features.npy"), npy::<Ix2>("logits.npy"), npy::<Ix2>("probabilities.npy"));
    let diffs = [
        ("features", relative_difference(&out.features, &features)),
        ("logits", relative_difference(&out.logits, &logits)),
        ("probabilities", relative_difference(&out.probabilities, &probabilities)),
    ];
    eprintln!("max relative differences from the old engine: {diffs:?}");
    for (what, diff) in diffs {
        assert!(diff <= TOLERANCE, "{what}: relative difference {diff:e} over {TOLERANCE:e}");
    }
}

#[test]
fn fid_and_is_match_the_old_engine() {
    let classifier = classifier();
    let input: Array4<f32> = npy::<Ix4>("input.npy");
    let samples: Array4<f32> = npy::<Ix4>("samples.npy");
    let real = real_stats(&classifier, input.view(), 256).unwrap();
    let report = evaluate(&classifier, &real, samples.view(), &EvalConfig::default()).unwrap();
    let old: Report =
        serde_json::from_str(&std::fs::read_to_string(fixture("report.json")).unwrap()).unwrap();
    assert_eq!(report.scores.len(), old.scores.len());
    for (new, old) in report.scores.iter().zip(&old.scores) {
        assert_eq!(new.protocol, old.protocol);
        let fid = (new.fid - old.fid).abs() / old.fid.abs();
        let is = (new.inception - old.inception).abs() / old.inception.abs();
        eprintln!(
            "{:?}: FID {} (old {}, relative {fid:e}), IS {} (old {}, relative {is:e})",
            new.protocol, new.fid, old.fid, new.inception, old.inception
        );
        assert!(fid <= TOLERANCE && is <= TOLERANCE, "{:?}: FID {fid:e}, IS {is:e} relative", new.protocol);
    }
}

#[test]
fn a_classifier_file_of_the_old_format_is_a_one_line_error() {
    let err = StgcnClassifier::load(fixture("old.clf")).unwrap_err().to_string();
    assert!(
        err.contains("old.clf") && err.contains("CSGNCLF1") && err.contains("csgn classifier train"),
        "{err}"
    );
    assert!(!err.contains('\n'), "{err}");
}
