//! The window fit behind [`PitchEstimator::estimate`]: the samples of a window whitened on
//! demand, the weighted least-squares solution (normal equations, covariance, bias
//! sensitivities, residual), the half-widths of the box over a span (noise, bias bound and
//! the exact jerk integral, per time piece), and the residual test. Fixed-size arithmetic on
//! the stack: no heap, no panic.

use super::{Axes, EstimateError, PitchEstimate, PitchEstimator, Sample, TIME_PIECES, piece_end};
use crate::config::SensorModel;

/// Whitened rows of one sample: (q row, ẑ_q), (q̇ row, ẑ_q̇) in the scaled parameters.
#[derive(Debug, Clone, Copy)]
struct Rows {
    /// τᵢ = tᵢ − t* (s, ≤ 0).
    tau: f64,
    q_row: [f64; 3],
    q_z: f64,
    r_row: [f64; 3],
    r_z: f64,
}

type M3 = [[f64; 3]; 3];

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn mat_vec(m: &M3, v: [f64; 3]) -> [f64; 3] {
    [dot(m[0], v), dot(m[1], v), dot(m[2], v)]
}

/// Inverse of a symmetric positive-definite 3×3 matrix (cofactors); None if singular.
fn inverse(m: &M3) -> Option<M3> {
    let [[a, b, c], [_, e, f], [_, _, i]] = *m;
    let (d, h) = (b, c);
    let g = f;
    let c00 = e * i - f * g;
    let c01 = -(d * i - f * h);
    let c02 = d * g - e * h;
    let det = a * c00 + b * c01 + c * c02;
    if !(det.is_finite() && det > 0.0) {
        return None;
    }
    let inv = 1.0 / det;
    let c11 = a * i - c * h;
    let c12 = -(a * g - c * d);
    let c22 = a * e - b * d;
    let r = [
        [c00 * inv, c01 * inv, c02 * inv],
        [c01 * inv, c11 * inv, c12 * inv],
        [c02 * inv, c12 * inv, c22 * inv],
    ];
    r.iter()
        .all(|row| row.iter().all(|v| v.is_finite()))
        .then_some(r)
}

/// ∫₀ᴸ |c2 x² + c1 x + c0| dx, exactly (split at the real roots inside).
pub(super) fn abs_quadratic_integral(c2: f64, c1: f64, c0: f64, len: f64) -> f64 {
    let anti = |x: f64| ((c2 / 3.0 * x + c1 / 2.0) * x + c0) * x;
    let mut cuts = [0.0, len, len, len];
    let mut n = 1;
    if c2 != 0.0 {
        let disc = c1 * c1 - 4.0 * c2 * c0;
        if disc > 0.0 {
            let s = libm::sqrt(disc);
            // numerically stable roots
            let qv = -0.5 * (c1 + if c1 >= 0.0 { s } else { -s });
            let mut r = [qv / c2, if qv != 0.0 { c0 / qv } else { qv / c2 }];
            if r[0] > r[1] {
                r.swap(0, 1);
            }
            for root in r {
                if root > 0.0 && root < len {
                    if let Some(slot) = cuts.get_mut(n) {
                        *slot = root;
                    }
                    n += 1;
                }
            }
        }
    } else if c1 != 0.0 {
        let root = -c0 / c1;
        if root > 0.0 && root < len {
            cuts[1] = root;
            n = 2;
        }
    }
    if let Some(slot) = cuts.get_mut(n) {
        *slot = len;
    }
    let mut total = 0.0;
    let mut prev = 0.0;
    for &x in cuts.iter().take(n + 1).skip(1) {
        total += (anti(x) - anti(prev)).abs();
        prev = x;
    }
    total
}

impl PitchEstimator {
    pub(super) fn fit(
        &self,
        model: &SensorModel,
        k_sigma: f64,
        until_us: u64,
        reference_us: f64,
        span_s: f64,
        (window_us, axes): (u64, Axes),
    ) -> Result<PitchEstimate, EstimateError> {
        let window = self.window(model, until_us, reference_us, span_s, window_us)?;
        let fit = window.solve()?;
        let widths = fit.half_widths(model, k_sigma, span_s, axes);
        let (sigma_q, sigma_qd) = (fit.sigma_of([1.0, 0.0, 0.0]), fit.sigma_of([0.0, 1.0, 0.0]));
        fit.residual_test(model, widths.accel)?;
        // The widths were rounded up a little for the floating-point arithmetic above.
        Ok(PitchEstimate {
            state: fit.state,
            q_axis: fit.state,
            span_s,
            q_a_half_width_rad: widths.q_a_rad,
            q_a_dot_half_width_rad_s: widths.q_a_dot_rad_s,
            piece_half_widths: widths.pieces,
            sigma: [sigma_q, sigma_qd],
            residual: (fit.rss, fit.dof),
            samples: window.n as u32,
        })
    }

    /// The samples of a fit: those of the `window_us` ending at the newest sample at or before
    /// `until_us`, referred to `reference_us` (at or after that sample); too few of them (the
    /// model's `min_samples`, at least 3) is [`EstimateError::TooFewSamples`].
    fn window(
        &self,
        model: &SensorModel,
        until_us: u64,
        reference_us: f64,
        span_s: f64,
        window_us: u64,
    ) -> Result<Window<'_>, EstimateError> {
        let Some(newest) = self.newest(until_us) else {
            return Err(EstimateError::TooFewSamples);
        };
        let t_ref = reference_us;
        if !(t_ref >= newest as f64 && span_s >= 0.0 && span_s.is_finite()) {
            return Err(EstimateError::Degenerate);
        }
        let oldest_allowed = newest.saturating_sub(window_us);
        let mut skip = 0usize;
        let mut n = 0usize;
        for k in 0..self.len {
            let Some(s) = self.nth_newest(k) else { break };
            if s.time_us > until_us {
                skip = k + 1;
                continue;
            }
            if s.time_us < oldest_allowed {
                break;
            }
            n += 1;
        }
        if n < usize::from(model.min_samples).max(3) {
            return Err(EstimateError::TooFewSamples);
        }
        Ok(Window {
            estimator: self,
            skip,
            n,
            t_ref,
            window_s: (window_us as f64 * 1e-6).max(1e-6),
            sq: model.pitch_noise_rad,
            sr: model.rate_noise_rad_s,
        })
    }
}

/// The samples of one fit: the ring's `skip`-th to `skip + n − 1`-th newest, whose whitened
/// rows are computed when needed (no copy of the window on the stack).
struct Window<'a> {
    estimator: &'a PitchEstimator,
    skip: usize,
    n: usize,
    /// The reference time t* (µs, fractional).
    t_ref: f64,
    /// The window's length T (s), the scale of the parameters.
    window_s: f64,
    /// σ of the attitude (rad) and of the gyro (rad/s).
    sq: f64,
    sr: f64,
}

impl Window<'_> {
    /// One sample's whitened rows in the scaled parameters θ' = (q, q̇·T, q̈·T²).
    fn row_of(&self, s: &Sample) -> Rows {
        let (sq, sr, window_s) = (self.sq, self.sr, self.window_s);
        let tau = (s.time_us as f64 - self.t_ref) * 1e-6;
        let u = tau / window_s;
        Rows {
            tau,
            q_row: [1.0 / sq, u / sq, 0.5 * u * u / sq],
            q_z: s.q_a_rad / sq,
            r_row: [0.0, 1.0 / (window_s * sr), u / (window_s * sr)],
            r_z: s.q_a_dot_rad_s / sr,
        }
    }

    /// The whitened rows, oldest first.
    fn rows(&self) -> impl Iterator<Item = Rows> + '_ {
        (0..self.n)
            .rev()
            .filter_map(move |k| self.estimator.nth_newest(self.skip + k))
            .map(move |s| self.row_of(s))
    }

    /// The weighted least-squares fit: the normal equations, their inverse (the covariance),
    /// the parameters, the estimate's sensitivity to a unit bias of each channel, the
    /// weighted residual, and the state back in SI.
    fn solve(&self) -> Result<Fit<'_>, EstimateError> {
        let (sq, sr) = (self.sq, self.sr);
        let mut normal: M3 = [[0.0; 3]; 3];
        let mut rhs = [0.0; 3];
        let mut rate_bias = [0.0; 3];
        let mut pitch_bias = [0.0; 3];
        for r in self.rows() {
            for (i, row) in normal.iter_mut().enumerate() {
                let (qi, ri) = (r.q_row.get(i).copied(), r.r_row.get(i).copied());
                let (qi, ri) = (qi.unwrap_or(0.0), ri.unwrap_or(0.0));
                for (j, cell) in row.iter_mut().enumerate() {
                    *cell += qi * r.q_row.get(j).copied().unwrap_or(0.0)
                        + ri * r.r_row.get(j).copied().unwrap_or(0.0);
                }
            }
            for i in 0..3 {
                let (qi, ri) = (
                    r.q_row.get(i).copied().unwrap_or(0.0),
                    r.r_row.get(i).copied().unwrap_or(0.0),
                );
                if let Some(v) = rhs.get_mut(i) {
                    *v += qi * r.q_z + ri * r.r_z;
                }
                // A unit bias on a channel adds 1/σ to its whitened measurements.
                if let Some(v) = pitch_bias.get_mut(i) {
                    *v += qi / sq;
                }
                if let Some(v) = rate_bias.get_mut(i) {
                    *v += ri / sr;
                }
            }
        }
        let cov = inverse(&normal).ok_or(EstimateError::Degenerate)?;
        let theta = mat_vec(&cov, rhs);
        let beta_q = mat_vec(&cov, pitch_bias);
        let beta_r = mat_vec(&cov, rate_bias);
        // Residual.
        let mut rss = 0.0;
        for r in self.rows() {
            let eq = r.q_z - dot(r.q_row, theta);
            let er = r.r_z - dot(r.r_row, theta);
            rss += eq * eq + er * er;
        }
        let dof = (2 * self.n - 3) as u32;
        // Back to SI: θ = D θ' with D = diag(1, 1/T, 1/T²).
        let window_s = self.window_s;
        let d = [1.0, 1.0 / window_s, 1.0 / (window_s * window_s)];
        let state = [theta[0] * d[0], theta[1] * d[1], theta[2] * d[2]];
        if !(state.iter().all(|v| v.is_finite()) && rss.is_finite()) {
            return Err(EstimateError::Degenerate);
        }
        Ok(Fit {
            window: self,
            cov,
            beta_q,
            beta_r,
            rss,
            dof,
            d,
            state,
        })
    }
}

/// A solved window fit (scaled parameters; `d` takes them back to SI).
struct Fit<'a> {
    window: &'a Window<'a>,
    cov: M3,
    /// Sensitivity of the scaled parameters to a unit pitch bias and a unit rate bias.
    beta_q: [f64; 3],
    beta_r: [f64; 3],
    /// Weighted residual sum of squares and its degrees of freedom.
    rss: f64,
    dof: u32,
    /// D = diag(1, 1/T, 1/T²).
    d: [f64; 3],
    /// (q_A, q̇_A, q̈_A) at the reference time, SI.
    state: [f64; 3],
}

/// The half-widths of a fit's box over a span: per time piece and their maxima (rad, rad/s),
/// and the half-width of the acceleration.
struct HalfWidths {
    pieces: [[f64; 2]; TIME_PIECES],
    q_a_rad: f64,
    q_a_dot_rad_s: f64,
    accel: f64,
}

impl Fit<'_> {
    /// The functional g·θ in SI, scaled.
    fn scaled(&self, g: [f64; 3]) -> [f64; 3] {
        [g[0] * self.d[0], g[1] * self.d[1], g[2] * self.d[2]]
    }

    /// σ of the SI functional g·θ from the noise.
    fn sigma_of(&self, g: [f64; 3]) -> f64 {
        let gs = self.scaled(g);
        libm::sqrt(dot(gs, mat_vec(&self.cov, gs)).max(0.0))
    }

    /// The three half-width terms of the SI functional g·θ: σ (noise), the bias bound and the
    /// jerk bound.
    fn terms(&self, model: &SensorModel, g: [f64; 3]) -> (f64, f64, f64) {
        let (sq, sr) = (self.window.sq, self.window.sr);
        let j = model.pitch_jerk_bound_rad_s3;
        let gs = self.scaled(g);
        let v = mat_vec(&self.cov, gs);
        let sigma = libm::sqrt(dot(gs, v).max(0.0));
        let bias = dot(gs, self.beta_q).abs() * model.pitch_bias_bound_rad
            + dot(gs, self.beta_r).abs() * model.rate_bias_bound_rad_s;
        // κ(σ) = Σ_{τᵢ ≤ σ} [−w_qi (σ−τᵢ)²/2 + w_ri (σ−τᵢ)], raw weights wᵢ = v·rowᵢ/σᵢ.
        let (mut c2, mut c1, mut c0) = (0.0, 0.0, 0.0);
        let mut integral = 0.0;
        // ∫ over [tᵢ, tᵢ₊₁] (the last piece ends at the reference, σ = 0) of |κ|, κ the
        // sum over the samples up to i; shifted to x = σ − tᵢ.
        let mut piece = |c2: f64, c1: f64, c0: f64, t: f64, end: f64| {
            let len = end - t;
            if len > 0.0 {
                let (l2, l1, l0) = (c2, c1 + 2.0 * c2 * t, c0 + c1 * t + c2 * t * t);
                integral += abs_quadratic_integral(l2, l1, l0, len);
            }
        };
        let mut last_tau: Option<f64> = None;
        for r in self.window.rows() {
            if let Some(t) = last_tau {
                piece(c2, c1, c0, t, r.tau);
            }
            let wq = dot(v, r.q_row) / sq;
            let wr = dot(v, r.r_row) / sr;
            let t = r.tau;
            c2 += -0.5 * wq;
            c1 += wq * t + wr;
            c0 += -0.5 * wq * t * t - wr * t;
            last_tau = Some(t);
        }
        if let Some(t) = last_tau {
            piece(c2, c1, c0, t, 0.0);
        }
        (sigma, bias, j * integral)
    }

    /// The half-width of the SI functional g·θ: k σ + bias + jerk terms.
    fn width(&self, model: &SensorModel, k_sigma: f64, g: [f64; 3]) -> f64 {
        let (s, b, m) = self.terms(model, g);
        k_sigma * s + b + m
    }

    /// The box's half-widths over the span ±`h`, piece by piece: the terms are convex in τ,
    /// so their worst over a piece [a, b] is at an end; the Taylor remainders grow with |τ|.
    /// An axis the caller takes from another fit is not computed (left 0).
    fn half_widths(&self, model: &SensorModel, k_sigma: f64, h: f64, axes: Axes) -> HalfWidths {
        let j = model.pitch_jerk_bound_rad_s3;
        let accel = self.width(model, k_sigma, [0.0, 0.0, 1.0]);
        let mut pieces = [[0.0; 2]; TIME_PIECES];
        let mut q_w = 0.0f64;
        let mut qd_w = 0.0f64;
        let mut prev: Option<(f64, f64, f64)> = None;
        for i in 0..=TIME_PIECES {
            let tau = piece_end(h, i);
            let q_here = if axes == Axes::Rate {
                0.0
            } else {
                self.width(model, k_sigma, [1.0, tau, 0.0])
            };
            let qd_here = if axes == Axes::Pitch {
                0.0
            } else {
                self.width(model, k_sigma, [0.0, 1.0, tau])
            };
            let here = (tau, q_here, qd_here);
            if let (Some((ta, qa, qda)), Some(slot)) =
                (prev, i.checked_sub(1).and_then(|p| pieces.get_mut(p)))
            {
                let m = ta.abs().max(tau.abs());
                let q = qa.max(here.1) + 0.5 * m * m * accel + j * m * m * m / 6.0;
                let qd = qda.max(here.2) + 0.5 * j * m * m;
                let up = 1.0 + 1e-9;
                *slot = [(q * up).next_up(), (qd * up).next_up()];
                q_w = q_w.max(slot[0]);
                qd_w = qd_w.max(slot[1]);
            }
            prev = Some(here);
        }
        HalfWidths {
            pieces,
            q_a_rad: q_w,
            q_a_dot_rad_s: qd_w,
            accel,
        }
    }

    /// The residual test (Wilson–Hilferty quantile of χ²(dof)) and the acceleration bound:
    /// data that fail either do not follow the declared model.
    fn residual_test(&self, model: &SensorModel, accel: f64) -> Result<(), EstimateError> {
        let nu = f64::from(self.dof);
        let a = 2.0 / (9.0 * nu);
        let base = 1.0 - a + model_residual_z(model) * libm::sqrt(a);
        let threshold = nu * base * base * base;
        if !(self.rss <= threshold)
            || !(self.state[2].abs() <= model.pitch_accel_bound_rad_s2 + accel)
        {
            return Err(EstimateError::ModelMismatch);
        }
        Ok(())
    }
}

fn model_residual_z(model: &SensorModel) -> f64 {
    model.residual_z()
}
