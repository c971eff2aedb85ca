//! The network: the only role that runs the triggers and injects delay and loss. It offers
//! each sample to its channel's [`NetworkLink`] (trigger, delay, loss, delay line) and
//! releases packets as they become due; what happens to a packet is decided in `link.rs`,
//! not here. The sensor channel (y1 → controller) always exists; the actuation channel
//! (y2 → plant) when the scenario has `[actuation]`.

use super::{finite, EventRole, NetEvent, NetInput, RoleError, TickRole};
use crate::link::{Direction, Fate, NetworkLink, Packet, Timing};
use crate::Scenario;

/// One channel: its link, its sampling grid and what it expects next.
#[derive(Debug)]
struct ChannelState {
    direction: Direction,
    link: NetworkLink,
    steps_per_sample: u64,
    last_sample: u64,
    /// Index of the next sample expected.
    next_sample: u64,
    /// Packets lost when they were sent, not yet reported (as `Released(.., Lost)`).
    lost: Vec<Packet>,
}

impl ChannelState {
    fn is_sampling_tick(&self, k: u64) -> bool {
        k % self.steps_per_sample == 0 && k / self.steps_per_sample <= self.last_sample
    }

    fn offer(&mut self, index: u64, tick: u64, t: f64, y: &[f64]) -> Result<(), RoleError> {
        if index != self.next_sample {
            return Err(RoleError::Protocol(format!(
                "{} sample {index} arrived, expected {}",
                self.name(),
                self.next_sample
            )));
        }
        self.next_sample += 1;
        let sent = self.link.on_sample(index, tick, t, y);
        if let Some(p) = sent.filter(|p| p.lost) {
            self.lost.push(p);
        }
        Ok(())
    }

    fn name(&self) -> &'static str {
        match self.direction {
            Direction::Sensor => "sensor",
            Direction::Actuation => "actuation",
        }
    }

    fn report_lost(&mut self, out: &mut Vec<NetEvent>) {
        let d = self.direction;
        out.extend(
            self.lost
                .drain(..)
                .map(|p| NetEvent::Released(d, p, Fate::Lost)),
        );
    }

    fn release_through_tick(&mut self, k: u64, out: &mut Vec<NetEvent>) {
        self.report_lost(out);
        let d = self.direction;
        let _ = self.link.release_through_tick(k, |p, fate| {
            out.push(NetEvent::Released(d, p.clone(), fate));
            Ok::<_, ()>(())
        });
    }

    fn next_due(&self, t_end: f64) -> Option<f64> {
        if let Some(p) = self.lost.first() {
            return Some(p.t_sample);
        }
        self.link
            .next_in_flight()
            .map(|p| p.t_arrival)
            .filter(|t| *t <= t_end)
    }

    /// The first tick at or after `k` at which this channel needs its sample or has a
    /// packet to release (or a loss to report), if any.
    fn next_active_tick(&self, k: u64) -> Option<u64> {
        if !self.lost.is_empty() {
            return Some(k);
        }
        let sampling = (self.next_sample <= self.last_sample)
            .then(|| (self.next_sample * self.steps_per_sample).max(k));
        let release = self.link.next_in_flight().map(|p| p.apply_tick.max(k));
        sampling.into_iter().chain(release).min()
    }

    fn release_through_time(&mut self, t: f64, out: &mut Vec<NetEvent>) {
        self.report_lost(out);
        let d = self.direction;
        let _ = self.link.release_through_time(t, |p, fate| {
            out.push(NetEvent::Released(d, p.clone(), fate));
            Ok::<_, ()>(())
        });
    }
}

/// The network's state machine.
#[derive(Debug)]
pub struct NetworkRole {
    sensor: ChannelState,
    actuation: Option<ChannelState>,
    last_tick: u64,
    dt: f64,
    t_end: f64,
}

impl NetworkRole {
    /// The network of `s` on the dt grid.
    pub fn new(s: &Scenario) -> Self {
        let timing = Timing::Grid {
            dt: s.experiment.dt,
        };
        Self {
            sensor: ChannelState {
                direction: Direction::Sensor,
                link: crate::sim::link_for(s, timing),
                steps_per_sample: s.steps_per_sample(),
                last_sample: s.last_sample(),
                next_sample: 0,
                lost: Vec::new(),
            },
            actuation: crate::sim::actuation_link_for(s, timing).map(|link| ChannelState {
                direction: Direction::Actuation,
                link,
                steps_per_sample: s.steps_per_actuation().unwrap_or(1),
                last_sample: s.last_actuation_sample().unwrap_or(0),
                next_sample: 0,
                lost: Vec::new(),
            }),
            last_tick: s.ticks(),
            dt: s.experiment.dt,
            t_end: s.experiment.duration,
        }
    }

    /// The sensor channel's link (counters, packets still in flight).
    pub fn link(&self) -> &NetworkLink {
        &self.sensor.link
    }

    /// The actuation channel's link, when the actuation is networked.
    pub fn actuation_link(&self) -> Option<&NetworkLink> {
        self.actuation.as_ref().map(|c| &c.link)
    }

    fn channels_mut(&mut self) -> impl Iterator<Item = &mut ChannelState> {
        std::iter::once(&mut self.sensor).chain(self.actuation.as_mut())
    }

    fn channels(&self) -> impl Iterator<Item = &ChannelState> {
        std::iter::once(&self.sensor).chain(self.actuation.as_ref())
    }
}

impl TickRole for NetworkRole {
    type Input = NetInput;
    type Output = NetEvent;

    fn last_tick(&self) -> u64 {
        self.last_tick
    }

    fn begin(&mut self, _k: u64, _out: &mut Vec<NetEvent>) -> Result<(), RoleError> {
        Ok(())
    }

    /// A sensor sample goes to the sensor channel; a controller output is offered to the
    /// actuation channel when it is of an actuation sampling tick (others are ignored).
    fn accept(&mut self, input: NetInput) -> Result<(), RoleError> {
        match input {
            NetInput::Sensor(sample) => {
                finite(sample.y.as_slice(), "sampled y1 =", sample.t)?;
                self.sensor
                    .offer(sample.index, sample.tick, sample.t, sample.y.as_slice())
            }
            NetInput::Actuation(o) => {
                let Some(a) = self.actuation.as_mut() else {
                    return Ok(());
                };
                if !a.is_sampling_tick(o.tick) || o.tick / a.steps_per_sample < a.next_sample {
                    return Ok(());
                }
                let t = o.tick as f64 * self.dt;
                finite(o.y2.as_slice(), "sampled y2 =", t)?;
                a.offer(o.tick / a.steps_per_sample, o.tick, t, o.y2.as_slice())
            }
        }
    }

    /// At a sampling tick of a channel, its sample must be in; other ticks need nothing.
    fn ready(&self, k: u64) -> bool {
        self.channels()
            .all(|c| !c.is_sampling_tick(k) || c.next_sample > k / c.steps_per_sample)
    }

    fn progress(&self, k: u64) -> Option<NetEvent> {
        Some(NetEvent::Horizon(k))
    }

    fn apply(&mut self, k: u64, out: &mut Vec<NetEvent>) -> Result<(), RoleError> {
        for c in self.channels_mut() {
            c.release_through_tick(k, out);
        }
        Ok(())
    }

    fn step(&mut self, _k: u64) -> Result<(), RoleError> {
        Ok(())
    }

    /// The next sampling tick of a channel (its sample is what the network waits for) or
    /// release of a packet in flight, whichever comes first; the last tick when neither
    /// comes before it.
    fn next_active_tick(&self, k: u64) -> u64 {
        self.channels()
            .filter_map(|c| c.next_active_tick(k))
            .min()
            .unwrap_or(self.last_tick)
            .min(self.last_tick)
    }
}

impl EventRole for NetworkRole {
    type Output = NetEvent;

    fn awaiting_input(&self) -> bool {
        self.channels().any(|c| c.next_sample <= c.last_sample)
    }

    /// The earliest arrival time of a packet in flight on either channel, if it arrives
    /// within the run (or now, when a lost packet is still to be reported).
    fn next_due(&self) -> Option<f64> {
        self.channels()
            .filter_map(|c| c.next_due(self.t_end))
            .min_by(f64::total_cmp)
    }

    fn release_due(&mut self, t: f64, out: &mut Vec<NetEvent>) -> Result<(), RoleError> {
        let t = t.min(self.t_end);
        for c in self.channels_mut() {
            c.release_through_time(t, out);
        }
        Ok(())
    }

    fn finished(&self) -> bool {
        !self.awaiting_input() && self.next_due().is_none()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::roles::{Port, Sample};

    fn sample(index: u64, tick: u64, y: f64) -> NetInput {
        NetInput::Sensor(Sample {
            index,
            tick,
            t: tick as f64 * 0.001,
            y: Port::from_slice(&[y]),
        })
    }

    #[test]
    fn a_lockstep_network_is_idle_between_its_sampling_ticks_and_releases_only() {
        let s = Scenario::from_toml_str(crate::PAPER_SCENARIO, &[]).unwrap();
        let sps = s.steps_per_sample();
        let mut n = NetworkRole::new(&s);
        let mut out = Vec::new();
        assert_eq!(n.next_active_tick(0), 0, "sample 0 is awaited at tick 0");
        n.accept(sample(0, 0, 1.0)).unwrap();
        n.apply(0, &mut out).unwrap();
        assert_eq!(
            n.next_active_tick(1),
            sps,
            "nothing in flight: the next sample"
        );
        n.accept(sample(1, sps, -5.0)).unwrap();
        let release = n
            .link()
            .next_in_flight()
            .expect("a large error is sent")
            .apply_tick;
        assert!(
            release > sps && release < 2 * sps,
            "delay in (0, 0.1] s: {release}"
        );
        assert_eq!(n.next_active_tick(sps + 1), release);
        out.clear();
        n.apply(release, &mut out).unwrap();
        assert!(matches!(out[..], [NetEvent::Released(_, _, Fate::Applied)]));
        assert_eq!(n.next_active_tick(release + 1), 2 * sps);
        assert_eq!(
            n.next_active_tick(n.last_tick() + 5),
            n.last_tick(),
            "never past the end"
        );
    }
}
