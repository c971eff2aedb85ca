//! Timing statistics (percentiles of samples in nanoseconds). A run of any length keeps
//! them in a [`Histogram`] of fixed size, not in a list that grows with every cycle.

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

/// Sub-buckets per power of two: values are kept to within 1/64 (1.6 %) of themselves.
const SUB: u64 = 64;
/// Magnitudes up to 2^48 ns (≈ 78 h) have their own buckets; larger ones share the last.
const OCTAVES: u64 = 48 - 6;
const BUCKETS: usize = (SUB + OCTAVES * SUB) as usize;

/// A log-linear histogram of signed nanosecond samples: fixed size (≈ 85 KB), exact count,
/// minimum and maximum, quantiles to within 1.6 % (magnitudes below 64 ns exactly).
#[derive(Debug, Clone)]
pub struct Histogram {
    negative: Vec<u64>,
    positive: Vec<u64>,
    count: u64,
    max: i64,
    min: i64,
}

impl Default for Histogram {
    fn default() -> Self {
        Self {
            negative: vec![0; BUCKETS],
            positive: vec![0; BUCKETS],
            count: 0,
            max: i64::MIN,
            min: i64::MAX,
        }
    }
}

impl Histogram {
    /// Magnitudes below 64 have a bucket each; above, the 6 bits after the leading 1
    /// pick one of 64 buckets per power of two.
    fn index(magnitude: u64) -> usize {
        if magnitude < SUB {
            return magnitude as usize;
        }
        let e = 63 - u64::from(magnitude.leading_zeros()); // ≥ 6
        let octave = e - 6;
        if octave >= OCTAVES {
            return BUCKETS - 1;
        }
        let sub = (magnitude >> octave) & (SUB - 1);
        (SUB + octave * SUB + sub) as usize
    }

    /// The middle of bucket `i` (magnitude, ns).
    fn value(i: usize) -> f64 {
        let i = i as u64;
        if i < SUB {
            return i as f64;
        }
        let octave = (i - SUB) / SUB;
        let sub = (i - SUB) % SUB;
        let low = (SUB + sub) << octave;
        low as f64 + ((1u64 << octave) as f64 - 1.0) / 2.0
    }

    /// Adds one sample.
    pub fn record(&mut self, ns: i64) {
        self.count += 1;
        self.max = self.max.max(ns);
        self.min = self.min.min(ns);
        let i = Self::index(ns.unsigned_abs());
        if ns < 0 {
            self.negative[i] += 1;
        } else {
            self.positive[i] += 1;
        }
    }

    /// Samples recorded.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The sample of rank ⌊(n−1)q⌉ (to within the bucket width; exact at the extremes).
    fn quantile(&self, q: f64) -> f64 {
        let rank = ((self.count - 1) as f64 * q).round() as u64;
        if rank == 0 {
            return self.min as f64;
        }
        if rank == self.count - 1 {
            return self.max as f64;
        }
        let mut seen = 0;
        for i in (0..BUCKETS).rev() {
            seen += self.negative[i];
            if seen > rank {
                return -Self::value(i);
            }
        }
        for i in 0..BUCKETS {
            seen += self.positive[i];
            if seen > rank {
                return Self::value(i);
            }
        }
        self.max as f64
    }

    /// p50 / p99 / max in µs.
    pub fn percentiles(&self) -> Percentiles {
        if self.count == 0 {
            return Percentiles::default();
        }
        Percentiles {
            count: self.count,
            p50_us: self.quantile(0.5) / 1e3,
            p99_us: self.quantile(0.99) / 1e3,
            max_us: self.max as f64 / 1e3,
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
    fn the_histogram_gives_the_exact_percentiles_to_within_its_bucket_width() {
        // Jitter-like samples: mostly small, some negative, a long tail.
        let mut x = 12345u64;
        let mut v = Vec::new();
        let mut h = Histogram::default();
        for _ in 0..100_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let r = (x % 1_000_000) as i64;
            let s = if r % 97 == 0 { r * 40 } else { r / 20 - 5_000 };
            v.push(s);
            h.record(s);
        }
        let exact = Percentiles::of_ns(&v);
        let got = h.percentiles();
        assert_eq!(got.count, exact.count);
        assert_eq!(got.max_us, exact.max_us);
        for (a, b) in [(got.p50_us, exact.p50_us), (got.p99_us, exact.p99_us)] {
            assert!((a - b).abs() <= 0.02 * b.abs() + 0.001, "{a} vs {b}");
        }
    }

    #[test]
    fn the_histogram_does_not_grow_with_the_samples() {
        let mut h = Histogram::default();
        let before = h.positive.len() + h.negative.len();
        for k in 0..1_000_000i64 {
            h.record(k * 7919 % 3_000_000 - 1_000_000);
        }
        assert_eq!(h.positive.len() + h.negative.len(), before);
        assert_eq!(h.count(), 1_000_000);
        assert_eq!(Histogram::default().percentiles(), Percentiles::default());
        // Small magnitudes are exact.
        let mut h = Histogram::default();
        for v in [-3, 5, 7] {
            h.record(v);
        }
        assert_eq!(h.percentiles().p50_us, 0.005);
    }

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
