//! What writing a run's recording costs per row: the paper pendulum's rows of a 600 s grid
//! run (made once, kept in memory) written through `RecordingWriter` — the `/rows` block
//! codec, the `/view` rows and the MCAP chunks' zstd — as the merge of a lock-step launch
//! writes them. Prints ns per row (best and median of the rounds) and bytes per row.
//!
//! Run: `cargo bench -p hamnet-cli --bench recording_bench` (`HAMNET_BENCH_ROUNDS` sets
//! the rounds, default 7).

use hamnet::sim::{run_grid_into, RowSink, TraceLayout};
use hamnet::Scenario;
use std::collections::BTreeMap;
use std::time::Instant;

struct Keep(Vec<f64>);

impl RowSink for Keep {
    fn row(&mut self, _tick: u64, row: &[f64]) -> std::ops::ControlFlow<()> {
        self.0.extend_from_slice(row);
        std::ops::ControlFlow::Continue(())
    }
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    let rounds: usize = std::env::var("HAMNET_BENCH_ROUNDS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(7);
    let s = Scenario::from_toml_str(
        hamnet::PAPER_SCENARIO,
        &["experiment.duration=600".to_string()],
    )
    .expect("paper scenario");
    let layout = TraceLayout::new(
        &s.build_plant().expect("plant"),
        &s.build_controller().expect("controller"),
    );
    let columns = layout.merged();
    let width = columns.len();
    let mut rows = Keep(Vec::new());
    run_grid_into(&s, &mut rows).expect("simulates");
    let n = rows.0.len() / width;
    let dir = std::env::temp_dir().join(format!("hamnet-recording-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch directory");
    let path = dir.join("recording.mcap");
    let mut times = Vec::new();
    let mut bytes = 0;
    for _ in 0..rounds {
        let started = Instant::now();
        let mut rec =
            hamnet_io::recording::RecordingWriter::create(&path, &columns, BTreeMap::new())
                .expect("creates");
        for row in rows.0.chunks_exact(width) {
            rec.row(row).expect("writes");
        }
        rec.finish().expect("finishes");
        times.push(started.elapsed().as_secs_f64() / n as f64);
        bytes = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
    }
    let _ = std::fs::remove_dir_all(&dir);
    times.sort_by(f64::total_cmp);
    println!(
        "recording of the paper pendulum, {n} rows of {width} values (600 s at dt = 1 ms): best {:.0} ns per row, median {:.0} ns ({rounds} rounds); {:.2} bytes per row ({:.1} MB per simulated hour at this run's rate)",
        times[0] * 1e9,
        times[times.len() / 2] * 1e9,
        bytes as f64 / n as f64,
        bytes as f64 / n as f64 * 3.6e6 / 1e6
    );
}
