//! Property tests of every op: first derivatives against central finite differences (f64), and
//! second derivatives (Hessian-vector products through `create_graph = true`) against finite
//! differences of first derivatives for the ops the critic uses.

use csgn_nn::Tensor;
use csgn_nn::gradcheck::{check_gradients, check_second_order};
use ndarray::{ArrayD, IxDyn};
use proptest::prelude::*;
use rand::SeedableRng;

const EPS1: f64 = 1e-6;
const RTOL1: f64 = 1e-5;
const ATOL1: f64 = 1e-7;
const EPS2: f64 = 1e-5;
const RTOL2: f64 = 1e-4;
const ATOL2: f64 = 1e-6;

fn shape(max_ndim: usize) -> impl Strategy<Value = Vec<usize>> {
    prop::collection::vec(1usize..=3, 1..=max_ndim)
}

fn values_for(shape: Vec<usize>, lo: f64, hi: f64) -> impl Strategy<Value = ArrayD<f64>> {
    let len: usize = shape.iter().product();
    prop::collection::vec(lo..hi, len).prop_map(move |v| ArrayD::from_shape_vec(IxDyn(&shape), v).unwrap())
}

/// Values in `[-2, 2]`.
fn array(max_ndim: usize) -> impl Strategy<Value = ArrayD<f64>> {
    shape(max_ndim).prop_flat_map(|s| values_for(s, -2.0, 2.0))
}

/// Values in `[0.3, 2]` (for log, sqrt, fractional powers, divisors).
fn positive_array(max_ndim: usize) -> impl Strategy<Value = ArrayD<f64>> {
    shape(max_ndim).prop_flat_map(|s| values_for(s, 0.3, 2.0))
}

/// Values with `0.1 <= |x| <= 2`, away from the kinks of relu-like ops.
fn away_from_zero(max_ndim: usize) -> impl Strategy<Value = ArrayD<f64>> {
    shape(max_ndim).prop_flat_map(|s| {
        let len: usize = s.iter().product();
        prop::collection::vec((0.1f64..2.0, any::<bool>()), len).prop_map(move |v| {
            let values = v.into_iter().map(|(x, neg)| if neg { -x } else { x }).collect();
            ArrayD::from_shape_vec(IxDyn(&s), values).unwrap()
        })
    })
}

/// Two arrays whose shapes broadcast together: the second has some axes set to one and may lack
/// leading axes.
fn broadcast_pair(lo: f64, hi: f64) -> impl Strategy<Value = (ArrayD<f64>, ArrayD<f64>)> {
    (shape(3), prop::collection::vec(any::<bool>(), 3), 0usize..3, any::<bool>()).prop_flat_map(
        move |(a_shape, ones, drop, swap)| {
            let drop = drop.min(a_shape.len() - 1);
            let b_shape: Vec<usize> =
                a_shape.iter().enumerate().skip(drop).map(|(i, &d)| if ones[i] { 1 } else { d }).collect();
            let (first, second) = if swap { (b_shape, a_shape) } else { (a_shape, b_shape) };
            (values_for(first, lo, hi), values_for(second, lo, hi))
        },
    )
}

fn first(f: impl Fn(&[Tensor<f64>]) -> Tensor<f64>, inputs: &[ArrayD<f64>]) -> Result<(), TestCaseError> {
    check_gradients(f, inputs, EPS1, RTOL1, ATOL1).map_err(TestCaseError::fail)
}

fn second(f: impl Fn(&[Tensor<f64>]) -> Tensor<f64>, inputs: &[ArrayD<f64>]) -> Result<(), TestCaseError> {
    check_second_order(f, inputs, EPS2, RTOL2, ATOL2).map_err(TestCaseError::fail)
}

/// Both orders for `f`; the second-order check differentiates through `tanh` of the result so that
/// the op's backward rule is exercised with an input-dependent gradient.
fn both(f: impl Fn(&[Tensor<f64>]) -> Tensor<f64>, inputs: &[ArrayD<f64>]) -> Result<(), TestCaseError> {
    first(&f, inputs)?;
    second(|x| f(x).tanh(), inputs)?;
    // A nonlinearity before the op too: the rule then meets inputs that depend on the parameters.
    second(|x| f(&x.iter().map(Tensor::tanh).collect::<Vec<_>>()), inputs)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    #[test]
    fn add_sub_broadcasting((a, b) in broadcast_pair(-2.0, 2.0)) {
        both(|x| x[0].add(&x[1]), &[a.clone(), b.clone()])?;
        both(|x| x[0].sub(&x[1]), &[a, b])?;
    }

    #[test]
    fn mul_broadcasting((a, b) in broadcast_pair(-2.0, 2.0)) {
        both(|x| x[0].mul(&x[1]), &[a, b])?;
    }

    #[test]
    fn div_broadcasting((a, b) in broadcast_pair(0.3, 2.0)) {
        both(|x| x[0].div(&x[1]), &[a, b])?;
    }

    #[test]
    fn operators_match_methods((a, b) in broadcast_pair(0.3, 2.0)) {
        first(|x| &(&(&x[0] + &x[1]) * &x[0]) - &(-&(&x[1] / &x[0])), &[a, b])?;
    }

    #[test]
    fn neg_exp_tanh(a in array(3)) {
        both(|x| x[0].neg(), std::slice::from_ref(&a))?;
        both(|x| x[0].exp(), std::slice::from_ref(&a))?;
        both(|x| x[0].tanh(), &[a])?;
    }

    #[test]
    fn log_sqrt(a in positive_array(3)) {
        both(|x| x[0].log(), std::slice::from_ref(&a))?;
        both(|x| x[0].sqrt().mul(&x[0]), &[a])?;
    }

    #[test]
    fn pow_scalar(a in positive_array(3), p in prop::sample::select(vec![2.0, 3.0, 0.5, -1.5, 1.0, 0.0])) {
        both(|x| x[0].add_scalar(0.5).pow(p), &[a])?;
    }

    #[test]
    fn square_reciprocal(a in positive_array(3)) {
        both(|x| x[0].square(), std::slice::from_ref(&a))?;
        both(|x| x[0].reciprocal(), &[a])?;
    }

    #[test]
    fn sigmoid(a in array(3)) {
        both(|x| x[0].sigmoid(), &[a])?;
    }

    #[test]
    fn relu_leaky_abs(a in away_from_zero(3)) {
        first(|x| x[0].relu(), std::slice::from_ref(&a))?;
        first(|x| x[0].abs(), std::slice::from_ref(&a))?;
        first(|x| x[0].leaky_relu(0.2), std::slice::from_ref(&a))?;
        // Second order away from the kink: through the nonlinearity after the op only, because a
        // tanh before it could move values across zero within the finite-difference step.
        second(|x| x[0].leaky_relu(0.2).tanh(), std::slice::from_ref(&a))?;
        second(|x| x[0].leaky_relu(0.2).square(), &[a])?;
    }

    #[test]
    fn sum_and_mean(a in array(3), axes_mask in prop::collection::vec(any::<bool>(), 3), keepdim in any::<bool>()) {
        let axes: Vec<usize> = (0..a.ndim()).filter(|&i| axes_mask[i]).collect();
        both(|x| x[0].sum(&axes, keepdim), std::slice::from_ref(&a))?;
        both(|x| x[0].mean(&axes, keepdim), std::slice::from_ref(&a))?;
        both(|x| x[0].sum_all(), std::slice::from_ref(&a))?;
        both(|x| x[0].mean_all(), &[a])?;
    }

    #[test]
    fn broadcast_to_and_sum_to((small, big) in broadcast_pair(-2.0, 2.0)) {
        let (small, big) = if csgn_broadcasts(small.shape(), big.shape()) { (small, big) } else { (big, small) };
        let target = broadcast_result(small.shape(), big.shape());
        if csgn_broadcasts(small.shape(), &target) {
            both(|x| x[0].broadcast_to(&target), std::slice::from_ref(&small))?;
        }
        let small_shape = small.shape().to_vec();
        if csgn_broadcasts(&small_shape, big.shape()) {
            both(|x| x[0].sum_to(&small_shape), &[big])?;
        }
    }

    #[test]
    fn reshape_flatten_squeeze(a in array(3)) {
        let len = a.len();
        both(|x| x[0].reshape(&[len]), std::slice::from_ref(&a))?;
        both(|x| x[0].reshape(&[1, len, 1]).squeeze(0).unsqueeze(1), std::slice::from_ref(&a))?;
        let last = a.ndim() - 1;
        both(|x| x[0].flatten(0, last), &[a])?;
    }

    #[test]
    fn permute_and_transpose(a in array(3), seed in any::<u64>()) {
        let mut axes: Vec<usize> = (0..a.ndim()).collect();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        shuffle(&mut axes, &mut rng);
        both(|x| x[0].permute(&axes), std::slice::from_ref(&a))?;
        // A permuted (non-standard layout) value fed to reshape, which copies.
        let len = a.len();
        both(|x| x[0].permute(&axes).reshape(&[len]), std::slice::from_ref(&a))?;
        let last = a.ndim() - 1;
        both(|x| x[0].transpose(0, last), &[a])?;
    }

    #[test]
    fn slice_embed_pad(a in shape(3).prop_flat_map(|s| values_for(s.iter().map(|d| d + 2).collect(), -2.0, 2.0)),
                       axis_pick in 0usize..3, start in 0usize..2, step in 1usize..3,
                       before in 0usize..3, after in 0usize..3) {
        let axis = axis_pick % a.ndim();
        let len = a.shape()[axis];
        let end = len - (start % 2);
        both(|x| x[0].slice(axis, start, end, step), std::slice::from_ref(&a))?;
        both(|x| x[0].pad(axis, before, after), std::slice::from_ref(&a))?;
        let out_len = start + (len - 1) * step + 1 + after;
        both(|x| x[0].embed(axis, out_len, start, step), &[a])?;
    }

    #[test]
    fn concat_and_stack(a in shape(3), extra in prop::collection::vec(1usize..=3, 2), axis_pick in 0usize..3, seed in any::<u64>()) {
        let axis = axis_pick % a.len();
        let mut shapes = vec![a.clone(); 3];
        shapes[1][axis] = extra[0];
        shapes[2][axis] = extra[1];
        let inputs: Vec<ArrayD<f64>> = shapes.iter().enumerate().map(|(i, s)| seeded_array(s, seed.wrapping_add(i as u64))).collect();
        both(|x| Tensor::concat(x, axis), &inputs)?;
        let same: Vec<ArrayD<f64>> = (0..2).map(|i| seeded_array(&a, seed ^ (i + 7))).collect();
        both(|x| Tensor::stack(x, axis), &same)?;
    }

    #[test]
    fn index_select_and_scatter_add(a in array(3), axis_pick in 0usize..3, picks in prop::collection::vec(0usize..100, 1..6)) {
        let axis = axis_pick % a.ndim();
        let len = a.shape()[axis];
        let indices: Vec<usize> = picks.iter().map(|p| p % len).collect();
        both(|x| x[0].index_select(axis, &indices), std::slice::from_ref(&a))?;
        let scatter: Vec<usize> = (0..len).map(|i| picks[i % picks.len()] % (len + 1)).collect();
        both(|x| x[0].scatter_add(axis, &scatter, len + 1), &[a])?;
    }

    #[test]
    fn matmul_2d(m in 1usize..4, k in 1usize..4, n in 1usize..4, seed in any::<u64>()) {
        let a = seeded_array(&[m, k], seed);
        let b = seeded_array(&[k, n], seed ^ 1);
        both(|x| x[0].matmul(&x[1]), &[a, b])?;
    }

    #[test]
    fn matmul_batched_broadcasting(m in 1usize..4, k in 1usize..4, n in 1usize..4, batch in 1usize..4,
                                   case in 0usize..4, seed in any::<u64>()) {
        let (a_shape, b_shape): (Vec<usize>, Vec<usize>) = match case {
            0 => (vec![batch, m, k], vec![batch, k, n]),
            1 => (vec![batch, m, k], vec![k, n]),
            2 => (vec![m, k], vec![2, batch, k, n]),
            _ => (vec![2, 1, m, k], vec![batch, k, n]),
        };
        let a = seeded_array(&a_shape, seed);
        let b = seeded_array(&b_shape, seed ^ 1);
        both(|x| x[0].matmul(&x[1]), &[a, b])?;
        // Transposed (strided) operands.
        let at = seeded_array(&[k, m], seed ^ 2);
        let bt = seeded_array(&[n, k], seed ^ 3);
        both(|x| x[0].transpose_last().matmul(&x[1].transpose_last()), &[at, bt])?;
    }

    #[test]
    fn softmax_log_softmax(a in array(3), axis_pick in 0usize..3) {
        let axis = axis_pick % a.ndim();
        both(|x| x[0].softmax(axis), std::slice::from_ref(&a))?;
        both(|x| x[0].log_softmax(axis), &[a])?;
    }

    #[test]
    fn cross_entropy(n in 1usize..4, classes in 1usize..5, seed in any::<u64>(), picks in prop::collection::vec(0usize..100, 3)) {
        let logits = seeded_array(&[n, classes], seed);
        let targets: Vec<usize> = (0..n).map(|i| picks[i] % classes).collect();
        both(|x| x[0].cross_entropy(&targets).unwrap(), &[logits])?;
    }

    #[test]
    fn dropout_with_a_fixed_mask(a in array(3), seed in any::<u64>()) {
        // The same seed gives the same mask in every evaluation, so the op is a fixed linear map.
        let f = |x: &[Tensor<f64>]| {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            x[0].dropout(0.4, true, &mut rng).unwrap()
        };
        both(f, &[a])?;
    }

    #[test]
    fn norms_and_squares(a in array(3), axes_mask in prop::collection::vec(any::<bool>(), 3)) {
        let axes: Vec<usize> = (0..a.ndim()).filter(|&i| axes_mask[i]).collect();
        both(|x| x[0].sum_squares(&axes, false), std::slice::from_ref(&a))?;
        // Away from a zero norm, where the gradient is undefined.
        both(|x| x[0].add_scalar(3.0).norm2(&axes, true), &[a])?;
    }

    #[test]
    fn scalar_ops(a in positive_array(3)) {
        both(|x| x[0].add_scalar(1.5).mul_scalar(-2.0).sub_scalar(0.25).div_scalar(3.0).rsub_scalar(1.0), &[a])?;
    }
}

fn csgn_broadcasts(from: &[usize], to: &[usize]) -> bool {
    from.len() <= to.len() && from.iter().rev().zip(to.iter().rev()).all(|(&f, &t)| f == 1 || f == t)
}

fn broadcast_result(a: &[usize], b: &[usize]) -> Vec<usize> {
    let ndim = a.len().max(b.len());
    (0..ndim)
        .map(|i| {
            let da = if i + a.len() >= ndim { a[i + a.len() - ndim] } else { 1 };
            let db = if i + b.len() >= ndim { b[i + b.len() - ndim] } else { 1 };
            da.max(db)
        })
        .collect()
}

fn seeded_array(shape: &[usize], seed: u64) -> ArrayD<f64> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    Tensor::<f64>::randn(shape, &mut rng).to_array()
}

fn shuffle(values: &mut [usize], rng: &mut rand_chacha::ChaCha8Rng) {
    use rand::RngExt;
    for i in (1..values.len()).rev() {
        let j = rng.random_range(0..=i);
        values.swap(i, j);
    }
}
