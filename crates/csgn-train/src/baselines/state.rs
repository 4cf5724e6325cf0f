//! The networks and optimizers of each baseline, and their checkpoints: the file format of
//! [`crate::checkpoint`] (`<net>.param.<name>`, `<net>.buffer.<name>`, `<net>.optim.<name>`, `step`,
//! `rng.seed`, `rng.stream`, `rng.word_pos`; one `.npz` written atomically) with optimizers that may be
//! Adam or momentum SGD.

use std::path::Path;

use csgn_nn::Tensor;
use csgn_nn::io::{NpzArray, NpzBundle, NpzError};
use csgn_nn::nn::Module;
use csgn_nn::optim::{Adam, AdamConfig, Optimizer, Sgd, SgdConfig};
use ndarray::{ArrayD, IxDyn};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::baselines::config::{BaselineConfig, ModelSpec};
use crate::baselines::nets::{
    AcLstm, Erd, HpGanCritic, HpGanGenerator, PoseCritic, PoseGenerator, SequenceCritic, ShiftGenerator,
};
use crate::error::Result;

/// Adam or SGD, with a clone for staged checkpoint loads.
#[derive(Debug, Clone)]
pub enum AnyOptimizer {
    /// Adam.
    Adam(Adam<f32>),
    /// SGD (with momentum).
    Sgd(Sgd<f32>),
}

impl AnyOptimizer {
    fn inner(&self) -> &dyn Optimizer<f32> {
        match self {
            AnyOptimizer::Adam(o) => o,
            AnyOptimizer::Sgd(o) => o,
        }
    }

    fn inner_mut(&mut self) -> &mut dyn Optimizer<f32> {
        match self {
            AnyOptimizer::Adam(o) => o,
            AnyOptimizer::Sgd(o) => o,
        }
    }

    /// One update from gradients in parameter order.
    pub fn step(&mut self, grads: &[Tensor<f32>]) {
        self.inner_mut().step(grads);
    }

    /// Sets the learning rate.
    pub fn set_lr(&mut self, lr: f64) {
        self.inner_mut().set_lr(lr);
    }

    /// The state arrays.
    pub fn state(&self) -> Vec<(String, NpzArray)> {
        self.inner().state()
    }

    /// Restores the state arrays named `prefix` + name.
    pub fn load_state(&mut self, bundle: &mut NpzBundle, prefix: &str) -> Result<(), NpzError> {
        self.inner_mut().load_state(bundle, prefix)
    }
}

fn adam(module: &dyn Module<f32>, lr: f64, betas: (f64, f64), weight_decay: f64) -> AnyOptimizer {
    AnyOptimizer::Adam(Adam::new(
        module.parameters(),
        AdamConfig { lr, betas, weight_decay, ..AdamConfig::default() },
    ))
}

/// The networks and optimizers of one baseline.
// One value per trainer or model, never in a collection: boxing the larger variants would buy nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum Nets {
    /// ERD and its momentum SGD.
    Erd {
        /// The network.
        net: Erd,
        /// SGD with momentum.
        opt: AnyOptimizer,
    },
    /// acLSTM and its Adam.
    AcLstm {
        /// The network.
        net: AcLstm,
        /// Adam.
        opt: AnyOptimizer,
    },
    /// HP-GAN's generator and critic.
    HpGan {
        /// Generator.
        g: HpGanGenerator,
        /// Critic.
        d: HpGanCritic,
        /// Generator optimizer.
        opt_g: AnyOptimizer,
        /// Critic optimizer (with weight decay).
        opt_d: AnyOptimizer,
    },
    /// Two-Stage's pose GAN and sequence GAN.
    TwoStage {
        /// Pose generator (frozen in the sequence stage).
        pose_g: PoseGenerator,
        /// Pose critic.
        pose_d: PoseCritic,
        /// Latent-shift sequence generator.
        seq_g: ShiftGenerator,
        /// Sequence critic.
        seq_d: SequenceCritic,
        /// Optimizer of the pose generator.
        opt_pose_g: AnyOptimizer,
        /// Optimizer of the pose critic.
        opt_pose_d: AnyOptimizer,
        /// Optimizer of the sequence generator.
        opt_seq_g: AnyOptimizer,
        /// Optimizer of the sequence critic.
        opt_seq_d: AnyOptimizer,
    },
}

impl Nets {
    /// The networks of `config` for frames of `dim` values, initialised from `rng`.
    pub fn build(config: &BaselineConfig, dim: usize, rng: &mut ChaCha8Rng) -> Nets {
        match &config.model {
            ModelSpec::Erd(spec) => {
                let net = Erd::new(spec, dim, rng);
                let opt = AnyOptimizer::Sgd(Sgd::new(
                    net.parameters(),
                    SgdConfig { lr: spec.lr, momentum: spec.momentum, ..SgdConfig::default() },
                ));
                Nets::Erd { net, opt }
            }
            ModelSpec::AcLstm(spec) => {
                let net = AcLstm::new(spec, dim, rng);
                let opt = adam(&net, spec.lr, spec.betas, 0.0);
                Nets::AcLstm { net, opt }
            }
            ModelSpec::HpGan(spec) => {
                let g = HpGanGenerator::new(spec, dim, rng);
                let d = HpGanCritic::new(spec, dim, config.data.seq_len, rng);
                let opt_g = adam(&g, spec.lr_generator, spec.betas, 0.0);
                let opt_d = adam(&d, spec.lr_critic, spec.betas, spec.critic_weight_decay);
                Nets::HpGan { g, d, opt_g, opt_d }
            }
            ModelSpec::TwoStage(spec) => {
                let pose_g = PoseGenerator::new(spec, dim, rng);
                let pose_d = PoseCritic::new(spec, dim, rng);
                let seq_g = ShiftGenerator::new(spec, rng);
                let seq_d = SequenceCritic::new(spec, dim, rng);
                let opt = |m: &dyn Module<f32>| adam(m, spec.lr, spec.betas, 0.0);
                Nets::TwoStage {
                    opt_pose_g: opt(&pose_g),
                    opt_pose_d: opt(&pose_d),
                    opt_seq_g: opt(&seq_g),
                    opt_seq_d: opt(&seq_d),
                    pose_g,
                    pose_d,
                    seq_g,
                    seq_d,
                }
            }
        }
    }

    /// Every network with its checkpoint prefix and optimizer.
    pub fn parts(&self) -> Vec<(&'static str, &dyn Module<f32>, &AnyOptimizer)> {
        match self {
            Nets::Erd { net, opt } => vec![("net", net as &dyn Module<f32>, opt)],
            Nets::AcLstm { net, opt } => vec![("net", net as &dyn Module<f32>, opt)],
            Nets::HpGan { g, d, opt_g, opt_d } => vec![("g", g, opt_g), ("d", d, opt_d)],
            Nets::TwoStage { pose_g, pose_d, seq_g, seq_d, opt_pose_g, opt_pose_d, opt_seq_g, opt_seq_d } => {
                vec![
                    ("pose_g", pose_g, opt_pose_g),
                    ("pose_d", pose_d, opt_pose_d),
                    ("seq_g", seq_g, opt_seq_g),
                    ("seq_d", seq_d, opt_seq_d),
                ]
            }
        }
    }

    /// Every network with its checkpoint prefix and a mutable optimizer.
    pub fn parts_mut(&mut self) -> Vec<(&'static str, &dyn Module<f32>, &mut AnyOptimizer)> {
        match self {
            Nets::Erd { net, opt } => vec![("net", net as &dyn Module<f32>, opt)],
            Nets::AcLstm { net, opt } => vec![("net", net as &dyn Module<f32>, opt)],
            Nets::HpGan { g, d, opt_g, opt_d } => vec![("g", g, opt_g), ("d", d, opt_d)],
            Nets::TwoStage { pose_g, pose_d, seq_g, seq_d, opt_pose_g, opt_pose_d, opt_seq_g, opt_seq_d } => {
                vec![
                    ("pose_g", pose_g, opt_pose_g),
                    ("pose_d", pose_d, opt_pose_d),
                    ("seq_g", seq_g, opt_seq_g),
                    ("seq_d", seq_d, opt_seq_d),
                ]
            }
        }
    }

    /// Parameter counts per network (prefix, count).
    pub fn parameter_counts(&self) -> Vec<(&'static str, usize)> {
        self.parts().into_iter().map(|(name, m, _)| (name, m.num_parameters())).collect()
    }
}

fn words(values: &[u64]) -> NpzArray {
    NpzArray::I64(
        ArrayD::from_shape_vec(IxDyn(&[values.len()]), values.iter().map(|&w| w as i64).collect())
            .expect("1-D"),
    )
}

/// Writes a checkpoint of `nets`, the training generator and the step, atomically.
pub fn save(path: &Path, nets: &Nets, rng: &ChaCha8Rng, step: u64) -> Result<()> {
    let mut bundle = NpzBundle::new();
    for (prefix, module, optimizer) in nets.parts() {
        for (name, p) in module.parameters() {
            bundle.insert(format!("{prefix}.param.{name}"), p.tensor().to_array())?;
        }
        for (name, b) in module.buffers() {
            bundle.insert(format!("{prefix}.buffer.{name}"), b.get())?;
        }
        for (name, array) in optimizer.state() {
            bundle.insert(format!("{prefix}.optim.{name}"), array)?;
        }
    }
    bundle.insert("step", words(&[step]))?;
    let seed = rng.get_seed();
    let seed_words: Vec<u64> =
        seed.chunks_exact(8).map(|c| u64::from_le_bytes(c.try_into().expect("8 bytes"))).collect();
    bundle.insert("rng.seed", words(&seed_words))?;
    bundle.insert("rng.stream", words(&[rng.get_stream()]))?;
    let pos = rng.get_word_pos();
    bundle.insert("rng.word_pos", words(&[(pos >> 64) as u64, pos as u64]))?;
    bundle.save(path)?;
    Ok(())
}

/// Reads a checkpoint into `nets`; returns the step and the training generator. Every array is
/// checked (present, shape, dtype, finite, nothing extra) before anything changes.
pub fn load(path: &Path, nets: &mut Nets) -> Result<(u64, ChaCha8Rng)> {
    let mut bundle = NpzBundle::load(path)?;
    let mut parts = nets.parts_mut();
    let mut staged_params = Vec::new();
    let mut staged_buffers = Vec::new();
    for (prefix, module, _) in parts.iter() {
        for (name, p) in module.parameters() {
            let value = bundle.take_finite::<f32>(&format!("{prefix}.param.{name}"), &p.shape())?;
            staged_params.push((p, value));
        }
        for (name, b) in module.buffers() {
            let value = bundle.take_finite::<f32>(&format!("{prefix}.buffer.{name}"), &b.shape())?;
            staged_buffers.push((b, value));
        }
    }
    let mut staged_optims = Vec::new();
    for (prefix, _, optimizer) in parts.iter() {
        let mut clone = (**optimizer).clone();
        clone.load_state(&mut bundle, &format!("{prefix}.optim."))?;
        staged_optims.push(clone);
    }
    let step = bundle.take::<i64>("step", &[1])?[[0]].max(0) as u64;
    let seed_words = bundle.take::<i64>("rng.seed", &[4])?;
    let stream = bundle.take::<i64>("rng.stream", &[1])?[[0]] as u64;
    let pos = bundle.take::<i64>("rng.word_pos", &[2])?;
    bundle.finish()?;
    let mut seed = [0u8; 32];
    for (chunk, &w) in seed.chunks_exact_mut(8).zip(seed_words.iter()) {
        chunk.copy_from_slice(&(w as u64).to_le_bytes());
    }
    let mut rng = ChaCha8Rng::from_seed(seed);
    rng.set_stream(stream);
    rng.set_word_pos((u128::from(pos[[0]] as u64) << 64) | u128::from(pos[[1]] as u64));
    for (p, value) in staged_params {
        p.set(value);
    }
    for (b, value) in staged_buffers {
        b.set(value);
    }
    for ((_, _, optimizer), staged) in parts.iter_mut().zip(staged_optims) {
        **optimizer = staged;
    }
    Ok((step, rng))
}
