//! How the reference simulation's rows reach the merge of a launch's traces: through a
//! row file of the run directory (realtime, and the loops of a multi-loop run: the merge
//! runs after the processes, so the rows must wait somewhere that is not memory), or
//! in memory (lock-step: the reference and the merge run beside the processes, and the
//! merge takes each row a few sampling periods after the reference made it).
//!
//! Why the memory path: a simulated hour is 3.6 M rows of ~10 values, 288 MB that the
//! row file made the kernel copy in, page-cache and copy out again, on the same two
//! cores the processes run on. The channel holds at most [`CHUNKS_IN_FLIGHT`] chunks
//! of [`CHUNK_ROWS`] rows: memory stays bounded whatever the duration, and a reference
//! that runs ahead waits for the merge.

use crate::CliError;
use hamnet_io::rows::{RowReader, RowWriter};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::time::Duration;

/// Rows per chunk handed over (40 KB for 10 columns: below malloc's mmap threshold, so a
/// chunk costs no page faults).
pub const CHUNK_ROWS: usize = 512;
/// Chunks the channel holds before the reference waits for the merge.
pub const CHUNKS_IN_FLIGHT: usize = 16;
/// How often a reference waiting for room looks whether it was cancelled (a full
/// channel holds ~8 simulated seconds, several ms of wall time).
const FULL_POLL: Duration = Duration::from_micros(200);

/// The reference's end: where its rows go.
pub enum RowsOut {
    /// A row file, read back later.
    File(RowWriter),
    /// The merge, in memory.
    Memory {
        /// The channel to the merge.
        tx: SyncSender<Vec<f64>>,
        /// The chunk being filled (rows of `width` values, one after another).
        chunk: Vec<f64>,
        /// Values per row.
        width: usize,
    },
}

/// The merge's end: where the reference's rows come from.
pub enum RowsIn {
    /// A row file (followed while it is written, or read once complete).
    File(RowReader),
    /// The reference, in memory.
    Memory {
        /// The channel from the reference.
        rx: Receiver<Vec<f64>>,
        /// The chunk being read and the position in it.
        chunk: Vec<f64>,
        at: usize,
        /// Values per row.
        width: usize,
    },
}

/// The two ends of an in-memory hand-over of rows of `width` values.
pub fn in_memory(width: usize) -> (RowsOut, RowsIn) {
    let (tx, rx) = sync_channel(CHUNKS_IN_FLIGHT);
    (
        RowsOut::Memory {
            tx,
            chunk: Vec::with_capacity(CHUNK_ROWS * width),
            width,
        },
        RowsIn::Memory {
            rx,
            chunk: Vec::new(),
            at: 0,
            width,
        },
    )
}

impl RowsOut {
    /// Hands one row on. An error when the merge has gone (it failed, or the run ended
    /// without a result) or `cancel` is set while the channel is full: the reference then
    /// stops. Why the cancel: when a run fails, the merge stops taking rows and waits for
    /// the processes' end, which the launcher declares after the reference has returned —
    /// a blocking send would wait for ever.
    pub fn row(&mut self, row: &[f64], cancel: &AtomicBool) -> Result<(), CliError> {
        match self {
            RowsOut::File(w) => w.rows(row).map_err(|e| CliError::Failed(e.to_string())),
            RowsOut::Memory { tx, chunk, width } => {
                if row.len() != *width {
                    return Err(CliError::Failed(format!(
                        "a reference row of {} values, the layout has {width}",
                        row.len()
                    )));
                }
                chunk.extend_from_slice(row);
                if chunk.len() >= CHUNK_ROWS * *width {
                    let full = std::mem::replace(chunk, Vec::with_capacity(CHUNK_ROWS * *width));
                    send(tx, full, cancel)?;
                }
                Ok(())
            }
        }
    }

    /// Hands on what is left (the file: flushed). Dropping the memory end afterwards tells
    /// the merge that there are no more rows.
    pub fn finish(&mut self, cancel: &AtomicBool) -> Result<(), CliError> {
        match self {
            RowsOut::File(w) => w.flush().map_err(|e| CliError::Failed(e.to_string())),
            RowsOut::Memory { tx, chunk, .. } => {
                if chunk.is_empty() {
                    return Ok(());
                }
                send(tx, std::mem::take(chunk), cancel)
            }
        }
    }
}

/// Sends `chunk`, waiting while the channel is full unless `cancel` is set.
fn send(
    tx: &SyncSender<Vec<f64>>,
    mut chunk: Vec<f64>,
    cancel: &AtomicBool,
) -> Result<(), CliError> {
    loop {
        match tx.try_send(chunk) {
            Ok(()) => return Ok(()),
            Err(TrySendError::Full(back)) => {
                if cancel.load(Ordering::Relaxed) {
                    return Err(CliError::Failed("the reference was cancelled".into()));
                }
                chunk = back;
                std::thread::sleep(FULL_POLL);
            }
            Err(TrySendError::Disconnected(_)) => {
                return Err(CliError::Failed(
                    "the reference's rows are no longer taken (their merge or recording stopped)"
                        .into(),
                ))
            }
        }
    }
}

/// Waits for the reference's next chunk of rows and reads it from its start; false when
/// there is none (the reference finished, failed or was cancelled).
fn next_chunk(rx: &Receiver<Vec<f64>>, chunk: &mut Vec<f64>, at: &mut usize) -> bool {
    match rx.recv() {
        Ok(next) => {
            *chunk = next;
            *at = 0;
            true
        }
        Err(_) => false,
    }
}

impl RowsIn {
    /// The row file's header; None in memory, where the rows are the layout's by
    /// construction.
    pub fn columns(&self) -> Option<&[String]> {
        match self {
            RowsIn::File(r) => Some(r.columns()),
            RowsIn::Memory { .. } => None,
        }
    }

    /// Hands every row to `f`, in order, until the rows end (as [`RowsIn::next_row`]) or
    /// `f` fails; in memory without copying a row.
    pub fn each_row(
        &mut self,
        mut f: impl FnMut(&[f64]) -> Result<(), CliError>,
    ) -> Result<(), CliError> {
        match self {
            RowsIn::File(_) => {
                let mut row = Vec::new();
                while self.next_row(&mut row)? {
                    f(&row)?;
                }
                Ok(())
            }
            RowsIn::Memory {
                rx,
                chunk,
                at,
                width,
            } => {
                let w = (*width).max(1);
                loop {
                    for row in chunk[*at..].chunks_exact(w) {
                        f(row)?;
                    }
                    *at = chunk.len();
                    if !next_chunk(rx, chunk, at) {
                        return Ok(());
                    }
                }
            }
        }
    }

    /// The next row into `row`; false at the end (the file's end once its writers are
    /// done, or the reference's end: it finished, failed or was cancelled).
    pub fn next_row(&mut self, row: &mut Vec<f64>) -> Result<bool, CliError> {
        match self {
            RowsIn::File(r) => r.next_row(row).map_err(|e| CliError::Failed(e.to_string())),
            RowsIn::Memory {
                rx,
                chunk,
                at,
                width,
            } => {
                while *at + *width > chunk.len() {
                    if !next_chunk(rx, chunk, at) {
                        return Ok(false);
                    }
                }
                // Element by element: a row is a handful of values, and a memcpy call
                // per row cost more than the copy.
                row.clear();
                row.extend(chunk[*at..*at + *width].iter().copied());
                *at += *width;
                Ok(true)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_handed_over_in_memory_arrive_all_in_order_and_end_when_the_sender_is_done() {
        let (mut out, mut inp) = in_memory(3);
        let n = CHUNK_ROWS * (CHUNKS_IN_FLIGHT + 3) + 7;
        let writer = std::thread::spawn(move || {
            let go_on = AtomicBool::new(false);
            for i in 0..n {
                let v = i as f64;
                out.row(&[v, -v, v * 0.5], &go_on).unwrap();
            }
            out.finish(&go_on).unwrap();
        });
        let mut row = Vec::new();
        let mut i = 0;
        while inp.next_row(&mut row).unwrap() {
            let v = i as f64;
            assert_eq!(row, [v, -v, v * 0.5]);
            i += 1;
        }
        writer.join().unwrap();
        assert_eq!(i, n);
    }

    #[test]
    fn a_reference_whose_merge_has_gone_is_told_to_stop() {
        let (mut out, inp) = in_memory(1);
        drop(inp);
        let go_on = AtomicBool::new(false);
        let stopped = (0..CHUNK_ROWS * (CHUNKS_IN_FLIGHT + 2))
            .map(|i| out.row(&[i as f64], &go_on))
            .find_map(Result::err)
            .expect("the send fails once the merge is gone");
        assert!(stopped.to_string().contains("merge"), "{stopped}");
    }

    #[test]
    fn a_cancelled_reference_stops_waiting_for_a_merge_that_takes_no_more_rows() {
        let (mut out, _merge_that_reads_nothing) = in_memory(1);
        let cancel = AtomicBool::new(false);
        let mut sent = 0;
        let full = loop {
            if sent == CHUNK_ROWS * CHUNKS_IN_FLIGHT {
                cancel.store(true, Ordering::Relaxed);
            }
            if let Err(e) = out.row(&[sent as f64], &cancel) {
                break e;
            }
            sent += 1;
            assert!(sent <= CHUNK_ROWS * (CHUNKS_IN_FLIGHT + 2), "never stopped");
        };
        assert!(full.to_string().contains("cancelled"), "{full}");
        assert!(
            sent >= CHUNK_ROWS * CHUNKS_IN_FLIGHT,
            "stopped before the channel was full"
        );
    }

    #[test]
    fn a_row_of_another_width_is_refused() {
        let (mut out, _inp) = in_memory(2);
        assert!(out.row(&[1.0, 2.0, 3.0], &AtomicBool::new(false)).is_err());
    }
}
