//! Programs of the shape Algorithm 2 builds (paper §IV-C, program (15)), on the time-reversed
//! Van der Pol system with the barrier x1 + 1 ≥ 0: a multiplier step (V fixed, SOS
//! multipliers free, some without constant term) and a V-step (multipliers fixed, V a free
//! quartic, ellipse offset b and centre c free, minimise b). Both must certify and validate.

use nalgebra::DMatrix;
use perch_host::poly::{Monomial, Poly, parse_poly};
use perch_host::roa::quadratic_lyapunov;
use perch_host::sos::{
    LinExpr, MultiplierDegree, PolyExpr, Program, SolveOutcome, SolverSettings, s_procedure,
};

fn vars() -> Vec<String> {
    vec!["x1".into(), "x2".into()]
}

fn p(e: &str) -> Poly {
    parse_poly(e, &vars()).unwrap()
}

struct Setup {
    f: Vec<Poly>,
    v: Poly,
    b: Poly,
    s: DMatrix<f64>,
}

fn setup() -> Setup {
    let f = vec![p("-x2"), p("x1 + (x1^2 - 1)*x2")];
    let (pm, v0) = quadratic_lyapunov(&f, &[0.0, 0.0], &DMatrix::identity(2, 2)).unwrap();
    // inside the barrier-limited level 1.25 (see roa_barriers_scaling.rs)
    let v = v0.scale(1.0 / 1.2);
    Setup {
        f,
        v,
        b: p("x1 + 1"),
        s: pm,
    }
}

const EPS: f64 = 1e-3;

/// x'Sx for the fixed ellipse shape S = P.
fn quad(s: &DMatrix<f64>) -> Poly {
    Poly::quadratic_form(s, &[0.0, 0.0])
}

/// Multiplier step at fixed V; `k` sets the multiplier degrees (Gram sizes grow with it).
/// Returns the program and the multiplier handles.
fn multiplier_step(st: &Setup, k: u32, r: f64) -> (Program, [PolyExpr; 4]) {
    let one = Poly::constant(2, 1.0);
    let one_minus_v = &one - &st.v;
    let vdot = st.v.lie_derivative(&st.f);
    let bdot = st.b.lie_derivative(&st.f);
    let mut prog = Program::new(2);
    // (8): V ≤ 1, B ≥ 0 ⇒ V̇ ≤ −εV; vanishes at 0, so multipliers without constant term
    let decrease = &(-&vdot) - &st.v.scale(EPS);
    let a = s_procedure(
        &mut prog,
        "decrease",
        &PolyExpr::from_poly(&decrease),
        &[
            (&one_minus_v, MultiplierDegree::range(2, 2 * k)),
            (&st.b, MultiplierDegree::range(2, 2 * k)),
        ],
        &[],
    )
    .unwrap();
    // (9): B = 0, V ≤ 1 ⇒ Ḃ ≥ 0 (strictness from the Gram margin)
    let c = s_procedure(
        &mut prog,
        "barrier",
        &PolyExpr::from_poly(&bdot),
        &[(&one_minus_v, MultiplierDegree::up_to(2 * k))],
        &[(&st.b, MultiplierDegree::up_to(2 * k))],
    )
    .unwrap();
    // (12): x'Sx − r ≤ 0 ⇒ V ≤ 1, i.e. 1 − V − s_e (r − x'Sx) SOS
    let ellipse_in = &Poly::constant(2, r) - &quad(&st.s);
    let e = s_procedure(
        &mut prog,
        "ellipse",
        &PolyExpr::from_poly(&one_minus_v),
        &[(&ellipse_in, MultiplierDegree::up_to(2 * k - 2))],
        &[],
    )
    .unwrap();
    prog.maximize_gram_margin(1.0).unwrap();
    let handles = [
        a.sigmas[0].0.clone(),
        a.sigmas[1].0.clone(),
        c.sigmas[0].0.clone(),
        e.sigmas[0].0.clone(),
    ];
    (prog, handles)
}

#[test]
fn multiplier_step_then_v_step() {
    let st = setup();
    let r = 0.5; // x'Px ≤ 0.5 is well inside V ≤ 1 ⇔ x'Px ≤ 1.2
    for k in [2u32, 3] {
        let (prog, handles) = multiplier_step(&st, k, r);
        let sizes: Vec<usize> = prog.grams().iter().map(|g| g.size()).collect();
        let t = std::time::Instant::now();
        let out = prog.solve(&SolverSettings::default()).unwrap();
        let elapsed = t.elapsed();
        let SolveOutcome::Certified(sol) = &out else {
            panic!("multiplier step k={k}: {:?}", out.status());
        };
        eprintln!(
            "multiplier step k={k}: Gram sizes {sizes:?}, {} equality rows, {} variables, {:.2} ms ({} iterations, solver {:.2} ms), min margin {:.2e}",
            sol.info.n_equality_rows,
            sol.info.n_variables,
            elapsed.as_secs_f64() * 1e3,
            sol.info.iterations,
            sol.info.solver_time_s * 1e3,
            sol.record.min_margin()
        );
        let fixed: Vec<Poly> = handles.iter().map(|h| sol.eval_poly(h)).collect();
        // the multipliers without constant term have none
        assert_eq!(fixed[0].coeff(&Monomial::ONE), 0.0);
        assert_eq!(fixed[1].coeff(&Monomial::ONE), 0.0);

        // V-step: V a free quartic without constant and linear terms, multipliers fixed.
        let mut prog = Program::new(2);
        let v = prog.new_free_poly(&Monomial::all(2, 2, 4));
        let one = PolyExpr::from_poly(&Poly::constant(2, 1.0));
        let one_minus_v = &one - &v;
        let vdot = v.lie_derivative(&st.f);
        // V ≥ ε|x|²
        let xx = p("x1^2 + x2^2");
        prog.add_sos("V >= eps |x|^2", &v - &xx.scale(EPS)).unwrap();
        // decrease with the multiplier of (1 − V) fixed (bilinear otherwise), σ_B free
        let (sigma_b, _) = prog.new_sos_poly("decrease/sigma_B", &Monomial::all(2, 1, k));
        let decrease = &(&(-&vdot) - &v.scale(EPS)) - &one_minus_v.mul_poly(&fixed[0]);
        prog.add_sos("decrease", &decrease - &sigma_b.mul_poly(&st.b))
            .unwrap();
        // barrier with its (1 − V) multiplier fixed, λ free
        let lambda = prog.new_free_poly(&Monomial::all(2, 0, 2 * k));
        let bdot = PolyExpr::from_poly(&st.b.lie_derivative(&st.f));
        let barrier = &(&bdot - &lambda.mul_poly(&st.b)) - &one_minus_v.mul_poly(&fixed[2]);
        prog.add_sos("barrier", barrier).unwrap();
        // shifted ellipse x'Sx + 2c'x + b ≤ 0 ⇒ V ≤ 1 with b, c free, s_e fixed
        let (b, c1, c2) = (prog.new_var(), prog.new_var(), prog.new_var());
        let mut ellipse = PolyExpr::from_poly(&quad(&st.s));
        ellipse.add_term(Monomial::ONE, &LinExpr::var(b));
        ellipse.add_term(Monomial::var(0).unwrap(), &LinExpr::term(c1, 2.0));
        ellipse.add_term(Monomial::var(1).unwrap(), &LinExpr::term(c2, 2.0));
        prog.add_sos("ellipse", &one_minus_v + &ellipse.mul_poly(&fixed[3]))
            .unwrap();
        prog.minimize(LinExpr::var(b));
        prog.require_gram_margin(1e-6).unwrap();
        let t = std::time::Instant::now();
        let out = prog.solve(&SolverSettings::default()).unwrap();
        let elapsed = t.elapsed();
        let SolveOutcome::Certified(sol) = &out else {
            panic!("V-step k={k}: {:?} {:?}", out.status(), out);
        };
        let b_new = sol.value(b);
        eprintln!(
            "V-step k={k}: b {b_new:.4} (was {:.4}), {:.2} ms ({} iterations, solver {:.2} ms), min margin {:.2e}",
            -r,
            elapsed.as_secs_f64() * 1e3,
            sol.info.iterations,
            sol.info.solver_time_s * 1e3,
            sol.record.min_margin()
        );
        // the previous V, c = 0, b = −r is feasible up to the margin, so the optimum is no
        // worse (1e-4 for the margin's price)
        assert!(b_new <= -r + 1e-4, "b = {b_new}");
        // the new V is a valid candidate: positive away from 0
        let v_new = sol.eval_poly(&v);
        assert!(v_new.eval(&[0.3, -0.2]) > 0.0);
    }
}
