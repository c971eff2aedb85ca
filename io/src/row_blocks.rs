//! The lossless block codec of the recording's full-rate rows (`/rows`).
//!
//! Why a codec of our own: per-tick rows are smooth f64 signals whose low mantissa bits
//! are rounding noise, and a generic compressor sees noise (zstd alone: ~38 bytes per
//! row of 7 values). Within a binade an f64's bit pattern, read as an integer, is linear
//! in its value, so integer differences of bit patterns act like differences of the
//! signal in ulps; the 6th difference of a smooth signal sampled at 1 ms is a few ulps
//! of rounding noise, which the byte planes then carry in their low bytes and zstd (the
//! MCAP chunk compression) squeezes the zero high planes to nothing (~6 bytes per row,
//! measured on the paper's pendulum). Wrapping integer arithmetic makes every step
//! exactly invertible: NaN payloads, ±0, infinities and subnormals come back bit for bit.
//!
//! Block layout (little-endian): `u8` version (1), `u32` rows n, `u16` columns c, then per
//! column a `u8` difference order k (0…[`MAX_ORDER`]) and the n values
//! zigzag(Δᵏ bits) as 8 byte planes of n bytes each (plane 0 = the low bytes).

/// The codec's name, in the `/rows` channel's `codec` metadata.
pub const CODEC: &str = "hamnet-rows-v1";
/// Highest difference order tried per column and block.
pub const MAX_ORDER: u8 = 6;
/// Rows per block: a block is one `/rows` message (about 4 s at dt = 1 ms).
pub const BLOCK_ROWS: usize = 4096;
const VERSION: u8 = 1;
const HEADER: usize = 1 + 4 + 2;

/// Why a block cannot be decoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum BlockError {
    /// Not the layout above (truncated, another version, an order out of range).
    #[error("a /rows block is malformed: {0}")]
    Malformed(&'static str),
}

fn zigzag(v: i64) -> u64 {
    ((v << 1) ^ (v >> 63)) as u64
}

fn unzigzag(u: u64) -> i64 {
    ((u >> 1) as i64) ^ -((u & 1) as i64)
}

/// Undoes one pass of differencing (v[i] − v[i−1], with v[−1] = 0): prefix sums.
fn integrate(v: &mut [i64]) {
    for i in 1..v.len() {
        v[i] = v[i].wrapping_add(v[i - 1]);
    }
}

fn bits(v: i64) -> u64 {
    64 - u64::from(zigzag(v).leading_zeros())
}

const ORDERS: usize = MAX_ORDER as usize + 1;

/// The k-th differences (k = 0…6) of the next value, given the previous value's in `prev`
/// (zeros before the first): d_k = d_{k−1} − prev_{k−1}, in wrapping arithmetic. `prev`
/// becomes this value's.
#[inline]
fn differences(x: i64, prev: &mut [i64; ORDERS]) -> [i64; ORDERS] {
    let mut d = [0i64; ORDERS];
    d[0] = x;
    for k in 1..ORDERS {
        d[k] = d[k - 1].wrapping_sub(prev[k - 1]);
    }
    *prev = d;
    d
}

/// The difference order whose zigzagged values take the fewest bits (the lowest on a tie).
fn best_order(col: &[f64]) -> usize {
    let mut prev = [0i64; ORDERS];
    let mut cost = [0u64; ORDERS];
    for v in col {
        let d = differences(v.to_bits() as i64, &mut prev);
        for k in 0..ORDERS {
            cost[k] += bits(d[k]);
        }
    }
    (0..ORDERS).fold(0, |best, k| if cost[k] < cost[best] { k } else { best })
}

/// Values per window of [`sampled_best_order`], and windows per column.
const WINDOW: usize = 64;
const WINDOWS: usize = 4;

/// [`best_order`] judged on [`WINDOWS`] windows of [`WINDOW`] values spread over the
/// column (each after the [`MAX_ORDER`] values before it, so that the differences are
/// warmed up; the first starts the column, as the whole column's judgement does) when the column is longer than the windows together; the whole column
/// otherwise. Why: judging every value of a 4096-row block took 80 ns per row of the
/// paper's pendulum, a third of the whole encoding; four spread windows pick an order
/// as good to within 0.5 % of the block's size, and any order decodes bit for bit.
fn sampled_best_order(col: &[f64]) -> usize {
    let n = col.len();
    let warm = usize::from(MAX_ORDER);
    if n <= WINDOWS * (WINDOW + warm) {
        return best_order(col);
    }
    let mut cost = [0u64; ORDERS];
    for w in 0..WINDOWS {
        let start = (n - WINDOW) * w / (WINDOWS - 1);
        let from = start.saturating_sub(warm);
        let mut prev = [0i64; ORDERS];
        for (i, v) in col[from..start + WINDOW].iter().enumerate() {
            let d = differences(v.to_bits() as i64, &mut prev);
            if from + i >= start {
                for k in 0..ORDERS {
                    cost[k] += bits(d[k]);
                }
            }
        }
    }
    (0..ORDERS).fold(0, |best, k| if cost[k] < cost[best] { k } else { best })
}

/// Transposes the 8×8 byte matrix whose rows are `a` (row r = the bytes of `a[r]`,
/// little-endian): afterwards byte r of `a[c]` is what byte c of `a[r]` was. Three rounds
/// of block swaps (4×4, 2×2, 1×1), 24 operations for 64 bytes.
#[inline]
fn transpose_bytes(a: &mut [u64; 8]) {
    for r in 0..4 {
        let t = ((a[r] >> 32) ^ a[r + 4]) & 0x0000_0000_FFFF_FFFF;
        a[r] ^= t << 32;
        a[r + 4] ^= t;
    }
    for r in [0, 1, 4, 5] {
        let t = ((a[r] >> 16) ^ a[r + 2]) & 0x0000_FFFF_0000_FFFF;
        a[r] ^= t << 16;
        a[r + 2] ^= t;
    }
    for r in [0, 2, 4, 6] {
        let t = ((a[r] >> 8) ^ a[r + 1]) & 0x00FF_00FF_00FF_00FF;
        a[r] ^= t << 8;
        a[r + 1] ^= t;
    }
}

/// Writes the 8 byte planes of `values` (zigzagged, their bits read as u64; plane p = byte
/// p of every value, plane 0 first)
/// into `planes` (8 × values.len() bytes). Eight values at a time through one 8×8 byte
/// transpose: a pass per plane cost 8 loads and shifts per value.
fn split_planes(values: &[i64], planes: &mut [u8]) {
    let n = values.len();
    debug_assert_eq!(planes.len(), 8 * n);
    let whole = n - n % 8;
    for i in (0..whole).step_by(8) {
        let mut a: [u64; 8] = std::array::from_fn(|k| values[i + k] as u64);
        transpose_bytes(&mut a);
        for (p, word) in a.iter().enumerate() {
            planes[p * n + i..p * n + i + 8].copy_from_slice(&word.to_le_bytes());
        }
    }
    for (i, &v) in values.iter().enumerate().skip(whole) {
        for p in 0..8 {
            planes[p * n + i] = (v as u64 >> (8 * p)) as u8;
        }
    }
}

/// Encodes the columns (each of the same length n ≤ u32::MAX, at most u16::MAX columns)
/// into `out` (cleared first). `work` is scratch space, kept by the caller so that a run
/// does not allocate per block.
pub fn encode(columns: &[Vec<f64>], work: &mut Vec<i64>, out: &mut Vec<u8>) {
    let n = columns.first().map_or(0, Vec::len);
    debug_assert!(columns.iter().all(|c| c.len() == n));
    debug_assert!(columns.len() <= usize::from(u16::MAX));
    out.clear();
    out.push(VERSION);
    out.extend_from_slice(&(n as u32).to_le_bytes());
    out.extend_from_slice(&(columns.len() as u16).to_le_bytes());
    for col in columns {
        let order = sampled_best_order(col);
        // The order-th differences as order passes of first differences (with 0 before
        // the first value): the same wrapping arithmetic as `differences`, in loops the
        // compiler vectorises.
        work.clear();
        work.extend(col.iter().map(|v| v.to_bits() as i64));
        for _ in 0..order {
            let mut prev = 0i64;
            for w in work.iter_mut() {
                let x = *w;
                *w = x.wrapping_sub(prev);
                prev = x;
            }
        }
        for w in work.iter_mut() {
            *w = zigzag(*w) as i64;
        }
        out.push(order as u8);
        let at = out.len();
        out.resize(at + 8 * n, 0);
        split_planes(work, &mut out[at..]);
    }
}

/// Decodes a block into its columns (`columns` is resized to the block's).
pub fn decode(block: &[u8], columns: &mut Vec<Vec<f64>>) -> Result<(), BlockError> {
    if block.len() < HEADER || block[0] != VERSION {
        return Err(BlockError::Malformed("no version-1 header"));
    }
    let n = u32::from_le_bytes(block[1..5].try_into().expect("4 bytes")) as usize;
    let c = u16::from_le_bytes(block[5..7].try_into().expect("2 bytes")) as usize;
    let per_column = n
        .checked_mul(8)
        .and_then(|b| b.checked_add(1))
        .ok_or(BlockError::Malformed("a row count that overflows"))?;
    if per_column
        .checked_mul(c)
        .and_then(|b| b.checked_add(HEADER))
        != Some(block.len())
    {
        return Err(BlockError::Malformed(
            "a size that is not its rows × columns",
        ));
    }
    if c == 0 && n > 0 {
        return Err(BlockError::Malformed("rows without columns"));
    }
    columns.resize_with(c, Vec::new);
    let mut work = vec![0i64; n];
    for (j, col) in columns.iter_mut().enumerate() {
        let at = HEADER + j * per_column;
        let order = block[at];
        if order > MAX_ORDER {
            return Err(BlockError::Malformed("a difference order above 6"));
        }
        let planes = &block[at + 1..at + per_column];
        for (i, w) in work.iter_mut().enumerate() {
            let mut u = 0u64;
            for plane in 0..8 {
                u |= u64::from(planes[plane * n + i]) << (8 * plane);
            }
            *w = unzigzag(u);
        }
        for _ in 0..order {
            integrate(&mut work);
        }
        col.clear();
        col.extend(work.iter().map(|&v| f64::from_bits(v as u64)));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn round_trip(columns: &[Vec<f64>]) -> Vec<Vec<f64>> {
        let (mut work, mut out, mut back) = (Vec::new(), Vec::new(), Vec::new());
        encode(columns, &mut work, &mut out);
        decode(&out, &mut back).expect("decodes");
        back
    }

    fn same_bits(a: &[Vec<f64>], b: &[Vec<f64>]) -> bool {
        a.len() == b.len()
            && a.iter().zip(b).all(|(x, y)| {
                x.len() == y.len() && x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits())
            })
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 256, rng_seed: proptest::test_runner::RngSeed::Fixed(10), ..ProptestConfig::default() })]

        #[test]
        fn any_bit_patterns_come_back_bit_for_bit(
            bits in proptest::collection::vec(proptest::collection::vec(any::<u64>(), 0..40), 1..5)
        ) {
            let n = bits.iter().map(Vec::len).min().unwrap_or(0);
            let columns: Vec<Vec<f64>> =
                bits.iter().map(|c| c[..n].iter().map(|&b| f64::from_bits(b)).collect()).collect();
            prop_assert!(same_bits(&round_trip(&columns), &columns));
        }

        #[test]
        fn smooth_signals_with_jumps_come_back_bit_for_bit(
            freq in 0.01f64..50.0, scale in -300i32..300, jump in 0usize..500
        ) {
            let s = 10f64.powi(scale);
            let sig: Vec<f64> = (0..500).map(|k| (k as f64 * 1e-3 * freq).sin() * s).collect();
            let held: Vec<f64> = (0..500).map(|k| if k < jump { 1.0 } else { -s }).collect();
            let columns = vec![sig, held];
            prop_assert!(same_bits(&round_trip(&columns), &columns));
        }
    }

    #[test]
    fn the_byte_transpose_puts_byte_c_of_row_r_at_byte_r_of_row_c() {
        let rows: [u64; 8] = std::array::from_fn(|r| {
            u64::from_le_bytes(std::array::from_fn(|c| (16 * r + c) as u8))
        });
        let mut a = rows;
        transpose_bytes(&mut a);
        for (r, row) in rows.iter().enumerate() {
            for (c, column) in a.iter().enumerate() {
                assert_eq!(column.to_le_bytes()[r], row.to_le_bytes()[c], "r {r} c {c}");
            }
        }
    }

    #[test]
    fn planes_split_eight_at_a_time_are_those_split_one_value_at_a_time() {
        for n in [0, 1, 7, 8, 9, 64, 100] {
            let values: Vec<i64> = (0..n as u64)
                .map(|i| (i.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (i << 40)) as i64)
                .collect();
            let mut planes = vec![0u8; 8 * n];
            split_planes(&values, &mut planes);
            for (i, &v) in values.iter().enumerate() {
                for p in 0..8 {
                    assert_eq!(
                        planes[p * n + i],
                        (v as u64 >> (8 * p)) as u8,
                        "n {n} i {i} p {p}"
                    );
                }
            }
        }
    }

    #[test]
    fn a_long_block_judged_on_windows_comes_back_bit_for_bit_and_keeps_a_smooth_signals_order() {
        let n = 4096;
        let smooth: Vec<f64> = (0..n).map(|i| (i as f64 * 1e-3).sin()).collect();
        let held: Vec<f64> = (0..n).map(|i| ((i / 700) as f64).cos()).collect();
        let noise: Vec<f64> = (0..n as u64)
            .map(|i| f64::from_bits(i.wrapping_mul(0x9E37_79B9_7F4A_7C15)))
            .collect();
        let columns = vec![smooth.clone(), held.clone(), noise];
        assert!(same_bits(&round_trip(&columns), &columns));
        assert_eq!(sampled_best_order(&smooth), best_order(&smooth));
        assert_eq!(sampled_best_order(&held), best_order(&held));
    }

    #[test]
    fn special_values_come_back_bit_for_bit() {
        let col = vec![
            0.0,
            -0.0,
            f64::NAN,
            f64::from_bits(0x7ff8_dead_beef_0001),
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MIN_POSITIVE / 3.0,
            f64::MAX,
            -f64::MAX,
        ];
        let columns = vec![col.clone(), col.iter().rev().copied().collect()];
        assert!(same_bits(&round_trip(&columns), &columns));
        assert!(same_bits(&round_trip(&[Vec::new()]), &[Vec::new()]));
    }

    #[test]
    fn a_smooth_signal_is_stored_as_high_order_differences_whose_high_bytes_are_zero() {
        // Within one binade ([1, 2)): bit patterns are then linear in the value.
        let sig: Vec<f64> = (0..BLOCK_ROWS)
            .map(|k| 1.5 + 0.4 * (k as f64 * 1e-3).sin())
            .collect();
        let (mut work, mut out) = (Vec::new(), Vec::new());
        encode(&[sig], &mut work, &mut out);
        assert!(out[HEADER] >= 4, "order {} for a sine", out[HEADER]);
        let planes = &out[HEADER + 1..];
        let zero_planes = (0..8)
            .filter(|p| {
                planes[p * BLOCK_ROWS + 8..(p + 1) * BLOCK_ROWS]
                    .iter()
                    .all(|&b| b == 0)
            })
            .count();
        assert!(zero_planes >= 5, "{zero_planes} of 8 byte planes are zero");
    }

    #[test]
    fn a_damaged_block_is_refused_not_misread() {
        let (mut work, mut out, mut back) = (Vec::new(), Vec::new(), Vec::new());
        encode(&[vec![1.0, 2.0, 3.0]], &mut work, &mut out);
        assert!(decode(&out[..out.len() - 1], &mut back).is_err());
        let mut wrong_order = out.clone();
        wrong_order[HEADER] = 9;
        assert!(decode(&wrong_order, &mut back).is_err());
        let mut wrong_version = out;
        wrong_version[0] = 2;
        assert!(decode(&wrong_version, &mut back).is_err());
        assert!(decode(&[], &mut back).is_err());
        // n = u32::MAX rows of no columns: refused, not allocated.
        assert!(decode(&[1, 255, 255, 255, 255, 0, 0], &mut back).is_err());
    }
}
