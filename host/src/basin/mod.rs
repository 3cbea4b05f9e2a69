//! Basin synthesis: the touchdown states outside the proved funnel F whose true flow
//! provably reaches F safely, proved cell by cell and carried in the artifact
//! (`perch_shared::basin`, `docs/basin.md`).
//!
//! The search, which only chooses what to try (every cell it keeps was proved by
//! `perch_shared::basin::prove_cell`, the code `perch verify` re-runs):
//! 1. a fine grid of 2^depth × 2^depth cells over the z rectangle that holds the true ROA,
//!    tried first in coarse cells of 2^coarse fine cells per side;
//! 2. each cell is classified by the truth on a 5 × 5 sample of its states: no safe sample
//!    drops it, mixed samples split it (down to the minimum cell), cells inside F are F's;
//! 3. the remaining cells are ordered by the time their centre takes to reach F
//!    (a plain RK4 in z) and proved in bands of that time, one round per band, in parallel
//!    within a band: a round's cells may land in F or in the cells of earlier rounds;
//! 4. a cell that fails is split while above the minimum cell, and the split cells are
//!    tried in later rounds; passes repeat while they prove anything.
//!
//! A cell that is not proved is not in the basin; the unproved true-ROA area is reported.

use std::collections::HashMap;
use std::time::Instant;

use perch_shared::basin::{
    Basin, BasinCell, BasinRecord, CellOutcome, CellSettings, MAX_BASIN_CELLS, MAX_BASIN_DEPTH,
    MAX_ROUNDS, METHOD, RankedTarget, prove_cell,
};
use perch_shared::flow::{IVec, System};
use perch_shared::funnel::Funnel;
use perch_shared::model::RAD_PER_DEG;
use perch_shared::proof::InsideFunnel;
use rayon::prelude::*;

use crate::truth::{CellLabel, Truth};

mod report;
pub use report::{BasinOutcome, Coverage, coverage};

/// Settings of the synthesis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BasinSettings {
    /// log₂ of the fine cells per axis (default 9: 512).
    pub depth: u8,
    /// log₂ of the side of the first cells tried, in fine cells (default 5: a 16 × 16 grid).
    pub coarse_log2: u8,
    /// log₂ of the smallest cell's side, in fine cells (default 1).
    pub min_cell_log2: u8,
    /// How each cell is proved.
    pub cell: CellSettings,
    /// Width of a round's band of time to reach F (s, default 0.02).
    pub band_s: f64,
    /// Most passes over the cells (default 5). A pass splits each cell that failed once, so
    /// a candidate of the coarse size reaches the smallest only after
    /// `coarse_log2 − min_cell_log2 + 1` passes: fewer leave failed cells above the smallest
    /// size unproved (at coarse 4, two passes certified 4–27 % of the true area of three
    /// high-damping designs where four passes certify 76–91 %).
    pub max_passes: usize,
}

impl Default for BasinSettings {
    fn default() -> Self {
        Self {
            depth: 9,
            coarse_log2: 5,
            min_cell_log2: 1,
            cell: CellSettings::default(),
            band_s: 0.02,
            max_passes: 5,
        }
    }
}

/// Why no basin was synthesised.
#[derive(Debug, Clone, thiserror::Error)]
pub enum BasinError {
    /// The settings are out of range.
    #[error("invalid basin settings: {0}")]
    Settings(&'static str),
    /// The funnel has a parameter box (the integrator takes one airframe).
    #[error(
        "the funnel holds for a box of parameters, and the basin's integrator follows one airframe's flow; a basin over a parameter box is not built"
    )]
    ParameterBox,
    /// The truth holds no safe state to cover.
    #[error("the true ROA is empty: nothing to cover")]
    EmptyTruth,
    /// The funnel with the basin is not a valid artifact.
    #[error("{0}")]
    Artifact(#[from] perch_shared::funnel::FunnelError),
}

/// What the synthesis did.
#[derive(Debug, Clone)]
pub struct BasinReport {
    /// Cells tried (every attempt, split cells counted again).
    pub attempts: usize,
    /// Cells proved.
    pub proved: usize,
    /// Rounds used.
    pub rounds: u8,
    /// Cells at the minimum size that hold true-ROA states and were not proved, as boxes in
    /// (q_A °, q̇_A °/s) (their z boxes' corners mapped back), with their share of the truth.
    pub unproved: Vec<UnprovedCell>,
    /// Wall time (s).
    pub time_s: f64,
    /// Whether the cell capacity cut the synthesis short.
    pub capacity_reached: bool,
}

/// A cell with true-ROA states that no proof reached.
#[derive(Debug, Clone, Copy)]
pub struct UnprovedCell {
    /// Its centre in (q_A °, q̇_A °/s).
    pub centre_deg: [f64; 2],
    /// Why its last attempt failed.
    pub reason: CellOutcome,
}

/// The truth's labels by location: the leaf of the truth's quadtree at a state.
#[derive(Debug)]
pub struct TruthLookup<'a> {
    truth: &'a Truth,
    leaves: HashMap<(u32, u32, u32), CellLabel>,
}

impl<'a> TruthLookup<'a> {
    /// The lookup of `truth`'s leaves.
    pub fn new(truth: &'a Truth) -> Self {
        let leaves = truth
            .cells
            .iter()
            .map(|c| ((c.level, c.i, c.j), c.label))
            .collect();
        Self { truth, leaves }
    }

    /// The label of the truth's leaf at (q_A °, q̇_A °/s), `None` outside its grid.
    pub fn label(&self, q_deg: f64, r_deg: f64) -> Option<CellLabel> {
        let g = &self.truth.grid;
        let (q0, q1) = g.q_a_deg;
        let (r0, r1) = g.q_a_dot_deg_s;
        if !(q_deg >= q0 && q_deg < q1 && r_deg >= r0 && r_deg < r1) {
            return None;
        }
        for level in 0..=g.levels {
            let n = g.base_cells as f64 * f64::from(1u32 << level);
            let i = ((q_deg - q0) / (q1 - q0) * n) as u32;
            let j = ((r_deg - r0) / (r1 - r0) * n) as u32;
            if let Some(l) = self.leaves.get(&(level, i, j)) {
                return Some(*l);
            }
        }
        None
    }
}

/// The artifact's coordinates for the synthesis: the system, the map back to the pitch.
struct Frame<'a> {
    funnel: &'a Funnel,
    sys: System<'a>,
}

impl<'a> Frame<'a> {
    fn new(funnel: &'a Funnel) -> Self {
        let d = funnel.data();
        Self {
            funnel,
            sys: System {
                airframe: &d.header.airframe,
                coordinates: d.coordinates,
                y0: d.equilibrium,
                d: d.scaling,
            },
        }
    }

    /// (q_A °, q̇_A °/s) of the point z, if the map takes it.
    fn deg_of(&self, z: [f64; 2]) -> Option<[f64; 2]> {
        let d = self.funnel.data();
        let y = [
            d.equilibrium[0] + d.scaling[0] * z[0],
            d.equilibrium[1] + d.scaling[1] * z[1],
        ];
        let x = self.funnel.state_map().inverse(y)?;
        Some([x[0] / RAD_PER_DEG, x[1] / RAD_PER_DEG])
    }

    /// z of the state (q_A °, q̇_A °/s).
    fn z_of(&self, deg: [f64; 2]) -> Option<[f64; 2]> {
        let d = self.funnel.data();
        let y = self
            .funnel
            .state_map()
            .forward([deg[0] * RAD_PER_DEG, deg[1] * RAD_PER_DEG])?;
        Some([
            (y[0] - d.equilibrium[0]) / d.scaling[0],
            (y[1] - d.equilibrium[1]) / d.scaling[1],
        ])
    }
}

/// A cell waiting for a proof.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    i: u32,
    j: u32,
    size_log2: u8,
    /// The centre's time to reach F (s).
    time_to_f: f64,
}

/// The truth's verdict on a cell, from a 5 × 5 sample of its states.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Sampled {
    AllSafe,
    Mixed,
    NoneSafe,
}

const SAMPLES: usize = 5;
/// RK4 step of the time-to-F estimate (s) and its limit.
const ESTIMATE_STEP_S: f64 = 0.002;
/// How far the centre's simulation looks for F, in horizons of the cell proof (a slow
/// design's far cells reach F only through the cells proved before them).
const ORDER_HORIZONS: f64 = 4.0;
/// A band of time to F is at least this fraction of its start time wide.
const BAND_FRACTION: f64 = 0.02;

fn sample_cell(frame: &Frame<'_>, truth: &TruthLookup<'_>, b: &IVec) -> Sampled {
    let (mut safe, mut unsafe_) = (0, 0);
    for a in 0..SAMPLES {
        for c in 0..SAMPLES {
            let t = |k: usize| (k as f64 + 0.5) / SAMPLES as f64;
            let z = [
                b[0].lo() + t(a) * b[0].width(),
                b[1].lo() + t(c) * b[1].width(),
            ];
            let label = frame.deg_of(z).and_then(|deg| truth.label(deg[0], deg[1]));
            match label {
                Some(CellLabel::Success) => safe += 1,
                _ => unsafe_ += 1,
            }
        }
    }
    match (safe, unsafe_) {
        (_, 0) => Sampled::AllSafe,
        (0, _) => Sampled::NoneSafe,
        _ => Sampled::Mixed,
    }
}

/// Time for the point z to enter F under a plain RK4 (s), `None` past `horizon`.
fn time_to_funnel(frame: &Frame<'_>, z0: [f64; 2], horizon: f64) -> Option<f64> {
    let inside = |z: [f64; 2]| {
        frame.deg_of(z).is_some_and(|d| {
            frame
                .funnel
                .inside_funnel([d[0] * RAD_PER_DEG, d[1] * RAD_PER_DEG])
        })
    };
    let f = |z: [f64; 2]| frame.sys.field_at(z);
    let mut z = z0;
    let mut t = 0.0;
    let h = ESTIMATE_STEP_S;
    while t <= horizon {
        if inside(z) {
            return Some(t);
        }
        let k1 = f(z)?;
        let k2 = f([z[0] + 0.5 * h * k1[0], z[1] + 0.5 * h * k1[1]])?;
        let k3 = f([z[0] + 0.5 * h * k2[0], z[1] + 0.5 * h * k2[1]])?;
        let k4 = f([z[0] + h * k3[0], z[1] + h * k3[1]])?;
        for k in 0..2 {
            z[k] += h / 6.0 * (k1[k] + 2.0 * k2[k] + 2.0 * k3[k] + k4[k]);
        }
        t += h;
    }
    None
}

/// Share of the true area left outside the region on each side of each axis: the map to
/// leg-angle coordinates stretches the rate without bound at the straight leg, so a region
/// that held every safe state would be mostly empty there.
const REGION_TAIL: f64 = 0.002;

/// The z rectangle that holds the truth's safe cells (their centres mapped), but for
/// `REGION_TAIL` of their area on each side of each axis, padded by 5 %.
fn region_of(frame: &Frame<'_>, truth: &Truth) -> Option<[[f64; 2]; 2]> {
    let g = &truth.grid;
    let mut points: Vec<([f64; 2], f64)> = Vec::new();
    for c in truth.cells.iter().filter(|c| c.label == CellLabel::Success) {
        let n = g.base_cells as f64 * f64::from(1u32 << c.level);
        let area = (g.q_a_deg.1 - g.q_a_deg.0) / n * (g.q_a_dot_deg_s.1 - g.q_a_dot_deg_s.0) / n;
        let (q, r) = g.centre(c.level, c.i, c.j);
        if let Some(z) = frame.z_of([q, r]) {
            points.push((z, area));
        }
    }
    let total: f64 = points.iter().map(|p| p.1).sum();
    if total.is_nan() || total <= 0.0 {
        return None;
    }
    let mut bounds = [[0.0; 2]; 2];
    for (k, slot) in bounds.iter_mut().enumerate() {
        points.sort_by(|a, b| a.0[k].total_cmp(&b.0[k]));
        let quantile = |share: f64| {
            let mut acc = 0.0;
            for (z, a) in &points {
                acc += a;
                if acc >= share * total {
                    return z[k];
                }
            }
            points.last().map_or(0.0, |p| p.0[k])
        };
        let (lo, hi) = (quantile(REGION_TAIL), quantile(1.0 - REGION_TAIL));
        let pad = 0.05 * (hi - lo);
        *slot = [lo - pad, hi + pad];
    }
    if !(bounds[0][0] < bounds[0][1] && bounds[1][0] < bounds[1][1]) {
        return None;
    }
    Some(bounds)
}

/// The horizon a cell is given: its centre's time to F, half as much again, and 0.1 s (a set
/// that has not landed by then is not going to; the settings' horizon caps it).
fn horizon_for(time_to_f: f64) -> f64 {
    1.5 * time_to_f + 0.1
}

/// What the search holds fixed: the settings, the coordinates, the truth, the grid, F.
struct Search<'a> {
    s: &'a BasinSettings,
    frame: Frame<'a>,
    lookup: TruthLookup<'a>,
    grid: Basin,
    inside_f: InsideFunnel<'a>,
}

/// What the search has found so far.
struct Found {
    ranks: Vec<u8>,
    proved: Vec<BasinCell>,
    unproved: Vec<UnprovedCell>,
    attempts: usize,
    round: u8,
    capacity_reached: bool,
}

impl Search<'_> {
    fn cell_box(&self, (i, j, size_log2): (u32, u32, u8)) -> IVec {
        self.grid.fine_box(i, j, 1u32 << size_log2)
    }

    /// Worth trying: not inside F, and some sampled state of it truly perches.
    fn worth_trying(&self, cell: (u32, u32, u8)) -> bool {
        let b = self.cell_box(cell);
        !self.inside_f.holds(&b) && sample_cell(&self.frame, &self.lookup, &b) != Sampled::NoneSafe
    }

    /// The coarse cells worth trying, mixed ones split down to the minimum.
    fn classify(&self) -> Vec<(u32, u32, u8)> {
        let s = self.s;
        let n = self.grid.fine_per_axis();
        let coarse = 1u32 << s.coarse_log2;
        let mut todo: Vec<(u32, u32, u8)> = (0..n / coarse)
            .flat_map(|a| (0..n / coarse).map(move |b| (a * coarse, b * coarse, s.coarse_log2)))
            .collect();
        let mut candidates = Vec::new();
        while let Some(cell) = todo.pop() {
            let b = self.cell_box(cell);
            if self.inside_f.holds(&b) {
                continue;
            }
            match sample_cell(&self.frame, &self.lookup, &b) {
                // A coarse cell's 25 samples may all miss a sliver of the true ROA: split it
                // once to look closer; a smaller cell with no safe sample is dropped.
                Sampled::NoneSafe if cell.2 == s.coarse_log2 && cell.2 > s.min_cell_log2 => {
                    todo.extend(quarters(cell));
                }
                Sampled::NoneSafe => {}
                Sampled::AllSafe => candidates.push(cell),
                Sampled::Mixed if cell.2 == s.min_cell_log2 => candidates.push(cell),
                Sampled::Mixed => todo.extend(quarters(cell)),
            }
        }
        candidates
    }

    /// The cells whose centre reaches F within [`ORDER_HORIZONS`] horizons, with that time.
    /// A cell farther than one horizon from F is still worth ordering: by its band, the cells
    /// between it and F may be proved, and its proof needs only reach them within a horizon.
    fn estimate(&self, cells: Vec<(u32, u32, u8)>) -> Vec<Candidate> {
        cells
            .into_par_iter()
            .filter_map(|(i, j, size_log2)| {
                let b = self.cell_box((i, j, size_log2));
                let c = [b[0].midpoint(), b[1].midpoint()];
                let t = time_to_funnel(&self.frame, c, ORDER_HORIZONS * self.s.cell.horizon_s)?;
                Some(Candidate {
                    i,
                    j,
                    size_log2,
                    time_to_f: t,
                })
            })
            .collect()
    }

    /// One pass over `waiting` in bands of time to F, a round per band that proves anything;
    /// returns the cells that failed, with how.
    fn pass(&self, waiting: &mut [Candidate], found: &mut Found) -> Vec<(Candidate, CellOutcome)> {
        waiting.sort_by(|a, b| a.time_to_f.total_cmp(&b.time_to_f));
        let mut failed = Vec::new();
        let mut k = 0;
        // Once the artifact's capacity is full, nothing more could be kept: stop trying.
        while k < waiting.len() && found.round < MAX_ROUNDS && !found.capacity_reached {
            // Bands widen with the time to F (2 % of it past 1 s), so that a slow design's
            // far cells do not run out of rounds.
            let t = waiting[k].time_to_f;
            let band_end = t + self.s.band_s.max(BAND_FRACTION * t);
            let end = waiting[k..]
                .iter()
                .position(|c| c.time_to_f > band_end)
                .map_or(waiting.len(), |p| k + p);
            let band = &waiting[k..end];
            let target = RankedTarget {
                funnel: self.inside_f,
                grid: &self.grid,
                ranks: &found.ranks,
                round: found.round,
            };
            let outcomes: Vec<CellOutcome> = band
                .par_iter()
                .map(|c| {
                    let b = self.cell_box((c.i, c.j, c.size_log2));
                    prove_cell(
                        &self.frame.sys,
                        &target,
                        &b,
                        &self.s.cell,
                        horizon_for(c.time_to_f),
                    )
                })
                .collect();
            found.attempts += band.len();
            let mut any = false;
            for (c, o) in band.iter().zip(outcomes) {
                if !o.is_reached() {
                    failed.push((*c, o));
                } else if found.proved.len() == MAX_BASIN_CELLS {
                    found.capacity_reached = true;
                } else {
                    any = true;
                    let cell = BasinCell {
                        i: c.i as u16,
                        j: c.j as u16,
                        size_log2: c.size_log2,
                        round: found.round,
                    };
                    self.grid.mark_rank(&mut found.ranks, &cell);
                    found.proved.push(cell);
                }
            }
            if any {
                found.round += 1;
            }
            k = end;
        }
        failed
    }

    /// The next pass's cells: the quarters of failed cells above the minimum size, and the
    /// smallest failed ones again when this pass proved anything (a grown target may take
    /// them) and they did not fail on safety; the rest are reported unproved.
    fn split(
        &self,
        failed: Vec<(Candidate, CellOutcome)>,
        progressed: bool,
        found: &mut Found,
    ) -> Vec<(u32, u32, u8)> {
        let mut next = Vec::new();
        for (c, o) in failed {
            let cell = (c.i, c.j, c.size_log2);
            if c.size_log2 > self.s.min_cell_log2 {
                next.extend(quarters(cell).into_iter().filter(|q| self.worth_trying(*q)));
            } else if progressed && !matches!(o, CellOutcome::Failed(_)) {
                next.push(cell);
            } else {
                self.report_unproved(cell, o, found);
            }
        }
        next
    }

    fn report_unproved(&self, cell: (u32, u32, u8), reason: CellOutcome, found: &mut Found) {
        let b = self.cell_box(cell);
        if let Some(centre_deg) = self.frame.deg_of([b[0].midpoint(), b[1].midpoint()]) {
            found.unproved.push(UnprovedCell { centre_deg, reason });
        }
    }
}

/// The four quarters of a cell.
fn quarters((i, j, size_log2): (u32, u32, u8)) -> [(u32, u32, u8); 4] {
    let h = 1u32 << size_log2.saturating_sub(1);
    let q = size_log2.saturating_sub(1);
    [(i, j, q), (i + h, j, q), (i, j + h, q), (i + h, j + h, q)]
}

/// Proves the basin of `funnel` (proved, on one airframe) against `truth`.
pub fn synthesize(
    funnel: &Funnel,
    truth: &Truth,
    settings: &BasinSettings,
) -> Result<(Basin, BasinReport), BasinError> {
    let start = Instant::now();
    let s = settings;
    if s.depth > MAX_BASIN_DEPTH || s.coarse_log2 > s.depth || s.min_cell_log2 > s.coarse_log2 {
        return Err(BasinError::Settings(
            "need min_cell_log2 <= coarse_log2 <= depth <= 12",
        ));
    }
    if !(s.cell.is_valid() && s.band_s > 0.0 && s.band_s.is_finite()) {
        return Err(BasinError::Settings("cell settings or band out of range"));
    }
    if !funnel.data().proof.parameter_box.is_exact() {
        return Err(BasinError::ParameterBox);
    }
    let frame = Frame::new(funnel);
    let region = region_of(&frame, truth).ok_or(BasinError::EmptyTruth)?;
    let mut grid = Basin::empty();
    grid.region = region;
    grid.depth = s.depth;
    let n = grid.fine_per_axis() as usize;
    let search = Search {
        s,
        frame,
        lookup: TruthLookup::new(truth),
        grid,
        inside_f: InsideFunnel::new(funnel),
    };
    let mut found = Found {
        ranks: vec![u8::MAX; n * n],
        proved: Vec::new(),
        unproved: Vec::new(),
        attempts: 0,
        round: 0,
        capacity_reached: false,
    };
    let mut waiting = search.estimate(search.classify());
    for _ in 0..s.max_passes {
        if waiting.is_empty() || found.round == MAX_ROUNDS || found.capacity_reached {
            break;
        }
        let before = found.proved.len();
        let failed = search.pass(&mut waiting, &mut found);
        let progressed = found.proved.len() > before;
        let next = search.split(failed, progressed, &mut found);
        waiting = search.estimate(next);
    }
    for c in &waiting {
        search.report_unproved((c.i, c.j, c.size_log2), CellOutcome::Horizon, &mut found);
    }

    let Search { mut grid, .. } = search;
    found.proved.sort_by_key(BasinCell::morton);
    let rounds = found.proved.iter().map(|c| c.round + 1).max().unwrap_or(0);
    let time_s = start.elapsed().as_secs_f64();
    grid.cells = heapless::Vec::from_slice(&found.proved).unwrap_or_default();
    grid.record = BasinRecord {
        method: heapless::String::try_from(METHOD).unwrap_or_default(),
        settings: s.cell,
        rounds,
        min_cell_log2: s.min_cell_log2,
        time_s,
    };
    Ok((
        grid,
        BasinReport {
            attempts: found.attempts,
            proved: found.proved.len(),
            rounds,
            unproved: found.unproved,
            time_s,
            capacity_reached: found.capacity_reached,
        },
    ))
}

/// The proved funnel F with its proved basin (a new artifact; F is left as it was), whose membership is F ∪ basin, the synthesis'
/// outcome, and the certified set's area (F ∪ basin, deg²/s on the membership grid of
/// `region`). A funnel proved over a parameter box is refused.
pub fn attach(
    funnel: &Funnel,
    truth: &Truth,
    region: &crate::funnel::barrier::Region,
    settings: &BasinSettings,
) -> Result<(Funnel, BasinOutcome, f64), BasinError> {
    let (basin, report) = synthesize(funnel, truth, settings)?;
    let with_basin = funnel.clone().with_basin(basin)?;
    let coverage = coverage(&with_basin, &with_basin.data().basin, truth);
    let area = crate::funnel::proved::area_deg2_s(&with_basin, region);
    Ok((with_basin, BasinOutcome { report, coverage }, area))
}

/// The z box of an x box in degrees, for tests and pictures.
pub fn z_point(funnel: &Funnel, deg: [f64; 2]) -> Option<[f64; 2]> {
    Frame::new(funnel).z_of(deg)
}
