//! The interval model (`perch_shared::enclosure`): for boxes of the nominal (400 g) and the
//! 200 g airframe, in pitch and in leg-angle coordinates, from 1e-12 wide to most of the
//! kinematic range, every sampled state's acceleration and Table II margins, as the f64
//! model computes them (`model::pitch_acceleration`, `model::leg_vector_field`,
//! `model::Margins::at`), lie in the box's natural and mean-value enclosures. Boxes that
//! leave the kinematic range are refused by name; the mean-value form is tighter than the
//! natural one on small boxes (ratios printed with `--nocapture`, quoted in docs/proof.md).

use perch_shared::Interval;
use perch_shared::coords::{Coordinates, StateMap};
use perch_shared::enclosure::{self, EnclosureError, Form, Outputs, StateBox};
use perch_shared::model::{self, Airframe, Constraint, Margins, ModelError, RAD_PER_DEG};
use proptest::prelude::*;

fn nominal() -> Airframe {
    Airframe::nominal()
}

fn light() -> Airframe {
    Airframe {
        mass_kg: 0.2,
        ..Airframe::nominal()
    }
}

/// The f64 model at one state y of `coordinates`: (acceleration of y's angle, margins at the
/// pitch state). `None` where the f64 model refuses the state.
fn f64_reference(af: &Airframe, coordinates: Coordinates, y: [f64; 2]) -> Option<(f64, Margins)> {
    match coordinates {
        Coordinates::Pitch => Some((
            model::pitch_acceleration(af, y[0], y[1]).ok()?,
            Margins::at(af, y[0], y[1]).ok()?,
        )),
        Coordinates::LegAngle => {
            let x = StateMap::new(coordinates, af).ok()?.inverse(y)?;
            Some((
                model::leg_vector_field(af, &y).ok()?[1],
                Margins::at(af, x[0], x[1]).ok()?,
            ))
        }
    }
}

/// Checks every sampled point against both enclosures; a message on the first miss.
fn check_box(
    af: &Airframe,
    coordinates: Coordinates,
    b: &StateBox,
    ts: &[[f64; 2]],
) -> Result<(), String> {
    let forms = [Form::Natural, Form::MeanValue, Form::SecondOrder];
    let enc = forms.map(|form| enclosure::enclose(af, coordinates, b, form));
    for (form, e) in forms.iter().zip(&enc) {
        let e = e
            .as_ref()
            .map_err(|err| format!("{form:?} refused {b:?}: {err}"))?;
        for t in ts {
            let y = [
                (b.angle.lo() + t[0] * (b.angle.hi() - b.angle.lo()))
                    .clamp(b.angle.lo(), b.angle.hi()),
                (b.rate.lo() + t[1] * (b.rate.hi() - b.rate.lo())).clamp(b.rate.lo(), b.rate.hi()),
            ];
            let Some((accel, m)) = f64_reference(af, coordinates, y) else {
                return Err(format!(
                    "the f64 model refused {y:?} inside accepted box {b:?}"
                ));
            };
            if !e.accel.contains(accel) {
                return Err(format!(
                    "{form:?} accel {:?} misses {accel} at {y:?} of {b:?}",
                    e.accel
                ));
            }
            for c in Constraint::ALL {
                if !e.margin(c).contains(m.get(c)) {
                    return Err(format!(
                        "{form:?} {c:?} {:?} misses {} at {y:?} of {b:?}",
                        e.margin(c),
                        m.get(c)
                    ));
                }
            }
            if e.margins.normal_n.hi() < 0.0 && !m.spines_pulled()
                || e.margins.normal_n.lo() > 0.0 && m.spines_pulled()
            {
                return Err(format!(
                    "{form:?} normal force {:?} contradicts {m:?}",
                    e.margins.normal_n
                ));
            }
        }
    }
    Ok(())
}

/// A box of `coordinates` around (angle, rate), widths 10^e, clipped to a range strictly
/// inside the kinematic range (pitch 76°–104.4°; leg angle 0.02–3.1 rad).
fn clipped_box(coordinates: Coordinates, c: [f64; 2], e: [f64; 2]) -> StateBox {
    let (lo, hi) = match coordinates {
        Coordinates::Pitch => (76.0 * RAD_PER_DEG, 104.4 * RAD_PER_DEG),
        Coordinates::LegAngle => (0.02, 3.1),
    };
    let a = Interval::around(c[0], 0.5 * 10f64.powf(e[0]));
    StateBox {
        angle: Interval::new(a.lo().max(lo), a.hi().min(hi)).unwrap(),
        rate: Interval::around(c[1], 0.5 * 10f64.powf(e[1])),
    }
}

fn sample_points() -> impl Strategy<Value = Vec<[f64; 2]>> {
    let corners = vec![[0.0, 0.0], [0.0, 1.0], [1.0, 0.0], [1.0, 1.0], [0.5, 0.5]];
    proptest::collection::vec([0.0f64..=1.0, 0.0f64..=1.0], 4).prop_map(move |mut v| {
        v.extend_from_slice(&corners);
        v
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(1500))]

    #[test]
    fn pitch_boxes_enclose_the_f64_model(
        light_airframe in any::<bool>(),
        q_deg in 76.0f64..104.4,
        rate in -6.0f64..6.0,
        e_angle in -12.0f64..-0.5,
        e_rate in -12.0f64..0.9,
        ts in sample_points(),
    ) {
        let af = if light_airframe { light() } else { nominal() };
        let b = clipped_box(Coordinates::Pitch, [q_deg * RAD_PER_DEG, rate], [e_angle, e_rate]);
        let r = check_box(&af, Coordinates::Pitch, &b, &ts);
        prop_assert!(r.is_ok(), "{}", r.unwrap_err());
    }

    #[test]
    fn leg_boxes_enclose_the_f64_model(
        light_airframe in any::<bool>(),
        phi in 0.02f64..3.1,
        rate in -30.0f64..30.0,
        e_angle in -12.0f64..0.4,
        e_rate in -12.0f64..1.5,
        ts in sample_points(),
    ) {
        let af = if light_airframe { light() } else { nominal() };
        let b = clipped_box(Coordinates::LegAngle, [phi, rate], [e_angle, e_rate]);
        let r = check_box(&af, Coordinates::LegAngle, &b, &ts);
        prop_assert!(r.is_ok(), "{}", r.unwrap_err());
    }
}

/// The outputs on f64 are the model's own values: in pitch the enclosure reads the one margin
/// formula, so the margins are bit-identical (exact equality); the acceleration agrees to
/// rounding (1e-9 rad/s²: the two paths group the same terms differently), and through the
/// leg-angle map the margins agree to 1e-7 relative (the map's round trip costs a few ulps of
/// the angle, amplified by the forces' derivatives).
#[test]
fn f64_outputs_are_the_model_margins() {
    for af in [nominal(), light()] {
        for (q_deg, rate) in [(93.0, 0.0), (100.0, -1.5), (104.0, 3.0), (80.0, 0.7)] {
            let q = q_deg * RAD_PER_DEG;
            let o: Outputs<f64> = enclosure::pitch_outputs(&af, q, rate).unwrap();
            let m = Margins::at(&af, q, rate).unwrap();
            assert_eq!(o.margins, m, "at {q_deg}°");
            for c in Constraint::ALL {
                assert_eq!(
                    o.margin(c).to_bits(),
                    m.get(c).to_bits(),
                    "{c:?} at {q_deg}°"
                );
            }
            assert!((o.accel - model::pitch_acceleration(&af, q, rate).unwrap()).abs() < 1e-9);
            let y = StateMap::new(Coordinates::LegAngle, &af)
                .unwrap()
                .forward([q, rate])
                .unwrap();
            let leg = enclosure::leg_outputs(&af, y[0], y[1]).unwrap();
            assert!((leg.pitch_rate - rate).abs() < 1e-9);
            for c in Constraint::ALL {
                assert!((leg.margin(c) - m.get(c)).abs() < 1e-7 * (1.0 + m.get(c).abs()));
            }
        }
    }
}

#[test]
fn boxes_outside_the_kinematic_range_are_refused() {
    let af = nominal();
    let limit = af.kinematic_limit_rad();
    let across_limit = StateBox {
        angle: Interval::new(limit - 0.01, limit + 1e-9).unwrap(),
        rate: Interval::new(-1.0, 1.0).unwrap(),
    };
    for form in [Form::Natural, Form::MeanValue, Form::SecondOrder] {
        let e = enclosure::enclose(&af, Coordinates::Pitch, &across_limit, form).unwrap_err();
        assert!(
            matches!(e, EnclosureError::OutsideKinematicRange { cos_leg } if cos_leg.hi() >= 1.0)
        );
    }
    // Touching the limit from inside (within the enclosure's rounding) is refused too: the
    // interval of cos φ must lie strictly inside (−1, 1).
    let at_limit = StateBox {
        angle: Interval::new(limit - 0.01, limit).unwrap(),
        ..across_limit
    };
    assert!(enclosure::enclose(&af, Coordinates::Pitch, &at_limit, Form::Natural).is_err());
    // The low end (the tail beyond the wall's reach, cos φ = −1 at 75.5°).
    let low = StateBox {
        angle: Interval::new(70.0 * RAD_PER_DEG, 80.0 * RAD_PER_DEG).unwrap(),
        ..across_limit
    };
    assert!(enclosure::enclose(&af, Coordinates::Pitch, &low, Form::Natural).is_err());
    // Leg angle: φ must stay inside (0, π).
    for phi in [(-0.1, 0.2), (0.0, 0.2), (3.0, 3.2)] {
        let b = StateBox {
            angle: Interval::new(phi.0, phi.1).unwrap(),
            ..across_limit
        };
        assert!(matches!(
            enclosure::enclose(&af, Coordinates::LegAngle, &b, Form::MeanValue),
            Err(EnclosureError::OutsideKinematicRange { .. })
        ));
    }
    let unbounded = StateBox {
        rate: Interval::ENTIRE,
        angle: Interval::new(1.6, 1.7).unwrap(),
    };
    assert_eq!(
        enclosure::enclose(&af, Coordinates::Pitch, &unbounded, Form::Natural),
        Err(EnclosureError::UnboundedBox)
    );
    let mut bad = af;
    bad.mass_kg = -1.0;
    let inside = StateBox {
        angle: Interval::new(1.6, 1.7).unwrap(),
        rate: Interval::new(-1.0, 1.0).unwrap(),
    };
    assert_eq!(
        enclosure::enclose(&bad, Coordinates::Pitch, &inside, Form::Natural),
        Err(EnclosureError::Model(ModelError::InvalidParameter(
            "mass_kg"
        )))
    );
    assert!(enclosure::enclose(&af, Coordinates::Pitch, &inside, Form::Natural).is_ok());
}

/// The audit of `Scalar::re` in the model (docs/proof.md): its two range checks look at the
/// midpoint of a box only, so a box that straddles the edge of the kinematic range with its
/// midpoint inside gets through them. What comes back is then unbounded, never a narrow
/// wrong enclosure: sqrt and acos refuse a box partly outside their domain, and everything
/// downstream depends on them. `enclosure::check_box` refuses such boxes outright.
#[test]
fn the_model_on_a_box_across_the_range_edge_gives_only_unbounded_values() {
    let af = nominal();
    let limit = af.kinematic_limit_rad();
    let rate = Interval::new(-1.0, 1.0).unwrap();
    let straddling = Interval::new(limit - 0.01, limit + 0.001).unwrap();
    assert!(straddling.midpoint() < limit);
    let f = model::contact_forces(&af, straddling, rate).unwrap();
    for v in [f.q_a_ddot, f.normal_n, f.shear_n, f.tail_n, f.hip_torque_nm] {
        assert!(!v.is_bounded(), "{f:?}");
    }
    let r = model::rate_coefficients(&af, straddling).unwrap();
    for v in [r.a, r.b, r.c, r.mass] {
        assert!(!v.is_bounded());
    }
    // Midpoint outside: the model's own check refuses.
    let beyond = Interval::new(limit - 0.001, limit + 0.01).unwrap();
    assert_eq!(
        model::rate_coefficients(&af, beyond).err(),
        Some(ModelError::OutsideKinematicRange)
    );
    // Leg angle across the straight leg (φ = 0) and across φ = π, midpoints inside (0, π).
    for (lo, hi) in [(-0.01, 0.1), (-1.0, 1.5), (3.0, 3.2)] {
        let r = model::leg_rate_coefficients(&af, Interval::new(lo, hi).unwrap()).unwrap();
        for v in [r.a, r.b, r.c, r.mass] {
            assert!(!v.is_bounded(), "[{lo}, {hi}]: {r:?}");
        }
    }
}

/// For boxes of angle width w and rate width 10 w at four states of the ROA, per output and
/// worst (largest) over the states: the width ratios mean-value / natural and second-order /
/// natural, and the ratio of the second-order width to the spread of the f64 model over a
/// 9 × 9 grid of the box (≥ 1, since the enclosure contains every sample; the excess is the
/// enclosure's overestimate, or the grid missing the extremes).
fn width_ratios(af: &Airframe, coordinates: Coordinates, w: f64) -> [[f64; 8]; 3] {
    let eq = model::equilibrium(af).unwrap().q_a_rad;
    let states = [
        (eq, 0.0),
        (95.0 * RAD_PER_DEG, 1.0),
        (101.0 * RAD_PER_DEG, -1.5),
        (103.0 * RAD_PER_DEG, 2.0),
    ];
    let map = StateMap::new(coordinates, af).unwrap();
    let mut worst = [[0.0f64; 8]; 3];
    for (q, rate) in states {
        let y = map.forward([q, rate]).unwrap();
        let b = StateBox {
            angle: Interval::around(y[0], 0.5 * w),
            rate: Interval::around(y[1], 5.0 * w),
        };
        let [n, m, so] = [Form::Natural, Form::MeanValue, Form::SecondOrder].map(|form| {
            enclosure::enclose(af, coordinates, &b, form)
                .unwrap()
                .to_array()
                .map(Interval::width)
        });
        let mut lo = [f64::INFINITY; 8];
        let mut hi = [f64::NEG_INFINITY; 8];
        for i in 0..9 {
            for j in 0..9 {
                let p = [
                    b.angle.lo() + (b.angle.hi() - b.angle.lo()) * f64::from(i) / 8.0,
                    b.rate.lo() + (b.rate.hi() - b.rate.lo()) * f64::from(j) / 8.0,
                ];
                let o = match coordinates {
                    Coordinates::Pitch => enclosure::pitch_outputs(af, p[0], p[1]),
                    Coordinates::LegAngle => enclosure::leg_outputs(af, p[0], p[1]),
                };
                for (k, v) in o.unwrap().to_array().into_iter().enumerate() {
                    lo[k] = lo[k].min(v);
                    hi[k] = hi[k].max(v);
                }
            }
        }
        for k in 0..8 {
            assert!(
                so[k] <= m[k] && m[k] <= n[k],
                "a form wider than a looser one: output {k}"
            );
            worst[0][k] = worst[0][k].max(m[k] / n[k]);
            worst[1][k] = worst[1][k].max(so[k] / n[k]);
            worst[2][k] = worst[2][k].max(so[k] / (hi[k] - lo[k]));
        }
    }
    worst
}

/// Measured (see `--nocapture`) on boxes 1e-9 to 1e-3 rad wide: the worst mean-value /
/// natural ratio per output is 0.97 for the acceleration, 1 for q̇ and the nose (one-term
/// functions, nothing to gain), 0.09 for the tail force (the natural form suffers from
/// cancellation there), 0.90, 0.93, 0.74 and 0.88 for adhesion, sliding, max force and
/// f_n. The bounds below leave a margin over those figures.
const MEAN_VALUE_RATIO_BOUND: [f64; 8] = [0.99, 1.0, 1.0, 0.15, 0.95, 0.96, 0.8, 0.92];

#[test]
fn mean_value_form_is_tighter_on_small_boxes() {
    let names = "accel q_dot  nose  tail adhes slide  maxF   f_n";
    eprintln!(
        "worst over 4 ROA states of: mean-value / natural | second-order / natural | second-order / f64 spread"
    );
    eprintln!("airframe coords   w(rad) {names} | {names} | {names}");
    for (name, af) in [("400g", nominal()), ("200g", light())] {
        for coordinates in [Coordinates::Pitch, Coordinates::LegAngle] {
            for w in [1e-12, 1e-9, 1e-6, 1e-4, 1e-3, 1e-2] {
                let [r, so, s] = width_ratios(&af, coordinates, w);
                let row = |v: [f64; 8]| v.map(|x| format!("{x:5.3}")).join(" ");
                let spread = s.map(|x| format!("{x:5.1}")).join(" ");
                eprintln!(
                    "{name:4} {:8} {w:7.0e} {} | {} | {spread}",
                    format!("{coordinates:?}"),
                    row(r),
                    row(so),
                );
                if (1e-9..=1e-3).contains(&w) {
                    for (k, (ratio, bound)) in r.iter().zip(MEAN_VALUE_RATIO_BOUND).enumerate() {
                        assert!(
                            *ratio <= bound,
                            "{name} {coordinates:?} w {w}: output {k} ratio {ratio}"
                        );
                    }
                }
                for (k, x) in s.iter().enumerate() {
                    assert!(
                        *x >= 1.0,
                        "{name} {coordinates:?} w {w}: output {k} narrower than its samples"
                    );
                }
            }
        }
    }
}
