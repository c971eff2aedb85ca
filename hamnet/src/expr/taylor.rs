//! A tape in Taylor mode: every register becomes a truncated series, computed one order
//! at a time (coefficient k of each register from coefficients 0..=k of its operands), so
//! that an expression model gives the exact integrator its Taylor coefficients.
//!
//! Each operation is lowered to primitives with a known recurrence (Moore's rules:
//! products by the Cauchy product, quotients, exp, log, √ and the sin/cos, sinh/cosh pairs
//! from their differential equations); integer powers by repeated squaring, aᵇ as
//! exp(b ln a), tanh and atan with one helper series each.

use super::graph::Func;
use super::tape::{Op, Tape};
use crate::ph::{
    product_coefficient, sin_cos_coefficient, sinh_cosh_coefficient, square_coefficient, Series,
    MAX_DEGREE,
};

/// One primitive: operands and results are series indices (the tape's registers, then
/// helper series).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Step {
    Copy {
        a: u32,
        to: u32,
    },
    One {
        to: u32,
    },
    Add {
        a: u32,
        b: u32,
        to: u32,
    },
    Sub {
        a: u32,
        b: u32,
        to: u32,
    },
    Neg {
        a: u32,
        to: u32,
    },
    Mul {
        a: u32,
        b: u32,
        to: u32,
    },
    Square {
        a: u32,
        to: u32,
    },
    Div {
        a: u32,
        b: u32,
        to: u32,
    },
    Recip {
        a: u32,
        to: u32,
    },
    Exp {
        a: u32,
        to: u32,
    },
    Log {
        a: u32,
        to: u32,
    },
    Sqrt {
        a: u32,
        to: u32,
    },
    SinCos {
        a: u32,
        sin: u32,
        cos: u32,
    },
    SinhCosh {
        a: u32,
        sinh: u32,
        cosh: u32,
    },
    /// c = tanh a, with `square` = c² (c' = (1 − c²)a').
    Tanh {
        a: u32,
        to: u32,
        square: u32,
    },
    /// c = atan a, with `denominator` = 1 + a² (c' = a'/(1 + a²)).
    Atan {
        a: u32,
        to: u32,
        denominator: u32,
    },
}

/// A [`Tape`] lowered to series recurrences.
#[derive(Debug, Clone, PartialEq)]
pub struct TaylorTape {
    vars: usize,
    constants: Vec<f64>,
    steps: Vec<Step>,
    outputs: Vec<u32>,
    series: usize,
    /// The series whose zero is a branch point of the real function the tape computes
    /// (the arguments of its logarithms and square roots; aᵇ is exp(b ln a)).
    branch_arguments: Vec<u32>,
}

/// How far towards its zero a branch argument may move within a step, relative to its
/// value at the step's start: it keeps at least (1 − θ)|a(0)|, room for the truncated
/// terms. Why: on the far side of such a zero the real function (|q| = √(q²),
/// a kink of (q²)^1.5) is not the series' analytic continuation, and nothing in the
/// coefficients shows it when the continuation is smooth.
const BRANCH_MARGIN: f64 = 0.5;

impl TaylorTape {
    /// The tape's operations as series primitives.
    pub fn new(tape: &Tape) -> Self {
        let (vars, constants, ops, outputs) = tape.parts();
        let base = vars + constants.len();
        let mut series = base + ops.len();
        let mut helper = || {
            series += 1;
            (series - 1) as u32
        };
        let mut steps = Vec::with_capacity(ops.len());
        for (k, op) in ops.iter().enumerate() {
            let to = (base + k) as u32;
            match *op {
                Op::Add(a, b) => steps.push(Step::Add { a, b, to }),
                Op::Sub(a, b) => steps.push(Step::Sub { a, b, to }),
                Op::Mul(a, b) if a == b => steps.push(Step::Square { a, to }),
                Op::Mul(a, b) => steps.push(Step::Mul { a, b, to }),
                Op::Div(a, b) => steps.push(Step::Div { a, b, to }),
                Op::Neg(a) => steps.push(Step::Neg { a, to }),
                Op::Powi(a, n) => {
                    let magnitude = n.unsigned_abs();
                    let power_to = if n < 0 { helper() } else { to };
                    power(a, magnitude, power_to, &mut steps, &mut helper);
                    if n < 0 {
                        steps.push(Step::Recip { a: power_to, to });
                    }
                }
                Op::Pow(a, b) => {
                    let (log, product) = (helper(), helper());
                    steps.push(Step::Log { a, to: log });
                    steps.push(Step::Mul {
                        a: b,
                        b: log,
                        to: product,
                    });
                    steps.push(Step::Exp { a: product, to });
                }
                Op::Call(f, a) => match f {
                    Func::Sin => steps.push(Step::SinCos {
                        a,
                        sin: to,
                        cos: helper(),
                    }),
                    Func::Cos => steps.push(Step::SinCos {
                        a,
                        sin: helper(),
                        cos: to,
                    }),
                    Func::Sinh => steps.push(Step::SinhCosh {
                        a,
                        sinh: to,
                        cosh: helper(),
                    }),
                    Func::Cosh => steps.push(Step::SinhCosh {
                        a,
                        sinh: helper(),
                        cosh: to,
                    }),
                    Func::Exp => steps.push(Step::Exp { a, to }),
                    Func::Log => steps.push(Step::Log { a, to }),
                    Func::Sqrt => steps.push(Step::Sqrt { a, to }),
                    Func::Tanh => steps.push(Step::Tanh {
                        a,
                        to,
                        square: helper(),
                    }),
                    Func::Atan => steps.push(Step::Atan {
                        a,
                        to,
                        denominator: helper(),
                    }),
                },
                Op::SinCos { arg, cos_at } => steps.push(Step::SinCos {
                    a: arg,
                    sin: to,
                    cos: (base + cos_at as usize) as u32,
                }),
                Op::CosSin { arg, sin_at } => steps.push(Step::SinCos {
                    a: arg,
                    sin: (base + sin_at as usize) as u32,
                    cos: to,
                }),
                Op::Computed => {}
            }
        }
        let branch_arguments = steps
            .iter()
            .filter_map(|step| match *step {
                Step::Log { a, .. } | Step::Sqrt { a, .. } => Some(a),
                _ => None,
            })
            .collect();
        Self {
            vars,
            constants: constants.to_vec(),
            steps,
            outputs: outputs.to_vec(),
            series,
            branch_arguments,
        }
    }

    /// Whether the tape takes a logarithm or a square root (whose argument's zero its
    /// series may not be carried across: [`TaylorTape::zero_free_length`]).
    pub fn has_branch_points(&self) -> bool {
        !self.branch_arguments.is_empty()
    }

    /// The longest τ ≤ `h` over which no branch argument's series, of degree `degree` in
    /// `s`, comes closer to 0 than half its value at τ = 0 (`BRANCH_MARGIN`), by the bound
    /// |a(τ)| ≥ |a₀| − Σₖ max(0, −sign(a₀) aₖ) τᵏ: only the terms that pull towards 0
    /// count (an argument moving away from its zero does not limit the step). 0 for an
    /// argument that is 0, or not finite, at the start.
    pub fn zero_free_length(&self, s: &[Series], degree: usize, h: f64) -> f64 {
        let degree = degree.min(MAX_DEGREE);
        let mut reach = h;
        for &a in &self.branch_arguments {
            let a = &s[a as usize];
            let room = BRANCH_MARGIN * a[0].abs();
            if !room.is_finite() || room == 0.0 {
                return 0.0;
            }
            let towards_zero = -a[0].signum();
            let moved = |tau: f64| {
                let mut acc = 0.0;
                for c in a[1..=degree].iter().rev() {
                    let pull = towards_zero * c;
                    // (A comparison, not f64::max: a NaN stays and allows no step.)
                    acc = acc * tau
                        + if pull > 0.0 || pull.is_nan() {
                            pull
                        } else {
                            0.0
                        };
                }
                acc * tau
            };
            if moved(reach) <= room {
                continue;
            }
            // `moved` grows with τ (its terms are ≥ 0): bisection, keeping the end that is
            // within the room.
            let (mut inside, mut outside) = (0.0, reach);
            for _ in 0..60 {
                let mid = 0.5 * (inside + outside);
                if moved(mid) <= room {
                    inside = mid;
                } else {
                    outside = mid;
                }
                if outside - inside <= 1e-12 * outside {
                    break;
                }
            }
            reach = inside;
        }
        reach
    }

    /// How many series [`TaylorTape::coefficient`] needs.
    pub fn series(&self) -> usize {
        self.series
    }

    /// The series index of output `i`.
    pub fn output(&self, i: usize) -> usize {
        self.outputs[i] as usize
    }

    /// Coefficient `k` of every series, from `x` (coefficients 0..=k of the variables)
    /// and coefficients 0..k of the series in `s` (at least [`TaylorTape::series`] long).
    pub fn coefficient(&self, k: usize, x: &[Series], s: &mut [Series]) {
        assert!(k <= MAX_DEGREE, "degree {k} above {MAX_DEGREE}");
        for (v, xv) in s[..self.vars].iter_mut().zip(x) {
            v[k] = xv[k];
        }
        for (r, c) in s[self.vars..].iter_mut().zip(&self.constants) {
            r[k] = if k == 0 { *c } else { 0.0 };
        }
        let inv_k = if k == 0 { 0.0 } else { 1.0 / k as f64 };
        for step in &self.steps {
            let g = |i: u32| i as usize;
            match *step {
                Step::Copy { a, to } => s[g(to)][k] = s[g(a)][k],
                Step::One { to } => s[g(to)][k] = if k == 0 { 1.0 } else { 0.0 },
                Step::Add { a, b, to } => s[g(to)][k] = s[g(a)][k] + s[g(b)][k],
                Step::Sub { a, b, to } => s[g(to)][k] = s[g(a)][k] - s[g(b)][k],
                Step::Neg { a, to } => s[g(to)][k] = -s[g(a)][k],
                Step::Mul { a, b, to } => {
                    s[g(to)][k] = product_coefficient(&s[g(a)], &s[g(b)], k);
                }
                Step::Square { a, to } => s[g(to)][k] = square_coefficient(&s[g(a)], k),
                Step::Div { a, b, to } => {
                    // c b = a: cₖ = (aₖ − Σ_{j≥1} bⱼ c_{k−j}) / b₀.
                    let (num, den, c) = (s[g(a)][k], &s[g(b)], &s[g(to)]);
                    let mut acc = num;
                    for j in 1..=k {
                        acc -= den[j] * c[k - j];
                    }
                    s[g(to)][k] = acc / den[0];
                }
                Step::Recip { a, to } => {
                    let (den, c) = (&s[g(a)], &s[g(to)]);
                    let mut acc = if k == 0 { 1.0 } else { 0.0 };
                    for j in 1..=k {
                        acc -= den[j] * c[k - j];
                    }
                    s[g(to)][k] = acc / den[0];
                }
                Step::Exp { a, to } => {
                    // c' = a'c: cₖ = (1/k) Σ j aⱼ c_{k−j}.
                    s[g(to)][k] = if k == 0 {
                        s[g(a)][0].exp()
                    } else {
                        let (a, c) = (&s[g(a)], &s[g(to)]);
                        let mut acc = 0.0;
                        for j in 1..=k {
                            acc += j as f64 * a[j] * c[k - j];
                        }
                        acc * inv_k
                    };
                }
                Step::Log { a, to } => {
                    // a c' = a': cₖ = (aₖ − (1/k) Σ_{1≤j<k} j cⱼ a_{k−j}) / a₀.
                    s[g(to)][k] = if k == 0 {
                        s[g(a)][0].ln()
                    } else {
                        let (a, c) = (&s[g(a)], &s[g(to)]);
                        let mut acc = 0.0;
                        for j in 1..k {
                            acc += j as f64 * c[j] * a[k - j];
                        }
                        (a[k] - acc * inv_k) / a[0]
                    };
                }
                Step::Sqrt { a, to } => {
                    // c² = a: cₖ = (aₖ − Σ_{1≤j<k} cⱼ c_{k−j}) / 2c₀.
                    s[g(to)][k] = if k == 0 {
                        s[g(a)][0].sqrt()
                    } else {
                        let (a, c) = (&s[g(a)], &s[g(to)]);
                        let mut acc = 0.0;
                        for j in 1..k {
                            acc += c[j] * c[k - j];
                        }
                        (a[k] - acc) / (2.0 * c[0])
                    };
                }
                Step::SinCos { a, sin, cos } => {
                    let (sk, ck) = if k == 0 {
                        crate::trig::sin_cos(s[g(a)][0])
                    } else {
                        sin_cos_coefficient(&s[g(a)], &s[g(sin)], &s[g(cos)], k)
                    };
                    s[g(sin)][k] = sk;
                    s[g(cos)][k] = ck;
                }
                Step::SinhCosh { a, sinh, cosh } => {
                    let (sk, ck) = if k == 0 {
                        let v = s[g(a)][0];
                        (v.sinh(), v.cosh())
                    } else {
                        sinh_cosh_coefficient(&s[g(a)], &s[g(sinh)], &s[g(cosh)], k)
                    };
                    s[g(sinh)][k] = sk;
                    s[g(cosh)][k] = ck;
                }
                Step::Tanh { a, to, square } => {
                    s[g(to)][k] = if k == 0 {
                        s[g(a)][0].tanh()
                    } else {
                        // cₖ = (1/k) Σ j aⱼ (δ_{k−j,0} − (c²)_{k−j}).
                        let (a, sq) = (&s[g(a)], &s[g(square)]);
                        let mut acc = 0.0;
                        for j in 1..=k {
                            let one = if j == k { 1.0 } else { 0.0 };
                            acc += j as f64 * a[j] * (one - sq[k - j]);
                        }
                        acc * inv_k
                    };
                    s[g(square)][k] = square_coefficient(&s[g(to)], k);
                }
                Step::Atan { a, to, denominator } => {
                    let e_k = square_coefficient(&s[g(a)], k) + if k == 0 { 1.0 } else { 0.0 };
                    s[g(denominator)][k] = e_k;
                    s[g(to)][k] = if k == 0 {
                        s[g(a)][0].atan()
                    } else {
                        // c' e = a': cₖ = (k aₖ − Σ_{1≤j<k} j cⱼ e_{k−j}) / (k e₀).
                        let (a, c, e) = (&s[g(a)], &s[g(to)], &s[g(denominator)]);
                        let mut acc = k as f64 * a[k];
                        for j in 1..k {
                            acc -= j as f64 * c[j] * e[k - j];
                        }
                        acc * inv_k / e[0]
                    };
                }
            }
        }
    }
}

/// aⁿ into `to` by repeated squaring (n ≥ 0), the intermediate powers in helper series.
fn power(a: u32, n: u32, to: u32, steps: &mut Vec<Step>, helper: &mut impl FnMut() -> u32) {
    match n {
        0 => return steps.push(Step::One { to }),
        1 => return steps.push(Step::Copy { a, to }),
        2 => return steps.push(Step::Square { a, to }),
        _ => {}
    }
    let bits = 32 - n.leading_zeros();
    let mut current = a;
    for bit in (0..bits - 1).rev() {
        let last_square = bit == 0 && n & 1 == 0;
        let squared = if last_square { to } else { helper() };
        steps.push(Step::Square {
            a: current,
            to: squared,
        });
        current = squared;
        if (n >> bit) & 1 == 1 {
            let product = if bit == 0 { to } else { helper() };
            steps.push(Step::Mul {
                a: current,
                b: a,
                to: product,
            });
            current = product;
        }
    }
    debug_assert_eq!(current, to);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::expr::{parse, Graph, Scope, Symbol};
    use crate::ph::{horner, COEFFICIENTS};
    use proptest::prelude::*;

    struct OneVar;
    impl Scope for OneVar {
        fn lookup(&self, name: &str) -> Option<Symbol> {
            (name == "x").then_some(Symbol::Var(0))
        }
        fn describe(&self) -> String {
            "x".into()
        }
    }

    /// The series of f(x0 + x1 τ + x2 τ²) summed at τ against f evaluated there.
    fn series_sum_matches(
        text: &str,
        x0: f64,
        x1: f64,
        x2: f64,
        tau: f64,
    ) -> Result<(), TestCaseError> {
        let mut graph = Graph::new();
        let (f, _) = parse(text, &OneVar, &mut graph).unwrap();
        let tape = Tape::compile(&graph, 1, &[f]);
        let tt = TaylorTape::new(&tape);
        let mut x = [[0.0; COEFFICIENTS]];
        x[0][0] = x0;
        x[0][1] = x1;
        x[0][2] = x2;
        let mut s = vec![[0.0; COEFFICIENTS]; tt.series()];
        let degree = 24;
        for k in 0..=degree {
            tt.coefficient(k, &x, &mut s);
        }
        let summed = horner(&s[tt.output(0)][..=degree], tau);
        let direct = tape.eval_vec(&[x0 + x1 * tau + x2 * tau * tau])[0];
        prop_assert!(
            (summed - direct).abs() <= 1e-9 * (1.0 + direct.abs()),
            "{text} at {x0} + {x1}τ + {x2}τ², τ = {tau}: series {summed}, direct {direct}"
        );
        Ok(())
    }

    proptest! {
        /// Every operation's recurrence: the series sums to the function near x0.
        #[test]
        fn every_operation_in_taylor_mode_sums_to_its_value(
            x0 in 0.5..2.0f64, x1 in -1.0..1.0f64, x2 in -1.0..1.0f64, tau in -0.1..0.1f64
        ) {
            for text in [
                "x + 3*x - x/2", "x^2", "x^3", "x^5", "x^6", "x^-2", "x^-1", "x^-3", "x^2.5",
                "2/(1 + x^2)", "sin(x)", "cos(x)", "sin(x)*cos(x)", "1 - cos(x)", "exp(-x)",
                "log(x)", "sqrt(x)", "tanh(x)", "sinh(x)", "cosh(x)", "atan(x)", "-x",
                "log(1 + x^2)", "sqrt(1 + x^2)", "tanh(x^2)", "atan(x^2)", "exp(x^2)", "x^x",
            ] {
                series_sum_matches(text, x0, x1, x2, tau)?;
            }
            // Integer powers of a negative base (by squaring, no logarithm).
            for text in ["x^2", "x^3", "x^5", "x^-2", "x^-3"] {
                series_sum_matches(text, -x0, x1, x2, tau)?;
            }
        }
    }

    /// The tape of `text` in x, and its series along x(τ) = x0 + x1 τ to degree 12.
    fn along_a_line(text: &str, x0: f64, x1: f64) -> (TaylorTape, Vec<Series>) {
        let tt = tt_of(text);
        let mut x = [[0.0; COEFFICIENTS]];
        (x[0][0], x[0][1]) = (x0, x1);
        let mut s = vec![[0.0; COEFFICIENTS]; tt.series()];
        for k in 0..=12 {
            tt.coefficient(k, &x, &mut s);
        }
        (tt, s)
    }

    #[test]
    fn a_step_stops_short_of_the_zero_of_a_square_root_or_logarithm_argument() {
        // √((x − ½)²) = |x − ½| from x = 1 at unit speed downwards: the argument
        // (x − ½)² = ¼ − τ + τ² reaches 0 at τ = ½. Its term −τ pulls it towards 0, τ²
        // away: within the margin −τ takes at most half of ¼.
        let (tt, s) = along_a_line("sqrt((x - 0.5)^2)", 1.0, -1.0);
        assert!(tt.has_branch_points());
        let reach = tt.zero_free_length(&s, 12, 2.0);
        assert!((reach - 0.125).abs() < 1e-9, "{reach}");
        // (x²)^1.5 (a logarithm inside) from x = 2 downwards: 4 − 4τ + τ², 4τ ≤ 2.
        let (tt, s) = along_a_line("(x^2)^1.5", 2.0, -1.0);
        assert!(tt.has_branch_points());
        let reach = tt.zero_free_length(&s, 12, 10.0);
        assert!((reach - 0.5).abs() < 1e-9, "{reach}");
        // Short enough steps are not touched.
        assert_eq!(tt.zero_free_length(&s, 12, 0.1), 0.1);
        // Upwards the argument moves away from its zero: no bound at all.
        let (tt, s) = along_a_line("(x^2)^1.5", 2.0, 1.0);
        assert_eq!(tt.zero_free_length(&s, 12, 10.0), 10.0);
        let (tt, s) = along_a_line("log(cosh(x))", 2.0, 1.0);
        assert_eq!(tt.zero_free_length(&s, 12, 3.0), 3.0);
        // An argument at 0 allows no step.
        let (tt, s) = along_a_line("sqrt(x^2)", 0.0, 1.0);
        assert_eq!(tt.zero_free_length(&s, 12, 1.0), 0.0);
    }

    #[test]
    fn analytic_tapes_have_no_branch_points() {
        for text in [
            "x^2 + sin(x)",
            "exp(-x)*cosh(x)",
            "x^-3",
            "tanh(x) + atan(x)",
        ] {
            let tt = tt_of(text);
            assert!(!tt.has_branch_points(), "{text}");
            let s = vec![[1.0; COEFFICIENTS]; tt.series()];
            assert_eq!(tt.zero_free_length(&s, 12, 5.0), 5.0, "{text}");
        }
    }

    /// The tape of `text` in x, in Taylor mode.
    fn tt_of(text: &str) -> TaylorTape {
        let mut graph = Graph::new();
        let (f, _) = parse(text, &OneVar, &mut graph).unwrap();
        TaylorTape::new(&Tape::compile(&graph, 1, &[f]))
    }

    /// The primitives no parsed expression reaches (x^0 and x^1 fold in the graph).
    #[test]
    fn the_zeroth_and_first_powers_are_one_and_a_copy() {
        let mut steps = Vec::new();
        let mut next = 2u32;
        let mut helper = || {
            next += 1;
            next - 1
        };
        power(0, 0, 1, &mut steps, &mut helper);
        assert_eq!(steps, vec![Step::One { to: 1 }]);
        steps.clear();
        power(0, 1, 1, &mut steps, &mut helper);
        assert_eq!(steps, vec![Step::Copy { a: 0, to: 1 }]);
        steps.clear();
        power(0, 4, 1, &mut steps, &mut helper);
        assert_eq!(
            steps,
            vec![Step::Square { a: 0, to: 2 }, Step::Square { a: 2, to: 1 }]
        );
    }
}
