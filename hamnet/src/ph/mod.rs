//! Port-Hamiltonian systems  ẋ = (J(x) − R(x))∇H(x) + G(x)u,  y = G(x)ᵀ∇H(x).
//!
//! The trait works on slices so that the simulator's inner loop allocates nothing;
//! the matrix-valued accessors (J, R, G, ∇²H) return `DMatrix` because they are used
//! for analysis (interconnection, certification, validation), not in the hot loop.

mod expression;
mod linear;
mod model;
mod pendulum;
mod taylor;

pub use expression::{ExpressionPh, ExpressionPhError, ExpressionSpec};
pub use linear::LinearPh;
pub use model::Model;
pub use pendulum::Pendulum;
pub use taylor::{
    horner, horner_even_odd, product_coefficient, sin_cos_coefficient, sinh_cosh_coefficient,
    square_coefficient, Jets, Series, COEFFICIENTS, MAX_DEGREE, RECIPROCALS,
};

use nalgebra::DMatrix;

/// Constant structure matrices of a pH system (the paper's Assumption 3).
#[derive(Debug, Clone, PartialEq)]
pub struct ConstantStructure {
    /// Structure matrix J (n × n, skew-symmetric).
    pub j: DMatrix<f64>,
    /// Dissipation matrix R (n × n, symmetric positive semidefinite).
    pub r: DMatrix<f64>,
    /// Input matrix G (n × m).
    pub g: DMatrix<f64>,
}

/// Per-entry bounds of the Hessian ∇²H over the whole state space (Assumption 4):
/// `lower[(i, j)] ≤ ∇²H(x)[(i, j)] ≤ upper[(i, j)]` for every x.
#[derive(Debug, Clone, PartialEq)]
pub struct HessianBounds {
    /// Entry-wise lower bound of ∇²H(x).
    pub lower: DMatrix<f64>,
    /// Entry-wise upper bound of ∇²H(x).
    pub upper: DMatrix<f64>,
}

impl HessianBounds {
    /// A constant Hessian: both bounds equal.
    pub fn constant(h: DMatrix<f64>) -> Self {
        Self {
            lower: h.clone(),
            upper: h,
        }
    }
}

impl HessianBounds {
    /// The entries without a finite bound, as "∂²H/∂a∂b ∈ [lo, hi]" in the given state
    /// names (empty: Assumption 4 holds with these bounds).
    pub fn unbounded_entries(&self, states: &[String]) -> Vec<String> {
        let n = self.lower.nrows();
        let mut out = Vec::new();
        for i in 0..n {
            for k in i..n {
                let (lo, hi) = (self.lower[(i, k)], self.upper[(i, k)]);
                if !(lo.is_finite() && hi.is_finite()) {
                    let name = |j: usize| states.get(j).cloned().unwrap_or_else(|| format!("x{j}"));
                    let entry = if i == k {
                        format!("∂²H/∂{}²", name(i))
                    } else {
                        format!("∂²H/∂{}∂{}", name(i), name(k))
                    };
                    out.push(format!("{entry} ∈ [{lo}, {hi}]"));
                }
            }
        }
        out
    }
}

/// The name, figure title and unit of one state variable.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StateLabel {
    /// Column name in traces ("q").
    pub name: String,
    /// Title for figures ("Pendulum position q").
    pub title: String,
    /// Unit ("rad"), empty when dimensionless or unknown.
    pub unit: String,
}

/// A box of the state space: for each state, an interval [lo, hi] containing 0, or
/// `None` (unbounded). Regional certificates bound the Hessian over it.
#[derive(Debug, Clone, PartialEq)]
pub struct StateBox(pub Vec<Option<(f64, f64)>>);

impl StateBox {
    /// No bound on any of `n` states.
    pub fn unbounded(n: usize) -> Self {
        Self(vec![None; n])
    }

    /// Whether `x` lies in the box.
    pub fn contains(&self, x: &[f64]) -> bool {
        self.0
            .iter()
            .zip(x)
            .all(|(b, v)| b.is_none_or(|(lo, hi)| lo <= *v && *v <= hi))
    }
}

/// What the shape of H lets a decreasing Lyapunov–Krasovskii functional conclude.
#[derive(Debug, Clone, PartialEq)]
pub enum EnergyShape {
    /// H is radially unbounded with its unique minimum at 0 (∇H = 0 only there): V
    /// decreasing along every trajectory proves global asymptotic stability.
    Proper,
    /// H has other critical points: V decreasing proves convergence to the set {∇H = 0},
    /// described here in the model's state names ("q = kπ, p = 0").
    CriticalSet(String),
}

/// A port-Hamiltonian system. Implementations must keep the fast slice methods
/// (`gradient`, `dynamics`, `output`) consistent with the matrix accessors; the
/// property tests of each implementation check exactly that.
pub trait PortHamiltonian: std::fmt::Debug + Send + Sync {
    /// Dimension n of the state x.
    fn state_dim(&self) -> usize;
    /// Dimension m of the port (u and y).
    fn port_dim(&self) -> usize;
    /// Short name used in messages ("pendulum", "linear").
    fn name(&self) -> &'static str;
    /// The Hamiltonian H(x).
    fn hamiltonian(&self, x: &[f64]) -> f64;
    /// ∇H(x), written into `out` (length n).
    fn gradient(&self, x: &[f64], out: &mut [f64]);
    /// ∇²H(x).
    fn hessian(&self, x: &[f64]) -> DMatrix<f64>;
    /// Structure matrix J(x) (skew-symmetric).
    fn structure(&self, x: &[f64]) -> DMatrix<f64>;
    /// Dissipation matrix R(x) (symmetric positive semidefinite).
    fn dissipation(&self, x: &[f64]) -> DMatrix<f64>;
    /// Input matrix G(x) (n × m).
    fn input_matrix(&self, x: &[f64]) -> DMatrix<f64>;
    /// J, R, G when they do not depend on the state (Assumption 3), `None` otherwise.
    fn constant_structure(&self) -> Option<ConstantStructure>;
    /// Bounds of the Hessian entries over the state space (Assumption 4).
    fn hessian_bounds(&self) -> HessianBounds;
    /// Whether H is radially unbounded with a unique minimum, or where else ∇H vanishes.
    fn energy_shape(&self) -> EnergyShape;
    /// Bounds of the Hessian over the states in `b` (default: the global bounds, valid for
    /// any box).
    fn hessian_bounds_in(&self, _b: &StateBox) -> HessianBounds {
        self.hessian_bounds()
    }
    /// The largest level c such that the connected component of {H ≤ c} that contains 0
    /// lies in `b` (∞ when nothing is bounded), or `None` when the model cannot say.
    fn level_inside(&self, _b: &StateBox) -> Option<f64> {
        None
    }
    /// The state whose range the Hessian depends on, with the largest half-width a
    /// symmetric box around 0 may have (the pendulum: q, up to π): what a search for a
    /// regional certificate widens. `None`: the Hessian is constant or the model cannot say.
    fn region_axis(&self) -> Option<(usize, f64)> {
        None
    }
    /// Whether ∇H vanishes in the box `b` only at 0 (so a trajectory that stays in the
    /// box and converges to {∇H = 0} converges to the origin). `false` when the model
    /// cannot show it.
    fn only_equilibrium_in(&self, _b: &StateBox) -> bool {
        false
    }
    /// A lower bound of H over the whole state space, `None` when the model cannot give
    /// one (a regional certificate needs the controller's: V ≥ H1 + inf H2).
    fn energy_lower_bound(&self) -> Option<f64> {
        None
    }

    /// Names and units of the state variables, when the model knows them (traces,
    /// figures and reports use them; otherwise they number the states).
    fn state_labels(&self) -> Option<Vec<StateLabel>> {
        None
    }
    /// Unit of the output y, empty when unknown.
    fn output_unit(&self) -> &str {
        ""
    }
    /// Unit of the Hamiltonian H, empty when unknown.
    fn energy_unit(&self) -> &str {
        ""
    }

    /// ẋ = (J − R)∇H + G u, written into `dx`. Implementations override this with
    /// an allocation-free version; the default evaluates the matrix form.
    fn dynamics(&self, x: &[f64], u: &[f64], dx: &mut [f64]) {
        dx.copy_from_slice(&matrix_form_dynamics(self, x, u));
    }

    /// ẋ into `dx` and H(x) returned, in one call: the simulator needs both at every
    /// stage, and a system may share work between them (the pendulum's sin/cos).
    fn dynamics_and_energy(&self, x: &[f64], u: &[f64], dx: &mut [f64]) -> f64 {
        self.dynamics(x, u, dx);
        self.hamiltonian(x)
    }

    /// y = Gᵀ∇H, written into `y`.
    fn output(&self, x: &[f64], y: &mut [f64]) {
        let n = self.state_dim();
        let mut grad = vec![0.0; n];
        self.gradient(x, &mut grad);
        let g = self.input_matrix(x);
        for (k, yk) in y.iter_mut().enumerate() {
            *yk = (0..n).map(|i| g[(i, k)] * grad[i]).sum();
        }
    }

    /// Whether the model gives the Taylor coefficients of its dynamics and output
    /// ([`PortHamiltonian::taylor_coefficient`], [`PortHamiltonian::taylor_output`]).
    /// Why it matters: the exact integrator then takes Taylor steps (one or two per
    /// piece, of the degree the piece needs), and DOP853 steps otherwise.
    fn has_taylor_form(&self) -> bool {
        false
    }

    /// Coefficient `k` of the series of ẋ (into `dx`) and of H (returned) along a
    /// trajectory whose state and input have the coefficients 0..=k in `x` and `u` (one
    /// series per component).
    /// Called for k = 0, 1, 2, … in turn within one step; `own` keeps the model's
    /// intermediate series (sin q, Mx, …) between those calls, sized by the model at
    /// k = 0. Only called when [`PortHamiltonian::has_taylor_form`] is true (the default
    /// gives NaN: the Taylor step then fails and the simulator takes the piece in DOP853
    /// steps, counted in `SimResult::steps`).
    fn taylor_coefficient(
        &self,
        k: usize,
        x: &[Series],
        u: &[Series],
        own: &mut Jets,
        dx: &mut [f64],
    ) -> f64 {
        let _ = (k, x, u, own);
        dx.fill(f64::NAN);
        f64::NAN
    }

    /// [`PortHamiltonian::taylor_coefficient`] without H, for a loop whose metric does not
    /// read this model's energy (the paper's metric H1 does not read the controller's). A
    /// model whose energy costs work beyond its dynamics skips that work here; within one
    /// step either this or `taylor_coefficient` is called at every order, never a mix.
    fn taylor_dynamics(
        &self,
        k: usize,
        x: &[Series],
        u: &[Series],
        own: &mut Jets,
        dx: &mut [f64],
    ) {
        let _ = self.taylor_coefficient(k, x, u, own, dx);
    }

    /// Coefficient `k` of the series of y from coefficients 0..=k of x (see
    /// [`PortHamiltonian::taylor_coefficient`]; `own` is the same, and this is called
    /// just before `taylor_coefficient` at the same order with the same `x`, so a model
    /// may compute the order once for both).
    fn taylor_output(&self, k: usize, x: &[Series], own: &mut Jets, y: &mut [f64]) {
        let _ = (k, x, own);
        y.fill(f64::NAN);
    }

    /// The longest τ ≤ `h` over which the series of this step (its own series in `own`,
    /// known to degree `degree`) compute the model's real functions. Why: a function with
    /// a branch point (√, log, aᵇ) is not, beyond the zero of its argument, the analytic
    /// continuation its series sums to — |q| = √(q²) continues as q — and when that
    /// continuation is smooth no coefficient shows it. A model analytic everywhere (the
    /// default, every built-in model) returns `h`.
    #[inline(always)]
    fn taylor_reach(&self, own: &Jets, degree: usize, h: f64) -> f64 {
        let _ = (own, degree);
        h
    }
}

/// ẋ = (J(x) − R(x))∇H(x) + G(x)u evaluated from the matrix accessors: the reference
/// that every fast `dynamics` implementation is tested against.
pub fn matrix_form_dynamics<S: PortHamiltonian + ?Sized>(
    sys: &S,
    x: &[f64],
    u: &[f64],
) -> Vec<f64> {
    let n = sys.state_dim();
    let mut grad = vec![0.0; n];
    sys.gradient(x, &mut grad);
    let b = sys.structure(x) - sys.dissipation(x);
    let g = sys.input_matrix(x);
    (0..n)
        .map(|i| {
            (0..n).map(|k| b[(i, k)] * grad[k]).sum::<f64>()
                + u.iter()
                    .enumerate()
                    .map(|(k, uk)| g[(i, k)] * uk)
                    .sum::<f64>()
        })
        .collect()
}

/// Why a set of pH matrices is not a valid pH system.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StructureError {
    /// A matrix has the wrong shape (or the system has no state or no port).
    #[error("{name} must be {rows}×{cols}, got {got_rows}×{got_cols}")]
    Shape {
        /// Which matrix ("J", "R", "G", "M").
        name: &'static str,
        /// Expected number of rows.
        rows: usize,
        /// Expected number of columns.
        cols: usize,
        /// Rows of the matrix given.
        got_rows: usize,
        /// Columns of the matrix given.
        got_cols: usize,
    },
    /// J is not skew-symmetric; carries the largest |J + Jᵀ| entry.
    #[error("J must be skew-symmetric (J = −Jᵀ); |J + Jᵀ| reaches {0:e}")]
    JNotSkew(f64),
    /// R is not symmetric; carries the largest |R − Rᵀ| entry.
    #[error("R must be symmetric; |R − Rᵀ| reaches {0:e}")]
    RNotSymmetric(f64),
    /// R is not positive semidefinite; carries its smallest eigenvalue.
    #[error("R must be positive semidefinite; its smallest eigenvalue is {0:e}")]
    RNotPsd(f64),
    /// M is not symmetric; carries the largest |M − Mᵀ| entry.
    #[error("M must be symmetric; |M − Mᵀ| reaches {0:e}")]
    MNotSymmetric(f64),
    /// M is not positive definite, so H = ½xᵀMx is no storage function; carries its
    /// smallest eigenvalue.
    #[error("M must be positive definite (H = ½xᵀMx > 0); its smallest eigenvalue is {0:e}")]
    MNotPd(f64),
    /// The named matrix has a NaN or infinite entry.
    #[error("{0} has a non-finite entry")]
    NonFinite(&'static str),
    /// A scalar model parameter (ζ, k, ζc) is out of its range.
    #[error("{name} must be {requirement}, got {value}")]
    Parameter {
        /// Parameter name ("zeta", "k", "zeta_c").
        name: &'static str,
        /// What it must be ("finite and > 0").
        requirement: &'static str,
        /// The rejected value.
        value: f64,
    },
}

/// Symmetry tolerance relative to the matrix size.
pub(crate) fn tol(a: &DMatrix<f64>) -> f64 {
    1e-9 * (1.0 + a.amax())
}

/// Checks constant pH structure matrices: shapes (J, R n×n, G n×m, n, m ≥ 1), finite
/// entries, J skew-symmetric, R symmetric positive semidefinite.
pub fn check_structure(
    j: &DMatrix<f64>,
    r: &DMatrix<f64>,
    g: &DMatrix<f64>,
) -> Result<(), StructureError> {
    let n = j.nrows();
    let p = g.ncols();
    for (name, a, rows, cols) in [("J", j, n, n), ("R", r, n, n), ("G", g, n, p)] {
        if a.nrows() != rows || a.ncols() != cols {
            return Err(StructureError::Shape {
                name,
                rows,
                cols,
                got_rows: a.nrows(),
                got_cols: a.ncols(),
            });
        }
        if a.iter().any(|v| !v.is_finite()) {
            return Err(StructureError::NonFinite(name));
        }
    }
    if n == 0 || p == 0 {
        return Err(StructureError::Shape {
            name: "G",
            rows: n.max(1),
            cols: p.max(1),
            got_rows: n,
            got_cols: p,
        });
    }
    let skew = asymmetry(j, true);
    if skew > tol(j) {
        return Err(StructureError::JNotSkew(skew));
    }
    let asym = asymmetry(r, false);
    if asym > tol(r) {
        return Err(StructureError::RNotSymmetric(asym));
    }
    let rmin = min_eigenvalue(r);
    if rmin < -tol(r) {
        return Err(StructureError::RNotPsd(rmin));
    }
    Ok(())
}

/// Largest |A − Aᵀ| entry (or |A + Aᵀ| with `skew`).
pub(crate) fn asymmetry(a: &DMatrix<f64>, skew: bool) -> f64 {
    let sign = if skew { 1.0 } else { -1.0 };
    let mut worst: f64 = 0.0;
    for i in 0..a.nrows() {
        for j in 0..a.ncols() {
            worst = worst.max((a[(i, j)] + sign * a[(j, i)]).abs());
        }
    }
    worst
}

/// Smallest eigenvalue of a symmetric matrix (symmetrised first).
pub fn min_eigenvalue(a: &DMatrix<f64>) -> f64 {
    // 1×1 (the paper's Ω, M and R): the entry itself, without an eigen-decomposition
    // (most of a short simulation's set-up otherwise).
    if let (1, 1) = a.shape() {
        let v = a[(0, 0)];
        return if v.is_finite() { v } else { f64::NAN };
    }
    let s = (a + a.transpose()) * 0.5;
    if s.iter().any(|v| !v.is_finite()) {
        return f64::NAN;
    }
    s.symmetric_eigenvalues()
        .iter()
        .copied()
        .fold(f64::INFINITY, nan_min)
}

/// min that keeps a NaN (f64::min drops it): a NaN eigenvalue must not look like a margin.
fn nan_min(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else {
        a.min(b)
    }
}

/// Largest eigenvalue of a symmetric matrix (symmetrised first).
pub fn max_eigenvalue(a: &DMatrix<f64>) -> f64 {
    -min_eigenvalue(&-a)
}

#[cfg(test)]
pub(crate) mod power_balance {
    //! Shared check: Ḣ = ∇Hᵀẋ = yᵀu − ∇HᵀR∇H for any pH system.
    use super::PortHamiltonian;

    pub fn residual(sys: &dyn PortHamiltonian, x: &[f64], u: &[f64]) -> (f64, f64) {
        let n = sys.state_dim();
        let m = sys.port_dim();
        let mut grad = vec![0.0; n];
        let mut dx = vec![0.0; n];
        let mut y = vec![0.0; m];
        sys.gradient(x, &mut grad);
        sys.dynamics(x, u, &mut dx);
        sys.output(x, &mut y);
        let h_dot: f64 = grad.iter().zip(&dx).map(|(a, b)| a * b).sum();
        let r = sys.dissipation(x);
        let mut dissipated = 0.0;
        for i in 0..n {
            for j in 0..n {
                dissipated += grad[i] * r[(i, j)] * grad[j];
            }
        }
        let supplied: f64 = y.iter().zip(u).map(|(a, b)| a * b).sum();
        let scale = 1.0 + h_dot.abs() + supplied.abs() + dissipated.abs();
        (h_dot - (supplied - dissipated), scale)
    }
}
