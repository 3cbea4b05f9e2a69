//! The approach settings of the simulated aircraft: range, speed, manoeuvre, gusts and the
//! go-around, with their checks. A schema as well as a setting: `campaign.json` carries them
//! (`crate::report`) and the aircraft flies them (`crate::aircraft::plan`).
//!
//! A leaf: it imports nothing from this crate, and never plans or flies anything.

/// Approach and disturbance parameters. Defaults are documented per field.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ApproachConfig {
    /// Range at the start of the final approach (m). Default 6.
    pub start_range_m: f64,
    /// Nominal closing speed (m/s). Default 3 (the paper's touchdown speeds are below 3 m/s).
    pub closing_speed_mps: f64,
    /// Duration of the pitch-up manoeuvre (s). Default 0.5.
    pub manoeuvre_s: f64,
    /// Closing-speed gust, 1σ (m/s). Default 0.05.
    pub gust_speed_mps: f64,
    /// Pitch disturbance, 1σ (deg). Default 0.3.
    pub gust_pitch_deg: f64,
    /// Telemetry after contact (s), cut short by a failure. Default 0.4.
    pub post_contact_s: f64,
    /// Constant-rate glide between the end of the manoeuvre and the planned contact (s):
    /// the pitch rate is already the commanded touchdown rate and the pitch acceleration is
    /// zero (plus the gust), so a pre-contact prediction has something to extrapolate.
    /// Default 0.2.
    pub glide_s: f64,
    /// Telemetry while climbing away after a go-around (s). Default 0.3.
    pub go_around_s: f64,
    /// Time constant of the go-around's deceleration (s); the range when the go-around is
    /// commanded must exceed speed × this or the aircraft hits the wall anyway. Default 0.01.
    pub go_around_tau_s: f64,
}

impl Default for ApproachConfig {
    fn default() -> Self {
        Self {
            start_range_m: 6.0,
            closing_speed_mps: 3.0,
            manoeuvre_s: 0.5,
            gust_speed_mps: 0.05,
            gust_pitch_deg: 0.3,
            post_contact_s: 0.4,
            glide_s: 0.2,
            go_around_s: 0.3,
            go_around_tau_s: 0.01,
        }
    }
}

impl ApproachConfig {
    /// Checks the values.
    pub fn validate(&self) -> Result<(), String> {
        let positive = [
            ("start range", self.start_range_m),
            ("closing speed", self.closing_speed_mps),
            ("manoeuvre duration", self.manoeuvre_s),
            ("post-contact duration", self.post_contact_s),
            ("go-around duration", self.go_around_s),
            ("glide duration", self.glide_s),
            ("go-around time constant", self.go_around_tau_s),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} must be positive, got {v}"));
            }
        }
        for (name, v) in [
            ("speed gust", self.gust_speed_mps),
            ("pitch gust", self.gust_pitch_deg),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{name} must be non-negative, got {v}"));
            }
        }
        if self.gust_speed_mps > 0.2 * self.closing_speed_mps {
            return Err("speed gust above 20 % of the closing speed".into());
        }
        let planned = self.start_range_m / self.closing_speed_mps;
        if self.manoeuvre_s + self.glide_s >= planned {
            return Err(format!(
                "approach too short: {planned:.2} s to the wall, manoeuvre {} s",
                self.manoeuvre_s
            ));
        }
        Ok(())
    }

    /// Planned time from the start of the approach to contact (s).
    pub fn planned_contact_s(&self) -> f64 {
        self.start_range_m / self.closing_speed_mps
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn approach_config_is_validated() {
        assert!(ApproachConfig::default().validate().is_ok());
        let bad = ApproachConfig {
            manoeuvre_s: 1.9,
            ..ApproachConfig::default()
        };
        assert!(bad.validate().is_err());
        let bad = ApproachConfig {
            closing_speed_mps: -1.0,
            ..ApproachConfig::default()
        };
        assert!(bad.validate().is_err());
    }
}
