//! The networks of the four baselines, on frames flattened to `D = C V` values (channel-major: value
//! `c V + v` is channel `c` of joint `v`). Sequences are `(B, T, D)` tensors.

use csgn_nn::Tensor;
use csgn_nn::nn::{BatchNorm, GruCell, Init, Linear, LstmCell, Module, Parameter, prefixed};
use rand::Rng;

use crate::baselines::config::{AcLstmSpec, ErdSpec, HpGanSpec, TwoStageSpec};

/// The recurrent state of a stack of LSTM layers: `(h, c)` per layer, each `(B, units)`.
pub type LstmState = Vec<(Tensor<f32>, Tensor<f32>)>;

/// A stack of fully connected layers with ReLU after every layer but the last (and after the last too
/// when `final_relu`).
#[derive(Debug, Clone)]
pub struct Mlp {
    layers: Vec<Linear<f32>>,
    final_relu: bool,
}

impl Mlp {
    /// Layers `widths[0] -> widths[1] -> ...`.
    pub fn new<R: Rng + ?Sized>(widths: &[usize], final_relu: bool, rng: &mut R) -> Mlp {
        let layers = widths.windows(2).map(|w| Linear::new(w[0], w[1], true, rng)).collect();
        Mlp { layers, final_relu }
    }

    /// Applies the stack to `(..., widths[0])`.
    pub fn forward(&self, x: &Tensor<f32>) -> Tensor<f32> {
        let mut y = x.clone();
        let last = self.layers.len() - 1;
        for (i, layer) in self.layers.iter().enumerate() {
            y = layer.forward(&y);
            if i < last || self.final_relu {
                y = y.relu();
            }
        }
        y
    }
}

impl Module<f32> for Mlp {
    fn parameters(&self) -> Vec<(String, Parameter<f32>)> {
        self.layers
            .iter()
            .enumerate()
            .flat_map(|(i, l)| prefixed(&format!("fc{i}"), l.parameters()))
            .collect()
    }
}

/// Frame `t` of a `(B, T, D)` sequence as `(B, D)`.
pub fn frame(x: &Tensor<f32>, t: usize) -> Tensor<f32> {
    x.slice(1, t, t + 1, 1).squeeze(1)
}

fn zero_lstm_state(batch: usize, units: usize, layers: usize) -> LstmState {
    (0..layers).map(|_| (Tensor::zeros(&[batch, units]), Tensor::zeros(&[batch, units]))).collect()
}

/// Detaches a recurrent state from the graph (truncated backpropagation through time).
pub fn detach_state(state: &mut LstmState) {
    for (h, c) in state.iter_mut() {
        *h = h.detach();
        *c = c.detach();
    }
}

/// A next-frame predictor with an LSTM state: ERD and acLSTM.
pub trait Recurrent {
    /// The zero state for `batch` sequences.
    fn zero_state(&self, batch: usize) -> LstmState;
    /// Reads frame `x` `(B, D)`, updates the state and returns the predicted next frame `(B, D)`.
    fn step(&self, x: &Tensor<f32>, state: &mut LstmState) -> Tensor<f32>;
}

/// ERD: encoder (FC + ReLU, FC), two LSTM layers (the second reads the first's output and the encoder
/// output), decoder on both LSTM outputs (FC + ReLU, FC + ReLU, FC).
#[derive(Debug, Clone)]
pub struct Erd {
    encoder: Mlp,
    lstm1: LstmCell<f32>,
    lstm2: LstmCell<f32>,
    decoder: Mlp,
    units: usize,
}

impl Erd {
    /// ERD for `dim`-valued frames; LSTM weights uniform in `+-spec.lstm_init`, zero LSTM biases.
    pub fn new<R: Rng + ?Sized>(spec: &ErdSpec, dim: usize, rng: &mut R) -> Erd {
        let encoder = Mlp::new(&[dim, spec.encoder[0], spec.encoder[1]], false, rng);
        let e = spec.encoder[1];
        let u = spec.lstm_units;
        let lstm1 = LstmCell::new(e, u, rng);
        let lstm2 = LstmCell::new(u + e, u, rng);
        let decoder = Mlp::new(&[2 * u, spec.decoder[0], spec.decoder[1], dim], false, rng);
        let init = Init::Uniform { low: -spec.lstm_init, high: spec.lstm_init };
        for cell in [&lstm1, &lstm2] {
            for (name, p) in cell.parameters() {
                if name.starts_with("weight") {
                    p.set(init.sample(&p.shape(), rng));
                } else {
                    p.set(ndarray::ArrayD::zeros(p.shape()));
                }
            }
        }
        Erd { encoder, lstm1, lstm2, decoder, units: u }
    }
}

impl Recurrent for Erd {
    fn zero_state(&self, batch: usize) -> LstmState {
        zero_lstm_state(batch, self.units, 2)
    }

    fn step(&self, x: &Tensor<f32>, state: &mut LstmState) -> Tensor<f32> {
        let e = self.encoder.forward(x);
        let (h1, c1) = self.lstm1.forward(&e, (&state[0].0, &state[0].1));
        let (h2, c2) = self.lstm2.forward(&Tensor::concat(&[h1.clone(), e], 1), (&state[1].0, &state[1].1));
        let y = self.decoder.forward(&Tensor::concat(&[h1.clone(), h2.clone()], 1));
        state[0] = (h1, c1);
        state[1] = (h2, c2);
        y
    }
}

impl Module<f32> for Erd {
    fn parameters(&self) -> Vec<(String, Parameter<f32>)> {
        let mut out = prefixed("encoder", self.encoder.parameters());
        out.extend(prefixed("lstm1", self.lstm1.parameters()));
        out.extend(prefixed("lstm2", self.lstm2.parameters()));
        out.extend(prefixed("decoder", self.decoder.parameters()));
        out
    }
}

/// acLSTM: stacked LSTM layers, then a linear layer to the frame (no output activation).
#[derive(Debug, Clone)]
pub struct AcLstm {
    layers: Vec<LstmCell<f32>>,
    out: Linear<f32>,
    units: usize,
}

impl AcLstm {
    /// acLSTM for `dim`-valued frames.
    pub fn new<R: Rng + ?Sized>(spec: &AcLstmSpec, dim: usize, rng: &mut R) -> AcLstm {
        let u = spec.lstm_units;
        let layers = (0..spec.layers).map(|i| LstmCell::new(if i == 0 { dim } else { u }, u, rng)).collect();
        AcLstm { layers, out: Linear::new(u, dim, true, rng), units: u }
    }
}

impl Recurrent for AcLstm {
    fn zero_state(&self, batch: usize) -> LstmState {
        zero_lstm_state(batch, self.units, self.layers.len())
    }

    fn step(&self, x: &Tensor<f32>, state: &mut LstmState) -> Tensor<f32> {
        let mut input = x.clone();
        for (layer, s) in self.layers.iter().zip(state.iter_mut()) {
            let (h, c) = layer.forward(&input, (&s.0, &s.1));
            input = h.clone();
            *s = (h, c);
        }
        self.out.forward(&input)
    }
}

impl Module<f32> for AcLstm {
    fn parameters(&self) -> Vec<(String, Parameter<f32>)> {
        let mut out: Vec<_> = self
            .layers
            .iter()
            .enumerate()
            .flat_map(|(i, l)| prefixed(&format!("lstm{i}"), l.parameters()))
            .collect();
        out.extend(prefixed("out", self.out.parameters()));
        out
    }
}

/// HP-GAN's generator: per-frame embedding, GRU encoder, noise projection added to each encoder
/// layer's final state, GRU decoder fed with its own top output through the feedback projection, and
/// a linear output.
#[derive(Debug, Clone)]
pub struct HpGanGenerator {
    embed: Linear<f32>,
    encoder: Vec<GruCell<f32>>,
    decoder: Vec<GruCell<f32>>,
    noise_proj: Linear<f32>,
    feedback: Linear<f32>,
    out: Linear<f32>,
    units: usize,
}

impl HpGanGenerator {
    /// The generator for `dim`-valued frames.
    pub fn new<R: Rng + ?Sized>(spec: &HpGanSpec, dim: usize, rng: &mut R) -> HpGanGenerator {
        let (e, u) = (spec.embedding, spec.gru_units);
        let stack = |rng: &mut R| -> Vec<GruCell<f32>> {
            (0..spec.gru_layers).map(|i| GruCell::new(if i == 0 { e } else { u }, u, rng)).collect()
        };
        let embed = Linear::new(dim, e, true, rng);
        let encoder = stack(rng);
        let decoder = stack(rng);
        HpGanGenerator {
            embed,
            encoder,
            decoder,
            noise_proj: Linear::new(spec.noise_dim, u, true, rng),
            feedback: Linear::new(u, e, true, rng),
            out: Linear::new(u, dim, true, rng),
            units: u,
        }
    }

    /// Predicts `pred_len` frames `(B, P, D)` after `inputs` `(B, S, D)` with noise `z` `(B, Z)`.
    pub fn forward(&self, inputs: &Tensor<f32>, z: &Tensor<f32>, pred_len: usize) -> Tensor<f32> {
        let batch = inputs.shape()[0];
        let mut states: Vec<Tensor<f32>> =
            self.encoder.iter().map(|_| Tensor::zeros(&[batch, self.units])).collect();
        let embedded = self.embed.forward(inputs);
        for t in 0..inputs.shape()[1] {
            let mut x = frame(&embedded, t);
            for (cell, h) in self.encoder.iter().zip(states.iter_mut()) {
                *h = cell.forward(&x, h);
                x = h.clone();
            }
        }
        let pz = self.noise_proj.forward(z);
        let mut states: Vec<Tensor<f32>> = states.iter().map(|h| h.add(&pz)).collect();
        let mut x = self.feedback.forward(&states[states.len() - 1]);
        let mut outputs = Vec::with_capacity(pred_len);
        for _ in 0..pred_len {
            for (cell, h) in self.decoder.iter().zip(states.iter_mut()) {
                *h = cell.forward(&x, h);
                x = h.clone();
            }
            let top = &states[states.len() - 1];
            outputs.push(self.out.forward(top));
            x = self.feedback.forward(top);
        }
        Tensor::stack(&outputs, 1)
    }
}

impl Module<f32> for HpGanGenerator {
    fn parameters(&self) -> Vec<(String, Parameter<f32>)> {
        let mut out = prefixed("embed", self.embed.parameters());
        for (i, cell) in self.encoder.iter().enumerate() {
            out.extend(prefixed(&format!("encoder{i}"), cell.parameters()));
        }
        for (i, cell) in self.decoder.iter().enumerate() {
            out.extend(prefixed(&format!("decoder{i}"), cell.parameters()));
        }
        out.extend(prefixed("noise_proj", self.noise_proj.parameters()));
        out.extend(prefixed("feedback", self.feedback.parameters()));
        out.extend(prefixed("out", self.out.parameters()));
        out
    }
}

/// HP-GAN's critic: per-frame linear embedding, flatten, FC + ReLU layers, FC 1.
#[derive(Debug, Clone)]
pub struct HpGanCritic {
    embed: Linear<f32>,
    mlp: Mlp,
}

impl HpGanCritic {
    /// The critic of `seq_len` frames of `dim` values.
    pub fn new<R: Rng + ?Sized>(spec: &HpGanSpec, dim: usize, seq_len: usize, rng: &mut R) -> HpGanCritic {
        let embed = Linear::new(dim, spec.critic_embedding, true, rng);
        let mut widths = vec![seq_len * spec.critic_embedding];
        widths.extend(&spec.critic_hidden);
        widths.push(1);
        HpGanCritic { embed, mlp: Mlp::new(&widths, false, rng) }
    }

    /// Scores `(B, T, D)` sequences: `(B, 1)`.
    pub fn forward(&self, x: &Tensor<f32>) -> Tensor<f32> {
        let e = self.embed.forward(x);
        let batch = e.shape()[0];
        self.mlp.forward(&e.reshape(&[batch, e.len() / batch]))
    }
}

impl Module<f32> for HpGanCritic {
    fn parameters(&self) -> Vec<(String, Parameter<f32>)> {
        let mut out = prefixed("embed", self.embed.parameters());
        out.extend(prefixed("mlp", self.mlp.parameters()));
        out
    }
}

/// Two-Stage's pose generator: `z` (uniform) -> FC + batch norm + ReLU -> FC to the pose.
#[derive(Debug, Clone)]
pub struct PoseGenerator {
    fc1: Linear<f32>,
    bn: BatchNorm<f32>,
    fc2: Linear<f32>,
}

impl PoseGenerator {
    /// The pose generator for `dim`-valued poses.
    pub fn new<R: Rng + ?Sized>(spec: &TwoStageSpec, dim: usize, rng: &mut R) -> PoseGenerator {
        PoseGenerator {
            fc1: Linear::new(spec.pose_noise_dim, spec.pose_hidden, true, rng),
            bn: BatchNorm::new(spec.pose_hidden),
            fc2: Linear::new(spec.pose_hidden, dim, true, rng),
        }
    }

    /// Poses `(N, D)` from latents `(N, Z)`.
    pub fn forward(&self, z: &Tensor<f32>) -> Tensor<f32> {
        self.fc2.forward(&self.bn.forward(&self.fc1.forward(z)).relu())
    }
}

impl Module<f32> for PoseGenerator {
    fn parameters(&self) -> Vec<(String, Parameter<f32>)> {
        let mut out = prefixed("fc1", self.fc1.parameters());
        out.extend(prefixed("bn", self.bn.parameters()));
        out.extend(prefixed("fc2", self.fc2.parameters()));
        out
    }

    fn buffers(&self) -> Vec<(String, csgn_nn::nn::Buffer<f32>)> {
        prefixed("bn", self.bn.buffers())
    }

    fn set_training(&mut self, training: bool) {
        self.bn.set_training(training);
    }
}

/// `clip(x, -1, 1)` written as `relu(x + 1) - relu(x - 1) - 1`.
fn clip_unit(x: &Tensor<f32>) -> Tensor<f32> {
    x.add_scalar(1.0).relu().sub(&x.sub_scalar(1.0).relu()).sub_scalar(1.0)
}

/// Two-Stage's sequence generator: an LSTM reads per-step Gaussian noise and emits a latent shift
/// clipped to `[-1, 1]`; latents accumulate (`z_{t+1} = z_t + shift_t`) and the frozen pose generator
/// decodes each.
#[derive(Debug, Clone)]
pub struct ShiftGenerator {
    lstm: LstmCell<f32>,
    shift: Linear<f32>,
    units: usize,
}

impl ShiftGenerator {
    /// The latent-shift generator.
    pub fn new<R: Rng + ?Sized>(spec: &TwoStageSpec, rng: &mut R) -> ShiftGenerator {
        ShiftGenerator {
            lstm: LstmCell::new(spec.seq_noise_dim, spec.seq_units, rng),
            shift: Linear::new(spec.seq_units, spec.pose_noise_dim, true, rng),
            units: spec.seq_units,
        }
    }

    /// Sequences `(B, T, D)` from the start latent `z0` `(B, Z)` and noise `(B, T - 1, Zn)`.
    pub fn forward(&self, pose: &PoseGenerator, z0: &Tensor<f32>, noise: &Tensor<f32>) -> Tensor<f32> {
        let batch = z0.shape()[0];
        let steps = noise.shape()[1];
        let mut latents = vec![z0.clone()];
        let (mut h, mut c) = (Tensor::zeros(&[batch, self.units]), Tensor::zeros(&[batch, self.units]));
        let mut z = z0.clone();
        for t in 0..steps {
            (h, c) = self.lstm.forward(&frame(noise, t), (&h, &c));
            z = z.add(&clip_unit(&self.shift.forward(&h)));
            latents.push(z.clone());
        }
        let n_latent = z0.shape()[1];
        let stacked = Tensor::stack(&latents, 1).reshape(&[batch * (steps + 1), n_latent]);
        let poses = pose.forward(&stacked);
        let dim = poses.shape()[1];
        poses.reshape(&[batch, steps + 1, dim])
    }
}

impl Module<f32> for ShiftGenerator {
    fn parameters(&self) -> Vec<(String, Parameter<f32>)> {
        let mut out = prefixed("lstm", self.lstm.parameters());
        out.extend(prefixed("shift", self.shift.parameters()));
        out
    }
}

/// Two-Stage's sequence critic: a bidirectional LSTM over `[x_t, x_{t+1} - x_t]`, its two final
/// states concatenated, FC + ReLU, FC 1.
#[derive(Debug, Clone)]
pub struct SequenceCritic {
    forward_lstm: LstmCell<f32>,
    backward_lstm: LstmCell<f32>,
    mlp: Mlp,
    units: usize,
}

impl SequenceCritic {
    /// The critic of `dim`-valued sequences.
    pub fn new<R: Rng + ?Sized>(spec: &TwoStageSpec, dim: usize, rng: &mut R) -> SequenceCritic {
        let u = spec.critic_units;
        SequenceCritic {
            forward_lstm: LstmCell::new(2 * dim, u, rng),
            backward_lstm: LstmCell::new(2 * dim, u, rng),
            mlp: Mlp::new(&[2 * u, spec.critic_hidden, 1], false, rng),
            units: u,
        }
    }

    /// Scores `(B, T, D)` sequences: `(B, 1)`.
    pub fn forward(&self, x: &Tensor<f32>) -> Tensor<f32> {
        let (batch, len) = (x.shape()[0], x.shape()[1]);
        let current = x.slice(1, 0, len - 1, 1);
        let next = x.slice(1, 1, len, 1);
        let features = Tensor::concat(&[current.clone(), next.sub(&current)], 2);
        let zero = || Tensor::zeros(&[batch, self.units]);
        let (mut hf, mut cf) = (zero(), zero());
        let (mut hb, mut cb) = (zero(), zero());
        for t in 0..len - 1 {
            (hf, cf) = self.forward_lstm.forward(&frame(&features, t), (&hf, &cf));
            (hb, cb) = self.backward_lstm.forward(&frame(&features, len - 2 - t), (&hb, &cb));
        }
        self.mlp.forward(&Tensor::concat(&[hf, hb], 1))
    }
}

impl Module<f32> for SequenceCritic {
    fn parameters(&self) -> Vec<(String, Parameter<f32>)> {
        let mut out = prefixed("forward_lstm", self.forward_lstm.parameters());
        out.extend(prefixed("backward_lstm", self.backward_lstm.parameters()));
        out.extend(prefixed("mlp", self.mlp.parameters()));
        out
    }
}

/// Two-Stage's pose critic: FC + ReLU, FC 1 on single poses.
#[derive(Debug, Clone)]
pub struct PoseCritic {
    mlp: Mlp,
}

impl PoseCritic {
    /// The critic of `dim`-valued poses.
    pub fn new<R: Rng + ?Sized>(spec: &TwoStageSpec, dim: usize, rng: &mut R) -> PoseCritic {
        PoseCritic { mlp: Mlp::new(&[dim, spec.pose_critic_hidden, 1], false, rng) }
    }

    /// Scores poses given as `(B, 1, D)`: `(B, 1)`.
    pub fn forward(&self, x: &Tensor<f32>) -> Tensor<f32> {
        let batch = x.shape()[0];
        self.mlp.forward(&x.reshape(&[batch, x.len() / batch]))
    }
}

impl Module<f32> for PoseCritic {
    fn parameters(&self) -> Vec<(String, Parameter<f32>)> {
        prefixed("mlp", self.mlp.parameters())
    }
}
