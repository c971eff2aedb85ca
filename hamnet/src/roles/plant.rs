//! The plant Σ1: integrates with step dt, emits y1 at every ℓh, holds u1 = −y2 from the
//! controller's latest output — or, when the actuation is networked, u1 = −ŷ2 from the
//! last actuation packet the network delivered (zero-order hold from its apply tick). It
//! owns no trigger and no delay, and never sees τ.

use super::{finite, Delivery, Output, PlantInput, RoleError, Sample, TickRole};
use crate::link::Packet;
use crate::ph::{Model, PortHamiltonian};
use crate::sim::PlantStepper;
use crate::Scenario;
use std::collections::VecDeque;

/// The plant's state machine.
#[derive(Debug)]
pub struct PlantRole {
    stepper: PlantStepper,
    dt: f64,
    steps_per_sample: u64,
    last_sample: u64,
    last_tick: u64,
    /// Outputs accepted and not yet used, in tick order.
    pending: VecDeque<Output>,
    /// The tick of the newest accepted output.
    newest: Option<u64>,
    /// The output in use (y2, H2) and u1 = −y2 (−ŷ2 when the actuation is networked).
    held: Output,
    u1: Vec<f64>,
    y1: Vec<f64>,
    /// Networked actuation: packets delivered and not yet applied, and the network's
    /// horizon (every delivery taking effect before it has been accepted).
    actuation: Option<(std::collections::VecDeque<Packet>, u64)>,
}

impl PlantRole {
    /// The plant of `s`, from x1(0) = `x1`, holding `initial` (the controller's y2(0),
    /// H2(0), told at the start barrier) until its first output arrives.
    pub fn new(s: &Scenario, plant: Model, x1: &[f64], initial: Output) -> Result<Self, RoleError> {
        let m = plant.port_dim();
        Ok(Self {
            stepper: PlantStepper::new(plant, s.metric()?, x1),
            dt: s.experiment.dt,
            steps_per_sample: s.steps_per_sample(),
            last_sample: s.last_sample(),
            last_tick: s.ticks(),
            pending: VecDeque::new(),
            newest: None,
            held: initial,
            u1: initial.y2.as_slice().iter().map(|v| -v).collect(),
            y1: vec![0.0; m],
            actuation: s.actuation.as_ref().map(|_| (VecDeque::new(), 0)),
        })
    }

    fn accept_output(&mut self, output: Output) -> Result<(), RoleError> {
        if self.newest.is_some_and(|n| output.tick <= n) {
            return Err(RoleError::Protocol(format!(
                "controller output for tick {} arrived after tick {}",
                output.tick,
                self.newest.unwrap_or(0)
            )));
        }
        self.newest = Some(output.tick);
        self.pending.push_back(output);
        Ok(())
    }

    fn accept_actuation(&mut self, d: Delivery) -> Result<(), RoleError> {
        let Some((pending, horizon)) = self.actuation.as_mut() else {
            return Err(RoleError::Protocol(
                "an actuation delivery, but the actuation is direct".into(),
            ));
        };
        match d {
            Delivery::Horizon(h) => *horizon = (*horizon).max(h),
            Delivery::Packet(p) => {
                if pending.back().is_some_and(|l| p.apply_tick < l.apply_tick) {
                    return Err(RoleError::Protocol(format!(
                        "actuation delivery {} for tick {} arrived after a later one",
                        p.seq, p.apply_tick
                    )));
                }
                pending.push_back(p);
            }
        }
        Ok(())
    }

    /// x1 now.
    pub fn x1(&self) -> &[f64] {
        self.stepper.x1()
    }

    /// u1 = −y2 in use.
    pub fn u1(&self) -> &[f64] {
        &self.u1
    }

    /// H1(x1) now.
    pub fn energy(&self) -> f64 {
        self.stepper.system().hamiltonian(self.stepper.x1())
    }

    /// (ISE, IAE, ITAE) so far.
    pub fn indices(&self) -> [f64; 3] {
        self.stepper.indices()
    }

    /// The plant model.
    pub fn model(&self) -> &Model {
        self.stepper.system()
    }
}

impl TickRole for PlantRole {
    type Input = PlantInput;
    type Output = Sample;

    fn last_tick(&self) -> u64 {
        self.last_tick
    }

    fn begin(&mut self, k: u64, out: &mut Vec<Sample>) -> Result<(), RoleError> {
        if k % self.steps_per_sample == 0 && k / self.steps_per_sample <= self.last_sample {
            self.stepper.output(&mut self.y1);
            out.push(Sample {
                index: k / self.steps_per_sample,
                tick: k,
                t: k as f64 * self.dt,
                y: super::Port::from_slice(&self.y1),
            });
        }
        Ok(())
    }

    /// Outputs must come in increasing tick order. A realtime plant may miss some (it
    /// holds the latest, and a loaded machine can overflow its inbox); in lock-step the
    /// protocol delivers every tick, and a gap would show as a run that is not
    /// bit-identical to the reference.
    fn accept(&mut self, input: PlantInput) -> Result<(), RoleError> {
        match input {
            PlantInput::Output(o) => self.accept_output(o),
            PlantInput::Actuation(d) => self.accept_actuation(d),
        }
    }

    /// The controller's output of k (its H2, and its y2 when the actuation is direct) and,
    /// with networked actuation, the network's horizon past k.
    fn ready(&self, k: u64) -> bool {
        self.newest.is_some_and(|n| n >= k) && self.actuation.as_ref().is_none_or(|(_, h)| *h > k)
    }

    fn progress(&self, _k: u64) -> Option<Sample> {
        None
    }

    /// Holds the newest output with tick ≤ k (in lock-step: exactly the output of k) and,
    /// with networked actuation, every actuation packet that takes effect at or before k.
    fn apply(&mut self, k: u64, _out: &mut Vec<Sample>) -> Result<(), RoleError> {
        let mut changed = false;
        while self.pending.front().is_some_and(|o| o.tick <= k) {
            self.held = self.pending.pop_front().expect("front exists");
            changed = true;
        }
        let t = k as f64 * self.dt;
        if changed {
            finite(self.held.y2.as_slice(), "controller output y2 =", t)?;
            finite(&[self.held.h2], "controller energy H2 =", t)?;
        }
        match self.actuation.as_mut() {
            None if changed => {
                for (u, v) in self.u1.iter_mut().zip(self.held.y2.as_slice()) {
                    *u = -v;
                }
            }
            None => {}
            Some((pending, _)) => {
                while pending.front().is_some_and(|p| p.apply_tick <= k) {
                    let p = pending.pop_front().expect("front exists");
                    finite(&p.y, "delivered actuation sample y2 =", t)?;
                    for (u, v) in self.u1.iter_mut().zip(&p.y) {
                        *u = -v;
                    }
                }
            }
        }
        Ok(())
    }

    fn step(&mut self, k: u64) -> Result<(), RoleError> {
        let t = k as f64 * self.dt;
        self.stepper.step(t, &self.u1, self.held.h2, self.dt);
        finite(self.stepper.x1(), "plant state", t + self.dt)?;
        finite(
            &self.stepper.indices(),
            "performance indices (ISE, IAE, ITAE) =",
            t + self.dt,
        )
    }
}
