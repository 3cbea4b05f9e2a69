//! Exact Taylor expansion of the true dynamics about the perched equilibrium, in normalised
//! coordinates z = D⁻¹(x − x0).
//!
//! The generic model of `perch_shared::model` is evaluated on nested third-order dual numbers
//! (`num_dual::Dual3<Dual3<f64>>`): f(q0 + ε1 + ε2) with ε1⁴ = ε2⁴ = 0 carries every derivative
//! up to the sixth, exactly (no finite differences). The dynamics are exactly quadratic in the
//! rate, q̈ = a(q) + b(q) q̇ + c(q) q̇², so only a, b and c are expanded in q; the result is the
//! polynomial of total degree `order` in (Δq, q̇).
//!
//! The expansion did much better than a least-squares cubic; it is wrong near the straight
//! leg at large negative rates, which validation on the true dynamics must catch
//! (`docs/sos-notes.md`). It never stands in for the true dynamics in a check.

use std::ops::{Add, Div, Mul, Neg, Sub};

use num_dual::{Dual3, DualNum};
use perch_shared::Scalar;
use perch_shared::coords::StateMap;
use perch_shared::model::{self, Airframe, ModelError};

use crate::poly::{Monomial, Poly};

/// Highest Taylor order the nested jets carry.
pub const MAX_ORDER: u32 = 6;

/// |q̈| (rad/s²) below which the expansion point counts as the equilibrium.
pub const EQUILIBRIUM_TOLERANCE: f64 = 1e-9;

/// A univariate jet: the model evaluated on it yields all derivatives up to [`MAX_ORDER`].
#[derive(Debug, Clone, Copy)]
pub struct Jet(Dual3<Dual3<f64>>);

impl Jet {
    /// The independent variable at `x`.
    pub fn variable(x: f64) -> Self {
        let one = Dual3::from_re(1.0);
        let zero = Dual3::from_re(0.0);
        Jet(Dual3::new(Dual3::new(x, 1.0, 0.0, 0.0), one, zero, zero))
    }

    /// The n-th derivative (n ≤ [`MAX_ORDER`]): the coefficient of ε1^i ε2^j with i + j = n.
    pub fn derivative(&self, n: u32) -> f64 {
        let outer = n.min(3);
        let inner = n - outer;
        let d = match outer {
            0 => self.0.re,
            1 => self.0.v1,
            2 => self.0.v2,
            _ => self.0.v3,
        };
        match inner {
            0 => d.re,
            1 => d.v1,
            2 => d.v2,
            _ => d.v3,
        }
    }
}

macro_rules! jet_ops {
    ($($trait:ident $method:ident),*) => {$(
        impl $trait for Jet {
            type Output = Jet;
            fn $method(self, rhs: Jet) -> Jet { Jet($trait::$method(self.0, rhs.0)) }
        }
        impl $trait<f64> for Jet {
            type Output = Jet;
            fn $method(self, rhs: f64) -> Jet { Jet($trait::$method(self.0, rhs)) }
        }
    )*};
}
jet_ops!(Add add, Sub sub, Mul mul, Div div);

impl Neg for Jet {
    type Output = Jet;
    fn neg(self) -> Jet {
        Jet(-self.0)
    }
}

impl Scalar for Jet {
    fn cst(value: f64) -> Self {
        Jet(Dual3::from_re(Dual3::from_re(value)))
    }
    fn re(&self) -> f64 {
        self.0.re.re
    }
    fn sin(self) -> Self {
        Jet(self.0.sin())
    }
    fn cos(self) -> Self {
        Jet(self.0.cos())
    }
    fn sqrt(self) -> Self {
        Jet(self.0.sqrt())
    }
    fn acos(self) -> Self {
        Jet(self.0.acos())
    }
}

/// The Taylor coefficients a⁽ⁿ⁾/n!, b⁽ⁿ⁾/n!, c⁽ⁿ⁾/n! of q̈ = a + b q̇ + c q̇² at `q0` (rad).
#[derive(Debug, Clone)]
pub struct RateTaylor {
    /// Expansion point (rad).
    pub q0: f64,
    /// a⁽ⁿ⁾(q0)/n!, n = 0..=MAX_ORDER.
    pub a: Vec<f64>,
    /// b⁽ⁿ⁾(q0)/n!.
    pub b: Vec<f64>,
    /// c⁽ⁿ⁾(q0)/n!.
    pub c: Vec<f64>,
}

/// Expands the pitch-form rate coefficients about `q0` (rad).
pub fn rate_taylor(af: &Airframe, q0: f64) -> Result<RateTaylor, ModelError> {
    expand(model::rate_coefficients(af, Jet::variable(q0))?, q0)
}

/// Expands the leg-angle rate coefficients (`model::leg_rate_coefficients`) about `phi0`
/// (rad); the result's `q0` is `phi0`.
pub fn leg_rate_taylor(af: &Airframe, phi0: f64) -> Result<RateTaylor, ModelError> {
    expand(model::leg_rate_coefficients(af, Jet::variable(phi0))?, phi0)
}

fn expand(r: model::RateCoefficients<Jet>, q0: f64) -> Result<RateTaylor, ModelError> {
    let mut factorial = 1.0;
    let (mut a, mut b, mut c) = (Vec::new(), Vec::new(), Vec::new());
    for n in 0..=MAX_ORDER {
        if n > 0 {
            factorial *= f64::from(n);
        }
        a.push(r.a.derivative(n) / factorial);
        b.push(r.b.derivative(n) / factorial);
        c.push(r.c.derivative(n) / factorial);
    }
    Ok(RateTaylor { q0, a, b, c })
}

/// The certificate's coordinates and normalisation: y = map(x) (the identity or the leg
/// angle, see `perch_shared::coords`), z = D⁻¹(y − y0) with y0 = (equilibrium, 0) and
/// D = diag(angle, rate) in rad, rad/s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scaling {
    /// The map from the state x = (q_A, q̇_A) to the coordinates y.
    pub map: StateMap,
    /// Equilibrium y0 (rad, rad/s).
    pub x0: [f64; 2],
    /// Diagonal of D (rad, rad/s).
    pub d: [f64; 2],
}

impl Scaling {
    /// z of a state x (NaN where the map cannot take x: never inside anything).
    pub fn to_z(&self, x: &[f64; 2]) -> [f64; 2] {
        match self.map.forward(*x) {
            Some(y) => self.y_to_z(&y),
            None => [f64::NAN; 2],
        }
    }

    /// z of coordinates y.
    pub fn y_to_z(&self, y: &[f64; 2]) -> [f64; 2] {
        [
            (y[0] - self.x0[0]) / self.d[0],
            (y[1] - self.x0[1]) / self.d[1],
        ]
    }

    /// Coordinates y of a normalised z.
    pub fn z_to_y(&self, z: &[f64; 2]) -> [f64; 2] {
        [self.x0[0] + self.d[0] * z[0], self.x0[1] + self.d[1] * z[1]]
    }

    /// The state x of a normalised z (NaN where z names no modelled state).
    pub fn to_x(&self, z: &[f64; 2]) -> [f64; 2] {
        self.map.inverse(self.z_to_y(z)).unwrap_or([f64::NAN; 2])
    }

    /// ẋ at the state x of a motion given in z (ż): the pull-back of `D ż`.
    pub fn z_field_to_x(&self, x: &[f64; 2], z_dot: &[f64; 2]) -> Option<[f64; 2]> {
        self.map
            .pull_back(*x, [z_dot[0] * self.d[0], z_dot[1] * self.d[1]])
    }

    /// ż of the true dynamics at the state x, or `None` outside the model's range.
    pub fn true_field_z(&self, af: &Airframe, x: &[f64; 2]) -> Option<[f64; 2]> {
        let f = model::vector_field(af, x).ok()?;
        let fy = self.map.push_forward(*x, f)?;
        Some([fy[0] / self.d[0], fy[1] / self.d[1]])
    }
}

/// Why an expansion could not be made.
#[derive(Debug, thiserror::Error)]
pub enum TaylorError {
    /// Order outside 1..=MAX_ORDER.
    #[error("Taylor order {0} is outside 1..={MAX_ORDER}")]
    Order(u32),
    /// The expansion point is not an equilibrium.
    #[error("q̈ = {0:e} rad/s² at the expansion point: not an equilibrium")]
    NotEquilibrium(f64),
    /// The model refused the expansion point.
    #[error("model: {0}")]
    Model(ModelError),
}

/// The polynomial vector field ż = D⁻¹ f_y(y0 + D z), f_y the dynamics in the scaling's
/// coordinates y, Taylor-expanded to total degree `order`.
pub fn polynomial_dynamics(
    af: &Airframe,
    scaling: &Scaling,
    order: u32,
) -> Result<[Poly; 2], TaylorError> {
    expand_about(af, scaling, order, Expansion::AtEquilibrium)
}

/// The polynomial vector field of another airframe `af` (a vertex of a parameter box) about
/// the scaling's point, which is the box centre's equilibrium and not `af`'s: ż(0) ≠ 0 and
/// its constant term is kept. For the robust synthesis of Algorithm 2.
pub fn polynomial_dynamics_off_equilibrium(
    af: &Airframe,
    scaling: &Scaling,
    order: u32,
) -> Result<[Poly; 2], TaylorError> {
    expand_about(af, scaling, order, Expansion::OffEquilibrium)
}

/// Whether the expansion point is the airframe's own equilibrium.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Expansion {
    /// It must be (checked); the constant term is dropped so that z = 0 is exact.
    AtEquilibrium,
    /// It need not be; the constant term is kept.
    OffEquilibrium,
}

fn expand_about(
    af: &Airframe,
    scaling: &Scaling,
    order: u32,
    expansion: Expansion,
) -> Result<[Poly; 2], TaylorError> {
    if !(1..=MAX_ORDER).contains(&order) {
        return Err(TaylorError::Order(order));
    }
    let t = match scaling.map {
        StateMap::Pitch => rate_taylor(af, scaling.x0[0]),
        StateMap::LegAngle { .. } => leg_rate_taylor(af, scaling.x0[0]),
    }
    .map_err(TaylorError::Model)?;
    if scaling.x0[1] != 0.0
        || (expansion == Expansion::AtEquilibrium && t.a[0].abs() > EQUILIBRIUM_TOLERANCE)
    {
        return Err(TaylorError::NotEquilibrium(t.a[0]));
    }
    let [d1, d2] = scaling.d;
    let mono = |i: u32, j: u32| {
        Monomial::new(&[i as u8, j as u8]).unwrap_or_else(|| unreachable!("degree ≤ 6 fits"))
    };
    // ż1 = q̇ / D1 = (D2/D1) z2.
    let z1_dot = Poly::monomial(2, mono(0, 1), d2 / d1);
    // ż2 = (a + b q̇ + c q̇²)/D2 with Δq = D1 z1, q̇ = D2 z2 (the equilibrium has q̇ = 0).
    let mut z2_dot = Poly::zero(2);
    for n in 0..=order {
        let scale = d1.powi(n as i32) / d2;
        // a(q*) is zero to the equilibrium's tolerance (~1e-15); it is dropped so that z = 0
        // is an exact equilibrium of the polynomial model, as the SOS conditions need.
        if n > 0 || expansion == Expansion::OffEquilibrium {
            z2_dot.add_term(mono(n, 0), t.a[n as usize] * scale);
        }
        if n < order {
            z2_dot.add_term(mono(n, 1), t.b[n as usize] * scale * d2);
        }
        if n + 1 < order {
            z2_dot.add_term(mono(n, 2), t.c[n as usize] * scale * d2 * d2);
        }
    }
    Ok([z1_dot, z2_dot])
}

#[cfg(test)]
mod tests {
    use super::*;
    use perch_shared::model::RAD_PER_DEG;

    /// Jet derivatives against central finite differences of the f64 model. A central
    /// difference of order n with step h errs by ~h² f⁽ⁿ⁺²⁾/6 plus rounding ~ε|f|/hⁿ; the
    /// steps 1e-5, 1e-4, 1e-3 rad for n = 1, 2, 3 keep both below 1e-6, 1e-6 and 2e-5 of the
    /// derivative here, so the tolerances are 1e-5 relative for n = 1, 2 and 1e-4 for n = 3.
    #[test]
    fn jet_derivatives_match_finite_differences() {
        let af = Airframe::nominal();
        let q0 = 96.0 * RAD_PER_DEG;
        let t = rate_taylor(&af, q0).unwrap();
        let a = |q: f64| model::rate_coefficients(&af, q).unwrap().a;
        let (h1, h2, h3) = (1e-5, 1e-4, 1e-3);
        let d1 = (a(q0 + h1) - a(q0 - h1)) / (2.0 * h1);
        let d2 = (a(q0 + h2) - 2.0 * a(q0) + a(q0 - h2)) / (h2 * h2);
        let d3 = (a(q0 + 2.0 * h3) - 2.0 * a(q0 + h3) + 2.0 * a(q0 - h3) - a(q0 - 2.0 * h3))
            / (2.0 * h3 * h3 * h3);
        for (jet, fd, tol) in [
            (t.a[1], d1, 1e-5),
            (2.0 * t.a[2], d2, 1e-5),
            (6.0 * t.a[3], d3, 1e-4),
        ] {
            assert!((jet - fd).abs() < tol * fd.abs().max(1.0), "{jet} vs {fd}");
        }
        assert_eq!(t.a[0], a(q0));
    }

    /// The pitch scaling about `af`'s equilibrium with D = (7°, 60°/s).
    fn pitch_scaling_at_equilibrium(af: &Airframe) -> (model::Equilibrium, Scaling) {
        let eq = model::equilibrium(af).unwrap();
        let s = Scaling {
            map: StateMap::Pitch,
            x0: [eq.q_a_rad, 0.0],
            d: [7.0 * RAD_PER_DEG, 60.0 * RAD_PER_DEG],
        };
        (eq, s)
    }

    /// About the nominal equilibrium, a heavier airframe's field keeps its constant term,
    /// which is its true ż at z = 0 (the jets evaluate the model exactly: 1e-12 relative),
    /// and the nominal's own field expanded this way has a constant at rounding level.
    #[test]
    fn an_off_equilibrium_expansion_keeps_the_true_field_at_the_point() {
        let af = Airframe::nominal();
        let (eq, s) = pitch_scaling_at_equilibrium(&af);
        let heavy = Airframe {
            mass_kg: 0.44,
            ..af
        };
        let f = polynomial_dynamics_off_equilibrium(&heavy, &s, 3).unwrap();
        let truth = s.true_field_z(&heavy, &[eq.q_a_rad, 0.0]).unwrap();
        let constant = f[1].eval(&[0.0, 0.0]);
        assert!(truth[1].abs() > 1e-3, "{truth:?}");
        assert!(
            (constant - truth[1]).abs() < 1e-12 * truth[1].abs(),
            "{constant} vs {truth:?}"
        );
        let own = polynomial_dynamics_off_equilibrium(&af, &s, 3).unwrap();
        assert!(own[1].eval(&[0.0, 0.0]).abs() < EQUILIBRIUM_TOLERANCE);
        assert!(polynomial_dynamics(&heavy, &s, 3).is_err());
    }

    /// The expansion's error shrinks like |z|^(order+1): halving z cuts it by ~2^(order+1).
    #[test]
    fn polynomial_dynamics_converge_at_the_taylor_rate() {
        let af = Airframe::nominal();
        let (_, s) = pitch_scaling_at_equilibrium(&af);
        for order in [1u32, 3, 5] {
            let f = polynomial_dynamics(&af, &s, order).unwrap();
            let err = |r: f64| {
                let z = [0.6 * r, -0.8 * r];
                let x = s.to_x(&z);
                let truth = model::vector_field(&af, &x).unwrap();
                (f[1].eval(&z) - truth[1] / s.d[1]).abs()
            };
            let ratio = err(0.2) / err(0.1);
            let expected = 2f64.powi(order as i32 + 1);
            assert!(
                ratio > 0.7 * expected && ratio < 1.4 * expected,
                "order {order}: ratio {ratio}"
            );
            // ż1 is exact.
            assert!((f[0].eval(&[0.3, 0.5]) - 0.5 * s.d[1] / s.d[0]).abs() < 1e-12);
        }
        assert!(polynomial_dynamics(&af, &s, 0).is_err());
        assert!(polynomial_dynamics(&af, &s, 7).is_err());
    }

    /// Near the straight leg the pitch model's Taylor series diverges (its branch point is
    /// 9.6° from the 200 g equilibrium) and the leg-angle one does not. At (103°, −150°/s),
    /// inside the 200 g ROA, the measured errors |ż₂ − f̂₂| at order 3 are 52.7 (pitch) and
    /// 2.3 (leg angle) in z-units per second, with D = (7°, 100°/s) in pitch terms (carried
    /// through dφ/dq at the equilibrium for the leg angle). The bounds leave a factor 1.5 on
    /// the leg error and ask for at least a tenfold improvement.
    #[test]
    fn leg_coordinates_follow_the_dynamics_near_the_straight_leg() {
        let af = Airframe {
            mass_kg: 0.2,
            ..Airframe::nominal()
        };
        let eq = model::equilibrium(&af).unwrap().q_a_rad;
        let x = [103.0 * RAD_PER_DEG, -150.0 * RAD_PER_DEG];
        let d = [7.0 * RAD_PER_DEG, 100.0 * RAD_PER_DEG];
        let error = |c: perch_shared::coords::Coordinates| {
            let map = StateMap::new(c, &af).unwrap();
            let g = map.push_forward([eq, 0.0], [1.0, 0.0]).unwrap()[0].abs();
            let s = Scaling {
                map,
                x0: map.forward([eq, 0.0]).unwrap(),
                d: [g * d[0], g * d[1]],
            };
            let f = polynomial_dynamics(&af, &s, 3).unwrap();
            let z = s.to_z(&x);
            let truth = s.true_field_z(&af, &x).unwrap();
            (f[1].eval(&z) - truth[1]).abs()
        };
        let pitch = error(perch_shared::coords::Coordinates::Pitch);
        let leg = error(perch_shared::coords::Coordinates::LegAngle);
        assert!(leg < 3.5 && leg < 0.1 * pitch, "pitch {pitch}, leg {leg}");
    }
}
