//! The LMI as a Clarabel SDP. Decision vector x = (P, Q, Ω in a symmetric basis, t):
//! maximise the margin t subject to t ≥ ε, t ≤ 1 (a cap that keeps the problem bounded,
//! since scaling P, Q, Ω up scales every margin), P, Q, Ω ⪰ tI and −F_v(P, Q, Ω) ⪰ tI for
//! every Hessian vertex v, where F is the ν-reduced Ξ (or the Schur-form Θ).

use crate::lmi::{full_xi, reduced_xi, schur_theta, Decision, Params};
use crate::packing::{pack, packed_len, sym_from_upper};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use hamnet::interconnection::Interconnection;
use nalgebra::DMatrix;

extern "C" {
    /// OpenBLAS's thread-count setter (exported by libopenblas, which `openblas-src`
    /// links).
    fn openblas_set_num_threads(num_threads: std::os::raw::c_int);
    /// Stops OpenBLAS's thread pool (exported; its own fork handler calls it). A later
    /// call that wanted threads would start the pool again.
    fn blas_thread_shutdown_() -> std::os::raw::c_int;
}

/// One BLAS thread for this process, set once before the first solve (the cones here are
/// at most 17×17, where BLAS threads only add wake-up latency); every solver calls it,
/// and a binary that solves may call it first thing. It also stops the pool of worker
/// threads OpenBLAS starts when it is loaded: they spin on `sched_yield` for their first
/// ~0.1 s (measured: an eighth of a short lock-step launch's CPU time, on the two cores
/// its processes start on).
pub fn single_threaded_blas() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // SAFETY: plain setters of OpenBLAS's global state, called once, before any BLAS
        // work of this process (the pool has no work to lose).
        unsafe {
            openblas_set_num_threads(1);
            blas_thread_shutdown_();
        }
    });
}

/// The margin every strict inequality is imposed with: Ξ ⪯ −εI, P, Q, Ω ⪰ εI.
pub const MARGIN_EPS: f64 = 1e-6;

/// The margin of a regional solve, which minimises V(x0) rather than maximising the
/// margin: without a larger floor its point would sit at ε, on the boundary.
pub const REGION_MARGIN: f64 = 1e-4;

/// Which matrix the solver constrains.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Constrained {
    /// The ν-reduced Ξ, exact.
    Xi,
    /// The full Ξ with the ν block: the same feasible set with larger cones (kept to
    /// show that the reduction changes nothing).
    FullXi,
    /// The Schur form with the −2λI + λ²δ²Q bound, sufficient only.
    Schur {
        /// λ > 0 of the bound −(δ²Q)⁻¹ ⪯ −2λI + λ²δ²Q.
        lambda: f64,
    },
}

/// What one solve returned, with the decision `D` of its form (every form's SDP returns
/// the same record).
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome<D> {
    /// Clarabel's final status.
    pub status: SolverStatus,
    /// The decision when the solver returned a (possibly inaccurate) point (`Solved` or
    /// `AlmostSolved`).
    pub decision: Option<D>,
    /// The solver's margin t (NaN without a point).
    pub margin: f64,
    /// Wall time of Clarabel's setup and solve (s).
    pub solve_time_s: f64,
    /// Interior-point iterations.
    pub iterations: u32,
}

/// What the one-channel Ξ and Schur forms return.
pub type SolveOutcome = Outcome<Decision>;

/// Layout of the decision vector: P and Q packed, then the scale ω of Ω = ω·Ω_trigger
/// (the trigger's own weight: the certificate is about the rule that runs), then t.
struct Layout<'a> {
    n: usize,
    omega: &'a DMatrix<f64>,
}

impl Layout<'_> {
    fn sym_len(&self) -> usize {
        2 * packed_len(self.n) + 1
    }
    fn len(&self) -> usize {
        self.sym_len() + 1
    }
    fn t(&self) -> usize {
        self.sym_len()
    }
    /// The decision matrices of x (the margin t ignored).
    fn decision(&self, x: &[f64]) -> Decision {
        let n = self.n;
        let pl = packed_len(n);
        Decision {
            p: sym_from_upper(x, 0, n),
            q: sym_from_upper(x, pl, n),
            omega: self.omega * x[2 * pl],
        }
    }
    fn unit(&self, k: usize) -> Vec<f64> {
        let mut x = vec![0.0; self.len()];
        x[k] = 1.0;
        x
    }
}

/// Dense-column accumulator for the constraint matrix.
struct Rows {
    cols: Vec<Vec<(usize, f64)>>,
    b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
}

impl Rows {
    /// Adds the cone constraint  pack(C + Σ x_k L_k) ∈ K, i.e. s = b − Ax with
    /// b = pack(C), A[:, k] = −pack(L_k).
    fn add(&mut self, constant: Vec<f64>, linear: &[Vec<f64>], cone: SupportedConeT<f64>) {
        let row0 = self.b.len();
        for (k, lk) in linear.iter().enumerate() {
            for (r, v) in lk.iter().enumerate() {
                if *v != 0.0 {
                    self.cols[k].push((row0 + r, -v));
                }
            }
        }
        self.b.extend(constant);
        self.cones.push(cone);
    }

    fn matrix(&self) -> CscMatrix<f64> {
        let mut colptr = vec![0];
        let mut rowval = Vec::new();
        let mut nzval = Vec::new();
        for col in &self.cols {
            for &(r, v) in col {
                rowval.push(r);
                nzval.push(v);
            }
            colptr.push(rowval.len());
        }
        CscMatrix::new(self.b.len(), self.cols.len(), colptr, rowval, nzval)
    }
}

/// The affine map x ↦ pack(f(x)) as (pack(f(0)), [pack(f(e_k)) − pack(f(0))]).
fn affine<F: Fn(&[f64]) -> DMatrix<f64>>(layout: &Layout, f: F) -> (Vec<f64>, Vec<Vec<f64>>) {
    let zero = vec![0.0; layout.len()];
    let c = pack(&f(&zero));
    let lin = (0..layout.len())
        .map(|k| {
            let v = pack(&f(&layout.unit(k)));
            v.iter().zip(&c).map(|(a, b)| a - b).collect()
        })
        .collect();
    (c, lin)
}

/// Solves the LMI at every vertex in `vertices`, with the S-procedure weight Ω a positive
/// multiple of the trigger's `omega` (for one output every Ω is; for several, the
/// certificate then covers the rule the trigger runs, not one with another weight).
/// Maximises the margin t, or with `minimise_at` = ∇H(x0), minimises ∇H(x0)ᵀP∇H(x0)
/// (a regional certificate's V(x0) − H(x0)) subject to t ≥ ε.
pub fn solve(
    ic: &Interconnection,
    vertices: &[DMatrix<f64>],
    par: Params,
    omega: &DMatrix<f64>,
    minimise_at: Option<&nalgebra::DVector<f64>>,
    what: Constrained,
) -> Result<SolveOutcome, SolverSetupError> {
    single_threaded_blas();
    let m = ic.m;
    let layout = Layout { n: ic.n(), omega };
    let nv = layout.len();
    let t = layout.t();
    let mut rows = Rows {
        cols: vec![Vec::new(); nv],
        b: Vec::new(),
        cones: Vec::new(),
    };
    // t − ε ≥ 0 and 1 − t ≥ 0.
    let mut lt = vec![vec![0.0]; nv];
    lt[t] = vec![1.0];
    let floor = if minimise_at.is_some() {
        REGION_MARGIN
    } else {
        MARGIN_EPS
    };
    rows.add(vec![-floor], &lt, SupportedConeT::NonnegativeConeT(1));
    lt[t] = vec![-1.0];
    rows.add(vec![1.0], &lt, SupportedConeT::NonnegativeConeT(1));
    // P − tI, Q − tI, Ω − tI ⪰ 0.
    for (which, k) in [(0usize, layout.n), (1, layout.n), (2, m)] {
        let (c, lin) = affine(&layout, |x| {
            let d = layout.decision(x);
            let a = [d.p, d.q, d.omega][which].clone();
            a - DMatrix::identity(k, k) * x[t]
        });
        rows.add(c, &lin, SupportedConeT::PSDTriangleConeT(k));
    }
    // −F_v − tI ⪰ 0 at every vertex.
    for hess in vertices {
        let (c, lin) = affine(&layout, |x| {
            let d = layout.decision(x);
            let f = match what {
                Constrained::Xi => reduced_xi(ic, hess, par, &d),
                Constrained::FullXi => full_xi(ic, hess, par, &d),
                Constrained::Schur { lambda } => schur_theta(ic, hess, par, lambda, &d),
            };
            let k = f.nrows();
            -f - DMatrix::identity(k, k) * x[t]
        });
        let k = match what {
            Constrained::Xi => 2 * layout.n + m,
            Constrained::FullXi => 3 * layout.n + m,
            Constrained::Schur { .. } => 3 * layout.n + m,
        };
        rows.add(c, &lin, SupportedConeT::PSDTriangleConeT(k));
    }
    let a = rows.matrix();
    let mut q = vec![0.0; nv];
    match minimise_at {
        // Maximise the margin t.
        None => q[t] = -1.0,
        // Minimise w0ᵀPw0 (linear in P's entries), with a slight preference for margin so
        // the point is not on the boundary of the feasible set.
        Some(w0) => {
            let zero = vec![0.0; nv];
            let at = |x: &[f64]| (w0.transpose() * layout.decision(x).p * w0)[(0, 0)];
            let base = at(&zero);
            for (k, qk) in q.iter_mut().enumerate() {
                *qk = at(&layout.unit(k)) - base;
            }
            q[t] = -1e-3;
        }
    }
    let run = run_clarabel(&q, &a, &rows.b, &rows.cones)?;
    Ok(run.outcome(t, |x| layout.decision(x)))
}

/// What one Clarabel run returned: its status, the point when it has one (`Solved` or
/// `AlmostSolved`), its time and iterations.
pub(crate) struct ClarabelRun {
    pub(crate) status: SolverStatus,
    pub(crate) x: Option<Vec<f64>>,
    pub(crate) solve_time_s: f64,
    pub(crate) iterations: u32,
}

impl ClarabelRun {
    /// The run as an [`Outcome`]: its point decoded by `decode`, the margin x[t].
    pub(crate) fn outcome<D>(&self, t: usize, decode: impl Fn(&[f64]) -> D) -> Outcome<D> {
        Outcome {
            status: self.status,
            decision: self.x.as_deref().map(decode),
            margin: self.x.as_ref().map_or(f64::NAN, |x| x[t]),
            solve_time_s: self.solve_time_s,
            iterations: self.iterations,
        }
    }
}

/// Minimises qᵀx subject to b − Ax ∈ cones with the settings every certify solve uses.
/// The problem is built by this crate from checked parameters: Clarabel refusing it is a
/// bug here, not a verdict about the loop.
pub(crate) fn run_clarabel(
    q: &[f64],
    a: &CscMatrix<f64>,
    b: &[f64],
    cones: &[SupportedConeT<f64>],
) -> Result<ClarabelRun, SolverSetupError> {
    let n = q.len();
    let p = CscMatrix::zeros((n, n));
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(200)
        .chordal_decomposition_enable(false)
        .presolve_enable(false)
        .build()
        .expect("static settings are valid");
    let started = std::time::Instant::now();
    let mut solver = DefaultSolver::new(&p, q, a, b, cones, settings)
        .map_err(|e| SolverSetupError(format!("{e:?}")))?;
    solver.solve();
    let sol = &solver.solution;
    let has_point = matches!(
        sol.status,
        SolverStatus::Solved | SolverStatus::AlmostSolved
    );
    Ok(ClarabelRun {
        status: sol.status,
        x: has_point.then(|| sol.x.clone()),
        solve_time_s: started.elapsed().as_secs_f64(),
        iterations: sol.iterations,
    })
}

/// Clarabel refused to set up the SDP this crate built: a bug to report, never a verdict.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("Clarabel refused the SDP hamnet built ({0}): this is a bug in hamnet, please report it")]
pub struct SolverSetupError(pub String);
