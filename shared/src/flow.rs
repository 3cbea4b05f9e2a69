//! Validated integration of the true model: a rigorous enclosure of the flow of the true
//! (non-polynomial) post-touchdown dynamics from a set of states over a time step, in a
//! funnel artifact's normalised coordinates z = D⁻¹ (y − y0) (`docs/basin.md`).
//!
//! A C¹ Lohner method of order 2, laid out as CAPD's:
//! 1. **A-priori enclosure** B of every trajectory from the set X over `[0, h]`, by
//!    ε-inflated Picard iteration: a box with `X + [0, h]·f(B) ⊆ B` holds every solution from
//!    X on `[0, h]` (f over B in its mean-value form).
//! 2. **Taylor step** of the set's centre c with its Lagrange remainder on the centre's own
//!    a-priori enclosure B_c:
//!    `φ_h(c) ∈ c + h f(c) + h²/2 (Df f)(c) + h³/6 (D²f(f, f) + Df Df f)(B_c)`.
//! 3. **The flow's Jacobian** over X from the variational equation `J′ = Df(x) J`, `J(0) = I`:
//!    `J(h) ∈ I + h Df(X) + h²/2 P (I + (J − I))` with `P = D²f(f) + Df²` on B,
//!    `J − I ∈ [0, h]·Df(B)·J([0, h])` and `|J(t)| ≤ exp(h‖Df(B)‖∞)` (Grönwall).
//! 4. **Wrapping control**: the set is kept as `c + A r`, r in a box R; the image
//!    `φ_h(c) + J A R` is re-expressed in a frame that follows the flow (`A′ = mid(J) A`, so
//!    `Q⁻¹ J A ≈ I`), re-orthogonalised by QR (the column of larger extent first) once it grows
//!    ill-conditioned: `r′ = Q⁻¹ (φ_h(c) − c′) + (Q⁻¹ J A) R` with Q⁻¹ an interval inverse, so
//!    the rotation of the flow about the rest state does not inflate the enclosure step after
//!    step.
//!
//! Every Table II margin and the kinematic domain are checked on each step's a-priori
//! enclosure B with the one margin formula (`model::Margins::from_forces`, through
//! [`crate::enclosure`]), so a step that returns `Ok` proves that every trajectory from X is
//! safe over [0, h] and lies in the returned set at h.
//!
//! Must never return a set that misses a true state, never allocate, never panic.

// `!(a <= b)` is deliberate throughout: it is true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use crate::coords::Coordinates;
use crate::dual::{Dual, Dual2};
use crate::enclosure::{self, Form, Outputs, StateBox};
use crate::interval::Interval;
use crate::model::{Airframe, Constraint, ModelError, WithParameter};

/// An interval vector in z.
pub type IVec = [Interval; 2];
/// An interval matrix, row-major.
pub type IMat = [[Interval; 2]; 2];

/// Most Picard iterations for one a-priori enclosure.
const MAX_PICARD: usize = 12;
/// Relative inflation of a Picard iterate (of its width).
const PICARD_INFLATION: f64 = 0.1;
/// Absolute inflation of a Picard iterate (z units).
const PICARD_INFLATION_ABS: f64 = 1e-12;
/// The frame follows the flow while ‖A‖²_F / |det A| stays below this; past it, QR.
const MAX_FRAME_CONDITION: f64 = 1e3;
/// Most halvings of a step whose a-priori enclosure fails (the step size aims at
/// h‖Df‖∞ ≤ a bound the caller sets: the per-step wrapping grows like (h‖Df‖)³).
const MAX_HALVINGS: u32 = 6;
/// Most bisections of a-priori enclosure when a margin is undecided on it whole.
const SAFETY_SPLITS: u32 = 3;

/// Why a step could not be taken, or is not safe.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StepError {
    /// No a-priori enclosure was found for this step size (a smaller step may succeed).
    APriori,
    /// A state of the a-priori enclosure may leave the kinematic range.
    Domain,
    /// A Table II margin may be negative on the a-priori enclosure.
    Margin(Constraint),
    /// An enclosure lost its bounds (a derivative blew up, or the set grew without bound).
    Unbounded,
}

impl core::fmt::Display for StepError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            StepError::APriori => f.write_str("no a-priori enclosure at this step size"),
            StepError::Domain => f.write_str("the flow may leave the kinematic range"),
            StepError::Margin(c) => write!(f, "the {} margin may be negative", c.label()),
            StepError::Unbounded => f.write_str("the enclosure is unbounded"),
        }
    }
}

/// The true dynamics in an artifact's normalised coordinates: ż = D⁻¹ f(y0 + D z).
#[derive(Debug, Clone, Copy)]
pub struct System<'a> {
    /// The airframe.
    pub airframe: &'a Airframe,
    /// The coordinates y (pitch or leg angle).
    pub coordinates: Coordinates,
    /// y0 (rad, rad/s).
    pub y0: [f64; 2],
    /// Diagonal of D (rad, rad/s), > 0.
    pub d: [f64; 2],
}

/// The set of states c + A r, r ∈ R, in z: a parallelogram, exact in real arithmetic.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlowSet {
    /// Its centre c (z).
    pub centre: [f64; 2],
    /// Its frame A (columns), row-major.
    pub frame: [[f64; 2]; 2],
    /// The box R of frame coordinates.
    pub extent: IVec,
}

impl FlowSet {
    /// The z box `b` as a set (A = I, c its midpoint).
    pub fn from_box(b: &IVec) -> Self {
        let centre = [b[0].midpoint(), b[1].midpoint()];
        Self {
            centre,
            frame: [[1.0, 0.0], [0.0, 1.0]],
            extent: [b[0] - centre[0], b[1] - centre[1]],
        }
    }

    /// A box that holds every state of the set.
    pub fn hull(&self) -> IVec {
        let a = self.frame;
        let r = self.extent;
        [
            r[0] * a[0][0] + r[1] * a[0][1] + self.centre[0],
            r[0] * a[1][0] + r[1] * a[1][1] + self.centre[1],
        ]
    }

    /// The sub-set of frame coordinates `extent` ⊆ self.extent (same centre and frame).
    pub fn with_extent(&self, extent: IVec) -> Self {
        Self { extent, ..*self }
    }
}

/// One validated step: the set at time h and the a-priori enclosure of [0, h].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    /// Every trajectory from the set, at time h.
    pub set: FlowSet,
    /// Every trajectory from the set, over [0, h] (z).
    pub a_priori: IVec,
}

fn ivec_add(a: IVec, b: IVec) -> IVec {
    [a[0] + b[0], a[1] + b[1]]
}

fn ivec_scale(a: IVec, s: Interval) -> IVec {
    [a[0] * s, a[1] * s]
}

fn subset(a: &IVec, b: &IVec) -> bool {
    a[0].is_subset_of(b[0]) && a[1].is_subset_of(b[1])
}

fn bounded(a: &IVec) -> bool {
    a[0].is_bounded() && a[1].is_bounded()
}

fn mat_vec(m: &IMat, v: IVec) -> IVec {
    [
        m[0][0] * v[0] + m[0][1] * v[1],
        m[1][0] * v[0] + m[1][1] * v[1],
    ]
}

fn mat_mul(a: &IMat, b: &IMat) -> IMat {
    let [[a00, a01], [a10, a11]] = *a;
    let [[b00, b01], [b10, b11]] = *b;
    [
        [a00 * b00 + a01 * b10, a00 * b01 + a01 * b11],
        [a10 * b00 + a11 * b10, a10 * b01 + a11 * b11],
    ]
}

/// Entry by entry, `f(a_ij, b_ij)`.
fn zip_mat(a: &IMat, b: &IMat, f: impl Fn(Interval, Interval) -> Interval) -> IMat {
    let [[a00, a01], [a10, a11]] = *a;
    let [[b00, b01], [b10, b11]] = *b;
    [[f(a00, b00), f(a01, b01)], [f(a10, b10), f(a11, b11)]]
}

fn point_mat(a: &[[f64; 2]; 2]) -> IMat {
    a.map(|row| row.map(Interval::point))
}

/// (D²f[v])_ij = Σ_k ∂²f_i/∂z_j∂z_k v_k, from the Hessians of f_0 and f_1.
fn along(hessians: &[IMat; 2], v: IVec) -> IMat {
    hessians.map(|h| {
        [
            h[0][0] * v[0] + h[0][1] * v[1],
            h[1][0] * v[0] + h[1][1] * v[1],
        ]
    })
}

fn mat_add(a: &IMat, b: &IMat) -> IMat {
    zip_mat(a, b, |x, y| x + y)
}

/// ‖A‖²_F / |det A| ≥ σ_max / σ_min: how far a frame is from orthogonal (∞ when singular).
fn condition(a: &[[f64; 2]; 2]) -> f64 {
    let det = (a[0][0] * a[1][1] - a[0][1] * a[1][0]).abs();
    let frob = a[0][0] * a[0][0] + a[0][1] * a[0][1] + a[1][0] * a[1][0] + a[1][1] * a[1][1];
    if det > 0.0 { frob / det } else { f64::INFINITY }
}

/// Widens every side by `relative` of its width and a tiny absolute amount.
fn inflate(b: IVec, relative: f64) -> IVec {
    b.map(|s| {
        let w = relative * s.width() + PICARD_INFLATION_ABS * (1.0 + s.mag());
        Interval::new(s.lo() - w, s.hi() + w).map_or(Interval::ENTIRE, |x| x.hull(s))
    })
}

/// The interval inverse of a float 2 × 2 matrix (every entry holds the exact inverse's), or
/// `None` when its determinant's enclosure holds 0.
fn inverse(a: &[[f64; 2]; 2]) -> Option<IMat> {
    let p = point_mat(a);
    let det = p[0][0] * p[1][1] - p[0][1] * p[1][0];
    if det.contains_zero() || !det.is_bounded() {
        return None;
    }
    Some([
        [p[1][1] / det, -p[0][1] / det],
        [-p[1][0] / det, p[0][0] / det],
    ])
}

/// An orthonormal frame (in floating point) whose first column points along the column of
/// `m` of larger extent `|m e_k| · width(r_k)`, the second turned by +90° and signed toward
/// the other column.
fn qr_frame(m: &[[f64; 2]; 2], extent: &IVec) -> [[f64; 2]; 2] {
    let [[m00, m01], [m10, m11]] = *m;
    let len = |[x, y]: [f64; 2]| libm::hypot(x, y);
    let (a, b) = {
        let (c0, c1) = ([m00, m10], [m01, m11]);
        if len(c0) * extent[0].width() >= len(c1) * extent[1].width() {
            (c0, c1)
        } else {
            (c1, c0)
        }
    };
    let n = len(a);
    if !(n > 0.0) || !n.is_finite() {
        return [[1.0, 0.0], [0.0, 1.0]];
    }
    let q1 = [a[0] / n, a[1] / n];
    let mut q2 = [-q1[1], q1[0]];
    if q2[0] * b[0] + q2[1] * b[1] < 0.0 {
        q2 = [-q2[0], -q2[1]];
    }
    [[q1[0], q2[0]], [q1[1], q2[1]]]
}

impl System<'_> {
    /// y = y0 + D z over any scalar.
    fn y_of<S: WithParameter<f64>>(&self, z: [S; 2]) -> [S; 2] {
        [z[0] * self.d[0] + self.y0[0], z[1] * self.d[1] + self.y0[1]]
    }

    /// The y box of a z box.
    pub fn y_box(&self, z: &IVec) -> StateBox {
        let [angle, rate] = self.y_of(*z);
        StateBox { angle, rate }
    }

    /// The model's outputs at y(z), over any scalar (no range check beyond the model's own).
    fn outputs<S: WithParameter<f64>>(&self, z: [S; 2]) -> Result<Outputs<S>, ModelError> {
        let [angle, rate] = self.y_of(z);
        match self.coordinates {
            Coordinates::Pitch => enclosure::pitch_outputs(self.airframe, angle, rate),
            Coordinates::LegAngle => enclosure::leg_outputs(self.airframe, angle, rate),
        }
    }

    /// ż at z over any scalar.
    fn field<S: WithParameter<f64>>(&self, z: [S; 2]) -> Result<[S; 2], ModelError> {
        let [_, rate] = self.y_of(z);
        let out = self.outputs(z)?;
        Ok([rate / self.d[0], out.accel / self.d[1]])
    }

    /// ż at a point, in f64 (for plain simulation, never for a proof).
    pub fn field_at(&self, z: [f64; 2]) -> Option<[f64; 2]> {
        self.field(z)
            .ok()
            .filter(|f| f.iter().all(|v| v.is_finite()))
    }

    /// Checks the whole box is inside the kinematic range.
    fn domain(&self, z: &IVec) -> Result<(), StepError> {
        if !bounded(z) {
            return Err(StepError::Unbounded);
        }
        enclosure::check_box(self.airframe, self.coordinates, &self.y_box(z))
            .map(|_| ())
            .map_err(|_| StepError::Domain)
    }

    /// ż over the box in its mean-value form f(m) + Df(X)·(X − m), m the box's midpoint,
    /// intersected with the natural form (the dual's value part): the natural form alone
    /// overestimates q̈ so much on thin boxes that Picard's iteration would not close.
    fn field_box(&self, z: &IVec) -> Result<IVec, StepError> {
        self.domain(z)?;
        let m = [z[0].midpoint(), z[1].midpoint()];
        let at_m = self
            .field([Interval::point(m[0]), Interval::point(m[1])])
            .map_err(|_| StepError::Domain)?;
        let over = self
            .field(Dual::<Interval, 2>::variables(*z))
            .map_err(|_| StepError::Domain)?;
        let offset = [z[0] - m[0], z[1] - m[1]];
        let mean_value = |c: Interval, d: &Dual<Interval, 2>| {
            let [g0, g1] = d.grad;
            (c + (g0 * offset[0] + g1 * offset[1])).intersect(d.value)
        };
        let f: IVec = [mean_value(at_m[0], &over[0]), mean_value(at_m[1], &over[1])];
        if bounded(&f) {
            Ok(f)
        } else {
            Err(StepError::Unbounded)
        }
    }

    /// Every Table II margin ≥ 0 (the nose's only where q̇_A ≤ 0 is possible) and the
    /// kinematic range on the whole box, bisected up to `SAFETY_SPLITS` times where undecided.
    pub fn safe_on(&self, z: &IVec) -> Result<(), StepError> {
        self.safe_split(z, SAFETY_SPLITS)
    }

    fn safe_split(&self, z: &IVec, splits: u32) -> Result<(), StepError> {
        match self.safe_whole(z) {
            Err(StepError::Margin(c)) if splits > 0 => {
                let k = if z[0].width() >= z[1].width() { 0 } else { 1 };
                let Some(side) = z.get(k) else {
                    return Err(StepError::Margin(c));
                };
                let m = side.midpoint();
                let (lo, hi) = match (Interval::new(side.lo(), m), Interval::new(m, side.hi())) {
                    (Some(lo), Some(hi)) => (lo, hi),
                    _ => return Err(StepError::Margin(c)),
                };
                let mut a = *z;
                let mut b = *z;
                if let (Some(sa), Some(sb)) = (a.get_mut(k), b.get_mut(k)) {
                    *sa = lo;
                    *sb = hi;
                }
                self.safe_split(&a, splits - 1)?;
                self.safe_split(&b, splits - 1)
            }
            r => r,
        }
    }

    fn safe_whole(&self, z: &IVec) -> Result<(), StepError> {
        self.domain(z)?;
        let out = enclosure::enclose(
            self.airframe,
            self.coordinates,
            &self.y_box(z),
            Form::MeanValue,
        )
        .map_err(|_| StepError::Domain)?;
        for c in Constraint::ALL {
            let m = out.margin(c);
            let ok = m.lo() >= 0.0 || (c == Constraint::Nose && out.pitch_rate.lo() > 0.0);
            if !ok {
                return Err(StepError::Margin(c));
            }
        }
        Ok(())
    }

    /// A box B ⊇ every trajectory from `x` over [0, h]: X + [0, h]·f(B) ⊆ B (Picard), found by
    /// ε-inflation: B ← inflate(X + [0, h]·f(B)) until the image lands inside B.
    pub fn a_priori(&self, x: &IVec, h: f64) -> Result<IVec, StepError> {
        let span = Interval::new(0.0, h).ok_or(StepError::APriori)?;
        let mut next = ivec_add(*x, ivec_scale(self.field_box(x)?, span));
        for _ in 0..MAX_PICARD {
            let b = inflate(next, PICARD_INFLATION);
            next = ivec_add(*x, ivec_scale(self.field_box(&b)?, span));
            if !bounded(&next) {
                return Err(StepError::Unbounded);
            }
            if subset(&next, &b) {
                return Ok(next);
            }
        }
        Err(StepError::APriori)
    }

    /// One validated step from `set` of the largest size h ≤ `h_max` that keeps
    /// h‖Df(c)‖∞ ≤ `step_norm` at the set's centre c and whose a-priori enclosure exists,
    /// halving up to `MAX_HALVINGS` times. Returns the step and its size.
    pub fn step_adaptive(
        &self,
        set: &FlowSet,
        h_max: f64,
        step_norm: f64,
    ) -> Result<(Step, f64), StepError> {
        let c = set.centre;
        let at_c = self
            .field(Dual::<f64, 2>::variables(c))
            .map_err(|_| StepError::Domain)?;
        let norm = at_c
            .iter()
            .map(|d| d.grad[0].abs() + d.grad[1].abs())
            .fold(0.0, f64::max);
        let mut h = if norm > 0.0 && norm.is_finite() {
            h_max.min(step_norm / norm)
        } else {
            h_max
        };
        let mut last = StepError::APriori;
        for _ in 0..=MAX_HALVINGS {
            match self.step(set, h) {
                Ok(s) => return Ok((s, h)),
                Err(StepError::APriori) => {
                    last = StepError::APriori;
                    h *= 0.5;
                }
                Err(e) => return Err(e),
            }
        }
        Err(last)
    }

    /// One validated step of size `h` from `set`: the set at h and the a-priori enclosure,
    /// after the safety of every trajectory over [0, h] was checked on it.
    pub fn step(&self, set: &FlowSet, h: f64) -> Result<Step, StepError> {
        if !(h > 0.0) || !h.is_finite() {
            return Err(StepError::APriori);
        }
        let x = set.hull();
        let b = self.a_priori(&x, h)?;
        self.safe_on(&b)?;
        let hi = Interval::point(h);
        let h2 = hi * hi * 0.5;
        let h3 = hi * hi * hi / 6.0;

        // f, Df and D²f over B.
        let over_b = self
            .field(Dual2::<Interval, 2>::variables2(b))
            .map_err(|_| StepError::Domain)?;
        let f_b = [over_b[0].value2(), over_b[1].value2()];
        let m_b: IMat = [over_b[0].gradient2(), over_b[1].gradient2()];
        let h_b = [over_b[0].hessian(), over_b[1].hessian()];
        let hf_b = along(&h_b, f_b);
        let mm_b = mat_mul(&m_b, &m_b);

        // The centre: Taylor to order 2, the remainder of order 3 on the centre's own
        // a-priori enclosure (a point's: narrow, so the remainder adds little width).
        let c = set.centre;
        let c_box = [Interval::point(c[0]), Interval::point(c[1])];
        let b_c = self.a_priori(&c_box, h)?;
        let over_bc = self
            .field(Dual2::<Interval, 2>::variables2(b_c))
            .map_err(|_| StepError::Domain)?;
        let f_bc = [over_bc[0].value2(), over_bc[1].value2()];
        let m_bc: IMat = [over_bc[0].gradient2(), over_bc[1].gradient2()];
        let hb_c = [over_bc[0].hessian(), over_bc[1].hessian()];
        let at_c = self
            .field(Dual::<Interval, 2>::variables(c_box))
            .map_err(|_| StepError::Domain)?;
        let f_c = [at_c[0].value, at_c[1].value];
        let m_c: IMat = [at_c[0].grad, at_c[1].grad];
        let x2_c = mat_vec(&m_c, f_c);
        let x3_bc = ivec_add(
            mat_vec(&along(&hb_c, f_bc), f_bc),
            mat_vec(&m_bc, mat_vec(&m_bc, f_bc)),
        );
        let taylor =
            |fc: Interval, x2: Interval, x3: Interval, ci: f64| fc * hi + x2 * h2 + x3 * h3 + ci;
        let centre_next: IVec = [
            taylor(f_c[0], x2_c[0], x3_bc[0], c[0]),
            taylor(f_c[1], x2_c[1], x3_bc[1], c[1]),
        ];

        // The Jacobian over X: J(h) = I + h Df(x0) + h²/2 J″(ξ), J″ = P J with
        // P = D²f[f] + Df² on B, and J(ξ) = I + (J(ξ) − I), J − I ∈ [0, h]·Df(B)·J([0, h]).
        let over_x = self
            .field(Dual::<Interval, 2>::variables(x))
            .map_err(|_| StepError::Domain)?;
        let m_x: IMat = [over_x[0].grad, over_x[1].grad];
        let norm = (Interval::point(m_b[0][0].mag()) + Interval::point(m_b[0][1].mag()))
            .hi()
            .max((Interval::point(m_b[1][0].mag()) + Interval::point(m_b[1][1].mag())).hi());
        let growth = libm::exp((Interval::point(h) * norm).hi()) * (1.0 + 1e-12) + 1e-300;
        if !growth.is_finite() {
            return Err(StepError::Unbounded);
        }
        let e = Interval::new(-growth, growth).ok_or(StepError::Unbounded)?;
        let span = Interval::new(0.0, h).ok_or(StepError::APriori)?;
        let one = Interval::point(1.0);
        let zero = Interval::point(0.0);
        let identity: IMat = [[one, zero], [zero, one]];
        let span_m: IMat = m_b.map(|row| row.map(|v| v * span));
        // |J(t)| ≤ e entry-wise (Grönwall), then one Picard pass: J([0, h]) ⊆ I + [0, h] M E.
        let j_bound = mat_add(&identity, &mat_mul(&span_m, &[[e, e], [e, e]]));
        let j_minus_i = mat_mul(&span_m, &j_bound);
        let p = mat_add(&hf_b, &mm_b);
        let second = mat_add(&p, &mat_mul(&p, &j_minus_i));
        let jac: IMat = mat_add(
            &zip_mat(&identity, &m_x, |e, m| e + m * hi),
            &second.map(|row| row.map(|v| v * h2)),
        );

        // The image in a new frame: the flow's own (A′ = mid(J) A, so Q⁻¹ J A ≈ I and the
        // box of r barely wraps), re-orthogonalised (QR) when it grows ill-conditioned.
        let ja = mat_mul(&jac, &point_mat(&set.frame));
        let mid = ja.map(|row| row.map(Interval::midpoint));
        if mid.iter().flatten().any(|v| !v.is_finite()) {
            return Err(StepError::Unbounded);
        }
        let q = if condition(&mid) <= MAX_FRAME_CONDITION {
            mid
        } else {
            qr_frame(&mid, &set.extent)
        };
        let q_inv = inverse(&q).ok_or(StepError::Unbounded)?;
        let centre = [centre_next[0].midpoint(), centre_next[1].midpoint()];
        let offset = [centre_next[0] - centre[0], centre_next[1] - centre[1]];
        let extent = ivec_add(
            mat_vec(&q_inv, offset),
            mat_vec(&mat_mul(&q_inv, &ja), set.extent),
        );
        let next = FlowSet {
            centre,
            frame: q,
            extent,
        };
        if !bounded(&extent) || !bounded(&next.hull()) {
            return Err(StepError::Unbounded);
        }
        Ok(Step {
            set: next,
            a_priori: b,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{self, RAD_PER_DEG};

    fn nominal_system(af: &Airframe) -> System<'_> {
        let eq = model::equilibrium(af).unwrap();
        System {
            airframe: af,
            coordinates: Coordinates::Pitch,
            y0: [eq.q_a_rad, 0.0],
            d: [7.0 * RAD_PER_DEG, 60.0 * RAD_PER_DEG],
        }
    }

    #[test]
    fn the_interval_inverse_holds_the_inverse() {
        let a = [[0.8, -0.6], [0.6, 0.8]];
        let inv = inverse(&a).unwrap();
        // A A⁻¹ = I, so (A · inv) holds I.
        let prod = mat_mul(&point_mat(&a), &inv);
        for (i, row) in prod.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                assert!(v.contains(if i == j { 1.0 } else { 0.0 }));
            }
        }
        assert!(inverse(&[[1.0, 2.0], [2.0, 4.0]]).is_none());
    }

    #[test]
    fn a_step_holds_the_point_flow_and_shrinks_near_rest() {
        let af = Airframe::nominal();
        let sys = nominal_system(&af);
        let b = [
            Interval::new(0.2, 0.21).unwrap(),
            Interval::new(-0.1, -0.09).unwrap(),
        ];
        let mut set = FlowSet::from_box(&b);
        for _ in 0..125 {
            set = match sys.step(&set, 0.002) {
                Ok(s) => s.set,
                Err(e) => panic!("{e:?} at {set:?}"),
            };
        }
        let hull = set.hull();
        assert!(hull[0].width() < 0.05 && hull[1].width() < 0.05, "{hull:?}");
    }

    #[test]
    fn an_unsafe_box_is_refused() {
        let af = Airframe::nominal();
        let sys = nominal_system(&af);
        // A box below 90° moving down: the nose hits.
        let q = (88.0 * RAD_PER_DEG - sys.y0[0]) / sys.d[0];
        let b = [
            Interval::new(q, q + 0.01).unwrap(),
            Interval::new(-0.5, -0.49).unwrap(),
        ];
        assert!(matches!(
            sys.step(&FlowSet::from_box(&b), 0.002),
            Err(StepError::Margin(_) | StepError::Domain)
        ));
    }
}
