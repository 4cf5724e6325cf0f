//! Known forward values: one row per primitive in a table checked against the engine's list of
//! primitives, the values of composed ops, and determinism of values and gradients.

use csgn_nn::kernels::ConvGeometry;
use csgn_nn::nn::{
    batch_norm, batch_norm_input_grad, batch_norm_param_grad, channel_affine, graph_aggregate,
    graph_aggregate_transpose, graph_aggregate_weight_grad, temporal_conv, temporal_conv_transpose,
    temporal_conv_weight_grad,
};
use csgn_nn::{NnError, Tensor, grad};
use ndarray::{ArrayD, IxDyn, array};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn t(values: &[f64], shape: &[usize]) -> Tensor<f64> {
    Tensor::from_vec(values.to_vec(), shape).unwrap()
}

fn assert_close(actual: &[f64], expected: &[f64], tol: f64) {
    assert_eq!(actual.len(), expected.len(), "lengths differ: {actual:?} vs {expected:?}");
    for (a, e) in actual.iter().zip(expected) {
        assert!((a - e).abs() <= tol, "{actual:?} vs {expected:?}");
    }
}

/// A parameter, so that every op on it is recorded and reports its name.
fn p(values: &[f64], shape: &[usize]) -> Tensor<f64> {
    t(values, shape).requires_grad_()
}

/// One row per primitive: the name the recorded op reports, its result on small parameters and the
/// value worked out by hand.
fn primitive_table() -> Vec<(&'static str, Tensor<f64>, Vec<f64>)> {
    let a = p(&[1.0, 4.0, 9.0], &[3]);
    let b = p(&[-1.0, 0.0, 2.0], &[3]);
    let m = p(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0], &[2, 3]);
    let square = p(&[1.0, 2.0, 3.0, 4.0], &[2, 2]);
    // A temporal convolution with kernel (1, 10) over the sequence (1, 2, 3).
    let geom = ConvGeometry::new(2, 1, 0, 1);
    let seq = p(&[1.0, 2.0, 3.0], &[1, 1, 3, 1]);
    let kernel = p(&[1.0, 10.0], &[1, 1, 2]);
    let seq_grad = p(&[1.0, 2.0], &[1, 1, 2, 1]);
    // A graph aggregation of two vertices into one with weights (3, 4).
    let groups = p(&[1.0, 2.0], &[1, 1, 1, 1, 2]);
    let partition = p(&[3.0, 4.0], &[1, 2, 1]);
    let vertex_grad = p(&[2.0], &[1, 1, 1, 1]);
    // One channel of four samples with mean 1 and variance 1 (xhat = -1, -1, 1, 1).
    let batch = p(&[0.0, 0.0, 2.0, 2.0], &[4, 1]);
    let batch_grad = p(&[1.0, 2.0, 3.0, 5.0], &[4, 1]);
    let (gamma, beta) = (p(&[2.0], &[1]), p(&[1.0], &[1]));
    vec![
        ("add", a.add(&b), vec![0.0, 4.0, 11.0]),
        ("sub", a.sub(&b), vec![2.0, 4.0, 7.0]),
        ("mul", a.mul(&b), vec![-1.0, 0.0, 18.0]),
        ("div", a.div(&p(&[2.0], &[1])), vec![0.5, 2.0, 4.5]),
        ("neg", b.neg(), vec![1.0, 0.0, -2.0]),
        ("exp", b.exp(), vec![0.36787944117144233, 1.0, 7.38905609893065]),
        ("log", a.log(), vec![0.0, 1.3862943611198906, 2.1972245773362196]),
        ("sqrt", a.sqrt(), vec![1.0, 2.0, 3.0]),
        ("pow", a.pow(1.5), vec![1.0, 8.0, 27.0]),
        ("tanh", b.tanh(), vec![-0.7615941559557649, 0.0, 0.9640275800758169]),
        ("leaky_relu", b.leaky_relu(0.2), vec![-0.2, 0.0, 2.0]),
        ("leaky_relu_mask", a.leaky_relu_mask(&b, 0.5), vec![0.5, 2.0, 9.0]),
        ("sum", m.sum(&[0], false), vec![5.0, 7.0, 9.0]),
        ("broadcast_to", p(&[1.0, 2.0], &[2, 1]).broadcast_to(&[2, 2]), vec![1.0, 1.0, 2.0, 2.0]),
        ("reshape", m.reshape(&[3, 2]), vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]),
        ("permute", m.permute(&[1, 0]), vec![1.0, 4.0, 2.0, 5.0, 3.0, 6.0]),
        ("slice", m.slice(1, 0, 3, 2), vec![1.0, 3.0, 4.0, 6.0]),
        ("embed", p(&[1.0, 2.0], &[2]).embed(0, 4, 1, 2), vec![0.0, 1.0, 0.0, 2.0]),
        ("concat", Tensor::concat(&[a.clone(), b.clone()], 0), vec![1.0, 4.0, 9.0, -1.0, 0.0, 2.0]),
        ("index_select", m.index_select(1, &[2, 0, 2]), vec![3.0, 1.0, 3.0, 6.0, 4.0, 6.0]),
        ("scatter_add", m.scatter_add(1, &[1, 1, 0], 2), vec![3.0, 3.0, 6.0, 9.0]),
        ("matmul", square.matmul(&square), vec![7.0, 10.0, 15.0, 22.0]),
        ("temporal_conv", temporal_conv(&seq, &kernel, geom), vec![21.0, 32.0]),
        (
            "temporal_conv_transpose",
            temporal_conv_transpose(&seq_grad, &kernel, geom, 3),
            vec![1.0, 12.0, 20.0],
        ),
        ("temporal_conv_weight_grad", temporal_conv_weight_grad(&seq, &seq_grad, geom), vec![5.0, 8.0]),
        ("graph_aggregate", graph_aggregate(&groups, &partition), vec![11.0]),
        ("graph_aggregate_transpose", graph_aggregate_transpose(&vertex_grad, &partition), vec![6.0, 8.0]),
        ("graph_aggregate_weight_grad", graph_aggregate_weight_grad(&groups, &vertex_grad), vec![2.0, 4.0]),
        ("batch_norm", batch_norm(&batch, &gamma, &beta, 0.0), vec![-1.0, -1.0, 3.0, 3.0]),
        // Rows `sum g` and `sum g xhat`.
        ("batch_norm_param_grad", batch_norm_param_grad(&batch, &batch_grad, 0.0), vec![11.0, 5.0]),
        // `gamma (g - mean(g) - xhat mean(g xhat))` with `mean(g) = 2.75`, `mean(g xhat) = 1.25`.
        (
            "batch_norm_input_grad",
            batch_norm_input_grad(&batch, &gamma, &batch_grad, 0.0),
            vec![-1.0, 1.0, -2.0, 2.0],
        ),
        ("channel_affine", channel_affine(&p(&[1.0, 2.0], &[2, 1]), &p(&[3.0], &[1]), &beta), vec![4.0, 7.0]),
    ]
}

#[test]
fn every_primitive_has_a_known_value() {
    let table = primitive_table();
    for (name, value, expected) in &table {
        assert_eq!(value.op_name(), Some(*name), "the row of {name} records another op");
        assert_close(&value.to_vec(), expected, 1e-14);
    }
    let mut covered: Vec<&str> = table.iter().map(|row| row.0).collect();
    covered.sort_unstable();
    let mut primitives = csgn_nn::ops::primitive_names();
    primitives.sort_unstable();
    let missing: Vec<&str> = primitives.iter().copied().filter(|name| !covered.contains(name)).collect();
    let unknown: Vec<&str> = covered.iter().copied().filter(|name| !primitives.contains(name)).collect();
    assert!(missing.is_empty(), "primitives without a row in the table: {missing:?}");
    assert!(unknown.is_empty(), "rows for names that are not primitives: {unknown:?}");
    assert_eq!(covered, primitives, "a primitive's name or row appears twice");
}

#[test]
fn softmax_and_log_softmax_of_a_known_vector() {
    let x = t(&[1.0, 2.0, 3.0], &[3]);
    assert_close(
        &x.softmax(0).to_vec(),
        &[0.09003057317038046, 0.24472847105479767, 0.6652409557748219],
        1e-15,
    );
    assert_close(
        &x.log_softmax(0).to_vec(),
        &[-2.4076059644443806, -1.4076059644443804, -0.4076059644443803],
        1e-14,
    );
    // Stable for large logits.
    let big = t(&[1000.0, 1001.0, 1002.0], &[3]);
    assert_close(&big.softmax(0).to_vec(), &x.softmax(0).to_vec(), 1e-15);
}

#[test]
fn cross_entropy_of_known_logits() {
    let logits = t(&[1.0, 2.0, 3.0, 1.0, 0.0, -1.0], &[2, 3]);
    let ce = logits.cross_entropy(&[2, 1]).unwrap();
    assert_close(&[ce.item()], &[(0.4076059644443803 + 1.4076059644443804) / 2.0], 1e-14);
    assert!(matches!(
        logits.cross_entropy(&[2, 3]),
        Err(NnError::TargetOutOfRange { row: 1, target: 3, .. })
    ));
    assert!(matches!(logits.cross_entropy(&[2]), Err(NnError::TargetCount { .. })));
}

#[test]
fn composed_elementwise_values() {
    let x = t(&[-1.0, 0.0, 2.0], &[3]);
    assert_eq!(x.relu().to_vec(), vec![0.0, 0.0, 2.0]);
    assert_eq!(x.abs().to_vec(), vec![1.0, 0.0, 2.0]);
    assert_close(&x.sigmoid().to_vec(), &[0.2689414213699951, 0.5, 0.8807970779778823], 1e-15);
    let p = t(&[1.0, 4.0, 9.0], &[3]);
    assert_eq!((&p - &x).to_vec(), vec![2.0, 4.0, 7.0]);
    assert_eq!(p.square().to_vec(), vec![1.0, 16.0, 81.0]);
    assert_close(&p.reciprocal().to_vec(), &[1.0, 0.25, 1.0 / 9.0], 1e-16);
}

#[test]
fn composed_reductions_and_shapes() {
    let x = t(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0], &[2, 3]);
    assert_eq!(x.sum(&[1], true).shape(), &[2, 1]);
    assert_eq!(x.mean(&[1], false).to_vec(), vec![2.0, 5.0]);
    assert_eq!(x.sum_all().item(), 21.0);
    assert_eq!(x.transpose(0, 1).to_vec(), vec![1.0, 4.0, 2.0, 5.0, 3.0, 6.0]);
    assert_eq!(x.pad(1, 1, 0).to_vec(), vec![0.0, 1.0, 2.0, 3.0, 0.0, 4.0, 5.0, 6.0]);
    assert_eq!(Tensor::concat(&[x.clone(), x.slice(0, 0, 1, 1)], 0).shape(), &[3, 3]);
    assert_eq!(Tensor::stack(&[x.clone(), x.clone()], 1).shape(), &[2, 2, 3]);
    assert_eq!(x.broadcast_to(&[4, 2, 3]).sum_to(&[2, 3]).to_vec(), x.mul_scalar(4.0).to_vec());
    assert_eq!(x.norm2(&[1], false).to_vec(), vec![14f64.sqrt(), 77f64.sqrt()]);
}

#[test]
fn matmul_values_with_a_broadcast_batch() {
    let a = Tensor::<f64>::from_array(array![[1.0, 2.0], [3.0, 4.0]].into_dyn());
    let b = Tensor::<f64>::from_array(array![[5.0, 6.0], [7.0, 8.0]].into_dyn());
    assert_eq!(a.matmul(&b).to_vec(), vec![19.0, 22.0, 43.0, 50.0]);
    let batch = Tensor::stack(&[a.clone(), b.clone()], 0);
    assert_eq!(batch.matmul(&a).to_vec(), vec![7.0, 10.0, 15.0, 22.0, 23.0, 34.0, 31.0, 46.0]);
}

#[test]
fn dropout_scales_and_respects_eval_mode() {
    let x = Tensor::<f64>::ones(&[1000]);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let y = x.dropout(0.25, true, &mut rng).unwrap();
    let kept = y.to_vec().iter().filter(|&&v| v != 0.0).count();
    assert!(y.to_vec().iter().all(|&v| v == 0.0 || (v - 4.0 / 3.0).abs() < 1e-15));
    assert!((650..850).contains(&kept), "kept {kept}");
    assert_eq!(x.dropout(0.25, false, &mut rng).unwrap().to_vec(), x.to_vec());
    assert!(matches!(x.dropout(1.0, true, &mut rng), Err(NnError::BadProbability { .. })));
}

/// A computation over tensors large enough for the parallel kernels, returning values and gradients.
fn big_computation() -> (Vec<f32>, Vec<Vec<f32>>) {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let x = Tensor::<f32>::randn(&[8, 16, 32, 25], &mut rng).requires_grad_();
    let w = Tensor::<f32>::randn(&[25, 25], &mut rng).requires_grad_();
    let v = Tensor::<f32>::randn(&[16, 64], &mut rng).requires_grad_();
    let h = x.matmul(&w).tanh().permute(&[0, 2, 3, 1]).matmul(&v).leaky_relu(0.2);
    let out = h.softmax(3).mul(&h).sum(&[0, 1], false).sum_squares(&[0], false).sum_all();
    let params = [x, w, v];
    let grads = grad(std::slice::from_ref(&out), &params, None, true);
    let penalty = grads[0].as_ref().unwrap().square().mean_all();
    let second = penalty.backward_wrt(&params[1..]);
    let mut all: Vec<Vec<f32>> = grads.iter().map(|g| g.as_ref().unwrap().to_vec()).collect();
    all.extend(second.iter().map(Tensor::to_vec));
    (out.to_vec(), all)
}

#[test]
fn same_computation_twice_is_bitwise_identical() {
    let (v1, g1) = big_computation();
    let (v2, g2) = big_computation();
    assert_eq!(
        v1.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        v2.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    );
    for (a, b) in g1.iter().zip(&g2) {
        assert!(a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()));
    }
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap().install(big_computation);
    let two = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap().install(big_computation);
    assert_eq!(one.0, two.0);
    for (a, b) in one.1.iter().zip(&two.1) {
        assert!(a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()));
    }
}

#[test]
fn large_sums_are_accurate() {
    let x = Tensor::<f64>::from_array(ArrayD::from_elem(IxDyn(&[300, 200]), 0.1));
    assert!((x.sum_all().item() - 6000.0).abs() < 1e-9);
    assert_close(&x.sum(&[0], false).to_vec()[..2], &[30.0, 30.0], 1e-11);
}
