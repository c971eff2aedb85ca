//! The file side of hamnet, kept out of the core library (which does no IO): reading a
//! scenario and the delay trace it names, the row files the processes stream their traces
//! into, and the run recording (MCAP).

pub mod recording;
pub mod row_blocks;
pub mod row_digest;
pub mod rows;
pub mod scenario_file;

pub use scenario_file::{load_any_scenario, load_scenario, AnyScenario};
