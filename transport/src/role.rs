//! Who is who in a run, and which clock it runs on.

use std::fmt;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Role {
    Plant = 0,
    Network = 1,
    Controller = 2,
}

impl Role {
    pub const ALL: [Role; 3] = [Role::Plant, Role::Network, Role::Controller];

    pub fn name(self) -> &'static str {
        match self {
            Role::Plant => "plant",
            Role::Network => "network",
            Role::Controller => "controller",
        }
    }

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
    pub fn name(self) -> &'static str {
        match self {
            Mode::Lockstep => "lockstep",
            Mode::Realtime => "realtime",
        }
    }
    pub fn from_u32(v: u32) -> Option<Self> {
        match v {
            0 => Some(Mode::Lockstep),
            1 => Some(Mode::Realtime),
            _ => None,
        }
    }
}
