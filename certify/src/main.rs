//! `certify`: see `certify --help`. Exit status: 0 certified, 1 not certified, 2 bad input.

fn main() -> std::process::ExitCode {
    certify::cli::main_with(std::env::args_os())
}
