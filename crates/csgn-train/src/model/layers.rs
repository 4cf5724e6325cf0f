//! The spatial-temporal graph convolution `Conv_st` of eqs. (1) and (3): a spatial graph convolution
//! (shared weights over a K-subset partition, or spatially varying) followed by a temporal convolution.

use csgn_graph::{HopCompat, PartitionStrategy, PyramidLevel, to_f32};
use csgn_nn::Tensor;
use csgn_nn::kernels::ConvGeometry;
use csgn_nn::nn::{GraphConv, Module, Parameter, SpatiallyVaryingGraphConv, TemporalConv, prefixed};
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Which spatial graph convolution a `Conv_st` uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SpatialConvKind {
    /// ST-GCN's convolution: weights shared by all vertices of each of the K = 3 subsets of the spatial
    /// partition (ST-GCN, Yan et al., AAAI 2018; github.com/yysijie/st-gcn, net/utils/graph.py), with
    /// optional learnable edge importance.
    Shared,
    /// Spatially-varying convolution (paper section 3.2): every vertex has its own weights for each
    /// member of its neighbourhood.
    Varying,
}

/// A spatial graph convolution on one pyramid level (`V_in = V_out`).
#[derive(Debug, Clone)]
pub enum SpatialConv {
    /// Shared weights over the K-subset partition.
    Shared(GraphConv<f32>),
    /// Spatially-varying weights.
    Varying(SpatiallyVaryingGraphConv<f32>),
}

impl SpatialConv {
    /// A convolution `c_in -> c_out` on `level`.
    pub fn new<R: Rng + ?Sized>(
        kind: SpatialConvKind,
        c_in: usize,
        c_out: usize,
        level: &PyramidLevel,
        edge_importance: bool,
        rng: &mut R,
    ) -> SpatialConv {
        match kind {
            SpatialConvKind::Shared => {
                let partition = to_f32(&level.partition(PartitionStrategy::Spatial, HopCompat::TrueDistance));
                SpatialConv::Shared(GraphConv::new(c_in, c_out, partition, true, edge_importance, rng))
            }
            SpatialConvKind::Varying => SpatialConv::Varying(
                SpatiallyVaryingGraphConv::new(
                    c_in,
                    c_out,
                    level.n_vertices(),
                    level.neighbourhoods(),
                    true,
                    rng,
                )
                .expect("a pyramid level's neighbourhoods index its own vertices"),
            ),
        }
    }

    /// Applies the convolution to `(N, C_in, T, V)`.
    pub fn forward(&self, x: &Tensor<f32>) -> Tensor<f32> {
        match self {
            SpatialConv::Shared(conv) => conv.forward(x),
            SpatialConv::Varying(conv) => conv.forward(x),
        }
    }

    /// Trainable scalars that can be nonzero (the zero padding of spatially-varying weights excluded).
    pub fn num_effective_parameters(&self) -> usize {
        match self {
            SpatialConv::Shared(conv) => conv.num_parameters(),
            SpatialConv::Varying(conv) => conv.num_effective_parameters(),
        }
    }
}

impl Module<f32> for SpatialConv {
    fn parameters(&self) -> Vec<(String, Parameter<f32>)> {
        match self {
            SpatialConv::Shared(conv) => conv.parameters(),
            SpatialConv::Varying(conv) => conv.parameters(),
        }
    }
}

/// `Conv_st`: an optional spatial graph convolution `C_in -> C_out` followed by a temporal convolution
/// (`C_out -> C_out`, or `C_in -> C_out` when there is no spatial part) with kernel `K_t`, padding
/// `(K_t - 1) / 2` and a stride (1 in the generator; 2 where the critic coarsens time).
#[derive(Debug, Clone)]
pub struct StConv {
    /// The spatial part (absent in the Temp-Conv baseline).
    pub spatial: Option<SpatialConv>,
    /// The temporal part.
    pub temporal: TemporalConv<f32>,
}

impl StConv {
    /// A `Conv_st` from `c_in` to `c_out` channels. With `level = None` the layer is temporal only.
    pub fn new<R: Rng + ?Sized>(
        kind: Option<SpatialConvKind>,
        c_in: usize,
        c_out: usize,
        level: Option<&PyramidLevel>,
        temporal_kernel: usize,
        stride: usize,
        edge_importance: bool,
        rng: &mut R,
    ) -> StConv {
        let spatial = match (kind, level) {
            (Some(kind), Some(level)) => {
                Some(SpatialConv::new(kind, c_in, c_out, level, edge_importance, rng))
            }
            _ => None,
        };
        let t_in = if spatial.is_some() { c_out } else { c_in };
        let geom = ConvGeometry::new(temporal_kernel, stride, (temporal_kernel - 1) / 2, 1);
        let temporal = TemporalConv::new(t_in, c_out, geom, true, rng);
        StConv { spatial, temporal }
    }

    /// Applies the layer to `(N, C_in, T, V)`, giving `(N, C_out, T / stride, V)`.
    pub fn forward(&self, x: &Tensor<f32>) -> Tensor<f32> {
        let h = match &self.spatial {
            Some(conv) => conv.forward(x),
            None => x.clone(),
        };
        self.temporal.forward(&h)
    }

    /// Trainable scalars that can be nonzero.
    pub fn num_effective_parameters(&self) -> usize {
        self.spatial.as_ref().map_or(0, SpatialConv::num_effective_parameters)
            + self.temporal.num_parameters()
    }
}

impl Module<f32> for StConv {
    fn parameters(&self) -> Vec<(String, Parameter<f32>)> {
        let mut out = Vec::new();
        if let Some(conv) = &self.spatial {
            out.extend(prefixed("gcn", conv.parameters()));
        }
        out.extend(prefixed("tcn", self.temporal.parameters()));
        out
    }
}
