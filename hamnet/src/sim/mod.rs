//! The deterministic in-process reference simulator.
//!
//! Two semantics of the same loop:
//! - `exact` / `dop853` / `rk4`: the paper's continuous time. The coupled ODE is
//!   integrated piecewise, so that the held input is constant on each piece: `dop853` and
//!   `rk4` end a piece at every sampling instant ℓh and every arrival t_k + τ_k; `exact`
//!   sums the loop's Taylor series at tolerance 1e-10 and ends its pieces at arrivals only
//!   — a sample inside a step reads y1 from the step's series, which grows to the degree
//!   that sample (and then the arrival it causes) needs ([`taylor`]); it takes the
//!   Dormand–Prince 8(5,3) steps of DOP853 where a series does not converge (or keeps
//!   stopping short of the zero of a √ or log argument, a kink it may not cross). `rk4`
//!   uses classical RK4 with step ≤ h/100 (what ERRATA shows reproduces the tolerance-1e-10
//!   event sequences): independent methods that must agree.
//! - `grid`: the co-simulation semantics of the distributed emulator. Plant and controller
//!   each take fixed RK4 steps of dt holding the other's output from the step start;
//!   samples at multiples of h; an arrival takes effect at the first grid time ≥ it.

mod closed_loop;
pub mod dop853;
mod multi;
pub mod ode;
mod piece;
pub mod taylor;
mod trace;

pub use crate::link::arrival_tick;
pub use closed_loop::{ClosedLoop, ControllerStepper, PlantStepper};
pub use multi::{simulate_multi, simulate_multi_into, LoopResult, MultiSimResult};
pub use trace::{Column, NoRows, PacketRecord, Plotted, RowSink, SignalKind, Trace, TraceLayout};

use crate::delay::DelayGenerator;
use crate::link::{Channel, Fate, LinkStats, NetworkLink, Timing};
use crate::loss::LossGenerator;
use crate::metrics::Metrics;
use crate::ph::PortHamiltonian;
use crate::roles::RoleError;
use crate::scenario::{Scenario, ScenarioError};
use crate::trigger::Trigger;
use dop853::Dop853Work;
use ode::OdeWork;
use piece::{Piece, PieceMethod};
use serde::{Deserialize, Serialize};
use taylor::InnerSamples;

/// The semantics of a run and how its ODE is integrated (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Integrator {
    /// Piecewise and adaptive, tolerance 1e-10: Taylor series (every model gives its
    /// own) from arrival to arrival, the samples on the way read from them; Dormand–Prince
    /// 8(5,3) (DOP853) steps where a series does not converge or keeps stopping short of
    /// a √/log argument's zero.
    #[default]
    Exact,
    /// Pieces from breakpoint to breakpoint (every sample and arrival), in DOP853 steps
    /// (a second opinion on `exact`).
    Dop853,
    /// Piecewise RK4 with step ≤ h/100 on the same breakpoints as `dop853`.
    Rk4,
    /// Fixed-step co-simulation on the dt grid (the distributed emulator's semantics).
    Grid,
}

impl Integrator {
    /// The name the CLI, scenarios and [`Metrics::integrator`] use ("exact", "dop853",
    /// "rk4", "grid").
    pub fn name(self) -> &'static str {
        match self {
            Integrator::Exact => "exact",
            Integrator::Dop853 => "dop853",
            Integrator::Rk4 => "rk4",
            Integrator::Grid => "grid",
        }
    }
}

impl std::str::FromStr for Integrator {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "exact" => Ok(Self::Exact),
            "dop853" => Ok(Self::Dop853),
            "rk4" => Ok(Self::Rk4),
            "grid" => Ok(Self::Grid),
            _ => Err(format!(
                "unknown integrator `{s}` (exact, dop853, rk4 or grid)"
            )),
        }
    }
}

/// How to run a scenario: semantics, whether to trace, and integrator settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimOptions {
    /// The semantics and integrator.
    pub integrator: Integrator,
    /// Record the time series.
    pub trace: bool,
    /// RK4 steps per sampling period for `rk4` (the step is ≤ h / this).
    pub rk4_steps_per_period: u32,
    /// Tolerance of `exact` (mixed absolute/relative, per step).
    pub tolerance: f64,
}

impl Default for SimOptions {
    fn default() -> Self {
        Self {
            integrator: Integrator::Exact,
            trace: false,
            rk4_steps_per_period: 100,
            tolerance: 1e-10,
        }
    }
}

impl SimOptions {
    /// The default options with `integrator`.
    pub fn with(integrator: Integrator) -> Self {
        Self {
            integrator,
            ..Self::default()
        }
    }
}

/// Everything a run produces.
#[derive(Debug, Clone, PartialEq)]
pub struct SimResult {
    /// Performance indices, packet counters and final state.
    pub metrics: Metrics,
    /// The packet log: every transmitted packet and what became of it.
    pub packets: Vec<PacketRecord>,
    /// The actuation channel's packet log (empty when the actuation is direct).
    pub actuation_packets: Vec<PacketRecord>,
    /// The time series on the dt grid, when [`SimOptions::trace`] asked for it.
    pub trace: Option<Trace>,
    /// How the pieces were integrated (`exact`, `dop853`; zeros for `rk4` and `grid`).
    pub steps: StepCounts,
}

/// The steps of a piecewise run, by method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StepCounts {
    /// Accepted Taylor steps.
    pub taylor: u64,
    /// Pieces whose Taylor series did not converge (not finite, too many steps, or steps
    /// that kept stopping short of a √/log argument's zero), their rest taken in DOP853
    /// steps.
    pub taylor_fallbacks: u64,
    /// Accepted DOP853 steps.
    pub dop853: u64,
}

/// Why a run failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// The scenario does not validate.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// A state became NaN or infinite: the loop diverged.
    #[error("non-finite value (the loop diverged): {what}")]
    NonFinite {
        /// Which value, and at what time.
        what: String,
    },
    /// A role of the in-process grid run failed (a protocol violation; its
    /// non-finite values become [`SimError::NonFinite`]).
    #[error(transparent)]
    Role(RoleError),
    /// The caller's row sink cancelled the run.
    #[error("the simulation was cancelled")]
    Cancelled,
    /// The adaptive integrator of `exact` failed.
    #[error(transparent)]
    Ode(#[from] dop853::OdeError),
}

/// Runs the scenario with the chosen semantics.
pub fn simulate(s: &Scenario, opts: SimOptions) -> Result<SimResult, SimError> {
    let (plant, controller) = s.validated_models()?;
    match opts.integrator {
        Integrator::Grid => run_grid(s, opts),
        _ => run_piecewise(s, opts, ClosedLoop::from_models(s, plant, controller)?),
    }
}

/// The link of a scenario (trigger + delay + delay line): the network's behaviour.
pub fn link_for(s: &Scenario, timing: Timing) -> NetworkLink {
    NetworkLink::new(
        Trigger::with_rule(s.trigger.sigma, s.omega(), s.trigger_rule()),
        Channel {
            delays: DelayGenerator::new(s.delay_model(), s.network.seed),
            losses: LossGenerator::new(s.loss_model(), s.network.seed),
            first_packet_undelayed: s.network.first_packet_undelayed,
            drop_stale: s.network.drop_stale,
            ack: s.network.ack,
        },
        timing,
    )
}

/// The actuation channel's link (controller → plant), when the scenario networks it: its
/// own trigger, and delays and losses from their own streams of `network.seed`.
pub fn actuation_link_for(s: &Scenario, timing: Timing) -> Option<NetworkLink> {
    let a = s.actuation.as_ref()?;
    let (delay, loss, rule) = s.actuation_models()?;
    let omega = s.actuation_omega()?;
    Some(NetworkLink::new(
        Trigger::with_rule(a.sigma, omega, rule),
        Channel {
            delays: DelayGenerator::on_stream(
                delay,
                s.network.seed,
                crate::loss::ACTUATION_DELAY_STREAM,
            ),
            losses: LossGenerator::on_stream(
                loss,
                s.network.seed,
                crate::loss::ACTUATION_LOSS_STREAM,
            ),
            first_packet_undelayed: a.first_packet_undelayed,
            drop_stale: a.drop_stale,
            ack: a.ack,
        },
        timing,
    ))
}

/// Index of the last sampling instant in [0, T] and the time of sample ℓ (the one that
/// falls on T within rounding is put exactly on T).
pub fn sample_schedule(s: &Scenario) -> (u64, impl Fn(u64) -> f64) {
    (
        s.last_sample(),
        schedule_at(s.trigger.h, s.experiment.duration),
    )
}

/// The time of sample ℓ of a channel sampled every `h` up to `t_end` (a sample that
/// falls on T within rounding is put exactly on T).
fn schedule_at(h: f64, t_end: f64) -> impl Fn(u64) -> f64 {
    move |l: u64| {
        let t = l as f64 * h;
        if (t - t_end).abs() <= 1e-9 * t_end {
            t_end
        } else {
            t
        }
    }
}

pub(crate) fn metrics_from(
    s: &Scenario,
    integrator: Integrator,
    indices: [f64; 3],
    st: LinkStats,
    actuation: Option<LinkStats>,
    final_state: Vec<f64>,
    final_h1: f64,
) -> Metrics {
    let t = s.experiment.duration;
    Metrics {
        metric: s.experiment.metric.clone(),
        integrator: integrator.name().into(),
        duration: t,
        ise: indices[0],
        iae: indices[1],
        itae: indices[2],
        transmissions: st.transmissions,
        inter_event_time: t / st.transmissions.max(1) as f64,
        samples: st.samples,
        delivered: st.delivered,
        dropped: st.dropped_stale,
        lost: st.lost,
        longest_loss_burst: st.longest_loss_burst,
        actuation,
        final_state,
        final_h1,
    }
}

fn run_piecewise(
    s: &Scenario,
    opts: SimOptions,
    mut cl: ClosedLoop,
) -> Result<SimResult, SimError> {
    let (n1, n2, m) = (cl.n1, cl.n2, cl.m);
    let nx = n1 + n2;
    let mut y = vec![0.0; cl.dim()];
    y[..nx].copy_from_slice(&s.experiment.x0);
    let mut y_hat = vec![0.0; m];
    let mut y1 = vec![0.0; m];
    let mut link = link_for(s, Timing::Continuous);
    // The actuation channel: y2 sampled every h2 (its own schedule), ŷ2 held by the plant.
    let mut act = actuation_link_for(s, Timing::Continuous);
    let act_schedule = s.actuation.as_ref().map(|a| {
        (
            s.last_actuation_sample().unwrap_or(0),
            schedule_at(a.h, s.experiment.duration),
        )
    });
    let mut next_act = 0u64;
    // Until its first actuation packet arrives the plant holds y2(0), as in the grid.
    let mut y2_hat: Option<Vec<f64>> = act.as_ref().map(|_| {
        let mut y20 = vec![0.0; m];
        cl.controller.output(&s.experiment.x0[n1..nx], &mut y20);
        y20
    });
    let mut act_packets: Vec<PacketRecord> = Vec::new();
    let (last_sample, sample_time) = sample_schedule(s);
    let t_end = s.experiment.duration;
    let method = match opts.integrator {
        Integrator::Exact => PieceMethod::Exact {
            tolerance: opts.tolerance,
        },
        Integrator::Dop853 => PieceMethod::Dop853 {
            tolerance: opts.tolerance,
        },
        _ => PieceMethod::Rk4 {
            max_step: s.trigger.h / f64::from(opts.rk4_steps_per_period.max(1)),
        },
    };
    // RK4's buffers for RK4 only.
    let mut work = OdeWork::new(if matches!(method, PieceMethod::Rk4 { .. }) {
        cl.dim()
    } else {
        0
    });
    // A traced run also builds the interpolant of every step, for the rows between them.
    let mut dop = if opts.trace {
        Dop853Work::with_dense_output(cl.dim())
    } else {
        // Sized at the first piece that steps with DOP853 (`Dop853Work::fit`).
        Dop853Work::new(0)
    };
    let mut taylor = taylor::TaylorWork::new(n1, n2, m);
    let mut dense: Vec<piece::Interpolant> = Vec::new();
    // Whether an input the ODE depends on (ŷ1, ŷ2) was applied at the current breakpoint.
    let mut rhs_changed = true;
    // Room for a transmission at every sample of a short run (growing it copies every
    // record so far, several times over a run of a few hundred packets).
    let mut packets: Vec<PacketRecord> =
        Vec::with_capacity((s.last_sample() + 1).min(4096) as usize);
    // The layout is built for a traced run only (its column names are most of a short
    // run's set-up), and travels with the trace.
    let mut traced = opts.trace.then(|| {
        let layout = TraceLayout::new(&cl.plant, &cl.controller);
        let trace = Trace {
            columns: layout.merged(),
            rows: Vec::new(),
        };
        (layout, trace)
    });
    let mut row = Vec::new();
    let mut y2 = vec![0.0; m];
    // `exact`'s Taylor steps span sampling instants (a sample reads y1 from the step's
    // polynomial): the pieces end at arrivals only, where the held input changes. With a
    // networked actuation the controller's samples stay breakpoints.
    let steps_span_samples = matches!(method, PieceMethod::Exact { .. })
        && cl.plant.has_taylor_form()
        && cl.controller.has_taylor_form()
        && act.is_none();

    // Trace rows on the dt grid, the last one at T.
    let out_ticks = s.ticks();
    let mut next_out = 0u64;
    let mut t = 0.0;
    let mut next_sample = 0u64;
    // The sensor over the link, at a breakpoint and inside a piece alike.
    macro_rules! sensor {
        () => {
            Sampler::new(
                &mut link,
                &mut packets,
                &mut next_sample,
                last_sample,
                &sample_time,
            )
        };
    }
    loop {
        {
            // A sample at this breakpoint (the ones inside a piece are the piece's).
            let mut sensor = sensor!();
            if sensor.next().is_some_and(|at| at <= t) {
                cl.plant.output(&y[..n1], &mut y1);
                sensor.take(&y1);
            }
        }
        if let (Some(a), Some((last, at))) = (act.as_mut(), act_schedule.as_ref()) {
            if next_act <= *last && at(next_act) <= t {
                cl.controller.output(&y[n1..nx], &mut y2);
                if let Some(p) = a.on_sample(next_act, 0, t, &y2) {
                    act_packets.push(PacketRecord::from(p));
                }
                next_act += 1;
            }
            let held = y2_hat.as_mut().expect("held with the channel");
            a.release_through_time(t, |p, fate| {
                if fate == Fate::Applied {
                    held.copy_from_slice(&p.y);
                    rhs_changed = true;
                    act_packets[p.seq as usize].t_applied = Some(t);
                }
                Ok::<_, SimError>(())
            })?;
        }
        link.release_through_time(t, |p, fate| {
            if fate == Fate::Applied {
                y_hat.copy_from_slice(&p.y);
                rhs_changed = true;
                packets[p.seq as usize].t_applied = Some(t);
            }
            Ok::<_, SimError>(())
        })?;
        if y.iter().any(|v| !v.is_finite()) {
            return Err(SimError::NonFinite {
                what: format!("state {:?} at t = {t}", &y[..nx]),
            });
        }
        if t >= t_end {
            if let Some((layout, tr)) = traced.as_mut() {
                match &y2_hat {
                    Some(held) => y2.copy_from_slice(held),
                    None => cl.controller.output(&y[n1..nx], &mut y2),
                }
                let u1: Vec<f64> = y2.iter().map(|v| -v).collect();
                layout.merged_row(
                    &mut row,
                    t,
                    &y[..n1],
                    &y[n1..nx],
                    &u1,
                    &y_hat,
                    cl.plant.hamiltonian(&y[..n1]),
                );
                tr.rows.push(row.clone());
            }
            break;
        }
        let mut t_next = t_end;
        if next_sample <= last_sample && !steps_span_samples {
            t_next = t_next.min(sample_time(next_sample));
        }
        if let Some(p) = link.next_in_flight() {
            t_next = t_next.min(p.t_arrival);
        }
        if let (Some(a), Some((last, at))) = (act.as_ref(), act_schedule.as_ref()) {
            if next_act <= *last {
                t_next = t_next.min(at(next_act));
            }
            if let Some(p) = a.next_in_flight() {
                t_next = t_next.min(p.t_arrival);
            }
        }
        if t_next > t {
            let record_steps = traced.is_some();
            let mut steps: Vec<(f64, Vec<f64>)> = Vec::new();
            if record_steps {
                steps.push((t, y.clone()));
            }
            dense.clear();
            let mut sensor = sensor!();
            let reached = cl.visit(Piece {
                t0: t,
                t1: t_next,
                y: &mut y,
                y_hat: &y_hat,
                y2_hat: y2_hat.as_deref(),
                method,
                same_rhs: !rhs_changed,
                dop: &mut dop,
                taylor: &mut taylor,
                rk4: &mut work,
                steps: record_steps.then_some(&mut steps),
                dense: record_steps.then_some(&mut dense),
                samples: steps_span_samples.then_some(&mut sensor as &mut dyn InnerSamples),
            })?;
            rhs_changed = false;
            closed_loop::flush_subnormals(&mut y[..nx]);
            if let Some((layout, tr)) = traced.as_mut() {
                // Rows on the dt grid inside [t, reached): from each step's Taylor
                // polynomial or DOP853's 7th-order interpolant, or by cubic Hermite interpolation between
                // RK4's short steps (4th-order accurate; the metrics come from the
                // quadrature states, not from these rows).
                let mut fa = vec![0.0; y.len()];
                let mut fb = vec![0.0; y.len()];
                let mut y_at = vec![0.0; y.len()];
                let mut xi = vec![0.0; nx];
                let mut seg = 0;
                // The segment whose end-point derivatives are in fa, fb.
                let mut evaluated = None;
                while next_out <= out_ticks {
                    let to = next_out as f64 * s.experiment.dt;
                    if to >= reached {
                        break;
                    }
                    while seg + 2 < steps.len() && steps[seg + 1].0 <= to {
                        seg += 1;
                    }
                    if let Some(step) = dense.get(seg) {
                        step.states_at(to, &mut y_at, &mut xi);
                    } else {
                        let (ta, ya) = (&steps[seg].0, &steps[seg].1);
                        let (tb, yb) = (&steps[seg + 1].0, &steps[seg + 1].1);
                        if evaluated != Some(seg) {
                            cl.rhs(*ta, ya, &y_hat, y2_hat.as_deref(), &mut fa);
                            cl.rhs(*tb, yb, &y_hat, y2_hat.as_deref(), &mut fb);
                            evaluated = Some(seg);
                        }
                        let hh = tb - ta;
                        let u = (to - ta) / hh;
                        let (h00, h10, h01, h11) = (
                            2.0 * u * u * u - 3.0 * u * u + 1.0,
                            u * u * u - 2.0 * u * u + u,
                            -2.0 * u * u * u + 3.0 * u * u,
                            u * u * u - u * u,
                        );
                        for i in 0..nx {
                            xi[i] = h00 * ya[i] + h10 * hh * fa[i] + h01 * yb[i] + h11 * hh * fb[i];
                        }
                    }
                    match &y2_hat {
                        Some(held) => y2.copy_from_slice(held),
                        None => cl.controller.output(&xi[n1..], &mut y2),
                    }
                    let u1: Vec<f64> = y2.iter().map(|v| -v).collect();
                    layout.merged_row(
                        &mut row,
                        to,
                        &xi[..n1],
                        &xi[n1..],
                        &u1,
                        &y_hat,
                        cl.plant.hamiltonian(&xi[..n1]),
                    );
                    tr.rows.push(row.clone());
                    next_out += 1;
                }
            }
            t = reached;
        } else {
            t = t_next;
        }
    }
    let final_h1 = cl.plant.hamiltonian(&y[..n1]);
    let metrics = metrics_from(
        s,
        opts.integrator,
        [y[nx], y[nx + 1], y[nx + 2]],
        link.stats(),
        act.as_ref().map(NetworkLink::stats),
        y[..nx].to_vec(),
        final_h1,
    );
    Ok(SimResult {
        metrics,
        packets,
        actuation_packets: act_packets,
        trace: traced.map(|(_, trace)| trace),
        steps: StepCounts {
            taylor: taylor.steps,
            taylor_fallbacks: taylor.fallbacks,
            dop853: dop.steps,
        },
    })
}

/// The sensor's sampling instants: taken at a breakpoint by the run loop, inside a piece
/// by its Taylor steps ([`InnerSamples`]).
struct Sampler<'a, F> {
    link: &'a mut NetworkLink,
    packets: &'a mut Vec<PacketRecord>,
    next: &'a mut u64,
    last: u64,
    time: &'a F,
    /// The time of sample `next` (none after the last): asked for at every step of a
    /// piece, computed once per sample.
    at: Option<f64>,
}

impl<'a, F: Fn(u64) -> f64> Sampler<'a, F> {
    fn new(
        link: &'a mut NetworkLink,
        packets: &'a mut Vec<PacketRecord>,
        next: &'a mut u64,
        last: u64,
        time: &'a F,
    ) -> Self {
        let mut sampler = Self {
            link,
            packets,
            next,
            last,
            time,
            at: None,
        };
        sampler.at = sampler.time_of_next();
        sampler
    }

    fn time_of_next(&self) -> Option<f64> {
        (*self.next <= self.last).then(|| (self.time)(*self.next))
    }
}

impl<F: Fn(u64) -> f64> InnerSamples for Sampler<'_, F> {
    fn next(&self) -> Option<f64> {
        self.at
    }
    fn take(&mut self, y1: &[f64]) -> Option<f64> {
        let t = self.at.expect("a sample is taken only while one is left");
        // The continuous-time link has no grid: its apply ticks are all 0.
        if let Some(p) = self.link.on_sample(*self.next, 0, t, y1) {
            self.packets.push(PacketRecord::from(p));
        }
        *self.next += 1;
        self.at = self.time_of_next();
        self.next_arrival()
    }
    fn next_arrival(&self) -> Option<f64> {
        self.link.next_in_flight().map(|p| p.t_arrival)
    }
}

/// The grid semantics: the three roles stepped together in process
/// ([`crate::roles::run_in_process`]), exactly as the processes of a lock-step run.
fn run_grid(s: &Scenario, opts: SimOptions) -> Result<SimResult, SimError> {
    let mut trace = Trace::default();
    let mut result = if opts.trace {
        run_grid_into(s, &mut trace)?
    } else {
        run_grid_into(s, &mut NoRows)?
    };
    if opts.trace {
        trace.columns = TraceLayout::new(&s.build_plant()?, &s.build_controller()?).merged();
        result.trace = Some(trace);
    }
    Ok(result)
}

/// The grid semantics with the rows streamed into `sink` as they are made (the result
/// has no trace): the reference of a launch of any length, in bounded memory.
pub fn run_grid_into(s: &Scenario, sink: &mut dyn RowSink) -> Result<SimResult, SimError> {
    s.validate()?;
    let run = crate::roles::run_in_process(s, sink).map_err(|e| match e {
        RoleError::NonFinite(what) => SimError::NonFinite { what },
        RoleError::Cancelled => SimError::Cancelled,
        RoleError::Scenario(e) => SimError::Scenario(e),
        e => SimError::Role(e),
    })?;
    let mut final_state = run.plant.x1().to_vec();
    final_state.extend_from_slice(run.controller.x2());
    let metrics = metrics_from(
        s,
        Integrator::Grid,
        run.plant.indices(),
        run.network.link().stats(),
        run.network.actuation_link().map(NetworkLink::stats),
        final_state,
        run.plant.energy(),
    );
    Ok(SimResult {
        metrics,
        packets: run.packets,
        actuation_packets: run.actuation_packets,
        trace: None,
        steps: StepCounts::default(),
    })
}

#[cfg(test)]
mod tests;
