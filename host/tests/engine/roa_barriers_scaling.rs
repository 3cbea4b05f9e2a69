//! Barriers, scale invariance and the premises of the level program.

use nalgebra::DMatrix;
use perch_host::poly::{Poly, parse_poly};
use perch_host::roa::{
    LevelCertificate, LevelOptions, LevelOutcome, LevelProblem, RoaError, maximize_level,
    quadratic_lyapunov,
};

fn vars() -> Vec<String> {
    vec!["x1".into(), "x2".into()]
}

fn p(e: &str) -> Poly {
    parse_poly(e, &vars()).unwrap()
}

fn level(
    dynamics: Vec<Poly>,
    x0: Vec<f64>,
    barriers: Vec<Poly>,
) -> (DMatrix<f64>, LevelCertificate) {
    let n = x0.len();
    let (pm, v) = quadratic_lyapunov(&dynamics, &x0, &DMatrix::identity(n, n)).unwrap();
    let problem = LevelProblem {
        dynamics,
        equilibrium: x0,
        v,
        barriers,
    };
    match maximize_level(&problem, &LevelOptions::default()).unwrap() {
        LevelOutcome::Certified(c) => {
            assert!(c.certificate.valid);
            (pm, *c)
        }
        LevelOutcome::NotCertified { reason, .. } => panic!("not certified: {reason}"),
    }
}

fn vdp() -> Vec<Poly> {
    vec![p("-x2"), p("x1 + (x1^2 - 1)*x2")]
}

#[test]
fn linear_barrier_binds_exactly() {
    // V = 1.5x1² − x1x2 + x2²; on x1 = −1 its minimum is 1.25 (at x2 = −1/2), below the
    // unconstrained level 2.3045, and the S-lemma is exact for a quadratic V and a linear
    // barrier: ρ = 1.25. Relative 1e-3; never above the true value (beyond solver slack 1e-7).
    let (_, c) = level(vdp(), vec![0.0, 0.0], vec![p("x1 + 1")]);
    assert!((c.rho - 1.25).abs() / 1.25 < 1e-3, "rho = {}", c.rho);
    assert!(c.rho <= 1.25 * (1.0 + 1e-7), "rho = {}", c.rho);
    // a barrier that does not bind leaves the level alone
    let (_, c) = level(vdp(), vec![0.0, 0.0], vec![p("x1 + 1.5")]);
    assert!((c.rho - 2.3045).abs() / 2.3045 < 1e-3, "rho = {}", c.rho);
}

#[test]
fn quadratic_barrier_binds_exactly() {
    // |x2| < 1: the largest ellipse x'Px ≤ ρ inside it has ρ = 1/(P⁻¹)₂₂ = 1.25/1.5 = 5/6.
    let (_, c) = level(vdp(), vec![0.0, 0.0], vec![p("1 - x2^2")]);
    let expected = 5.0 / 6.0;
    assert!(
        (c.rho - expected).abs() / expected < 1e-3,
        "rho = {}",
        c.rho
    );
    assert!(c.rho <= expected * (1.0 + 1e-7));
}

#[test]
fn scale_invariance() {
    // x̃ = s x turns ẋ = f(x) into dx̃/dt = s f(x̃/s): A and so P are unchanged, and the same
    // region {x'Px ≤ ρ} reads {x̃'Px̃ ≤ s²ρ}. The programs are normalised by the level scale,
    // so they agree up to rounding: relative 1e-6 on ρ/s², 1e-12 on P.
    let (p_ref, reference) = level(vdp(), vec![0.0, 0.0], vec![]);
    for s in [1e3, 1e-3] {
        let c = 1.0 / (s * s);
        let f = vec![
            p("-x2"),
            &p("x1 - x2") + &Poly::from_terms(2, p("x1^2*x2").terms().map(|(m, k)| (*m, k * c))),
        ];
        let (pm, scaled) = level(f, vec![0.0, 0.0], vec![]);
        assert!((&pm - &p_ref).amax() < 1e-12);
        let back = scaled.rho / (s * s);
        assert!(
            (back - reference.rho).abs() / reference.rho < 1e-6,
            "s = {s}: rho/s² = {back} vs {}",
            reference.rho
        );
    }
}

#[test]
fn shifted_and_scaled_equilibrium() {
    // The Van der Pol system moved to x0 = (3, −2): same P, same level (relative 1e-6).
    let (_, reference) = level(vdp(), vec![0.0, 0.0], vec![]);
    let f = vec![p("-(x2 + 2)"), p("(x1 - 3) + ((x1 - 3)^2 - 1)*(x2 + 2)")];
    let (_, moved) = level(f, vec![3.0, -2.0], vec![]);
    assert!((moved.rho - reference.rho).abs() / reference.rho < 1e-6);
}

#[test]
fn premises_are_checked() {
    let x = vec!["x".to_string()];
    let q = |e: &str| parse_poly(e, &x).unwrap();
    let one = DMatrix::identity(1, 1);
    // not an equilibrium
    let problem = LevelProblem {
        dynamics: vec![q("-x + 1")],
        equilibrium: vec![0.0],
        v: q("x^2"),
        barriers: vec![],
    };
    assert!(matches!(
        maximize_level(&problem, &LevelOptions::default()),
        Err(RoaError::NotAnEquilibrium(_))
    ));
    // unstable: the Lyapunov equation has no positive solution
    assert!(matches!(
        quadratic_lyapunov(&[q("x - x^3")], &[0.0], &one),
        Err(RoaError::NotStable(_))
    ));
    // unstable for the given V
    let problem = LevelProblem {
        dynamics: vec![q("x - x^3")],
        equilibrium: vec![0.0],
        v: q("x^2"),
        barriers: vec![],
    };
    assert!(matches!(
        maximize_level(&problem, &LevelOptions::default()),
        Err(RoaError::NotStable(_))
    ));
    // V not positive definite
    let problem = LevelProblem {
        dynamics: vec![q("-x")],
        equilibrium: vec![0.0],
        v: q("-x^2"),
        barriers: vec![],
    };
    assert!(matches!(
        maximize_level(&problem, &LevelOptions::default()),
        Err(RoaError::BadSystem(_))
    ));
    // equilibrium outside the safe set
    let problem = LevelProblem {
        dynamics: vec![q("-x")],
        equilibrium: vec![0.0],
        v: q("x^2"),
        barriers: vec![q("x - 1")],
    };
    assert!(matches!(
        maximize_level(&problem, &LevelOptions::default()),
        Err(RoaError::BadSystem(_))
    ));
}

#[test]
fn linear_system_is_capped_not_unbounded() {
    // ẋ = −x: V̇ < 0 everywhere, so every level is certified; the program is bounded by its
    // cap and says so.
    let x = vec!["x".to_string()];
    let q = |e: &str| parse_poly(e, &x).unwrap();
    let problem = LevelProblem {
        dynamics: vec![q("-x")],
        equilibrium: vec![0.0],
        v: q("x^2"),
        barriers: vec![],
    };
    match maximize_level(&problem, &LevelOptions::default()).unwrap() {
        LevelOutcome::Certified(c) => assert!(c.capped, "{c:?}"),
        LevelOutcome::NotCertified { reason, .. } => panic!("{reason}"),
    }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(24))]

    /// Linear dynamics ẋ = A x (A = −I + a skew part: Hurwitz, so V̇ < 0 everywhere) with
    /// V = x'Px from the Lyapunov equation and one barrier c'x + 1 ≥ 0: only the barrier
    /// limits the level, and the largest ellipse inside the half-plane has
    /// ρ = 1 / (c'P⁻¹c). Never above (1e-7 relative), at most 1e-3 below.
    #[test]
    fn half_plane_barrier_level(w in -3.0f64..3.0, c1 in -2.0f64..2.0, c2 in -2.0f64..2.0) {
        proptest::prop_assume!(c1.abs() + c2.abs() > 0.1);
        let f = vec![
            &p("-x1") + &p("x2").scale(w),
            &p("-x2") - &p("x1").scale(w),
        ];
        let barrier = &(&p("x1").scale(c1) + &p("x2").scale(c2)) + &Poly::constant(2, 1.0);
        let (pm, c) = level(f, vec![0.0, 0.0], vec![barrier]);
        let cv = nalgebra::DVector::from_column_slice(&[c1, c2]);
        let truth = 1.0 / (cv.transpose() * pm.try_inverse().unwrap() * &cv)[(0, 0)];
        proptest::prop_assert!(c.rho <= truth * (1.0 + 1e-7), "rho {} > {truth}", c.rho);
        proptest::prop_assert!(c.rho >= truth * (1.0 - 1e-3), "rho {} << {truth}", c.rho);
    }
}
