//! Reverse-mode automatic differentiation over the dynamic graph of recorded ops.
//!
//! The engine walks the graph from the outputs to the inputs in decreasing tensor id (a reverse
//! topological order, because every op's inputs are older than its output), calls each op's
//! [`BackwardOp::vjp`] rule, un-broadcasts the returned gradients to the input shapes with a differentiable
//! `sum_to`, and accumulates the gradients of tensors used several times. The order of all of this is
//! fixed by the ids, so the same computation gives bitwise the same gradients.
//!
//! With `create_graph = true` the rules run with grad mode on and record their own ops, so the returned
//! gradients can be differentiated again (a gradient penalty, a Hessian-vector product). With
//! `create_graph = false` they run under [`no_grad`] and nothing is recorded.

use std::cell::Cell;
use std::collections::{BTreeMap, HashMap, HashSet};

use crate::tensor::{Float, Tensor};

/// The backward rule of a recorded op: its name and its vector-Jacobian product.
///
/// Rules are written only in [`Tensor`] ops (never on raw arrays), so that they are themselves
/// recorded when the engine runs with `create_graph = true`; second-order gradients then work by
/// construction. A rule returns one entry per input: `None` for an input that gets no gradient.
/// Elementwise rules may return a gradient in the (broadcast) output shape: the engine reduces it to
/// the input's shape with [`Tensor::sum_to`]. The engine's own primitives declare their rules with
/// the crate's `rules!` macro, as formulas; a primitive defined elsewhere implements this trait by
/// hand and records itself with [`Tensor::from_op`].
pub trait BackwardOp<T: Float>: Send + Sync {
    /// The op's name, used in panic messages and [`Tensor::op_name`].
    fn name(&self) -> &'static str;

    /// The gradients with respect to the op's inputs, given what [`Vjp`] holds. A rule may skip the
    /// work for an input that does not need a gradient ([`Vjp::grad`]); the engine ignores the
    /// entries of such inputs.
    fn vjp(&self, ctx: &Vjp<'_, T>) -> Vec<Option<Tensor<T>>>;
}

/// What a backward rule sees: the op's inputs and output, the gradient `g` of the differentiated
/// quantity with respect to the output, and which inputs need a gradient in this pass.
pub struct Vjp<'a, T: Float> {
    inputs: &'a [Tensor<T>],
    output: &'a Tensor<T>,
    grad_output: &'a Tensor<T>,
    needs_grad: &'a [bool],
}

impl<'a, T: Float> Vjp<'a, T> {
    /// The context of one rule call; `needs_grad` has one entry per input.
    pub(crate) fn new(
        inputs: &'a [Tensor<T>],
        output: &'a Tensor<T>,
        grad_output: &'a Tensor<T>,
        needs_grad: &'a [bool],
    ) -> Self {
        debug_assert_eq!(inputs.len(), needs_grad.len(), "one needs_grad flag per input");
        Self { inputs, output, grad_output, needs_grad }
    }

    /// Input `i` of the op.
    pub fn input(&self, i: usize) -> &'a Tensor<T> {
        &self.inputs[i]
    }

    /// Every input of the op, in order.
    pub fn inputs(&self) -> &'a [Tensor<T>] {
        self.inputs
    }

    /// The op's output.
    pub fn out(&self) -> &'a Tensor<T> {
        self.output
    }

    /// The gradient `g` of the differentiated quantity with respect to the output.
    pub fn g(&self) -> &'a Tensor<T> {
        self.grad_output
    }

    /// Whether input `i` needs a gradient in this pass.
    pub fn needs(&self, i: usize) -> bool {
        self.needs_grad[i]
    }

    /// `Some(gradient())` when input `i` needs a gradient; otherwise `None`, and `gradient` is not run.
    pub fn grad(&self, i: usize, gradient: impl FnOnce() -> Tensor<T>) -> Option<Tensor<T>> {
        self.needs(i).then(gradient)
    }
}

/// Declares backward rules: for each, an op struct (a unit struct or one with fields), its
/// [`BackwardOp`] name and its rule, plus a `const` listing the names the block declares (for
/// [`crate::ops::primitive_names`]; an unlisted block is dead code, which the lints reject).
///
/// A rule reads `Name { fields } = "name", |op, c| formula;` (`Name<T> { .. }` when a field holds a
/// `T`), where `op` binds the struct (its fields) and `c` the [`Vjp`] context, and the type parameter
/// `T` (a [`Float`]) is in scope. For example, the rule of `exp`, whose derivative is its output:
/// `ExpOp = "exp", |_, c| vec![Some(c.g().mul(c.out()))];`.
macro_rules! rules {
    (
        $(#[$list_attr:meta])*
        const $list:ident;
        $(
            $(#[$attr:meta])*
            $name:ident $(<$param:ident>)? $({ $($field:ident: $ty:ty),* $(,)? })? = $op_name:literal,
            |$op:pat_param, $ctx:ident| $rule:expr;
        )*
    ) => {
        $(#[$list_attr])*
        pub(crate) const $list: &[&str] = &[$($op_name),*];
        $(
            $crate::autograd::rules!(@struct $(#[$attr])* $name $(<$param>)? $({ $($field: $ty),* })?);
            impl<T: $crate::tensor::Float> $crate::autograd::BackwardOp<T> for $name $(<$param>)? {
                fn name(&self) -> &'static str {
                    $op_name
                }
                fn vjp(
                    &self,
                    $ctx: &$crate::autograd::Vjp<'_, T>,
                ) -> Vec<Option<$crate::tensor::Tensor<T>>> {
                    let $op = self;
                    $rule
                }
            }
        )*
    };
    (@struct $(#[$attr:meta])* $name:ident) => {
        $(#[$attr])*
        struct $name;
    };
    (@struct $(#[$attr:meta])* $name:ident $(<$param:ident>)? { $($field:ident: $ty:ty),* }) => {
        $(#[$attr])*
        struct $name $(<$param>)? { $($field: $ty),* }
    };
}
pub(crate) use rules;

thread_local! {
    static GRAD_ENABLED: Cell<bool> = const { Cell::new(true) };
}

/// Whether ops on this thread are recorded (grad mode). On by default.
pub fn is_grad_enabled() -> bool {
    GRAD_ENABLED.with(Cell::get)
}

/// Restores the previous grad mode of this thread when dropped.
#[must_use = "grad mode is restored as soon as the guard is dropped"]
#[derive(Debug)]
pub struct GradModeGuard {
    previous: bool,
}

impl GradModeGuard {
    /// Sets this thread's grad mode to `enabled` until the guard is dropped.
    pub fn new(enabled: bool) -> Self {
        let previous = GRAD_ENABLED.with(|flag| flag.replace(enabled));
        Self { previous }
    }
}

impl Drop for GradModeGuard {
    fn drop(&mut self) {
        GRAD_ENABLED.with(|flag| flag.set(self.previous));
    }
}

/// A guard that turns recording off on this thread until dropped.
pub fn no_grad_guard() -> GradModeGuard {
    GradModeGuard::new(false)
}

/// Runs `f` with recording off on this thread (like `torch.no_grad()`).
pub fn no_grad<R>(f: impl FnOnce() -> R) -> R {
    let _guard = GradModeGuard::new(false);
    f()
}

/// Runs `f` with recording on on this thread (like `torch.enable_grad()`).
pub fn enable_grad<R>(f: impl FnOnce() -> R) -> R {
    let _guard = GradModeGuard::new(true);
    f()
}

/// Gradients of `outputs` with respect to `inputs`, like `torch.autograd.grad`.
///
/// The differentiated quantity is `sum_k <grad_outputs[k], outputs[k]>`; without `grad_outputs` every
/// output is weighted by ones (for a scalar loss: its plain gradient). The result has one entry per
/// input: `None` when the outputs do not depend on that input through recorded ops (an unused
/// parameter, or a tensor that does not require a gradient).
///
/// With `create_graph = true` the returned gradients are recorded and can be differentiated again;
/// with `false` the backward pass runs under [`no_grad`] and the gradients are constants.
///
/// Panics when `grad_outputs` has a different length than `outputs` or a gradient's shape differs from
/// its output's shape.
pub fn grad<T: Float>(
    outputs: &[Tensor<T>],
    inputs: &[Tensor<T>],
    grad_outputs: Option<&[Tensor<T>]>,
    create_graph: bool,
) -> Vec<Option<Tensor<T>>> {
    if let Some(seeds) = grad_outputs {
        assert_eq!(
            seeds.len(),
            outputs.len(),
            "grad: {} grad_outputs for {} outputs",
            seeds.len(),
            outputs.len()
        );
    }
    // Every tensor reachable from the outputs through recorded ops, keyed (and so ordered) by id.
    let mut graph: BTreeMap<u64, Tensor<T>> = BTreeMap::new();
    let mut stack: Vec<Tensor<T>> = outputs.iter().filter(|t| t.requires_grad()).cloned().collect();
    while let Some(tensor) = stack.pop() {
        if graph.contains_key(&tensor.id()) {
            continue;
        }
        for input in tensor.op_inputs() {
            if input.requires_grad() && !graph.contains_key(&input.id()) {
                stack.push(input.clone());
            }
        }
        graph.insert(tensor.id(), tensor);
    }

    // A tensor is needed when it is an input or depends on one: only those get gradients.
    let input_ids: HashSet<u64> = inputs.iter().map(Tensor::id).collect();
    let mut needed: HashSet<u64> = HashSet::new();
    for (&id, tensor) in &graph {
        if input_ids.contains(&id) || tensor.op_inputs().iter().any(|input| needed.contains(&input.id())) {
            needed.insert(id);
        }
    }

    let _mode = GradModeGuard::new(create_graph);
    let mut grads: HashMap<u64, Tensor<T>> = HashMap::new();
    for (k, output) in outputs.iter().enumerate() {
        if !needed.contains(&output.id()) {
            continue;
        }
        let seed = match grad_outputs {
            Some(seeds) => {
                assert_eq!(
                    seeds[k].shape(),
                    output.shape(),
                    "grad: grad_output {k} has shape {:?}, its output has shape {:?}",
                    seeds[k].shape(),
                    output.shape()
                );
                seeds[k].clone()
            }
            None => output.ones_like(),
        };
        accumulate(&mut grads, output.id(), seed, create_graph);
    }

    for (id, tensor) in graph.iter().rev() {
        if !needed.contains(id) {
            continue;
        }
        let Some(node) = tensor.node() else { continue };
        // Gradients of intermediate tensors are released as soon as they are used.
        let grad_output = if input_ids.contains(id) { grads.get(id).cloned() } else { grads.remove(id) };
        let Some(grad_output) = grad_output else { continue };
        let needs_grad: Vec<bool> = node.inputs.iter().map(|input| needed.contains(&input.id())).collect();
        if !needs_grad.iter().any(|&need| need) {
            continue;
        }
        let input_grads = node.op.vjp(&Vjp::new(&node.inputs, tensor, &grad_output, &needs_grad));
        assert_eq!(
            input_grads.len(),
            node.inputs.len(),
            "{}: backward returned {} gradients for {} inputs",
            node.op.name(),
            input_grads.len(),
            node.inputs.len()
        );
        for ((input, input_grad), need) in node.inputs.iter().zip(input_grads).zip(needs_grad) {
            let Some(input_grad) = input_grad else { continue };
            if !need {
                continue;
            }
            let input_grad = if input_grad.shape() == input.shape() {
                input_grad
            } else {
                unbroadcast(node.op.name(), input_grad, input.shape())
            };
            accumulate(&mut grads, input.id(), input_grad, create_graph);
        }
    }
    inputs.iter().map(|input| grads.get(&input.id()).cloned()).collect()
}

/// Reduces a gradient in a broadcast shape to the shape of the op's input.
fn unbroadcast<T: Float>(op: &'static str, grad: Tensor<T>, shape: &[usize]) -> Tensor<T> {
    assert!(
        crate::ops::arrays::broadcasts_to(shape, grad.shape()),
        "{op}: backward returned a gradient of shape {:?} for an input of shape {:?}",
        grad.shape(),
        shape
    );
    grad.sum_to(shape)
}

fn accumulate<T: Float>(grads: &mut HashMap<u64, Tensor<T>>, id: u64, grad: Tensor<T>, create_graph: bool) {
    use std::collections::hash_map::Entry;
    match grads.entry(id) {
        Entry::Vacant(slot) => {
            slot.insert(grad);
        }
        Entry::Occupied(mut slot) => {
            if !create_graph && slot.get_mut().try_add_assign(&grad) {
                return;
            }
            let sum = slot.get().add(&grad);
            slot.insert(sum);
        }
    }
}

impl<T: Float> Tensor<T> {
    /// Gradients of this scalar with respect to `params` (first order, nothing recorded); zeros for
    /// a parameter the scalar does not depend on.
    ///
    /// Panics when `self` does not hold exactly one element.
    pub fn backward_wrt(&self, params: &[Tensor<T>]) -> Vec<Tensor<T>> {
        assert_eq!(self.len(), 1, "backward_wrt: the loss must be a scalar, got shape {:?}", self.shape());
        grad(std::slice::from_ref(self), params, None, false)
            .into_iter()
            .zip(params)
            .map(|(g, p)| g.unwrap_or_else(|| p.zeros_like()))
            .collect()
    }
}
