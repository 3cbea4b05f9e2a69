//! Conservative polynomial barriers for the constraints of Table II.
//!
//! Nose hitting (q_A ≥ 90°) is linear and stays exact. The force constraints are not
//! polynomial; each gets a polynomial B̂ in z, fitted by a linear program over a grid of
//! samples of its true margin m (solved with clarabel):
//!
//!   minimise Σ_i s_i   subject to   B̂(z_j) ≤ −δ        at every sample with m < 0,
//!                                   B̂(z_i) + s_i ≥ t_i  at every sample with m ≥ 0, s_i ≥ 0,
//!
//! with targets t_i = min(m_i/σ, 1) (σ the median |m|): a hinge loss that asks B̂ to follow the
//! margin near its zero set and to be ≥ 1 deep inside, while the unsafe samples are hard
//! constraints. We chose this over the paper's soft-margin SVM because conservatism is then a
//! constraint of the fit rather than a property to tune for afterwards, the LP has no kernel
//! or cost parameter to choose, and it runs on the solver we already ship.
//!
//! Samples only bind at samples, so every fit is then checked on a grid `verify_factor` times
//! finer in each direction, and shifted down by the largest value it takes on a fine unsafe
//! point, if any: B̂ ≥ 0 then implies m ≥ 0 on the whole fine grid. The safe area given up is
//! measured on the same fine grid. Never returns a barrier that admits a fine unsafe point.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT};
use perch_shared::coords::StateMap;
use perch_shared::model::{Airframe, Constraint, Margins, RAD_PER_DEG};
use rayon::prelude::*;
use serde::Serialize;

use super::taylor::Scaling;
use crate::poly::{Monomial, Poly};
use crate::sos::SolverStatus;

/// Settings of the barrier fit; defaults documented per field.
#[derive(Debug, Clone, Copy)]
pub struct BarrierSettings {
    /// Total degree of each fitted barrier in z (default 4).
    pub degree: u32,
    /// Samples per axis of the fitting grid (default 36).
    pub samples: usize,
    /// The verification grid is this many times finer per axis (default 4).
    pub verify_factor: usize,
    /// Required value −δ of B̂ at unsafe samples (default 0.02, in target units).
    pub unsafe_margin: f64,
    /// Margins below this fraction of the median |margin| count as unsafe (default 0.02).
    pub guard_fraction: f64,
    /// Rounds of constraint generation from the fine grid (default 4).
    pub cut_rounds: usize,
    /// Most fine points added per round (default 200).
    pub cuts_per_round: usize,
    /// Gap and feasibility tolerance of the fitting LP (default 1e-8, clarabel's). The LP's
    /// optimum is not what makes a barrier sound (the fine-grid check and the shift are), so
    /// a looser one only moves the fit.
    pub lp_tolerance: f64,
    /// Iterative refinement of the fitting LP's KKT solves (default on). Off halves the LP's
    /// time and moves the fit a little; soundness is the fine-grid check's, as above.
    pub lp_iterative_refinement: bool,
    /// The fit's objective is the mean hinge loss (default) rather than the sum. Both have
    /// the same optimum; the sum is better scaled for clarabel (measured: 16 interior-point
    /// iterations per LP instead of 42), so it reaches a slightly different optimal point.
    pub lp_mean_loss: bool,
}

impl Default for BarrierSettings {
    fn default() -> Self {
        Self {
            degree: 4,
            samples: 36,
            verify_factor: 4,
            unsafe_margin: 0.02,
            guard_fraction: 0.02,
            cut_rounds: 4,
            cuts_per_round: 200,
            lp_tolerance: 1e-8,
            lp_iterative_refinement: true,
            lp_mean_loss: true,
        }
    }
}

/// The box over which barriers are fitted and verified (deg, deg/s).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Region {
    /// Pitch range (deg).
    pub q_a_deg: (f64, f64),
    /// Pitch-rate range (deg/s).
    pub q_a_dot_deg_s: (f64, f64),
}

impl Region {
    fn grid(&self, n: usize) -> impl Iterator<Item = (f64, f64)> + '_ {
        let (q, r) = (self.q_a_deg, self.q_a_dot_deg_s);
        (0..n).flat_map(move |i| {
            (0..n).map(move |j| {
                (
                    q.0 + (q.1 - q.0) * i as f64 / (n - 1) as f64,
                    r.0 + (r.1 - r.0) * j as f64 / (n - 1) as f64,
                )
            })
        })
    }

    fn cell_area(&self, n: usize) -> f64 {
        (self.q_a_deg.1 - self.q_a_deg.0) * (self.q_a_dot_deg_s.1 - self.q_a_dot_deg_s.0)
            / ((n - 1) * (n - 1)) as f64
    }
}

/// How well a barrier stands for its constraint.
#[derive(Debug, Clone, Serialize)]
pub struct BarrierReport {
    /// Samples used in the fit.
    pub fit_samples: usize,
    /// Points of the verification grid.
    pub verify_points: usize,
    /// Fine unsafe points the first fit admitted (before constraint generation).
    pub unsafe_admitted_before_cuts: usize,
    /// Unsafe points held as hard constraints in the final fit.
    pub hard_constraints: usize,
    /// The downward shift applied (target units; 0 when none was needed).
    pub shift: f64,
    /// Truly safe area of the region (deg²/s, on the fine grid).
    pub safe_area_deg2_per_s: f64,
    /// Truly safe area that B̂ gives up (deg²/s).
    pub lost_area_deg2_per_s: f64,
}

/// One barrier: B(z) ≥ 0 is safe.
#[derive(Debug, Clone)]
pub struct Barrier {
    /// The constraint it stands for.
    pub constraint: Constraint,
    /// The polynomial in z.
    pub poly: Poly,
    /// True for the exact linear nose barrier.
    pub exact: bool,
    /// The fit's account (None for exact barriers).
    pub report: Option<BarrierReport>,
}

/// Why a barrier could not be made.
#[derive(Debug, thiserror::Error)]
pub enum BarrierError {
    /// The LP did not solve.
    #[error("barrier fit for {constraint}: the LP ended with {status:?}")]
    Solver {
        /// The constraint.
        constraint: &'static str,
        /// clarabel's status.
        status: SolverStatus,
    },
    /// clarabel refused the LP's settings or data.
    #[error("barrier fit for {constraint}: the LP ended with {detail}")]
    Setup {
        /// The constraint.
        constraint: &'static str,
        /// clarabel's error.
        detail: String,
    },
    /// Nothing to fit.
    #[error("barrier fit for {0}: the region has no safe or no unsafe samples")]
    Degenerate(&'static str),
    /// The fitted barrier is not positive at the rest state (the nominal one for a
    /// parameter box), so no funnel around it fits inside the barrier.
    #[error(
        "barrier fit for {constraint}: the barrier is not positive at the perched rest state (B = {value:.3e}), where the true {constraint} margin is {margin:.3e} N: {why}; no funnel around the rest state fits inside it"
    )]
    NegativeAtRest {
        /// The constraint.
        constraint: &'static str,
        /// B at the rest state (z = 0).
        value: f64,
        /// The true margin at the rest state (the worst over the airframes fitted for).
        margin: f64,
        /// Which part of the fit excluded it.
        why: String,
    },
    /// The nose barrier is exact; it is not fitted.
    #[error("the nose constraint is linear and is not fitted")]
    NotFitted,
}

/// How far (z units) the nose barrier sits inside q_A = 90°, so that the proof on the true
/// dynamics can certify the nose margin ≥ 0 on the whole funnel (`docs/proof.md`).
pub const NOSE_CLEARANCE: f64 = 1e-9;

/// The exact nose barrier, linear in z: (q_A − 90°)/D1 ≥ 0 in pitch coordinates, and
/// (90° − φ)/D1 ≥ 0 in leg coordinates (φ decreases with q_A and is 90° where q_A is).
pub fn nose_barrier(scaling: &Scaling) -> Barrier {
    let sign = match scaling.map {
        StateMap::Pitch => 1.0,
        StateMap::LegAngle { .. } => -1.0,
    };
    // A hair inside q_A = 90° (NOSE_CLEARANCE in z): on the exact zero set the nose margin
    // is 0 up to rounding, which the interval proof of "margin ≥ 0" cannot certify.
    let offset = sign * (scaling.x0[0] - 90.0 * RAD_PER_DEG) / scaling.d[0] - NOSE_CLEARANCE;
    let mut poly = Poly::var(2, 0).scale(sign);
    poly.add_term(
        Monomial::new(&[0, 0]).unwrap_or_else(|| unreachable!()),
        offset,
    );
    Barrier {
        constraint: Constraint::Nose,
        poly,
        exact: true,
        report: None,
    }
}

fn margin(af: &Airframe, c: Constraint, q_deg: f64, r_deg: f64) -> Option<f64> {
    Margins::at(af, q_deg * RAD_PER_DEG, r_deg * RAD_PER_DEG)
        .ok()
        .map(|m| m.get(c))
}

/// The smallest margin of `c` over `afs` (the vertices of a parameter box), if every
/// airframe's model takes the state.
fn worst_margin(afs: &[Airframe], c: Constraint, q_deg: f64, r_deg: f64) -> Option<f64> {
    afs.iter()
        .map(|af| margin(af, c, q_deg, r_deg))
        .try_fold(f64::INFINITY, |worst, m| m.map(|m| worst.min(m)))
}

/// Every constraint's smallest margin over `afs` (in [`Constraint::ALL`]'s order), if every
/// airframe's model takes the state: [`worst_margin`] for all constraints at once.
fn worst_margins(afs: &[Airframe], q_deg: f64, r_deg: f64) -> Option<[f64; N_CONSTRAINTS]> {
    afs.iter()
        .try_fold([f64::INFINITY; N_CONSTRAINTS], |mut worst, af| {
            let m = Margins::at(af, q_deg * RAD_PER_DEG, r_deg * RAD_PER_DEG).ok()?;
            for (w, c) in worst.iter_mut().zip(Constraint::ALL) {
                *w = w.min(m.get(c));
            }
            Some(worst)
        })
}

/// A grid state (q_A, q̇_A) in deg, deg/s, and its worst margins over the airframes, in
/// [`Constraint::ALL`]'s order (None: outside some airframe's model).
type MarginPoint = ((f64, f64), Option<[f64; N_CONSTRAINTS]>);

const N_CONSTRAINTS: usize = Constraint::ALL.len();

/// The true margins on a region's fitting grid and its finer verification grid, computed
/// once per design: the grids are in x, so every constraint's fit and every coordinate
/// system's (which differ only in z) read the same margins.
#[derive(Debug, Clone)]
pub struct MarginGrids {
    /// The airframes whose worst margins these are.
    airframes: Vec<Airframe>,
    region: Region,
    /// Points per axis of the verification grid.
    fine_per_axis: usize,
    /// The fitting grid.
    coarse: Vec<MarginPoint>,
    /// The verification grid, `verify_factor` times finer per axis.
    fine: Vec<MarginPoint>,
}

impl MarginGrids {
    /// The margins over `afs` (the airframes the barriers are fitted for) on the grids of
    /// `settings` over `region`.
    pub fn new(afs: &[Airframe], region: &Region, settings: &BarrierSettings) -> Self {
        let at = |n: usize| -> Vec<MarginPoint> {
            let points: Vec<(f64, f64)> = region.grid(n).collect();
            points
                .into_par_iter()
                .map(|(q, r)| ((q, r), worst_margins(afs, q, r)))
                .collect()
        };
        Self {
            airframes: afs.to_vec(),
            region: *region,
            fine_per_axis: settings.samples * settings.verify_factor,
            coarse: at(settings.samples),
            fine: at(settings.samples * settings.verify_factor),
        }
    }

    /// The region the grids cover.
    pub fn region(&self) -> &Region {
        &self.region
    }

    /// The states of a grid where the model takes every airframe, in z, with `c`'s margin.
    fn in_z(grid: &[MarginPoint], c: Constraint, scaling: &Scaling) -> Vec<([f64; 2], f64)> {
        let k = Constraint::ALL
            .iter()
            .position(|x| *x == c)
            .unwrap_or_else(|| unreachable!("every constraint is in ALL"));
        grid.iter()
            .filter_map(|((q, r), m)| {
                m.map(|m| (scaling.to_z(&[q * RAD_PER_DEG, r * RAD_PER_DEG]), m[k]))
            })
            .collect()
    }
}

/// Fits a conservative polynomial barrier for a force constraint over `region`.
pub fn fit_barrier(
    af: &Airframe,
    c: Constraint,
    scaling: &Scaling,
    region: &Region,
    settings: &BarrierSettings,
) -> Result<Barrier, BarrierError> {
    fit_barrier_over(std::slice::from_ref(af), c, scaling, region, settings)
}

/// Fits a conservative polynomial barrier for a force constraint over `region`, safe for
/// every airframe of `afs` (a parameter box's vertices): the margin fitted is the smallest
/// of theirs. Between the vertices only the proof vouches for the barrier.
pub fn fit_barrier_over(
    afs: &[Airframe],
    c: Constraint,
    scaling: &Scaling,
    region: &Region,
    settings: &BarrierSettings,
) -> Result<Barrier, BarrierError> {
    let grids = MarginGrids::new(afs, region, settings);
    fit_barrier_on(&grids, c, scaling, settings)
}

/// A state in z and its margin.
type ZSample = ([f64; 2], f64);

/// The fitting samples split by the guard band: the margins' scale σ (the median |margin|),
/// the guard, the safe samples (margin ≥ guard) and the unsafe ones.
struct Guarded {
    sigma: f64,
    guard: f64,
    safe: Vec<ZSample>,
    unsafe_: Vec<ZSample>,
}

/// Splits `samples` by the guard band (`guard_fraction` of the median |margin|); refused
/// when either side is empty.
fn guard_samples(
    samples: &[ZSample],
    c: Constraint,
    settings: &BarrierSettings,
) -> Result<Guarded, BarrierError> {
    let mut abs: Vec<f64> = samples.iter().map(|(_, m)| m.abs()).collect();
    abs.sort_by(f64::total_cmp);
    let sigma = abs
        .get(abs.len() / 2)
        .copied()
        .unwrap_or(0.0)
        .max(f64::MIN_POSITIVE);
    // Points whose margin is positive but below the guard count as unsafe: where the zero
    // set is nearly tangent to a grid line, the unsafe side can be a sliver thinner than the
    // grid, and the guard band is what the grid can see.
    let guard = settings.guard_fraction * sigma;
    let (safe, unsafe_): (Vec<_>, Vec<_>) = samples.iter().copied().partition(|(_, m)| *m >= guard);
    if safe.is_empty() || unsafe_.is_empty() {
        return Err(BarrierError::Degenerate(c.label()));
    }
    Ok(Guarded {
        sigma,
        guard,
        safe,
        unsafe_,
    })
}

/// The LP's fit after constraint generation: its polynomial, the hard (unsafe) points it
/// ended with, and how many fine unsafe points the first fit admitted.
struct Fit {
    poly: Poly,
    hard: Vec<[f64; 2]>,
    admitted_first: Option<usize>,
}

/// Constraint generation: fine unsafe points the fit admits (or nearly admits) join the
/// hard constraints and the LP is solved again, `cut_rounds` rounds at most.
fn fit_with_cuts(
    c: Constraint,
    basis: &[Monomial],
    g: &Guarded,
    fine: &[ZSample],
    settings: &BarrierSettings,
) -> Result<Fit, BarrierError> {
    let guard = g.guard;
    let mut hard: Vec<[f64; 2]> = g.unsafe_.iter().map(|(z, _)| *z).collect();
    let safe: Vec<ZSample> = g.safe.iter().map(|&(z, m)| (z, m - guard)).collect();
    let mut poly = solve_lp(c, basis, &hard, &safe, g.sigma, settings)?;
    let mut admitted_first = None;
    for _ in 0..settings.cut_rounds {
        let p = poly.point_eval();
        let mut cuts: Vec<ZSample> = fine
            .iter()
            .filter(|(_, mi)| *mi < guard)
            .map(|(z, _)| (*z, p.eval(z)))
            .filter(|(_, b)| *b > -0.5 * settings.unsafe_margin)
            .collect();
        let admitted = cuts.iter().filter(|(_, b)| *b >= 0.0).count();
        admitted_first.get_or_insert(admitted);
        if cuts.is_empty() {
            break;
        }
        cuts.sort_by(|a, b| b.1.total_cmp(&a.1));
        hard.extend(cuts.iter().take(settings.cuts_per_round).map(|(z, _)| *z));
        poly = solve_lp(c, basis, &hard, &safe, g.sigma, settings)?;
    }
    Ok(Fit {
        poly,
        hard,
        admitted_first,
    })
}

/// Shifts `poly` down by just more than the largest value it takes on a fine point below
/// the guard (whatever the fine grid still finds); the shift (0 when none).
fn shift_below_unsafe(poly: &mut Poly, fine: &[ZSample], guard: f64) -> f64 {
    let p = poly.point_eval();
    let admitted: Vec<f64> = fine
        .iter()
        .filter(|(_, mi)| *mi < guard)
        .map(|(z, _)| p.eval(z))
        .filter(|b| *b >= 0.0)
        .collect();
    let shift = if admitted.is_empty() {
        0.0
    } else {
        admitted.iter().copied().fold(0.0f64, f64::max) * (1.0 + 1e-9) + 1e-12
    };
    if shift > 0.0 {
        poly.add_term(
            Monomial::new(&[0, 0]).unwrap_or_else(|| unreachable!()),
            -shift,
        );
    }
    shift
}

/// The refusal of a barrier that is not positive at the rest state z = 0 (`at_rest`), with
/// the true margin there and why the fit lost it.
fn negative_at_rest(
    grids: &MarginGrids,
    c: Constraint,
    scaling: &Scaling,
    settings: &BarrierSettings,
    (at_rest, guard, shift): (f64, f64, f64),
) -> BarrierError {
    let margin = scaling
        .map
        .inverse(scaling.x0)
        .and_then(|x| worst_margin(&grids.airframes, c, x[0] / RAD_PER_DEG, x[1] / RAD_PER_DEG))
        .unwrap_or(f64::NAN);
    let why = if margin.is_nan() {
        "the model does not take the rest state".to_string()
    } else if margin < guard {
        format!(
            "below the fit's guard band ({guard:.3e} N, {} of the median |margin| over the region), inside which states count as unsafe",
            settings.guard_fraction
        )
    } else {
        format!(
            "above the fit's guard band ({guard:.3e} N), but unsafe samples lie so near it that the degree-{} barrier, held at or below -{} there and shifted down by {shift:.3e}, is negative at the rest state",
            settings.degree, settings.unsafe_margin
        )
    };
    BarrierError::NegativeAtRest {
        constraint: c.label(),
        value: at_rest,
        margin,
        why,
    }
}

/// [`fit_barrier_over`] on margins already computed (`grids`: their airframes, region and
/// grid sizes are the fit's; the rest of `settings` is read here): the LP on the guarded
/// fitting grid, cuts from the verification grid, a final downward shift, and the check at
/// the rest state.
pub fn fit_barrier_on(
    grids: &MarginGrids,
    c: Constraint,
    scaling: &Scaling,
    settings: &BarrierSettings,
) -> Result<Barrier, BarrierError> {
    if c == Constraint::Nose {
        return Err(BarrierError::NotFitted);
    }
    let basis = Monomial::all(2, 0, settings.degree);
    let samples = MarginGrids::in_z(&grids.coarse, c, scaling);
    let guarded = guard_samples(&samples, c, settings)?;
    let guard = guarded.guard;
    let fine = MarginGrids::in_z(&grids.fine, c, scaling);
    let Fit {
        mut poly,
        hard,
        admitted_first,
    } = fit_with_cuts(c, &basis, &guarded, &fine, settings)?;
    let shift = shift_below_unsafe(&mut poly, &fine, guard);
    // The rest state is z = 0: a barrier that excludes it leaves no funnel (Algorithm 2 would
    // refuse it later, with less to say about why).
    let at_rest = poly.coeff(&Monomial::ONE);
    if at_rest.is_nan() || at_rest <= 0.0 {
        return Err(negative_at_rest(
            grids,
            c,
            scaling,
            settings,
            (at_rest, guard, shift),
        ));
    }
    let cell = grids.region.cell_area(grids.fine_per_axis);
    let safe_area = fine.iter().filter(|(_, mi)| *mi >= 0.0).count() as f64 * cell;
    let p = poly.point_eval();
    let lost = fine
        .iter()
        .filter(|(z, mi)| *mi >= 0.0 && p.eval(z) < 0.0)
        .count() as f64
        * cell;
    Ok(Barrier {
        constraint: c,
        poly,
        exact: false,
        report: Some(BarrierReport {
            fit_samples: samples.len(),
            verify_points: fine.len(),
            unsafe_admitted_before_cuts: admitted_first.unwrap_or(0),
            hard_constraints: hard.len(),
            shift,
            safe_area_deg2_per_s: safe_area,
            lost_area_deg2_per_s: lost,
        }),
    })
}

/// The fitting LP (see the module docs) for hard unsafe points and soft safe samples.
fn solve_lp(
    c: Constraint,
    basis: &[Monomial],
    hard: &[[f64; 2]],
    safe: &[([f64; 2], f64)],
    sigma: f64,
    settings: &BarrierSettings,
) -> Result<Poly, BarrierError> {
    let unsafe_margin = settings.unsafe_margin;
    // Variables: the coefficients, then one slack per safe sample. Rows: unsafe, safe, slacks.
    let m = basis.len();
    let ns = safe.len();
    let n = m + ns;
    let rows = hard.len() + 2 * ns;
    let nnz = (hard.len() + ns) * m + 2 * ns;
    let (mut ii, mut jj, mut vv) = (
        Vec::with_capacity(nnz),
        Vec::with_capacity(nnz),
        Vec::with_capacity(nnz),
    );
    let mut b = Vec::with_capacity(rows);
    for (row, z) in hard.iter().enumerate() {
        for (k, mono) in basis.iter().enumerate() {
            ii.push(row);
            jj.push(k);
            vv.push(mono.eval(z));
        }
        b.push(-unsafe_margin);
    }
    for (s, (z, mi)) in safe.iter().enumerate() {
        let row = hard.len() + s;
        for (k, mono) in basis.iter().enumerate() {
            ii.push(row);
            jj.push(k);
            vv.push(-mono.eval(z));
        }
        ii.push(row);
        jj.push(m + s);
        vv.push(-1.0);
        b.push(-(mi / sigma).min(1.0));
    }
    for s in 0..ns {
        ii.push(hard.len() + ns + s);
        jj.push(m + s);
        vv.push(-1.0);
        b.push(0.0);
    }
    let a = CscMatrix::new_from_triplets(rows, n, ii, jj, vv);
    let p = CscMatrix::zeros((n, n));
    let mut q = vec![0.0; n];
    // The mean or the sum of the hinge losses: the same optimum, scaled differently.
    q[m..].fill(if settings.lp_mean_loss {
        1.0 / ns as f64
    } else {
        1.0
    });
    let cones = [NonnegativeConeT(rows)];
    let setup = |detail: String| BarrierError::Setup {
        constraint: c.label(),
        detail,
    };
    let lp_settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(settings.lp_tolerance)
        .tol_gap_rel(settings.lp_tolerance)
        .tol_feas(settings.lp_tolerance)
        .iterative_refinement_enable(settings.lp_iterative_refinement)
        .build()
        .map_err(|e| setup(format!("{e:?}")))?;
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, lp_settings)
        .map_err(|e| setup(format!("{e:?}")))?;
    solver.solve();
    // The LP's optimality is not what makes a barrier sound (the fine-grid check and shift
    // are), so a reduced-accuracy solution is still a usable fit.
    let status = crate::sos::status::from_clarabel(solver.solution.status);
    if !matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
        return Err(BarrierError::Solver {
            constraint: c.label(),
            status,
        });
    }
    Ok(Poly::from_terms(
        2,
        basis
            .iter()
            .copied()
            .zip(solver.solution.x[..m].iter().copied()),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shared grids hold, for each constraint, what each fit computed for itself before
    /// them: `worst_margin` at every grid state the models take, in z. Two airframes (a
    /// parameter box's vertices), so the worst is over both.
    #[test]
    fn shared_margins_are_each_constraints_worst_margins_on_the_fit_grids() {
        let nominal = Airframe::nominal();
        let afs = [
            nominal,
            Airframe {
                mass_kg: 0.2,
                ..nominal
            },
        ];
        let region = Region {
            q_a_deg: (40.0, 120.0),
            q_a_dot_deg_s: (-300.0, 300.0),
        };
        let settings = BarrierSettings {
            samples: 12,
            verify_factor: 2,
            ..BarrierSettings::default()
        };
        let scaling = Scaling {
            map: StateMap::Pitch,
            x0: [80.0 * RAD_PER_DEG, 0.0],
            d: [0.3, 2.0],
        };
        let grids = MarginGrids::new(&afs, &region, &settings);
        for c in Constraint::ALL {
            for (grid, n) in [(&grids.coarse, 12), (&grids.fine, 24)] {
                let reference: Vec<([f64; 2], f64)> = region
                    .grid(n)
                    .filter_map(|(q, r)| {
                        worst_margin(&afs, c, q, r)
                            .map(|m| (scaling.to_z(&[q * RAD_PER_DEG, r * RAD_PER_DEG]), m))
                    })
                    .collect();
                assert!(!reference.is_empty(), "{c:?}");
                let shared = MarginGrids::in_z(grid, c, &scaling);
                assert_eq!(
                    shared
                        .iter()
                        .map(|(z, m)| (z.map(f64::to_bits), m.to_bits()))
                        .collect::<Vec<_>>(),
                    reference
                        .iter()
                        .map(|(z, m)| (z.map(f64::to_bits), m.to_bits()))
                        .collect::<Vec<_>>(),
                    "{c:?}, {n} × {n}"
                );
            }
        }
    }
}
