//! What bounds the true ROA: the constraint across each stretch of its boundary, and the
//! cross-check of its lower boundary against the backward trajectory from (90°, 0).
//!
//! It reads the painted quadtree only; it never changes a label or the area.

use perch_shared::model::{Airframe, Constraint, RAD_PER_DEG};
use perch_shared::sim::{self, Direction, SimSettings};
use serde::Serialize;

use super::{CellLabel, GridSpec, Painted};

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

/// The stretches of the ROA boundary by what lies across them (shares of its length in
/// finest-cell edges), largest share first.
pub(super) fn boundary_stretches(p: &Painted, grid: &GridSpec) -> Vec<BoundaryStretch> {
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

/// The finest grid's lower boundary, column by column where it sits on a nose failure,
/// against the rates the backward trajectory takes over the same column.
pub(super) fn check_lower_boundary(
    p: &Painted,
    grid: &GridSpec,
    backward: &[[f64; 2]],
) -> BackwardCheck {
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
