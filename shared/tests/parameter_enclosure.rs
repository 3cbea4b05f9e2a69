//! The interval model over a box of uncertain parameters (`enclosure::parameter_intervals`,
//! the airframe of intervals behind `perch funnel --uncertain`): for random parameter boxes
//! over every airframe key, in the pitch and (for the non-geometric keys) in the leg angle,
//! the f64 model at sampled parameter values AND sampled states of a state box lies in the
//! box's natural, mean-value and second-order enclosures. An exact box (no uncertain key)
//! gives enclosures that contain the exact airframe's and exceed them only by rounding.

use perch_shared::Interval;
use perch_shared::coords::Coordinates;
use perch_shared::enclosure::{self, Form, Outputs, StateBox};
use perch_shared::model::{
    AIRFRAME_FIELDS, Airframe, ParameterBox, RAD_PER_DEG, UncertainParameter,
};
use proptest::prelude::*;

/// The geometric keys: they enter the leg angle's coordinate map, so they are uncertain only
/// in the pitch.
const GEOMETRY: [&str; 3] = ["leg_length_m", "hip_offset_m", "tail_length_m"];

/// A box of up to three keys, each ±`rel` (relative) around the nominal value (the hip rest
/// angle ± `rel` rad, the hip offset ± `rel` · 3 cm).
fn parameter_box(keys: &[usize], rel: f64, allow_geometry: bool) -> Option<ParameterBox> {
    let nominal = Airframe::nominal();
    let mut ps = Vec::new();
    for &k in keys {
        let field = AIRFRAME_FIELDS[k % AIRFRAME_FIELDS.len()];
        if (!allow_geometry && GEOMETRY.contains(&field.key))
            || ps
                .iter()
                .any(|p: &UncertainParameter| p.key.field().key == field.key)
        {
            continue;
        }
        let v = field.get(&nominal);
        let half = if v == 0.0 { rel } else { rel * v.abs() };
        let text = format!(
            "{}={}:{}",
            field.key,
            field.unit.from_si(v - half),
            field.unit.from_si(v + half)
        );
        ps.push(UncertainParameter::parse(&text).ok()?);
    }
    ParameterBox::new(&nominal, &ps).ok()
}

/// The f64 outputs of one exact airframe at the state y of `coordinates` (the generic
/// outputs on f64, which `model_enclosure.rs` checks against `Margins::at`); `None` where the
/// f64 model refuses the state.
fn reference(af: &Airframe, coordinates: Coordinates, y: [f64; 2]) -> Option<Outputs<f64>> {
    match coordinates {
        Coordinates::Pitch => enclosure::pitch_outputs(af, y[0], y[1]).ok(),
        Coordinates::LegAngle => enclosure::leg_outputs(af, y[0], y[1]).ok(),
    }
}

/// Every sampled (parameter, state) pair inside every form's enclosure; a message on a miss.
fn check(
    pb: &ParameterBox,
    coordinates: Coordinates,
    b: &StateBox,
    samples: &[([f64; 3], [f64; 2])],
) -> Result<(), String> {
    let nominal = Airframe::nominal();
    let params = enclosure::parameter_intervals(&nominal, pb);
    for form in [Form::Natural, Form::MeanValue, Form::SecondOrder] {
        let Ok(e) = enclosure::enclose(&params, coordinates, b, form) else {
            // Refused (the box leaves the range for some parameter value): nothing claimed.
            continue;
        };
        for (u, t) in samples {
            let af = pb.at(&nominal, u);
            let y = [
                (b.angle.lo() + t[0] * b.angle.width()).clamp(b.angle.lo(), b.angle.hi()),
                (b.rate.lo() + t[1] * b.rate.width()).clamp(b.rate.lo(), b.rate.hi()),
            ];
            let Some(m) = reference(&af, coordinates, y) else {
                return Err(format!(
                    "{form:?}: enclosed, but the f64 model refuses {y:?}"
                ));
            };
            let pairs = [
                ("accel", e.accel, m.accel),
                ("tail", e.margins.tail_n, m.margins.tail_n),
                ("adhesion", e.margins.adhesion_n, m.margins.adhesion_n),
                ("sliding", e.margins.sliding_n, m.margins.sliding_n),
                ("max_force", e.margins.max_force_n, m.margins.max_force_n),
                ("nose", e.margins.nose_rad, m.margins.nose_rad),
            ];
            for (name, enc, v) in pairs {
                if !enc.contains(v) {
                    return Err(format!(
                        "{form:?} {name}: {v} outside [{}, {}] at y {y:?}, u {u:?}",
                        enc.lo(),
                        enc.hi()
                    ));
                }
            }
        }
    }
    Ok(())
}

fn unit3() -> impl Strategy<Value = [f64; 3]> {
    prop_oneof![
        Just([0.0, 0.0, 0.0]),
        Just([1.0, 1.0, 1.0]),
        Just([0.0, 1.0, 0.0]),
        [0.0..=1.0f64, 0.0..=1.0f64, 0.0..=1.0f64],
    ]
}

fn samples() -> impl Strategy<Value = Vec<([f64; 3], [f64; 2])>> {
    prop::collection::vec((unit3(), [0.0..=1.0f64, 0.0..=1.0f64]), 12)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1500, ..ProptestConfig::default() })]

    /// Pitch boxes 1e-12 to 0.2 rad (× 10 in rate) around 91°–103°, parameter boxes of one
    /// to three keys (any key, geometry too), ±0.01 % to ±10 %.
    #[test]
    fn pitch_enclosures_hold_for_every_sampled_parameter_and_state(
        keys in prop::collection::vec(0usize..13, 1..=3),
        rel_exp in -4.0..-1.0f64,
        q_deg in 91.0..103.0f64,
        rate in -3.0..3.0f64,
        w_exp in -12.0..-0.7f64,
        samples in samples(),
    ) {
        let Some(pb) = parameter_box(&keys, 10f64.powf(rel_exp), true) else {
            return Ok(());
        };
        let w = 10f64.powf(w_exp);
        let b = StateBox {
            angle: Interval::around(q_deg * RAD_PER_DEG, 0.5 * w),
            rate: Interval::around(rate, 5.0 * w),
        };
        check(&pb, Coordinates::Pitch, &b, &samples).map_err(TestCaseError::fail)?;
    }

    /// Leg-angle boxes around the nominal leg angle's range, non-geometric keys only.
    #[test]
    fn leg_enclosures_hold_for_every_sampled_parameter_and_state(
        keys in prop::collection::vec(0usize..13, 1..=3),
        rel_exp in -4.0..-1.0f64,
        phi in 0.05..1.3f64,
        rate in -10.0..10.0f64,
        w_exp in -12.0..-0.7f64,
        samples in samples(),
    ) {
        let Some(pb) = parameter_box(&keys, 10f64.powf(rel_exp), false) else {
            return Ok(());
        };
        if pb.is_exact() {
            return Ok(());
        }
        let w = 10f64.powf(w_exp);
        let b = StateBox {
            angle: Interval::around(phi, 0.5 * w),
            rate: Interval::around(rate, 5.0 * w),
        };
        check(&pb, Coordinates::LegAngle, &b, &samples).map_err(TestCaseError::fail)?;
    }
}

/// With no uncertain key the airframe of intervals is the exact airframe's points. Every form
/// then contains the exact airframe's enclosure, wider only by rounding: the products of
/// parameters alone (m g, κ) are enclosed outward instead of rounded once, a few ulps.
/// Tolerance: 1e-12 relative to the enclosure's magnitude, plus 1e-15 absolute (the widths
/// compared are ≥ 1e-3; a parameter entering wrongly would be off by far more).
#[test]
fn an_exact_box_encloses_as_the_exact_airframe_up_to_rounding() {
    let nominal = Airframe::nominal();
    let params = enclosure::parameter_intervals(&nominal, &ParameterBox::exact());
    for (q, r) in [(93.4, 0.0), (98.0, 0.5), (101.0, -1.5)] {
        let b = StateBox {
            angle: Interval::around(q * RAD_PER_DEG, 1e-3),
            rate: Interval::around(r, 1e-2),
        };
        for form in [Form::Natural, Form::MeanValue, Form::SecondOrder] {
            let exact = enclosure::enclose(&nominal, Coordinates::Pitch, &b, form).unwrap();
            let boxed = enclosure::enclose(&params, Coordinates::Pitch, &b, form).unwrap();
            for (k, (e, x)) in exact
                .to_array()
                .into_iter()
                .zip(boxed.to_array())
                .enumerate()
            {
                let slack = 1e-12 * e.mag() + 1e-15;
                assert!(
                    x.lo() <= e.lo() && e.hi() <= x.hi(),
                    "{form:?} at {q}°, output {k}: {x:?} misses {e:?}"
                );
                assert!(
                    e.lo() - x.lo() <= slack && x.hi() - e.hi() <= slack,
                    "{form:?} at {q}°, output {k}: {x:?} much wider than {e:?}"
                );
            }
        }
    }
}

/// A box wider in a parameter gives a wider enclosure containing the narrower one's values
/// at the same state (monotone in the box), and a box whose vertex is not physical is
/// refused by the interval airframe's validation.
#[test]
fn wider_parameter_boxes_widen_and_unphysical_ones_are_refused() {
    let nominal = Airframe::nominal();
    let b = StateBox {
        angle: Interval::around(95.0 * RAD_PER_DEG, 1e-4),
        rate: Interval::around(1.0, 1e-3),
    };
    let narrow = parameter_box(&[0], 0.01, true).unwrap();
    let wide = parameter_box(&[0], 0.1, true).unwrap();
    let en = enclosure::enclose(
        &enclosure::parameter_intervals(&nominal, &narrow),
        Coordinates::Pitch,
        &b,
        Form::MeanValue,
    )
    .unwrap();
    let ew = enclosure::enclose(
        &enclosure::parameter_intervals(&nominal, &wide),
        Coordinates::Pitch,
        &b,
        Form::MeanValue,
    )
    .unwrap();
    assert!(ew.margins.tail_n.width() > en.margins.tail_n.width());
    assert!(ew.accel.contains(en.accel.midpoint()));
    let mut bad = enclosure::parameter_intervals(&nominal, &wide);
    bad.mass_kg = Interval::new(-0.1, 0.4).unwrap();
    assert!(enclosure::enclose(&bad, Coordinates::Pitch, &b, Form::Natural).is_err());
}
