//! Condition (e) of the theorem: the argument near the equilibrium, where interval bounds
//! cannot decide V̇ < 0 (`docs/proof.md`, "Near the equilibrium").
//!
//! On a box B = [−b, b]² in z: every margin ≥ 0, B inside the kinematic range, and
//! M(x) = P J(x) + J(x)ᵀ P + μ I negative definite for every x ∈ B (J the true Jacobian of ż,
//! enclosed over sub-boxes with `Dual<Interval, 2>`; P from the Lyapunov equation of the
//! linearisation; the 2×2 test −M₁₁ > 0, det M > 0 in interval arithmetic). Then with
//! W(z) = zᵀ P z, Ẇ ≤ −μ|z|² + 2|z| ‖P ż(0)‖ on B, the sublevel set E = {W ≤ w} ⊂ B is
//! invariant once its boundary lies outside |z| ≤ r_ε = 2‖P ż(0)‖/μ, and the flow contracts
//! in the P-norm on E, so every trajectory in E converges to the one equilibrium in E.
//! The branch-and-bound then shows N = F ∩ {V ≤ δ} ⊂ E. Never allocates, never panics.

// `!(a <= b)` is deliberate throughout: it is true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::evaluate::{self, Geometry, ZBox};
use crate::interval::Interval;

/// Half-widths b of B tried, largest first (z units).
const HALF_WIDTHS: [f64; 9] = [0.4, 0.3, 0.2, 0.12, 0.07, 0.04, 0.02, 0.01, 0.005];
/// Over a parameter box, larger half-widths first: the equilibria of the box's airframes lie
/// around z = 0, and E must hold every state where some airframe's V̇ may be ≥ 0.
const UNCERTAIN_HALF_WIDTHS: [f64; 11] =
    [1.0, 0.8, 0.6, 0.5, 0.4, 0.3, 0.2, 0.12, 0.07, 0.04, 0.02];
/// Over a parameter box: how many times a failing sub-box of B may be bisected.
const STATE_SPLITS: u32 = 3;
/// Sub-boxes per axis over which the Jacobian and the margins are enclosed.
const SUBDIVISIONS: usize = 16;
/// The decay margin μ in M + μI ≺ 0 (P solves AᵀP + PA = −I, so M(0) ≈ −I).
const MU: f64 = 0.05;
/// Samples of ∂E on which V is measured to choose δ.
const ELLIPSE_SAMPLES: usize = 360;
/// Over a parameter box: δ is this fraction of the smallest V sampled on ∂E (0.5 for one
/// airframe).
const UNCERTAIN_DELTA_FRACTION: f64 = 0.85;
/// Over a parameter box: how many times a failing sub-box's parameter box may be halved.
const PARAMETER_SPLITS: u32 = 8;
/// Over a parameter box: how many bisections (of the state box, then of the parameters) the
/// proof of Ẇ < 0 on ∂E may use below each sub-box of B.
const BOUNDARY_DEPTH: u32 = 14;

/// The proved local region: W(z) = zᵀPz ≤ `w` lies in B = [−b, b]², and the argument holds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Local {
    /// P (symmetric, positive definite): [p₁₁, p₁₂, p₂₂].
    pub(crate) p: [f64; 3],
    /// The level of E.
    pub(crate) w: f64,
    /// Half-width of B.
    pub(crate) half_width: f64,
    /// δ: the B&B proves {V ≤ δ} ∩ F ⊂ E.
    pub(crate) delta: f64,
    /// r_ε = 2‖P ż(0)‖/μ, rounded up.
    pub(crate) r_eps: f64,
}

/// Why no local region was proved.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum LocalFailure {
    /// The linearisation at z = 0 is not Hurwitz or not finite (no P).
    NoLyapunovMatrix,
    /// ż(0) is too large: the artifact's y0 is not the true equilibrium (value: r_ε).
    NotAnEquilibrium { r_eps: f64 },
    /// No B passed; the smallest tried failed on this sub-box (value: what failed).
    NoBox { zbox: ZBox, value: f64 },
}

impl Local {
    /// W over a box.
    pub(crate) fn w_of(&self, z: &ZBox) -> Interval {
        let [p11, p12, p22] = self.p;
        z[0].square() * p11 + (z[0] * z[1]) * (2.0 * p12) + z[1].square() * p22
    }
}

/// P from AᵀP + PA = −I for the 2×2 A, solved in f64 (P need not be exact: only its use
/// below, in interval arithmetic, must be sound). `None` when A is singular or P is not
/// positive definite.
fn lyapunov(a: [[f64; 2]; 2]) -> Option<[f64; 3]> {
    let [[a11, a12], [a21, a22]] = a;
    // Unknowns (p11, p12, p22):
    //   2 a11 p11 + 2 a21 p12            = −1
    //   a12 p11 + (a11 + a22) p12 + a21 p22 = 0
    //   2 a12 p12 + 2 a22 p22            = −1
    let m = [
        [2.0 * a11, 2.0 * a21, 0.0],
        [a12, a11 + a22, a21],
        [0.0, 2.0 * a12, 2.0 * a22],
    ];
    let rhs = [-1.0, 0.0, -1.0];
    let det3 = |m: &[[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det3(&m);
    if !(d.abs() > 1e-300) {
        return None;
    }
    let mut p = [0.0; 3];
    for (col, slot) in p.iter_mut().enumerate() {
        let mut mc = m;
        for (row, r) in mc.iter_mut().enumerate() {
            if let (Some(x), Some(v)) = (r.get_mut(col), rhs.get(row)) {
                *x = *v;
            }
        }
        *slot = det3(&mc) / d;
    }
    let [p11, p12, p22] = p;
    (p11 > 0.0 && p11 * p22 - p12 * p12 > 0.0 && p.iter().all(|x| x.is_finite())).then_some(p)
}

/// M + μI ≺ 0 for every symmetric M = PJ + JᵀP with J in the interval matrix `j`.
fn contracts(p: [f64; 3], j: [[Interval; 2]; 2]) -> (bool, f64) {
    let [p11, p12, p22] = p;
    let m11 = (j[0][0] * p11 + j[1][0] * p12) * 2.0 + MU;
    let m22 = (j[0][1] * p12 + j[1][1] * p22) * 2.0 + MU;
    let m12 = j[0][1] * p11 + j[1][1] * p12 + j[0][0] * p12 + j[1][0] * p22;
    let det = m11 * m22 - m12.square();
    (m11.hi() < 0.0 && det.lo() > 0.0, m11.hi().max(-det.lo()))
}

/// How far [`sub_box_holds`] may go: bisections of the state box, halvings of the parameter
/// box, and the ellipse E = {W ≤ w} outside which nothing is needed (`None`: all of B, the
/// exact airframe's argument, unchanged).
#[derive(Clone, Copy)]
struct Reach {
    state_splits: u32,
    parameter_splits: u32,
    ellipse: Option<([f64; 3], f64)>,
}

/// On the sub-box `zb` of B, for every parameter value of `g`: in range, every margin ≥ 0, and
/// the contraction test. Over a parameter box only E matters (every argument below runs in
/// the convex E: segments from 0 and between two points of E stay in E), so a sub-box
/// outside E is done, and a failure bisects the state box, then halves the parameter box.
/// Each condition is pointwise in state and parameters, so it holds on a box when it holds
/// on both halves. `Err` carries what failed (NaN: out of range).
fn sub_box_holds(g: &Geometry<'_>, p: [f64; 3], zb: &ZBox, reach: Reach) -> Result<(), f64> {
    if let Some((pw, w)) = reach.ellipse {
        let [p11, p12, p22] = pw;
        let wz = zb[0].square() * p11 + (zb[0] * zb[1]) * (2.0 * p12) + zb[1].square() * p22;
        if wz.lo() > w {
            return Ok(());
        }
    }
    let first = match evaluate::dynamics(g, zb) {
        Err(_) => Err(f64::NAN),
        Ok(dy) => match dy.margins.iter().find(|m| !(m.lo() >= 0.0)) {
            Some(m) => Err(m.lo()),
            None => match contracts(p, dy.jacobian) {
                (true, _) => Ok(()),
                (false, worst) => Err(worst),
            },
        },
    };
    let Err(e) = first else {
        return Ok(());
    };
    if reach.state_splits > 0 {
        let next = Reach {
            state_splits: reach.state_splits - 1,
            ..reach
        };
        for h in &halves(zb).ok_or(e)? {
            sub_box_holds(g, p, h, next).map_err(|_| e)?;
        }
        return Ok(());
    }
    match g.split_parameters() {
        Some(halves) if reach.parameter_splits > 0 => {
            let next = Reach {
                parameter_splits: reach.parameter_splits - 1,
                ..reach
            };
            for h in &halves {
                sub_box_holds(h, p, zb, next).map_err(|_| e)?;
            }
            Ok(())
        }
        _ => Err(e),
    }
}

/// Ẇ = 2 zᵀ P ż < 0 on every point of ∂E = {W = w} in `zb`, for every parameter value of `g`:
/// Ẇ in its mean-value form (∇Ẇ = 2 P ż + 2 Jᵀ P z over the box, Ẇ(c) at the centre) ∩ the
/// natural one; a failure bisects the state box while it is wider than `b`/64, then the
/// parameters, `depth` times at most. This replaces the r_ε ball over a parameter box, where
/// ż(0) ≠ 0 because the equilibrium moves with the parameters.
fn boundary_flows_in(g: &Geometry<'_>, local: &Local, zb: &ZBox, depth: u32) -> bool {
    let wz = local.w_of(zb);
    if wz.hi() < local.w || wz.lo() > local.w {
        return true;
    }
    let [p11, p12, p22] = local.p;
    let pv = |v: [Interval; 2]| [v[0] * p11 + v[1] * p12, v[0] * p12 + v[1] * p22];
    let centre = [zb[0].midpoint(), zb[1].midpoint()];
    let decided = (|| {
        let at_c = evaluate::dynamics(g, &[Interval::point(centre[0]), Interval::point(centre[1])])
            .ok()?;
        let over = evaluate::dynamics(g, zb).ok()?;
        let pf_c = pv(at_c.z_dot);
        let w_dot_c = (pf_c[0] * centre[0] + pf_c[1] * centre[1]) * 2.0;
        let pf = pv(over.z_dot);
        let pz = pv(*zb);
        // ∂Ẇ/∂z_i = 2 (P ż)_i + 2 Σ_k (P z)_k ∂ż_k/∂z_i.
        let [[j00, j01], [j10, j11]] = over.jacobian;
        let grad = [
            (pf[0] + pz[0] * j00 + pz[1] * j10) * 2.0,
            (pf[1] + pz[0] * j01 + pz[1] * j11) * 2.0,
        ];
        let offset = [zb[0] - centre[0], zb[1] - centre[1]];
        let natural = (zb[0] * pf[0] + zb[1] * pf[1]) * 2.0;
        let w_dot = (w_dot_c + (grad[0] * offset[0] + grad[1] * offset[1])).intersect(natural);
        Some(w_dot.hi() < 0.0)
    })()
    .unwrap_or(false);
    if decided || depth == 0 {
        return decided;
    }
    let width = zb[0].width().max(zb[1].width());
    if width > local.half_width / 64.0 {
        return halves(zb)
            .is_some_and(|hs| hs.iter().all(|h| boundary_flows_in(g, local, h, depth - 1)));
    }
    match g.split_parameters() {
        Some(halves) => halves
            .iter()
            .all(|h| boundary_flows_in(h, local, zb, depth - 1)),
        None => false,
    }
}

/// The box cut in two across its wider side (`None` if an end is NaN).
fn halves(zb: &ZBox) -> Option<[ZBox; 2]> {
    let [a, r] = *zb;
    let cut = |x: Interval| {
        let m = x.midpoint();
        Some((Interval::new(x.lo(), m)?, Interval::new(m, x.hi())?))
    };
    if r.width() > a.width() {
        let (lo, hi) = cut(r)?;
        Some([[a, lo], [a, hi]])
    } else {
        let (lo, hi) = cut(a)?;
        Some([[lo, r], [hi, r]])
    }
}

/// The `SUBDIVISIONS`² sub-boxes of B = [−b, b]², row by row. Each edge is computed once, by
/// the same expression, for both sub-boxes that share it (see `Prover::cell`): no gaps in B.
fn sub_boxes(b: f64) -> impl Iterator<Item = ZBox> {
    let step = 2.0 * b / SUBDIVISIONS as f64;
    let edge = move |j: usize| {
        if j == 0 {
            -b
        } else if j >= SUBDIVISIONS {
            b
        } else {
            -b + step * j as f64
        }
    };
    let side = move |j: usize| Interval::new(edge(j), edge(j + 1)).unwrap_or(Interval::ENTIRE);
    (0..SUBDIVISIONS).flat_map(move |i| (0..SUBDIVISIONS).map(move |k| [side(i), side(k)]))
}

/// Proves (e)'s box part: P, B, E and δ.
pub(crate) fn local(g: &Geometry<'_>) -> Result<Local, LocalFailure> {
    let zero = [Interval::point(0.0), Interval::point(0.0)];
    let at0 = evaluate::dynamics(g, &zero).map_err(|_| LocalFailure::NoLyapunovMatrix)?;
    let a = at0.jacobian.map(|row| row.map(Interval::midpoint));
    let p = lyapunov(a).ok_or(LocalFailure::NoLyapunovMatrix)?;
    let [p11, p12, p22] = p;
    // ‖P ż(0)‖ and r_ε in interval arithmetic.
    let f = at0.z_dot;
    let pf = [f[0] * p11 + f[1] * p12, f[0] * p12 + f[1] * p22];
    let norm = (pf[0].square() + pf[1].square()).sqrt();
    let r_eps = (norm * (2.0 / MU)).hi();
    let trace = Interval::point(p11) + Interval::point(p22);
    let det_p = Interval::point(p11) * p22 - Interval::point(p12).square();
    if !(det_p.lo() > 0.0) {
        return Err(LocalFailure::NoLyapunovMatrix);
    }
    let mut last = LocalFailure::NotAnEquilibrium { r_eps };
    let half_widths: &[f64] = if g.is_uncertain() {
        &UNCERTAIN_HALF_WIDTHS
    } else {
        &HALF_WIDTHS
    };
    'sizes: for &b in half_widths {
        // E = {W ≤ w} ⊂ B: max |z_i| on E is √(w (P⁻¹)_ii), (P⁻¹)₁₁ = p₂₂/det, (P⁻¹)₂₂ = p₁₁/det.
        let inv_max = if p22 > p11 { p22 } else { p11 };
        let w = b * b * det_p.lo() / inv_max * (1.0 - 1e-6);
        // Every sub-box of B (over a parameter box: every one that meets E): in range,
        // margins ≥ 0, contraction.
        let reach = if g.is_uncertain() {
            Reach {
                state_splits: STATE_SPLITS,
                parameter_splits: PARAMETER_SPLITS,
                ellipse: Some((p, w)),
            }
        } else {
            Reach {
                state_splits: 0,
                parameter_splits: 0,
                ellipse: None,
            }
        };
        if let Some((zb, value)) =
            sub_boxes(b).find_map(|zb| sub_box_holds(g, p, &zb, reach).err().map(|v| (zb, v)))
        {
            last = LocalFailure::NoBox { zbox: zb, value };
            continue 'sizes;
        }
        let reach = (Interval::point(w) * Interval::point(inv_max) / det_p).sqrt();
        if !(reach.hi() < b && w > 0.0) {
            continue;
        }
        // ∂E lies outside |z| ≤ r_ε: W ≤ λ_max(P) |z|² ≤ tr(P) |z|² there. Over a parameter
        // box, Ẇ < 0 is proved on ∂E itself instead, sub-box by sub-box of B.
        if g.is_uncertain() {
            let candidate = Local {
                p,
                w,
                half_width: b,
                delta: 0.0,
                r_eps,
            };
            if let Some(zb) =
                sub_boxes(b).find(|zb| !boundary_flows_in(g, &candidate, zb, BOUNDARY_DEPTH))
            {
                last = LocalFailure::NoBox {
                    zbox: zb,
                    value: f64::NAN,
                };
                continue;
            }
        } else if !((trace * Interval::point(r_eps).square()).hi() < w) {
            last = LocalFailure::NotAnEquilibrium { r_eps };
            continue;
        }
        // δ: a fraction of the smallest V on ∂E (sampled, below); the B&B proves
        // F ∩ {V ≤ δ} ⊂ E itself.
        let v = &g.funnel.data().v;
        let mut v_min = f64::INFINITY;
        let (Some(chol_a), chol_b, chol_c) = (
            (p11 > 0.0).then(|| libm::sqrt(p11)),
            p12,
            p22 - p12 * p12 / p11,
        ) else {
            continue;
        };
        if !(chol_c > 0.0) {
            continue;
        }
        let chol_c = libm::sqrt(chol_c);
        for k in 0..ELLIPSE_SAMPLES {
            let t = 2.0 * core::f64::consts::PI * k as f64 / ELLIPSE_SAMPLES as f64;
            // W = (√p₁₁ z₁ + p₁₂/√p₁₁ z₂)² + c² z₂² = w on the ellipse.
            let u = [libm::cos(t) * libm::sqrt(w), libm::sin(t) * libm::sqrt(w)];
            let z2 = u[1] / chol_c;
            let z1 = (u[0] - chol_b / chol_a * z2) / chol_a;
            v_min = v_min.min(v.eval(z1, z2));
        }
        if !(v_min > 0.0) {
            continue;
        }
        // Over a parameter box, δ must reach past where some airframe's V̇ ≥ 0 around its
        // own equilibrium (the core of the robust synthesis, `host/src/roa/core.rs`), so δ
        // keeps more of v_min; the B&B still proves F ∩ {V ≤ δ} ⊂ E box by box.
        let fraction = if g.is_uncertain() {
            UNCERTAIN_DELTA_FRACTION
        } else {
            0.5
        };
        return Ok(Local {
            p,
            w,
            half_width: b,
            delta: fraction * v_min,
            r_eps,
        });
    }
    Err(last)
}
