//! Uncertain airframe parameters: a box of closed SI intervals over some of the airframe's
//! fields ([`ParameterBox`]), the one description that a robust funnel's synthesis, its proof,
//! the robust true region of attraction and the artifact share. A field not in the box keeps
//! the airframe's own value.
//!
//! The box is read from the user's `KEY=LO:HI` text in the key's unit ([`UncertainParameter::parse`])
//! and kept in SI. Sampling it (vertices, centre, interior points) gives plain [`Airframe`]s.
//! Never allocates, never panics.

use core::fmt;

use heapless::Vec;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use super::airframe::{AIRFRAME_FIELDS, Airframe, AirframeField};

/// At most this many parameters may be uncertain at once: 2⁶ = 64 vertices.
pub const MAX_UNCERTAIN: usize = 6;

/// One airframe field, by its index in [`AIRFRAME_FIELDS`]; written as its user key
/// (`"friction_mu"`), so the artifact names it in the words a user typed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub struct FieldKey(u8);

impl FieldKey {
    /// The field a user key names, if any.
    pub fn by_key(key: &str) -> Option<FieldKey> {
        AIRFRAME_FIELDS
            .iter()
            .position(|f| f.key == key)
            .map(|i| FieldKey(i as u8))
    }

    /// The field itself.
    pub fn field(self) -> AirframeField {
        // Only `by_key` makes a key, so the index is always in the table.
        let [first, ..] = AIRFRAME_FIELDS;
        AIRFRAME_FIELDS.get(self.index()).copied().unwrap_or(first)
    }

    /// Its index in [`AIRFRAME_FIELDS`].
    pub fn index(self) -> usize {
        usize::from(self.0)
    }
}

impl Serialize for FieldKey {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.field().key)
    }
}

impl<'de> Deserialize<'de> for FieldKey {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct KeyVisitor;
        impl serde::de::Visitor<'_> for KeyVisitor {
            type Value = FieldKey;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("an airframe key such as \"friction_mu\"")
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<FieldKey, E> {
                FieldKey::by_key(v).ok_or_else(|| E::custom("unknown airframe key"))
            }
        }
        d.deserialize_str(KeyVisitor)
    }
}

/// One uncertain parameter: the field and its closed interval `[lo, hi]` in SI.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct UncertainParameter {
    /// Which airframe field.
    pub key: FieldKey,
    /// Lower end of the interval, SI.
    pub lo: f64,
    /// Upper end of the interval, SI.
    pub hi: f64,
}

/// Why a parameter box is refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum UncertainError {
    /// The text is not `KEY=LO:HI` with two numbers.
    Syntax,
    /// The key is not one of [`AIRFRAME_FIELDS`]' user keys.
    UnknownKey,
    /// An end is not finite, or `lo > hi`.
    BadInterval(&'static str),
    /// The same key is given twice.
    Repeated(&'static str),
    /// More than [`MAX_UNCERTAIN`] parameters.
    TooMany,
    /// A value of the box is outside the field's physical range (names the key).
    NonPhysical(&'static str),
}

impl fmt::Display for UncertainError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            UncertainError::Syntax => f.write_str("expected KEY=LO:HI with LO and HI numbers"),
            UncertainError::UnknownKey => f.write_str("unknown airframe key"),
            UncertainError::BadInterval(key) => {
                write!(f, "{key}: the interval must be finite with LO <= HI")
            }
            UncertainError::Repeated(key) => write!(f, "{key} is uncertain twice"),
            UncertainError::TooMany => {
                write!(f, "at most {MAX_UNCERTAIN} parameters may be uncertain")
            }
            UncertainError::NonPhysical(key) => {
                write!(
                    f,
                    "{key}: the interval leaves the parameter's physical range"
                )
            }
        }
    }
}

impl UncertainParameter {
    /// Parses one `KEY=LO:HI`, `LO` and `HI` in the key's user unit (as `--set` takes it).
    pub fn parse(text: &str) -> Result<UncertainParameter, UncertainError> {
        let (key, range) = text.split_once('=').ok_or(UncertainError::Syntax)?;
        let (lo, hi) = range.split_once(':').ok_or(UncertainError::Syntax)?;
        let key = FieldKey::by_key(key.trim()).ok_or(UncertainError::UnknownKey)?;
        let number = |s: &str| s.trim().parse::<f64>().map_err(|_| UncertainError::Syntax);
        let field = key.field();
        let (lo, hi) = (number(lo)?, number(hi)?);
        // Every user unit is an increasing map to SI, so the order carries over.
        if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
            return Err(UncertainError::BadInterval(field.key));
        }
        Ok(UncertainParameter {
            key,
            lo: field.unit.to_si(lo),
            hi: field.unit.to_si(hi),
        })
    }

    /// The interval's midpoint, SI.
    pub fn centre(&self) -> f64 {
        0.5 * self.lo + 0.5 * self.hi
    }
}

/// A box of uncertain parameters around an airframe. Empty: the airframe is exact.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ParameterBox {
    /// The uncertain parameters, in [`AIRFRAME_FIELDS`] order, each key at most once.
    pub parameters: Vec<UncertainParameter, MAX_UNCERTAIN>,
}

impl ParameterBox {
    /// The exact airframe (no uncertain parameter).
    pub const fn exact() -> Self {
        ParameterBox {
            parameters: Vec::new(),
        }
    }

    /// A box from parameters (any order; kept in field order), checked against `nominal`:
    /// every vertex must be a physical airframe.
    pub fn new(
        nominal: &Airframe,
        parameters: &[UncertainParameter],
    ) -> Result<ParameterBox, UncertainError> {
        let mut out = ParameterBox::exact();
        for p in parameters {
            if out.parameters.iter().any(|q| q.key == p.key) {
                return Err(UncertainError::Repeated(p.key.field().key));
            }
            if !(p.lo.is_finite() && p.hi.is_finite() && p.lo <= p.hi) {
                return Err(UncertainError::BadInterval(p.key.field().key));
            }
            out.parameters
                .push(*p)
                .map_err(|_| UncertainError::TooMany)?;
        }
        out.parameters.sort_unstable_by_key(|p| p.key);
        out.check(nominal)?;
        Ok(out)
    }

    /// Checks that every vertex of the box around `nominal` is a physical airframe (each
    /// field's range is an interval or, for the tail, monotone in each field, so the vertices
    /// decide it).
    pub fn check(&self, nominal: &Airframe) -> Result<(), UncertainError> {
        for i in 0..self.vertex_count() {
            let af = self.vertex(nominal, i);
            if let Err(crate::model::ModelError::InvalidParameter(key)) = af.validate() {
                return Err(UncertainError::NonPhysical(key));
            }
        }
        Ok(())
    }

    /// Whether no parameter is uncertain.
    pub fn is_exact(&self) -> bool {
        self.parameters.is_empty()
    }

    /// The number of vertices, 2ⁿ.
    pub fn vertex_count(&self) -> usize {
        1 << self.parameters.len()
    }

    /// Vertex `i` (bit j of `i` chooses `hi` for parameter j): `nominal` with the box's
    /// parameters at their ends.
    pub fn vertex(&self, nominal: &Airframe, i: usize) -> Airframe {
        let mut af = *nominal;
        for (j, p) in self.parameters.iter().enumerate() {
            let v = if (i >> j) & 1 == 1 { p.hi } else { p.lo };
            p.key.field().set(&mut af, v);
        }
        af
    }

    /// The centre of the box.
    pub fn centre(&self, nominal: &Airframe) -> Airframe {
        self.at(nominal, &[0.5; MAX_UNCERTAIN])
    }

    /// The point at fractions `u ∈ [0, 1]` along each parameter (`u[j]` for parameter j;
    /// clamped), e.g. from a random generator.
    pub fn at(&self, nominal: &Airframe, u: &[f64]) -> Airframe {
        let mut af = *nominal;
        for (j, p) in self.parameters.iter().enumerate() {
            let t = u.get(j).copied().unwrap_or(0.5).clamp(0.0, 1.0);
            let v = if t >= 1.0 {
                p.hi
            } else {
                (p.lo + t * (p.hi - p.lo)).clamp(p.lo, p.hi)
            };
            p.key.field().set(&mut af, v);
        }
        af
    }

    /// Whether `af` agrees with `nominal` outside the box and lies in the box on it.
    pub fn contains(&self, nominal: &Airframe, af: &Airframe) -> bool {
        AIRFRAME_FIELDS.iter().enumerate().all(|(i, field)| {
            let v = field.get(af);
            match self.parameters.iter().find(|p| p.key.index() == i) {
                Some(p) => p.lo <= v && v <= p.hi,
                None => v.to_bits() == field.get(nominal).to_bits(),
            }
        })
    }

    /// The interval of field `index` of [`AIRFRAME_FIELDS`]: the box's, or the point value
    /// of `nominal`; `None` past the table.
    pub fn interval(&self, nominal: &Airframe, index: usize) -> Option<(f64, f64)> {
        let field = AIRFRAME_FIELDS.get(index)?;
        Some(
            match self.parameters.iter().find(|p| p.key.index() == index) {
                Some(p) => (p.lo, p.hi),
                None => (field.get(nominal), field.get(nominal)),
            },
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper_box() -> ParameterBox {
        let ps = [
            UncertainParameter::parse("mass_kg=0.36:0.44").unwrap(),
            UncertainParameter::parse("friction_mu=0.24:0.36").unwrap(),
            UncertainParameter::parse("adhesion_alpha=0.8:1.2").unwrap(),
        ];
        ParameterBox::new(&Airframe::nominal(), &ps).unwrap()
    }

    #[test]
    fn parses_user_units_into_si() {
        let p = UncertainParameter::parse("stiffness_nm_per_deg=0.003:0.005").unwrap();
        assert_eq!(p.key.field().si_name, "stiffness_nm_per_rad");
        assert_eq!(p.lo, 0.003 / crate::model::RAD_PER_DEG);
        assert_eq!(p.hi, 0.005 / crate::model::RAD_PER_DEG);
    }

    #[test]
    fn refuses_bad_text_naming_the_problem() {
        assert_eq!(
            UncertainParameter::parse("mass_kg"),
            Err(UncertainError::Syntax)
        );
        assert_eq!(
            UncertainParameter::parse("mass_kg=0.3"),
            Err(UncertainError::Syntax)
        );
        assert_eq!(
            UncertainParameter::parse("mass=0.3:0.4"),
            Err(UncertainError::UnknownKey)
        );
        assert_eq!(
            UncertainParameter::parse("mass_kg=0.5:0.4"),
            Err(UncertainError::BadInterval("mass_kg"))
        );
        assert_eq!(
            UncertainParameter::parse("mass_kg=0.3:inf"),
            Err(UncertainError::BadInterval("mass_kg"))
        );
        let p = UncertainParameter::parse("mass_kg=0.3:0.4").unwrap();
        assert_eq!(
            ParameterBox::new(&Airframe::nominal(), &[p, p]),
            Err(UncertainError::Repeated("mass_kg"))
        );
        let neg = UncertainParameter::parse("mass_kg=-0.1:0.4").unwrap();
        assert_eq!(
            ParameterBox::new(&Airframe::nominal(), &[neg]),
            Err(UncertainError::NonPhysical("mass_kg"))
        );
    }

    #[test]
    fn vertices_centre_and_points_lie_in_the_box() {
        let nominal = Airframe::nominal();
        let b = paper_box();
        assert_eq!(b.vertex_count(), 8);
        // Field order: mass (0) before adhesion (9) before friction (10).
        assert_eq!(b.parameters[1].key.field().key, "adhesion_alpha");
        for i in 0..8 {
            assert!(b.contains(&nominal, &b.vertex(&nominal, i)));
        }
        let c = b.centre(&nominal);
        assert!(b.contains(&nominal, &c));
        assert!((c.mass_kg - 0.4).abs() < 1e-15);
        assert_eq!(b.at(&nominal, &[1.0, 0.0, 1.0]).mass_kg, 0.44);
        assert_eq!(b.at(&nominal, &[1.0, 0.0, 1.0]).adhesion_alpha, 0.8);
        let mut outside = c;
        outside.inertia_kgm2 *= 2.0;
        assert!(!b.contains(&nominal, &outside));
        assert_eq!(b.interval(&nominal, 1), Some((0.0164, 0.0164)));
        assert_eq!(b.interval(&nominal, 0), Some((0.36, 0.44)));
        assert_eq!(b.interval(&nominal, AIRFRAME_FIELDS.len()), None);
    }

    #[test]
    fn serialises_keys_by_name_and_round_trips() {
        let b = paper_box();
        let text = serde_json::to_string(&b).unwrap();
        assert!(text.contains("\"key\":\"friction_mu\""), "{text}");
        let back: ParameterBox = serde_json::from_str(&text).unwrap();
        assert_eq!(back, b);
        let mut buf = [0u8; 256];
        let bytes = postcard::to_slice(&b, &mut buf).unwrap();
        let back: ParameterBox = postcard::from_bytes(bytes).unwrap();
        assert_eq!(back, b);
        assert!(
            serde_json::from_str::<ParameterBox>(
                r#"{"parameters":[{"key":"nope","lo":0,"hi":1}]}"#
            )
            .is_err()
        );
    }
}
