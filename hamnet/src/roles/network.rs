//! The network: the only role that runs the trigger and injects delay. It offers each
//! sample to the [`NetworkLink`] (trigger, delay, delay line) and releases packets as
//! they become due; what happens to a packet is decided in `link.rs`, not here.

use super::{finite, EventRole, NetEvent, RoleError, Sample, TickRole};
use crate::link::{Fate, NetworkLink, Packet};
use crate::Scenario;

/// The network's state machine.
#[derive(Debug)]
pub struct NetworkRole {
    link: NetworkLink,
    steps_per_sample: u64,
    last_sample: u64,
    last_tick: u64,
    t_end: f64,
    /// Index of the next sample expected.
    next_sample: u64,
    /// Packets lost when they were sent, not yet reported (as `Released(p, Lost)`).
    lost: Vec<Packet>,
}

impl NetworkRole {
    /// The network of `s` on the dt grid.
    pub fn new(s: &Scenario) -> Self {
        Self {
            link: crate::sim::link_for(
                s,
                crate::link::Timing::Grid {
                    dt: s.experiment.dt,
                },
            ),
            steps_per_sample: s.steps_per_sample(),
            last_sample: s.last_sample(),
            last_tick: s.ticks(),
            t_end: s.experiment.duration,
            next_sample: 0,
            lost: Vec::new(),
        }
    }

    /// The link (counters, packets still in flight).
    pub fn link(&self) -> &NetworkLink {
        &self.link
    }

    fn offer(&mut self, sample: Sample) -> Result<(), RoleError> {
        if sample.index != self.next_sample {
            return Err(RoleError::Protocol(format!(
                "sample {} arrived, expected {}",
                sample.index, self.next_sample
            )));
        }
        finite(sample.y.as_slice(), "sampled y1 =", sample.t)?;
        self.next_sample += 1;
        let sent = self
            .link
            .on_sample(sample.index, sample.tick, sample.t, sample.y.as_slice());
        if let Some(p) = sent.filter(|p| p.lost) {
            self.lost.push(p);
        }
        Ok(())
    }

    fn report_lost(&mut self, out: &mut Vec<NetEvent>) {
        out.extend(
            self.lost
                .drain(..)
                .map(|p| NetEvent::Released(p, Fate::Lost)),
        );
    }

    fn release_through_tick(&mut self, k: u64, out: &mut Vec<NetEvent>) {
        self.report_lost(out);
        let _ = self.link.release_through_tick(k, |p, fate| {
            out.push(NetEvent::Released(p.clone(), fate));
            Ok::<_, ()>(())
        });
    }
}

impl TickRole for NetworkRole {
    type Input = Sample;
    type Output = NetEvent;

    fn last_tick(&self) -> u64 {
        self.last_tick
    }

    fn begin(&mut self, _k: u64, _out: &mut Vec<NetEvent>) -> Result<(), RoleError> {
        Ok(())
    }

    fn accept(&mut self, sample: Sample) -> Result<(), RoleError> {
        self.offer(sample)
    }

    /// At a sampling tick the sample must be in; other ticks need nothing.
    fn ready(&self, k: u64) -> bool {
        let sampling =
            k % self.steps_per_sample == 0 && k / self.steps_per_sample <= self.last_sample;
        !sampling || self.next_sample > k / self.steps_per_sample
    }

    fn progress(&self, k: u64) -> Option<NetEvent> {
        Some(NetEvent::Horizon(k))
    }

    fn apply(&mut self, k: u64, out: &mut Vec<NetEvent>) -> Result<(), RoleError> {
        self.release_through_tick(k, out);
        Ok(())
    }

    fn step(&mut self, _k: u64) -> Result<(), RoleError> {
        Ok(())
    }
}

impl EventRole for NetworkRole {
    type Output = NetEvent;

    fn awaiting_input(&self) -> bool {
        self.next_sample <= self.last_sample
    }

    /// The arrival time of the next packet in flight, if it arrives within the run (or
    /// now, when a lost packet is still to be reported).
    fn next_due(&self) -> Option<f64> {
        if let Some(p) = self.lost.first() {
            return Some(p.t_sample);
        }
        self.link
            .next_in_flight()
            .map(|p| p.t_arrival)
            .filter(|t| *t <= self.t_end)
    }

    fn release_due(&mut self, t: f64, out: &mut Vec<NetEvent>) -> Result<(), RoleError> {
        self.report_lost(out);
        let t_end = self.t_end;
        let _ = self.link.release_through_time(t.min(t_end), |p, fate| {
            out.push(NetEvent::Released(p.clone(), fate));
            Ok::<_, ()>(())
        });
        Ok(())
    }

    fn finished(&self) -> bool {
        self.next_sample > self.last_sample && self.next_due().is_none()
    }
}
