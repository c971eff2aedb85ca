//! The explicit Runge–Kutta pair of order 8(5,3) of Dormand and Prince, with the error
//! estimator and step-size control of Hairer's DOP853 (Hairer, Nørsett & Wanner,
//! *Solving ODEs I*, 2nd ed., §II.10): what `exact` integrates every piece with.
//!
//! Why this pair: at the tolerance the simulator works at (1e-10) an 8th-order step is
//! several times longer than a 5th-order one, so a run needs far fewer right-hand-side
//! evaluations even at 12 per step. Why the layout: each stage's derivative is one
//! contiguous vector, written by the right-hand side in place, and every stage
//! combination is unrolled over the stages its row uses, with constant coefficients:
//! the integrator runs millions of steps in a table or a sweep, and allocates nothing
//! per step.

// The coefficients are written as published (30 digits): the compiler rounds each to the
// nearest f64, and they can be checked against the source digit by digit.
#![allow(clippy::excessive_precision)]

/// Nodes c of the 12 stages.
const C: [f64; 12] = [
    0.0,
    0.526001519587677318785587544488e-1,
    0.789002279381515978178381316732e-1,
    0.118350341907227396726757197510,
    0.281649658092772603273242802490,
    0.333333333333333333333333333333,
    0.25,
    0.307692307692307692307692307692,
    0.651282051282051282051282051282,
    0.6,
    0.857142857142857142857142857142,
    1.0,
];

/// The coupling coefficients a_sj of stages 1..=11 (row s, j < s; zeros included) and,
/// as row 12, the 8th-order weights b.
const A: [[f64; 12]; 13] = {
    let mut a = [[0.0; 12]; 13];
    a[1][0] = 5.26001519587677318785587544488e-2;

    a[2][0] = 1.97250569845378994544595329183e-2;
    a[2][1] = 5.91751709536136983633785987549e-2;

    a[3][0] = 2.95875854768068491816892993775e-2;
    a[3][2] = 8.87627564304205475450678981324e-2;

    a[4][0] = 2.41365134159266685502369798665e-1;
    a[4][2] = -8.84549479328286085344864962717e-1;
    a[4][3] = 9.24834003261792003115737966543e-1;

    a[5][0] = 3.7037037037037037037037037037e-2;
    a[5][3] = 1.70828608729473871279604482173e-1;
    a[5][4] = 1.25467687566822425016691814123e-1;

    a[6][0] = 3.7109375e-2;
    a[6][3] = 1.70252211019544039314978060272e-1;
    a[6][4] = 6.02165389804559606850219397283e-2;
    a[6][5] = -1.7578125e-2;

    a[7][0] = 3.70920001185047927108779319836e-2;
    a[7][3] = 1.70383925712239993810214054705e-1;
    a[7][4] = 1.07262030446373284651809199168e-1;
    a[7][5] = -1.53194377486244017527936158236e-2;
    a[7][6] = 8.27378916381402288758473766002e-3;

    a[8][0] = 6.24110958716075717114429577812e-1;
    a[8][3] = -3.36089262944694129406857109825;
    a[8][4] = -8.68219346841726006818189891453e-1;
    a[8][5] = 2.75920996994467083049415600797e1;
    a[8][6] = 2.01540675504778934086186788979e1;
    a[8][7] = -4.34898841810699588477366255144e1;

    a[9][0] = 4.77662536438264365890433908527e-1;
    a[9][3] = -2.48811461997166764192642586468;
    a[9][4] = -5.90290826836842996371446475743e-1;
    a[9][5] = 2.12300514481811942347288949897e1;
    a[9][6] = 1.52792336328824235832596922938e1;
    a[9][7] = -3.32882109689848629194453265587e1;
    a[9][8] = -2.03312017085086261358222928593e-2;

    a[10][0] = -9.3714243008598732571704021658e-1;
    a[10][3] = 5.18637242884406370830023853209;
    a[10][4] = 1.09143734899672957818500254654;
    a[10][5] = -8.14978701074692612513997267357;
    a[10][6] = -1.85200656599969598641566180701e1;
    a[10][7] = 2.27394870993505042818970056734e1;
    a[10][8] = 2.49360555267965238987089396762;
    a[10][9] = -3.0467644718982195003823669022;

    a[11][0] = 2.27331014751653820792359768449;
    a[11][3] = -1.05344954667372501984066689879e1;
    a[11][4] = -2.00087205822486249909675718444;
    a[11][5] = -1.79589318631187989172765950534e1;
    a[11][6] = 2.79488845294199600508499808837e1;
    a[11][7] = -2.85899827713502369474065508674;
    a[11][8] = -8.87285693353062954433549289258;
    a[11][9] = 1.23605671757943030647266201528e1;
    a[11][10] = 6.43392746015763530355970484046e-1;

    a[12][0] = 5.42937341165687622380535766363e-2;
    a[12][5] = 4.45031289275240888144113950566;
    a[12][6] = 1.89151789931450038304281599044;
    a[12][7] = -5.8012039600105847814672114227;
    a[12][8] = 3.1116436695781989440891606237e-1;
    a[12][9] = -1.52160949662516078556178806805e-1;
    a[12][10] = 2.01365400804030348374776537501e-1;
    a[12][11] = 4.47106157277725905176885569043e-2;
    a
};

/// Weights of the 5th-order error estimate (b − b̂₅), over the 12 stages.
const E5: [f64; 12] = [
    0.1312004499419488073250102996e-1,
    0.0,
    0.0,
    0.0,
    0.0,
    -0.1225156446376204440720569753e1,
    -0.4957589496572501915214079952,
    0.1664377182454986536961530415e1,
    -0.3503288487499736816886487290,
    0.3341791187130174790297318841,
    0.8192320648511571246570742613e-1,
    -0.2235530786388629525884427845e-1,
];

/// Weights of the 3rd-order error estimate (b − b̂₃): b with three corrections.
const E3: [f64; 12] = {
    let mut e = A[12];
    e[0] -= 0.244094488188976377952755905512;
    e[8] -= 0.733846688281611857341361741547;
    e[11] -= 0.220588235294117647058823529412e-1;
    e
};

/// Safety factor and the bounds of the step ratio per step (Hairer's defaults).
const SAFETY: f64 = 0.9;
const MIN_RATIO: f64 = 0.333;
const MAX_RATIO: f64 = 6.0;

/// Why an adaptive integration failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OdeError {
    /// The step size shrank to round-off level without meeting the tolerance.
    #[error("step size underflow at t = {t}: the solution is not smooth or not finite there")]
    StepUnderflow {
        /// Time at which the step underflowed (s).
        t: f64,
    },
}

/// Work buffers of the integrator for states of dimension `n`, and what carries over
/// from one piece to the next: the step size, and the derivative at the end of the last
/// step (FSAL), reusable when the next piece has the same right-hand side.
#[derive(Debug, Clone)]
pub struct Dop853Work {
    /// Stage derivatives, stage after stage: stage s is `k[s n..(s + 1) n]`; stage 12
    /// is the derivative at the step's end, 13–15 the dense output's extra stages.
    k: Vec<f64>,
    stage_y: Vec<f64>,
    y_new: Vec<f64>,
    /// The interpolant of the last accepted step, when dense output is on: y_old, then
    /// the seven coefficient vectors (`8 n` values).
    dense: Option<Vec<f64>>,
    /// Where the derivative in stage 0 was evaluated (for the reuse across pieces).
    k0_at: Option<(f64, Vec<f64>)>,
    /// Step size to try next (kept across pieces).
    next_step: f64,
    /// Accepted steps.
    pub steps: u64,
    /// Rejected steps (error above the tolerance, retried smaller).
    pub rejected: u64,
    /// Right-hand-side evaluations.
    pub evaluations: u64,
}

impl Dop853Work {
    /// Zeroed buffers for states of dimension `n`.
    pub fn new(n: usize) -> Self {
        Self {
            k: vec![0.0; 16 * n],
            stage_y: vec![0.0; n],
            y_new: vec![0.0; n],
            dense: None,
            k0_at: None,
            next_step: 0.0,
            steps: 0,
            rejected: 0,
            evaluations: 0,
        }
    }
}

impl Dop853Work {
    /// Buffers that also build every accepted step's 7th-order interpolant (three more
    /// evaluations per step), for output between the steps — the steps themselves, and
    /// so the solution, are those of [`Dop853Work::new`].
    pub fn with_dense_output(n: usize) -> Self {
        Self {
            dense: Some(vec![0.0; 8 * n]),
            ..Self::new(n)
        }
    }

    /// Sizes the buffers for a state of dimension `n` (a no-op when they are). Why: a run
    /// of `exact` takes DOP853 steps only where a Taylor series fails, and most runs never
    /// do — its buffers are made at the first such piece (`new(0)` allocates nothing).
    pub fn fit(&mut self, n: usize) {
        if self.k.len() != 16 * n {
            self.k = vec![0.0; 16 * n];
            self.stage_y = vec![0.0; n];
            self.y_new = vec![0.0; n];
            // Stage 0's derivative, kept for the next piece, went with the old buffers.
            self.k0_at = None;
            if let Some(d) = &mut self.dense {
                *d = vec![0.0; 8 * n];
            }
        }
    }
}

/// The interpolant of one accepted step [t0, t0 + h] (Hairer's continuous extension of
/// order 7, `contd8`).
#[derive(Debug, Clone, Copy)]
pub struct DenseStep<'a> {
    /// Start of the step.
    pub t0: f64,
    /// Length of the step.
    pub h: f64,
    /// y(t0), then the seven coefficient vectors.
    coefficients: &'a [f64],
}

impl<'a> DenseStep<'a> {
    /// The interpolant as a borrowed step (from [`DenseStep::coefficients`]).
    pub fn from_coefficients(t0: f64, h: f64, coefficients: &'a [f64]) -> Self {
        Self {
            t0,
            h,
            coefficients,
        }
    }

    /// y(t0), then the seven coefficient vectors: what [`DenseStep::from_coefficients`]
    /// takes back.
    pub fn coefficients(&self) -> &'a [f64] {
        self.coefficients
    }

    /// y(t) for t in the step, into `out`.
    pub fn eval(&self, t: f64, out: &mut [f64]) {
        let n = out.len();
        let c = |r: usize| &self.coefficients[r * n..][..n];
        let th = (t - self.t0) / self.h;
        let th1 = 1.0 - th;
        for (i, o) in out.iter_mut().enumerate() {
            let mut acc = c(7)[i];
            for r in (1..7).rev() {
                acc = c(r)[i] + acc * if r % 2 == 0 { th } else { th1 };
            }
            *o = c(0)[i] + th * acc;
        }
    }
}

/// Nodes and couplings of the dense output's three extra stages (13–15; stage 12 is the
/// derivative at the step's end).
const C_EXTRA: [f64; 3] = [0.1, 0.2, 0.777777777777777777777777777778];
const A_EXTRA: [[f64; 15]; 3] = {
    let mut a = [[0.0; 15]; 3];
    a[0][0] = 5.61675022830479523392909219681e-2;
    a[0][6] = 2.53500210216624811088794765333e-1;
    a[0][7] = -2.46239037470802489917441475441e-1;
    a[0][8] = -1.24191423263816360469010140626e-1;
    a[0][9] = 1.5329179827876569731206322685e-1;
    a[0][10] = 8.20105229563468988491666602057e-3;
    a[0][11] = 7.56789766054569976138603589584e-3;
    a[0][12] = -8.298e-3;

    a[1][0] = 3.18346481635021405060768473261e-2;
    a[1][5] = 2.83009096723667755288322961402e-2;
    a[1][6] = 5.35419883074385676223797384372e-2;
    a[1][7] = -5.49237485713909884646569340306e-2;
    a[1][10] = -1.08347328697249322858509316994e-4;
    a[1][11] = 3.82571090835658412954920192323e-4;
    a[1][12] = -3.40465008687404560802977114492e-4;
    a[1][13] = 1.41312443674632500278074618366e-1;

    a[2][0] = -4.28896301583791923408573538692e-1;
    a[2][5] = -4.69762141536116384314449447206;
    a[2][6] = 7.68342119606259904184240953878;
    a[2][7] = 4.06898981839711007970213554331;
    a[2][8] = 3.56727187455281109270669543021e-1;
    a[2][12] = -1.39902416515901462129418009734e-3;
    a[2][13] = 2.9475147891527723389556272149;
    a[2][14] = -9.15095847217987001081870187138;
    a
};
/// Weights of the interpolant's coefficients 4–7 over the 16 stages.
const D: [[f64; 16]; 4] = [
    [
        -0.84289382761090128651353491142e1,
        0.0,
        0.0,
        0.0,
        0.0,
        0.56671495351937776962531783590,
        -0.30689499459498916912797304727e1,
        0.23846676565120698287728149680e1,
        0.21170345824450282767155149946e1,
        -0.87139158377797299206789907490,
        0.22404374302607882758541771650e1,
        0.63157877876946881815570249290,
        -0.88990336451333310820698117400e-1,
        0.18148505520854727256656404962e2,
        -0.91946323924783554000451984436e1,
        -0.44360363875948939664310572000e1,
    ],
    [
        0.10427508642579134603413151009e2,
        0.0,
        0.0,
        0.0,
        0.0,
        0.24228349177525818288430175319e3,
        0.16520045171727028198505394887e3,
        -0.37454675472269020279518312152e3,
        -0.22113666853125306036270938578e2,
        0.77334326684722638389603898808e1,
        -0.30674084731089398182061213626e2,
        -0.93321305264302278729567221706e1,
        0.15697238121770843886131091075e2,
        -0.31139403219565177677282850411e2,
        -0.93529243588444783865713862664e1,
        0.35816841486394083752465898540e2,
    ],
    [
        0.19985053242002433820987653617e2,
        0.0,
        0.0,
        0.0,
        0.0,
        -0.38703730874935176555105901742e3,
        -0.18917813819516756882830838328e3,
        0.52780815920542364900561016686e3,
        -0.11573902539959630126141871134e2,
        0.68812326946963000169666922661e1,
        -0.10006050966910838403183860980e1,
        0.77771377980534432092869265740,
        -0.27782057523535084065932004339e1,
        -0.60196695231264120758267380846e2,
        0.84320405506677161018159903784e2,
        0.11992291136182789328035130030e2,
    ],
    [
        -0.25693933462703749003312586129e2,
        0.0,
        0.0,
        0.0,
        0.0,
        -0.15418974869023643374053993627e3,
        -0.23152937917604549567536039109e3,
        0.35763911791061412378285349910e3,
        0.93405324183624310003907691704e2,
        -0.37458323136451633156875139351e2,
        0.10409964950896230045147246184e3,
        0.29840293426660503123344363579e2,
        -0.43533456590011143754432175058e2,
        0.96324553959188282948394950600e2,
        -0.39177261675615439165231486172e2,
        -0.14972683625798562581422125276e3,
    ],
];

/// Builds the interpolant of the accepted step from (t0, y0) of length h to y1 into `d`
/// (y0, then the seven coefficient vectors), evaluating the three extra stages into
/// `k` (their states only for the first `reads` components, which are all f reads);
/// stages 0–12 must hold the step's. Returns the evaluations it made.
#[allow(clippy::too_many_arguments)]
#[inline(never)]
fn interpolant<F>(
    f: &mut F,
    reads: usize,
    t0: f64,
    h: f64,
    y0: &[f64],
    y1: &[f64],
    k: &mut [f64],
    stage_y: &mut [f64],
    d: &mut [f64],
) -> u64
where
    F: FnMut(f64, &[f64], &mut [f64]),
{
    let n = y0.len();
    for (e, (a, c)) in A_EXTRA.iter().zip(C_EXTRA).enumerate() {
        let s = 13 + e;
        for i in 0..reads {
            let mut acc = 0.0;
            for (j, &aj) in a.iter().enumerate().take(s) {
                acc += aj * k[j * n + i];
            }
            stage_y[i] = y0[i] + h * acc;
        }
        f(t0 + c * h, stage_y, &mut k[s * n..][..n]);
    }
    for i in 0..n {
        let f0 = k[i];
        let f1 = k[12 * n + i];
        let dy = y1[i] - y0[i];
        d[i] = y0[i];
        d[n + i] = dy;
        d[2 * n + i] = h * f0 - dy;
        d[3 * n + i] = 2.0 * dy - h * (f1 + f0);
        for (r, w) in D.iter().enumerate() {
            let mut acc = 0.0;
            for (j, &wj) in w.iter().enumerate() {
                acc += wj * k[j * n + i];
            }
            d[(4 + r) * n + i] = h * acc;
        }
    }
    3
}

/// The stages each row of [`A`] (and [`E5`], [`E3`]: row 12's pattern) weighs; the others'
/// coefficients are zero. Why: multiplying by a zero costs as much as by anything else,
/// and the compiler may not drop `0.0 * k` (k could be infinite or NaN).
const USED: [&[usize]; 13] = [
    &[],
    &[0],
    &[0, 1],
    &[0, 2],
    &[0, 2, 3],
    &[0, 3, 4],
    &[0, 3, 4, 5],
    &[0, 3, 4, 5, 6],
    &[0, 3, 4, 5, 6, 7],
    &[0, 3, 4, 5, 6, 7, 8],
    &[0, 3, 4, 5, 6, 7, 8, 9],
    &[0, 3, 4, 5, 6, 7, 8, 9, 10],
    &[0, 5, 6, 7, 8, 9, 10, 11],
];

/// `out = y + h Σ_j A[S][j] k_j` for the first `reads` components (of `y.len()`). `S` is
/// a constant so that the sum unrolls over the stages row S uses, with its coefficients
/// as immediates.
#[inline(always)]
fn combine<const S: usize>(out: &mut [f64], y: &[f64], k: &[f64], h: f64, reads: usize) {
    let n = y.len();
    let out = &mut out[..n];
    let stage = |j: usize| &k[j * n..][..n];
    for i in 0..reads.min(n) {
        let mut acc = 0.0;
        for &j in USED[S] {
            acc += A[S][j] * stage(j)[i];
        }
        out[i] = y[i] + h * acc;
    }
}

/// The dimension of the state, known at compile time ([`Fixed`]) or only at run time
/// ([`Dynamic`]). Why: with a constant dimension every loop of a step has a constant
/// trip count and compiles to straight-line code — for the small systems simulated by
/// the million that halves the cost of a step.
pub trait Dim: Copy {
    /// The number of state components.
    fn get(self) -> usize;
}

/// A dimension known at compile time.
#[derive(Debug, Clone, Copy)]
pub struct Fixed<const N: usize>;

impl<const N: usize> Dim for Fixed<N> {
    #[inline(always)]
    fn get(self) -> usize {
        N
    }
}

/// A dimension known at run time.
#[derive(Debug, Clone, Copy)]
pub struct Dynamic(pub usize);

impl Dim for Dynamic {
    #[inline(always)]
    fn get(self) -> usize {
        self.0
    }
}

/// Evaluates f at (t, stage_y) into column s of `k`.
#[inline(always)]
fn evaluate<F>(f: &mut F, t: f64, stage_y: &[f64], k: &mut [f64], s: usize)
where
    F: FnMut(f64, &[f64], &mut [f64]),
{
    let n = stage_y.len();
    f(t, stage_y, &mut k[s * n..][..n]);
}

/// Integrates ẏ = f(t, y) over [t0, t1] with the adaptive DOP853 pair, mixed
/// absolute/relative tolerance `tol` (atol = rtol), landing exactly on t1, calling
/// `observe(t, y, dense)` after every accepted step (`dense`: the step's interpolant,
/// when [`Dop853Work::with_dense_output`] asked for it).
///
/// `same_rhs` says that f is the right-hand side of the previous piece (nothing the
/// ODE depends on changed at t0, e.g. a sample was taken but no input was applied): the
/// derivative at the end of the previous piece is then reused as the first stage when
/// the piece starts where that one ended, at the same state, saving one evaluation.
#[allow(clippy::too_many_arguments)]
pub fn dop853_piece<F, O>(
    f: &mut F,
    t0: f64,
    t1: f64,
    y: &mut [f64],
    tol: f64,
    same_rhs: bool,
    w: &mut Dop853Work,
    observe: O,
) -> Result<(), OdeError>
where
    F: FnMut(f64, &[f64], &mut [f64]),
    O: FnMut(f64, &[f64], Option<&DenseStep>),
{
    dop853_piece_in(
        Dynamic(y.len()),
        y.len(),
        f,
        t0,
        t1,
        y,
        tol,
        same_rhs,
        w,
        observe,
    )
}

/// [`dop853_piece`] for a state of dimension `dim` (which must be `y.len()`) of which f
/// reads the first `reads` components only: the others (the run's quadratures, whose
/// rates depend on the state but never on themselves) get no stage states, which f
/// would not read. Why: they are half the state of the paper's loop, and the stage
/// states are most of a step's arithmetic besides f. The result is the same to the bit:
/// every component's step and error estimate are the same sums of the same derivatives.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn dop853_piece_in<D, F, O>(
    dim: D,
    reads: usize,
    f: &mut F,
    t0: f64,
    t1: f64,
    y: &mut [f64],
    tol: f64,
    same_rhs: bool,
    w: &mut Dop853Work,
    mut observe: O,
) -> Result<(), OdeError>
where
    D: Dim,
    F: FnMut(f64, &[f64], &mut [f64]),
    O: FnMut(f64, &[f64], Option<&DenseStep>),
{
    let n = dim.get();
    let reads = reads.min(n);
    assert!(
        y.len() == n,
        "a state of dimension {} for a dimension of {n}",
        y.len()
    );
    w.fit(n);
    let y = &mut y[..n];
    let k = &mut w.k[..16 * n];
    let mut dense = w.dense.as_mut().map(|d| &mut d[..8 * n]);
    let stage_y = &mut w.stage_y[..n];
    let y_new = &mut w.y_new[..n];
    let mut evaluations = 0u64;
    let mut t = t0;
    let mut dt = if w.next_step > 0.0 {
        w.next_step
    } else {
        (t1 - t0) * 0.1
    };
    // Taken out while the piece runs: a piece that fails leaves no stale claim behind.
    let k0_at = w.k0_at.take();
    let reusable = same_rhs && matches!(&k0_at, Some((ta, ya)) if *ta == t0 && ya[..] == y[..]);
    if !reusable {
        stage_y.copy_from_slice(y);
        evaluate(f, t, stage_y, k, 0);
        evaluations += 1;
    }
    let mut just_rejected = false;
    let result = loop {
        if t >= t1 {
            break Ok(());
        }
        let last = t + dt >= t1 - 1e-14 * t1.abs().max(1.0);
        let h = if last { t1 - t } else { dt };
        macro_rules! stages {
            ($($s:literal)*) => {$(
                combine::<$s>(stage_y, y, k, h, reads);
                evaluate(f, t + C[$s] * h, stage_y, k, $s);
            )*};
        }
        stages!(1 2 3 4 5 6 7 8 9 10 11);
        evaluations += 11;
        combine::<12>(y_new, y, k, h, n);
        let (mut err5, mut err3) = (0.0, 0.0);
        for i in 0..n {
            let scale = tol * (1.0 + y[i].abs().max(y_new[i].abs()));
            let (mut e5, mut e3) = (0.0, 0.0);
            for &j in USED[12] {
                let kj = k[j * n..][..n][i];
                e5 += E5[j] * kj;
                e3 += E3[j] * kj;
            }
            err5 += (e5 / scale) * (e5 / scale);
            err3 += (e3 / scale) * (e3 / scale);
        }
        let deno = if err5 + 0.01 * err3 > 0.0 {
            err5 + 0.01 * err3
        } else {
            1.0
        };
        // Divided by the root, not multiplied by the root of the reciprocal: the sums can
        // be subnormal (a state decaying to zero), and the reciprocal of one is infinite.
        let err = h.abs() * err5 / (n as f64 * deno).sqrt();
        // err^(1/8) as three square roots: cheaper than powf, and exact enough.
        let shrink_or_grow = |err: f64| SAFETY / err.sqrt().sqrt().sqrt();
        if err <= 1.0 && err.is_finite() {
            let t_old = t;
            t = if last { t1 } else { t + h };
            // The derivative at the step's end: the next step's first stage (FSAL).
            stage_y.copy_from_slice(y_new);
            evaluate(f, t, stage_y, k, 12);
            evaluations += 1;
            if let Some(d) = dense.as_deref_mut() {
                evaluations += interpolant(f, reads, t_old, h, y, y_new, k, stage_y, d);
            }
            y.copy_from_slice(y_new);
            k.copy_within(12 * n..13 * n, 0);
            w.steps += 1;
            match dense.as_deref() {
                Some(d) => observe(
                    t,
                    y,
                    Some(&DenseStep {
                        t0: t_old,
                        h,
                        coefficients: d,
                    }),
                ),
                None => observe(t, y, None),
            }
            let mut ratio = if err == 0.0 {
                MAX_RATIO
            } else {
                shrink_or_grow(err).clamp(MIN_RATIO, MAX_RATIO)
            };
            if just_rejected {
                ratio = ratio.min(1.0);
            }
            just_rejected = false;
            // A step shortened to land on t1 says nothing about the step size the
            // solution wants: keep the planned one.
            if !last || h >= dt {
                dt = h * ratio;
            }
        } else {
            w.rejected += 1;
            just_rejected = true;
            // A non-finite error (the state blew up within the step) shrinks hard.
            let ratio = if err.is_finite() {
                shrink_or_grow(err).max(MIN_RATIO)
            } else {
                0.1
            };
            dt = h * ratio;
            if dt < 1e-14 * t1.abs().max(1.0) {
                break Err(OdeError::StepUnderflow { t });
            }
        }
    };
    w.evaluations += evaluations;
    result?;
    w.next_step = dt;
    w.k0_at = Some(match k0_at {
        Some((_, mut ya)) => {
            ya.copy_from_slice(y);
            (t, ya)
        }
        None => (t, y.to_vec()),
    });
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::super::ode::decay_problem::{decay, exact};
    use super::*;

    /// The harmonic oscillator q̈ = −q from (1, 0): q = cos t, p = −sin t.
    fn oscillator(_t: f64, y: &[f64], dy: &mut [f64]) {
        dy[0] = y[1];
        dy[1] = -y[0];
    }

    #[test]
    fn it_meets_its_tolerance_and_lands_on_the_end() {
        let mut y = [1.0, 0.0, 0.0, 0.0];
        let mut w = Dop853Work::new(4);
        let mut last_t = 0.0;
        dop853_piece(
            &mut decay,
            0.0,
            3.0,
            &mut y,
            1e-10,
            false,
            &mut w,
            |t, _, _| last_t = t,
        )
        .unwrap();
        assert_eq!(last_t, 3.0);
        for (a, b) in y.iter().zip(exact(3.0)) {
            assert!((a - b).abs() < 1e-9, "{a} vs {b}");
        }
    }

    #[test]
    fn its_global_error_shrinks_with_the_tolerance_over_many_periods() {
        let mut errors = Vec::new();
        for tol in [1e-6, 1e-9, 1e-12] {
            let mut y = [1.0, 0.0];
            let mut w = Dop853Work::new(2);
            dop853_piece(
                &mut oscillator,
                0.0,
                50.0,
                &mut y,
                tol,
                false,
                &mut w,
                |_, _, _| {},
            )
            .unwrap();
            let e = (y[0] - 50f64.cos()).abs().max((y[1] + 50f64.sin()).abs());
            errors.push((e, w.steps));
        }
        assert!(
            errors[0].0 < 1e-4 && errors[1].0 < 1e-7 && errors[2].0 < 1e-10,
            "{errors:?}"
        );
        // An 8th-order method: 1000× tighter costs well under 2× the steps (2.4× at order 8
        // would be 10^(3/8)).
        assert!(
            errors[1].1 < 3 * errors[0].1 && errors[2].1 < 3 * errors[1].1,
            "{errors:?}"
        );
    }

    #[test]
    fn a_piece_with_the_same_right_hand_side_reuses_the_last_derivative_and_changes_nothing() {
        // Two pieces [0, 1.3], [1.3, 3] with the same f: reusing the derivative at 1.3
        // saves one evaluation and gives the same bits as evaluating it again.
        let run = |same_rhs: bool| {
            let mut y = [1.0, 0.0];
            let mut w = Dop853Work::new(2);
            dop853_piece(
                &mut oscillator,
                0.0,
                1.3,
                &mut y,
                1e-10,
                false,
                &mut w,
                |_, _, _| {},
            )
            .unwrap();
            dop853_piece(
                &mut oscillator,
                1.3,
                3.0,
                &mut y,
                1e-10,
                same_rhs,
                &mut w,
                |_, _, _| {},
            )
            .unwrap();
            (y, w.evaluations)
        };
        let (fresh, fresh_evals) = run(false);
        let (reused, reused_evals) = run(true);
        assert_eq!(fresh, reused);
        assert_eq!(reused_evals + 1, fresh_evals);
    }

    #[test]
    fn a_changed_state_is_not_mistaken_for_the_end_of_the_last_piece() {
        let mut y = [1.0, 0.0];
        let mut w = Dop853Work::new(2);
        dop853_piece(
            &mut oscillator,
            0.0,
            1.0,
            &mut y,
            1e-10,
            false,
            &mut w,
            |_, _, _| {},
        )
        .unwrap();
        let before = w.evaluations;
        y[1] += 0.5; // a jump: the derivative at the end of the last piece is stale
        let mut z = y;
        dop853_piece(
            &mut oscillator,
            1.0,
            2.0,
            &mut y,
            1e-10,
            true,
            &mut w,
            |_, _, _| {},
        )
        .unwrap();
        let mut w2 = Dop853Work::new(2);
        dop853_piece(
            &mut oscillator,
            1.0,
            2.0,
            &mut z,
            1e-10,
            false,
            &mut w2,
            |_, _, _| {},
        )
        .unwrap();
        assert!(w.evaluations > before);
        assert!((y[0] - z[0]).abs() < 1e-9 && (y[1] - z[1]).abs() < 1e-9);
    }

    #[test]
    fn its_dense_output_is_accurate_between_the_steps_and_changes_no_step() {
        let mut y = [1.0, 0.0];
        let mut w = Dop853Work::with_dense_output(2);
        let mut worst: f64 = 0.0;
        let mut points = 0;
        dop853_piece(
            &mut oscillator,
            0.0,
            20.0,
            &mut y,
            1e-10,
            false,
            &mut w,
            |t, y1, d| {
                let d = d.expect("dense output asked for");
                assert_eq!(d.t0 + d.h, t);
                let mut out = [0.0; 2];
                d.eval(t, &mut out);
                assert!((out[0] - y1[0]).abs() < 1e-13 && (out[1] - y1[1]).abs() < 1e-13);
                for q in 1..10 {
                    let tq = d.t0 + d.h * q as f64 / 10.0;
                    d.eval(tq, &mut out);
                    worst = worst
                        .max((out[0] - tq.cos()).abs())
                        .max((out[1] + tq.sin()).abs());
                    points += 1;
                }
            },
        )
        .unwrap();
        assert!(
            points > 100 && worst < 1e-8,
            "{points} points, worst error {worst:e}"
        );
        let mut z = [1.0, 0.0];
        let mut plain = Dop853Work::new(2);
        dop853_piece(
            &mut oscillator,
            0.0,
            20.0,
            &mut z,
            1e-10,
            false,
            &mut plain,
            |_, _, d| assert!(d.is_none()),
        )
        .unwrap();
        assert_eq!(y, z);
        assert_eq!(w.steps, plain.steps);
        assert_eq!(w.evaluations, plain.evaluations + 3 * plain.steps);
    }

    #[test]
    fn a_state_decaying_into_subnormal_numbers_keeps_a_finite_error_estimate() {
        // ẏ = −y from 1e-300 over 100 time units passes below 1e-308 (the error sums
        // become subnormal; their reciprocal would be infinite).
        let mut f = |_t: f64, y: &[f64], dy: &mut [f64]| dy[0] = -y[0];
        let mut y = [1e-300];
        let mut w = Dop853Work::new(1);
        dop853_piece(
            &mut f,
            0.0,
            100.0,
            &mut y,
            1e-10,
            false,
            &mut w,
            |_, _, _| {},
        )
        .unwrap();
        assert!(
            y[0] < 1e-320 && w.rejected < 5,
            "{y:?}, {} rejected",
            w.rejected
        );
    }

    #[test]
    fn a_known_dimension_and_stage_states_left_out_for_what_f_never_reads_change_no_bit() {
        // Two coupled oscillators with two quadratures: six components, as the paper's
        // loop; f reads the first four only.
        fn coupled(t: f64, y: &[f64], dy: &mut [f64]) {
            dy[0] = y[1];
            dy[1] = -y[0].sin() - 0.1 * y[1] + 0.3 * (y[2] - y[0]);
            dy[2] = y[3];
            dy[3] = -y[2] - 0.3 * (y[2] - y[0]);
            dy[4] = y[0] * y[0];
            dy[5] = t * y[1].abs();
        }
        let run = |fixed: bool, reads: usize, dense: bool| {
            let mut y = [1.0, 0.5, -0.3, 0.0, 0.0, 0.0];
            let mut w = if dense {
                Dop853Work::with_dense_output(6)
            } else {
                Dop853Work::new(6)
            };
            let mut g = coupled;
            let mut interpolants = Vec::new();
            for (a, b) in [(0.0, 0.7), (0.7, 2.0), (2.0, 9.5)] {
                let observe = |_: f64, _: &[f64], d: Option<&DenseStep>| {
                    if let Some(d) = d {
                        interpolants.extend(d.coefficients().iter().map(|c| c.to_bits()));
                    }
                };
                if fixed {
                    dop853_piece_in(
                        Fixed::<6>, reads, &mut g, a, b, &mut y, 1e-10, true, &mut w, observe,
                    )
                } else {
                    dop853_piece_in(
                        Dynamic(6),
                        reads,
                        &mut g,
                        a,
                        b,
                        &mut y,
                        1e-10,
                        true,
                        &mut w,
                        observe,
                    )
                }
                .unwrap();
            }
            (y.map(f64::to_bits), w.steps, w.evaluations, interpolants)
        };
        for dense in [false, true] {
            let reference = run(false, 6, dense);
            assert!(reference.1 > 10, "{} steps", reference.1);
            assert_eq!(
                run(true, 6, dense),
                reference,
                "fixed dimension, dense {dense}"
            );
            assert_eq!(run(true, 4, dense), reference, "four read, dense {dense}");
            assert_eq!(
                run(false, 4, dense),
                reference,
                "dynamic, four read, dense {dense}"
            );
        }
    }

    #[test]
    fn work_buffers_of_another_dimension_are_fitted_to_the_state() {
        // Buffers made for two states (or none) step three as buffers made for three.
        let run = |mut w: Dop853Work| {
            let mut y = [1.0, 0.0, 0.5];
            let mut f = |t: f64, y: &[f64], dy: &mut [f64]| {
                oscillator(t, y, dy);
                dy[2] = -y[2];
            };
            dop853_piece(&mut f, 0.0, 1.0, &mut y, 1e-10, false, &mut w, |_, _, _| {})
                .expect("integrates");
            y
        };
        let reference = run(Dop853Work::new(3));
        assert_eq!(run(Dop853Work::new(2)), reference);
        assert_eq!(run(Dop853Work::new(0)), reference);
        assert_eq!(run(Dop853Work::with_dense_output(5)), reference);
    }

    #[test]
    fn it_reports_a_blow_up_instead_of_hanging() {
        // ẏ = y², y(0) = 1 blows up at t = 1.
        let mut f = |_t: f64, y: &[f64], dy: &mut [f64]| dy[0] = y[0] * y[0];
        let mut y = [1.0];
        let mut w = Dop853Work::new(1);
        let r = dop853_piece(&mut f, 0.0, 2.0, &mut y, 1e-8, false, &mut w, |_, _, _| {});
        assert!(
            matches!(r, Err(OdeError::StepUnderflow { t }) if t < 1.0 + 1e-6),
            "{r:?}"
        );
    }
}
