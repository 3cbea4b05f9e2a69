//! Airframe input: the built-in `nominal` airframe (Table I), TOML airframe files and
//! `--set KEY=VALUE` overrides, with units in the key names.
//!
//! This is the model boundary. The keys, their units and their conversion to SI are the one
//! table [`AIRFRAME_FIELDS`] of `perch_shared::model`; this module only reads text into it.
//! Bad input is refused with a message naming the key (and, for an unknown key, listing the
//! known ones); it never reaches the model.

use std::collections::BTreeMap;
use std::path::Path;

use perch_shared::model::{AIRFRAME_FIELDS, Airframe, AirframeField};

/// Why an airframe description was refused.
#[derive(Debug, thiserror::Error)]
pub enum AirframeError {
    /// A key that is not one of [`AIRFRAME_FIELDS`]' user keys.
    #[error("unknown airframe key `{key}` (known keys: {known})")]
    UnknownKey {
        /// The offending key.
        key: String,
        /// The known keys, comma-separated.
        known: String,
    },
    /// A value that is not a finite number.
    #[error("airframe key `{key}`: `{value}` is not a finite number")]
    NotANumber {
        /// The key.
        key: String,
        /// The value as written.
        value: String,
    },
    /// A `--set` argument without `=`.
    #[error("`--set {0}`: expected KEY=VALUE")]
    Malformed(String),
    /// The airframe file could not be read.
    #[error("cannot read airframe file {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The airframe file is not valid TOML.
    #[error("airframe file {path} is not valid TOML: {message}")]
    Toml {
        /// The file.
        path: String,
        /// The parser's message (with line and column).
        message: String,
    },
    /// The values are numbers but not a physical airframe.
    #[error("non-physical airframe: {0}")]
    NonPhysical(String),
}

/// The accepted keys, with units in the name, in Table I's order, comma-separated.
pub fn known_keys() -> String {
    let keys: Vec<&str> = AIRFRAME_FIELDS.iter().map(|f| f.key).collect();
    keys.join(", ")
}

/// The help text of `--set`, listing the keys.
pub fn set_help() -> String {
    format!(
        "Override one parameter, e.g. `--set mass_kg=0.2` (repeatable). Keys: {}",
        known_keys()
    )
}

/// The field a user-facing key names, or the error listing the known keys.
fn field(key: &str) -> Result<AirframeField, AirframeError> {
    AirframeField::by_key(key).ok_or_else(|| AirframeError::UnknownKey {
        key: key.into(),
        known: known_keys(),
    })
}

/// Sets one parameter by its user-facing key and value (in the key's units).
pub fn set_parameter(af: &mut Airframe, key: &str, value: f64) -> Result<(), AirframeError> {
    if !value.is_finite() {
        return Err(AirframeError::NotANumber {
            key: key.into(),
            value: value.to_string(),
        });
    }
    field(key)?.set_user_value(af, value);
    Ok(())
}

/// The parameters by user-facing key, in the keys' units (for reports and round trips).
pub fn parameters(af: &Airframe) -> BTreeMap<&'static str, f64> {
    AIRFRAME_FIELDS
        .iter()
        .map(|f| (f.key, f.user_value(af)))
        .collect()
}

fn parse_value(key: &str, text: &str) -> Result<f64, AirframeError> {
    text.trim()
        .parse::<f64>()
        .ok()
        .filter(|v| v.is_finite())
        .ok_or_else(|| AirframeError::NotANumber {
            key: key.into(),
            value: text.into(),
        })
}

/// Applies the keys of a TOML document (a flat table of numbers) to `af`.
pub fn apply_toml(af: &mut Airframe, text: &str, path: &str) -> Result<(), AirframeError> {
    let table: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| AirframeError::Toml {
            path: path.into(),
            message: e.to_string(),
        })?;
    for (key, value) in &table {
        let number = match value {
            toml::Value::Float(f) => *f,
            toml::Value::Integer(i) => *i as f64,
            other => {
                return Err(AirframeError::NotANumber {
                    key: key.clone(),
                    value: other.to_string(),
                });
            }
        };
        set_parameter(af, key, number)?;
    }
    Ok(())
}

/// Builds the airframe a command line asks for: `nominal`, then the file, then each `--set`
/// in order, then the physical checks.
pub fn resolve(file: Option<&Path>, sets: &[String]) -> Result<Airframe, AirframeError> {
    let mut af = Airframe::nominal();
    if let Some(path) = file {
        let shown = path.display().to_string();
        let text = perch_shared::input::read_text_bounded(
            path,
            perch_shared::input::TEXT_MAX_BYTES,
            "airframe file",
        )
        .map_err(|e| AirframeError::Read {
            path: shown.clone(),
            source: match e {
                perch_shared::input::InputError::Io { source, .. } => source,
                other => std::io::Error::new(std::io::ErrorKind::InvalidInput, other.to_string()),
            },
        })?;
        apply_toml(&mut af, &text, &shown)?;
    }
    for set in sets {
        let (key, value) = set
            .split_once('=')
            .ok_or_else(|| AirframeError::Malformed(set.clone()))?;
        let key = key.trim();
        let field = field(key)?;
        field.set_user_value(&mut af, parse_value(key, value)?);
    }
    af.validate()
        .map_err(|e| AirframeError::NonPhysical(e.to_string()))?;
    Ok(af)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Table I's per-degree values convert to per-radian by exactly 180/π; tolerance 1e-15
    /// relative (one rounding of the conversion).
    #[test]
    fn table_one_units_convert_to_si() {
        let af = Airframe::nominal();
        let per_rad = 180.0 / std::f64::consts::PI;
        assert!((af.damping_nms_per_rad - 0.0012 * per_rad).abs() < 1e-15 * af.damping_nms_per_rad);
        assert!(
            (af.stiffness_nm_per_rad - 0.0041 * per_rad).abs() < 1e-15 * af.stiffness_nm_per_rad
        );
        assert!((af.hip_rest_rad - std::f64::consts::FRAC_PI_4).abs() < 1e-15);
        let p = parameters(&af);
        assert!((p["damping_nms_per_deg"] - 0.0012).abs() < 1e-15);
        assert!((p["stiffness_nm_per_deg"] - 0.0041).abs() < 1e-15);
        assert!((p["hip_rest_deg"] - 45.0).abs() < 1e-12);
    }

    #[test]
    fn set_overrides_apply_in_the_keys_units() {
        let af = resolve(
            None,
            &["mass_kg=0.2".into(), "damping_nms_per_deg = 0.0024".into()],
        )
        .unwrap();
        assert_eq!(af.mass_kg, 0.2);
        assert!(
            (af.damping_nms_per_rad - 2.0 * Airframe::nominal().damping_nms_per_rad).abs() < 1e-15
        );
    }

    #[test]
    fn bad_input_is_refused_with_the_key_named() {
        for (set, needle) in [
            ("mass=0.2", "unknown airframe key `mass`"),
            ("mass_kg", "expected KEY=VALUE"),
            ("mass_kg=abc", "`abc` is not a finite number"),
            ("mass_kg=NaN", "not a finite number"),
            ("mass_kg=inf", "not a finite number"),
            ("mass_kg=-1", "mass_kg"),
            ("leg_length_m=0", "leg_length_m"),
            ("tail_length_m=0.1", "tail_length_m"),
            ("friction_mu=-0.1", "friction_mu"),
        ] {
            let err = resolve(None, &[set.into()]).unwrap_err().to_string();
            assert!(err.contains(needle), "{set}: {err}");
        }
    }

    /// An unknown key is answered with every known key, in Table I's order.
    #[test]
    fn unknown_keys_list_the_known_ones() {
        let err = resolve(None, &["wingspan_m=1".into()])
            .unwrap_err()
            .to_string();
        assert!(
            err.contains(
                "(known keys: mass_kg, inertia_kgm2, damping_nms_per_deg, stiffness_nm_per_deg, \
                 leg_length_m, hip_offset_m, tail_length_m, gravity_mps2, hip_rest_deg, \
                 adhesion_alpha, friction_mu, max_force_c, max_force_n)"
            ),
            "{err}"
        );
    }

    /// The README documents every key the table accepts, in the table's order.
    #[test]
    fn the_readme_lists_every_key() {
        let readme = include_str!("../../README.md");
        let mut from = 0;
        for field in &AIRFRAME_FIELDS {
            let quoted = format!("`{}`", field.key);
            let at = readme[from..]
                .find(&quoted)
                .unwrap_or_else(|| panic!("README does not list {quoted} (in order)"));
            from += at + quoted.len();
        }
    }

    #[test]
    fn toml_files_use_the_same_keys() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("light.toml");
        std::fs::write(&path, "mass_kg = 0.2\nstiffness_nm_per_deg = 0.005\n").unwrap();
        let af = resolve(Some(&path), &[]).unwrap();
        assert_eq!(af.mass_kg, 0.2);
        std::fs::write(&path, "mass_kg = \"heavy\"\n").unwrap();
        assert!(
            resolve(Some(&path), &[])
                .unwrap_err()
                .to_string()
                .contains("mass_kg")
        );
        std::fs::write(&path, "wingspan_m = 1\n").unwrap();
        assert!(
            resolve(Some(&path), &[])
                .unwrap_err()
                .to_string()
                .contains("wingspan_m")
        );
        std::fs::write(&path, "mass_kg = = 1\n").unwrap();
        assert!(
            resolve(Some(&path), &[])
                .unwrap_err()
                .to_string()
                .contains("not valid TOML")
        );
        // A later --set wins over the file.
        std::fs::write(&path, "mass_kg = 0.2\n").unwrap();
        assert_eq!(
            resolve(Some(&path), &["mass_kg=0.3".into()])
                .unwrap()
                .mass_kg,
            0.3
        );
    }
}
