//! `hamnet`: see `hamnet --help` and README.md. Exit status: 0 success, 1 the run
//! failed (e.g. the loop diverged), 2 bad input (scenario, flags).

fn main() -> std::process::ExitCode {
    transport::logging::init();
    hamnet_cli::main_with(std::env::args_os())
}
