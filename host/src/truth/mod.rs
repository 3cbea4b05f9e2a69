//! The true region of attraction: the touchdown states whose trajectory under the true
//! (non-polynomial) dynamics reaches the perched equilibrium without violating Table II.
//!
//! A quadtree over (q_A, q̇_A): a base grid of cells, each judged by simulating its centre with
//! the error-controlled integrator of `perch_shared::sim`; cells on the boundary between
//! success and failure are split in four and their children simulated, level after level,
//! until the area changes by less than the tolerance between two levels. The lower boundary
//! is cross-checked against the backward trajectory from (90°, 0), as in the paper.
//!
//! It is the referee of every certified funnel, so it never guesses: an undecided trajectory
//! counts as a failure and is reported.

use std::time::Instant;

use perch_shared::model::{self, Airframe, Constraint, Equilibrium, ModelError, RAD_PER_DEG};
use perch_shared::sim::{self, Direction, SimSettings};
use rayon::prelude::*;
use serde::Serialize;

pub mod plot;
pub mod report;
pub mod robust;

/// Settings of the truth computation; every field has a documented default.
#[derive(Debug, Clone)]
pub struct TruthSettings {
    /// Cells of the base grid along each axis (default 64).
    pub base_cells: usize,
    /// Most refinement levels below the base grid (default 7: a finest cell is 1/128 of a
    /// base cell along each axis).
    pub max_levels: u32,
    /// Fewest refinement levels before convergence may be declared (default 3: a single
    /// small change between two coarse levels can be a coincidence of cancelling errors).
    pub min_levels: u32,
    /// Converged when the area changes by less than this fraction between two levels
    /// (default 0.005 = 0.5 %). The change bounds the error of the coarser level; the
    /// finer level's error is about half of it.
    pub rel_tolerance: f64,
    /// Initial pitch-rate range (deg/s, default −240 to 120). Grown by half its span on a
    /// side where successful cells touch the edge, up to `max_expansions` times.
    pub q_a_dot_range_deg_s: (f64, f64),
    /// How often the pitch-rate range may grow (default 6).
    pub max_expansions: u32,
    /// The integrator.
    pub sim: SimSettings,
}

impl Default for TruthSettings {
    fn default() -> Self {
        Self {
            base_cells: 64,
            max_levels: 7,
            min_levels: 3,
            rel_tolerance: 0.005,
            q_a_dot_range_deg_s: (-240.0, 120.0),
            max_expansions: 6,
            sim: SimSettings::default(),
        }
    }
}

/// What a cell's centre did: the shared truth outcome ([`perch_shared::sim::Fate`]), written
/// to `labels.csv` as its label.
pub use perch_shared::sim::Fate as CellLabel;

/// A cell label's code in the painted finest grid (0 is "no leaf").
fn label_code(label: CellLabel) -> u8 {
    match label {
        CellLabel::Success => 1,
        CellLabel::Failed(c) => 2 + c as u8,
        CellLabel::Undecided => 250,
    }
}

/// The cell label of a code of the painted grid, `None` for "no leaf".
fn label_of_code(code: u8) -> Option<CellLabel> {
    match code {
        1 => Some(CellLabel::Success),
        250 => Some(CellLabel::Undecided),
        c if c >= 2 => Constraint::ALL
            .get(usize::from(c - 2))
            .map(|&k| CellLabel::Failed(k)),
        _ => None,
    }
}

/// One leaf of the quadtree: cell `(i, j)` of the grid at `level` (column i along q_A).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Cell {
    /// Refinement level (0 = base grid).
    pub level: u32,
    /// Column index at that level.
    pub i: u32,
    /// Row index at that level.
    pub j: u32,
    /// Its centre's fate.
    pub label: CellLabel,
}

/// The grid the quadtree lives on, in degrees and deg/s.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct GridSpec {
    /// Pitch range (deg): 90° (nose on the wall) to the straight-leg limit.
    pub q_a_deg: (f64, f64),
    /// Pitch-rate range (deg/s), after any growth.
    pub q_a_dot_deg_s: (f64, f64),
    /// Base cells per axis.
    pub base_cells: usize,
    /// Levels refined.
    pub levels: u32,
    /// Finest cell size (deg, deg/s).
    pub finest_cell: (f64, f64),
}

impl GridSpec {
    fn cell_size(&self, level: u32) -> (f64, f64) {
        let n = (self.base_cells as f64) * f64::from(1u32 << level);
        (
            (self.q_a_deg.1 - self.q_a_deg.0) / n,
            (self.q_a_dot_deg_s.1 - self.q_a_dot_deg_s.0) / n,
        )
    }

    /// Centre of a cell (deg, deg/s).
    pub fn centre(&self, level: u32, i: u32, j: u32) -> (f64, f64) {
        let (dq, dr) = self.cell_size(level);
        (
            self.q_a_deg.0 + (f64::from(i) + 0.5) * dq,
            self.q_a_dot_deg_s.0 + (f64::from(j) + 0.5) * dr,
        )
    }
}

/// One refinement level's account.
#[derive(Debug, Clone, Serialize)]
pub struct LevelReport {
    /// The level.
    pub level: u32,
    /// Trajectories simulated at this level.
    pub simulated: usize,
    /// Area of the successful leaves after this level (deg²/s).
    pub area_deg2_per_s: f64,
    /// Relative change from the previous level.
    pub rel_change: Option<f64>,
}

/// What lies across a stretch of the ROA boundary, on its failing side.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum BoundarySide {
    /// Cells that fail with this constraint (off the grid along q_A: the nose below 90°, the
    /// tail beyond the straight-leg limit).
    Constraint(Constraint),
    /// Undecided cells.
    Undecided,
    /// The edge of the rate range.
    GridEdge,
}

impl BoundarySide {
    /// The name in `truth.json`: the constraint's label, `undecided` or `grid_edge`.
    pub fn label(self) -> &'static str {
        match self {
            BoundarySide::Constraint(c) => c.label(),
            BoundarySide::Undecided => CellLabel::Undecided.label(),
            BoundarySide::GridEdge => "grid_edge",
        }
    }

    /// The side a neighbouring leaf's label makes (`None` for a successful one).
    fn of_label(label: CellLabel) -> Option<Self> {
        match label {
            CellLabel::Success => None,
            CellLabel::Failed(c) => Some(BoundarySide::Constraint(c)),
            CellLabel::Undecided => Some(BoundarySide::Undecided),
        }
    }

    /// The constraint, if the side is one.
    pub fn constraint(self) -> Option<Constraint> {
        match self {
            BoundarySide::Constraint(c) => Some(c),
            BoundarySide::Undecided | BoundarySide::GridEdge => None,
        }
    }
}

impl std::fmt::Display for BoundarySide {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.label())
    }
}

impl Serialize for BoundarySide {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.label())
    }
}

/// Which constraint bounds a share of the ROA boundary.
#[derive(Debug, Clone, Serialize)]
pub struct BoundaryStretch {
    /// What is on the failing side (written as its label).
    pub constraint: BoundarySide,
    /// Share of the boundary's length, measured in finest-cell edges.
    pub share: f64,
    /// Pitch extent of this stretch (deg).
    pub q_a_deg: (f64, f64),
    /// Pitch-rate extent of this stretch (deg/s).
    pub q_a_dot_deg_s: (f64, f64),
}

/// The lower boundary against the backward trajectory from (90°, 0).
#[derive(Debug, Clone, Serialize)]
pub struct BackwardCheck {
    /// Finest-grid columns where the lowest successful cell sits on a nose failure.
    pub columns_compared: usize,
    /// Largest distance between the grid's lower boundary and the range of rates the
    /// backward trajectory takes over the same column (deg/s).
    pub max_gap_deg_s: f64,
    /// The same, in finest cells.
    pub max_gap_cells: f64,
}

/// Wall-clock time per phase (s).
#[derive(Debug, Clone, Default, Serialize)]
pub struct Timings {
    /// Equilibrium and linearisation.
    pub equilibrium_s: f64,
    /// Base grid, range growth and refinement.
    pub grid_s: f64,
    /// Backward trajectory and cross-check.
    pub backward_s: f64,
}

/// The true ROA of one airframe.
#[derive(Debug, Clone)]
pub struct Truth {
    /// The airframe (SI).
    pub airframe: Airframe,
    /// The perched equilibrium.
    pub equilibrium: Equilibrium,
    /// The grid.
    pub grid: GridSpec,
    /// Leaves of the quadtree.
    pub cells: Vec<Cell>,
    /// Converged area (deg²/s).
    pub area_deg2_per_s: f64,
    /// Per level.
    pub levels: Vec<LevelReport>,
    /// True when the tolerance was met before `max_levels`.
    pub converged: bool,
    /// Bounding constraints.
    pub boundary: Vec<BoundaryStretch>,
    /// Backward trajectory from (90°, 0), in (deg, deg/s).
    pub backward: Vec<[f64; 2]>,
    /// Cross-check of the lower boundary.
    pub backward_check: BackwardCheck,
    /// Trajectories simulated in all.
    pub simulated: usize,
    /// Cells whose trajectory was undecided.
    pub undecided: usize,
    /// Time per phase.
    pub timings: Timings,
}

/// Why the truth could not be computed.
#[derive(Debug, thiserror::Error)]
pub enum TruthError {
    /// The model refused the airframe.
    #[error("model: {0}")]
    Model(ModelError),
    /// The equilibrium is not exponentially stable.
    #[error("the perched equilibrium at {q_a_deg:.3}° is not exponentially stable")]
    Unstable {
        /// Where it is.
        q_a_deg: f64,
    },
    /// A constraint is violated right next to the equilibrium.
    #[error(
        "a constraint is violated within the settle box around the equilibrium: the perched state is not robustly safe"
    )]
    SettleBoxUnsafe,
    /// No starting state perched at all.
    #[error("no simulated touchdown perched: the true ROA is empty at this resolution")]
    Empty,
    /// Settings out of range.
    #[error("invalid truth settings: {0}")]
    Settings(String),
}

/// A sink for progress: (cells done, cells in this batch, level).
pub type Progress<'a> = &'a (dyn Fn(usize, usize, u32) + Sync);

fn simulate_cell(
    af: &Airframe,
    eq: &Equilibrium,
    s: &SimSettings,
    centre: (f64, f64),
) -> CellLabel {
    let x = [centre.0 * RAD_PER_DEG, centre.1 * RAD_PER_DEG];
    sim::simulate(af, eq, x, s, |_, _| {}).fate()
}

fn evaluate(
    af: &Airframe,
    eq: &Equilibrium,
    s: &SimSettings,
    grid: &GridSpec,
    todo: &[(u32, u32, u32)],
    progress: Progress<'_>,
) -> Vec<Cell> {
    let done = std::sync::atomic::AtomicUsize::new(0);
    let total = todo.len();
    todo.par_iter()
        .map(|&(level, i, j)| {
            let label = simulate_cell(af, eq, s, grid.centre(level, i, j));
            let n = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            if n.is_multiple_of(256) || n == total {
                progress(n, total, level);
            }
            Cell { level, i, j, label }
        })
        .collect()
}

/// Labels painted at one resolution: each leaf covers its block of finest cells.
struct Painted {
    n: usize,
    codes: Vec<u8>,
}

impl Painted {
    fn new(cells: &[Cell], base: usize, level: u32) -> Self {
        let n = base << level;
        let mut codes = vec![0u8; n * n];
        for c in cells {
            let span = 1usize << (level - c.level.min(level));
            let (i0, j0) = (c.i as usize * span, c.j as usize * span);
            for i in i0..i0 + span {
                codes[i * n + j0..i * n + j0 + span].fill(label_code(c.label));
            }
        }
        Self { n, codes }
    }

    fn get(&self, i: i64, j: i64) -> Option<CellLabel> {
        if i < 0 || j < 0 || i >= self.n as i64 || j >= self.n as i64 {
            return None;
        }
        label_of_code(self.codes[i as usize * self.n + j as usize])
    }
}

fn area(cells: &[Cell], grid: &GridSpec) -> f64 {
    cells
        .iter()
        .filter(|c| c.label == CellLabel::Success)
        .map(|c| {
            let (dq, dr) = grid.cell_size(c.level);
            dq * dr
        })
        .sum()
}

/// A grid range fixed in advance (deg, deg/s), shared by several truths so that their cells
/// coincide: the pitch-rate range does not grow.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixedGrid {
    /// Pitch range (deg).
    pub q_a_deg: (f64, f64),
    /// Pitch-rate range (deg/s).
    pub q_a_dot_deg_s: (f64, f64),
}

impl FixedGrid {
    /// The range of an existing truth's grid (after its growth).
    pub fn of(truth: &Truth) -> Self {
        Self {
            q_a_deg: truth.grid.q_a_deg,
            q_a_dot_deg_s: truth.grid.q_a_dot_deg_s,
        }
    }
}

/// Computes the true ROA of `af`.
pub fn compute(
    af: &Airframe,
    settings: &TruthSettings,
    progress: Progress<'_>,
) -> Result<Truth, TruthError> {
    compute_on(af, settings, None, progress)
}

/// Computes the true ROA of `af`, on the grid range `fixed` when given (then the pitch-rate
/// range never grows; a state beyond `af`'s straight-leg limit fails at once), else on the
/// range [`compute`] chooses. The same airframe on its own truth's [`FixedGrid`] gives that
/// truth's cells exactly.
pub fn compute_on(
    af: &Airframe,
    settings: &TruthSettings,
    fixed: Option<FixedGrid>,
    progress: Progress<'_>,
) -> Result<Truth, TruthError> {
    if let Some(f) = fixed {
        let ordered = |(lo, hi): (f64, f64)| lo.is_finite() && hi.is_finite() && lo < hi;
        if !(ordered(f.q_a_deg) && ordered(f.q_a_dot_deg_s)) {
            return Err(TruthError::Settings(
                "a fixed grid range must be finite with lo < hi".into(),
            ));
        }
    }
    if settings.base_cells < 4 || settings.base_cells > 1024 || settings.max_levels > 10 {
        return Err(TruthError::Settings(
            "base_cells must be 4..=1024 and max_levels ≤ 10".into(),
        ));
    }
    if (settings.base_cells << settings.max_levels) > 16_384 {
        return Err(TruthError::Settings(
            "base_cells × 2^max_levels must be ≤ 16384".into(),
        ));
    }
    let t0 = Instant::now();
    let eq = model::equilibrium(af).map_err(TruthError::Model)?;
    if !eq.is_exponentially_stable() {
        return Err(TruthError::Unstable {
            q_a_deg: eq.q_a_rad / RAD_PER_DEG,
        });
    }
    if !sim::settle_region_is_safe(af, &eq, &settings.sim) {
        return Err(TruthError::SettleBoxUnsafe);
    }
    let mut timings = Timings {
        equilibrium_s: t0.elapsed().as_secs_f64(),
        ..Timings::default()
    };

    let t1 = Instant::now();
    let base = settings.base_cells;
    let limit_deg = af.kinematic_limit_rad() / RAD_PER_DEG;
    let mut grid = GridSpec {
        q_a_deg: fixed.map_or((90.0, limit_deg), |f| f.q_a_deg),
        q_a_dot_deg_s: fixed.map_or(settings.q_a_dot_range_deg_s, |f| f.q_a_dot_deg_s),
        base_cells: base,
        levels: 0,
        finest_cell: (0.0, 0.0),
    };
    let mut simulated = 0;
    // Base grid, grown until no successful cell touches the pitch-rate edges.
    let mut cells;
    let mut expansions = 0;
    loop {
        let todo: Vec<_> = (0..base as u32)
            .flat_map(|i| (0..base as u32).map(move |j| (0, i, j)))
            .collect();
        cells = evaluate(af, &eq, &settings.sim, &grid, &todo, progress);
        simulated += cells.len();
        let top = cells
            .iter()
            .any(|c| c.j as usize == base - 1 && c.label == CellLabel::Success);
        let bottom = cells
            .iter()
            .any(|c| c.j == 0 && c.label == CellLabel::Success);
        let max_expansions = if fixed.is_some() {
            0
        } else {
            settings.max_expansions
        };
        if !(top || bottom) || expansions >= max_expansions {
            break;
        }
        let span = grid.q_a_dot_deg_s.1 - grid.q_a_dot_deg_s.0;
        if bottom {
            grid.q_a_dot_deg_s.0 -= 0.5 * span;
        }
        if top {
            grid.q_a_dot_deg_s.1 += 0.5 * span;
        }
        expansions += 1;
    }
    if !cells.iter().any(|c| c.label == CellLabel::Success) {
        return Err(TruthError::Empty);
    }
    let mut levels = vec![LevelReport {
        level: 0,
        simulated,
        area_deg2_per_s: area(&cells, &grid),
        rel_change: None,
    }];
    let mut converged = false;
    let mut level = 0;
    while level < settings.max_levels {
        let painted = Painted::new(&cells, base, level);
        let mut keep = Vec::with_capacity(cells.len());
        let mut todo = Vec::new();
        for c in &cells {
            if on_boundary(&painted, c, level) {
                for (ci, cj) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                    todo.push((c.level + 1, 2 * c.i + ci, 2 * c.j + cj));
                }
            } else {
                keep.push(*c);
            }
        }
        let children = evaluate(af, &eq, &settings.sim, &grid, &todo, progress);
        simulated += children.len();
        keep.extend(children);
        cells = keep;
        level += 1;
        let a = area(&cells, &grid);
        let prev = levels.last().map(|l| l.area_deg2_per_s).unwrap_or(a);
        let rel_change = (a - prev).abs() / a.max(f64::MIN_POSITIVE);
        levels.push(LevelReport {
            level,
            simulated: todo.len(),
            area_deg2_per_s: a,
            rel_change: Some(rel_change),
        });
        if level >= settings.min_levels && rel_change < settings.rel_tolerance {
            converged = true;
            break;
        }
    }
    grid.levels = level;
    grid.finest_cell = grid.cell_size(level);
    timings.grid_s = t1.elapsed().as_secs_f64();

    let t2 = Instant::now();
    let painted = Painted::new(&cells, base, level);
    let boundary = boundary_stretches(&painted, &grid);
    let backward = backward_trajectory(af, &settings.sim, &grid);
    let backward_check = check_lower_boundary(&painted, &grid, &backward);
    timings.backward_s = t2.elapsed().as_secs_f64();

    let undecided = cells
        .iter()
        .filter(|c| c.label == CellLabel::Undecided)
        .count();
    Ok(Truth {
        airframe: *af,
        equilibrium: eq,
        area_deg2_per_s: area(&cells, &grid),
        grid,
        cells,
        levels,
        converged,
        boundary,
        backward,
        backward_check,
        simulated,
        undecided,
        timings,
    })
}

/// A leaf is on the boundary when any painted cell in the ring around its block (at the
/// current resolution, diagonals included) differs from it in success. Leaves coarser than
/// the current level are checked too: a neighbour's refinement can bring the boundary to
/// them. Off the grid along q_A is a physical edge (the wall, the straight leg), not refined;
/// along q̇_A the range was grown to contain the ROA.
fn on_boundary(p: &Painted, c: &Cell, level: u32) -> bool {
    let span = 1i64 << (level - c.level);
    let (i0, j0) = (i64::from(c.i) * span, i64::from(c.j) * span);
    let me = c.label == CellLabel::Success;
    let differs = |i: i64, j: i64| p.get(i, j).is_some_and(|l| (l == CellLabel::Success) != me);
    (i0 - 1..=i0 + span).any(|i| differs(i, j0 - 1) || differs(i, j0 + span))
        || (j0..j0 + span).any(|j| differs(i0 - 1, j) || differs(i0 + span, j))
}

fn boundary_stretches(p: &Painted, grid: &GridSpec) -> Vec<BoundaryStretch> {
    use std::collections::BTreeMap;
    let (dq, dr) = grid.finest_cell;
    // Per constraint: edges, pitch extent, rate extent.
    type Stretch = (usize, (f64, f64), (f64, f64));
    // Keyed by the side's label: stretches of equal share stay in the order of their names.
    let mut by: BTreeMap<&'static str, (BoundarySide, Stretch)> = BTreeMap::new();
    let mut total = 0usize;
    for i in 0..p.n as i64 {
        for j in 0..p.n as i64 {
            if p.get(i, j) != Some(CellLabel::Success) {
                continue;
            }
            for (di, dj) in [(-1, 0), (1, 0), (0, -1), (0, 1)] {
                let side = match p.get(i + di, j + dj) {
                    Some(l) => match BoundarySide::of_label(l) {
                        Some(side) => side,
                        None => continue,
                    },
                    // Off the grid along q_A: the wall (nose) below 90°, the straight leg
                    // (the tail must leave the wall) beyond the limit.
                    None if di < 0 => BoundarySide::Constraint(Constraint::Nose),
                    None if di > 0 => BoundarySide::Constraint(Constraint::Tail),
                    None => BoundarySide::GridEdge,
                };
                let q = grid.q_a_deg.0 + (i as f64 + 0.5 + 0.5 * di as f64) * dq;
                let r = grid.q_a_dot_deg_s.0 + (j as f64 + 0.5 + 0.5 * dj as f64) * dr;
                let (_, e) = by
                    .entry(side.label())
                    .or_insert((side, (0, (q, q), (r, r))));
                e.0 += 1;
                e.1 = (e.1.0.min(q), e.1.1.max(q));
                e.2 = (e.2.0.min(r), e.2.1.max(r));
                total += 1;
            }
        }
    }
    let mut out: Vec<_> = by
        .into_iter()
        .map(|(_, (side, (count, q, r)))| BoundaryStretch {
            constraint: side,
            share: count as f64 / total.max(1) as f64,
            q_a_deg: q,
            q_a_dot_deg_s: r,
        })
        .collect();
    out.sort_by(|a, b| b.share.total_cmp(&a.share));
    out
}

/// The backward trajectory from (90°, 0): the states that reach the wall exactly at rest.
/// Everything below it hits the nose (paper, Fig. 5). Returned in (deg, deg/s).
pub fn backward_trajectory(af: &Airframe, s: &SimSettings, grid: &GridSpec) -> Vec<[f64; 2]> {
    let mut path = Vec::new();
    let limit = af.kinematic_limit_rad();
    let floor = grid.q_a_dot_deg_s.0 * RAD_PER_DEG;
    sim::trace(
        af,
        [core::f64::consts::FRAC_PI_2, 0.0],
        Direction::Backward,
        &SimSettings {
            max_time_s: 10.0,
            ..*s
        },
        |x| x[1] < floor || x[0] > limit - 1e-6 || x[1] > 0.0,
        |_, x| path.push([x[0] / RAD_PER_DEG, x[1] / RAD_PER_DEG]),
    );
    path
}

fn check_lower_boundary(p: &Painted, grid: &GridSpec, backward: &[[f64; 2]]) -> BackwardCheck {
    let (dq, dr) = grid.finest_cell;
    let mut compared = 0;
    let mut worst: f64 = 0.0;
    for i in 0..p.n as i64 {
        let Some(j) = (0..p.n as i64).find(|&j| p.get(i, j) == Some(CellLabel::Success)) else {
            continue;
        };
        if p.get(i, j - 1) != Some(CellLabel::Failed(Constraint::Nose)) {
            continue;
        }
        // Over the column's width the backward trajectory spans a range of rates (wide where
        // it is steep); the grid's boundary (between the centres of the failing and the
        // successful cell) is compared with that range.
        let q_left = grid.q_a_deg.0 + i as f64 * dq;
        let (Some(a), Some(b)) = (
            interpolate_rate(backward, q_left),
            interpolate_rate(backward, q_left + dq),
        ) else {
            continue;
        };
        let r_grid = grid.q_a_dot_deg_s.0 + j as f64 * dr;
        let gap = if r_grid < a.min(b) {
            a.min(b) - r_grid
        } else if r_grid > a.max(b) {
            r_grid - a.max(b)
        } else {
            0.0
        };
        worst = worst.max(gap);
        compared += 1;
    }
    BackwardCheck {
        columns_compared: compared,
        max_gap_deg_s: worst,
        max_gap_cells: worst / dr,
    }
}

/// q̇ of a polyline (deg, deg/s) at pitch `q`, on its first pass through `q`.
fn interpolate_rate(path: &[[f64; 2]], q: f64) -> Option<f64> {
    path.windows(2).find_map(|w| {
        let (a, b) = (w[0], w[1]);
        if (a[0] - q) * (b[0] - q) <= 0.0 && a[0] != b[0] {
            let t = (q - a[0]) / (b[0] - a[0]);
            Some(a[1] + t * (b[1] - a[1]))
        } else {
            None
        }
    })
}
