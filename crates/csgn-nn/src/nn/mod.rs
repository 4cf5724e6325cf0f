//! Layers on `(N, C, T, V)` skeleton tensors and the module abstraction.
//!
//! - [`module`]: [`Parameter`] (a shared, replaceable leaf tensor), [`Buffer`], the [`Module`] trait
//!   with dotted parameter names, and initialisers ([`Init`]).
//! - [`functional`]: the fused temporal-convolution and graph-aggregation primitives, and the
//!   composed temporal convolution.
//! - [`temporal`]: temporal convolution, upsampling, average pooling / strided downsampling.
//! - [`graph`]: ST-GCN graph convolution, spatially-varying graph convolution, fixed vertex maps.
//! - [`dense`]: linear, batch norm, layer norm, LSTM and GRU cells.

pub mod dense;
pub mod functional;
pub mod graph;
pub mod module;
pub mod temporal;

pub use dense::{BatchNorm, GruCell, LayerNorm, Linear, LstmCell};
pub use functional::{
    batch_norm, batch_norm_input_grad, batch_norm_param_grad, batch_norm_synced, batch_norm_with_stats,
    channel_affine, graph_aggregate, graph_aggregate_transpose, graph_aggregate_weight_grad,
    minibatch_stddev, temporal_conv, temporal_conv_composed, temporal_conv_transpose,
    temporal_conv_weight_grad,
};
pub use graph::{GraphConv, SpatiallyVaryingGraphConv, VertexMap};
pub use module::{Buffer, Init, Module, Parameter, fans, prefixed};
pub use temporal::{TemporalAvgPool, TemporalConv, TemporalUpsample, UpsampleMode};
