//! The controller Σ2: integrates with step dt, holds u2 = ŷ1 from the last packet the
//! network delivered (zero-order hold, from the packet's apply tick), emits y2 and H2
//! every tick. It never sees τ: only apply ticks.

use super::{finite, Delivery, Output, Port, RoleError, TickRole};
use crate::link::Packet;
use crate::ph::{Model, PortHamiltonian};
use crate::sim::ControllerStepper;
use crate::Scenario;
use std::collections::VecDeque;

/// The controller's state machine.
#[derive(Debug)]
pub struct ControllerRole {
    stepper: ControllerStepper,
    dt: f64,
    last_tick: u64,
    /// Delivered packets not yet applied, in apply-tick order.
    pending: VecDeque<Packet>,
    /// Every delivery taking effect before this tick has been accepted.
    horizon: u64,
    y_hat: Vec<f64>,
    y2: Vec<f64>,
}

impl ControllerRole {
    /// The controller of `s` from x2(0) = `x2`, holding ŷ1 = 0 until the first packet.
    pub fn new(s: &Scenario, controller: Model, x2: &[f64]) -> Self {
        let m = controller.port_dim();
        Self {
            stepper: ControllerStepper::new(controller, x2),
            dt: s.experiment.dt,
            last_tick: s.ticks(),
            pending: VecDeque::new(),
            horizon: 0,
            y_hat: vec![0.0; m],
            y2: vec![0.0; m],
        }
    }

    /// y2 and H2 at the current state (what the plant holds before the first output).
    pub fn current_output(&mut self, tick: u64) -> Output {
        self.stepper.output(&mut self.y2);
        Output {
            tick,
            y2: Port::from_slice(&self.y2),
            h2: self.stepper.energy(),
        }
    }

    /// x2 now.
    pub fn x2(&self) -> &[f64] {
        self.stepper.x2()
    }

    /// u2 = ŷ1 in use.
    pub fn u2(&self) -> &[f64] {
        &self.y_hat
    }
}

impl TickRole for ControllerRole {
    type Input = Delivery;
    type Output = Output;

    fn last_tick(&self) -> u64 {
        self.last_tick
    }

    /// y2(k) and H2(k) depend on x2(k) only: emitted before the deliveries of k are known.
    fn begin(&mut self, k: u64, out: &mut Vec<Output>) -> Result<(), RoleError> {
        let o = self.current_output(k);
        out.push(o);
        Ok(())
    }

    fn accept(&mut self, input: Delivery) -> Result<(), RoleError> {
        match input {
            Delivery::Horizon(h) => self.horizon = self.horizon.max(h),
            Delivery::Packet(p) => {
                if let Some(last) = self.pending.back() {
                    if p.apply_tick < last.apply_tick {
                        return Err(RoleError::Protocol(format!(
                            "delivery {} for tick {} arrived after one for tick {}",
                            p.seq, p.apply_tick, last.apply_tick
                        )));
                    }
                }
                self.pending.push_back(p);
            }
        }
        Ok(())
    }

    fn ready(&self, k: u64) -> bool {
        self.horizon > k
    }

    fn progress(&self, _k: u64) -> Option<Output> {
        None
    }

    /// Holds every packet that takes effect at or before k, in the order delivered.
    fn apply(&mut self, k: u64, _out: &mut Vec<Output>) -> Result<(), RoleError> {
        while self.pending.front().is_some_and(|p| p.apply_tick <= k) {
            let p = self.pending.pop_front().expect("front exists");
            finite(&p.y, "delivered sample", k as f64 * self.dt)?;
            self.y_hat.copy_from_slice(&p.y);
        }
        Ok(())
    }

    fn step(&mut self, k: u64) -> Result<(), RoleError> {
        let t = k as f64 * self.dt;
        self.stepper.step(t, &self.y_hat, self.dt);
        finite(self.stepper.x2(), "controller state", t + self.dt)
    }
}
