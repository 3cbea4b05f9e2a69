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

/// Most designs a sweep may hold (all axes' counts multiplied, or a hypercube's N): every
/// design is laid out before the first runs, and a design takes about a CPU-second at the
/// fastest resolution, so a larger sweep is a typing error, refused with exit status 2 (never
/// an allocation that aborts, a product that wraps, or a loop that never ends).
pub const MAX_DESIGNS: usize = 1_000_000;

/// The one checked parser of a sweep size (an axis' N, a hypercube's N): a whole number from
/// 1 to [`MAX_DESIGNS`], or an error naming `what` and the bound.
pub fn parse_count(text: &str, what: &str) -> Result<usize, SpecError> {
    let t = text.trim();
    if !t.is_empty() && t.bytes().all(|b| b.is_ascii_digit()) {
        // all digits: a number too large for usize is too large for a sweep too
        let n = t.parse::<usize>().unwrap_or(usize::MAX);
        return check_count(n, what).map(|()| n);
    }
    Err(SpecError::Parse(format!(
        "{what}: `{text}` is not a whole number of designs"
    )))
}

/// `n` is from 1 to [`MAX_DESIGNS`].
fn check_count(n: usize, what: &str) -> Result<(), SpecError> {
    if n == 0 {
        return Err(SpecError::Parse(format!("{what}: N must be ≥ 1")));
    }
    if n > MAX_DESIGNS {
        return Err(SpecError::Parse(format!(
            "{what}: {n} designs, more than a sweep may hold ({MAX_DESIGNS})"
        )));
    }
    Ok(())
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
    /// Whether each design's certified set is F ∪ its proved basin (the default) or F alone
    /// (`--no-basin`). Written only when false, so a sweep with the basin keeps the identity
    /// it had before the flag.
    #[serde(default = "with_basin", skip_serializing_if = "is_with_basin")]
    pub basin: bool,
}

fn with_basin() -> bool {
    true
}

fn is_with_basin(basin: &bool) -> bool {
    *basin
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
                let mut total: usize = 1;
                for a in axes {
                    finite(&a.key, a.lo, a.hi)?;
                    check_count(a.n, &format!("`{}`", a.key))?;
                    total = total.saturating_mul(a.n);
                    check_count(total, "the grid (all axes' N multiplied)")?;
                    if a.log && a.lo <= 0.0 {
                        return Err(SpecError::Parse(format!(
                            "`{}`: a log-spaced axis needs LO > 0",
                            a.key
                        )));
                    }
                }
            }
            Plan::Lhs { n, vary, .. } => {
                check_count(*n, "--lhs")?;
                for r in vary {
                    finite(&r.key, r.lo, r.hi)?;
                }
            }
            Plan::List { keys, designs } => {
                check_count(designs.len(), "the listed designs")?;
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
            Plan::Grid(axes) => axes.iter().fold(1usize, |p, a| p.saturating_mul(a.n)),
            Plan::Lhs { n, .. } => *n,
            Plan::List { designs, .. } => designs.len(),
        }
    }

    /// True when the plan has no design.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The values of design `index`, in key order; `columns` are the grid axes' values or
    /// the hypercube's columns.
    fn values(&self, index: usize, columns: &[Vec<f64>]) -> Vec<f64> {
        match &self.plan {
            Plan::Grid(axes) => {
                let mut rest = index;
                let mut v = vec![0.0; axes.len()];
                for (k, a) in axes.iter().enumerate().rev() {
                    v[k] = columns[k][rest % a.n];
                    rest /= a.n;
                }
                v
            }
            Plan::Lhs { .. } => columns.iter().map(|col| col[index]).collect(),
            Plan::List { designs, .. } => designs[index].clone(),
        }
    }

    /// Every design of the plan, in index order, each checked to be a physical airframe.
    pub fn designs(&self) -> Result<Vec<Design>, SpecError> {
        self.check()?;
        let keys = self.keys();
        let fields: Vec<AirframeField> = keys.iter().map(|k| field(k)).collect::<Result<_, _>>()?;
        let columns = match &self.plan {
            Plan::Lhs { n, seed, vary } => latin_hypercube(*n, *seed, vary),
            Plan::Grid(axes) => axes.iter().map(Axis::values).collect(),
            Plan::List { .. } => Vec::new(),
        };
        (0..self.len())
            .map(|index| {
                let values = self.values(index, &columns);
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
        n: if n.is_empty() || !n.bytes().all(|b| b.is_ascii_digit()) {
            return Err(bad());
        } else {
            parse_count(n, &format!("`--grid {text}`"))?
        },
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

/// Parses the text of a TOML sweep file (`perch sweep --spec`); the error names what is wrong.
pub fn parse_spec_file(text: &str) -> Result<SpecFile, SpecError> {
    toml::from_str(text).map_err(|e| SpecError::Parse(e.to_string()))
}

impl SpecFile {
    /// The plan of the file: its `[[grid]]` axes or its `[lhs]` table, exactly one of them.
    pub fn plan(&self) -> Result<Plan, SpecError> {
        match (self.grid.is_empty(), &self.lhs) {
            (false, None) => Ok(Plan::Grid(self.grid.clone())),
            (true, Some(l)) => Ok(Plan::Lhs {
                n: l.n,
                seed: l.seed,
                vary: l.vary.clone(),
            }),
            _ => Err(SpecError::Parse(
                "give either [[grid]] axes or an [lhs] table".into(),
            )),
        }
    }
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

    /// The shard of a Slurm job array task; None outside an array. `get` reads one variable
    /// (the process environment in `perch sweep`).
    ///
    /// The slice count is `SLURM_ARRAY_TASK_COUNT` (the number of tasks, whatever the array's
    /// shape), else the tasks `SLURM_ARRAY_TASK_MIN` to `SLURM_ARRAY_TASK_MAX` by
    /// `SLURM_ARRAY_TASK_STEP` (default 1) make; the task's slice is its place in that range.
    /// An array whose tasks are not that regular range (a list such as `--array=1,5,7`, whose
    /// count disagrees with its range) is refused, naming `--shard`: a slice taken from the
    /// wrong count would leave designs no task runs.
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
        let step = num("SLURM_ARRAY_TASK_STEP")?.unwrap_or(1);
        if step == 0 {
            return Err(SpecError::Parse(
                "SLURM_ARRAY_TASK_STEP=0: an array's step is at least 1".into(),
            ));
        }
        let max = num("SLURM_ARRAY_TASK_MAX")?;
        let by_range = match max {
            Some(max) if max >= min => Some((max - min) / step + 1),
            Some(max) => {
                return Err(SpecError::Parse(format!(
                    "SLURM_ARRAY_TASK_MAX={max} is below SLURM_ARRAY_TASK_MIN={min}"
                )));
            }
            None => None,
        };
        let count = match (num("SLURM_ARRAY_TASK_COUNT")?, by_range) {
            (Some(0), _) => {
                return Err(SpecError::Parse(
                    "SLURM_ARRAY_TASK_COUNT=0: an array has at least one task".into(),
                ));
            }
            (Some(c), Some(r)) if c != r => {
                return Err(SpecError::Parse(format!(
                    "SLURM_ARRAY_TASK_COUNT={c}, but {min} to {} by {step} is {r} tasks: the array is not a regular range (a list?); give each task --shard I/{c}",
                    max.unwrap_or(min)
                )));
            }
            (Some(c), _) => c,
            (None, Some(r)) => r,
            (None, None) => {
                return Err(SpecError::Parse(
                    "SLURM_ARRAY_TASK_ID is set but neither SLURM_ARRAY_TASK_MAX nor SLURM_ARRAY_TASK_COUNT is".into(),
                ));
            }
        };
        let offset = id.checked_sub(min);
        match offset {
            Some(o) if o % step == 0 && o / step < count => Ok(Some(Shard {
                index: o / step,
                count,
            })),
            _ => Err(SpecError::Parse(format!(
                "SLURM_ARRAY_TASK_ID={id} is not a task of the array ({count} tasks from {min} by {step})"
            ))),
        }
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
            basin: true,
        }
    }

    /// A spec without a `basin` key (every sweep before `--no-basin`) is a sweep with the
    /// basin; such a spec writes no key, and `false` round-trips.
    #[test]
    fn the_basin_flag_defaults_to_true_and_is_written_only_when_false() {
        let with = grid(vec![parse_axis("mass_kg=0.3:0.4:2").unwrap()]);
        let json = serde_json::to_value(&with).unwrap();
        assert!(json.get("basin").is_none(), "{json}");
        let back: SweepSpec = serde_json::from_value(json).unwrap();
        assert_eq!(back, with);
        let without = SweepSpec {
            basin: false,
            ..with.clone()
        };
        let json = serde_json::to_value(&without).unwrap();
        assert_eq!(json["basin"], false);
        let back: SweepSpec = serde_json::from_value(json).unwrap();
        assert_eq!(back, without);
        assert_ne!(back, with);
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

    /// Sizes beyond the bound, or whose product overflows, are refused as input (they used to
    /// panic with "capacity overflow", abort on a failed allocation, wrap to 0 designs or
    /// spin).
    #[test]
    fn huge_sizes_are_refused_not_allocated() {
        let e = parse_axis("mass_kg=0.3:0.5:9223372036854775807")
            .unwrap_err()
            .to_string();
        assert!(e.contains("more than a sweep may hold"), "{e}");
        assert!(parse_axis("mass_kg=0.3:0.5:99999999999999999999999").is_err());
        assert!(parse_axis("mass_kg=0.3:0.5:1000000000000").is_err());
        let axis = |key: &str, n| Axis {
            key: key.into(),
            lo: 0.3,
            hi: 0.5,
            n,
            log: false,
        };
        let four = grid(vec![
            axis("mass_kg", 65_536),
            axis("stiffness_nm_per_deg", 65_536),
            axis("damping_nms_per_deg", 65_536),
            axis("inertia_kgm2", 65_536),
        ]);
        let e = four.check().unwrap_err().to_string();
        assert!(e.contains("more than a sweep may hold"), "{e}");
        assert_eq!(four.len(), usize::MAX);
        let square = grid(vec![
            axis("mass_kg", 100_000),
            axis("stiffness_nm_per_deg", 100_000),
        ]);
        assert!(square.designs().is_err());
        let lhs = SweepSpec {
            base: Airframe::nominal(),
            plan: Plan::Lhs {
                n: 100_000_000_000,
                seed: 0,
                vary: vec![parse_range("mass_kg=0.3:0.5").unwrap()],
            },
            resolution: Resolution::Fast,
            basin: true,
        };
        assert!(lhs.designs().is_err());
        assert_eq!(parse_count("3", "x").unwrap(), 3);
        assert!(parse_count("0", "x").is_err());
        assert!(parse_count("-1", "x").is_err());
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
        // `--array=0-3:3`: tasks 0 and 3 are slices 0/2 and 1/2 (not 0/4 and 3/4).
        for (id, index) in [("0", 0), ("3", 1)] {
            let s = Shard::from_slurm_env(env(match id {
                "0" => &[
                    ("SLURM_ARRAY_TASK_ID", "0"),
                    ("SLURM_ARRAY_TASK_MIN", "0"),
                    ("SLURM_ARRAY_TASK_MAX", "3"),
                    ("SLURM_ARRAY_TASK_STEP", "3"),
                    ("SLURM_ARRAY_TASK_COUNT", "2"),
                ],
                _ => &[
                    ("SLURM_ARRAY_TASK_ID", "3"),
                    ("SLURM_ARRAY_TASK_MIN", "0"),
                    ("SLURM_ARRAY_TASK_MAX", "3"),
                    ("SLURM_ARRAY_TASK_STEP", "3"),
                    ("SLURM_ARRAY_TASK_COUNT", "2"),
                ],
            }))
            .unwrap();
            assert_eq!(s, Some(Shard { index, count: 2 }));
        }
        // A list (`--array=1,5,7`): its count is not its range's; refused, naming --shard.
        let e = Shard::from_slurm_env(env(&[
            ("SLURM_ARRAY_TASK_ID", "5"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_MAX", "7"),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
        ]))
        .unwrap_err()
        .to_string();
        assert!(e.contains("--shard I/3"), "{e}");
        // COUNT=0 is refused without an underflowing range in the message.
        let e = Shard::from_slurm_env(env(&[
            ("SLURM_ARRAY_TASK_ID", "0"),
            ("SLURM_ARRAY_TASK_COUNT", "0"),
        ]))
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("at least one task") && !e.contains("18446744073709551615"),
            "{e}"
        );
        let shards: Vec<usize> = (0..10)
            .filter(|&i| Shard { index: 1, count: 4 }.contains(i))
            .collect();
        assert_eq!(shards, vec![1, 5, 9]);
    }
}
