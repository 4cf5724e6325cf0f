//! Elementwise primitives (with NumPy broadcasting) and the elementwise ops composed from them.

use crate::autograd::{BackwardOp, rules};
use crate::ops::arrays::{map_binary, map_unary};
use crate::tensor::{Float, Tensor};

rules! {
    /// The elementwise primitives.
    const RULES;
    /// `a + b`; rule: `(g, g)`.
    AddOp = "add", |_, c| vec![Some(c.g().clone()), Some(c.g().clone())];
    /// `a - b`; rule: `(g, -g)`.
    SubOp = "sub", |_, c| vec![Some(c.g().clone()), c.grad(1, || c.g().neg())];
    /// `a * b`; rule: `(g b, g a)`.
    MulOp = "mul", |_, c| vec![c.grad(0, || c.g().mul(c.input(1))), c.grad(1, || c.g().mul(c.input(0)))];
    /// `a / b`; rule: `(g / b, -(g / b) (a / b))`, with `a / b` the output.
    DivOp = "div", |_, c| {
        let g_over_b = c.g().div(c.input(1));
        let grad_b = c.grad(1, || g_over_b.mul(c.out()).neg());
        vec![c.needs(0).then_some(g_over_b), grad_b]
    };
    /// `-a`; rule: `-g`.
    NegOp = "neg", |_, c| vec![Some(c.g().neg())];
    /// `exp(a)`; rule: `g exp(a)` (the output).
    ExpOp = "exp", |_, c| vec![Some(c.g().mul(c.out()))];
    /// `ln(a)`; rule: `g / a`.
    LogOp = "log", |_, c| vec![Some(c.g().div(c.input(0)))];
    /// `sqrt(a)`; rule: `g / (2 sqrt(a))`, as `(g / out) 0.5`.
    SqrtOp = "sqrt", |_, c| vec![Some(c.g().div(c.out()).mul_scalar(T::from_f64(0.5)))];
    /// `a^p` for a constant `p`; rule: `g p a^(p-1)` (`0` for `p = 0`, `g` for `p = 1`, `g a p` for
    /// `p = 2`).
    PowScalarOp<T> { exponent: T } = "pow", |op, c| {
        let (p, g, a) = (op.exponent, c.g(), c.input(0));
        let grad = if p == T::zero() {
            g.zeros_like()
        } else if p == T::one() {
            g.clone()
        } else if p == T::from_f64(2.0) {
            g.mul(a).mul_scalar(p)
        } else {
            g.mul(&a.pow(p - T::one())).mul_scalar(p)
        };
        vec![Some(grad)]
    };
    /// `tanh(a)`; rule: `g (1 - tanh(a)^2)`, with `tanh(a)` the output.
    TanhOp = "tanh", |_, c| vec![Some(c.g().mul(&c.out().mul(c.out()).neg().add_scalar(T::one())))];
    /// `leaky_relu(a)`; rule: `leaky_relu_mask(g, a)`.
    LeakyReluOp<T> { slope: T } = "leaky_relu",
        |op, c| vec![Some(c.g().leaky_relu_mask(c.input(0), op.slope))];
    /// `leaky_relu_mask(a, m)`; rule: `(leaky_relu_mask(g, m), None)` (zero almost everywhere in `m`).
    LeakyReluMaskOp<T> { slope: T } = "leaky_relu_mask",
        |op, c| vec![Some(c.g().leaky_relu_mask(c.input(1), op.slope)), None];
}

fn unary<T: Float>(
    x: &Tensor<T>,
    f: impl Fn(T) -> T + Sync + Send,
    op: impl BackwardOp<T> + 'static,
) -> Tensor<T> {
    let value = map_unary(&x.view(), f);
    Tensor::from_op(value, op, vec![x.clone()])
}

fn binary<T: Float>(
    a: &Tensor<T>,
    b: &Tensor<T>,
    f: impl Fn(T, T) -> T + Sync + Send,
    op: impl BackwardOp<T> + 'static,
) -> Tensor<T> {
    let value = map_binary(op.name(), &a.view(), &b.view(), f);
    Tensor::from_op(value, op, vec![a.clone(), b.clone()])
}

impl<T: Float> Tensor<T> {
    /// `self + other` elementwise, with broadcasting (primitive).
    pub fn add(&self, other: &Tensor<T>) -> Tensor<T> {
        binary(self, other, |x, y| x + y, AddOp)
    }

    /// `self - other` elementwise, with broadcasting (primitive).
    pub fn sub(&self, other: &Tensor<T>) -> Tensor<T> {
        binary(self, other, |x, y| x - y, SubOp)
    }

    /// `self * other` elementwise, with broadcasting (primitive).
    pub fn mul(&self, other: &Tensor<T>) -> Tensor<T> {
        binary(self, other, |x, y| x * y, MulOp)
    }

    /// `self / other` elementwise, with broadcasting (primitive).
    pub fn div(&self, other: &Tensor<T>) -> Tensor<T> {
        binary(self, other, |x, y| x / y, DivOp)
    }

    /// `-self` (primitive).
    pub fn neg(&self) -> Tensor<T> {
        unary(self, |x| -x, NegOp)
    }

    /// `exp(self)` elementwise (primitive).
    pub fn exp(&self) -> Tensor<T> {
        unary(self, T::exp, ExpOp)
    }

    /// Natural logarithm elementwise (primitive).
    pub fn log(&self) -> Tensor<T> {
        unary(self, T::ln, LogOp)
    }

    /// Square root elementwise (primitive).
    pub fn sqrt(&self) -> Tensor<T> {
        unary(self, T::sqrt, SqrtOp)
    }

    /// `self^exponent` elementwise for a constant exponent (primitive).
    pub fn pow(&self, exponent: T) -> Tensor<T> {
        if exponent == T::from_f64(2.0) {
            return unary(self, |x| x * x, PowScalarOp { exponent });
        }
        unary(self, move |x| x.powf(exponent), PowScalarOp { exponent })
    }

    /// Hyperbolic tangent elementwise (primitive).
    pub fn tanh(&self) -> Tensor<T> {
        unary(self, T::tanh, TanhOp)
    }

    /// `self * mask` for a constant `mask` (broadcast): the primitive `mul` with a constant operand.
    /// Abs and dropout are built on it, so their second derivatives are zero.
    pub fn mul_constant(&self, mask: ndarray::ArrayD<T>) -> Tensor<T> {
        self.mul(&Tensor::from_array(mask))
    }

    /// `self + c` (composed: add with a constant scalar).
    pub fn add_scalar(&self, c: T) -> Tensor<T> {
        self.add(&Tensor::scalar(c))
    }

    /// `self - c` (composed).
    pub fn sub_scalar(&self, c: T) -> Tensor<T> {
        self.add(&Tensor::scalar(-c))
    }

    /// `self * c` (composed: mul with a constant scalar).
    pub fn mul_scalar(&self, c: T) -> Tensor<T> {
        self.mul(&Tensor::scalar(c))
    }

    /// `self / c` (composed: mul with the constant `1 / c`).
    pub fn div_scalar(&self, c: T) -> Tensor<T> {
        self.mul(&Tensor::scalar(T::one() / c))
    }

    /// `c - self` (composed).
    pub fn rsub_scalar(&self, c: T) -> Tensor<T> {
        self.neg().add_scalar(c)
    }

    /// `self * self` (composed: `pow(2)`).
    pub fn square(&self) -> Tensor<T> {
        self.pow(T::from_f64(2.0))
    }

    /// `1 / self` (composed: `pow(-1)`).
    pub fn reciprocal(&self) -> Tensor<T> {
        self.pow(-T::one())
    }

    /// `|self|` (composed: `self * sign(self)` with a constant sign; the derivative at 0 is 0).
    pub fn abs(&self) -> Tensor<T> {
        let sign = self.value().mapv(|x| {
            if x > T::zero() {
                T::one()
            } else if x < T::zero() {
                -T::one()
            } else {
                T::zero()
            }
        });
        self.mul_constant(sign)
    }

    /// `max(self, 0)`: [`Tensor::leaky_relu`] with slope 0.
    pub fn relu(&self) -> Tensor<T> {
        self.leaky_relu(T::zero())
    }

    /// Leaky relu: `x` for `x > 0`, `slope x` otherwise (primitive, one pass). Its rule is
    /// [`Tensor::leaky_relu_mask`] of the gradient by the input, whose own rule is itself (its
    /// derivative in the input is zero almost everywhere, as for a constant mask).
    pub fn leaky_relu(&self, slope: T) -> Tensor<T> {
        unary(self, move |x| if x > T::zero() { x } else { slope * x }, LeakyReluOp { slope })
    }

    /// `self` where `by > 0` and `slope self` elsewhere (primitive, one pass; the backward rule of
    /// [`Tensor::leaky_relu`]). `self` and `by` have the same shape. The gradient flows to `self` only:
    /// the derivative in `by` is zero almost everywhere.
    ///
    /// Panics naming both shapes if they differ.
    pub fn leaky_relu_mask(&self, by: &Tensor<T>, slope: T) -> Tensor<T> {
        assert_eq!(
            self.shape(),
            by.shape(),
            "leaky_relu_mask: values {:?} and mask input {:?} differ in shape",
            self.shape(),
            by.shape()
        );
        let value = map_binary("leaky_relu_mask", &self.view(), &by.view(), move |g, x| {
            if x > T::zero() { g } else { slope * g }
        });
        Tensor::from_op(value, LeakyReluMaskOp { slope }, vec![self.clone(), by.clone()])
    }

    /// Logistic sigmoid `1 / (1 + exp(-x))`, composed stably as `(tanh(x / 2) + 1) / 2`.
    pub fn sigmoid(&self) -> Tensor<T> {
        let half = T::from_f64(0.5);
        self.mul_scalar(half).tanh().add_scalar(T::one()).mul_scalar(half)
    }
}

macro_rules! binary_operator {
    ($trait:ident, $method:ident) => {
        impl<T: Float> std::ops::$trait<&Tensor<T>> for &Tensor<T> {
            type Output = Tensor<T>;
            fn $method(self, rhs: &Tensor<T>) -> Tensor<T> {
                Tensor::$method(self, rhs)
            }
        }
        impl<T: Float> std::ops::$trait<Tensor<T>> for Tensor<T> {
            type Output = Tensor<T>;
            fn $method(self, rhs: Tensor<T>) -> Tensor<T> {
                Tensor::$method(&self, &rhs)
            }
        }
        impl<T: Float> std::ops::$trait<&Tensor<T>> for Tensor<T> {
            type Output = Tensor<T>;
            fn $method(self, rhs: &Tensor<T>) -> Tensor<T> {
                Tensor::$method(&self, rhs)
            }
        }
        impl<T: Float> std::ops::$trait<Tensor<T>> for &Tensor<T> {
            type Output = Tensor<T>;
            fn $method(self, rhs: Tensor<T>) -> Tensor<T> {
                Tensor::$method(self, &rhs)
            }
        }
    };
}

binary_operator!(Add, add);
binary_operator!(Sub, sub);
binary_operator!(Mul, mul);
binary_operator!(Div, div);

impl<T: Float> std::ops::Neg for &Tensor<T> {
    type Output = Tensor<T>;
    fn neg(self) -> Tensor<T> {
        Tensor::neg(self)
    }
}

impl<T: Float> std::ops::Neg for Tensor<T> {
    type Output = Tensor<T>;
    fn neg(self) -> Tensor<T> {
        Tensor::neg(&self)
    }
}
