//! The WGAN-GP gradient penalty through a small critic built from the engine's primitives: its
//! gradient with respect to the critic's weights (a second-order quantity) against finite differences
//! and against PyTorch's `torch.autograd.grad(create_graph=True)` on a committed fixture
//! (`tests/fixtures/wgan_gp/make_fixture.py`).

use std::path::PathBuf;

use csgn_nn::gradcheck::check_gradients;
use csgn_nn::{Tensor, grad};
use ndarray::{ArrayD, IxDyn};

const N: usize = 3;
const T: usize = 4;
const V: usize = 5;
const H: usize = 3;
const LAMBDA: f64 = 10.0;
const TARGET_NORM: f64 = 0.1;
const SLOPE: f64 = 0.2;

fn fixture_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/wgan_gp").join(format!("{name}.npy"))
}

fn load_f64(name: &str) -> ArrayD<f64> {
    let bytes = std::fs::read(fixture_path(name)).unwrap_or_else(|e| panic!("{name}.npy: {e}"));
    let npy = npyz::NpyFile::new(&bytes[..]).unwrap();
    let shape: Vec<usize> = npy.shape().iter().map(|&d| d as usize).collect();
    ArrayD::from_shape_vec(IxDyn(&shape), npy.into_vec::<f64>().unwrap()).unwrap()
}

fn load_indices(name: &str) -> Vec<usize> {
    let bytes = std::fs::read(fixture_path(name)).unwrap();
    let npy = npyz::NpyFile::new(&bytes[..]).unwrap();
    npy.into_vec::<i64>().unwrap().into_iter().map(|i| i as usize).collect()
}

struct Fixture {
    x_real: ArrayD<f64>,
    x_fake: ArrayD<f64>,
    eps: ArrayD<f64>,
    adjacency: ArrayD<f64>,
    b2: ArrayD<f64>,
    neighbours: Vec<usize>,
    /// `w1`, `b1`, `w2`: the weights the penalty depends on.
    weights: Vec<ArrayD<f64>>,
}

fn fixture() -> Fixture {
    Fixture {
        x_real: load_f64("x_real"),
        x_fake: load_f64("x_fake"),
        eps: load_f64("eps"),
        adjacency: load_f64("adjacency"),
        b2: load_f64("b2"),
        neighbours: load_indices("neighbours"),
        weights: vec![load_f64("w1"), load_f64("b1"), load_f64("w2")],
    }
}

/// The critic of `make_fixture.py`, op for op.
fn critic(fx: &Fixture, weights: &[Tensor<f64>], b2: &Tensor<f64>, x: &Tensor<f64>) -> Tensor<f64> {
    let (w1, b1, w2) = (&weights[0], &weights[1], &weights[2]);
    let adjacency = Tensor::from_array(fx.adjacency.clone());
    let xa = x.matmul(&adjacency);
    let h = xa.permute(&[0, 2, 3, 1]).matmul(w1).add(b1).leaky_relu(SLOPE);
    let g = h.index_select(2, &fx.neighbours).reshape(&[N, T, V, 2, H]).sum(&[3], false);
    let z = Tensor::concat(&[h, g], 3);
    let m = z.mean(&[1], false);
    m.reshape(&[N, V * 2 * H]).matmul(w2).add(b2)
}

/// `lambda * mean((||d critic(x_hat) / d x_hat|| - 0.1)^2)`.
fn penalty(fx: &Fixture, weights: &[Tensor<f64>]) -> Tensor<f64> {
    let eps = Tensor::from_array(fx.eps.clone());
    let real = Tensor::from_array(fx.x_real.clone());
    let fake = Tensor::from_array(fx.x_fake.clone());
    let x_hat = eps.mul(&real).add(&eps.rsub_scalar(1.0).mul(&fake)).detach().requires_grad_();
    let b2 = Tensor::from_array(fx.b2.clone());
    let score = critic(fx, weights, &b2, &x_hat).sum_all();
    let d = grad(&[score], std::slice::from_ref(&x_hat), None, true)[0].clone().expect("critic uses x_hat");
    let norm = d.norm2(&[1, 2, 3], false);
    norm.sub_scalar(TARGET_NORM).square().mean_all().mul_scalar(LAMBDA)
}

#[test]
fn penalty_gradient_matches_finite_differences() {
    let fx = fixture();
    let result = check_gradients(|w| penalty(&fx, w), &fx.weights, 1e-6, 1e-6, 1e-8);
    assert!(result.is_ok(), "{}", result.unwrap_err());
}

#[test]
fn penalty_and_its_gradient_match_pytorch() {
    let fx = fixture();
    let weights: Vec<Tensor<f64>> = fx.weights.iter().map(|w| Tensor::parameter(w.clone())).collect();
    let p = penalty(&fx, &weights);
    let expected = load_f64("penalty").iter().copied().next().unwrap();
    assert!(
        (p.item() - expected).abs() <= 1e-12 * expected.abs(),
        "penalty {} vs torch {expected}",
        p.item()
    );
    let grads = p.backward_wrt(&weights);
    for (name, g) in ["grad_w1", "grad_b1", "grad_w2"].iter().zip(&grads) {
        let expected = load_f64(name);
        assert_eq!(g.shape(), expected.shape(), "{name}");
        for (a, b) in g.to_vec().iter().zip(expected.iter()) {
            assert!((a - b).abs() <= 1e-10 * (1.0 + b.abs()), "{name}: {a} vs torch {b}");
        }
    }
}
