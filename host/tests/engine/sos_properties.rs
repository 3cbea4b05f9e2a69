//! Property tests: polynomial ring laws and calculus (exact, on small integer coefficients,
//! which f64 represents and multiplies exactly), evaluation and substitution (to rounding),
//! the monomial order, the printer/parser round trip, and svec.

use nalgebra::{DMatrix, DVector};
use perch_host::poly::{Monomial, Poly, parse_poly};
use perch_host::sos::{PolyExpr, Program, ValidationSettings, svec};
use proptest::prelude::*;

const N: usize = 3;

/// Polynomials in 3 variables, degree ≤ 3, integer coefficients in [−5, 5].
fn poly() -> impl Strategy<Value = Poly> {
    let monos = Monomial::all(N, 0, 3);
    prop::collection::vec((0..monos.len(), -5i32..=5), 0..8).prop_map(move |terms| {
        Poly::from_terms(N, terms.into_iter().map(|(k, c)| (monos[k], f64::from(c)))).with_nvars(N)
    })
}

fn point() -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec(-2.0f64..2.0, N)
}

/// |a − b| ≤ tol · (1 + |a| + |b|).
fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs() + b.abs())
}

proptest! {
    #[test]
    fn ring_laws(a in poly(), b in poly(), c in poly()) {
        prop_assert_eq!(&a + &b, &b + &a);
        prop_assert_eq!(&(&a + &b) + &c, &a + &(&b + &c));
        prop_assert_eq!(&a * &b, &b * &a);
        prop_assert_eq!(&(&a * &b) * &c, &a * &(&b * &c));
        prop_assert_eq!(&a * &(&b + &c), &(&a * &b) + &(&a * &c));
        prop_assert_eq!(&a - &a, Poly::zero(N));
        prop_assert_eq!(&a * &Poly::constant(N, 1.0), a.clone());
        prop_assert!((&a * &Poly::zero(N)).is_zero());
    }

    #[test]
    fn derivative_of_products(a in poly(), b in poly(), i in 0..N) {
        // (ab)' = a'b + ab'
        let lhs = (&a * &b).derivative(i);
        let rhs = &(&a.derivative(i) * &b) + &(&a * &b.derivative(i));
        prop_assert_eq!(lhs, rhs);
        // mixed partials commute
        prop_assert_eq!(a.derivative(0).derivative(1), a.derivative(1).derivative(0));
    }

    #[test]
    fn lie_derivative_is_gradient_dot_field(a in poly(), f in prop::collection::vec(poly(), N)) {
        let grad = a.gradient();
        let mut expected = Poly::zero(N);
        for (g, fi) in grad.iter().zip(&f) {
            expected += &(g * fi);
        }
        prop_assert_eq!(a.lie_derivative(&f), expected);
    }

    #[test]
    fn evaluation_is_a_homomorphism(a in poly(), b in poly(), x in point()) {
        // values up to ~5·8·2³ and a few dozen roundings: 1e-12 relative
        prop_assert!(close((&a * &b).eval(&x), a.eval(&x) * b.eval(&x), 1e-12));
        prop_assert!(close((&a + &b).eval(&x), a.eval(&x) + b.eval(&x), 1e-12));
    }

    #[test]
    fn affine_substitution_matches_evaluation(
        a in poly(),
        m in prop::collection::vec(-2.0f64..2.0, N * N),
        c in prop::collection::vec(-1.0f64..1.0, N),
        z in point(),
    ) {
        let mm = DMatrix::from_row_slice(N, N, &m);
        let cc = DVector::from_column_slice(&c);
        let q = a.affine_substitute(&mm, &cc).unwrap();
        let x: Vec<f64> = (&mm * DVector::from_column_slice(&z) + &cc).iter().copied().collect();
        // expanded vs nested evaluation of a cubic with |x| ≲ 7: 1e-10 relative
        prop_assert!(close(q.eval(&z), a.eval(&x), 1e-10), "{} vs {}", q.eval(&z), a.eval(&x));
    }

    #[test]
    fn printer_and_parser_round_trip(a in poly()) {
        let names: Vec<String> = vec!["x1".into(), "x2".into(), "x3".into()];
        let text = a.to_string_with(&names);
        prop_assert_eq!(parse_poly(&text, &names).unwrap(), a);
    }

    #[test]
    fn parser_never_panics(text in "[x1-3y+*^()., e0-9-]{0,40}") {
        let names: Vec<String> = vec!["x1".into(), "x2".into(), "y".into()];
        // Ok or a positioned error, never a panic; errors point inside or just past the text
        if let Err(e) = parse_poly(&text, &names) {
            prop_assert!(e.column >= 1 && e.column <= text.chars().count() + 1, "{e:?}");
        }
    }

    #[test]
    fn system_reader_never_panics(expr in "[x1-2+*^() .0-9-]{0,24}", eq in -3.0f64..3.0) {
        let text = format!(
            "{{\"variables\": [\"x1\", \"x2\"], \"dynamics\": [\"-x2\", \"{expr}\"], \"equilibrium\": [{eq}, 0]}}"
        );
        let _ = perch_host::roa::PolySystem::from_json(&text);
    }

    #[test]
    fn monomial_order_is_graded_lex(e1 in prop::collection::vec(0u8..5, N), e2 in prop::collection::vec(0u8..5, N)) {
        let (a, b) = (Monomial::new(&e1).unwrap(), Monomial::new(&e2).unwrap());
        let expected = a.degree().cmp(&b.degree()).then_with(|| e2.cmp(&e1));
        prop_assert_eq!(a.cmp(&b), expected);
    }

    #[test]
    fn validation_accepts_exact_certificates_and_refuses_indefinite_ones(
        k in 2usize..7,
        vals in prop::collection::vec(-1.0f64..1.0, 36),
        shift in 0.05f64..1.0,
    ) {
        // basis: the first k monomials of degree ≤ 2 in 2 variables
        let basis = Monomial::all(2, 0, 2)[..k].to_vec();
        let l = DMatrix::from_fn(k, k, |i, j| if j <= i { vals[i * 6 + j] } else { 0.0 });
        let gram = |q: &DMatrix<f64>| {
            let mut p = Poly::zero(2);
            for i in 0..k {
                for j in 0..k {
                    p.add_term(basis[i].mul(&basis[j]), q[(i, j)]);
                }
            }
            p
        };
        for definite in [true, false] {
            let lmin_base = {
                let q = &l * l.transpose();
                nalgebra::SymmetricEigen::new(q).eigenvalues.min()
            };
            // Q ≻ 0 with λ_min ≥ shift, or Q with λ_min = −shift
            let q = &l * l.transpose()
                + DMatrix::identity(k, k) * if definite { shift } else { -(lmin_base + shift) };
            let p = gram(&q);
            let mut prog = Program::new(2);
            prog.add_sos_with_basis("p", PolyExpr::from_poly(&p), &basis).unwrap();
            let g = prog.grams()[0].clone();
            let mut x = vec![0.0; prog.n_decision()];
            for j in 0..k {
                for i in 0..=j {
                    x[g.entry(i, j).index()] = q[(i, j)];
                }
            }
            let rec = prog.validate(&x, &ValidationSettings::default());
            prop_assert_eq!(rec.valid, definite, "{:?}", rec.sos[0]);
        }
    }

    #[test]
    fn svec_round_trip(k in 1usize..9, vals in prop::collection::vec(-10.0f64..10.0, 81)) {
        let a = DMatrix::from_fn(k, k, |i, j| vals[i.min(j) * 9 + i.max(j)]);
        let v = svec::svec(&a);
        prop_assert_eq!(v.len(), svec::len(k));
        let back = svec::smat(&v, k).unwrap();
        // ×√2 then ÷√2: within 2 ulp
        prop_assert!((&back - &a).amax() <= 4.0 * f64::EPSILON * a.amax().max(1.0));
        // the trace inner product is preserved
        let b = DMatrix::from_fn(k, k, |i, j| vals[80 - (i.min(j) * 9 + i.max(j))]);
        let inner: f64 = svec::svec(&b).iter().zip(&v).map(|(x, y)| x * y).sum();
        let trace = (&a * &b).trace();
        prop_assert!(close(inner, trace, 1e-12), "{inner} vs {trace}");
        for p in 0..v.len() {
            let (i, j) = svec::position(p);
            prop_assert_eq!(svec::index(i, j), p);
            prop_assert_eq!(svec::index(j, i), p);
        }
    }
}
