//! Sweep specifications: which designs a sweep runs, in which order, and which slice of them
//! one shard runs.
//!
//! A spec is a base airframe (built as `perch funnel`'s is: nominal, a TOML file, `--set`)
//! and a plan: a full-factorial grid of axes (linear or log-spaced) or a Latin hypercube of
//! ranges with a seed. Keys are the user keys of `perch_shared::model::AIRFRAME_FIELDS`, in
//! their units. A design's index is its place in the plan (grid: first axis slowest), so the
//! same spec always numbers the same designs the same way; shards take every N-th index.
//!
//! This module never runs a design and never reads the environment except through
//! [`Shard::from_slurm_env`].

use perch_shared::model::{Airframe, AirframeField};
use serde::{Deserialize, Serialize};

/// Why a spec was refused (always the user's input: exit status 2).
#[derive(Debug, thiserror::Error)]
pub enum SpecError {
    /// Text that does not parse.
    #[error("{0}")]
    Parse(String),
    /// A key that is not an airframe key.
    #[error("unknown airframe key `{key}` (known keys: {known})")]
    UnknownKey {
        /// The key.
        key: String,
        /// The known keys.
        known: String,
    },
    /// A design the model refuses (named by its index and values).
    #[error("design {index} ({values}) is not a physical airframe: {message}")]
    NonPhysical {
        /// The design's index.
        index: usize,
        /// Its values, `key=value` comma-separated.
        values: String,
        /// The model's message.
        message: String,
    },
}

/// One axis of a full-factorial grid: `n` values from `lo` to `hi` (both included).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Axis {
    /// The airframe user key.
    pub key: String,
    /// First value (in the key's unit).
    pub lo: f64,
    /// Last value.
    pub hi: f64,
    /// Number of values (≥ 1; 1 gives `lo`).
    pub n: usize,
    /// Geometric spacing (lo and hi must then be positive).
    #[serde(default)]
    pub log: bool,
}

impl Axis {
    /// The axis' values, in order.
    pub fn values(&self) -> Vec<f64> {
        (0..self.n)
            .map(|i| {
                if self.n == 1 {
                    return self.lo;
                }
                let t = i as f64 / (self.n - 1) as f64;
                if i == self.n - 1 {
                    self.hi
                } else if self.log {
                    self.lo * (self.hi / self.lo).powf(t)
                } else {
                    self.lo + (self.hi - self.lo) * t
                }
            })
            .collect()
    }
}

/// A range of one key (Latin hypercube, `perch optimize`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Range {
    /// The airframe user key.
    pub key: String,
    /// Lower bound (in the key's unit).
    pub lo: f64,
    /// Upper bound.
    pub hi: f64,
}

/// Which designs a sweep runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Plan {
    /// Full factorial over the axes (first axis slowest).
    Grid(Vec<Axis>),
    /// Latin hypercube: `n` designs over the ranges, from `seed`.
    Lhs {
        /// Designs.
        n: usize,
        /// The seed of the permutations and offsets.
        seed: u64,
        /// The ranges.
        vary: Vec<Range>,
    },
    /// Explicit designs (the trace of `perch optimize`): one value per key per design.
    List {
        /// The keys.
        keys: Vec<String>,
        /// The designs' values, in key order.
        designs: Vec<Vec<f64>>,
    },
}

/// How finely each design is computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Resolution {
    /// `perch funnel`'s own settings: the same numbers as `perch funnel` for each design.
    #[default]
    Full,
    /// A cheaper truth, validation, proof level search and barrier LP (the same Algorithm 2
    /// and prover): see [`super::run::funnel_settings`] and the README for what it changes,
    /// measured.
    Fast,
}

/// A whole sweep: base airframe, plan, resolution. Its JSON is the sweep's identity, written
/// beside its rows (`sweep-spec.json`) so a resume or a merge can check it is the same sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepSpec {
    /// The airframe every design starts from (SI).
    pub base: Airframe,
    /// The designs.
    pub plan: Plan,
    /// How finely.
    pub resolution: Resolution,
}

/// One design: its index in the plan, its values (in [`SweepSpec::keys`] order), its airframe.
#[derive(Debug, Clone, PartialEq)]
pub struct Design {
    /// Index in the plan.
    pub index: usize,
    /// Values of the varied keys, in key order.
    pub values: Vec<f64>,
    /// The airframe.
    pub airframe: Airframe,
}

fn field(key: &str) -> Result<AirframeField, SpecError> {
    AirframeField::by_key(key).ok_or_else(|| SpecError::UnknownKey {
        key: key.into(),
        known: crate::airframe::known_keys(),
    })
}

impl SweepSpec {
    /// The varied keys, in order.
    pub fn keys(&self) -> Vec<String> {
        match &self.plan {
            Plan::Grid(axes) => axes.iter().map(|a| a.key.clone()).collect(),
            Plan::Lhs { vary, .. } => vary.iter().map(|r| r.key.clone()).collect(),
            Plan::List { keys, .. } => keys.clone(),
        }
    }

    /// Checks keys, counts and ranges (not yet the airframes: see [`SweepSpec::designs`]).
    pub fn check(&self) -> Result<(), SpecError> {
        let keys = self.keys();
        if keys.is_empty() {
            return Err(SpecError::Parse(
                "a sweep varies at least one key (--grid, or --lhs with --vary)".into(),
            ));
        }
        for (i, k) in keys.iter().enumerate() {
            field(k)?;
            if keys[..i].contains(k) {
                return Err(SpecError::Parse(format!("key `{k}` is varied twice")));
            }
        }
        let finite = |k: &str, lo: f64, hi: f64| {
            if lo.is_finite() && hi.is_finite() && lo <= hi {
                Ok(())
            } else {
                Err(SpecError::Parse(format!(
                    "`{k}`: expected finite LO ≤ HI, got {lo}:{hi}"
                )))
            }
        };
        match &self.plan {
            Plan::Grid(axes) => {
                for a in axes {
                    finite(&a.key, a.lo, a.hi)?;
                    if a.n == 0 {
                        return Err(SpecError::Parse(format!("`{}`: N must be ≥ 1", a.key)));
                    }
                    if a.log && a.lo <= 0.0 {
                        return Err(SpecError::Parse(format!(
                            "`{}`: a log-spaced axis needs LO > 0",
                            a.key
                        )));
                    }
                }
            }
            Plan::Lhs { n, vary, .. } => {
                if *n == 0 {
                    return Err(SpecError::Parse("--lhs N must be ≥ 1".into()));
                }
                for r in vary {
                    finite(&r.key, r.lo, r.hi)?;
                }
            }
            Plan::List { keys, designs } => {
                if designs.iter().any(|d| d.len() != keys.len()) {
                    return Err(SpecError::Parse(
                        "a listed design has the wrong length".into(),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Number of designs in the plan.
    pub fn len(&self) -> usize {
        match &self.plan {
            Plan::Grid(axes) => axes.iter().map(|a| a.n).product(),
            Plan::Lhs { n, .. } => *n,
            Plan::List { designs, .. } => designs.len(),
        }
    }

    /// True when the plan has no design.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The values of design `index`, in key order.
    fn values(&self, index: usize, lhs: &[Vec<f64>]) -> Vec<f64> {
        match &self.plan {
            Plan::Grid(axes) => {
                let mut rest = index;
                let mut v = vec![0.0; axes.len()];
                for (k, a) in axes.iter().enumerate().rev() {
                    v[k] = a.values()[rest % a.n];
                    rest /= a.n;
                }
                v
            }
            Plan::Lhs { .. } => lhs.iter().map(|col| col[index]).collect(),
            Plan::List { designs, .. } => designs[index].clone(),
        }
    }

    /// Every design of the plan, in index order, each checked to be a physical airframe.
    pub fn designs(&self) -> Result<Vec<Design>, SpecError> {
        self.check()?;
        let keys = self.keys();
        let fields: Vec<AirframeField> = keys.iter().map(|k| field(k)).collect::<Result<_, _>>()?;
        let lhs = match &self.plan {
            Plan::Lhs { n, seed, vary } => latin_hypercube(*n, *seed, vary),
            _ => Vec::new(),
        };
        (0..self.len())
            .map(|index| {
                let values = self.values(index, &lhs);
                let mut airframe = self.base;
                for (f, v) in fields.iter().zip(&values) {
                    f.set_user_value(&mut airframe, *v);
                }
                airframe.validate().map_err(|e| SpecError::NonPhysical {
                    index,
                    values: describe(&keys, &values),
                    message: e.to_string(),
                })?;
                Ok(Design {
                    index,
                    values,
                    airframe,
                })
            })
            .collect()
    }
}

/// `key=value, …` for messages.
pub fn describe(keys: &[String], values: &[f64]) -> String {
    keys.iter()
        .zip(values)
        .map(|(k, v)| format!("{k}={v}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// SplitMix64: a tiny, fixed PRNG, so a seed gives the same hypercube on every machine and
/// every version (no dependency whose stream may change).
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Columns of a Latin hypercube: per range, `n` values, one in each of its `n` strata.
fn latin_hypercube(n: usize, seed: u64, vary: &[Range]) -> Vec<Vec<f64>> {
    let mut rng = SplitMix64(seed);
    vary.iter()
        .map(|r| {
            let mut strata: Vec<usize> = (0..n).collect();
            for i in (1..n).rev() {
                let j = (rng.next_u64() % (i as u64 + 1)) as usize;
                strata.swap(i, j);
            }
            strata
                .iter()
                .map(|&s| r.lo + (r.hi - r.lo) * (s as f64 + rng.unit()) / n as f64)
                .collect()
        })
        .collect()
}

/// A finite number, surrounding blanks allowed.
fn finite_number(s: &str) -> Option<f64> {
    s.trim().parse::<f64>().ok().filter(|v| v.is_finite())
}

/// Parses `KEY=LO:HI:N` or `KEY=LO:HI:N:log` (one `--grid`).
pub fn parse_axis(text: &str) -> Result<Axis, SpecError> {
    let bad = || {
        SpecError::Parse(format!(
            "`--grid {text}`: expected KEY=LO:HI:N or KEY=LO:HI:N:log"
        ))
    };
    let (key, rest) = text.split_once('=').ok_or_else(bad)?;
    let parts: Vec<&str> = rest.split(':').map(str::trim).collect();
    let (lo, hi, n, log) = match parts.as_slice() {
        [lo, hi, n] | [lo, hi, n, "lin"] => (*lo, *hi, *n, false),
        [lo, hi, n, "log"] => (*lo, *hi, *n, true),
        _ => return Err(bad()),
    };
    let num = |s: &str| finite_number(s).ok_or_else(bad);
    Ok(Axis {
        key: key.trim().into(),
        lo: num(lo)?,
        hi: num(hi)?,
        n: n.parse().map_err(|_| bad())?,
        log,
    })
}

/// Parses `KEY=LO:HI` (one `--vary`).
pub fn parse_range(text: &str) -> Result<Range, SpecError> {
    let bad = || SpecError::Parse(format!("`--vary {text}`: expected KEY=LO:HI"));
    let (key, rest) = text.split_once('=').ok_or_else(bad)?;
    let (lo, hi) = rest.split_once(':').ok_or_else(bad)?;
    let num = |s: &str| finite_number(s).ok_or_else(bad);
    Ok(Range {
        key: key.trim().into(),
        lo: num(lo)?,
        hi: num(hi)?,
    })
}

/// A TOML sweep file: optional `airframe` (a TOML airframe file) and `set` (a table of
/// overrides), an optional `resolution`, and either `[[grid]]` axes or an `[lhs]` table with
/// `n`, `seed` and `[[lhs.vary]]` ranges.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpecFile {
    /// A TOML airframe file the designs start from (after the nominal airframe).
    pub airframe: Option<std::path::PathBuf>,
    /// Overrides, applied after the file.
    #[serde(default)]
    pub set: toml::Table,
    /// How finely.
    pub resolution: Option<Resolution>,
    /// Grid axes.
    #[serde(default)]
    pub grid: Vec<Axis>,
    /// A Latin hypercube.
    pub lhs: Option<LhsFile>,
}

/// The `[lhs]` table of a sweep file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LhsFile {
    /// Designs.
    pub n: usize,
    /// Seed (default 0).
    #[serde(default)]
    pub seed: u64,
    /// Ranges.
    pub vary: Vec<Range>,
}

/// The shard of a sweep one process runs: designs whose index is `index` modulo `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// This shard, 0-based.
    pub index: usize,
    /// Shards in all.
    pub count: usize,
}

impl Shard {
    /// The whole sweep.
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// Parses `I/N` (0 ≤ I < N).
    pub fn parse(text: &str) -> Result<Shard, SpecError> {
        let bad = || SpecError::Parse(format!("`--shard {text}`: expected I/N with 0 ≤ I < N"));
        let (i, n) = text.split_once('/').ok_or_else(bad)?;
        let (index, count): (usize, usize) = (
            i.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }

    /// The shard of a Slurm job array task, from `SLURM_ARRAY_TASK_ID` and either
    /// `SLURM_ARRAY_TASK_MIN`/`SLURM_ARRAY_TASK_MAX` or `SLURM_ARRAY_TASK_COUNT`; None outside
    /// an array. `get` reads one variable (the process environment in `perch sweep`).
    pub fn from_slurm_env(
        get: impl Fn(&str) -> Option<String>,
    ) -> Result<Option<Shard>, SpecError> {
        let num = |name: &str| -> Result<Option<usize>, SpecError> {
            get(name)
                .map(|v| {
                    v.trim()
                        .parse::<usize>()
                        .map_err(|_| SpecError::Parse(format!("{name}=`{v}` is not a number")))
                })
                .transpose()
        };
        let Some(id) = num("SLURM_ARRAY_TASK_ID")? else {
            return Ok(None);
        };
        let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
        let count = match (num("SLURM_ARRAY_TASK_MAX")?, num("SLURM_ARRAY_TASK_COUNT")?) {
            (Some(max), _) if max >= min => max - min + 1,
            (_, Some(c)) => c,
            _ => {
                return Err(SpecError::Parse(
                    "SLURM_ARRAY_TASK_ID is set but neither SLURM_ARRAY_TASK_MAX nor SLURM_ARRAY_TASK_COUNT is".into(),
                ));
            }
        };
        if id < min || id - min >= count {
            return Err(SpecError::Parse(format!(
                "SLURM_ARRAY_TASK_ID={id} is outside the array ({min} to {})",
                min + count - 1
            )));
        }
        Ok(Some(Shard {
            index: id - min,
            count,
        }))
    }

    /// Whether design `index` is this shard's.
    pub fn contains(self, index: usize) -> bool {
        index % self.count == self.index
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(axes: Vec<Axis>) -> SweepSpec {
        SweepSpec {
            base: Airframe::nominal(),
            plan: Plan::Grid(axes),
            resolution: Resolution::Fast,
        }
    }

    #[test]
    fn grids_are_full_factorial_first_axis_slowest_and_log_spaced_on_request() {
        let a = parse_axis("stiffness_nm_per_deg=0.001:0.016:5:log").unwrap();
        let v = a.values();
        assert_eq!(v.len(), 5);
        assert_eq!((v[0], v[4]), (0.001, 0.016));
        for w in v.windows(2) {
            assert!((w[1] / w[0] - 2.0).abs() < 1e-12, "{v:?}");
        }
        let b = parse_axis("damping_nms_per_deg = 0.001 : 0.003 : 3").unwrap();
        assert_eq!(b.values(), vec![0.001, 0.002, 0.003]);
        let s = grid(vec![a, b]);
        let d = s.designs().unwrap();
        assert_eq!(d.len(), 15);
        assert_eq!(d[0].values, vec![0.001, 0.001]);
        assert_eq!(d[1].values, vec![0.001, 0.002]);
        assert_eq!(d[3].values[0], v[1]);
        assert!(
            (d[14].airframe.stiffness_nm_per_rad - 0.016 * 180.0 / std::f64::consts::PI).abs()
                < 1e-12
        );
    }

    #[test]
    fn bad_specs_are_refused_with_the_reason() {
        for (text, needle) in [
            ("stiffness_nm_per_deg=1:2", "KEY=LO:HI:N"),
            ("stiffness_nm_per_deg=1:2:x", "KEY=LO:HI:N"),
            ("stiffness_nm_per_deg=1:2:3:cubic", "KEY=LO:HI:N"),
        ] {
            assert!(parse_axis(text).unwrap_err().to_string().contains(needle));
        }
        let err = grid(vec![parse_axis("wingspan_m=1:2:3").unwrap()])
            .designs()
            .unwrap_err()
            .to_string();
        assert!(err.contains("unknown airframe key `wingspan_m`"), "{err}");
        let err = grid(vec![parse_axis("mass_kg=-1:1:3").unwrap()])
            .designs()
            .unwrap_err()
            .to_string();
        assert!(err.contains("design 0 (mass_kg=-1)"), "{err}");
        let err = grid(vec![parse_axis("mass_kg=0:1:3:log").unwrap()])
            .designs()
            .unwrap_err()
            .to_string();
        assert!(err.contains("LO > 0"), "{err}");
    }

    #[test]
    fn latin_hypercubes_fill_every_stratum_and_repeat_with_the_seed() {
        let vary = vec![
            parse_range("stiffness_nm_per_deg=0.001:0.01").unwrap(),
            parse_range("damping_nms_per_deg=0.0005:0.005").unwrap(),
        ];
        let cols = latin_hypercube(10, 7, &vary);
        for (col, r) in cols.iter().zip(&vary) {
            let mut strata: Vec<usize> = col
                .iter()
                .map(|v| ((v - r.lo) / (r.hi - r.lo) * 10.0) as usize)
                .collect();
            strata.sort();
            assert_eq!(strata, (0..10).collect::<Vec<_>>());
        }
        assert_eq!(cols, latin_hypercube(10, 7, &vary));
        assert_ne!(cols, latin_hypercube(10, 8, &vary));
    }

    #[test]
    fn shards_come_from_the_flag_or_a_slurm_array() {
        assert_eq!(Shard::parse("2/4").unwrap(), Shard { index: 2, count: 4 });
        assert!(Shard::parse("4/4").is_err());
        let env = |vars: &'static [(&'static str, &'static str)]| {
            move |k: &str| {
                vars.iter()
                    .find(|(n, _)| *n == k)
                    .map(|(_, v)| (*v).to_string())
            }
        };
        assert_eq!(Shard::from_slurm_env(env(&[])).unwrap(), None);
        let s = Shard::from_slurm_env(env(&[
            ("SLURM_ARRAY_TASK_ID", "7"),
            ("SLURM_ARRAY_TASK_MIN", "5"),
            ("SLURM_ARRAY_TASK_MAX", "8"),
        ]))
        .unwrap();
        assert_eq!(s, Some(Shard { index: 2, count: 4 }));
        let s = Shard::from_slurm_env(env(&[
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ]))
        .unwrap();
        assert_eq!(s, Some(Shard { index: 3, count: 4 }));
        assert!(Shard::from_slurm_env(env(&[("SLURM_ARRAY_TASK_ID", "3")])).is_err());
        let shards: Vec<usize> = (0..10)
            .filter(|&i| Shard { index: 1, count: 4 }.contains(i))
            .collect();
        assert_eq!(shards, vec![1, 5, 9]);
    }
}
