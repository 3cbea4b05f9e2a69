//! The declared sensor model file (`hil/sensors/default.toml`, `--sensors FILE`): the noise,
//! bias bounds and rates of the attitude, gyro, range and velocity, the approach's pitch
//! bounds and the confidence level — read once, used by both sides of the loop. The simulated
//! aircraft draws its sensor errors from it ([`SensorFile::faults`], [`SensorFile::flight_biases`])
//! and the supervisor's firmware configuration takes its [`SensorModel`] from it
//! ([`SensorFile::model`]).
//!
//! It never decides anything and never guesses: an unknown key, a missing key or a value out
//! of range is an error naming it.

use std::path::Path;

use perch_firmware::SensorModel;
use rand::{RngExt, SeedableRng};

use crate::error::Exit;
use crate::seed::{flight_seed, stream};
use crate::telemetry::{DEG_PER_RAD, Faults, TelemetryConfig};

/// A sensor model file that cannot be read or is not a sensor model (always bad input).
#[derive(Debug, thiserror::Error)]
pub enum SensorError {
    /// Unreadable, or not a valid sensor model (the message names the file and the key).
    #[error("{0}")]
    Input(String),
}

impl Exit for SensorError {
    fn is_input(&self) -> bool {
        true
    }
}

/// The built-in default file.
pub const DEFAULT_TOML: &str = include_str!("../sensors/default.toml");

/// Link faults of a campaign unless `--noise` says otherwise (probabilities per frame).
pub const DEFAULT_DROP: f64 = 0.002;
/// See [`DEFAULT_DROP`].
pub const DEFAULT_CORRUPT: f64 = 0.002;

/// `[attitude]`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Attitude {
    /// ATTITUDE_QUATERNION rate (Hz).
    pub rate_hz: u32,
    /// Pitch noise, 1σ (deg).
    pub pitch_noise_deg: f64,
    /// Pitch bias bound (deg).
    pub pitch_bias_bound_deg: f64,
}

/// `[gyro]`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gyro {
    /// Pitch-rate noise, 1σ (deg/s).
    pub pitch_rate_noise_deg_s: f64,
    /// Pitch-rate bias bound (deg/s).
    pub pitch_rate_bias_bound_deg_s: f64,
}

/// `[range]`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Range {
    /// DISTANCE_SENSOR rate (Hz); must divide the attitude rate.
    pub rate_hz: u32,
    /// Noise, 1σ (m).
    pub noise_m: f64,
    /// Bias bound, quantisation included (m).
    pub bias_bound_m: f64,
}

/// `[velocity]`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Velocity {
    /// Noise, 1σ (m/s).
    pub noise_mps: f64,
    /// Bias bound (m/s).
    pub bias_bound_mps: f64,
}

/// `[approach]`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Approach {
    /// |q̈_A| bound (rad/s²).
    pub pitch_accel_bound_rad_s2: f64,
    /// |q⃛_A| bound over the estimator window (rad/s³).
    pub pitch_jerk_bound_rad_s3: f64,
}

/// `[estimator]`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Estimator {
    /// Window of newest samples fitted (ms); the contact verdict's q̇_A axis.
    pub window_ms: f64,
    /// Window of the contact verdict's q_A axis (ms).
    pub pitch_window_ms: f64,
    /// Fewest samples for an estimate.
    pub min_samples: u8,
    /// Residual test false-alarm rate per check.
    pub residual_false_alarm: f64,
    /// Samples this close before the ON_GROUND report are not used (ms).
    pub contact_guard_ms: f64,
    /// Longest contact → report delay with one report lost (ms).
    pub contact_latency_ms: f64,
}

/// The whole file.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorFile {
    /// Probability per touchdown that the judged box misses the true state (1 − confidence).
    pub miss_probability: f64,
    /// Attitude.
    pub attitude: Attitude,
    /// Gyro.
    pub gyro: Gyro,
    /// Range.
    pub range: Range,
    /// Velocity.
    pub velocity: Velocity,
    /// Approach bounds.
    pub approach: Approach,
    /// Estimator settings.
    pub estimator: Estimator,
}

fn ms_to_us(ms: f64) -> u64 {
    (ms * 1000.0).round().max(0.0) as u64
}

impl SensorFile {
    /// Parses and checks a file's text.
    pub fn parse(text: &str) -> Result<Self, String> {
        let f: Self = toml::from_str(text).map_err(|e| e.to_string())?;
        f.check()?;
        Ok(f)
    }

    /// The built-in default.
    pub fn builtin() -> Self {
        // The built-in file is tested to parse (`the_default_file_parses_and_matches_the_firmware`).
        Self::parse(DEFAULT_TOML).unwrap_or_else(|e| unreachable!("built-in sensor file: {e}"))
    }

    /// Reads `path`, or the built-in default when `None`.
    pub fn load(path: Option<&Path>) -> Result<Self, SensorError> {
        let Some(path) = path else {
            return Ok(Self::builtin());
        };
        let text = perch_shared::input::read_text_bounded(
            path,
            perch_shared::input::TEXT_MAX_BYTES,
            "sensor file",
        )
        .map_err(|e| SensorError::Input(e.to_string()))?;
        Self::parse(&text).map_err(|e| SensorError::Input(format!("{}: {e}", path.display())))
    }

    fn check(&self) -> Result<(), String> {
        // Durations are converted to whole microseconds with a floor at 0: a negative or
        // non-finite one would be turned into another value silently, so it is refused.
        let e = &self.estimator;
        for (name, ms) in [
            ("estimator.window_ms", e.window_ms),
            ("estimator.pitch_window_ms", e.pitch_window_ms),
            ("estimator.contact_guard_ms", e.contact_guard_ms),
            ("estimator.contact_latency_ms", e.contact_latency_ms),
        ] {
            if !(ms.is_finite() && ms >= 0.0) {
                return Err(format!(
                    "{name} = {ms}: a duration must be finite and ≥ 0 ms"
                ));
            }
        }
        if !(self.miss_probability > 0.0 && self.miss_probability < 1.0) {
            return Err(format!(
                "miss_probability {} outside (0, 1)",
                self.miss_probability
            ));
        }
        if self.attitude.rate_hz == 0
            || self.range.rate_hz == 0
            || !self.attitude.rate_hz.is_multiple_of(self.range.rate_hz)
        {
            return Err("range.rate_hz must divide attitude.rate_hz".into());
        }
        self.model()
            .validate()
            .map_err(|e| format!("{} (in the firmware's terms)", e))?;
        self.telemetry().validate()
    }

    /// The firmware's sensor model (SI).
    pub fn model(&self) -> SensorModel {
        SensorModel {
            pitch_noise_rad: self.attitude.pitch_noise_deg / DEG_PER_RAD,
            pitch_bias_bound_rad: self.attitude.pitch_bias_bound_deg / DEG_PER_RAD,
            rate_noise_rad_s: self.gyro.pitch_rate_noise_deg_s / DEG_PER_RAD,
            rate_bias_bound_rad_s: self.gyro.pitch_rate_bias_bound_deg_s / DEG_PER_RAD,
            range_noise_m: self.range.noise_m,
            range_bias_bound_m: self.range.bias_bound_m,
            velocity_noise_mps: self.velocity.noise_mps,
            velocity_bias_bound_mps: self.velocity.bias_bound_mps,
            pitch_accel_bound_rad_s2: self.approach.pitch_accel_bound_rad_s2,
            pitch_jerk_bound_rad_s3: self.approach.pitch_jerk_bound_rad_s3,
            miss_probability: self.miss_probability,
            residual_false_alarm: self.estimator.residual_false_alarm,
            estimator_window_us: ms_to_us(self.estimator.window_ms),
            pitch_window_us: ms_to_us(self.estimator.pitch_window_ms),
            min_samples: self.estimator.min_samples,
            contact_guard_us: ms_to_us(self.estimator.contact_guard_ms),
            contact_latency_us: ms_to_us(self.estimator.contact_latency_ms),
        }
    }

    /// The telemetry rates (the rest of [`TelemetryConfig`] at its defaults).
    pub fn telemetry(&self) -> TelemetryConfig {
        TelemetryConfig {
            attitude_hz: self.attitude.rate_hz,
            position_divider: (self.attitude.rate_hz / self.range.rate_hz.max(1)).max(1),
            ..TelemetryConfig::default()
        }
    }

    /// The aircraft's sensor noise (1σ as declared, no bias) and the default link faults.
    pub fn faults(&self) -> Faults {
        Faults {
            pitch_noise_deg: self.attitude.pitch_noise_deg,
            rate_noise_deg_s: self.gyro.pitch_rate_noise_deg_s,
            range_noise_m: self.range.noise_m,
            velocity_noise_mps: self.velocity.noise_mps,
            drop_probability: DEFAULT_DROP,
            corrupt_probability: DEFAULT_CORRUPT,
            ..Faults::default()
        }
    }

    /// `faults` with this flight's biases: each drawn uniformly within ± its bound, from its
    /// own seeded stream (the noise streams are unchanged).
    pub fn flight_biases(&self, faults: Faults, seed: u64, flight_id: u32) -> Faults {
        let mut rng =
            rand_chacha::ChaCha8Rng::seed_from_u64(flight_seed(seed, flight_id, stream::BIASES));
        let mut draw = |bound: f64| {
            if bound > 0.0 {
                rng.random_range(-bound..=bound)
            } else {
                0.0
            }
        };
        Faults {
            pitch_bias_deg: draw(self.attitude.pitch_bias_bound_deg),
            rate_bias_deg_s: draw(self.gyro.pitch_rate_bias_bound_deg_s),
            // The range bias bound includes the message's quantisation: simulate half of it
            // as bias, the quantisation does the rest.
            range_bias_m: draw(0.5 * self.range.bias_bound_m),
            velocity_bias_mps: draw(self.velocity.bias_bound_mps),
            ..faults
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_file_parses_and_matches_the_firmware() {
        let f = SensorFile::builtin();
        assert_eq!(f.model(), perch_firmware::SensorModel::default());
        assert_eq!(f.telemetry(), TelemetryConfig::default());
        let k = f.model().box_sigmas();
        assert!((k - 5.45).abs() < 0.01, "k {k}");
    }

    #[test]
    fn bad_files_are_refused_naming_the_problem() {
        let bad_key = DEFAULT_TOML.replace("rate_hz = 200", "rate_hz = 200\nwind = 3");
        assert!(SensorFile::parse(&bad_key).unwrap_err().contains("wind"));
        let bad_sigma = DEFAULT_TOML.replace("pitch_noise_deg = 0.1", "pitch_noise_deg = -0.1");
        assert!(
            SensorFile::parse(&bad_sigma)
                .unwrap_err()
                .contains("pitch_noise_rad")
        );
        let bad_conf = DEFAULT_TOML.replace("miss_probability = 1e-7", "miss_probability = 0");
        assert!(SensorFile::parse(&bad_conf).is_err());
        // Issue 26, finding 15: a negative duration was floored to 0 and accepted.
        let guard = DEFAULT_TOML
            .lines()
            .find(|l| l.trim_start().starts_with("contact_guard_ms"))
            .unwrap();
        let bad_guard = DEFAULT_TOML.replace(guard, "contact_guard_ms = -1");
        let e = SensorFile::parse(&bad_guard).unwrap_err();
        assert!(e.contains("contact_guard_ms = -1"), "{e}");
    }

    #[test]
    fn flight_biases_stay_within_their_bounds_and_are_seeded() {
        let f = SensorFile::builtin();
        for id in 0..200 {
            let b = f.flight_biases(f.faults(), 9, id);
            assert!(b.pitch_bias_deg.abs() <= f.attitude.pitch_bias_bound_deg);
            assert!(b.rate_bias_deg_s.abs() <= f.gyro.pitch_rate_bias_bound_deg_s);
            assert_eq!(b, f.flight_biases(f.faults(), 9, id));
            assert_eq!(b.pitch_noise_deg, f.attitude.pitch_noise_deg);
        }
    }
}
