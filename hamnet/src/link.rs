//! The network between the plant's sampler and the controller: trigger gate, delay and
//! stale-packet discard. The simulator and the `network` process both use this type, so
//! the decision of what is sent, when it arrives and what is dropped exists once.

use crate::delay::DelayGenerator;
use crate::trigger::Trigger;

/// A transmitted sample on its way to the controller.
#[derive(Debug, Clone, PartialEq)]
pub struct Packet {
    /// Index of the transmission (0 for the first packet).
    pub seq: u64,
    /// Index ℓ of the sampling instant ℓh.
    pub sample_index: u64,
    pub t_sample: f64,
    /// Requested delay τ.
    pub delay: f64,
    /// t_sample + τ.
    pub t_arrival: f64,
    pub y: Vec<f64>,
}

/// Counters of the link.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct LinkStats {
    pub samples: u64,
    pub transmissions: u64,
    pub delivered: u64,
    pub dropped_stale: u64,
}

#[derive(Debug, Clone)]
pub struct NetworkLink {
    trigger: Trigger,
    delays: DelayGenerator,
    first_packet_undelayed: bool,
    drop_stale: bool,
    held_seq: Option<u64>,
    stats: LinkStats,
}

impl NetworkLink {
    pub fn new(
        trigger: Trigger,
        delays: DelayGenerator,
        first_packet_undelayed: bool,
        drop_stale: bool,
    ) -> Self {
        Self {
            trigger,
            delays,
            first_packet_undelayed,
            drop_stale,
            held_seq: None,
            stats: LinkStats::default(),
        }
    }

    /// Offers the sample y taken at ℓh; returns the packet when the trigger sends it.
    /// The first packet is not delayed when `first_packet_undelayed` (no delay is drawn
    /// for it, so the delay stream of the later packets does not depend on the flag).
    pub fn on_sample(&mut self, sample_index: u64, t_sample: f64, y: &[f64]) -> Option<Packet> {
        self.stats.samples += 1;
        if !self.trigger.decide(y) {
            return None;
        }
        let seq = self.stats.transmissions;
        self.stats.transmissions += 1;
        let delay = if seq == 0 && self.first_packet_undelayed {
            0.0
        } else {
            self.delays.next_delay()
        };
        Some(Packet {
            seq,
            sample_index,
            t_sample,
            delay,
            t_arrival: t_sample + delay,
            y: y.to_vec(),
        })
    }

    /// A packet reaches the controller. Returns whether it is applied: with `drop_stale`,
    /// a packet older than the one already held is discarded.
    pub fn on_arrival(&mut self, packet: &Packet) -> bool {
        if self.drop_stale && self.held_seq.is_some_and(|held| packet.seq < held) {
            self.stats.dropped_stale += 1;
            return false;
        }
        self.held_seq = Some(self.held_seq.map_or(packet.seq, |h| h.max(packet.seq)));
        self.stats.delivered += 1;
        true
    }

    pub fn stats(&self) -> LinkStats {
        self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::delay::DelayModel;
    use nalgebra::DMatrix;

    fn link(model: DelayModel, undelayed: bool, drop_stale: bool) -> NetworkLink {
        NetworkLink::new(
            Trigger::new(0.0, DMatrix::from_element(1, 1, 1.0)),
            DelayGenerator::new(model, 1),
            undelayed,
            drop_stale,
        )
    }

    #[test]
    fn the_first_packet_can_arrive_undelayed() {
        let mut l = link(DelayModel::Constant(0.1), true, true);
        assert_eq!(l.on_sample(0, 0.0, &[1.0]).unwrap().t_arrival, 0.0);
        assert_eq!(l.on_sample(1, 0.2, &[1.0]).unwrap().t_arrival, 0.2 + 0.1);
        let mut l = link(DelayModel::Constant(0.1), false, true);
        assert_eq!(l.on_sample(0, 0.0, &[1.0]).unwrap().t_arrival, 0.1);
    }

    #[test]
    fn an_overtaken_packet_is_dropped_only_when_asked() {
        let mut l = link(DelayModel::Replay(vec![0.5, 0.1]), false, true);
        let a = l.on_sample(0, 0.0, &[1.0]).unwrap(); // arrives 0.5
        let b = l.on_sample(1, 0.2, &[2.0]).unwrap(); // arrives 0.3
        assert!(l.on_arrival(&b));
        assert!(!l.on_arrival(&a));
        assert_eq!(l.stats().dropped_stale, 1);
        assert_eq!(l.stats().delivered, 1);

        let mut l = link(DelayModel::Replay(vec![0.5, 0.1]), false, false);
        let a = l.on_sample(0, 0.0, &[1.0]).unwrap();
        let b = l.on_sample(1, 0.2, &[2.0]).unwrap();
        assert!(l.on_arrival(&b) && l.on_arrival(&a));
        assert_eq!(l.stats().delivered, 2);
    }
}
