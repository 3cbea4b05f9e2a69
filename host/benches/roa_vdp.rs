//! Van der Pol level computation, end to end: Lyapunov equation, normalisation, the level
//! optimisation, the certification program and its validation (`maximize_level`), and the
//! same with the coefficient rows left to the solver (no elimination), for comparison.
//! Target: under 5 ms end to end. OpenBLAS threads are set to 1 by the solver settings;
//! `OPENBLAS_NUM_THREADS=1` in the environment also keeps OpenBLAS from starting its pool.

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::DMatrix;
use perch_host::poly::parse_poly;
use perch_host::roa::{
    LevelOptions, LevelOutcome, LevelProblem, maximize_level, quadratic_lyapunov,
};

fn van_der_pol() -> LevelProblem {
    let vars = vec!["x1".to_string(), "x2".to_string()];
    let dynamics = vec![
        parse_poly("-x2", &vars).expect("fixed expression"),
        parse_poly("x1 + (x1^2 - 1)*x2", &vars).expect("fixed expression"),
    ];
    let (_, v) =
        quadratic_lyapunov(&dynamics, &[0.0, 0.0], &DMatrix::identity(2, 2)).expect("stable");
    LevelProblem {
        dynamics,
        equilibrium: vec![0.0, 0.0],
        v,
        barriers: vec![],
    }
}

fn bench(c: &mut Criterion) {
    let problem = van_der_pol();
    let opts = LevelOptions::default();
    match maximize_level(&problem, &opts).expect("well-posed") {
        LevelOutcome::Certified(cert) => eprintln!(
            "van der pol: rho {:.6}, {} + {} iterations, solver {:.3} + {:.3} ms",
            cert.rho,
            cert.optimum_info.iterations,
            cert.certificate_info.iterations,
            cert.optimum_info.solver_time_s * 1e3,
            cert.certificate_info.solver_time_s * 1e3
        ),
        LevelOutcome::NotCertified { reason, .. } => panic!("not certified: {reason}"),
    }
    let run = |opts: &LevelOptions| {
        let (_, v) = quadratic_lyapunov(
            &problem.dynamics,
            &problem.equilibrium,
            &DMatrix::identity(2, 2),
        )
        .expect("stable");
        let p = LevelProblem {
            v,
            ..problem.clone()
        };
        maximize_level(&p, opts).expect("well-posed")
    };
    let mut no_elimination = LevelOptions::default();
    no_elimination.settings.eliminate_equalities = false;
    c.bench_function("vdp_level_end_to_end_no_elimination", |b| {
        b.iter(|| run(&no_elimination))
    });
    c.bench_function("vdp_level_end_to_end", |b| b.iter(|| run(&opts)));
}

criterion_group!(benches, bench);
criterion_main!(benches);
