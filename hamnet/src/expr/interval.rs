//! Interval arithmetic with outward rounding: an enclosure of every value an expression
//! takes over a box. What certify's Hessian polytope and regional levels rest on.
//!
//! Rounding: +, −, ·, / are correctly rounded in IEEE 754, and the sign of their exact
//! rounding error (TwoSum, an FMA) says which way each endpoint was rounded, so an endpoint
//! moves one ulp outward only when it was rounded inward (exact results stay exact: the
//! bound of k + 3k₃x² at x = 0 is k, not the float below it); √ moves one ulp; the library functions (sin, exp, …) are within a
//! few ulps, so their endpoints move 4 ulps outward. Ranges known exactly (|sin| ≤ 1,
//! eˣ > 0, …) clamp the result. A NaN endpoint means "nothing known" and is widened to the
//! whole line by the consumer (`Interval::is_bounded`).
//!
//! Why not a crate: `inari` (the IEEE 1788 implementation) needs a nightly-era target
//! configuration (`-C target-cpu=haswell`) and GMP/MPFR built from source for its
//! transcendental functions — neither fits a stable, two-command set-up.

use super::graph::Func;
use std::f64::consts::PI;

/// A closed interval [lo, hi] (endpoints may be infinite).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    /// Lower endpoint.
    pub lo: f64,
    /// Upper endpoint.
    pub hi: f64,
}

fn down(x: f64, ulps: u32) -> f64 {
    let mut v = x;
    for _ in 0..ulps {
        v = v.next_down();
    }
    v
}

fn up(x: f64, ulps: u32) -> f64 {
    let mut v = x;
    for _ in 0..ulps {
        v = v.next_up();
    }
    v
}

/// How a rounded result r compares with the exact one: the exact value is r + e with
/// this e's sign (0: exact).
#[derive(Clone, Copy)]
struct Rounded {
    r: f64,
    e: f64,
}

impl Rounded {
    /// A result whose rounding direction is unknown (an underflow): widen both ways.
    fn unsure(r: f64) -> Self {
        Self { r, e: f64::NAN }
    }

    fn down(self) -> f64 {
        if self.r.is_nan() {
            return f64::NAN;
        }
        if self.e.is_nan() && self.r.is_finite() {
            return self.r.next_down();
        }
        if self.r == f64::INFINITY && self.e.is_nan() {
            return f64::MAX;
        }
        if self.e < 0.0 {
            self.r.next_down()
        } else {
            self.r
        }
    }
    fn up(self) -> f64 {
        if self.r.is_nan() {
            return f64::NAN;
        }
        if self.r == f64::NEG_INFINITY && self.e.is_nan() {
            return f64::MIN;
        }
        if self.e.is_nan() && self.r.is_finite() {
            return self.r.next_up();
        }
        if self.e > 0.0 {
            self.r.next_up()
        } else {
            self.r
        }
    }
}

/// a + b with the sign of its rounding error (Knuth's TwoSum); infinite operands are exact.
fn sum(a: f64, b: f64) -> Rounded {
    let r = a + b;
    if !(a.is_finite() && b.is_finite()) {
        return Rounded { r, e: 0.0 };
    }
    if !r.is_finite() {
        return Rounded { r, e: f64::NAN };
    }
    let bb = r - a;
    let e = (a - (r - bb)) + (b - bb);
    Rounded { r, e }
}

/// a · b with the sign of its rounding error (an FMA); 0 · ∞ = 0 (an exact zero endpoint).
fn product(a: f64, b: f64) -> Rounded {
    if a == 0.0 || b == 0.0 {
        return Rounded { r: 0.0, e: 0.0 };
    }
    let r = a * b;
    if !(a.is_finite() && b.is_finite()) {
        return Rounded { r, e: 0.0 };
    }
    if !r.is_finite() {
        return Rounded { r, e: f64::NAN };
    }
    if r.abs() < f64::MIN_POSITIVE {
        // The FMA's error term underflows: the direction is not known.
        return Rounded::unsure(r);
    }
    Rounded {
        r,
        e: a.mul_add(b, -r),
    }
}

/// 1 / b with the sign of its rounding error (1 − r·b, exactly, by an FMA).
fn reciprocal(b: f64) -> Rounded {
    let r = 1.0 / b;
    if !b.is_finite() || !r.is_finite() {
        return Rounded { r, e: 0.0 };
    }
    if r.abs() < f64::MIN_POSITIVE {
        return Rounded::unsure(r);
    }
    // 1 = r·b + rem exactly; the exact 1/b is r + rem/b: its sign says the direction.
    let rem = (-r).mul_add(b, 1.0);
    let e = if rem == 0.0 {
        0.0
    } else {
        rem.signum() * b.signum()
    };
    Rounded { r, e }
}

const LIB_ULPS: u32 = 4;

impl Interval {
    /// [lo, hi].
    pub fn new(lo: f64, hi: f64) -> Self {
        Self { lo, hi }
    }

    /// The single point x.
    pub fn point(x: f64) -> Self {
        Self { lo: x, hi: x }
    }

    /// The whole real line.
    pub fn entire() -> Self {
        Self::new(f64::NEG_INFINITY, f64::INFINITY)
    }

    /// Both endpoints finite.
    pub fn is_bounded(&self) -> bool {
        self.lo.is_finite() && self.hi.is_finite()
    }

    /// No NaN endpoint (the function is defined on the whole interval).
    pub fn is_defined(&self) -> bool {
        !self.lo.is_nan() && !self.hi.is_nan()
    }

    /// Whether 0 lies in the interval.
    pub fn contains_zero(&self) -> bool {
        self.lo <= 0.0 && 0.0 <= self.hi
    }

    /// The smallest interval containing both.
    pub fn hull(self, o: Self) -> Self {
        Self::new(self.lo.min(o.lo), self.hi.max(o.hi))
    }

    fn rounded(lo: f64, hi: f64, ulps: u32) -> Self {
        Self::new(down(lo, ulps), up(hi, ulps))
    }

    fn undefined() -> Self {
        Self::new(f64::NAN, f64::NAN)
    }

    fn plus(self, o: Self) -> Self {
        Self::new(sum(self.lo, o.lo).down(), sum(self.hi, o.hi).up())
    }

    fn minus(self, o: Self) -> Self {
        self.plus(o.negated())
    }

    fn negated(self) -> Self {
        Self::new(-self.hi, -self.lo)
    }

    fn times(self, o: Self) -> Self {
        let p = [
            product(self.lo, o.lo),
            product(self.lo, o.hi),
            product(self.hi, o.lo),
            product(self.hi, o.hi),
        ];
        let lo = p.iter().map(|r| r.down()).fold(f64::INFINITY, f64::min);
        let hi = p.iter().map(|r| r.up()).fold(f64::NEG_INFINITY, f64::max);
        Self::new(lo, hi)
    }

    /// The whole line when b contains 0, unless a is exactly 0.
    fn over(self, o: Self) -> Self {
        if self.lo == 0.0 && self.hi == 0.0 {
            return Self::point(0.0);
        }
        if o.contains_zero() {
            return Self::entire();
        }
        let inv = Self::new(reciprocal(o.hi).down(), reciprocal(o.lo).up());
        self.times(inv)
    }

    /// aⁿ for an integer n.
    pub fn powi(self, n: i32) -> Self {
        if n == 0 {
            return Self::point(1.0);
        }
        if n < 0 {
            return Self::point(1.0).over(self.powi(-n));
        }
        // Repeated outward-rounded products: exact where the powers are exact.
        let pw = |x: f64, dir_up: bool| {
            let mut acc = 1.0f64;
            for _ in 0..n {
                let p = product(acc, x.abs());
                acc = if dir_up { p.up() } else { p.down() };
            }
            acc
        };
        let (a, b) = (self.lo.abs(), self.hi.abs());
        if n % 2 == 1 {
            let signed = |x: f64, dir_up: bool| {
                if x >= 0.0 {
                    pw(x, dir_up)
                } else {
                    -pw(x, !dir_up)
                }
            };
            return Self::new(signed(self.lo, false), signed(self.hi, true));
        }
        if self.contains_zero() {
            Self::new(0.0, pw(a.max(b), true))
        } else {
            Self::new(pw(a.min(b), false), pw(a.max(b), true))
        }
    }

    /// aᵇ = exp(b·ln a), defined for a > 0 (the whole line otherwise: nothing known).
    pub fn pow(self, o: Self) -> Self {
        if self.lo <= 0.0 {
            return Self::undefined();
        }
        o.times(self.call(Func::Log)).call(Func::Exp)
    }

    /// f(a).
    pub fn call(self, f: Func) -> Self {
        let Self { lo, hi } = self;
        let monotone = |g: fn(f64) -> f64| Self::rounded(g(lo), g(hi), LIB_ULPS);
        match f {
            Func::Cos => cos_range(lo, hi),
            Func::Sin => cos_range(lo - PI / 2.0, hi - PI / 2.0).widen_for_shift(lo, hi),
            Func::Exp => {
                let r = monotone(f64::exp);
                Self::new(r.lo.max(0.0), r.hi)
            }
            Func::Log => {
                if hi <= 0.0 {
                    return Self::undefined();
                }
                let l = if lo <= 0.0 {
                    f64::NEG_INFINITY
                } else {
                    down(lo.ln(), LIB_ULPS)
                };
                Self::new(l, up(hi.ln(), LIB_ULPS))
            }
            Func::Sqrt => {
                if hi < 0.0 {
                    return Self::undefined();
                }
                Self::new(down(lo.max(0.0).sqrt(), 1).max(0.0), up(hi.sqrt(), 1))
            }
            Func::Tanh => {
                let r = monotone(f64::tanh);
                Self::new(r.lo.max(-1.0), r.hi.min(1.0))
            }
            Func::Sinh => monotone(f64::sinh),
            Func::Atan => {
                let r = monotone(f64::atan);
                Self::new(r.lo.max(-PI / 2.0 - 1e-15), r.hi.min(PI / 2.0 + 1e-15))
            }
            Func::Cosh => {
                let m = lo.abs().max(hi.abs());
                let top = up(m.cosh(), LIB_ULPS);
                if self.contains_zero() {
                    Self::new(1.0, top)
                } else {
                    let n = lo.abs().min(hi.abs());
                    Self::new(down(n.cosh(), LIB_ULPS).max(1.0), top)
                }
            }
        }
    }

    /// sin over [lo, hi] was computed as cos over the interval shifted by π/2, whose
    /// endpoints are rounded: unless the range is already [−1, 1], widen by the shift's
    /// rounding error (|lo|, |hi| · 2⁻⁵²), since |cos'| ≤ 1.
    fn widen_for_shift(self, lo: f64, hi: f64) -> Self {
        if self.lo == -1.0 && self.hi == 1.0 {
            return self;
        }
        let e = (lo.abs().max(hi.abs()) + PI) * f64::EPSILON;
        Self::new((self.lo - e).max(-1.0), (self.hi + e).min(1.0))
    }
}

impl std::ops::Add for Interval {
    type Output = Self;
    /// a + b.
    fn add(self, o: Self) -> Self {
        self.plus(o)
    }
}

impl std::ops::Sub for Interval {
    type Output = Self;
    /// a − b.
    fn sub(self, o: Self) -> Self {
        self.minus(o)
    }
}

impl std::ops::Mul for Interval {
    type Output = Self;
    /// a · b.
    fn mul(self, o: Self) -> Self {
        self.times(o)
    }
}

impl std::ops::Div for Interval {
    type Output = Self;
    /// a / b (the whole line when b contains 0, unless a is exactly 0).
    fn div(self, o: Self) -> Self {
        self.over(o)
    }
}

impl std::ops::Neg for Interval {
    type Output = Self;
    /// −a (exact).
    fn neg(self) -> Self {
        self.negated()
    }
}

/// The range of cos over [lo, hi], enclosed: extrema at interior multiples of π (counted
/// generously near the endpoints), endpoints 4 ulps outward, clamped to [−1, 1].
fn cos_range(lo: f64, hi: f64) -> Interval {
    if !(lo.is_finite() && hi.is_finite()) || hi - lo >= 2.0 * PI {
        return Interval::new(-1.0, 1.0);
    }
    let (a, b) = (lo.cos(), hi.cos());
    let (mut min, mut max) = (down(a.min(b), LIB_ULPS), up(a.max(b), LIB_ULPS));
    // lo/π carries a relative error of a few ulps: count extrema near the ends generously.
    let slack = |k: f64| 1e-12 + k.abs() * 1e-14;
    let (klo, khi) = (lo / PI, hi / PI);
    let k0 = (klo - slack(klo)).ceil() as i64;
    let k1 = (khi + slack(khi)).floor() as i64;
    for k in k0..=k1 {
        if k.rem_euclid(2) == 0 {
            max = 1.0;
        } else {
            min = -1.0;
        }
    }
    Interval::new(min.max(-1.0), max.min(1.0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn encloses(i: Interval, v: f64) -> bool {
        i.lo <= v && v <= i.hi
    }

    #[test]
    fn cos_over_the_whole_line_is_minus_one_to_one() {
        assert_eq!(Interval::entire().call(Func::Cos), Interval::new(-1.0, 1.0));
        assert_eq!(Interval::entire().call(Func::Sin), Interval::new(-1.0, 1.0));
    }

    #[test]
    fn even_powers_are_non_negative_over_an_interval_around_zero() {
        let i = Interval::new(-2.0, 1.0).powi(2);
        assert_eq!(i.lo, 0.0);
        assert!(i.hi >= 4.0 && i.hi < 4.0 + 1e-12);
        assert_eq!(Interval::entire().powi(2).lo, 0.0);
    }

    #[test]
    fn division_by_an_interval_containing_zero_is_the_whole_line() {
        let i = Interval::point(1.0) / Interval::new(-1.0, 1.0);
        assert!(!i.is_bounded());
    }

    #[test]
    fn an_underflowing_product_is_not_taken_for_an_exact_zero() {
        let i = Interval::point(1e-200) * Interval::point(1e-200);
        assert!(i.lo <= 0.0 && i.hi > 0.0, "{i:?}");
    }

    #[test]
    fn log_of_a_negative_interval_is_undefined() {
        assert!(!Interval::new(-2.0, -1.0).call(Func::Log).is_defined());
    }

    proptest! {
        #[test]
        fn every_function_encloses_its_values(lo in -20.0..20.0f64, w in 0.0..10.0f64, t in 0.0..1.0f64) {
            let hi = lo + w;
            let x = lo + t * w;
            let i = Interval::new(lo, hi);
            for (_, f) in Func::ALL {
                let v = f.apply(x);
                let r = i.call(f);
                if v.is_finite() && r.is_defined() {
                    prop_assert!(encloses(r, v), "{f:?} over [{lo}, {hi}] = {r:?} misses f({x}) = {v}");
                }
            }
            for n in -3..=5 {
                let v = x.powi(n);
                let r = i.powi(n);
                if v.is_finite() {
                    prop_assert!(encloses(r, v), "x^{n} over [{lo}, {hi}] = {r:?} misses {v}");
                }
            }
            let j = Interval::new(-1.5, 2.5);
            for y in [-1.5, 0.0, 1.0, 2.5] {
                prop_assert!(encloses(i * j, x * y));
                prop_assert!(encloses(i + j, x + y));
                prop_assert!(encloses(i - j, x - y));
            }
        }
    }
}
