//! Taylor steps for one piece of the exact integration: when both models give their
//! Taylor coefficients ([`PortHamiltonian::has_taylor_form`]), the closed loop's series is
//! computed order by order (Taylor-mode automatic differentiation) and summed at the step's
//! end.
//!
//! Why: a piece lies between two breakpoints (arrivals: the held input changes there), and
//! the loop is analytic there. A series of degree ~8–14 spans a few tenths of a second
//! within the tolerance, where DOP853 needs a few steps of twelve evaluations each. The
//! degree is chosen per step: the series grows one order at a time until its last two
//! terms, at the piece's length, are below the tolerance (Jorba & Zou's estimate of the
//! truncation error), or until the degree the tolerance calls for, −ln(tol)/2 + 4, after
//! which the step is shortened to meet it. Sampling instants inside a step read the
//! plant's output from the step's polynomial (the caller's `cut`), and a sample whose
//! packet arrives within the step ends the piece there: the series is not cut at every
//! sample. The quadratures (ISE, IAE, ITAE) are integrated exactly over the signal's
//! polynomial (of the step's degree), with |s| split at the sign changes a sampling of it
//! finds. A model whose functions have branch points (an expression's √ and log) bounds
//! each step short of them ([`PortHamiltonian::taylor_reach`]): the loop is analytic
//! between breakpoints only as far as they.

use super::dop853::{Dim, OdeError};
use crate::metrics::{Metric, QUADRATURE_STATES};
use crate::ph::{
    horner, horner_even_odd, Jets, PortHamiltonian, Series, COEFFICIENTS, MAX_DEGREE, RECIPROCALS,
};

/// The lowest degree a step takes (so that the error estimate has two terms to go by).
const MIN_DEGREE: usize = 3;

/// Sub-intervals searched for the signal's sign changes when it is not known to be ≥ 0.
const SIGN_SAMPLES: usize = 16;

/// Steps a piece may take in a row without reaching a sample or its end before its series
/// is deemed too slow to converge (the rest of the piece is then the caller's to take in
/// DOP853 steps). The paper's loop takes one to three between two samples.
pub const MAX_STEPS_PER_PIECE: usize = 1000;

/// How far the last term of an accepted series may be, at the step's length, below the
/// largest of its terms (θ): the series must have turned and be converging there. Why:
/// the tolerance is mixed (absolute for |ξ| ≪ 1), so a state far below it (a loop that
/// has settled, after minutes) meets it with a low degree at any length — and a low-degree
/// polynomial stretched far beyond its reach grows where the loop decays. This bound holds
/// by itself while ‖ξ‖ ≥ tol/θ (the tolerance is the stricter one there), so it only ever
/// shortens the steps of a state below ~1e-7.
const CONVERGENCE: f64 = 1e-3;

/// Steps in a row that a model's branch point ([`PortHamiltonian::taylor_reach`]) may
/// shorten before the rest of the piece, up to the next sample, is left to DOP853 steps.
/// Why: a step ends with a margin short of the argument's zero, so steps towards a zero
/// the trajectory reaches (a kink it crosses) shrink geometrically and never get there;
/// DOP853, which evaluates the real function, crosses it (up to the next sample, or an
/// arrival before it).
const MAX_STEPS_SHORT_OF_A_BRANCH_POINT: usize = 16;

/// The highest degree for `tolerance`: −ln(tol)/2 + 4 (Jorba & Zou's optimal degree,
/// plus four), between 8 and [`MAX_DEGREE`]. Why above their optimum: it minimises the
/// arithmetic per unit time of the series alone, while a step here also has a fixed cost
/// of about nine orders (the end state, the quadratures, the checks); on the paper's run
/// +4 takes 4 % fewer instructions than +2 (fewer steps cut at the cap), +6 and more
/// no fewer.
pub fn degree_for(tolerance: f64) -> usize {
    let d = (-0.5 * tolerance.max(1e-300).ln()).ceil() + 4.0;
    (d.max(8.0) as usize).min(MAX_DEGREE)
}

/// The series of one step and the buffers to compute them, kept across pieces.
#[derive(Debug, Clone)]
pub struct TaylorWork {
    x1: Vec<Series>,
    x2: Vec<Series>,
    u1: Vec<Series>,
    u2: Vec<Series>,
    own1: Jets,
    own2: Jets,
    signal: Series,
    dx1: Vec<f64>,
    dx2: Vec<f64>,
    y2: Vec<f64>,
    /// 1 / (1 + |ξᵢ|) at the step's start: what each state's coefficients are measured
    /// against (a division per state and order otherwise).
    scale: Vec<f64>,
    /// The last tolerance and its [`degree_for`] (a logarithm per piece otherwise).
    cap: (f64, usize),
    /// The state and integrals at a step's end, kept until they are known to be finite.
    end: Vec<f64>,
    /// The scaled norm of each order's coefficients (index k: ‖c_k‖).
    norms: Series,
    /// The signal's coefficients scaled to the step ([`add_quadratures`]; kept here, as
    /// zeroing a fresh array per step costs as much as its products).
    scaled_signal: Series,
    /// The plant's state and output at a sample inside a step.
    x1_at: Vec<f64>,
    y1_at: Vec<f64>,
    /// Accepted steps (of the pieces that succeeded).
    pub steps: u64,
    /// Pieces whose series did not converge and that were taken in DOP853 steps.
    pub fallbacks: u64,
    /// Whether the run's signal is known to be ≥ 0 (asked once: for an expression model
    /// it is an interval evaluation).
    pub signal_nonnegative: Option<bool>,
}

impl TaylorWork {
    /// Buffers for a plant of `n1` states, a controller of `n2`, ports of `m`.
    pub fn new(n1: usize, n2: usize, m: usize) -> Self {
        let zeros = |n: usize| vec![[0.0; COEFFICIENTS]; n];
        Self {
            x1: zeros(n1),
            x2: zeros(n2),
            u1: zeros(m),
            u2: zeros(m),
            own1: Jets::zeros(0),
            own2: Jets::zeros(0),
            signal: [0.0; COEFFICIENTS],
            dx1: vec![0.0; n1],
            dx2: vec![0.0; n2],
            y2: vec![0.0; m],
            scale: vec![0.0; n1 + n2],
            cap: (f64::NAN, 0),
            end: vec![0.0; n1 + n2 + QUADRATURE_STATES],
            norms: [0.0; COEFFICIENTS],
            scaled_signal: [0.0; COEFFICIENTS],
            x1_at: vec![0.0; n1],
            y1_at: vec![0.0; m],
            steps: 0,
            fallbacks: 0,
            signal_nonnegative: None,
        }
    }

    fn degree_for(&mut self, tol: f64) -> usize {
        if self.cap.0 != tol {
            self.cap = (tol, degree_for(tol));
        }
        self.cap.1
    }
}

/// One accepted step's polynomial for the states: ξᵢ(t0 + τ) = Σₖ cᵢₖ τᵏ.
#[derive(Debug, Clone, Copy)]
pub struct TaylorStep<'a> {
    /// Start of the step.
    pub t0: f64,
    /// Degree of the polynomial.
    pub degree: usize,
    x1: &'a [Series],
    x2: &'a [Series],
}

impl TaylorStep<'_> {
    /// The coefficients, state after state (x1 then x2), `degree + 1` each.
    pub fn coefficients(&self) -> Vec<f64> {
        let d = self.degree;
        self.x1
            .iter()
            .chain(self.x2)
            .flat_map(|c| c[..=d].iter().copied())
            .collect()
    }
}

/// The models, the signal and the held inputs of one piece.
pub struct TaylorLoop<'a, P, C> {
    /// The plant Σ1.
    pub plant: &'a P,
    /// The controller Σ2.
    pub controller: &'a C,
    /// The signal of the quadratures.
    pub metric: Metric,
    /// Whether the signal is known to be ≥ 0 (an energy bounded below by 0), so that
    /// |s| = s without a search for sign changes.
    pub signal_nonnegative: bool,
    /// ŷ1 held (the controller's input).
    pub y_hat: &'a [f64],
    /// ŷ2 held (the plant's input is −ŷ2), when the actuation is networked.
    pub y2_hat: Option<&'a [f64]>,
}

/// The dimensions (n1, n2, m) of a loop, each known at compile time ([`Fixed`]) or not
/// ([`super::dop853::Dynamic`]): with constants every per-component loop of an order is
/// straight-line code and every slice's length is known (the same reason as DOP853's).
///
/// [`Fixed`]: super::dop853::Fixed
#[derive(Debug, Clone, Copy)]
pub struct LoopDims<D1, D2, DM>(pub D1, pub D2, pub DM);

/// The sampling instants that fall inside a piece, for the Taylor steps of `exact`: a step
/// reads the plant's output there from its series instead of ending at every sample.
pub trait InnerSamples {
    /// The next sampling instant not yet taken.
    fn next(&self) -> Option<f64>;
    /// Takes the next sample, the plant's output there `y1`; returns the earliest arrival
    /// then in flight (a packet it sent may arrive within the piece: the held input
    /// changes there, and the piece ends there).
    fn take(&mut self, y1: &[f64]) -> Option<f64>;
    /// The earliest arrival in flight (where a piece that the Taylor steps left part-way
    /// must end: a sample they took may have sent a packet that arrives before the next
    /// sample).
    fn next_arrival(&self) -> Option<f64>;
}

/// Integrates y = [x1, x2, ISE, IAE, ITAE] from t0 towards t1 in Taylor steps of
/// tolerance `tol` (mixed absolute/relative per state: each coefficient is measured
/// against 1 + |ξᵢ(t)|), calling `observe` after every step with its end and polynomial.
/// With `samples`, the sampling instants on the way are taken from the series (grown to
/// the degree each needs), and an arrival they cause ends the piece. Returns the time
/// reached: t1, or that arrival.
///
/// Steps are taken one by one: on an error at `t`, y holds the state at `t` (every step
/// before it taken, observed and its samples taken), for the caller to go on from there
/// in other steps.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn taylor_piece<D1, D2, DM, P, C, O, S>(
    dims: LoopDims<D1, D2, DM>,
    lp: &TaylorLoop<'_, P, C>,
    t0: f64,
    mut t1: f64,
    y: &mut [f64],
    tol: f64,
    w: &mut TaylorWork,
    mut observe: O,
    mut samples: Option<&mut S>,
) -> Result<f64, OdeError>
where
    S: InnerSamples + ?Sized,
    D1: Dim,
    D2: Dim,
    DM: Dim,
    P: PortHamiltonian,
    C: PortHamiltonian,
    O: FnMut(f64, &[f64], &TaylorStep<'_>),
{
    let (n1, n2, m) = (dims.0.get(), dims.1.get(), dims.2.get());
    let nx = n1 + n2;
    let cap = w.degree_for(tol);
    let (x1, x2) = (&mut w.x1[..n1], &mut w.x2[..n2]);
    let (u1, u2) = (&mut w.u1[..m], &mut w.u2[..m]);
    let (dx1, dx2, y2) = (&mut w.dx1[..n1], &mut w.dx2[..n2], &mut w.y2[..m]);
    let (x1_at, y1_at) = (&mut w.x1_at[..n1], &mut w.y1_at[..m]);
    let scale = &mut w.scale[..nx];
    let norms = &mut w.norms;
    let y = &mut y[..nx + QUADRATURE_STATES];
    let end_state = &mut w.end[..nx + QUADRATURE_STATES];
    let y_hat = &lp.y_hat[..m];
    // The held inputs: constant series.
    for j in 0..m {
        u2[j][0] = y_hat[j];
        u2[j][1..=cap].fill(0.0);
        if let Some(held) = lp.y2_hat {
            u1[j][0] = -held[j];
            u1[j][1..=cap].fill(0.0);
        }
    }
    // Order k: ẋ's coefficient k (from x's coefficients 0..=k) into dx1, dx2, and the
    // signal's coefficient k — each model's energy only where the metric reads it.
    macro_rules! order {
        ($k:expr) => {{
            let k = $k;
            if lp.y2_hat.is_none() {
                lp.controller.taylor_output(k, x2, &mut w.own2, y2);
                for j in 0..m {
                    u1[j][k] = -y2[j];
                }
            }
            match lp.metric {
                Metric::H1 => {
                    let h1 = lp.plant.taylor_coefficient(k, x1, u1, &mut w.own1, dx1);
                    lp.controller.taylor_dynamics(k, x2, u2, &mut w.own2, dx2);
                    h1
                }
                Metric::H => {
                    let h1 = lp.plant.taylor_coefficient(k, x1, u1, &mut w.own1, dx1);
                    h1 + lp
                        .controller
                        .taylor_coefficient(k, x2, u2, &mut w.own2, dx2)
                }
                Metric::State(i) => {
                    lp.plant.taylor_dynamics(k, x1, u1, &mut w.own1, dx1);
                    lp.controller.taylor_dynamics(k, x2, u2, &mut w.own2, dx2);
                    x1[i][k]
                }
            }
        }};
    }
    let mut t = t0;
    let mut since_progress = 0;
    let mut short_of_a_branch_point = 0;
    while t < t1 {
        if since_progress == MAX_STEPS_PER_PIECE
            || short_of_a_branch_point == MAX_STEPS_SHORT_OF_A_BRANCH_POINT
        {
            return Err(OdeError::StepUnderflow { t });
        }
        since_progress += 1;
        for i in 0..n1 {
            x1[i][0] = y[i];
        }
        for i in 0..n2 {
            x2[i][0] = y[n1 + i];
        }
        let mut size = 0.0f64;
        for i in 0..nx {
            scale[i] = 1.0 / (1.0 + y[i].abs());
            size = size.max(y[i].abs());
        }
        // Below tol/θ the tolerance alone does not keep the series converging.
        let tiny = size * (CONVERGENCE - tol) < tol;
        // The degree reached: coefficients 0..=p of the states are known, 0..p of the
        // signal.
        let mut p = 0;
        // 0 while every coefficient is finite (c·0 is NaN for an infinite or NaN c).
        let mut nan_check = 0.0f64;
        // Grows the series one order.
        macro_rules! grow {
            () => {{
                w.signal[p] = order!(p);
                nan_check += w.signal[p] * 0.0;
                let inv = RECIPROCALS[p + 1];
                let mut norm = 0.0f64;
                // (A comparison, not f64::max: a NaN is caught by `nan_check`.)
                for i in 0..n1 {
                    let c = dx1[i] * inv;
                    x1[i][p + 1] = c;
                    nan_check += c * 0.0;
                    let v = c.abs() * scale[i];
                    norm = if v > norm { v } else { norm };
                }
                for i in 0..n2 {
                    let c = dx2[i] * inv;
                    x2[i][p + 1] = c;
                    nan_check += c * 0.0;
                    let v = c.abs() * scale[n1 + i];
                    norm = if v > norm { v } else { norm };
                }
                p += 1;
                norms[p] = norm;
            }};
        }
        // Grows the series until its last two terms at `h` are below the tolerance
        // (Jorba & Zou's estimate of the truncation error) or the cap is reached; whether
        // the series then holds at h.
        macro_rules! reach {
            ($h:expr) => {{
                let h: f64 = $h;
                // hᵖ⁻¹ and hᵖ for the degree p reached (products: `powi` with an exponent
                // known at run time is a call).
                let (mut h_below, mut h_pow) = (0.0, 1.0);
                for _ in 0..p {
                    (h_below, h_pow) = (h_pow, h_pow * h);
                }
                loop {
                    if p >= MIN_DEGREE
                        && norms[p - 1] * h_below <= tol
                        && norms[p] * h_pow <= tol
                        && (!tiny || converging_length(x1, x2, p, h) >= h)
                    {
                        break true;
                    }
                    if p == cap {
                        break false;
                    }
                    grow!();
                    h_below = h_pow;
                    h_pow *= h;
                }
            }};
        }
        // How far (≤ h) both models' series are their real functions (the argument of a
        // √ or log kept away from 0), from their own series of the degree reached.
        macro_rules! models_reach {
            ($h:expr) => {{
                let h: f64 = $h;
                let plant = lp.plant.taylor_reach(&w.own1, p - 1, h);
                plant.min(lp.controller.taylor_reach(&w.own2, p - 1, h))
            }};
        }
        // The step: up to the next sample (taken from the series, which may bring t1
        // closer), then the next, … up to t1, or as far as the series at the cap holds
        // (and the models' functions are theirs).
        // How far into the step a sample was read (0 before the first: samples inside a
        // step lie after its start).
        let mut read_to = 0.0f64;
        let mut short = false;
        let (end, h) = loop {
            let next = samples.as_ref().and_then(|s| s.next()).filter(|&s| s < t1);
            let target = next.unwrap_or(t1);
            if !reach!(target - t) {
                // min((tol/‖c_{p−1}‖)^(1/(p−1)), (tol/‖c_p‖)^(1/p)): the second, unless
                // the term before it is above tol there (one `powf` instead of two).
                let mut h = (tol / norms[p]).powf(RECIPROCALS[p]);
                if norms[p - 1] * (0..p - 1).fold(1.0, |acc, _| acc * h) > tol {
                    h = h.min((tol / norms[p - 1]).powf(RECIPROCALS[p - 1]));
                }
                if tiny {
                    h = h.min(converging_length(x1, x2, p, h));
                }
                let reach = models_reach!(h);
                short = reach < h;
                // Never short of a sample already read: the series met the tolerance
                // there at a lower degree, and more terms do not make it worse (nor
                // bring a branch point's argument, kept well inside its margin there,
                // to 0). (h < target − t: the series did not reach the target.)
                let h = reach.max(read_to);
                break (t + h, h);
            }
            let reach = models_reach!(target - t);
            if reach < target - t {
                short = true;
                let h = reach.max(read_to);
                break (t + h, h);
            }
            let (Some(at), Some(inner)) = (next, samples.as_deref_mut()) else {
                break (t1, t1 - t);
            };
            // A series that is not finite reads no sample (the caller's DOP853 steps take
            // it at its breakpoint).
            if nan_check != 0.0 {
                return Err(OdeError::StepUnderflow { t });
            }
            for i in 0..n1 {
                x1_at[i] = horner_even_odd(&x1[i][..=p], at - t);
            }
            lp.plant.output(x1_at, y1_at);
            read_to = at - t;
            if let Some(arrival) = inner.take(y1_at) {
                debug_assert!(arrival >= at, "an arrival at {arrival} before its sample");
                t1 = t1.min(arrival);
            }
        };
        if read_to > 0.0 {
            since_progress = 0;
        }
        short_of_a_branch_point = if short {
            short_of_a_branch_point + 1
        } else {
            0
        };
        let degree = p;
        // A piece may be round-off short (two breakpoints a few ulps apart); a step cut
        // that short means the series does not converge there.
        if end < t1 && h <= f64::EPSILON * t.abs().max(1.0) {
            return Err(OdeError::StepUnderflow { t });
        }
        // The signal to the states' degree (one order of the energy more): the
        // quadratures' integrand as exact as the states (with the signal one degree short,
        // the ISE of H drifts by ~1e-11 a step where the step is as long as the
        // tolerance allows).
        w.signal[degree] = match lp.metric {
            Metric::State(i) => x1[i][degree],
            _ => order!(degree),
        };
        // A coefficient that is not finite (a blow-up, a √ or log at 0): the caller takes
        // the rest of the piece in DOP853 steps from here.
        if nan_check != 0.0 || !w.signal[degree].is_finite() {
            return Err(OdeError::StepUnderflow { t });
        }
        for i in 0..n1 {
            end_state[i] = horner_even_odd(&x1[i][..=degree], h);
        }
        for i in 0..n2 {
            end_state[n1 + i] = horner_even_odd(&x2[i][..=degree], h);
        }
        end_state[nx..].copy_from_slice(&y[nx..]);
        add_quadratures(
            &w.signal[..=degree],
            t,
            h,
            lp.signal_nonnegative,
            &mut w.scaled_signal,
            &mut end_state[nx..],
        );
        // Finite coefficients may still overflow at h.
        if !end_state.iter().all(|v| v.is_finite()) {
            return Err(OdeError::StepUnderflow { t });
        }
        y.copy_from_slice(end_state);
        super::closed_loop::flush_subnormals(&mut y[..nx]);
        w.steps += 1;
        let step = TaylorStep {
            t0: t,
            degree,
            x1,
            x2,
        };
        t = end;
        observe(t, y, &step);
    }
    Ok(t)
}

/// The longest h ≤ `h` at which the series' last term (degree `p`) is within
/// [`CONVERGENCE`] of its largest: ‖c_p‖hᵖ ≤ θ maxⱼ ‖cⱼ‖hʲ (max-norms over the states).
fn converging_length(x1: &[Series], x2: &[Series], p: usize, h: f64) -> f64 {
    let norm = |j: usize| {
        x1.iter()
            .chain(x2)
            .fold(0.0f64, |acc, c| acc.max(c[j].abs()))
    };
    let last = norm(p);
    if last == 0.0 {
        return h;
    }
    let terms = (0..p).map(|j| (j, norm(j)));
    let fits = |len: f64| {
        let largest = terms
            .clone()
            .fold(0.0f64, |acc, (j, n)| acc.max(n * len.powi(j as i32)));
        last * len.powi(p as i32) <= CONVERGENCE * largest
    };
    if fits(h) {
        return h;
    }
    // Each term j alone: ‖c_p‖hᵖ = θ‖cⱼ‖hʲ at h = (θ‖cⱼ‖/‖c_p‖)^(1/(p − j)); the bound
    // holds up to the largest of these.
    terms
        .filter(|&(_, n)| n > 0.0)
        .map(|(j, n)| (CONVERGENCE * n / last).powf(1.0 / (p - j) as f64))
        .fold(0.0f64, f64::max)
        .min(h)
}

/// 1/(m + 1) for m < 2·[`COEFFICIENTS`]: the Hilbert matrix Hᵢⱼ = 1/(i + j + 1) is a
/// Hankel matrix (its entries depend on i + j only), so one row of it — shifted by i —
/// is every row: ∫₀¹ σ(u)² du = Σᵢⱼ σᵢσⱼ/(i + j + 1) for σ(u) = Σ σᵢuⁱ.
const HANKEL: [f64; 2 * COEFFICIENTS] = {
    let mut h = [0.0; 2 * COEFFICIENTS];
    let mut m = 0;
    while m < h.len() {
        h[m] = 1.0 / (m + 1) as f64;
        m += 1;
    }
    h
};

/// Adds ∫ S², ∫ |S| and ∫ (t + τ)|S| over τ ∈ [0, h] to `q`, for the signal's polynomial
/// S(τ) = Σ sₖ τᵏ.
#[inline]
fn add_quadratures(
    s: &[f64],
    t: f64,
    h: f64,
    nonnegative: bool,
    sigma: &mut Series,
    q: &mut [f64],
) {
    let d = s.len();
    // S on [0, h] as σ(u) = S(hu) on [0, 1]: σᵢ = sᵢhⁱ.
    assert!(
        d <= COEFFICIENTS,
        "a signal of degree {d} above {MAX_DEGREE}"
    );
    // With it, ∫₀ʰ S = h Σ σᵢ/(i + 1) and ∫₀ʰ τS = h² Σ σᵢ/(i + 2): sums without the
    // chain of Horner's rule (a multiplication and an addition per coefficient, one
    // after the other, at the step's end).
    let mut h_pow = 1.0;
    let (mut first, mut second) = (0.0, 0.0);
    for i in 0..d {
        let sigma_i = s[i] * h_pow;
        sigma[i] = sigma_i;
        first += sigma_i * RECIPROCALS[i + 1];
        second += sigma_i * RECIPROCALS[i + 2];
        h_pow *= h;
    }
    // ∫₀ʰ S² = h σᵀHσ (H the Hilbert matrix), the whole square of the polynomial (degree
    // 2d − 2), not the square's series cut at degree d − 1: the products sᵢsⱼ with
    // i + j ≥ d are known and, when s is near 0 at the step's start (an energy near its
    // minimum), far larger than the truncation error (2s₀s_d τᵈ). Measured on the
    // paper's run at tolerance 1e-10: the ISE off by 8.8e-11 with the cut square, by
    // 8.5e-12 with the whole one (DOP853: 5.6e-12; "off" against both at 1e-14).
    let square = hilbert_form(&sigma[..d]);
    q[0] += 2.0 * h * square;
    if nonnegative {
        let (first, second) = (h * first, h * h * second);
        q[1] += first;
        q[2] += t * first + second;
        return;
    }
    // ∫ₐᵇ S and ∫ₐᵇ τS between consecutive sign changes, each segment with the sign of
    // S inside it. The roots are those seen on SIGN_SAMPLES equal sub-intervals, a
    // sample where S is exactly 0 included (the sign is that of the last non-zero
    // sample): two roots within one sub-interval (|S| there below the truncation
    // error's order) are not split.
    let mut add = |a: f64, b: f64, sign: f64| {
        let (fa, sa) = moments(s, a);
        let (fb, sb) = moments(s, b);
        q[1] += sign * (fb - fa);
        q[2] += sign * (t * (fb - fa) + (sb - sa));
    };
    let sign_of = |v: f64| if v < 0.0 { -1.0 } else { 1.0 };
    let mut from = 0.0;
    // The last sample where S ≠ 0, and its sign.
    let mut last: Option<(f64, f64)> = None;
    for i in 0..=SIGN_SAMPLES {
        let tau = h * i as f64 / SIGN_SAMPLES as f64;
        let v = horner(s, tau);
        if v == 0.0 {
            continue;
        }
        match last {
            Some((at, sign)) if sign != sign_of(v) => {
                let root = bisect(s, at, tau);
                add(from, root, sign);
                from = root;
            }
            _ => {}
        }
        last = Some((tau, sign_of(v)));
    }
    add(from, h, last.map_or(1.0, |(_, sign)| sign));
}

/// ½σᵀHσ for the Hilbert matrix H, as Σᵢ σᵢ(½Hᵢᵢσᵢ + Σ_{j>i} Hᵢⱼσⱼ), each row summed from
/// the diagonal outwards. Two rows at a time: rows i and i + 1 read the same σⱼ, so a
/// pass over j makes two products per load of σⱼ and the row's set-up (the loop's
/// bounds, its remainder) is paid once per two rows (on the paper's run a fifth fewer
/// instructions in the quadratures). The same sums in the same order as row by row: the
/// same bits.
#[inline]
fn hilbert_form(sigma: &[f64]) -> f64 {
    let d = sigma.len();
    assert!(
        d <= COEFFICIENTS,
        "a signal of degree {d} above {MAX_DEGREE}"
    );
    let mut square = 0.0;
    let mut i = 0;
    while i + 1 < d {
        let (a, b) = (sigma[i], sigma[i + 1]);
        // Row i from its diagonal, row i + 1 from its own; then both over j ≥ i + 2,
        // where row i reads H[i + j] and row i + 1 the entry after it.
        let mut row_a = 0.5 * HANKEL[2 * i] * a + HANKEL[2 * i + 1] * b;
        let mut row_b = 0.5 * HANKEL[2 * i + 2] * b;
        let rest = &sigma[i + 2..];
        let n = rest.len();
        let (h_a, h_b) = (&HANKEL[2 * i + 2..][..n], &HANKEL[2 * i + 3..][..n]);
        for ((s_j, h_aj), h_bj) in rest.iter().zip(h_a).zip(h_b) {
            row_a += h_aj * s_j;
            row_b += h_bj * s_j;
        }
        square += a * row_a;
        square += b * row_b;
        i += 2;
    }
    if i < d {
        square += sigma[i] * (0.5 * HANKEL[2 * i] * sigma[i]);
    }
    square
}

/// (∫₀^τ S, ∫₀^τ σ S(σ) dσ) = (Σₖ sₖ τ^{k+1}/(k+1), Σₖ sₖ τ^{k+2}/(k+2)), in one pass.
#[inline]
fn moments(s: &[f64], tau: f64) -> (f64, f64) {
    let (mut first, mut second) = (0.0, 0.0);
    for (k, c) in s.iter().enumerate().rev() {
        first = first * tau + c * RECIPROCALS[k + 1];
        second = second * tau + c * RECIPROCALS[k + 2];
    }
    (first * tau, second * tau * tau)
}

/// The root of S in [a, b], where S changes sign, to round-off.
fn bisect(s: &[f64], mut a: f64, mut b: f64) -> f64 {
    let below = horner(s, a) < 0.0;
    for _ in 0..200 {
        let mid = 0.5 * (a + b);
        if mid <= a || mid >= b {
            break;
        }
        if (horner(s, mid) < 0.0) == below {
            a = mid;
        } else {
            b = mid;
        }
    }
    0.5 * (a + b)
}

#[cfg(test)]
mod tests {
    use super::super::dop853::{Dynamic, Fixed};
    use super::*;
    use crate::ph::{LinearPh, Pendulum};

    #[test]
    fn the_degree_grows_with_the_digits_asked_for() {
        assert_eq!(degree_for(1e-10), 16);
        assert!(degree_for(1e-14) > degree_for(1e-10));
        assert_eq!(degree_for(1e-2), 8);
        assert_eq!(degree_for(0.0), MAX_DEGREE);
    }

    /// ∫ S², ∫ |S|, ∫ (t + τ)|S| over [0, h] of a signal not known to be ≥ 0.
    fn quadratures(s: &[f64], t: f64, h: f64) -> [f64; 3] {
        let mut q = [0.0; 3];
        add_quadratures(s, t, h, false, &mut [0.0; COEFFICIENTS], &mut q);
        q
    }

    proptest::proptest! {
        /// ∫₀ʰ S² is the double sum of every product's integral (the whole square).
        #[test]
        fn the_integral_of_the_square_is_the_sum_over_every_pair(
            s in proptest::collection::vec(-2.0..2.0f64, 1..18),
            h in 0.01..1.5f64,
        ) {
            let q = quadratures(&s, 0.0, h);
            let (mut direct, mut size) = (0.0, 0.0);
            for (i, a) in s.iter().enumerate() {
                for (j, b) in s.iter().enumerate() {
                    let term = a * b * h.powi((i + j + 1) as i32) / (i + j + 1) as f64;
                    direct += term;
                    size += term.abs();
                }
            }
            proptest::prop_assert!((q[0] - direct).abs() <= 1e-13 * size, "{} vs {direct}", q[0]);
        }

        /// Two rows at a time is row by row: the same sums in the same order, bit for bit.
        #[test]
        fn the_hilbert_form_two_rows_at_a_time_is_the_form_row_by_row(
            sigma in proptest::collection::vec(-2.0..2.0f64, 0..=COEFFICIENTS),
        ) {
            let d = sigma.len();
            let mut row_by_row = 0.0;
            for i in 0..d {
                let mut acc = 0.5 * HANKEL[2 * i] * sigma[i];
                for j in i + 1..d {
                    acc += HANKEL[i + j] * sigma[j];
                }
                row_by_row += sigma[i] * acc;
            }
            proptest::prop_assert_eq!(hilbert_form(&sigma).to_bits(), row_by_row.to_bits());
        }

        /// A signal known to be ≥ 0 has its moments from the scaled coefficients' sums:
        /// Horner's rule at the step's end gives the same to round-off.
        #[test]
        fn the_moments_of_a_nonnegative_signal_are_those_of_horners_rule(
            s in proptest::collection::vec(-2.0..2.0f64, 1..18),
            t in 0.0..100.0f64,
            h in 0.01..1.5f64,
        ) {
            let mut q = [0.0; 3];
            add_quadratures(&s, t, h, true, &mut [0.0; COEFFICIENTS], &mut q);
            let (first, second) = moments(&s, h);
            let size: f64 = s.iter().enumerate().map(|(k, c)| c.abs() * h.powi(k as i32 + 1)).sum();
            proptest::prop_assert!((q[1] - first).abs() <= 1e-14 * size, "{} vs {first}", q[1]);
            let expected = t * first + second;
            proptest::prop_assert!(
                (q[2] - expected).abs() <= 1e-14 * size * (t + h),
                "{} vs {expected}",
                q[2]
            );
        }
    }

    #[test]
    fn a_sign_change_through_an_exact_zero_at_a_sample_is_split() {
        // S(τ) = τ − 1 over [0, 2]: S(1) = 0 is the 8th of 16 samples. ∫|S| = 1.
        let q = quadratures(&[-1.0, 1.0], 0.0, 2.0);
        assert!((q[1] - 1.0).abs() < 1e-14, "{q:?}");
        // And S starting at exactly 0: S(τ) = −τ + τ²... over [0, 2], root at 1:
        // ∫|S| = 1/6 + 5/6 = 1.
        let q = quadratures(&[0.0, -1.0, 1.0], 0.0, 2.0);
        assert!((q[1] - 1.0).abs() < 1e-14, "{q:?}");
    }

    #[test]
    fn the_absolute_integral_splits_at_the_sign_changes() {
        // S(τ) = τ − 1 over [0, 3]: ∫|S| = 1/2 + 2 = 2.5, ∫(t + τ)|S| at t = 1:
        // ∫₀¹ (1 + τ)(1 − τ) + ∫₁³ (1 + τ)(τ − 1) = 2/3 + 20/3 = 22/3; ∫S² = 3.
        let q = quadratures(&[-1.0, 1.0], 1.0, 3.0);
        assert!((q[1] - 2.5).abs() < 1e-14, "{q:?}");
        assert!((q[2] - 22.0 / 3.0).abs() < 1e-13, "{q:?}");
        // The whole square: ∫₀³ (τ − 1)² = 3.
        assert!((q[0] - 3.0).abs() < 1e-13, "{q:?}");
    }

    /// The pendulum with the spring-damper, u1 = −y2 and u2 = ŷ1 held: the Taylor piece
    /// against DOP853 at a far tighter tolerance.
    #[test]
    fn a_taylor_piece_of_the_paper_loop_agrees_with_a_tight_dop853() {
        let plant = Pendulum::new(0.5).unwrap();
        let controller = LinearPh::spring_damper(2.0, 0.7).unwrap();
        let y_hat = [0.3];
        let lp = TaylorLoop {
            plant: &plant,
            controller: &controller,
            metric: Metric::H1,
            signal_nonnegative: true,
            y_hat: &y_hat,
            y2_hat: None,
        };
        let mut y = vec![2.5, -0.4, 0.2, 0.0, 0.0, 0.0];
        let mut w = TaylorWork::new(2, 1, 1);
        let dims = LoopDims(Dynamic(2), Dynamic(1), Dynamic(1));
        taylor_piece(
            dims,
            &lp,
            1.0,
            1.7,
            &mut y,
            1e-10,
            &mut w,
            |_, _, _| {},
            None::<&mut NoSamples>,
        )
        .unwrap();
        // Dimensions known at compile time: the same operations, the same bits.
        let mut fixed = vec![2.5, -0.4, 0.2, 0.0, 0.0, 0.0];
        let dims = LoopDims(Fixed::<2>, Fixed::<1>, Fixed::<1>);
        taylor_piece(
            dims,
            &lp,
            1.0,
            1.7,
            &mut fixed,
            1e-10,
            &mut w,
            |_, _, _| {},
            None::<&mut NoSamples>,
        )
        .unwrap();
        assert_eq!(y, fixed);
        let mut f = |t: f64, z: &[f64], dz: &mut [f64]| {
            let u1 = [-controller.output_of(&z[2..3])];
            let h1 = plant.dynamics_and_energy(&z[..2], &u1, &mut dz[..2]);
            controller.dynamics(&z[2..3], &y_hat, &mut dz[2..3]);
            crate::metrics::quadrature_rates(t, h1, &mut dz[3..]);
        };
        let mut z = vec![2.5, -0.4, 0.2, 0.0, 0.0, 0.0];
        let mut dw = super::super::dop853::Dop853Work::new(6);
        super::super::dop853::dop853_piece(
            &mut f,
            1.0,
            1.7,
            &mut z,
            1e-14,
            false,
            &mut dw,
            |_, _, _| {},
        )
        .unwrap();
        for (a, b) in y.iter().zip(&z) {
            assert!((a - b).abs() < 1e-9 * (1.0 + b.abs()), "{y:?} vs {z:?}");
        }
        assert!(w.steps >= 1);
    }

    #[test]
    fn a_series_that_is_not_finite_is_an_error_for_the_caller_to_take_again() {
        let plant = Pendulum::new(0.5).unwrap();
        let controller = LinearPh::spring_damper(2.0, 0.7).unwrap();
        let lp = TaylorLoop {
            plant: &plant,
            controller: &controller,
            metric: Metric::H1,
            signal_nonnegative: true,
            y_hat: &[0.0],
            y2_hat: None,
        };
        let mut y = vec![f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0];
        let mut w = TaylorWork::new(2, 1, 1);
        let dims = LoopDims(Dynamic(2), Dynamic(1), Dynamic(1));
        let r = taylor_piece(
            dims,
            &lp,
            0.0,
            0.2,
            &mut y,
            1e-10,
            &mut w,
            |_, _, _| {},
            None::<&mut NoSamples>,
        );
        assert!(
            matches!(r, Err(OdeError::StepUnderflow { t }) if t == 0.0),
            "{r:?}"
        );
    }

    struct NoSamples;
    impl InnerSamples for NoSamples {
        fn next(&self) -> Option<f64> {
            None
        }
        fn take(&mut self, _: &[f64]) -> Option<f64> {
            None
        }
        fn next_arrival(&self) -> Option<f64> {
            None
        }
    }

    trait OutputOf {
        fn output_of(&self, x: &[f64]) -> f64;
    }
    impl OutputOf for LinearPh {
        fn output_of(&self, x: &[f64]) -> f64 {
            let mut y = [0.0];
            self.output(x, &mut y);
            y[0]
        }
    }
}
