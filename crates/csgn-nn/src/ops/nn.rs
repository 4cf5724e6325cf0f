//! Ops of neural networks composed from the primitives: softmax, log-softmax, cross-entropy, dropout.

use ndarray::{ArrayD, IxDyn};
use rand::RngExt;

use crate::error::NnError;
use crate::tensor::{Float, Tensor};

impl<T: Float> Tensor<T> {
    /// Softmax along `axis`: `exp(x - m) / sum(exp(x - m))` with the detached maximum `m` (composed).
    pub fn softmax(&self, axis: usize) -> Tensor<T> {
        let shifted = self.sub(&self.max_detached(axis));
        let e = shifted.exp();
        e.div(&e.sum(&[axis], true))
    }

    /// Log-softmax along `axis`: `(x - m) - log(sum(exp(x - m)))` with the detached maximum `m`
    /// (composed; stable for large inputs).
    pub fn log_softmax(&self, axis: usize) -> Tensor<T> {
        let shifted = self.sub(&self.max_detached(axis));
        let log_sum = shifted.exp().sum(&[axis], true).log();
        shifted.sub(&log_sum)
    }

    /// Mean cross-entropy of logits `[n, n_classes]` against integer class targets (composed:
    /// `log_softmax`, a flat `index_select` of each row's target, `mean`, `neg`).
    ///
    /// Fails when the target count differs from `n` or a target is not below `n_classes`; panics when
    /// the logits do not have two axes.
    pub fn cross_entropy(&self, targets: &[usize]) -> Result<Tensor<T>, NnError> {
        assert_eq!(self.ndim(), 2, "cross_entropy: logits must be [n, n_classes], got {:?}", self.shape());
        let (n, n_classes) = (self.shape()[0], self.shape()[1]);
        if targets.len() != n {
            return Err(NnError::TargetCount {
                op: "cross_entropy",
                n_targets: targets.len(),
                logits_shape: self.shape().to_vec(),
            });
        }
        if let Some((row, &target)) = targets.iter().enumerate().find(|&(_, &t)| t >= n_classes) {
            return Err(NnError::TargetOutOfRange { op: "cross_entropy", row, target, n_classes });
        }
        let flat: Vec<usize> = targets.iter().enumerate().map(|(row, &t)| row * n_classes + t).collect();
        let picked = self.log_softmax(1).reshape(&[n * n_classes]).index_select(0, &flat);
        Ok(picked.mean_all().neg())
    }

    /// Inverted dropout: in training, zeroes each element with probability `p` and scales the rest by
    /// `1 / (1 - p)` (composed: multiplication by a constant mask); the identity when `train` is false.
    ///
    /// Fails when `p` is not in `[0, 1)`.
    pub fn dropout<R: rand::Rng + ?Sized>(
        &self,
        p: f64,
        train: bool,
        rng: &mut R,
    ) -> Result<Tensor<T>, NnError> {
        if !(0.0..1.0).contains(&p) {
            return Err(NnError::BadProbability { op: "dropout", p });
        }
        if !train || p == 0.0 {
            return Ok(self.clone());
        }
        let scale = T::from_f64(1.0 / (1.0 - p));
        let mask: Vec<T> =
            (0..self.len()).map(|_| if rng.random::<f64>() < p { T::zero() } else { scale }).collect();
        let mask = ArrayD::from_shape_vec(IxDyn(self.shape()), mask).expect("one draw per element");
        Ok(self.mul_constant(mask))
    }
}
