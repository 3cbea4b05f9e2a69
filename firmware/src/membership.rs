//! Box membership with subdivision: is a box of touchdown states certainly inside the certified
//! set F ∪ basin (the proved funnel and its proved basin), certainly outside it, or neither, to
//! within a fixed budget of interval evaluations. A leaf is inside when it is inside F or
//! wholly covered by basin cells, so a box that straddles F and the basin is split until each
//! leaf lies in one of them.
//!
//! The natural interval extension of V and the barriers over a box is loose (every monomial
//! is bounded on its own), so a box that is inside may not be proven inside in one
//! evaluation. Here a box that is not decided is bisected along its wider side (relative to
//! the funnel's scaling) and both halves are judged, depth first, until every leaf is decided
//! or the budget of evaluations is spent. A box is inside only if every leaf is proven inside;
//! certainly outside only if every leaf is proven outside (sup B_i < 0 or inf V > level).
//! Undecided after the budget means "not proven": never inside.
//!
//! [`judge_span`] judges the time pieces of an estimate's span with it.
//!
//! Fixed-size stack, no heap, no panic.

use perch_shared::funnel::{BoxEvaluation, Funnel, MAX_BARRIERS, Membership};
use perch_shared::interval::Interval;

use crate::estimator::PitchEstimate;
use crate::prediction::{TIME_PIECES, state_box};

/// Deepest bisection (a box is split at most this many times along its way down).
pub const MAX_DEPTH: usize = 12;

/// What a judged box is, and the bounds over the leaves evaluated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Judgement {
    /// `Inside` if every leaf was proven inside; otherwise the first failing condition of the
    /// first leaf not proven inside.
    pub membership: Membership,
    /// Every leaf was proven outside (the whole box is certainly outside the funnel).
    pub certainly_outside: bool,
    /// Largest upper bound of V over the leaves evaluated (an upper bound of V over the box
    /// when `membership` is `Inside`).
    pub v_upper: f64,
    /// Smallest lower bound of each barrier over the leaves evaluated.
    pub margins_lower: [f64; MAX_BARRIERS],
    /// Interval evaluations spent.
    pub evaluations: u32,
}

/// A leaf is certainly outside: some condition fails over the whole leaf, or the leaf reaches
/// outside the coordinates' domain at all four corners (the domain of a leg-angle funnel is
/// q_A below the straight-leg limit, an interval in q_A for every q̇_A: a box whose corners
/// are all beyond it is wholly beyond it).
fn leaf_outside(funnel: &Funnel, leaf: [Interval; 2], e: &BoxEvaluation) -> bool {
    // Part of the leaf may be in a basin cell: not certainly outside F ∪ basin.
    if e.touches_basin {
        return false;
    }
    if e.outside_domain {
        let [q, qd] = leaf;
        return [q.lo(), q.hi()].iter().all(|&a| {
            [qd.lo(), qd.hi()]
                .iter()
                .all(|&b| funnel.evaluate([a, b]).outside_domain)
        });
    }
    (e.v.is_bounded() && e.v.lo() > e.level)
        || e.margins().iter().any(|m| m.is_bounded() && m.hi() < 0.0)
}

fn bisect(b: [Interval; 2], scale: [f64; 2]) -> Option<([Interval; 2], [Interval; 2])> {
    let [x, y] = b;
    let along_x = x.width() / scale[0] >= y.width() / scale[1];
    let split = |i: Interval| {
        let mid = 0.5 * i.lo() + 0.5 * i.hi();
        Some((Interval::new(i.lo(), mid)?, Interval::new(mid, i.hi())?))
    };
    if along_x {
        let (l, r) = split(x)?;
        Some(([l, y], [r, y]))
    } else {
        let (l, r) = split(y)?;
        Some(([x, l], [x, r]))
    }
}

/// The question a judgement answers; it stops as soon as the answer is known.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Question {
    /// Is the whole box inside? (stops at the first leaf not proven inside)
    Inside,
    /// Is the whole box outside? (stops at the first leaf not proven outside)
    Outside,
}

/// Judge `bx` against `funnel` with at most `budget` interval evaluations (≥ 1).
///
/// Not inlined: one frame for its leaf stack, shared by every time piece (stack budget).
#[inline(never)]
pub fn judge(funnel: &Funnel, bx: [Interval; 2], budget: u32, question: Question) -> Judgement {
    let n = funnel.n_barriers().min(MAX_BARRIERS);
    let scaling = funnel.data().scaling;
    // Split in proportion to the funnel's own scales in SI (the scaling of its coordinates;
    // for leg-angle coordinates the proportion is close enough for a splitting rule).
    let scale = [scaling[0].abs().max(1e-12), scaling[1].abs().max(1e-12)];
    let mut out = Judgement {
        membership: Membership::Inside,
        certainly_outside: true,
        v_upper: f64::NEG_INFINITY,
        margins_lower: [f64::INFINITY; MAX_BARRIERS],
        evaluations: 0,
    };
    let mut stack: [([Interval; 2], u8); MAX_DEPTH + 2] = [(bx, 0); MAX_DEPTH + 2];
    let mut top = 1usize;
    let mut first_failure: Option<Membership> = None;
    while top > 0 {
        top -= 1;
        let Some(&(leaf, depth)) = stack.get(top) else {
            break;
        };
        let e = funnel.evaluate_box(leaf);
        out.evaluations += 1;
        if e.v.is_bounded() {
            out.v_upper = out.v_upper.max(e.v.hi());
        } else {
            out.v_upper = f64::INFINITY;
        }
        for (slot, m) in out.margins_lower.iter_mut().zip(e.margins()).take(n) {
            *slot = slot.min(if m.is_bounded() {
                m.lo()
            } else {
                f64::NEG_INFINITY
            });
        }
        let m = e.membership();
        // Inside F, or wholly inside the proved basin: the leaf is in the certified set.
        if e.inside() {
            out.certainly_outside = false;
            if question == Question::Outside {
                out.membership = first_failure.unwrap_or(Membership::OutsideLevel);
                return out;
            }
            continue;
        }
        let outside = leaf_outside(funnel, leaf, &e);
        if outside {
            first_failure.get_or_insert(m);
            if question == Question::Inside {
                out.certainly_outside = false;
                out.membership = m;
                return out;
            }
            continue;
        }
        // Undecided leaf: split if allowed, else give up on both questions.
        let can_split = usize::from(depth) < MAX_DEPTH
            && out.evaluations + (top as u32) + 2 <= budget
            && top + 2 <= stack.len();
        match (can_split, bisect(leaf, scale)) {
            (true, Some((a, b))) => {
                if let Some(s) = stack.get_mut(top) {
                    *s = (a, depth + 1);
                }
                if let Some(s) = stack.get_mut(top + 1) {
                    *s = (b, depth + 1);
                }
                top += 2;
            }
            _ => {
                first_failure.get_or_insert(m);
                out.certainly_outside = false;
                out.membership = first_failure.unwrap_or(m);
                return out;
            }
        }
    }
    if let Some(m) = first_failure {
        out.membership = m;
    } else {
        out.certainly_outside = false;
    }
    out
}

/// Judge every time piece of the estimate's span; returns the hull of the pieces' boxes and
/// the combined judgement: inside only if every piece is, certainly outside only if every
/// piece is (the first piece that decides the answer gives the reason).
pub fn judge_span(
    funnel: &Funnel,
    est: &PitchEstimate,
    budget: u32,
    question: Question,
) -> ([Interval; 2], Judgement) {
    let mut hull: Option<[Interval; 2]> = None;
    let mut all = Judgement {
        membership: Membership::Inside,
        certainly_outside: true,
        v_upper: f64::NEG_INFINITY,
        margins_lower: [f64::INFINITY; MAX_BARRIERS],
        evaluations: 0,
    };
    let mut decided = false;
    for i in 0..TIME_PIECES {
        let bx = state_box(est, i);
        hull = Some(match hull {
            None => bx,
            Some([a, b]) => [hull_of(a, bx[0]), hull_of(b, bx[1])],
        });
        if decided {
            continue;
        }
        let j = judge(funnel, bx, budget, question);
        all.evaluations += j.evaluations;
        all.v_upper = all.v_upper.max(j.v_upper);
        for (slot, m) in all.margins_lower.iter_mut().zip(j.margins_lower) {
            *slot = slot.min(m);
        }
        match question {
            Question::Inside if j.membership != Membership::Inside => {
                all.membership = j.membership;
                all.certainly_outside = false;
                decided = true;
            }
            Question::Outside if !j.certainly_outside => {
                all.certainly_outside = false;
                decided = true;
            }
            Question::Outside if all.membership == Membership::Inside => {
                all.membership = j.membership;
            }
            _ => {}
        }
    }
    if question == Question::Inside && all.membership == Membership::Inside {
        all.certainly_outside = false;
    }
    (hull.unwrap_or([Interval::ENTIRE; 2]), all)
}

fn hull_of(a: Interval, b: Interval) -> Interval {
    Interval::new(a.lo().min(b.lo()), a.hi().max(b.hi())).unwrap_or(Interval::ENTIRE)
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use perch_shared::funnel::example;

    const DEG: f64 = core::f64::consts::PI / 180.0;

    fn bx(q: f64, qd: f64, rq: f64, rqd: f64) -> [Interval; 2] {
        [
            Interval::around(q * DEG, rq * DEG),
            Interval::around(qd * DEG, rqd * DEG),
        ]
    }

    #[test]
    fn subdivision_proves_more_and_never_contradicts_points() {
        let f = example::ellipse_with_nose_barrier().unwrap();
        let mut proven_more = 0;
        for qi in 0..30 {
            for qdi in 0..30 {
                let (q, qd) = (88.0 + f64::from(qi) * 0.6, -60.0 + f64::from(qdi) * 4.0);
                let b = bx(q, qd, 0.3, 2.0);
                let one = judge(&f, b, 1, Question::Inside);
                let many = judge(&f, b, 64, Question::Inside);
                let out = judge(&f, b, 64, Question::Outside);
                if one.membership == Membership::Inside {
                    assert_eq!(many.membership, Membership::Inside);
                }
                // every corner and the centre of the box, inside the funnel or not
                let points = |want: bool| {
                    [
                        (-1.0, -1.0),
                        (-1.0, 1.0),
                        (1.0, -1.0),
                        (1.0, 1.0),
                        (0.0, 0.0),
                    ]
                    .iter()
                    .all(|(a, c)| f.inside([(q + a * 0.3) * DEG, (qd + c * 2.0) * DEG]) == want)
                };
                if many.membership == Membership::Inside {
                    assert!(points(true));
                    if one.membership != Membership::Inside {
                        proven_more += 1;
                    }
                }
                assert!(!(out.certainly_outside && many.membership == Membership::Inside));
                if out.certainly_outside {
                    assert!(points(false));
                }
                assert!(many.evaluations <= 64);
            }
        }
        // The example's V is a sum of squares, whose natural interval extension is already
        // exact: subdivision can only agree with one evaluation here.
        assert_eq!(proven_more, 0);
    }
}
