//! Gradient checks by central finite differences in `f64`.
//!
//! [`check_gradients`] compares the engine's first derivatives with finite differences of the
//! function; [`check_second_order`] compares a Hessian-vector product computed through
//! `create_graph = true` with finite differences of first derivatives. Both reduce a tensor output to a
//! scalar with a fixed pseudo-random projection, so every output element is checked, and both return a
//! `Result` with a readable message, so they drop into `proptest` bodies with `prop_assert!`.

use ndarray::{ArrayD, IxDyn};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::autograd::grad;
use crate::tensor::Tensor;

/// Seed of the projections and directions; fixed, so checks are reproducible.
const SEED: u64 = 0x00C5_6E00_9AD0;

fn random_array(shape: &[usize], rng: &mut ChaCha8Rng) -> ArrayD<f64> {
    ArrayD::from_shape_simple_fn(IxDyn(shape), || StandardNormal.sample(rng))
}

/// `sum(out * w)` for the fixed projection `w` of the output's shape (the output itself if scalar).
fn project(out: &Tensor<f64>, projection: &Option<ArrayD<f64>>) -> Tensor<f64> {
    match projection {
        None => out.sum_all(),
        Some(w) => out.mul(&Tensor::from_array(w.clone())).sum_all(),
    }
}

fn projection_for(out: &Tensor<f64>, rng: &mut ChaCha8Rng) -> Option<ArrayD<f64>> {
    (out.len() != 1).then(|| random_array(out.shape(), rng))
}

fn compare(
    what: &str,
    input: usize,
    analytic: &ArrayD<f64>,
    numeric: &[f64],
    rtol: f64,
    atol: f64,
) -> Result<(), String> {
    let mut worst: Option<(usize, f64, f64, f64)> = None;
    for (j, (&a, &n)) in analytic.iter().zip(numeric).enumerate() {
        let excess = (a - n).abs() - (atol + rtol * n.abs());
        if (excess > 0.0 || excess.is_nan()) && worst.is_none_or(|(_, _, _, e)| excess > e || excess.is_nan())
        {
            worst = Some((j, a, n, excess));
        }
    }
    match worst {
        None => Ok(()),
        Some((j, a, n, _)) => Err(format!(
            "{what}: input {input} (shape {:?}), element {j} (row-major): analytic {a:.10e}, finite difference {n:.10e} (rtol {rtol}, atol {atol})",
            analytic.shape()
        )),
    }
}

fn perturbed(inputs: &[ArrayD<f64>], i: usize, j: usize, delta: f64) -> Vec<ArrayD<f64>> {
    let mut moved = inputs.to_vec();
    let slot = moved[i].iter_mut().nth(j).expect("element index in range");
    *slot += delta;
    moved
}

/// Checks the first derivatives of `f` at `inputs` against central finite differences with step
/// `eps`: every analytic derivative `a` and numeric one `n` must satisfy `|a - n| <= atol + rtol |n|`.
///
/// A tensor output is reduced to a scalar by a fixed random projection. An input the output does not
/// depend on must have zero finite differences. `f` always runs with grad mode on, so it may call
/// [`grad`] itself (a gradient penalty). The error names the input, the element, and both values.
pub fn check_gradients(
    f: impl Fn(&[Tensor<f64>]) -> Tensor<f64>,
    inputs: &[ArrayD<f64>],
    eps: f64,
    rtol: f64,
    atol: f64,
) -> Result<(), String> {
    let mut rng = ChaCha8Rng::seed_from_u64(SEED);
    let params: Vec<Tensor<f64>> = inputs.iter().map(|x| Tensor::parameter(x.clone())).collect();
    let out = f(&params);
    let projection = projection_for(&out, &mut rng);
    let loss = project(&out, &projection);
    let analytic = grad(&[loss], &params, None, false);
    // Grad mode stays on: `f` may differentiate internally (a gradient penalty); its inputs are
    // constants here, so nothing is recorded for them.
    let eval = |xs: &[ArrayD<f64>]| -> f64 {
        let constants: Vec<Tensor<f64>> = xs.iter().map(|x| Tensor::from_array(x.clone())).collect();
        project(&f(&constants), &projection).item()
    };
    for (i, input) in inputs.iter().enumerate() {
        let numeric: Vec<f64> = (0..input.len())
            .map(|j| {
                (eval(&perturbed(inputs, i, j, eps)) - eval(&perturbed(inputs, i, j, -eps))) / (2.0 * eps)
            })
            .collect();
        let analytic_i =
            analytic[i].as_ref().map_or_else(|| ArrayD::zeros(input.raw_dim()), Tensor::to_array);
        compare("first derivative", i, &analytic_i, &numeric, rtol, atol)?;
    }
    Ok(())
}

/// `h(x) = sum_i <d s / d x_i, v_i>` for the projected scalar `s` of `f`, with the graph recorded
/// when `create_graph` is true.
fn directional_gradient(
    f: &impl Fn(&[Tensor<f64>]) -> Tensor<f64>,
    params: &[Tensor<f64>],
    projection: &Option<ArrayD<f64>>,
    directions: &[ArrayD<f64>],
    create_graph: bool,
) -> Option<Tensor<f64>> {
    let loss = project(&f(params), projection);
    let grads = grad(&[loss], params, None, create_graph);
    let mut total: Option<Tensor<f64>> = None;
    for (g, v) in grads.into_iter().zip(directions) {
        let Some(g) = g else { continue };
        let term = g.mul(&Tensor::from_array(v.clone())).sum_all();
        total = Some(match total {
            None => term,
            Some(t) => t.add(&term),
        });
    }
    total
}

/// Checks second derivatives of `f` at `inputs`: the gradient of `h(x) = sum_i <d s / d x_i, v_i>`
/// (a Hessian-vector product, with `s` the projected output and `v` fixed random directions), computed
/// by differentiating the first-order gradient built with `create_graph = true`, against central
/// finite differences (step `eps`) of `h` computed from first-order gradients.
pub fn check_second_order(
    f: impl Fn(&[Tensor<f64>]) -> Tensor<f64>,
    inputs: &[ArrayD<f64>],
    eps: f64,
    rtol: f64,
    atol: f64,
) -> Result<(), String> {
    let mut rng = ChaCha8Rng::seed_from_u64(SEED);
    let params: Vec<Tensor<f64>> = inputs.iter().map(|x| Tensor::parameter(x.clone())).collect();
    let projection = {
        let probe = f(&params);
        projection_for(&probe, &mut rng)
    };
    let directions: Vec<ArrayD<f64>> = inputs.iter().map(|x| random_array(x.shape(), &mut rng)).collect();
    let h = directional_gradient(&f, &params, &projection, &directions, true);
    let analytic: Vec<Option<Tensor<f64>>> = match h {
        Some(h) => grad(&[h], &params, None, false),
        None => vec![None; params.len()],
    };
    let eval = |xs: &[ArrayD<f64>]| -> f64 {
        let ps: Vec<Tensor<f64>> = xs.iter().map(|x| Tensor::parameter(x.clone())).collect();
        directional_gradient(&f, &ps, &projection, &directions, false).map_or(0.0, |h| h.item())
    };
    for (i, input) in inputs.iter().enumerate() {
        let numeric: Vec<f64> = (0..input.len())
            .map(|j| {
                (eval(&perturbed(inputs, i, j, eps)) - eval(&perturbed(inputs, i, j, -eps))) / (2.0 * eps)
            })
            .collect();
        let analytic_i =
            analytic[i].as_ref().map_or_else(|| ArrayD::zeros(input.raw_dim()), Tensor::to_array);
        compare("second derivative (Hessian-vector product)", i, &analytic_i, &numeric, rtol, atol)?;
    }
    Ok(())
}
