//! The true model on boxes: sound enclosures of the acceleration and of every Table II
//! margin over a box of states, in pitch (q_A, q̇_A) or leg-angle (φ, φ̇) coordinates. The
//! foundation of the proof on the true dynamics (`docs/proof.md`).
//!
//! Three forms, all sound ([`Form`]):
//! - **natural**: the generic model (`crate::model`) evaluated on [`Interval`]s;
//! - **mean-value**: f(c) + ∇f(X)·(X − c), with c the box's centre, f(c) an interval
//!   evaluation at the point c and ∇f(X) from [`Dual`]`<Interval, 2>` over the box, then
//!   intersected with the natural form (the dual's value part *is* the natural form). Its
//!   overestimate shrinks like the box's squared width where the natural form's shrinks
//!   only like its width, so it is the tighter one on small boxes;
//! - **second-order**: f(c) + ∇f(c)·Δ + ½ Δᵀ ∇²f(X) Δ, Δ = X − c (Taylor with the Lagrange
//!   remainder), the Hessian from [`Dual2`]`<Interval, 2>` over the box, intersected with
//!   the other two (which the same evaluation yields). Overestimate ~ width³: the tightest
//!   on boxes of 10⁻³–10⁻² rad, at about five times the mean-value cost.
//!
//! A box that leaves the kinematic range is refused with
//! [`EnclosureError::OutsideKinematicRange`]: the model's own range checks look at one point
//! of the box (`Scalar::re`, the midpoint), so the check on the whole box is made here, on the
//! interval of cos φ (= κ cos q_A in pitch), which must lie strictly inside (−1, 1). The
//! margins are the one margin formula, `model::Margins::from_forces`, evaluated on the
//! box's scalars ([`pitch_outputs`], [`leg_outputs`]). An enclosure may be unbounded (a box where
//! a derivative blows up): that is an answer, not an error. Nothing here allocates or panics.

// `!(a <= b)` is deliberate throughout: it is true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use core::f64::consts::FRAC_PI_2;

use crate::coords::Coordinates;
use crate::dual::{Dual, Dual2};
use crate::interval::Interval;
use crate::model::{
    self, Airframe, AirframeOf, Constraint, Margins, ModelError, Parameter, ParameterBox,
    WithParameter,
};

/// An airframe whose parameters are intervals: every value in each interval at once.
impl Parameter for Interval {
    /// Each field's range rule is an interval of values (the tail's is checked on the
    /// enclosure of l_t − l_h − l_f), so both ends of every field decide it.
    fn validate_airframe(af: &AirframeOf<Interval>) -> Result<(), ModelError> {
        af.map_fields(|_, p| p.lo()).validate()?;
        af.map_fields(|_, p| p.hi()).validate()?;
        if !((af.hip_to_tail_m() - af.leg_length_m).lo() > 0.0) {
            return Err(ModelError::InvalidParameter("tail_length_m"));
        }
        Ok(())
    }
}

impl WithParameter<Interval> for Interval {}

/// The airframe of intervals of a parameter box around `nominal`: the box's interval for each
/// uncertain field, the point value of `nominal` for every other one. A malformed interval
/// (lo > hi, NaN) becomes `ENTIRE`, which [`Parameter::validate_airframe`] refuses.
pub fn parameter_intervals(nominal: &Airframe, parameters: &ParameterBox) -> AirframeOf<Interval> {
    nominal.map_fields(|i, _| {
        parameters
            .interval(nominal, i)
            .and_then(|(lo, hi)| Interval::new(lo, hi))
            .unwrap_or(Interval::ENTIRE)
    })
}

/// A box of states in certificate coordinates y = (angle, rate): (q_A, q̇_A) in the pitch,
/// (φ, φ̇) in the leg angle; rad and rad/s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateBox {
    /// q_A or φ (rad).
    pub angle: Interval,
    /// q̇_A or φ̇ (rad/s).
    pub rate: Interval,
}

/// Which enclosure to form.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Form {
    /// The model evaluated on intervals.
    Natural,
    /// Centre value plus interval Jacobian times the box offset, intersected with the
    /// natural form.
    MeanValue,
    /// Centre value and gradient plus half the interval Hessian on the box offset,
    /// intersected with the mean-value and the natural form.
    SecondOrder,
}

/// Why a box cannot be enclosed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EnclosureError {
    /// A side of the box is unbounded.
    UnboundedBox,
    /// The box leaves the kinematic range: the enclosure of cos φ (κ cos q_A in pitch) is
    /// not strictly inside (−1, 1), or in leg coordinates φ is not inside (0, π).
    OutsideKinematicRange {
        /// The enclosure of cos φ over the box.
        cos_leg: Interval,
    },
    /// The airframe is invalid, or the model refused the box.
    Model(ModelError),
}

impl core::fmt::Display for EnclosureError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            EnclosureError::UnboundedBox => f.write_str("the box is unbounded"),
            EnclosureError::OutsideKinematicRange { cos_leg } => write!(
                f,
                "the box leaves the kinematic range: cos φ ∈ [{}, {}] is not inside (-1, 1)",
                cos_leg.lo(),
                cos_leg.hi()
            ),
            EnclosureError::Model(e) => write!(f, "the model refused the box: {e}"),
        }
    }
}

impl From<ModelError> for EnclosureError {
    fn from(e: ModelError) -> Self {
        EnclosureError::Model(e)
    }
}

/// What the model gives at a state: the acceleration of the box's angle coordinate, the pitch
/// rate and the Table II margins of [`Margins::from_forces`] (≥ 0 is safe), over any scalar:
/// values on f64, enclosures on [`Interval`], derivatives on [`Dual`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outputs<S> {
    /// q̈_A (pitch coordinates) or φ̈ (leg coordinates), rad/s².
    pub accel: S,
    /// q̇_A (rad/s): the nose constraint counts only while q̇_A ≤ 0.
    pub pitch_rate: S,
    /// The Table II margins, from the one margin formula.
    pub margins: Margins<S>,
}

impl<S: Copy> Outputs<S> {
    /// The fields in declaration order (the margins in theirs).
    pub fn to_array(self) -> [S; 8] {
        let [nose, tail, adhesion, sliding, max_force, normal] = self.margins.to_array();
        [
            self.accel,
            self.pitch_rate,
            nose,
            tail,
            adhesion,
            sliding,
            max_force,
            normal,
        ]
    }

    /// Field by field, `f(self.x, other.x)`.
    pub fn zip_with<T: Copy, U>(
        self,
        other: Outputs<T>,
        mut f: impl FnMut(S, T) -> U,
    ) -> Outputs<U> {
        Outputs {
            accel: f(self.accel, other.accel),
            pitch_rate: f(self.pitch_rate, other.pitch_rate),
            margins: self.margins.zip_with(other.margins, f),
        }
    }

    /// The margin of one constraint.
    pub fn margin(&self, c: Constraint) -> S {
        self.margins.get(c)
    }
}

/// The outputs at the pitch state (q_A, q̇_A): q̈_A and the forces from
/// `model::contact_forces`, the margins from [`Margins::from_forces`].
pub fn pitch_outputs<P: Parameter, S: WithParameter<P>>(
    af: &AirframeOf<P>,
    q_a: S,
    q_a_dot: S,
) -> Result<Outputs<S>, ModelError> {
    outputs_at_pitch(af, q_a, q_a_dot, None)
}

/// The outputs at the leg-angle state (φ, φ̇): φ̈ from `model::leg_rate_coefficients`, the
/// margins at the pitch state q_A = acos(cos φ / κ), q̇_A = φ̇ sin φ / (κ sin q_A) (the
/// inverse of `coords::StateMap::LegAngle`).
pub fn leg_outputs<P: Parameter, S: WithParameter<P>>(
    af: &AirframeOf<P>,
    phi: S,
    phi_dot: S,
) -> Result<Outputs<S>, ModelError> {
    let r = model::leg_rate_coefficients(af, phi)?;
    let accel = r.a + r.b * phi_dot + r.c * phi_dot.square();
    let kappa = af.leg_ratio();
    let q_a = (phi.cos() / kappa).acos();
    let q_a_dot = phi.sin() / (q_a.sin() * kappa) * phi_dot;
    outputs_at_pitch(af, q_a, q_a_dot, Some(accel))
}

/// The outputs at (q_A, q̇_A), with `accel` as the acceleration field (q̈_A when `None`).
fn outputs_at_pitch<P: Parameter, S: WithParameter<P>>(
    af: &AirframeOf<P>,
    q_a: S,
    q_a_dot: S,
    accel: Option<S>,
) -> Result<Outputs<S>, ModelError> {
    let f = model::contact_forces(af, q_a, q_a_dot)?;
    Ok(Outputs {
        accel: accel.unwrap_or(f.q_a_ddot),
        pitch_rate: q_a_dot,
        margins: Margins::from_forces(af, q_a, &f),
    })
}

/// The outputs in `coordinates` at (angle, rate).
fn outputs_in<P: Parameter, S: WithParameter<P>>(
    af: &AirframeOf<P>,
    coordinates: Coordinates,
    angle: S,
    rate: S,
) -> Result<Outputs<S>, ModelError> {
    match coordinates {
        Coordinates::Pitch => pitch_outputs(af, angle, rate),
        Coordinates::LegAngle => leg_outputs(af, angle, rate),
    }
}

/// Checks that the box is bounded and strictly inside the kinematic range; returns the
/// enclosure of cos φ over it.
pub fn check_box<P: Parameter>(
    af: &AirframeOf<P>,
    coordinates: Coordinates,
    b: &StateBox,
) -> Result<Interval, EnclosureError>
where
    Interval: WithParameter<P>,
{
    if !b.angle.is_bounded() || !b.rate.is_bounded() {
        return Err(EnclosureError::UnboundedBox);
    }
    let cos_leg = match coordinates {
        Coordinates::Pitch => b.angle.cos() * af.leg_ratio(),
        Coordinates::LegAngle => b.angle.cos(),
    };
    let on_branch = match coordinates {
        Coordinates::Pitch => true,
        // The modelled branch, φ ∈ (0, π); `PI` is below π.
        Coordinates::LegAngle => b.angle.lo() > 0.0 && b.angle.hi() < core::f64::consts::PI,
    };
    if !(on_branch && cos_leg.lo() > -1.0 && cos_leg.hi() < 1.0) {
        return Err(EnclosureError::OutsideKinematicRange { cos_leg });
    }
    Ok(cos_leg)
}

/// Encloses the acceleration and every margin of the true model over the box `b` of states
/// in `coordinates`, for the airframe `af`.
///
/// Every state of the box has its outputs inside the result. The nose margin also covers
/// the gap between π/2 and the double `FRAC_PI_2` the f64 model subtracts, so it encloses
/// both the exact margin and the f64 model's.
pub fn enclose<P: Parameter>(
    af: &AirframeOf<P>,
    coordinates: Coordinates,
    b: &StateBox,
    form: Form,
) -> Result<Outputs<Interval>, EnclosureError>
where
    Interval: WithParameter<P>,
    Dual<Interval, 2>: WithParameter<P>,
    Dual2<Interval, 2>: WithParameter<P>,
{
    P::validate_airframe(af)?;
    check_box(af, coordinates, b)?;
    let out = match form {
        Form::Natural => outputs_in(af, coordinates, b.angle, b.rate)?,
        Form::MeanValue => {
            let centre = [b.angle.midpoint(), b.rate.midpoint()];
            let at_centre = outputs_in(
                af,
                coordinates,
                Interval::point(centre[0]),
                Interval::point(centre[1]),
            )?;
            let [angle, rate] = Dual::<Interval, 2>::variables([b.angle, b.rate]);
            let over = outputs_in(af, coordinates, angle, rate)?;
            let offset = [b.angle - centre[0], b.rate - centre[1]];
            at_centre.zip_with(over, |c, d| {
                mean_value(c, d.grad, offset).intersect(d.value)
            })
        }
        Form::SecondOrder => {
            let centre = [b.angle.midpoint(), b.rate.midpoint()];
            let [ca, cr] = Dual::<Interval, 2>::variables([
                Interval::point(centre[0]),
                Interval::point(centre[1]),
            ]);
            let at_centre = outputs_in(af, coordinates, ca, cr)?;
            let [angle, rate] = Dual2::<Interval, 2>::variables2([b.angle, b.rate]);
            let over = outputs_in(af, coordinates, angle, rate)?;
            let d = [b.angle - centre[0], b.rate - centre[1]];
            let (d00, d01, d11) = (d[0].square(), d[0] * d[1], d[1].square());
            at_centre.zip_with(over, |c, x| {
                let natural = x.value.value;
                let first = mean_value(c.value, x.value.grad, d);
                let h = x.hessian();
                // ∂²f/∂a∂r twice, once per order of differentiation: the same number.
                let cross = h[0][1].intersect(h[1][0]);
                let quadratic = (h[0][0] * d00 + h[1][1] * d11) * 0.5 + cross * d01;
                let second = mean_value(c.value, c.grad, d) + quadratic;
                second.intersect(first).intersect(natural)
            })
        }
    };
    Ok(Outputs {
        margins: Margins {
            nose_rad: with_half_pi_gap(out.margins.nose_rad),
            ..out.margins
        },
        ..out
    })
}

/// f(c) + g · Δ: the first-order form from an enclosure of f(c), a gradient enclosure `g`
/// and the box offset Δ = X − c.
fn mean_value(at_centre: Interval, g: [Interval; 2], offset: [Interval; 2]) -> Interval {
    at_centre + (g[0] * offset[0] + g[1] * offset[1])
}

/// q − π/2 from an enclosure of q − `FRAC_PI_2`: `FRAC_PI_2` < π/2 < next_up(`FRAC_PI_2`), so
/// the exact margin is lower by less than that one-ulp gap; the upper end stays (the result
/// also encloses the f64 model's q − `FRAC_PI_2`).
fn with_half_pi_gap(nose: Interval) -> Interval {
    // Exact (Sterbenz): the two doubles are adjacent.
    let gap = FRAC_PI_2.next_up() - FRAC_PI_2;
    Interval::new(-gap, 0.0).map_or(Interval::ENTIRE, |g| nose + g)
}
