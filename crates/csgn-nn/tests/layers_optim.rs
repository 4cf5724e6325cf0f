//! Optimizers against PyTorch trajectories (committed fixture) and hand-computed steps; schedules;
//! gradient clipping; checkpoints.

use std::path::PathBuf;

use csgn_nn::Tensor;
use csgn_nn::checkpoint::{load_checkpoint, save_checkpoint};
use csgn_nn::io::{NpzArray, NpzBundle, NpzError};
use csgn_nn::kernels::ConvGeometry;
use csgn_nn::nn::{BatchNorm, Buffer, Module, Parameter, TemporalConv, prefixed};
use csgn_nn::optim::{Adam, AdamConfig, LrSchedule, Optimizer, Sgd, SgdConfig, clip_grad_norm};
use ndarray::{ArrayD, Axis, IxDyn, array};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn reference() -> NpzBundle {
    NpzBundle::load(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/npz/torch_reference.npz"))
        .unwrap()
}

fn get(bundle: &NpzBundle, name: &str) -> ArrayD<f64> {
    match bundle.get(name) {
        Some(NpzArray::F64(a)) => a.clone(),
        other => panic!("fixture array {name}: {other:?}"),
    }
}

fn trajectory(opt: &mut dyn Optimizer<f64>, p: &Parameter<f64>, grads: &ArrayD<f64>) -> Vec<ArrayD<f64>> {
    grads
        .axis_iter(Axis(0))
        .map(|g| {
            opt.step(&[Tensor::from_array(g.to_owned().into_dyn())]);
            p.tensor().to_array()
        })
        .collect()
}

fn assert_trajectory(name: &str, ours: &[ArrayD<f64>], theirs: &ArrayD<f64>) {
    for (step, (a, b)) in ours.iter().zip(theirs.axis_iter(Axis(0))).enumerate() {
        let worst = a.iter().zip(b.iter()).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
        assert!(worst < 1e-12, "{name}: step {step} differs from PyTorch by {worst:e}");
    }
}

#[test]
fn adam_and_adamw_match_pytorch() {
    let r = reference();
    let (p0, grads) = (get(&r, "optim.p0"), get(&r, "optim.grads"));
    let p = Parameter::new(p0.clone());
    let config =
        AdamConfig { lr: 0.01, betas: (0.5, 0.999), eps: 1e-8, weight_decay: 0.1, ..AdamConfig::default() };
    let mut adam = Adam::new(vec![("p".into(), p.clone())], config);
    assert_trajectory("adam", &trajectory(&mut adam, &p, &grads), &get(&r, "optim.adam"));
    assert_eq!(adam.step_count(), 3);

    let p = Parameter::new(p0);
    let config = AdamConfig {
        lr: 0.01,
        betas: (0.9, 0.99),
        eps: 1e-6,
        weight_decay: 0.1,
        decoupled_weight_decay: true,
        bias_correction: true,
    };
    let mut adamw = Adam::new(vec![("p".into(), p.clone())], config);
    assert_trajectory("adamw", &trajectory(&mut adamw, &p, &grads), &get(&r, "optim.adamw"));
}

#[test]
fn adam_without_bias_correction_by_hand() {
    // One step from p = 1 with g = 2, b1 = 0.5, b2 = 0.75: m = 1, v = 1, p = 1 - 0.1 * 1 / (1 + 0) = 0.9.
    // Second step with g = -2: m = 0.5 - 1 = -0.5, v = 0.75 + 1 = 1.75, p = 0.9 + 0.1 * 0.5 / sqrt(1.75).
    let p = Parameter::new(array![1.0f64].into_dyn());
    let config =
        AdamConfig { lr: 0.1, betas: (0.5, 0.75), eps: 0.0, bias_correction: false, ..AdamConfig::default() };
    let mut adam = Adam::new(vec![("p".into(), p.clone())], config);
    adam.step(&[Tensor::from_array(array![2.0].into_dyn())]);
    assert!((p.tensor().item() - 0.9).abs() < 1e-15);
    adam.step(&[Tensor::from_array(array![-2.0].into_dyn())]);
    assert!((p.tensor().item() - (0.9 + 0.05 / 1.75f64.sqrt())).abs() < 1e-15);
}

#[test]
fn sgd_variants_match_pytorch() {
    let r = reference();
    let (p0, grads) = (get(&r, "optim.p0"), get(&r, "optim.grads"));
    let configs = [
        (
            "sgd_nesterov",
            SgdConfig { lr: 0.1, momentum: 0.9, nesterov: true, weight_decay: 0.01, dampening: 0.0 },
        ),
        ("sgd_momentum", SgdConfig { lr: 0.1, momentum: 0.9, dampening: 0.1, ..SgdConfig::default() }),
        ("sgd_plain", SgdConfig { lr: 0.1, weight_decay: 0.05, ..SgdConfig::default() }),
    ];
    for (name, config) in configs {
        let p = Parameter::new(p0.clone());
        let mut sgd = Sgd::new(vec![("p".into(), p.clone())], config);
        assert_trajectory(name, &trajectory(&mut sgd, &p, &grads), &get(&r, &format!("optim.{name}")));
    }
}

#[test]
fn schedules_follow_pytorch_formulas() {
    let step = LrSchedule::Step { step_size: 3, gamma: 0.5 };
    let lrs: Vec<f64> = (0..7).map(|e| step.lr_at(1.0, e)).collect();
    assert_eq!(lrs, [1.0, 1.0, 1.0, 0.5, 0.5, 0.5, 0.25]);
    let multi = LrSchedule::MultiStep { milestones: vec![10, 50], gamma: 0.1 };
    assert_eq!(multi.lr_at(0.1, 9), 0.1);
    assert!((multi.lr_at(0.1, 10) - 0.01).abs() < 1e-15);
    assert!((multi.lr_at(0.1, 49) - 0.01).abs() < 1e-15);
    assert!((multi.lr_at(0.1, 50) - 0.001).abs() < 1e-15);
    assert_eq!(LrSchedule::Constant.lr_at(0.3, 100), 0.3);
    let mut sgd = Sgd::<f64>::new(vec![], SgdConfig::default());
    multi.apply(&mut sgd, 0.1, 60);
    assert!((sgd.lr() - 0.001).abs() < 1e-15);
}

#[test]
fn clipping_matches_pytorch_and_leaves_small_gradients_alone() {
    let r = reference();
    let grads = [Tensor::from_array(get(&r, "clip.g1")), Tensor::from_array(get(&r, "clip.g2"))];
    let (clipped, total) = clip_grad_norm(&grads, 1.5);
    assert!((total - get(&r, "clip.total_norm").first().unwrap()).abs() < 1e-12);
    for (ours, name) in clipped.iter().zip(["clip.g1_clipped", "clip.g2_clipped"]) {
        let theirs = get(&r, name);
        assert!(ours.to_array().iter().zip(theirs.iter()).all(|(a, b)| (a - b).abs() < 1e-12), "{name}");
    }
    let (unclipped, total) = clip_grad_norm(&grads, 1e6);
    assert!(total > 1.5);
    assert_eq!(unclipped[0].to_vec(), grads[0].to_vec());
}

/// A two-layer model with nested names, as a network of the project would be written.
struct Net {
    conv: TemporalConv<f32>,
    bn: BatchNorm<f32>,
}

impl Module<f32> for Net {
    fn parameters(&self) -> Vec<(String, Parameter<f32>)> {
        let mut out = prefixed("block0.conv", self.conv.parameters());
        out.extend(prefixed("block0.bn", self.bn.parameters()));
        out
    }
    fn buffers(&self) -> Vec<(String, Buffer<f32>)> {
        prefixed("block0.bn", self.bn.buffers())
    }
    fn set_training(&mut self, training: bool) {
        self.bn.set_training(training);
    }
}

fn net(seed: u64) -> Net {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    Net {
        conv: TemporalConv::new(2, 3, ConvGeometry::new(3, 1, 1, 1), true, &mut rng),
        bn: BatchNorm::new(3),
    }
}

fn train_step(model: &Net, opt: &mut Adam<f32>, seed: u64) {
    let x = Tensor::randn(&[2, 2, 5, 3], &mut ChaCha8Rng::seed_from_u64(seed));
    let loss = model.bn.forward(&model.conv.forward(&x)).square().mean_all();
    let grads = loss.backward_wrt(&model.parameter_tensors());
    opt.step(&grads);
}

#[test]
fn checkpoint_round_trip_resumes_training_exactly() {
    let dir = std::env::temp_dir().join(format!("csgn-nn-ckpt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("model.npz");

    let model = net(1);
    let mut opt =
        Adam::new(model.parameters(), AdamConfig { lr: 0.01, betas: (0.5, 0.999), ..AdamConfig::default() });
    train_step(&model, &mut opt, 10);
    save_checkpoint(&path, &model, Some(&opt)).unwrap();
    let names: Vec<String> = NpzBundle::load(&path).unwrap().names().map(str::to_string).collect();
    assert!(names.contains(&"param.block0.conv.weight".to_string()), "{names:?}");
    assert!(names.contains(&"buffer.block0.bn.running_mean".to_string()), "{names:?}");
    assert!(names.contains(&"optim.m.block0.conv.weight".to_string()), "{names:?}");
    train_step(&model, &mut opt, 11);

    let resumed = net(2);
    let mut resumed_opt = Adam::new(resumed.parameters(), opt.config);
    load_checkpoint(&path, &resumed, Some(&mut resumed_opt)).unwrap();
    assert_eq!(resumed_opt.step_count(), 1);
    train_step(&resumed, &mut resumed_opt, 11);
    for ((name, a), (_, b)) in model.parameters().iter().zip(resumed.parameters()) {
        assert_eq!(a.tensor().to_vec(), b.tensor().to_vec(), "{name} differs after resuming");
    }
    for ((name, a), (_, b)) in model.buffers().iter().zip(resumed.buffers()) {
        assert_eq!(a.get(), b.get(), "{name} differs after resuming");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn loading_a_wrong_checkpoint_names_the_array_and_changes_nothing() {
    let dir = std::env::temp_dir().join(format!("csgn-nn-ckpt-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let model = net(1);
    let path = dir.join("model.npz");
    save_checkpoint(&path, &model, None).unwrap();

    // A model with a different layer size: wrong shape.
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let other = Net {
        conv: TemporalConv::new(2, 3, ConvGeometry::new(5, 1, 2, 1), true, &mut rng),
        bn: BatchNorm::new(3),
    };
    let before = other.conv.weight.tensor().to_vec();
    let err = load_checkpoint(&path, &other, None).unwrap_err();
    assert!(
        matches!(&err, NpzError::WrongShape { array, .. } if array == "param.block0.conv.weight"),
        "{err}"
    );
    assert_eq!(other.conv.weight.tensor().to_vec(), before);

    // Asking for optimizer state the file does not have: missing.
    let target = net(4);
    let mut opt = Adam::new(target.parameters(), AdamConfig::default());
    let err = load_checkpoint(&path, &target, Some(&mut opt)).unwrap_err();
    assert!(matches!(&err, NpzError::Missing { array, .. } if array.starts_with("optim.")), "{err}");

    // A file with an array the model does not have: extra.
    let mut bundle = NpzBundle::load(&path).unwrap();
    bundle.insert("param.block1.conv.weight", ArrayD::<f32>::zeros(IxDyn(&[1]))).unwrap();
    let extra_path = dir.join("extra.npz");
    bundle.save(&extra_path).unwrap();
    let err = load_checkpoint(&extra_path, &target, None).unwrap_err();
    assert!(err.to_string().contains("param.block1.conv.weight"), "{err}");

    // An f64 checkpoint for an f32 model: wrong dtype.
    let mut bundle = NpzBundle::load(&path).unwrap();
    let w = bundle.take::<f32>("param.block0.conv.weight", &[3, 2, 3]).unwrap();
    bundle.insert("param.block0.conv.weight", w.mapv(f64::from)).unwrap();
    let f64_path = dir.join("f64.npz");
    bundle.save(&f64_path).unwrap();
    let err = load_checkpoint(&f64_path, &target, None).unwrap_err();
    assert!(
        matches!(&err, NpzError::WrongDType { array, .. } if array == "param.block0.conv.weight"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
