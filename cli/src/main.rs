//! `hamnet`: see `hamnet --help` and README.md. Exit status: 0 success, 1 the run
//! failed (e.g. the loop diverged), 2 bad input (scenario, flags).

fn main() -> std::process::ExitCode {
    // Before anything else: OpenBLAS's idle worker threads spin for their first ~0.1 s.
    certify::solve::single_threaded_blas();
    transport::logging::init();
    hamnet_cli::main_with(std::env::args_os())
}
