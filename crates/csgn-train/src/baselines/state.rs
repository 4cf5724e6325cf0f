//! The networks and optimizers of each baseline, and their checkpoints, written and read by
//! [`crate::checkpoint`] (`<net>.param.<name>`, `<net>.buffer.<name>`, `<net>.optim.<name>`, `step`,
//! `rng.seed`, `rng.stream`, `rng.word_pos`; one `.npz` written atomically) with optimizers that may be
//! Adam or momentum SGD ([`AnyOptimizer`]).

use std::path::Path;

use csgn_nn::Tensor;
use csgn_nn::io::{NpzArray, NpzBundle, NpzError};
use csgn_nn::nn::Module;
use csgn_nn::optim::{Adam, AdamConfig, Optimizer, Sgd, SgdConfig};
use rand_chacha::ChaCha8Rng;

use crate::baselines::config::{BaselineConfig, ModelSpec};
use crate::baselines::nets::{
    AcLstm, Erd, HpGanCritic, HpGanGenerator, PoseCritic, PoseGenerator, SequenceCritic, ShiftGenerator,
};
use crate::checkpoint::{self, NetState};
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
}

impl Optimizer<f32> for AnyOptimizer {
    fn step(&mut self, grads: &[Tensor<f32>]) {
        self.inner_mut().step(grads);
    }

    fn lr(&self) -> f64 {
        self.inner().lr()
    }

    fn set_lr(&mut self, lr: f64) {
        self.inner_mut().set_lr(lr);
    }

    fn state(&self) -> Vec<(String, NpzArray)> {
        self.inner().state()
    }

    fn load_state(&mut self, bundle: &mut NpzBundle, prefix: &str) -> Result<(), NpzError> {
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

/// Writes a checkpoint of `nets`, the training generator and the step, atomically, in the format of
/// [`crate::checkpoint`].
pub fn save(path: &Path, nets: &Nets, rng: &ChaCha8Rng, step: u64) -> Result<()> {
    let parts = nets.parts();
    let states: Vec<NetState<'_>> =
        parts.iter().map(|&(prefix, module, optimizer)| NetState { prefix, module, optimizer }).collect();
    checkpoint::save(path, &states, rng, step)
}

/// Reads a checkpoint into `nets`; returns the step and the training generator. Every array is
/// checked (present, shape, dtype, finite, nothing extra) before anything changes
/// ([`crate::checkpoint::load`]).
pub fn load(path: &Path, nets: &mut Nets) -> Result<(u64, ChaCha8Rng)> {
    let restored = checkpoint::load(path, &mut nets.parts_mut())?;
    Ok((restored.step, restored.rng))
}
