//! The in-process scheduler: the three roles stepped together on the dt grid, messages
//! handed over directly. This *is* the `grid` simulator — the reference every lock-step
//! run must reproduce bit for bit, because the processes run the same role code in the
//! same per-tick order.

use super::{
    ControllerRole, Delivery, NetEvent, NetInput, NetworkRole, Output, PlantInput, PlantRole,
    RoleError, TickRole,
};
use crate::link::{Direction, Fate};
use crate::ph::PortHamiltonian;
use crate::sim::{PacketRecord, RowSink, TraceLayout};
use crate::Scenario;

/// What an in-process run leaves behind besides its metrics.
#[derive(Debug)]
pub struct InProcessRun {
    /// The plant at the end of the run.
    pub plant: PlantRole,
    /// The controller at the end of the run.
    pub controller: ControllerRole,
    /// The network at the end of the run.
    pub network: NetworkRole,
    /// Every transmitted packet of the sensor channel, by seq.
    pub packets: Vec<PacketRecord>,
    /// Every transmitted packet of the actuation channel, by seq (empty when direct).
    pub actuation_packets: Vec<PacketRecord>,
}

/// Runs the loop of `s` to its end, handing the rows `sink` wants to it as they are made
/// (nothing of the run is kept but its packets). A sink that breaks cancels the run
/// ([`RoleError::Cancelled`]).
pub fn run_in_process(s: &Scenario, sink: &mut dyn RowSink) -> Result<InProcessRun, RoleError> {
    let plant_model = s.build_plant()?;
    let controller_model = s.build_controller()?;
    let layout = TraceLayout::new(&plant_model, &controller_model);
    let n1 = plant_model.state_dim();
    let x0 = &s.experiment.x0;
    let mut controller = ControllerRole::new(s, controller_model, &x0[n1..]);
    let initial = controller.current_output(0);
    let mut plant = PlantRole::new(s, plant_model, &x0[..n1], initial)?;
    let mut network = NetworkRole::new(s);
    let dt = s.experiment.dt;
    let last = plant.last_tick();

    let networked_actuation = s.actuation.is_some();
    let mut samples = Vec::with_capacity(1);
    let mut events = Vec::new();
    let mut outputs: Vec<Output> = Vec::with_capacity(1);
    let mut packets: Vec<PacketRecord> = Vec::new();
    let mut actuation_packets: Vec<PacketRecord> = Vec::new();
    let mut row = Vec::new();
    let mut network_next = network.next_active_tick(0);
    for k in 0..=last {
        // What tick k emits depends on the states at k only.
        plant.begin(k, &mut samples)?;
        controller.begin(k, &mut outputs)?;
        let offered = !samples.is_empty() || (networked_actuation && !outputs.is_empty());
        for sample in samples.drain(..) {
            network.accept(NetInput::Sensor(sample))?;
        }
        if networked_actuation {
            for o in &outputs {
                network.accept(NetInput::Actuation(*o))?;
            }
        }
        debug_assert!(network.ready(k));
        // The network acts only at its active ticks (a sampling tick, a release, a loss to
        // report), as the network process's lock-step loop does: between them its apply
        // releases nothing, and skipping it saves a sixth of a tick's work.
        if offered || k >= network_next {
            network.apply(k, &mut events)?;
            network_next = network.next_active_tick(k + 1);
        }
        for e in events.drain(..) {
            if let NetEvent::Released(direction, p, fate) = e {
                let record = PacketRecord::released(&p, fate, k as f64 * dt);
                match direction {
                    Direction::Sensor => {
                        packets.push(record);
                        if fate == Fate::Applied {
                            controller.accept(Delivery::Packet(p))?;
                        }
                    }
                    Direction::Actuation => {
                        actuation_packets.push(record);
                        if fate == Fate::Applied {
                            plant.accept(PlantInput::Actuation(Delivery::Packet(p)))?;
                        }
                    }
                }
            }
        }
        controller.accept(Delivery::Horizon(k + 1))?;
        if networked_actuation {
            plant.accept(PlantInput::Actuation(Delivery::Horizon(k + 1)))?;
        }
        for o in outputs.drain(..) {
            plant.accept(PlantInput::Output(o))?;
        }
        plant.apply(k, &mut samples)?;
        controller.apply(k, &mut outputs)?;
        if sink.wants(k) {
            layout.merged_row(
                &mut row,
                k as f64 * dt,
                plant.x1(),
                controller.x2(),
                plant.u1(),
                controller.u2(),
                plant.energy(),
            );
            if sink.row(k, &row).is_break() {
                return Err(RoleError::Cancelled);
            }
        }
        if k < last {
            plant.step(k)?;
            controller.step(k)?;
        }
    }
    packets.extend(network.link().in_flight().map(PacketRecord::in_flight));
    packets.sort_by_key(|p| p.seq);
    if let Some(l) = network.actuation_link() {
        actuation_packets.extend(l.in_flight().map(PacketRecord::in_flight));
        actuation_packets.sort_by_key(|p| p.seq);
    }
    Ok(InProcessRun {
        plant,
        controller,
        network,
        packets,
        actuation_packets,
    })
}
