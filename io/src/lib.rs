//! The file side of hamnet, kept out of the core library (which does no IO): reading a
//! scenario and the delay trace it names.

pub mod scenario_file;

pub use scenario_file::load_scenario;
