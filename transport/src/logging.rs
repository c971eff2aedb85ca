//! Logs of every hamnet binary: `tracing` events on stderr, filtered by `RUST_LOG`
//! (default `warn`; e.g. `RUST_LOG=info` or `RUST_LOG=transport=debug`).

/// Installs the stderr subscriber once; later calls do nothing.
pub fn init() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(|| StderrOrNothing(std::io::stderr()))
        .with_target(true)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .try_init();
}

/// stderr that swallows its own write errors: a log line that cannot be written (the log
/// file's disk is full, stderr closed) must not take the process down — the tracing
/// subscriber reports a failed write by printing, which then panics.
struct StderrOrNothing(std::io::Stderr);

impl std::io::Write for StderrOrNothing {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        Ok(self.0.write(buf).unwrap_or(buf.len()))
    }
    fn flush(&mut self) -> std::io::Result<()> {
        let _ = self.0.flush();
        Ok(())
    }
}
