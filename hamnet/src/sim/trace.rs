//! What a run records when asked: the time series and the packet log.

use serde::{Deserialize, Serialize};

/// Time series of a run: one row per recorded instant.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Trace {
    /// Column names of `rows`, e.g. t, q, p, x2, u1, u2, H1.
    pub columns: Vec<String>,
    pub rows: Vec<Vec<f64>>,
}

impl Trace {
    pub fn column(&self, name: &str) -> Option<Vec<f64>> {
        let i = self.columns.iter().position(|c| c == name)?;
        Some(self.rows.iter().map(|r| r[i]).collect())
    }

    /// CSV text with a header line; floats in shortest round-trip form (a value read
    /// back is the identical f64).
    pub fn to_csv(&self) -> String {
        let mut out = self.columns.join(",");
        out.push('\n');
        let mut buf = ryu::Buffer::new();
        for r in &self.rows {
            for (i, v) in r.iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                out.push_str(buf.format(*v));
            }
            out.push('\n');
        }
        out
    }
}

/// One transmitted packet and what became of it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PacketRecord {
    pub seq: u64,
    pub sample_index: u64,
    pub t_sample: f64,
    /// Requested delay τ.
    pub delay: f64,
    /// t_sample + τ.
    pub t_arrival: f64,
    /// When the controller applied it (the next grid time for `grid`), or None if dropped.
    pub t_applied: Option<f64>,
    pub y: Vec<f64>,
}

/// Column names for a loop with the given dimensions (pendulum names when they fit).
pub fn column_names(n1: usize, n2: usize, m: usize, pendulum: bool) -> Vec<String> {
    let mut c = vec!["t".to_string()];
    if pendulum {
        c.push("q".into());
        c.push("p".into());
    } else {
        c.extend((0..n1).map(|i| format!("x1_{i}")));
    }
    if n2 == 1 {
        c.push("x2".into());
    } else {
        c.extend((0..n2).map(|i| format!("x2_{i}")));
    }
    let port = |name: &str| -> Vec<String> {
        if m == 1 {
            vec![name.to_string()]
        } else {
            (0..m).map(|i| format!("{name}_{i}")).collect()
        }
    };
    c.extend(port("u1"));
    c.extend(port("u2"));
    c.push("H1".into());
    c
}
