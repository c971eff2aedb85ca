//! The lossless block codec of the recording's full-rate rows (`/rows`).
//!
//! Why a codec of our own: per-tick rows are smooth f64 signals whose low mantissa bits
//! are rounding noise, and a generic compressor sees noise (zstd alone: ~38 bytes per
//! row of 7 values). Within a binade an f64's bit pattern, read as an integer, is linear
//! in its value, so integer differences of bit patterns act like differences of the
//! signal in ulps; the 6th difference of a smooth signal sampled at 1 ms is a few ulps
//! of rounding noise. Wrapping integer arithmetic makes every step exactly invertible:
//! NaN payloads, ±0, infinities and subnormals come back bit for bit.
//!
//! Version 2 (written): per column, the zigzagged differences are cut at a byte width w
//! chosen per block — the w low byte planes of every value, and the few values that need
//! more (the differences jump at a zero crossing or a change of binade) whole, as
//! exceptions. Why: version 1 kept all 8 byte planes and left the zero high planes to
//! zstd (the MCAP chunk compression), which then read 56 bytes per row to find ~10; the
//! cut hands it about a quarter of that, and zstd's time is proportional to what it reads.
//!
//! Block layout (little-endian): `u8` version, `u32` rows n, `u16` columns c, then per
//! column
//! - version 1: a `u8` difference order k (0…[`MAX_ORDER`]) and the n values
//!   zigzag(Δᵏ bits) as 8 byte planes of n bytes each (plane 0 = the low bytes);
//! - version 2: a `u8` order k, a `u8` width w (0…8), a `u32` exception count e, the w
//!   low byte planes of the n values zigzag(Δᵏ bits), then e exceptions (w < 8), each a
//!   `u32` count of rows since the row after the previous exception (since row 0 for the
//!   first) and a `u64`, the bytes of the value above its w low bytes.

/// The codec's name, in the `/rows` channel's `codec` metadata.
pub const CODEC: &str = "hamnet-rows-v2";
/// Every codec name this hamnet reads (the block's version byte tells them apart).
pub const CODECS_READ: [&str; 2] = ["hamnet-rows-v1", CODEC];
/// Highest difference order tried per column and block.
pub const MAX_ORDER: u8 = 6;
/// Rows per block: a block is one `/rows` message (about 4 s at dt = 1 ms).
pub const BLOCK_ROWS: usize = 4096;

/// Rows per block for rows of `width` values: [`BLOCK_ROWS`], fewer when the block would
/// hold more than [`MAX_VALUES`] (rows of more than 1024 values).
pub fn block_rows(width: usize) -> usize {
    BLOCK_ROWS.min(MAX_VALUES / width.max(1)).max(1)
}
/// Most rows a block may hold: a decoder allocates for them before it reads the columns
/// (a version-2 column of zeros takes 6 bytes whatever its length).
pub const MAX_ROWS: usize = 1 << 20;
/// Most values (rows × columns) a block may hold, for the same reason: a malformed block of
/// a few hundred bytes must not make a reader allocate gigabytes (32 MiB at most).
pub const MAX_VALUES: usize = 1 << 22;
const VERSION: u8 = 2;
const HEADER: usize = 1 + 4 + 2;
/// Bytes of one exception: its row index and its value.
const EXCEPTION: usize = 4 + 8;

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

/// Writes the `width` low byte planes of `values` (plane p = byte p of every value, plane
/// 0 first) into `planes` (width × values.len() bytes). Eight values at a time through one
/// 8×8 byte transpose: a pass per plane cost 8 loads and shifts per value.
fn split_planes(values: &[u64], width: usize, planes: &mut [u8]) {
    let n = values.len();
    debug_assert!(width <= 8);
    debug_assert_eq!(planes.len(), width * n);
    let whole = n - n % 8;
    for i in (0..whole).step_by(8) {
        let mut a: [u64; 8] = values[i..i + 8].try_into().expect("8 values");
        transpose_bytes(&mut a);
        for (p, word) in a.iter().take(width).enumerate() {
            planes[p * n + i..p * n + i + 8].copy_from_slice(&word.to_le_bytes());
        }
    }
    for (i, &v) in values.iter().enumerate().skip(whole) {
        for p in 0..width {
            planes[p * n + i] = (v >> (8 * p)) as u8;
        }
    }
}

/// Bytes a value needs (0 for 0).
#[inline]
fn bytes_needed(u: u64) -> usize {
    (71 - u.leading_zeros() as usize) / 8
}

/// The byte width whose planes and exceptions take the fewest bytes (the narrowest on a
/// tie), from the count of values needing each number of bytes.
fn best_width(needed: &[u32; 9], n: usize) -> usize {
    let mut above = n; // values needing more than w bytes, for w = 0 first
    let mut best = (usize::MAX, 0);
    for (w, &count) in needed.iter().enumerate() {
        above -= count as usize;
        let cost = w * n + EXCEPTION * above;
        if cost < best.0 {
            best = (cost, w);
        }
    }
    best.1
}

/// zigzag(Δᴷ bits) of `col` into `work` (of its length), in one pass with the K
/// recurrences in registers (the same wrapping arithmetic as [`differences`]), counting
/// in `needed` the values that need each number of bytes.
fn zigzag_differences<const K: usize>(col: &[f64], work: &mut [u64], needed: &mut [u32; 9]) {
    let mut prev = [0i64; K];
    for (w, v) in work.iter_mut().zip(col) {
        let mut d = v.to_bits() as i64;
        for p in prev.iter_mut() {
            let next = d.wrapping_sub(*p);
            *p = d;
            d = next;
        }
        let z = zigzag(d);
        needed[bytes_needed(z)] += 1;
        *w = z;
    }
}

/// Encodes the columns (each of the same length n ≤ [`MAX_ROWS`], at most u16::MAX columns,
/// n × columns ≤ [`MAX_VALUES`])
/// into `out` (cleared first), in version 2. `work` is scratch space, kept by the caller so
/// that a run does not allocate per block.
pub fn encode(columns: &[Vec<f64>], work: &mut Vec<u64>, out: &mut Vec<u8>) {
    let n = columns.first().map_or(0, Vec::len);
    debug_assert!(columns.iter().all(|c| c.len() == n));
    debug_assert!(columns.len() <= usize::from(u16::MAX));
    debug_assert!(n <= MAX_ROWS && n * columns.len() <= MAX_VALUES);
    out.clear();
    out.push(VERSION);
    out.extend_from_slice(&(n as u32).to_le_bytes());
    out.extend_from_slice(&(columns.len() as u16).to_le_bytes());
    for col in columns {
        let order = sampled_best_order(col);
        let mut needed = [0u32; 9];
        work.clear();
        work.resize(n, 0);
        match order {
            0 => zigzag_differences::<0>(col, work, &mut needed),
            1 => zigzag_differences::<1>(col, work, &mut needed),
            2 => zigzag_differences::<2>(col, work, &mut needed),
            3 => zigzag_differences::<3>(col, work, &mut needed),
            4 => zigzag_differences::<4>(col, work, &mut needed),
            5 => zigzag_differences::<5>(col, work, &mut needed),
            _ => zigzag_differences::<6>(col, work, &mut needed),
        }
        let width = best_width(&needed, n);
        let exceptions: usize = needed[width + 1..].iter().map(|&c| c as usize).sum();
        out.push(order as u8);
        out.push(width as u8);
        out.extend_from_slice(&(exceptions as u32).to_le_bytes());
        let at = out.len();
        out.resize(at + width * n, 0);
        split_planes(work, width, &mut out[at..]);
        if exceptions > 0 {
            // width < 8 here: a value of 8 bytes is never an exception of width 8.
            let mut next = 0;
            for (i, &z) in work.iter().enumerate() {
                let high = z >> (8 * width);
                if high != 0 {
                    out.extend_from_slice(&((i - next) as u32).to_le_bytes());
                    out.extend_from_slice(&high.to_le_bytes());
                    next = i + 1;
                }
            }
        }
    }
}

/// Reads `len` bytes at `*at` of `block`, advancing `*at`.
fn take<'b>(block: &'b [u8], at: &mut usize, len: usize) -> Result<&'b [u8], BlockError> {
    let end = at
        .checked_add(len)
        .filter(|&e| e <= block.len())
        .ok_or(BlockError::Malformed("a block cut short"))?;
    let bytes = &block[*at..end];
    *at = end;
    Ok(bytes)
}

/// Reads `count` items of `size` bytes at `*at` of `block`, advancing `*at`.
fn take_items<'b>(
    block: &'b [u8],
    at: &mut usize,
    count: usize,
    size: usize,
) -> Result<&'b [u8], BlockError> {
    let len = count
        .checked_mul(size)
        .ok_or(BlockError::Malformed("a block cut short"))?;
    take(block, at, len)
}

/// Decodes a block (version 1 or 2) into its columns (`columns` is resized to the block's).
pub fn decode(block: &[u8], columns: &mut Vec<Vec<f64>>) -> Result<(), BlockError> {
    if block.len() < HEADER || !(1..=VERSION).contains(&block[0]) {
        return Err(BlockError::Malformed("no version-1 or version-2 header"));
    }
    let version = block[0];
    let n = u32::from_le_bytes(block[1..5].try_into().expect("4 bytes")) as usize;
    let c = u16::from_le_bytes(block[5..7].try_into().expect("2 bytes")) as usize;
    if c == 0 && n > 0 {
        return Err(BlockError::Malformed("rows without columns"));
    }
    if n > MAX_ROWS || n * c > MAX_VALUES {
        return Err(BlockError::Malformed(
            "more rows or values than a block holds",
        ));
    }
    // Every column holds at least its order byte and n bytes (version 1) or its 6 bytes
    // of column header (version 2): a row count the block cannot hold is refused before
    // anything is allocated for it.
    let least = if version == 1 { 1 + 8 * n } else { 6 };
    if least
        .checked_mul(c)
        .and_then(|b| b.checked_add(HEADER))
        .is_none_or(|b| b > block.len())
    {
        return Err(BlockError::Malformed("a block cut short"));
    }
    columns.resize_with(c, Vec::new);
    let mut work = vec![0u64; if c == 0 { 0 } else { n }];
    let mut at = HEADER;
    for col in columns.iter_mut() {
        let order = take(block, &mut at, 1)?[0];
        if order > MAX_ORDER {
            return Err(BlockError::Malformed("a difference order above 6"));
        }
        let (width, exceptions) = if version == 1 {
            (8, 0)
        } else {
            let w = take(block, &mut at, 1)?[0] as usize;
            if w > 8 {
                return Err(BlockError::Malformed("a byte width above 8"));
            }
            let e = u32::from_le_bytes(take(block, &mut at, 4)?.try_into().expect("4 bytes"));
            (w, e as usize)
        };
        let planes = take_items(block, &mut at, n, width)?;
        for (i, w) in work.iter_mut().enumerate() {
            let mut u = 0u64;
            for plane in 0..width {
                u |= u64::from(planes[plane * n + i]) << (8 * plane);
            }
            *w = u;
        }
        let listed = take_items(block, &mut at, exceptions, EXCEPTION)?;
        let mut next = 0usize;
        for e in listed.chunks_exact(EXCEPTION) {
            let gap = u32::from_le_bytes(e[..4].try_into().expect("4 bytes")) as usize;
            let i = next.saturating_add(gap);
            let high = u64::from_le_bytes(e[4..].try_into().expect("8 bytes"));
            if i >= n || width == 8 || (width > 0 && high >> (64 - 8 * width) != 0) {
                return Err(BlockError::Malformed(
                    "an exception past the rows or wider than a value",
                ));
            }
            work[i] |= high << (8 * width);
            next = i + 1;
        }
        let mut values: Vec<i64> = work.iter().map(|&u| unzigzag(u)).collect();
        for _ in 0..order {
            integrate(&mut values);
        }
        col.clear();
        col.extend(values.iter().map(|&v| f64::from_bits(v as u64)));
    }
    if at != block.len() {
        return Err(BlockError::Malformed("bytes after the last column"));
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
            let values: Vec<u64> = (0..n as u64)
                .map(|i| i.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (i << 40))
                .collect();
            for width in 0..=8 {
                let mut planes = vec![0u8; width * n];
                split_planes(&values, width, &mut planes);
                for (i, &v) in values.iter().enumerate() {
                    for p in 0..width {
                        assert_eq!(planes[p * n + i], (v >> (8 * p)) as u8, "n {n} i {i} p {p}");
                    }
                }
            }
        }
    }

    #[test]
    fn the_bytes_a_value_needs_are_its_significant_bytes() {
        assert_eq!(bytes_needed(0), 0);
        assert_eq!(bytes_needed(1), 1);
        assert_eq!(bytes_needed(255), 1);
        assert_eq!(bytes_needed(256), 2);
        assert_eq!(bytes_needed(u64::MAX >> 8), 7);
        assert_eq!(bytes_needed(u64::MAX), 8);
    }

    #[test]
    fn the_width_chosen_keeps_rare_large_values_as_exceptions_and_common_ones_in_planes() {
        // 1000 values of one byte, 3 of eight: one plane and three exceptions.
        let mut needed = [0u32; 9];
        needed[1] = 1000;
        needed[8] = 3;
        assert_eq!(best_width(&needed, 1003), 1);
        // Half of them needing two bytes: a second plane is cheaper than 500 exceptions.
        needed[2] = 500;
        assert_eq!(best_width(&needed, 1503), 2);
        // All zero: no plane at all.
        assert_eq!(best_width(&[7, 0, 0, 0, 0, 0, 0, 0, 0], 7), 0);
    }

    #[test]
    fn a_version_1_block_still_decodes() {
        // Version 1, 3 rows, 1 column, order 0: the bit patterns as 8 byte planes.
        let values = [1.0f64, -2.5, f64::NAN];
        let mut block = vec![1u8, 3, 0, 0, 0, 1, 0, 0];
        for p in 0..8 {
            for v in values {
                block.push((zigzag(v.to_bits() as i64) >> (8 * p)) as u8);
            }
        }
        let mut back = Vec::new();
        decode(&block, &mut back).expect("decodes");
        assert!(same_bits(&back, &[values.to_vec()]));
        assert!(decode(&block[..block.len() - 1], &mut back).is_err());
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
    fn a_smooth_signal_is_stored_as_high_order_differences_in_one_or_two_bytes_each() {
        // Within one binade ([1, 2)): bit patterns are then linear in the value.
        let sig: Vec<f64> = (0..BLOCK_ROWS)
            .map(|k| 1.5 + 0.4 * (k as f64 * 1e-3).sin())
            .collect();
        let (mut work, mut out) = (Vec::new(), Vec::new());
        encode(&[sig], &mut work, &mut out);
        assert!(out[HEADER] >= 4, "order {} for a sine", out[HEADER]);
        let width = out[HEADER + 1];
        assert!(width <= 2, "{width} bytes per value");
        let exceptions = u32::from_le_bytes(out[HEADER + 2..HEADER + 6].try_into().unwrap());
        assert!(exceptions <= 16, "{exceptions} exceptions");
        assert!(
            out.len() <= HEADER + 6 + 2 * BLOCK_ROWS + 16 * EXCEPTION,
            "{} bytes",
            out.len()
        );
    }

    #[test]
    fn a_block_with_exceptions_comes_back_bit_for_bit() {
        // Small steps with rare huge jumps: narrow planes and exceptions at the jumps.
        let col: Vec<f64> = (0..3000)
            .map(|k| {
                if k % 997 == 0 {
                    1e300 * k as f64
                } else {
                    1.0 + k as f64 * 1e-12
                }
            })
            .collect();
        let (mut work, mut out) = (Vec::new(), Vec::new());
        encode(std::slice::from_ref(&col), &mut work, &mut out);
        let exceptions = u32::from_le_bytes(out[HEADER + 2..HEADER + 6].try_into().unwrap());
        assert!(exceptions > 0 && out[HEADER + 1] < 8);
        assert!(same_bits(&round_trip(std::slice::from_ref(&col)), &[col]));
    }

    #[test]
    fn a_damaged_block_is_refused_not_misread() {
        let (mut work, mut out, mut back) = (Vec::new(), Vec::new(), Vec::new());
        encode(&[vec![1.0, 2.0, 3.0]], &mut work, &mut out);
        assert!(decode(&out[..out.len() - 1], &mut back).is_err());
        let mut wrong_order = out.clone();
        wrong_order[HEADER] = 9;
        assert!(decode(&wrong_order, &mut back).is_err());
        let mut wrong_width = out.clone();
        wrong_width[HEADER + 1] = 9;
        assert!(decode(&wrong_width, &mut back).is_err());
        let mut longer = out.clone();
        longer.push(0);
        assert!(decode(&longer, &mut back).is_err());
        let mut wrong_version = out;
        wrong_version[0] = 3;
        assert!(decode(&wrong_version, &mut back).is_err());
        assert!(decode(&[], &mut back).is_err());
        // n = u32::MAX rows of no columns, or of one column the block cannot hold:
        // refused, not allocated.
        assert!(decode(&[2, 255, 255, 255, 255, 0, 0], &mut back).is_err());
        assert!(decode(&[2, 255, 255, 255, 255, 1, 0, 0, 8, 0, 0, 0, 0], &mut back).is_err());
        assert!(decode(&[1, 255, 255, 255, 255, 1, 0, 0], &mut back).is_err());
        // 2^20 rows of 100 zero columns in 607 bytes: refused before 800 MB are asked for.
        let mut zeros = vec![2u8, 0, 0, 16, 0, 100, 0];
        for _ in 0..100 {
            zeros.extend_from_slice(&[0, 0, 0, 0, 0, 0]);
        }
        assert_eq!(
            decode(&zeros, &mut back),
            Err(BlockError::Malformed(
                "more rows or values than a block holds"
            ))
        );
    }
}
