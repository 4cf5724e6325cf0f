//! The fused temporal-convolution primitives: fast kernels against nested loops, fused against composed,
//! first- and second-order gradient checks, determinism, and the temporal layers built on them.

use csgn_nn::Tensor;
use csgn_nn::gradcheck::{check_gradients, check_second_order};
use csgn_nn::kernels::ConvGeometry;
use csgn_nn::kernels::temporal_conv::{self as kernels, reference};
use csgn_nn::nn::{
    Module, TemporalAvgPool, TemporalConv, TemporalUpsample, UpsampleMode, temporal_conv,
    temporal_conv_composed, temporal_conv_transpose, temporal_conv_weight_grad,
};
use ndarray::{Array3, Array4, ArrayD, Dimension, IxDyn, array};
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn filled(shape: &[usize], seed: u64) -> ArrayD<f64> {
    // A deterministic, irregular fill (no rand needed inside proptest bodies).
    ArrayD::from_shape_fn(IxDyn(shape), |i| {
        let flat: usize = i.slice().iter().fold(0, |acc, &d| acc * 31 + d);
        (((flat as u64).wrapping_mul(2_654_435_761).wrapping_add(seed * 97) % 1000) as f64) / 500.0 - 1.0
    })
}

fn geometry() -> impl Strategy<Value = (ConvGeometry, usize)> {
    (1usize..=3, 1usize..=3, 0usize..=2, 1usize..=2, 0usize..=3).prop_filter_map(
        "input too short",
        |(k, s, p, d, extra)| {
            let geom = ConvGeometry::new(k, s, p, d);
            let t_in = (d * (k - 1) + 1).saturating_sub(2 * p).max(1) + extra;
            geom.output_len(t_in).map(|_| (geom, t_in))
        },
    )
}

fn max_abs_diff(a: &ArrayD<f64>, b: &ArrayD<f64>) -> f64 {
    assert_eq!(a.shape(), b.shape());
    a.iter().zip(b.iter()).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn fast_kernels_match_nested_loops(
        (geom, t_in) in geometry(), n in 1usize..=3, c_in in 1usize..=3, c_out in 1usize..=3, v in 1usize..=3, seed in 0u64..100
    ) {
        let x = filled(&[n, c_in, t_in, v], seed).into_dimensionality::<ndarray::Ix4>().unwrap();
        let w = filled(&[c_out, c_in, geom.kernel_size], seed + 1).into_dimensionality::<ndarray::Ix3>().unwrap();
        let y = kernels::temporal_conv_forward(x.view(), w.view(), &geom);
        let y_ref = reference::temporal_conv_forward(x.view(), w.view(), &geom);
        prop_assert!(max_abs_diff(&y.clone().into_dyn(), &y_ref.into_dyn()) < 1e-12);
        let gy = filled(y.shape(), seed + 2).into_dimensionality::<ndarray::Ix4>().unwrap();
        let gx = kernels::temporal_conv_input_grad(gy.view(), w.view(), &geom, t_in);
        let gx_ref = reference::temporal_conv_input_grad(gy.view(), w.view(), &geom, t_in);
        prop_assert!(max_abs_diff(&gx.into_dyn(), &gx_ref.into_dyn()) < 1e-12);
        let gw = kernels::temporal_conv_weight_grad(x.view(), gy.view(), &geom);
        let gw_ref = reference::temporal_conv_weight_grad(x.view(), gy.view(), &geom);
        prop_assert!(max_abs_diff(&gw.into_dyn(), &gw_ref.into_dyn()) < 1e-12);
    }

    #[test]
    fn fused_matches_composed_values_and_gradients(
        (geom, t_in) in geometry(), c_in in 1usize..=3, c_out in 1usize..=3, seed in 0u64..100
    ) {
        let x = Tensor::parameter(filled(&[2, c_in, t_in, 2], seed));
        let w = Tensor::parameter(filled(&[c_out, c_in, geom.kernel_size], seed + 5));
        let fused = temporal_conv(&x, &w, geom);
        let composed = temporal_conv_composed(&x, &w, geom);
        prop_assert!(max_abs_diff(&fused.to_array(), &composed.to_array()) < 1e-12);
        let probe = Tensor::from_array(filled(fused.shape(), seed + 9));
        let g_fused = fused.mul(&probe).sum_all().backward_wrt(&[x.clone(), w.clone()]);
        let g_composed = composed.mul(&probe).sum_all().backward_wrt(&[x, w]);
        for (a, b) in g_fused.iter().zip(&g_composed) {
            prop_assert!(max_abs_diff(&a.to_array(), &b.to_array()) < 1e-12);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(8))]

    #[test]
    fn conv_first_and_second_order(
        (geom, t_in) in geometry(), c_in in 1usize..=2, c_out in 1usize..=2, seed in 0u64..100
    ) {
        let inputs = [filled(&[2, c_in, t_in, 2], seed), filled(&[c_out, c_in, geom.kernel_size], seed + 3)];
        // tanh makes the second derivative nontrivial in both arguments.
        let f = |xs: &[Tensor<f64>]| temporal_conv(&xs[0], &xs[1], geom).tanh();
        check_gradients(f, &inputs, 1e-6, 1e-6, 1e-8).map_err(TestCaseError::fail)?;
        check_second_order(f, &inputs, 1e-5, 1e-5, 1e-7).map_err(TestCaseError::fail)?;
    }

    #[test]
    fn conv_transpose_first_and_second_order(
        (geom, t_in) in geometry(), c_in in 1usize..=2, c_out in 1usize..=2, seed in 0u64..100
    ) {
        let t_out = geom.output_len(t_in).unwrap();
        let inputs = [filled(&[2, c_out, t_out, 2], seed), filled(&[c_out, c_in, geom.kernel_size], seed + 3)];
        let f = |xs: &[Tensor<f64>]| temporal_conv_transpose(&xs[0], &xs[1], geom, t_in).tanh();
        check_gradients(f, &inputs, 1e-6, 1e-6, 1e-8).map_err(TestCaseError::fail)?;
        check_second_order(f, &inputs, 1e-5, 1e-5, 1e-7).map_err(TestCaseError::fail)?;
    }

    #[test]
    fn conv_weight_grad_first_and_second_order(
        (geom, t_in) in geometry(), c_in in 1usize..=2, c_out in 1usize..=2, seed in 0u64..100
    ) {
        let t_out = geom.output_len(t_in).unwrap();
        let inputs = [filled(&[2, c_in, t_in, 2], seed), filled(&[2, c_out, t_out, 2], seed + 3)];
        let f = |xs: &[Tensor<f64>]| temporal_conv_weight_grad(&xs[0], &xs[1], geom).tanh();
        check_gradients(f, &inputs, 1e-6, 1e-6, 1e-8).map_err(TestCaseError::fail)?;
        check_second_order(f, &inputs, 1e-5, 1e-5, 1e-7).map_err(TestCaseError::fail)?;
    }
}

#[test]
fn known_values_of_a_small_convolution() {
    // One channel, one vertex, kernel [1, 2, 3] with padding 1 on [1, 1, 1, 1]:
    // y[t] = 1 x[t-1] + 2 x[t] + 3 x[t+1].
    let x = Tensor::from_array(ArrayD::from_elem(IxDyn(&[1, 1, 4, 1]), 1.0f64));
    let w = Tensor::from_array(array![[[1.0, 2.0, 3.0]]].into_dyn());
    let y = temporal_conv(&x, &w, ConvGeometry::new(3, 1, 1, 1));
    assert_eq!(y.to_vec(), vec![5.0, 6.0, 6.0, 3.0]);
    let y = temporal_conv(&x, &w, ConvGeometry::new(3, 2, 1, 1));
    assert_eq!(y.to_vec(), vec![5.0, 6.0]);
}

#[test]
fn kernels_are_bitwise_deterministic_across_thread_counts() {
    let geom = ConvGeometry::new(9, 1, 4, 1);
    let x = Array4::from_shape_fn((5, 8, 20, 7), |(a, b, c, d)| {
        ((a * 131 + b * 31 + c * 7 + d) as f32 * 0.013).sin()
    });
    let w = Array3::from_shape_fn((6, 8, 9), |(a, b, c)| ((a * 17 + b * 5 + c) as f32 * 0.07).cos());
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let y = kernels::temporal_conv_forward(x.view(), w.view(), &geom);
            let gx = kernels::temporal_conv_input_grad(y.view(), w.view(), &geom, 20);
            let gw = kernels::temporal_conv_weight_grad(x.view(), y.view(), &geom);
            (y, gx, gw)
        })
    };
    let (y1, gx1, gw1) = run(1);
    for threads in [2, 3] {
        let (y, gx, gw) = run(threads);
        assert!(y.iter().zip(y1.iter()).all(|(a, b)| a.to_bits() == b.to_bits()));
        assert!(gx.iter().zip(gx1.iter()).all(|(a, b)| a.to_bits() == b.to_bits()));
        assert!(gw.iter().zip(gw1.iter()).all(|(a, b)| a.to_bits() == b.to_bits()));
    }
}

#[test]
fn temporal_conv_layer_adds_its_bias_and_checks_gradients() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let geom = ConvGeometry::new(3, 2, 1, 1);
    let layer = TemporalConv::<f64>::new(2, 3, geom, true, &mut rng);
    let x = filled(&[2, 2, 7, 3], 1);
    let weight = layer.weight.tensor().to_array();
    let bias = layer.bias.as_ref().unwrap().tensor().to_array();
    let y = layer.forward(&Tensor::from_array(x.clone()));
    let expected = reference::temporal_conv_forward(
        x.view().into_dimensionality().unwrap(),
        weight.view().into_dimensionality().unwrap(),
        &geom,
    );
    for ((idx, &value), e) in y.to_array().indexed_iter().zip(expected.iter()) {
        assert!((value - (e + bias[[idx[1]]])).abs() < 1e-12);
    }
    // Differentiate the layer itself with respect to its input and its installed parameters.
    let params = layer.parameters();
    let f = |xs: &[Tensor<f64>]| {
        for ((_, p), t) in params.iter().zip(&xs[1..]) {
            p.set_tensor(t.clone());
        }
        layer.forward(&xs[0]).tanh()
    };
    check_gradients(f, &[x.clone(), weight.clone(), bias.clone()], 1e-6, 1e-6, 1e-8).unwrap();
    check_second_order(f, &[x, weight, bias], 1e-5, 1e-5, 1e-7).unwrap();
}

#[test]
fn upsampling_known_values() {
    let x = Tensor::from_array(array![1.0f64, 2.0, 4.0].into_shape_with_order(IxDyn(&[1, 1, 3, 1])).unwrap());
    let nearest = TemporalUpsample::new(2, UpsampleMode::Nearest).forward(&x);
    assert_eq!(nearest.to_vec(), vec![1.0, 1.0, 2.0, 2.0, 4.0, 4.0]);
    // PyTorch: F.interpolate(torch.tensor([[[1., 2., 4.]]]), scale_factor=2, mode="linear")
    // = [1.0, 1.25, 1.75, 2.5, 3.5, 4.0].
    let linear = TemporalUpsample::new(2, UpsampleMode::Linear).forward(&x);
    let expected = [1.0, 1.25, 1.75, 2.5, 3.5, 4.0];
    assert!(
        linear.to_vec().iter().zip(expected).all(|(a, b)| (a - b).abs() < 1e-12),
        "{:?}",
        linear.to_vec()
    );
    // Factor 3, linear: source positions (t + 0.5) / 3 - 0.5.
    let linear3 = TemporalUpsample::new(3, UpsampleMode::Linear).forward(&x);
    let expected3 = [1.0, 1.0, 4.0 / 3.0, 5.0 / 3.0, 2.0, 8.0 / 3.0, 10.0 / 3.0, 4.0, 4.0];
    assert!(
        linear3.to_vec().iter().zip(expected3).all(|(a, b)| (a - b).abs() < 1e-12),
        "{:?}",
        linear3.to_vec()
    );
}

#[test]
fn pooling_known_values() {
    let x = Tensor::from_array(
        array![1.0f64, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0].into_shape_with_order(IxDyn(&[1, 1, 7, 1])).unwrap(),
    );
    assert_eq!(TemporalAvgPool::new(2, 2).forward(&x).to_vec(), vec![1.5, 3.5, 5.5]);
    assert_eq!(TemporalAvgPool::new(3, 2).forward(&x).to_vec(), vec![2.0, 4.0, 6.0]);
    assert_eq!(TemporalAvgPool::downsample(3).forward(&x).to_vec(), vec![1.0, 4.0, 7.0]);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(6))]

    #[test]
    fn resampling_layers_first_and_second_order(t_in in 2usize..6, factor in 1usize..4, window in 1usize..3, seed in 0u64..50) {
        let inputs = [filled(&[2, 2, t_in, 2], seed)];
        for mode in [UpsampleMode::Nearest, UpsampleMode::Linear] {
            let up = TemporalUpsample::new(factor, mode);
            let f = move |xs: &[Tensor<f64>]| up.forward(&xs[0]).tanh();
            check_gradients(f, &inputs, 1e-6, 1e-6, 1e-8).map_err(TestCaseError::fail)?;
            check_second_order(f, &inputs, 1e-5, 1e-5, 1e-7).map_err(TestCaseError::fail)?;
        }
        let pool = TemporalAvgPool::new(window.min(t_in), factor);
        let f = move |xs: &[Tensor<f64>]| pool.forward(&xs[0]).tanh();
        check_gradients(f, &inputs, 1e-6, 1e-6, 1e-8).map_err(TestCaseError::fail)?;
        check_second_order(f, &inputs, 1e-5, 1e-5, 1e-7).map_err(TestCaseError::fail)?;
    }
}

#[test]
#[should_panic(expected = "temporal_conv_forward: weight [3, 4, 3] does not fit input [1, 2, 5, 1]")]
fn shape_misuse_names_the_op_and_both_shapes() {
    let x = Tensor::<f64>::zeros(&[1, 2, 5, 1]);
    let w = Tensor::<f64>::zeros(&[3, 4, 3]);
    let _ = temporal_conv(&x, &w, ConvGeometry::new(3, 1, 1, 1));
}
