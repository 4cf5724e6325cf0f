//! Engine behaviour: recording, grad mode, accumulation, create_graph, determinism, panics.

use csgn_nn::{Tensor, grad, no_grad};
use ndarray::{ArrayD, IxDyn, array};

fn param(values: &[f64], shape: &[usize]) -> Tensor<f64> {
    Tensor::parameter(ArrayD::from_shape_vec(IxDyn(shape), values.to_vec()).unwrap())
}

#[test]
fn no_grad_records_nothing() {
    let x = param(&[1.0, 2.0], &[2]);
    let y = no_grad(|| x.exp().mul(&x).sum_all());
    assert!(!y.requires_grad());
    assert!(y.is_leaf());
    assert!(grad(&[y], &[x], None, false)[0].is_none());
}

#[test]
fn constants_record_nothing() {
    let c = Tensor::<f64>::from_array(array![1.0, 2.0].into_dyn());
    let y = c.exp().sum_all();
    assert!(y.is_leaf());
    assert!(!y.requires_grad());
}

#[test]
fn ops_on_parameters_are_recorded() {
    let x = param(&[1.0, 2.0], &[2]);
    let y = x.exp();
    assert!(y.requires_grad());
    assert_eq!(y.op_name(), Some("exp"));
    assert_eq!(y.op_inputs()[0].id(), x.id());
}

#[test]
fn tensor_used_twice_gets_summed_gradient() {
    // f = sum(x * x + x), df/dx = 2x + 1.
    let x = param(&[1.0, -2.0, 3.0], &[3]);
    let f = x.mul(&x).add(&x).sum_all();
    let g = f.backward_wrt(std::slice::from_ref(&x));
    assert_eq!(g[0].to_vec(), vec![3.0, -3.0, 7.0]);
}

#[test]
fn unused_input_gives_none_and_backward_wrt_gives_zeros() {
    let x = param(&[1.0, 2.0], &[2]);
    let unused = param(&[5.0, 6.0, 7.0], &[3]);
    let f = x.sum_all();
    assert!(grad(std::slice::from_ref(&f), std::slice::from_ref(&unused), None, false)[0].is_none());
    let g = f.backward_wrt(&[x, unused]);
    assert_eq!(g[1].to_vec(), vec![0.0, 0.0, 0.0]);
}

#[test]
fn create_graph_false_gives_constant_gradients() {
    let x = param(&[1.0, 2.0], &[2]);
    let f = x.pow(3.0).sum_all();
    let g = grad(&[f], &[x], None, false)[0].clone().unwrap();
    assert!(!g.requires_grad());
    assert!(g.is_leaf());
}

#[test]
fn create_graph_true_gives_differentiable_gradients() {
    let x = param(&[1.0, 2.0], &[2]);
    let f = x.pow(3.0).sum_all();
    let g = grad(&[f], std::slice::from_ref(&x), None, true)[0].clone().unwrap();
    assert!(g.requires_grad());
    assert_eq!(g.to_vec(), vec![3.0, 12.0]);
    let h = grad(&[g.sum_all()], &[x], None, false)[0].clone().unwrap();
    assert_eq!(h.to_vec(), vec![6.0, 12.0]);
}

#[test]
fn grad_outputs_weight_the_outputs() {
    let x = param(&[1.0, 2.0], &[2]);
    let y = x.mul_scalar(3.0);
    let w = Tensor::from_array(array![10.0, 100.0].into_dyn());
    let g = grad(&[y], &[x], Some(&[w]), false)[0].clone().unwrap();
    assert_eq!(g.to_vec(), vec![30.0, 300.0]);
}

#[test]
fn gradient_with_respect_to_an_intermediate_tensor() {
    let x = param(&[1.0, 2.0], &[2]);
    let y = x.mul_scalar(2.0);
    let f = y.square().sum_all();
    let g = grad(&[f], &[y, x], None, false);
    assert_eq!(g[0].as_ref().unwrap().to_vec(), vec![4.0, 8.0]);
    assert_eq!(g[1].as_ref().unwrap().to_vec(), vec![8.0, 16.0]);
}

#[test]
fn broadcasting_gradients_are_summed_to_input_shape() {
    let a = param(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0], &[2, 3]);
    let b = param(&[10.0, 20.0, 30.0], &[3]);
    let f = a.mul(&b).sum_all();
    let g = f.backward_wrt(&[a, b]);
    assert_eq!(g[0].to_vec(), vec![10.0, 20.0, 30.0, 10.0, 20.0, 30.0]);
    assert_eq!(g[1].shape(), &[3]);
    assert_eq!(g[1].to_vec(), vec![5.0, 7.0, 9.0]);
}

#[test]
fn long_chains_drop_without_overflowing_the_stack() {
    let x = param(&[1.0], &[1]);
    let mut y = x.clone();
    for _ in 0..200_000 {
        y = y.add_scalar(1.0);
    }
    assert_eq!(y.item(), 200_001.0);
    drop(y);
}

#[test]
#[should_panic(expected = "matmul: shapes [2, 3] and [2, 3] do not fit")]
fn shape_misuse_names_op_and_shapes() {
    let a = Tensor::<f32>::zeros(&[2, 3]);
    let _ = a.matmul(&a);
}

#[test]
#[should_panic(expected = "add: shapes [2, 3] and [2] do not broadcast together")]
fn broadcast_misuse_names_op_and_shapes() {
    let _ = Tensor::<f32>::zeros(&[2, 3]).add(&Tensor::zeros(&[2]));
}
