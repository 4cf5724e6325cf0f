//! Writes the equivalence fixture of `tests/fixtures/equivalence/` with the classifier engine of
//! this commit: a small ST-GCN (three blocks: no residual, identity, strided 1x1 convolution),
//! trained for eight epochs on 600 synthetic clips, its weights and running statistics (in the hand-written
//! engine's names and layouts), a fixed input batch and the classifier's outputs on it, and the FID and
//! IS of a fixed pair of sample sets.
//!
//! ```text
//! cargo run --release -p csgn-metrics --example equivalence_fixture -- crates/csgn-metrics/tests/fixtures/equivalence
//! ```
//!
//! Files: `weights.npz` (every tensor under the names of `StgcnClassifier::to_bytes`, with
//! `partition`, `centre_joint` and the configuration as JSON bytes in `config.json`), `old.clf` (the
//! same classifier in the `CSGNCLF1` format), `input.npy` `(40, 3, 32, 25)`, `features.npy`,
//! `probabilities.npy` and `logits.npy` (the features times the head's weights plus its bias, in f64)
//! of `input.npy`, `samples.npy` `(8, 3, 64, 25)` and `report.json` (the `Report` of `evaluate` of
//! `samples.npy` against the real statistics of `input.npy`).

use std::path::PathBuf;

use anyhow::{Context, bail};
use csgn_data::synth::{SynthAction, SynthConfig, SynthGenerator};
use csgn_graph::Skeleton;
use csgn_metrics::train::centre_crops;
use csgn_metrics::{
    BlockSpec, ClipDataset, EvalConfig, StgcnConfig, TrainConfig, evaluate, real_stats, train_classifier,
};
use csgn_nn::io::{NpzArray, NpzBundle};
use ndarray::{Array2, Array4, ArrayD, IxDyn};

fn clips(seed: u64, n: usize, frames: usize) -> (Vec<ndarray::Array3<f32>>, Vec<usize>) {
    let generator = SynthGenerator::new(SynthConfig::default(), seed);
    let clips: Vec<_> = (0..n as u64).map(|i| generator.clip_with_len(i, frames)).collect();
    (clips.iter().map(|c| c.data.clone()).collect(), clips.iter().map(|c| c.label).collect())
}

/// A JSON text as an int64 array of its bytes.
fn text(value: &str) -> NpzArray {
    NpzArray::I64(
        ArrayD::from_shape_vec(IxDyn(&[value.len()]), value.bytes().map(i64::from).collect()).expect("1-D"),
    )
}

fn main() -> anyhow::Result<()> {
    let out = PathBuf::from(std::env::args().nth(1).context("usage: equivalence_fixture OUT_DIR")?);
    std::fs::create_dir_all(&out)?;
    let n_classes = SynthAction::COUNT;
    let model = StgcnConfig {
        name: "fixture".into(),
        blocks: vec![
            BlockSpec { out_channels: 8, stride: 1, residual: false },
            BlockSpec { out_channels: 8, stride: 1, residual: true },
            BlockSpec { out_channels: 16, stride: 2, residual: true },
        ],
        dropout: 0.1,
        ..StgcnConfig::tiny(n_classes)
    };
    let config = TrainConfig {
        epochs: 8,
        batch_size: 16,
        lr_steps: vec![6],
        ..TrainConfig::reference(model, 5)
    };
    let (train_clips, labels) = clips(100, 600, 44);
    let train = ClipDataset::new("fixture-train", train_clips, labels, n_classes)?;
    let skeleton = Skeleton::ntu25();
    let classifier = train_classifier(&config, &skeleton, &train, None, |_| true)?.classifier;

    // The weights, read back from the documented CSGNCLF1 layout.
    let bytes = classifier.to_bytes();
    classifier.save(out.join("old.clf"))?;
    let header_len = u64::from_le_bytes(bytes[8..16].try_into()?) as usize;
    let header: serde_json::Value = serde_json::from_slice(&bytes[16..16 + header_len])?;
    let values: Vec<f32> =
        bytes[16 + header_len..].chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect();
    let mut bundle = NpzBundle::new();
    let shape_of = |v: &serde_json::Value| -> Vec<usize> {
        v.as_array().unwrap().iter().map(|d| d.as_u64().unwrap() as usize).collect()
    };
    let partition_shape = shape_of(&header["partition_shape"]);
    let mut offset: usize = partition_shape.iter().product();
    bundle.insert(
        "partition",
        ArrayD::from_shape_vec(IxDyn(&partition_shape), values[..offset].to_vec())?,
    )?;
    for tensor in header["tensors"].as_array().unwrap() {
        let name = tensor[0].as_str().unwrap();
        let shape = shape_of(&tensor[1]);
        let len: usize = shape.iter().product();
        bundle.insert(name, ArrayD::from_shape_vec(IxDyn(&shape), values[offset..offset + len].to_vec())?)?;
        offset += len;
    }
    if offset != values.len() {
        bail!("{} values left over", values.len() - offset);
    }
    let centre = header["centre_joint"].as_u64().unwrap() as i64;
    bundle.insert("centre_joint", NpzArray::I64(ArrayD::from_elem(IxDyn(&[1]), centre)))?;
    bundle.insert("config.json", text(&serde_json::to_string(&header["config"])?))?;
    bundle.save(out.join("weights.npz"))?;

    // A fixed batch and the classifier's outputs on it.
    let (real_clips, _) = clips(300, 40, 44);
    let views: Vec<_> = real_clips.iter().map(|c| c.view()).collect();
    let input = centre_crops(&views, 32)?;
    csgn_data::npy::write_array(out.join("input.npy"), &input)?;
    let inference = classifier.infer(input.view())?;
    csgn_data::npy::write_array(out.join("features.npy"), &inference.features)?;
    csgn_data::npy::write_array(out.join("probabilities.npy"), &inference.probabilities)?;
    let fc_weight = bundle_weight(&out, "fc.weight")?.into_dimensionality::<ndarray::Ix2>()?;
    let fc_bias = bundle_weight(&out, "fc.bias")?.into_dimensionality::<ndarray::Ix1>()?;
    let logits = Array2::from_shape_fn((input.shape()[0], n_classes), |(n, k)| {
        let dot: f64 = (0..fc_weight.shape()[1])
            .map(|d| f64::from(inference.features[[n, d]]) * f64::from(fc_weight[[k, d]]))
            .sum();
        (dot + f64::from(fc_bias[[k]])) as f32
    });
    csgn_data::npy::write_array(out.join("logits.npy"), &logits)?;

    // FID and IS of fixed samples (other clips, slightly perturbed) against the batch's statistics.
    let (sample_clips, _) = clips(400, 8, 64);
    let samples = Array4::from_shape_fn((8, 3, 64, 25), |(n, c, t, v)| {
        sample_clips[n][[c, t, v]] + 0.02 * ((n * 131 + c * 17 + t * 7 + v) as f32 * 0.61).sin()
    });
    csgn_data::npy::write_array(out.join("samples.npy"), &samples)?;
    let real = real_stats(&classifier, input.view(), 256)?;
    let report = evaluate(&classifier, &real, samples.view(), &EvalConfig::default())?;
    csgn_fs::write_atomic(out.join("report.json"), report.to_json())?;
    println!("{}", report.to_markdown("fixture"));
    println!("wrote {} (fingerprint {})", out.display(), classifier.fingerprint());
    Ok(())
}

fn bundle_weight(out: &std::path::Path, name: &str) -> anyhow::Result<ArrayD<f32>> {
    let mut bundle = NpzBundle::load(out.join("weights.npz"))?;
    Ok(match bundle.take_any(name)? {
        NpzArray::F32(a) => a,
        _ => bail!("{name} is not float32"),
    })
}
