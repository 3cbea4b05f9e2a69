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
use perch_shared::sim::{self, SimSettings};
use rayon::prelude::*;
use serde::Serialize;

mod boundary;
pub mod plot;
pub mod report;
pub mod robust;

pub use boundary::{BackwardCheck, BoundarySide, BoundaryStretch, backward_trajectory};
use boundary::{boundary_stretches, check_lower_boundary};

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

/// Refuses a fixed grid range that is not finite and ordered, and settings whose finest
/// grid would be out of range.
fn check_settings(settings: &TruthSettings, fixed: Option<FixedGrid>) -> Result<(), TruthError> {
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
    Ok(())
}

/// The perched equilibrium, refused unless it is exponentially stable and safe within its
/// settle box.
fn perched_equilibrium(
    af: &Airframe,
    sim_settings: &SimSettings,
) -> Result<Equilibrium, TruthError> {
    let eq = model::equilibrium(af).map_err(TruthError::Model)?;
    if !eq.is_exponentially_stable() {
        return Err(TruthError::Unstable {
            q_a_deg: eq.q_a_rad / RAD_PER_DEG,
        });
    }
    if !sim::settle_region_is_safe(af, &eq, sim_settings) {
        return Err(TruthError::SettleBoxUnsafe);
    }
    Ok(eq)
}

/// What the truth's steps share: the airframe, its equilibrium, the settings and the
/// progress sink.
struct Judge<'a> {
    af: &'a Airframe,
    eq: &'a Equilibrium,
    settings: &'a TruthSettings,
    progress: Progress<'a>,
}

/// The quadtree after refinement.
struct Refined {
    cells: Vec<Cell>,
    levels: Vec<LevelReport>,
    converged: bool,
    /// The finest level refined.
    level: u32,
    /// Trajectories simulated, the base grid's included.
    simulated: usize,
}

impl Judge<'_> {
    /// The cells `todo` (level, i, j) of `grid`, each judged by simulating its centre.
    fn evaluate(&self, grid: &GridSpec, todo: &[(u32, u32, u32)]) -> Vec<Cell> {
        evaluate(
            self.af,
            self.eq,
            &self.settings.sim,
            grid,
            todo,
            self.progress,
        )
    }

    /// The base grid, its pitch-rate range grown (unless `fixed`) until no successful cell
    /// touches its edges or `max_expansions` is reached: the cells and the trajectories
    /// simulated, every growth's included.
    fn base_grid(&self, grid: &mut GridSpec, fixed: bool) -> (Vec<Cell>, usize) {
        let base = self.settings.base_cells;
        let mut simulated = 0;
        let mut cells;
        let mut expansions = 0;
        loop {
            let todo: Vec<_> = (0..base as u32)
                .flat_map(|i| (0..base as u32).map(move |j| (0, i, j)))
                .collect();
            cells = self.evaluate(grid, &todo);
            simulated += cells.len();
            let top = cells
                .iter()
                .any(|c| c.j as usize == base - 1 && c.label == CellLabel::Success);
            let bottom = cells
                .iter()
                .any(|c| c.j == 0 && c.label == CellLabel::Success);
            let max_expansions = if fixed {
                0
            } else {
                self.settings.max_expansions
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
        (cells, simulated)
    }

    /// Level after level, the leaves on the success boundary split in four and their
    /// children simulated, until the area changes by less than `rel_tolerance` (after
    /// `min_levels`) or `max_levels` is reached.
    fn refine(&self, grid: &GridSpec, mut cells: Vec<Cell>, mut simulated: usize) -> Refined {
        let settings = self.settings;
        let base = settings.base_cells;
        let mut levels = vec![LevelReport {
            level: 0,
            simulated,
            area_deg2_per_s: area(&cells, grid),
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
            let children = self.evaluate(grid, &todo);
            simulated += children.len();
            keep.extend(children);
            cells = keep;
            level += 1;
            let a = area(&cells, grid);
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
        Refined {
            cells,
            levels,
            converged,
            level,
            simulated,
        }
    }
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
    check_settings(settings, fixed)?;
    let t0 = Instant::now();
    let eq = perched_equilibrium(af, &settings.sim)?;
    let mut timings = Timings {
        equilibrium_s: t0.elapsed().as_secs_f64(),
        ..Timings::default()
    };

    let t1 = Instant::now();
    let judge = Judge {
        af,
        eq: &eq,
        settings,
        progress,
    };
    let limit_deg = af.kinematic_limit_rad() / RAD_PER_DEG;
    let mut grid = GridSpec {
        q_a_deg: fixed.map_or((90.0, limit_deg), |f| f.q_a_deg),
        q_a_dot_deg_s: fixed.map_or(settings.q_a_dot_range_deg_s, |f| f.q_a_dot_deg_s),
        base_cells: settings.base_cells,
        levels: 0,
        finest_cell: (0.0, 0.0),
    };
    let (cells, simulated) = judge.base_grid(&mut grid, fixed.is_some());
    if !cells.iter().any(|c| c.label == CellLabel::Success) {
        return Err(TruthError::Empty);
    }
    let Refined {
        cells,
        levels,
        converged,
        level,
        simulated,
    } = judge.refine(&grid, cells, simulated);
    grid.levels = level;
    grid.finest_cell = grid.cell_size(level);
    timings.grid_s = t1.elapsed().as_secs_f64();

    let t2 = Instant::now();
    let painted = Painted::new(&cells, settings.base_cells, level);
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
