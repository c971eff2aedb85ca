//! The expression graph: hash-consed nodes (equal sub-expressions are one node, so the
//! derivatives share work with the function), simplified as they are built, and
//! differentiated symbolically — the derivatives are exact expressions, not differences.

use std::collections::HashMap;

/// Index of a node in a [`Graph`]. Children always have smaller ids than their parents,
/// so ids are a topological order.
pub type NodeId = usize;

/// The functions an expression may call.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Func {
    /// sin x
    Sin,
    /// cos x
    Cos,
    /// eˣ
    Exp,
    /// ln x (x > 0)
    Log,
    /// √x (x ≥ 0)
    Sqrt,
    /// tanh x
    Tanh,
    /// sinh x
    Sinh,
    /// cosh x
    Cosh,
    /// atan x
    Atan,
}

impl Func {
    /// Every function, with the name an expression calls it by.
    pub const ALL: [(&'static str, Func); 9] = [
        ("sin", Func::Sin),
        ("cos", Func::Cos),
        ("exp", Func::Exp),
        ("log", Func::Log),
        ("sqrt", Func::Sqrt),
        ("tanh", Func::Tanh),
        ("sinh", Func::Sinh),
        ("cosh", Func::Cosh),
        ("atan", Func::Atan),
    ];

    /// The function called `name`, if any.
    pub fn by_name(name: &str) -> Option<Func> {
        Self::ALL.iter().find(|(n, _)| *n == name).map(|(_, f)| *f)
    }

    /// Its name in an expression.
    pub fn name(self) -> &'static str {
        Self::ALL
            .iter()
            .find(|(_, f)| *f == self)
            .map(|(n, _)| *n)
            .expect("every function is listed")
    }

    /// f(x) in f64 (sin and cos: the simulations' own, [`crate::trig`]).
    #[inline]
    pub fn apply(self, x: f64) -> f64 {
        match self {
            Func::Sin => crate::trig::sin(x),
            Func::Cos => crate::trig::cos(x),
            Func::Exp => x.exp(),
            Func::Log => x.ln(),
            Func::Sqrt => x.sqrt(),
            Func::Tanh => x.tanh(),
            Func::Sinh => x.sinh(),
            Func::Cosh => x.cosh(),
            Func::Atan => x.atan(),
        }
    }
}

/// One node. Constants are stored by their bits so that nodes can be hashed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Node {
    /// A number (f64 bits).
    Const(u64),
    /// The i-th variable.
    Var(usize),
    /// a + b
    Add(NodeId, NodeId),
    /// a − b
    Sub(NodeId, NodeId),
    /// a · b
    Mul(NodeId, NodeId),
    /// a / b
    Div(NodeId, NodeId),
    /// −a
    Neg(NodeId),
    /// aⁿ for an integer n
    Powi(NodeId, i32),
    /// aᵇ for a non-integer or non-constant b (a > 0)
    Pow(NodeId, NodeId),
    /// f(a)
    Call(Func, NodeId),
}

/// A hash-consed expression DAG with simplification on construction.
#[derive(Debug, Clone, Default)]
pub struct Graph {
    nodes: Vec<Node>,
    index: HashMap<Node, NodeId>,
    derivatives: HashMap<(NodeId, usize), NodeId>,
}

/// Integer exponents up to this size are evaluated by repeated multiplication (`powi`).
const MAX_POWI: f64 = 64.0;

impl Graph {
    /// An empty graph.
    pub fn new() -> Self {
        Self::default()
    }

    /// The nodes, in topological order.
    pub fn nodes(&self) -> &[Node] {
        &self.nodes
    }

    /// The node with id `id`.
    pub fn node(&self, id: NodeId) -> Node {
        self.nodes[id]
    }

    fn intern(&mut self, n: Node) -> NodeId {
        if let Some(&id) = self.index.get(&n) {
            return id;
        }
        let id = self.nodes.len();
        self.nodes.push(n);
        self.index.insert(n, id);
        id
    }

    /// The value of a constant node.
    pub fn constant_value(&self, id: NodeId) -> Option<f64> {
        match self.nodes[id] {
            Node::Const(bits) => Some(f64::from_bits(bits)),
            _ => None,
        }
    }

    fn is(&self, id: NodeId, v: f64) -> bool {
        self.constant_value(id) == Some(v)
    }

    /// A constant (−0 is stored as 0 so that equal values are one node).
    pub fn constant(&mut self, v: f64) -> NodeId {
        let v = if v == 0.0 { 0.0 } else { v };
        self.intern(Node::Const(v.to_bits()))
    }

    /// The i-th variable.
    pub fn var(&mut self, i: usize) -> NodeId {
        self.intern(Node::Var(i))
    }

    /// a + b.
    pub fn add(&mut self, a: NodeId, b: NodeId) -> NodeId {
        match (self.constant_value(a), self.constant_value(b)) {
            (Some(x), Some(y)) => self.constant(x + y),
            (Some(0.0), _) => b,
            (_, Some(0.0)) => a,
            _ => self.intern(Node::Add(a, b)),
        }
    }

    /// a − b.
    pub fn sub(&mut self, a: NodeId, b: NodeId) -> NodeId {
        match (self.constant_value(a), self.constant_value(b)) {
            (Some(x), Some(y)) => self.constant(x - y),
            (_, Some(0.0)) => a,
            (Some(0.0), _) => self.neg(b),
            _ if a == b => self.constant(0.0),
            // (x + c) − b = x + (c − b) for a constant c: the constant meets what it cancels
            // (p²/2 + 1 − cos q evaluates as p²/2 + (1 − cos q), accurate near q = 0).
            _ => match self.nodes[a] {
                Node::Add(x, c) if self.constant_value(c).is_some() => {
                    let cb = self.sub(c, b);
                    self.add(x, cb)
                }
                _ => self.intern(Node::Sub(a, b)),
            },
        }
    }

    /// a · b (constants first; nested constant factors folded).
    pub fn mul(&mut self, a: NodeId, b: NodeId) -> NodeId {
        let (a, b) = if self.constant_value(b).is_some() && self.constant_value(a).is_none() {
            (b, a)
        } else {
            (a, b)
        };
        match (self.constant_value(a), self.constant_value(b)) {
            (Some(x), Some(y)) => self.constant(x * y),
            (Some(0.0), _) => self.constant(0.0),
            (Some(1.0), _) => b,
            (Some(-1.0), _) => self.neg(b),
            (Some(x), _) => match self.nodes[b] {
                Node::Mul(c, rest) if self.constant_value(c).is_some() => {
                    let k = self.constant(x * self.constant_value(c).expect("checked"));
                    self.mul(k, rest)
                }
                Node::Neg(inner) => {
                    let k = self.constant(-x);
                    self.mul(k, inner)
                }
                _ => self.intern(Node::Mul(a, b)),
            },
            _ => self.intern(Node::Mul(a, b)),
        }
    }

    /// a / b. Division by a power of two becomes an (exact) multiplication.
    pub fn div(&mut self, a: NodeId, b: NodeId) -> NodeId {
        match (self.constant_value(a), self.constant_value(b)) {
            (Some(x), Some(y)) => self.constant(x / y),
            (Some(0.0), _) => self.constant(0.0),
            (_, Some(1.0)) => a,
            (_, Some(y)) if y != 0.0 && is_power_of_two(y) && (1.0 / y).is_finite() => {
                let k = self.constant(1.0 / y);
                self.mul(k, a)
            }
            _ => match (self.nodes[a], self.nodes[b]) {
                (Node::Call(Func::Sinh, x), Node::Call(Func::Cosh, y)) if x == y => {
                    self.call(Func::Tanh, x)
                }
                _ => self.intern(Node::Div(a, b)),
            },
        }
    }

    /// −a.
    pub fn neg(&mut self, a: NodeId) -> NodeId {
        if let Some(x) = self.constant_value(a) {
            return self.constant(-x);
        }
        match self.nodes[a] {
            Node::Neg(inner) => inner,
            _ => self.intern(Node::Neg(a)),
        }
    }

    /// aⁿ for an integer n.
    pub fn powi(&mut self, a: NodeId, n: i32) -> NodeId {
        if let Some(x) = self.constant_value(a) {
            return self.constant(x.powi(n));
        }
        match n {
            0 => self.constant(1.0),
            1 => a,
            _ => self.intern(Node::Powi(a, n)),
        }
    }

    /// aᵇ: an integer constant b becomes `powi`, b = ½ a square root.
    pub fn pow(&mut self, a: NodeId, b: NodeId) -> NodeId {
        if let Some(y) = self.constant_value(b) {
            if y.fract() == 0.0 && y.abs() <= MAX_POWI {
                return self.powi(a, y as i32);
            }
            if y == 0.5 {
                return self.call(Func::Sqrt, a);
            }
            if let Some(x) = self.constant_value(a) {
                return self.constant(x.powf(y));
            }
        }
        self.intern(Node::Pow(a, b))
    }

    /// f(a).
    pub fn call(&mut self, f: Func, a: NodeId) -> NodeId {
        if let Some(x) = self.constant_value(a) {
            return self.constant(f.apply(x));
        }
        self.intern(Node::Call(f, a))
    }

    /// ∂e/∂x_var, as a node of this graph (memoised: the Hessian reuses the gradient's
    /// sub-derivatives).
    pub fn derivative(&mut self, e: NodeId, var: usize) -> NodeId {
        if let Some(&d) = self.derivatives.get(&(e, var)) {
            return d;
        }
        let d = match self.nodes[e] {
            Node::Const(_) => self.constant(0.0),
            Node::Var(i) => self.constant(if i == var { 1.0 } else { 0.0 }),
            Node::Add(a, b) => {
                let (da, db) = (self.derivative(a, var), self.derivative(b, var));
                self.add(da, db)
            }
            Node::Sub(a, b) => {
                let (da, db) = (self.derivative(a, var), self.derivative(b, var));
                self.sub(da, db)
            }
            Node::Mul(a, b) => {
                let (da, db) = (self.derivative(a, var), self.derivative(b, var));
                let l = self.mul(da, b);
                let r = self.mul(a, db);
                self.add(l, r)
            }
            Node::Div(a, b) => {
                // (a/b)' = a'/b − a·b'/b²
                let (da, db) = (self.derivative(a, var), self.derivative(b, var));
                let l = self.div(da, b);
                let num = self.mul(a, db);
                let b2 = self.powi(b, 2);
                let r = self.div(num, b2);
                self.sub(l, r)
            }
            Node::Neg(a) => {
                let da = self.derivative(a, var);
                self.neg(da)
            }
            Node::Powi(a, n) => {
                let da = self.derivative(a, var);
                let k = self.constant(n as f64);
                let p = self.powi(a, n - 1);
                let kp = self.mul(k, p);
                self.mul(kp, da)
            }
            Node::Pow(a, b) if self.constant_value(b).is_some() => {
                // (aᶜ)' = c·aᶜ⁻¹·a' (defined at a = 0 for c ≥ 1, unlike the general rule)
                let c = self.constant_value(b).expect("checked");
                let da = self.derivative(a, var);
                let k = self.constant(c);
                let cm1 = self.constant(c - 1.0);
                let p = self.pow(a, cm1);
                let kp = self.mul(k, p);
                self.mul(kp, da)
            }
            Node::Pow(a, b) => {
                // (aᵇ)' = aᵇ·(b'·ln a + b·a'/a)
                let (da, db) = (self.derivative(a, var), self.derivative(b, var));
                let ln = self.call(Func::Log, a);
                let t1 = self.mul(db, ln);
                let ba = self.mul(b, da);
                let t2 = self.div(ba, a);
                let s = self.add(t1, t2);
                self.mul(e, s)
            }
            // (ln a)' = a'/a and (√a)' = a'/(2√a) directly, so that quotients like
            // sinh/cosh are recognised (and ln cosh x differentiates to tanh x).
            Node::Call(Func::Log, a) => {
                let da = self.derivative(a, var);
                self.div(da, a)
            }
            Node::Call(Func::Sqrt, a) => {
                let da = self.derivative(a, var);
                let two = self.constant(2.0);
                let d = self.mul(two, e);
                self.div(da, d)
            }
            Node::Call(f, a) => {
                let da = self.derivative(a, var);
                if self.is(da, 0.0) {
                    self.constant(0.0)
                } else {
                    let outer = self.outer_derivative(f, a, e);
                    self.mul(outer, da)
                }
            }
        };
        self.derivatives.insert((e, var), d);
        d
    }

    /// f'(a) for the call node `e` = f(a).
    fn outer_derivative(&mut self, f: Func, a: NodeId, e: NodeId) -> NodeId {
        match f {
            Func::Sin => self.call(Func::Cos, a),
            Func::Cos => {
                let s = self.call(Func::Sin, a);
                self.neg(s)
            }
            Func::Exp => e,
            Func::Log => {
                let one = self.constant(1.0);
                self.div(one, a)
            }
            Func::Sqrt => {
                let two = self.constant(2.0);
                let d = self.mul(two, e);
                let one = self.constant(1.0);
                self.div(one, d)
            }
            Func::Tanh => {
                let one = self.constant(1.0);
                let t2 = self.powi(e, 2);
                self.sub(one, t2)
            }
            Func::Sinh => self.call(Func::Cosh, a),
            Func::Cosh => self.call(Func::Sinh, a),
            Func::Atan => {
                let one = self.constant(1.0);
                let a2 = self.powi(a, 2);
                let d = self.add(one, a2);
                self.div(one, d)
            }
        }
    }

    /// Whether the node depends on any variable.
    pub fn depends_on_variables(&self, id: NodeId) -> bool {
        self.constant_value(id).is_none()
    }

    /// The variables a node depends on (sorted).
    pub fn variables_of(&self, id: NodeId) -> Vec<usize> {
        let mut seen = vec![false; id + 1];
        let mut vars = Vec::new();
        let mut stack = vec![id];
        while let Some(k) = stack.pop() {
            if std::mem::replace(&mut seen[k], true) {
                continue;
            }
            match self.nodes[k] {
                Node::Const(_) => {}
                Node::Var(i) => vars.push(i),
                Node::Add(a, b)
                | Node::Sub(a, b)
                | Node::Mul(a, b)
                | Node::Div(a, b)
                | Node::Pow(a, b) => stack.extend([a, b]),
                Node::Neg(a) | Node::Powi(a, _) | Node::Call(_, a) => stack.push(a),
            }
        }
        vars.sort_unstable();
        vars.dedup();
        vars
    }
}

fn is_power_of_two(y: f64) -> bool {
    let (m, _) = frexp(y.abs());
    m == 0.5
}

/// The mantissa in [0.5, 1) and exponent of a finite non-zero x.
fn frexp(x: f64) -> (f64, i32) {
    if x == 0.0 || !x.is_finite() {
        return (x, 0);
    }
    let bits = x.to_bits();
    let exp = ((bits >> 52) & 0x7ff) as i32;
    if exp == 0 {
        // Subnormal: scale into the normal range first.
        let (m, e) = frexp(x * 2f64.powi(54));
        return (m, e - 54);
    }
    let m = f64::from_bits((bits & !(0x7ff << 52)) | (1022 << 52));
    (m, exp - 1022)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equal_sub_expressions_are_one_node() {
        let mut g = Graph::new();
        let x = g.var(0);
        let a = g.call(Func::Sin, x);
        let b = g.call(Func::Sin, x);
        assert_eq!(a, b);
    }

    #[test]
    fn the_pendulum_energy_differentiates_to_sin_q_and_p() {
        // H = p²/2 + 1 − cos q
        let mut g = Graph::new();
        let (q, p) = (g.var(0), g.var(1));
        let p2 = g.powi(p, 2);
        let two = g.constant(2.0);
        let half = g.div(p2, two);
        let one = g.constant(1.0);
        let s = g.add(half, one);
        let c = g.call(Func::Cos, q);
        let h = g.sub(s, c);
        let dq = g.derivative(h, 0);
        let dp = g.derivative(h, 1);
        assert_eq!(g.node(dq), Node::Call(Func::Sin, q));
        assert_eq!(dp, p);
        let dqq = g.derivative(dq, 0);
        assert_eq!(g.node(dqq), Node::Call(Func::Cos, q));
        let dpp = g.derivative(dp, 1);
        assert_eq!(g.constant_value(dpp), Some(1.0));
        let dqp = g.derivative(dq, 1);
        assert_eq!(g.constant_value(dqp), Some(0.0));
    }

    #[test]
    fn ln_cosh_differentiates_to_tanh() {
        let mut g = Graph::new();
        let x = g.var(0);
        let c = g.call(Func::Cosh, x);
        let h = g.call(Func::Log, c);
        let d = g.derivative(h, 0);
        assert_eq!(g.node(d), Node::Call(Func::Tanh, x));
    }

    #[test]
    fn division_by_the_smallest_subnormal_stays_a_division() {
        let mut g = Graph::new();
        let x = g.var(0);
        let tiny = g.constant(5e-324);
        let d = g.div(x, tiny);
        assert_eq!(g.node(d), Node::Div(x, tiny));
    }

    #[test]
    fn a_constant_power_differentiates_without_a_logarithm() {
        // (q²)^1.25 = |q|^2.5: its derivative is defined at 0.
        let mut g = Graph::new();
        let q = g.var(0);
        let q2 = g.powi(q, 2);
        let e = g.constant(1.25);
        let h = g.pow(q2, e);
        let d = g.derivative(h, 0);
        let v = super::super::Tape::compile(&g, 1, &[d]).eval_vec(&[0.0]);
        assert_eq!(v[0], 0.0);
    }

    #[test]
    fn powers_of_two_are_recognised() {
        assert!(is_power_of_two(2.0) && is_power_of_two(0.25) && is_power_of_two(-8.0));
        assert!(!is_power_of_two(3.0) && !is_power_of_two(0.1));
    }
}
