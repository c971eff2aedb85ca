//! The `controller` binary on its own: bad input and a lonely start barrier.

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
