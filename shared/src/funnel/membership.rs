//! Membership: V and the barriers of a validated [`Funnel`] at a state or over a box of
//! states, through the artifact's state map and normalisation. The point path evaluates every
//! polynomial in one pass over a packed coefficient table; the box path uses sound interval
//! bounds.
//!
//! Runs on the aircraft: never allocates, never panics, and never reports "inside" for a NaN
//! state or a box it could not bound.

// `!(a <= b)` is deliberate throughout: it is true for NaN, so NaN always fails membership.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::{Constraint, Funnel, FunnelData, MAX_BARRIERS};
use crate::interval::Interval;
use crate::poly::IntervalMonomials;

/// Lanes of the packed coefficient table: V and up to [`MAX_BARRIERS`] barriers, padded to 8.
const LANES: usize = 8;

/// All polynomials of the funnel in one table, `rows[k][lane]` = coefficient of monomial `k`
/// in polynomial `lane` (0 = V, 1.. = barriers; 0 beyond a polynomial's degree and in unused
/// lanes). One pass over the monomials then evaluates everything with vectorisable 8-wide
/// multiply-adds: this is the point-membership fast path. (A monomial that overflows to ∞
/// turns the zero coefficients of lower-degree polynomials into NaN; such a state is absurdly
/// far outside and NaN is never inside, so this only ever errs toward NO-GO.)
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Packed {
    rows: [[f64; LANES]; crate::poly::MAX_TERMS],
}

impl Packed {
    pub(super) fn new(data: &FunnelData) -> Self {
        let mut packed = Self {
            rows: [[0.0; LANES]; crate::poly::MAX_TERMS],
        };
        packed.fill(data);
        packed
    }

    /// Rebuild the table from `data` in place (no table-sized temporary: boot decodes the
    /// funnel into the supervisor's storage).
    pub(super) fn fill(&mut self, data: &FunnelData) {
        for row in self.rows.iter_mut() {
            *row = [0.0; LANES];
        }
        let polys = core::iter::once(&data.v).chain(data.barriers.iter().map(|b| &b.poly));
        for (lane, p) in polys.enumerate().take(LANES) {
            for (row, c) in self.rows.iter_mut().zip(p.coefficients()) {
                if let Some(slot) = row.get_mut(lane) {
                    *slot = *c;
                }
            }
        }
    }

    /// `[V, B_1, …]` at `z`, for monomials up to `degree`: each grlex row of monomials is
    /// built from the previous one (row d+1 = row d · x, then last · y, the same recurrence
    /// as `poly::Monomials`) and consumed at once, so nothing larger than one row is stored.
    #[inline]
    fn eval(&self, z0: f64, z1: f64, degree: u8) -> [f64; LANES] {
        let mut acc = [0.0f64; LANES];
        let mut row = [0.0f64; crate::poly::MAX_DEGREE as usize + 1];
        row[0] = 1.0;
        let mut coeff_rows = self.rows.iter();
        for d in 0..=usize::from(degree.min(crate::poly::MAX_DEGREE)) {
            for (mk, coeffs) in row.iter().take(d + 1).zip(&mut coeff_rows) {
                for (a, c) in acc.iter_mut().zip(coeffs) {
                    *a += c * mk;
                }
            }
            // Advance to degree d + 1.
            let last = row.get(d).copied().unwrap_or(0.0);
            for r in row.iter_mut().take(d + 1) {
                *r *= z0;
            }
            if let Some(next) = row.get_mut(d + 1) {
                *next = last * z1;
            }
        }
        acc
    }
}

/// How a point or box relates to the funnel; the first failing condition wins (V before
/// barriers, barriers in artifact order).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Membership {
    /// V ≤ level and every barrier ≥ 0 (for a box: over the whole box).
    Inside,
    /// The state is NaN / infinite, or the box could not be bounded.
    NotFinite,
    /// The state (or part of the box) is finite but outside the domain of the artifact's
    /// coordinates: beyond the straight-leg limit, where the tail cannot touch the wall.
    OutsideDomain,
    /// V exceeds the level (for a box: its upper bound does).
    OutsideLevel,
    /// A barrier is negative (for a box: its lower bound is).
    Barrier {
        /// Barrier index in the artifact.
        index: u8,
        /// The constraint it stands for.
        constraint: Constraint,
    },
}

/// The one membership rule for points and boxes, first failing condition first: outside the
/// coordinates' domain, not finite (a point) or not bounded (a box), V's upper value above the
/// level, then the first barrier whose lower value is below 0. NaN fails every comparison.
fn classify(
    outside_domain: bool,
    finite: bool,
    v_upper: f64,
    level: f64,
    barrier_lower: impl Iterator<Item = f64>,
    constraints: &[Constraint; MAX_BARRIERS],
) -> Membership {
    if outside_domain {
        return Membership::OutsideDomain;
    }
    if !finite {
        return Membership::NotFinite;
    }
    if !(v_upper <= level) {
        return Membership::OutsideLevel;
    }
    for ((i, lower), c) in (0u8..).zip(barrier_lower).zip(constraints) {
        if !(lower >= 0.0) {
            return Membership::Barrier {
                index: i,
                constraint: *c,
            };
        }
    }
    Membership::Inside
}

/// Which part of the certified set F ∪ basin a state (or a whole box) is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    /// The proved funnel F.
    Funnel,
    /// The proved basin (and not F).
    Basin,
    /// Neither (for a box: not certainly inside one of them).
    Outside,
}

impl Part {
    /// F first: inside F by F's own rule, else the basin if it holds the state (or box).
    fn of(funnel: Membership, in_basin: bool) -> Self {
        if funnel == Membership::Inside {
            Part::Funnel
        } else if in_basin {
            Part::Basin
        } else {
            Part::Outside
        }
    }

    /// The name in `perch eval`'s `part` column.
    pub const fn name(self) -> &'static str {
        match self {
            Part::Funnel => "funnel",
            Part::Basin => "basin",
            Part::Outside => "outside",
        }
    }
}

/// V and every barrier margin at one state (for `perch eval` and the decision record).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Evaluation {
    /// The state was finite but outside the coordinates' domain (V and margins are NaN).
    pub outside_domain: bool,
    /// V(z).
    pub v: f64,
    /// The certified level.
    pub level: f64,
    /// B_i(z), first `n_barriers` entries valid (rest 0).
    pub margins: [f64; MAX_BARRIERS],
    /// The constraint of each barrier, first `n_barriers` entries valid.
    pub constraints: [Constraint; MAX_BARRIERS],
    /// Number of barriers.
    pub n_barriers: u8,
    /// The state is in a cell of the proved basin.
    pub in_basin: bool,
}

impl Evaluation {
    /// The valid barrier margins.
    pub fn margins(&self) -> &[f64] {
        self.margins
            .get(..usize::from(self.n_barriers))
            .unwrap_or(&self.margins)
    }

    /// Classify (first failing condition).
    pub fn membership(&self) -> Membership {
        classify(
            self.outside_domain,
            self.v.is_finite() && self.margins().iter().all(|m| m.is_finite()),
            self.v,
            self.level,
            self.margins().iter().copied(),
            &self.constraints,
        )
    }

    /// In the certified set F ∪ basin: `V ≤ level` and every `B_i ≥ 0`, or in a basin cell
    /// (false for NaN).
    pub fn inside(&self) -> bool {
        self.part() != Part::Outside
    }

    /// Which part of F ∪ basin the state is in ([`Evaluation::membership`] is F's own rule).
    pub fn part(&self) -> Part {
        Part::of(self.membership(), self.in_basin)
    }
}

/// Interval bounds of V and every barrier over a box of states.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxEvaluation {
    /// The box was bounded but reached outside the coordinates' domain (every enclosure is
    /// then unbounded).
    pub outside_domain: bool,
    /// Enclosure of V over the box.
    pub v: Interval,
    /// The certified level.
    pub level: f64,
    /// Enclosures of B_i over the box, first `n_barriers` valid.
    pub margins: [Interval; MAX_BARRIERS],
    /// The constraint of each barrier.
    pub constraints: [Constraint; MAX_BARRIERS],
    /// Number of barriers.
    pub n_barriers: u8,
    /// The whole box lies in cells of the proved basin.
    pub in_basin: bool,
    /// Some of the box may lie in a basin cell (false only when certainly none does).
    pub touches_basin: bool,
}

impl BoxEvaluation {
    /// The valid barrier enclosures.
    pub fn margins(&self) -> &[Interval] {
        self.margins
            .get(..usize::from(self.n_barriers))
            .unwrap_or(&self.margins)
    }

    /// Classify: inside only if `sup V ≤ level` and `inf B_i ≥ 0` for every barrier.
    pub fn membership(&self) -> Membership {
        classify(
            self.outside_domain,
            self.v.is_bounded() && self.margins().iter().all(|m| m.is_bounded()),
            self.v.hi(),
            self.level,
            self.margins().iter().map(|m| m.lo()),
            &self.constraints,
        )
    }

    /// The whole box is inside F, or inside the basin ([`BoxEvaluation::membership`] is F's
    /// own rule).
    pub fn inside(&self) -> bool {
        self.part() != Part::Outside
    }

    /// Which part of F ∪ basin holds the whole box, if one does.
    pub fn part(&self) -> Part {
        Part::of(self.membership(), self.in_basin)
    }
}

impl Funnel {
    /// Normalised coordinates z = D⁻¹ (y(x) − y0) of an SI state (multiplication by the
    /// reciprocal of D, computed once at load). NaN where the map cannot take x (outside the
    /// kinematic range, or a non-finite state): such a state is never inside.
    #[inline]
    pub fn normalise(&self, x: [f64; 2]) -> [f64; 2] {
        self.map
            .forward(x)
            .map_or([f64::NAN; 2], |y| self.normalise_y(y))
    }

    /// z = D⁻¹ (y − y0) of coordinates y.
    #[inline]
    fn normalise_y(&self, y: [f64; 2]) -> [f64; 2] {
        let [i0, i1] = self.inv_scaling;
        let [e0, e1] = self.data.equilibrium;
        [(y[0] - e0) * i0, (y[1] - e1) * i1]
    }

    fn constraints(&self) -> [Constraint; MAX_BARRIERS] {
        let mut c = [Constraint::Nose; MAX_BARRIERS];
        for (slot, b) in c.iter_mut().zip(self.data.barriers.iter()) {
            *slot = b.constraint;
        }
        c
    }

    /// V and every barrier margin at the SI state `x = (q_A, q̇_A)`.
    #[inline]
    pub fn evaluate(&self, x: [f64; 2]) -> Evaluation {
        let y = self.map.forward(x);
        let [z0, z1] = y.map_or([f64::NAN; 2], |y| self.normalise_y(y));
        let [v, rest @ ..] = self.packed.eval(z0, z1, self.max_degree);
        let mut margins = [0.0; MAX_BARRIERS];
        for (slot, b) in margins.iter_mut().zip(rest).take(self.data.barriers.len()) {
            *slot = b;
        }
        Evaluation {
            outside_domain: y.is_none() && x.iter().all(|v| v.is_finite()),
            v,
            level: self.data.level,
            margins,
            constraints: self.constraints(),
            n_barriers: self.data.barriers.len() as u8,
            in_basin: !self.data.basin.is_empty() && self.data.basin.contains([z0, z1]),
        }
    }

    /// Point membership in F ∪ basin: V ≤ level and every B_i ≥ 0 at `x`, or `x` in a basin
    /// cell (false for NaN).
    #[inline]
    pub fn inside(&self, x: [f64; 2]) -> bool {
        let [z0, z1] = self.normalise(x);
        self.inside_funnel_z(z0, z1)
            || (!self.data.basin.is_empty() && self.data.basin.contains([z0, z1]))
    }

    /// Point membership in F alone: V ≤ level and every B_i ≥ 0 at `x` (false for NaN).
    #[inline]
    pub fn inside_funnel(&self, x: [f64; 2]) -> bool {
        let [z0, z1] = self.normalise(x);
        self.inside_funnel_z(z0, z1)
    }

    #[inline]
    fn inside_funnel_z(&self, z0: f64, z1: f64) -> bool {
        let [v, rest @ ..] = self.packed.eval(z0, z1, self.max_degree);
        v <= self.data.level
            && rest
                .iter()
                .take(self.data.barriers.len())
                .all(|b| *b >= 0.0)
    }

    /// Interval bounds of V and every barrier over the box `q_A ∈ x[0]`, `q̇_A ∈ x[1]` (SI).
    pub fn evaluate_box(&self, x: [Interval; 2]) -> BoxEvaluation {
        let [d0, d1] = self.data.scaling;
        let [e0, e1] = self.data.equilibrium;
        // y ⊇ y(box) by the map's interval extension, then z = (y − y0) / D, each step
        // outward-rounded (an exact division, not the rounded reciprocal the point evaluation
        // uses, so the box encloses the exact z).
        let Some(y) = self.map.forward_box(x) else {
            return BoxEvaluation {
                outside_domain: x[0].is_bounded() && x[1].is_bounded(),
                v: Interval::ENTIRE,
                level: self.data.level,
                margins: [Interval::ENTIRE; MAX_BARRIERS],
                constraints: self.constraints(),
                n_barriers: self.data.barriers.len() as u8,
                in_basin: false,
                touches_basin: !self.data.basin.is_empty(),
            };
        };
        let z0 = y[0].add_scalar(-e0).div_positive(d0);
        let z1 = y[1].add_scalar(-e1).div_positive(d1);
        let m = IntervalMonomials::new(z0, z1, self.max_degree);
        let mut margins = [Interval::ENTIRE; MAX_BARRIERS];
        for (slot, b) in margins.iter_mut().zip(self.data.barriers.iter()) {
            *slot = b.poly.eval_box_with(&m, z0, z1);
        }
        let basin = &self.data.basin;
        let meet = basin.meet(&[z0, z1]);
        let (in_basin, touches_basin) = (meet.covers, meet.touches);
        BoxEvaluation {
            outside_domain: false,
            v: self.data.v.eval_box_with(&m, z0, z1),
            level: self.data.level,
            margins,
            constraints: self.constraints(),
            n_barriers: self.data.barriers.len() as u8,
            in_basin,
            touches_basin,
        }
    }

    /// Box bounds for a state known to `centre ± radius` (SI, radius ≥ 0 per axis).
    pub fn evaluate_around(&self, centre: [f64; 2], radius: [f64; 2]) -> BoxEvaluation {
        self.evaluate_box([
            Interval::around(centre[0], radius[0]),
            Interval::around(centre[1], radius[1]),
        ])
    }

    /// Robust membership: the whole box `centre ± radius` is inside F ∪ basin.
    pub fn inside_box(&self, centre: [f64; 2], radius: [f64; 2]) -> bool {
        self.evaluate_around(centre, radius).inside()
    }
}
