//! Data loading over every source: seeded shuffling, batching, random crops of `T` frames, padding,
//! skipping or resampling of short clips, parallel decoding with rayon, and the rule that keeps the
//! generator's training data apart from the classifier's (paper, Section 6: NTU generators train on
//! the cross-subject training part and the metric classifier on its validation part; MikuDance
//! dances are cut in two halves).
//!
//! Every random choice of an epoch is a pure function of `(seed, epoch, sample index)`, so batches do
//! not depend on the number of threads.

use ndarray::{Array3, Array4, Axis, s};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::error::{DataError, Result};
use crate::ntu::{Benchmark, NtuName, Part};
use crate::preprocess::{self, CleanConfig, Normalizer, PadMode};
use crate::stgcn::StgcnDataset;
use crate::synth::{SynthGenerator, mix};

/// One decoded sample.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// Positions, shape `(3, T, V)`.
    pub data: Array3<f32>,
    /// The class label, if known.
    pub label: Option<usize>,
    /// Per-frame labels (long sequences), if known; a crop takes the label of its middle frame.
    pub frame_labels: Option<Vec<usize>>,
    /// A name for messages and splits (NTU sample names for NTU sources).
    pub name: String,
}

/// A random-access collection of samples. Implementations decode on demand and must be usable
/// from several threads at once.
pub trait MotionSource: Send + Sync {
    /// The number of samples.
    fn len(&self) -> usize;

    /// Whether there are no samples.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Decodes sample `idx`.
    fn get(&self, idx: usize) -> Result<Sample>;

    /// The name of sample `idx` (cheap for sources that know names without decoding).
    fn name(&self, idx: usize) -> Result<String> {
        Ok(self.get(idx)?.name)
    }
}

impl MotionSource for Vec<Sample> {
    fn len(&self) -> usize {
        self.as_slice().len()
    }

    fn get(&self, idx: usize) -> Result<Sample> {
        self.as_slice()
            .get(idx)
            .cloned()
            .ok_or_else(|| out_of_range("Vec<Sample>", idx, self.as_slice().len()))
    }
}

impl<S: MotionSource + ?Sized> MotionSource for &S {
    fn len(&self) -> usize {
        (**self).len()
    }

    fn get(&self, idx: usize) -> Result<Sample> {
        (**self).get(idx)
    }

    fn name(&self, idx: usize) -> Result<String> {
        (**self).name(idx)
    }
}

fn out_of_range(source: &str, idx: usize, len: usize) -> DataError {
    DataError::invalid("MotionSource::get", format!("{source}: sample {idx} of {len}"))
}

/// Reads BVH files in parallel into samples: joint positions by forward kinematics, multiplied by
/// `scale` (e.g. 0.01 for centimetres to metres), named by file, without labels.
pub fn samples_from_bvh_files(paths: &[std::path::PathBuf], scale: f64) -> Result<Vec<Sample>> {
    paths
        .par_iter()
        .map(|path| {
            let bvh = crate::bvh::Bvh::read(path)?;
            Ok(Sample {
                data: bvh.to_sequence(scale),
                label: None,
                frame_labels: None,
                name: path.display().to_string(),
            })
        })
        .collect()
}

/// Which model a sample is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Role {
    /// Training data of the generator.
    Generator,
    /// Training data of the metric classifier (never seen by the generator).
    Classifier,
}

/// Short synthetic clips ([`SynthGenerator::clip`]) as a source. The two roles draw disjoint clip
/// indices, so the generator and the classifier never share a clip.
#[derive(Debug, Clone)]
pub struct SynthClips {
    generator: SynthGenerator,
    n_clips: usize,
    role: Role,
    n_frames: Option<usize>,
}

/// The first clip index of the classifier's clips.
const CLASSIFIER_OFFSET: u64 = 1 << 40;

impl SynthClips {
    /// `n_clips` clips for `role`, with lengths drawn from the generator's configuration.
    pub fn new(generator: SynthGenerator, n_clips: usize, role: Role) -> SynthClips {
        SynthClips { generator, n_clips, role, n_frames: None }
    }

    /// Every clip with exactly `n_frames` frames.
    pub fn with_frames(mut self, n_frames: usize) -> SynthClips {
        self.n_frames = Some(n_frames);
        self
    }

    fn clip_index(&self, idx: usize) -> u64 {
        idx as u64 + if self.role == Role::Classifier { CLASSIFIER_OFFSET } else { 0 }
    }
}

impl MotionSource for SynthClips {
    fn len(&self) -> usize {
        self.n_clips
    }

    fn get(&self, idx: usize) -> Result<Sample> {
        if idx >= self.n_clips {
            return Err(out_of_range("SynthClips", idx, self.n_clips));
        }
        let index = self.clip_index(idx);
        let clip = match self.n_frames {
            Some(n) => self.generator.clip_with_len(index, n),
            None => self.generator.clip(index),
        };
        Ok(Sample {
            data: clip.data,
            label: Some(clip.label),
            frame_labels: None,
            name: format!("synth-clip-{index}"),
        })
    }

    fn name(&self, idx: usize) -> Result<String> {
        Ok(format!("synth-clip-{}", self.clip_index(idx)))
    }
}

/// Long synthetic sequences ([`SynthGenerator::sequence`]) as a source, split like MikuDance: the
/// generator gets the first half of every sequence and the classifier the second half.
#[derive(Debug, Clone)]
pub struct SynthSequences {
    generator: SynthGenerator,
    n_sequences: usize,
    n_frames: usize,
    role: Role,
}

impl SynthSequences {
    /// `n_sequences` sequences of `n_frames` frames each, of which `role` gets one half.
    pub fn new(generator: SynthGenerator, n_sequences: usize, n_frames: usize, role: Role) -> SynthSequences {
        SynthSequences { generator, n_sequences, n_frames, role }
    }
}

impl MotionSource for SynthSequences {
    fn len(&self) -> usize {
        self.n_sequences
    }

    fn get(&self, idx: usize) -> Result<Sample> {
        if idx >= self.n_sequences {
            return Err(out_of_range("SynthSequences", idx, self.n_sequences));
        }
        let seq = self.generator.sequence(idx as u64, self.n_frames);
        let (data, labels) = sequence_half(&seq.data, &seq.labels, self.role);
        let label = labels.get(labels.len() / 2).copied();
        Ok(Sample { data, label, frame_labels: Some(labels), name: format!("synth-sequence-{idx}") })
    }
}

/// The half of a long sequence that belongs to `role`: the first `T / 2` frames for the generator,
/// the rest for the classifier (the paper's MikuDance rule).
pub fn sequence_half(data: &Array3<f32>, labels: &[usize], role: Role) -> (Array3<f32>, Vec<usize>) {
    let half = data.dim().1 / 2;
    let range = match role {
        Role::Generator => 0..half,
        Role::Classifier => half..data.dim().1,
    };
    let labels = labels.get(range.clone()).map(<[usize]>::to_vec).unwrap_or_default();
    (data.slice(s![.., range, ..]).to_owned(), labels)
}

/// One body of an ST-GCN data file as a source: the body slot's frames without the zero padding,
/// optionally cleaned with the paper's pipeline.
#[derive(Debug)]
pub struct StgcnSource {
    dataset: StgcnDataset,
    body: usize,
    clean: Option<CleanConfig>,
}

impl StgcnSource {
    /// Body slot `body` (0 = the main body) of `dataset`.
    pub fn new(dataset: StgcnDataset, body: usize) -> StgcnSource {
        StgcnSource { dataset, body, clean: None }
    }

    /// Cleans every decoded sample with [`preprocess::clean_sequence`].
    pub fn with_cleaning(mut self, config: CleanConfig) -> StgcnSource {
        self.clean = Some(config);
        self
    }

    /// The underlying dataset.
    pub fn dataset(&self) -> &StgcnDataset {
        &self.dataset
    }
}

impl MotionSource for StgcnSource {
    fn len(&self) -> usize {
        self.dataset.len()
    }

    fn get(&self, idx: usize) -> Result<Sample> {
        let mut data = self.dataset.body(idx, self.body)?;
        if let Some(config) = &self.clean {
            preprocess::clean_sequence(&mut data, None, config)?;
        }
        Ok(Sample {
            data,
            label: Some(self.dataset.labels()[idx]),
            frame_labels: None,
            name: self.dataset.names()[idx].clone(),
        })
    }

    fn name(&self, idx: usize) -> Result<String> {
        self.dataset.names().get(idx).cloned().ok_or_else(|| out_of_range("StgcnSource", idx, self.len()))
    }
}

/// How samples are assigned to the generator or the classifier.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SplitRule {
    /// NTU's cross-subject split by sample name: training performers for the generator, the others
    /// for the classifier (the paper's NTU protocol).
    NtuCrossSubject,
    /// NTU's cross-view split by sample name: training cameras for the generator.
    NtuCrossView,
    /// Each sample goes to the classifier with probability `classifier_fraction`, decided by a
    /// hash of `(seed, index)`.
    Seeded {
        /// The fraction of samples for the classifier, in `[0, 1]`.
        classifier_fraction: f64,
        /// The seed of the assignment.
        seed: u64,
    },
}

impl SplitRule {
    /// The role of sample `idx` named `name`.
    pub fn role_of(&self, idx: usize, name: &str) -> Result<Role> {
        let ntu = |benchmark| -> Result<Role> {
            Ok(match NtuName::parse(name)?.part(benchmark) {
                Part::Train => Role::Generator,
                Part::Val => Role::Classifier,
            })
        };
        match *self {
            SplitRule::NtuCrossSubject => ntu(Benchmark::CrossSubject),
            SplitRule::NtuCrossView => ntu(Benchmark::CrossView),
            SplitRule::Seeded { classifier_fraction, seed } => {
                let u = (mix(seed ^ mix(idx as u64)) >> 11) as f64 / (1u64 << 53) as f64;
                Ok(if u < classifier_fraction { Role::Classifier } else { Role::Generator })
            }
        }
    }
}

/// The samples of a source that a [`SplitRule`] gives to one role.
#[derive(Debug, Clone)]
pub struct Subset<S> {
    source: S,
    indices: Vec<usize>,
}

impl<S: MotionSource> Subset<S> {
    /// The samples of `source` that `rule` assigns to `role` (names are read, not whole samples,
    /// where the source allows).
    pub fn split(source: S, rule: SplitRule, role: Role) -> Result<Subset<S>> {
        let mut indices = Vec::new();
        for idx in 0..source.len() {
            if rule.role_of(idx, &source.name(idx)?)? == role {
                indices.push(idx);
            }
        }
        Ok(Subset { source, indices })
    }

    /// The indices into the underlying source.
    pub fn indices(&self) -> &[usize] {
        &self.indices
    }
}

impl<S: MotionSource> MotionSource for Subset<S> {
    fn len(&self) -> usize {
        self.indices.len()
    }

    fn get(&self, idx: usize) -> Result<Sample> {
        let inner = *self.indices.get(idx).ok_or_else(|| out_of_range("Subset", idx, self.indices.len()))?;
        self.source.get(inner)
    }

    fn name(&self, idx: usize) -> Result<String> {
        let inner = *self.indices.get(idx).ok_or_else(|| out_of_range("Subset", idx, self.indices.len()))?;
        self.source.name(inner)
    }
}

/// What to do with a sample shorter than the requested length.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShortClips {
    /// Pad it ([`preprocess::pad`]).
    Pad(PadMode),
    /// Leave it out of the batch (the batch is filled from the next samples).
    Skip,
    /// Stretch it to the length ([`preprocess::resample`]).
    Resample,
}

/// What to do with a sample longer than the requested length.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LongClips {
    /// A crop at a uniformly random start (seeded per epoch and sample).
    RandomCrop,
    /// The centre crop (for evaluation).
    CentreCrop,
    /// Squeeze the whole sample to the length ([`preprocess::resample`]).
    Resample,
}

/// Settings of a [`Loader`].
#[derive(Debug, Clone, PartialEq)]
pub struct LoaderConfig {
    /// Samples per batch.
    pub batch_size: usize,
    /// `T`: frames per sample in a batch.
    pub n_frames: usize,
    /// Handling of samples shorter than `n_frames`.
    pub short: ShortClips,
    /// Handling of samples longer than `n_frames`.
    pub long: LongClips,
    /// Shuffle the order each epoch.
    pub shuffle: bool,
    /// Drop the last batch if it is smaller than `batch_size`.
    pub drop_last: bool,
    /// The seed of shuffling and crops.
    pub seed: u64,
}

impl Default for LoaderConfig {
    fn default() -> Self {
        LoaderConfig {
            batch_size: 32,
            n_frames: 64,
            short: ShortClips::Pad(PadMode::Edge),
            long: LongClips::RandomCrop,
            shuffle: true,
            drop_last: false,
            seed: 0,
        }
    }
}

/// A batch: samples stacked along a new first axis.
#[derive(Debug, Clone, PartialEq)]
pub struct Batch {
    /// Positions, shape `(N, 3, T, V)`.
    pub data: Array4<f32>,
    /// The label of each sample (for long sequences, the label of the crop's middle frame).
    pub labels: Vec<Option<usize>>,
    /// The source index of each sample.
    pub indices: Vec<usize>,
}

/// A sample brought to the loader's length, with its label.
pub type Prepared = (Array3<f32>, Option<usize>);

/// Batches of fixed-length samples from a [`MotionSource`].
///
/// ```
/// use csgn_data::loader::{Loader, LoaderConfig, Role, SynthClips};
/// use csgn_data::synth::{SynthConfig, SynthGenerator};
/// let source = SynthClips::new(SynthGenerator::new(SynthConfig::default(), 1), 10, Role::Generator);
/// let loader = Loader::new(source, LoaderConfig { batch_size: 4, n_frames: 32, ..LoaderConfig::default() }).unwrap();
/// let batches: Vec<_> = loader.epoch(0).collect::<Result<_, _>>().unwrap();
/// assert_eq!(batches.len(), 3);
/// assert_eq!(batches[0].data.shape(), &[4, 3, 32, 25]);
/// ```
#[derive(Debug)]
pub struct Loader<S> {
    source: S,
    config: LoaderConfig,
    normalizer: Option<Normalizer>,
}

impl<S: MotionSource> Loader<S> {
    /// A loader over `source`; fails on a zero batch size or length.
    pub fn new(source: S, config: LoaderConfig) -> Result<Loader<S>> {
        if config.batch_size == 0 || config.n_frames == 0 {
            return Err(DataError::invalid(
                "Loader::new",
                format!(
                    "batch size {} and frame count {} must be positive",
                    config.batch_size, config.n_frames
                ),
            ));
        }
        Ok(Loader { source, config, normalizer: None })
    }

    /// Normalises every sample (after cropping) with `normalizer`.
    pub fn with_normalizer(mut self, normalizer: Normalizer) -> Loader<S> {
        self.normalizer = Some(normalizer);
        self
    }

    /// The source.
    pub fn source(&self) -> &S {
        &self.source
    }

    /// The settings.
    pub fn config(&self) -> &LoaderConfig {
        &self.config
    }

    /// The visiting order of epoch `epoch`: a seeded permutation, or `0..len` without shuffling.
    pub fn order(&self, epoch: u64) -> Vec<usize> {
        let mut order: Vec<usize> = (0..self.source.len()).collect();
        if self.config.shuffle {
            let mut rng = ChaCha8Rng::seed_from_u64(mix(self.config.seed ^ mix(epoch ^ 0x5eed)));
            for i in (1..order.len()).rev() {
                let j = rng.random_range(0..=i);
                order.swap(i, j);
            }
        }
        order
    }

    /// Decodes sample `idx` and brings it to `n_frames` frames; `None` if it is skipped as short.
    pub fn prepare(&self, epoch: u64, idx: usize) -> Result<Option<Prepared>> {
        let sample = self.source.get(idx)?;
        let n = self.config.n_frames;
        let len = sample.data.dim().1;
        let mut start = 0;
        let data = if len < n {
            match self.config.short {
                ShortClips::Skip => return Ok(None),
                ShortClips::Pad(mode) => preprocess::pad(sample.data.view(), n, mode)?,
                ShortClips::Resample => preprocess::resample(sample.data.view(), n)?,
            }
        } else if len == n {
            sample.data
        } else {
            match self.config.long {
                LongClips::RandomCrop => {
                    let mut rng =
                        ChaCha8Rng::seed_from_u64(mix(self.config.seed ^ mix(epoch) ^ mix(!(idx as u64))));
                    start = rng.random_range(0..=len - n);
                    preprocess::crop(sample.data.view(), start, n)?
                }
                LongClips::CentreCrop => {
                    start = (len - n) / 2;
                    preprocess::crop(sample.data.view(), start, n)?
                }
                LongClips::Resample => preprocess::resample(sample.data.view(), n)?,
            }
        };
        let label = match &sample.frame_labels {
            Some(labels) if !labels.is_empty() => {
                Some(labels[(start + n.min(len) / 2).min(labels.len() - 1)])
            }
            _ => sample.label,
        };
        let data = match &self.normalizer {
            Some(normalizer) => normalizer.normalize(data.view())?.0,
            None => data,
        };
        Ok(Some((data, label)))
    }

    /// The batches of epoch `epoch`, decoded in parallel batch by batch.
    pub fn epoch(&self, epoch: u64) -> Epoch<'_, S> {
        Epoch { loader: self, epoch, order: self.order(epoch), cursor: 0 }
    }

    /// The number of batches of an epoch when no sample is skipped.
    pub fn n_batches(&self) -> usize {
        let n = self.source.len();
        if self.config.drop_last { n / self.config.batch_size } else { n.div_ceil(self.config.batch_size) }
    }
}

/// The iterator over the batches of one epoch.
#[derive(Debug)]
pub struct Epoch<'a, S> {
    loader: &'a Loader<S>,
    epoch: u64,
    order: Vec<usize>,
    cursor: usize,
}

impl<S: MotionSource> Iterator for Epoch<'_, S> {
    type Item = Result<Batch>;

    fn next(&mut self) -> Option<Result<Batch>> {
        let batch_size = self.loader.config.batch_size;
        let mut items: Vec<(usize, Array3<f32>, Option<usize>)> = Vec::with_capacity(batch_size);
        while items.len() < batch_size && self.cursor < self.order.len() {
            let want = batch_size - items.len();
            let end = (self.cursor + want).min(self.order.len());
            let candidates = &self.order[self.cursor..end];
            self.cursor = end;
            let decoded: Vec<Result<Option<Prepared>>> =
                candidates.par_iter().map(|&idx| self.loader.prepare(self.epoch, idx)).collect();
            for (&idx, result) in candidates.iter().zip(decoded) {
                match result {
                    Ok(Some((data, label))) => items.push((idx, data, label)),
                    Ok(None) => {}
                    Err(e) => return Some(Err(e)),
                }
            }
        }
        if items.is_empty() || (self.loader.config.drop_last && items.len() < batch_size) {
            return None;
        }
        let shape = items[0].1.dim();
        if let Some((idx, d, _)) = items.iter().find(|(_, d, _)| d.dim() != shape) {
            return Some(Err(DataError::invalid(
                "Loader",
                format!(
                    "sample {idx} has shape {:?}, the batch {shape:?} (different joint counts?)",
                    d.shape()
                ),
            )));
        }
        let views: Vec<_> = items.iter().map(|(_, d, _)| d.view()).collect();
        let data = ndarray::stack(Axis(0), &views).expect("equal shapes were checked");
        Some(Ok(Batch {
            data,
            labels: items.iter().map(|(_, _, l)| *l).collect(),
            indices: items.iter().map(|(i, _, _)| *i).collect(),
        }))
    }
}
