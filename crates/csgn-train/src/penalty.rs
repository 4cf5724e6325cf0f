//! The WGAN-GP critic objective, shared by CSGN's trainer and the GAN baselines (HP-GAN, Two-Stage).
//!
//! Gulrajani et al., "Improved Training of Wasserstein GANs" (NeurIPS 2017), eq. 3:
//! `L_D = E[D(G(z))] - E[D(x)] + lambda E[(|grad_x_hat D(x_hat)| - c)^2]`, with `x_hat` a random
//! interpolate of a real and a generated sample and `c` the target norm (1 in the paper; CSGN's
//! section 6 training uses 0.1). The norm is taken over each row of the gradient reshaped to
//! `(rows, n / rows)`: one row per critic input (a sample, a pack of samples, or a frame).

use csgn_nn::{Tensor, grad};

/// The terms of one critic objective.
pub(crate) struct CriticObjective {
    /// `L_D`: the Wasserstein terms plus the weighted penalty.
    pub(crate) loss: Tensor<f32>,
    /// `E[D(x)]` over the real batch.
    pub(crate) d_real: Tensor<f32>,
    /// `E[D(G(z))]` over the generated batch.
    pub(crate) d_fake: Tensor<f32>,
    /// `lambda E[(|grad D(x_hat)| - c)^2]`.
    pub(crate) penalty: Tensor<f32>,
    /// The gradient norm of each row at the interpolates.
    pub(crate) norms: Tensor<f32>,
}

impl CriticObjective {
    /// The mean gradient norm at the interpolates.
    pub(crate) fn mean_norm(&self) -> f64 {
        let norms = self.norms.to_vec();
        norms.iter().map(|&n| f64::from(n)).sum::<f64>() / norms.len() as f64
    }
}

/// The critic objective from the critic's values `real_values` on the real clips and `fake_values`
/// on the generated ones (computed by the caller, which may need the same passes for another
/// output) and `critic` on the interpolates `x_hat` (a parameter tensor, so that the penalty can
/// differentiate through `grad D(x_hat)`), the gradient norm taken over `rows` rows, with target
/// norm `target` and weight `weight`.
pub(crate) fn critic_objective(
    critic: &dyn Fn(&Tensor<f32>) -> Tensor<f32>,
    real_values: Tensor<f32>,
    fake_values: Tensor<f32>,
    x_hat: &Tensor<f32>,
    rows: usize,
    target: f32,
    weight: f32,
) -> CriticObjective {
    let d_real = real_values.mean_all();
    let d_fake = fake_values.mean_all();
    let d_hat = critic(x_hat);
    let gradient = grad(&[d_hat.sum_all()], std::slice::from_ref(x_hat), None, true)[0]
        .clone()
        .expect("the critic depends on its input");
    let norms = gradient.reshape(&[rows, x_hat.len() / rows]).norm2(&[1], false);
    let penalty = norms.sub_scalar(target).square().mean_all().mul_scalar(weight);
    let loss = d_fake.sub(&d_real).add(&penalty);
    CriticObjective { loss, d_real, d_fake, penalty, norms }
}
