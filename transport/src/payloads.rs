//! The `#[repr(C)]` messages the processes exchange over iceoryx2 shared memory. Fixed
//! sizes (no heap, no pointers) so they can be loaned and sent without copies.

use iceoryx2::prelude::ZeroCopySend;

/// Largest port dimension m a payload carries (the core's).
pub const MAX_PORT: usize = hamnet::roles::MAX_PORT;
/// Controller outputs per batch message.
pub const BATCH: usize = 64;

/// A process announces itself at the start barrier.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct Hello {
    /// [`crate::Role`] as u32.
    pub role: u32,
    /// Pid of the announcing process (watched for liveness by its peers).
    pub pid: u32,
    /// SHA-256 of the canonical scenario.
    pub scenario_hash: [u8; 32],
    /// [`crate::Mode`] as u32.
    pub mode: u32,
    /// Dimension of `offer_port` (0 when the role offers nothing).
    pub offer_dim: u32,
    /// Speed factor × 1e6 (realtime), so peers agree on it exactly.
    pub speed_micro: u64,
    /// CLOCK_MONOTONIC when the process was ready, ns.
    pub ready_ns: u64,
    /// What the role tells its peers at the start: the controller its y2(0) …
    pub offer_port: [f64; MAX_PORT],
    /// … and its H2(0), which the plant holds until the first output arrives.
    pub offer_energy: f64,
}

/// What a role tells its peers at the start barrier, so that no role needs to build
/// another role's model.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Offer {
    /// A port vector (the controller: y2(0)).
    pub port: hamnet::roles::Port,
    /// An energy (the controller: H2(0)).
    pub energy: f64,
}

/// plant → network: y1 sampled at tick `tick` (= sample_index · h/dt).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct SampleMsg {
    /// Index ℓ of the sampling instant ℓh.
    pub sample_index: u64,
    /// Grid tick of the sampling instant (ticks of dt).
    pub tick: u64,
    /// Time of the sampling instant ℓh, s.
    pub t: f64,
    /// CLOCK_MONOTONIC at publication, ns (for IPC latency).
    pub sent_ns: u64,
    /// Port dimension: how many entries of `y1` are in use.
    pub m: u32,
    /// Explicit padding (always 0), so that no byte of the message is uninitialised.
    pub _pad: u32,
    /// The sampled plant output y1, zero-padded to [`MAX_PORT`].
    pub y1: [f64; MAX_PORT],
}

/// What a network message carries.
pub mod net_kind {
    /// A packet to apply at `apply_tick`.
    pub const DELIVERY: u32 = 0;
    /// A promise: every delivery with apply tick < `horizon_tick` has been sent (on both
    /// channels).
    pub const HORIZON: u32 = 1;
    /// An actuation packet (ŷ2) for the plant to apply at `apply_tick`.
    pub const ACTUATION_DELIVERY: u32 = 2;
}

/// network → controller.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct NetMsg {
    /// What the message carries: a [`net_kind`] constant.
    pub kind: u32,
    /// Port dimension: how many entries of `y` are in use (0 in a horizon).
    pub m: u32,
    /// Index of the transmission (0 for the first packet).
    pub seq: u64,
    /// Index ℓ of the sampling instant ℓh the packet carries.
    pub sample_index: u64,
    /// Lock-step: the grid tick at which the controller applies it.
    pub apply_tick: u64,
    /// Horizon: every delivery with an earlier apply tick has been sent (0 in a delivery;
    /// a horizon of 0 is the realtime network's heartbeat).
    pub horizon_tick: u64,
    /// Time of the sampling instant, s.
    pub t_sample: f64,
    /// Requested delay τ, s.
    pub delay: f64,
    /// Requested delivery time t_sample + τ, s.
    pub t_arrival: f64,
    /// CLOCK_MONOTONIC at publication, ns.
    pub sent_ns: u64,
    /// CLOCK_MONOTONIC when the sample behind it was published by the plant, ns.
    pub sample_sent_ns: u64,
    /// The sampled y1, zero-padded to [`MAX_PORT`].
    pub y: [f64; MAX_PORT],
}

impl NetMsg {
    /// The packet a delivery message carries (sensor or actuation), as the core's
    /// [`hamnet::link::Packet`].
    pub fn packet(&self) -> hamnet::link::Packet {
        let m = (self.m as usize).min(self.y.len());
        hamnet::link::Packet {
            seq: self.seq,
            sample_index: self.sample_index,
            t_sample: self.t_sample,
            delay: self.delay,
            t_arrival: self.t_arrival,
            apply_tick: self.apply_tick,
            y: hamnet::link::PortValues::from_slice(&self.y[..m]),
            lost: false,
        }
    }
}

/// Subscriber buffer of the outputs service for a run with `steps_per_sample` ticks per
/// sampling period: every subscriber (the plant; the network, with networked actuation)
/// asks for the same, so whichever process creates the service, the others can open it.
pub fn outputs_buffer(steps_per_sample: u64) -> usize {
    (2 * (steps_per_sample as usize).div_ceil(BATCH) + 8).max(256)
}

/// controller → plant: y2 and H2 for `count` consecutive ticks from `first_tick`.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct OutputBatch {
    /// Grid tick of the first entry.
    pub first_tick: u64,
    /// Entries in use (at most [`BATCH`]); the entries after them are not read (they may
    /// hold an earlier batch's values).
    pub count: u32,
    /// Port dimension: how many entries of each `y2` are in use.
    pub m: u32,
    /// CLOCK_MONOTONIC at publication, ns.
    pub sent_ns: u64,
    /// Controller output y2 of tick `first_tick + i`, zero-padded to [`MAX_PORT`].
    pub y2: [[f64; MAX_PORT]; BATCH],
    /// Controller energy H2 of tick `first_tick + i`.
    pub h2: [f64; BATCH],
}

impl OutputBatch {
    /// A batch with no entries yet, from `first_tick`, for port dimension `m`.
    pub fn empty(first_tick: u64, m: usize) -> Self {
        Self {
            first_tick,
            count: 0,
            m: m as u32,
            sent_ns: 0,
            y2: [[0.0; MAX_PORT]; BATCH],
            h2: [0.0; BATCH],
        }
    }
}

/// What a control message says.
pub mod control_kind {
    /// Stop now: a user interrupt (Ctrl-C / SIGTERM) in the sender.
    pub const INTERRUPTED: u32 = 1;
    /// Stop now: the sender failed (reason attached).
    pub const FAILED: u32 = 2;
    /// Not a stop: the sender completed its part and is about to exit (its pid going away
    /// is then no failure).
    pub const DONE: u32 = 3;
}

/// Any process → all: stop the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
pub struct Control {
    /// What the message says: a [`control_kind`] constant.
    pub kind: u32,
    /// The sender's [`crate::Role`] as u32.
    pub role: u32,
    /// Bytes of `reason` in use.
    pub reason_len: u32,
    /// Why (UTF-8), cut at a char boundary to fit 200 bytes.
    pub reason: [u8; 200],
}

impl Control {
    /// A message of `kind` from `role` (as u32); `reason` is cut to at most 200 bytes, at
    /// a char boundary.
    pub fn new(kind: u32, role: u32, reason: &str) -> Self {
        let mut buf = [0u8; 200];
        let bytes = reason.as_bytes();
        let mut n = bytes.len().min(buf.len());
        while !reason.is_char_boundary(n) {
            n -= 1;
        }
        buf[..n].copy_from_slice(&bytes[..n]);
        Self {
            kind,
            role,
            reason_len: n as u32,
            reason: buf,
        }
    }

    /// The reason as text.
    pub fn reason(&self) -> String {
        String::from_utf8_lossy(&self.reason[..self.reason_len as usize]).into_owned()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_control_reason_survives_the_round_trip_and_is_cut_at_a_char_boundary() {
        assert_eq!(Control::new(2, 1, "plant died").reason(), "plant died");
        let long = "é".repeat(150);
        let c = Control::new(2, 1, &long);
        assert!(c.reason().chars().all(|ch| ch == 'é'));
        assert_eq!(c.reason().len(), 200);
    }

    #[test]
    fn no_payload_has_implicit_padding_so_every_byte_is_initialised() {
        use std::mem::size_of;
        let fields = |sizes: &[usize]| sizes.iter().sum::<usize>();
        assert_eq!(
            size_of::<Hello>(),
            fields(&[4, 4, 32, 4, 4, 8, 8, 8 * MAX_PORT, 8])
        );
        assert_eq!(
            size_of::<SampleMsg>(),
            fields(&[8, 8, 8, 8, 4, 4, 8 * MAX_PORT])
        );
        assert_eq!(
            size_of::<NetMsg>(),
            fields(&[4, 4, 8, 8, 8, 8, 8, 8, 8, 8, 8, 8 * MAX_PORT])
        );
        assert_eq!(
            size_of::<OutputBatch>(),
            fields(&[8, 4, 4, 8, 8 * MAX_PORT * BATCH, 8 * BATCH])
        );
        assert_eq!(size_of::<Control>(), fields(&[4, 4, 4, 200]));
    }
}
