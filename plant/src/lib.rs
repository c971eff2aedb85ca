//! The plant process: integrates Σ1 with step dt, publishes y1 at every ℓh, applies
//! u1 = −y2 from the controller's latest output. It owns no trigger and no delay.
//!
//! Lock-step: y2(k) for every tick comes from the controller's batches; the plant waits
//! for them (one round per sampling period). Realtime: a periodic loop on absolute
//! deadlines that uses the latest y2 that has arrived.

use hamnet::ph::PortHamiltonian;
use hamnet::scenario::PlantConfig;
use hamnet::sim::{column_names, sample_schedule, PlantStepper};
use std::collections::VecDeque;
use std::time::Instant;
use transport::clock::{minimise_timer_slack, monotonic_ns, RealClock};
use transport::error::ipc;
use transport::payloads::{pack_port, OutputBatch, SampleMsg, MAX_PORT};
use transport::stats::{CycleStats, Percentiles};
use transport::summary::{CsvWriter, PlantFigures, ProcessSummary};
use transport::{Mode, ProcessArgs, Role, RunError, Session};

/// Runs the plant of a run to its end; writes `plant.csv` and `plant.json`.
pub fn run(args: &ProcessArgs) -> Result<ProcessSummary, RunError> {
    transport::run_role(Role::Plant, args, run_in)
}

fn run_in(
    session: &mut Session,
    s: &hamnet::Scenario,
    out: &std::path::Path,
    summary: &mut ProcessSummary,
) -> Result<(), RunError> {
    let plant = s.build_plant()?;
    let controller = s.build_controller()?;
    let (n1, n2, m) = (plant.state_dim(), controller.state_dim(), plant.port_dim());
    let x0 = &s.experiment.x0;
    // Before the controller's first output arrives (realtime) the plant uses y2(x2(0)).
    let mut y2 = vec![0.0; m];
    controller.output(&x0[n1..], &mut y2);
    let mut h2 = controller.hamiltonian(&x0[n1..]);
    let mut stepper = PlantStepper::new(plant, s.experiment.metric, &x0[..n1]);

    let samples = session.pubsub::<SampleMsg>(&session.names.samples(), 64)?;
    let publisher = samples
        .publisher_builder()
        .create()
        .map_err(ipc("sample publisher"))?;
    let sps = s.steps_per_sample();
    let outputs = session.pubsub::<OutputBatch>(
        &session.names.outputs(),
        (2 * (sps as usize).div_ceil(transport::payloads::BATCH) + 8).max(256),
    )?;
    let subscriber = outputs
        .subscriber_builder()
        .create()
        .map_err(ipc("output subscriber"))?;

    let mut columns = column_names(n1, n2, m, matches!(s.plant, PlantConfig::Pendulum { .. }));
    // plant.csv: tick, t, x1…, u1…, H1 (the x2 and u2 columns are the controller's).
    columns.retain(|c| !c.starts_with("x2") && !c.starts_with("u2") && c != "t");
    let mut header = vec!["tick".to_string(), "t".to_string()];
    header.extend(columns);
    let mut csv = CsvWriter::create(&out.join("plant.csv"), &header)?;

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
    let (last_sample, _) = sample_schedule(s);
    let mut y1 = vec![0.0; m];
    let mut u1 = vec![0.0; m];
    let mut pending: VecDeque<(u64, [f64; MAX_PORT], f64)> = VecDeque::new();
    let mut timing = CycleStats::default();
    let mut jitter: Vec<i64> = Vec::new();
    let period_ns = (dt / session.spec.speed * 1e9) as u64;
    let mut row = Vec::with_capacity(header.len());
    let status_path = out.join("plant.status");
    let mut heard_from_controller = Instant::now();
    // Outputs start at the realtime origin, 200 ms after the barrier.
    let first_output_grace = std::time::Duration::from_millis(300);

    for k in 0..=ticks {
        let t = k as f64 * dt;
        if mode == Mode::Realtime {
            let deadline = clock.deadline_ns(t);
            let woke = clock.sleep_until(deadline);
            jitter.push(timing.record(k, woke as i64 - deadline as i64, period_ns));
            session.check()?;
        }
        if k % sps == 0 && k / sps <= last_sample {
            stepper.output(&mut y1);
            let msg = SampleMsg {
                sample_index: k / sps,
                tick: k,
                t,
                sent_ns: monotonic_ns(),
                m: m as u32,
                y1: pack_port(&y1),
            };
            publisher
                .send_copy(msg)
                .map_err(ipc("cannot publish a sample"))?;
            session.notify(Role::Network)?;
            csv.flush()?;
            if mode == Mode::Realtime {
                // For the launcher's live status line: simulated time and misses so far.
                csv.side_file(&status_path, format!("{t} {}\n", timing.deadline_misses))?;
            }
        }
        // y2 for this tick.
        let drain = |pending: &mut VecDeque<(u64, [f64; MAX_PORT], f64)>| -> Result<(), RunError> {
            while let Some(b) = subscriber.receive().map_err(ipc("outputs"))? {
                for i in 0..b.count as usize {
                    pending.push_back((b.first_tick + i as u64, b.y2[i], b.h2[i]));
                }
            }
            Ok(())
        };
        match mode {
            Mode::Lockstep => {
                let since = Instant::now();
                loop {
                    drain(&mut pending)?;
                    while pending.front().is_some_and(|(tk, _, _)| *tk < k) {
                        pending.pop_front();
                    }
                    if let Some((tk, v, e)) = pending.front() {
                        if *tk == k {
                            y2.copy_from_slice(&v[..m]);
                            h2 = *e;
                            pending.pop_front();
                            break;
                        }
                        return Err(RunError::Ipc(format!(
                            "controller output for tick {tk} arrived, tick {k} is missing"
                        )));
                    }
                    session.wait(Role::Controller, since)?;
                }
            }
            Mode::Realtime => {
                drain(&mut pending)?;
                if let Some((_, v, e)) = pending.back() {
                    y2.copy_from_slice(&v[..m]);
                    h2 = *e;
                    heard_from_controller = Instant::now();
                }
                pending.clear();
                // The controller publishes every tick.
                let limit = session.spec.stall_timeout
                    + if k < sps {
                        first_output_grace
                    } else {
                        std::time::Duration::ZERO
                    };
                if !session.finished(Role::Controller) && heard_from_controller.elapsed() > limit {
                    return Err(RunError::PeerHung {
                        role: Role::Controller,
                        waited_s: heard_from_controller.elapsed().as_secs_f64(),
                    });
                }
            }
        }
        if y2.iter().any(|v| !v.is_finite()) || !h2.is_finite() {
            return Err(RunError::NonFinite(format!(
                "controller output y2 = {y2:?} at t = {t}"
            )));
        }
        for (u, v) in u1.iter_mut().zip(&y2) {
            *u = -v;
        }
        row.clear();
        row.push(k as f64);
        row.push(t);
        row.extend_from_slice(stepper.x1());
        row.extend_from_slice(&u1);
        row.push(stepper.system().hamiltonian(stepper.x1()));
        csv.row(&row)?;
        summary.ticks = k;
        if k == ticks {
            break;
        }
        stepper.step(t, &u1, h2, dt);
        if stepper.x1().iter().any(|v| !v.is_finite()) {
            return Err(RunError::NonFinite(format!(
                "plant state {:?} at t = {}",
                stepper.x1(),
                t + dt
            )));
        }
    }
    csv.close()?;
    let [ise, iae, itae] = stepper.indices();
    summary.plant = Some(PlantFigures {
        ise,
        iae,
        itae,
        final_x1: stepper.x1().to_vec(),
        final_h1: stepper.system().hamiltonian(stepper.x1()),
    });
    if mode == Mode::Realtime {
        timing.jitter = Percentiles::of_ns(&jitter);
        summary.timing = Some(timing);
    }
    Ok(())
}
