//! certify: LMI certification of (σ, h, τM) for a hamnet loop.
pub mod scenario_file;
