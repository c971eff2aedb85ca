//! What happens to a packet: the network between the plant's sampler and the controller.
//!
//! This file is the single owner of "what is transmitted, when it arrives, in which order
//! arrivals are applied and what is dropped as stale". The piecewise simulators
//! (`exact`, `rk4`), the grid simulator and the `network` process all go through
//! [`NetworkLink`]; none of them keeps a queue of its own.
//!
//! A packet's life:
//! 1. **Sampled and offered** ([`NetworkLink::on_sample`]): the trigger decides whether the
//!    sample is transmitted. Not transmitted: nothing else happens.
//! 2. **Lost or delayed**: a transmitted packet draws τ from the seeded delay model (the first
//!    packet is undelayed when the scenario says so, and then draws nothing, so the delay
//!    stream of later packets does not depend on that flag). It arrives at t_sample + τ.
//!    On the dt grid it takes effect at the first grid tick ≥ t_sample + τ
//!    ([`arrival_tick`]). It then draws its loss from the seeded loss model (own stream;
//!    the undelayed first packet draws no loss either): a lost packet never enters the
//!    line ([`Fate::Lost`]). With acknowledgements (`ack`), the sensor learns of the loss
//!    before its next sample and its trigger compares against the last delivered value;
//!    without, it keeps believing the lost value arrived.
//! 3. **In flight** in the [`DelayLine`], ordered by **(apply tick, arrival time, seq)**.
//!    In continuous time every apply tick is 0, so the order is (arrival time, seq).
//! 4. **Released** in that order ([`NetworkLink::release_through_tick`] on the grid,
//!    [`NetworkLink::release_through_time`] in continuous time), and only then judged by
//!    the **stale rule**: with `drop_stale`, a packet whose seq is below that of a packet
//!    already applied is dropped (it was overtaken). Everything else is applied: the
//!    controller holds it (zero-order hold).
//!
//! Because the order and the stale rule are applied here and only here, two packets that
//! become due in the same grid tick are applied identically by the grid simulator and
//! by a lock-step run, whatever order they were sent in.

use crate::delay::DelayGenerator;
use crate::loss::{LossGenerator, LossModel};
use crate::trigger::Trigger;
use std::cmp::Ordering;
use std::collections::VecDeque;

/// A port vector carried by a packet: inline up to four ports (a packet is made per
/// transmission and copied into the delay line: two allocations each as a `Vec`).
pub type PortValues = smallvec::SmallVec<[f64; 4]>;

/// A transmitted sample on its way to the controller.
#[derive(Debug, Clone, PartialEq)]
pub struct Packet {
    /// Index of the transmission (0 for the first packet).
    pub seq: u64,
    /// Index ℓ of the sampling instant ℓh.
    pub sample_index: u64,
    /// Time of the sampling instant the packet carries.
    pub t_sample: f64,
    /// Requested delay τ.
    pub delay: f64,
    /// t_sample + τ.
    pub t_arrival: f64,
    /// Grid tick at which the packet takes effect (0 everywhere in continuous time).
    pub apply_tick: u64,
    /// The sampled y1.
    pub y: PortValues,
    /// Lost in the channel (never in flight, never applied).
    pub lost: bool,
}

impl Packet {
    /// The release order of the delay line: (apply tick, arrival time, seq).
    fn release_order(&self, other: &Packet) -> Ordering {
        self.apply_tick
            .cmp(&other.apply_tick)
            .then(self.t_arrival.total_cmp(&other.t_arrival))
            .then(self.seq.cmp(&other.seq))
    }
}

/// Which channel of the network a packet travels on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// Plant sampler → controller (y1): the paper's channel.
    Sensor,
    /// Controller → plant (y2), when `[actuation]` routes it through the network.
    Actuation,
}

/// What became of a released packet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fate {
    /// The controller holds it from now on.
    Applied,
    /// Overtaken by a newer packet that was applied before it: discarded.
    DroppedStale,
    /// Lost in the channel (decided when it was sent).
    Lost,
}

impl Fate {
    /// The word used in `network.csv`.
    pub fn name(self) -> &'static str {
        match self {
            Fate::Applied => "applied",
            Fate::DroppedStale => "dropped",
            Fate::Lost => "lost",
        }
    }
}

/// Counters of the link.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct LinkStats {
    /// Samples offered to the trigger.
    pub samples: u64,
    /// Samples the trigger sent.
    pub transmissions: u64,
    /// Packets applied by the controller.
    pub delivered: u64,
    /// Packets dropped as stale.
    pub dropped_stale: u64,
    /// Packets lost in the channel.
    #[serde(default)]
    pub lost: u64,
    /// Longest run of consecutive lost transmissions.
    #[serde(default)]
    pub longest_loss_burst: u64,
    /// Transmissions dropped by a shared medium's full queue (counted in `lost` too).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub overflow: u64,
}

fn is_zero(v: &u64) -> bool {
    *v == 0
}

/// How arrival instants map to the moments a packet is applied.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Timing {
    /// Applied at the arrival instant itself (the piecewise simulators).
    Continuous,
    /// Applied at the first grid tick ≥ the arrival instant (grid simulator and processes).
    Grid {
        /// The grid step.
        dt: f64,
    },
}

/// Grid tick at which a packet sent at tick `sample_tick` with delay τ takes effect:
/// the first grid time ≥ t_sample + τ (a relative 1e-9 guard absorbs rounding of τ/dt).
pub fn arrival_tick(sample_tick: u64, delay: f64, dt: f64) -> u64 {
    sample_tick + ((delay / dt) - 1e-9).ceil().max(0.0) as u64
}

/// Packets in flight, kept in release order, and the stale rule applied on release.
#[derive(Debug, Clone, Default)]
pub struct DelayLine {
    in_flight: VecDeque<Packet>,
    drop_stale: bool,
    /// Highest seq applied so far.
    held_seq: Option<u64>,
    delivered: u64,
    dropped_stale: u64,
}

impl DelayLine {
    /// An empty line; with `drop_stale`, overtaken packets are dropped on release.
    pub fn new(drop_stale: bool) -> Self {
        Self {
            drop_stale,
            ..Self::default()
        }
    }

    /// Puts a packet in flight at its place in the release order.
    pub fn push(&mut self, packet: Packet) {
        // Packets are nearly always sent in release order: after the last one, or else
        // searched for from the back.
        if self
            .in_flight
            .back()
            .is_none_or(|q| q.release_order(&packet) != Ordering::Greater)
        {
            self.in_flight.push_back(packet);
            return;
        }
        let at = self
            .in_flight
            .iter()
            .rposition(|q| q.release_order(&packet) != Ordering::Greater)
            .map_or(0, |i| i + 1);
        self.in_flight.insert(at, packet);
    }

    /// The next packet to be released, if any.
    pub fn next(&self) -> Option<&Packet> {
        self.in_flight.front()
    }

    /// Packets still in flight, in release order.
    pub fn in_flight(&self) -> impl Iterator<Item = &Packet> {
        self.in_flight.iter()
    }

    /// Releases, in release order, every packet at the front for which `due` holds, and
    /// hands each with its fate to `on_release`.
    pub fn release_while<E>(
        &mut self,
        mut due: impl FnMut(&Packet) -> bool,
        mut on_release: impl FnMut(&Packet, Fate) -> Result<(), E>,
    ) -> Result<(), E> {
        while self.in_flight.front().is_some_and(&mut due) {
            let p = self.in_flight.pop_front().expect("front exists");
            let fate = if self.drop_stale && self.held_seq.is_some_and(|held| p.seq < held) {
                self.dropped_stale += 1;
                Fate::DroppedStale
            } else {
                self.held_seq = Some(self.held_seq.map_or(p.seq, |h| h.max(p.seq)));
                self.delivered += 1;
                Fate::Applied
            };
            on_release(&p, fate)?;
        }
        Ok(())
    }
}

/// What the channel does to a transmitted packet besides delaying it.
#[derive(Debug, Clone)]
pub struct Channel {
    /// The seeded delay stream.
    pub delays: DelayGenerator,
    /// The seeded loss stream.
    pub losses: LossGenerator,
    /// The first packet arrives undelayed (and draws neither delay nor loss).
    pub first_packet_undelayed: bool,
    /// Drop packets overtaken by a newer one already applied.
    pub drop_stale: bool,
    /// The sensor learns each packet's fate (lost or not) before its next sample.
    pub ack: bool,
}

impl Channel {
    /// A lossless channel with the given delays (the paper's network).
    pub fn lossless(
        delays: DelayGenerator,
        first_packet_undelayed: bool,
        drop_stale: bool,
    ) -> Self {
        Self {
            delays,
            losses: LossGenerator::new(LossModel::None, 0),
            first_packet_undelayed,
            drop_stale,
            ack: false,
        }
    }
}

/// The network: trigger gate, delay, loss and the delay line.
#[derive(Debug, Clone)]
pub struct NetworkLink {
    trigger: Trigger,
    delays: DelayGenerator,
    losses: LossGenerator,
    first_packet_undelayed: bool,
    ack: bool,
    timing: Timing,
    line: DelayLine,
    samples: u64,
    transmissions: u64,
    lost: u64,
    loss_burst: u64,
    longest_loss_burst: u64,
    overflow: u64,
}

impl NetworkLink {
    /// A link that gates with `trigger`, passes packets through `channel` and applies them
    /// according to `timing`.
    pub fn new(trigger: Trigger, channel: Channel, timing: Timing) -> Self {
        Self {
            trigger,
            delays: channel.delays,
            losses: channel.losses,
            first_packet_undelayed: channel.first_packet_undelayed,
            ack: channel.ack,
            timing,
            line: DelayLine::new(channel.drop_stale),
            samples: 0,
            transmissions: 0,
            lost: 0,
            loss_burst: 0,
            longest_loss_burst: 0,
            overflow: 0,
        }
    }

    /// Offers a sample to the trigger; the seq of the transmission when it sends.
    fn offer(&mut self, y: &[f64]) -> Option<u64> {
        self.samples += 1;
        if !self.trigger.decide(y) {
            return None;
        }
        let seq = self.transmissions;
        self.transmissions += 1;
        Some(seq)
    }

    /// Counts a lost (or delivered) transmission; with acknowledgements the sensor's
    /// trigger forgets a lost one.
    fn record_fate(&mut self, lost: bool) {
        if lost {
            self.lost += 1;
            self.loss_burst += 1;
            self.longest_loss_burst = self.longest_loss_burst.max(self.loss_burst);
            if self.ack {
                self.trigger.revert_last_transmission();
            }
        } else {
            self.loss_burst = 0;
        }
    }

    /// Offers the sample y taken at ℓh (grid tick `sample_tick`); when the trigger sends
    /// it, the packet is returned: in flight, or marked `lost`.
    pub fn on_sample(
        &mut self,
        sample_index: u64,
        sample_tick: u64,
        t_sample: f64,
        y: &[f64],
    ) -> Option<Packet> {
        let seq = self.offer(y)?;
        let undelayed = seq == 0 && self.first_packet_undelayed;
        let delay = if undelayed {
            0.0
        } else {
            self.delays.next_delay()
        };
        let lost = !undelayed && self.losses.next_lost();
        let apply_tick = match self.timing {
            Timing::Continuous => 0,
            Timing::Grid { dt } => arrival_tick(sample_tick, delay, dt),
        };
        let packet = Packet {
            seq,
            sample_index,
            t_sample,
            delay,
            t_arrival: t_sample + delay,
            apply_tick,
            y: PortValues::from_slice(y),
            lost,
        };
        self.record_fate(lost);
        if !lost {
            self.line.push(packet.clone());
        }
        Some(packet)
    }

    /// Shared medium: the trigger and the channel's loss decide as in
    /// [`NetworkLink::on_sample`], but when the packet arrives is the medium's to say
    /// ([`NetworkLink::arrive`]): the returned packet's delay and arrival are NaN and it
    /// is not in flight yet. A lost packet still occupies the medium (it was sent).
    pub fn on_sample_via_medium(
        &mut self,
        sample_index: u64,
        t_sample: f64,
        y: &[f64],
    ) -> Option<Packet> {
        let seq = self.offer(y)?;
        let lost = self.losses.next_lost();
        self.record_fate(lost);
        Some(Packet {
            seq,
            sample_index,
            t_sample,
            delay: f64::NAN,
            t_arrival: f64::NAN,
            apply_tick: 0,
            y: PortValues::from_slice(y),
            lost,
        })
    }

    /// Shared medium: `packet` (from [`NetworkLink::on_sample_via_medium`]) reaches the
    /// controller at `t_arrival`; unless it was lost it goes in flight. Returns it with its
    /// delay and apply tick set.
    pub fn arrive(&mut self, mut packet: Packet, t_arrival: f64) -> Packet {
        packet.t_arrival = t_arrival;
        packet.delay = t_arrival - packet.t_sample;
        packet.apply_tick = match self.timing {
            Timing::Continuous => 0,
            Timing::Grid { dt } => {
                arrival_tick((packet.t_sample / dt).round() as u64, packet.delay, dt)
            }
        };
        if !packet.lost {
            self.line.push(packet.clone());
        }
        packet
    }

    /// Shared medium: the medium's full queue dropped transmission `seq` — a loss. With
    /// acknowledgements the trigger forgets it if it is still the latest transmission.
    pub fn dropped_by_medium(&mut self, seq: u64, was_lost: bool) {
        self.overflow += 1;
        if was_lost {
            // Already counted as lost in the channel.
            return;
        }
        let latest = seq + 1 == self.transmissions;
        self.lost += 1;
        self.loss_burst += 1;
        self.longest_loss_burst = self.longest_loss_burst.max(self.loss_burst);
        if self.ack && latest {
            self.trigger.revert_last_transmission();
        }
    }

    /// Grid: releases every packet that takes effect at or before `tick`.
    pub fn release_through_tick<E>(
        &mut self,
        tick: u64,
        on_release: impl FnMut(&Packet, Fate) -> Result<(), E>,
    ) -> Result<(), E> {
        self.line
            .release_while(|p| p.apply_tick <= tick, on_release)
    }

    /// Continuous time (and the realtime network): releases every packet that has arrived
    /// at or before `t`.
    pub fn release_through_time<E>(
        &mut self,
        t: f64,
        on_release: impl FnMut(&Packet, Fate) -> Result<(), E>,
    ) -> Result<(), E> {
        self.line.release_while(|p| p.t_arrival <= t, on_release)
    }

    /// The next packet to be released, if any.
    pub fn next_in_flight(&self) -> Option<&Packet> {
        self.line.next()
    }

    /// Packets still in flight, in release order.
    pub fn in_flight(&self) -> impl Iterator<Item = &Packet> {
        self.line.in_flight()
    }

    /// Counters so far.
    pub fn stats(&self) -> LinkStats {
        LinkStats {
            samples: self.samples,
            transmissions: self.transmissions,
            delivered: self.line.delivered,
            dropped_stale: self.line.dropped_stale,
            lost: self.lost,
            longest_loss_burst: self.longest_loss_burst,
            overflow: self.overflow,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::delay::DelayModel;
    use crate::loss::LossGenerator;
    use nalgebra::DMatrix;
    use proptest::prelude::*;

    fn link(model: DelayModel, undelayed: bool, drop_stale: bool, timing: Timing) -> NetworkLink {
        NetworkLink::new(
            Trigger::new(0.0, DMatrix::from_element(1, 1, 1.0)),
            Channel::lossless(DelayGenerator::new(model, 1), undelayed, drop_stale),
            timing,
        )
    }

    fn released_through_time(l: &mut NetworkLink, t: f64) -> Vec<(u64, Fate)> {
        let mut out = Vec::new();
        l.release_through_time(t, |p, f| {
            out.push((p.seq, f));
            Ok::<_, ()>(())
        })
        .unwrap();
        out
    }

    #[test]
    fn the_first_packet_can_arrive_undelayed() {
        let c = Timing::Continuous;
        let mut l = link(DelayModel::Constant(0.1), true, true, c);
        assert_eq!(l.on_sample(0, 0, 0.0, &[1.0]).unwrap().t_arrival, 0.0);
        assert_eq!(l.on_sample(1, 1, 0.2, &[1.0]).unwrap().t_arrival, 0.2 + 0.1);
        let mut l = link(DelayModel::Constant(0.1), false, true, c);
        assert_eq!(l.on_sample(0, 0, 0.0, &[1.0]).unwrap().t_arrival, 0.1);
    }

    #[test]
    fn an_overtaken_packet_is_dropped_only_when_asked() {
        let c = Timing::Continuous;
        let mut l = link(DelayModel::Replay(vec![0.5, 0.1]), false, true, c);
        l.on_sample(0, 0, 0.0, &[1.0]); // arrives 0.5
        l.on_sample(1, 1, 0.2, &[2.0]); // arrives 0.3
        let fates = released_through_time(&mut l, 1.0);
        assert_eq!(fates, [(1, Fate::Applied), (0, Fate::DroppedStale)]);
        assert_eq!((l.stats().delivered, l.stats().dropped_stale), (1, 1));

        let mut l = link(DelayModel::Replay(vec![0.5, 0.1]), false, false, c);
        l.on_sample(0, 0, 0.0, &[1.0]);
        l.on_sample(1, 1, 0.2, &[2.0]);
        let fates = released_through_time(&mut l, 1.0);
        assert_eq!(fates, [(1, Fate::Applied), (0, Fate::Applied)]);
    }

    #[test]
    fn packets_due_in_the_same_tick_are_applied_by_arrival_time_then_seq() {
        // dt = 0.1, h = 0.2 (2 ticks per sample). Packet 0 (sample tick 0, τ = 0.39)
        // arrives at 0.39, packet 1 (sample tick 2, τ = 0.15) at 0.35: both take effect
        // at tick 4. By arrival time packet 1 comes first, then packet 0 is stale.
        let g = Timing::Grid { dt: 0.1 };
        let mut l = link(DelayModel::Replay(vec![0.39, 0.15]), false, true, g);
        assert_eq!(l.on_sample(0, 0, 0.0, &[1.0]).unwrap().apply_tick, 4);
        assert_eq!(l.on_sample(1, 2, 0.2, &[2.0]).unwrap().apply_tick, 4);
        let mut fates = Vec::new();
        l.release_through_tick(3, |p, f| {
            fates.push((p.seq, f));
            Ok::<_, ()>(())
        })
        .unwrap();
        assert!(fates.is_empty(), "nothing is due before tick 4");
        l.release_through_tick(4, |p, f| {
            fates.push((p.seq, f));
            Ok::<_, ()>(())
        })
        .unwrap();
        assert_eq!(fates, [(1, Fate::Applied), (0, Fate::DroppedStale)]);
    }

    fn lossy_link(loss: LossModel, ack: bool, sigma: f64) -> NetworkLink {
        NetworkLink::new(
            Trigger::new(sigma, DMatrix::from_element(1, 1, 1.0)),
            Channel {
                delays: DelayGenerator::new(DelayModel::Uniform { min: 0.0, max: 0.1 }, 3),
                losses: LossGenerator::new(loss, 3),
                first_packet_undelayed: true,
                drop_stale: true,
                ack,
            },
            Timing::Continuous,
        )
    }

    #[test]
    fn switching_loss_on_does_not_change_the_delay_of_any_transmission() {
        // σ = 0 sends every sample, so transmission k is the same packet in both links.
        let mut clean = lossy_link(LossModel::None, false, 0.0);
        let mut lossy = lossy_link(LossModel::Bernoulli { p: 0.5 }, false, 0.0);
        let mut lost = 0;
        for l in 0..500u64 {
            let y = [(l as f64 * 0.1).sin()];
            let a = clean.on_sample(l, 0, l as f64 * 0.2, &y).unwrap();
            let b = lossy.on_sample(l, 0, l as f64 * 0.2, &y).unwrap();
            assert_eq!(a.delay.to_bits(), b.delay.to_bits(), "transmission {l}");
            lost += u64::from(b.lost);
        }
        assert!((200..300).contains(&lost), "{lost} of 500 lost at p = 0.5");
        assert_eq!(lossy.stats().lost, lost);
    }

    #[test]
    fn a_lost_packet_is_never_released_and_the_first_packet_is_never_lost() {
        let mut l = lossy_link(LossModel::Replay(vec![true]), false, 0.0);
        assert!(!l.on_sample(0, 0, 0.0, &[1.0]).unwrap().lost);
        for k in 1..5u64 {
            assert!(l.on_sample(k, 0, k as f64 * 0.2, &[1.0]).unwrap().lost);
        }
        let fates = released_through_time(&mut l, 10.0);
        assert_eq!(fates, [(0, Fate::Applied)]);
        let st = l.stats();
        assert_eq!((st.transmissions, st.delivered, st.lost), (5, 1, 4));
        assert_eq!(st.longest_loss_burst, 4);
    }

    #[test]
    fn without_ack_a_lost_packet_silences_the_trigger_and_with_ack_it_is_resent() {
        // σ = 0.25, y constant after a step: the sample after the step is sent and lost.
        // Without ack the sensor believes it arrived and never sends again; with ack it
        // compares against the delivered value and sends again at the next sample.
        let pattern = vec![true, false];
        let ys = [1.0, 0.2, 0.2, 0.2, 0.2];
        for (ack, expected) in [(false, vec![0, 1]), (true, vec![0, 1, 2])] {
            let mut l = lossy_link(LossModel::Replay(pattern.clone()), ack, 0.25);
            let sent: Vec<u64> = ys
                .iter()
                .enumerate()
                .filter_map(|(k, y)| l.on_sample(k as u64, 0, k as f64 * 0.2, &[*y]))
                .map(|p| p.sample_index)
                .collect();
            assert_eq!(sent, expected, "ack = {ack}");
        }
    }

    /// The grid's reference: all packets known up front, applied tick by tick in
    /// (tick, arrival, seq) order with the stale rule — written independently of the line.
    fn reference_fates(packets: &[(u64, f64, u64)]) -> Vec<(u64, bool)> {
        let mut sorted: Vec<_> = packets.to_vec();
        sorted.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)).then(a.2.cmp(&b.2)));
        let mut held: Option<u64> = None;
        sorted
            .into_iter()
            .map(|(_, _, seq)| {
                let stale = held.is_some_and(|h| seq < h);
                if !stale {
                    held = Some(held.map_or(seq, |h| h.max(seq)));
                }
                (seq, !stale)
            })
            .collect()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]
        /// Every ordering in which packets are pushed, and every way of slicing the
        /// releases (tick by tick, or in batches up to a horizon, as the lock-step
        /// network does), gives the grid's applied/dropped sets.
        #[test]
        fn any_push_order_and_any_release_slicing_gives_the_grids_fates(
            packets in proptest::collection::vec((0u64..40, 0.0f64..4.0), 1..24),
            order_seed in any::<u64>(),
            horizons in proptest::collection::vec(0u64..45, 0..8),
        ) {
            let packets: Vec<(u64, f64, u64)> = packets
                .iter()
                .enumerate()
                .map(|(seq, (tick, t))| (*tick, *t, seq as u64))
                .collect();
            let expected = reference_fates(&packets);
            // A deterministic shuffle of the push order.
            let mut order: Vec<usize> = (0..packets.len()).collect();
            let mut x = order_seed | 1;
            for i in (1..order.len()).rev() {
                x ^= x << 13; x ^= x >> 7; x ^= x << 17;
                order.swap(i, (x % (i as u64 + 1)) as usize);
            }
            let mut line = DelayLine::new(true);
            for &i in &order {
                let (tick, t, seq) = packets[i];
                line.push(Packet {
                    seq, sample_index: seq, t_sample: 0.0, delay: t, t_arrival: t,
                    apply_tick: tick, y: PortValues::from_slice(&[seq as f64]), lost: false,
                });
            }
            let mut got = Vec::new();
            let mut cuts = horizons.clone();
            cuts.sort_unstable();
            cuts.push(u64::MAX);
            for cut in cuts {
                line.release_while(|p| p.apply_tick <= cut, |p, f| {
                    got.push((p.seq, f == Fate::Applied));
                    Ok::<_, ()>(())
                }).unwrap();
            }
            prop_assert_eq!(got, expected);
        }
    }
}
