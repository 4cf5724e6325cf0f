//! Linear, batch norm, layer norm, LSTM and GRU cells: against PyTorch (committed fixture made by
//! `tests/fixtures/npz/make_torch_reference.py`) and first- and second-order gradient checks.

use std::path::PathBuf;

use csgn_nn::Tensor;
use csgn_nn::gradcheck::{check_gradients, check_second_order};
use csgn_nn::io::NpzBundle;
use csgn_nn::nn::{BatchNorm, GruCell, Init, LayerNorm, Linear, LstmCell, Module, fans};
use ndarray::{ArrayD, Dimension, IxDyn};
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn reference() -> NpzBundle {
    NpzBundle::load(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/npz/torch_reference.npz"))
        .unwrap()
}

fn get(bundle: &NpzBundle, name: &str) -> ArrayD<f64> {
    match bundle.get(name) {
        Some(csgn_nn::io::NpzArray::F64(a)) => a.clone(),
        other => panic!("fixture array {name}: {other:?}"),
    }
}

fn assert_close(what: &str, a: &ArrayD<f64>, b: &ArrayD<f64>, tol: f64) {
    assert_eq!(a.shape(), b.shape(), "{what}: shapes");
    let worst = a.iter().zip(b.iter()).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    assert!(worst < tol, "{what}: max abs difference {worst:e}");
}

fn filled(shape: &[usize], seed: u64) -> ArrayD<f64> {
    ArrayD::from_shape_fn(IxDyn(shape), |i| {
        let flat: usize = i.slice().iter().fold(0, |acc, &d| acc * 31 + d);
        (((flat as u64).wrapping_mul(2_654_435_761).wrapping_add(seed * 97) % 1000) as f64) / 500.0 - 1.0
    })
}

fn set_params(module: &impl Module<f64>, bundle: &NpzBundle, prefix: &str) {
    for (name, p) in module.parameters() {
        p.set(get(bundle, &format!("{prefix}.{name}")));
    }
}

fn install<'a>(module: &impl Module<f64>, xs: &'a [Tensor<f64>]) -> &'a [Tensor<f64>] {
    let params = module.parameters();
    let n_inputs = xs.len() - params.len();
    for ((_, p), t) in params.iter().zip(&xs[n_inputs..]) {
        p.set_tensor(t.clone());
    }
    &xs[..n_inputs]
}

fn with_params(module: &impl Module<f64>, mut inputs: Vec<ArrayD<f64>>) -> Vec<ArrayD<f64>> {
    inputs.extend(module.parameters().iter().map(|(_, p)| p.tensor().to_array()));
    inputs
}

#[test]
fn linear_matches_pytorch() {
    let r = reference();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let layer = Linear::<f64>::new(4, 5, true, &mut rng);
    set_params(&layer, &r, "linear");
    let y = layer.forward(&Tensor::from_array(get(&r, "linear.x")));
    assert_close("linear", &y.to_array(), &get(&r, "linear.y"), 1e-12);
}

#[test]
fn batch_norm_matches_pytorch_in_train_and_eval_mode() {
    let r = reference();
    let mut bn = BatchNorm::<f64>::new(3);
    set_params(&bn, &r, "bn");
    let y = bn.forward(&Tensor::from_array(get(&r, "bn.x")));
    assert_close("bn train output", &y.to_array(), &get(&r, "bn.y_train"), 1e-10);
    assert_close("bn running mean", &bn.running_mean.get(), &get(&r, "bn.running_mean"), 1e-12);
    assert_close("bn running var", &bn.running_var.get(), &get(&r, "bn.running_var"), 1e-12);
    bn.set_training(false);
    let y = bn.forward(&Tensor::from_array(get(&r, "bn.x_eval")));
    assert_close("bn eval output", &y.to_array(), &get(&r, "bn.y_eval"), 1e-10);
    let names: Vec<String> = bn.buffers().into_iter().map(|(n, _)| n).collect();
    assert_eq!(names, ["running_mean", "running_var"]);
}

#[test]
fn layer_norm_matches_pytorch() {
    let r = reference();
    let ln = LayerNorm::<f64>::new(&[4, 5]);
    set_params(&ln, &r, "ln");
    let y = ln.forward(&Tensor::from_array(get(&r, "ln.x")));
    assert_close("layer norm", &y.to_array(), &get(&r, "ln.y"), 1e-10);
}

#[test]
fn lstm_and_gru_cells_match_pytorch() {
    let r = reference();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let lstm = LstmCell::<f64>::new(4, 5, &mut rng);
    set_params(&lstm, &r, "lstm");
    let (h, c) = lstm.forward(
        &Tensor::from_array(get(&r, "lstm.x")),
        (&Tensor::from_array(get(&r, "lstm.h")), &Tensor::from_array(get(&r, "lstm.c"))),
    );
    assert_close("lstm h", &h.to_array(), &get(&r, "lstm.h_next"), 1e-12);
    assert_close("lstm c", &c.to_array(), &get(&r, "lstm.c_next"), 1e-12);
    let gru = GruCell::<f64>::new(4, 5, &mut rng);
    set_params(&gru, &r, "gru");
    let h = gru.forward(&Tensor::from_array(get(&r, "gru.x")), &Tensor::from_array(get(&r, "gru.h")));
    assert_close("gru h", &h.to_array(), &get(&r, "gru.h_next"), 1e-12);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(4))]

    #[test]
    fn dense_layers_first_and_second_order(seed in 0u64..1000) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let linear = Linear::<f64>::new(3, 2, true, &mut rng);
        let f = |xs: &[Tensor<f64>]| linear.forward(&install(&linear, xs)[0]).tanh();
        let inputs = with_params(&linear, vec![filled(&[2, 2, 3], seed)]);
        check_gradients(f, &inputs, 1e-6, 1e-6, 1e-8).map_err(TestCaseError::fail)?;
        check_second_order(f, &inputs, 1e-5, 1e-5, 1e-7).map_err(TestCaseError::fail)?;

        let ln = LayerNorm::<f64>::new(&[3]);
        let f = |xs: &[Tensor<f64>]| ln.forward(&install(&ln, xs)[0]).tanh();
        let inputs = with_params(&ln, vec![filled(&[2, 3], seed)]);
        check_gradients(f, &inputs, 1e-6, 1e-5, 1e-7).map_err(TestCaseError::fail)?;
        check_second_order(f, &inputs, 1e-5, 1e-4, 1e-6).map_err(TestCaseError::fail)?;

        let lstm = LstmCell::<f64>::new(2, 2, &mut rng);
        let f = |xs: &[Tensor<f64>]| {
            let ins = install(&lstm, xs);
            let (h, c) = lstm.forward(&ins[0], (&ins[1], &ins[2]));
            h.add(&c.mul_scalar(0.5))
        };
        let inputs = with_params(&lstm, vec![filled(&[2, 2], seed), filled(&[2, 2], seed + 1), filled(&[2, 2], seed + 2)]);
        check_gradients(f, &inputs, 1e-6, 1e-6, 1e-8).map_err(TestCaseError::fail)?;
        check_second_order(f, &inputs, 1e-5, 1e-5, 1e-7).map_err(TestCaseError::fail)?;

        let gru = GruCell::<f64>::new(2, 2, &mut rng);
        let f = |xs: &[Tensor<f64>]| {
            let ins = install(&gru, xs);
            gru.forward(&ins[0], &ins[1])
        };
        let inputs = with_params(&gru, vec![filled(&[2, 2], seed), filled(&[2, 2], seed + 1)]);
        check_gradients(f, &inputs, 1e-6, 1e-6, 1e-8).map_err(TestCaseError::fail)?;
        check_second_order(f, &inputs, 1e-5, 1e-5, 1e-7).map_err(TestCaseError::fail)?;
    }

    #[test]
    fn batch_norm_first_and_second_order(seed in 0u64..1000) {
        let mut bn = BatchNorm::<f64>::new(2);
        bn.weight.set(filled(&[2], seed).mapv(|x| 1.0 + 0.3 * x));
        // Training mode: the statistics depend on the batch, so gradients flow through them.
        let f = |xs: &[Tensor<f64>]| bn.forward(&install(&bn, xs)[0]).tanh();
        let inputs = with_params(&bn, vec![filled(&[3, 2, 2, 2], seed).mapv(|x| 2.0 * x)]);
        check_gradients(f, &inputs, 1e-6, 1e-5, 1e-7).map_err(TestCaseError::fail)?;
        check_second_order(f, &inputs, 1e-5, 1e-4, 1e-6).map_err(TestCaseError::fail)?;
        bn.set_training(false);
        let f = |xs: &[Tensor<f64>]| bn.forward(&install(&bn, xs)[0]).tanh();
        check_gradients(f, &inputs, 1e-6, 1e-6, 1e-8).map_err(TestCaseError::fail)?;
        check_second_order(f, &inputs, 1e-5, 1e-5, 1e-7).map_err(TestCaseError::fail)?;
    }
}

#[test]
fn initialisers_have_the_right_spread() {
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let shape = [64, 32, 9];
    let (fan_in, fan_out) = fans(&shape);
    assert_eq!((fan_in, fan_out), (32 * 9, 64 * 9));
    let std_of = |a: &ArrayD<f64>| {
        let mean = a.mean().unwrap();
        (a.mapv(|x| (x - mean).powi(2)).mean().unwrap()).sqrt()
    };
    let cases = [
        (Init::XavierNormal { gain: 1.0 }, (2.0 / (fan_in + fan_out) as f64).sqrt()),
        (Init::XavierUniform { gain: 1.0 }, (2.0 / (fan_in + fan_out) as f64).sqrt()),
        (Init::KaimingNormal { gain: 2f64.sqrt() }, (2.0 / fan_in as f64).sqrt()),
        (Init::KaimingUniform { gain: 2f64.sqrt() }, (2.0 / fan_in as f64).sqrt()),
        (Init::Normal { mean: 0.0, std: 0.02 }, 0.02),
    ];
    for (init, expected_std) in cases {
        let a: ArrayD<f64> = init.sample(&shape, &mut rng);
        let s = std_of(&a);
        // 18432 draws: the sample standard deviation is within 3% with overwhelming probability.
        assert!((s / expected_std - 1.0).abs() < 0.03, "{init:?}: std {s}, expected {expected_std}");
    }
    let bound = (6.0 / (fan_in + fan_out) as f64).sqrt();
    let a: ArrayD<f64> = Init::XavierUniform { gain: 1.0 }.sample(&shape, &mut rng);
    assert!(a.iter().all(|x| x.abs() <= bound));
    let c: ArrayD<f32> = Init::Constant(0.5).sample(&[3], &mut rng);
    assert_eq!(c.as_slice().unwrap(), &[0.5, 0.5, 0.5]);
    // Same seed, same draws.
    let a1: ArrayD<f32> =
        Init::KaimingNormal { gain: 1.0 }.sample(&[5, 4], &mut ChaCha8Rng::seed_from_u64(7));
    let a2: ArrayD<f32> =
        Init::KaimingNormal { gain: 1.0 }.sample(&[5, 4], &mut ChaCha8Rng::seed_from_u64(7));
    assert_eq!(a1, a2);
}

#[test]
fn minibatch_stddev_appends_each_groups_mean_standard_deviation() {
    use csgn_nn::nn::minibatch_stddev;
    // Six samples in groups of 3: sample n is in group n mod 2.
    let x = filled(&[6, 2, 3], 5);
    let out = minibatch_stddev(&Tensor::from_array(x.clone()), 4).to_array();
    assert_eq!(out.shape(), &[6, 3, 3], "4 does not divide 6: groups of 3");
    for n in 0..6 {
        let members: Vec<usize> = (0..6).filter(|m| m % 2 == n % 2).collect();
        let mut sum = 0.0;
        for c in 0..2 {
            for t in 0..3 {
                let values: Vec<f64> = members.iter().map(|&m| x[[m, c, t]]).collect();
                let mean = values.iter().sum::<f64>() / 3.0;
                let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / 3.0;
                sum += (var + 1e-8).sqrt();
            }
        }
        for t in 0..3 {
            assert!((out[[n, 2, t]] - sum / 6.0).abs() < 1e-12, "sample {n}");
            for c in 0..2 {
                assert_eq!(out[[n, c, t]], x[[n, c, t]]);
            }
        }
    }
    // A group of one sample has no spread.
    let single = minibatch_stddev(&Tensor::from_array(x.clone()), 1).to_array();
    assert!(single.slice(ndarray::s![.., 2, ..]).iter().all(|&v| (v - 1e-4).abs() < 1e-12));
}

#[test]
fn minibatch_stddev_first_and_second_derivatives() {
    use csgn_nn::nn::minibatch_stddev;
    let x = filled(&[4, 2, 3], 11);
    let f = |p: &[Tensor<f64>]| minibatch_stddev(&p[0], 2).square();
    check_gradients(f, std::slice::from_ref(&x), 1e-6, 1e-5, 1e-7).unwrap();
    check_second_order(f, &[x], 1e-5, 1e-4, 1e-6).unwrap();
}
