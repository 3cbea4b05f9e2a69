//! The JSON description of a polynomial system, as `perch roa` reads it:
//!
//! ```json
//! {"variables": ["x1", "x2"],
//!  "dynamics": ["-x2", "x1 + (x1^2 - 1)*x2"],
//!  "equilibrium": [0, 0],
//!  "barriers": ["x1 + 1.5"]}
//! ```
//!
//! `barriers` is optional; each B means B(x) ≥ 0 is safe. Expressions use `+ - * ^`,
//! parentheses and decimal numbers (see [`crate::poly::parse`]). Unknown keys are refused.
//! It is user input: every problem is a [`SystemError`] naming the line and column in the
//! file, never a panic.

use serde::Deserialize;

use crate::poly::{MAX_VARS, Poly, parse_poly};

/// What is wrong with a system file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SystemError {
    /// Not valid JSON, or the wrong shape (missing or unknown key, wrong type).
    #[error("line {line}, column {column}: {message}")]
    Json {
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// serde_json's description.
        message: String,
    },
    /// An expression does not parse.
    #[error("line {line}, column {column}: in {field}[{index}]: {message}")]
    Expression {
        /// `dynamics` or `barriers`.
        field: &'static str,
        /// 0-based index in that list.
        index: usize,
        /// 1-based line in the file (of the offending character when it could be located,
        /// otherwise of the document start).
        line: usize,
        /// 1-based column in the file (or, if the string could not be located in the file,
        /// within the expression).
        column: usize,
        /// What the parser expected.
        message: String,
    },
    /// Well-formed but inconsistent (dimensions, names, values).
    #[error("{0}")]
    Invalid(String),
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSystem {
    variables: Vec<String>,
    dynamics: Vec<String>,
    equilibrium: Vec<f64>,
    #[serde(default)]
    barriers: Vec<String>,
}

/// A parsed polynomial system.
#[derive(Debug, Clone)]
pub struct PolySystem {
    /// State names, in order (x_i is `variables[i]`).
    pub variables: Vec<String>,
    /// f.
    pub dynamics: Vec<Poly>,
    /// x0.
    pub equilibrium: Vec<f64>,
    /// B_i (B_i ≥ 0 safe).
    pub barriers: Vec<Poly>,
}

fn is_identifier(s: &str) -> bool {
    let mut chars = s.chars();
    matches!(chars.next(), Some(c) if c.is_alphabetic() || c == '_')
        && chars.all(|c| c.is_alphanumeric() || c == '_')
}

/// 1-based (line, column) of character offset `pos` in `text`.
fn line_col(text: &str, pos: usize) -> (usize, usize) {
    let mut line = 1;
    let mut col = 1;
    for c in text.chars().take(pos) {
        if c == '\n' {
            line += 1;
            col = 1;
        } else {
            col += 1;
        }
    }
    (line, col)
}

/// Locates string `list[index]` of the array under `"field"` in the raw text (the first
/// occurrence after the key, skipping as many as there are identical earlier entries),
/// returning the character offset of its first character; `None` if the literal is escaped
/// or not found.
fn locate(text: &str, field: &str, list: &[String], index: usize) -> Option<usize> {
    let expr = list.get(index)?;
    let repeats = list[..index].iter().filter(|e| *e == expr).count();
    let encoded = serde_json::to_string(expr).ok()?;
    if encoded.len() != expr.len() + 2 {
        return None; // escapes: columns would not map one to one
    }
    let key = format!("\"{field}\"");
    let key_at = text.find(&key)?;
    let mut from = key_at + key.len();
    let mut found = None;
    for _ in 0..=repeats {
        let at = text[from..].find(&encoded)? + from;
        found = Some(at);
        from = at + encoded.len();
    }
    let byte = found? + 1;
    Some(text[..byte].chars().count())
}

impl PolySystem {
    /// Parses a system from JSON text.
    pub fn from_json(text: &str) -> Result<Self, SystemError> {
        let raw: RawSystem = serde_json::from_str(text).map_err(|e| SystemError::Json {
            line: e.line(),
            column: e.column(),
            message: e.to_string(),
        })?;
        let n = raw.variables.len();
        if n == 0 {
            return Err(SystemError::Invalid("\"variables\" is empty".into()));
        }
        if n > MAX_VARS {
            return Err(SystemError::Invalid(format!(
                "at most {MAX_VARS} variables are supported, got {n}"
            )));
        }
        for (i, v) in raw.variables.iter().enumerate() {
            if !is_identifier(v) {
                return Err(SystemError::Invalid(format!(
                    "variable {} ({v:?}) is not a name (letters, digits, '_', not starting with a digit)",
                    i + 1
                )));
            }
            if raw.variables[..i].contains(v) {
                return Err(SystemError::Invalid(format!(
                    "variable {v:?} is listed twice"
                )));
            }
        }
        if raw.dynamics.len() != n {
            return Err(SystemError::Invalid(format!(
                "{} variables but {} dynamics expressions",
                n,
                raw.dynamics.len()
            )));
        }
        if raw.equilibrium.len() != n {
            return Err(SystemError::Invalid(format!(
                "{} variables but {} equilibrium entries",
                n,
                raw.equilibrium.len()
            )));
        }
        let parse_list = |field: &'static str, list: &[String]| -> Result<Vec<Poly>, SystemError> {
            list.iter()
                .enumerate()
                .map(|(index, expr)| {
                    parse_poly(expr, &raw.variables)
                        .map(|p| p.with_nvars(n))
                        .map_err(|e| {
                            let (line, column) = match locate(text, field, list, index) {
                                Some(start) => line_col(text, start + e.column - 1),
                                None => (1, e.column),
                            };
                            SystemError::Expression {
                                field,
                                index,
                                line,
                                column,
                                message: e.message,
                            }
                        })
                })
                .collect()
        };
        let dynamics = parse_list("dynamics", &raw.dynamics)?;
        let barriers = parse_list("barriers", &raw.barriers)?;
        Ok(PolySystem {
            variables: raw.variables,
            dynamics,
            equilibrium: raw.equilibrium,
            barriers,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_issue_example() {
        let text = r#"{"variables": ["x1","x2"], "dynamics": ["-x2", "x1 + (x1^2 - 1)*x2"], "equilibrium": [0, 0], "barriers": ["x1 + 1.5"]}"#;
        let s = PolySystem::from_json(text).unwrap();
        assert_eq!(s.dynamics.len(), 2);
        assert_eq!(s.barriers.len(), 1);
        assert_eq!(s.barriers[0].eval(&[0.0, 0.0]), 1.5);
    }

    #[test]
    fn expression_errors_point_into_the_file() {
        let text = "{\n  \"variables\": [\"x\", \"y\"],\n  \"dynamics\": [\"-y\", \"x + * y\"],\n  \"equilibrium\": [0, 0]\n}";
        match PolySystem::from_json(text).unwrap_err() {
            SystemError::Expression {
                field,
                index,
                line,
                column,
                ..
            } => {
                assert_eq!((field, index), ("dynamics", 1));
                assert_eq!(line, 3);
                // `  "dynamics": ["-y", "x + * y"]`: the expression starts at character 23,
                // its '*' is at 27
                assert_eq!(column, 27);
            }
            e => panic!("wrong error {e:?}"),
        }
    }

    #[test]
    fn json_errors_have_positions() {
        let e = PolySystem::from_json(
            "{\n \"variables\": [\"x\"],\n \"dynamics\": [\"-x\"] \n \"equilibrium\": [0]}",
        )
        .unwrap_err();
        assert!(matches!(e, SystemError::Json { line: 4, .. }), "{e:?}");
        let e = PolySystem::from_json(
            r#"{"variables": ["x"], "dynamics": ["-x"], "equilibrium": [0], "extra": 1}"#,
        )
        .unwrap_err();
        assert!(matches!(e, SystemError::Json { .. }), "{e:?}");
        let e = PolySystem::from_json(
            r#"{"variables": ["x", "x"], "dynamics": ["-x", "x"], "equilibrium": [0, 0]}"#,
        )
        .unwrap_err();
        assert!(matches!(e, SystemError::Invalid(_)), "{e:?}");
    }
}
