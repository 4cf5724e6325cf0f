//! Classifier checkpoints and the classifier fingerprint.
//!
//! # File format (`.clf`, version 1, little-endian)
//! | bytes | content |
//! |---|---|
//! | 8 | magic `CSGNCLF1` |
//! | 8 | `u64` header length `H` |
//! | `H` | header, UTF-8 JSON: `{"config": StgcnConfig, "skeleton": name, "centre_joint": index, "partition_shape": [K, V, V], "tensors": [[name, shape], ...]}` |
//! | rest | `f32` values: the partition `A_k`, then every tensor of `tensors` in order (parameters, then BN running statistics) |
//!
//! The fingerprint used in cache keys is the FNV-1a hash of these bytes, so two classifiers with the
//! same architecture, graph and weights share cached real-data statistics, and any change of weights
//! invalidates them.

use std::path::Path;

use ndarray::Array3;
use serde::{Deserialize, Serialize};

use crate::cache::{fnv1a64, write_atomically};
use crate::error::{MetricsError, Result};
use crate::stgcn::{StgcnClassifier, StgcnConfig};

const MAGIC: &[u8; 8] = b"CSGNCLF1";

#[derive(Serialize, Deserialize)]
struct Header {
    config: StgcnConfig,
    skeleton: String,
    centre_joint: usize,
    partition_shape: Vec<usize>,
    tensors: Vec<(String, Vec<usize>)>,
}

impl StgcnClassifier {
    /// The checkpoint bytes (see the module documentation).
    pub fn to_bytes(&self) -> Vec<u8> {
        let params = self.params.named();
        let buffers = self.buffers.named();
        let mut tensors: Vec<(String, Vec<usize>)> =
            params.iter().map(|(name, shape, _)| (name.clone(), shape.clone())).collect();
        tensors.extend(buffers.iter().map(|(name, values)| (name.clone(), vec![values.len()])));
        let header = Header {
            config: self.config.clone(),
            skeleton: self.skeleton_name.clone(),
            centre_joint: self.centre_joint,
            partition_shape: self.partition.shape().to_vec(),
            tensors,
        };
        let header = serde_json::to_vec(&header).expect("the header serialises");
        let mut bytes = Vec::new();
        bytes.extend_from_slice(MAGIC);
        bytes.extend_from_slice(&(header.len() as u64).to_le_bytes());
        bytes.extend_from_slice(&header);
        let values = self
            .partition
            .iter()
            .chain(params.iter().flat_map(|(_, _, v)| v.iter()))
            .chain(buffers.iter().flat_map(|(_, v)| v.iter()));
        for value in values {
            bytes.extend_from_slice(&value.to_le_bytes());
        }
        bytes
    }

    /// A 16-hex-digit fingerprint of architecture, graph and weights (FNV-1a of [`StgcnClassifier::to_bytes`]).
    pub fn fingerprint(&self) -> String {
        format!("{:016x}", fnv1a64(&self.to_bytes()))
    }

    /// Writes a checkpoint atomically.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        write_atomically(path.as_ref(), &self.to_bytes())
    }

    /// Reads a checkpoint written by [`StgcnClassifier::save`].
    pub fn load(path: impl AsRef<Path>) -> Result<StgcnClassifier> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|e| MetricsError::io("read checkpoint", path, e))?;
        StgcnClassifier::from_bytes(&bytes, path)
    }

    /// Parses checkpoint bytes; `path` names the source in errors.
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<StgcnClassifier> {
        let bad = |message: String| MetricsError::format(path, message);
        if bytes.len() < 16 || &bytes[..8] != MAGIC {
            return Err(bad("not a csgn classifier checkpoint (magic CSGNCLF1 missing)".into()));
        }
        let header_len = u64::from_le_bytes(bytes[8..16].try_into().expect("8 bytes")) as usize;
        let header_bytes = bytes
            .get(16..16 + header_len)
            .ok_or_else(|| bad(format!("file ends inside the {header_len}-byte header")))?;
        let header: Header = serde_json::from_slice(header_bytes).map_err(|e| bad(format!("header: {e}")))?;
        let data = &bytes[16 + header_len..];
        if !data.len().is_multiple_of(4) {
            return Err(bad(format!("data section of {} bytes is not a whole number of f32", data.len())));
        }
        let values: Vec<f32> =
            data.chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes"))).collect();
        let [k, v, w] = header.partition_shape[..] else {
            return Err(bad(format!("partition_shape {:?} is not (K, V, V)", header.partition_shape)));
        };
        if v != w {
            return Err(bad(format!(
                "partition_shape {:?} is not square in the joints",
                header.partition_shape
            )));
        }
        let partition_len = k * v * v;
        if values.len() < partition_len {
            return Err(bad("data section ends inside the partition".into()));
        }
        let partition =
            Array3::from_shape_vec((k, v, v), values[..partition_len].to_vec()).expect("length checked");
        // Rebuild the structure from the configuration, then fill every tensor in order.
        let mut classifier = StgcnClassifier::with_partition(
            header.config.clone(),
            header.skeleton.clone(),
            partition,
            header.centre_joint,
            0,
        )
        .map_err(|e| bad(format!("header: {e}")))?;
        let expected: Vec<(String, Vec<usize>)> = {
            let mut t: Vec<(String, Vec<usize>)> =
                classifier.params.named().iter().map(|(n, s, _)| (n.clone(), s.clone())).collect();
            t.extend(classifier.buffers.named().iter().map(|(n, v)| (n.clone(), vec![v.len()])));
            t
        };
        if expected != header.tensors {
            return Err(bad("the tensor list in the header does not match the configuration".into()));
        }
        let mut offset = partition_len;
        let total: usize = expected.iter().map(|(_, s)| s.iter().product::<usize>()).sum();
        if values.len() != partition_len + total {
            return Err(bad(format!(
                "data section holds {} values, the header describes {}",
                values.len(),
                partition_len + total
            )));
        }
        for slice in classifier.params.slices_mut().into_iter().chain(classifier.buffers.slices_mut()) {
            slice.copy_from_slice(&values[offset..offset + slice.len()]);
            offset += slice.len();
        }
        if let Some(index) = values.iter().position(|x| !x.is_finite()) {
            return Err(bad(format!("value {index} of the data section is not finite")));
        }
        Ok(classifier)
    }
}
