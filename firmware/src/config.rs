//! The supervisor's configuration: every threshold it judges with, the declared sensor model
//! every uncertainty is derived from ([`SensorModel`]), their defaults, and the check that
//! refuses a configuration out of range.
//!
//! Plain data in SI units. It never reads telemetry, never decides, never panics; a refused
//! configuration is reported as a [`ConfigError`] naming the field, and the supervisor then
//! stays NO-GO. There are no hand-set uncertainty margins here: the boxes the supervisor
//! judges come from the estimator ([`crate::estimator`]) and this sensor model. Hosts build
//! the model from the sensor file (`hil/sensors/default.toml`, documented in `docs/sitl.md`).

use core::fmt;

use perch_shared::funnel::signature::Trust;

use crate::attitude::AttitudeLimits;

/// Supervisor configuration (SI units; every field documented with its default).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SupervisorConfig {
    /// NED heading of the wall's inward normal (the direction flown into the wall), rad.
    /// Default 0 (north).
    pub wall_heading_rad: f64,
    /// Attitude older than this is stale, µs. Default 30 000 (3 samples at 100 Hz).
    pub attitude_stale_us: u64,
    /// HEARTBEAT older than this is stale, µs. Default 3 500 000 (HEARTBEAT is 1 Hz).
    pub heartbeat_stale_us: u64,
    /// Range and velocity older than this are not used for prediction, µs. Default 200 000.
    pub prediction_stale_us: u64,
    /// Predict only when the whole time-to-contact interval is at most this, s. Default 0.15;
    /// 0 disables prediction.
    pub prediction_horizon_s: f64,
    /// The declared sensor and approach model (noise, bias bounds, dynamics bounds,
    /// confidence) every uncertainty is derived from.
    pub sensors: SensorModel,
    /// Below this closing speed no prediction is made, m/s. Default 0.5.
    pub min_closing_speed_mps: f64,
    /// Largest angle of the nose out of the wall-normal vertical plane, rad. Default 30°.
    pub max_out_of_plane_rad: f64,
    /// Allowed deviation of the quaternion norm from 1. Default 0.01.
    pub quaternion_norm_tolerance: f64,
    /// Largest plausible body rate, rad/s. Default 35 (2000°/s gyro range).
    pub max_body_rate_rad_s: f64,
    /// Accept telemetry only from this MAVLink system id (None: any). Default None. Set it in
    /// flight: with None, a ground station's HEARTBEAT also counts as fresh, and two vehicles'
    /// attitudes would mix.
    pub source_system: Option<u8>,
    /// Which funnel artifacts the supervisor accepts: signed by one of these public keys
    /// (built in, or given at boot), or, only with `allow_unsigned` (development), unsigned.
    /// Default: no key and nothing unsigned, so every artifact is refused
    /// (`Reason::UntrustedFunnel`) until a key is configured.
    pub artifact_trust: Trust,
}

const DEG: f64 = core::f64::consts::PI / 180.0;

/// Capacity of the estimator's sample ring (its window uses at most this many of the newest
/// samples; `min_samples` may not exceed it).
pub const MAX_SAMPLES: usize = 32;

impl Default for SupervisorConfig {
    fn default() -> Self {
        Self {
            wall_heading_rad: 0.0,
            attitude_stale_us: 30_000,
            heartbeat_stale_us: 3_500_000,
            prediction_stale_us: 200_000,
            prediction_horizon_s: 0.15,
            sensors: SensorModel::default(),
            min_closing_speed_mps: 0.5,
            max_out_of_plane_rad: 30.0 * DEG,
            quaternion_norm_tolerance: 0.01,
            max_body_rate_rad_s: 35.0,
            source_system: None,
            artifact_trust: Trust::none(),
        }
    }
}

/// A configuration field that is out of range.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConfigError {
    /// The field name.
    pub field: &'static str,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "supervisor configuration field {} is out of range",
            self.field
        )
    }
}

fn nonneg(v: f64) -> bool {
    v.is_finite() && v >= 0.0
}

impl SupervisorConfig {
    /// Check every field (finite, non-negative where a bound, sensible ranges).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let checks: [(&'static str, bool); 9] = [
            ("wall_heading_rad", self.wall_heading_rad.is_finite()),
            ("attitude_stale_us", self.attitude_stale_us > 0),
            ("heartbeat_stale_us", self.heartbeat_stale_us > 0),
            ("prediction_stale_us", self.prediction_stale_us > 0),
            ("prediction_horizon_s", nonneg(self.prediction_horizon_s)),
            (
                "min_closing_speed_mps",
                self.min_closing_speed_mps.is_finite() && self.min_closing_speed_mps > 0.0,
            ),
            (
                "max_out_of_plane_rad",
                self.max_out_of_plane_rad.is_finite()
                    && self.max_out_of_plane_rad >= 0.0
                    && self.max_out_of_plane_rad < 90.0 * DEG,
            ),
            (
                "quaternion_norm_tolerance",
                self.quaternion_norm_tolerance.is_finite()
                    && self.quaternion_norm_tolerance >= 0.0
                    && self.quaternion_norm_tolerance < 0.5,
            ),
            (
                "max_body_rate_rad_s",
                self.max_body_rate_rad_s.is_finite() && self.max_body_rate_rad_s > 0.0,
            ),
        ];
        match checks.iter().find(|(_, ok)| !ok) {
            Some((field, _)) => Err(ConfigError { field }),
            None => self.sensors.validate(),
        }
    }

    /// The attitude sample limits of this configuration.
    pub(crate) fn limits(&self) -> AttitudeLimits {
        AttitudeLimits {
            quaternion_norm_tolerance: self.quaternion_norm_tolerance,
            max_body_rate_rad_s: self.max_body_rate_rad_s,
            max_out_of_plane_rad: self.max_out_of_plane_rad,
        }
    }
}

/// The declared sensor and approach model (SI, 1σ noise and bias *bounds*), as the sensor
/// file states it. Every uncertainty the supervisor uses is derived from it:
///
/// - the box half-width of an estimated quantity g is `k·σ_g + bias_g + jerk_g`: `σ_g` from
///   the estimator's covariance (noise only), `bias_g` the declared bias bounds pushed through
///   the estimator's weights (linearly, worst sign), `jerk_g` the jerk bound pushed through the
///   same weights (the approach model's error, worst case);
/// - `k` ([`SensorModel::box_sigmas`]) makes the box miss the true state with probability at
///   most `miss_probability` per touchdown: two axes, Bonferroni, so each axis's two-sided
///   Gaussian tail is `miss_probability / 2`;
/// - range and closing speed enter the time to contact as `k·σ + bias`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorModel {
    /// Pitch (attitude) noise, 1σ, rad. Default 0.1°.
    pub pitch_noise_rad: f64,
    /// Bound on the pitch bias, rad. Default 0.02°.
    pub pitch_bias_bound_rad: f64,
    /// Pitch-rate (gyro) noise, 1σ, rad/s. Default 0.5°/s.
    pub rate_noise_rad_s: f64,
    /// Bound on the pitch-rate bias, rad/s. Default 0.05°/s.
    pub rate_bias_bound_rad_s: f64,
    /// Forward range noise, 1σ, m. Default 0.01.
    pub range_noise_m: f64,
    /// Bound on the range bias, including the 1 cm quantisation of DISTANCE_SENSOR, m.
    /// Default 0.006.
    pub range_bias_bound_m: f64,
    /// Closing-speed noise, 1σ, m/s. Default 0.05.
    pub velocity_noise_mps: f64,
    /// Bound on the closing-speed bias, m/s. Default 0.01.
    pub velocity_bias_bound_mps: f64,
    /// Bound on |q̈_A| during the approach's final glide, rad/s². An estimate beyond it (by more
    /// than its own uncertainty) is a model mismatch. Default 3 (the SITL gust: at most 1.8
    /// measured over 10⁴ approaches).
    pub pitch_accel_bound_rad_s2: f64,
    /// Bound on the pitch jerk |d³q_A/dt³| over the estimator window before contact, rad/s³.
    /// Default 40 (the SITL gust's worst case is 38.2: three sinusoids of at most 6.41 mrad at
    /// up to 2 Hz; at most 22.7 measured over 10⁴ approaches, in the last 60 ms before contact).
    pub pitch_jerk_bound_rad_s3: f64,
    /// Probability per touchdown that the judged box misses the true state (1 − confidence).
    /// Default 1e-7.
    pub miss_probability: f64,
    /// Probability per check that the residual test refuses data that do follow the model
    /// (its false-alarm rate). Default 1e-6.
    pub residual_false_alarm: f64,
    /// Attitude samples the estimator fits, the newest ones within this span, µs. Default
    /// 50 000.
    pub estimator_window_us: u64,
    /// The contact verdict's q_A axis comes from a fit over the newest samples within this
    /// span, µs (longer: more attitude samples average the pitch noise, and the jerk term of
    /// q_A stays small; the q̇_A axis keeps `estimator_window_us`). Default 100 000.
    pub pitch_window_us: u64,
    /// Fewest trusted attitude samples in the window for an estimate. Default 6.
    pub min_samples: u8,
    /// Attitude samples received less than this before the ON_GROUND report may have been
    /// measured after contact (the same telemetry tick) and are not used for the contact
    /// verdict, µs. Default 1 000.
    pub contact_guard_us: u64,
    /// Longest time from the instant of contact to the ON_GROUND report when one report frame
    /// is lost (the report is repeated on the next telemetry ticks), µs: a frame lost within
    /// this before the report may have been the first report, and attitude samples received
    /// after it are not used. Default 11 000 (two 200 Hz attitude periods and the frames of a
    /// tick).
    pub contact_latency_us: u64,
}

impl Default for SensorModel {
    fn default() -> Self {
        Self {
            pitch_noise_rad: 0.1 * DEG,
            pitch_bias_bound_rad: 0.02 * DEG,
            rate_noise_rad_s: 0.5 * DEG,
            rate_bias_bound_rad_s: 0.05 * DEG,
            range_noise_m: 0.01,
            range_bias_bound_m: 0.006,
            velocity_noise_mps: 0.05,
            velocity_bias_bound_mps: 0.01,
            pitch_accel_bound_rad_s2: 3.0,
            pitch_jerk_bound_rad_s3: 40.0,
            miss_probability: 1e-7,
            residual_false_alarm: 1e-6,
            estimator_window_us: 50_000,
            pitch_window_us: 100_000,
            min_samples: 6,
            contact_guard_us: 1_000,
            contact_latency_us: 11_000,
        }
    }
}

fn probability(p: f64) -> bool {
    p.is_finite() && p > 0.0 && p < 1.0
}

fn positive(v: f64) -> bool {
    v.is_finite() && v > 0.0
}

/// z with P(|N(0,1)| > z) = `p` (bisection on erfc; 0 < p < 1), to within 1e-12.
pub fn two_sided_normal_quantile(p: f64) -> f64 {
    // P(|N| > z) = erfc(z / √2), decreasing in z.
    let (mut lo, mut hi) = (0.0f64, 40.0f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if libm::erfc(mid * core::f64::consts::FRAC_1_SQRT_2) > p {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-12 {
            break;
        }
    }
    hi
}

impl SensorModel {
    /// Check every field (σ > 0, bounds ≥ 0, probabilities in (0, 1), spans positive).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let checks: [(&'static str, bool); 17] = [
            ("sensors.pitch_noise_rad", positive(self.pitch_noise_rad)),
            (
                "sensors.pitch_bias_bound_rad",
                nonneg(self.pitch_bias_bound_rad),
            ),
            ("sensors.rate_noise_rad_s", positive(self.rate_noise_rad_s)),
            (
                "sensors.rate_bias_bound_rad_s",
                nonneg(self.rate_bias_bound_rad_s),
            ),
            ("sensors.range_noise_m", nonneg(self.range_noise_m)),
            (
                "sensors.range_bias_bound_m",
                nonneg(self.range_bias_bound_m),
            ),
            (
                "sensors.velocity_noise_mps",
                nonneg(self.velocity_noise_mps),
            ),
            (
                "sensors.velocity_bias_bound_mps",
                nonneg(self.velocity_bias_bound_mps),
            ),
            (
                "sensors.pitch_accel_bound_rad_s2",
                nonneg(self.pitch_accel_bound_rad_s2),
            ),
            (
                "sensors.pitch_jerk_bound_rad_s3",
                nonneg(self.pitch_jerk_bound_rad_s3),
            ),
            (
                "sensors.miss_probability",
                probability(self.miss_probability),
            ),
            (
                "sensors.residual_false_alarm",
                probability(self.residual_false_alarm),
            ),
            (
                "sensors.estimator_window_us",
                self.estimator_window_us > 0 && self.estimator_window_us <= 1_000_000,
            ),
            (
                "sensors.pitch_window_us",
                self.pitch_window_us > 0 && self.pitch_window_us <= 1_000_000,
            ),
            (
                "sensors.min_samples",
                self.min_samples >= 3 && usize::from(self.min_samples) <= MAX_SAMPLES,
            ),
            ("sensors.contact_guard_us", self.contact_guard_us < 100_000),
            (
                "sensors.contact_latency_us",
                self.contact_latency_us > 0 && self.contact_latency_us <= 100_000,
            ),
        ];
        match checks.iter().find(|(_, ok)| !ok) {
            Some((field, _)) => Err(ConfigError { field }),
            None => Ok(()),
        }
    }

    /// k of the box half-widths: each of the two axes misses with probability
    /// `miss_probability / 2` (Bonferroni), two-sided: P(|N(0,1)| > k) = miss_probability / 2.
    /// 5.45 for the default 1e-7.
    pub fn box_sigmas(&self) -> f64 {
        two_sided_normal_quantile(0.5 * self.miss_probability)
    }

    /// The one-sided standard normal quantile of the residual test's false-alarm rate.
    pub fn residual_z(&self) -> f64 {
        // one-sided: P(N > z) = p  <=>  P(|N| > z) = 2p
        two_sided_normal_quantile(2.0 * self.residual_false_alarm)
    }

    /// Half-width of the forward range (m): k·σ + bias bound.
    pub fn range_half_width_m(&self, k: f64) -> f64 {
        k * self.range_noise_m + self.range_bias_bound_m
    }

    /// Half-width of the closing speed (m/s): k·σ + bias bound.
    pub fn closing_speed_half_width_mps(&self, k: f64) -> f64 {
        k * self.velocity_noise_mps + self.velocity_bias_bound_mps
    }
}
