//! The controller process: integrates Σ2 with step dt, u2 = the last delivered ŷ1 (zero-
//! order hold), publishes y2 (and its energy H2, for the plant's metric) every step.
//!
//! Lock-step: the network promises a horizon ("every delivery before tick X is known"),
//! so the controller runs ahead to X and sends its outputs in batches: one message round
//! per sampling period, not per tick. Realtime: a periodic loop that applies whatever
//! the network has delivered by each deadline.

use hamnet::ph::PortHamiltonian;
use hamnet::sim::ControllerStepper;
use std::time::Instant;
use transport::clock::{minimise_timer_slack, monotonic_ns, RealClock};
use transport::error::ipc;
use transport::payloads::{net_kind, pack_port, NetMsg, OutputBatch, BATCH};
use transport::stats::{CycleStats, Percentiles};
use transport::summary::{ControllerFigures, CsvWriter, ProcessSummary};
use transport::{Mode, ProcessArgs, Role, RunError, Session};

/// Runs the controller of a run to its end; writes `controller.csv` and `controller.json`.
pub fn run(args: &ProcessArgs) -> Result<ProcessSummary, RunError> {
    transport::run_role(Role::Controller, args, run_in)
}

fn run_in(
    session: &mut Session,
    s: &hamnet::Scenario,
    out: &std::path::Path,
    summary: &mut ProcessSummary,
) -> Result<(), RunError> {
    let controller = s.build_controller()?;
    let n1 = s.build_plant()?.state_dim();
    let (n2, m) = (controller.state_dim(), controller.port_dim());
    let mut stepper = ControllerStepper::new(controller, &s.experiment.x0[n1..]);

    let outputs = session.pubsub::<OutputBatch>(&session.names.outputs(), 256)?;
    let publisher = outputs
        .publisher_builder()
        .max_loaned_samples(4)
        .create()
        .map_err(ipc("output publisher"))?;
    let net = session.pubsub::<NetMsg>(&session.names.net(), 1024)?;
    let subscriber = net
        .subscriber_builder()
        .create()
        .map_err(ipc("network subscriber"))?;

    let mut header = vec!["tick".to_string(), "t".to_string()];
    if n2 == 1 {
        header.push("x2".into());
    } else {
        header.extend((0..n2).map(|i| format!("x2_{i}")));
    }
    if m == 1 {
        header.push("u2".into());
    } else {
        header.extend((0..m).map(|i| format!("u2_{i}")));
    }
    let mut csv = CsvWriter::create(&out.join("controller.csv"), &header)?;

    session.barrier()?;
    let mode = session.spec.mode;
    let clock = RealClock::new(
        session.origin_ns,
        session.spec.speed,
        (s.experiment.dt / session.spec.speed * 1e9) as u64,
    );
    if mode == Mode::Realtime {
        minimise_timer_slack();
    }
    let dt = s.experiment.dt;
    let ticks = (s.experiment.duration / dt).round() as u64;
    let sps = s.steps_per_sample();
    let period_ns = (dt / session.spec.speed * 1e9) as u64;
    let mut y_hat = vec![0.0; m];
    let mut y2 = vec![0.0; m];
    let mut horizon: u64 = 0;
    // Lock-step deliveries not yet applied, in (apply tick, seq) order as sent.
    let mut pending: std::collections::VecDeque<NetMsg> = std::collections::VecDeque::new();
    let mut batch = OutputBatch::empty(0, m);
    let mut timing = CycleStats::default();
    let mut jitter: Vec<i64> = Vec::new();
    let mut ipc_latency: Vec<i64> = Vec::new();
    let mut excess: Vec<i64> = Vec::new();
    let mut row = Vec::with_capacity(header.len());
    let mut last_seq: Option<u64> = None;
    // The first heartbeat comes with the first sample, after the realtime origin.
    let mut heard_from_network = Instant::now();
    let mut heard_any = false;
    let first_sample_grace = std::time::Duration::from_millis(300);

    let flush = |batch: &mut OutputBatch, session: &Session| -> Result<(), RunError> {
        if batch.count > 0 {
            batch.sent_ns = monotonic_ns();
            publisher
                .send_copy(*batch)
                .map_err(ipc("cannot publish outputs"))?;
            // Lock-step: the plant waits for this batch. Realtime: it polls every tick,
            // and a wake-up per tick would only cost both processes a syscall.
            if session.spec.mode == Mode::Lockstep {
                session.notify(Role::Plant)?;
            }
            *batch = OutputBatch::empty(batch.first_tick + batch.count as u64, batch.m as usize);
        }
        Ok(())
    };

    for k in 0..=ticks {
        let t = k as f64 * dt;
        if mode == Mode::Realtime {
            // Periodic loop on absolute deadlines; apply what was delivered by now.
            let deadline = clock.deadline_ns(t);
            let woke = clock.sleep_until(deadline);
            jitter.push(timing.record(k, woke as i64 - deadline as i64, period_ns));
            session.check()?;
            let now = monotonic_ns();
            while let Some(msg) = subscriber.receive().map_err(ipc("network"))? {
                heard_from_network = Instant::now();
                heard_any = true;
                if msg.kind != net_kind::DELIVERY || last_seq.is_some_and(|l| msg.seq <= l) {
                    continue;
                }
                last_seq = Some(msg.seq);
                ipc_latency.push(now as i64 - msg.sent_ns as i64);
                excess.push(now as i64 - clock.deadline_ns(msg.t_arrival) as i64);
                apply(&msg, &mut y_hat, m, t)?;
            }
            // The network sends at least a heartbeat per sample (the first one with the
            // first sample, after the realtime origin: hence the grace before it).
            let limit = session.spec.stall_timeout
                + if !heard_any {
                    first_sample_grace
                } else {
                    std::time::Duration::ZERO
                };
            if !session.finished(Role::Network) && heard_from_network.elapsed() > limit {
                return Err(RunError::PeerHung {
                    role: Role::Network,
                    waited_s: heard_from_network.elapsed().as_secs_f64(),
                });
            }
        }
        // y2(k) and H2(k) depend on x2(k) only: publish before waiting for deliveries.
        stepper.output(&mut y2);
        if batch.count == 0 {
            batch.first_tick = k;
        }
        let i = batch.count as usize;
        batch.y2[i] = pack_port(&y2);
        batch.h2[i] = stepper.energy();
        batch.count += 1;
        match mode {
            Mode::Realtime => flush(&mut batch, session)?,
            Mode::Lockstep => {
                if batch.count as usize == BATCH || k >= horizon || k == ticks {
                    flush(&mut batch, session)?;
                }
                let since = Instant::now();
                while k >= horizon {
                    while let Some(msg) = subscriber.receive().map_err(ipc("network"))? {
                        match msg.kind {
                            net_kind::DELIVERY => pending.push_back(*msg),
                            net_kind::HORIZON => horizon = horizon.max(msg.horizon_tick),
                            other => {
                                return Err(RunError::Ipc(format!(
                                    "unknown network message kind {other}"
                                )))
                            }
                        }
                    }
                    if k >= horizon {
                        session.wait(Role::Network, since)?;
                    }
                }
                while pending.front().is_some_and(|p| p.apply_tick <= k) {
                    let p = pending.pop_front().expect("front exists");
                    apply(&p, &mut y_hat, m, t)?;
                }
            }
        }
        row.clear();
        row.push(k as f64);
        row.push(t);
        row.extend_from_slice(stepper.x2());
        row.extend_from_slice(&y_hat);
        csv.row(&row)?;
        summary.ticks = k;
        if k == ticks {
            break;
        }
        if k % sps == 0 {
            csv.flush()?;
        }
        stepper.step(t, &y_hat, dt);
        if stepper.x2().iter().any(|v| !v.is_finite()) {
            return Err(RunError::NonFinite(format!(
                "controller state {:?} at t = {}",
                stepper.x2(),
                t + dt
            )));
        }
    }
    csv.close()?;
    summary.controller = Some(ControllerFigures {
        final_x2: stepper.x2().to_vec(),
        ipc_delivery_latency: Percentiles::of_ns(&ipc_latency),
        sample_to_controller_excess: Percentiles::of_ns(&excess),
    });
    if mode == Mode::Realtime {
        timing.jitter = Percentiles::of_ns(&jitter);
        summary.timing = Some(timing);
    }
    Ok(())
}

fn apply(p: &NetMsg, y_hat: &mut [f64], m: usize, t: f64) -> Result<(), RunError> {
    if p.y[..m].iter().any(|v| !v.is_finite()) {
        return Err(RunError::NonFinite(format!(
            "delivered sample {:?} at t = {t}",
            &p.y[..m]
        )));
    }
    y_hat.copy_from_slice(&p.y[..m]);
    Ok(())
}
