//! One flight through a [`Link`]: the telemetry of the approach, the go-around on an early
//! NO-GO, otherwise contact and the true post-touchdown dynamics, and the verdict the flight
//! is scored on. A flight that went around is still judged on the touchdown it would have
//! made, so every decision can be scored.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::plan::FlightPlan;
use crate::link::{Link, LinkError};
use crate::telemetry::{
    DEG_PER_RAD, EncodedFrame, FlightPhase, FrameFate, TelemetryConfig, TelemetryEncoder, TrueState,
};
use crate::truth::{TouchdownState, TouchdownTruth, TrueOutcome};
use crate::wire::{DecisionEvent, DecisionRecord, DecisionSource, TelemetryFrame, Verdict};

/// How the aircraft ended the attempt.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Action {
    /// Flew to contact.
    Landed,
    /// Went around on the supervisor's early NO-GO.
    WentAround,
    /// The early NO-GO came too close to the wall to avoid contact.
    LandedDespiteNoGo,
}

/// Everything that happened in one flight.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FlightReport {
    /// Flight id.
    pub flight_id: u32,
    /// Commanded touchdown state.
    pub commanded: TouchdownState,
    /// Actual touchdown state (reached, or that would have been reached after a go-around).
    pub actual: TouchdownState,
    /// The true outcome of the actual touchdown state (counterfactual after a go-around).
    pub outcome: TrueOutcome,
    /// The verdict this flight is scored on: NO-GO after an early go-around; the contact
    /// verdict after any touchdown (also one despite an early NO-GO); NO-GO when no decision
    /// arrived (no decision means NO-GO).
    pub verdict: Verdict,
    /// Which decision that was: `contact-verdict`, `early-go-around` or `status` (none came).
    pub decided_by: DecisionEvent,
    /// Reason code of that decision (written as its name).
    pub reason: crate::reason::Code,
    /// The judged touchdown box centre behind that decision, if any.
    pub judged: Option<TouchdownState>,
    /// What the aircraft did.
    pub action: Action,
    /// Frames produced, including dropped ones.
    pub frames: u64,
    /// Frames lost on the link.
    pub dropped: u64,
    /// Frames delivered with bit errors.
    pub corrupted: u64,
    /// Frame-to-decision latencies of this flight (ns), one per frame answered.
    #[serde(skip)]
    pub latencies_ns: Vec<u64>,
    /// The latencies of the frames whose answer held a decision (ns).
    #[serde(skip)]
    pub decision_latencies_ns: Vec<u64>,
    /// All records the supervisor produced for this flight's frames, in order.
    #[serde(skip)]
    pub decisions: Vec<DecisionRecord>,
}

/// Fixed simulated epoch: 2026-01-01T00:00:00Z in µs. Receive times are this plus simulated
/// time, so decisions do not depend on when a run happens.
pub const SIM_EPOCH_US: u64 = 1_767_225_600_000_000;
/// Simulated time reserved per flight (s): flights never overlap and are separated by a gap
/// much longer than any staleness bound.
pub const FLIGHT_SLOT_S: f64 = 10.0;
/// Flight-controller boot time before the approach starts (s).
pub const BOOT_LEAD_S: f64 = 5.0;

/// Receive time (µs since the epoch) of a frame at flight time `t`.
pub fn receive_time_us(flight_id: u32, t: f64) -> u64 {
    let flight_start = f64::from(flight_id) * FLIGHT_SLOT_S;
    SIM_EPOCH_US + ((flight_start + t) * 1e6).round().max(0.0) as u64
}

/// Linear interpolation in a sampled trajectory (clamped at its ends).
fn interpolate(samples: &[(f64, [f64; 2])], t: f64) -> [f64; 2] {
    let Some(first) = samples.first() else {
        return [0.0, 0.0];
    };
    if t <= first.0 {
        return first.1;
    }
    let i = samples.partition_point(|(ts, _)| *ts <= t);
    match (samples.get(i.wrapping_sub(1)), samples.get(i)) {
        (Some(a), Some(b)) if b.0 > a.0 => {
            let w = (t - a.0) / (b.0 - a.0);
            [
                a.1[0] + w * (b.1[0] - a.1[0]),
                a.1[1] + w * (b.1[1] - a.1[1]),
            ]
        }
        (Some(a), _) => a.1,
        _ => first.1,
    }
}

fn judged_state(d: &DecisionRecord) -> Option<TouchdownState> {
    (d.state_valid == 1).then_some(TouchdownState {
        q_a_deg: d.q_a_rad * DEG_PER_RAD,
        q_a_dot_deg_s: d.q_a_dot_rad_s * DEG_PER_RAD,
    })
}

/// Flies one plan through `link`: approach; on an early NO-GO a go-around; otherwise contact
/// and the true post-touchdown dynamics. `noise_seed` drives sensor noise and link faults.
pub fn fly(
    plan: &FlightPlan,
    telemetry: TelemetryConfig,
    faults: crate::telemetry::Faults,
    noise_seed: u64,
    truth: &dyn TouchdownTruth,
    link: &mut dyn Link,
) -> Result<FlightReport, LinkError> {
    let mut rng = ChaCha8Rng::seed_from_u64(noise_seed);
    let mut encoder = TelemetryEncoder::new(telemetry, faults);
    let dt = telemetry.attitude_period_s();
    let t_contact = plan.contact_s();
    let touchdown = plan.touchdown_si();

    // The truth of the actual touchdown state, and its trajectory for the on-wall telemetry.
    let mut trajectory: Vec<(f64, [f64; 2])> = Vec::new();
    let keep_s = plan.approach.post_contact_s + 0.1;
    let outcome = truth.simulate(touchdown, &mut |t, x| {
        if t <= keep_s {
            trajectory.push((t, x));
        }
    });

    let mut report = FlightReport {
        flight_id: plan.flight_id,
        commanded: plan.command,
        actual: plan.touchdown(),
        outcome: outcome.clone(),
        verdict: Verdict::NoGo,
        decided_by: DecisionEvent::Status,
        reason: crate::reason::Code(crate::reason::NO_CONTACT_VERDICT),
        judged: None,
        action: Action::Landed,
        frames: 0,
        dropped: 0,
        corrupted: 0,
        latencies_ns: Vec::new(),
        decision_latencies_ns: Vec::new(),
        decisions: Vec::new(),
    };
    let mut early: Option<DecisionRecord> = None;
    let mut contact: Option<DecisionRecord> = None;
    let mut go_around_at: Option<GoAround> = None;
    let mut frame_index: u32 = 0;
    // On the wall until the post-contact time, cut short by a failure (at least one tick).
    let on_wall_end = t_contact + plan.approach.post_contact_s.min(outcome.time_s).max(dt);
    let mut k: u64 = 0;
    loop {
        let t = k as f64 * dt;
        k += 1;
        let Some(state) = true_state(plan, t, go_around_at, &trajectory, on_wall_end) else {
            break;
        };
        for frame in encoder.tick(&state, &mut rng) {
            report.frames += 1;
            match frame.fate {
                FrameFate::Dropped => {
                    report.dropped += 1;
                    continue;
                }
                FrameFate::Corrupted => report.corrupted += 1,
                FrameFate::Clean => {}
            }
            let wire = wire_frame(plan.flight_id, frame_index, &frame)?;
            frame_index += 1;
            let answers = link.send(wire)?;
            take_answers(&mut report, answers, &mut early, &mut contact);
        }
        // Obey a go-around the moment it is commanded: from this tick's state on.
        if go_around_at.is_none()
            && report.action == Action::Landed
            && t < t_contact
            && early.is_some()
        {
            go_around_at = go_around(plan, t);
            report.action = if go_around_at.is_some() {
                Action::WentAround
            } else {
                Action::LandedDespiteNoGo
            };
        }
    }
    if let Some(d) = scored_decision(report.action, early, contact) {
        report.verdict = d.verdict();
        report.decided_by = d.event();
        report.reason = crate::reason::Code(d.reason);
        report.judged = judged_state(&d);
    }
    Ok(report)
}

/// Pitch of the climb after a go-around (deg).
const GO_AROUND_CLIMB_PITCH_DEG: f64 = 20.0;
/// Time constant of the pitch's return to the climb attitude after a go-around (s).
const GO_AROUND_PITCH_TAU_S: f64 = 0.1;
/// Climb rate after a go-around (m/s).
const GO_AROUND_CLIMB_RATE_MPS: f64 = 2.0;

/// A go-around as commanded: when, and the range, closing speed and pitch it starts from.
#[derive(Debug, Clone, Copy)]
struct GoAround {
    t_s: f64,
    range_m: f64,
    speed_mps: f64,
    q_a_rad: f64,
}

/// The go-around commanded at flight time `t`, or None when the aircraft is too close to the
/// wall to avoid contact (the range is within the speed times the deceleration's time
/// constant).
fn go_around(plan: &FlightPlan, t: f64) -> Option<GoAround> {
    let range = plan.range_m(t);
    let speed = plan.closing_speed_mps(t);
    (range > speed * plan.approach.go_around_tau_s).then(|| GoAround {
        t_s: t,
        range_m: range,
        speed_mps: speed,
        q_a_rad: plan.pitch(t).0,
    })
}

/// The true state at flight time `t`: climbing away after a go-around, on the approach before
/// contact, then on the wall along the true trajectory; None when the flight's telemetry ends
/// (the go-around flown, or the time on the wall over).
fn true_state(
    plan: &FlightPlan,
    t: f64,
    go_around_at: Option<GoAround>,
    trajectory: &[(f64, [f64; 2])],
    on_wall_end: f64,
) -> Option<TrueState> {
    let t_contact = plan.contact_s();
    Some(if let Some(g) = go_around_at {
        let (tg, r0, v0, q0) = (g.t_s, g.range_m, g.speed_mps, g.q_a_rad);
        if t > tg + plan.approach.go_around_s {
            return None;
        }
        let tau = plan.approach.go_around_tau_s;
        let e = (-(t - tg) / tau).exp();
        // Thrust up: the closing speed decays to zero and the nose comes back down toward
        // the climb attitude.
        let climb_q = GO_AROUND_CLIMB_PITCH_DEG / DEG_PER_RAD;
        let ep = (-(t - tg) / GO_AROUND_PITCH_TAU_S).exp();
        TrueState {
            time_s: BOOT_LEAD_S + t,
            range_m: r0 - v0 * tau * (1.0 - e),
            closing_speed_mps: v0 * e,
            height_m: GO_AROUND_CLIMB_RATE_MPS * (t - tg),
            climb_rate_mps: GO_AROUND_CLIMB_RATE_MPS,
            q_a_rad: climb_q + (q0 - climb_q) * ep,
            q_a_dot_rad_s: -(q0 - climb_q) / GO_AROUND_PITCH_TAU_S * ep,
            phase: FlightPhase::GoAround,
        }
    } else if t < t_contact {
        let (q, v) = plan.pitch(t);
        TrueState {
            time_s: BOOT_LEAD_S + t,
            range_m: plan.range_m(t).max(0.0),
            closing_speed_mps: plan.closing_speed_mps(t),
            height_m: 0.0,
            climb_rate_mps: 0.0,
            q_a_rad: q,
            q_a_dot_rad_s: v,
            phase: FlightPhase::Approach,
        }
    } else {
        if t > on_wall_end {
            return None;
        }
        let x = interpolate(trajectory, t - t_contact);
        TrueState {
            time_s: BOOT_LEAD_S + t,
            range_m: 0.0,
            closing_speed_mps: 0.0,
            height_m: 0.0,
            climb_rate_mps: 0.0,
            q_a_rad: x[0],
            q_a_dot_rad_s: x[1],
            phase: FlightPhase::OnWall,
        }
    })
}

/// The decision a flight is scored on: after a go-around, the early NO-GO; after any
/// touchdown, the contact verdict (the only decision that can be GO, so every GO is checked
/// against the truth); an early NO-GO too late to go around counts when no contact verdict
/// came; else none (NO-GO).
fn scored_decision(
    action: Action,
    early: Option<DecisionRecord>,
    contact: Option<DecisionRecord>,
) -> Option<DecisionRecord> {
    match (action, early, contact) {
        (Action::WentAround, Some(d), _) => Some(d),
        (_, _, Some(d)) => Some(d),
        (_, Some(d), None) => Some(d),
        _ => None,
    }
}

/// Files one frame's answers in `report`: the frame-to-answer latency (and again among the
/// decision latencies when the answer held a decision), the first early go-around before any
/// contact verdict, the first contact verdict, and every record of this flight.
fn take_answers(
    report: &mut FlightReport,
    answers: Vec<DecisionRecord>,
    early: &mut Option<DecisionRecord>,
    contact: &mut Option<DecisionRecord>,
) {
    let answered_before = report.latencies_ns.len();
    let mut decided = false;
    let mut answered = false;
    for d in answers {
        if d.source() != DecisionSource::Frame || d.flight_id != report.flight_id {
            continue;
        }
        if d.frame_last == 1 && d.frame_published_mono_ns > 0 && !answered {
            answered = true;
            let now = crate::transport::monotonic_ns_or_zero();
            report
                .latencies_ns
                .push(now.saturating_sub(d.frame_published_mono_ns));
        }
        decided |= matches!(
            d.event(),
            DecisionEvent::EarlyGoAround | DecisionEvent::ContactVerdict
        );
        match d.event() {
            DecisionEvent::EarlyGoAround if early.is_none() && contact.is_none() => {
                *early = Some(d)
            }
            DecisionEvent::ContactVerdict if contact.is_none() => *contact = Some(d),
            _ => {}
        }
        report.decisions.push(d);
    }
    if decided && let Some(l) = report.latencies_ns.get(answered_before) {
        report.decision_latencies_ns.push(*l);
    }
}

/// Wraps an encoded frame for the wire.
fn wire_frame(
    flight_id: u32,
    index: u32,
    frame: &EncodedFrame,
) -> Result<TelemetryFrame, LinkError> {
    let t_us = receive_time_us(flight_id, frame.time_s - BOOT_LEAD_S);
    TelemetryFrame::new(t_us, flight_id, index, &frame.bytes).map_err(|e| {
        LinkError::Transport(crate::transport::TransportError::Iceoryx {
            what: "frame packing",
            detail: e.to_string(),
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolation_is_linear_and_clamped() {
        let s = vec![(0.0, [0.0, 1.0]), (1.0, [2.0, 3.0])];
        assert_eq!(interpolate(&s, 0.5), [1.0, 2.0]);
        assert_eq!(interpolate(&s, -1.0), [0.0, 1.0]);
        assert_eq!(interpolate(&s, 5.0), [2.0, 3.0]);
        assert_eq!(interpolate(&[], 1.0), [0.0, 0.0]);
    }
}
