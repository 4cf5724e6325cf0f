//! The benchmark workloads of issue 3, shared by the criterion bench (`nn_layers`) and the comparison
//! command (`nn_compare`). `bench/torch_nn_bench.py` builds the same three cases in PyTorch.
//!
//! Sizes: f32, batch N = 32, C = 64 channels, T = 64 frames, V = 25 joints (NTU), K = 3 partition
//! subsets, temporal kernel 9 (padding 4).

#![allow(dead_code)]

use csgn_nn::kernels::ConvGeometry;
use csgn_nn::nn::{BatchNorm, GraphConv, Linear, Module, SpatiallyVaryingGraphConv, TemporalConv};
use csgn_nn::{Tensor, grad};
use ndarray::{Array3, ArrayD, IxDyn};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub const N: usize = 32;
pub const C: usize = 64;
pub const T: usize = 64;
pub const V: usize = 25;
pub const K: usize = 3;
pub const KT: usize = 9;

/// NTU parent list (1-based, from the NTU RGB+D authors' viewer, github.com/shahroudy/NTURGB-D); joint 1
/// is the root.
const NTU_PARENTS: [usize; 25] =
    [2, 1, 21, 3, 21, 5, 6, 7, 21, 9, 10, 11, 1, 13, 14, 15, 1, 17, 18, 19, 2, 8, 8, 12, 12];

/// Undirected NTU bone list, 0-based.
pub fn ntu_edges() -> Vec<(usize, usize)> {
    (0..V)
        .filter(|&j| j != 0)
        .map(|j| (j, NTU_PARENTS[j] - 1))
        .chain(std::iter::once((0, 1)))
        .collect::<Vec<_>>()
}

/// A spatial partition `(K, V, V)` of the NTU graph: self loops, edges towards the root, edges away from
/// it; each column normalised by its degree (`A D^-1`). The values only matter for realism: the
/// graph convolution multiplies dense matrices.
pub fn ntu_partition() -> Array3<f32> {
    let mut a = Array3::<f32>::zeros((K, V, V));
    for v in 0..V {
        a[[0, v, v]] = 1.0;
    }
    for j in 1..V {
        let p = NTU_PARENTS[j] - 1;
        a[[1, j, p]] = 1.0; // child feeds parent
        a[[2, p, j]] = 1.0; // parent feeds child
    }
    for w in 0..V {
        let degree: f32 = (0..K).map(|k| (0..V).map(|v| a[[k, v, w]]).sum::<f32>()).sum();
        for k in 0..K {
            for v in 0..V {
                a[[k, v, w]] /= degree;
            }
        }
    }
    a
}

/// Neighbourhood lists of the NTU graph, self first.
pub fn ntu_neighbourhoods() -> Vec<Vec<usize>> {
    let mut nb: Vec<Vec<usize>> = (0..V).map(|v| vec![v]).collect();
    for (a, b) in ntu_edges() {
        if !nb[a].contains(&b) {
            nb[a].push(b);
        }
        if !nb[b].contains(&a) {
            nb[b].push(a);
        }
    }
    nb
}

pub fn input(c: usize, seed: u64) -> Tensor<f32> {
    Tensor::randn(&[N, c, T, V], &mut ChaCha8Rng::seed_from_u64(seed))
}

/// ST-GCN block (the `st_gcn` module of github.com/yysijie/st-gcn, `net/st_gcn.py`): graph conv, BN, ReLU,
/// temporal conv (9, padding 4), BN, identity residual, ReLU. Dropout is left out (p = 0) here and in the
/// PyTorch twin.
pub struct StgcnBlock {
    pub gcn: GraphConv<f32>,
    pub bn1: BatchNorm<f32>,
    pub tcn: TemporalConv<f32>,
    pub bn2: BatchNorm<f32>,
}

impl StgcnBlock {
    pub fn new(seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        Self {
            gcn: GraphConv::new(C, C, ntu_partition(), true, true, &mut rng),
            bn1: BatchNorm::new(C),
            tcn: TemporalConv::new(C, C, ConvGeometry::new(KT, 1, KT / 2, 1), true, &mut rng),
            bn2: BatchNorm::new(C),
        }
    }

    pub fn forward(&self, x: &Tensor<f32>) -> Tensor<f32> {
        let h = self.bn1.forward(&self.gcn.forward(x)).relu();
        self.bn2.forward(&self.tcn.forward(&h)).add(x).relu()
    }

    pub fn parameters(&self) -> Vec<Tensor<f32>> {
        let mut p = self.gcn.parameter_tensors();
        p.extend(self.bn1.parameter_tensors());
        p.extend(self.tcn.parameter_tensors());
        p.extend(self.bn2.parameter_tensors());
        p
    }
}

/// Case (a): forward and backward (parameter gradients) of one ST-GCN block; loss = mean of squares.
pub fn stgcn_step(block: &StgcnBlock, x: &Tensor<f32>) -> Vec<Option<Tensor<f32>>> {
    let params = block.parameters();
    let loss = block.forward(x).square().mean_all();
    grad(&[loss], &params, None, false)
}

pub fn svgc_layer(seed: u64) -> SpatiallyVaryingGraphConv<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    SpatiallyVaryingGraphConv::new(C, C, V, ntu_neighbourhoods(), true, &mut rng)
        .expect("NTU neighbourhoods are valid")
}

/// Case (b): forward and backward of one spatially-varying graph convolution; loss = mean of squares.
pub fn svgc_step(layer: &SpatiallyVaryingGraphConv<f32>, x: &Tensor<f32>) -> Vec<Option<Tensor<f32>>> {
    let params = layer.parameter_tensors();
    let loss = layer.forward(x).square().mean_all();
    grad(&[loss], &params, None, false)
}

/// A WGAN-GP critic: four blocks of (graph conv, leaky ReLU 0.2, temporal conv 9, leaky ReLU 0.2),
/// channels 3 -> 64 -> 64 -> 64 -> 64, then the mean over (T, V) and a linear map to one score.
pub struct Critic {
    pub blocks: Vec<(GraphConv<f32>, TemporalConv<f32>)>,
    pub head: Linear<f32>,
}

impl Critic {
    pub fn new(seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let blocks = (0..4)
            .map(|i| {
                let c_in = if i == 0 { 3 } else { C };
                (
                    GraphConv::new(c_in, C, ntu_partition(), true, true, &mut rng),
                    TemporalConv::new(C, C, ConvGeometry::new(KT, 1, KT / 2, 1), true, &mut rng),
                )
            })
            .collect();
        Self { blocks, head: Linear::new(C, 1, true, &mut rng) }
    }

    pub fn forward(&self, x: &Tensor<f32>) -> Tensor<f32> {
        let mut h = x.clone();
        for (gcn, tcn) in &self.blocks {
            h = tcn.forward(&gcn.forward(&h).leaky_relu(0.2)).leaky_relu(0.2);
        }
        self.head.forward(&h.mean(&[2, 3], false))
    }

    pub fn parameters(&self) -> Vec<Tensor<f32>> {
        let mut p = Vec::new();
        for (gcn, tcn) in &self.blocks {
            p.extend(gcn.parameter_tensors());
            p.extend(tcn.parameter_tensors());
        }
        p.extend(self.head.parameter_tensors());
        p
    }
}

/// Case (c): one critic step: `D(fake) - D(real) + 10 mean((||dD/dx_hat|| - 0.1)^2)` on random
/// interpolates, differentiated with respect to the critic's parameters (second-order backward).
pub fn critic_step(
    critic: &Critic,
    real: &Tensor<f32>,
    fake: &Tensor<f32>,
    seed: u64,
) -> Vec<Option<Tensor<f32>>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let alpha = ArrayD::from_shape_simple_fn(IxDyn(&[N, 1, 1, 1]), || rng.random::<f32>());
    let alpha = Tensor::from_array(alpha);
    let x_hat = alpha.mul(real).add(&alpha.rsub_scalar(1.0).mul(fake)).detach().requires_grad_();
    let d_hat = critic.forward(&x_hat);
    let g = grad(&[d_hat.sum_all()], std::slice::from_ref(&x_hat), None, true)[0]
        .clone()
        .expect("critic uses its input");
    let penalty = g.norm2(&[1, 2, 3], false).sub_scalar(0.1).square().mean_all().mul_scalar(10.0);
    let loss = critic.forward(fake).mean_all().sub(&critic.forward(real).mean_all()).add(&penalty);
    let params = critic.parameters();
    grad(&[loss], &params, None, false)
}

/// Fused temporal convolution versus the composed one (pad + index_select + matmul), forward + backward.
pub fn conv_step(x: &Tensor<f32>, w: &Tensor<f32>, fused: bool) -> Vec<Option<Tensor<f32>>> {
    let geom = ConvGeometry::new(KT, 1, KT / 2, 1);
    let y = if fused {
        csgn_nn::nn::temporal_conv(x, w, geom)
    } else {
        csgn_nn::nn::temporal_conv_composed(x, w, geom)
    };
    grad(&[y.square().mean_all()], &[x.clone(), w.clone()], None, false)
}
