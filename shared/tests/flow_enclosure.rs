//! The validated integrator (`perch_shared::flow`) against sampled trajectories: for boxes of
//! states from 1e-9 to 0.2 (z units) wide, at the nominal (400 g) and the 200 g airframe, at
//! vertices of the robust acceptance box (mass 0.36–0.44 kg), and in pitch and leg-angle
//! coordinates, every sampled state of the box, integrated by the truth's Dormand–Prince
//! (`sim::Integrator`, rel 1e-12, abs 1e-14), is inside the set each validated step returns
//! at its end and inside the step's a-priori enclosure at interior times.
//!
//! Tolerance: the sampled trajectory itself carries an error of about 1e-11 (z units) over
//! the steps here; a containment test that missed by more than 1e-9 would be a failure of
//! the enclosure, so the check inflates each enclosure by 1e-9 and no more.

use perch_shared::Interval;
use perch_shared::coords::{Coordinates, StateMap};
use perch_shared::flow::{FlowSet, IVec, StepError, System};
use perch_shared::model::{self, Airframe, RAD_PER_DEG};
use perch_shared::sim::Integrator;
use proptest::prelude::*;

/// The slack of a containment check (z units), see the module header.
const SLACK: f64 = 1e-9;

fn airframes() -> [Airframe; 4] {
    let nominal = Airframe::nominal();
    [
        nominal,
        Airframe {
            mass_kg: 0.2,
            ..nominal
        },
        Airframe {
            mass_kg: 0.36,
            friction_mu: 0.24,
            ..nominal
        },
        Airframe {
            mass_kg: 0.44,
            damping_nms_per_rad: 0.003 / RAD_PER_DEG,
            ..nominal
        },
    ]
}

fn system(af: &Airframe, coordinates: Coordinates) -> System<'_> {
    let eq = model::equilibrium(af).unwrap();
    let map = StateMap::new(coordinates, af).unwrap();
    let y0 = map.forward([eq.q_a_rad, 0.0]).unwrap();
    let d = match coordinates {
        Coordinates::Pitch => [7.0 * RAD_PER_DEG, 60.0 * RAD_PER_DEG],
        Coordinates::LegAngle => [10.0 * RAD_PER_DEG, 80.0 * RAD_PER_DEG],
    };
    System {
        airframe: af,
        coordinates,
        y0,
        d,
    }
}

/// The point z(t) from z(0) = `z0` by Dormand–Prince in z, at every time of `times`
/// (increasing); `None` where the model refuses a state on the way.
fn sampled(sys: &System<'_>, z0: [f64; 2], times: &[f64]) -> Option<Vec<[f64; 2]>> {
    let field = |z: &[f64; 2]| {
        sys.field_at(*z)
            .ok_or(model::ModelError::OutsideKinematicRange)
    };
    let mut integ = Integrator::new(field, 0.0, z0, 1e-4, 1e-12, 1e-14).ok()?;
    let mut out = Vec::with_capacity(times.len());
    let mut k = 0;
    while k < times.len() {
        let t0 = integ.t;
        let interp = integ.step().ok()?;
        while k < times.len() && times[k] <= integ.t {
            let theta = ((times[k] - t0) / interp.h).clamp(0.0, 1.0);
            out.push(interp.at(theta));
            k += 1;
        }
    }
    Some(out)
}

fn inside(v: [f64; 2], b: &IVec) -> bool {
    (0..2).all(|i| b[i].lo() - SLACK <= v[i] && v[i] <= b[i].hi() + SLACK)
}

/// Whether the point is in the parallelogram c + A R, tested through A⁻¹ in f64 (with the
/// slack: A is orthonormal here, so A⁻¹ costs no precision).
fn in_set(v: [f64; 2], s: &FlowSet) -> bool {
    let a = s.frame;
    let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
    let d = [v[0] - s.centre[0], v[1] - s.centre[1]];
    let r = [
        (a[1][1] * d[0] - a[0][1] * d[1]) / det,
        (-a[1][0] * d[0] + a[0][0] * d[1]) / det,
    ];
    inside(r, &s.extent)
}

/// Runs `steps` validated steps of size `h` from the box around `centre` of half-width
/// `half`, and checks sampled trajectories from its corners, centre and `t` against every
/// step. Returns how many steps were taken (a step may be refused: unsafe or out of range).
fn check(
    sys: &System<'_>,
    centre: [f64; 2],
    half: [f64; 2],
    t: [f64; 2],
    h: f64,
    steps: usize,
) -> Result<usize, TestCaseError> {
    let b = [
        Interval::new(centre[0] - half[0], centre[0] + half[0]).unwrap(),
        Interval::new(centre[1] - half[1], centre[1] + half[1]).unwrap(),
    ];
    let mut set = FlowSet::from_box(&b);
    let mut taken = Vec::new();
    for _ in 0..steps {
        match sys.step(&set, h) {
            Ok(s) => {
                taken.push(s);
                set = s.set;
            }
            Err(StepError::Margin(_) | StepError::Domain | StepError::APriori) => break,
            Err(StepError::Unbounded) => break,
        }
    }
    let mut times = Vec::new();
    for k in 0..taken.len() {
        times.push((k as f64 + 0.5) * h);
        times.push((k as f64 + 1.0) * h);
    }
    let starts = [
        [b[0].lo(), b[1].lo()],
        [b[0].hi(), b[1].lo()],
        [b[0].lo(), b[1].hi()],
        [b[0].hi(), b[1].hi()],
        centre,
        [
            b[0].lo() + t[0] * b[0].width(),
            b[1].lo() + t[1] * b[1].width(),
        ],
    ];
    let mut checked = 0;
    for z0 in starts {
        // The f64 model may refuse a Dormand–Prince stage past the last time asked for (at the
        // straight leg); such a start is left out, and the check below needs one start.
        let Some(path) = sampled(sys, z0, &times) else {
            continue;
        };
        checked += 1;
        for (k, s) in taken.iter().enumerate() {
            let mid = path[2 * k];
            let end = path[2 * k + 1];
            prop_assert!(
                inside(mid, &s.a_priori),
                "step {k}: mid-step state {mid:?} outside the a-priori box {:?}",
                s.a_priori
            );
            prop_assert!(
                in_set(end, &s.set),
                "step {k}: end state {end:?} outside the set {:?}",
                s.set
            );
        }
    }
    prop_assert!(taken.is_empty() || checked > 0, "no sampled start to check");
    Ok(taken.len())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Boxes from 1e-9 to 0.2 wide, anywhere in |z| ≤ 2, every airframe, both coordinates.
    #[test]
    fn sampled_trajectories_stay_inside_the_enclosures(
        which in 0usize..4,
        leg in any::<bool>(),
        cz in (-2.0f64..2.0, -2.0f64..2.0),
        log_half in -9.0f64..-0.7,
        aspect in -1.0f64..1.0,
        t in (0.0f64..1.0, 0.0f64..1.0),
        log_h in -3.5f64..-2.0,
    ) {
        let afs = airframes();
        let af = afs[which];
        let coordinates = if leg { Coordinates::LegAngle } else { Coordinates::Pitch };
        let sys = system(&af, coordinates);
        let half = 10f64.powf(log_half);
        let half = [half * 10f64.powf(0.5 * aspect), half * 10f64.powf(-0.5 * aspect)];
        check(&sys, [cz.0, cz.1], half, [t.0, t.1], 10f64.powf(log_h), 40)?;
    }
}

/// Near the rest state the adaptive steps go on for a full second of the damped motion and
/// the set shrinks: the frame that follows the flow keeps the rotation about the rest state
/// from inflating it (a box 0.02 wide ends narrower than it started).
#[test]
fn near_rest_the_set_shrinks_over_a_second() {
    // Not the high-damping vertex: its rest state sits a few deg/s below the tail-force
    // boundary, which this box's trajectories may cross.
    for af in airframes().into_iter().take(3) {
        for coordinates in [Coordinates::Pitch, Coordinates::LegAngle] {
            let sys = system(&af, coordinates);
            let b = [
                Interval::new(0.09, 0.11).unwrap(),
                Interval::new(-0.11, -0.09).unwrap(),
            ];
            let mut set = FlowSet::from_box(&b);
            let mut t = 0.0;
            let mut steps = 0;
            while t < 1.0 {
                let (s, h) = sys.step_adaptive(&set, 0.005, 0.05).unwrap_or_else(|e| {
                    panic!("{e} at t = {t} s, {coordinates:?}, {} kg", af.mass_kg)
                });
                set = s.set;
                t += h;
                steps += 1;
            }
            let hull = set.hull();
            assert!(
                hull[0].width() < 0.02 && hull[1].width() < 0.02,
                "{coordinates:?} at {} kg after {steps} steps: {hull:?}",
                af.mass_kg
            );
        }
    }
}

/// A box whose trajectories graze the nose constraint (q_A = 90° reached while q̇_A ≤ 0) is
/// refused: some step's a-priori box meets a negative margin.
#[test]
fn a_grazing_box_is_refused() {
    let af = Airframe::nominal();
    let sys = system(&af, Coordinates::Pitch);
    // Just above 90°, falling fast toward the wall.
    let q = (90.3 * RAD_PER_DEG - sys.y0[0]) / sys.d[0];
    let r = (-40.0 * RAD_PER_DEG) / sys.d[1];
    let b = [
        Interval::new(q, q + 1e-3).unwrap(),
        Interval::new(r, r + 1e-3).unwrap(),
    ];
    let mut set = FlowSet::from_box(&b);
    let mut refused = None;
    for _ in 0..400 {
        match sys.step(&set, 0.002) {
            Ok(s) => set = s.set,
            Err(e) => {
                refused = Some(e);
                break;
            }
        }
    }
    assert!(
        matches!(refused, Some(StepError::Margin(_) | StepError::Domain)),
        "{refused:?}"
    );
}
