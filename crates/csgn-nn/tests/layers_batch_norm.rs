//! The fused batch-norm primitives: values against the composed formula and nested loops, first- and
//! second-order gradient checks of each primitive of the closed set (so the rules of the rules are
//! checked too), and bitwise results for any thread count.

use csgn_nn::Tensor;
use csgn_nn::gradcheck::{check_gradients, check_second_order};
use csgn_nn::kernels::batch_norm::reference;
use csgn_nn::nn::{
    BatchNorm, Module, batch_norm, batch_norm_input_grad, batch_norm_param_grad, channel_affine,
};
use ndarray::{ArrayD, Dimension, IxDyn};
use proptest::prelude::*;

const EPS: f64 = 1e-5;

fn filled(shape: &[usize], seed: u64) -> ArrayD<f64> {
    ArrayD::from_shape_fn(IxDyn(shape), |i| {
        let flat: usize = i.slice().iter().fold(0, |acc, &d| acc * 31 + d);
        (((flat as u64).wrapping_mul(2_654_435_761).wrapping_add(seed * 97) % 1000) as f64) / 500.0 - 1.0
    })
}

/// Batch norm composed from elementwise ops and reductions (the formula the fused primitive replaces).
fn composed(x: &Tensor<f64>, gamma: &Tensor<f64>, beta: &Tensor<f64>) -> Tensor<f64> {
    let axes: Vec<usize> = (0..x.ndim()).filter(|&a| a != 1).collect();
    let mut shape = vec![1; x.ndim()];
    shape[1] = x.shape()[1];
    let centred = x.sub(&x.mean(&axes, true));
    let var = centred.square().mean(&axes, true);
    centred.div(&var.add_scalar(EPS).sqrt()).mul(&gamma.reshape(&shape)).add(&beta.reshape(&shape))
}

fn close(a: &ArrayD<f64>, b: &ArrayD<f64>, tol: f64) -> bool {
    a.shape() == b.shape() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol * (1.0 + y.abs()))
}

#[test]
fn fused_matches_composed_values_and_gradients() {
    for shape in [vec![4, 3, 5, 2], vec![6, 2], vec![3, 4, 7]] {
        let n_channels = shape[1];
        let x = Tensor::parameter(filled(&shape, 1).mapv(|v| 3.0 * v + 0.5));
        let gamma = Tensor::parameter(filled(&[n_channels], 2).mapv(|v| 1.0 + v));
        let beta = Tensor::parameter(filled(&[n_channels], 3));
        let w = Tensor::from_array(filled(&shape, 4));
        let fused = batch_norm(&x, &gamma, &beta, EPS);
        let slow = composed(&x, &gamma, &beta);
        assert!(close(&fused.to_array(), &slow.to_array(), 1e-12), "values {shape:?}");
        let params = [x.clone(), gamma.clone(), beta.clone()];
        let g_fused = csgn_nn::grad(&[fused.mul(&w).sum_all()], &params, None, false);
        let g_slow = csgn_nn::grad(&[slow.mul(&w).sum_all()], &params, None, false);
        for (a, b) in g_fused.iter().zip(&g_slow) {
            assert!(close(&a.as_ref().unwrap().to_array(), &b.as_ref().unwrap().to_array(), 1e-10));
        }
        // The primitives against the nested-loop references.
        let gamma_v = gamma.to_vec();
        let y_ref = reference::forward(x.view(), &gamma_v, &beta.to_vec(), EPS);
        assert!(close(&fused.to_array(), &y_ref, 1e-12));
        let sums = batch_norm_param_grad(&x, &w, EPS).to_array();
        assert!(close(&sums, &reference::param_sums(x.view(), w.view(), EPS).into_dyn(), 1e-11));
        let gx = batch_norm_input_grad(&x, &gamma, &w, EPS).to_array();
        assert!(close(&gx, &reference::input_grad(x.view(), &gamma_v, w.view(), EPS), 1e-11));
    }
}

#[test]
fn layer_uses_the_fused_primitive_in_training_mode() {
    let bn = BatchNorm::<f64>::new(3);
    let x = Tensor::parameter(filled(&[2, 3, 4], 5));
    let y = bn.forward(&x);
    assert_eq!(y.op_name(), Some("batch_norm"));
    let expected = composed(&x, &bn.weight.tensor(), &bn.bias.tensor());
    assert!(close(&y.to_array(), &expected.to_array(), 1e-12));
    assert_eq!(bn.parameters().len(), 2);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(6))]

    #[test]
    fn batch_norm_first_and_second_order(n in 2usize..4, c in 1usize..3, s in 1usize..4, seed in 0u64..1000) {
        let inputs = [
            filled(&[n, c, s], seed).mapv(|v| 2.0 * v),
            filled(&[c], seed + 1).mapv(|v| 1.0 + 0.5 * v),
            filled(&[c], seed + 2),
        ];
        let f = |xs: &[Tensor<f64>]| batch_norm(&xs[0], &xs[1], &xs[2], EPS).tanh();
        check_gradients(f, &inputs, 1e-6, 1e-5, 1e-7).map_err(TestCaseError::fail)?;
        check_second_order(f, &inputs, 1e-5, 1e-4, 1e-6).map_err(TestCaseError::fail)?;
    }

    #[test]
    fn param_grad_first_and_second_order(n in 2usize..4, c in 1usize..3, s in 1usize..4, seed in 0u64..1000) {
        let inputs = [filled(&[n, c, s], seed).mapv(|v| 2.0 * v), filled(&[n, c, s], seed + 1)];
        let f = |xs: &[Tensor<f64>]| batch_norm_param_grad(&xs[0], &xs[1], EPS).tanh();
        check_gradients(f, &inputs, 1e-6, 1e-5, 1e-7).map_err(TestCaseError::fail)?;
        check_second_order(f, &inputs, 1e-5, 1e-4, 1e-6).map_err(TestCaseError::fail)?;
    }

    #[test]
    fn channel_affine_first_and_second_order(n in 1usize..4, c in 1usize..3, s in 1usize..4, seed in 0u64..1000) {
        let inputs = [
            filled(&[n, c, s], seed).mapv(|v| 2.0 * v),
            filled(&[c], seed + 1).mapv(|v| 1.0 + 0.5 * v),
            filled(&[c], seed + 2),
        ];
        let f = |xs: &[Tensor<f64>]| channel_affine(&xs[0], &xs[1], &xs[2]).tanh();
        check_gradients(f, &inputs, 1e-6, 1e-5, 1e-7).map_err(TestCaseError::fail)?;
        check_second_order(f, &inputs, 1e-5, 1e-4, 1e-6).map_err(TestCaseError::fail)?;
    }

    #[test]
    fn input_grad_first_and_second_order(n in 2usize..4, c in 1usize..3, s in 1usize..4, seed in 0u64..1000) {
        let inputs = [
            filled(&[n, c, s], seed).mapv(|v| 2.0 * v),
            filled(&[c], seed + 1).mapv(|v| 1.0 + 0.5 * v),
            filled(&[n, c, s], seed + 2),
        ];
        let f = |xs: &[Tensor<f64>]| batch_norm_input_grad(&xs[0], &xs[1], &xs[2], EPS).tanh();
        check_gradients(f, &inputs, 1e-6, 1e-5, 1e-7).map_err(TestCaseError::fail)?;
        check_second_order(f, &inputs, 1e-5, 1e-4, 1e-6).map_err(TestCaseError::fail)?;
    }
}

#[test]
fn eval_mode_is_the_running_statistics_affine_map() {
    let mut bn = BatchNorm::<f64>::new(3);
    bn.weight.set(filled(&[3], 4).mapv(|v| 1.0 + v));
    bn.bias.set(filled(&[3], 5));
    bn.running_mean.set(filled(&[3], 6));
    bn.running_var.set(filled(&[3], 7).mapv(|v| 1.5 + v));
    bn.set_training(false);
    let x = filled(&[2, 3, 4, 5], 8);
    let y = bn.forward(&Tensor::from_array(x.clone()));
    assert_eq!(y.op_name(), Some("channel_affine"), "one fused pass, differentiable in gamma and beta");
    let (gamma, beta, mean, var) = (
        bn.weight.tensor().to_array(),
        bn.bias.tensor().to_array(),
        bn.running_mean.get(),
        bn.running_var.get(),
    );
    let expected = ArrayD::from_shape_fn(x.raw_dim(), |i| {
        let c = i[1];
        gamma[c] * (x[&i] - mean[c]) / (var[c] + EPS).sqrt() + beta[c]
    });
    assert!(close(&y.to_array(), &expected, 1e-12));
    assert_eq!(bn.running_mean.get(), mean, "eval mode leaves the statistics alone");
}

/// A batch norm whose input gradient is penalised (second order), in f32, large enough for the
/// parallel paths: values and gradients as bits.
fn penalised_batch_norm() -> Vec<Vec<u32>> {
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let x = Tensor::<f32>::randn(&[8, 5, 40, 25], &mut rng).requires_grad_();
    let gamma = Tensor::<f32>::randn(&[5], &mut rng).requires_grad_();
    let beta = Tensor::<f32>::randn(&[5], &mut rng).requires_grad_();
    let y = batch_norm(&x, &gamma, &beta, EPS).tanh();
    let gx = csgn_nn::grad(&[y.sum_all()], std::slice::from_ref(&x), None, true)[0].clone().unwrap();
    let penalty = gx.square().sum_all();
    let mut out = vec![y.to_vec()];
    out.extend(penalty.backward_wrt(&[x, gamma, beta]).iter().map(Tensor::to_vec));
    out.into_iter().map(|v| v.iter().map(|x| x.to_bits()).collect()).collect()
}

#[test]
fn batch_norm_bits_do_not_depend_on_the_thread_count() {
    let run = |threads| {
        rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(penalised_batch_norm)
    };
    assert_eq!(run(1), run(2));
    assert_eq!(run(2), run(3));
}

#[test]
#[should_panic(expected = "batch_norm: gamma [3] does not have one entry per channel of input [2, 4, 5]")]
fn shape_misuse_names_the_op_and_the_shapes() {
    let x = Tensor::<f64>::zeros(&[2, 4, 5]);
    let _ = batch_norm(&x, &Tensor::ones(&[3]), &Tensor::zeros(&[4]), EPS);
}

/// One rank's results of a synchronised batch norm on its slice: output, input gradient, parameter
/// gradients, running statistics and the second-order `d <dL/dgamma, v> / dx`.
struct RankResult {
    y: ArrayD<f64>,
    gx: ArrayD<f64>,
    g_gamma: ArrayD<f64>,
    g_beta: ArrayD<f64>,
    running: (ArrayD<f64>, ArrayD<f64>),
    second: ArrayD<f64>,
}

/// Batch norm on `x` with the output weights `w` over the ranks of `comm` (`None`: one process).
fn batch_norm_rank(x: &ArrayD<f64>, w: &ArrayD<f64>, comm: Option<&csgn_nn::Communicator>) -> RankResult {
    let n_channels = x.shape()[1];
    let mut layer = BatchNorm::<f64>::new(n_channels);
    layer.weight.set(filled(&[n_channels], 2).mapv(|v| 1.0 + v));
    layer.bias.set(filled(&[n_channels], 3));
    layer.set_communicator(comm);
    let xt = Tensor::parameter(x.clone());
    let y = layer.forward(&xt);
    let loss = y.mul(&Tensor::from_array(w.clone())).sum_all();
    let params = [xt.clone(), layer.weight.tensor(), layer.bias.tensor()];
    let g = csgn_nn::grad(std::slice::from_ref(&loss), &params, None, false);
    let get = |i: usize| g[i].as_ref().expect("a gradient").to_array();
    let g_gamma = csgn_nn::grad(&[loss], &[layer.weight.tensor()], None, true)[0].clone().expect("dL/dgamma");
    let v = Tensor::from_array(filled(&[n_channels], 5));
    let second = csgn_nn::grad(&[g_gamma.mul(&v).sum_all()], &[xt], None, false)[0]
        .as_ref()
        .expect("second order")
        .to_array();
    RankResult {
        y: y.to_array(),
        gx: get(0),
        g_gamma: get(1),
        g_beta: get(2),
        running: (layer.running_mean.get(), layer.running_var.get()),
        second,
    }
}

#[test]
fn synchronised_batch_norm_over_ranks_is_the_whole_batch_norm() {
    let shape = [6, 3, 5, 2];
    let x = filled(&shape, 11).mapv(|v| 2.0 * v + 0.3);
    let w = filled(&shape, 12);
    let whole = batch_norm_rank(&x, &w, None);
    for ranks in [2usize, 3] {
        let per = shape[0] / ranks;
        let comms = csgn_nn::ThreadGroup::ranks(ranks);
        let results: Vec<RankResult> = std::thread::scope(|s| {
            let handles: Vec<_> = comms
                .iter()
                .enumerate()
                .map(|(r, comm)| {
                    let slice = |a: &ArrayD<f64>| {
                        a.slice_axis(ndarray::Axis(0), (r * per..(r + 1) * per).into()).to_owned()
                    };
                    let (xs, ws) = (slice(&x), slice(&w));
                    s.spawn(move || batch_norm_rank(&xs, &ws, Some(comm)))
                })
                .collect();
            handles.into_iter().map(|h| h.join().expect("rank thread")).collect()
        });
        let cut = |a: &ArrayD<f64>, r: usize| {
            a.slice_axis(ndarray::Axis(0), (r * per..(r + 1) * per).into()).to_owned()
        };
        let (mut g_gamma, mut g_beta) = (ArrayD::zeros(IxDyn(&[3])), ArrayD::zeros(IxDyn(&[3])));
        for (r, result) in results.iter().enumerate() {
            // The statistics are gathered over the samples in order: bitwise the whole batch's.
            assert_eq!(result.y, cut(&whole.y, r), "{ranks} ranks, rank {r}: output");
            assert_eq!(result.gx, cut(&whole.gx, r), "{ranks} ranks, rank {r}: input gradient");
            assert_eq!(result.running, whole.running, "{ranks} ranks, rank {r}: running statistics");
            assert!(
                close(&result.second, &cut(&whole.second, r), 1e-10),
                "{ranks} ranks, rank {r}: second order"
            );
            g_gamma += &result.g_gamma;
            g_beta += &result.g_beta;
        }
        // Parameter gradients are each rank's own sums; over the ranks they add up to the batch's.
        assert!(close(&g_gamma, &whole.g_gamma, 1e-12), "{ranks} ranks: gamma");
        assert!(close(&g_beta, &whole.g_beta, 1e-12), "{ranks} ranks: beta");
        assert!(!close(&results[0].g_beta, &whole.g_beta, 1e-3), "one rank's sums are not the batch's");
    }
}

#[test]
#[should_panic(expected = "second derivatives of batch norm synchronised over ranks")]
fn synchronised_batch_norm_refuses_the_composed_second_order_terms() {
    // Both ranks reach the check before any gather, so neither waits for the other.
    let comms = csgn_nn::ThreadGroup::ranks(2);
    std::thread::scope(|s| {
        let handles: Vec<_> = comms
            .iter()
            .map(|comm| {
                s.spawn(move || {
                    let x = Tensor::parameter(filled(&[2, 2, 3], 7));
                    let mut layer = BatchNorm::<f64>::new(2);
                    layer.set_communicator(Some(comm));
                    let y = layer.forward(&x);
                    let gx = csgn_nn::grad(&[y.square().sum_all()], std::slice::from_ref(&x), None, true)[0]
                        .clone()
                        .expect("first order");
                    csgn_nn::grad(&[gx.square().sum_all()], &[x], None, false);
                })
            })
            .collect();
        let panicked = handles.into_iter().filter_map(|h| h.join().err()).next();
        if let Some(payload) = panicked {
            std::panic::resume_unwind(payload);
        }
    });
}
