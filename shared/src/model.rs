//! The post-touchdown perching model (paper Section III, Tables I and II).
//!
//! One degree of freedom: the foot is pinned at the wall, the massless leg of length `l_f` is
//! joined to the airframe at the hip through a linear spring and damper, and the tail slides on
//! the wall without friction. The tail constraint makes the hip angle a function of the pitch,
//! so the state is `(q_A, q̇_A)` in rad and rad/s. Everything is generic over [`Scalar`] so the
//! same equations run on f64 and on Taylor jets. See `docs/model.md` for the derivation.
//!
//! Never allocates, never panics: invalid states come back as `None` or typed errors. The
//! airframe's parameters, their user units and the one field table ([`AIRFRAME_FIELDS`]) live
//! in the leaf `model/airframe.rs`, re-exported here; their range check is
//! [`Airframe::validate`] below.

use core::ops::{Add, Div, Mul, Sub};

use serde::{Deserialize, Serialize};

use crate::Scalar;

/// The scalar of an airframe's parameters: f64 for an exact airframe, an interval for a box
/// of uncertain parameters (`uncertain`), where the model's value is an enclosure over every
/// parameter value of the box.
pub trait Parameter: Scalar {
    /// Checks that every airframe with parameters in `af` is finite and physical.
    fn validate_airframe(af: &AirframeOf<Self>) -> Result<(), ModelError>;
}

impl Parameter for f64 {
    fn validate_airframe(af: &Airframe) -> Result<(), ModelError> {
        af.validate()
    }
}

/// A state scalar that combines with parameters of type `P`. Every [`Scalar`] does with f64
/// (the exact airframe: the same operations as always, so the f64 model is bit-identical);
/// intervals and duals over intervals do with intervals.
pub trait WithParameter<P>:
    Scalar
    + Add<P, Output = Self>
    + Sub<P, Output = Self>
    + Mul<P, Output = Self>
    + Div<P, Output = Self>
{
}

impl<S: Scalar> WithParameter<f64> for S {}

mod airframe;
pub mod uncertain;
pub use airframe::{
    AIRFRAME_FIELD_COUNT, AIRFRAME_FIELDS, Airframe, AirframeField, AirframeOf, FieldRole,
    PhysicalRange, RAD_PER_DEG, UserUnit,
};
pub use uncertain::{ParameterBox, UncertainParameter};

/// Why a state cannot be evaluated by the model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum ModelError {
    /// The tail cannot touch the wall at this pitch: the leg would have to be longer than
    /// `l_f` (beyond the straight-leg limit) or the airframe would be inside the wall.
    OutsideKinematicRange,
    /// A parameter is non-finite or non-physical (the message names it).
    InvalidParameter(&'static str),
    /// No perched equilibrium exists inside the kinematic range.
    NoEquilibrium,
}

impl core::fmt::Display for ModelError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ModelError::OutsideKinematicRange => {
                f.write_str("the state is outside the kinematic range (tail cannot touch the wall)")
            }
            ModelError::InvalidParameter(name) => write!(f, "invalid airframe parameter: {name}"),
            ModelError::NoEquilibrium => {
                f.write_str("no perched equilibrium inside the kinematic range")
            }
        }
    }
}

impl Airframe {
    /// Checks that every parameter is finite and physical ([`AIRFRAME_FIELDS`]' range
    /// rules, in [`PhysicalRange::CHECK_ORDER`]); names the first that is not by its user key.
    pub fn validate(&self) -> Result<(), ModelError> {
        for range in PhysicalRange::CHECK_ORDER {
            for field in AIRFRAME_FIELDS.iter().filter(|f| f.range == range) {
                if !range.holds(field.get(self), self) {
                    return Err(ModelError::InvalidParameter(field.key));
                }
            }
        }
        Ok(())
    }

    /// The straight-leg limit (rad): the largest pitch at which the tail still reaches the
    /// wall, where the leg is perpendicular to the wall. `cos q = −l_f / (l_t − l_h)`;
    /// 104.48° for Table I.
    pub fn kinematic_limit_rad(&self) -> f64 {
        libm::acos(-self.leg_length_m / self.hip_to_tail_m())
    }
}

/// Geometry of the airframe–leg–wall chain at one pitch angle, with the derivatives the
/// equation of motion needs. Lengths in m, angles in rad, derivatives with respect to q_A.
#[derive(Debug, Clone, Copy)]
pub struct Kinematics<S> {
    /// Leg angle φ = q_A − q_H of x̂_F from x̂_W.
    pub leg_angle: S,
    /// cos φ.
    pub cos_leg: S,
    /// sin φ (positive: the foot is above the hip).
    pub sin_leg: S,
    /// dφ/dq_A.
    pub leg_angle_d1: S,
    /// d²φ/dq_A².
    pub leg_angle_d2: S,
    /// Hip angle q_H = q_A − φ.
    pub hip_angle: S,
    /// dq_H/dq_A.
    pub hip_angle_d1: S,
    /// Centre-of-mass position relative to the foot, (x toward the wall, y up).
    pub com: [S; 2],
    /// J = d(COM)/dq_A.
    pub com_d1: [S; 2],
    /// J′ = d²(COM)/dq_A².
    pub com_d2: [S; 2],
}

/// The tail constraint solved for the leg: returns the kinematics at pitch `q_a` (rad), or
/// `OutsideKinematicRange` where the tail cannot touch the wall.
///
/// Wall at x = 0, foot at the origin. Hip = −l_f x̂_F; COM = hip + l_h x̂_A (eq. 1);
/// tail = COM − l_t x̂_A. The tail on the wall, tail_x = 0, gives
/// `cos φ = −(l_t − l_h) cos q_A / l_f`, on the branch φ ∈ (0, π) (foot above the hip).
pub fn kinematics<P: Parameter, S: WithParameter<P>>(
    af: &AirframeOf<P>,
    q_a: S,
) -> Result<Kinematics<S>, ModelError> {
    let l_f = af.leg_length_m;
    let l_h = af.hip_offset_m;
    let kappa = af.leg_ratio();
    let (sin_q, cos_q) = (q_a.sin(), q_a.cos());
    let c = cos_q * kappa;
    let c_re = c.re();
    if !(c_re.is_finite() && c_re.abs() < 1.0) {
        return Err(ModelError::OutsideKinematicRange);
    }
    let s = (-(c * c) + 1.0).sqrt();
    let c_d1 = sin_q * (-kappa);
    let c_d2 = -c;
    let phi = c.acos();
    let phi_d1 = -(c_d1 / s);
    let phi_d2 = -((c_d2 * s * s + c * c_d1 * c_d1) / (s * s * s));
    let com = [-(c * l_f) + cos_q * l_h, -(s * l_f) + sin_q * l_h];
    let com_d1 = [
        s * phi_d1 * l_f - sin_q * l_h,
        -(c * phi_d1 * l_f) + cos_q * l_h,
    ];
    let com_d2 = [
        (c * phi_d1 * phi_d1 + s * phi_d2) * l_f - cos_q * l_h,
        (s * phi_d1 * phi_d1 - c * phi_d2) * l_f - sin_q * l_h,
    ];
    Ok(Kinematics {
        leg_angle: phi,
        cos_leg: c,
        sin_leg: s,
        leg_angle_d1: phi_d1,
        leg_angle_d2: phi_d2,
        hip_angle: q_a - phi,
        hip_angle_d1: -phi_d1 + 1.0,
        com,
        com_d1,
        com_d2,
    })
}

/// The equation of motion written as `q̈_A = a(q) + b(q) q̇ + c(q) q̇²`: exactly quadratic in
/// the rate, which is what the Taylor expansion exploits.
#[derive(Debug, Clone, Copy)]
pub struct RateCoefficients<S> {
    /// a(q) = −U′(q)/M(q): spring and gravity.
    pub a: S,
    /// b(q) = −b_h q_H′² / M(q): the hip damper.
    pub b: S,
    /// c(q) = −m (J·J′) / M(q): the velocity-squared (Coriolis-like) term.
    pub c: S,
    /// Generalised mass M(q) = m |J|² + I.
    pub mass: S,
}

/// The coefficients of q̈ in powers of q̇ at pitch `q_a`, from Lagrange's equation with the
/// single coordinate q_A (the tail slider and the pinned foot do no work).
pub fn rate_coefficients<P: Parameter, S: WithParameter<P>>(
    af: &AirframeOf<P>,
    q_a: S,
) -> Result<RateCoefficients<S>, ModelError> {
    let k = kinematics(af, q_a)?;
    let m = af.mass_kg;
    let jj = k.com_d1[0] * k.com_d1[0] + k.com_d1[1] * k.com_d1[1];
    let jjp = k.com_d1[0] * k.com_d2[0] + k.com_d1[1] * k.com_d2[1];
    let mass = jj * m + af.inertia_kgm2;
    let potential_d1 = k.com_d1[1] * (m * af.gravity_mps2)
        + (k.hip_angle - af.hip_rest_rad) * k.hip_angle_d1 * af.stiffness_nm_per_rad;
    Ok(RateCoefficients {
        a: -(potential_d1 / mass),
        b: -(k.hip_angle_d1 * k.hip_angle_d1 * af.damping_nms_per_rad / mass),
        c: -(jjp * m / mass),
        mass,
    })
}

/// The equation of motion in the leg angle φ (see [`crate::coords`]):
/// `φ̈ = a_φ(φ) + b_φ(φ) φ̇ + c_φ(φ) φ̇²`, analytic through the straight leg φ = 0 where the
/// pitch form is singular.
///
/// With q = Q(φ) = acos(cos φ / κ), Q′ = sin φ / (κ sin q) and
/// Q″ = cos φ / (κ sin q) − Q′² cos q / sin q, the pitch form q̈ = a + b q̇ + c q̇² and
/// q̇ = Q′ φ̇, q̈ = Q′ φ̈ + Q″ φ̇² give a_φ = a/Q′, b_φ = b, c_φ = c Q′ − Q″/Q′, and the
/// generalised mass M_φ = M Q′². Evaluated here through the pitch form, so defined for
/// φ ∈ (0, π) (the modelled branch); the jets of the host expand it exactly about the
/// equilibrium, where nothing is singular.
pub fn leg_rate_coefficients<P: Parameter, S: WithParameter<P>>(
    af: &AirframeOf<P>,
    phi: S,
) -> Result<RateCoefficients<S>, ModelError> {
    let kappa = af.leg_ratio();
    let (sin_p, cos_p) = (phi.sin(), phi.cos());
    // NaN-safe: a NaN angle is refused too.
    if sin_p.re().is_nan() || sin_p.re() <= 0.0 {
        return Err(ModelError::OutsideKinematicRange);
    }
    let q = (cos_p / kappa).acos();
    let (sin_q, cos_q) = (q.sin(), q.cos());
    let dq = sin_p / (sin_q * kappa);
    let ddq = cos_p / (sin_q * kappa) - dq * dq * cos_q / sin_q;
    let r = rate_coefficients(af, q)?;
    Ok(RateCoefficients {
        a: r.a / dq,
        b: r.b,
        c: r.c * dq - ddq / dq,
        mass: r.mass * dq * dq,
    })
}

/// The vector field in leg coordinates, y = (φ, φ̇) ↦ (φ̇, φ̈).
pub fn leg_vector_field(af: &Airframe, y: &[f64; 2]) -> Result<[f64; 2], ModelError> {
    let r = leg_rate_coefficients(af, y[0])?;
    Ok([y[1], r.a + r.b * y[1] + r.c * y[1] * y[1]])
}

/// Pitch acceleration q̈_A (rad/s²) at the state `(q_a, q_a_dot)`.
pub fn pitch_acceleration<P: Parameter, S: WithParameter<P>>(
    af: &AirframeOf<P>,
    q_a: S,
    q_a_dot: S,
) -> Result<S, ModelError> {
    let r = rate_coefficients(af, q_a)?;
    Ok(r.a + r.b * q_a_dot + r.c * q_a_dot * q_a_dot)
}

/// Accelerations and contact forces at one state (eqs. 2–4).
#[derive(Debug, Clone, Copy)]
pub struct ContactForces<S> {
    /// q̈_A (rad/s²).
    pub q_a_ddot: S,
    /// f_n: foot force on the airplane along −x̂_W (N). Positive pushes the airplane away from
    /// the wall (the spines are pressed in); negative is adhesion (the spines are pulled).
    pub normal_n: S,
    /// f_s: foot force on the airplane along +ŷ_W (N). Positive holds the airplane up.
    pub shear_n: S,
    /// f_n_tail: tail force on the airplane along −x̂_W (N); the wall can only push.
    pub tail_n: S,
    /// Hip torque on the airplane about ẑ_W (N m): −(k_h (q_H − q_h0) + b_h q̇_H).
    pub hip_torque_nm: S,
}

/// Solves eqs. 2 and 4 for the contact forces given the state; q̈_A from Lagrange.
///
/// Eq. 2 (dotted with ŷ_W): f_s − m g = m a_y. Eq. 4: l_f (x̂_F × f) · ẑ = τ_h, i.e.
/// l_f (cos φ f_s + sin φ f_n) = τ_h. Eq. 2 (dotted with x̂_W): −f_n − f_n_tail = m a_x.
pub fn contact_forces<P: Parameter, S: WithParameter<P>>(
    af: &AirframeOf<P>,
    q_a: S,
    q_a_dot: S,
) -> Result<ContactForces<S>, ModelError> {
    let k = kinematics(af, q_a)?;
    let r = rate_coefficients(af, q_a)?;
    let m = af.mass_kg;
    let q_a_ddot = r.a + r.b * q_a_dot + r.c * q_a_dot * q_a_dot;
    let v2 = q_a_dot * q_a_dot;
    let accel = [
        k.com_d1[0] * q_a_ddot + k.com_d2[0] * v2,
        k.com_d1[1] * q_a_ddot + k.com_d2[1] * v2,
    ];
    let hip_rate = k.hip_angle_d1 * q_a_dot;
    let hip_torque_nm = -((k.hip_angle - af.hip_rest_rad) * af.stiffness_nm_per_rad
        + hip_rate * af.damping_nms_per_rad);
    let shear_n = (accel[1] + af.gravity_mps2) * m;
    let normal_n = (hip_torque_nm / af.leg_length_m - k.cos_leg * shear_n) / k.sin_leg;
    let tail_n = -normal_n - accel[0] * m;
    Ok(ContactForces {
        q_a_ddot,
        normal_n,
        shear_n,
        tail_n,
        hip_torque_nm,
    })
}

/// The constraints of Table II, also what a funnel barrier stands for
/// (`crate::funnel::Constraint` is this type).
///
/// Two names each, both stable: [`Constraint::label`] in the truth's files (`labels.csv`,
/// `truth.json`, plots) and [`Constraint::artifact_name`] in the funnel artifact, which is
/// also its serde name (`funnel.json`; postcard stores the variant index, so the order of the
/// variants is part of the artifact format too).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Constraint {
    /// Nose hitting: q_A ≥ 90° while q̇_A ≤ 0 (the nose/hip must not touch the wall).
    #[serde(rename = "NoseHitting")]
    Nose,
    /// Tail rebound / tail force: f_n_tail ≥ 0 (the tail must stay on the wall).
    #[serde(rename = "TailForce")]
    Tail,
    /// Spine adhesion: −f_n ≤ α f_s.
    #[serde(rename = "SpineAdhesion")]
    Adhesion,
    /// Upward sliding: −f_s ≤ μ f_n.
    #[serde(rename = "UpwardSliding")]
    Sliding,
    /// Maximum force: √((f_n/c)² + f_s²) ≤ f_max.
    #[serde(rename = "MaxForce")]
    MaxForce,
}

impl Constraint {
    /// Every constraint, in a fixed order.
    pub const ALL: [Constraint; 5] = [
        Constraint::Nose,
        Constraint::Tail,
        Constraint::Adhesion,
        Constraint::Sliding,
        Constraint::MaxForce,
    ];

    /// The label used in files (`labels.csv`, JSON).
    pub const fn label(self) -> &'static str {
        match self {
            Constraint::Nose => "nose",
            Constraint::Tail => "tail",
            Constraint::Adhesion => "adhesion",
            Constraint::Sliding => "sliding",
            Constraint::MaxForce => "max_force",
        }
    }

    /// The name in the funnel artifact (its serde name, `funnel.json`).
    pub const fn artifact_name(self) -> &'static str {
        match self {
            Constraint::Nose => "NoseHitting",
            Constraint::Tail => "TailForce",
            Constraint::Adhesion => "SpineAdhesion",
            Constraint::Sliding => "UpwardSliding",
            Constraint::MaxForce => "MaxForce",
        }
    }
}

/// Signed margins of the constraints of Table II at one state: ≥ 0 is safe, over any scalar:
/// values on f64 (the truth, the sampled validation), enclosures on intervals (the proof, the
/// basin's validated integration), derivatives on duals.
///
/// The spine safe zone of Fig. 3 is read as the cone {μ f_n + f_s ≥ 0} ∩ {f_n + α f_s ≥ 0}
/// in force space: the first quadrant (pressed in and held up) plus the friction wedge
/// (pressed in, pushed up, within μ) plus the adhesion wedge (pulled out, held up, within α).
/// In each wedge the other half-plane is implied (for μ α < 1), which is why Table II lists
/// each constraint as "active" only in its own quadrant. Pulled out with no upward shear
/// violates both and counts as adhesion.
///
/// [`Margins::from_forces`] is the one place the formulas are written; everything that reads
/// a margin (truth, validation, proof, basin) goes through it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Margins<S = f64> {
    /// q_A − 90° (rad). Only a failure while q̇_A ≤ 0.
    pub nose_rad: S,
    /// f_n_tail (N).
    pub tail_n: S,
    /// f_n + α f_s (N).
    pub adhesion_n: S,
    /// μ f_n + f_s (N).
    pub sliding_n: S,
    /// f_max − √((f_n/c)² + f_s²) (N).
    pub max_force_n: S,
    /// f_n (N): below 0 the spines are pulled out of the wall (decides adhesion against
    /// sliding when the state is outside the spine cone).
    pub normal_n: S,
}

impl<S: Scalar> Margins<S> {
    /// Evaluates every margin at the pitch state `(q_a, q_a_dot)` in rad and rad/s.
    pub fn at<P: Parameter>(af: &AirframeOf<P>, q_a: S, q_a_dot: S) -> Result<Self, ModelError>
    where
        S: WithParameter<P>,
    {
        let f = contact_forces(af, q_a, q_a_dot)?;
        Ok(Self::from_forces(af, q_a, &f))
    }

    /// The margins for already computed forces at pitch `q_a`: the formulas of Table II.
    ///
    /// Written so that the parameter is always the right operand (`S op P`), which is what
    /// [`WithParameter`] provides; on f64 each expression is the same IEEE operation as its
    /// textbook form (`a − x` and `−x + a` round the same exact sum).
    pub fn from_forces<P: Parameter>(af: &AirframeOf<P>, q_a: S, f: &ContactForces<S>) -> Self
    where
        S: WithParameter<P>,
    {
        let scaled_normal = f.normal_n / af.max_force_c;
        Margins {
            nose_rad: q_a - core::f64::consts::FRAC_PI_2,
            tail_n: f.tail_n,
            adhesion_n: f.normal_n + f.shear_n * af.adhesion_alpha,
            sliding_n: f.normal_n * af.friction_mu + f.shear_n,
            max_force_n: -(scaled_normal.square() + f.shear_n.square()).sqrt() + af.max_force_n,
            normal_n: f.normal_n,
        }
    }
}

impl<S: Copy> Margins<S> {
    /// The margin of one constraint.
    pub fn get(&self, c: Constraint) -> S {
        match c {
            Constraint::Nose => self.nose_rad,
            Constraint::Tail => self.tail_n,
            Constraint::Adhesion => self.adhesion_n,
            Constraint::Sliding => self.sliding_n,
            Constraint::MaxForce => self.max_force_n,
        }
    }

    /// Field by field, `f(self.x, other.x)`.
    pub fn zip_with<T, U>(self, other: Margins<T>, mut f: impl FnMut(S, T) -> U) -> Margins<U> {
        Margins {
            nose_rad: f(self.nose_rad, other.nose_rad),
            tail_n: f(self.tail_n, other.tail_n),
            adhesion_n: f(self.adhesion_n, other.adhesion_n),
            sliding_n: f(self.sliding_n, other.sliding_n),
            max_force_n: f(self.max_force_n, other.max_force_n),
            normal_n: f(self.normal_n, other.normal_n),
        }
    }

    /// The fields in declaration order.
    pub fn to_array(self) -> [S; 6] {
        [
            self.nose_rad,
            self.tail_n,
            self.adhesion_n,
            self.sliding_n,
            self.max_force_n,
            self.normal_n,
        ]
    }
}

impl Margins<f64> {
    /// f_n < 0: the spines are pulled out of the wall.
    pub fn spines_pulled(&self) -> bool {
        self.normal_n < 0.0
    }

    /// The first violated constraint at a state moving with rate `q_a_dot`, if any.
    ///
    /// Nose hitting counts only while q̇_A ≤ 0 (Table II's "active when"); a state outside the
    /// spine cone is adhesion when f_n < 0 and sliding otherwise.
    pub fn violated(&self, q_a_dot: f64) -> Option<Constraint> {
        if self.nose_rad < 0.0 && q_a_dot <= 0.0 {
            return Some(Constraint::Nose);
        }
        if self.tail_n < 0.0 {
            return Some(Constraint::Tail);
        }
        if self.adhesion_n < 0.0 || self.sliding_n < 0.0 {
            return Some(if self.spines_pulled() {
                Constraint::Adhesion
            } else {
                Constraint::Sliding
            });
        }
        if self.max_force_n < 0.0 {
            return Some(Constraint::MaxForce);
        }
        None
    }
}

/// The perched equilibrium and the linearisation about it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Equilibrium {
    /// Pitch at rest, q_A* (rad).
    pub q_a_rad: f64,
    /// Hip angle at rest, q_H* (rad).
    pub q_h_rad: f64,
    /// Jacobian of (q̇_A, q̈_A) with respect to (q_A, q̇_A) at rest, row-major.
    pub jacobian: [[f64; 2]; 2],
    /// Eigenvalues of the Jacobian as (real, imaginary) pairs (1/s).
    pub eigenvalues: [(f64, f64); 2],
}

impl Equilibrium {
    /// True when both eigenvalues have negative real part.
    pub fn is_exponentially_stable(&self) -> bool {
        self.eigenvalues.iter().all(|(re, _)| *re < 0.0)
    }
}

/// Number of samples of the kinematic range scanned for a sign change of q̈(q, 0).
const EQUILIBRIUM_SCAN_SAMPLES: usize = 400;
/// |q̈(q, 0)| (rad/s²) at which Newton stops: a few ulps of the terms that cancel in q̈.
const EQUILIBRIUM_TOLERANCE: f64 = 1e-13;
/// Step of the central difference for dq̈/dq at rest (rad). With q̈ smooth and O(1)-scaled,
/// the truncation error h² ~ 1e-10 balances the rounding error ε/h ~ 1e-11 relative.
const JACOBIAN_STEP_RAD: f64 = 1e-5;

/// The perched equilibrium: the stable root of q̈_A(q, 0) = 0 inside (90°, straight-leg
/// limit), found by a scan for a + → − sign change and safeguarded Newton iterations.
pub fn equilibrium(af: &Airframe) -> Result<Equilibrium, ModelError> {
    af.validate()?;
    let accel = |q: f64| rate_coefficients(af, q).map(|r| r.a);
    let lo_end = core::f64::consts::FRAC_PI_2;
    let hi_end = af.kinematic_limit_rad();
    let margin = 1e-9 * (hi_end - lo_end);
    let mut bracket = None;
    let mut prev_q = lo_end + margin;
    let mut prev_a = accel(prev_q)?;
    for i in 1..=EQUILIBRIUM_SCAN_SAMPLES {
        let q = lo_end
            + margin
            + (hi_end - lo_end - 2.0 * margin) * (i as f64) / (EQUILIBRIUM_SCAN_SAMPLES as f64);
        let a = accel(q)?;
        if prev_a > 0.0 && a <= 0.0 {
            bracket = Some((prev_q, q));
            break;
        }
        prev_q = q;
        prev_a = a;
    }
    let (mut lo, mut hi) = bracket.ok_or(ModelError::NoEquilibrium)?;
    let mut q = 0.5 * (lo + hi);
    for _ in 0..100 {
        let a = accel(q)?;
        if a.abs() < EQUILIBRIUM_TOLERANCE || (hi - lo) < 1e-15 {
            break;
        }
        if a > 0.0 {
            lo = q;
        } else {
            hi = q;
        }
        let slope = (accel(q + JACOBIAN_STEP_RAD)? - accel(q - JACOBIAN_STEP_RAD)?)
            / (2.0 * JACOBIAN_STEP_RAD);
        let newton = q - a / slope;
        q = if newton.is_finite() && newton > lo && newton < hi {
            newton
        } else {
            0.5 * (lo + hi)
        };
    }
    let r = rate_coefficients(af, q)?;
    let slope =
        (accel(q + JACOBIAN_STEP_RAD)? - accel(q - JACOBIAN_STEP_RAD)?) / (2.0 * JACOBIAN_STEP_RAD);
    let jacobian = [[0.0, 1.0], [slope, r.b]];
    Ok(Equilibrium {
        q_a_rad: q,
        q_h_rad: kinematics(af, q)?.hip_angle,
        jacobian,
        eigenvalues: eigenvalues_2x2(&jacobian),
    })
}

/// Eigenvalues of a real 2×2 matrix, as (real, imaginary) pairs, larger real part first.
pub fn eigenvalues_2x2(m: &[[f64; 2]; 2]) -> [(f64, f64); 2] {
    let half_trace = 0.5 * (m[0][0] + m[1][1]);
    let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
    let disc = half_trace * half_trace - det;
    if disc >= 0.0 {
        let r = libm::sqrt(disc);
        [(half_trace + r, 0.0), (half_trace - r, 0.0)]
    } else {
        let w = libm::sqrt(-disc);
        [(half_trace, w), (half_trace, -w)]
    }
}

/// The vector field f(x) = (q̇_A, q̈_A) of the state x = (q_A, q̇_A).
pub fn vector_field(af: &Airframe, x: &[f64; 2]) -> Result<[f64; 2], ModelError> {
    Ok([x[1], pitch_acceleration(af, x[0], x[1])?])
}

/// Total mechanical energy (J): ½ M(q) q̇² + m g y_COM + ½ k_h (q_H − q_h0)².
pub fn energy(af: &Airframe, q_a: f64, q_a_dot: f64) -> Result<f64, ModelError> {
    let k = kinematics(af, q_a)?;
    let r = rate_coefficients(af, q_a)?;
    let spring = k.hip_angle - af.hip_rest_rad;
    Ok(0.5 * r.mass * q_a_dot * q_a_dot
        + af.mass_kg * af.gravity_mps2 * k.com[1]
        + 0.5 * af.stiffness_nm_per_rad * spring * spring)
}

/// Power dissipated by the hip damper (W): b_h q̇_H².
pub fn damper_power(af: &Airframe, q_a: f64, q_a_dot: f64) -> Result<f64, ModelError> {
    let k = kinematics(af, q_a)?;
    let hip_rate = k.hip_angle_d1 * q_a_dot;
    Ok(af.damping_nms_per_rad * hip_rate * hip_rate)
}

#[cfg(test)]
mod tests {
    use super::*;

    const DEG: f64 = RAD_PER_DEG;

    /// Deterministic pseudo-random states spread over the kinematic range (an LCG keeps the
    /// test reproducible without a dependency).
    fn states(n: usize) -> impl Iterator<Item = (f64, f64)> {
        let mut seed: u64 = 0x9E37_79B9_7F4A_7C15;
        let mut next = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        (0..n).map(move |_| {
            (
                90.0 * DEG + next() * 14.0 * DEG,
                (next() - 0.5) * 400.0 * DEG,
            )
        })
    }

    fn cross(a: [f64; 2], b: [f64; 2]) -> f64 {
        a[0] * b[1] - a[1] * b[0]
    }

    #[test]
    fn straight_leg_limit_is_at_104_48_degrees() {
        // cos q = −l_f / (l_t − l_h) = −0.15 / 0.60: q = 104.4775°. Tolerance 1e-9°: exact
        // closed form, only rounding.
        let limit = Airframe::nominal().kinematic_limit_rad() / DEG;
        assert!((limit - 104.477_512_185_929_9).abs() < 1e-9, "{limit}");
        assert!(kinematics(&Airframe::nominal(), limit * DEG + 1e-9).is_err());
        assert!(kinematics(&Airframe::nominal(), limit * DEG - 1e-6).is_ok());
    }

    /// The Lagrange acceleration and the forces from eqs. 2 and 4 must satisfy the paper's
    /// eq. 3 (moments about the hip), which was not used to compute them, and the centre of
    /// mass acceleration must equal the paper's eq. 1. Tolerance 1e-9 (N m, m/s²): every
    /// term is O(0.01–10) and computed in a few dozen flops, so rounding alone is ~1e-14;
    /// 1e-9 still catches any sign or lever-arm error, which would be O(0.1).
    #[test]
    fn newton_euler_equations_hold_at_random_states() {
        let af = Airframe::nominal();
        let m = af.mass_kg;
        let g = af.gravity_mps2;
        for (q, qd) in states(2000) {
            let k = kinematics(&af, q).unwrap();
            let f = contact_forces(&af, q, qd).unwrap();
            let qdd = f.q_a_ddot;
            let x_a = [q.cos(), q.sin()];
            let y_a = [-q.sin(), q.cos()];
            let x_f = [k.cos_leg, k.sin_leg];
            let y_f = [-k.sin_leg, k.cos_leg];
            // Eq. 1 with q̇_H − q̇_A = −φ̇ and q̈_H − q̈_A = −φ̈.
            let phi_dot = k.leg_angle_d1 * qd;
            let phi_ddot = k.leg_angle_d2 * qd * qd + k.leg_angle_d1 * qdd;
            let l_f = af.leg_length_m;
            let l_h = af.hip_offset_m;
            let a_eq1 = [0, 1].map(|i| {
                l_f * phi_dot * phi_dot * x_f[i] + l_h * qdd * y_a[i]
                    - l_f * phi_ddot * y_f[i]
                    - l_h * qd * qd * x_a[i]
            });
            let a = [0, 1].map(|i| k.com_d1[i] * qdd + k.com_d2[i] * qd * qd);
            for i in 0..2 {
                assert!(
                    (a[i] - a_eq1[i]).abs() < 1e-9,
                    "eq. 1 at ({q}, {qd}): {a:?} vs {a_eq1:?}"
                );
            }
            // Eq. 2, both components, with f_h = −f_n x̂_W + f_s ŷ_W, tail −f_tail x̂_W.
            assert!((-f.normal_n - f.tail_n - m * a[0]).abs() < 1e-9);
            assert!((f.shear_n - m * g - m * a[1]).abs() < 1e-9);
            // Eq. 4: the moment of the foot force about the hip balances the hip torque.
            let foot = [-f.normal_n, f.shear_n];
            assert!((cross([l_f * x_f[0], l_f * x_f[1]], foot) - f.hip_torque_nm).abs() < 1e-9);
            // Eq. 3 about the hip: τ_h + r_COM × g + r_tail × f_tail = I_hip α + m r_COM × a_hip.
            let r_com = [l_h * x_a[0], l_h * x_a[1]];
            let r_tail = [0, 1].map(|i| (l_h - af.tail_length_m) * x_a[i]);
            let a_hip = [0, 1].map(|i| a[i] - (l_h * qdd * y_a[i] - l_h * qd * qd * x_a[i]));
            let lhs =
                f.hip_torque_nm + cross(r_com, [0.0, -m * g]) + cross(r_tail, [-f.tail_n, 0.0]);
            let rhs = (af.inertia_kgm2 + m * l_h * l_h) * qdd + m * cross(r_com, a_hip);
            assert!(
                (lhs - rhs).abs() < 1e-9,
                "eq. 3 at ({q}, {qd}): {lhs} vs {rhs}"
            );
        }
    }

    /// J and J′ against central differences of the COM position; tolerance 1e-6 relative
    /// (plus 1e-6 absolute): the step 1e-5 rad gives a truncation error ~1e-10 times the
    /// next derivative, which grows as 1/sin³φ towards the straight-leg limit (hence
    /// relative, and states kept 1° inside it).
    #[test]
    fn kinematic_derivatives_match_finite_differences() {
        let af = Airframe::nominal();
        let h = 1e-5;
        for (q, _) in states(500) {
            let q = q.min(af.kinematic_limit_rad() - DEG);
            let k = kinematics(&af, q).unwrap();
            let (kp, km) = (
                kinematics(&af, q + h).unwrap(),
                kinematics(&af, q - h).unwrap(),
            );
            for i in 0..2 {
                let fd1 = (kp.com[i] - km.com[i]) / (2.0 * h);
                assert!((k.com_d1[i] - fd1).abs() < 1e-6 * (1.0 + fd1.abs()));
                let fd = (kp.com_d1[i] - km.com_d1[i]) / (2.0 * h);
                assert!(
                    (k.com_d2[i] - fd).abs() < 1e-6 * (1.0 + fd.abs()),
                    "q {} i {i}: {} vs {fd}",
                    q / DEG,
                    k.com_d2[i]
                );
            }
            let tail_x = k.com[0] - af.tail_length_m * q.cos();
            assert!(tail_x.abs() < 1e-12, "tail off the wall: {tail_x}");
        }
    }

    #[test]
    fn nominal_equilibrium_is_stable_and_inside_the_range() {
        let af = Airframe::nominal();
        let eq = equilibrium(&af).unwrap();
        assert!(eq.q_a_rad > 90.0 * DEG && eq.q_a_rad < af.kinematic_limit_rad());
        assert!(pitch_acceleration(&af, eq.q_a_rad, 0.0).unwrap().abs() < 1e-12);
        // Every airframe of a mass sweep converges as tightly (this once stopped early).
        for mass in [0.1, 0.2, 0.3, 0.5, 0.8] {
            let light = Airframe {
                mass_kg: mass,
                ..af
            };
            let q = equilibrium(&light).unwrap().q_a_rad;
            assert!(
                pitch_acceleration(&light, q, 0.0).unwrap().abs() < 1e-12,
                "m = {mass}"
            );
        }
        assert!(eq.is_exponentially_stable());
        let m = Margins::at(&af, eq.q_a_rad, 0.0).unwrap();
        assert_eq!(
            m.violated(0.0),
            None,
            "the perched state itself must be safe: {m:?}"
        );
    }

    /// Several bad parameters at once: the rules are checked positive first, then
    /// non-negative, finite, the hip rest angle and the tail, so the same one is named.
    #[test]
    fn the_first_parameter_named_follows_the_rule_order() {
        let nominal = Airframe::nominal();
        for (bad, named) in [
            (
                Airframe {
                    damping_nms_per_rad: -1.0,
                    stiffness_nm_per_rad: -1.0,
                    ..nominal
                },
                "stiffness_nm_per_deg",
            ),
            (
                Airframe {
                    tail_length_m: f64::NAN,
                    hip_rest_rad: 4.0,
                    hip_offset_m: f64::INFINITY,
                    ..nominal
                },
                "hip_offset_m",
            ),
            (
                Airframe {
                    tail_length_m: f64::NAN,
                    hip_rest_rad: 4.0,
                    ..nominal
                },
                "hip_rest_deg",
            ),
        ] {
            assert_eq!(bad.validate(), Err(ModelError::InvalidParameter(named)));
        }
    }

    #[test]
    fn invalid_airframes_are_refused_by_name() {
        let mut af = Airframe::nominal();
        af.mass_kg = f64::NAN;
        assert_eq!(af.validate(), Err(ModelError::InvalidParameter("mass_kg")));
        let mut af = Airframe::nominal();
        af.tail_length_m = 0.1;
        assert_eq!(
            af.validate(),
            Err(ModelError::InvalidParameter("tail_length_m"))
        );
        assert!(equilibrium(&af).is_err());
    }
}
