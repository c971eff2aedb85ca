//! The one watch for a silent peer in realtime runs: a peer that is expected to say
//! something regularly (the controller's outputs every tick, the network's heartbeat
//! every sample) and says nothing for the stall timeout has hung.

use crate::error::RunError;
use crate::role::Role;
use crate::session::Session;
use std::time::{Duration, Instant};

/// How long a peer may take before its first message: realtime outputs start at the
/// clock origin, 200 ms after the barrier.
const FIRST_MESSAGE_GRACE: Duration = Duration::from_millis(300);

/// Watches one peer's silence.
#[derive(Debug, Clone)]
pub struct StallWatch {
    peer: Role,
    last_heard: Instant,
    heard_any: bool,
    limit: Duration,
}

impl StallWatch {
    /// Starts watching `peer`, allowing `limit` of silence (plus a grace before its first
    /// message).
    pub fn new(peer: Role, limit: Duration) -> Self {
        Self {
            peer,
            last_heard: Instant::now(),
            heard_any: false,
            limit,
        }
    }

    /// The peer said something.
    pub fn heard(&mut self) {
        self.last_heard = Instant::now();
        self.heard_any = true;
    }

    /// Since when the peer has been silent.
    pub fn since(&self) -> Instant {
        self.last_heard
    }

    /// Fails with [`RunError::PeerHung`] when the peer has been silent too long (a peer
    /// that announced it completed its part is never hung).
    pub fn check(&self, session: &Session) -> Result<(), RunError> {
        let limit = self.limit
            + if self.heard_any {
                Duration::ZERO
            } else {
                FIRST_MESSAGE_GRACE
            };
        let silent = self.last_heard.elapsed();
        if silent > limit && !session.finished(self.peer) {
            return Err(RunError::PeerHung {
                role: self.peer,
                waited_s: silent.as_secs_f64(),
            });
        }
        Ok(())
    }
}
