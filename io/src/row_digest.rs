//! A digest of a stream of f64 row values: what a lock-step launch compares the
//! processes' row files with, instead of reading them back row by row.
//!
//! Why: in lock-step the processes must reproduce the reference bit for bit, and the
//! launcher used to decode, merge and compare every row of both files with the
//! reference's — a third of a launch's instructions. Hashing the files' bytes in bulk costs
//! a few instructions per value. The digest is over the values' bit patterns in order
//! (64-bit folded multiplies, wyhash's mixing, plus the count), so any changed, missing or
//! extra value changes it except with probability about 2⁻⁶⁴; a launch whose digests
//! differ falls back to the row-by-row comparison, which says how far the run is off.

/// The digest of values so far (the count and the mixed state).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RowDigest {
    values: u64,
    state: u64,
}

const SEED: u64 = 0xa076_1d64_78bd_642f;
const MIX: u64 = 0xe703_7ed1_a0b4_28db;

/// The 128-bit product of `a` and `b`, its halves xor-ed: every input bit reaches every
/// output bit.
#[inline]
fn folded_multiply(a: u64, b: u64) -> u64 {
    let p = u128::from(a) * u128::from(b);
    (p as u64) ^ ((p >> 64) as u64)
}

impl Default for RowDigest {
    fn default() -> Self {
        Self::new()
    }
}

impl RowDigest {
    /// The digest of no values.
    pub fn new() -> Self {
        Self {
            values: 0,
            state: SEED,
        }
    }

    /// Adds one value's bit pattern.
    #[inline]
    pub fn word(&mut self, bits: u64) {
        self.state = folded_multiply(self.state ^ bits, MIX);
        self.values += 1;
    }

    /// Adds one value.
    #[inline]
    pub fn value(&mut self, v: f64) {
        self.word(v.to_bits());
    }

    /// Adds values.
    #[inline]
    pub fn values(&mut self, vs: &[f64]) {
        for &v in vs {
            self.value(v);
        }
    }

    /// Adds the little-endian f64s of `bytes` (a multiple of 8 long).
    pub fn le_bytes(&mut self, bytes: &[u8]) {
        debug_assert_eq!(bytes.len() % 8, 0);
        for w in bytes.chunks_exact(8) {
            self.word(u64::from_le_bytes(w.try_into().expect("8 bytes")));
        }
    }

    /// How many values went in.
    pub fn count(&self) -> u64 {
        self.values
    }

    /// The digest as 16 hex digits (the state after the count is mixed in).
    pub fn hex(&self) -> String {
        format!(
            "{:016x}",
            folded_multiply(self.state ^ self.values, MIX ^ SEED)
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn of(vs: &[f64]) -> RowDigest {
        let mut d = RowDigest::new();
        d.values(vs);
        d
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 256, rng_seed: proptest::test_runner::RngSeed::Fixed(11), ..ProptestConfig::default() })]

        #[test]
        fn values_and_their_bytes_give_the_same_digest(
            bits in proptest::collection::vec(any::<u64>(), 0..64)
        ) {
            let vs: Vec<f64> = bits.iter().map(|&b| f64::from_bits(b)).collect();
            let bytes: Vec<u8> = vs.iter().flat_map(|v| v.to_le_bytes()).collect();
            let mut d = RowDigest::new();
            d.le_bytes(&bytes);
            prop_assert_eq!(d, of(&vs));
        }

        #[test]
        fn one_changed_bit_anywhere_changes_the_digest(
            bits in proptest::collection::vec(any::<u64>(), 1..64), at in any::<usize>(), bit in 0u32..64
        ) {
            let vs: Vec<f64> = bits.iter().map(|&b| f64::from_bits(b)).collect();
            let mut changed = vs.clone();
            let i = at % vs.len();
            changed[i] = f64::from_bits(changed[i].to_bits() ^ (1 << bit));
            prop_assert_ne!(of(&vs).hex(), of(&changed).hex());
        }
    }

    #[test]
    fn a_missing_an_extra_or_a_swapped_value_changes_the_digest() {
        let vs = [1.0, 2.0, 3.0, 0.0];
        let d = of(&vs).hex();
        assert_ne!(d, of(&vs[..3]).hex());
        assert_ne!(d, of(&[1.0, 2.0, 3.0, 0.0, 0.0]).hex());
        assert_ne!(d, of(&[2.0, 1.0, 3.0, 0.0]).hex());
        assert_ne!(of(&[0.0]).hex(), of(&[-0.0]).hex());
        assert_ne!(of(&[]).hex(), of(&[0.0]).hex());
    }
}
