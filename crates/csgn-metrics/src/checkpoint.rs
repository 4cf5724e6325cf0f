//! Classifier checkpoints and the classifier fingerprint.
//!
//! # File format
//! A NumPy `.npz` archive written by csgn-nn ([`csgn_nn::checkpoint::insert_checkpoint`]; `np.load`
//! reads it), holding
//! - `param.<name>` and `buffer.<name>` for every parameter and running statistic of the network
//!   (names as [`csgn_nn::nn::Module::parameters`] gives them: `param.blocks.0.gcn.weight`, ...);
//! - `partition`: the spatial partition `A_k`, `(K, V, V)` float32;
//! - `classifier.json`: a JSON text (an int64 array of its UTF-8 bytes,
//!   [`csgn_nn::io::NpzBundle::insert_text`]) with `format` ([`FORMAT`]), `config`
//!   ([`StgcnConfig`]), `skeleton` (its name), `centre_joint`, and `training` (a
//!   [`TrainingRecord`]: the recipe, the training data's name and fingerprint, and what the trainer
//!   added about its data, such as the data spec `csgn eval` rebuilds its real clips from), or null.
//!
//! Reading checks the whole file (every array present, nothing extra, shapes, dtypes, finite values,
//! a partition that fits the configuration) before a classifier is made. The earlier binary format
//! (magic `CSGNCLF1`) is recognised and refused with a message saying how to get a new file.
//!
//! The fingerprint used in cache keys hashes architecture, graph and weights (not the training
//! record), so two classifiers with the same architecture, graph and weights share cached real-data
//! statistics, and any change of weights invalidates them.

use std::path::Path;

use csgn_nn::io::NpzBundle;
use csgn_nn::nn::Module;
use ndarray::Array3;
use serde::{Deserialize, Serialize};

use crate::cache::Fnv1a;
use crate::error::{MetricsError, Result};
use crate::stgcn::{StgcnClassifier, StgcnConfig};
use crate::train::TrainingRecord;

/// The `format` field of a checkpoint's `classifier.json`.
pub const FORMAT: &str = "csgn-classifier/2";

/// The name of the JSON description inside a checkpoint.
const META: &str = "classifier.json";
/// The name of the partition tensor inside a checkpoint.
const PARTITION: &str = "partition";
/// How many more values than a file holds its configuration may ask for before the arrays are
/// checked one by one (which names a missing one).
const SLACK_VALUES: u64 = 1 << 20;
/// The magic bytes of the retired binary format.
const OLD_MAGIC: &[u8; 8] = b"CSGNCLF1";

/// The JSON description of a checkpoint.
#[derive(Serialize, Deserialize)]
struct Meta {
    format: String,
    config: StgcnConfig,
    skeleton: String,
    centre_joint: usize,
    #[serde(default)]
    training: Option<TrainingRecord>,
}

impl StgcnClassifier {
    /// The checkpoint's arrays (see the module documentation).
    pub fn to_bundle(&self) -> Result<NpzBundle> {
        let meta = Meta {
            format: FORMAT.to_string(),
            config: self.config().clone(),
            skeleton: self.skeleton_name().to_string(),
            centre_joint: self.centre_joint(),
            training: self.training().cloned(),
        };
        let mut bundle = NpzBundle::new();
        bundle
            .insert_text(META, &serde_json::to_string_pretty(&meta).expect("the description serialises"))?;
        bundle.insert(PARTITION, self.partition().clone().into_dyn())?;
        csgn_nn::checkpoint::insert_checkpoint(&mut bundle, self, None)?;
        Ok(bundle)
    }

    /// A 16-hex-digit fingerprint of architecture, graph and weights: FNV-1a of the configuration,
    /// skeleton name and centre joint (as JSON), the partition, and every parameter and running
    /// statistic (name, shape, little-endian values) in order.
    pub fn fingerprint(&self) -> String {
        let mut hash = Fnv1a::new();
        let identity = (self.config(), self.skeleton_name(), self.centre_joint());
        hash.write(&serde_json::to_vec(&identity).expect("the configuration serialises"));
        let arrays = std::iter::once((PARTITION.to_string(), self.partition().clone().into_dyn()))
            .chain(self.parameters().into_iter().map(|(name, p)| (name, p.tensor().to_array())))
            .chain(self.buffers().into_iter().map(|(name, b)| (name, b.get())));
        for (name, values) in arrays {
            hash.write(name.as_bytes());
            for &d in values.shape() {
                hash.write(&(d as u64).to_le_bytes());
            }
            for value in values.iter() {
                hash.write(&value.to_le_bytes());
            }
        }
        hash.hex()
    }

    /// Writes a checkpoint atomically (csgn-nn's `.npz` writer: temporary file, sync, rename).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        Ok(self.to_bundle()?.save(path)?)
    }

    /// Reads a checkpoint written by [`StgcnClassifier::save`].
    ///
    /// Errors name the file: unreadable, not an `.npz` checkpoint of this format (a `CSGNCLF1` file
    /// of an earlier version says so), or arrays that do not fit its configuration.
    pub fn load(path: impl AsRef<Path>) -> Result<StgcnClassifier> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|e| MetricsError::io("read checkpoint", path, e))?;
        StgcnClassifier::from_bytes(bytes, path)
    }

    /// Parses checkpoint bytes; `path` names the source in errors.
    pub fn from_bytes(bytes: Vec<u8>, path: &Path) -> Result<StgcnClassifier> {
        let bad = |message: String| MetricsError::format(path, message);
        if bytes.starts_with(OLD_MAGIC) {
            return Err(bad(
                "a CSGNCLF1 classifier of an earlier csgn-rs; that format was replaced by .npz checkpoints: \
                 retrain with `csgn classifier train` (`cargo xtask reproduce` retrains its own)"
                    .to_string(),
            ));
        }
        let mut bundle = NpzBundle::from_bytes(bytes, path)?;
        let text = bundle.take_text(META)?;
        let meta: Meta = serde_json::from_str(&text).map_err(|e| bad(format!("{META}: {e}")))?;
        if meta.format != FORMAT {
            return Err(bad(format!("{META}: format {:?}, expected {FORMAT:?}", meta.format)));
        }
        let shape = bundle.get(PARTITION).map(|a| a.shape().to_vec()).unwrap_or_default();
        let [k, v, w] = shape[..] else {
            return Err(match bundle.get(PARTITION) {
                None => bad(format!("array '{PARTITION}' is missing")),
                Some(_) => bad(format!("array '{PARTITION}' has shape {shape:?}, expected (K, V, V)")),
            });
        };
        let partition = bundle.take_finite::<f32>(PARTITION, &[k, v, w])?;
        let partition: Array3<f32> = partition.into_dimensionality().expect("three axes");
        if partition.iter().any(|&a| a < 0.0) {
            return Err(bad(format!("array '{PARTITION}' holds a negative value")));
        }
        // The configuration may not need far more values than the file holds (a missing array is
        // named below; this bounds what is allocated before that check).
        let in_file: u64 = bundle
            .names()
            .filter_map(|name| bundle.get(name))
            .map(|array| array.shape().iter().product::<usize>() as u64)
            .sum();
        let needed = meta.config.tensor_values(k, v);
        if needed.is_none_or(|needed| needed > in_file.saturating_add(SLACK_VALUES)) {
            return Err(bad(format!(
                "{META}: the configuration needs {} values, far more than the {in_file} the file holds",
                needed.map_or("more than 2^64".to_string(), |n| n.to_string())
            )));
        }
        let mut classifier =
            StgcnClassifier::with_partition(meta.config, meta.skeleton, partition, meta.centre_joint, 0)
                .map_err(|e| bad(format!("{META}: {e}")))?;
        csgn_nn::checkpoint::restore_checkpoint(bundle, &classifier, None)?;
        classifier.set_training_record(meta.training);
        Ok(classifier)
    }
}
