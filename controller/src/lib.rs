//! The controller process: the core's [`ControllerRole`] (Σ2 stepped with dt, u2 = the
//! last delivered ŷ1 held from its apply tick, y2 and H2 emitted every tick — to the
//! plant, and to the network too when the actuation is networked) behind
//! iceoryx2 ports. In lock-step the network's horizon tells it how far it may run ahead,
//! and its outputs go to the plant in batches: one message round per sampling period.

use hamnet::ph::PortHamiltonian;
use hamnet::roles::{ControllerRole, Delivery, Output, TickRole};
use hamnet::sim::TraceLayout;
use transport::clock::{monotonic_ns, RealClock};
use transport::error::ipc;
use transport::payloads::{net_kind, NetMsg, Offer, OutputBatch, BATCH};
use transport::schedule::{run_ticks, Ports};
use transport::session::{Publisher, Subscriber};
use transport::summary::{ControllerFigures, CsvWriter, ProcessSummary};
use transport::{ProcessArgs, Role, RunError, Session};

/// Runs the controller of a run to its end; writes `controller.rows` and `controller.json`.
pub fn run(args: &ProcessArgs) -> Result<ProcessSummary, RunError> {
    transport::run_role(Role::Controller, args, run_in)
}

/// The controller's iceoryx2 ports, trace file and latency figures.
struct ControllerPorts {
    outputs: Publisher<OutputBatch>,
    net: Subscriber<NetMsg>,
    csv: CsvWriter,
    row: Vec<f64>,
    dt: f64,
    steps_per_sample: u64,
    batch: OutputBatch,
    clock: RealClock,
    ipc_latency: transport::stats::Histogram,
    excess: transport::stats::Histogram,
    last_tick: u64,
    /// Record every N-th tick's row (and the last).
    trace_every: u64,
    /// Wait for the rows to reach the OS every sampling period (lock-step).
    wait_for_rows: bool,
    /// Networked actuation: ticks per actuation sampling period (the network waits for
    /// the outputs of those ticks, so their batch wakes it).
    steps_per_actuation: Option<u64>,
    /// The batch being filled holds an actuation sampling tick.
    wake_network: bool,
    /// Outputs were published since the plant was last notified.
    plant_unwoken: bool,
}

impl ControllerPorts {
    /// Publishes the batch being filled (if any). With `wake`, notifies the plant when
    /// anything was published since its last notification — also when that was a full
    /// batch published without waking it and the batch now is empty (a sampling period
    /// that is a multiple of [`BATCH`] ticks ends on a full batch).
    fn publish(&mut self, session: &Session, wake: bool) -> Result<(), RunError> {
        if self.batch.count > 0 {
            self.batch.sent_ns = monotonic_ns();
            self.outputs
                .send_copy(self.batch)
                .map_err(ipc("cannot publish outputs"))?;
            // Reset in place: entries past `count` are never read, and zeroing the whole
            // batch (4.6 kB) again was ~6 % of a lock-step controller's instructions per tick.
            self.batch.first_tick += u64::from(self.batch.count);
            self.batch.count = 0;
            self.plant_unwoken = true;
            if std::mem::take(&mut self.wake_network) {
                session.notify(Role::Network)?;
            }
        }
        if wake && std::mem::take(&mut self.plant_unwoken) {
            session.notify(Role::Plant)?;
        }
        Ok(())
    }
}

impl Ports for ControllerPorts {
    type Role = ControllerRole;
    type Out = Output;

    fn peer(&self) -> Role {
        Role::Network
    }

    /// Outputs go out in batches of [`BATCH`] consecutive ticks. A full batch is
    /// published without waking the plant: in lock-step the plant is woken once, when
    /// the controller blocks at its horizon (the scheduler's flush), not per batch —
    /// measured, a wake-up per batch cost more than the overlap it bought on two cores.
    /// A realtime plant polls at its own deadlines.
    fn send(&mut self, session: &Session, o: Output) -> Result<(), RunError> {
        if self.batch.count == 0 {
            self.batch.first_tick = o.tick;
        }
        let i = self.batch.count as usize;
        self.batch.y2[i] = o.y2.padded();
        self.batch.h2[i] = o.h2;
        self.batch.count += 1;
        if self.steps_per_actuation.is_some_and(|n| o.tick % n == 0) {
            self.wake_network = true;
        }
        if self.batch.count as usize == BATCH {
            self.publish(session, false)?;
        }
        Ok(())
    }

    fn flush(&mut self, session: &Session, wake: bool) -> Result<(), RunError> {
        self.publish(session, wake)
    }

    fn receive(&mut self, role: &mut ControllerRole) -> Result<usize, RunError> {
        let mut n = 0;
        while let Some(msg) = self.net.receive().map_err(ipc("network"))? {
            n += 1;
            let delivery = match msg.kind {
                net_kind::DELIVERY => {
                    let now = monotonic_ns();
                    self.ipc_latency.record(now as i64 - msg.sent_ns as i64);
                    self.excess
                        .record(now as i64 - self.clock.deadline_ns(msg.t_arrival) as i64);
                    Delivery::Packet(msg.packet())
                }
                net_kind::HORIZON => Delivery::Horizon(msg.horizon_tick),
                // The plant's (networked actuation): not for the controller.
                net_kind::ACTUATION_DELIVERY => continue,
                other => {
                    return Err(RunError::Protocol {
                        peer: Role::Network,
                        what: format!("unknown network message kind {other}"),
                    })
                }
            };
            role.accept(delivery)
                .map_err(|e| RunError::from_role(e, Role::Network))?;
        }
        Ok(n)
    }

    fn record(&mut self, k: u64, role: &ControllerRole) -> Result<(), RunError> {
        self.last_tick = k;
        // Every sampling period the rows so far reach the OS (in lock-step the process
        // waits for it: a SIGKILL then loses at most one sampling period).
        if k % self.steps_per_sample == 0 {
            if self.wait_for_rows {
                self.csv.flush_and_wait()?;
            } else {
                self.csv.flush()?;
            }
        }
        if k % self.trace_every != 0 && k != role.last_tick() {
            return Ok(());
        }
        self.row.clear();
        self.row.push(k as f64);
        self.row.push(k as f64 * self.dt);
        self.row.extend_from_slice(role.x2());
        self.row.extend_from_slice(role.u2());
        self.csv.row(&self.row)
    }
}

fn run_in(
    session: &mut Session,
    s: &hamnet::Scenario,
    out: &std::path::Path,
    summary: &mut ProcessSummary,
) -> Result<(), RunError> {
    let session_trace_every = session.spec.trace_every;
    let controller = s.build_controller()?;
    let (n2, m) = (controller.state_dim(), controller.port_dim());
    let columns = TraceLayout::controller_file_columns(&controller);
    // x0 = (x1, x2): the controller's part is the last n2 entries.
    let x0 = &s.experiment.x0;
    let mut role = ControllerRole::new(s, controller, &x0[x0.len() - n2..]);

    let outputs = session.pubsub::<OutputBatch>(
        &session.names.outputs(),
        transport::payloads::outputs_buffer(s.steps_per_sample()),
    )?;
    let net = session.pubsub::<NetMsg>(&session.names.net(), 1024)?;
    let mut ports = ControllerPorts {
        outputs: outputs
            .publisher_builder()
            .max_loaned_samples(4)
            .create()
            .map_err(ipc("output publisher"))?,
        net: net
            .subscriber_builder()
            .create()
            .map_err(ipc("network subscriber"))?,
        csv: CsvWriter::binary(&out.join("controller.rows"), &columns)?
            .for_mode(session.spec.mode)?,
        row: Vec::new(),
        dt: s.experiment.dt,
        steps_per_sample: s.steps_per_sample(),
        batch: OutputBatch::empty(0, m),
        clock: RealClock::punctual(0, session.spec.speed),
        ipc_latency: Default::default(),
        excess: Default::default(),
        last_tick: 0,
        trace_every: session_trace_every,
        wait_for_rows: session.spec.mode == transport::Mode::Lockstep,
        steps_per_actuation: s.steps_per_actuation(),
        wake_network: false,
        plant_unwoken: false,
    };

    // The plant holds y2(0), H2(0) until the first output arrives.
    let initial = role.current_output(0);
    session.barrier(Offer {
        port: initial.y2,
        energy: initial.h2,
    })?;
    ports.clock = RealClock::punctual(session.origin_ns, session.spec.speed);
    let result = run_ticks(session, s.experiment.dt, &mut role, &mut ports);
    summary.ticks = ports.last_tick;
    summary.timing = result?;
    ports.csv.close()?;
    summary.controller = Some(ControllerFigures {
        final_x2: role.x2().to_vec(),
        ipc_delivery_latency: ports.ipc_latency.percentiles(),
        sample_to_controller_excess: ports.excess.percentiles(),
    });
    Ok(())
}
