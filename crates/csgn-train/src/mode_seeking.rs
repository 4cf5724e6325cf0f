//! The mode-seeking term of G's loss (Mao, Lee, Tseng, Ma and Yang, "Mode Seeking Generative
//! Adversarial Networks for Diverse Image Synthesis", CVPR 2019, eq. 3).
//!
//! A generator that drops actions maps distant latents to nearby clips. The term rewards the opposite:
//! with the batch's first half paired to its second half,
//! `r = mean |G(z_a) - G(z_b)| / mean |z_a - z_b|` and `L_ms = lambda / (r + 1e-5)`, added to
//! `L_G` (their code's `1 / (lz + eps)` form of maximising `r`). The latents are constants: only the
//! numerator depends on G.
//!
//! On motion the frame-wise distance is also raised by jitter, which is not a new action. With a
//! window of `w` frames the distance is taken between the clips' means over consecutive windows of
//! `w` frames instead (`training.mode_seeking_window`; 1: frames, MSGAN's form), which jitter faster
//! than the window leaves unchanged.

use csgn_nn::{Float, Tensor};

/// The `eps` of `1 / (r + eps)`, as in the authors' code.
const EPS: f64 = 1e-5;

/// `lambda / (r + eps)` for the clips `fake` `(B, C, T, V)` generated from the latents `z` `(B, ...)`,
/// row `i` paired with row `i + B / 2` (an odd batch leaves its last row unpaired), the clips'
/// distance taken between their means over windows of `window` frames. `None` for a batch of fewer
/// than two rows, for latents whose rows are not the clips', for a window that is 0 or does not
/// divide `T`, or for paired latents that are all equal (no ratio exists).
pub(crate) fn mode_seeking_loss<T: Float>(
    fake: &Tensor<T>,
    z: &Tensor<T>,
    lambda: f64,
    window: usize,
) -> Option<Tensor<T>> {
    let shape = fake.shape().to_vec();
    let half = shape[0] / 2;
    if half == 0
        || z.shape()[0] != shape[0]
        || shape.len() != 4
        || window == 0
        || !shape[2].is_multiple_of(window)
    {
        return None;
    }
    let fake = if window == 1 {
        fake.clone()
    } else {
        fake.reshape(&[shape[0], shape[1], shape[2] / window, window, shape[3]]).mean(&[3], false)
    };
    let z = z.to_array();
    let z_first = z.slice_axis(ndarray::Axis(0), (0..half).into());
    let z_second = z.slice_axis(ndarray::Axis(0), (half..2 * half).into());
    let d_z = (&z_first - &z_second).mapv(|v| v.abs().as_f64()).mean()?;
    if !(d_z.is_finite() && d_z > 0.0) {
        return None;
    }
    let d_x = fake.slice(0, 0, half, 1).sub(&fake.slice(0, half, 2 * half, 1)).abs().mean_all();
    let ratio = d_x.mul_scalar(T::from_f64(1.0 / d_z));
    Some(ratio.add_scalar(T::from_f64(EPS)).reciprocal().mul_scalar(T::from_f64(lambda)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use csgn_nn::gradcheck::{check_gradients, check_second_order};
    use ndarray::{ArrayD, IxDyn};

    fn tensor(shape: &[usize], values: Vec<f64>) -> Tensor<f64> {
        Tensor::from_array(ArrayD::from_shape_vec(IxDyn(shape), values).unwrap())
    }

    /// Clips `(B, 1, T, 1)` from their frames' values, row by row.
    fn clips(batch: usize, values: Vec<f64>) -> Tensor<f64> {
        let frames = values.len() / batch;
        tensor(&[batch, 1, frames, 1], values)
    }

    #[test]
    fn value_is_lambda_over_the_distance_ratio() {
        // Rows 0 and 1 are paired with rows 2 and 3: |fake| differences 1, 3 and 2, 2 (mean 2);
        // latent differences 4 and 0 (mean 2): r = 1, L = 3 / (1 + 1e-5).
        let fake = clips(4, vec![0.0, 0.0, 1.0, 1.0, 1.0, 3.0, 3.0, -1.0]);
        let z = tensor(&[4, 1], vec![5.0, 2.0, 1.0, 2.0]);
        let loss = mode_seeking_loss(&fake, &z, 3.0, 1).unwrap().item();
        assert!((loss - 3.0 / (1.0 + EPS)).abs() < 1e-12, "{loss}");
        // An odd row is left out: the fifth row changes nothing.
        let fake5 = clips(5, vec![0.0, 0.0, 1.0, 1.0, 1.0, 3.0, 3.0, -1.0, 9.0, 9.0]);
        let z5 = tensor(&[5, 1], vec![5.0, 2.0, 1.0, 2.0, 7.0]);
        assert_eq!(mode_seeking_loss(&fake5, &z5, 3.0, 1).unwrap().item(), loss);
        // Windows of 2 frames: the window means differ by 2 and 0 (mean 1): r = 0.5.
        let windowed = mode_seeking_loss(&fake, &z, 3.0, 2).unwrap().item();
        assert!((windowed - 3.0 / (0.5 + EPS)).abs() < 1e-10, "{windowed}");
    }

    #[test]
    fn more_diverse_clips_lower_the_loss() {
        let z = tensor(&[2, 3], vec![0.0, 1.0, 2.0, 1.0, 1.0, 1.0]);
        let near = clips(2, vec![0.0, 0.0, 0.1, 0.1]);
        let far = clips(2, vec![0.0, 0.0, 1.0, 1.0]);
        let near = mode_seeking_loss(&near, &z, 1.0, 1).unwrap().item();
        let far = mode_seeking_loss(&far, &z, 1.0, 1).unwrap().item();
        assert!(far < near, "far {far}, near {near}");
    }

    #[test]
    fn a_window_ignores_jitter_faster_than_itself() {
        let z = tensor(&[2, 1], vec![0.0, 1.0]);
        let still = clips(2, vec![0.0, 0.0, 0.0, 0.0, 0.5, 0.5, 0.5, 0.5]);
        let jitter = clips(2, vec![0.0, 0.0, 0.0, 0.0, -0.5, 1.5, 1.5, -0.5]);
        let (a, b) = (mode_seeking_loss(&still, &z, 1.0, 2), mode_seeking_loss(&jitter, &z, 1.0, 2));
        assert!((a.unwrap().item() - b.unwrap().item()).abs() < 1e-12);
        // Frame by frame the jitter counts.
        let (a, b) = (mode_seeking_loss(&still, &z, 1.0, 1), mode_seeking_loss(&jitter, &z, 1.0, 1));
        assert!(b.unwrap().item() < a.unwrap().item());
    }

    #[test]
    fn no_term_without_pairs_windows_or_latent_distance() {
        let one = clips(1, vec![0.0, 1.0]);
        assert!(mode_seeking_loss(&one, &tensor(&[1, 1], vec![1.0]), 1.0, 1).is_none());
        let fake = clips(2, vec![0.0, 1.0, 2.0, 3.0]);
        assert!(mode_seeking_loss(&fake, &tensor(&[2, 1], vec![1.0, 1.0]), 1.0, 1).is_none());
        assert!(mode_seeking_loss(&fake, &tensor(&[3, 1], vec![1.0, 2.0, 3.0]), 1.0, 1).is_none());
        let z = tensor(&[2, 1], vec![1.0, 2.0]);
        assert!(mode_seeking_loss(&fake, &z, 1.0, 0).is_none());
        assert!(mode_seeking_loss(&fake, &z, 1.0, 3).is_none());
        assert!(mode_seeking_loss(&tensor(&[2, 2], vec![0.0, 1.0, 2.0, 3.0]), &z, 1.0, 1).is_none());
    }

    #[test]
    fn gradients_match_finite_differences() {
        let z = tensor(&[4, 2], vec![0.3, -1.2, 0.8, 0.1, -0.5, 0.9, 1.4, -0.7]);
        let fake = ArrayD::from_shape_vec(
            IxDyn(&[4, 1, 4, 1]),
            vec![
                0.1, -0.4, 0.7, 0.25, 0.9, -0.3, -0.6, 0.35, 0.2, 0.45, -0.15, -0.8, 0.55, -0.05, 0.65, -0.7,
            ],
        )
        .unwrap();
        for window in [1, 2] {
            let f = |xs: &[Tensor<f64>]| mode_seeking_loss(&xs[0], &z, 0.7, window).unwrap();
            check_gradients(f, std::slice::from_ref(&fake), 1e-6, 1e-5, 1e-8).unwrap();
            check_second_order(f, std::slice::from_ref(&fake), 1e-5, 1e-4, 1e-7).unwrap();
        }
    }
}
