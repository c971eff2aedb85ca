//! Virtual time: each tick runs as soon as what it depends on has arrived (conservative
//! synchronisation). Before blocking, a role publishes its progress and flushes its
//! queued outputs, so that the peers it waits for can go on: one message round per
//! sampling period, not per tick.

use super::{send_all, Ports};
use crate::error::RunError;
use crate::session::Session;
use hamnet::roles::TickRole;
use std::time::Instant;

/// Runs `role` from tick 0 to its last tick in lock-step.
pub fn ticks<R, P>(session: &mut Session, role: &mut R, ports: &mut P) -> Result<(), RunError>
where
    R: TickRole,
    P: Ports<Role = R, Out = R::Output>,
{
    let peer = ports.peer();
    let role_err = |e| RunError::from_role(e, peer);
    let mut out = Vec::new();
    let last = role.last_tick();
    let mut k = role.next_active_tick(0);
    while k <= last {
        role.begin(k, &mut out).map_err(role_err)?;
        send_all(session, ports, &mut out)?;
        if !role.ready(k) {
            if let Some(p) = role.progress(k) {
                ports.send(session, p)?;
            }
            ports.flush(session, true)?;
            let since = Instant::now();
            loop {
                ports.receive(role)?;
                if role.ready(k) {
                    break;
                }
                session.wait(peer, since)?;
            }
        }
        role.apply(k, &mut out).map_err(role_err)?;
        send_all(session, ports, &mut out)?;
        ports.record(k, role)?;
        if k == last {
            break;
        }
        role.step(k).map_err(role_err)?;
        k = role.next_active_tick(k + 1).max(k + 1);
    }
    if let Some(p) = role.progress(last + 1) {
        ports.send(session, p)?;
    }
    ports.flush(session, true)
}
