//! The pitch-state estimator: a finite-memory weighted least-squares fit of a
//! constant-acceleration model (q_A, q̇_A, q̈_A) to the newest attitude (q_A) and gyro (q̇_A)
//! samples, and the box that contains the true state at a given time with the declared
//! confidence.
//!
//! Why a finite window and not a recursive Kalman filter: the approach ends with a pitch-up
//! manoeuvre (jerk of hundreds of rad/s³) followed by a short constant-rate glide whose only
//! disturbance is a smooth gust (|q⃛| ≤ the declared jerk bound). A recursive filter carries the
//! manoeuvre's lag into the glide with no honest covariance for it; a window of the newest
//! samples forgets it exactly once it has left the window, and its error is then fully known:
//!
//! - noise: the estimate of a linear functional g·θ is Σ wᵢ zᵢ, so its error from white
//!   Gaussian noise is Gaussian with variance gᵀ(AᵀWA)⁻¹g, exactly;
//! - sensor bias: a constant bias b on a channel moves the estimate by b·Σ wᵢ over that
//!   channel: bounded by |Σ wᵢ|·b̄ (worst sign);
//! - model error: with q⃛ = j(s), sample i deviates from the model by
//!   ∫ (tᵢ−s)²/2·j(s) ds (q_A) and ∫ (tᵢ−s)·j(s) ds (q̇_A), so the estimate errs by ∫ j(s) κ(s) ds
//!   with κ piecewise quadratic between sample times; |error| ≤ J·∫|κ|, integrated exactly.
//!
//! The box of a state at an uncertain time t* + τ, |τ| ≤ h, takes the worst of τ = ±h: every
//! half-width term above is a convex function of τ (a norm, or the integral of the absolute
//! value of something affine in τ), plus the Taylor remainder J|τ|³/6, J τ²/2 of the model.
//!
//! The residual test: with the declared noise, the weighted residual sum of squares of the fit
//! is χ² with 2n − 3 degrees of freedom (plus a small model-error part); beyond its quantile at
//! the declared false-alarm rate the data do not follow the declared model (noise larger than
//! declared, or a manoeuvre inside the window) and nothing may be concluded from them.
//!
//! No heap, no panic, fixed capacity ([`MAX_SAMPLES`]); every failure is an
//! [`EstimateError`]. It never reads a clock and never judges the funnel.

use core::fmt;

use crate::config::SensorModel;

mod fit;

pub use crate::config::MAX_SAMPLES;

/// The span of possible contact times is cut into this many pieces, each judged as its own
/// box with its own half-widths: the state moves along a curve over the span (by q̇·τ in
/// q_A), one box around the whole curve would be needlessly wide, and the half-widths grow
/// toward the span's ends.
pub const TIME_PIECES: usize = 4;

/// Offset τ (s) of the start of piece `i` (or the end of piece `i − 1`) of a span ±`h_s`:
/// the pieces are equal, from −h to +h.
pub fn piece_end(h_s: f64, i: usize) -> f64 {
    -h_s + 2.0 * h_s * (i as f64) / (TIME_PIECES as f64)
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Sample {
    time_us: u64,
    q_a_rad: f64,
    q_a_dot_rad_s: f64,
}

const EMPTY: Sample = Sample {
    time_us: 0,
    q_a_rad: 0.0,
    q_a_dot_rad_s: 0.0,
};

/// Why no estimate could be made.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EstimateError {
    /// Fewer samples in the window than the model requires.
    TooFewSamples,
    /// The samples do not follow the declared model (residual or acceleration test).
    ModelMismatch,
    /// The fit was singular or not finite.
    Degenerate,
}

impl fmt::Display for EstimateError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::TooFewSamples => "too few attitude samples in the estimator window",
            Self::ModelMismatch => "attitude samples do not follow the declared sensor model",
            Self::Degenerate => "the estimator fit is singular",
        })
    }
}

/// The estimated pitch state at a reference time and the half-widths that hold for any time
/// within ±`span_s` of it (SI).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PitchEstimate {
    /// q_A, q̇_A, q̈_A at the reference time (rad, rad/s, rad/s²): the fit that gives the q̇_A
    /// axis of the box.
    pub state: [f64; 3],
    /// The fit that gives the q_A axis of the box (the same as `state`, unless the axes were
    /// fitted over different windows: [`PitchEstimator::estimate_axes`]).
    pub q_axis: [f64; 3],
    /// Half-width span of the time the box holds for (s): τ ∈ [−span_s, span_s].
    pub span_s: f64,
    /// Half-width in q_A of the box at any τ in the span, around `q_a_at(τ)` (rad).
    pub q_a_half_width_rad: f64,
    /// Half-width in q̇_A of the box at any τ in the span, around `q_a_dot_at(τ)` (rad/s).
    pub q_a_dot_half_width_rad_s: f64,
    /// Half-widths (q_A rad, q̇_A rad/s) at any τ within each time piece of the span
    /// ([`piece_end`]); the largest of them are the two fields above.
    pub piece_half_widths: [[f64; 2]; TIME_PIECES],
    /// 1σ of q_A and q̇_A at the reference time (noise only).
    pub sigma: [f64; 2],
    /// Weighted residual sum of squares of the fit and its degrees of freedom.
    pub residual: (f64, u32),
    /// Samples used.
    pub samples: u32,
}

/// Which axes of the box a fit computes (the others are left 0 for the caller to fill).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Axes {
    Both,
    /// Only q̇_A (the q_A axis comes from another fit).
    Rate,
    /// Only q_A.
    Pitch,
}

/// Sliding store of trusted attitude samples and the window fit (see module docs).
#[derive(Debug, Clone)]
pub struct PitchEstimator {
    ring: [Sample; MAX_SAMPLES],
    /// Index of the next slot to write.
    head: usize,
    len: usize,
}

impl Default for PitchEstimator {
    fn default() -> Self {
        Self::new()
    }
}

impl PitchEstimator {
    /// An empty estimator.
    pub const fn new() -> Self {
        Self {
            ring: [EMPTY; MAX_SAMPLES],
            head: 0,
            len: 0,
        }
    }

    /// Forget every sample.
    pub fn clear(&mut self) {
        self.len = 0;
        self.head = 0;
    }

    /// Samples stored.
    pub fn len(&self) -> usize {
        self.len
    }

    /// No sample stored.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Store one trusted sample (times must not decrease; an older one is ignored).
    pub fn push(&mut self, time_us: u64, q_a_rad: f64, q_a_dot_rad_s: f64) {
        if let Some(last) = self.newest(u64::MAX)
            && time_us < last
        {
            return;
        }
        if let Some(slot) = self.ring.get_mut(self.head) {
            *slot = Sample {
                time_us,
                q_a_rad,
                q_a_dot_rad_s,
            };
        }
        self.head = (self.head + 1) % MAX_SAMPLES;
        self.len = (self.len + 1).min(MAX_SAMPLES);
    }

    /// The `k`-th newest sample (0 = newest).
    fn nth_newest(&self, k: usize) -> Option<&Sample> {
        if k >= self.len {
            return None;
        }
        self.ring
            .get((self.head + MAX_SAMPLES - 1 - k) % MAX_SAMPLES)
    }

    /// Time of the newest sample at or before `until_us`.
    pub fn newest(&self, until_us: u64) -> Option<u64> {
        (0..self.len)
            .filter_map(|k| self.nth_newest(k))
            .map(|s| s.time_us)
            .find(|t| *t <= until_us)
    }

    /// Fit the samples of the window (`model.estimator_window_us`) ending at the newest sample
    /// at or before `until_us`, and bound the state at `reference_us + offset` for every
    /// offset in ±`span_s`, where `reference_us` ≥ that newest sample (µs, fractional).
    /// `k_sigma` is the box's k.
    pub fn estimate(
        &self,
        model: &SensorModel,
        k_sigma: f64,
        until_us: u64,
        reference_us: f64,
        span_s: f64,
    ) -> Result<PitchEstimate, EstimateError> {
        self.fit(
            model,
            k_sigma,
            until_us,
            reference_us,
            span_s,
            (model.estimator_window_us, Axes::Both),
        )
    }

    /// As [`PitchEstimator::estimate`], with the q_A axis of the box from a fit over the
    /// longer `model.pitch_window_us` (its noise term shrinks with more attitude samples,
    /// while its jerk term stays small) and the q̇_A axis from the `estimator_window_us` fit
    /// (whose jerk term grows fast with the window). Both fits must pass the residual test.
    pub fn estimate_axes(
        &self,
        model: &SensorModel,
        k_sigma: f64,
        until_us: u64,
        reference_us: f64,
        span_s: f64,
    ) -> Result<PitchEstimate, EstimateError> {
        let fit = |window_us, axes| {
            self.fit(
                model,
                k_sigma,
                until_us,
                reference_us,
                span_s,
                (window_us, axes),
            )
        };
        if model.pitch_window_us == model.estimator_window_us {
            return fit(model.estimator_window_us, Axes::Both);
        }
        let rate = fit(model.estimator_window_us, Axes::Rate)?;
        let pitch = fit(model.pitch_window_us, Axes::Pitch)?;
        Ok(rate.with_q_axis_of(&pitch))
    }
}

impl PitchEstimate {
    /// This estimate with its q_A axis (centre, half-widths, σ) taken from `pitch`, a fit of
    /// the same reference time and span over another window. Each axis misses with at most
    /// its own share of the miss probability whatever the other's window (Bonferroni needs
    /// no independence), so the box keeps its confidence.
    fn with_q_axis_of(&self, pitch: &PitchEstimate) -> Self {
        let mut out = *self;
        out.q_axis = pitch.q_axis;
        out.q_a_half_width_rad = pitch.q_a_half_width_rad;
        out.sigma[0] = pitch.sigma[0];
        for (mine, theirs) in out
            .piece_half_widths
            .iter_mut()
            .zip(pitch.piece_half_widths)
        {
            mine[0] = theirs[0];
        }
        out
    }

    /// Centre q_A at reference + τ (rad).
    pub fn q_a_at(&self, tau_s: f64) -> f64 {
        let [q, qd, qdd] = self.q_axis;
        q + qd * tau_s + 0.5 * qdd * tau_s * tau_s
    }

    /// Centre q̇_A at reference + τ (rad/s).
    pub fn q_a_dot_at(&self, tau_s: f64) -> f64 {
        let [_, qd, qdd] = self.state;
        qd + qdd * tau_s
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::fit::abs_quadratic_integral;
    use super::*;

    #[test]
    fn abs_integral_matches_a_fine_sum() {
        for (c2, c1, c0, len) in [
            (1.0, -1.0, 0.1, 2.0),
            (0.0, 1.0, -0.5, 1.0),
            (0.0, 0.0, -2.0, 0.5),
            (-3.0, 1.0, 0.05, 0.7),
            (2.0, 0.0, 0.0, 1.0),
        ] {
            let exact = abs_quadratic_integral(c2, c1, c0, len);
            let n = 200_000;
            let dx = len / f64::from(n);
            let sum: f64 = (0..n)
                .map(|i| {
                    let x = (f64::from(i) + 0.5) * dx;
                    ((c2 * x + c1) * x + c0).abs() * dx
                })
                .sum();
            assert!((exact - sum).abs() < 1e-6 * (1.0 + sum), "{exact} vs {sum}");
        }
    }

    fn model() -> SensorModel {
        SensorModel::default()
    }

    #[test]
    fn exact_quadratic_motion_is_recovered_exactly() {
        let mut e = PitchEstimator::new();
        let (q0, qd0, qdd0) = (1.6, -0.8, 2.0);
        for k in 0..20u64 {
            let t = k as f64 * 0.005;
            e.push(k * 5_000, q0 + qd0 * t + 0.5 * qdd0 * t * t, qd0 + qdd0 * t);
        }
        let m = model();
        let est = e
            .estimate(&m, m.box_sigmas(), u64::MAX, 95_000.0, 0.0)
            .unwrap();
        let t = 0.095;
        assert!((est.state[0] - (q0 + qd0 * t + 0.5 * qdd0 * t * t)).abs() < 1e-9);
        assert!((est.state[1] - (qd0 + qdd0 * t)).abs() < 1e-9);
        assert!((est.state[2] - qdd0).abs() < 1e-6);
        assert!(est.residual.0 < 1e-9);
        assert_eq!(est.samples, 11); // 50 ms window at 200 Hz
    }

    /// Wide declared σ (so the residual test passes on exact samples) and no bias.
    fn noiseless_model() -> SensorModel {
        let mut m = model();
        m.pitch_noise_rad = 1.0;
        m.rate_noise_rad_s = 1.0;
        m.pitch_bias_bound_rad = 0.0;
        m.rate_bias_bound_rad_s = 0.0;
        m
    }

    /// `n` samples at 200 Hz of an aircraft holding 1.6 rad, no rate.
    fn still(n: u64) -> PitchEstimator {
        let mut e = PitchEstimator::new();
        for k in 0..n {
            e.push(k * 5_000, 1.6, 0.0);
        }
        e
    }

    /// `n` exact samples at 200 Hz of a constant jerk at the declared bound.
    fn worst_cubic(m: &SensorModel, n: u64) -> PitchEstimator {
        let jb = m.pitch_jerk_bound_rad_s3;
        let mut e = PitchEstimator::new();
        for k in 0..n {
            let t = k as f64 * 0.005;
            e.push(k * 5_000, jb * t * t * t / 6.0, jb * t * t / 2.0);
        }
        e
    }

    #[test]
    fn jerk_bound_covers_a_worst_case_cubic() {
        // Constant jerk at the bound: the error of the estimate must be within its jerk term
        // (no noise in the samples; wide declared σ so the residual test passes; k = 0).
        let m = noiseless_model();
        let jb = m.pitch_jerk_bound_rad_s3;
        let e = worst_cubic(&m, 11);
        let t_ref = 0.053;
        let est = e.estimate(&m, 0.0, u64::MAX, t_ref * 1e6, 0.002).unwrap();
        for tau in [-0.002, 0.0, 0.002] {
            let t = t_ref + tau;
            let (q, qd) = (jb * t * t * t / 6.0, jb * t * t / 2.0);
            assert!(
                (est.q_a_at(tau) - q).abs() <= est.q_a_half_width_rad,
                "tau {tau}"
            );
            assert!(
                (est.q_a_dot_at(tau) - qd).abs() <= est.q_a_dot_half_width_rad_s,
                "tau {tau}"
            );
        }
    }

    #[test]
    fn each_time_piece_covers_a_worst_case_cubic_with_its_own_widths() {
        // Constant jerk at the bound, no noise, k = 0: within each piece of the span the
        // state is within that piece's half-widths, for both the one-window estimate and the
        // two-window one (q_A over `pitch_window_us`).
        let mut m = noiseless_model();
        m.pitch_accel_bound_rad_s2 = 100.0; // q̈ = J t reaches 6 rad/s² here
        let jb = m.pitch_jerk_bound_rad_s3;
        let e = worst_cubic(&m, 30);
        let (t_ref, h) = (0.1475, 0.0025);
        let one = e.estimate(&m, 0.0, u64::MAX, t_ref * 1e6, h).unwrap();
        let two = e.estimate_axes(&m, 0.0, u64::MAX, t_ref * 1e6, h).unwrap();
        for est in [one, two] {
            for (i, [wq, wqd]) in est.piece_half_widths.iter().copied().enumerate() {
                assert!(wq <= est.q_a_half_width_rad && wqd <= est.q_a_dot_half_width_rad_s);
                let (a, b) = (piece_end(h, i), piece_end(h, i + 1));
                for tau in [a, 0.5 * (a + b), b] {
                    let t = t_ref + tau;
                    let (q, qd) = (jb * t * t * t / 6.0, jb * t * t / 2.0);
                    assert!((est.q_a_at(tau) - q).abs() <= wq, "piece {i} tau {tau}");
                    assert!(
                        (est.q_a_dot_at(tau) - qd).abs() <= wqd,
                        "piece {i} tau {tau}"
                    );
                }
            }
            // The rate half-width grows toward the end of the span (extrapolation).
            let first = est.piece_half_widths[0][1];
            let last = est.piece_half_widths[TIME_PIECES - 1][1];
            assert!(first < last, "{first} {last}");
        }
    }

    #[test]
    fn the_longer_pitch_window_narrows_the_q_axis_only() {
        // Default model, a still aircraft, 150 ms of samples: the two-window box has the same
        // q̇_A axis as the one-window box and a narrower q_A axis (more attitude samples; the
        // noise term falls faster than the jerk term grows at 100 ms).
        let m = model();
        let e = still(30);
        let (r, h) = (145_000.0 + 2_500.0, 0.0025);
        let one = e.estimate(&m, m.box_sigmas(), u64::MAX, r, h).unwrap();
        let two = e.estimate_axes(&m, m.box_sigmas(), u64::MAX, r, h).unwrap();
        assert_eq!(one.q_a_dot_half_width_rad_s, two.q_a_dot_half_width_rad_s);
        assert_eq!(one.state, two.state);
        assert!(two.q_a_half_width_rad < 0.9 * one.q_a_half_width_rad);
        assert!(two.sigma[0] < one.sigma[0]);
    }

    #[test]
    fn too_few_samples_and_mismatch_are_refused() {
        let m = model();
        let e = still(3);
        assert_eq!(
            e.estimate(&m, 5.0, u64::MAX, 10_000.0, 0.0),
            Err(EstimateError::TooFewSamples)
        );
        let mut e = PitchEstimator::new();
        for k in 0..12u64 {
            // 10σ alternating pitch errors
            let s = if k % 2 == 0 { 1.0 } else { -1.0 };
            e.push(k * 5_000, 1.6 + s * 10.0 * m.pitch_noise_rad, 0.0);
        }
        assert_eq!(
            e.estimate(&m, 5.0, u64::MAX, 55_000.0, 0.0),
            Err(EstimateError::ModelMismatch)
        );
    }
}
