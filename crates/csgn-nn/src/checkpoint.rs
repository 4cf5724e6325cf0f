//! Checkpoints: a module's named parameters and buffers and an optimizer's state in one `.npz` file,
//! written atomically (see [`crate::io::npz`]) and readable by `np.load`.
//!
//! Array names: `param.<name>` for parameters (`param.block0.conv.weight`), `buffer.<name>` for buffers
//! (`buffer.bn.running_mean`), `optim.<name>` for optimizer state (`optim.step`, `optim.m.<name>`).
//! Loading checks the whole file first (every expected array present, nothing extra, shapes, dtypes,
//! finite values) and changes nothing if any check fails.

use std::collections::BTreeSet;
use std::path::Path;

use crate::io::{NpzBundle, NpzElement, NpzError};
use crate::nn::Module;
use crate::optim::Optimizer;
use crate::tensor::Float;

/// Prefix of parameter arrays.
pub const PARAM_PREFIX: &str = "param.";
/// Prefix of buffer arrays.
pub const BUFFER_PREFIX: &str = "buffer.";
/// Prefix of optimizer-state arrays.
pub const OPTIM_PREFIX: &str = "optim.";

/// Adds the module's parameters and buffers, and the optimizer's state if given, to `bundle` under the
/// names of this module's documentation (what [`save_checkpoint`] writes; a caller that stores more
/// arrays beside them, such as its configuration, saves the bundle itself).
pub fn insert_checkpoint<T: Float + NpzElement>(
    bundle: &mut NpzBundle,
    module: &dyn Module<T>,
    optimizer: Option<&dyn Optimizer<T>>,
) -> Result<(), NpzError> {
    for (name, p) in module.parameters() {
        bundle.insert(format!("{PARAM_PREFIX}{name}"), T::wrap(p.tensor().to_array()))?;
    }
    for (name, b) in module.buffers() {
        bundle.insert(format!("{BUFFER_PREFIX}{name}"), T::wrap(b.get()))?;
    }
    if let Some(opt) = optimizer {
        for (name, array) in opt.state() {
            bundle.insert(format!("{OPTIM_PREFIX}{name}"), array)?;
        }
    }
    Ok(())
}

/// Writes the module's parameters and buffers, and the optimizer's state if given, to `path`.
pub fn save_checkpoint<T: Float + NpzElement>(
    path: impl AsRef<Path>,
    module: &dyn Module<T>,
    optimizer: Option<&dyn Optimizer<T>>,
) -> Result<(), NpzError> {
    let mut bundle = NpzBundle::new();
    insert_checkpoint(&mut bundle, module, optimizer)?;
    bundle.save(path)
}

/// Reads a checkpoint written by [`save_checkpoint`] into `module` (and `optimizer`, if given).
///
/// Fails, naming the file and the array, when an array is missing, extra, of the wrong shape or dtype,
/// or non-finite; the module and optimizer are then left as they were.
pub fn load_checkpoint<T: Float + NpzElement>(
    path: impl AsRef<Path>,
    module: &dyn Module<T>,
    optimizer: Option<&mut dyn Optimizer<T>>,
) -> Result<(), NpzError> {
    restore_checkpoint(NpzBundle::load(path)?, module, optimizer)
}

/// [`load_checkpoint`] from a bundle already read, from which the caller may have taken its own
/// arrays first: every array left must be one the module (and optimizer) expects, with the same
/// all-or-nothing checks.
pub fn restore_checkpoint<T: Float + NpzElement>(
    mut bundle: NpzBundle,
    module: &dyn Module<T>,
    optimizer: Option<&mut dyn Optimizer<T>>,
) -> Result<(), NpzError> {
    let path = bundle.path().to_path_buf();
    let params = module.parameters();
    let buffers = module.buffers();
    let mut expected: BTreeSet<String> = params.iter().map(|(n, _)| format!("{PARAM_PREFIX}{n}")).collect();
    expected.extend(buffers.iter().map(|(n, _)| format!("{BUFFER_PREFIX}{n}")));
    if let Some(opt) = optimizer.as_deref() {
        expected.extend(opt.state().into_iter().map(|(n, _)| format!("{OPTIM_PREFIX}{n}")));
    }
    if let Some(missing) = expected.iter().find(|n| bundle.get(n).is_none()) {
        return Err(NpzError::Missing { path, array: missing.clone() });
    }
    let extra: Vec<String> = bundle.names().filter(|n| !expected.contains(*n)).map(str::to_string).collect();
    if !extra.is_empty() {
        return Err(NpzError::Extra { path, arrays: extra });
    }
    let param_values = params
        .iter()
        .map(|(n, p)| bundle.take_finite::<T>(&format!("{PARAM_PREFIX}{n}"), &p.shape()))
        .collect::<Result<Vec<_>, _>>()?;
    let buffer_values = buffers
        .iter()
        .map(|(n, b)| bundle.take_finite::<T>(&format!("{BUFFER_PREFIX}{n}"), &b.shape()))
        .collect::<Result<Vec<_>, _>>()?;
    if let Some(opt) = optimizer {
        opt.load_state(&mut bundle, OPTIM_PREFIX)?;
    }
    bundle.finish()?;
    for ((_, p), value) in params.iter().zip(param_values) {
        p.set(value);
    }
    for ((_, b), value) in buffers.iter().zip(buffer_values) {
        b.set(value);
    }
    Ok(())
}
