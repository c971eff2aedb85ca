//! Row files: how a process streams its per-tick trace to disk while it runs. A text
//! header (`hamnet-rows 1`, then the column names as one JSON array) and then rows of
//! little-endian f64, nothing else: writing one costs a memcpy, no formatting, and a
//! file cut short by a SIGKILL is still readable up to its last whole row. The launcher
//! merges them into the run's recording and removes them.

use crate::row_digest::RowDigest;
use std::fs::File;
use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

const MAGIC: &str = "hamnet-rows 1";

/// An IO problem with a row file, naming the file.
#[derive(Debug, thiserror::Error)]
pub enum RowFileError {
    /// Creating, writing or reading failed (e.g. no space left on the device).
    #[error("`{path}`: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// The file is not a row file of this version.
    #[error("`{path}` is not a hamnet row file: {problem}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        problem: String,
    },
}

fn io_err(path: &Path) -> impl Fn(std::io::Error) -> RowFileError + '_ {
    move |source| RowFileError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes a row file.
#[derive(Debug)]
pub struct RowWriter {
    out: File,
    width: usize,
    path: PathBuf,
    /// Bytes not yet handed to the OS. Why a buffer of its own and not a `BufWriter`:
    /// the values are encoded straight into it (one copy per row instead of two, which
    /// with the per-value pushes of before cost the plant and the controller ~100
    /// instructions per tick).
    buffer: Vec<u8>,
}

/// Bytes buffered before they are handed to the OS.
const WRITE_BUFFER: usize = 1 << 16;

impl RowWriter {
    /// Creates `path` (and its directory) with these columns.
    pub fn create(path: &Path, columns: &[String]) -> Result<Self, RowFileError> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(io_err(dir))?;
        }
        let out = File::create(path).map_err(io_err(path))?;
        let names = format!(
            "[{}]",
            columns
                .iter()
                .map(|c| format!("{c:?}"))
                .collect::<Vec<_>>()
                .join(",")
        );
        let mut buffer = Vec::with_capacity(WRITE_BUFFER + 8 * columns.len());
        writeln!(buffer, "{MAGIC}\n{names}").map_err(io_err(path))?;
        Ok(Self {
            out,
            width: columns.len(),
            path: path.to_path_buf(),
            buffer,
        })
    }

    /// Appends rows (a multiple of the width, flattened).
    pub fn rows(&mut self, values: &[f64]) -> Result<(), RowFileError> {
        if values.len() % self.width.max(1) != 0 {
            return Err(RowFileError::Format {
                path: self.path.clone(),
                problem: format!("{} values for rows of {}", values.len(), self.width),
            });
        }
        let at = self.buffer.len();
        self.buffer.resize(at + 8 * values.len(), 0);
        for (bytes, v) in self.buffer[at..].chunks_exact_mut(8).zip(values) {
            bytes.copy_from_slice(&v.to_le_bytes());
        }
        if self.buffer.len() >= WRITE_BUFFER {
            self.flush()?;
        }
        Ok(())
    }

    /// Hands what is buffered to the OS (a SIGKILL then loses nothing written so far).
    pub fn flush(&mut self) -> Result<(), RowFileError> {
        let r = self.out.write_all(&self.buffer);
        self.buffer.clear();
        r.map_err(io_err(&self.path))
    }
}

impl Drop for RowWriter {
    /// What is still buffered reaches the file, as a `BufWriter`'s would (errors are
    /// lost here: call [`RowWriter::flush`] to see them).
    fn drop(&mut self) {
        let _ = self.out.write_all(&self.buffer);
    }
}

/// Where a reader's data ends.
#[derive(Debug, Clone)]
enum End {
    /// At the end of the file: its writer has finished.
    OfFile,
    /// The file is still being written: at its end once `writers_done` is set (until then
    /// the reader waits for more, polling every `poll`).
    WhenDone {
        writers_done: Arc<AtomicBool>,
        poll: Duration,
    },
}

impl End {
    fn reached(&self) -> bool {
        match self {
            End::OfFile => true,
            End::WhenDone { writers_done, .. } => writers_done.load(Ordering::Acquire),
        }
    }

    fn wait(&self) {
        if let End::WhenDone { poll, .. } = self {
            std::thread::sleep(*poll);
        }
    }
}

/// How often a following reader looks for more rows: often enough that it keeps up with
/// a lock-step run (~1 ms of wall time is ~1000 rows), seldom enough to cost nothing.
pub const FOLLOW_POLL: Duration = Duration::from_millis(2);

/// Reads a row file from the start, one row at a time, in bounded memory — a finished
/// file ([`RowReader::open`]) or one its writer is still writing ([`RowReader::follow`]).
#[derive(Debug)]
pub struct RowReader {
    input: BufReader<File>,
    columns: Vec<String>,
    path: PathBuf,
    buf: Vec<u8>,
    /// Bytes of a partial last row (the writer was killed mid-row).
    trailing: usize,
    end: End,
}

impl RowReader {
    /// Opens the finished file `path` and reads its header.
    pub fn open(path: &Path) -> Result<Self, RowFileError> {
        let f = File::open(path).map_err(io_err(path))?;
        Self::start(path, f, End::OfFile)
    }

    /// Follows `path` while its writer writes it: waits for the file to appear and for
    /// its header, and at the end of the data written so far waits for more, until
    /// `writers_done` is set (the writer has exited or flushed for good) — then the data
    /// ends where the file does. This is how the launcher merges a run's traces while
    /// the run goes on. The file must not exist from an earlier run (the launcher
    /// removes stale row files before it starts the processes).
    pub fn follow(path: &Path, writers_done: Arc<AtomicBool>) -> Result<Self, RowFileError> {
        let end = End::WhenDone {
            writers_done,
            poll: FOLLOW_POLL,
        };
        loop {
            let done = end.reached();
            match File::open(path) {
                Ok(f) => return Self::start(path, f, end),
                Err(e) if e.kind() == std::io::ErrorKind::NotFound && !done => end.wait(),
                Err(e) => return Err(io_err(path)(e)),
            }
        }
    }

    fn start(path: &Path, f: File, end: End) -> Result<Self, RowFileError> {
        let mut input = BufReader::with_capacity(1 << 16, f);
        let bad = |problem: &str| RowFileError::Format {
            path: path.to_path_buf(),
            problem: problem.to_string(),
        };
        let magic = read_line(&mut input, &end, path)?;
        if magic.trim_end() != MAGIC {
            return Err(bad("no `hamnet-rows 1` header"));
        }
        let names = read_line(&mut input, &end, path)?;
        let columns = parse_names(names.trim_end()).ok_or_else(|| bad("no column list"))?;
        let width = columns.len();
        Ok(Self {
            input,
            columns,
            path: path.to_path_buf(),
            buf: vec![0u8; 8 * width],
            trailing: 0,
            end,
        })
    }

    /// The column names.
    pub fn columns(&self) -> &[String] {
        &self.columns
    }

    /// Whether the file ended in the middle of a row (its writer was killed).
    pub fn truncated(&self) -> bool {
        self.trailing > 0
    }

    /// The next row into `row`; false at the end of the file.
    pub fn next_row(&mut self, row: &mut Vec<f64>) -> Result<bool, RowFileError> {
        let width = self.buf.len();
        // The usual case: the whole row is in the reader's buffer, decoded in place (a
        // copy into `buf` first cost a memcpy call per row, the launcher's largest item).
        let buffered = self.input.buffer();
        if buffered.len() >= width {
            decode(&buffered[..width], row);
            self.input.consume(width);
            return Ok(true);
        }
        let mut filled = 0;
        while filled < width {
            // Read after looking at the flag: what was written before the writers were
            // done is then visible to this read.
            let done = self.end.reached();
            match self.input.read(&mut self.buf[filled..]) {
                Ok(0) if done => break,
                Ok(0) => self.end.wait(),
                Ok(n) => filled += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(io_err(&self.path)(e)),
            }
        }
        if filled < width {
            self.trailing = filled;
            return Ok(false);
        }
        decode(&self.buf, row);
        Ok(true)
    }
}

impl RowReader {
    /// Reads the rest of the file (following it until its writers are done) without
    /// decoding it: the digest of its values ([`RowDigest`]); [`RowReader::truncated`]
    /// then says whether it ends in a partial row. Why: a lock-step launch only needs to know that the file holds the
    /// reference's values bit for bit, and hashing in bulk costs a tenth of reading row by row.
    pub fn digest_to_end(&mut self) -> Result<RowDigest, RowFileError> {
        let row_bytes = self.buf.len();
        let mut digest = RowDigest::new();
        let mut carry = [0u8; 8];
        let mut carried = 0;
        let mut read = 0u64;
        loop {
            // Read after looking at the flag: what was written before the writers were
            // done is then visible to this read.
            let done = self.end.reached();
            let buffered = match self.input.fill_buf() {
                Ok(b) => b,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => return Err(io_err(&self.path)(e)),
            };
            if buffered.is_empty() {
                if done {
                    break;
                }
                self.end.wait();
                continue;
            }
            let n = buffered.len();
            let mut at = 0;
            if carried > 0 {
                let take = (8 - carried).min(n);
                carry[carried..carried + take].copy_from_slice(&buffered[..take]);
                carried += take;
                at = take;
                if carried == 8 {
                    digest.le_bytes(&carry);
                    carried = 0;
                }
            }
            let whole = (n - at) / 8 * 8;
            digest.le_bytes(&buffered[at..at + whole]);
            let rest = n - at - whole;
            carry[..rest].copy_from_slice(&buffered[at + whole..]);
            carried += rest;
            read += n as u64;
            self.input.consume(n);
        }
        // A partial last row (its writer was killed) is said ([`RowReader::truncated`]);
        // its whole values are in the digest, which then matches no file of whole rows.
        let partial = (read % row_bytes.max(1) as u64) as usize;
        if partial > 0 || carried > 0 {
            self.trailing = partial.max(carried);
        }
        Ok(digest)
    }
}

/// Little-endian f64s of `bytes` into `row` (replacing its contents).
fn decode(bytes: &[u8], row: &mut Vec<f64>) {
    row.clear();
    row.extend(
        bytes
            .chunks_exact(8)
            .map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes"))),
    );
}

/// One header line (without its newline), waiting for it while the file is followed.
/// Header lines are short: a longer one is not a row file's.
fn read_line(input: &mut BufReader<File>, end: &End, path: &Path) -> Result<String, RowFileError> {
    const LONGEST: usize = 1 << 20;
    let mut line = Vec::new();
    loop {
        let done = end.reached();
        let n = input
            .by_ref()
            .take((LONGEST - line.len()) as u64)
            .read_until(b'\n', &mut line)
            .map_err(io_err(path))?;
        if line.last() == Some(&b'\n') {
            line.pop();
            break;
        }
        if line.len() >= LONGEST || (n == 0 && done) {
            break;
        }
        if n == 0 {
            end.wait();
        }
    }
    Ok(String::from_utf8_lossy(&line).into_owned())
}

/// The JSON array of strings written by [`RowWriter::create`] (names are Rust-escaped,
/// which for column names — ASCII letters, digits, `_` — is plain JSON).
fn parse_names(line: &str) -> Option<Vec<String>> {
    let inner = line.strip_prefix('[')?.strip_suffix(']')?;
    if inner.is_empty() {
        return Some(Vec::new());
    }
    inner
        .split(',')
        .map(|s| {
            s.strip_prefix('"')
                .and_then(|s| s.strip_suffix('"'))
                .map(str::to_string)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        std::env::temp_dir().join(format!("hamnet-rows-{name}-{}", std::process::id()))
    }

    #[test]
    fn rows_come_back_bit_for_bit_and_a_cut_file_reads_to_its_last_whole_row() {
        let path = scratch("roundtrip");
        let cols = vec!["tick".to_string(), "t".to_string(), "q".to_string()];
        let mut w = RowWriter::create(&path, &cols).unwrap();
        let values = [0.0, 0.0, 1.0, 1.0, 1e-3, f64::MIN_POSITIVE, 2.0, 2e-3, -0.1];
        w.rows(&values).unwrap();
        w.flush().unwrap();
        drop(w);
        // Cut the last row in half, as a SIGKILL mid-write would.
        let len = std::fs::metadata(&path).unwrap().len();
        let f = std::fs::OpenOptions::new().write(true).open(&path).unwrap();
        f.set_len(len - 12).unwrap();
        let mut r = RowReader::open(&path).unwrap();
        assert_eq!(r.columns(), cols.as_slice());
        let mut row = Vec::new();
        let mut got = Vec::new();
        while r.next_row(&mut row).unwrap() {
            got.extend_from_slice(&row);
        }
        assert!(r.truncated());
        assert_eq!(got.len(), 6);
        for (a, b) in got.iter().zip(&values) {
            assert_eq!(a.to_bits(), b.to_bits());
        }
        std::fs::remove_file(path).unwrap();
    }

    #[test]
    fn a_follower_reads_every_row_of_a_file_written_while_it_reads_and_stops_when_told() {
        let path = scratch("follow");
        let _ = std::fs::remove_file(&path);
        let done = Arc::new(AtomicBool::new(false));
        let cols = vec!["tick".to_string(), "x".to_string()];
        let writer = {
            let (path, cols, done) = (path.clone(), cols.clone(), done.clone());
            std::thread::spawn(move || {
                // The file appears only after the reader started waiting for it.
                std::thread::sleep(Duration::from_millis(20));
                let mut w = RowWriter::create(&path, &cols).unwrap();
                for k in 0..300 {
                    w.rows(&[k as f64, (k as f64).sin()]).unwrap();
                    if k % 50 == 0 {
                        w.flush().unwrap();
                        std::thread::sleep(Duration::from_millis(5));
                    }
                }
                w.flush().unwrap();
                done.store(true, Ordering::Release);
            })
        };
        let mut r = RowReader::follow(&path, done).unwrap();
        assert_eq!(r.columns(), cols.as_slice());
        let mut row = Vec::new();
        let mut ticks = Vec::new();
        while r.next_row(&mut row).unwrap() {
            assert_eq!(row[1].to_bits(), row[0].sin().to_bits());
            ticks.push(row[0] as u64);
        }
        writer.join().unwrap();
        assert_eq!(ticks, (0..300).collect::<Vec<_>>());
        assert!(!r.truncated());
        std::fs::remove_file(path).unwrap();
    }

    #[test]
    fn the_digest_of_a_followed_file_is_that_of_the_values_written_and_a_cut_file_is_said() {
        let path = scratch("digest");
        let _ = std::fs::remove_file(&path);
        let done = Arc::new(AtomicBool::new(false));
        let cols = vec!["tick".to_string(), "x".to_string(), "y".to_string()];
        let values: Vec<f64> = (0..30_000).map(|k| (k as f64 * 0.37).sin()).collect();
        let writer = {
            let (path, cols, done, values) =
                (path.clone(), cols.clone(), done.clone(), values.clone());
            std::thread::spawn(move || {
                let mut w = RowWriter::create(&path, &cols).unwrap();
                // Flushes at odd byte counts: the reader sees rows and values cut anywhere.
                for chunk in values.chunks(3 * 701) {
                    w.rows(chunk).unwrap();
                    w.flush().unwrap();
                    std::thread::sleep(Duration::from_millis(1));
                }
                done.store(true, Ordering::Release);
            })
        };
        let mut r = RowReader::follow(&path, done).unwrap();
        let digest = r.digest_to_end().unwrap();
        writer.join().unwrap();
        let mut expected = RowDigest::new();
        expected.values(&values);
        assert_eq!(digest, expected);
        assert!(!r.truncated());
        // Cut mid-row: said, and the digest is no longer that of the values.
        let len = std::fs::metadata(&path).unwrap().len();
        let f = std::fs::OpenOptions::new().write(true).open(&path).unwrap();
        f.set_len(len - 12).unwrap();
        let mut r = RowReader::open(&path).unwrap();
        let cut = r.digest_to_end().unwrap();
        assert!(r.truncated());
        assert_ne!(cut.hex(), expected.hex());
        std::fs::remove_file(path).unwrap();
    }

    #[test]
    fn a_follower_of_a_file_that_never_appears_says_so_once_the_writers_are_done() {
        let path = scratch("never");
        let _ = std::fs::remove_file(&path);
        let e = RowReader::follow(&path, Arc::new(AtomicBool::new(true))).unwrap_err();
        match &e {
            RowFileError::Io { path: p, source } => {
                assert_eq!(source.kind(), std::io::ErrorKind::NotFound, "{e}");
                assert_eq!(p, &path);
            }
            other => panic!("expected a not-found error, got {other}"),
        }
    }

    #[test]
    fn a_file_that_is_not_a_row_file_is_named_in_the_error() {
        let path = scratch("bad");
        std::fs::write(&path, "t,q\n1,2\n").unwrap();
        let e = RowReader::open(&path).unwrap_err().to_string();
        assert!(
            e.contains("not a hamnet row file") && e.contains("hamnet-rows"),
            "{e}"
        );
        std::fs::remove_file(path).unwrap();
    }
}
