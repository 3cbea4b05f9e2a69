//! The decision record and its MAVLink encoding.
//!
//! A [`Decision`] is what the supervisor says and why: time, kind (early go-around or contact
//! verdict), verdict, reason, the touchdown state box it judged, V and every barrier margin.
//! It is `Copy` and heap-free, so SITL/HIL can publish it as it is.
//!
//! MAVLink encoding (common dialect, documented choice):
//! - an early NO-GO is a `COMMAND_LONG` with `MAV_CMD_DO_GO_AROUND` (param1 = 0: the
//!   autopilot's default go-around altitude) addressed to the configured autopilot, followed by
//!   the verdict message below;
//! - every decision is a `NAMED_VALUE_INT` named [`VERDICT_NAME`] (`"PERCH_VRD"`) whose value
//!   is `+1` for GO and `−code` for NO-GO, `code` = [`Reason::code`] (stable numbers, ≥ 1);
//! - plus a `NAMED_VALUE_FLOAT` named [`V_NAME`] (`"PERCH_V"`) with the upper bound of V over
//!   the judged box (NaN when none was evaluated);
//! - plus a `STATUSTEXT` a ground station shows as it is (QGroundControl, MAVProxy,
//!   pymavlink need no dialect): `"PERCH GO inside-funnel V=0.421"` or
//!   `"PERCH NOGO <reason name> V=1.734"` (`V=nan` when none was evaluated),
//!   [`STATUS_PREFIX`] then the verdict, the stable reason name of [`Reason::name_of_code`]
//!   and sup V with three decimals ([`status_text`]), with a severity chosen per decision
//!   ([`severity_of`]): QGroundControl speaks NOTICE or worse and pops up ERROR or worse, so
//!   a NO-GO at touchdown is ERROR (spoken and shown: the aircraft is on the wall in a state
//!   nobody certified), an early go-around WARNING (spoken), a GO at touchdown NOTICE
//!   (spoken: the crew hears both outcomes).
//!
//! Never panics: encoding writes into a caller buffer and reports a short buffer as an error.

use core::fmt;

use mavlink::dialects::common::{
    COMMAND_LONG_DATA, MavCmd, MavMessage, MavSeverity, NAMED_VALUE_FLOAT_DATA,
    NAMED_VALUE_INT_DATA, STATUSTEXT_DATA,
};
use mavlink::{MAVLinkV2MessageRaw, MavHeader, MessageData};
use perch_shared::funnel::{Constraint, MAX_BARRIERS, Membership};

/// `NAMED_VALUE_INT` name carrying the verdict.
pub const VERDICT_NAME: &str = "PERCH_VRD";
/// `NAMED_VALUE_FLOAT` name carrying the upper bound of V.
pub const V_NAME: &str = "PERCH_V";
/// The fixed start of every decision's `STATUSTEXT`.
pub const STATUS_PREFIX: &str = "PERCH ";
/// Largest number of MAVLink frames one decision encodes to.
pub const MAX_DECISION_FRAMES: usize = 4;
/// Largest encoding of one decision, bytes (4 frames of at most the largest standard v2
/// frame, [`BUFFER_LEN`](crate::decoder::BUFFER_LEN) = 280 bytes).
pub const MAX_DECISION_BYTES: usize = MAX_DECISION_FRAMES * crate::decoder::BUFFER_LEN;

/// GO or NO-GO.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// The touchdown is inside the certified funnel, robustly, on trusted data.
    Go,
    /// Anything else.
    NoGo,
}

/// Which decision this is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DecisionKind {
    /// Before contact: command a go-around (always NO-GO).
    EarlyGoAround,
    /// At wall contact (landed_state ON_GROUND): the latched verdict.
    ContactVerdict,
}

/// Why the decision is what it is. Every NO-GO has exactly one reason.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reason {
    /// GO: the whole measured box is inside (sup V ≤ level, inf B_i ≥ 0).
    InsideFunnel,
    /// The box reaches beyond the certified level of V.
    OutsideLevel,
    /// The box crosses a barrier.
    Barrier {
        /// Barrier index in the artifact.
        index: u8,
        /// The constraint it stands for.
        constraint: Constraint,
    },
    /// Before contact: the predicted touchdown box goes beyond the level of V.
    PredictedOutsideLevel,
    /// Before contact: the predicted touchdown box crosses a barrier.
    PredictedBarrier {
        /// Barrier index in the artifact.
        index: u8,
        /// The constraint it stands for.
        constraint: Constraint,
    },
    /// The box reaches outside the kinematic range, where the tail cannot touch the wall
    /// (beyond the straight-leg limit, or the nose far into the wall): outside the domain of
    /// a leg-angle funnel's coordinates.
    OutsideKinematicRange,
    /// Before contact: the predicted touchdown box reaches outside the kinematic range.
    PredictedOutsideKinematicRange,
    /// No trusted attitude within the staleness bound (or none at all).
    StaleAttitude,
    /// No HEARTBEAT within the staleness bound (or none at all).
    StaleHeartbeat,
    /// The latest attitude sample was not finite, not a unit quaternion, or had implausible
    /// rates; or the box could not be bounded.
    InvalidData,
    /// The latest attitude had the nose out of the wall-normal vertical plane.
    AttitudeOutOfPlane,
    /// The injected time went backwards: timing cannot be trusted.
    InvalidTiming,
    /// The funnel artifact was refused at boot (see `Supervisor::funnel_error`).
    NoValidFunnel,
    /// The funnel artifact was refused at boot for who vouches for it, before it was
    /// decoded: unsigned where a signature is required, signed by a key that is not trusted,
    /// or a signature that does not verify (`Supervisor::funnel_error` names which).
    UntrustedFunnel,
    /// The supervisor configuration was refused at boot.
    InvalidConfig,
    /// The attitude samples do not follow the declared sensor model: the estimator's residual
    /// test (noise larger than declared) or its acceleration bound failed.
    SensorMismatch,
}

impl Reason {
    /// Stable numeric code (GO reason 0; NO-GO reasons ≥ 1; barrier reasons add the index).
    pub fn code(&self) -> i32 {
        match self {
            Self::InsideFunnel => 0,
            Self::OutsideLevel => 1,
            Self::Barrier { index, .. } => BARRIER_CODE_BASE + i32::from(*index),
            Self::PredictedOutsideLevel => 2,
            Self::PredictedBarrier { index, .. } => PREDICTED_BARRIER_CODE_BASE + i32::from(*index),
            Self::StaleAttitude => 3,
            Self::StaleHeartbeat => 4,
            Self::InvalidData => 5,
            Self::AttitudeOutOfPlane => 6,
            Self::InvalidTiming => 7,
            Self::NoValidFunnel => 8,
            Self::InvalidConfig => 9,
            Self::OutsideKinematicRange => 30,
            Self::PredictedOutsideKinematicRange => 31,
            Self::SensorMismatch => 32,
            Self::UntrustedFunnel => 33,
        }
    }

    /// Stable kebab-case name, the same for every barrier index (`barrier`,
    /// `predicted-barrier`): what logs, reports and ground stations show.
    pub fn name(&self) -> &'static str {
        // One table: the name of a reason is the name of its code.
        match Self::name_of_code(self.code()) {
            Some(name) => name,
            None => "unknown",
        }
    }

    /// The name of a reason code as [`Reason::code`] gives it, `None` for a number that is
    /// no reason's code. The single table of reason names: hosts that receive only the code
    /// (a decision record, a MAVLink verdict) name it through this.
    pub fn name_of_code(code: i32) -> Option<&'static str> {
        Some(match code {
            0 => "inside-funnel",
            1 => "outside-level",
            2 => "predicted-outside-level",
            3 => "stale-attitude",
            4 => "stale-heartbeat",
            5 => "invalid-data",
            6 => "attitude-out-of-plane",
            7 => "invalid-timing",
            8 => "no-valid-funnel",
            9 => "invalid-config",
            c if (BARRIER_CODE_BASE..BARRIER_CODE_BASE + MAX_BARRIERS as i32).contains(&c) => {
                "barrier"
            }
            c if (PREDICTED_BARRIER_CODE_BASE
                ..PREDICTED_BARRIER_CODE_BASE + MAX_BARRIERS as i32)
                .contains(&c) =>
            {
                "predicted-barrier"
            }
            30 => "outside-kinematic-range",
            31 => "predicted-outside-kinematic-range",
            32 => "sensor-mismatch",
            33 => "untrusted-funnel",
            _ => return None,
        })
    }
}

/// Code of barrier 0's [`Reason::Barrier`]; barrier `i` has this plus `i`.
pub const BARRIER_CODE_BASE: i32 = 10;
/// Code of barrier 0's [`Reason::PredictedBarrier`]; barrier `i` has this plus `i`.
pub const PREDICTED_BARRIER_CODE_BASE: i32 = 20;

impl Reason {
    /// The reason a judged box's [`Membership`] gives: a contact verdict judges the measured
    /// touchdown box, an early go-around the predicted one (its reasons are the `Predicted…`
    /// ones). `Inside` is [`Reason::InsideFunnel`] for both; a box that could not be bounded
    /// is [`Reason::InvalidData`] for both.
    pub fn from_membership(membership: Membership, kind: DecisionKind) -> Self {
        let predicted = kind == DecisionKind::EarlyGoAround;
        match membership {
            Membership::Inside => Self::InsideFunnel,
            Membership::NotFinite => Self::InvalidData,
            Membership::OutsideLevel if predicted => Self::PredictedOutsideLevel,
            Membership::OutsideLevel => Self::OutsideLevel,
            Membership::Barrier { index, constraint } if predicted => {
                Self::PredictedBarrier { index, constraint }
            }
            Membership::Barrier { index, constraint } => Self::Barrier { index, constraint },
            Membership::OutsideDomain if predicted => Self::PredictedOutsideKinematicRange,
            Membership::OutsideDomain => Self::OutsideKinematicRange,
        }
    }
}

impl fmt::Display for Reason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::InsideFunnel => f.write_str("inside the certified funnel"),
            Self::OutsideLevel => f.write_str("outside the V level"),
            Self::Barrier { index, constraint } => {
                write!(
                    f,
                    "barrier {index} ({}) violated",
                    constraint.artifact_name()
                )
            }
            Self::PredictedOutsideLevel => f.write_str("predicted touchdown outside the V level"),
            Self::PredictedBarrier { index, constraint } => {
                write!(
                    f,
                    "predicted touchdown violates barrier {index} ({})",
                    constraint.artifact_name()
                )
            }
            Self::StaleAttitude => f.write_str("stale telemetry: no attitude within the bound"),
            Self::StaleHeartbeat => f.write_str("stale telemetry: no heartbeat within the bound"),
            Self::InvalidData => f.write_str("invalid or non-finite data"),
            Self::AttitudeOutOfPlane => f.write_str("attitude out of the wall-normal plane"),
            Self::InvalidTiming => f.write_str("time went backwards"),
            Self::NoValidFunnel => f.write_str("no valid funnel"),
            Self::UntrustedFunnel => f.write_str("funnel not signed by a trusted key"),
            Self::InvalidConfig => f.write_str("invalid supervisor configuration"),
            Self::OutsideKinematicRange => f.write_str("outside the kinematic range"),
            Self::PredictedOutsideKinematicRange => {
                f.write_str("predicted touchdown outside the kinematic range")
            }
            Self::SensorMismatch => {
                f.write_str("attitude samples do not follow the declared sensor model")
            }
        }
    }
}

/// The touchdown state box judged: centre ± radius (SI).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateBox {
    /// Centre q_A (rad).
    pub q_a_rad: f64,
    /// Centre q̇_A (rad/s).
    pub q_a_dot_rad_s: f64,
    /// Half-width in q_A (rad).
    pub q_a_radius_rad: f64,
    /// Half-width in q̇_A (rad/s).
    pub q_a_dot_radius_rad_s: f64,
}

impl StateBox {
    /// A box of NaN: no state was available.
    pub const UNKNOWN: Self = Self {
        q_a_rad: f64::NAN,
        q_a_dot_rad_s: f64::NAN,
        q_a_radius_rad: f64::NAN,
        q_a_dot_radius_rad_s: f64::NAN,
    };
}

/// One supervisor decision (see module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    /// Injected time of the decision (µs).
    pub time_us: u64,
    /// Early go-around or contact verdict.
    pub kind: DecisionKind,
    /// GO / NO-GO.
    pub verdict: Verdict,
    /// Why.
    pub reason: Reason,
    /// The state box judged ([`StateBox::UNKNOWN`] if none).
    pub state: StateBox,
    /// V at the box centre (NaN if not evaluated).
    pub v: f64,
    /// Upper bound of V over the box (NaN if not evaluated).
    pub v_upper: f64,
    /// The certified level (NaN without a funnel).
    pub level: f64,
    /// Barrier values at the box centre (first `n_barriers` valid; NaN if not evaluated).
    pub margins: [f64; MAX_BARRIERS],
    /// Lower bounds of the barriers over the box (first `n_barriers` valid).
    pub margins_lower: [f64; MAX_BARRIERS],
    /// Number of barriers in the funnel.
    pub n_barriers: u8,
}

/// The decision could not be encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EncodeError {
    /// The output buffer is shorter than needed.
    BufferTooSmall {
        /// Bytes needed.
        needed: usize,
    },
}

impl fmt::Display for EncodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BufferTooSmall { needed } => write!(f, "decision encoding needs {needed} bytes"),
        }
    }
}

fn name<const N: usize>(s: &str) -> mavlink::types::CharArray<N> {
    mavlink::types::CharArray::from(s)
}

impl Decision {
    /// The NAMED_VALUE_INT verdict value: +1 for GO, −code for NO-GO.
    pub fn verdict_value(&self) -> i32 {
        verdict_value(self.verdict, self.reason.code())
    }

    fn go_around(&self, target_system: u8, target_component: u8) -> Option<COMMAND_LONG_DATA> {
        (self.kind == DecisionKind::EarlyGoAround)
            .then(|| go_around_command(target_system, target_component))
    }

    fn verdict_message(&self, time_boot_ms: u32) -> NAMED_VALUE_INT_DATA {
        verdict_message(time_boot_ms, self.verdict_value())
    }

    fn v_message(&self, time_boot_ms: u32) -> NAMED_VALUE_FLOAT_DATA {
        v_message(time_boot_ms, self.v_upper)
    }

    fn status_message(&self) -> STATUSTEXT_DATA {
        status_message(
            Some(self.kind),
            self.verdict,
            self.reason.code(),
            self.v_upper,
        )
    }

    /// The MAVLink messages of this decision, in sending order (see module docs).
    pub fn to_mavlink(
        &self,
        time_boot_ms: u32,
        target_system: u8,
        target_component: u8,
    ) -> heapless::Vec<MavMessage, MAX_DECISION_FRAMES> {
        let mut out = heapless::Vec::new();
        if let Some(c) = self.go_around(target_system, target_component) {
            let _ = out.push(MavMessage::COMMAND_LONG(c));
        }
        let _ = out.push(MavMessage::NAMED_VALUE_INT(
            self.verdict_message(time_boot_ms),
        ));
        let _ = out.push(MavMessage::NAMED_VALUE_FLOAT(self.v_message(time_boot_ms)));
        let _ = out.push(MavMessage::STATUSTEXT(self.status_message()));
        out
    }

    /// Write the MAVLink v2 frames of this decision into `buf` (sequence numbers from
    /// `header.sequence` on); returns the bytes written.
    pub fn write_mavlink(
        &self,
        header: MavHeader,
        time_boot_ms: u32,
        target_system: u8,
        target_component: u8,
        buf: &mut [u8],
    ) -> Result<usize, EncodeError> {
        let mut at = 0usize;
        let mut h = header;
        // Only 8-bit system ids are standard MAVLink; the crate would otherwise set a
        // non-standard flag.
        h.system_id &= 0xff;
        // Each message through its own MessageData serializer: serialising a `MavMessage`
        // would link the serializer of every message of the dialect (30 KB on thumbv7em).
        if let Some(c) = self.go_around(target_system, target_component) {
            at = put(buf, at, &mut h, &c)?;
        }
        at = put(buf, at, &mut h, &self.verdict_message(time_boot_ms))?;
        at = put(buf, at, &mut h, &self.v_message(time_boot_ms))?;
        at = put(buf, at, &mut h, &self.status_message())?;
        Ok(at)
    }
}

/// The NAMED_VALUE_INT verdict value of a verdict and reason code: +1 for GO, −code for NO-GO
/// (at least 1 in magnitude).
pub fn verdict_value(verdict: Verdict, reason_code: i32) -> i32 {
    match verdict {
        Verdict::Go => 1,
        Verdict::NoGo => -reason_code.max(1),
    }
}

/// `COMMAND_LONG MAV_CMD_DO_GO_AROUND` (param1 = 0: the autopilot's default altitude).
pub fn go_around_command(target_system: u8, target_component: u8) -> COMMAND_LONG_DATA {
    COMMAND_LONG_DATA {
        param1: 0.0,
        param2: 0.0,
        param3: 0.0,
        param4: 0.0,
        param5: 0.0,
        param6: 0.0,
        param7: 0.0,
        command: MavCmd::MAV_CMD_DO_GO_AROUND,
        target_system,
        target_component,
        confirmation: 0,
    }
}

/// `NAMED_VALUE_INT` [`VERDICT_NAME`] with the verdict value.
pub fn verdict_message(time_boot_ms: u32, value: i32) -> NAMED_VALUE_INT_DATA {
    NAMED_VALUE_INT_DATA {
        time_boot_ms,
        value,
        name: name(VERDICT_NAME),
    }
}

/// `NAMED_VALUE_FLOAT` [`V_NAME`] with sup V over the judged box.
pub fn v_message(time_boot_ms: u32, v_upper: f64) -> NAMED_VALUE_FLOAT_DATA {
    NAMED_VALUE_FLOAT_DATA {
        time_boot_ms,
        value: v_upper as f32,
        name: name(V_NAME),
    }
}

/// The `STATUSTEXT` severity of a decision: `kind` is `None` for a record that is no
/// firmware decision (a host's watchdog NO-GO or standing status).
///
/// | decision | severity | QGroundControl |
/// |---|---|---|
/// | contact verdict NO-GO | ERROR (3) | spoken and popped up |
/// | early go-around (NO-GO) | WARNING (4) | spoken |
/// | contact verdict GO | NOTICE (5) | spoken |
/// | no firmware decision, NO-GO (watchdog) | WARNING (4) | spoken |
/// | no firmware decision, GO (a latched GO restated) | INFO (6) | shown in the log |
pub fn severity_of(kind: Option<DecisionKind>, verdict: Verdict) -> MavSeverity {
    match (kind, verdict) {
        (Some(DecisionKind::ContactVerdict), Verdict::NoGo) => MavSeverity::MAV_SEVERITY_ERROR,
        (Some(DecisionKind::ContactVerdict), Verdict::Go) => MavSeverity::MAV_SEVERITY_NOTICE,
        (Some(DecisionKind::EarlyGoAround), _) | (None, Verdict::NoGo) => {
            MavSeverity::MAV_SEVERITY_WARNING
        }
        (None, Verdict::Go) => MavSeverity::MAV_SEVERITY_INFO,
    }
}

/// The `STATUSTEXT` of a decision from its parts (hosts that keep only the kind, the verdict,
/// the reason code and sup V — a decision record — encode the same message through this);
/// the severity is [`severity_of`].
pub fn status_message(
    kind: Option<DecisionKind>,
    verdict: Verdict,
    reason_code: i32,
    v_upper: f64,
) -> STATUSTEXT_DATA {
    let text = status_text(verdict, reason_code, v_upper);
    STATUSTEXT_DATA {
        severity: severity_of(kind, verdict),
        text: mavlink::types::CharArray::from(text.as_str()),
    }
}

/// `"PERCH GO <reason> V=<sup V>"` / `"PERCH NOGO <reason> V=<sup V>"`, at most 50 bytes (the
/// `V=` part is left out when it does not fit). V is written with three decimals by integer
/// arithmetic (no float formatting code in the firmware); `V=nan` when not finite or beyond
/// ±10⁹.
pub fn status_text(verdict: Verdict, reason_code: i32, v_upper: f64) -> heapless::String<50> {
    use core::fmt::Write;
    let mut out: heapless::String<50> = heapless::String::new();
    let word = match verdict {
        Verdict::Go => "GO",
        Verdict::NoGo => "NOGO",
    };
    let name = Reason::name_of_code(reason_code).unwrap_or("unknown");
    let _ = write!(out, "{STATUS_PREFIX}{word} {name}");
    let mut v: heapless::String<24> = heapless::String::new();
    if v_upper.is_finite() && v_upper.abs() < 1e9 {
        let milli = libm::round(v_upper * 1000.0) as i64;
        let sign = if milli < 0 { "-" } else { "" };
        let m = milli.unsigned_abs();
        let _ = write!(v, " V={sign}{}.{:03}", m / 1000, m % 1000);
    } else {
        let _ = v.push_str(" V=nan");
    }
    let _ = out.push_str(&v);
    out
}

/// Serialise one message at `at` in `buf`, advance the sequence number; returns the new end.
fn put<D: MessageData>(
    buf: &mut [u8],
    at: usize,
    h: &mut MavHeader,
    msg: &D,
) -> Result<usize, EncodeError> {
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message_data(*h, msg);
    let bytes = raw.raw_bytes();
    let end = at + bytes.len();
    let Some(dst) = buf.get_mut(at..end) else {
        return Err(EncodeError::BufferTooSmall { needed: end });
    };
    dst.copy_from_slice(bytes);
    h.sequence = h.sequence.wrapping_add(1);
    Ok(end)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One of each variant (barriers at their lowest and highest index).
    fn every_reason() -> [Reason; 18] {
        let c = Constraint::Nose;
        let last = (MAX_BARRIERS - 1) as u8;
        [
            Reason::InsideFunnel,
            Reason::OutsideLevel,
            Reason::Barrier {
                index: 0,
                constraint: c,
            },
            Reason::Barrier {
                index: last,
                constraint: c,
            },
            Reason::PredictedOutsideLevel,
            Reason::PredictedBarrier {
                index: 0,
                constraint: c,
            },
            Reason::PredictedBarrier {
                index: last,
                constraint: c,
            },
            Reason::OutsideKinematicRange,
            Reason::PredictedOutsideKinematicRange,
            Reason::StaleAttitude,
            Reason::StaleHeartbeat,
            Reason::InvalidData,
            Reason::AttitudeOutOfPlane,
            Reason::InvalidTiming,
            Reason::NoValidFunnel,
            Reason::UntrustedFunnel,
            Reason::InvalidConfig,
            Reason::SensorMismatch,
        ]
    }

    #[test]
    fn status_texts_have_the_prefix_and_fit() {
        assert_eq!(
            status_text(Verdict::Go, 0, 0.4213).as_str(),
            "PERCH GO inside-funnel V=0.421"
        );
        assert_eq!(
            status_text(Verdict::NoGo, 1, -1.7345).as_str(),
            "PERCH NOGO outside-level V=-1.735"
        );
        assert_eq!(
            status_text(Verdict::NoGo, 3, f64::NAN).as_str(),
            "PERCH NOGO stale-attitude V=nan"
        );
        for r in every_reason() {
            let t = status_text(Verdict::NoGo, r.code(), 123_456.789);
            assert!(t.starts_with("PERCH NOGO "), "{t}");
            assert!(t.contains(r.name()), "{t}");
            assert!(t.len() <= 50);
        }
    }

    #[test]
    fn severities_are_chosen_per_decision() {
        use DecisionKind::{ContactVerdict, EarlyGoAround};
        let sev = |k, v| severity_of(k, v) as u8;
        // MAVLink severities: lower is worse. QGroundControl speaks <= NOTICE (5) and pops
        // up <= ERROR (3).
        assert_eq!(sev(Some(ContactVerdict), Verdict::NoGo), 3);
        assert!(sev(Some(EarlyGoAround), Verdict::NoGo) <= 4);
        assert!(sev(Some(ContactVerdict), Verdict::Go) <= 5);
        assert!(sev(None, Verdict::NoGo) <= 4);
        assert_eq!(sev(None, Verdict::Go), 6);
        let m = status_message(Some(ContactVerdict), Verdict::NoGo, 1, 2.0);
        assert_eq!(m.severity, MavSeverity::MAV_SEVERITY_ERROR);
    }

    #[test]
    fn every_reason_code_has_its_name_and_other_numbers_have_none() {
        let reasons = every_reason();
        for r in reasons {
            assert_eq!(Reason::name_of_code(r.code()), Some(r.name()), "{r:?}");
            assert_ne!(r.name(), "unknown");
        }
        for code in -5..300 {
            let named = Reason::name_of_code(code).is_some();
            assert_eq!(
                named,
                reasons.iter().any(|r| r.code() == code) || {
                    // codes of the barrier indices between the first and the last
                    (BARRIER_CODE_BASE..BARRIER_CODE_BASE + MAX_BARRIERS as i32).contains(&code)
                        || (PREDICTED_BARRIER_CODE_BASE
                            ..PREDICTED_BARRIER_CODE_BASE + MAX_BARRIERS as i32)
                            .contains(&code)
                },
                "code {code}"
            );
        }
        assert_eq!(Reason::name_of_code(12), Some("barrier"));
        assert_eq!(Reason::name_of_code(21), Some("predicted-barrier"));
        assert_eq!(Reason::name_of_code(99), None);
    }
}
