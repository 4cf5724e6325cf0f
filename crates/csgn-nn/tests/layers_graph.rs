//! Graph layers: fast against nested-loop references, and first- and second-order gradient checks of the
//! whole layers (input and every parameter).

use csgn_nn::Tensor;
use csgn_nn::gradcheck::{check_gradients, check_second_order};
use csgn_nn::nn::graph::reference;
use csgn_nn::nn::{GraphConv, Module, SpatiallyVaryingGraphConv, VertexMap};
use ndarray::{Array2, Array3, ArrayD, Dimension, IxDyn};
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn filled(shape: &[usize], seed: u64) -> ArrayD<f64> {
    ArrayD::from_shape_fn(IxDyn(shape), |i| {
        let flat: usize = i.slice().iter().fold(0, |acc, &d| acc * 31 + d);
        (((flat as u64).wrapping_mul(2_654_435_761).wrapping_add(seed * 97) % 1000) as f64) / 500.0 - 1.0
    })
}

/// Installs `xs[1..]` as the module's parameters (in `parameters()` order) and returns `xs[0]`.
fn install<'a>(module: &impl Module<f64>, xs: &'a [Tensor<f64>]) -> &'a Tensor<f64> {
    for ((_, p), t) in module.parameters().iter().zip(&xs[1..]) {
        p.set_tensor(t.clone());
    }
    &xs[0]
}

fn inputs_of(module: &impl Module<f64>, x: ArrayD<f64>) -> Vec<ArrayD<f64>> {
    let mut inputs = vec![x];
    inputs.extend(module.parameters().iter().map(|(_, p)| p.tensor().to_array()));
    inputs
}

/// A random sparse partition `(K, V, W)` with some zero entries, as a graph partition has.
fn partition(k: usize, v: usize, w: usize, seed: u64) -> Array3<f64> {
    let values = filled(&[k, v, w], seed);
    Array3::from_shape_fn((k, v, w), |(a, b, c)| {
        let x = values[[a, b, c]];
        if x > 0.2 { x } else { 0.0 }
    })
}

fn neighbourhoods(n_in: usize, n_out: usize, seed: u64) -> Vec<Vec<usize>> {
    (0..n_out)
        .map(|w| {
            let own = w % n_in;
            let extra = (seed as usize + w) % 3;
            let mut nb = vec![own];
            for j in 0..extra {
                let cand = (own + 1 + j * 2) % n_in;
                if !nb.contains(&cand) {
                    nb.push(cand);
                }
            }
            nb
        })
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    #[test]
    fn graph_conv_matches_nested_loops(
        k in 1usize..=3, v in 1usize..=4, w in 1usize..=4, c_in in 1usize..=3, c_out in 1usize..=3, seed in 0u64..100
    ) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let layer = GraphConv::<f64>::new(c_in, c_out, partition(k, v, w, seed), true, true, &mut rng);
        // Edge importance away from one, so that the product A ∘ M matters.
        let m = filled(&[k, v, w], seed + 7).mapv(|x| 1.0 + 0.5 * x);
        layer.edge_importance.as_ref().unwrap().set(m.clone());
        let x = filled(&[2, c_in, 3, v], seed + 1);
        let y = layer.forward(&Tensor::from_array(x.clone())).to_array();
        let a = (layer.partition().to_array() * &m).into_dimensionality().unwrap();
        let weight = layer.weight.tensor().to_array().into_dimensionality().unwrap();
        let bias = layer.bias.as_ref().unwrap().tensor().to_array().into_dimensionality().unwrap();
        let y_ref = reference::graph_conv(x.view().into_dimensionality().unwrap(), weight.view(), Some(bias.view()), a.view());
        prop_assert_eq!(y.shape(), y_ref.shape());
        prop_assert!(y.iter().zip(y_ref.iter()).all(|(p, q)| (p - q).abs() < 1e-12));
    }

    #[test]
    fn spatially_varying_graph_conv_matches_nested_loops(
        v_in in 1usize..=5, v_out in 1usize..=5, c_in in 1usize..=3, c_out in 1usize..=3, seed in 0u64..100
    ) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let nb = neighbourhoods(v_in, v_out, seed);
        let layer = SpatiallyVaryingGraphConv::<f64>::new(c_in, c_out, v_in, nb.clone(), true, &mut rng).unwrap();
        let x = filled(&[2, c_in, 3, v_in], seed + 1);
        let y = layer.forward(&Tensor::from_array(x.clone())).to_array();
        let weight = layer.weight.tensor().to_array().into_dimensionality().unwrap();
        let bias = layer.bias.as_ref().unwrap().tensor().to_array().into_dimensionality().unwrap();
        let y_ref = reference::spatially_varying_graph_conv(x.view().into_dimensionality().unwrap(), &nb, weight.view(), Some(bias.view()));
        prop_assert_eq!(y.shape(), y_ref.shape());
        prop_assert!(y.iter().zip(y_ref.iter()).all(|(p, q)| (p - q).abs() < 1e-12));
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(5))]

    #[test]
    fn graph_conv_first_and_second_order(k in 1usize..=2, v in 2usize..=3, w in 1usize..=3, seed in 0u64..100) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let layer = GraphConv::<f64>::new(2, 2, partition(k, v, w, seed), true, true, &mut rng);
        let inputs = inputs_of(&layer, filled(&[2, 2, 2, v], seed + 1));
        let f = |xs: &[Tensor<f64>]| layer.forward(install(&layer, xs)).tanh();
        check_gradients(f, &inputs, 1e-6, 1e-6, 1e-8).map_err(TestCaseError::fail)?;
        check_second_order(f, &inputs, 1e-5, 1e-5, 1e-7).map_err(TestCaseError::fail)?;
    }

    #[test]
    fn spatially_varying_graph_conv_first_and_second_order(v_in in 1usize..=3, v_out in 1usize..=3, seed in 0u64..100) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let layer = SpatiallyVaryingGraphConv::<f64>::new(2, 2, v_in, neighbourhoods(v_in, v_out, seed), true, &mut rng).unwrap();
        let inputs = inputs_of(&layer, filled(&[2, 2, 2, v_in], seed + 1));
        let f = |xs: &[Tensor<f64>]| layer.forward(install(&layer, xs)).tanh();
        check_gradients(f, &inputs, 1e-6, 1e-6, 1e-8).map_err(TestCaseError::fail)?;
        check_second_order(f, &inputs, 1e-5, 1e-5, 1e-7).map_err(TestCaseError::fail)?;
    }

    #[test]
    fn vertex_map_first_and_second_order(v_in in 1usize..=4, v_out in 1usize..=4, seed in 0u64..100) {
        let matrix = Array2::from_shape_fn((v_out, v_in), |(a, b)| ((a * 3 + b) as f64 * 0.37 + seed as f64).sin());
        let map = VertexMap::new(matrix.clone());
        let x = filled(&[2, 2, 3, v_in], seed);
        let y = map.forward(&Tensor::from_array(x.clone())).to_array();
        for ((idx, &value), _) in y.indexed_iter().zip(0..) {
            let expected: f64 = (0..v_in).map(|v| matrix[[idx[3], v]] * x[[idx[0], idx[1], idx[2], v]]).sum();
            prop_assert!((value - expected).abs() < 1e-12);
        }
        let f = |xs: &[Tensor<f64>]| map.forward(&xs[0]).tanh();
        check_gradients(f, std::slice::from_ref(&x), 1e-6, 1e-6, 1e-8).map_err(TestCaseError::fail)?;
        check_second_order(f, &[x], 1e-5, 1e-5, 1e-7).map_err(TestCaseError::fail)?;
    }
}

#[test]
fn padded_weights_of_short_neighbourhoods_stay_inert() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    // Vertex 0 sees three inputs, vertex 1 only itself; V_out = 2 < V_in = 3.
    let nb = vec![vec![0, 1, 2], vec![1]];
    let layer = SpatiallyVaryingGraphConv::<f64>::new(2, 3, 3, nb, true, &mut rng).unwrap();
    let weight = layer.weight.tensor().to_array();
    assert_eq!(weight.shape(), &[2, 3, 3, 2]);
    assert!(weight.slice(ndarray::s![1, .., 1.., ..]).iter().all(|&x| x == 0.0));
    assert_eq!(layer.num_effective_parameters(), 3 * 3 * 2 + 3 * 2 + 2 * 3);
    assert_eq!(layer.num_parameters(), 2 * 3 * 3 * 2 + 2 * 3);
    let x = Tensor::from_array(filled(&[2, 2, 4, 3], 3));
    let loss = layer.forward(&x).square().sum_all();
    let grads = loss.backward_wrt(&layer.parameter_tensors());
    assert!(grads[0].to_array().slice(ndarray::s![1, .., 1.., ..]).iter().all(|&g| g == 0.0));
}

#[test]
fn bad_neighbour_index_is_an_error_naming_it() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let err = SpatiallyVaryingGraphConv::<f64>::new(2, 2, 3, vec![vec![0], vec![1, 5]], true, &mut rng)
        .unwrap_err();
    assert!(err.to_string().contains('5') && err.to_string().contains("SpatiallyVaryingGraphConv"), "{err}");
}

#[test]
fn graph_conv_names_and_counts_parameters() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let layer = GraphConv::<f32>::new(3, 4, Array3::zeros((3, 5, 5)), true, true, &mut rng);
    let names: Vec<String> = layer.parameters().into_iter().map(|(n, _)| n).collect();
    assert_eq!(names, ["weight", "bias", "edge_importance"]);
    assert_eq!(layer.num_parameters(), 12 * 3 + 12 + 75);
}

/// The fused graph-aggregation primitives: fast kernels against the nested loops (several row blocks),
/// and first- and second-order gradient checks of each of the three.
mod graph_aggregation {
    use super::filled;
    use csgn_nn::Tensor;
    use csgn_nn::gradcheck::{check_gradients, check_second_order};
    use csgn_nn::kernels::graph_agg::{self as kernels, reference};
    use csgn_nn::nn::{graph_aggregate, graph_aggregate_transpose, graph_aggregate_weight_grad};
    use ndarray::{Ix3, Ix4, Ix5};
    use proptest::prelude::*;

    fn close(a: &ndarray::ArrayD<f64>, b: &ndarray::ArrayD<f64>) -> bool {
        a.shape() == b.shape() && a.iter().zip(b.iter()).all(|(x, y)| (x - y).abs() <= 1e-9 * (1.0 + y.abs()))
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(16))]

        #[test]
        fn kernels_match_nested_loops(
            n in 1usize..3, k in 1usize..4, c in 1usize..4, t in 1usize..700, v in 1usize..5, w in 1usize..5,
            seed in 0u64..100
        ) {
            let h = filled(&[n, k, c, t, v], seed).into_dimensionality::<Ix5>().unwrap();
            let a = filled(&[k, v, w], seed + 1).into_dimensionality::<Ix3>().unwrap();
            let g = filled(&[n, c, t, w], seed + 2).into_dimensionality::<Ix4>().unwrap();
            let y = kernels::graph_aggregate(h.view(), a.view()).into_dyn();
            prop_assert!(close(&y, &reference::graph_aggregate(h.view(), a.view()).into_dyn()));
            let gh = kernels::graph_aggregate_transpose(g.view(), a.view()).into_dyn();
            prop_assert!(close(&gh, &reference::graph_aggregate_transpose(g.view(), a.view()).into_dyn()));
            let ga = kernels::graph_aggregate_weight_grad(h.view(), g.view()).into_dyn();
            prop_assert!(close(&ga, &reference::graph_aggregate_weight_grad(h.view(), g.view()).into_dyn()));
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(8))]

        #[test]
        fn aggregate_first_and_second_order(k in 1usize..3, v in 1usize..4, w in 1usize..4, seed in 0u64..100) {
            let inputs = [filled(&[2, k, 2, 3, v], seed), filled(&[k, v, w], seed + 3)];
            let f = |xs: &[Tensor<f64>]| graph_aggregate(&xs[0], &xs[1]).tanh();
            check_gradients(f, &inputs, 1e-6, 1e-6, 1e-8).map_err(TestCaseError::fail)?;
            check_second_order(f, &inputs, 1e-5, 1e-5, 1e-7).map_err(TestCaseError::fail)?;
        }

        #[test]
        fn transpose_first_and_second_order(k in 1usize..3, v in 1usize..4, w in 1usize..4, seed in 0u64..100) {
            let inputs = [filled(&[2, 2, 3, w], seed), filled(&[k, v, w], seed + 3)];
            let f = |xs: &[Tensor<f64>]| graph_aggregate_transpose(&xs[0], &xs[1]).tanh();
            check_gradients(f, &inputs, 1e-6, 1e-6, 1e-8).map_err(TestCaseError::fail)?;
            check_second_order(f, &inputs, 1e-5, 1e-5, 1e-7).map_err(TestCaseError::fail)?;
        }

        #[test]
        fn weight_grad_first_and_second_order(k in 1usize..3, v in 1usize..4, w in 1usize..4, seed in 0u64..100) {
            let inputs = [filled(&[2, k, 2, 3, v], seed), filled(&[2, 2, 3, w], seed + 3)];
            let f = |xs: &[Tensor<f64>]| graph_aggregate_weight_grad(&xs[0], &xs[1]).tanh();
            check_gradients(f, &inputs, 1e-6, 1e-6, 1e-8).map_err(TestCaseError::fail)?;
            check_second_order(f, &inputs, 1e-5, 1e-5, 1e-7).map_err(TestCaseError::fail)?;
        }
    }

    /// A graph convolution with a gradient penalty (second order), in f32, large enough for several
    /// row blocks and the parallel paths: values and gradients as bits.
    fn penalised_graph_conv() -> Vec<Vec<u32>> {
        use csgn_nn::nn::{GraphConv, Module};
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let a = super::partition(3, 5, 5, 2).mapv(|x| x as f32);
        let layer = GraphConv::<f32>::new(6, 8, a, true, true, &mut rng);
        let x = Tensor::<f32>::randn(&[4, 6, 300, 5], &mut rng).requires_grad_();
        let y = layer.forward(&x).tanh();
        let gx = csgn_nn::grad(&[y.sum_all()], std::slice::from_ref(&x), None, true)[0].clone().unwrap();
        let penalty = gx.square().sum_all();
        let mut out = vec![y.to_vec()];
        out.extend(penalty.backward_wrt(&layer.parameter_tensors()).iter().map(Tensor::to_vec));
        out.into_iter().map(|v| v.iter().map(|x| x.to_bits()).collect()).collect()
    }

    #[test]
    fn graph_conv_bits_do_not_depend_on_the_thread_count() {
        let run = |threads| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(penalised_graph_conv)
        };
        assert_eq!(run(1), run(2));
        assert_eq!(run(2), run(3));
    }

    #[test]
    #[should_panic(expected = "graph_aggregate: groups [1, 2, 1, 1, 3] (N, K, C, T, V), partition [2, 4, 2]")]
    fn shape_misuse_names_the_op_and_the_shapes() {
        let _ = graph_aggregate(&Tensor::<f64>::zeros(&[1, 2, 1, 1, 3]), &Tensor::zeros(&[2, 4, 2]));
    }
}
