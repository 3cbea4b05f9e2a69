//! The SOS engine end to end: the PSD-triangle convention through clarabel, typed outcomes,
//! validation that refuses corrupted or indefinite Gram solutions, the S-procedure.

use nalgebra::{DMatrix, SymmetricEigen};
use perch_host::poly::{Monomial, Poly, parse_poly};
use perch_host::sos::{
    LinExpr, MultiplierDegree, PolyExpr, Program, SolveOutcome, SolverSettings, SolverStatus,
    ValidationSettings, s_procedure,
};

fn xy() -> Vec<String> {
    vec!["x".into(), "y".into()]
}

fn settings() -> SolverSettings {
    SolverSettings::default()
}

/// The solution whatever validation said (for tests that look at optimal values on the PSD
/// boundary, where a certificate is rightly refused).
fn solved(out: &SolveOutcome) -> &perch_host::sos::Solution {
    match out {
        SolveOutcome::Certified(s) | SolveOutcome::Rejected(s) => s,
        other => panic!("not solved: {:?}", other.status()),
    }
}

#[test]
fn psd_triangle_convention_min_eigenvalue() {
    // minimise ⟨C, X⟩ s.t. tr X = 1, X ⪰ 0 has value λ_min(C) at X = v v'. With a wrong
    // triangle order or a missing √2 the cone would constrain a different matrix and the
    // value would differ. 5×5 with every off-diagonal non-zero.
    let k = 5;
    let c = DMatrix::from_fn(k, k, |i, j| {
        if i == j {
            2.0 + i as f64
        } else {
            0.3 * (1.0 + (i * j) as f64) * if (i + j) % 2 == 0 { 1.0 } else { -1.0 }
        }
    });
    let basis = Monomial::all(2, 0, 2)[..k].to_vec();
    let mut prog = Program::new(2);
    let (_, gram) = prog.new_sos_poly("X", &basis);
    let g = prog.gram(gram).clone();
    let mut objective = LinExpr::default();
    let mut trace = LinExpr::constant(-1.0);
    for j in 0..k {
        for i in 0..=j {
            let w = if i == j { c[(i, i)] } else { 2.0 * c[(i, j)] };
            objective += &LinExpr::term(g.entry(i, j), w);
        }
        trace += &LinExpr::var(g.entry(j, j));
    }
    prog.add_lin_eq("trace = 1", trace).unwrap();
    prog.minimize(objective);
    let out = prog.solve(&settings()).unwrap();
    let sol = solved(&out);
    let eig = SymmetricEigen::new(c.clone());
    let (imin, lmin) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .fold(
            (0, f64::INFINITY),
            |a, (i, &v)| if v < a.1 { (i, v) } else { a },
        );
    // interior-point accuracy 1e-8 on an O(1) objective: 1e-6 leaves room
    assert!(
        (sol.info.objective - lmin).abs() < 1e-6,
        "{} vs {lmin}",
        sol.info.objective
    );
    let (x, _) = sol.gram(gram);
    let v = eig.eigenvectors.column(imin);
    let vv = v * v.transpose();
    assert!(
        (x - vv).amax() < 1e-4,
        "X is not the eigenvector's outer product"
    );
}

#[test]
fn sos_lower_bound_with_off_diagonal_gram() {
    // p = (x² + y − 1)² + (x − y)² + 3 has minimum 3 (x = y, x² + x = 1), and nonnegative
    // bivariate quartics are SOS, so max γ s.t. p − γ SOS is 3. The Gram matrix over
    // {1, x, y, x², xy, y²} has non-zero off-diagonals. Tolerance 1e-6: solver accuracy.
    let p = parse_poly("(x^2 + y - 1)^2 + (x - y)^2 + 3", &xy()).unwrap();
    let mut prog = Program::new(2);
    let gamma = prog.new_var();
    let target = &PolyExpr::from_poly(&p) - &PolyExpr::from_lin(2, &LinExpr::var(gamma));
    let id = prog.add_sos("p - gamma", target).unwrap();
    assert!(prog.gram(prog.sos_constraint(id).gram).size() >= 4);
    prog.maximize(LinExpr::var(gamma));
    let out = prog.solve(&settings()).unwrap();
    assert_eq!(out.status(), SolverStatus::Solved);
    assert!(
        (out.info().objective - 3.0).abs() < 1e-6,
        "{}",
        out.info().objective
    );
}

#[test]
fn infeasible_program_is_reported_infeasible() {
    // x² − 1 is negative at 0: no Gram matrix exists.
    let p = parse_poly("x^2 - 1", &xy()).unwrap();
    let mut prog = Program::new(2);
    prog.add_sos("x^2 - 1", PolyExpr::from_poly(&p)).unwrap();
    let out = prog.solve(&settings()).unwrap();
    assert!(
        matches!(out, SolveOutcome::Infeasible(_)),
        "{:?}",
        out.status()
    );
    assert!(out.certified().is_none());

    // and through the S-procedure: 1/8 − x² ≥ 0 on {1/4 − x² ≥ 0} is false
    let mut prog = Program::new(1);
    let x = vec!["x".to_string()];
    let p = parse_poly("0.125 - x^2", &x).unwrap();
    let g = parse_poly("0.25 - x^2", &x).unwrap();
    s_procedure(
        &mut prog,
        "false claim",
        &PolyExpr::from_poly(&p),
        &[(&g, MultiplierDegree::up_to(0))],
        &[],
    )
    .unwrap();
    let out = prog.solve(&settings()).unwrap();
    assert!(
        matches!(out, SolveOutcome::Infeasible(_)),
        "{:?}",
        out.status()
    );
}

#[test]
fn iteration_limit_is_inconclusive_not_a_certificate() {
    let p = parse_poly("x^4 + x^2*y^2 + y^4 + 1", &xy()).unwrap();
    let mut prog = Program::new(2);
    prog.add_sos("p", PolyExpr::from_poly(&p)).unwrap();
    let s = SolverSettings::builder().max_iter(1).build().unwrap();
    let out = prog.solve(&s).unwrap();
    assert!(
        matches!(out, SolveOutcome::Inconclusive(_)),
        "{:?}",
        out.status()
    );
    assert_eq!(out.status(), SolverStatus::MaxIterations);
}

/// p = x⁴ + x² + 1 + x³ − x is SOS with a strictly positive definite Gram matrix (the
/// margin program pushes it away from the boundary).
fn strict_certificate() -> (Program, Vec<f64>) {
    let x = vec!["x".to_string()];
    let p = parse_poly("x^4 + x^3 + 2*x^2 - x + 1", &x).unwrap();
    let mut prog = Program::new(1);
    prog.add_sos("p", PolyExpr::from_poly(&p)).unwrap();
    prog.maximize_gram_margin(1.0).unwrap();
    let out = prog.solve(&settings()).unwrap();
    let SolveOutcome::Certified(sol) = out else {
        panic!("expected a certificate, got {:?}", out.status());
    };
    assert!(sol.record.valid);
    assert!(sol.record.min_gram_eigenvalue() > 1e-3);
    (prog, sol.values().to_vec())
}

#[test]
fn corrupted_gram_solution_fails_validation() {
    let (prog, x) = strict_certificate();
    let v = ValidationSettings::default();
    assert!(prog.validate(&x, &v).valid);
    let g = prog.grams()[0].clone();
    assert_eq!(g.size(), 3); // 1, x, x²

    // a tiny perturbation is absorbed by the rule (residual 1e-12 ≪ λ_min)
    let mut tiny = x.clone();
    tiny[g.entry(0, 1).index()] += 1e-12;
    assert!(prog.validate(&tiny, &v).valid);

    // a corruption of an off-diagonal entry breaks the identity by 2δ on x²; the rule
    // accepts it exactly when λ_min(Q) still covers the residual (then p = m'(Q + R)m with
    // Q + R ⪰ 0 is a genuine certificate), and refuses it otherwise
    for delta in [0.1, 10.0] {
        let mut bad = x.clone();
        bad[g.entry(0, 2).index()] += delta;
        let rec = prog.validate(&bad, &v);
        let c = &rec.sos[0];
        assert!(c.max_residual >= 2.0 * delta, "{c:?}");
        assert_eq!(
            rec.valid,
            c.min_eigenvalue - c.eigenvalue_allowance >= c.residual_norm
        );
        if delta == 10.0 {
            assert!(!rec.valid, "a residual of 20 cannot be absorbed: {c:?}");
        }
    }

    // keep the identity but make Q indefinite: x² gets Q_11 + 2 Q_02, so move weight from
    // Q_11 to Q_02; the residual stays ~0, the eigenvalue check must refuse it
    let mut indefinite = x.clone();
    let q11 = indefinite[g.entry(1, 1).index()];
    indefinite[g.entry(1, 1).index()] -= q11 + 5.0;
    indefinite[g.entry(0, 2).index()] += (q11 + 5.0) / 2.0;
    let rec = prog.validate(&indefinite, &v);
    assert!(!rec.valid);
    assert!(rec.sos[0].max_residual < 1e-12, "{:?}", rec.sos[0]);
    assert!(rec.sos[0].min_eigenvalue < 0.0);

    // a NaN never passes
    let mut nan = x;
    nan[0] = f64::NAN;
    assert!(!prog.validate(&nan, &v).valid);
}

#[test]
fn s_procedure_with_inequality_and_equality() {
    // 1 − x² ≥ 0 on {1/4 − x² ≥ 0}: σ ∈ [1, 4] works.
    let x = vec!["x".to_string()];
    let p = parse_poly("1 - x^2", &x).unwrap();
    let g = parse_poly("0.25 - x^2", &x).unwrap();
    let mut prog = Program::new(1);
    let cert = s_procedure(
        &mut prog,
        "1 - x^2 on |x| <= 1/2",
        &PolyExpr::from_poly(&p),
        &[(&g, MultiplierDegree::up_to(0))],
        &[],
    )
    .unwrap();
    prog.maximize_gram_margin(1.0).unwrap();
    let out = prog.solve(&settings()).unwrap();
    let sol = out.certified().expect("certified");
    let sigma = sol.eval_poly(&cert.sigmas[0].0);
    let s0 = sigma.coeff(&Monomial::ONE);
    // σ is a constant between 1 and 4 (margin maximisation centres it; 1e-6 solver slack)
    assert!(s0 > 1.0 - 1e-6 && s0 < 4.0 + 1e-6, "sigma = {s0}");

    // x − 1/2 ≥ 0 on {x = 1}: x − 1/2 − λ(x)(x − 1) SOS with λ linear.
    let p = parse_poly("x - 0.5", &x).unwrap();
    let h = parse_poly("x - 1", &x).unwrap();
    let mut prog = Program::new(1);
    let cert = s_procedure(
        &mut prog,
        "x - 1/2 on x = 1",
        &PolyExpr::from_poly(&p),
        &[],
        &[(&h, MultiplierDegree::up_to(1))],
    )
    .unwrap();
    prog.maximize_gram_margin(1.0).unwrap();
    let out = prog.solve(&settings()).unwrap();
    let sol = out.certified().expect("certified");
    // the identity holds at the solution: p − λ h equals the Gram form (checked in f64)
    let lambda = sol.eval_poly(&cert.lambdas[0]);
    let rest = &p - &(&lambda * &h);
    assert!(rest.eval(&[1.0]) > 0.0);
    assert!(sol.record.sos[0].passed);
}

#[test]
fn polynomial_equality_and_free_unknowns() {
    // a free quadratic q with q == 3 + 2x − y²: the solution reproduces it (1e-7: the
    // equality tolerance of validation)
    let target = parse_poly("3 + 2*x - y^2", &xy()).unwrap();
    let mut prog = Program::new(2);
    let q = prog.new_free_poly(&Monomial::all(2, 0, 2));
    prog.add_poly_eq("q == target", &q, &PolyExpr::from_poly(&target))
        .unwrap();
    let out = prog.solve(&settings()).unwrap();
    let sol = out.certified().expect("certified");
    let got = sol.eval_poly(&q);
    assert!((&got - &target).max_abs_coeff() < 1e-7);
}

#[test]
fn settings_builder_checks_values() {
    assert!(SolverSettings::builder().tol_feas(0.0).build().is_err());
    assert!(
        SolverSettings::builder()
            .tol_gap_abs(f64::NAN)
            .build()
            .is_err()
    );
    assert!(SolverSettings::builder().max_iter(0).build().is_err());
    assert!(
        SolverSettings::builder()
            .time_limit_s(-1.0)
            .build()
            .is_err()
    );
    let s = SolverSettings::builder().build().unwrap();
    assert!(!s.verbose, "verbosity must be off by default");
    let mut prog = Program::new(1);
    let bad = PolyExpr::from_poly(&Poly::constant(1, f64::INFINITY));
    assert!(prog.add_sos("inf", bad).is_err());
    // a Gram block above the limit is refused before clarabel allocates for it
    let mut prog = Program::new(2);
    prog.new_sos_poly("big", &Monomial::all(2, 0, 3)); // 10 monomials
    let small = SolverSettings::builder().max_gram_size(9).build().unwrap();
    assert!(matches!(
        prog.solve(&small),
        Err(perch_host::sos::SosError::TooLarge(_))
    ));
}

#[test]
fn elimination_does_not_change_the_answer() {
    // Same program lowered with and without solving the coefficient rows for Gram entries:
    // same optimum (1e-7, twice the solver tolerance on an O(1) value), both recovered
    // vectors validate against the full program.
    let p = parse_poly("(x^2 + y - 1)^2 + (x - y)^2 + 3", &xy()).unwrap();
    let mut prog = Program::new(2);
    let gamma = prog.new_var();
    let target = &PolyExpr::from_poly(&p) - &PolyExpr::from_lin(2, &LinExpr::var(gamma));
    prog.add_sos("p - gamma", target).unwrap();
    prog.maximize(LinExpr::var(gamma));
    prog.require_gram_margin(1e-6).unwrap();
    let mut values = Vec::new();
    for eliminate in [true, false] {
        let lowered = perch_host::sos::lower_with(&prog, eliminate);
        if eliminate {
            assert!(lowered.kept.len() < prog.n_decision());
            assert_eq!(
                lowered.kept.len() + lowered.eliminated.len(),
                prog.n_decision()
            );
        } else {
            assert_eq!(lowered.kept.len(), prog.n_decision());
        }
        let s = SolverSettings::builder()
            .eliminate_equalities(eliminate)
            .build()
            .unwrap();
        let out = prog.solve(&s).unwrap();
        let sol = out.certified().expect("certified with the fixed margin");
        assert!(
            prog.validate(sol.values(), &ValidationSettings::default())
                .valid
        );
        values.push(sol.value(gamma));
    }
    assert!((values[0] - values[1]).abs() < 1e-7, "{values:?}");
    assert!((values[0] - 3.0).abs() < 1e-4, "{values:?}");
}
