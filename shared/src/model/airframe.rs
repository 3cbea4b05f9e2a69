//! The airframe: its thirteen physical parameters in SI ([`Airframe`], Table I's values as
//! [`Airframe::nominal`]) and the one table of them ([`AIRFRAME_FIELDS`]): each field's SI
//! name, the key a user types with its unit and the exact conversion, its physical range, its
//! role ([`FieldRole`]: dynamics, geometry or margin-only), and accessors. The struct, its
//! field numbering and the table are generated from one row per field. The host's airframe
//! keys, [`Airframe::validate`], the proof's coordinate choice, the synthesis's vertex fields
//! and the funnel artifact's airframe hash and header checks all read this table; none keeps
//! a list of its own.
//!
//! The struct is generic over the parameter's scalar ([`AirframeOf`]): [`Airframe`] is the
//! exact airframe (f64, what every file and user sees); an airframe of intervals is a box of
//! uncertain parameters (`model::uncertain`), on which the generic model gives enclosures
//! valid for every parameter value in the box.
//!
//! A leaf of the model: uses nothing of it. Never allocates, never panics.

use serde::{Deserialize, Serialize};

/// Radians per degree.
pub const RAD_PER_DEG: f64 = core::f64::consts::PI / 180.0;

/// Declares the airframe from its one table: each row is a field's doc, SI name, the key a
/// user types, the key's unit, the field's physical range and its role. From the rows come the
/// struct [`AirframeOf`], [`AirframeOf::map_fields`] (each field's index counted, never
/// written) and [`AIRFRAME_FIELDS`], so adding a field is adding one row.
macro_rules! airframe_table {
    ($(
        $(#[doc = $doc:literal])*
        $field:ident: $key:literal, $unit:ident, $range:ident, $role:ident;
    )*) => {
        /// Physical parameters of an airframe and its landing gear, all in SI units.
        ///
        /// Table I gives the hip damping and stiffness per degree and the hip rest angle in
        /// degrees; every conversion between those user units and SI is [`UserUnit`]'s,
        /// through [`AIRFRAME_FIELDS`], and nowhere else.
        #[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
        pub struct AirframeOf<P> {
            $(
                $(#[doc = $doc])*
                pub $field: P,
            )*
        }

        impl<P: Copy> AirframeOf<P> {
            /// The airframe with `f(index, value)` applied to every field, `index` the
            /// field's place in [`AIRFRAME_FIELDS`] (declaration order).
            pub fn map_fields<Q>(&self, mut f: impl FnMut(usize, P) -> Q) -> AirframeOf<Q> {
                // Struct expressions evaluate their fields in the order written: the table's.
                let mut index = 0..;
                let mut next = || index.next().unwrap_or(usize::MAX);
                AirframeOf {
                    $($field: f(next(), self.$field),)*
                }
            }
        }

        /// The number of airframe fields (rows of the table).
        pub const AIRFRAME_FIELD_COUNT: usize = [$(stringify!($field)),*].len();

        /// Every airframe parameter, in [`Airframe`] declaration order (Table I's): the one
        /// list the user keys, their unit conversions, their roles, [`Airframe::validate`]
        /// and the funnel artifact's airframe hash and header checks all read.
        pub const AIRFRAME_FIELDS: [AirframeField; AIRFRAME_FIELD_COUNT] = [$(
            AirframeField {
                si_name: stringify!($field),
                key: $key,
                unit: UserUnit::$unit,
                range: PhysicalRange::$range,
                role: FieldRole::$role,
                get: |af| af.$field,
                set: |af, v| af.$field = v,
            },
        )*];
    };
}

airframe_table! {
    /// Airplane mass m_A (kg).
    mass_kg: "mass_kg", Si, Positive, Dynamics;
    /// Moment of inertia about the centre of mass, I_Azz (kg m²).
    inertia_kgm2: "inertia_kgm2", Si, Positive, Dynamics;
    /// Hip damping b_h (N m s / rad).
    damping_nms_per_rad: "damping_nms_per_deg", PerDegree, NonNegative, Dynamics;
    /// Hip stiffness k_h (N m / rad).
    stiffness_nm_per_rad: "stiffness_nm_per_deg", PerDegree, Positive, Dynamics;
    /// Leg length l_f, hip to foot (m).
    leg_length_m: "leg_length_m", Si, Positive, Geometry;
    /// Signed hip-to-centre-of-mass offset l_h along x_A (m): COM = hip + l_h x̂_A (eq. 1).
    hip_offset_m: "hip_offset_m", Si, Finite, Geometry;
    /// Distance l_t from the centre of mass to the tail along −x̂_A (m).
    tail_length_m: "tail_length_m", Si, TailBehindHip, Geometry;
    /// Gravitational acceleration g (m/s²).
    gravity_mps2: "gravity_mps2", Si, Positive, Dynamics;
    /// Natural (unloaded) hip angle q_h0 (rad).
    hip_rest_rad: "hip_rest_deg", Degrees, HalfTurn, Dynamics;
    /// Spine adhesion limit α (dimensionless): −f_n ≤ α f_s.
    adhesion_alpha: "adhesion_alpha", Si, NonNegative, MarginOnly;
    /// Static friction coefficient μ: −f_s ≤ μ f_n.
    friction_mu: "friction_mu", Si, NonNegative, MarginOnly;
    /// Max-force ellipse axis ratio c: √((f_n/c)² + f_s²) ≤ f_max.
    max_force_c: "max_force_c", Si, Positive, MarginOnly;
    /// Max-force ellipse bound f_max (N).
    max_force_n: "max_force_n", Si, Positive, MarginOnly;
}

/// The exact airframe: every parameter one f64.
pub type Airframe = AirframeOf<f64>;

impl Airframe {
    /// Table I of the paper: the 400 g baseline airframe.
    pub const fn nominal() -> Self {
        Self {
            mass_kg: 0.4,
            inertia_kgm2: 0.0164,
            damping_nms_per_rad: UserUnit::PerDegree.to_si(0.0012),
            stiffness_nm_per_rad: UserUnit::PerDegree.to_si(0.0041),
            leg_length_m: 0.15,
            hip_offset_m: -0.03,
            tail_length_m: 0.57,
            gravity_mps2: 9.81,
            hip_rest_rad: UserUnit::Degrees.to_si(45.0),
            adhesion_alpha: 1.0,
            friction_mu: 0.3,
            max_force_c: 1.0,
            max_force_n: 100.0,
        }
    }
}

impl<P: crate::Scalar> AirframeOf<P> {
    /// Distance from the hip to the tail along −x̂_A (m): `l_t − l_h` (0.60 m for Table I).
    pub fn hip_to_tail_m(&self) -> P {
        self.tail_length_m - self.hip_offset_m
    }

    /// κ = −(l_t − l_h)/l_f in the tail constraint `cos φ = κ cos q_A` (−4 for Table I; below
    /// −1 for every valid airframe).
    pub fn leg_ratio(&self) -> P {
        -self.hip_to_tail_m() / self.leg_length_m
    }
}

impl<P: Copy> AirframeOf<P> {
    /// Field `index` of [`AIRFRAME_FIELDS`] (declaration order), `None` past the table.
    pub fn field_at(&self, index: usize) -> Option<P> {
        let mut out = None;
        self.map_fields(|i, v| {
            if i == index {
                out = Some(v);
            }
        });
        out
    }
}

/// The unit a user types an airframe key in, and its exact conversion to the SI field.
///
/// The conversions are written as the one division or multiplication by [`RAD_PER_DEG`] they
/// have always been, so an airframe built from user values is bit-identical to before (the
/// funnel artifact's [`airframe_hash`](crate::funnel::airframe_hash) depends on it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UserUnit {
    /// The key is in the field's SI unit.
    Si,
    /// The key is per degree (Table I's hip damping and stiffness), the field per radian.
    PerDegree,
    /// The key is in degrees (the hip rest angle), the field in radians.
    Degrees,
}

impl UserUnit {
    /// The SI value of a value in this unit.
    pub const fn to_si(self, user: f64) -> f64 {
        match self {
            UserUnit::Si => user,
            UserUnit::PerDegree => user / RAD_PER_DEG,
            UserUnit::Degrees => user * RAD_PER_DEG,
        }
    }

    /// The value in this unit of an SI value.
    pub const fn from_si(self, si: f64) -> f64 {
        match self {
            UserUnit::Si => si,
            UserUnit::PerDegree => si * RAD_PER_DEG,
            UserUnit::Degrees => si / RAD_PER_DEG,
        }
    }
}

/// The physical range an airframe field must lie in, checked by [`Airframe::validate`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PhysicalRange {
    /// Finite and strictly positive.
    Positive,
    /// Finite and not negative.
    NonNegative,
    /// Finite; either sign.
    Finite,
    /// Finite and less than half a turn in magnitude (|v| < π rad).
    HalfTurn,
    /// The tail length: finite, and the tail farther behind the hip than the leg is long,
    /// `l_t − l_h > l_f`, so the leg reaches the wall only for nose-up pitches.
    TailBehindHip,
}

impl PhysicalRange {
    /// The order [`Airframe::validate`] checks the rules in (each over the fields in
    /// declaration order), so the parameter it names first is always the same one.
    pub const CHECK_ORDER: [PhysicalRange; 5] = [
        PhysicalRange::Positive,
        PhysicalRange::NonNegative,
        PhysicalRange::Finite,
        PhysicalRange::HalfTurn,
        PhysicalRange::TailBehindHip,
    ];

    /// Whether `value` (SI) of a field of `af` satisfies this rule.
    pub fn holds(self, value: f64, af: &Airframe) -> bool {
        value.is_finite()
            && match self {
                PhysicalRange::Positive => value > 0.0,
                PhysicalRange::NonNegative => value >= 0.0,
                PhysicalRange::Finite => true,
                PhysicalRange::HalfTurn => value.abs() < core::f64::consts::PI,
                PhysicalRange::TailBehindHip => af.hip_to_tail_m() > af.leg_length_m,
            }
    }
}

/// What an airframe field enters. Each row of [`AIRFRAME_FIELDS`] says it once; the proof's
/// coordinate choice and the synthesis's vertex fields read it, and a test checks every row
/// against the model (perturbing the field changes exactly what its role says).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FieldRole {
    /// Enters the equations of motion (so also the contact forces and margins), not the
    /// kinematics.
    Dynamics,
    /// Enters the kinematics, κ = −(l_t − l_h)/l_f, and so the leg angle's coordinate map
    /// φ = acos(κ cos q_A), as well as the dynamics.
    Geometry,
    /// Enters only the Table II constraint margins, never the motion.
    MarginOnly,
}

/// One airframe parameter: its SI field, the key a user types with its unit, its range and
/// its role.
#[derive(Debug, Clone, Copy)]
pub struct AirframeField {
    /// The field's name in [`Airframe`] (SI), e.g. `damping_nms_per_rad`.
    pub si_name: &'static str,
    /// The user-facing key with the unit the user types, e.g. `damping_nms_per_deg`.
    pub key: &'static str,
    /// The unit of the key.
    pub unit: UserUnit,
    /// The physical range of the SI value.
    pub range: PhysicalRange,
    /// What the field enters: the dynamics, the geometry, or the margins only.
    pub role: FieldRole,
    get: fn(&Airframe) -> f64,
    set: fn(&mut Airframe, f64),
}

impl AirframeField {
    /// The SI value of this field of `af`.
    pub fn get(&self, af: &Airframe) -> f64 {
        (self.get)(af)
    }

    /// Sets this field of `af` to an SI value.
    pub fn set(&self, af: &mut Airframe, si: f64) {
        (self.set)(af, si)
    }

    /// The value of this field of `af` in the key's unit.
    pub fn user_value(&self, af: &Airframe) -> f64 {
        self.unit.from_si(self.get(af))
    }

    /// Sets this field of `af` from a value in the key's unit.
    pub fn set_user_value(&self, af: &mut Airframe, user: f64) {
        self.set(af, self.unit.to_si(user))
    }

    /// The field a user key names, if any.
    pub fn by_key(key: &str) -> Option<AirframeField> {
        AIRFRAME_FIELDS.iter().find(|f| f.key == key).copied()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DEG: f64 = RAD_PER_DEG;

    /// The one field table lists every `Airframe` field once, in declaration order (the
    /// order serde writes them in), and its accessors reach the field they name.
    #[test]
    fn the_field_table_is_the_airframe_in_declaration_order() {
        extern crate std;
        use std::format;
        use std::vec::Vec;
        let text = serde_json::to_string(&Airframe::nominal()).unwrap();
        let json: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(json.as_object().unwrap().len(), AIRFRAME_FIELDS.len());
        let at: Vec<usize> = AIRFRAME_FIELDS
            .iter()
            .map(|f| text.find(&format!("\"{}\":", f.si_name)).unwrap())
            .collect();
        assert!(at.windows(2).all(|w| w[0] < w[1]), "{text}");
        for (i, field) in AIRFRAME_FIELDS.iter().enumerate() {
            let mut af = Airframe::nominal();
            field.set(&mut af, 1000.0 + i as f64);
            assert_eq!(
                json[field.si_name].as_f64(),
                Some(field.get(&Airframe::nominal()))
            );
            for (j, other) in AIRFRAME_FIELDS.iter().enumerate() {
                let expected = if i == j {
                    1000.0 + i as f64
                } else {
                    other.get(&Airframe::nominal())
                };
                assert_eq!(other.get(&af), expected, "{} set {}", field.key, other.key);
            }
            assert_eq!(
                AirframeField::by_key(field.key).unwrap().si_name,
                field.si_name
            );
            if field.unit == UserUnit::Si {
                assert_eq!(field.key, field.si_name);
            }
        }
        assert!(AirframeField::by_key("damping_nms_per_rad").is_none());
        // `map_fields` numbers the fields as the table does.
        let numbered = Airframe::nominal().map_fields(|i, _| i as f64);
        for (i, field) in AIRFRAME_FIELDS.iter().enumerate() {
            assert_eq!(field.get(&numbered), i as f64, "{}", field.key);
        }
    }

    /// Each row's role is what the model reads: a field perturbed by 10 % changes the leg
    /// ratio κ only for geometry, the motion for geometry and dynamics, and for a margin-only
    /// field none of that but some Table II margin. A new row with a wrong role fails here,
    /// and a row is all a new field needs (the table above generates the struct, the field
    /// numbering and the table). The test reads the model, which the airframe itself never
    /// does.
    #[test]
    fn every_row_s_role_is_what_the_model_reads() {
        use crate::model::{Constraint, Margins, vector_field};
        let nominal = Airframe::nominal();
        // States (rad, rad/s) inside the kinematic range of every perturbed airframe, moving,
        // so that damping shows, and on both sides of the rest pitch.
        let states = [(95.0, -40.0), (100.0, 25.0), (92.0, -120.0)]
            .map(|(q_deg, rate_deg_s)| [q_deg * DEG, rate_deg_s * DEG]);
        let motion = |af: &Airframe| states.map(|x| vector_field(af, &x).unwrap());
        let margins = |af: &Airframe| {
            states.map(|[q, r]| {
                let m = Margins::at(af, q, r).unwrap();
                Constraint::ALL.map(|c| m.get(c))
            })
        };
        for field in &AIRFRAME_FIELDS {
            let mut af = nominal;
            field.set(&mut af, 1.1 * field.get(&nominal));
            assert!(af.validate().is_ok(), "{} perturbed", field.key);
            let geometry = af.leg_ratio() != nominal.leg_ratio();
            let moves = motion(&af) != motion(&nominal);
            let margin = margins(&af) != margins(&nominal);
            let seen = match (geometry, moves, margin) {
                (true, true, _) => FieldRole::Geometry,
                (false, true, _) => FieldRole::Dynamics,
                (false, false, true) => FieldRole::MarginOnly,
                other => panic!("{}: κ, motion, margins changed: {other:?}", field.key),
            };
            assert_eq!(field.role, seen, "{}", field.key);
        }
    }

    /// User units convert by exactly one division or multiplication by `RAD_PER_DEG`, the
    /// operations the airframe hash has always seen.
    #[test]
    fn user_units_convert_exactly_as_written() {
        let damping = AirframeField::by_key("damping_nms_per_deg").unwrap();
        let mut af = Airframe::nominal();
        damping.set_user_value(&mut af, 0.0024);
        assert_eq!(af.damping_nms_per_rad.to_bits(), (0.0024 / DEG).to_bits());
        let rest = AirframeField::by_key("hip_rest_deg").unwrap();
        rest.set_user_value(&mut af, 30.0);
        assert_eq!(af.hip_rest_rad.to_bits(), (30.0 * DEG).to_bits());
        assert_eq!(
            rest.user_value(&af).to_bits(),
            (af.hip_rest_rad / DEG).to_bits()
        );
        let nominal = Airframe::nominal();
        assert_eq!(
            nominal.stiffness_nm_per_rad.to_bits(),
            (0.0041 / DEG).to_bits()
        );
        assert_eq!(nominal.hip_rest_rad.to_bits(), (45.0 * DEG).to_bits());
    }
}
