//! A compiled expression: the nodes some outputs need, in topological order, as a flat
//! list of register operations. Compiled once per model; evaluating it allocates nothing
//! (the caller lends the registers) and runs in f64 (the simulator) or in intervals
//! (certify's bounds) through the same code.

use super::graph::{Func, Graph, Node, NodeId};
use super::interval::Interval;

/// One operation; operands are register indices.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Op {
    Add(u32, u32),
    Sub(u32, u32),
    Mul(u32, u32),
    Div(u32, u32),
    Neg(u32),
    Powi(u32, i32),
    Pow(u32, u32),
    Call(Func, u32),
    /// sin a here, and cos a into the register of operation `cos_at` (which is then
    /// [`Op::Computed`]).
    SinCos {
        arg: u32,
        cos_at: u32,
    },
    /// cos a here, and sin a into the register of operation `sin_at`.
    CosSin {
        arg: u32,
        sin_at: u32,
    },
    /// The value was written by an earlier [`Op::SinCos`] or [`Op::CosSin`].
    Computed,
}

/// Registers: the n variables, then the constants, then one per operation.
#[derive(Debug, Clone, PartialEq)]
pub struct Tape {
    vars: usize,
    constants: Vec<f64>,
    ops: Vec<Op>,
    outputs: Vec<u32>,
}

/// What a tape computes in: f64 or [`Interval`].
pub trait Value: Copy {
    /// A constant.
    fn constant(v: f64) -> Self;
    /// Evaluates one operation.
    fn apply(regs: &[Self], op: &OpRef) -> Self;
    /// (sin x, cos x), as the calls would give them one by one.
    fn sin_cos(x: Self) -> (Self, Self);
}

/// An operation as [`Value::apply`] sees it.
#[derive(Debug, Clone, Copy)]
pub struct OpRef(Op);

impl Value for f64 {
    fn constant(v: f64) -> Self {
        v
    }
    #[inline]
    fn apply(r: &[f64], op: &OpRef) -> f64 {
        let g = |i: u32| r[i as usize];
        match op.0 {
            Op::Add(a, b) => g(a) + g(b),
            Op::Sub(a, b) => g(a) - g(b),
            Op::Mul(a, b) => g(a) * g(b),
            Op::Div(a, b) => g(a) / g(b),
            Op::Neg(a) => -g(a),
            // Squares and cubes inline: `powi` is a call into compiler-builtins, and a
            // pH energy is full of x²; the products are the bits powi gives.
            Op::Powi(a, 2) => g(a) * g(a),
            Op::Powi(a, 3) => g(a) * g(a) * g(a),
            Op::Powi(a, n) => g(a).powi(n),
            Op::Pow(a, b) => g(a).powf(g(b)),
            Op::Call(f, a) => f.apply(g(a)),
            Op::SinCos { .. } | Op::CosSin { .. } | Op::Computed => {
                unreachable!("fused operations are evaluated by Tape::eval")
            }
        }
    }
    #[inline]
    fn sin_cos(x: f64) -> (f64, f64) {
        crate::trig::sin_cos(x)
    }
}

impl Value for Interval {
    fn constant(v: f64) -> Self {
        Interval::point(v)
    }
    fn sin_cos(x: Interval) -> (Interval, Interval) {
        let one = |f: Func| {
            let v = x.call(f);
            if x.is_defined() && v.is_defined() && v.lo <= v.hi {
                v
            } else {
                Interval::new(f64::NAN, f64::NAN)
            }
        };
        (one(Func::Sin), one(Func::Cos))
    }
    /// An undefined operand (NaN ends: nothing known) makes the result undefined, and so
    /// does a result with a NaN end.
    fn apply(r: &[Interval], op: &OpRef) -> Interval {
        let g = |i: u32| r[i as usize];
        let undefined = Interval::new(f64::NAN, f64::NAN);
        let operands_defined = match op.0 {
            Op::Add(a, b) | Op::Sub(a, b) | Op::Mul(a, b) | Op::Div(a, b) | Op::Pow(a, b) => {
                g(a).is_defined() && g(b).is_defined()
            }
            Op::Neg(a) | Op::Powi(a, _) | Op::Call(_, a) => g(a).is_defined(),
            Op::SinCos { .. } | Op::CosSin { .. } | Op::Computed => {
                unreachable!("fused operations are evaluated by Tape::eval")
            }
        };
        if !operands_defined {
            return undefined;
        }
        let v = match op.0 {
            Op::Add(a, b) => g(a) + g(b),
            Op::Sub(a, b) => g(a) - g(b),
            Op::Mul(a, b) => g(a) * g(b),
            Op::Div(a, b) => g(a) / g(b),
            Op::Neg(a) => -g(a),
            Op::Powi(a, n) => g(a).powi(n),
            Op::Pow(a, b) => g(a).pow(g(b)),
            Op::Call(f, a) => g(a).call(f),
            Op::SinCos { .. } | Op::CosSin { .. } | Op::Computed => unreachable!(),
        };
        if v.is_defined() && v.lo <= v.hi {
            v
        } else {
            undefined
        }
    }
}

/// Pairs every sin(a) with a cos(a) of the same register into one evaluation of both.
/// Why: a pH energy with a cosine has a sine in its gradient (the pendulum's 1 − cos q
/// gives sin q), and one `sin_cos` costs about what one of the two calls does.
fn fuse_sin_cos(ops: &mut [Op]) {
    for k in 0..ops.len() {
        let (func, arg) = match ops[k] {
            Op::Call(f @ (Func::Sin | Func::Cos), a) => (f, a),
            _ => continue,
        };
        let partner = if func == Func::Sin {
            Func::Cos
        } else {
            Func::Sin
        };
        let Some(other) = (k + 1..ops.len()).find(|&j| ops[j] == Op::Call(partner, arg)) else {
            continue;
        };
        ops[k] = match func {
            Func::Sin => Op::SinCos {
                arg,
                cos_at: other as u32,
            },
            _ => Op::CosSin {
                arg,
                sin_at: other as u32,
            },
        };
        ops[other] = Op::Computed;
    }
}

impl Tape {
    /// Compiles the nodes `outputs` need, for `vars` variables.
    pub fn compile(graph: &Graph, vars: usize, outputs: &[NodeId]) -> Self {
        let nodes = graph.nodes();
        let mut needed = vec![false; nodes.len()];
        let mut stack: Vec<NodeId> = outputs.to_vec();
        while let Some(k) = stack.pop() {
            if std::mem::replace(&mut needed[k], true) {
                continue;
            }
            match nodes[k] {
                Node::Const(_) | Node::Var(_) => {}
                Node::Add(a, b)
                | Node::Sub(a, b)
                | Node::Mul(a, b)
                | Node::Div(a, b)
                | Node::Pow(a, b) => stack.extend([a, b]),
                Node::Neg(a) | Node::Powi(a, _) | Node::Call(_, a) => stack.push(a),
            }
        }
        let mut constants = Vec::new();
        let mut reg = vec![u32::MAX; nodes.len()];
        for (k, n) in nodes.iter().enumerate() {
            match *n {
                Node::Var(i) if needed[k] => reg[k] = i as u32,
                Node::Const(bits) if needed[k] => {
                    reg[k] = (vars + constants.len()) as u32;
                    constants.push(f64::from_bits(bits));
                }
                _ => {}
            }
        }
        let base = vars + constants.len();
        let mut ops = Vec::new();
        for (k, n) in nodes.iter().enumerate() {
            if !needed[k] {
                continue;
            }
            let r = |id: NodeId| reg[id];
            let op = match *n {
                Node::Const(_) | Node::Var(_) => continue,
                Node::Add(a, b) => Op::Add(r(a), r(b)),
                Node::Sub(a, b) => Op::Sub(r(a), r(b)),
                Node::Mul(a, b) => Op::Mul(r(a), r(b)),
                Node::Div(a, b) => Op::Div(r(a), r(b)),
                Node::Neg(a) => Op::Neg(r(a)),
                Node::Powi(a, e) => Op::Powi(r(a), e),
                Node::Pow(a, b) => Op::Pow(r(a), r(b)),
                Node::Call(f, a) => Op::Call(f, r(a)),
            };
            reg[k] = (base + ops.len()) as u32;
            ops.push(op);
        }
        fuse_sin_cos(&mut ops);
        let outputs = outputs.iter().map(|&o| reg[o]).collect();
        Self {
            vars,
            constants,
            ops,
            outputs,
        }
    }

    /// Registers an evaluation needs.
    pub fn registers(&self) -> usize {
        self.vars + self.constants.len() + self.ops.len()
    }

    /// Number of outputs.
    pub fn outputs(&self) -> usize {
        self.outputs.len()
    }

    /// Number of operations (what an evaluation costs).
    pub fn len(&self) -> usize {
        self.ops.len()
    }

    /// No operation (every output is a variable or a constant).
    pub fn is_empty(&self) -> bool {
        self.ops.is_empty()
    }

    /// Evaluates the outputs at `x` into `out`, using `regs` (at least
    /// [`Tape::registers`] long) as scratch.
    #[inline]
    pub fn eval<T: Value>(&self, x: &[T], regs: &mut [T], out: &mut [T]) {
        let n = self.vars;
        regs[..n].copy_from_slice(&x[..n]);
        for (r, c) in regs[n..].iter_mut().zip(&self.constants) {
            *r = T::constant(*c);
        }
        let base = n + self.constants.len();
        for (k, op) in self.ops.iter().enumerate() {
            match *op {
                Op::SinCos { arg, cos_at } => {
                    let (sin, cos) = T::sin_cos(regs[arg as usize]);
                    regs[base + k] = sin;
                    regs[base + cos_at as usize] = cos;
                }
                Op::CosSin { arg, sin_at } => {
                    let (sin, cos) = T::sin_cos(regs[arg as usize]);
                    regs[base + k] = cos;
                    regs[base + sin_at as usize] = sin;
                }
                Op::Computed => {}
                _ => regs[base + k] = T::apply(regs, &OpRef(*op)),
            }
        }
        for (o, &r) in out.iter_mut().zip(&self.outputs) {
            *o = regs[r as usize];
        }
    }

    /// (variables, constants, operations, output registers), for the tape's Taylor form.
    pub(super) fn parts(&self) -> (usize, &[f64], &[Op], &[u32]) {
        (self.vars, &self.constants, &self.ops, &self.outputs)
    }

    /// Evaluates into a fresh vector (analysis, not the hot loop).
    pub fn eval_vec<T: Value>(&self, x: &[T]) -> Vec<T> {
        let mut regs = vec![T::constant(0.0); self.registers()];
        let mut out = vec![T::constant(0.0); self.outputs.len()];
        self.eval(x, &mut regs, &mut out);
        out
    }
}
