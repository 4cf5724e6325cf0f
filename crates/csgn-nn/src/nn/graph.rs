//! Layers along the vertex axis of `(N, C, T, V)` tensors: ST-GCN's partitioned graph convolution, the
//! spatially-varying graph convolution (paper Section 3.3), and a fixed linear vertex map (graph up- and
//! downsampling between pyramid levels).

use std::sync::Arc;

use ndarray::{Array2, Array3, ArrayD, Axis};
use rand::Rng;

use crate::error::NnError;
use crate::kernels::ConvGeometry;
use crate::nn::functional::{graph_aggregate, temporal_conv};
use crate::nn::module::{Module, Parameter, default_uniform};
use crate::tensor::{Float, Tensor};

fn dims4<T: Float>(op: &str, x: &Tensor<T>) -> [usize; 4] {
    x.shape()
        .try_into()
        .unwrap_or_else(|_| panic!("{op}: expected an (N, C, T, V) tensor, got {:?}", x.shape()))
}

/// ST-GCN graph convolution: a 1x1 convolution to `K C_out` channels, then
/// `y[n, c, t, w] = sum_k sum_v X_k[n, c, t, v] (A_k ∘ M_k)[v, w]` with the fixed partition tensor `A`
/// (`(K, V, W)`, indexed `[k, v_in, w_out]`) and the learnable edge importance `M` (initialised to ones).
/// As in the reference code, the bias of the 1x1 convolution is added before the vertex contraction
/// (computed as the equal term `sum_k b[k, o] sum_v (A_k ∘ M_k)[v, w]` after it). The contraction is
/// the fused primitive [`graph_aggregate`] on the `(N, K, C_out, T, V)` groups, so no permuted copy of
/// the activations is made.
#[derive(Debug, Clone)]
pub struct GraphConv<T: Float = f32> {
    /// 1x1 convolution weight `(K C_out, C_in)`; row `k C_out + o` feeds subset `k`, output channel `o`.
    pub weight: Parameter<T>,
    /// 1x1 convolution bias `(K C_out)`, if any.
    pub bias: Option<Parameter<T>>,
    /// Learnable edge importance `(K, V, W)`, if enabled.
    pub edge_importance: Option<Parameter<T>>,
    partition: Tensor<T>,
    c_out: usize,
}

impl<T: Float> GraphConv<T> {
    /// A layer from `c_in` to `c_out` channels over the partition `(K, V, W)`, initialised as PyTorch's
    /// `Conv2d` default.
    pub fn new<R: Rng + ?Sized>(
        c_in: usize,
        c_out: usize,
        partition: Array3<T>,
        bias: bool,
        edge_importance: bool,
        rng: &mut R,
    ) -> Self {
        let (k, v, w) = partition.dim();
        let weight = default_uniform(&[k * c_out, c_in], c_in, rng);
        let bias = bias.then(|| default_uniform(&[k * c_out], c_in, rng));
        let edge_importance =
            edge_importance.then(|| Parameter::new(ArrayD::from_elem(vec![k, v, w], T::one())));
        Self { weight, bias, edge_importance, partition: Tensor::from_array(partition.into_dyn()), c_out }
    }

    /// The partition tensor `A` as a constant.
    pub fn partition(&self) -> &Tensor<T> {
        &self.partition
    }

    /// Applies the layer to `x` of shape `(N, C_in, T, V)`, giving `(N, C_out, T, W)`.
    pub fn forward(&self, x: &Tensor<T>) -> Tensor<T> {
        let [n_batch, c_in, t_len, n_in] = dims4("GraphConv", x);
        let [k, v, w] = self.partition.shape().try_into().expect("partition is 3-D");
        let weight = self.weight.tensor();
        assert!(
            weight.shape()[1] == c_in && v == n_in,
            "GraphConv: input {:?} does not fit weight {:?} and partition {:?}",
            x.shape(),
            weight.shape(),
            self.partition.shape()
        );
        let c_out = self.c_out;
        // The 1x1 convolution is the fused temporal convolution with kernel 1: one product per sample,
        // samples in parallel, and a weight gradient accumulated over the batch without a per-sample
        // (N, K C_out, C_in) intermediate.
        let h = temporal_conv(x, &weight.reshape(&[k * c_out, c_in, 1]), ConvGeometry::new(1, 1, 0, 1))
            .reshape(&[n_batch, k, c_out, t_len, n_in]);
        let a = match &self.edge_importance {
            Some(m) => self.partition.mul(&m.tensor()),
            None => self.partition.clone(),
        };
        let y = graph_aggregate(&h, &a);
        match &self.bias {
            // The bias enters before the vertex contraction: sum_k b[k, o] sum_v a[k, v, w].
            Some(b) => {
                let bias_term = b.tensor().reshape(&[k, c_out]).transpose(0, 1).matmul(&a.sum(&[1], false));
                y.add(&bias_term.reshape(&[1, c_out, 1, w]))
            }
            None => y,
        }
    }
}

impl<T: Float> Module<T> for GraphConv<T> {
    fn parameters(&self) -> Vec<(String, Parameter<T>)> {
        let mut out = vec![("weight".to_string(), self.weight.clone())];
        if let Some(b) = &self.bias {
            out.push(("bias".to_string(), b.clone()));
        }
        if let Some(m) = &self.edge_importance {
            out.push(("edge_importance".to_string(), m.clone()));
        }
        out
    }
}

/// Spatially-varying graph convolution (paper Section 3.3): every output vertex `w` has its own
/// neighbourhood `nb[w]` of input vertices (self first) and its own `C_out x C_in` weight for every
/// position `l` in that neighbourhood, plus a bias per `(w, C_out)`:
///
/// `y[n, o, t, w] = b[w, o] + sum_{l < |nb[w]|} sum_c W[w, o, l, c] x[n, c, t, nb[w][l]]`.
///
/// `V_out = nb.len()` may differ from `V_in`. Implemented by gathering along `V` (short neighbourhoods
/// are padded with an extra all-zero vertex) and one batched matmul over output vertices. The weight is
/// stored padded to the longest neighbourhood `L`; the padded entries start at zero and, multiplying the
/// zero vertex, never receive a gradient.
#[derive(Debug, Clone)]
pub struct SpatiallyVaryingGraphConv<T: Float = f32> {
    /// Weight `(V_out, C_out, L, C_in)`.
    pub weight: Parameter<T>,
    /// Bias `(V_out, C_out)`, if any.
    pub bias: Option<Parameter<T>>,
    neighbourhoods: Vec<Vec<usize>>,
    gather: Arc<[usize]>,
    n_in: usize,
    max_len: usize,
}

impl<T: Float> SpatiallyVaryingGraphConv<T> {
    /// A layer from `c_in` to `c_out` channels over `n_in` input vertices and the neighbourhood lists
    /// `neighbourhoods` (one per output vertex). Weights are uniform with bound `1/sqrt(|nb[w]| C_in)`.
    ///
    /// Fails with [`NnError::IndexOutOfRange`] if a neighbour index is not below `n_in`.
    pub fn new<R: Rng + ?Sized>(
        c_in: usize,
        c_out: usize,
        n_in: usize,
        neighbourhoods: Vec<Vec<usize>>,
        bias: bool,
        rng: &mut R,
    ) -> Result<Self, NnError> {
        for nb in &neighbourhoods {
            if let Some(&bad) = nb.iter().find(|&&j| j >= n_in) {
                return Err(NnError::IndexOutOfRange {
                    op: "SpatiallyVaryingGraphConv",
                    index: bad,
                    axis: 3,
                    len: n_in,
                });
            }
        }
        let n_out = neighbourhoods.len();
        let max_len = neighbourhoods.iter().map(Vec::len).max().unwrap_or(0).max(1);
        let mut weight = ArrayD::<T>::zeros(vec![n_out, c_out, max_len, c_in]);
        let mut bias_value = ArrayD::<T>::zeros(vec![n_out, c_out]);
        for (w, nb) in neighbourhoods.iter().enumerate() {
            let fan_in = (nb.len() * c_in).max(1);
            let drawn = default_uniform::<T, R>(&[c_out, nb.len(), c_in], fan_in, rng).tensor().to_array();
            for o in 0..c_out {
                for l in 0..nb.len() {
                    for c in 0..c_in {
                        weight[[w, o, l, c]] = drawn[[o, l, c]];
                    }
                }
            }
            if bias {
                let drawn = default_uniform::<T, R>(&[c_out], fan_in, rng).tensor().to_array();
                bias_value.index_axis_mut(Axis(0), w).assign(&drawn);
            }
        }
        let gather: Vec<usize> = neighbourhoods
            .iter()
            .flat_map(|nb| (0..max_len).map(move |l| nb.get(l).copied().unwrap_or(n_in)))
            .collect();
        Ok(Self {
            weight: Parameter::new(weight),
            bias: bias.then(|| Parameter::new(bias_value)),
            neighbourhoods,
            gather: gather.into(),
            n_in,
            max_len,
        })
    }

    /// The neighbourhood lists.
    pub fn neighbourhoods(&self) -> &[Vec<usize>] {
        &self.neighbourhoods
    }

    /// Number of weights that can be nonzero (the padded entries excluded), plus the bias.
    pub fn num_effective_parameters(&self) -> usize {
        let shape = self.weight.shape();
        let (c_out, c_in) = (shape[1], shape[3]);
        let weights: usize = self.neighbourhoods.iter().map(|nb| nb.len() * c_out * c_in).sum();
        weights + self.bias.as_ref().map_or(0, Parameter::len)
    }

    /// Applies the layer to `x` of shape `(N, C_in, T, V_in)`, giving `(N, C_out, T, V_out)`.
    pub fn forward(&self, x: &Tensor<T>) -> Tensor<T> {
        let [n_batch, c_in, t_len, n_in] = dims4("SpatiallyVaryingGraphConv", x);
        let weight = self.weight.tensor();
        let [n_out, c_out, max_len, w_in] = weight.shape().try_into().expect("weight is 4-D");
        assert!(
            w_in == c_in && n_in == self.n_in,
            "SpatiallyVaryingGraphConv: input {:?} does not fit weight {:?} over {} input vertices",
            x.shape(),
            weight.shape(),
            self.n_in
        );
        debug_assert_eq!(max_len, self.max_len);
        let gathered = x
            .pad(3, 0, 1)
            .index_select_shared(3, self.gather.clone())
            .reshape(&[n_batch, c_in, t_len, n_out, max_len])
            .permute(&[3, 4, 1, 0, 2])
            .reshape(&[n_out, max_len * c_in, n_batch * t_len]);
        let mut y = weight
            .reshape(&[n_out, c_out, max_len * c_in])
            .matmul(&gathered)
            .reshape(&[n_out, c_out, n_batch, t_len]);
        if let Some(b) = &self.bias {
            y = y.add(&b.tensor().reshape(&[n_out, c_out, 1, 1]));
        }
        y.permute(&[2, 1, 3, 0])
    }
}

impl<T: Float> Module<T> for SpatiallyVaryingGraphConv<T> {
    fn parameters(&self) -> Vec<(String, Parameter<T>)> {
        let mut out = vec![("weight".to_string(), self.weight.clone())];
        if let Some(b) = &self.bias {
            out.push(("bias".to_string(), b.clone()));
        }
        out
    }
}

/// A fixed linear map along the vertex axis: `y[n, c, t, w] = sum_v M[w, v] x[n, c, t, v]` with a
/// constant `(V_out, V_in)` matrix (graph up- and downsampling between pyramid levels). No parameters.
#[derive(Debug, Clone)]
pub struct VertexMap<T: Float = f32> {
    /// `M^T`, shape `(V_in, V_out)`, as a constant.
    map_t: Tensor<T>,
}

impl<T: Float> VertexMap<T> {
    /// A map by the `(V_out, V_in)` matrix `matrix`.
    pub fn new(matrix: Array2<T>) -> Self {
        Self {
            map_t: Tensor::from_array(matrix.reversed_axes().as_standard_layout().into_owned().into_dyn()),
        }
    }

    /// Applies the map to `x` of shape `(N, C, T, V_in)`, giving `(N, C, T, V_out)`.
    pub fn forward(&self, x: &Tensor<T>) -> Tensor<T> {
        let [n_batch, c, t_len, n_in] = dims4("VertexMap", x);
        let (m_in, n_out) = (self.map_t.shape()[0], self.map_t.shape()[1]);
        assert_eq!(
            n_in,
            m_in,
            "VertexMap: input {:?} does not fit a map from {m_in} to {n_out} vertices",
            x.shape()
        );
        x.reshape(&[n_batch * c * t_len, n_in]).matmul(&self.map_t).reshape(&[n_batch, c, t_len, n_out])
    }
}

/// Slow nested-loop references of the graph convolutions, straight from the defining sums.
pub mod reference {
    use ndarray::{Array4, ArrayView1, ArrayView2, ArrayView3, ArrayView4};

    /// ST-GCN graph convolution: `weight` `(K C_out, C_in)`, `bias` `(K C_out)`, effective adjacency
    /// `a` `(K, V, W)` (partition times edge importance).
    pub fn graph_conv(
        x: ArrayView4<'_, f64>,
        weight: ArrayView2<'_, f64>,
        bias: Option<ArrayView1<'_, f64>>,
        a: ArrayView3<'_, f64>,
    ) -> Array4<f64> {
        let (n_batch, c_in, t_len, n_in) = x.dim();
        let (k_subsets, _, n_out) = a.dim();
        let c_out = weight.nrows() / k_subsets;
        let mut y = Array4::zeros((n_batch, c_out, t_len, n_out));
        for n in 0..n_batch {
            for o in 0..c_out {
                for t in 0..t_len {
                    for w in 0..n_out {
                        let mut acc = 0.0;
                        for k in 0..k_subsets {
                            for v in 0..n_in {
                                let mut h = bias.map_or(0.0, |b| b[k * c_out + o]);
                                for c in 0..c_in {
                                    h += weight[[k * c_out + o, c]] * x[[n, c, t, v]];
                                }
                                acc += h * a[[k, v, w]];
                            }
                        }
                        y[[n, o, t, w]] = acc;
                    }
                }
            }
        }
        y
    }

    /// Spatially-varying graph convolution: `weight` `(V_out, C_out, L, C_in)`, `bias` `(V_out, C_out)`.
    pub fn spatially_varying_graph_conv(
        x: ArrayView4<'_, f64>,
        neighbourhoods: &[Vec<usize>],
        weight: ArrayView4<'_, f64>,
        bias: Option<ArrayView2<'_, f64>>,
    ) -> Array4<f64> {
        let (n_batch, c_in, t_len, _) = x.dim();
        let (n_out, c_out, _, _) = weight.dim();
        let mut y = Array4::zeros((n_batch, c_out, t_len, n_out));
        for n in 0..n_batch {
            for o in 0..c_out {
                for t in 0..t_len {
                    for (w, nb) in neighbourhoods.iter().enumerate() {
                        let mut acc = bias.map_or(0.0, |b| b[[w, o]]);
                        for (l, &v) in nb.iter().enumerate() {
                            for c in 0..c_in {
                                acc += weight[[w, o, l, c]] * x[[n, c, t, v]];
                            }
                        }
                        y[[n, o, t, w]] = acc;
                    }
                }
            }
        }
        y
    }
}
