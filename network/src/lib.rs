//! The network process: the core's [`NetworkRole`] behind iceoryx2 ports — the only
//! process where the trigger runs and delay is injected. What happens to a packet
//! (sent or not, its delay, the order of arrivals, stale drops) is decided in the core's
//! `link.rs`; this crate moves samples in and deliveries out, and logs every packet
//! (seq, t_sample, requested τ, actual delivery time, or that it was lost) in `network.csv`
//! — and, when the actuation is networked, owns that channel too: it samples the
//! controller's outputs, delivers ŷ2 to the plant and logs `actuation.csv`.
//!
//! Lock-step: the role is stepped tick by tick; before it waits for the next sample it
//! promises the controller a horizon ("every delivery before tick X is out").
//! Realtime: it sleeps until the next packet's arrival instant (or a sample), delivers
//! on time, and records the actual − requested error.

pub mod shared;

use hamnet::link::{Direction, Fate, Packet};
use hamnet::roles::{NetEvent, NetInput, NetworkRole, Output, Port, Sample, TickRole};
use std::collections::VecDeque;
use transport::clock::{monotonic_ns, RealClock};
use transport::error::ipc;
use transport::payloads::{net_kind, NetMsg, OutputBatch, SampleMsg, BATCH, MAX_PORT};
use transport::schedule::{run_events, Ports};
use transport::session::{Publisher, Subscriber};
use transport::summary::{CsvWriter, NetworkFigures, ProcessSummary};
use transport::{Mode, ProcessArgs, Role, RunError, Session};

/// The process's exit status: the shared network of a multi-loop scenario, or the
/// network of one loop (documented in `main.rs`).
pub fn exit_status(args: &ProcessArgs) -> std::process::ExitCode {
    if let Ok(hamnet_io::AnyScenario::Multi(ms)) =
        hamnet_io::load_any_scenario(&args.scenario, &args.set)
    {
        let outcome = args
            .check_numbers()
            .and_then(|()| shared::run_shared(args, &ms));
        return match outcome {
            Ok(()) => std::process::ExitCode::SUCCESS,
            Err(e) => {
                use std::io::Write as _;
                let _ = writeln!(std::io::stderr(), "network: {e}");
                std::process::ExitCode::from(e.exit_code())
            }
        };
    }
    transport::driver::exit_code(Role::Network, run(args))
}

/// Runs the network of a run to its end; writes `network.csv` and `network.json`.
pub fn run(args: &ProcessArgs) -> Result<ProcessSummary, RunError> {
    transport::run_role(Role::Network, args, run_in)
}

/// When a sample was published by the plant and received here (CLOCK_MONOTONIC ns).
#[derive(Debug, Clone, Copy)]
struct Reception {
    sample_index: u64,
    sent_ns: u64,
    received_ns: u64,
}

/// Samples whose reception times are kept for their packets' delivery statistics; a
/// packet is never delayed by more samples than this in any sensible scenario, and an
/// older one only loses its statistic.
const RECEPTIONS_KEPT: usize = 4096;

/// The network's iceoryx2 ports, packet log and timing figures.
struct NetworkPorts {
    samples: Subscriber<SampleMsg>,
    net: Publisher<NetMsg>,
    csv: CsvWriter,
    /// Networked actuation: the controller's outputs (y2 to sample) and the actuation
    /// channel's packet log, `actuation.csv`.
    actuation: Option<(Subscriber<OutputBatch>, CsvWriter)>,
    clock: RealClock,
    /// Whether delivery times are measured against the wall clock (realtime runs).
    measure: bool,
    receptions: VecDeque<Reception>,
    delivery_error: transport::stats::Histogram,
    due_before_reception: u64,
    sample_latency: transport::stats::Histogram,
    last_sample_tick: u64,
}

impl NetworkPorts {
    fn reception(&self, sample_index: u64) -> Option<Reception> {
        self.receptions
            .iter()
            .rev()
            .find(|r| r.sample_index == sample_index)
            .copied()
    }

    fn publish(&self, msg: NetMsg) -> Result<u64, RunError> {
        let now = monotonic_ns();
        self.net
            .send_copy(NetMsg {
                sent_ns: now,
                ..msg
            })
            .map_err(ipc("cannot publish to the controller"))?;
        Ok(now)
    }

    fn log(&mut self, p: &Packet, fate: &str, error_ns: Option<i64>) -> Result<(), RunError> {
        log_packet(&mut self.csv, p, fate, error_ns)
    }

    fn log_actuation(&mut self, p: &Packet, fate: &str) -> Result<(), RunError> {
        match self.actuation.as_mut() {
            Some((_, csv)) => log_packet(csv, p, fate, None),
            None => Ok(()),
        }
    }
}

/// One row of `network.csv` (or `actuation.csv`): the packet, its fate and, in realtime,
/// its delivery error.
pub(crate) fn log_packet(
    csv: &mut CsvWriter,
    p: &Packet,
    fate: &str,
    error_ns: Option<i64>,
) -> Result<(), RunError> {
    let err = error_ns.map_or(String::new(), |e| format!("{:?}", e as f64 / 1e3));
    csv.raw(&[
        p.seq.to_string(),
        p.sample_index.to_string(),
        format!("{:?}", p.t_sample),
        format!("{:?}", p.delay),
        format!("{:?}", p.t_arrival),
        p.apply_tick.to_string(),
        fate.to_string(),
        err,
    ])
}

/// A delivery message (`kind`: a sensor or an actuation delivery) of packet `p`, whose
/// sample was published at `sample_sent_ns` (0: unknown).
pub(crate) fn delivery(kind: u32, p: &Packet, sample_sent_ns: u64) -> NetMsg {
    NetMsg {
        kind,
        m: p.y.len() as u32,
        seq: p.seq,
        sample_index: p.sample_index,
        apply_tick: p.apply_tick,
        horizon_tick: 0,
        t_sample: p.t_sample,
        delay: p.delay,
        t_arrival: p.t_arrival,
        sent_ns: 0,
        sample_sent_ns,
        y: Port::from_slice(&p.y).padded(),
    }
}

/// A horizon message: every delivery that takes effect before `tick` has been sent.
pub(crate) fn horizon(tick: u64) -> NetMsg {
    NetMsg {
        kind: net_kind::HORIZON,
        m: 0,
        seq: 0,
        sample_index: 0,
        apply_tick: 0,
        horizon_tick: tick,
        t_sample: 0.0,
        delay: 0.0,
        t_arrival: 0.0,
        sent_ns: 0,
        sample_sent_ns: 0,
        y: [0.0; MAX_PORT],
    }
}

impl Ports for NetworkPorts {
    type Role = NetworkRole;
    type Out = NetEvent;

    fn peer(&self) -> Role {
        Role::Plant
    }

    fn send(&mut self, _session: &Session, event: NetEvent) -> Result<(), RunError> {
        match event {
            NetEvent::Horizon(tick) => {
                self.publish(horizon(tick))?;
            }
            NetEvent::Released(Direction::Actuation, p, Fate::Applied) => {
                self.publish(delivery(net_kind::ACTUATION_DELIVERY, &p, 0))?;
                self.log_actuation(&p, Fate::Applied.name())?;
            }
            NetEvent::Released(Direction::Actuation, p, fate) => {
                self.log_actuation(&p, fate.name())?
            }
            NetEvent::Released(_, p, Fate::DroppedStale) => self.log(&p, "dropped", None)?,
            NetEvent::Released(_, p, Fate::Lost) => self.log(&p, "lost", None)?,
            NetEvent::Released(_, p, Fate::Applied) => {
                let seen = self.reception(p.sample_index);
                let actual = self.publish(delivery(
                    net_kind::DELIVERY,
                    &p,
                    seen.map_or(0, |r| r.sent_ns),
                ))?;
                let mut error = None;
                if self.measure {
                    let due = self.clock.deadline_ns(p.t_arrival);
                    if seen.is_some_and(|r| due >= r.received_ns) {
                        let e = actual as i64 - due as i64;
                        self.delivery_error.record(e);
                        error = Some(e);
                    } else {
                        // τ shorter than the sample's own IPC latency: due before it was known.
                        self.due_before_reception += 1;
                    }
                }
                self.log(&p, "applied", error)?;
            }
        }
        Ok(())
    }

    fn flush(&mut self, session: &Session, wake: bool) -> Result<(), RunError> {
        if wake {
            session.notify(Role::Controller)?;
            if self.actuation.is_some() {
                session.notify(Role::Plant)?;
            }
        }
        if let Some((_, csv)) = self.actuation.as_mut() {
            csv.flush()?;
        }
        self.csv.flush()
    }

    fn receive(&mut self, role: &mut NetworkRole) -> Result<usize, RunError> {
        let mut n = 0;
        while let Some(msg) = self.samples.receive().map_err(ipc("samples"))? {
            n += 1;
            let received_ns = monotonic_ns();
            self.sample_latency
                .record(received_ns as i64 - msg.sent_ns as i64);
            if self.receptions.len() == RECEPTIONS_KEPT {
                self.receptions.pop_front();
            }
            self.receptions.push_back(Reception {
                sample_index: msg.sample_index,
                sent_ns: msg.sent_ns,
                received_ns,
            });
            self.last_sample_tick = msg.tick;
            let m = (msg.m as usize).min(MAX_PORT);
            role.accept(NetInput::Sensor(Sample {
                index: msg.sample_index,
                tick: msg.tick,
                t: msg.t,
                y: Port::from_slice(&msg.y1[..m]),
            }))
            .map_err(|e| RunError::from_role(e, Role::Plant))?;
        }
        if let Some((outputs, _)) = &self.actuation {
            while let Some(b) = outputs.receive().map_err(ipc("outputs"))? {
                n += 1;
                let (m, count) = ((b.m as usize).min(MAX_PORT), (b.count as usize).min(BATCH));
                for i in 0..count {
                    role.accept(NetInput::Actuation(Output {
                        tick: b.first_tick + i as u64,
                        y2: Port::from_slice(&b.y2[i][..m]),
                        h2: b.h2[i],
                    }))
                    .map_err(|e| RunError::from_role(e, Role::Controller))?;
                }
            }
        }
        Ok(n)
    }

    /// A heartbeat for the controller, which otherwise hears from the network only when
    /// a packet is delivered: a hung network is noticed by it.
    fn heartbeat(&mut self, _session: &Session) -> Result<(), RunError> {
        self.publish(horizon(0)).map(|_| ())
    }
}

fn run_in(
    session: &mut Session,
    s: &hamnet::Scenario,
    out: &std::path::Path,
    summary: &mut ProcessSummary,
) -> Result<(), RunError> {
    let mut role = NetworkRole::new(s);
    let samples = session.pubsub::<SampleMsg>(&session.names.samples(), 64)?;
    let net = session.pubsub::<NetMsg>(&session.names.net(), 1024)?;
    let header: Vec<String> = hamnet_io::recording::NETWORK_CSV_COLUMNS
        .iter()
        .map(|c| c.to_string())
        .collect();
    let actuation = match s.actuation {
        Some(_) => Some((
            session
                .pubsub::<OutputBatch>(
                    &session.names.outputs(),
                    transport::payloads::outputs_buffer(s.steps_per_sample()),
                )?
                .subscriber_builder()
                .create()
                .map_err(ipc("output subscriber"))?,
            CsvWriter::create(&out.join("actuation.csv"), &header)?.for_mode(session.spec.mode)?,
        )),
        None => None,
    };
    let mut ports = NetworkPorts {
        actuation,
        samples: samples
            .subscriber_builder()
            .create()
            .map_err(ipc("sample subscriber"))?,
        net: net
            .publisher_builder()
            .create()
            .map_err(ipc("network publisher"))?,
        csv: CsvWriter::create(&out.join("network.csv"), &header)?.for_mode(session.spec.mode)?,
        clock: RealClock::punctual(0, session.spec.speed),
        measure: session.spec.mode == Mode::Realtime,
        receptions: VecDeque::new(),
        delivery_error: Default::default(),
        due_before_reception: 0,
        sample_latency: Default::default(),
        last_sample_tick: 0,
    };

    session.barrier(Default::default())?;
    ports.clock = RealClock::punctual(session.origin_ns, session.spec.speed);
    let result = run_events(session, &mut role, &mut ports);
    summary.ticks = ports.last_sample_tick;
    result?;
    let still: Vec<Packet> = role.link().in_flight().cloned().collect();
    for p in &still {
        ports.log(p, "in-flight-at-end", None)?;
    }
    let still: Vec<Packet> = role
        .actuation_link()
        .map(|l| l.in_flight().cloned().collect())
        .unwrap_or_default();
    for p in &still {
        ports.log_actuation(p, "in-flight-at-end")?;
    }
    if let Some((_, mut csv)) = ports.actuation.take() {
        csv.close()?;
    }
    ports.csv.close()?;
    summary.network = Some(NetworkFigures {
        link: role.link().stats(),
        delivery_error: ports.delivery_error.percentiles(),
        due_before_reception: ports.due_before_reception,
        ipc_sample_latency: ports.sample_latency.percentiles(),
        actuation: role.actuation_link().map(|l| l.stats()),
    });
    Ok(())
}
