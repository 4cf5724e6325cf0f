//! Training checkpoints: networks (parameters and batch-norm buffers), their optimizer states, the
//! training random generator and the step, in one `.npz` file written atomically (csgn-nn's
//! [`NpzBundle::save`]: temporary file, fsync, rename). NumPy's `np.load` reads it. CSGN's trainer
//! stores G, D and H with their three Adams; the baselines ([`crate::baselines::state`]) store their
//! own networks with Adam or momentum SGD through the same two functions.
//!
//! Array names: `<net>.param.<name>`, `<net>.buffer.<name>` for each network `net` (CSGN: `g`, `d`,
//! `h`, and `g_ema`, the moving average of G's weights, when the run keeps one; it has no optimizer);
//! `<net>.optim.<name>` for the optimizer states; `step`; `rng.seed` (four 64-bit words),
//! `rng.stream`, `rng.word_pos` (two 64-bit words, high first).

use std::path::Path;

use csgn_nn::io::{NpzArray, NpzBundle};
use csgn_nn::nn::Module;
use csgn_nn::optim::Optimizer;
use ndarray::{ArrayD, IxDyn};
use rand_chacha::ChaCha8Rng;

use crate::error::Result;

/// The array holding a conditional model's class names, by label, as JSON text.
pub const CLASSES: &str = "meta.classes";

/// The checkpoint prefix of the moving average of G's weights (`g_ema`).
pub const G_EMA: &str = "g_ema";

/// One network with its optimizer, as stored in a checkpoint.
pub struct NetState<'a> {
    /// Short name (`g`, `d`, `h`; a baseline's own names).
    pub prefix: &'static str,
    /// The network.
    pub module: &'a dyn Module<f32>,
    /// Its optimizer (Adam, SGD, or anything with [`Optimizer::state`]).
    pub optimizer: &'a dyn Optimizer<f32>,
}

fn words(values: &[u64]) -> NpzArray {
    NpzArray::I64(
        ArrayD::from_shape_vec(IxDyn(&[values.len()]), values.iter().map(|&w| w as i64).collect())
            .expect("1-D"),
    )
}

/// A network stored without an optimizer (the moving average of G), as `(prefix, module)`.
pub type PlainNet<'a> = (&'static str, &'a dyn Module<f32>);

fn insert_module(bundle: &mut NpzBundle, prefix: &str, module: &dyn Module<f32>) -> Result<()> {
    for (name, p) in module.parameters() {
        bundle.insert(format!("{prefix}.param.{name}"), p.tensor().to_array())?;
    }
    for (name, b) in module.buffers() {
        bundle.insert(format!("{prefix}.buffer.{name}"), b.get())?;
    }
    Ok(())
}

/// Writes a checkpoint atomically.
pub fn save(path: &Path, nets: &[NetState<'_>], rng: &ChaCha8Rng, step: u64) -> Result<()> {
    save_with(path, nets, &[], &[], rng, step)
}

/// Writes a checkpoint atomically, with networks that have no optimizer (`plain`) besides `nets`
/// and, for a conditional model, the names of its action classes (`classes`, by label; empty:
/// unconditional, nothing written).
pub fn save_with(
    path: &Path,
    nets: &[NetState<'_>],
    plain: &[PlainNet<'_>],
    classes: &[String],
    rng: &ChaCha8Rng,
    step: u64,
) -> Result<()> {
    let mut bundle = NpzBundle::new();
    if !classes.is_empty() {
        bundle.insert_text(CLASSES, &serde_json::to_string(classes).expect("names serialise"))?;
    }
    for &(prefix, module) in plain {
        insert_module(&mut bundle, prefix, module)?;
    }
    for net in nets {
        insert_module(&mut bundle, net.prefix, net.module)?;
        for (name, array) in net.optimizer.state() {
            bundle.insert(format!("{}.optim.{name}", net.prefix), array)?;
        }
    }
    bundle.insert("step", words(&[step]))?;
    let seed = rng.get_seed();
    let seed_words: Vec<u64> =
        seed.chunks_exact(8).map(|c| u64::from_le_bytes(c.try_into().expect("8 bytes"))).collect();
    bundle.insert("rng.seed", words(&seed_words))?;
    bundle.insert("rng.stream", words(&[rng.get_stream()]))?;
    let pos = rng.get_word_pos();
    bundle.insert("rng.word_pos", words(&[(pos >> 64) as u64, pos as u64]))?;
    bundle.save(path)?;
    Ok(())
}

/// What [`load`] restores besides the networks.
#[derive(Debug, Clone)]
pub struct Restored {
    /// The step the checkpoint was written at.
    pub step: u64,
    /// The training random generator, at the position it had.
    pub rng: ChaCha8Rng,
    /// The action classes of a conditional model, by label (empty: unconditional).
    pub classes: Vec<String>,
}

/// The action class names a checkpoint records, by label (empty for an unconditional model); a
/// malformed record is an error naming the array.
pub fn class_names(bundle: &mut NpzBundle) -> Result<Vec<String>> {
    if bundle.get(CLASSES).is_none() {
        return Ok(Vec::new());
    }
    let text = bundle.take_text(CLASSES)?;
    serde_json::from_str(&text).map_err(|e| crate::error::TrainError::BadData {
        op: "checkpoint",
        message: format!("{}: {CLASSES} is not a list of class names: {e}", bundle.path().display()),
    })
}

/// Reads a checkpoint into the networks and optimizers `(prefix, network, optimizer)`. Every array is
/// checked (present, shape, dtype, finite, nothing extra) before anything changes; errors name the file
/// and the array. The optimizers are cloned so that their states are validated before any changes.
pub fn load<O: Optimizer<f32> + Clone>(
    path: &Path,
    nets: &mut [(&'static str, &dyn Module<f32>, &mut O)],
) -> Result<Restored> {
    load_with(path, nets, &[])
}

/// [`load`] with networks that have no optimizer (`plain`), all checked before anything changes.
pub fn load_with<O: Optimizer<f32> + Clone>(
    path: &Path,
    nets: &mut [(&'static str, &dyn Module<f32>, &mut O)],
    plain: &[PlainNet<'_>],
) -> Result<Restored> {
    restore_with(NpzBundle::load(path)?, nets, plain, &[])
}

/// [`load_with`] from a bundle already read (by [`NpzBundle::load`] or [`NpzBundle::from_bytes`]),
/// for a model of the action classes `classes` (empty: unconditional); a checkpoint of other classes
/// is refused, like every other mismatch, before anything changes.
pub fn restore_with<O: Optimizer<f32> + Clone>(
    mut bundle: NpzBundle,
    nets: &mut [(&'static str, &dyn Module<f32>, &mut O)],
    plain: &[PlainNet<'_>],
    classes: &[String],
) -> Result<Restored> {
    use rand::SeedableRng;
    let modules: Vec<PlainNet<'_>> =
        nets.iter().map(|(prefix, module, _)| (*prefix, *module)).chain(plain.iter().copied()).collect();
    let staged = stage_modules(&mut bundle, &modules)?;
    // Optimizer states are validated into clones first, so that a bad file changes nothing.
    let mut staged_optims = Vec::new();
    for (prefix, _, optimizer) in nets.iter() {
        let mut clone = (**optimizer).clone();
        clone.load_state(&mut bundle, &format!("{prefix}.optim."))?;
        staged_optims.push(clone);
    }
    let recorded = class_names(&mut bundle)?;
    if recorded != classes {
        return Err(crate::error::TrainError::BadData {
            op: "checkpoint",
            message: format!(
                "{} was written for the action classes {recorded:?}, the model has {classes:?}",
                bundle.path().display()
            ),
        });
    }
    let step = bundle.take::<i64>("step", &[1])?[[0]].max(0) as u64;
    let seed_words = bundle.take::<i64>("rng.seed", &[4])?;
    let stream = bundle.take::<i64>("rng.stream", &[1])?[[0]] as u64;
    let pos = bundle.take::<i64>("rng.word_pos", &[2])?;
    bundle.finish()?;
    let mut seed = [0u8; 32];
    for (chunk, &w) in seed.chunks_exact_mut(8).zip(seed_words.iter()) {
        chunk.copy_from_slice(&(w as u64).to_le_bytes());
    }
    let mut rng = ChaCha8Rng::from_seed(seed);
    rng.set_stream(stream);
    rng.set_word_pos((u128::from(pos[[0]] as u64) << 64) | u128::from(pos[[1]] as u64));
    staged.apply();
    for ((_, _, optimizer), staged) in nets.iter_mut().zip(staged_optims) {
        **optimizer = staged;
    }
    Ok(Restored { step, rng, classes: recorded })
}

/// Parameter and buffer values read and checked, not yet written into their networks.
struct StagedModules {
    params: Vec<(csgn_nn::nn::Parameter<f32>, ArrayD<f32>)>,
    buffers: Vec<(csgn_nn::nn::Buffer<f32>, ArrayD<f32>)>,
}

impl StagedModules {
    fn apply(self) {
        for (p, value) in self.params {
            p.set(value);
        }
        for (b, value) in self.buffers {
            b.set(value);
        }
    }
}

/// Takes the arrays `<prefix>.param.<name>` and `<prefix>.buffer.<name>` of every module out of
/// `bundle`, each checked for presence, shape and finite values, without changing any module.
fn stage_modules(bundle: &mut NpzBundle, modules: &[PlainNet<'_>]) -> Result<StagedModules> {
    let mut staged = StagedModules { params: Vec::new(), buffers: Vec::new() };
    for &(prefix, module) in modules {
        for (name, p) in module.parameters() {
            let value = bundle.take_finite::<f32>(&format!("{prefix}.param.{name}"), &p.shape())?;
            staged.params.push((p, value));
        }
        for (name, b) in module.buffers() {
            let value = bundle.take_finite::<f32>(&format!("{prefix}.buffer.{name}"), &b.shape())?;
            staged.buffers.push((b, value));
        }
    }
    Ok(staged)
}

/// The prefix of the generator that sampling runs from a checkpoint: the moving average of its
/// weights ([`G_EMA`]) when the run kept one, else `g`.
pub fn sampling_generator_prefix(bundle: &NpzBundle) -> &'static str {
    if bundle.names().any(|n| n.starts_with(&format!("{G_EMA}."))) { G_EMA } else { "g" }
}

/// Reads the parameters and buffers of `modules` `(prefix, network)` from a checkpoint's arrays,
/// every one checked (present, shape, finite) before any network changes, so that a failed read
/// changes nothing. The checkpoint's other arrays (other networks, optimizer states, the random
/// generator) are left unread: sampling reads only the networks it runs.
pub fn restore_modules(bundle: &mut NpzBundle, modules: &[PlainNet<'_>]) -> Result<()> {
    stage_modules(bundle, modules)?.apply();
    Ok(())
}
