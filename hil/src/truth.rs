//! Who judges a touchdown: the touchdown state in the paper's units and the true outcome from
//! it. The truth is never taken from the supervisor: in production it is the shared simulator
//! of the post-touchdown dynamics (`perch_shared::sim`); tests give their own.

use perch_shared::model::{self, Airframe, Equilibrium};
use perch_shared::sim::{self, Fate, Outcome, SimSettings};

use crate::telemetry::DEG_PER_RAD;

/// A touchdown state in the paper's units.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TouchdownState {
    /// Pitch q_A (deg).
    pub q_a_deg: f64,
    /// Pitch rate q̇_A (deg/s).
    pub q_a_dot_deg_s: f64,
}

impl TouchdownState {
    /// In SI: (rad, rad/s).
    pub fn si(&self) -> [f64; 2] {
        [self.q_a_deg / DEG_PER_RAD, self.q_a_dot_deg_s / DEG_PER_RAD]
    }
}

/// What really happened after a touchdown.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrueOutcome {
    /// Converged to the perch without violating a constraint.
    pub perched: bool,
    /// Success, the failed constraint or undecided (counted as not perched); written as its
    /// label (`success`, `nose`, `tail`, `adhesion`, `sliding`, `max_force`, `undecided`).
    pub label: Fate,
    /// When it settled or failed (s after contact).
    pub time_s: f64,
}

/// The referee: touchdown state → outcome, plus the trajectory for post-contact telemetry.
pub trait TouchdownTruth {
    /// Outcome from `x0` = (q_A rad, q̇_A rad/s), with the trajectory samples `(t, x)` handed to
    /// `observer` as they are computed.
    fn simulate(&self, x0: [f64; 2], observer: &mut dyn FnMut(f64, [f64; 2])) -> TrueOutcome;
}

/// The true post-touchdown model of `perch_shared::sim`.
#[derive(Debug, Clone)]
pub struct SharedSimTruth {
    airframe: Airframe,
    equilibrium: Equilibrium,
    settings: SimSettings,
}

impl SharedSimTruth {
    /// The truth for an airframe, with the simulator's default settings.
    pub fn new(airframe: Airframe) -> Result<Self, String> {
        let equilibrium =
            model::equilibrium(&airframe).map_err(|e| format!("no perched equilibrium: {e:?}"))?;
        Ok(Self {
            airframe,
            equilibrium,
            settings: SimSettings::default(),
        })
    }

    /// The perched equilibrium.
    pub fn equilibrium(&self) -> &Equilibrium {
        &self.equilibrium
    }

    /// The airframe.
    pub fn airframe(&self) -> &Airframe {
        &self.airframe
    }
}

/// Touchdown pitch at or below which the nose is at or past the wall plane (rad): a nose
/// strike whatever the rate, as `perch truth` labels it (its grid starts at 90°). The
/// simulator's nose constraint alone only fires while the nose still moves into the wall
/// (q̇_A ≤ 0), which left 88–90° at positive rates labelled safe.
pub const NOSE_STRIKE_Q_A_RAD: f64 = core::f64::consts::FRAC_PI_2;

impl TouchdownTruth for SharedSimTruth {
    fn simulate(&self, x0: [f64; 2], observer: &mut dyn FnMut(f64, [f64; 2])) -> TrueOutcome {
        if x0[0] <= NOSE_STRIKE_Q_A_RAD {
            observer(0.0, x0);
            return TrueOutcome {
                perched: false,
                label: Fate::Failed(model::Constraint::Nose),
                time_s: 0.0,
            };
        }
        let outcome = sim::simulate(
            &self.airframe,
            &self.equilibrium,
            x0,
            &self.settings,
            |t, x| observer(t, *x),
        );
        let time_s = match outcome {
            Outcome::Perched { time_s }
            | Outcome::Failed { time_s, .. }
            | Outcome::Undecided { time_s } => time_s,
        };
        TrueOutcome {
            perched: outcome.is_perched(),
            label: outcome.fate(),
            time_s,
        }
    }
}

#[cfg(test)]
mod nose_tests {
    use super::*;

    #[test]
    fn the_nose_at_or_past_the_wall_plane_is_a_nose_strike_at_any_rate() {
        let t = SharedSimTruth::new(Airframe::nominal()).unwrap();
        for (q_deg, qd_deg_s) in [(89.0, 20.0), (90.0, 25.0), (88.5, 5.0), (90.0, -10.0)] {
            let o = t.simulate(
                [q_deg / DEG_PER_RAD, qd_deg_s / DEG_PER_RAD],
                &mut |_, _| {},
            );
            assert!(!o.perched, "{q_deg} {qd_deg_s}");
            assert_eq!(o.label, Fate::Failed(model::Constraint::Nose));
        }
        let o = t.simulate([97.0 / DEG_PER_RAD, 0.0], &mut |_, _| {});
        assert!(o.perched);
    }
}
