//! The plant process: the core's [`PlantRole`] (Σ1 stepped with dt, y1 emitted at every
//! ℓh, u1 = −y2 held from the controller's latest output, or u1 = −ŷ2 from the network's
//! actuation deliveries when the actuation is networked) behind iceoryx2 ports. It owns
//! no trigger and no delay; the scheduler of the run's mode drives it.

use hamnet::ph::PortHamiltonian;
use hamnet::roles::{Delivery, Output, PlantInput, PlantRole, Port, Sample, TickRole};
use hamnet::sim::TraceLayout;
use std::path::PathBuf;
use transport::clock::monotonic_ns;
use transport::error::ipc;
use transport::payloads::{net_kind, NetMsg, OutputBatch, SampleMsg, BATCH};
use transport::schedule::{run_ticks, Ports};
use transport::session::{Publisher, Subscriber};
use transport::stats::CycleStats;
use transport::summary::{CsvWriter, PlantFigures, ProcessSummary};
use transport::{ProcessArgs, Role, RunError, Session};

/// Runs the plant of a run to its end; writes `plant.rows` and `plant.json`.
pub fn run(args: &ProcessArgs) -> Result<ProcessSummary, RunError> {
    transport::run_role(Role::Plant, args, run_in)
}

/// The plant's iceoryx2 ports and trace file.
struct PlantPorts {
    samples: Publisher<SampleMsg>,
    outputs: Subscriber<OutputBatch>,
    /// Networked actuation: the network's deliveries (ŷ2) and horizons.
    net: Option<Subscriber<NetMsg>>,
    csv: CsvWriter,
    row: Vec<f64>,
    dt: f64,
    steps_per_sample: u64,
    status_path: PathBuf,
    last_tick: u64,
    /// Record every N-th tick's row (and the last).
    trace_every: u64,
    /// Wait for the rows to reach the OS every sampling period (lock-step).
    wait_for_rows: bool,
}

impl Ports for PlantPorts {
    type Role = PlantRole;
    type Out = Sample;

    /// The controller; with networked actuation the network, whose horizon is what the
    /// plant waits for last.
    fn peer(&self) -> Role {
        if self.net.is_some() {
            Role::Network
        } else {
            Role::Controller
        }
    }

    /// Samples are what the network waits for: published and notified at once.
    fn send(&mut self, session: &Session, s: Sample) -> Result<(), RunError> {
        self.samples
            .send_copy(SampleMsg {
                sample_index: s.index,
                tick: s.tick,
                t: s.t,
                sent_ns: monotonic_ns(),
                m: s.y.as_slice().len() as u32,
                _pad: 0,
                y1: s.y.padded(),
            })
            .map_err(ipc("cannot publish a sample"))?;
        session.notify(Role::Network)?;
        // Every sampling period the rows so far reach the OS (in lock-step the process
        // waits for it: a SIGKILL then loses at most one sampling period).
        if self.wait_for_rows {
            self.csv.flush_and_wait()
        } else {
            self.csv.flush()
        }
    }

    fn flush(&mut self, _session: &Session, _wake: bool) -> Result<(), RunError> {
        Ok(())
    }

    fn receive(&mut self, role: &mut PlantRole) -> Result<usize, RunError> {
        let mut n = 0;
        while let Some(b) = self.outputs.receive().map_err(ipc("outputs"))? {
            n += 1;
            let (m, count) = (b.m as usize, (b.count as usize).min(BATCH));
            for i in 0..count {
                role.accept(PlantInput::Output(Output {
                    tick: b.first_tick + i as u64,
                    y2: Port::from_slice(&b.y2[i][..m.min(b.y2[i].len())]),
                    h2: b.h2[i],
                }))
                .map_err(|e| RunError::from_role(e, Role::Controller))?;
            }
        }
        if let Some(net) = &self.net {
            while let Some(msg) = net.receive().map_err(ipc("network"))? {
                n += 1;
                let d = match msg.kind {
                    net_kind::ACTUATION_DELIVERY => Delivery::Packet(msg.packet()),
                    net_kind::HORIZON => Delivery::Horizon(msg.horizon_tick),
                    // The controller's sensor deliveries.
                    net_kind::DELIVERY => continue,
                    other => {
                        return Err(RunError::Protocol {
                            peer: Role::Network,
                            what: format!("unknown network message kind {other}"),
                        })
                    }
                };
                role.accept(PlantInput::Actuation(d))
                    .map_err(|e| RunError::from_role(e, Role::Network))?;
            }
        }
        Ok(n)
    }

    fn record(&mut self, k: u64, role: &PlantRole) -> Result<(), RunError> {
        self.last_tick = k;
        if k % self.trace_every != 0 && k != role.last_tick() {
            return Ok(());
        }
        self.row.clear();
        self.row.push(k as f64);
        self.row.push(k as f64 * self.dt);
        self.row.extend_from_slice(role.x1());
        self.row.extend_from_slice(role.u1());
        self.row.push(role.energy());
        self.csv.row(&self.row)
    }

    /// For the launcher's live status line: simulated time and misses so far.
    fn tick_done(&mut self, k: u64, timing: &CycleStats) -> Result<(), RunError> {
        if k % self.steps_per_sample == 0 {
            let text = format!("{} {}\n", k as f64 * self.dt, timing.deadline_misses);
            self.csv.side_file(&self.status_path, text)?;
        }
        Ok(())
    }
}

fn run_in(
    session: &mut Session,
    s: &hamnet::Scenario,
    out: &std::path::Path,
    summary: &mut ProcessSummary,
) -> Result<(), RunError> {
    let session_trace_every = session.spec.trace_every;
    let plant = s.build_plant()?;
    let n1 = plant.state_dim();
    let samples = session.pubsub::<SampleMsg>(&session.names.samples(), 64)?;
    let sps = s.steps_per_sample();
    let outputs = session.pubsub::<OutputBatch>(
        &session.names.outputs(),
        transport::payloads::outputs_buffer(sps),
    )?;
    let net = match s.actuation {
        Some(_) => Some(
            session
                .pubsub::<NetMsg>(&session.names.net(), 1024)?
                .subscriber_builder()
                .create()
                .map_err(ipc("network subscriber"))?,
        ),
        None => None,
    };
    let mut ports = PlantPorts {
        samples: samples
            .publisher_builder()
            .create()
            .map_err(ipc("sample publisher"))?,
        outputs: outputs
            .subscriber_builder()
            .create()
            .map_err(ipc("output subscriber"))?,
        net,
        csv: CsvWriter::binary(
            &out.join("plant.rows"),
            &TraceLayout::plant_file_columns(&plant),
        )?
        .for_mode(session.spec.mode)?,
        row: Vec::new(),
        dt: s.experiment.dt,
        steps_per_sample: sps,
        status_path: out.join("plant.status"),
        last_tick: 0,
        trace_every: session_trace_every,
        wait_for_rows: session.spec.mode == transport::Mode::Lockstep,
    };

    session.barrier(Default::default())?;
    // Before the controller's first output arrives (realtime) the plant holds the
    // y2(0), H2(0) the controller told at the barrier.
    let offer = session.offer_of(Role::Controller).unwrap_or_default();
    let initial = Output {
        tick: 0,
        y2: offer.port,
        h2: offer.energy,
    };
    let mut role = PlantRole::new(s, plant, &s.experiment.x0[..n1], initial)
        .map_err(|e| RunError::from_role(e, Role::Controller))?;
    let result = run_ticks(session, s.experiment.dt, &mut role, &mut ports);
    summary.ticks = ports.last_tick;
    summary.timing = result?;
    ports.csv.close()?;
    let [ise, iae, itae] = role.indices();
    summary.plant = Some(PlantFigures {
        ise,
        iae,
        itae,
        final_x1: role.x1().to_vec(),
        final_h1: role.energy(),
    });
    Ok(())
}
