//! The first step of [`Supervisor::step`]: what one input says, written into the state (time
//! and its faults, the attitude sample and the estimator's window, the landed state and its
//! episodes, range, closing speed, heartbeat). Nothing here decides: whether a decision is due
//! is the rules' (`rules.rs`), from what this step [`Observed`].

use super::{AttitudeSample, Phase, Supervisor};
use crate::attitude::touchdown_state;
use crate::input::{Input, LandedState};

/// What an input changed that the rules act on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Observed {
    /// Nothing a decision waits for (range, velocity, heartbeat, a tick, a landed state that
    /// is not contact).
    Nothing,
    /// A new attitude sample (trusted or not): an early check may be due.
    NewAttitude,
    /// The first ON_GROUND after the aircraft was seen airborne: the contact verdict is due.
    Contact,
}

impl Supervisor {
    /// Time at `now_us`: going backwards is a timing fault, latched until the supervisor is
    /// rebuilt; the latest time never decreases.
    #[inline(always)]
    pub(super) fn observe_time(&mut self, now_us: u64) {
        if let Some(last) = self.rt.last_now_us
            && now_us < last
        {
            self.rt.timing_fault = true;
        }
        self.rt.last_now_us = Some(self.rt.last_now_us.map_or(now_us, |l| l.max(now_us)));
    }

    /// One input at `now_us` into the state.
    #[inline(always)]
    pub(super) fn observe(&mut self, input: Input, now_us: u64) -> Observed {
        match input {
            Input::Attitude {
                quaternion,
                body_rates_rad_s,
            } => {
                self.observe_attitude(quaternion, body_rates_rad_s, now_us);
                return Observed::NewAttitude;
            }
            Input::Landed(s) => {
                if self.observe_landed(s, now_us) {
                    return Observed::Contact;
                }
            }
            Input::Range {
                current_cm,
                min_cm,
                max_cm,
            } => {
                let valid =
                    current_cm > 0 && current_cm >= min_cm && (max_cm == 0 || current_cm <= max_cm);
                self.rt.range = valid.then_some((now_us, f64::from(current_cm) / 100.0));
            }
            Input::Velocity {
                north_mps,
                east_mps,
                down_mps,
            } => {
                let (n, e) = (f64::from(north_mps), f64::from(east_mps));
                let valid = n.is_finite() && e.is_finite() && down_mps.is_finite();
                let heading = self.config.wall_heading_rad;
                self.rt.closing_speed =
                    valid.then(|| (now_us, n * libm::cos(heading) + e * libm::sin(heading)));
            }
            Input::Heartbeat => self.rt.heartbeat_us = Some(now_us),
            Input::Tick => {}
        }
        Observed::Nothing
    }

    /// An attitude sample: its touchdown state (trusted or refused and counted), into the
    /// estimator's window when trusted; the first one ends [`Phase::NoData`].
    #[inline(always)]
    fn observe_attitude(&mut self, quaternion: [f32; 4], body_rates_rad_s: [f32; 3], now_us: u64) {
        let q = quaternion.map(f64::from);
        let w = body_rates_rad_s.map(f64::from);
        let state = touchdown_state(q, w, self.config.wall_heading_rad, &self.config.limits());
        match state {
            Ok(s) => self.rt.estimator.push(now_us, s.q_a_rad, s.q_a_dot_rad_s),
            Err(_) => {
                self.rt.counters.attitude_rejected =
                    self.rt.counters.attitude_rejected.saturating_add(1)
            }
        }
        self.rt.attitude = Some(AttitudeSample {
            time_us: now_us,
            state,
        });
        if self.rt.phase == Phase::NoData {
            self.rt.phase = Phase::Approach;
        }
    }

    /// A landed state: a new LANDING starts an episode with its own early decision, airborne
    /// again after contact starts a new approach; true on contact (the first ON_GROUND after
    /// the aircraft was seen airborne).
    #[inline(always)]
    fn observe_landed(&mut self, s: LandedState, now_us: u64) -> bool {
        let previous = self.rt.landed;
        self.rt.landed = Some(s);
        if s == LandedState::Landing && previous != Some(LandedState::Landing) {
            // A new final approach (also after a go-around): its own early decision.
            self.rt.landing_since_us = Some(now_us);
            self.rt.early_issued = false;
        }
        if s != LandedState::Landing {
            self.rt.landing_since_us = None;
        }
        if s.airborne() {
            if self.rt.phase == Phase::Contact {
                // Airborne again: a new approach, new verdict at the next contact.
                self.rt.phase = if self.rt.attitude.is_some() {
                    Phase::Approach
                } else {
                    Phase::NoData
                };
                self.rt.latched = None;
                self.rt.early_issued = false;
            }
            self.rt.airborne_seen = true;
            false
        } else {
            s == LandedState::OnGround && self.rt.airborne_seen && self.rt.phase != Phase::Contact
        }
    }
}
