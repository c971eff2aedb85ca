//! Who is who in a run, and which clock it runs on.

use std::fmt;

/// The part a process plays in a run; its number (`as u32`) goes into messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Role {
    /// The plant Σ1: steps with dt, samples y1 every h, holds u1 = −y2.
    Plant = 0,
    /// The network: runs the trigger and injects the delay between plant and controller.
    Network = 1,
    /// The controller Σ2: steps with dt on delivered samples, sends y2 and H2 back.
    Controller = 2,
}

impl Role {
    /// The three roles of a run, in number order.
    pub const ALL: [Role; 3] = [Role::Plant, Role::Network, Role::Controller];

    /// Lower-case name, as in file, node and service names.
    pub fn name(self) -> &'static str {
        match self {
            Role::Plant => "plant",
            Role::Network => "network",
            Role::Controller => "controller",
        }
    }

    /// The role with number `v`, if any.
    pub fn from_u32(v: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|r| *r as u32 == v)
    }
}

impl fmt::Display for Role {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The two clocks of the emulator, one code path.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// Virtual time, conservative synchronisation: bit-identical to `hamnet sim --integrator grid`.
    Lockstep = 0,
    /// The wall clock (CLOCK_MONOTONIC) from a common origin, scaled by --speed.
    Realtime = 1,
}

impl Mode {
    /// Lower-case name, as on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Lockstep => "lockstep",
            Mode::Realtime => "realtime",
        }
    }
    /// The mode with number `v` (as sent at the start barrier), if any.
    pub fn from_u32(v: u32) -> Option<Self> {
        match v {
            0 => Some(Mode::Lockstep),
            1 => Some(Mode::Realtime),
            _ => None,
        }
    }
}
