//! The branch-and-bound over one cell of the grid on R = [−r, r]²: classify a box (outside
//! the funnel, or every condition decided on it), bisect its longer side when undecided,
//! and turn a box below the minimum size that still fails into a refutation when a point
//! evaluation in it violates the condition (`docs/proof.md`, "The branch-and-bound").
//!
//! Depth-first on a fixed stack, single-threaded: no allocation, no panics.

// `!(a <= b)` is deliberate throughout: it is true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::evaluate::{self, Geometry, Need, Sensitivity, Shape, ZBox};
use super::local::Local;
use super::{Condition, Outcome, Settings};
use crate::funnel::MAX_BARRIERS;
use crate::interval::Interval;
use crate::model::Constraint;

/// Depth of the fixed stack (each bisection adds one entry; 2 × the deepest bisection).
const STACK: usize = 200;
/// Over a parameter box: below this width (z), an undecided box is retried on halves of the
/// parameter box (the overestimate over the parameters does not shrink with the state box).
const PARAMETER_SPLIT_WIDTH: f64 = 1e-3;
/// Over a parameter box: how many times it may be halved for one state box.
const PARAMETER_SPLITS: u32 = 6;

/// What one cell gave.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CellResult {
    /// Boxes evaluated.
    pub boxes: u64,
    /// The narrowest box width (z) that was decided.
    pub smallest_box: f64,
    /// How the cell ended.
    pub end: Outcome,
}

fn ends(z: &ZBox) -> [[f64; 2]; 2] {
    [[z[0].lo(), z[0].hi()], [z[1].lo(), z[1].hi()]]
}

/// The first condition that is not decided on the box, or `None` if the box is done.
pub(crate) fn classify(g: &Geometry<'_>, local: &Local, z: &ZBox) -> Option<Condition> {
    classify_with_split(g, local, z).map(|(c, _)| c)
}

/// [`classify`], with the uncertain parameter whose interval accounts most for the
/// undecided quantity's width (`None`: one airframe, or no parameter term), the one to split.
fn classify_with_split(
    g: &Geometry<'_>,
    local: &Local,
    z: &ZBox,
) -> Option<(Condition, Option<usize>)> {
    let whole = Shape::of(g, z);
    if whole.outside(g) {
        return None;
    }
    // Only box ∩ F matters: cut the box down to the side of each linear barrier it may
    // touch (the exact nose barrier is linear), so the nose margin is judged on F alone.
    let cut = contract(g, *z)?;
    let shape = if cut == *z {
        whole
    } else {
        let shape = Shape::of(g, &cut);
        if shape.outside(g) {
            return None;
        }
        shape
    };
    let z = &cut;
    // Which of (a) and (b) apply on the box: (a) where V may reach δ, (b) for each B_i that
    // may reach 0. Only those rates are computed, and the conditions below read `need`, so a
    // rate left out is never read.
    let mut need = Need {
        v_dot: shape.v.hi() >= local.delta,
        b_dot: [false; MAX_BARRIERS],
    };
    for (wanted, b) in need
        .b_dot
        .iter_mut()
        .zip(shape.b.iter())
        .take(g.n_barriers())
    {
        *wanted = b.lo() <= 0.0;
    }
    let Ok(dy) = evaluate::dynamics_for(g, z, need) else {
        return Some((Condition::Domain, None));
    };
    let sens = &dy.sensitivity;
    for ((m, c), terms) in dy
        .margins
        .iter()
        .zip(Constraint::ALL)
        .zip(sens.margins.iter())
    {
        if !(m.lo() >= 0.0) {
            return Some((Condition::Safety(c), Sensitivity::largest(terms)));
        }
    }
    if need.v_dot && !(dy.v_dot.hi() < 0.0) {
        return Some((Condition::Decrease, Sensitivity::largest(&sens.v_dot)));
    }
    if shape.v.lo() <= local.delta && !(local.w_of(z).hi() <= local.w) {
        return Some((Condition::Local, None));
    }
    for ((i, (wanted, bd)), terms) in (0u8..)
        .zip(need.b_dot.iter().zip(dy.b_dot.iter()))
        .zip(sens.b_dot.iter())
        .take(g.n_barriers())
    {
        if *wanted && !(bd.lo() > 0.0) {
            return Some((
                Condition::Inflow { barrier: i },
                Sensitivity::largest(terms),
            ));
        }
    }
    None
}

/// [`classify`], and over a parameter box, when a condition is undecided, again on both halves
/// of the parameter box (up to `splits` times): every condition is pointwise in the
/// parameters, so the box is done when it is done on both halves. The condition reported is
/// the first half's that stays undecided.
fn classify_split(g: &Geometry<'_>, local: &Local, z: &ZBox, splits: u32) -> Option<Condition> {
    let (first, largest) = classify_with_split(g, local, z)?;
    // Exact parameters (or no split left): the undecided condition stands. Otherwise split
    // the parameter that accounts most for the undecided enclosure (the widest relative to
    // the box when no term says).
    let halves = largest
        .and_then(|j| g.split_parameter(j))
        .or_else(|| g.split_parameters());
    let Some(halves) = halves.filter(|_| splits > 0) else {
        return Some(first);
    };
    halves
        .iter()
        .find_map(|h| classify_split(h, local, z, splits - 1))
}

/// The box cut to {B ≥ 0} for every barrier of degree ≤ 1, B = c + a z₁ + b z₂: z₁ ≥ (−c − b z₂)/a
/// for a > 0, ≤ for a < 0, and the same for z₂, in interval arithmetic. `None` when the cut
/// box is empty (the box lies outside F).
fn contract(g: &Geometry<'_>, z: ZBox) -> Option<ZBox> {
    let mut z = z;
    for bar in g.funnel.data().barriers.iter() {
        if bar.poly.degree() > 1 {
            continue;
        }
        let (c, a, b) = (
            bar.poly.coefficient(0, 0),
            bar.poly.coefficient(1, 0),
            bar.poly.coefficient(0, 1),
        );
        for (axis, (own, other)) in [(0usize, (a, b)), (1, (b, a))] {
            if own == 0.0 {
                continue;
            }
            let (Some(&zo), Some(&zx)) = (z.get(1 - axis), z.get(axis)) else {
                continue;
            };
            // own·z_axis ≥ −c − other·z_other.
            let bound = (-(zo * other) - c) / own;
            let cut = if own > 0.0 {
                Interval::new(zx.lo().max(bound.lo()), zx.hi())
            } else {
                Interval::new(zx.lo(), zx.hi().min(bound.hi()))
            };
            if !bound.is_bounded() {
                continue;
            }
            match (cut, z.get_mut(axis)) {
                (Some(cut), Some(slot)) => *slot = cut,
                (None, _) => return None,
                _ => {}
            }
        }
    }
    Some(z)
}

fn point_box(p: [f64; 2]) -> ZBox {
    [Interval::point(p[0]), Interval::point(p[1])]
}

/// A certain violation of `condition` at the point p for some parameter sample (the one
/// airframe when exact; the box's vertices and centre when uncertain: a violation at one
/// parameter value of the box is a true counterexample), with the violating value.
fn violates(g: &Geometry<'_>, local: &Local, condition: Condition, p: [f64; 2]) -> Option<f64> {
    if !g.is_uncertain() {
        return violates_at(g, local, condition, p);
    }
    (0..g.n_samples()).find_map(|i| {
        let af = g.sample(i);
        violates_at(&g.on(&af), local, condition, p)
    })
}

/// A certain violation of `condition` at the point p, on the geometry's parameters.
fn violates_at(g: &Geometry<'_>, local: &Local, condition: Condition, p: [f64; 2]) -> Option<f64> {
    let z = point_box(p);
    let shape = Shape::of(g, &z);
    let inside_except = |skip: Option<usize>| {
        shape.v.hi() <= g.level()
            && shape
                .b
                .iter()
                .take(g.n_barriers())
                .enumerate()
                .all(|(i, b)| Some(i) == skip || b.lo() >= 0.0)
    };
    match condition {
        Condition::Inflow { barrier } => {
            let i = usize::from(barrier);
            let dy = evaluate::dynamics(g, &z).ok()?;
            let b = shape.b.get(i)?;
            let bd = dy.b_dot.get(i)?;
            // On the zero set to rounding, in the funnel otherwise, flowing out.
            (inside_except(Some(i)) && b.mag() < 1e-9 && bd.hi() <= 0.0).then_some(bd.hi())
        }
        _ if !inside_except(None) => None,
        Condition::Domain => match evaluate::dynamics(g, &z) {
            Err(e) => Some(e.cos_leg.mag()),
            Ok(_) => None,
        },
        Condition::Safety(c) => {
            let dy = evaluate::dynamics(g, &z).ok()?;
            let k = Constraint::ALL.iter().position(|x| *x == c)?;
            let m = dy.margins.get(k)?;
            (m.hi() < 0.0).then_some(m.hi())
        }
        Condition::Decrease => {
            let dy = evaluate::dynamics(g, &z).ok()?;
            (shape.v.lo() >= local.delta && dy.v_dot.lo() >= 0.0).then_some(dy.v_dot.lo())
        }
        Condition::Local => {
            let w = local.w_of(&z);
            (shape.v.hi() <= local.delta && w.lo() > local.w).then_some(w.lo())
        }
        Condition::Bounded | Condition::LocalArgument | Condition::UnsupportedParameters => None,
    }
}

/// A point of the box on the zero set of barrier `i` (to rounding), by bisection between
/// two corners of opposite sign.
fn zero_of_barrier(g: &Geometry<'_>, i: usize, z: &ZBox) -> Option<[f64; 2]> {
    let poly = &g.funnel.data().barriers.get(i)?.poly;
    let corners = [
        [z[0].lo(), z[1].lo()],
        [z[0].hi(), z[1].lo()],
        [z[0].hi(), z[1].hi()],
        [z[0].lo(), z[1].hi()],
    ];
    let centre = [z[0].midpoint(), z[1].midpoint()];
    let b_c = poly.eval(centre[0], centre[1]);
    for c in corners {
        if poly.eval(c[0], c[1]) * b_c <= 0.0 {
            let (mut a, mut b) = (centre, c);
            for _ in 0..80 {
                let m = [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])];
                if poly.eval(m[0], m[1]) * b_c > 0.0 {
                    a = m;
                } else {
                    b = m;
                }
            }
            return Some(b);
        }
    }
    None
}

/// A counterexample to `condition` in the box, if a point evaluation shows one.
fn counterexample(
    g: &Geometry<'_>,
    local: &Local,
    condition: Condition,
    z: &ZBox,
) -> Option<([f64; 2], f64)> {
    let mut candidates = [[z[0].midpoint(), z[1].midpoint()]; 6];
    let corners = [
        [z[0].lo(), z[1].lo()],
        [z[0].hi(), z[1].lo()],
        [z[0].hi(), z[1].hi()],
        [z[0].lo(), z[1].hi()],
    ];
    for (slot, c) in candidates.iter_mut().skip(1).zip(corners) {
        *slot = c;
    }
    if let Condition::Inflow { barrier } = condition
        && let (Some(p), Some(slot)) = (
            zero_of_barrier(g, usize::from(barrier), z),
            candidates.get_mut(5),
        )
    {
        *slot = p;
    }
    candidates
        .iter()
        .find_map(|p| violates(g, local, condition, *p).map(|v| (*p, v)))
}

fn halves(z: &ZBox) -> [ZBox; 2] {
    let split = |x: Interval| {
        let m = x.midpoint();
        (
            Interval::new(x.lo(), m).unwrap_or(x),
            Interval::new(m, x.hi()).unwrap_or(x),
        )
    };
    if z[0].width() >= z[1].width() {
        let (a, b) = split(z[0]);
        [[a, z[1]], [b, z[1]]]
    } else {
        let (a, b) = split(z[1]);
        [[z[0], a], [z[0], b]]
    }
}

/// The branch-and-bound on one cell, with at most `budget` boxes.
pub(crate) fn prove_cell(
    g: &Geometry<'_>,
    local: &Local,
    settings: &Settings,
    cell: ZBox,
    budget: u64,
) -> CellResult {
    let mut stack = [cell; STACK];
    let mut top = 1usize;
    let mut boxes = 0u64;
    let mut smallest = f64::INFINITY;
    while top > 0 {
        top -= 1;
        let Some(&z) = stack.get(top) else { break };
        boxes += 1;
        let width = z[0].width().max(z[1].width());
        let splits = if width < PARAMETER_SPLIT_WIDTH {
            PARAMETER_SPLITS
        } else {
            0
        };
        let Some(condition) = classify_split(g, local, &z, splits) else {
            smallest = smallest.min(width);
            continue;
        };
        let undecided = Outcome::Undecided {
            condition,
            zbox: ends(&z),
        };
        if width < settings.min_box
            && let Some((point, value)) = counterexample(g, local, condition, &z)
        {
            {
                return CellResult {
                    boxes,
                    smallest_box: smallest.min(width),
                    end: Outcome::Refuted {
                        condition,
                        zbox: ends(&z),
                        point,
                        value,
                    },
                };
            }
        }
        if width < settings.floor_box || boxes >= budget || top + 2 > STACK {
            return CellResult {
                boxes,
                smallest_box: smallest.min(width),
                end: undecided,
            };
        }
        for h in halves(&z) {
            if let Some(slot) = stack.get_mut(top) {
                *slot = h;
                top += 1;
            }
        }
    }
    CellResult {
        boxes,
        smallest_box: smallest,
        end: Outcome::Proved,
    }
}
