//! Generation and manipulation with a trained model (paper section 4): sequences of any length,
//! probabilistic prediction, completion and latent interpolation, in data units.
//!
//! Long sequences are generated window by window along time: the latent sequence is drawn whole (it
//! is small: `C0 x T/16`), and the generator, which is convolutional in time with batch normalisation
//! in evaluation mode (a per-channel affine map), runs on overlapping latent windows whose overlap
//! ([`Model::halo`] latent steps on each side) covers its receptive field, so each window's core is
//! what one pass over the whole sequence would give. Memory is therefore bounded by the window, not
//! the sequence length, and sequences are streamed into the `.npy` file one at a time.
//!
//! Prediction and completion follow eqs. (4) and (5): the observed frames are encoded by `H` into the
//! latent steps they cover (`z_K = H(x_K)`), the remaining latent steps are drawn from the GP prior
//! conditioned on them (`p(z_U | z_K)`, Matheron's rule in csgn-gp), and `G` maps the whole latent
//! sequence back. Latent step `j` covers frames `[16 j, 16 j + 16)`.
//!
//! Sequence ends: the generator's temporal convolutions pad with zeros, so a trained generator's first
//! and last few frames drift towards the origin (the skeleton shrinks to a point and the joints speed up
//! there). Sampling, prediction and completion therefore draw [`Model::edge_margin`] extra latent steps
//! beyond each end and cut the frames they produce off. The GP prior is stationary, so the kept part is
//! still a draw from it; conditioning sees the observed steps shifted by the margin. Measured on the
//! default scale's CSGN run, a margin of 4 steps (64 frames) brought the generated joint speed from
//! 1.42 to 1.04 times the data's and left FID unchanged. [`Model::with_edge_margin`]`(0)` turns it off.

use std::ops::Range;
use std::path::{Path, PathBuf};

use csgn_data::npy::NpyWriter;
use csgn_gp::{GpPrior, GpSampler, Observations};
use csgn_graph::{GraphPyramid, Skeleton};
use csgn_nn::io::NpzBundle;
use csgn_nn::nn::Module;
use csgn_nn::{Collective, SingleProcess, Tensor, balanced_block, no_grad};
use ndarray::{Array2, Array3, Array4, ArrayView2, ArrayView3, Axis, s};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::checkpoint;
use crate::config::TrainConfig;
use crate::data::Normalizer;
use crate::error::{Result, TrainError};
use crate::model::{Encoder, EncoderHead, Generator, ModelConfig};
use crate::parallel::agree;
use crate::run_folder::{load_newest_intact, read_normalizer, run_config};
use crate::script::Script;
use crate::trainer::{preflight, stream_seed};

/// Latent steps per window core in windowed generation.
pub const WINDOW_CORE: usize = 64;

/// Latent steps drawn beyond each end of a generated sequence and cut off afterwards (64 frames at 16
/// frames per step); see the module documentation.
pub const DEFAULT_EDGE_MARGIN: usize = 4;

/// A trained generator and inverse mapping with everything needed to use them.
pub struct Model {
    /// The run's configuration.
    pub config: TrainConfig,
    /// The model configuration.
    pub model: ModelConfig,
    /// The skeleton.
    pub skeleton: Skeleton,
    generator: Generator,
    inverse: Encoder,
    sampler: GpSampler,
    normalizer: Normalizer,
    edge_margin: usize,
    skipped: Vec<(PathBuf, String)>,
    classes: Vec<String>,
    class: Option<usize>,
}

impl std::fmt::Debug for Model {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Model").field("model", &self.model).finish_non_exhaustive()
    }
}

/// What the sampled sequences show.
#[derive(Debug, Clone, PartialEq)]
pub enum Request {
    /// Any motion: a draw of the prior (a conditional model: sequence `i` of class `i mod K`).
    Any,
    /// One class throughout (conditional models).
    Class(usize),
    /// A script of actions, its transitions blended over `blend_steps` latent steps (conditional
    /// models).
    Script {
        /// The script.
        script: Script,
        /// Latent steps over which each transition is blended.
        blend_steps: usize,
    },
}

impl Request {
    /// The frames of a sequence asked for with `n_frames`: a script sets its own length.
    pub fn frames(&self, n_frames: usize) -> usize {
        match self {
            Request::Script { script, .. } => script.frames(),
            Request::Any | Request::Class(_) => n_frames,
        }
    }
}

/// The result of a prediction or completion.
#[derive(Debug, Clone)]
pub struct Conditioned {
    /// The samples `(K, C, T, V)` in data units.
    pub samples: Array4<f32>,
    /// The frames the samples were conditioned on.
    pub observed_frames: Vec<usize>,
    /// Mean absolute error between the samples and the given data over the observed frames, in data
    /// units (metres on NTU).
    pub observed_error: f64,
    /// The same error in network units (divided by the normaliser's scale).
    pub observed_error_normalized: f64,
}

/// Reads G (its moving average when the checkpoint holds one) and H from the checkpoint at `path`;
/// every array is checked before any parameter changes, so a failed load changes nothing.
fn load_networks(path: &Path, generator: &Generator, inverse: &Encoder) -> Result<Vec<String>> {
    restore_networks(NpzBundle::load(path)?, generator, inverse)
}

/// What sampling reads of a checkpoint already read: G (its moving average when the checkpoint
/// holds one) and H, every array checked before any parameter changes
/// ([`checkpoint::restore_modules`]); returns the action classes a conditional model's checkpoint
/// records (empty for an unconditional model; a conditional model without them is an error).
pub fn restore_networks(
    mut bundle: NpzBundle,
    generator: &Generator,
    inverse: &Encoder,
) -> Result<Vec<String>> {
    let classes = checkpoint::class_names(&mut bundle)?;
    let expected = generator.config().classes;
    if classes.len() != expected {
        return Err(TrainError::BadData {
            op: "checkpoint",
            message: format!(
                "{} records {} action classes, the run's model has {expected}",
                bundle.path().display(),
                classes.len()
            ),
        });
    }
    let g = checkpoint::sampling_generator_prefix(&bundle);
    checkpoint::restore_modules(&mut bundle, &[(g, generator), ("h", inverse)])?;
    Ok(classes)
}

impl Model {
    /// Loads the generator and inverse mapping of the run in `run_dir` from `checkpoint`, or, when
    /// `None`, from the newest checkpoint that loads (a corrupt newer one is skipped and listed by
    /// [`Model::skipped_checkpoints`]). A run without a checkpoint fails with
    /// [`TrainError::NoCheckpoint`], one whose checkpoints are all unreadable with
    /// [`TrainError::NoIntactCheckpoint`].
    pub fn load(run_dir: &Path, checkpoint: Option<&Path>) -> Result<Model> {
        let config = run_config(run_dir)?;
        let normalizer = read_normalizer(run_dir)?;
        let model = config.model.resolve()?;
        let skeleton = preflight(&config)?;
        let pyramid = GraphPyramid::build(&skeleton);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let generator = Generator::new(&model, &pyramid, &mut rng)?;
        let inverse = Encoder::new(&model, &pyramid, EncoderHead::Inverse, &mut rng)?;
        let mut classes = Vec::new();
        let skipped = match checkpoint {
            Some(path) => {
                classes = load_networks(path, &generator, &inverse)?;
                Vec::new()
            }
            None => {
                let (loaded, skipped) = load_newest_intact(run_dir, |path| {
                    classes = load_networks(path, &generator, &inverse)?;
                    Ok(())
                })?;
                if loaded.is_none() {
                    return Err(TrainError::NoCheckpoint { dir: run_dir.to_path_buf() });
                }
                skipped
            }
        };
        let mut loaded = Model::from_parts(config, skeleton, generator, inverse, normalizer, classes)?;
        loaded.skipped = skipped;
        Ok(loaded)
    }

    /// The newer checkpoints that [`Model::load`] skipped because they did not load, with the reason.
    pub fn skipped_checkpoints(&self) -> &[(PathBuf, String)] {
        &self.skipped
    }

    /// Builds a model from networks in memory (a trainer's), for tests and in-process use, with the
    /// names of its action classes by label (empty for an unconditional model).
    pub fn from_parts(
        config: TrainConfig,
        skeleton: Skeleton,
        mut generator: Generator,
        inverse: Encoder,
        normalizer: Normalizer,
        classes: Vec<String>,
    ) -> Result<Model> {
        let model = config.model.resolve()?;
        if classes.len() != model.classes {
            return Err(TrainError::config(
                "model.classes",
                format!("the model has {} action classes, {} names were given", model.classes, classes.len()),
            ));
        }
        generator.set_training(false);
        let prior = GpPrior::new(model.latent_channels, config.training.length_scale_rule())?;
        Ok(Model {
            config,
            model,
            skeleton,
            generator,
            inverse,
            sampler: GpSampler::new(prior),
            normalizer,
            edge_margin: DEFAULT_EDGE_MARGIN,
            skipped: Vec::new(),
            classes,
            class: None,
        })
    }

    /// Frames per latent step (16 for Table 1).
    pub fn factor(&self) -> usize {
        self.model.temporal_factor()
    }

    /// The normaliser.
    pub fn normalizer(&self) -> Normalizer {
        self.normalizer
    }

    /// The same model with `steps` latent steps of margin beyond each end of generated sequences (0
    /// turns the margin off; the default is [`DEFAULT_EDGE_MARGIN`]).
    pub fn with_edge_margin(mut self, steps: usize) -> Model {
        self.edge_margin = steps;
        self
    }

    /// Latent steps generated beyond each end of a sequence and cut off.
    pub fn edge_margin(&self) -> usize {
        self.edge_margin
    }

    /// The GP latent sampler.
    pub fn sampler(&self) -> &GpSampler {
        &self.sampler
    }

    /// Latent steps of overlap on each side of a window: more than the generator's temporal receptive
    /// radius, `(K_t - 1) / 2` frames per convolution at resolutions `T0, 2 T0, ..., T`, i.e. below
    /// `K_t - 1` latent steps, plus one for linear upsampling.
    pub fn halo(&self) -> usize {
        self.model.temporal_kernel + 1
    }

    /// `G(z)` for latents `(N, C0, T0)`, `(N, C, T, V)` in network units, computed in overlapping
    /// windows. A conditional model makes the class of [`Model::with_class`], or else the mean of its
    /// classes (uniform label weights); see [`Model::decode_labelled`].
    pub fn decode(&self, z: ArrayView3<'_, f32>) -> Array4<f32> {
        let weights = self.default_weights(z.shape()[0], z.shape()[2]);
        self.decode_labelled(z, weights.as_ref().map(|w| w.view()))
    }

    /// [`Model::decode`] with the label weights `(N, K, T0)` of every latent step of a conditional
    /// model (one-hot for one class; blended across a transition).
    pub fn decode_labelled(
        &self,
        z: ArrayView3<'_, f32>,
        weights: Option<ArrayView3<'_, f32>>,
    ) -> Array4<f32> {
        let (n, _, t0) = z.dim();
        let factor = self.factor();
        let halo = self.halo();
        if t0 <= WINDOW_CORE + 2 * halo {
            return self.decode_window(z, weights);
        }
        let channels = self.model.out_channels;
        let n_joints = self.skeleton.n_joints();
        let mut out = Array4::zeros((n, channels, t0 * factor, n_joints));
        let mut start = 0;
        while start < t0 {
            let end = (start + WINDOW_CORE).min(t0);
            let (lo, hi) = (start.saturating_sub(halo), (end + halo).min(t0));
            let window = self.decode_window(
                z.slice(s![.., .., lo..hi]),
                weights.as_ref().map(|w| w.slice(s![.., .., lo..hi])),
            );
            let core = window.slice(s![.., .., (start - lo) * factor..(end - lo) * factor, ..]);
            out.slice_mut(s![.., .., start * factor..end * factor, ..]).assign(&core);
            start = end;
        }
        out
    }

    /// `G(z)` for latents `(N, C0, T0)` in one pass, `(N, C, T, V)` in network units (a conditional
    /// model: the mean of its classes, as [`Model::decode`]).
    pub fn decode_whole(&self, z: ArrayView3<'_, f32>) -> Array4<f32> {
        let weights = self.default_weights(z.shape()[0], z.shape()[2]);
        self.decode_window(z, weights.as_ref().map(|w| w.view()))
    }

    /// The label weights `(n, K, t0)` that [`Model::decode`] gives a conditional model: one-hot for
    /// the class of [`Model::with_class`], else uniform (`None` for an unconditional model).
    fn default_weights(&self, n: usize, t0: usize) -> Option<Array3<f32>> {
        let k = self.classes.len();
        self.is_conditional().then(|| match self.class {
            Some(label) => Array3::from_shape_fn((n, k, t0), |(_, c, _)| if c == label { 1.0 } else { 0.0 }),
            None => Array3::from_elem((n, k, t0), 1.0 / k as f32),
        })
    }

    /// The same conditional model asked for the class `label` wherever no labels are given:
    /// [`Model::decode`], and so prediction, completion and interpolation (`None`: the mean of the
    /// classes). An unconditional model, or a label out of range, is an error.
    pub fn with_class(mut self, label: Option<usize>) -> Result<Model> {
        if let Some(label) = label {
            self.check_label(label)?;
        }
        self.class = label;
        Ok(self)
    }

    /// `G(z)` (or `G(z, y)` with label weights `(N, K, T0)`) for latents `(N, C0, T0)` in one pass.
    fn decode_window(&self, z: ArrayView3<'_, f32>, weights: Option<ArrayView3<'_, f32>>) -> Array4<f32> {
        let z = Tensor::from_array(z.to_owned().into_dyn());
        let x = no_grad(|| match weights {
            Some(w) => self.generator.forward_labelled(&z, &Tensor::from_array(w.to_owned().into_dyn())),
            None => self.generator.forward(&z),
        });
        x.to_array().into_dimensionality().expect("the generator returns (N, C, T, V)")
    }

    /// Whether the model generates a requested action ([`Model::classes`]).
    pub fn is_conditional(&self) -> bool {
        !self.classes.is_empty()
    }

    /// The action classes of a conditional model, by label (empty for an unconditional one).
    pub fn classes(&self) -> &[String] {
        &self.classes
    }

    /// `H(x)` for sequences `(N, C, T, V)` in network units (`T` a multiple of the factor): `(N, C0, T0)`.
    pub fn encode(&self, x: &Array4<f32>) -> Array3<f32> {
        let z = no_grad(|| self.inverse.forward(&Tensor::from_array(x.clone().into_dyn())));
        z.to_array().into_dimensionality().expect("the inverse mapping returns (N, C0, T0)")
    }

    /// Sequence `index` of a sampling run with `seed`: `(C, n_frames, V)` in data units. Any length
    /// works: the latent covers `ceil(n_frames / 16)` steps plus the edge margin on each side, and the
    /// output is the `n_frames` frames after the leading margin. A conditional model makes class
    /// `index mod K` throughout ([`Model::sample_class`] asks for one).
    pub fn sample_one(&self, seed: u64, index: u64, n_frames: usize) -> Result<Array3<f32>> {
        if self.is_conditional() {
            let label = (index % self.classes.len() as u64) as usize;
            return self.sample_class(seed, index, n_frames, label);
        }
        self.sample_weighted(seed, index, n_frames, None)
    }

    /// [`Model::sample_one`] of a conditional model asked for the class `label` at every step.
    pub fn sample_class(&self, seed: u64, index: u64, n_frames: usize, label: usize) -> Result<Array3<f32>> {
        let k = self.check_label(label)?;
        let t0 = n_frames.div_ceil(self.factor()).max(1);
        let mut weights = Array2::zeros((k, t0));
        weights.row_mut(label).fill(1.0);
        self.sample_weighted(seed, index, n_frames, Some(weights.view()))
    }

    /// Sequence `index` following `script` (its frames long) with transitions blended over
    /// `blend_steps` latent steps ([`Script::step_weights`]): `(C, frames, V)` in data units.
    pub fn sample_script(
        &self,
        seed: u64,
        index: u64,
        script: &Script,
        blend_steps: usize,
    ) -> Result<Array3<f32>> {
        let k = self.require_conditional()?;
        let weights = script.step_weights(k, self.factor(), blend_steps);
        self.sample_weighted(seed, index, script.frames(), Some(weights.view()))
    }

    /// The class count of a conditional model that has the class `label`.
    fn check_label(&self, label: usize) -> Result<usize> {
        let k = self.require_conditional()?;
        if label >= k {
            return Err(TrainError::BadData {
                op: "class",
                message: format!("label {label} is not below the {k} classes"),
            });
        }
        Ok(k)
    }

    /// The class count of a conditional model; an unconditional one is an error.
    fn require_conditional(&self) -> Result<usize> {
        if self.is_conditional() {
            Ok(self.classes.len())
        } else {
            Err(TrainError::config(
                "model.classes",
                "this run's model is unconditional: it takes no class or script (train one with model.classes)",
            ))
        }
    }

    /// One sequence from latent `index` of `seed`, with label weights `(K, ceil(n_frames / 16))`
    /// for a conditional model (extended over the edge margin by repeating the first and last step).
    fn sample_weighted(
        &self,
        seed: u64,
        index: u64,
        n_frames: usize,
        weights: Option<ArrayView2<'_, f32>>,
    ) -> Result<Array3<f32>> {
        let t0 = n_frames.div_ceil(self.factor()).max(1);
        let margin = self.edge_margin;
        let z = self.sampler.sample_f32_batch(1, t0 + 2 * margin, stream_seed(seed, index))?;
        let padded = weights.map(|w| {
            Array3::from_shape_fn((1, w.nrows(), t0 + 2 * margin), |(_, c, j)| {
                w[[c, j.saturating_sub(margin).min(w.ncols() - 1)]]
            })
        });
        let start = margin * self.factor();
        let mut x = self
            .decode_labelled(z.view(), padded.as_ref().map(|p| p.view()))
            .index_axis_move(Axis(0), 0)
            .slice_move(s![.., start..start + n_frames, ..]);
        self.normalizer.denormalize_in_place(&mut x);
        Ok(x)
    }

    /// Writes `n` sequences of `n_frames` frames from `seed` to a `.npy` file of shape
    /// `(n, C, n_frames, V)` (`float32`, data units), one sequence at a time.
    pub fn sample_to_npy(
        &self,
        path: &Path,
        n: usize,
        n_frames: usize,
        seed: u64,
        on_done: impl FnMut(usize),
    ) -> Result<()> {
        self.sample_requested_to_npy(path, n, n_frames, seed, &Request::Any, on_done)
    }

    /// Sequence `index` of `seed` showing `request`: `(C, T, V)` in data units, `T = n_frames`
    /// except for a script, which sets its own length.
    pub fn sample_requested(
        &self,
        seed: u64,
        index: u64,
        n_frames: usize,
        request: &Request,
    ) -> Result<Array3<f32>> {
        match request {
            Request::Any => self.sample_one(seed, index, n_frames),
            Request::Class(label) => self.sample_class(seed, index, n_frames, *label),
            Request::Script { script, blend_steps } => self.sample_script(seed, index, script, *blend_steps),
        }
    }

    /// [`Model::sample_to_npy`] showing `request` (a script sets the frame count itself).
    pub fn sample_requested_to_npy(
        &self,
        path: &Path,
        n: usize,
        n_frames: usize,
        seed: u64,
        request: &Request,
        on_done: impl FnMut(usize),
    ) -> Result<()> {
        self.sample_requested_to_npy_on(&SingleProcess, path, n, n_frames, seed, request, on_done)
    }

    /// [`Model::sample_requested_to_npy`] split over the ranks of `comm`, every rank calling it with
    /// the same arguments: rank `r` generates the sequences of its [`balanced_block`] of `0..n`
    /// (each sequence is a pure function of `seed` and its index, so the split changes no value),
    /// the ranks gather one sequence of each block per round, and rank 0 alone writes the file
    /// (atomically), its own block as it goes and the others' blocks after it, in rank order: the
    /// same bytes as one process writes. Rank 0 holds the other ranks' blocks until the end. A
    /// failure on any rank stops every rank before the next gather (the others return
    /// [`TrainError::Ranks`]); `on_done` receives the sequences done on all ranks, on rank 0 only.
    #[allow(clippy::too_many_arguments)]
    pub fn sample_requested_to_npy_on(
        &self,
        comm: &dyn Collective,
        path: &Path,
        n: usize,
        n_frames: usize,
        seed: u64,
        request: &Request,
        mut on_done: impl FnMut(usize),
    ) -> Result<()> {
        let n_frames = request.frames(n_frames);
        let (c, v) = (self.model.out_channels, self.skeleton.n_joints());
        let (rank, size) = (comm.rank(), comm.size());
        let created = (rank == 0).then(|| NpyWriter::create(path, &[n, c, n_frames, v])).transpose();
        let mut writer = agree(comm, created.map_err(TrainError::from))?;
        let blocks: Vec<Range<usize>> = (0..size).map(|r| balanced_block(n, size, r)).collect();
        let rounds = blocks.iter().map(Range::len).max().unwrap_or(0);
        let mut held: Vec<Vec<f32>> = vec![Vec::new(); size];
        let mut done = 0;
        // Rank 0's write error of one round joins the next round's agreement.
        let mut wrote: Result<()> = Ok(());
        for round in 0..rounds {
            let index = blocks[rank].start + round;
            let local = std::mem::replace(&mut wrote, Ok(())).and_then(|()| {
                if index < blocks[rank].end {
                    let x = self.sample_requested(seed, index as u64, n_frames, request)?;
                    Ok(x.iter().copied().collect())
                } else {
                    Ok(Vec::new())
                }
            });
            let local: Vec<f32> = agree(comm, local)?;
            let gathered = comm.all_gather_varied_f32(&local);
            let Some(writer) = writer.as_mut() else { continue };
            for (from, sequence) in gathered.into_iter().enumerate() {
                // Every sequence holds values; an empty buffer is a block that has run out.
                if sequence.is_empty() {
                    continue;
                }
                done += 1;
                if from == 0 {
                    wrote = wrote.and_then(|()| Ok(writer.extend(sequence)?));
                } else {
                    held[from].extend(sequence);
                }
            }
            on_done(done);
        }
        wrote?;
        let Some(mut writer) = writer else { return Ok(()) };
        for block in held {
            writer.extend(block)?;
        }
        Ok(writer.finish()?)
    }

    /// The class label each of `n` sequences of `request` shows (`None` for a script, whose label
    /// changes, and for an unconditional model).
    pub fn requested_labels(&self, n: usize, request: &Request) -> Option<Vec<usize>> {
        match request {
            _ if !self.is_conditional() => None,
            Request::Any => Some((0..n).map(|i| i % self.classes.len()).collect()),
            Request::Class(label) => Some(vec![*label; n]),
            Request::Script { .. } => None,
        }
    }

    fn check_sequence(&self, op: &'static str, x: ArrayView3<'_, f32>) -> Result<()> {
        let (c, _, v) = x.dim();
        if c != self.model.out_channels || v != self.skeleton.n_joints() {
            return Err(TrainError::BadData {
                op,
                message: format!(
                    "the sequence has shape {:?}; the model needs ({}, T, {})",
                    x.shape(),
                    self.model.out_channels,
                    self.skeleton.n_joints()
                ),
            });
        }
        if x.iter().any(|v| !v.is_finite()) {
            return Err(TrainError::BadData { op, message: "the sequence holds NaN or Inf".into() });
        }
        Ok(())
    }

    /// Conditional samples: `observed` latent steps `(step, z)` from `H`, `k` samples of `t0` steps.
    fn conditioned(
        &self,
        given: ArrayView3<'_, f32>,
        latent_ranges: &[Range<usize>],
        t0: usize,
        k: usize,
        seed: u64,
    ) -> Result<Conditioned> {
        let factor = self.factor();
        let (normalized, centre) = self
            .normalizer
            .normalize(given)
            .map_err(|e| TrainError::BadData { op: "Normalizer::normalize", message: e.to_string() })?;
        let mut steps = Vec::new();
        let mut columns: Vec<Vec<f64>> = Vec::new();
        for range in latent_ranges {
            let frames = normalized.slice(s![.., range.start * factor..range.end * factor, ..]).to_owned();
            let z = self.encode(&frames.insert_axis(Axis(0)));
            for (j, step) in range.clone().enumerate() {
                steps.push(step);
                columns.push(z.slice(s![0, .., j]).iter().map(|&v| f64::from(v)).collect());
            }
        }
        let c0 = self.model.latent_channels;
        let values = Array2::from_shape_fn((c0, steps.len()), |(c, j)| columns[j][c]);
        let observed_frames: Vec<usize> = steps.iter().flat_map(|&j| j * factor..(j + 1) * factor).collect();
        // The latent sequence extends `margin` steps beyond both ends; the observed steps shift with it.
        let margin = self.edge_margin;
        let shifted: Vec<usize> = steps.iter().map(|&j| j + margin).collect();
        let observations = Observations::new(shifted, values)?;
        let conditional = self.sampler.condition(t0 + 2 * margin, &observations)?;
        let latents = conditional.sample_batch(k, seed).mapv(|v| v as f32);
        let mut samples = Array4::zeros((k, self.model.out_channels, t0 * factor, self.skeleton.n_joints()));
        let start = margin * factor;
        for (i, z) in latents.outer_iter().enumerate() {
            let x = self.decode(z.insert_axis(Axis(0)));
            samples.slice_mut(s![i, .., .., ..]).assign(&x.slice(s![0, .., start..start + t0 * factor, ..]));
        }
        let mut total = 0.0;
        let mut count = 0usize;
        for sample in samples.outer_iter() {
            for &f in &observed_frames {
                for (a, b) in sample.slice(s![.., f, ..]).iter().zip(normalized.slice(s![.., f, ..]).iter()) {
                    total += f64::from((a - b).abs());
                    count += 1;
                }
            }
        }
        let observed_error_normalized = total / count.max(1) as f64;
        // Back to data units, relative to the given sequence's first-frame origin (zero for rotations).
        let root = centre.offsets.column(0).to_owned();
        self.normalizer.denormalize_in_place(&mut samples);
        for mut sample in samples.outer_iter_mut() {
            for (c, mut channel) in sample.outer_iter_mut().enumerate() {
                channel.mapv_inplace(|v| v + root[c]);
            }
        }
        Ok(Conditioned {
            samples,
            observed_frames,
            observed_error: observed_error_normalized * f64::from(self.normalizer.scale),
            observed_error_normalized,
        })
    }

    /// Probabilistic prediction (section 4): `k` continuations of the first frames of `given`
    /// (`(C, T_obs, V)` in data units; the first `16 floor(T_obs / 16)` frames are used), each
    /// `n_frames` long (rounded up to a multiple of 16).
    pub fn predict(
        &self,
        given: ArrayView3<'_, f32>,
        n_frames: usize,
        k: usize,
        seed: u64,
    ) -> Result<Conditioned> {
        self.check_sequence("predict", given)?;
        let factor = self.factor();
        let observed_steps = given.shape()[1] / factor;
        let t0 = n_frames.div_ceil(factor);
        if observed_steps == 0 || observed_steps >= t0 {
            return Err(TrainError::BadData {
                op: "predict",
                message: format!(
                    "needs at least {factor} observed frames and a total length beyond them; got {} observed and {n_frames} total",
                    given.shape()[1]
                ),
            });
        }
        let prefix = 0..observed_steps;
        self.conditioned(given, std::slice::from_ref(&prefix), t0, k, seed)
    }

    /// Completion (section 4): `k` sequences as long as `given` (`(C, T, V)`, data units, `T` a multiple
    /// of 16) that keep the frames of `observed` (disjoint frame ranges; each is shrunk to the latent
    /// steps it covers completely) and fill the rest.
    pub fn complete(
        &self,
        given: ArrayView3<'_, f32>,
        observed: &[Range<usize>],
        k: usize,
        seed: u64,
    ) -> Result<Conditioned> {
        self.check_sequence("complete", given)?;
        let factor = self.factor();
        let t = given.shape()[1];
        if t == 0 || !t.is_multiple_of(factor) {
            return Err(TrainError::BadData {
                op: "complete",
                message: format!("the sequence length {t} is not a multiple of {factor}"),
            });
        }
        let mut latent_ranges: Vec<Range<usize>> = Vec::new();
        for r in observed {
            if r.end > t || r.start >= r.end {
                return Err(TrainError::BadData {
                    op: "complete",
                    message: format!("observed range {r:?} is empty or outside 0..{t}"),
                });
            }
            let steps = r.start.div_ceil(factor)..r.end / factor;
            if steps.is_empty() {
                return Err(TrainError::BadData {
                    op: "complete",
                    message: format!(
                        "observed range {r:?} covers no whole block of {factor} frames aligned to multiples of {factor}"
                    ),
                });
            }
            if observed
                .iter()
                .take_while(|q| !std::ptr::eq(*q, r))
                .any(|q| q.start < r.end && r.start < q.end)
            {
                return Err(TrainError::BadData {
                    op: "complete",
                    message: format!("observed range {r:?} overlaps another"),
                });
            }
            latent_ranges.push(steps);
        }
        self.conditioned(given, &latent_ranges, t / factor, k, seed)
    }

    /// Latent interpolation: `H` encodes `a` and `b` (`(C, T, V)`, data units, same length, a multiple of
    /// 16), and `G` decodes `(1 - alpha) H(a) + alpha H(b)` for `n` values of `alpha` from 0 to 1:
    /// `(n, C, T, V)` in data units. No edge margin is used: there is no latent beyond the encoded
    /// sequences to extend them with.
    pub fn interpolate(
        &self,
        a: ArrayView3<'_, f32>,
        b: ArrayView3<'_, f32>,
        n: usize,
    ) -> Result<Array4<f32>> {
        self.check_sequence("interpolate", a)?;
        self.check_sequence("interpolate", b)?;
        let factor = self.factor();
        if a.dim() != b.dim() || !a.shape()[1].is_multiple_of(factor) || a.shape()[1] == 0 {
            return Err(TrainError::BadData {
                op: "interpolate",
                message: format!(
                    "needs two sequences of one length, a multiple of {factor}; got {:?} and {:?}",
                    a.shape(),
                    b.shape()
                ),
            });
        }
        let normalize = |x: ArrayView3<'_, f32>| {
            self.normalizer
                .normalize(x)
                .map(|(normalized, _)| normalized)
                .map_err(|e| TrainError::BadData { op: "Normalizer::normalize", message: e.to_string() })
        };
        let za = self.encode(&normalize(a)?.insert_axis(Axis(0)));
        let zb = self.encode(&normalize(b)?.insert_axis(Axis(0)));
        let (_, c, t, v) = (0, a.shape()[0], a.shape()[1], a.shape()[2]);
        let mut out = Array4::zeros((n, c, t, v));
        for i in 0..n {
            let alpha = if n == 1 { 0.0 } else { i as f32 / (n - 1) as f32 };
            let z = &za * (1.0 - alpha) + &zb * alpha;
            let x = self.decode(z.view());
            out.slice_mut(s![i, .., .., ..]).assign(&x.index_axis(Axis(0), 0));
        }
        self.normalizer.denormalize_in_place(&mut out);
        Ok(out)
    }
}

/// Writes an array as a `float32` `.npy` file, atomically (csgn-data's one `.npy` writer).
pub fn write_npy<D: ndarray::Dimension>(path: &Path, x: &ndarray::Array<f32, D>) -> Result<()> {
    Ok(csgn_data::npy::write_array(path, x)?)
}

/// Reads one sequence `(C, T, V)` from a `.npy` file of shape `(C, T, V)` or `(N, C, T, V)` (taking
/// sequence `index`).
pub fn read_sequence_npy(path: &Path, index: usize) -> Result<Array3<f32>> {
    let bad = |message: String| TrainError::BadData {
        op: "read_sequence_npy",
        message: format!("{}: {message}", path.display()),
    };
    let (shape, values) = csgn_data::npy::read_npy(path)
        .map_err(|e| TrainError::BadData { op: "read_sequence_npy", message: e.to_string() })?;
    let exact = "read_npy returns as many values as its shape holds";
    match shape[..] {
        [c, t, v] => Ok(Array3::from_shape_vec((c, t, v), values).expect(exact)),
        [n, c, t, v] => {
            if index >= n {
                return Err(bad(format!("sequence {index} asked for, the file holds {n}")));
            }
            let all = Array4::from_shape_vec((n, c, t, v), values).expect(exact);
            Ok(all.index_axis_move(Axis(0), index))
        }
        _ => Err(bad(format!("expected shape (C, T, V) or (N, C, T, V), found {shape:?}"))),
    }
}
