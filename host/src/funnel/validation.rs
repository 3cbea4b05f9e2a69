//! The truth referee: a certified candidate {V ≤ 1} ∩ S, whose certificate holds for the
//! Taylor model, checked on the true dynamics over a grid reaching past the region of
//! interest: true decrease, true inflow at the barriers' zero sets, the region of interest,
//! and every truth cell inside perching (see `docs/funnel.md`, step 7).
//!
//! It only ever shrinks a candidate: the level it returns is strictly below the V of every
//! failing point, and it never calls a candidate with a failing truth cell inside sound.

use perch_shared::model::{Airframe, RAD_PER_DEG};
use rayon::prelude::*;
use serde::Serialize;

use super::barrier::{Barrier, Region};
use super::taylor::Scaling;
use crate::poly::Poly;
use crate::truth::{CellLabel, Truth};

/// The result of validating one candidate on the true dynamics.
#[derive(Debug, Clone, Serialize)]
pub struct Validation {
    /// The level (≤ 1) at which every check passes.
    pub level: f64,
    /// Grid points inside the candidate at level 1.
    pub points_checked: usize,
    /// Points where the true V̇ was not negative (at level 1).
    pub decrease_failures: usize,
    /// Points near a barrier where the true flow left S (at level 1).
    pub barrier_failures: usize,
    /// Truth cells inside the candidate that fail in true simulation (at level 1).
    pub truth_failures: usize,
    /// Points outside the truth's domain (at level 1).
    pub domain_failures: usize,
    /// Truth cells inside the final funnel, and how many of them fail (must be 0).
    pub truth_cells_inside: usize,
    /// Failing truth cells inside the final funnel (0 by construction, re-counted).
    pub unsound_cells: usize,
    /// Certified area at the final level (deg²/s).
    pub area_deg2_per_s: f64,
}

/// The grid the validation and the areas use: the region of interest widened by half its
/// extent in rate and past the straight-leg limit in pitch. A funnel point outside the region
/// of interest (where the barriers are vouched for) fails the domain check.
#[derive(Debug, Clone)]
pub struct ValidationGrid {
    q: Vec<f64>,
    r: Vec<f64>,
    cell: f64,
    domain: Region,
    /// Extra columns from the region's upper pitch bound to the straight-leg limit, 0.0025°
    /// apart, checked but not counted in the area. Near the straight leg a band 0.05° wide
    /// in q_A (one column of the grid) is several degrees wide in φ, so a leg-angle funnel could
    /// otherwise reach past the region between two columns.
    edge_q: Vec<f64>,
}

/// Spacing of the extra validation columns next to the straight-leg limit (deg).
const EDGE_COLUMN_DEG: f64 = 0.0025;

impl ValidationGrid {
    /// The grid of `n` × `n` points (plus the edge columns) for the region of interest.
    pub fn new(t: &Truth, region: &Region, n: usize) -> Self {
        let limit_deg = t.airframe.kinematic_limit_rad() / RAD_PER_DEG;
        let span = region.q_a_dot_deg_s.1 - region.q_a_dot_deg_s.0;
        let (r0, r1) = (
            region.q_a_dot_deg_s.0 - 0.5 * span,
            region.q_a_dot_deg_s.1 + 0.5 * span,
        );
        let (q0, q1) = (89.5, limit_deg + 0.5);
        let dq = (q1 - q0) / n as f64;
        let dr = (r1 - r0) / n as f64;
        let edge = region.q_a_deg.1;
        let n_edge = ((limit_deg - edge) / EDGE_COLUMN_DEG).ceil().max(0.0) as usize;
        Self {
            q: (0..n).map(|i| q0 + (i as f64 + 0.5) * dq).collect(),
            r: (0..n).map(|j| r0 + (j as f64 + 0.5) * dr).collect(),
            cell: dq * dr,
            domain: *region,
            edge_q: (0..n_edge)
                .map(|k| edge + (k as f64 + 0.5) * EDGE_COLUMN_DEG)
                .filter(|q| *q < limit_deg)
                .collect(),
        }
    }

    /// The grid's points (the edge columns aside) in z that lie in S, for measuring the area
    /// of {V ≤ 1} ∩ S for many V with the same scaling and barriers, as the stopping rule
    /// measures each iterate: each point's z and its barrier test are computed once, not once
    /// per V.
    pub fn area_points(&self, scaling: &Scaling, barriers: &[Barrier]) -> AreaPoints {
        let z: Vec<[f64; 2]> = self
            .q
            .iter()
            .flat_map(|&q| {
                self.r
                    .iter()
                    .map(move |&r| scaling.to_z(&[q * RAD_PER_DEG, r * RAD_PER_DEG]))
            })
            .filter(|z| barriers.iter().all(|b| b.poly.eval(z) >= 0.0))
            .collect();
        AreaPoints { z, cell: self.cell }
    }
}

/// The points of a [`ValidationGrid`] inside S, in z ([`ValidationGrid::area_points`]).
#[derive(Debug, Clone)]
pub struct AreaPoints {
    z: Vec<[f64; 2]>,
    cell: f64,
}

impl AreaPoints {
    /// The area (deg²/s) of {V ≤ 1} ∩ S counted on the grid's points (the extra edge columns
    /// are not counted).
    pub fn area(&self, v: &Poly) -> f64 {
        self.z
            .iter()
            .filter(|z| v.eval(z.as_slice()) <= 1.0)
            .count() as f64
            * self.cell
    }
}

/// Below this V the true decrease is not asked for: at the equilibrium V̇ = 0 exactly and
/// rounding decides its sign.
const DECREASE_FLOOR: f64 = 1e-9;

fn inside(v: &Poly, barriers: &[Barrier], z: &[f64; 2], level: f64) -> bool {
    v.eval(z) <= level && barriers.iter().all(|b| b.poly.eval(z) >= 0.0)
}

/// What the true flow does at the barrier boundary point nearest a grid point.
enum BoundaryCheck {
    /// It enters S (or runs along the boundary).
    Enters,
    /// The boundary point is not on the funnel (V > 1 or another barrier negative there).
    NotOnFunnel,
    /// It leaves S, or the point is outside the model's range; V there.
    Leaves { v_at: f64 },
}

/// Barrier `k`'s inflow condition Ḃ ≥ 0 checked on its zero set itself: the grid point z
/// is carried onto B_k = 0 by Newton steps along ∇B_k, mapped back to the state it names,
/// and the true flow there must not leave S. (Checking Ḃ at the grid point instead asks
/// more than invariance needs: inside S the flow may well approach the boundary.)
fn boundary_inflow(
    af: &Airframe,
    scaling: &Scaling,
    v: &Poly,
    barriers: &[Barrier],
    grads_b: &[Vec<Poly>],
    k: usize,
    z: &[f64; 2],
) -> BoundaryCheck {
    let (b, g) = (&barriers[k].poly, &grads_b[k]);
    let mut zs = *z;
    for _ in 0..3 {
        let (g0, g1) = (g[0].eval(&zs), g[1].eval(&zs));
        let gg = g0 * g0 + g1 * g1;
        if gg.is_nan() || gg <= 0.0 {
            break;
        }
        let bz = b.eval(&zs);
        zs = [zs[0] - bz * g0 / gg, zs[1] - bz * g1 / gg];
    }
    let v_at = v.eval(&zs);
    let on_funnel = v_at <= 1.0
        && barriers
            .iter()
            .enumerate()
            .all(|(j, o)| j == k || o.poly.eval(&zs) >= 0.0);
    if !on_funnel {
        return BoundaryCheck::NotOnFunnel;
    }
    let xs = scaling.to_x(&zs);
    let Some(fz) = scaling.true_field_z(af, &xs) else {
        return BoundaryCheck::Leaves { v_at };
    };
    if g[0].eval(&zs) * fz[0] + g[1].eval(&zs) * fz[1] >= 0.0 {
        BoundaryCheck::Enters
    } else {
        BoundaryCheck::Leaves { v_at }
    }
}

/// Validates a candidate {V ≤ 1} ∩ S on the true dynamics and returns the level at which
/// every check passes (see the module docs of `perch funnel` in `docs/funnel.md`).
pub fn validate(
    af: &Airframe,
    t: &Truth,
    scaling: &Scaling,
    barriers: &[Barrier],
    v: &Poly,
    grid: &ValidationGrid,
) -> Validation {
    validate_outside(af, t, scaling, barriers, v, grid, DECREASE_FLOOR)
}

/// [`validate`] for one airframe of a parameter box (a vertex), whose equilibrium is not
/// z = 0: its V̇ is not checked below `core_level` (the core of the robust synthesis, which
/// the proof's local argument covers; never below [`DECREASE_FLOOR`]).
pub fn validate_outside(
    af: &Airframe,
    t: &Truth,
    scaling: &Scaling,
    barriers: &[Barrier],
    v: &Poly,
    grid: &ValidationGrid,
    core_level: f64,
) -> Validation {
    let decrease_floor = core_level.max(DECREASE_FLOOR);
    let grad_v = v.gradient();
    let grads_b: Vec<Vec<Poly>> = barriers.iter().map(|b| b.poly.gradient()).collect();
    // One grid step in x, in radians; its image in z depends on the point in leg coordinates.
    let step = [
        (grid.q[1] - grid.q[0]) * RAD_PER_DEG,
        (grid.r[1] - grid.r[0]) * RAD_PER_DEG,
    ];
    // Per column of the grid: points checked, failures of each kind, and the lowest V of a
    // failing point (the level must be cut below it).
    #[derive(Default)]
    struct Column {
        checked: usize,
        decrease: usize,
        barrier: usize,
        domain: usize,
        cut: f64,
    }
    let all_q: Vec<f64> = grid.q.iter().chain(&grid.edge_q).copied().collect();
    let columns: Vec<Column> = all_q
        .par_iter()
        .map(|&q| {
            let mut col = Column {
                cut: 1.0,
                ..Column::default()
            };
            for &r in &grid.r {
                let x = [q * RAD_PER_DEG, r * RAD_PER_DEG];
                let z = scaling.to_z(&x);
                if !inside(v, barriers, &z, 1.0) {
                    continue;
                }
                col.checked += 1;
                let vv = v.eval(&z);
                let d = &grid.domain;
                let domain_ok = q >= d.q_a_deg.0
                    && q <= d.q_a_deg.1
                    && r >= d.q_a_dot_deg_s.0
                    && r <= d.q_a_dot_deg_s.1;
                // The lowest V a failure asks the level to stay below.
                let mut cut = vv;
                let (decrease_ok, barrier_ok) = match scaling.true_field_z(af, &x) {
                    Some(fz) => {
                        let vdot = grad_v[0].eval(&z) * fz[0] + grad_v[1].eval(&z) * fz[1];
                        // Near a barrier (within one grid cell of its zero set) the true
                        // flow must not leave S there. The cell's extent in z is measured to
                        // the neighbouring grid points on either side (the larger; where one
                        // is outside the coordinates' domain the other counts).
                        let reach = |dx: [f64; 2]| {
                            let zf = scaling.to_z(&[x[0] + dx[0], x[1] + dx[1]]);
                            let zb = scaling.to_z(&[x[0] - dx[0], x[1] - dx[1]]);
                            [
                                (zf[0] - z[0]).abs().max((zb[0] - z[0]).abs()),
                                (zf[1] - z[1]).abs().max((zb[1] - z[1]).abs()),
                            ]
                        };
                        let (along_q, along_r) = (reach([step[0], 0.0]), reach([0.0, step[1]]));
                        let dz = [along_q[0] + along_r[0], along_q[1] + along_r[1]];
                        let mut inflow = true;
                        for (k, (b, g)) in barriers.iter().zip(&grads_b).enumerate() {
                            let (g0, g1) = (g[0].eval(&z), g[1].eval(&z));
                            let bz = b.poly.eval(&z);
                            if bz > g0.abs() * dz[0] + g1.abs() * dz[1] {
                                continue;
                            }
                            match boundary_inflow(af, scaling, v, barriers, &grads_b, k, &z) {
                                BoundaryCheck::Enters | BoundaryCheck::NotOnFunnel => {}
                                BoundaryCheck::Leaves { v_at } => {
                                    inflow = false;
                                    cut = cut.min(v_at);
                                }
                            }
                        }
                        (vv < decrease_floor || vdot < 0.0, inflow)
                    }
                    None => (false, false),
                };
                col.decrease += usize::from(!decrease_ok);
                col.barrier += usize::from(!barrier_ok);
                col.domain += usize::from(!domain_ok);
                if !(decrease_ok && barrier_ok && domain_ok) {
                    col.cut = col.cut.min(cut);
                }
            }
            col
        })
        .collect();
    let mut level = columns.iter().map(|c| c.cut).fold(1.0, f64::min);
    let sum = |f: fn(&Column) -> usize| columns.iter().map(f).sum::<usize>();
    let (checked, n_dec, n_bar, n_dom) = (
        sum(|c| c.checked),
        sum(|c| c.decrease),
        sum(|c| c.barrier),
        sum(|c| c.domain),
    );
    let mut n_truth = 0;
    for c in &t.cells {
        let (q, r) = t.grid.centre(c.level, c.i, c.j);
        let z = scaling.to_z(&[q * RAD_PER_DEG, r * RAD_PER_DEG]);
        if c.label != CellLabel::Success && inside(v, barriers, &z, 1.0) {
            n_truth += 1;
            level = level.min(v.eval(&z));
        }
    }
    // Strictly below every failing point.
    if level < 1.0 {
        level *= 1.0 - 1e-6;
    }
    let mut area = 0.0;
    for &q in &grid.q {
        for &r in &grid.r {
            let z = scaling.to_z(&[q * RAD_PER_DEG, r * RAD_PER_DEG]);
            if inside(v, barriers, &z, level) {
                area += grid.cell;
            }
        }
    }
    let (mut cells_inside, mut unsound) = (0, 0);
    for c in &t.cells {
        let (q, r) = t.grid.centre(c.level, c.i, c.j);
        let z = scaling.to_z(&[q * RAD_PER_DEG, r * RAD_PER_DEG]);
        if inside(v, barriers, &z, level) {
            cells_inside += 1;
            if c.label != CellLabel::Success {
                unsound += 1;
            }
        }
    }
    Validation {
        level,
        points_checked: checked,
        decrease_failures: n_dec,
        barrier_failures: n_bar,
        truth_failures: n_truth,
        domain_failures: n_dom,
        truth_cells_inside: cells_inside,
        unsound_cells: unsound,
        area_deg2_per_s: area,
    }
}
