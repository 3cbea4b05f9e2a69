//! The funnel's building blocks: barrier conservatism and selection, and each algorithm step.

use perch_host::funnel::barrier::{self, BarrierSettings};
use perch_host::funnel::pipeline::{
    bounding_constraints, region_and_scaling, region_of, scaling_of,
};
use perch_host::poly::Poly;
use perch_host::roa::algorithm2;
use perch_host::roa::{
    AlgorithmError, AlgorithmSettings, PolyProblem, RoaError, StepKind, StopReason,
};
use perch_host::sos::SolverStatus;
use perch_host::truth::{self, CellLabel, TruthSettings};
use perch_shared::coords::{Coordinates, StateMap};
use perch_shared::model::{Airframe, Constraint, Margins, RAD_PER_DEG};

fn truth_of(mass_kg: f64) -> truth::Truth {
    let af = Airframe {
        mass_kg,
        ..Airframe::nominal()
    };
    truth::compute(&af, &TruthSettings::default(), &|_, _, _| {}).unwrap()
}

/// The constraints that get no barrier (upward sliding, max force) hold at every state of
/// the true ROA, for both airframes of the paper, so leaving them out loses nothing; the
/// ones that bound it are exactly the paper's (tail force, spine adhesion; the nose is exact).
#[test]
fn constraints_left_out_hold_on_the_roa() {
    for mass in [0.4, 0.2] {
        let t = truth_of(mass);
        let chosen = bounding_constraints(&t);
        assert_eq!(
            chosen,
            vec![Constraint::Tail, Constraint::Adhesion],
            "m = {mass}"
        );
        for c in t.cells.iter().filter(|c| c.label == CellLabel::Success) {
            let (q, r) = t.grid.centre(c.level, c.i, c.j);
            let m = Margins::at(&t.airframe, q * RAD_PER_DEG, r * RAD_PER_DEG).unwrap();
            for left_out in Constraint::ALL
                .iter()
                .filter(|k| !chosen.contains(k) && **k != Constraint::Nose)
            {
                assert!(
                    m.get(*left_out) >= 0.0,
                    "m = {mass}: {left_out:?} violated at ({q}, {r})"
                );
            }
        }
    }
}

/// B̂ ≥ 0 implies the true margin ≥ 0 on a grid 4× finer than the fit (what the fit
/// guarantees), and on 20 000 pseudo-random points of the region besides, which the fit
/// never saw; for both airframes, in both coordinates. Each barrier gives up less than 5 %
/// of the truly safe area of the region.
#[test]
fn fitted_barriers_are_conservative() {
    let settings = BarrierSettings::default();
    let mut seed: u64 = 12345;
    let mut next = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    for mass in [0.4, 0.2] {
        let t = truth_of(mass);
        for coordinates in [Coordinates::Pitch, Coordinates::LegAngle] {
            let map = StateMap::new(coordinates, &t.airframe).unwrap();
            let (region, scaling) = region_and_scaling(&t, 0.15, map);
            for c in [Constraint::Tail, Constraint::Adhesion] {
                let b = barrier::fit_barrier(&t.airframe, c, &scaling, &region, &settings).unwrap();
                let report = b.report.clone().unwrap();
                let case = format!("m = {mass}, {coordinates:?}, {c:?}");
                assert!(
                    report.verify_points >= 16 * report.fit_samples - 1000,
                    "{case}: {report:?}"
                );
                assert!(
                    report.lost_area_deg2_per_s < 0.05 * report.safe_area_deg2_per_s,
                    "{case}: {report:?}"
                );
                for _ in 0..20_000 {
                    let q = region.q_a_deg.0 + next() * (region.q_a_deg.1 - region.q_a_deg.0);
                    let r = region.q_a_dot_deg_s.0
                        + next() * (region.q_a_dot_deg_s.1 - region.q_a_dot_deg_s.0);
                    let x = [q * RAD_PER_DEG, r * RAD_PER_DEG];
                    let Ok(m) = Margins::at(&t.airframe, x[0], x[1]) else {
                        continue;
                    };
                    if b.poly.eval(&scaling.to_z(&x)) >= 0.0 {
                        assert!(
                            m.get(c) >= 0.0,
                            "{case}: B̂ ≥ 0 but margin {} at ({q}, {r})",
                            m.get(c)
                        );
                    }
                }
            }
        }
    }
}

/// The pipeline computes the margin grids once per design, over the truth's region in x
/// (`region_of`, which no coordinate system enters), and fits every coordinate system's
/// barriers on them: each barrier is bit for bit the one a fit of its own computes (that
/// the grids hold each fit's former margins is `barrier`'s unit test).
#[test]
fn barriers_fitted_on_shared_margins_are_those_fitted_alone() {
    let settings = BarrierSettings::default();
    let t = truth_of(0.4);
    let region = region_of(&t, 0.15);
    let grids = barrier::MarginGrids::new(std::slice::from_ref(&t.airframe), &region, &settings);
    for coordinates in [Coordinates::Pitch, Coordinates::LegAngle] {
        let scaling = scaling_of(&t, StateMap::new(coordinates, &t.airframe).unwrap());
        for c in [Constraint::Tail, Constraint::Adhesion] {
            let alone = barrier::fit_barrier(&t.airframe, c, &scaling, &region, &settings).unwrap();
            let shared = barrier::fit_barrier_on(&grids, c, &scaling, &settings).unwrap();
            assert_eq!(shared.poly, alone.poly, "{coordinates:?} {c:?}");
            assert_eq!(
                format!("{:?}", shared.report),
                format!("{:?}", alone.report),
                "{coordinates:?} {c:?}"
            );
        }
    }
}

/// A soft, heavily damped hip (stiffness ×0.25, damping ×4.7 of Table I) rests at 91.2°,
/// with a true tail margin of only 0.063 N there, while the margins over its large region
/// are large: the tail barrier's fit cannot keep the rest state inside it. That is a named
/// barrier error with the rest state's margin, raised before any SOS step, in both
/// coordinates.
#[test]
fn a_barrier_that_excludes_the_rest_state_is_a_named_error() {
    let mut af = Airframe::nominal();
    perch_host::airframe::set_parameter(&mut af, "stiffness_nm_per_deg", 0.001025).unwrap();
    perch_host::airframe::set_parameter(&mut af, "damping_nms_per_deg", 0.0048).unwrap();
    let t = truth::compute(&af, &TruthSettings::default(), &|_, _, _| {}).unwrap();
    for coordinates in [Coordinates::Pitch, Coordinates::LegAngle] {
        let map = StateMap::new(coordinates, &af).unwrap();
        let (region, scaling) = region_and_scaling(&t, 0.15, map);
        let err = barrier::fit_barrier(
            &af,
            Constraint::Tail,
            &scaling,
            &region,
            &BarrierSettings::default(),
        )
        .unwrap_err();
        let barrier::BarrierError::NegativeAtRest { margin, value, .. } = &err else {
            panic!("{coordinates:?}: {err}");
        };
        // The true margin at rest is positive (the rest state is safe), the barrier is not.
        assert!((0.05..0.08).contains(margin), "{coordinates:?}: {err}");
        assert!(*value <= 0.0, "{coordinates:?}: {err}");
        assert!(err.to_string().contains("perched rest state"), "{err}");
    }
}

/// The exact nose barrier is zero a hair (`NOSE_CLEARANCE` in z) inside 90° and positive
/// above it, in either coordinates (in the leg angle it is 90° − φ, φ decreasing with q_A).
#[test]
fn nose_barrier_is_exact() {
    let t = truth_of(0.4);
    for map in [
        StateMap::Pitch,
        StateMap::new(Coordinates::LegAngle, &t.airframe).unwrap(),
    ] {
        let scaling = scaling_of(&t, map);
        let b = barrier::nose_barrier(&scaling);
        let z = scaling.to_z(&[90.0 * RAD_PER_DEG, 0.3]);
        assert!(
            (b.poly.eval(&z) + barrier::NOSE_CLEARANCE).abs() < 1e-12,
            "{map:?}"
        );
        for q in [89.0, 90.5, 95.0, 104.0] {
            let z = scaling.to_z(&[q * RAD_PER_DEG, -0.5]);
            assert_eq!(b.poly.eval(&z) > 0.0, q > 90.0, "{map:?} at {q}°");
        }
        assert!(b.exact);
    }
}

fn van_der_pol() -> [Poly; 2] {
    // Time-reversed Van der Pol: ẋ1 = −x2, ẋ2 = x1 + (x1² − 1) x2.
    let x1 = Poly::var(2, 0);
    let x2 = Poly::var(2, 1);
    let f2 = &(&x1 + &(&(&x1 * &x1) * &x2)) - &x2;
    [-x2.clone(), f2]
}

/// The reversed Van der Pol problem with one barrier, B = z₁ + `offset` ≥ 0.
fn van_der_pol_with_barrier(offset: f64) -> PolyProblem {
    PolyProblem {
        dynamics: van_der_pol(),
        barriers: vec![&Poly::var(2, 0) + &Poly::constant(2, offset)],
        vertex_dynamics: Vec::new(),
    }
}

/// Algorithm 1 alone, then Algorithm 2 on the time-reversed Van der Pol oscillator with a
/// barrier x1 ≥ −1.5: every step validates, the quartic's region contains the quadratic's
/// and is larger, and every iterate stays inside the barrier's safe side where it must.
#[test]
fn algorithm_steps_validate_and_grow_the_region() {
    let problem = van_der_pol_with_barrier(1.5);
    let settings = AlgorithmSettings {
        max_iterations: 6,
        ..AlgorithmSettings::default()
    };
    let r = algorithm2::run(&problem, &settings).unwrap();
    assert!(
        r.steps
            .iter()
            .all(|s| s.valid && s.status == SolverStatus::Solved),
        "{:#?}",
        r.steps
    );
    assert_eq!(r.steps[0].step, StepKind::Algorithm1);
    assert!(r.iterates.len() >= 2);
    let area = |v: &Poly| {
        let n = 200;
        let mut k = 0;
        for i in 0..n {
            for j in 0..n {
                let z = [
                    -3.0 + 6.0 * (i as f64 + 0.5) / n as f64,
                    -3.0 + 6.0 * (j as f64 + 0.5) / n as f64,
                ];
                if v.eval(&z) <= 1.0 && z[0] >= -1.5 {
                    k += 1;
                }
            }
        }
        k
    };
    let first = area(&r.iterates[0].v);
    let last = area(&r.iterates.last().unwrap().v);
    assert!(last > first, "quartic {last} vs quadratic {first}");
    // The quadratic of Algorithm 1 never crosses the barrier.
    for i in 0..=200 {
        let z = [-1.5, -3.0 + 6.0 * i as f64 / 200.0];
        assert!(r.iterates[0].v.eval(&z) > 1.0);
    }
}

/// Robust synthesis: with two copies of the Van der Pol field whose equilibria are shifted
/// off z = 0 (ż₂ ± 0.05), every iterate decreases along both outside the core {V < γ} that
/// Algorithm 2 chose, on a grid of {γ ≤ V ≤ 1} (the certificates are validated SOS, so
/// the grid can only confirm them: no tolerance), while V̇ along a shifted field takes both
/// signs near z = 0, so a core is needed at all.
#[test]
fn robust_synthesis_decreases_along_every_vertex_field_outside_its_core() {
    let f = van_der_pol();
    let shifted = |e: f64| [f[0].clone(), &f[1] + &Poly::constant(2, e)];
    let problem = PolyProblem {
        dynamics: f.clone(),
        barriers: vec![],
        vertex_dynamics: vec![shifted(0.05), shifted(-0.05)],
    };
    let settings = AlgorithmSettings {
        max_iterations: 4,
        ..AlgorithmSettings::default()
    };
    let r = algorithm2::run(&problem, &settings).unwrap();
    let gamma = r.core_level;
    assert!(gamma > 0.0 && gamma < 0.5, "core level {gamma}");
    assert!(r.iterates.len() >= 2);
    for (k, it) in r.iterates.iter().enumerate() {
        let mut checked = 0;
        let mut near_zero_signs = [false; 2];
        for field in &problem.vertex_dynamics {
            let vdot = it.v.lie_derivative(field);
            let n = 150;
            for i in 0..n {
                for j in 0..n {
                    let z = [
                        -3.0 + 6.0 * (i as f64 + 0.5) / n as f64,
                        -3.0 + 6.0 * (j as f64 + 0.5) / n as f64,
                    ];
                    let v = it.v.eval(&z);
                    if v < gamma * 0.2 {
                        near_zero_signs[usize::from(vdot.eval(&z) > 0.0)] = true;
                    }
                    if v >= gamma && v <= 1.0 {
                        checked += 1;
                        let d = vdot.eval(&z) + settings.decay_rate * v;
                        assert!(d < 0.0, "iterate {k}: V̇ + εV = {d} at {z:?} (V = {v})");
                    }
                }
            }
        }
        assert!(checked > 100, "iterate {k}: {checked} points checked");
        assert!(near_zero_signs[0] && near_zero_signs[1], "iterate {k}");
    }
}

/// An unstable equilibrium stops Algorithm 1 with an error that names the step.
#[test]
fn failed_step_is_named() {
    let x1 = Poly::var(2, 0);
    let x2 = Poly::var(2, 1);
    let problem = PolyProblem {
        dynamics: [x2.clone(), &x1 + &x2],
        barriers: vec![],
        vertex_dynamics: Vec::new(),
    };
    let err = algorithm2::run(&problem, &AlgorithmSettings::default()).unwrap_err();
    assert!(
        matches!(
            err,
            AlgorithmError::Step {
                step: StepKind::Algorithm1,
                ..
            } | AlgorithmError::Roa(RoaError::NotStable(_))
        ),
        "{err}"
    );
}

/// The measure's patience rule: with a measure that never grows, the alternation stops after
/// exactly `measure_patience` iterations while the ellipse is still growing (which it does
/// over the first two here; otherwise the growth rule would stop it first), and says why.
#[test]
fn alternation_stops_when_the_measure_stops_growing() {
    let problem = van_der_pol_with_barrier(1.5);
    let settings = AlgorithmSettings {
        max_iterations: 10,
        measure_patience: 2,
        ..AlgorithmSettings::default()
    };
    let flat = |_: &Poly| 1.0;
    let r = algorithm2::run_measured(&problem, &settings, Some(&flat)).unwrap();
    assert_eq!(r.iterates.len(), 1 + 2, "{}", r.stop_reason);
    assert!(
        matches!(r.stop_reason, StopReason::MeasureStalled { .. }),
        "{}",
        r.stop_reason
    );
}

/// The region, scaling and barriers (nose first, then every bounding constraint's fit) that
/// the pipeline certifies in for `coordinates`.
fn funnel_set_up(
    t: &truth::Truth,
    coordinates: Coordinates,
) -> (
    barrier::Region,
    perch_host::funnel::taylor::Scaling,
    Vec<barrier::Barrier>,
) {
    let map = StateMap::new(coordinates, &t.airframe).unwrap();
    let (region, scaling) = region_and_scaling(t, 0.15, map);
    let mut barriers = vec![barrier::nose_barrier(&scaling)];
    for c in bounding_constraints(t) {
        barriers.push(
            barrier::fit_barrier(
                &t.airframe,
                c,
                &scaling,
                &region,
                &BarrierSettings::default(),
            )
            .unwrap(),
        );
    }
    (region, scaling, barriers)
}

/// The stopping rule's area, with each point's z and barrier test computed once
/// (`AreaPoints`), is the straightforward count on the same grid: points with V ≤ 1 and every
/// barrier ≥ 0 (the grid rebuilt here from its documented construction: n × n cell centres
/// over q_A ∈ [89.5°, straight leg + 0.5°] and the region's rate range widened by half its
/// span). Exact counts, so exact equality.
#[test]
fn the_area_of_many_v_is_the_straightforward_count() {
    use perch_host::funnel::validation::ValidationGrid;
    let t = truth_of(0.4);
    let n = 60;
    for coordinates in [Coordinates::Pitch, Coordinates::LegAngle] {
        let (region, scaling, barriers) = funnel_set_up(&t, coordinates);
        let grid = ValidationGrid::new(&t, &region, n);
        let points = grid.area_points(&scaling, &barriers);
        let limit = t.airframe.kinematic_limit_rad() / RAD_PER_DEG;
        let span = region.q_a_dot_deg_s.1 - region.q_a_dot_deg_s.0;
        let (q0, q1) = (89.5, limit + 0.5);
        let (r0, r1) = (
            region.q_a_dot_deg_s.0 - 0.5 * span,
            region.q_a_dot_deg_s.1 + 0.5 * span,
        );
        let (dq, dr) = ((q1 - q0) / n as f64, (r1 - r0) / n as f64);
        for scale in [0.5, 1.0, 4.0] {
            let (z1, z2) = (Poly::var(2, 0), Poly::var(2, 1));
            let v = (&z1.pow(2) + &z2.pow(2)).scale(scale);
            let mut count = 0usize;
            for i in 0..n {
                for j in 0..n {
                    let q = q0 + (i as f64 + 0.5) * dq;
                    let r = r0 + (j as f64 + 0.5) * dr;
                    let z = scaling.to_z(&[q * RAD_PER_DEG, r * RAD_PER_DEG]);
                    if v.eval(&z) <= 1.0 && barriers.iter().all(|b| b.poly.eval(&z) >= 0.0) {
                        count += 1;
                    }
                }
            }
            let expected = count as f64 * (dq * dr);
            assert_eq!(points.area(&v), expected, "{coordinates:?}, scale {scale}");
            assert!(
                count > 0,
                "{coordinates:?}, scale {scale}: the test must count something"
            );
        }
    }
}

/// One prepared validation grid (`ValidationGrid::prepare`, the V-independent part: points of
/// S, true fields, boundary points where the flow leaves S) referees many V in turn exactly
/// as a fresh validation of each does, including a V so large that the truth must cut it
/// (and a cut funnel still holds no failing truth cell). Exact equality: both count the same
/// points with the same arithmetic.
#[test]
fn a_prepared_grid_validates_many_v_as_fresh_validations_do() {
    use perch_host::funnel::validation::{self, ValidationGrid};
    let t = truth_of(0.4);
    for coordinates in [Coordinates::Pitch, Coordinates::LegAngle] {
        let (region, scaling, barriers) = funnel_set_up(&t, coordinates);
        let grid = ValidationGrid::new(&t, &region, 80);
        let mut prepared = grid.prepare(&t.airframe, &t, &scaling, &barriers);
        let mut cut = 0;
        for scale in [4.0, 0.05, 1.0, 0.25] {
            let (z1, z2) = (Poly::var(2, 0), Poly::var(2, 1));
            let v = (&z1.pow(2) + &z2.pow(2)).scale(scale);
            let reused = validation::validate_prepared(&mut prepared, &v);
            let fresh = validation::validate(&t.airframe, &t, &scaling, &barriers, &v, &grid);
            assert_eq!(reused, fresh, "{coordinates:?}, scale {scale}");
            assert_eq!(reused.unsound_cells, 0, "{coordinates:?}, scale {scale}");
            assert!(reused.points_checked > 0, "{coordinates:?}, scale {scale}");
            cut += usize::from(reused.level < 1.0);
        }
        assert!(
            cut > 0,
            "{coordinates:?}: no V was cut, so the test checks no cut"
        );
    }
}

/// The extrapolated alternation on the Van der Pol problem of
/// `algorithm_steps_validate_and_grow_the_region`, with the barrier at x1 ≥ −1 (where the
/// plain alternation needs 8 iterations to settle): the multiplier step is tried one V-step
/// further on from the 2nd iteration; every other step certified, some extrapolated one did,
/// every iterate's V is positive (V − ε₁|z|² ≥ 0 on a grid: the extrapolated V had to be
/// certified positive, and the V-step from it certifies its own), and after 6 iterations the
/// ellipse is larger than without extrapolation (measured: 1.782 against 1.778).
#[test]
fn the_extrapolated_alternation_certifies_every_iterate_and_gets_further() {
    let problem = van_der_pol_with_barrier(1.0);
    let plain = AlgorithmSettings {
        max_iterations: 6,
        min_growth: 0.0,
        measure_patience: 100,
        ..AlgorithmSettings::default()
    };
    let ahead = AlgorithmSettings {
        extrapolation: 1.0,
        extrapolate_from: 2,
        ..plain.clone()
    };
    let (p, a) = (
        algorithm2::run(&problem, &plain).unwrap(),
        algorithm2::run(&problem, &ahead).unwrap(),
    );
    let is_tried =
        |s: &&perch_host::roa::StepRecord| matches!(s.step, StepKind::Extrapolated { .. });
    let tried: Vec<_> = a.steps.iter().filter(is_tried).collect();
    assert!(
        tried.iter().any(|s| s.valid),
        "no extrapolated step certified: {tried:#?}"
    );
    for s in a.steps.iter().filter(|s| !is_tried(s)) {
        assert!(s.valid, "{s:#?}");
    }
    for it in &a.iterates {
        for i in 0..=60 {
            for j in 0..=60 {
                let z = [-3.0 + 0.1 * i as f64, -3.0 + 0.1 * j as f64];
                let floor = ahead.positivity * (z[0] * z[0] + z[1] * z[1]);
                // Rounding of a validated SOS certificate: far below the grid's V values.
                assert!(it.v.eval(&z) >= floor - 1e-9, "V below ε₁|z|² at {z:?}");
            }
        }
    }
    assert_eq!(
        p.iterates.len(),
        a.iterates.len(),
        "both ran every iteration"
    );
    let radius = |r: &perch_host::roa::AlgorithmResult| r.iterates.last().unwrap().radius_sq;
    assert!(
        radius(&a) > radius(&p),
        "extrapolated {} vs plain {}",
        radius(&a),
        radius(&p)
    );
}
