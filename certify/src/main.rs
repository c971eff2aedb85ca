//! `certify`: see `certify --help`. Exit status: 0 certified, 1 not certified, 2 bad input.

fn main() -> std::process::ExitCode {
    // Before anything else: OpenBLAS's idle worker threads spin for their first ~0.1 s.
    certify::solve::single_threaded_blas();
    certify::cli::main_with(std::env::args_os())
}
