//! The rules of [`Supervisor::step`]'s second step: which decision is due, and what it is.
//! The contact verdict (latched until airborne again) on contact; else, while LANDING, the
//! early check at most once per episode. Each starts from the same preconditions (funnel,
//! configuration, timing, heartbeat, a trusted fresh attitude) and judges the estimated
//! touchdown box with subdivision ([`crate::membership`]); GO only when every piece of the
//! contact box is proven inside.

use perch_shared::funnel::{Funnel, MAX_BARRIERS};
use perch_shared::interval::Interval;

use super::observe::Observed;
use super::{AttitudeSample, CONTACT_BUDGET, EARLY_BUDGET, Phase, Supervisor};
use crate::attitude::{AttitudeError, TouchdownState};
use crate::decision::{Decision, DecisionKind, Reason, StateBox, Verdict};
use crate::estimator::{EstimateError, PitchEstimate};
use crate::input::LandedState;
use crate::membership::{Judgement, Question, judge_span};
use crate::prediction::{age_us, time_to_contact};

impl Supervisor {
    /// The decision due after `observed` at `now_us`, counted: on contact the contact verdict,
    /// latched; else, while LANDING and before contact, the early check once per episode.
    #[inline(always)]
    pub(super) fn decide(&mut self, observed: Observed, now_us: u64) -> Option<Decision> {
        let decision = if observed == Observed::Contact {
            let d = self.contact_verdict(now_us);
            self.rt.phase = Phase::Contact;
            self.rt.latched = Some(d);
            Some(d)
        } else if self.rt.phase != Phase::Contact
            && self.rt.landed == Some(LandedState::Landing)
            && !self.rt.early_issued
        {
            let d = self.early_check(now_us, observed == Observed::NewAttitude);
            if d.is_some() {
                self.rt.early_issued = true;
            }
            d
        } else {
            None
        };
        if decision.is_some() {
            self.rt.counters.decisions = self.rt.counters.decisions.saturating_add(1);
        }
        decision
    }

    /// The reason a precondition fails (funnel, config, timing, heartbeat, attitude), or the
    /// trusted sample. `grace_from` is when waiting started (start of LANDING), if any.
    fn preconditions(
        &self,
        now_us: u64,
        grace_from: Option<u64>,
    ) -> Result<(&Funnel, AttitudeSample, TouchdownState), Reason> {
        if self.config_error.is_some() {
            return Err(Reason::InvalidConfig);
        }
        let funnel = match self.funnel.get() {
            Ok(funnel) => funnel,
            Err(e) if e.is_untrusted() => return Err(Reason::UntrustedFunnel),
            Err(_) => return Err(Reason::NoValidFunnel),
        };
        if self.rt.timing_fault {
            return Err(Reason::InvalidTiming);
        }
        let stale = |t: Option<u64>, bound: u64| {
            let since = match (t, grace_from) {
                (Some(a), Some(g)) => a.max(g),
                (Some(a), None) => a,
                (None, Some(g)) => g,
                (None, None) => return true,
            };
            age_us(since, now_us) > bound
        };
        if stale(self.rt.heartbeat_us, self.config.heartbeat_stale_us) {
            return Err(Reason::StaleHeartbeat);
        }
        let attitude_time = self.rt.attitude.map(|a| a.time_us);
        if stale(attitude_time, self.config.attitude_stale_us) {
            return Err(Reason::StaleAttitude);
        }
        let Some(sample) = self.rt.attitude else {
            // Within the grace period of LANDING with no sample yet: nothing to judge, but
            // not (yet) stale; the caller treats this as "no decision".
            return Err(Reason::StaleAttitude);
        };
        match sample.state {
            Ok(s) => Ok((funnel, sample, s)),
            Err(AttitudeError::OutOfPlane) => Err(Reason::AttitudeOutOfPlane),
            Err(_) => Err(Reason::InvalidData),
        }
    }

    /// The earliest time the first ON_GROUND report can have arrived: the report at `now_us`,
    /// or just after the last frame before a sequence gap within `contact_latency_us` before
    /// it (the lost frame may have been the first report, and samples from its telemetry tick
    /// on measured after contact).
    fn earliest_report_us(&self, now_us: u64) -> u64 {
        let lookback = now_us.saturating_sub(self.config.sensors.contact_latency_us);
        self.rt
            .gaps_us
            .iter()
            .copied()
            .filter(|g| *g >= lookback && *g <= now_us && *g > 0)
            .fold(now_us, u64::min)
    }

    /// The estimate of the touchdown state: the window of samples received at least the
    /// contact guard before the earliest possible report, bounded over every contact instant
    /// from the newest of them to `now_us`. Not inlined: the two fits' estimates stay in its
    /// own frame, off the stack of the judgement that follows.
    #[inline(never)]
    fn contact_estimate(&self, now_us: u64) -> Result<PitchEstimate, Reason> {
        let m = &self.config.sensors;
        let until = self
            .earliest_report_us(now_us)
            .saturating_sub(m.contact_guard_us);
        let Some(from) = self.rt.estimator.newest(until) else {
            return Err(Reason::StaleAttitude);
        };
        if age_us(from, now_us) > self.config.attitude_stale_us {
            return Err(Reason::StaleAttitude);
        }
        let reference = 0.5 * from as f64 + 0.5 * now_us as f64;
        let span_s = (now_us - from) as f64 * 0.5e-6;
        self.rt
            .estimator
            .estimate_axes(m, self.rt.k_sigma, until, reference, span_s)
            .map_err(estimate_reason)
    }

    /// Inlined into its one caller, [`Supervisor::step`] (through `decide`), to share its
    /// frame (stack budget).
    #[inline(always)]
    fn contact_verdict(&self, now_us: u64) -> Decision {
        let kind = DecisionKind::ContactVerdict;
        let funnel = match self.preconditions(now_us, None) {
            Ok((funnel, _, _)) => funnel,
            Err(reason) => return self.bare(kind, reason, now_us),
        };
        let est = match self.contact_estimate(now_us) {
            Ok(e) => e,
            Err(reason) => return self.bare(kind, reason, now_us),
        };
        let (hull, j) = judge_span(funnel, &est, CONTACT_BUDGET, Question::Inside);
        let reason = Reason::from_membership(j.membership, kind);
        self.judged(kind, reason, now_us, funnel, hull, &j)
    }

    fn early_check(&self, now_us: u64, new_attitude: bool) -> Option<Decision> {
        let kind = DecisionKind::EarlyGoAround;
        let grace = self.rt.landing_since_us;
        let funnel = match self.preconditions(now_us, grace) {
            Ok((funnel, _, _)) => funnel,
            Err(Reason::StaleAttitude)
                if self.rt.attitude.is_none() && !self.grace_expired(now_us) =>
            {
                return None;
            }
            Err(reason) => return Some(self.bare(kind, reason, now_us)),
        };
        if !new_attitude || self.config.prediction_horizon_s <= 0.0 {
            return None;
        }
        let t = time_to_contact(
            &self.config,
            self.rt.k_sigma,
            self.rt.range?,
            self.rt.closing_speed?,
            now_us,
        )?;
        if !(t.hi() <= self.config.prediction_horizon_s) {
            return None;
        }
        // The predicted touchdown: the estimate at now + [t_lo, t_hi].
        let reference = now_us as f64 + (0.5 * t.lo() + 0.5 * t.hi()) * 1e6;
        let span_s = (0.5 * t.hi() - 0.5 * t.lo()).next_up();
        let m = &self.config.sensors;
        let est = match self
            .rt
            .estimator
            .estimate(m, self.rt.k_sigma, now_us, reference, span_s)
        {
            Ok(e) => e,
            // Not enough samples yet, or samples that do not (yet) follow the approach model:
            // no prediction, the contact verdict still gates (with its own residual test).
            // The declared jerk bound holds only over the window before contact; further out
            // the window may still hold the end of the pitch-up manoeuvre, and a go-around
            // for that would throw away touchdowns the contact verdict can judge (measured: 29
            // of 39 304 touchdowns inside the nominal funnel, 10⁵ campaign, all 75–150 ms
            // before contact).
            Err(EstimateError::TooFewSamples | EstimateError::ModelMismatch) => return None,
            Err(e) => return Some(self.bare(kind, estimate_reason(e), now_us)),
        };
        // Go around only when the predicted touchdown is certainly outside the funnel.
        let (hull, j) = judge_span(funnel, &est, EARLY_BUDGET, Question::Outside);
        if !j.certainly_outside {
            return None;
        }
        let reason = Reason::from_membership(j.membership, kind);
        Some(self.judged(kind, reason, now_us, funnel, hull, &j))
    }

    fn grace_expired(&self, now_us: u64) -> bool {
        match self.rt.landing_since_us {
            Some(g) => age_us(g, now_us) > self.config.attitude_stale_us,
            None => true,
        }
    }

    fn bare(&self, kind: DecisionKind, reason: Reason, now_us: u64) -> Decision {
        Decision {
            time_us: now_us,
            kind,
            verdict: Verdict::NoGo,
            reason,
            state: StateBox::UNKNOWN,
            v: f64::NAN,
            v_upper: f64::NAN,
            level: self.funnel.funnel().map_or(f64::NAN, |f| f.data().level),
            margins: [f64::NAN; MAX_BARRIERS],
            margins_lower: [f64::NAN; MAX_BARRIERS],
            n_barriers: self.funnel.funnel().map_or(0, |f| f.n_barriers() as u8),
        }
    }

    fn judged(
        &self,
        kind: DecisionKind,
        reason: Reason,
        now_us: u64,
        funnel: &Funnel,
        bx: [Interval; 2],
        eval: &Judgement,
    ) -> Decision {
        let centre = |i: Interval| 0.5 * i.lo() + 0.5 * i.hi();
        let radius = |i: Interval| (0.5 * i.hi() - 0.5 * i.lo()).next_up();
        let c = [centre(bx[0]), centre(bx[1])];
        let point = funnel.evaluate(c);
        let n = funnel.n_barriers().min(MAX_BARRIERS);
        let mut margins_lower = [f64::NAN; MAX_BARRIERS];
        for (slot, m) in margins_lower.iter_mut().zip(eval.margins_lower).take(n) {
            *slot = m;
        }
        let mut margins = [f64::NAN; MAX_BARRIERS];
        for (slot, m) in margins.iter_mut().zip(point.margins()) {
            *slot = *m;
        }
        Decision {
            time_us: now_us,
            kind,
            verdict: if reason == Reason::InsideFunnel && kind == DecisionKind::ContactVerdict {
                Verdict::Go
            } else {
                Verdict::NoGo
            },
            reason,
            state: StateBox {
                q_a_rad: c[0],
                q_a_dot_rad_s: c[1],
                q_a_radius_rad: radius(bx[0]),
                q_a_dot_radius_rad_s: radius(bx[1]),
            },
            v: point.v,
            v_upper: eval.v_upper,
            level: funnel.data().level,
            margins,
            margins_lower,
            n_barriers: n as u8,
        }
    }
}

/// The reason an estimate could not be made.
fn estimate_reason(e: EstimateError) -> Reason {
    match e {
        EstimateError::TooFewSamples => Reason::StaleAttitude,
        EstimateError::ModelMismatch => Reason::SensorMismatch,
        EstimateError::Degenerate => Reason::InvalidData,
    }
}
