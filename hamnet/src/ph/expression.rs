//! A pH system from a scenario file (`kind = "ph"`): constant J, R, G and a Hamiltonian
//! written as an expression over named states (the paper's Assumption 3). The gradient
//! and the Hessian are exact symbolic derivatives compiled once; the Hessian bounds
//! certify needs (Assumption 4) are interval enclosures over the state space or a box.

use super::{
    check_structure, min_eigenvalue, ConstantStructure, EnergyShape, HessianBounds, Jets,
    PortHamiltonian, Series, StateBox, StateLabel, StructureError,
};
use crate::expr::{self, Graph, Interval, NodeId, Scope, Symbol, Tape, TaylorTape};
use nalgebra::DMatrix;
use std::cell::RefCell;
use std::collections::{BTreeMap, BinaryHeap, HashMap};

/// What a scenario says about an expression model.
#[derive(Debug, Clone)]
pub struct ExpressionSpec<'a> {
    /// "Plant" or "Controller" (figure titles).
    pub role: &'static str,
    /// State names, in order.
    pub states: &'a [String],
    /// H as an expression over the states and parameters.
    pub hamiltonian: &'a str,
    /// Named constants the expression may use.
    pub params: &'a BTreeMap<String, f64>,
    /// Structure matrix J (n × n).
    pub j: DMatrix<f64>,
    /// Dissipation matrix R (n × n).
    pub r: DMatrix<f64>,
    /// Input matrix G (n × m).
    pub g: DMatrix<f64>,
    /// Units of the states (empty: unknown).
    pub units: &'a [String],
    /// Unit of the output y.
    pub output_unit: &'a str,
    /// Unit of H.
    pub energy_unit: &'a str,
}

/// Why an expression model cannot be built: the scenario key (relative to `[plant]` or
/// `[controller]`) and what is wrong, with the column for expression errors.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{message}")]
pub struct ExpressionPhError {
    /// "hamiltonian", "states", "params", "units", "j", "r" or "g".
    pub key: &'static str,
    /// What is wrong.
    pub message: String,
}

fn error(key: &'static str, message: impl Into<String>) -> ExpressionPhError {
    ExpressionPhError {
        key,
        message: message.into(),
    }
}

/// A validated expression pH system.
#[derive(Debug, Clone, PartialEq)]
pub struct ExpressionPh {
    states: Vec<String>,
    labels: Vec<StateLabel>,
    output_unit: String,
    energy_unit: String,
    j: DMatrix<f64>,
    r: DMatrix<f64>,
    g: DMatrix<f64>,
    /// Outputs H, ∂H/∂x_0, …, ∂H/∂x_{n−1}.
    energy: Tape,
    /// Outputs ∂²H/∂x_i∂x_k for i ≤ k, row by row.
    hessian: Tape,
    /// The energy tape in Taylor mode (the exact integrator's series).
    taylor: TaylorTape,
    /// The states the Hessian depends on (the axes worth subdividing).
    hessian_vars: Vec<usize>,
    /// Non-zero (J − R)_{ik} as (i, k, value), row by row.
    drift: Vec<(usize, usize, f64)>,
    /// Non-zero G_{ik} as (i, k, value), row by row.
    input: Vec<(usize, usize, f64)>,
    global_bounds: HessianBounds,
    shape: EnergyShape,
}

struct Names<'a> {
    states: &'a [String],
    params: &'a BTreeMap<String, f64>,
}

impl Scope for Names<'_> {
    fn lookup(&self, name: &str) -> Option<Symbol> {
        if let Some(i) = self.states.iter().position(|s| s == name) {
            return Some(Symbol::Var(i));
        }
        self.params.get(name).map(|v| Symbol::Const(*v))
    }
    fn describe(&self) -> String {
        let params = if self.params.is_empty() {
            "none".to_string()
        } else {
            self.params.keys().cloned().collect::<Vec<_>>().join(", ")
        };
        format!("states: {}; parameters: {params}", self.states.join(", "))
    }
}

fn is_identifier(s: &str) -> bool {
    let mut c = s.chars();
    c.next().is_some_and(|f| f.is_alphabetic() || f == '_')
        && c.all(|ch| ch.is_alphanumeric() || ch == '_')
}

fn check_names(states: &[String], params: &BTreeMap<String, f64>) -> Result<(), ExpressionPhError> {
    if states.is_empty() {
        return Err(error("states", "must name at least one state"));
    }
    for (i, s) in states.iter().enumerate() {
        if !is_identifier(s) {
            return Err(error(
                "states",
                format!("`{s}` is not a name (a letter or _, then letters, digits or _)"),
            ));
        }
        if expr::Func::by_name(s).is_some() || s == "pi" {
            return Err(error(
                "states",
                format!("`{s}` is a function or constant name"),
            ));
        }
        if states[..i].contains(s) {
            return Err(error("states", format!("`{s}` is named twice")));
        }
    }
    for (name, v) in params {
        if !is_identifier(name) || expr::Func::by_name(name).is_some() || name == "pi" {
            return Err(error(
                "params",
                format!("`{name}` is not a usable parameter name"),
            ));
        }
        if states.contains(name) {
            return Err(error("params", format!("`{name}` is also a state")));
        }
        if !v.is_finite() {
            return Err(error("params", format!("`{name}` is not finite ({v})")));
        }
    }
    Ok(())
}

fn structure_key(e: &StructureError) -> &'static str {
    match e {
        StructureError::Shape { name: "J", .. } | StructureError::JNotSkew(_) => "j",
        StructureError::Shape { name: "R", .. }
        | StructureError::RNotSymmetric(_)
        | StructureError::RNotPsd(_) => "r",
        StructureError::NonFinite("J") => "j",
        StructureError::NonFinite("R") => "r",
        _ => "g",
    }
}

fn sparse(a: &DMatrix<f64>) -> Vec<(usize, usize, f64)> {
    let mut v = Vec::new();
    for i in 0..a.nrows() {
        for k in 0..a.ncols() {
            if a[(i, k)] != 0.0 {
                v.push((i, k, a[(i, k)]));
            }
        }
    }
    v
}

thread_local! {
    /// Registers and outputs of the energy tape: `gradient` and `dynamics` take `&self`
    /// and run on the simulator's thread, so a per-thread buffer keeps them allocation-free.
    static SCRATCH: RefCell<Vec<f64>> = const { RefCell::new(Vec::new()) };
}

impl ExpressionPh {
    /// Parses, differentiates and checks the model: names, the expression (with its
    /// column), J skew, R = Rᵀ ⪰ 0, the shapes, and the equilibrium at 0 (∇H(0) = 0, H and
    /// its derivatives finite there).
    pub fn new(spec: &ExpressionSpec) -> Result<Self, ExpressionPhError> {
        check_names(spec.states, spec.params)?;
        let n = spec.states.len();
        if spec.j.nrows() != n {
            return Err(error(
                "j",
                format!(
                    "must be {n}×{n} for the {n} states, got {}×{}",
                    spec.j.nrows(),
                    spec.j.ncols()
                ),
            ));
        }
        check_structure(&spec.j, &spec.r, &spec.g)
            .map_err(|e| error(structure_key(&e), e.to_string()))?;
        if !spec.units.is_empty() && spec.units.len() != n {
            return Err(error(
                "units",
                format!("has {} entries for {n} states", spec.units.len()),
            ));
        }
        let names = Names {
            states: spec.states,
            params: spec.params,
        };
        let mut graph = Graph::new();
        let (h, columns) = expr::parse(spec.hamiltonian, &names, &mut graph)
            .map_err(|e| error("hamiltonian", e.to_string()))?;
        let grad: Vec<NodeId> = (0..n).map(|i| graph.derivative(h, i)).collect();
        let mut hess = Vec::with_capacity(n * (n + 1) / 2);
        for (i, &gi) in grad.iter().enumerate() {
            for k in i..n {
                hess.push(graph.derivative(gi, k));
            }
        }
        let mut outputs = vec![h];
        outputs.extend(&grad);
        let energy = Tape::compile(&graph, n, &outputs);
        let hessian = Tape::compile(&graph, n, &hess);
        let mut hessian_vars: Vec<usize> =
            hess.iter().flat_map(|&e| graph.variables_of(e)).collect();
        hessian_vars.sort_unstable();
        hessian_vars.dedup();

        let labels = spec
            .states
            .iter()
            .enumerate()
            .map(|(i, s)| StateLabel {
                name: s.clone(),
                title: format!("{} state {s}", spec.role),
                unit: spec.units.get(i).cloned().unwrap_or_default(),
            })
            .collect();
        let mut model = Self {
            states: spec.states.to_vec(),
            labels,
            output_unit: spec.output_unit.to_string(),
            energy_unit: spec.energy_unit.to_string(),
            j: spec.j.clone(),
            r: spec.r.clone(),
            g: spec.g.clone(),
            taylor: TaylorTape::new(&energy),
            energy,
            hessian,
            hessian_vars,
            drift: sparse(&(&spec.j - &spec.r)),
            input: sparse(&spec.g),
            global_bounds: HessianBounds::constant(DMatrix::zeros(n, n)),
            shape: EnergyShape::Proper,
        };
        model.check_equilibrium(&graph, &columns, h, &grad)?;
        model.global_bounds = model.enclose_hessian(&StateBox::unbounded(n));
        model.shape = model.global_shape();
        Ok(model)
    }

    /// ∇H(0) = 0, with H, ∇H and ∇²H finite at 0 (a singularity is reported at its column).
    fn check_equilibrium(
        &self,
        graph: &Graph,
        columns: &HashMap<NodeId, usize>,
        h: NodeId,
        grad: &[NodeId],
    ) -> Result<(), ExpressionPhError> {
        let n = self.states.len();
        let zero = vec![0.0; n];
        let all = Tape::compile(graph, n, &(0..graph.nodes().len()).collect::<Vec<_>>());
        let values = all.eval_vec(&zero);
        let singular = |root: NodeId, what: &str| -> Option<ExpressionPhError> {
            if values[root].is_finite() {
                return None;
            }
            // The first node of the expression text that is not finite at 0.
            let at = (0..=root)
                .filter(|k| !values[*k].is_finite())
                .find_map(|k| columns.get(&k).copied());
            let place = at.map_or(String::new(), |c| format!(" (from column {c})"));
            Some(error(
                "hamiltonian",
                format!(
                    "{what} is {} at the equilibrium 0{place}: a singularity where the loop must rest",
                    values[root]
                ),
            ))
        };
        if let Some(e) = singular(h, "H") {
            return Err(e);
        }
        for (i, &d) in grad.iter().enumerate() {
            if let Some(e) = singular(d, &format!("∂H/∂{}", self.states[i])) {
                return Err(e);
            }
        }
        let hz = self.hessian(&zero);
        if let Some(((i, k), v)) = (0..n)
            .flat_map(|i| (0..n).map(move |k| (i, k)))
            .map(|ik| (ik, hz[ik]))
            .find(|(_, v)| !v.is_finite())
        {
            return Err(error(
                "hamiltonian",
                format!(
                    "{} is {v} at the equilibrium 0: a singularity where the loop must rest",
                    self.entry_name(i, k)
                ),
            ));
        }
        let g0: Vec<f64> = grad.iter().map(|&d| values[d]).collect();
        // Exactly 0: the claims about "the equilibrium 0" are about this point.
        if g0.iter().any(|v| *v != 0.0) {
            let listed: Vec<String> = self
                .states
                .iter()
                .zip(&g0)
                .map(|(s, v)| format!("∂H/∂{s} = {v}"))
                .collect();
            return Err(error(
                "hamiltonian",
                format!(
                    "the origin is not an equilibrium: {} at 0; hamnet certifies the equilibrium at 0 — \
                     write H in coordinates centred on the equilibrium (x − x*)",
                    listed.join(", ")
                ),
            ));
        }
        Ok(())
    }

    /// "∂²H/∂q²" or "∂²H/∂q∂p".
    pub fn entry_name(&self, i: usize, k: usize) -> String {
        let (a, b) = (&self.states[i.min(k)], &self.states[i.max(k)]);
        if i == k {
            format!("∂²H/∂{a}²")
        } else {
            format!("∂²H/∂{a}∂{b}")
        }
    }

    /// The state names.
    pub fn states(&self) -> &[String] {
        &self.states
    }

    fn with_energy<R>(&self, x: &[f64], f: impl FnOnce(&[f64]) -> R) -> R {
        let n = self.states.len();
        let regs = self.energy.registers();
        SCRATCH.with(|s| {
            let mut s = s.borrow_mut();
            if s.len() < regs + n + 1 {
                s.resize(regs + n + 1, 0.0);
            }
            let (r, out) = s.split_at_mut(regs);
            self.energy.eval(x, r, &mut out[..n + 1]);
            f(&out[..n + 1])
        })
    }

    /// The Hessian entries (i ≤ k) enclosed over a box given as intervals.
    fn hessian_intervals(&self, b: &[Interval]) -> Vec<Interval> {
        self.hessian.eval_vec(b)
    }

    /// Entry-wise bounds of ∇²H over `b`: the hull of interval enclosures over a grid of
    /// sub-boxes of its bounded axes the Hessian depends on (at most 4096 sub-boxes; an
    /// entry whose enclosure is not defined is unbounded).
    fn enclose_hessian(&self, b: &StateBox) -> HessianBounds {
        let base = self.box_intervals(b);
        // At most 12 axes (2¹² = 4096 sub-boxes): the widest bounded ones.
        let mut split: Vec<usize> = self
            .hessian_vars
            .iter()
            .copied()
            .filter(|&i| base[i].is_bounded() && base[i].lo < base[i].hi)
            .collect();
        split.sort_by(|&a, &b| (base[b].hi - base[b].lo).total_cmp(&(base[a].hi - base[a].lo)));
        split.truncate(12);
        let pieces = if split.is_empty() {
            1
        } else {
            ((4096f64).powf(1.0 / split.len() as f64).floor() as usize).clamp(2, 256)
        };
        let total = pieces.pow(split.len() as u32);
        let mut hull: Option<Vec<Interval>> = None;
        let mut sub = base.clone();
        for idx in 0..total {
            let mut rest = idx;
            for &axis in &split {
                let k = rest % pieces;
                rest /= pieces;
                let (lo, hi) = (base[axis].lo, base[axis].hi);
                let w = (hi - lo) / pieces as f64;
                let a = if k == 0 { lo } else { lo + w * k as f64 };
                let z = if k + 1 == pieces {
                    hi
                } else {
                    lo + w * (k + 1) as f64
                };
                sub[axis] = Interval::new(a, z);
            }
            let h = self.hessian_intervals(&sub);
            hull = Some(match hull {
                None => h,
                Some(acc) => acc
                    .iter()
                    .zip(&h)
                    .map(|(a, b)| hull_defined(*a, *b))
                    .collect(),
            });
        }
        self.bounds_from(&hull.expect("at least one sub-box"))
    }

    /// The bounds matrices of enclosures of the entries i ≤ k (undefined: unbounded).
    fn bounds_from(&self, entries: &[Interval]) -> HessianBounds {
        let n = self.states.len();
        let mut lower = DMatrix::zeros(n, n);
        let mut upper = DMatrix::zeros(n, n);
        let mut e = entries.iter();
        for i in 0..n {
            for k in i..n {
                let v = e.next().expect("one entry per pair");
                let (lo, hi) = if v.is_defined() {
                    (v.lo, v.hi)
                } else {
                    (f64::NEG_INFINITY, f64::INFINITY)
                };
                lower[(i, k)] = lo;
                lower[(k, i)] = lo;
                upper[(i, k)] = hi;
                upper[(k, i)] = hi;
            }
        }
        HessianBounds { lower, upper }
    }

    /// Proper when the Hessian is positive semidefinite over ℝⁿ: H is convex, ∇H = 0 only
    /// at minimisers, and with ∇²H(0) ≻ 0 the minimiser 0 is strict, hence the only one; a
    /// convex function with a single minimiser has bounded sublevel sets (radially
    /// unbounded).
    fn global_shape(&self) -> EnergyShape {
        let n = self.states.len();
        let at_zero = self.hessian(&vec![0.0; n]);
        if definite_everywhere(&self.global_bounds, false) && min_eigenvalue(&at_zero) > 0.0 {
            return EnergyShape::Proper;
        }
        EnergyShape::CriticalSet(format!(
            "the zeros of ∇H over ({}) — the Hessian is not positive definite everywhere, so \
             hamnet cannot show that 0 is the only one",
            self.states.join(", ")
        ))
    }

    fn box_intervals(&self, b: &StateBox) -> Vec<Interval> {
        b.0.iter()
            .map(|r| r.map_or(Interval::entire(), |(lo, hi)| Interval::new(lo, hi)))
            .collect()
    }

    fn energy_interval(&self, b: &[Interval]) -> (Interval, Vec<Interval>) {
        let v = self.energy.eval_vec(b);
        (v[0], v[1..].to_vec())
    }

    /// A rigorous lower bound of min H over the box `face` (branch and bound on the
    /// bounded axes; unbounded axes stay whole).
    fn min_energy_over(&self, face: Vec<Interval>) -> f64 {
        let lower = |b: &[Interval]| {
            let (h, _) = self.energy_interval(b);
            if h.is_defined() {
                h.lo
            } else {
                f64::NEG_INFINITY
            }
        };
        let upper = |b: &[Interval]| {
            let x: Vec<f64> = b.iter().map(representative).collect();
            let h = self.hamiltonian(&x);
            if h.is_finite() {
                h
            } else {
                f64::INFINITY
            }
        };
        let mut best = upper(&face);
        let mut heap = BinaryHeap::new();
        heap.push(Candidate(lower(&face), face));
        for _ in 0..20_000 {
            let Some(Candidate(lb, b)) = heap.pop() else {
                break;
            };
            if best - lb <= 1e-9 * (1.0 + best.abs()) {
                return lb;
            }
            let Some(axis) = widest_bounded(&b) else {
                return lb;
            };
            let (l, r) = split(&b, axis);
            for c in [l, r] {
                best = best.min(upper(&c));
                heap.push(Candidate(lower(&c), c));
            }
        }
        heap.peek().map_or(best, |c| c.0)
    }

    /// Whether ∇H vanishes in the box only at 0: every sub-box either has a gradient
    /// component that excludes 0, or contains 0 with a positive definite Hessian (where
    /// H is strictly convex, so 0 is its only critical point). Branch and bound (unbounded
    /// axes are split too, into ever farther half-lines); `false` when 50 000 sub-boxes do
    /// not settle it.
    pub fn only_critical_point_is_origin(&self, b: &StateBox) -> bool {
        let mut stack = vec![self.box_intervals(b)];
        let mut budget = 50_000;
        while let Some(bx) = stack.pop() {
            budget -= 1;
            if budget == 0 {
                return false;
            }
            let (_, grad) = self.energy_interval(&bx);
            if grad
                .iter()
                .any(|g| g.is_defined() && (g.lo > 0.0 || g.hi < 0.0))
            {
                continue;
            }
            if bx.iter().all(Interval::contains_zero)
                && definite_everywhere(&self.bounds_from(&self.hessian_intervals(&bx)), true)
            {
                continue;
            }
            let Some(axis) = widest(&bx) else {
                return false;
            };
            let (l, r) = split(&bx, axis);
            stack.push(l);
            stack.push(r);
        }
        true
    }
}

/// The hull of two enclosures; an undefined one makes the result undefined.
fn hull_defined(a: Interval, b: Interval) -> Interval {
    if !a.is_defined() || !b.is_defined() {
        return Interval::new(f64::NAN, f64::NAN);
    }
    a.hull(b)
}

/// A point of an interval to evaluate at: its midpoint, 0 for the whole line, the finite
/// end of a half-line.
fn representative(i: &Interval) -> f64 {
    match (i.lo.is_finite(), i.hi.is_finite()) {
        (true, true) => 0.5 * (i.lo + i.hi),
        (false, false) => 0.0,
        (true, false) => i.lo.max(0.0),
        (false, true) => i.hi.min(0.0),
    }
}

fn widest_bounded(b: &[Interval]) -> Option<usize> {
    b.iter()
        .enumerate()
        .filter(|(_, i)| i.is_bounded() && i.hi > i.lo)
        .max_by(|x, y| (x.1.hi - x.1.lo).total_cmp(&(y.1.hi - y.1.lo)))
        .map(|(k, _)| k)
}

/// The axis to split next: an unbounded one first, then the widest (`None` when every
/// axis is narrower than 1e-9).
fn widest(b: &[Interval]) -> Option<usize> {
    if let Some(k) = b.iter().position(|i| !i.is_bounded()) {
        return Some(k);
    }
    widest_bounded(b).filter(|&k| b[k].hi - b[k].lo >= 1e-9)
}

/// Splits an axis: bounded at the midpoint, ℝ at 0, a half-line [a, ∞) at 2|a| + 1.
fn split(b: &[Interval], axis: usize) -> (Vec<Interval>, Vec<Interval>) {
    let i = b[axis];
    let at = match (i.lo.is_finite(), i.hi.is_finite()) {
        (true, true) => 0.5 * (i.lo + i.hi),
        (false, false) => 0.0,
        (true, false) => 2.0 * i.lo.abs() + 1.0,
        (false, true) => -(2.0 * i.hi.abs() + 1.0),
    };
    let mut l = b.to_vec();
    let mut r = b.to_vec();
    l[axis].hi = at;
    r[axis].lo = at;
    (l, r)
}

/// A box in the branch and bound, ordered so that the smallest lower bound pops first.
struct Candidate(f64, Vec<Interval>);

impl PartialEq for Candidate {
    fn eq(&self, o: &Self) -> bool {
        self.0.total_cmp(&o.0).is_eq()
    }
}
impl Eq for Candidate {}
impl PartialOrd for Candidate {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Candidate {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        o.0.total_cmp(&self.0)
    }
}

/// Every symmetric matrix with entries in the bounds is positive definite (`strict`, with
/// a common positive lower bound on the eigenvalues) or semidefinite: off-diagonal entries
/// finite, and every vertex with the diagonal at its lower bound (raising a diagonal entry
/// only adds a positive semidefinite term) definite. λ_min is concave, so the vertices'
/// minimum bounds the whole box (the convex hull of its vertices).
/// A computed eigenvalue is within n·ε·‖M‖_F (times a safety factor) of the true one, so
/// the test asks for that much above 0.
fn definite_everywhere(b: &HessianBounds, strict: bool) -> bool {
    let n = b.lower.nrows();
    let norm = b
        .lower
        .iter()
        .chain(b.upper.iter())
        .filter(|v| v.is_finite())
        .map(|v| v * v)
        .sum::<f64>()
        .sqrt();
    let margin = 16.0 * n as f64 * f64::EPSILON * norm;
    let ok = |l: f64| {
        if strict {
            l > margin.max(1e-12)
        } else {
            l >= margin
        }
    };
    let mut free = Vec::new();
    for i in 0..n {
        if !b.lower[(i, i)].is_finite() {
            return false;
        }
        for k in i + 1..n {
            let (lo, hi) = (b.lower[(i, k)], b.upper[(i, k)]);
            if !(lo.is_finite() && hi.is_finite()) {
                return false;
            }
            if lo < hi {
                free.push((i, k));
            }
        }
    }
    if free.len() > 12 {
        // Gershgorin instead of 2¹³+ vertices: sufficient, not necessary.
        return (0..n).all(|i| {
            let off: f64 = (0..n)
                .filter(|&k| k != i)
                .map(|k| b.lower[(i, k)].abs().max(b.upper[(i, k)].abs()))
                .sum();
            ok(b.lower[(i, i)] - off)
        });
    }
    (0..1usize << free.len()).all(|mask| {
        let mut m = b.lower.clone();
        for (bit, &(i, k)) in free.iter().enumerate() {
            let v = if mask >> bit & 1 == 1 {
                b.upper[(i, k)]
            } else {
                b.lower[(i, k)]
            };
            m[(i, k)] = v;
            m[(k, i)] = v;
        }
        ok(min_eigenvalue(&m))
    })
}

impl PortHamiltonian for ExpressionPh {
    fn state_dim(&self) -> usize {
        self.states.len()
    }
    fn port_dim(&self) -> usize {
        self.g.ncols()
    }
    fn name(&self) -> &'static str {
        "ph"
    }
    fn hamiltonian(&self, x: &[f64]) -> f64 {
        self.with_energy(x, |o| o[0])
    }
    fn gradient(&self, x: &[f64], out: &mut [f64]) {
        self.with_energy(x, |o| out.copy_from_slice(&o[1..]));
    }
    fn hessian(&self, x: &[f64]) -> DMatrix<f64> {
        let n = self.states.len();
        let v = self.hessian.eval_vec(x);
        let mut h = DMatrix::zeros(n, n);
        let mut e = v.iter();
        for i in 0..n {
            for k in i..n {
                let x = *e.next().expect("one entry per pair");
                h[(i, k)] = x;
                h[(k, i)] = x;
            }
        }
        h
    }
    fn structure(&self, _x: &[f64]) -> DMatrix<f64> {
        self.j.clone()
    }
    fn dissipation(&self, _x: &[f64]) -> DMatrix<f64> {
        self.r.clone()
    }
    fn input_matrix(&self, _x: &[f64]) -> DMatrix<f64> {
        self.g.clone()
    }
    fn constant_structure(&self) -> Option<ConstantStructure> {
        Some(ConstantStructure {
            j: self.j.clone(),
            r: self.r.clone(),
            g: self.g.clone(),
        })
    }
    /// Interval enclosures over ℝⁿ; an entry is ±∞ where no bound exists (a hardening
    /// spring's x²): then only a regional certificate can use the model.
    fn hessian_bounds(&self) -> HessianBounds {
        self.global_bounds.clone()
    }
    fn energy_shape(&self) -> EnergyShape {
        self.shape.clone()
    }
    fn hessian_bounds_in(&self, b: &StateBox) -> HessianBounds {
        self.enclose_hessian(b)
    }
    /// The component of {H ≤ c} around 0 lies in the box when c is below min H over the
    /// box's boundary faces (a connected set through 0 that left the box would cross a
    /// face): a rigorous lower bound of that minimum, by interval branch and bound.
    fn level_inside(&self, b: &StateBox) -> Option<f64> {
        let base = self.box_intervals(b);
        let mut c = f64::INFINITY;
        for (axis, r) in b.0.iter().enumerate() {
            let Some((lo, hi)) = r else { continue };
            for end in [*lo, *hi] {
                let mut face = base.clone();
                face[axis] = Interval::point(end);
                c = c.min(self.min_energy_over(face));
            }
        }
        Some(c)
    }
    fn only_equilibrium_in(&self, b: &StateBox) -> bool {
        self.only_critical_point_is_origin(b)
    }
    /// The interval enclosure of H over ℝⁿ (`None` when it has no lower end).
    fn energy_lower_bound(&self) -> Option<f64> {
        let (h, _) = self.energy_interval(&vec![Interval::entire(); self.states.len()]);
        (h.is_defined() && h.lo.is_finite()).then_some(h.lo)
    }
    fn state_labels(&self) -> Option<Vec<StateLabel>> {
        Some(self.labels.clone())
    }
    fn output_unit(&self) -> &str {
        &self.output_unit
    }
    fn energy_unit(&self) -> &str {
        &self.energy_unit
    }
    #[inline]
    fn dynamics(&self, x: &[f64], u: &[f64], dx: &mut [f64]) {
        self.dynamics_and_energy(x, u, dx);
    }
    /// ẋ = (J − R)∇H + Gu from the sparse entries, with H from the same tape run.
    #[inline]
    fn dynamics_and_energy(&self, x: &[f64], u: &[f64], dx: &mut [f64]) -> f64 {
        self.with_energy(x, |o| {
            let grad = &o[1..];
            // −0 is the additive identity (−0 + x = x for every x, signed zeros included).
            dx.fill(-0.0);
            for &(i, k, a) in &self.drift {
                dx[i] += a * grad[k];
            }
            for &(i, k, g) in &self.input {
                dx[i] += g * u[k];
            }
            o[0]
        })
    }
    #[inline]
    fn output(&self, x: &[f64], y: &mut [f64]) {
        self.with_energy(x, |o| {
            let grad = &o[1..];
            y.fill(-0.0);
            for &(i, k, g) in &self.input {
                y[k] += g * grad[i];
            }
        })
    }
    fn has_taylor_form(&self) -> bool {
        true
    }
    /// The energy tape in Taylor mode (own series: its registers), then
    /// ẋₖ = (J − R)(∇H)ₖ + G uₖ.
    fn taylor_coefficient(
        &self,
        k: usize,
        x: &[Series],
        u: &[Series],
        own: &mut Jets,
        dx: &mut [f64],
    ) -> f64 {
        // A controller's output computed this order's registers just before.
        let s = if own.take_ahead(k) {
            &*own.as_mut_slice()
        } else {
            self.taylor_registers(k, x, own)
        };
        let grad = |i: usize| s[self.taylor.output(1 + i)][k];
        dx.fill(0.0);
        for &(i, j, a) in &self.drift {
            dx[i] += a * grad(j);
        }
        for &(i, j, g) in &self.input {
            dx[i] += g * u[j][k];
        }
        s[self.taylor.output(0)][k]
    }
    fn taylor_output(&self, k: usize, x: &[Series], own: &mut Jets, y: &mut [f64]) {
        self.taylor_registers(k, x, own);
        let s = own.as_mut_slice();
        y.fill(0.0);
        for &(i, j, g) in &self.input {
            y[j] += g * s[self.taylor.output(1 + i)][k];
        }
        own.set_ahead(k);
    }
    /// Up to the zero of a √ or log argument, with a margin ([`TaylorTape::zero_free_length`]).
    fn taylor_reach(&self, own: &Jets, degree: usize, h: f64) -> f64 {
        if !self.taylor.has_branch_points() {
            return h;
        }
        self.taylor.zero_free_length(own.as_slice(), degree, h)
    }
}

impl ExpressionPh {
    /// Coefficient k of every register of the energy tape in `own` (sized at k = 0).
    fn taylor_registers<'a>(&self, k: usize, x: &[Series], own: &'a mut Jets) -> &'a [Series] {
        if k == 0 {
            own.ensure(self.taylor.series());
        }
        let s = own.as_mut_slice();
        self.taylor.coefficient(k, x, s);
        s
    }
}

#[cfg(test)]
mod tests;
