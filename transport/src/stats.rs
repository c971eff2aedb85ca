//! Timing statistics (percentiles of samples in nanoseconds).

use serde::{Deserialize, Serialize};

/// p50 / p99 / max of a set of samples, in microseconds.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Percentiles {
    /// Number of samples.
    pub count: u64,
    /// Median, µs.
    pub p50_us: f64,
    /// 99th percentile, µs.
    pub p99_us: f64,
    /// Largest sample, µs.
    pub max_us: f64,
}

impl Percentiles {
    /// From signed samples in ns (a delivery can be early by rounding: keep the sign).
    pub fn of_ns(samples: &[i64]) -> Self {
        if samples.is_empty() {
            return Self::default();
        }
        let mut v = samples.to_vec();
        v.sort_unstable();
        let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize] as f64 / 1e3;
        Self {
            count: v.len() as u64,
            p50_us: at(0.5),
            p99_us: at(0.99),
            max_us: *v.last().expect("non-empty") as f64 / 1e3,
        }
    }
}

/// Timing of one periodic process.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct CycleStats {
    /// Cycles run (one per tick).
    pub cycles: u64,
    /// Cycles that started later than one period after their deadline.
    pub deadline_misses: u64,
    /// Wake-up time minus deadline.
    pub jitter: Percentiles,
    /// The first ticks that missed their deadline (at most 32), to see where they cluster.
    #[serde(default)]
    pub missed_ticks: Vec<u64>,
}

impl CycleStats {
    /// Records one cycle that woke `late_ns` after its deadline; a miss is a wake-up more
    /// than one period late.
    pub fn record(&mut self, tick: u64, late_ns: i64, period_ns: u64) -> i64 {
        self.cycles += 1;
        if late_ns > period_ns as i64 {
            self.deadline_misses += 1;
            if self.missed_ticks.len() < 32 {
                self.missed_ticks.push(tick);
            }
        }
        late_ns
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_of_a_known_set() {
        let v: Vec<i64> = (1..=100).map(|k| k * 1000).collect();
        let p = Percentiles::of_ns(&v);
        assert_eq!(p.count, 100);
        assert_eq!(p.max_us, 100.0);
        assert!((p.p50_us - 50.0).abs() <= 1.0);
        assert!((p.p99_us - 99.0).abs() <= 1.0);
        assert_eq!(Percentiles::of_ns(&[]), Percentiles::default());
    }
}
