//! Known answers of the fixed-V level program (Drake's `RegionOfAttraction` tests, Parrilo's
//! thesis §7.3, the time-reversed Van der Pol oscillator).

use nalgebra::DMatrix;
use perch_host::poly::{Poly, parse_poly};
use perch_host::roa::{
    LevelCertificate, LevelOptions, LevelOutcome, LevelProblem, maximize_level, quadratic_lyapunov,
};

fn names(n: &[&str]) -> Vec<String> {
    n.iter().map(|s| s.to_string()).collect()
}

fn polys(exprs: &[&str], vars: &[String]) -> Vec<Poly> {
    exprs.iter().map(|e| parse_poly(e, vars).unwrap()).collect()
}

fn certified(problem: &LevelProblem) -> LevelCertificate {
    match maximize_level(problem, &LevelOptions::default()).unwrap() {
        LevelOutcome::Certified(c) => {
            assert!(c.certificate.valid);
            assert!(c.rho <= c.rho_optimum);
            *c
        }
        LevelOutcome::NotCertified {
            reason, attempts, ..
        } => {
            panic!("not certified: {reason} {attempts:?}")
        }
    }
}

/// Relative error.
fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn cubic_level_is_one() {
    // ẋ = −x + x³, V = x²: V̇ = −2x² + 2x⁴ vanishes at x² = 1, so ρ = 1 exactly. Tolerance
    // 1e-3 relative: the certificate backs off by at most 1e-3 below the optimum.
    let v = names(&["x"]);
    let problem = LevelProblem {
        dynamics: polys(&["-x + x^3"], &v),
        equilibrium: vec![0.0],
        v: parse_poly("x^2", &v).unwrap(),
        barriers: vec![],
    };
    let c = certified(&problem);
    eprintln!(
        "cubic: rho {} optimum {} backoff {}",
        c.rho, c.rho_optimum, c.backoff
    );
    assert!(rel(c.rho, 1.0) < 1e-3, "rho = {}", c.rho);
    assert!(
        c.rho <= 1.0,
        "certified level above the true one: {}",
        c.rho
    );
}

#[test]
fn shifted_cubic_level_is_one() {
    // ẋ = −(x−2) + (x−2)³ at x0 = 2: the Lyapunov equation with Q = 1 gives P = 1/2, so V
    // from it is (x−2)²/2 with level 1/2; with V = (x−2)² the level is 1. Same tolerance.
    let v = names(&["x"]);
    let f = polys(&["-(x - 2) + (x - 2)^3"], &v);
    let (p, _) = quadratic_lyapunov(&f, &[2.0], &DMatrix::identity(1, 1)).unwrap();
    assert!((p[(0, 0)] - 0.5).abs() < 1e-15);
    let problem = LevelProblem {
        dynamics: f,
        equilibrium: vec![2.0],
        v: parse_poly("(x - 2)^2", &v).unwrap(),
        barriers: vec![],
    };
    let c = certified(&problem);
    eprintln!("shifted cubic: rho {} optimum {}", c.rho, c.rho_optimum);
    assert!(rel(c.rho, 1.0) < 1e-3, "rho = {}", c.rho);
    assert!(c.rho <= 1.0);
    // Drake's form of the answer: with V from the Lyapunov equation, V/ρ = (x − 2)²
    // (coefficients to 1e-3 relative)
    let (_, v_lyap) =
        quadratic_lyapunov(&problem.dynamics, &[2.0], &DMatrix::identity(1, 1)).unwrap();
    let c = certified(&LevelProblem {
        v: v_lyap.clone(),
        ..problem
    });
    let scaled = v_lyap.scale(1.0 / c.rho);
    let expected = parse_poly("(x - 2)^2", &v).unwrap();
    assert!((&scaled - &expected).max_abs_coeff() < 4e-3, "{scaled}");
}

#[test]
fn parrilo_example() {
    // Parrilo's thesis §7.3: V = x² + y², level 2.66673² = 7.1114; relative 1e-3 (the thesis
    // gives 6 digits of the radius; the back-off is at most 1e-3).
    let v = names(&["x", "y"]);
    let problem = LevelProblem {
        dynamics: polys(&["-x + y", "0.1*x - 2*y - x^2 - 0.1*x^3"], &v),
        equilibrium: vec![0.0, 0.0],
        v: parse_poly("x^2 + y^2", &v).unwrap(),
        barriers: vec![],
    };
    let c = certified(&problem);
    eprintln!(
        "parrilo: rho {} optimum {} time {}",
        c.rho, c.rho_optimum, c.solve_time_s
    );
    assert!(rel(c.rho, 7.1114) < 1e-3, "rho = {}", c.rho);
}

#[test]
fn time_reversed_van_der_pol() {
    // P from A'P + PA = −I, V = x'Px; level 2.3045, relative 1e-3.
    let v = names(&["x1", "x2"]);
    let f = polys(&["-x2", "x1 + (x1^2 - 1)*x2"], &v);
    let (_, vq) = quadratic_lyapunov(&f, &[0.0, 0.0], &DMatrix::identity(2, 2)).unwrap();
    let problem = LevelProblem {
        dynamics: f,
        equilibrium: vec![0.0, 0.0],
        v: vq,
        barriers: vec![],
    };
    let c = certified(&problem);
    eprintln!(
        "vdp: rho {} optimum {} time {} {:?}",
        c.rho, c.rho_optimum, c.solve_time_s, c.attempts
    );
    assert!(rel(c.rho, 2.3045) < 1e-3, "rho = {}", c.rho);
}

#[test]
fn fallback_path_gives_the_same_level() {
    // Without the fixed-margin attempt the level comes from the plain optimum and a back-off
    // program: the same Van der Pol level (relative 1e-3), never above the optimum.
    let v = names(&["x1", "x2"]);
    let f = polys(&["-x2", "x1 + (x1^2 - 1)*x2"], &v);
    let (_, vq) = quadratic_lyapunov(&f, &[0.0, 0.0], &DMatrix::identity(2, 2)).unwrap();
    let problem = LevelProblem {
        dynamics: f,
        equilibrium: vec![0.0, 0.0],
        v: vq,
        barriers: vec![],
    };
    let opts = LevelOptions {
        gram_margin: 0.0,
        ..LevelOptions::default()
    };
    match maximize_level(&problem, &opts).unwrap() {
        LevelOutcome::Certified(c) => {
            assert!(c.backoff > 0.0);
            assert!(c.rho < c.rho_optimum);
            assert!(rel(c.rho, 2.3045) < 1e-3, "rho = {}", c.rho);
            assert!(c.certificate.valid);
        }
        LevelOutcome::NotCertified { reason, .. } => panic!("{reason}"),
    }
}

#[test]
fn decay_rate_shrinks_the_level() {
    // ẋ = −x + x³, V = x², ε: V̇ + εV = (ε − 2)x² + 2x⁴ vanishes at x² = 1 − ε/2, so the
    // level is 1 − ε/2 (relative 1e-3).
    let v = names(&["x"]);
    let problem = LevelProblem {
        dynamics: polys(&["-x + x^3"], &v),
        equilibrium: vec![0.0],
        v: parse_poly("x^2", &v).unwrap(),
        barriers: vec![],
    };
    let opts = LevelOptions {
        decay_rate: 0.5,
        ..LevelOptions::default()
    };
    match maximize_level(&problem, &opts).unwrap() {
        LevelOutcome::Certified(c) => assert!(rel(c.rho, 0.75) < 1e-3, "rho = {}", c.rho),
        LevelOutcome::NotCertified { reason, .. } => panic!("{reason}"),
    }
}

#[test]
fn odd_multiplier_degree_is_evened() {
    // deg λ = 3 with deg V̇ = 4 would leave odd top-degree rows; it is lowered to 2 and the
    // Van der Pol level still certifies (it may be lower, never higher: 1e-3 above at most).
    let v = names(&["x1", "x2"]);
    let f = polys(&["-x2", "x1 + (x1^2 - 1)*x2"], &v);
    let (_, vq) = quadratic_lyapunov(&f, &[0.0, 0.0], &DMatrix::identity(2, 2)).unwrap();
    let problem = LevelProblem {
        dynamics: f,
        equilibrium: vec![0.0, 0.0],
        v: vq,
        barriers: vec![],
    };
    let opts = LevelOptions {
        lambda_degree: Some(3),
        ..LevelOptions::default()
    };
    match maximize_level(&problem, &opts).unwrap() {
        LevelOutcome::Certified(c) => assert!(c.rho <= 2.3045 * (1.0 + 1e-3), "rho = {}", c.rho),
        LevelOutcome::NotCertified { reason, .. } => panic!("{reason}"),
    }
}

#[test]
fn bisection_path_gives_the_same_level() {
    // No fixed-margin attempt, no back-offs: the level is bisected over fixed-ρ programs
    // below the optimum (tolerance 1e-4 relative width, so 1e-3 on the answer holds).
    let v = names(&["x1", "x2"]);
    let f = polys(&["-x2", "x1 + (x1^2 - 1)*x2"], &v);
    let (_, vq) = quadratic_lyapunov(&f, &[0.0, 0.0], &DMatrix::identity(2, 2)).unwrap();
    let problem = LevelProblem {
        dynamics: f,
        equilibrium: vec![0.0, 0.0],
        v: vq,
        barriers: vec![],
    };
    let opts = LevelOptions {
        gram_margin: 0.0,
        backoffs: vec![],
        ..LevelOptions::default()
    };
    match maximize_level(&problem, &opts).unwrap() {
        LevelOutcome::Certified(c) => {
            assert_eq!(c.method, perch_host::roa::LevelMethod::Bisection);
            assert!(rel(c.rho, 2.3045) < 1e-3, "rho = {}", c.rho);
            assert!(c.certificate.valid);
            assert!(c.attempts.len() <= 30);
        }
        LevelOutcome::NotCertified { reason, .. } => panic!("{reason}"),
    }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(24))]

    /// ẋ = −a x + b x³ with V = x²: V̇ = 0 at x² = a/b, so the level is a/b. The certificate
    /// never claims more (1e-7 relative: solver slack) and loses at most 1e-3, across three
    /// decades of a and b.
    #[test]
    fn cubic_family_level_is_a_over_b(la in -1.0f64..1.0, lb in -1.0f64..1.0) {
        let (a, b) = (10f64.powf(la), 10f64.powf(lb));
        let x = names(&["x"]);
        let mut f = parse_poly("x^3", &x).unwrap().scale(b);
        f -= &parse_poly("x", &x).unwrap().scale(a);
        let problem = LevelProblem {
            dynamics: vec![f],
            equilibrium: vec![0.0],
            v: parse_poly("x^2", &x).unwrap(),
            barriers: vec![],
        };
        let c = certified(&problem);
        let truth = a / b;
        proptest::prop_assert!(c.rho <= truth * (1.0 + 1e-7), "rho {} > {truth}", c.rho);
        proptest::prop_assert!(c.rho >= truth * (1.0 - 1e-3), "rho {} << {truth}", c.rho);
    }
}
