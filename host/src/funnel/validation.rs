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
use crate::poly::{PointEval, Poly};
use crate::truth::{CellLabel, Truth};

/// The result of validating one candidate on the true dynamics.
#[derive(Debug, Clone, PartialEq, Serialize)]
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
        let evals: Vec<PointEval<'_>> = barriers.iter().map(|b| b.poly.point_eval()).collect();
        let z: Vec<[f64; 2]> = self
            .q
            .iter()
            .flat_map(|&q| {
                self.r
                    .iter()
                    .map(move |&r| scaling.to_z(&[q * RAD_PER_DEG, r * RAD_PER_DEG]))
            })
            .filter(|z| evals.iter().all(|b| b.eval(z) >= 0.0))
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
        let v = v.point_eval();
        self.z.iter().filter(|z| v.eval(z) <= 1.0).count() as f64 * self.cell
    }
}

/// Below this V the true decrease is not asked for: at the equilibrium V̇ = 0 exactly and
/// rounding decides its sign.
const DECREASE_FLOOR: f64 = 1e-9;

/// Newton steps that carry a grid point onto a barrier's zero set.
const PROJECTION_STEPS: usize = 3;

/// What validation needs of a grid point beyond its z, computed the first time the point
/// lies in a candidate funnel (most of S never does).
#[derive(Debug, Clone, Copy)]
struct PointDetail {
    /// The true vector field in z, `None` outside the model's range.
    field: Option<[f64; 2]>,
    /// The points of the column's `leaves` that belong to this point: `start..end`.
    leaves: (u32, u32),
}

/// A grid point inside S.
#[derive(Debug, Clone, Copy)]
struct PreparedPoint {
    x: [f64; 2],
    z: [f64; 2],
    /// Inside the region of interest (where the barriers are vouched for).
    domain_ok: bool,
    detail: Option<PointDetail>,
}

/// One column of the grid (fixed q_A): its points inside S, and the barrier boundary points
/// near them where the true flow leaves S (or the model has no value), each of which fails
/// the point it belongs to whenever it lies on the funnel (V ≤ 1 there).
#[derive(Debug, Clone, Default)]
struct PreparedColumn {
    points: Vec<PreparedPoint>,
    leaves: Vec<[f64; 2]>,
}

/// A truth cell whose centre lies in S.
#[derive(Debug, Clone, Copy)]
struct PreparedCell {
    z: [f64; 2],
    /// The cell does not perch in true simulation.
    failing: bool,
}

/// The airframe, scaling and barriers a prepared grid checks against.
#[derive(Debug, Clone)]
struct Referee<'a> {
    af: &'a Airframe,
    scaling: &'a Scaling,
    barriers: Vec<PointEval<'a>>,
    /// ∇B per barrier.
    gradients: Vec<[PointEval<'static>; 2]>,
    /// One grid step in x (rad, rad/s).
    step: [f64; 2],
}

/// Everything of a validation that does not depend on V, for one grid, truth, scaling, set
/// of barriers and airframe: the points of S in z and the truth cells in S, and, filled in
/// the first time a candidate funnel holds a point, the true field there and which barrier
/// boundary points near it the true flow leaves S at. The pipeline validates several
/// iterates of one coordinate run on the same grid; with the grid prepared, each validation
/// is mostly a matter of evaluating V and ∇V. [`validate_prepared`] gives the same
/// [`Validation`], bit for bit, as checking every point from scratch.
#[derive(Debug, Clone)]
pub struct PreparedValidation<'a> {
    referee: Referee<'a>,
    /// The grid's columns, then its edge columns.
    columns: Vec<PreparedColumn>,
    /// The first this many columns count in the area (the edge columns do not).
    area_columns: usize,
    cells: Vec<PreparedCell>,
    cell: f64,
}

impl ValidationGrid {
    /// The V-independent part of validating on this grid ([`PreparedValidation`]).
    pub fn prepare<'a>(
        &self,
        af: &'a Airframe,
        t: &Truth,
        scaling: &'a Scaling,
        barriers: &'a [Barrier],
    ) -> PreparedValidation<'a> {
        let referee = Referee {
            af,
            scaling,
            barriers: barriers.iter().map(|b| b.poly.point_eval()).collect(),
            gradients: barriers
                .iter()
                .map(|b| {
                    [
                        b.poly.derivative(0).into_point_eval(),
                        b.poly.derivative(1).into_point_eval(),
                    ]
                })
                .collect(),
            step: [
                (self.q[1] - self.q[0]) * RAD_PER_DEG,
                (self.r[1] - self.r[0]) * RAD_PER_DEG,
            ],
        };
        let in_s = |z: &[f64; 2]| referee.barriers.iter().all(|b| b.eval(z) >= 0.0);
        let all_q: Vec<f64> = self.q.iter().chain(&self.edge_q).copied().collect();
        let columns: Vec<PreparedColumn> = all_q
            .par_iter()
            .map(|&q| {
                let points = self
                    .r
                    .iter()
                    .filter_map(|&r| {
                        let x = [q * RAD_PER_DEG, r * RAD_PER_DEG];
                        let z = scaling.to_z(&x);
                        let d = &self.domain;
                        in_s(&z).then_some(PreparedPoint {
                            x,
                            z,
                            domain_ok: q >= d.q_a_deg.0
                                && q <= d.q_a_deg.1
                                && r >= d.q_a_dot_deg_s.0
                                && r <= d.q_a_dot_deg_s.1,
                            detail: None,
                        })
                    })
                    .collect();
                PreparedColumn {
                    points,
                    leaves: Vec::new(),
                }
            })
            .collect();
        let cells = t
            .cells
            .iter()
            .filter_map(|c| {
                let (q, r) = t.grid.centre(c.level, c.i, c.j);
                let z = scaling.to_z(&[q * RAD_PER_DEG, r * RAD_PER_DEG]);
                in_s(&z).then_some(PreparedCell {
                    z,
                    failing: c.label != CellLabel::Success,
                })
            })
            .collect();
        PreparedValidation {
            referee,
            columns,
            area_columns: self.q.len(),
            cells,
            cell: self.cell,
        }
    }
}

impl Referee<'_> {
    /// The true field at a point of S, and the barrier boundary points near it where the
    /// true flow leaves S (appended to `leaves`).
    fn detail(&self, x: &[f64; 2], z: &[f64; 2], leaves: &mut Vec<[f64; 2]>) -> PointDetail {
        let scaling = self.scaling;
        let field = scaling.true_field_z(self.af, x);
        let first = leaves.len() as u32;
        if field.is_some() {
            // Near a barrier (within one grid cell of its zero set) the true flow must not
            // leave S there. The cell's extent in z is measured to the neighbouring grid
            // points on either side (the larger; where one is outside the coordinates' domain
            // the other counts).
            let reach = |dx: [f64; 2]| {
                let zf = scaling.to_z(&[x[0] + dx[0], x[1] + dx[1]]);
                let zb = scaling.to_z(&[x[0] - dx[0], x[1] - dx[1]]);
                [
                    (zf[0] - z[0]).abs().max((zb[0] - z[0]).abs()),
                    (zf[1] - z[1]).abs().max((zb[1] - z[1]).abs()),
                ]
            };
            let (along_q, along_r) = (reach([self.step[0], 0.0]), reach([0.0, self.step[1]]));
            let dz = [along_q[0] + along_r[0], along_q[1] + along_r[1]];
            for (k, (b, g)) in self.barriers.iter().zip(&self.gradients).enumerate() {
                let (g0, g1) = (g[0].eval(z), g[1].eval(z));
                if b.eval(z) > g0.abs() * dz[0] + g1.abs() * dz[1] {
                    continue;
                }
                if let Some(zs) = self.boundary_leaves(k, z) {
                    leaves.push(zs);
                }
            }
        }
        PointDetail {
            field,
            leaves: (first, leaves.len() as u32),
        }
    }

    /// Barrier `k`'s inflow condition Ḃ ≥ 0 checked on its zero set itself: the grid point
    /// z is carried onto B_k = 0 by Newton steps along ∇B_k, mapped back to the state it
    /// names, and the true flow there must not leave S. (Checking Ḃ at the grid point instead
    /// asks more than invariance needs: inside S the flow may well approach the boundary.)
    ///
    /// Returns the boundary point when it lies on every other barrier's safe side and the
    /// true flow there leaves S (or the point is outside the model's range): it then fails
    /// whenever it is on the funnel, V ≤ 1 there, the one part of the check that depends
    /// on V.
    fn boundary_leaves(&self, k: usize, z: &[f64; 2]) -> Option<[f64; 2]> {
        let (b, g) = (&self.barriers[k], &self.gradients[k]);
        let mut zs = *z;
        for _ in 0..PROJECTION_STEPS {
            let (g0, g1) = (g[0].eval(&zs), g[1].eval(&zs));
            let gg = g0 * g0 + g1 * g1;
            if gg.is_nan() || gg <= 0.0 {
                break;
            }
            let bz = b.eval(&zs);
            zs = [zs[0] - bz * g0 / gg, zs[1] - bz * g1 / gg];
        }
        let others_safe = self
            .barriers
            .iter()
            .enumerate()
            .all(|(j, o)| j == k || o.eval(&zs) >= 0.0);
        if !others_safe {
            return None;
        }
        let xs = self.scaling.to_x(&zs);
        let enters = self
            .scaling
            .true_field_z(self.af, &xs)
            .is_some_and(|fz| g[0].eval(&zs) * fz[0] + g[1].eval(&zs) * fz[1] >= 0.0);
        (!enters).then_some(zs)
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
    validate_prepared(&mut grid.prepare(af, t, scaling, barriers), v)
}

/// [`validate`] for one airframe of a parameter box (a vertex), whose equilibrium is not
/// z = 0: its V̇ is not checked below `core_level` (the core of the robust synthesis, which
/// the proof's local argument covers; never below `DECREASE_FLOOR`).
pub fn validate_outside(
    af: &Airframe,
    t: &Truth,
    scaling: &Scaling,
    barriers: &[Barrier],
    v: &Poly,
    grid: &ValidationGrid,
    core_level: f64,
) -> Validation {
    validate_prepared_outside(&mut grid.prepare(af, t, scaling, barriers), v, core_level)
}

/// [`validate`] on a prepared grid ([`ValidationGrid::prepare`]), which keeps what it learns
/// of the points this V's funnel holds for the next V.
pub fn validate_prepared(prepared: &mut PreparedValidation<'_>, v: &Poly) -> Validation {
    validate_prepared_outside(prepared, v, DECREASE_FLOOR)
}

/// [`validate_outside`] on a prepared grid ([`ValidationGrid::prepare`]).
pub fn validate_prepared_outside(
    prepared: &mut PreparedValidation<'_>,
    v: &Poly,
    core_level: f64,
) -> Validation {
    let decrease_floor = core_level.max(DECREASE_FLOOR);
    let v_at = v.point_eval();
    let grad_v = [v.derivative(0), v.derivative(1)];
    let grad_v = [grad_v[0].point_eval(), grad_v[1].point_eval()];
    // Per column of the grid: points checked, failures of each kind, the lowest V of a
    // failing point (the level must be cut below it), and V at each of its points.
    #[derive(Default)]
    struct Column {
        checked: usize,
        decrease: usize,
        barrier: usize,
        domain: usize,
        cut: f64,
        values: Vec<f64>,
    }
    let referee = &prepared.referee;
    let columns: Vec<Column> = prepared
        .columns
        .par_iter_mut()
        .map(|pc| {
            let mut col = Column {
                cut: 1.0,
                values: Vec::with_capacity(pc.points.len()),
                ..Column::default()
            };
            for p in &mut pc.points {
                let vv = v_at.eval(&p.z);
                col.values.push(vv);
                // (A NaN V is outside, as `V ≤ 1` is false for it.)
                if vv
                    .partial_cmp(&1.0)
                    .is_none_or(|o| o == std::cmp::Ordering::Greater)
                {
                    continue;
                }
                col.checked += 1;
                // The lowest V a failure asks the level to stay below.
                let mut cut = vv;
                let detail = *p
                    .detail
                    .get_or_insert_with(|| referee.detail(&p.x, &p.z, &mut pc.leaves));
                let (decrease_ok, barrier_ok) = match detail.field {
                    Some(fz) => {
                        let vdot = grad_v[0].eval(&p.z) * fz[0] + grad_v[1].eval(&p.z) * fz[1];
                        let mut inflow = true;
                        for zs in &pc.leaves[detail.leaves.0 as usize..detail.leaves.1 as usize] {
                            let at = v_at.eval(zs);
                            if at <= 1.0 {
                                inflow = false;
                                cut = cut.min(at);
                            }
                        }
                        (vv < decrease_floor || vdot < 0.0, inflow)
                    }
                    None => (false, false),
                };
                col.decrease += usize::from(!decrease_ok);
                col.barrier += usize::from(!barrier_ok);
                col.domain += usize::from(!p.domain_ok);
                if !(decrease_ok && barrier_ok && p.domain_ok) {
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
    let cell_values: Vec<f64> = prepared.cells.iter().map(|c| v_at.eval(&c.z)).collect();
    let mut n_truth = 0;
    for (c, &vc) in prepared.cells.iter().zip(&cell_values) {
        if c.failing && vc <= 1.0 {
            n_truth += 1;
            level = level.min(vc);
        }
    }
    // Strictly below every failing point.
    if level < 1.0 {
        level *= 1.0 - 1e-6;
    }
    let inside_area = columns[..prepared.area_columns.min(columns.len())]
        .iter()
        .map(|c| c.values.iter().filter(|&&vv| vv <= level).count())
        .sum::<usize>();
    // The cell area added once per point inside, as the area has always been summed (a
    // product would differ in the last bits, and a tie between iterates could then flip).
    let area = (0..inside_area).fold(0.0, |a, _| a + prepared.cell);
    let (mut cells_inside, mut unsound) = (0, 0);
    for (c, &vc) in prepared.cells.iter().zip(&cell_values) {
        if vc <= level {
            cells_inside += 1;
            if c.failing {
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
