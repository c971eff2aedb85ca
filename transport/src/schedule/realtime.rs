//! The wall clock: CLOCK_MONOTONIC from the origin agreed at the barrier, scaled by the
//! run's speed. Control logic never reads it; the schedulers here do.

use super::{send_all, Ports, StallWatch};
use crate::clock::{monotonic_ns, tune_for_deadlines, RealClock};
use crate::error::RunError;
use crate::session::Session;
use crate::stats::CycleStats;
use hamnet::roles::{EventRole, TickRole};
use std::time::Duration;

/// Within this much of a due instant an event scheduler stops waiting on iceoryx2 events
/// and sleeps precisely (then spins) to it.
const PRECISE_NS: u64 = 1_500_000;

/// The clock of a periodic role with step `dt` in this session.
pub fn tick_clock(session: &Session, dt: f64) -> RealClock {
    RealClock::new(
        session.origin_ns,
        session.spec.speed,
        period_ns(session, dt),
    )
}

fn period_ns(session: &Session, dt: f64) -> u64 {
    (dt / session.spec.speed * 1e9) as u64
}

/// A periodic loop on absolute deadlines k·dt: at each one the role emits, takes what
/// has arrived, applies it and steps. Returns the loop's timing.
pub fn ticks<R, P>(
    session: &mut Session,
    dt: f64,
    role: &mut R,
    ports: &mut P,
) -> Result<CycleStats, RunError>
where
    R: TickRole,
    P: Ports<Role = R, Out = R::Output>,
{
    tune_for_deadlines();
    let clock = tick_clock(session, dt);
    let period = period_ns(session, dt);
    let peer = ports.peer();
    let role_err = |e| RunError::from_role(e, peer);
    let mut watch = StallWatch::new(peer, session.spec.stall_timeout);
    let mut timing = CycleStats::default();
    // Fixed size whatever the run's length.
    let mut jitter = crate::stats::Histogram::default();
    let mut out = Vec::new();
    let last = role.last_tick();
    for k in 0..=last {
        let deadline = clock.deadline_ns(k as f64 * dt);
        let woke = clock.sleep_until(deadline);
        jitter.record(timing.record(k, woke as i64 - deadline as i64, period));
        session.check()?;
        role.begin(k, &mut out).map_err(role_err)?;
        send_all(session, ports, &mut out)?;
        if ports.receive(role)? > 0 {
            watch.heard();
        }
        role.apply(k, &mut out).map_err(role_err)?;
        send_all(session, ports, &mut out)?;
        ports.flush(session, false)?;
        ports.record(k, role)?;
        watch.check(session)?;
        if k < last {
            role.step(k).map_err(role_err)?;
        }
        ports.tick_done(k, &timing)?;
    }
    timing.jitter = jitter.percentiles();
    Ok(timing)
}

/// Sleeps until the role's next due instant (then releases what is due) or until an
/// input arrives, whichever comes first; ends when the role has nothing left to do.
pub fn events<R, P>(session: &mut Session, role: &mut R, ports: &mut P) -> Result<(), RunError>
where
    R: EventRole,
    P: Ports<Role = R, Out = R::Output>,
{
    tune_for_deadlines();
    // Due instants are rare (a few per second), so the longest spin before each one is
    // affordable: that is what makes them punctual.
    let clock = RealClock::punctual(session.origin_ns, session.spec.speed);
    let peer = ports.peer();
    let mut watch = StallWatch::new(peer, session.spec.stall_timeout);
    let mut out = Vec::new();
    loop {
        if ports.receive(role)? > 0 {
            watch.heard();
            ports.heartbeat(session)?;
        }
        while let Some(t) = role.next_due() {
            let due = clock.deadline_ns(t);
            if monotonic_ns() + PRECISE_NS < due {
                break;
            }
            clock.sleep_until(due);
            role.release_due(t, &mut out)
                .map_err(|e| RunError::from_role(e, peer))?;
            send_all(session, ports, &mut out)?;
        }
        ports.flush(session, false)?;
        if role.finished() {
            return Ok(());
        }
        let now = monotonic_ns();
        let max_wait = role.next_due().map_or(Duration::from_secs(1), |t| {
            Duration::from_nanos(clock.deadline_ns(t).saturating_sub(now + PRECISE_NS))
        });
        if role.awaiting_input() {
            // Woken at once when the peer notifies an input; no spinning for inputs: on
            // two cores it would take the other processes' time at their deadlines.
            session.wait_at_most(peer, watch.since(), max_wait)?;
        } else {
            std::thread::sleep(max_wait.min(Duration::from_millis(5)));
            session.check()?;
        }
    }
}
