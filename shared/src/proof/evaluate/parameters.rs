//! [`super::dynamics`] over a box of uncertain parameters: every output in the mean-value
//! form in z *and* in the parameters, with each parameter's share of its width (where the
//! search splits the parameter box).
//!
//! Must never return an enclosure that misses a true value for some parameter value of the
//! box, never allocate, never panic.

use core::f64::consts::FRAC_PI_2;

use super::{
    Dynamics, Field, Geometry, Need, OutsideRange, PolyMonomials, Sensitivity, ZBox, field_on,
};
use crate::dual::{Dual, Dual2};
use crate::funnel::MAX_BARRIERS;
use crate::interval::Interval;
use crate::model::uncertain::MAX_UNCERTAIN;
use crate::model::{Airframe, AirframeOf, Constraint};
use crate::poly::Poly2;

/// The offsets (Z, P) − (c_z, c_p) of the mean-value form in z and the uncertain
/// parameters: the state's two, then each wide parameter's (the rest 0).
struct Offsets<const N: usize>([Interval; N]);

impl<const N: usize> Offsets<N> {
    /// f(c) + ∇f(X)·(X − c), intersected with f's natural enclosure.
    fn mean_value(&self, c: Interval, d: Dual<Interval, N>) -> Interval {
        let mut acc = c;
        for (gi, oi) in d.grad.iter().zip(self.0.iter()) {
            acc = acc + *gi * *oi;
        }
        acc.intersect(d.value)
    }

    /// |∂f/∂p_j (P) · (p_j − c_j)| for each parameter j.
    fn parameter_terms(&self, d: &Dual<Interval, N>) -> [f64; MAX_UNCERTAIN] {
        let mut out = [0.0; MAX_UNCERTAIN];
        for (slot, (gi, oi)) in out.iter_mut().zip(d.grad.iter().zip(self.0.iter()).skip(2)) {
            let t = *gi * *oi;
            *slot = t.lo().abs().max(t.hi().abs());
        }
        out
    }
}

/// The airframe with one dual variable per wide parameter, after the two of z, and the
/// offsets of the mean-value form; `None` when a wide parameter finds no variable (more
/// wide parameters than `N − 2`: its midpoint would then be wrong).
fn seed_parameters<const N: usize>(
    af: &AirframeOf<Interval>,
    z: &ZBox,
    centre: [f64; 2],
) -> Option<(AirframeOf<Dual<Interval, N>>, Offsets<N>)> {
    let mut offset = [Interval::point(0.0); N];
    offset[0] = z[0] - centre[0];
    offset[1] = z[1] - centre[1];
    let mut next = 2usize;
    let mut unseeded = false;
    let seeded: AirframeOf<Dual<Interval, N>> = af.map_fields(|_, p| {
        // (`width` rounds up: a point interval's is the least subnormal, not 0.)
        if p.hi() > p.lo() {
            if let Some(slot) = offset.get_mut(next) {
                *slot = p - p.midpoint();
                next += 1;
                return Dual::variable(p, next - 1);
            }
            // A wide parameter without a variable: its midpoint below would be wrong.
            unseeded = true;
        }
        Dual::constant(p)
    });
    if unseeded {
        return None;
    }
    Some((seeded, Offsets(offset)))
}

/// V̇ and each Ḃ_i that `need` names (the others [`Interval::ENTIRE`], no terms), with
/// their parameter terms.
struct Rates {
    v_dot: Interval,
    v_terms: [f64; MAX_UNCERTAIN],
    b_dot: [Interval; MAX_BARRIERS],
    b_terms: [[f64; MAX_UNCERTAIN]; MAX_BARRIERS],
}

/// Ṗ = ∇P · ż in the mean-value form in z and the parameters, for V and the barriers
/// `need` names: ∇P at the centre against ż there, and ∇P over the box (a dual in all N
/// variables; P does not depend on p) against ż over the box.
fn rates_over_parameters<const N: usize>(
    g: &Geometry<'_>,
    z: &ZBox,
    need: Need,
    offsets: &Offsets<N>,
    (at_c, over): (&Field<Interval>, &Field<Dual<Interval, N>>),
) -> Rates {
    let centre = [z[0].midpoint(), z[1].midpoint()];
    let data = g.funnel.data();
    // The polynomials' monomials at the centre and over the box, only when a rate is asked for.
    let monomials = need.any().then(|| {
        (
            PolyMonomials::new(
                Dual::<Interval, 2>::variables([
                    Interval::point(centre[0]),
                    Interval::point(centre[1]),
                ]),
                g.degree,
            ),
            PolyMonomials::new(Dual2::<Interval, 2>::variables2(*z), g.degree),
        )
    });
    // ∂P/∂z_i with its z-gradient, as a dual in all N variables (P does not depend on p).
    let lift = |d: Dual<Interval, 2>| {
        let mut out = Dual::<Interval, N>::constant(d.value);
        out.grad[0] = d.grad[0];
        out.grad[1] = d.grad[1];
        out
    };
    // Ṗ = ∇P · ż and its parameter terms.
    let rate = |p: &Poly2| -> (Interval, [f64; MAX_UNCERTAIN]) {
        let Some((pc, px)) = &monomials else {
            return (Interval::ENTIRE, [0.0; MAX_UNCERTAIN]);
        };
        let c = pc.eval(p);
        let x = px.eval(p);
        let at_centre = c.grad[0] * at_c.z_dot[0] + c.grad[1] * at_c.z_dot[1];
        let over_box = lift(x.grad[0]) * over.z_dot[0] + lift(x.grad[1]) * over.z_dot[1];
        (
            offsets.mean_value(at_centre, over_box),
            offsets.parameter_terms(&over_box),
        )
    };
    let (v_dot, v_terms) = if need.v_dot {
        rate(&data.v)
    } else {
        (Interval::ENTIRE, [0.0; MAX_UNCERTAIN])
    };
    let mut b_dot = [Interval::ENTIRE; MAX_BARRIERS];
    let mut b_terms = [[0.0; MAX_UNCERTAIN]; MAX_BARRIERS];
    for (((slot, sens), b), wanted) in b_dot
        .iter_mut()
        .zip(b_terms.iter_mut())
        .zip(data.barriers.iter())
        .zip(need.b_dot)
    {
        if wanted {
            (*slot, *sens) = rate(&b.poly);
        }
    }
    Rates {
        v_dot,
        v_terms,
        b_dot,
        b_terms,
    }
}

/// [`dynamics`] over a box of uncertain parameters, in the mean-value form in z *and* in
/// the parameters: f(z, p) ∈ f(c_z, c_p) + ∇f(Z, P)·((Z, P) − (c_z, c_p)), with f(c_z, c_p)
/// from the point state on the airframe at the parameters' midpoints and ∇f over the box from
/// `Dual<Interval, N>` (z₁, z₂, then the box's parameters in order). The natural extension
/// in the parameters alone is too loose where a margin is a small difference of forces that
/// each grow with the mass: measured, the tail margin at the corner of a robust funnel is
/// 0.012 N, and its natural enclosure over a 0.01 kg mass interval did not exclude 0. The
/// gradient's enclosure shrinks with the box, so the remainder is second order.
pub(super) fn over_parameters<const N: usize>(
    g: &Geometry<'_>,
    af: &AirframeOf<Interval>,
    z: &ZBox,
    need: Need,
) -> Option<Result<Dynamics, OutsideRange>> {
    let unbounded = OutsideRange {
        cos_leg: Interval::ENTIRE,
    };
    let centre = [z[0].midpoint(), z[1].midpoint()];
    let (seeded, offsets) = seed_parameters::<N>(af, z, centre)?;
    let midpoints: Airframe = af.map_fields(|_, p| p.midpoint());
    let at_c = field_on(
        g,
        &midpoints,
        [Interval::point(centre[0]), Interval::point(centre[1])],
    )
    .ok_or(unbounded);
    let over = field_on(
        g,
        &seeded,
        [Dual::variable(z[0], 0), Dual::variable(z[1], 1)],
    )
    .ok_or(unbounded);
    let (at_c, over) = match (at_c, over) {
        (Ok(a), Ok(o)) => (a, o),
        (Err(e), _) | (_, Err(e)) => return Some(Err(e)),
    };
    let mv = |c: Interval, d: Dual<Interval, N>| offsets.mean_value(c, d);
    let z_dot = [
        mv(at_c.z_dot[0], over.z_dot[0]),
        mv(at_c.z_dot[1], over.z_dot[1]),
    ];
    let jacobian = [
        [over.z_dot[0].grad[0], over.z_dot[0].grad[1]],
        [over.z_dot[1].grad[0], over.z_dot[1].grad[1]],
    ];
    let mut margins = [Interval::ENTIRE; 5];
    for (slot, c) in margins.iter_mut().zip(Constraint::ALL) {
        *slot = mv(at_c.out.margin(c), over.out.margin(c));
    }
    let gap = FRAC_PI_2.next_up() - FRAC_PI_2;
    margins[0] = Interval::new(-gap, 0.0).map_or(Interval::ENTIRE, |g| margins[0] + g);
    let rates = rates_over_parameters(g, z, need, &offsets, (&at_c, &over));
    let mut sensitivity = Sensitivity {
        v_dot: rates.v_terms,
        b_dot: rates.b_terms,
        ..Sensitivity::default()
    };
    for (slot, c) in sensitivity.margins.iter_mut().zip(Constraint::ALL) {
        *slot = offsets.parameter_terms(&over.out.margin(c));
    }
    Some(Ok(Dynamics {
        z_dot,
        jacobian,
        v_dot: rates.v_dot,
        b_dot: rates.b_dot,
        margins,
        sensitivity,
    }))
}
