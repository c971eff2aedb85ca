//! What the roles say to each other. Fixed sizes (no heap in the per-tick messages), so a
//! scheduler can copy them into shared memory unchanged.

use crate::link::{Direction, Fate, Packet};

/// Largest port dimension m the roles carry.
pub const MAX_PORT: usize = 4;

/// A port vector (y1, y2) of dimension m ≤ [`MAX_PORT`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Port {
    len: usize,
    values: [f64; MAX_PORT],
}

impl Port {
    /// Copies `v` (at most [`MAX_PORT`] values; the scenario validation guarantees it).
    pub fn from_slice(v: &[f64]) -> Self {
        let mut values = [0.0; MAX_PORT];
        values[..v.len()].copy_from_slice(v);
        Self {
            len: v.len(),
            values,
        }
    }

    /// The m values.
    pub fn as_slice(&self) -> &[f64] {
        &self.values[..self.len]
    }

    /// All [`MAX_PORT`] slots (unused ones are 0), for fixed-size payloads.
    pub fn padded(&self) -> [f64; MAX_PORT] {
        self.values
    }
}

/// plant → network: y1 sampled at tick `tick` = ℓ·h/dt.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// ℓ.
    pub index: u64,
    /// The grid tick of ℓh.
    pub tick: u64,
    /// ℓh.
    pub t: f64,
    /// y1(ℓh).
    pub y: Port,
}

/// controller → plant: y2 and H2 at tick `tick`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Output {
    /// The grid tick.
    pub tick: u64,
    /// y2(x2(tick)).
    pub y2: Port,
    /// H2(x2(tick)), for the plant's metric.
    pub h2: f64,
}

/// What the network emits.
#[derive(Debug, Clone, PartialEq)]
pub enum NetEvent {
    /// A packet released from the delay line of a channel with its fate; applied ones go
    /// to the controller (sensor) or the plant (actuation), every one goes into the
    /// channel's packet log.
    Released(Direction, Packet, Fate),
    /// Every packet that takes effect before this tick has been released.
    Horizon(u64),
}

/// What the network receives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NetInput {
    /// plant → network: a sample of y1.
    Sensor(Sample),
    /// controller → network: y2 at a tick (only actuation sampling ticks are offered to
    /// the actuation channel; other ticks are ignored).
    Actuation(Output),
}

/// What the plant receives.
#[derive(Debug, Clone, PartialEq)]
pub enum PlantInput {
    /// controller → plant: y2 and H2 of a tick (u1 = −y2 when the actuation is direct;
    /// H2 for the metric in any case).
    Output(Output),
    /// network → plant: an actuation packet or horizon (actuation channel only).
    Actuation(Delivery),
}

/// network → controller (sensor channel) or network → plant (actuation channel).
#[derive(Debug, Clone, PartialEq)]
pub enum Delivery {
    /// A packet to hold from its apply tick on.
    Packet(Packet),
    /// Every delivery taking effect before this tick has been sent.
    Horizon(u64),
}
