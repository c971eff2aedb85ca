//! The one bisection of the certified region: a monotone predicate (certified below some
//! threshold, not above) narrowed to a tolerance. Every search of `certify` ends here, so
//! the termination guarantees are written once: a tolerance below the solver's own
//! resolution is refused up front, and the number of halvings is capped.

/// Finest tolerance a search accepts: Clarabel's feasibility tolerance is about 1e-8, so
/// a finer bisection would measure the solver's noise, not the certified region.
pub const MIN_TOLERANCE: f64 = 1e-9;

/// Most halvings of one bisection (from a bracket of 1e6 to 1e-9 takes 50).
pub const MAX_HALVINGS: u32 = 100;

/// A tolerance the searches cannot use.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error(
    "--tol must be finite and at least {MIN_TOLERANCE:e} (the SDP solver's resolution), got {0:e}"
)]
pub struct BadTolerance(pub f64);

/// Checks a search tolerance.
pub fn check_tolerance(tol: f64) -> Result<(), BadTolerance> {
    if tol.is_finite() && tol >= MIN_TOLERANCE {
        Ok(())
    } else {
        Err(BadTolerance(tol))
    }
}

/// The end of a bisection: `lo` holds (with its witness), `hi` fails.
#[derive(Debug, Clone, PartialEq)]
pub struct Bracket<T> {
    /// The largest value known to hold.
    pub lo: f64,
    /// The smallest value known to fail.
    pub hi: f64,
    /// What `holds` returned at `lo`.
    pub witness: T,
}

/// Narrows [lo, hi] — `lo` holds with `witness`, `hi` fails — until hi − lo ≤ `tol`,
/// there is no floating-point number between them, or [`MAX_HALVINGS`] halvings were
/// made. `holds(x)` returns the witness when x holds.
pub fn bisect<T, E>(
    lo: f64,
    hi: f64,
    witness: T,
    tol: f64,
    mut holds: impl FnMut(f64) -> Result<Option<T>, E>,
) -> Result<Bracket<T>, E> {
    let mut b = Bracket { lo, hi, witness };
    for _ in 0..MAX_HALVINGS {
        if b.hi - b.lo <= tol {
            break;
        }
        let mid = 0.5 * (b.lo + b.hi);
        if mid <= b.lo || mid >= b.hi {
            break;
        }
        match holds(mid)? {
            Some(w) => {
                b.lo = mid;
                b.witness = w;
            }
            None => b.hi = mid,
        }
    }
    Ok(b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn threshold(at: f64) -> impl FnMut(f64) -> Result<Option<f64>, ()> {
        move |x| Ok((x <= at).then_some(x))
    }

    proptest! {
        #[test]
        fn a_bisection_brackets_the_threshold_within_the_tolerance(
            at in 0.0f64..10.0,
            tol in 1e-9f64..1e-1,
        ) {
            let b = bisect(0.0, 10.0 + 1.0, 0.0, tol, threshold(at)).unwrap();
            prop_assert!(b.lo <= at && at < b.hi);
            prop_assert!(b.hi - b.lo <= tol);
            prop_assert_eq!(b.witness, b.lo);
        }
    }

    #[test]
    fn a_tolerance_below_the_resolution_still_ends() {
        let mut calls = 0;
        let b = bisect(0.0, 1.0, 0.0, 0.0, |x| {
            calls += 1;
            Ok::<_, ()>((x <= 0.3).then_some(x))
        })
        .unwrap();
        assert!(calls <= MAX_HALVINGS as usize);
        assert!(b.lo <= 0.3 && 0.3 < b.hi);
    }

    #[test]
    fn tolerances_the_solver_cannot_resolve_are_refused() {
        for bad in [0.0, 1e-17, 1e-300, -1.0, f64::NAN, f64::INFINITY] {
            assert!(check_tolerance(bad).is_err(), "{bad}");
        }
        assert!(check_tolerance(1e-3).is_ok());
    }
}
