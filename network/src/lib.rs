//! The network process: the only place where the trigger gate and the delay live. At
//! every sample it evaluates the trigger (core `NetworkLink`), draws τ from the seeded
//! delay model, delivers the packet at t_sample + τ, discards stale packets, and logs
//! every packet (seq, t_sample, requested τ, actual delivery time).
//!
//! Lock-step: after sample ℓ (tick s) every packet that can arrive before the next sample
//! (tick s + h/dt) is known, so it releases those in (apply tick, seq) order — the order
//! the grid simulator applies them — and promises that horizon to the controller.
//! Realtime: deliveries are scheduled against absolute wall times (sleep, then a short
//! spin) and the actual − requested error is recorded.

use hamnet::link::Packet;
use hamnet::sim::{arrival_tick, link_for, sample_schedule};
use std::time::{Duration, Instant};
use transport::clock::{minimise_timer_slack, monotonic_ns, RealClock};
use transport::error::ipc;
use transport::payloads::{net_kind, pack_port, NetMsg, SampleMsg};
use transport::stats::Percentiles;
use transport::summary::{CsvWriter, NetworkFigures, ProcessSummary};
use transport::{Mode, ProcessArgs, Role, RunError, Session};

/// Runs the network of a run to its end; writes `network.csv` and `network.json`.
pub fn run(args: &ProcessArgs) -> Result<ProcessSummary, RunError> {
    transport::run_role(Role::Network, args, run_in)
}

/// Within this much of a delivery's due time the network stops waiting on iceoryx2
/// events (whose timed wait is not precise to the microsecond) and sleeps precisely.
const PRECISE_NS: u64 = 1_500_000;

/// A transmitted packet waiting for its delivery.
struct InFlight {
    /// Lock-step: grid tick of application. Realtime: unused.
    apply_tick: u64,
    /// Realtime: CLOCK_MONOTONIC of the requested delivery.
    due_ns: u64,
    sample_sent_ns: u64,
    /// CLOCK_MONOTONIC when the network received the sample.
    received_ns: u64,
    packet: Packet,
}

fn row(p: &InFlight, applied: &str, actual_ns: Option<u64>) -> Vec<String> {
    let err = actual_ns.map_or(String::new(), |a| {
        format!("{:?}", (a as f64 - p.due_ns as f64) / 1e3)
    });
    vec![
        p.packet.seq.to_string(),
        p.packet.sample_index.to_string(),
        format!("{:?}", p.packet.t_sample),
        format!("{:?}", p.packet.delay),
        format!("{:?}", p.packet.t_arrival),
        p.apply_tick.to_string(),
        applied.to_string(),
        err,
    ]
}

fn run_in(
    session: &mut Session,
    s: &hamnet::Scenario,
    out: &std::path::Path,
    summary: &mut ProcessSummary,
) -> Result<(), RunError> {
    let mut link = link_for(s);
    let samples = session.pubsub::<SampleMsg>(&session.names.samples(), 64)?;
    let subscriber = samples
        .subscriber_builder()
        .create()
        .map_err(ipc("sample subscriber"))?;
    let net = session.pubsub::<NetMsg>(&session.names.net(), 1024)?;
    let publisher = net
        .publisher_builder()
        .create()
        .map_err(ipc("network publisher"))?;
    let header: Vec<String> = [
        "seq",
        "sample_index",
        "t_sample",
        "delay",
        "t_arrival",
        "apply_tick",
        "fate",
        "delivery_error_us",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let mut csv = CsvWriter::create(&out.join("network.csv"), &header)?;

    session.barrier()?;
    let mode = session.spec.mode;
    // Deliveries are rare (a few per second), so the network can afford the longest spin
    // before each one: that is what makes them punctual.
    let clock = RealClock::punctual(session.origin_ns, session.spec.speed);
    if mode == Mode::Realtime {
        minimise_timer_slack();
    }
    let dt = s.experiment.dt;
    let ticks = (s.experiment.duration / dt).round() as u64;
    let t_end = s.experiment.duration;
    let sps = s.steps_per_sample();
    let (last_sample, _) = sample_schedule(s);
    let mut in_flight: Vec<InFlight> = Vec::new();
    let mut delivery_error: Vec<i64> = Vec::new();
    let mut due_before_reception = 0u64;
    let mut sample_latency: Vec<i64> = Vec::new();
    let mut next_sample = 0u64;
    let mut since = Instant::now();

    let send = |p: &InFlight, kind: u32, horizon: u64| -> Result<u64, RunError> {
        let now = monotonic_ns();
        publisher
            .send_copy(NetMsg {
                kind,
                m: p.packet.y.len() as u32,
                seq: p.packet.seq,
                sample_index: p.packet.sample_index,
                apply_tick: p.apply_tick,
                horizon_tick: horizon,
                t_sample: p.packet.t_sample,
                delay: p.packet.delay,
                t_arrival: p.packet.t_arrival,
                sent_ns: now,
                sample_sent_ns: p.sample_sent_ns,
                y: pack_port(&p.packet.y),
            })
            .map_err(ipc("cannot publish to the controller"))?;
        Ok(now)
    };
    let horizon_msg = |horizon: u64| -> Result<(), RunError> {
        publisher
            .send_copy(NetMsg {
                kind: net_kind::HORIZON,
                m: 0,
                seq: 0,
                sample_index: 0,
                apply_tick: 0,
                horizon_tick: horizon,
                t_sample: 0.0,
                delay: 0.0,
                t_arrival: 0.0,
                sent_ns: monotonic_ns(),
                sample_sent_ns: 0,
                y: [0.0; transport::payloads::MAX_PORT],
            })
            .map(|_| ())
            .map_err(ipc("cannot publish a horizon"))
    };

    loop {
        // Take the samples that have arrived, in order.
        while let Some(msg) = subscriber.receive().map_err(ipc("samples"))? {
            let received = monotonic_ns();
            if msg.sample_index != next_sample {
                return Err(RunError::Ipc(format!(
                    "sample {} arrived, expected {next_sample}",
                    msg.sample_index
                )));
            }
            let y = &msg.y1[..msg.m as usize];
            if y.iter().any(|v| !v.is_finite()) {
                return Err(RunError::NonFinite(format!(
                    "sampled y1 = {y:?} at t = {}",
                    msg.t
                )));
            }
            since = Instant::now();
            sample_latency.push(received as i64 - msg.sent_ns as i64);
            next_sample += 1;
            summary.ticks = msg.tick;
            if let Some(packet) = link.on_sample(msg.sample_index, msg.t, y) {
                let f = InFlight {
                    apply_tick: arrival_tick(msg.tick, packet.delay, dt),
                    due_ns: clock.deadline_ns(packet.t_arrival),
                    sample_sent_ns: msg.sent_ns,
                    received_ns: received,
                    packet,
                };
                let key = |x: &InFlight| (x.apply_tick, x.due_ns, x.packet.seq);
                let at = in_flight
                    .iter()
                    .position(|q| key(q) > key(&f))
                    .unwrap_or(in_flight.len());
                in_flight.insert(at, f);
            }
            if mode == Mode::Realtime {
                // A heartbeat for the controller, which otherwise hears from the network
                // only when a packet is delivered: a hung network is noticed by it.
                horizon_msg(0)?;
            }
            if mode == Mode::Lockstep {
                // Everything arriving before the next sample is known now.
                let horizon = if msg.sample_index < last_sample {
                    msg.tick + sps
                } else {
                    ticks + 1
                };
                while in_flight
                    .first()
                    .is_some_and(|p| p.apply_tick < horizon && p.apply_tick <= ticks)
                {
                    let p = in_flight.remove(0);
                    if link.on_arrival(&p.packet) {
                        send(&p, net_kind::DELIVERY, 0)?;
                        csv.raw(&row(&p, "applied", None))?;
                    } else {
                        csv.raw(&row(&p, "dropped", None))?;
                    }
                }
                horizon_msg(horizon)?;
                session.notify(Role::Controller)?;
            }
            csv.flush()?;
        }
        if mode == Mode::Realtime {
            // Deliver what is due (sleep, then a short spin, against absolute times).
            while let Some(p) = in_flight.first() {
                if p.packet.t_arrival > t_end {
                    break;
                }
                let now = monotonic_ns();
                if now + PRECISE_NS < p.due_ns {
                    break;
                }
                let p = in_flight.remove(0);
                clock.sleep_until(p.due_ns);
                if link.on_arrival(&p.packet) {
                    let actual = send(&p, net_kind::DELIVERY, 0)?;
                    if p.due_ns >= p.received_ns {
                        delivery_error.push(actual as i64 - p.due_ns as i64);
                    } else {
                        // τ shorter than the sample's own IPC latency: due before it was known.
                        due_before_reception += 1;
                    }
                    csv.raw(&row(&p, "applied", Some(actual)))?;
                } else {
                    csv.raw(&row(&p, "dropped", None))?;
                }
            }
        }
        let all_sampled = next_sample > last_sample;
        let deliverable = in_flight.iter().any(|p| match mode {
            Mode::Lockstep => p.apply_tick <= ticks,
            Mode::Realtime => p.packet.t_arrival <= t_end,
        });
        if all_sampled && !deliverable {
            break;
        }
        match mode {
            Mode::Lockstep => session.wait(Role::Plant, since)?,
            Mode::Realtime => {
                // Sleep until the next delivery is close (then sleep precisely to it in
                // the delivery loop above), waking at once when the plant notifies a
                // sample. No spinning for samples: on two cores it would take the plant's
                // and the controller's time right at their sampling deadlines.
                let now = monotonic_ns();
                let due = in_flight
                    .first()
                    .filter(|p| p.packet.t_arrival <= t_end)
                    .map(|p| p.due_ns);
                let max_wait = due.map_or(Duration::from_secs(1), |d| {
                    Duration::from_nanos(d.saturating_sub(now + PRECISE_NS))
                });
                if all_sampled {
                    std::thread::sleep(max_wait.min(Duration::from_millis(5)));
                    session.check()?;
                } else {
                    session.wait_at_most(Role::Plant, since, max_wait)?;
                }
            }
        }
    }
    for p in &in_flight {
        csv.raw(&row(p, "in-flight-at-end", None))?;
    }
    csv.close()?;
    summary.network = Some(NetworkFigures {
        link: link.stats(),
        delivery_error: Percentiles::of_ns(&delivery_error),
        due_before_reception,
        ipc_sample_latency: Percentiles::of_ns(&sample_latency),
    });
    Ok(())
}
