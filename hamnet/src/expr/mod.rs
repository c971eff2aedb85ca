//! Expressions over named variables — the Hamiltonians of `kind = "ph"` models: parsed
//! once (`parse.rs`), kept as a hash-consed graph that is differentiated symbolically
//! (`graph.rs`: the gradient and the Hessian are exact expressions, not differences),
//! compiled to a flat register tape (`tape.rs`: no allocation per evaluation) and
//! evaluated in f64 (simulation) or in outward-rounded intervals (`interval.rs`: the
//! Hessian bounds and levels certify relies on).
//!
//! Why symbolic differentiation and not dual numbers (`num-dual`): the same derivative
//! expressions serve the hot loop (the gradient tape shares its sub-expressions with H,
//! e.g. one sin q for the pendulum, where dual numbers would carry n derivatives through
//! every operation), the interval bounds of each Hessian entry (evaluated over a box as
//! expressions of their own) and the messages (which entry is unbounded).

mod graph;
mod interval;
mod parse;
mod tape;
mod taylor;

pub use graph::{Func, Graph, Node, NodeId};
pub use interval::Interval;
pub use parse::{parse, ExprError, Scope, Symbol};
pub use tape::{Tape, Value};
pub use taylor::TaylorTape;

#[cfg(test)]
mod tests {
    //! The symbolic derivatives against central finite differences, for every function.
    use super::*;
    use proptest::prelude::*;

    struct Xy;
    impl Scope for Xy {
        fn lookup(&self, name: &str) -> Option<Symbol> {
            match name {
                "x" => Some(Symbol::Var(0)),
                "y" => Some(Symbol::Var(1)),
                _ => None,
            }
        }
        fn describe(&self) -> String {
            "x, y".into()
        }
    }

    /// An expression exercising `f` in a product, a quotient and a power, defined on the
    /// sampled box (the argument of log and sqrt is kept positive).
    fn expression_with(f: &str) -> String {
        format!("{f}(0.5 + 0.3*x^2 + 0.2*y^2) * (y - x/3) + x^3/(2 + y^2) + (1 + x^2)^1.5 * y")
    }

    struct Derivatives {
        value: Tape,
        gradient: Tape,
        hessian: Tape,
    }

    fn compile(text: &str) -> Derivatives {
        let mut g = Graph::new();
        let (h, _) = parse(text, &Xy, &mut g).unwrap();
        let grad: Vec<NodeId> = (0..2).map(|i| g.derivative(h, i)).collect();
        let hess: Vec<NodeId> = (0..2)
            .flat_map(|i| (0..2).map(move |k| (i, k)))
            .map(|(i, k)| g.derivative(grad[i], k))
            .collect();
        Derivatives {
            value: Tape::compile(&g, 2, &[h]),
            gradient: Tape::compile(&g, 2, &grad),
            hessian: Tape::compile(&g, 2, &hess),
        }
    }

    #[test]
    fn squares_and_cubes_give_the_bits_of_powi() {
        let (square, cube) = (compile("x^2"), compile("y^3"));
        for (x, y) in [
            (0.3f64, -1.2f64),
            (1e200, 3.0),
            (-7.5, 1e-110),
            (f64::NAN, -0.0),
        ] {
            let s = square.value.eval_vec(&[x, y])[0];
            let c = cube.value.eval_vec(&[x, y])[0];
            // The exponent hidden from the optimiser: the run-time powi the tape used to call.
            let (two, three) = (std::hint::black_box(2), std::hint::black_box(3));
            assert!(
                s.to_bits() == x.powi(two).to_bits() || (s.is_nan() && x.is_nan()),
                "{s}"
            );
            assert_eq!(c.to_bits(), y.powi(three).to_bits(), "{c}");
        }
    }

    #[test]
    fn a_sine_and_a_cosine_of_one_argument_evaluate_as_the_two_calls_would() {
        // sin x and cos x are fused into one sin_cos; sin y and cos y too, whichever comes
        // first; a lone cos(x + y) is a plain call.
        let d = compile("sin(x) * cos(x) + cos(y)^2 - sin(y) + cos(x + y)");
        for (x, y) in [(0.3f64, -1.2f64), (2.0, 0.0), (-7.5, 3.1), (1e-9, -1e5)] {
            let want = x.sin() * x.cos() + y.cos().powi(2) - y.sin() + (x + y).cos();
            let got = d.value.eval_vec(&[x, y])[0];
            assert!(
                (got - want).abs() <= 4.0 * f64::EPSILON * (1.0 + want.abs()),
                "{got} vs {want}"
            );
            let enc = d.value.eval_vec(&[Interval::point(x), Interval::point(y)])[0];
            assert!(enc.lo <= want && want <= enc.hi, "{want} outside {enc:?}");
        }
    }

    proptest! {
        #[test]
        fn gradients_and_hessians_agree_with_finite_differences(x in -1.5..1.5f64, y in -1.5..1.5f64) {
            for (name, _) in Func::ALL {
                let d = compile(&expression_with(name));
                let f = |p: [f64; 2]| d.value.eval_vec(&p)[0];
                let g = |p: [f64; 2]| d.gradient.eval_vec(&p);
                let h = d.hessian.eval_vec(&[x, y]);
                let grad = g([x, y]);
                let e = 1e-5;
                for i in 0..2 {
                    let mut a = [x, y];
                    let mut b = [x, y];
                    a[i] += e;
                    b[i] -= e;
                    let fd = (f(a) - f(b)) / (2.0 * e);
                    prop_assert!((fd - grad[i]).abs() <= 1e-6 * (1.0 + fd.abs()), "{name}: ∂/∂x{i} {} vs {fd}", grad[i]);
                    let (ga, gb) = (g(a), g(b));
                    for k in 0..2 {
                        let fd2 = (ga[k] - gb[k]) / (2.0 * e);
                        let sym = h[k * 2 + i];
                        prop_assert!((fd2 - sym).abs() <= 1e-5 * (1.0 + fd2.abs()), "{name}: ∂²/∂x{k}∂x{i} {sym} vs {fd2}");
                    }
                }
                prop_assert!((h[1] - h[2]).abs() <= 1e-12 * (1.0 + h[1].abs()), "{name}: the Hessian is symmetric");
            }
        }

        #[test]
        fn interval_evaluation_encloses_the_point_values(lo in -1.5..1.0f64, w in 0.0..0.5f64, t in 0.0..1.0f64, y in -1.5..1.5f64) {
            for (name, _) in Func::ALL {
                let d = compile(&expression_with(name));
                let x = lo + t * w;
                let boxed = [Interval::new(lo, lo + w), Interval::point(y)];
                for (tape, pointwise) in [(&d.value, d.value.eval_vec(&[x, y])), (&d.hessian, d.hessian.eval_vec(&[x, y]))] {
                    let enc = tape.eval_vec(&boxed);
                    for (e, v) in enc.iter().zip(&pointwise) {
                        prop_assert!(e.lo <= *v && *v <= e.hi, "{name}: {v} outside {e:?}");
                    }
                }
            }
        }
    }
}
