//! A trained baseline for generation, in data units.
//!
//! Seeds `(N, C, S, V)` are moved into network units by the run's normaliser, exactly as the training
//! clips were (for positions: each seed's root joint in its first frame to the origin, divided by the
//! run's scale), and the generated frames are moved back around the origin of the seed's last frame,
//! so the output continues the seed in its own frame of reference. The output holds only the
//! generated frames, not the seed.
//!
//! - ERD and acLSTM read the whole seed and then run in closed loop (each output is the next input),
//!   deterministic given the seed (`seed` is not used);
//! - HP-GAN reads the last `seed_len` seed frames, predicts `pred_len` frames, and chains windows: the
//!   last `seed_len` frames produced become the next input, with fresh noise drawn from `seed` and the
//!   sequence index;
//! - Two-Stage ignores the seed's values (only its count `N` matters) and draws its start latent and
//!   per-step noise from `seed` and the sequence index; it produces at most [`BaselineModel::fixed_length`]
//!   frames.

use std::path::Path;

use csgn_data::preprocess::Centre;
use csgn_nn::nn::Module;
use csgn_nn::{Tensor, no_grad};
use ndarray::{Array2, Array3, Array4, ArrayD, ArrayView4, Axis, IxDyn, s};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::baselines::config::{BaselineConfig, ModelSpec};
use crate::baselines::nets::Recurrent;
use crate::baselines::state::{self, Nets};
use crate::baselines::trainer::read_run_info;
use crate::baselines::{
    BaselineKind, concat_time, files as baseline_files, from_frames, stream_seed, to_frames,
};
use crate::data::{ClipPool, Normalizer, raw_clips};
use crate::error::{Result, TrainError};
use crate::run_folder::{load_newest_intact, read_normalizer};

/// Sequences generated together in one batch.
const CHUNK: usize = 64;

/// A trained baseline loaded from its run folder.
pub struct BaselineModel {
    config: BaselineConfig,
    nets: Nets,
    normalizer: Normalizer,
    channels: usize,
    joints: usize,
}

impl std::fmt::Debug for BaselineModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BaselineModel").field("kind", &self.kind()).finish_non_exhaustive()
    }
}

impl BaselineModel {
    /// Loads the newest checkpoint of the baseline run in `run_dir` that loads (corrupt newer ones
    /// are skipped); fails with [`TrainError::NoCheckpoint`] when the run has none.
    pub fn load(run_dir: &Path) -> Result<BaselineModel> {
        let mut model = None;
        let (loaded, _) = load_newest_intact(run_dir, |path| {
            model = Some(BaselineModel::load_checkpoint(run_dir, path)?);
            Ok(())
        })?;
        match (loaded, model) {
            (Some(_), Some(model)) => Ok(model),
            _ => Err(TrainError::NoCheckpoint { dir: run_dir.to_path_buf() }),
        }
    }

    /// Loads a given checkpoint of the baseline run in `run_dir`.
    pub fn load_checkpoint(run_dir: &Path, checkpoint: &Path) -> Result<BaselineModel> {
        let config = BaselineConfig::load(&run_dir.join(baseline_files::BASELINE_CONFIG))?;
        let info = read_run_info(run_dir)?;
        if info.model != config.kind() {
            return Err(TrainError::CheckpointMismatch {
                path: run_dir.to_path_buf(),
                message: format!("run.json says {} but baseline.toml says {}", info.model, config.kind()),
            });
        }
        let normalizer = read_normalizer(run_dir)?;
        let mut init_rng = ChaCha8Rng::seed_from_u64(stream_seed(config.run.seed, 0));
        let mut nets = Nets::build(&config, info.channels * info.joints, &mut init_rng);
        state::load(checkpoint, &mut nets)?;
        if let Nets::TwoStage { pose_g, .. } = &mut nets {
            pose_g.set_training(false);
        }
        Ok(BaselineModel { config, nets, normalizer, channels: info.channels, joints: info.joints })
    }

    /// Which baseline.
    pub fn kind(&self) -> BaselineKind {
        self.config.kind()
    }

    /// The run's configuration.
    pub fn config(&self) -> &BaselineConfig {
        &self.config
    }

    /// Seed frames the model expects (`training.seed_len`, 10 by default).
    pub fn seed_len(&self) -> usize {
        self.config.training.seed_len
    }

    /// The only length Two-Stage produces (its training window); `None` for the others, which
    /// generate any length.
    pub fn fixed_length(&self) -> Option<usize> {
        matches!(self.config.model, ModelSpec::TwoStage(_)).then_some(self.config.data.seq_len)
    }

    /// The normaliser of the run.
    pub fn normalizer(&self) -> Normalizer {
        self.normalizer
    }

    /// Channels and joints of the data `(C, V)`.
    pub fn data_shape(&self) -> (usize, usize) {
        (self.channels, self.joints)
    }

    /// Parameters per network.
    pub fn parameter_counts(&self) -> Vec<(&'static str, usize)> {
        self.nets.parameter_counts()
    }

    /// `n` seeds `(n, C, seed_len, V)` in data units: the first `seed_len` frames of training clips
    /// drawn uniformly (with replacement) with `seed` (the comparison protocol of docs/baselines.md).
    pub fn seed_clips(&self, n: usize, seed: u64) -> Result<Array4<f32>> {
        let seed_len = self.seed_len();
        let window = self.config.data.seq_len.max(seed_len);
        let pool = ClipPool::with_normalizer(raw_clips(&self.config.data.source, window)?, self.normalizer)?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut seeds = pool.sample_batch(n, &mut rng).slice_move(s![.., .., ..seed_len, ..]);
        self.normalizer.denormalize_in_place(&mut seeds);
        Ok(seeds)
    }

    /// Seeds from the training clips ([`BaselineModel::seed_clips`]) and `n_frames` generated after
    /// each ([`BaselineModel::generate`]): `(seeds, generated)`.
    pub fn sample(&self, n: usize, n_frames: usize, seed: u64) -> Result<(Array4<f32>, Array4<f32>)> {
        let seeds = self.seed_clips(n, seed)?;
        let generated = self.generate(seeds.view(), n_frames, seed)?;
        Ok((seeds, generated))
    }

    /// `n_frames` frames after each seed: seeds `(N, C, S, V)` and output `(N, C, n_frames, V)` in
    /// data units (see the module documentation for each model's rule). ERD and acLSTM take any
    /// `S >= 1`, HP-GAN needs `S >= seed_len`, Two-Stage any `S` and `n_frames <= fixed_length()`.
    pub fn generate(&self, seeds: ArrayView4<'_, f32>, n_frames: usize, seed: u64) -> Result<Array4<f32>> {
        let (n, c, s_len, v) = seeds.dim();
        let bad = |message: String| Err(TrainError::BadData { op: "BaselineModel::generate", message });
        if c != self.channels || v != self.joints {
            return bad(format!(
                "seeds have {c} channels and {v} joints; the model was trained on {} and {}",
                self.channels, self.joints
            ));
        }
        if let Some(fixed) = self.fixed_length() {
            if n_frames > fixed {
                return bad(format!(
                    "Two-Stage generates at most its fixed length {fixed} frames, asked {n_frames}"
                ));
            }
        } else {
            let needed = if self.kind() == BaselineKind::HpGan { self.seed_len() } else { 1 };
            if s_len < needed {
                return bad(format!("{} needs at least {needed} seed frames, got {s_len}", self.kind()));
            }
        }
        if seeds.iter().any(|x| !x.is_finite()) {
            return bad("the seeds hold NaN or Inf".into());
        }
        let mut out = Array4::zeros((n, c, n_frames, v));
        for start in (0..n).step_by(CHUNK) {
            let end = (start + CHUNK).min(n);
            let mut normalized = Array4::zeros((end - start, c, s_len, v));
            let mut centres = Vec::with_capacity(end - start);
            for (i, clip) in seeds.slice(s![start..end, .., .., ..]).outer_iter().enumerate() {
                let (clip_norm, centre) = self.normalizer.normalize(clip).map_err(|e| {
                    TrainError::BadData { op: "BaselineModel::generate", message: e.to_string() }
                })?;
                normalized.slice_mut(s![i, .., .., ..]).assign(&clip_norm);
                // The generated frames continue in the origin of the seed's last frame.
                let last = centre.offsets.column(s_len - 1).to_owned();
                centres.push(Centre { offsets: Array2::from_shape_fn((c, n_frames), |(ci, _)| last[ci]) });
            }
            let frames = to_frames(normalized.view());
            let generated = no_grad(|| self.generate_frames(&frames, n_frames, seed, start as u64));
            let mut clips = from_frames(generated, c, v);
            for (mut clip, centre) in clips.outer_iter_mut().zip(&centres) {
                let back = self.normalizer.denormalize(clip.view(), centre).map_err(|e| {
                    TrainError::BadData { op: "BaselineModel::generate", message: e.to_string() }
                })?;
                clip.assign(&back);
            }
            out.slice_mut(s![start..end, .., .., ..]).assign(&clips);
        }
        Ok(out)
    }

    /// Generation in network units on frames `(B, S, D)`; sequence `i` of the batch is sequence
    /// `first + i` of the request (for its noise stream).
    fn generate_frames(&self, seeds: &Array3<f32>, n_frames: usize, seed: u64, first: u64) -> Array3<f32> {
        let (b, s_len, d) = seeds.dim();
        let mut rngs: Vec<ChaCha8Rng> =
            (0..b as u64).map(|i| ChaCha8Rng::seed_from_u64(stream_seed(seed, first + i))).collect();
        match (&self.nets, &self.config.model) {
            (Nets::Erd { net, .. }, _) => closed_loop(net, seeds, n_frames),
            (Nets::AcLstm { net, .. }, _) => closed_loop(net, seeds, n_frames),
            (Nets::HpGan { g, .. }, ModelSpec::HpGan(spec)) => {
                let seed_len = self.seed_len();
                let mut produced: Vec<Array3<f32>> = Vec::new();
                let mut total = 0;
                let mut input = seeds.slice(s![.., s_len - seed_len.., ..]).to_owned();
                while total < n_frames {
                    let z = per_sequence(&mut rngs, spec.noise_dim, |rng| {
                        ((rng.random::<f64>() * 2.0 - 1.0) * spec.noise_range) as f32
                    });
                    let window = g.forward(&Tensor::from_array(input.clone().into_dyn()), &z, spec.pred_len);
                    let window: Array3<f32> = window.to_array().into_dimensionality().expect("(B, P, D)");
                    let history = concat_time(&[input, window.clone()]);
                    let h_len = history.shape()[1];
                    input = history.slice(s![.., h_len - seed_len.., ..]).to_owned();
                    total += window.shape()[1];
                    produced.push(window);
                }
                concat_time(&produced).slice_move(s![.., ..n_frames, ..])
            }
            (Nets::TwoStage { pose_g, seq_g, .. }, ModelSpec::TwoStage(spec)) => {
                let t = self.config.data.seq_len;
                let z0 = per_sequence(&mut rngs, spec.pose_noise_dim, |rng| {
                    (rng.random::<f64>() * 2.0 - 1.0) as f32
                });
                let noise = per_sequence(&mut rngs, (t - 1) * spec.seq_noise_dim, |rng| {
                    let z: f64 = StandardNormal.sample(rng);
                    z as f32
                })
                .reshape(&[b, t - 1, spec.seq_noise_dim]);
                let x = seq_g.forward(pose_g, &z0, &noise);
                let x: Array3<f32> = x.to_array().into_dimensionality().expect("(B, T, D)");
                let _ = d;
                x.slice_move(s![.., ..n_frames, ..])
            }
            _ => unreachable!("the networks match the model configuration"),
        }
    }
}

/// A `(B, width)` tensor whose row `i` is drawn from `rngs[i]`.
fn per_sequence(
    rngs: &mut [ChaCha8Rng],
    width: usize,
    mut draw: impl FnMut(&mut ChaCha8Rng) -> f32,
) -> Tensor<f32> {
    let b = rngs.len();
    let mut values = Vec::with_capacity(b * width);
    for rng in rngs.iter_mut() {
        for _ in 0..width {
            values.push(draw(rng));
        }
    }
    Tensor::from_array(ArrayD::from_shape_vec(IxDyn(&[b, width]), values).expect("shape"))
}

/// Reads every seed frame, then feeds each prediction back for `n_frames` frames.
fn closed_loop<R: Recurrent>(net: &R, seeds: &Array3<f32>, n_frames: usize) -> Array3<f32> {
    let (b, s_len, d) = seeds.dim();
    let mut state = net.zero_state(b);
    let mut y = None;
    for t in 0..s_len {
        let x = Tensor::from_array(seeds.index_axis(Axis(1), t).to_owned().into_dyn());
        y = Some(net.step(&x, &mut state));
    }
    let mut out = Array3::zeros((b, n_frames, d));
    let mut y = y.expect("at least one seed frame");
    for t in 0..n_frames {
        out.index_axis_mut(Axis(1), t)
            .assign(&y.to_array().into_dimensionality::<ndarray::Ix2>().expect("(B, D)"));
        if t + 1 < n_frames {
            y = net.step(&y, &mut state);
        }
    }
    out
}
