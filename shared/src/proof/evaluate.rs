//! What the prover knows about one box of normalised states z: V, the barriers, the true
//! field pushed into z, V̇, every Ḃ_i, every Table II margin, and the kinematic range, all
//! as sound interval enclosures (`docs/proof.md`, "The branch-and-bound").
//!
//! The model runs on `Dual<Interval, 2>` in the variables z (y = y0 + D z, so its gradients
//! are ∂/∂z); the polynomials run on `Dual2<Interval, 2>` (V̇ = ∇V·ż needs ∇²V for its own
//! gradient). Every quantity is then taken in its mean-value form f(c) + ∇f(X)·(X − c)
//! intersected with its natural form, with f(c) from a second, point evaluation at the
//! centre. A degenerate box (lo = hi) gives the point values the refutations use.
//!
//! Must never return an enclosure that misses a true value, never allocate, never panic.

// `!(a <= b)` is deliberate throughout: it is true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use core::f64::consts::FRAC_PI_2;

use crate::Scalar;
use crate::coords::Coordinates;
use crate::dual::{Dual, Dual2};
use crate::enclosure::{self, Outputs, StateBox};
use crate::funnel::{Funnel, MAX_BARRIERS};
use crate::interval::Interval;
use crate::model::uncertain::MAX_UNCERTAIN;
use crate::model::{Airframe, AirframeOf, Constraint, Parameter, ParameterBox, WithParameter};
use crate::poly::{IntervalMonomials, MAX_DEGREE, MAX_TERMS, Poly2, n_monomials};

mod parameters;

use parameters::over_parameters;

/// A box of normalised states z = D⁻¹(y − y0): `[z₁, z₂]`.
pub type ZBox = [Interval; 2];

/// The airframe the model runs on: exact, or a box of uncertain parameters as intervals
/// (every enclosure then holds for every parameter value of the box).
#[derive(Debug, Clone, Copy)]
pub(crate) enum Params<'a> {
    /// One airframe.
    Exact(&'a Airframe),
    /// The box's intervals around the header's airframe.
    Uncertain(AirframeOf<Interval>),
}

/// The artifact's geometry: airframe (or parameter box), coordinates, y0, D, the polynomials
/// and the level.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Geometry<'a> {
    pub(crate) params: Params<'a>,
    /// The header's airframe (the box's centre for a robust funnel).
    pub(crate) nominal: &'a Airframe,
    /// The artifact's parameter box (empty: exact).
    pub(crate) parameter_box: &'a ParameterBox,
    pub(crate) coordinates: Coordinates,
    pub(crate) y0: [f64; 2],
    pub(crate) d: [f64; 2],
    pub(crate) funnel: &'a Funnel,
    pub(crate) degree: u8,
}

impl<'a> Geometry<'a> {
    pub(crate) fn new(funnel: &'a Funnel) -> Self {
        let data = funnel.data();
        let degree = data
            .barriers
            .iter()
            .map(|b| b.poly.degree())
            .fold(data.v.degree(), u8::max)
            .min(MAX_DEGREE);
        let nominal = &data.header.airframe;
        let parameter_box = &data.proof.parameter_box;
        let params = if parameter_box.is_exact() {
            Params::Exact(nominal)
        } else {
            Params::Uncertain(enclosure::parameter_intervals(nominal, parameter_box))
        };
        Self {
            params,
            nominal,
            parameter_box,
            coordinates: data.coordinates,
            y0: data.equilibrium,
            d: data.scaling,
            funnel,
            degree,
        }
    }

    /// The same geometry on one exact airframe (a parameter sample, for refutations).
    pub(crate) fn on<'b>(&'b self, af: &'b Airframe) -> Geometry<'b> {
        Geometry {
            params: Params::Exact(af),
            ..*self
        }
    }

    /// Whether the parameters are uncertain.
    pub(crate) fn is_uncertain(&self) -> bool {
        matches!(self.params, Params::Uncertain(_))
    }

    /// Parameter sample `i` of [`Self::n_samples`]: the box's vertices, then its centre
    /// (the header's airframe when exact).
    pub(crate) fn sample(&self, i: usize) -> Airframe {
        let b = self.parameter_box;
        if b.is_exact() {
            *self.nominal
        } else if i < b.vertex_count() {
            b.vertex(self.nominal, i)
        } else {
            b.centre(self.nominal)
        }
    }

    /// The geometry with its parameter intervals cut in two across the one that is widest
    /// relative to its width in the artifact's box (`None` when exact): every parameter
    /// value of this geometry's box lies in one of the halves.
    pub(crate) fn split_parameters(&self) -> Option<[Geometry<'a>; 2]> {
        let Params::Uncertain(af) = self.params else {
            return None;
        };
        let mut widest: Option<(usize, f64)> = None;
        for p in self.parameter_box.parameters.iter() {
            let i = p.key.index();
            let full = p.hi - p.lo;
            let own = af.field_at(i).map_or(0.0, Interval::width);
            let ratio = if full > 0.0 { own / full } else { 0.0 };
            if ratio > 0.0 && widest.is_none_or(|(_, r)| ratio > r) {
                widest = Some((i, ratio));
            }
        }
        let (index, _) = widest?;
        self.split_field(index)
    }

    /// The geometry with the interval of the box's `j`-th uncertain parameter cut in two
    /// (`None` when exact, past the box, or where that interval is a point).
    pub(crate) fn split_parameter(&self, j: usize) -> Option<[Geometry<'a>; 2]> {
        let Params::Uncertain(af) = self.params else {
            return None;
        };
        let index = self.parameter_box.parameters.get(j)?.key.index();
        let p = af.field_at(index)?;
        (p.hi() > p.lo()).then_some(())?;
        self.split_field(index)
    }

    /// The geometry with field `index`'s interval cut in two at its midpoint.
    fn split_field(&self, index: usize) -> Option<[Geometry<'a>; 2]> {
        let Params::Uncertain(af) = self.params else {
            return None;
        };
        let half = |upper: bool| {
            af.map_fields(|k, p| {
                if k != index {
                    return p;
                }
                let m = p.midpoint();
                let cut = if upper {
                    Interval::new(m, p.hi())
                } else {
                    Interval::new(p.lo(), m)
                };
                cut.unwrap_or(p)
            })
        };
        Some([false, true].map(|upper| Geometry {
            params: Params::Uncertain(half(upper)),
            ..*self
        }))
    }

    /// The number of parameter samples a refutation tries.
    pub(crate) fn n_samples(&self) -> usize {
        if self.is_uncertain() {
            self.parameter_box.vertex_count() + 1
        } else {
            1
        }
    }

    pub(crate) fn level(&self) -> f64 {
        self.funnel.data().level
    }

    pub(crate) fn n_barriers(&self) -> usize {
        self.funnel.data().barriers.len().min(MAX_BARRIERS)
    }

    /// y = y0 + D z over any scalar (outward rounded on intervals).
    fn y_of<S: Scalar>(&self, z: [S; 2]) -> [S; 2] {
        [z[0] * self.d[0] + self.y0[0], z[1] * self.d[1] + self.y0[1]]
    }

    /// The y box of a z box.
    pub(crate) fn y_box(&self, z: &ZBox) -> StateBox {
        let [angle, rate] = self.y_of(*z);
        StateBox { angle, rate }
    }
}

/// The cheap part: V and every B_i over the box (natural ∩ mean-value, `Poly2::eval_box`).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Shape {
    pub(crate) v: Interval,
    pub(crate) b: [Interval; MAX_BARRIERS],
}

impl Shape {
    pub(crate) fn of(g: &Geometry<'_>, z: &ZBox) -> Self {
        let data = g.funnel.data();
        let m = IntervalMonomials::new(z[0], z[1], g.degree);
        let mut b = [Interval::ENTIRE; MAX_BARRIERS];
        for (slot, bar) in b.iter_mut().zip(data.barriers.iter()) {
            *slot = bar.poly.eval_box_with(&m, z[0], z[1]);
        }
        Self {
            v: data.v.eval_box_with(&m, z[0], z[1]),
            b,
        }
    }

    /// Certainly outside the funnel: V > level or some B_i < 0 on the whole box.
    pub(crate) fn outside(&self, g: &Geometry<'_>) -> bool {
        self.v.lo() > g.level() || self.b.iter().take(g.n_barriers()).any(|b| b.hi() < 0.0)
    }
}

/// Everything the conditions need over one box.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Dynamics {
    /// ż over the box (mean-value ∩ natural).
    pub(crate) z_dot: [Interval; 2],
    /// The Jacobian ∂ż/∂z over the box, row i = ∇ż_i.
    pub(crate) jacobian: [[Interval; 2]; 2],
    /// V̇ over the box.
    pub(crate) v_dot: Interval,
    /// Ḃ_i over the box.
    pub(crate) b_dot: [Interval; MAX_BARRIERS],
    /// The margins of [`Constraint::ALL`], in that order.
    pub(crate) margins: [Interval; 5],
    /// How much of each enclosure's width each uncertain parameter's interval accounts for
    /// (all 0 for one airframe): where to split the parameter box.
    pub(crate) sensitivity: Sensitivity,
}

/// Per output of [`Dynamics`], per uncertain parameter j (the box's order): the magnitude of
/// its first-order term ∂f/∂p_j (P) · (p_j − c_j) in the mean-value form.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Sensitivity {
    pub(crate) margins: [[f64; MAX_UNCERTAIN]; 5],
    pub(crate) v_dot: [f64; MAX_UNCERTAIN],
    pub(crate) b_dot: [[f64; MAX_UNCERTAIN]; MAX_BARRIERS],
}

impl Sensitivity {
    /// The parameter with the largest term, if any term is positive.
    pub(crate) fn largest(terms: &[f64; MAX_UNCERTAIN]) -> Option<usize> {
        let mut best: Option<(usize, f64)> = None;
        for (j, t) in terms.iter().enumerate() {
            if *t > 0.0 && best.is_none_or(|(_, b)| *t > b) {
                best = Some((j, *t));
            }
        }
        best.map(|(j, _)| j)
    }
}

/// Why the model could not be evaluated on a box: it leaves the kinematic range (the only
/// refusal `enclosure::check_box` and a validated airframe leave).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct OutsideRange {
    /// The enclosure of cos φ over the box (NaN ends when the box is unbounded).
    pub(crate) cos_leg: Interval,
}

/// Which rates [`dynamics_for`] computes. A rate left out is [`Interval::ENTIRE`] (with no
/// sensitivity): it holds every value, so it can fail a condition but never prove one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Need {
    /// V̇.
    pub(crate) v_dot: bool,
    /// Ḃ_i, per barrier.
    pub(crate) b_dot: [bool; MAX_BARRIERS],
}

impl Need {
    /// Every rate.
    pub(crate) const ALL: Self = Self {
        v_dot: true,
        b_dot: [true; MAX_BARRIERS],
    };

    fn any(&self) -> bool {
        self.v_dot || self.b_dot.iter().any(|b| *b)
    }
}

/// The model and the polynomials over the box, every output in its mean-value form.
pub(crate) fn dynamics(g: &Geometry<'_>, z: &ZBox) -> Result<Dynamics, OutsideRange> {
    dynamics_for(g, z, Need::ALL)
}

/// [`dynamics`] with only the rates `need` names (the search asks for V̇ only where V may
/// reach δ, and for Ḃ_i only where B_i may reach 0: the conditions that read them).
pub(crate) fn dynamics_for(
    g: &Geometry<'_>,
    z: &ZBox,
    need: Need,
) -> Result<Dynamics, OutsideRange> {
    let refuse = |e| match e {
        enclosure::EnclosureError::OutsideKinematicRange { cos_leg } => OutsideRange { cos_leg },
        _ => OutsideRange {
            cos_leg: Interval::ENTIRE,
        },
    };
    match &g.params {
        Params::Exact(af) => enclosure::check_box(*af, g.coordinates, &g.y_box(z)),
        Params::Uncertain(af) => enclosure::check_box(af, g.coordinates, &g.y_box(z)),
    }
    .map_err(refuse)?;
    if let Params::Uncertain(af) = &g.params {
        // One dual variable per uncertain parameter after the two of z.
        let mean_value = match g.parameter_box.parameters.len() {
            1 => over_parameters::<3>(g, af, z, need),
            2 => over_parameters::<4>(g, af, z, need),
            3 => over_parameters::<5>(g, af, z, need),
            4 => over_parameters::<6>(g, af, z, need),
            5 => over_parameters::<7>(g, af, z, need),
            _ => over_parameters::<8>(g, af, z, need),
        };
        // None: more wide parameters than dual variables (a malformed box); the natural
        // extension in the parameters below is sound for any box.
        if let Some(d) = mean_value {
            return d;
        }
    }
    let centre = [z[0].midpoint(), z[1].midpoint()];
    let offset = [z[0] - centre[0], z[1] - centre[1]];
    // The point centre is inside the box, so inside the range too.
    let at_c =
        field(g, [Interval::point(centre[0]), Interval::point(centre[1])]).ok_or(OutsideRange {
            cos_leg: Interval::ENTIRE,
        })?;
    let over = field(g, Dual::<Interval, 2>::variables(*z)).ok_or(OutsideRange {
        cos_leg: Interval::ENTIRE,
    })?;
    let mv = |c: Interval, d: Dual<Interval, 2>| {
        (c + (d.grad[0] * offset[0] + d.grad[1] * offset[1])).intersect(d.value)
    };
    let z_dot = [
        mv(at_c.z_dot[0], over.z_dot[0]),
        mv(at_c.z_dot[1], over.z_dot[1]),
    ];
    let jacobian = [over.z_dot[0].grad, over.z_dot[1].grad];
    let mut margins = [Interval::ENTIRE; 5];
    for (slot, c) in margins.iter_mut().zip(Constraint::ALL) {
        *slot = mv(at_c.out.margin(c), over.out.margin(c));
    }
    // The model subtracts the double FRAC_PI_2, below π/2 by less than the one-ulp gap: the
    // exact nose margin lies up to that gap below the model's.
    let gap = FRAC_PI_2.next_up() - FRAC_PI_2;
    margins[0] = Interval::new(-gap, 0.0).map_or(Interval::ENTIRE, |g| margins[0] + g);
    // Polynomials: gradients at the centre (Dual over the point), and value, gradient and
    // Hessian over the box (Dual2), so that V̇ = ∇V · ż is a Dual over the box.
    let data = g.funnel.data();
    let mut v_dot = Interval::ENTIRE;
    let mut b_dot = [Interval::ENTIRE; MAX_BARRIERS];
    if need.any() {
        let pc = PolyMonomials::new(
            Dual::<Interval, 2>::variables([
                Interval::point(centre[0]),
                Interval::point(centre[1]),
            ]),
            g.degree,
        );
        let px = PolyMonomials::new(Dual2::<Interval, 2>::variables2(*z), g.degree);
        let rate = |p: &Poly2| -> Interval {
            let c = pc.eval(p);
            let x = px.eval(p);
            let at_centre = c.grad[0] * at_c.z_dot[0] + c.grad[1] * at_c.z_dot[1];
            let over_box = x.grad[0] * over.z_dot[0] + x.grad[1] * over.z_dot[1];
            mv(at_centre, over_box)
        };
        if need.v_dot {
            v_dot = rate(&data.v);
        }
        for ((slot, b), wanted) in b_dot.iter_mut().zip(data.barriers.iter()).zip(need.b_dot) {
            if wanted {
                *slot = rate(&b.poly);
            }
        }
    }
    Ok(Dynamics {
        z_dot,
        jacobian,
        v_dot,
        b_dot,
        margins,
        sensitivity: Sensitivity::default(),
    })
}

/// The model's outputs and ż at z on the airframe `af`, over any scalars.
fn field_on<P: Parameter, S: WithParameter<P>>(
    g: &Geometry<'_>,
    af: &AirframeOf<P>,
    z: [S; 2],
) -> Option<Field<S>> {
    let [angle, rate] = g.y_of(z);
    let out = match g.coordinates {
        Coordinates::Pitch => enclosure::pitch_outputs(af, angle, rate),
        Coordinates::LegAngle => enclosure::leg_outputs(af, angle, rate),
    }
    .ok()?;
    Some(Field {
        z_dot: [rate / g.d[0], out.accel / g.d[1]],
        out,
    })
}

/// The model's outputs and ż at z, over any scalar.
struct Field<S> {
    out: Outputs<S>,
    z_dot: [S; 2],
}

fn field<S: WithParameter<Interval>>(g: &Geometry<'_>, z: [S; 2]) -> Option<Field<S>> {
    let [angle, rate] = g.y_of(z);
    let out = match (&g.params, g.coordinates) {
        (Params::Exact(af), Coordinates::Pitch) => enclosure::pitch_outputs(*af, angle, rate),
        (Params::Exact(af), Coordinates::LegAngle) => enclosure::leg_outputs(*af, angle, rate),
        (Params::Uncertain(af), Coordinates::Pitch) => enclosure::pitch_outputs(af, angle, rate),
        (Params::Uncertain(af), Coordinates::LegAngle) => enclosure::leg_outputs(af, angle, rate),
    }
    .ok()?;
    Some(Field {
        z_dot: [rate / g.d[0], out.accel / g.d[1]],
        out,
    })
}

/// Polynomial evaluation over any scalar from monomials computed once (grlex order).
struct PolyMonomials<S> {
    values: [S; MAX_TERMS],
    len: usize,
}

impl<S: Scalar> PolyMonomials<S> {
    fn new(z: [S; 2], degree: u8) -> Self {
        let mut values = [S::cst(0.0); MAX_TERMS];
        let degree = degree.min(MAX_DEGREE);
        let len = n_monomials(degree);
        // Row d+1 from row d: every entry times z₁, then the last times z₂ (as `poly`).
        let mut row = [S::cst(0.0); MAX_DEGREE as usize + 2];
        let mut next = [S::cst(0.0); MAX_DEGREE as usize + 2];
        row[0] = S::cst(1.0);
        let mut out = values.iter_mut();
        for d in 0..=usize::from(degree) {
            // The row first: `zip` pulls its first iterator before it finds the second empty.
            for (m, slot) in row.iter().take(d + 1).zip(&mut out) {
                *slot = *m;
            }
            for (n, m) in next.iter_mut().zip(row.iter()).take(d + 1) {
                *n = *m * z[0];
            }
            if let (Some(n), Some(m)) = (next.get_mut(d + 1), row.get(d)) {
                *n = *m * z[1];
            }
            row = next;
        }
        Self { values, len }
    }

    fn eval(&self, p: &Poly2) -> S {
        let mut acc = S::cst(0.0);
        for (k, (c, m)) in p.coefficients().iter().zip(self.values.iter()).enumerate() {
            if k >= self.len {
                break;
            }
            if *c != 0.0 {
                acc = acc + *m * *c;
            }
        }
        acc
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::funnel::example;
    use crate::model::UncertainParameter;
    use proptest::prelude::*;

    fn overlaps(a: Interval, b: Interval) -> bool {
        a.lo() <= b.hi() && b.lo() <= a.hi()
    }

    /// The example funnel with the robust box: mass ±10 %, μ and α ±20 %.
    fn robust_example() -> Funnel {
        let ex = example::ellipse_with_nose_barrier().unwrap();
        let mut d = ex.data().clone();
        let ps = [
            "mass_kg=0.36:0.44",
            "friction_mu=0.24:0.36",
            "adhesion_alpha=0.8:1.2",
        ]
        .map(|t| UncertainParameter::parse(t).unwrap());
        d.proof.parameter_box = ParameterBox::new(&d.header.airframe, &ps).unwrap();
        Funnel::new(d).unwrap()
    }

    proptest! {
        /// Over a parameter box, the mean-value form in z and in the parameters
        /// (`over_parameters`) encloses the model at sampled states of the state box and
        /// sampled parameter values of the (possibly halved) parameter box: ż, every margin,
        /// V̇ and every Ḃ_i. Both enclosures hold the true value, so they must meet; no
        /// tolerance is needed. Boxes from 1e-7 to 0.3 wide in z.
        #[test]
        fn the_parameter_mean_value_form_encloses_sampled_points(
            c in prop::array::uniform2(-0.6f64..0.6),
            log_w in -7.0f64..-0.5,
            u in prop::array::uniform2(0.0f64..1.0),
            pu in prop::array::uniform3(0.0f64..1.0),
            halves in 0usize..4,
        ) {
            let f = robust_example();
            let mut g = Geometry::new(&f);
            // Halve the parameter box a few times toward the sample, as the prover does.
            for _ in 0..halves {
                let Some([lo, hi]) = g.split_parameters() else { break };
                let Params::Uncertain(a) = lo.params else { break };
                let sample = g.parameter_box.at(g.nominal, &pu);
                let in_lo = g.parameter_box.parameters.iter().all(|p| {
                    let k = p.key.index();
                    let (v, i) = (sample.field_at(k).unwrap_or(0.0), a.field_at(k));
                    i.is_some_and(|i| i.contains(v))
                });
                g = if in_lo { lo } else { hi };
            }
            let w = 10f64.powf(log_w);
            let zb = [
                Interval::new(c[0] - w, c[0] + w).unwrap(),
                Interval::new(c[1] - w, c[1] + w).unwrap(),
            ];
            let Ok(over) = dynamics(&g, &zb) else { return Ok(()) };
            let sample = g.parameter_box.at(g.nominal, &pu);
            // Only samples of the geometry's own (halved) box count.
            let Params::Uncertain(a) = g.params else { panic!("not uncertain") };
            let inside = g.parameter_box.parameters.iter().all(|p| {
                let k = p.key.index();
                a.field_at(k).is_some_and(|i| i.contains(sample.field_at(k).unwrap_or(f64::NAN)))
            });
            prop_assume!(inside);
            let z = [c[0] + (2.0 * u[0] - 1.0) * w, c[1] + (2.0 * u[1] - 1.0) * w];
            let exact = g.on(&sample);
            let Ok(at) = dynamics(&exact, &[Interval::point(z[0]), Interval::point(z[1])]) else {
                return Ok(());
            };
            for i in 0..2 {
                prop_assert!(overlaps(over.z_dot[i], at.z_dot[i]), "ż{i}: {:?} vs {:?}", over.z_dot[i], at.z_dot[i]);
            }
            for (k, (o, p)) in over.margins.iter().zip(at.margins.iter()).enumerate() {
                prop_assert!(overlaps(*o, *p), "margin {k}: {o:?} vs {p:?}");
            }
            prop_assert!(overlaps(over.v_dot, at.v_dot), "V̇: {:?} vs {:?}", over.v_dot, at.v_dot);
            for i in 0..g.n_barriers() {
                prop_assert!(overlaps(over.b_dot[i], at.b_dot[i]), "Ḃ{i}: {:?} vs {:?}", over.b_dot[i], at.b_dot[i]);
            }
        }
    }

    proptest! {
        /// Asking for fewer rates changes nothing else: the rates asked for, ż, the Jacobian
        /// and every margin are `dynamics`'s bit for bit, and a rate left out is ENTIRE (it
        /// can prove nothing). One airframe and a parameter box, boxes 1e-7 to 0.3 wide.
        #[test]
        fn rates_left_out_leave_the_rest_bit_for_bit(
            c in prop::array::uniform2(-0.6f64..0.6),
            log_w in -7.0f64..-0.5,
            v_dot in any::<bool>(),
            b_dot in prop::array::uniform6(any::<bool>()),
            robust in any::<bool>(),
        ) {
            let f = if robust {
                robust_example()
            } else {
                example::ellipse_with_nose_barrier().unwrap()
            };
            let g = Geometry::new(&f);
            let w = 10f64.powf(log_w);
            let zb = [
                Interval::new(c[0] - w, c[0] + w).unwrap(),
                Interval::new(c[1] - w, c[1] + w).unwrap(),
            ];
            let mut need = Need { v_dot, b_dot: [false; MAX_BARRIERS] };
            for (slot, b) in need.b_dot.iter_mut().zip(b_dot) {
                *slot = b;
            }
            let (Ok(all), Ok(some)) = (dynamics(&g, &zb), dynamics_for(&g, &zb, need)) else {
                prop_assert!(dynamics(&g, &zb).is_err() && dynamics_for(&g, &zb, need).is_err());
                return Ok(());
            };
            prop_assert_eq!(all.z_dot, some.z_dot);
            prop_assert_eq!(all.jacobian, some.jacobian);
            prop_assert_eq!(all.margins, some.margins);
            prop_assert_eq!(all.sensitivity.margins, some.sensitivity.margins);
            let expect = |wanted: bool, full: Interval| if wanted { full } else { Interval::ENTIRE };
            prop_assert_eq!(some.v_dot, expect(v_dot, all.v_dot));
            if v_dot {
                prop_assert_eq!(some.sensitivity.v_dot, all.sensitivity.v_dot);
            }
            for i in 0..g.n_barriers() {
                prop_assert_eq!(some.b_dot[i], expect(need.b_dot[i], all.b_dot[i]));
                if need.b_dot[i] {
                    prop_assert_eq!(some.sensitivity.b_dot[i], all.sensitivity.b_dot[i]);
                }
            }
        }
    }

    /// At a point state, the mean-value form in the parameters is far tighter than their
    /// natural extension: the tail margin of the example's airframe over mass ±10 %.
    #[test]
    fn the_parameter_mean_value_form_is_tighter_than_the_natural_one() {
        let f = robust_example();
        let g = Geometry::new(&f);
        let Params::Uncertain(af) = g.params else {
            panic!("not uncertain")
        };
        let z = [Interval::point(0.1), Interval::point(0.2)];
        let mv = over_parameters::<5>(&g, &af, &z, Need::ALL)
            .unwrap()
            .unwrap();
        let natural = field(&g, z).unwrap();
        let tail = Constraint::ALL
            .iter()
            .position(|c| *c == Constraint::Tail)
            .unwrap();
        let natural_tail = natural.out.margin(Constraint::Tail);
        assert!(
            mv.margins[tail].width() < 0.5 * natural_tail.width(),
            "{:?} vs {natural_tail:?}",
            mv.margins[tail]
        );
    }

    /// The monomials over any scalar are `poly`'s, in its grlex order.
    #[test]
    fn poly_monomials_evaluate_like_poly2() {
        let coefficients: [f64; 28] = core::array::from_fn(|k| 0.3 * k as f64 - 2.0);
        let p = Poly2::from_coefficients(6, &coefficients).unwrap();
        let (x, y) = (-0.45, 0.17);
        let m = PolyMonomials::new([Interval::point(x), Interval::point(y)], 6);
        let v = m.eval(&p);
        assert!(v.contains(p.eval(x, y)), "{v:?} vs {}", p.eval(x, y));
        let d = PolyMonomials::new(
            Dual::<Interval, 2>::variables([Interval::point(x), Interval::point(y)]),
            6,
        )
        .eval(&p);
        let h = 1e-6;
        let gx = (p.eval(x + h, y) - p.eval(x - h, y)) / (2.0 * h);
        assert!((d.grad[0].midpoint() - gx).abs() < 1e-6);
    }
}
