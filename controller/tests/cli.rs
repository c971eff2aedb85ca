//! The `controller` binary on its own: bad input, a lonely start barrier, a parent already gone.

use std::path::{Path, PathBuf};

fn paper() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/paper.toml")
}

#[test]
fn bad_input_exits_two_naming_the_problem() {
    testkit::binary_checks::bad_input_exits_two(
        Path::new(env!("CARGO_BIN_EXE_controller")),
        &paper(),
    );
}

#[test]
fn alone_at_the_barrier_it_names_the_missing_processes_and_leaves_nothing_behind() {
    testkit::binary_checks::alone_at_the_barrier_names_the_missing(
        Path::new(env!("CARGO_BIN_EXE_controller")),
        &paper(),
        transport::Role::Controller,
    );
}

#[test]
fn told_to_stop_with_a_process_that_is_not_its_parent_it_stops_at_once() {
    testkit::binary_checks::stops_at_once_when_the_process_to_stop_with_is_not_its_parent(
        Path::new(env!("CARGO_BIN_EXE_controller")),
        &paper(),
        transport::Role::Controller,
    );
}
