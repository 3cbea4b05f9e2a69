//! The robust true region of attraction over a box of uncertain parameters: the touchdown
//! states that perch for every sampled parameter value of the box (its vertices, its centre
//! and seeded random interior points), each sample a full truth computation on one shared
//! grid, so that their cells coincide.
//!
//! The robust set is the intersection of the samples' quadtrees, overlaid leaf by leaf: where
//! two trees differ in depth the finer leaf is kept, so each sample's refinement at its own
//! boundary survives (the boundary of an intersection lies on the union of the boundaries).
//! A sample can only remove states; the area after each added sample is reported so that a
//! user sees whether more samples would still shrink it.
//!
//! It never counts a state as robust that failed, or was undecided, at any sample. It is exact
//! for the sampled parameter values only: between samples it is an estimate, not a proof.

use std::collections::HashMap;
use std::time::Instant;

use perch_shared::model::uncertain::{MAX_UNCERTAIN, ParameterBox};
use perch_shared::model::{AIRFRAME_FIELDS, Airframe, RAD_PER_DEG};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;

use super::{
    Cell, CellLabel, FixedGrid, GridSpec, Painted, Timings, Truth, TruthError, TruthSettings,
};

/// Most random interior points one computation takes (each is a full truth computation).
pub const MAX_INTERIOR_SAMPLES: usize = 4096;

/// Settings of the robust truth.
#[derive(Debug, Clone)]
pub struct RobustSettings {
    /// The truth settings of every sample. Give the nominal truth's own settings: then a
    /// sample at the nominal airframe reproduces the nominal truth's cells exactly.
    pub truth: TruthSettings,
    /// Random interior points sampled after the vertices and the centre (default 32).
    pub interior_samples: usize,
    /// Seed of the interior points (default 0).
    pub seed: u64,
}

impl Default for RobustSettings {
    fn default() -> Self {
        Self {
            truth: TruthSettings::default(),
            interior_samples: 32,
            seed: 0,
        }
    }
}

/// Which point of the box a sample is, in the order they are taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum SampleKind {
    /// Vertex `index` (bit j chooses the upper end of parameter j).
    Vertex {
        /// Its index.
        index: usize,
    },
    /// The centre of the box.
    Centre,
    /// Random interior point `index` (0-based) of the seeded sequence.
    Random {
        /// Its index.
        index: usize,
    },
}

impl std::fmt::Display for SampleKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SampleKind::Vertex { index } => write!(f, "vertex {index}"),
            SampleKind::Centre => f.write_str("centre"),
            SampleKind::Random { index } => write!(f, "random {index}"),
        }
    }
}

/// One uncertain parameter's value at a sample, in the user unit of its key.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct ParameterValue {
    /// The user key (`friction_mu`).
    pub key: &'static str,
    /// The value in the key's unit.
    pub value: f64,
}

/// One parameter sample's own truth.
#[derive(Debug, Clone, Serialize)]
pub struct SampleReport {
    /// Which point of the box.
    pub kind: SampleKind,
    /// The box's parameters at this point.
    pub values: Vec<ParameterValue>,
    /// Its true ROA's area on the shared grid (deg²/s).
    pub area_deg2_per_s: f64,
    /// Whether its refinement met the tolerance.
    pub converged: bool,
    /// Refinement levels it used.
    pub levels: u32,
    /// Trajectories it simulated (0 when reused).
    pub trajectories: usize,
    /// Its leaves whose trajectory was undecided (counted as failures).
    pub undecided: usize,
    /// The earlier sample with the same airframe, whose truth was reused (a degenerate box).
    pub same_as: Option<usize>,
}

/// The robust area after one more sample.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct ConvergenceRow {
    /// Samples taken so far.
    pub samples: usize,
    /// The sample just added.
    pub added: SampleKind,
    /// Area of the states that perch at every sample so far (deg²/s).
    pub area_deg2_per_s: f64,
    /// Fraction of the previous row's area the added sample removed.
    pub removed_fraction: f64,
}

/// The robust true ROA of a parameter box.
#[derive(Debug, Clone)]
pub struct RobustTruth {
    /// The box, around the nominal truth's airframe.
    pub parameter_box: ParameterBox,
    /// Seed of the interior points.
    pub seed: u64,
    /// The robust set as a truth on the shared grid: a leaf is `Success` when it perched at
    /// every sample, else the label of the first sample at which it did not. Its airframe,
    /// equilibrium and backward trajectory are the nominal's.
    pub robust: Truth,
    /// The nominal truth's area (deg²/s), for comparison.
    pub nominal_area_deg2_per_s: f64,
    /// Every sample, in the order taken: vertices, centre, random.
    pub samples: Vec<SampleReport>,
    /// The robust area after 1, 2, … samples, in the same order (counted in finest cells,
    /// exactly, so it never grows; its last row equals [`RobustTruth::area`] up to rounding).
    pub convergence: Vec<ConvergenceRow>,
    /// True when a robust leaf touches the pitch-rate edge of the shared grid: the robust
    /// ROA may extend past the nominal truth's range and its area is then a lower bound.
    pub reaches_rate_edge: bool,
    /// Wall-clock time of the whole computation (s).
    pub time_s: f64,
    index: LeafIndex,
}

impl RobustTruth {
    /// The robust area (deg²/s).
    pub fn area(&self) -> f64 {
        self.robust.area_deg2_per_s
    }

    /// The robust set as a truth (cells, grid, area), for the code that reads a [`Truth`].
    pub fn truth(&self) -> &Truth {
        &self.robust
    }

    /// The robust label of the leaf holding (q_A, q̇_A) in (deg, deg/s); `None` off the grid.
    pub fn label_at(&self, q_a_deg: f64, q_a_dot_deg_s: f64) -> Option<CellLabel> {
        self.index.label_at(q_a_deg, q_a_dot_deg_s)
    }

    /// Whether the leaf holding (q_A, q̇_A) (deg, deg/s) perched at every sample.
    pub fn contains(&self, q_a_deg: f64, q_a_dot_deg_s: f64) -> bool {
        self.label_at(q_a_deg, q_a_dot_deg_s) == Some(CellLabel::Success)
    }
}

/// Why the robust truth could not be computed.
#[derive(Debug, thiserror::Error)]
pub enum RobustError {
    /// Settings or box out of range.
    #[error("invalid robust truth settings: {0}")]
    Settings(String),
    /// A sample's truth failed (an empty ROA or an unsafe equilibrium there makes the robust
    /// ROA empty).
    #[error("at parameter sample {kind} ({values}): {source} (so the robust true ROA is empty)")]
    Sample {
        /// Which sample.
        kind: SampleKind,
        /// Its parameters, as `key=value` in user units.
        values: String,
        /// What its truth said.
        source: TruthError,
    },
}

/// A sink for progress: (samples done, samples to compute).
pub type SampleProgress<'a> = &'a (dyn Fn(usize, usize) + Sync);

/// The leaves of a truth by position, for point look-ups.
#[derive(Debug, Clone)]
pub struct LeafIndex {
    grid: GridSpec,
    leaves: HashMap<(u32, u32, u32), CellLabel>,
}

impl LeafIndex {
    /// Indexes the leaves of `truth`.
    pub fn new(truth: &Truth) -> Self {
        Self {
            grid: truth.grid,
            leaves: by_position(&truth.cells),
        }
    }

    /// The label of the leaf holding (q_A, q̇_A) (deg, deg/s); `None` off the grid.
    pub fn label_at(&self, q_a_deg: f64, q_a_dot_deg_s: f64) -> Option<CellLabel> {
        let g = &self.grid;
        let level = g.levels;
        let n = (g.base_cells as f64) * f64::from(1u32 << level);
        let u = (q_a_deg - g.q_a_deg.0) / (g.q_a_deg.1 - g.q_a_deg.0) * n;
        let v = (q_a_dot_deg_s - g.q_a_dot_deg_s.0) / (g.q_a_dot_deg_s.1 - g.q_a_dot_deg_s.0) * n;
        // NaN fails both comparisons.
        if !(u >= 0.0 && u < n && v >= 0.0 && v < n) {
            return None;
        }
        covering(&self.leaves, level, u as u32, v as u32, false)
    }
}

fn by_position(cells: &[Cell]) -> HashMap<(u32, u32, u32), CellLabel> {
    cells
        .iter()
        .map(|c| ((c.level, c.i, c.j), c.label))
        .collect()
}

/// The label of the leaf of `leaves` that holds cell (i, j) of `level`: the cell itself or
/// an ancestor (only a strict ancestor when `strict`).
fn covering(
    leaves: &HashMap<(u32, u32, u32), CellLabel>,
    level: u32,
    i: u32,
    j: u32,
    strict: bool,
) -> Option<CellLabel> {
    let top = if strict { level.checked_sub(1)? } else { level };
    (0..=top).rev().find_map(|l| {
        leaves
            .get(&(l, i >> (level - l), j >> (level - l)))
            .copied()
    })
}

/// The states of `earlier` and `later` together: success only where both succeeded, else
/// the earlier failure.
fn meet(earlier: CellLabel, later: CellLabel) -> CellLabel {
    if earlier == CellLabel::Success {
        later
    } else {
        earlier
    }
}

/// The overlay of two quadtrees over the same grid: at every place the finer of the two
/// leaves, labelled with [`meet`]. Both are partitions of the grid, so every place is
/// covered by one leaf of each; the overlay is a partition too, in `a`'s order first.
fn overlay(a: &[Cell], b: &[Cell]) -> Vec<Cell> {
    let (index_a, index_b) = (by_position(a), by_position(b));
    let mut out = Vec::with_capacity(a.len().max(b.len()));
    for c in a {
        if let Some(lb) = covering(&index_b, c.level, c.i, c.j, false) {
            out.push(Cell {
                label: meet(c.label, lb),
                ..*c
            });
        }
    }
    for c in b {
        if let Some(la) = covering(&index_a, c.level, c.i, c.j, true) {
            out.push(Cell {
                label: meet(la, c.label),
                ..*c
            });
        }
    }
    out
}

/// The successful area in cells of level `finest` (no leaf is finer), counted exactly, so
/// that a sample that removes nothing leaves the count unchanged to the last bit.
fn success_units(cells: &[Cell], finest: u32) -> u64 {
    cells
        .iter()
        .filter(|c| c.label == CellLabel::Success)
        .map(|c| 1u64 << (2 * (finest - c.level.min(finest))))
        .sum()
}

/// The box's parameters at `af`, in user units.
pub fn parameter_values(parameter_box: &ParameterBox, af: &Airframe) -> Vec<ParameterValue> {
    parameter_box
        .parameters
        .iter()
        .map(|p| {
            let field = p.key.field();
            ParameterValue {
                key: field.key,
                value: field.user_value(af),
            }
        })
        .collect()
}

fn describe(values: &[ParameterValue]) -> String {
    let parts: Vec<String> = values
        .iter()
        .map(|v| format!("{}={}", v.key, v.value))
        .collect();
    parts.join(", ")
}

/// The samples in the order they are taken: every vertex, the centre, then
/// `interior` random points of the seeded sequence.
pub fn samples(
    parameter_box: &ParameterBox,
    nominal: &Airframe,
    interior: usize,
    seed: u64,
) -> Vec<(SampleKind, Airframe)> {
    let mut out: Vec<_> = (0..parameter_box.vertex_count())
        .map(|index| {
            (
                SampleKind::Vertex { index },
                parameter_box.vertex(nominal, index),
            )
        })
        .collect();
    out.push((SampleKind::Centre, parameter_box.centre(nominal)));
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = parameter_box.parameters.len();
    for index in 0..interior {
        let mut u = [0.5; MAX_UNCERTAIN];
        for x in u.iter_mut().take(n) {
            *x = rng.random::<f64>();
        }
        out.push((SampleKind::Random { index }, parameter_box.at(nominal, &u)));
    }
    out
}

fn same_airframe(a: &Airframe, b: &Airframe) -> bool {
    AIRFRAME_FIELDS
        .iter()
        .all(|f| f.get(a).to_bits() == f.get(b).to_bits())
}

/// The samples' one grid: `nominal`'s, its pitch range extended to the smallest
/// straight-leg limit of the samples when that lies beyond it (the robust set lies inside
/// every sample's kinematic range, so the smallest limit bounds it).
fn shared_grid(nominal: &Truth, taken: &[(SampleKind, Airframe)]) -> FixedGrid {
    let mut grid = FixedGrid::of(nominal);
    let smallest_limit_deg = taken
        .iter()
        .map(|(_, a)| a.kinematic_limit_rad() / RAD_PER_DEG)
        .fold(f64::INFINITY, f64::min);
    if smallest_limit_deg > grid.q_a_deg.1 {
        grid.q_a_deg.1 = smallest_limit_deg;
    }
    grid
}

/// The samples' truths on one grid.
struct SampleTruths {
    /// Per sample, the earlier sample it repeats (its airframe bit for bit).
    same_as: Vec<Option<usize>>,
    /// Per sample, its truth when it repeats none.
    truths: Vec<Option<Truth>>,
}

/// The samples' truths on `grid`, in parallel: each sample that repeats no earlier one is
/// computed.
fn sample_truths(
    taken: &[(SampleKind, Airframe)],
    parameter_box: &ParameterBox,
    settings: &RobustSettings,
    grid: FixedGrid,
    progress: SampleProgress<'_>,
) -> Result<SampleTruths, RobustError> {
    let same_as: Vec<Option<usize>> = taken
        .iter()
        .enumerate()
        .map(|(k, (_, a))| taken[..k].iter().position(|(_, b)| same_airframe(a, b)))
        .collect();
    let todo: Vec<usize> = (0..taken.len()).filter(|&k| same_as[k].is_none()).collect();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let computed: Vec<Result<Truth, TruthError>> = todo
        .par_iter()
        .map(|&k| {
            let t = super::compute_on(&taken[k].1, &settings.truth, Some(grid), &|_, _, _| {});
            let n = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            progress(n, todo.len());
            t
        })
        .collect();
    let mut truths: Vec<Option<Truth>> = vec![None; taken.len()];
    for (&k, result) in todo.iter().zip(computed) {
        let (kind, a) = &taken[k];
        truths[k] = Some(result.map_err(|source| match source {
            TruthError::Settings(m) => RobustError::Settings(m),
            source => RobustError::Sample {
                kind: *kind,
                values: describe(&parameter_values(parameter_box, a)),
                source,
            },
        })?);
    }
    Ok(SampleTruths { same_as, truths })
}

/// The samples' quadtrees intersected in order, with the account of each sample.
struct Intersection {
    cells: Vec<Cell>,
    /// The first sample's grid, refined to the deepest sample's levels.
    grid: GridSpec,
    convergence: Vec<ConvergenceRow>,
    reports: Vec<SampleReport>,
    /// Trajectories simulated (a repeated sample's counted once).
    trajectories: usize,
    /// Every sample converged.
    converged: bool,
}

/// Overlays the samples' leaves one after the other (the finer leaf kept where two trees
/// differ in depth), recording the area after each added sample.
fn intersect(
    taken: &[(SampleKind, Airframe)],
    parameter_box: &ParameterBox,
    finest: u32,
    same_as: &[Option<usize>],
    truths: &[Option<Truth>],
) -> Result<Intersection, RobustError> {
    let truth_of = |k: usize| truths[same_as[k].unwrap_or(k)].as_ref();
    let Some(first) = truth_of(0) else {
        return Err(RobustError::Settings("no parameter sample".into()));
    };
    let mut shared = first.grid;
    let unit_area = {
        let (dq, dr) = shared.cell_size(finest);
        dq * dr
    };
    let mut cells = first.cells.clone();
    let mut convergence = Vec::with_capacity(taken.len());
    let mut reports = Vec::with_capacity(taken.len());
    let mut previous = f64::NAN;
    let mut trajectories = 0;
    let mut converged = true;
    for (k, (kind, a)) in taken.iter().enumerate() {
        let Some(t) = truth_of(k) else {
            return Err(RobustError::Settings("a parameter sample was lost".into()));
        };
        if k > 0 {
            cells = overlay(&cells, &t.cells);
        }
        shared.levels = shared.levels.max(t.grid.levels);
        let area = success_units(&cells, finest) as f64 * unit_area;
        convergence.push(ConvergenceRow {
            samples: k + 1,
            added: *kind,
            area_deg2_per_s: area,
            removed_fraction: if k == 0 {
                0.0
            } else {
                (previous - area) / previous.max(f64::MIN_POSITIVE)
            },
        });
        previous = area;
        let reused = same_as[k].is_some();
        if !reused {
            trajectories += t.simulated;
        }
        converged &= t.converged;
        reports.push(SampleReport {
            kind: *kind,
            values: parameter_values(parameter_box, a),
            area_deg2_per_s: t.area_deg2_per_s,
            converged: t.converged,
            levels: t.grid.levels,
            trajectories: if reused { 0 } else { t.simulated },
            undecided: t.undecided,
            same_as: same_as[k],
        });
    }
    Ok(Intersection {
        cells,
        grid: shared,
        convergence,
        reports,
        trajectories,
        converged,
    })
}

/// Computes the robust true ROA of `parameter_box` around `nominal`'s airframe, on
/// `nominal`'s grid (its pitch range extended to the smallest straight-leg limit of the
/// samples when that lies beyond it). The samples run in parallel.
pub fn compute(
    nominal: &Truth,
    parameter_box: &ParameterBox,
    settings: &RobustSettings,
    progress: SampleProgress<'_>,
) -> Result<RobustTruth, RobustError> {
    let started = Instant::now();
    if settings.interior_samples > MAX_INTERIOR_SAMPLES {
        return Err(RobustError::Settings(format!(
            "at most {MAX_INTERIOR_SAMPLES} interior parameter samples"
        )));
    }
    let af = &nominal.airframe;
    parameter_box
        .check(af)
        .map_err(|e| RobustError::Settings(e.to_string()))?;
    let taken = samples(parameter_box, af, settings.interior_samples, settings.seed);
    let grid = shared_grid(nominal, &taken);
    let SampleTruths { same_as, truths } =
        sample_truths(&taken, parameter_box, settings, grid, progress)?;
    let Intersection {
        cells,
        grid: mut shared,
        convergence,
        reports,
        trajectories,
        converged,
    } = intersect(
        &taken,
        parameter_box,
        settings.truth.max_levels,
        &same_as,
        &truths,
    )?;
    shared.finest_cell = shared.cell_size(shared.levels);
    let robust = robust_truth(nominal, cells, shared, trajectories, converged);
    let reaches_rate_edge = robust.cells.iter().any(|c| {
        let top = (shared.base_cells << c.level) as u32 - 1;
        c.label == CellLabel::Success && (c.j == 0 || c.j == top)
    });
    let time_s = started.elapsed().as_secs_f64();
    Ok(RobustTruth {
        parameter_box: parameter_box.clone(),
        seed: settings.seed,
        nominal_area_deg2_per_s: nominal.area_deg2_per_s,
        index: LeafIndex::new(&robust),
        robust: Truth {
            timings: Timings {
                grid_s: time_s,
                ..Timings::default()
            },
            ..robust
        },
        samples: reports,
        convergence,
        reaches_rate_edge,
        time_s,
    })
}

/// The robust leaves as a [`Truth`]: the nominal airframe, equilibrium and backward
/// trajectory (the lower boundary is checked against the nominal's), its own boundary.
fn robust_truth(
    nominal: &Truth,
    cells: Vec<Cell>,
    grid: GridSpec,
    simulated: usize,
    converged: bool,
) -> Truth {
    let painted = Painted::new(&cells, grid.base_cells, grid.levels);
    let undecided = cells
        .iter()
        .filter(|c| c.label == CellLabel::Undecided)
        .count();
    Truth {
        airframe: nominal.airframe,
        equilibrium: nominal.equilibrium,
        grid,
        area_deg2_per_s: super::area(&cells, &grid),
        levels: Vec::new(),
        converged,
        boundary: super::boundary_stretches(&painted, &grid),
        backward: nominal.backward.clone(),
        backward_check: super::check_lower_boundary(&painted, &grid, &nominal.backward),
        simulated,
        undecided,
        timings: Timings::default(),
        cells,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Coarse settings: a truth in a few tens of milliseconds, fine enough to show shrinkage.
    fn quick() -> TruthSettings {
        TruthSettings {
            base_cells: 24,
            max_levels: 4,
            ..TruthSettings::default()
        }
    }

    fn nominal_truth(af: &Airframe) -> Truth {
        super::super::compute(af, &quick(), &|_, _, _| {}).expect("nominal truth")
    }

    #[test]
    fn the_overlay_is_a_partition_and_keeps_the_finer_leaf() {
        let label = |ok: bool| {
            if ok {
                CellLabel::Success
            } else {
                CellLabel::Undecided
            }
        };
        let leaf = |level, i, j, ok| Cell {
            level,
            i,
            j,
            label: label(ok),
        };
        // a: one coarse success; b: the same cell split, one child failed.
        let a = vec![leaf(0, 0, 0, true)];
        let b = vec![
            leaf(1, 0, 0, true),
            leaf(1, 0, 1, false),
            leaf(1, 1, 0, true),
            leaf(1, 1, 1, true),
        ];
        let ab = overlay(&a, &b);
        let ba = overlay(&b, &a);
        for o in [&ab, &ba] {
            assert_eq!(o.len(), 4);
            assert_eq!(success_units(o, 1), 3);
        }
        assert_eq!(success_units(&a, 1), 4);
        assert_eq!(
            covering(&by_position(&a), 2, 3, 3, false),
            Some(label(true))
        );
        assert_eq!(covering(&by_position(&a), 0, 0, 0, true), None);
    }

    #[test]
    fn bad_settings_are_refused() {
        let af = Airframe::nominal();
        let nominal = nominal_truth(&af);
        let settings = RobustSettings {
            truth: quick(),
            interior_samples: MAX_INTERIOR_SAMPLES + 1,
            seed: 0,
        };
        assert!(matches!(
            compute(&nominal, &ParameterBox::exact(), &settings, &|_, _| {}),
            Err(RobustError::Settings(_))
        ));
    }
}
