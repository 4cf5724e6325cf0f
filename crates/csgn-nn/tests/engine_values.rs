//! Known forward values of the ops, and determinism of values and gradients.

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
fn elementwise_values() {
    let x = t(&[-1.0, 0.0, 2.0], &[3]);
    assert_eq!(x.relu().to_vec(), vec![0.0, 0.0, 2.0]);
    assert_eq!(x.leaky_relu(0.2).to_vec(), vec![-0.2, 0.0, 2.0]);
    assert_eq!(x.abs().to_vec(), vec![1.0, 0.0, 2.0]);
    assert_close(&x.sigmoid().to_vec(), &[0.2689414213699951, 0.5, 0.8807970779778823], 1e-15);
    assert_close(&x.tanh().to_vec(), &[-0.7615941559557649, 0.0, 0.9640275800758169], 1e-15);
    assert_close(&x.exp().to_vec(), &[0.36787944117144233, 1.0, 7.38905609893065], 1e-14);
    let p = t(&[1.0, 4.0, 9.0], &[3]);
    assert_eq!(p.sqrt().to_vec(), vec![1.0, 2.0, 3.0]);
    assert_eq!(p.pow(1.5).to_vec(), vec![1.0, 8.0, 27.0]);
    assert_eq!(p.log().to_vec()[0], 0.0);
    assert_eq!(p.div(&t(&[2.0], &[1])).to_vec(), vec![0.5, 2.0, 4.5]);
    assert_eq!((&p - &x).to_vec(), vec![2.0, 4.0, 7.0]);
}

#[test]
fn reductions_and_shapes() {
    let x = t(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0], &[2, 3]);
    assert_eq!(x.sum(&[0], false).to_vec(), vec![5.0, 7.0, 9.0]);
    assert_eq!(x.sum(&[1], true).shape(), &[2, 1]);
    assert_eq!(x.mean(&[1], false).to_vec(), vec![2.0, 5.0]);
    assert_eq!(x.sum_all().item(), 21.0);
    assert_eq!(x.transpose(0, 1).to_vec(), vec![1.0, 4.0, 2.0, 5.0, 3.0, 6.0]);
    assert_eq!(x.slice(1, 0, 3, 2).to_vec(), vec![1.0, 3.0, 4.0, 6.0]);
    assert_eq!(x.pad(1, 1, 0).to_vec(), vec![0.0, 1.0, 2.0, 3.0, 0.0, 4.0, 5.0, 6.0]);
    assert_eq!(t(&[1.0, 2.0], &[2]).embed(0, 4, 1, 2).to_vec(), vec![0.0, 1.0, 0.0, 2.0]);
    assert_eq!(x.index_select(1, &[2, 0, 2]).to_vec(), vec![3.0, 1.0, 3.0, 6.0, 4.0, 6.0]);
    assert_eq!(x.scatter_add(1, &[1, 1, 0], 2).to_vec(), vec![3.0, 3.0, 6.0, 9.0]);
    assert_eq!(Tensor::concat(&[x.clone(), x.slice(0, 0, 1, 1)], 0).shape(), &[3, 3]);
    assert_eq!(Tensor::stack(&[x.clone(), x.clone()], 1).shape(), &[2, 2, 3]);
    assert_eq!(x.broadcast_to(&[4, 2, 3]).sum_to(&[2, 3]).to_vec(), x.mul_scalar(4.0).to_vec());
    assert_eq!(x.norm2(&[1], false).to_vec(), vec![14f64.sqrt(), 77f64.sqrt()]);
}

#[test]
fn matmul_values() {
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
