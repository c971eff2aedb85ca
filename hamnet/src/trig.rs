//! sin and cos of the simulations, in Rust: the argument reduction and kernels of fdlibm
//! (Sun's freely distributable libm, as FreeBSD and musl still ship them; error below
//! 1 ulp), for |x| < 2²⁰·π/2, and the system's libm beyond.
//!
//! Why not the system's libm: a run's bits then depended on which libm the machine had
//! (glibc's `sin` has changed between releases), while the in-process simulator is the
//! reference every distributed run is compared with bit for bit and a recording should
//! replay the same anywhere; and glibc's `sincos` saves and restores the rounding mode
//! around every call (measured: 100 instructions a call, a quarter of an exact run of the
//! paper's loop, against ~45 here). Every sin and cos a simulation evaluates (the built-in
//! pendulum, `kind = "ph"` expressions) comes from here; certify's interval bounds do
//! not (they round outwards on their own).

// The coefficients are fdlibm's, written as published.
#![allow(clippy::excessive_precision)]

const S1: f64 = -1.66666666666666324348e-01;
const S2: f64 = 8.33333333332248946124e-03;
const S3: f64 = -1.98412698298579493134e-04;
const S4: f64 = 2.75573137070700676789e-06;
const S5: f64 = -2.50507602534068634195e-08;
const S6: f64 = 1.58969099521155010221e-10;

const C1: f64 = 4.16666666666666019037e-02;
const C2: f64 = -1.38888888888741095749e-03;
const C3: f64 = 2.48015872894767294178e-05;
const C4: f64 = -2.75573143513906633035e-07;
const C5: f64 = 2.08757232129817482790e-09;
const C6: f64 = -1.13596475577881948265e-11;

/// 2/π (fdlibm's `invpio2`, the same double).
const INV_PIO2: f64 = std::f64::consts::FRAC_2_PI;
/// π/2 in three parts of 33 bits (`PIO2_k`) and the tails after each (`PIO2_kT`).
const PIO2_1: f64 = 1.57079632673412561417e+00;
const PIO2_1T: f64 = 6.07710050650619224932e-11;
const PIO2_2: f64 = 6.07710050630396597660e-11;
const PIO2_2T: f64 = 2.02226624879595063154e-21;
const PIO2_3: f64 = 2.02226624871116645580e-21;
const PIO2_3T: f64 = 8.47842766036889956997e-32;

/// π/4: below it no reduction is needed.
const PIO4: f64 = std::f64::consts::FRAC_PI_4;
/// 2²⁰·π/2: up to here the three-part reduction is exact enough (fdlibm's "medium" case).
const MEDIUM: f64 = 1647099.3291652855;

/// sin(x + y) for |x| ≤ π/4, y the tail of x (|y| < ulp(x)/2); `tail` says whether y is
/// there at all (fdlibm's `__kernel_sin` with iy).
#[inline(always)]
fn kernel_sin(x: f64, y: f64, tail: bool) -> f64 {
    let z = x * x;
    let w = z * z;
    let r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6);
    let v = z * x;
    if tail {
        x - ((z * (0.5 * y - v * r) - y) - v * S1)
    } else {
        x + v * (S1 + z * r)
    }
}

/// cos(x + y) for |x| ≤ π/4, y the tail of x (fdlibm's `__kernel_cos`).
#[inline(always)]
fn kernel_cos(x: f64, y: f64) -> f64 {
    let z = x * x;
    let w = z * z;
    let r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    w + (((1.0 - w) - hz) + (z * r - x * y))
}

/// The biased exponent of x.
#[inline(always)]
fn exponent(x: f64) -> i64 {
    ((x.to_bits() >> 52) & 0x7ff) as i64
}

/// x = nπ/2 + (y0 + y1) for π/4 < |x| < [`MEDIUM`]: (n mod 4, y0, y1), |y0| ≤ π/4 (a
/// little more when x is next to a multiple of π/4), y1 the tail of y0.
#[inline(always)]
fn reduce(x: f64) -> (u8, f64, f64) {
    let f = (x * INV_PIO2).round_ties_even();
    let n = f as i64;
    let mut r = x - f * PIO2_1;
    let mut w = f * PIO2_1T;
    let mut y0 = r - w;
    // Cancellation: the first 33 + 53 bits of π/2 were not enough; take the next 33, and
    // again if need be (fdlibm's test on the exponents).
    let j = exponent(x);
    if j - exponent(y0) > 16 {
        let t = r;
        w = f * PIO2_2;
        r = t - w;
        w = f * PIO2_2T - ((t - r) - w);
        y0 = r - w;
        if j - exponent(y0) > 49 {
            let t = r;
            w = f * PIO2_3;
            r = t - w;
            w = f * PIO2_3T - ((t - r) - w);
            y0 = r - w;
        }
    }
    let y1 = (r - y0) - w;
    ((n & 3) as u8, y0, y1)
}

/// (sin x, cos x), each within 1 ulp. NaN and ±∞ give NaN; |x| ≥ 2²⁰·π/2 is handed to the
/// system's libm (simulated states never get there, and fdlibm's reduction for it is a
/// page of multi-word arithmetic).
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    let a = x.abs();
    if a <= PIO4 {
        // Below 2⁻²⁷ the polynomials give x and 1 anyway; fdlibm returns them directly.
        if a < 7.450580596923828e-9 {
            return (x, 1.0);
        }
        return (kernel_sin(x, 0.0, false), kernel_cos(x, 0.0));
    }
    if a >= MEDIUM || a.is_nan() {
        // Also ±∞.
        return x.sin_cos();
    }
    let (n, y0, y1) = reduce(x);
    let (s, c) = (kernel_sin(y0, y1, true), kernel_cos(y0, y1));
    match n {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

/// sin x ([`sin_cos`]'s first half, at the same cost: the simulations want both).
#[inline]
pub fn sin(x: f64) -> f64 {
    sin_cos(x).0
}

/// cos x ([`sin_cos`]'s second half).
#[inline]
pub fn cos(x: f64) -> f64 {
    sin_cos(x).1
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn ulps(a: f64, b: f64) -> u64 {
        (a.to_bits() as i64)
            .wrapping_sub(b.to_bits() as i64)
            .unsigned_abs()
    }

    /// Within 1 ulp of the system's (glibc's, correctly rounded in practice) values.
    fn close_to_libm(x: f64) -> Result<(), TestCaseError> {
        let (s, c) = sin_cos(x);
        let (ls, lc) = x.sin_cos();
        prop_assert!(ulps(s, ls) <= 1, "sin {x:e}: {s:e} vs {ls:e}");
        prop_assert!(ulps(c, lc) <= 1, "cos {x:e}: {c:e} vs {lc:e}");
        Ok(())
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 20_000, rng_seed: proptest::test_runner::RngSeed::Fixed(13), ..ProptestConfig::default() })]

        #[test]
        fn within_one_ulp_of_libm_where_pendulums_swing(x in -50.0..50.0f64) {
            close_to_libm(x)?;
        }

        #[test]
        fn within_one_ulp_of_libm_up_to_the_end_of_the_reduction(x in -MEDIUM..MEDIUM) {
            close_to_libm(x)?;
        }

        #[test]
        fn within_one_ulp_of_libm_for_small_arguments(e in -40i32..0, m in 1.0..2.0f64) {
            close_to_libm(m * 2f64.powi(e))?;
            close_to_libm(-m * 2f64.powi(e))?;
        }

        #[test]
        fn sin_is_odd_and_cos_even_to_the_bit(x in -1e4..1e4f64) {
            let (s, c) = sin_cos(x);
            let (sn, cn) = sin_cos(-x);
            prop_assert_eq!((-s).to_bits(), sn.to_bits());
            prop_assert_eq!(c.to_bits(), cn.to_bits());
        }
    }

    #[test]
    fn next_to_multiples_of_a_quarter_pi_it_stays_within_one_ulp() {
        // Where the reduction cancels most: the doubles nearest to kπ/2 (and π/4 ± ulps).
        for k in 1..2000i64 {
            let near = k as f64 * std::f64::consts::FRAC_PI_2;
            let mut x = near;
            for _ in 0..4 {
                close_to_libm(x).unwrap();
                close_to_libm(-x).unwrap();
                x = f64::from_bits(x.to_bits() + 1);
            }
        }
        for x in [
            PIO4,
            f64::from_bits(PIO4.to_bits() + 1),
            f64::from_bits(PIO4.to_bits() - 1),
        ] {
            close_to_libm(x).unwrap();
        }
    }

    #[test]
    fn the_constants_are_fdlibms_doubles() {
        assert_eq!(INV_PIO2.to_bits(), 0x3FE4_5F30_6DC9_C883);
        assert_eq!(PIO4.to_bits(), 0x3FE9_21FB_5444_2D18);
        assert_eq!(PIO2_1.to_bits(), 0x3FF9_21FB_5440_0000);
        assert_eq!(MEDIUM, 1048576.0 * std::f64::consts::FRAC_PI_2);
    }

    #[test]
    fn special_values_are_those_of_libm() {
        assert_eq!(sin_cos(0.0).0.to_bits(), 0.0f64.to_bits());
        assert_eq!(sin_cos(-0.0).0.to_bits(), (-0.0f64).to_bits());
        assert_eq!(sin_cos(0.0).1, 1.0);
        let tiny = f64::from_bits(1);
        assert_eq!(sin_cos(tiny), (tiny, 1.0));
        for x in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let (s, c) = sin_cos(x);
            assert!(s.is_nan() && c.is_nan(), "{x}");
        }
        for x in [MEDIUM, 1e7, -1e300, f64::MAX] {
            assert_eq!(sin_cos(x), x.sin_cos(), "{x}");
        }
        assert_eq!(sin(1.25), sin_cos(1.25).0);
        assert_eq!(cos(1.25), sin_cos(1.25).1);
    }
}
