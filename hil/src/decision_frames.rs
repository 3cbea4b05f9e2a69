//! Decisions as standard MAVLink a ground station shows without a custom dialect, for the
//! `.tlog`: the recorder writes every decision record as the frames the firmware would send
//! (`STATUSTEXT "PERCH GO|NOGO <reason> V=…"`, `NAMED_VALUE_INT "PERCH_VRD"`,
//! `NAMED_VALUE_FLOAT "PERCH_V"`, and `COMMAND_LONG MAV_CMD_DO_GO_AROUND` before an early
//! NO-GO), from its own component, and `replay` reads them back.
//!
//! The text and the names are the firmware's ([`perch_firmware::decision`]); this module never
//! decides anything and never reads a decision out of telemetry frames (only frames from
//! [`DECISION_COMPONENT_ID`] are decision frames).

use core::fmt::Write;

use mavlink::dialects::common::{MavCmd, MavMessage, STATUSTEXT_DATA};
use mavlink::{MAVLinkV2MessageRaw, MavHeader, Message};
use perch_firmware::decision::{
    STATUS_PREFIX, V_NAME, VERDICT_NAME, go_around_command, severity_of, status_message, v_message,
    verdict_message, verdict_value,
};

use crate::reason;
use crate::wire::{DecisionEvent, DecisionRecord, DecisionSource, Verdict};

/// Component id of the supervisor's decision frames: MAV_COMP_ID_ONBOARD_COMPUTER.
pub const DECISION_COMPONENT_ID: u8 = 191;
/// System id of the decision frames (the vehicle's).
pub const DECISION_SYSTEM_ID: u8 = 1;

/// The MAVLink v2 frames of one decision record, sequence numbers from `*sequence` on.
pub fn frames_of(rec: &DecisionRecord, sequence: &mut u8) -> Vec<Vec<u8>> {
    frames_for(rec, DECISION_SYSTEM_ID, (DECISION_SYSTEM_ID, 1), sequence)
}

/// The MAVLink v2 frames of one decision record from `system_id` (component
/// [`DECISION_COMPONENT_ID`]), an early go-around addressed to `autopilot` (system,
/// component), sequence numbers from `*sequence` on.
pub fn frames_for(
    rec: &DecisionRecord,
    system_id: u8,
    autopilot: (u8, u8),
    sequence: &mut u8,
) -> Vec<Vec<u8>> {
    let verdict = match rec.verdict() {
        Verdict::Go => perch_firmware::Verdict::Go,
        Verdict::NoGo => perch_firmware::Verdict::NoGo,
    };
    let code = i32::from(rec.reason);
    let mut msgs = Vec::with_capacity(4);
    if rec.event() == DecisionEvent::EarlyGoAround {
        msgs.push(MavMessage::COMMAND_LONG(go_around_command(
            autopilot.0,
            autopilot.1,
        )));
    }
    msgs.push(MavMessage::NAMED_VALUE_INT(verdict_message(
        0,
        verdict_value(verdict, code),
    )));
    let kind = match rec.event() {
        DecisionEvent::EarlyGoAround => Some(perch_firmware::DecisionKind::EarlyGoAround),
        DecisionEvent::ContactVerdict => Some(perch_firmware::DecisionKind::ContactVerdict),
        DecisionEvent::Status | DecisionEvent::Watchdog => None,
    };
    if rec.source() == DecisionSource::Watchdog {
        // A host's watchdog NO-GO: no box, no V, and a reason the firmware has no name for.
        msgs.push(MavMessage::NAMED_VALUE_FLOAT(v_message(0, f64::NAN)));
        let mut text: heapless::String<50> = heapless::String::new();
        let _ = write!(
            text,
            "{STATUS_PREFIX}NOGO {} V=nan",
            reason::name(rec.reason)
        );
        msgs.push(MavMessage::STATUSTEXT(STATUSTEXT_DATA {
            severity: severity_of(None, perch_firmware::Verdict::NoGo),
            text: mavlink::types::CharArray::from(text.as_str()),
        }));
    } else {
        msgs.push(MavMessage::NAMED_VALUE_FLOAT(v_message(0, rec.v_upper)));
        msgs.push(MavMessage::STATUSTEXT(status_message(
            kind,
            verdict,
            code,
            rec.v_upper,
        )));
    }
    msgs.iter()
        .map(|m| {
            let mut raw = MAVLinkV2MessageRaw::new();
            raw.serialize_message(
                MavHeader {
                    system_id: u32::from(system_id),
                    component_id: DECISION_COMPONENT_ID,
                    sequence: *sequence,
                },
                m,
            );
            *sequence = sequence.wrapping_add(1);
            raw.raw_bytes().to_vec()
        })
        .collect()
}

/// A frame from the decision component (by its header; the CRC is not checked here).
pub fn is_decision_frame(frame: &[u8]) -> bool {
    frame.first() == Some(&0xFD) && frame.get(6) == Some(&DECISION_COMPONENT_ID)
}

/// One decision as read back from a log.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RecordedDecision {
    /// Log timestamp (µs).
    pub time_us: u64,
    /// The STATUSTEXT.
    pub text: String,
    /// PERCH_VRD: +1 GO, −code NO-GO.
    pub verdict_value: i32,
    /// PERCH_V (sup V over the judged box).
    pub v_upper: f32,
    /// A go-around command came with it.
    pub go_around: bool,
}

/// Reads the decisions back from a log's decision frames (in order); frames that do not parse
/// are skipped. A decision is complete at its STATUSTEXT (the last frame of each).
pub fn read_back(frames: &[(u64, Vec<u8>)]) -> Vec<RecordedDecision> {
    let mut out = Vec::new();
    let mut current = RecordedDecision {
        time_us: 0,
        text: String::new(),
        verdict_value: 0,
        v_upper: f32::NAN,
        go_around: false,
    };
    for (t, bytes) in frames {
        let mut raw = MAVLinkV2MessageRaw::new();
        let Some(dst) = raw.as_mut_slice().get_mut(..bytes.len()) else {
            continue;
        };
        dst.copy_from_slice(bytes);
        if !raw.has_valid_crc::<MavMessage>() {
            continue;
        }
        let Ok(msg) =
            MavMessage::parse(mavlink::MavlinkVersion::V2, raw.message_id(), raw.payload())
        else {
            continue;
        };
        let text_of = |c: &[u8]| String::from_utf8_lossy(c).trim_end_matches('\0').to_owned();
        match msg {
            MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_DO_GO_AROUND => {
                current.go_around = true
            }
            MavMessage::NAMED_VALUE_INT(v) if text_of(&v.name[..]) == VERDICT_NAME => {
                current.verdict_value = v.value
            }
            MavMessage::NAMED_VALUE_FLOAT(v) if text_of(&v.name[..]) == V_NAME => {
                current.v_upper = v.value
            }
            MavMessage::STATUSTEXT(s) => {
                current.time_us = *t;
                current.text = text_of(&s.text[..]);
                out.push(current.clone());
                current.go_around = false;
            }
            _ => {}
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decision_records_round_trip_through_frames() {
        let mut early = DecisionRecord::empty();
        early.event = crate::wire::event_code::EARLY_GO_AROUND;
        early.verdict = 0;
        early.reason = 2;
        early.v_upper = 1.5;
        let mut go = DecisionRecord::empty();
        go.event = crate::wire::event_code::CONTACT_VERDICT;
        go.verdict = 1;
        go.reason = 0;
        go.v_upper = 0.25;
        let mut seq = 250u8;
        let mut frames = Vec::new();
        for (t, r) in [(10u64, early), (20, go)] {
            for f in frames_of(&r, &mut seq) {
                assert!(is_decision_frame(&f));
                frames.push((t, f));
            }
        }
        assert_eq!(frames.len(), 7);
        let back = read_back(&frames);
        assert_eq!(back.len(), 2);
        assert_eq!(back[0].text, "PERCH NOGO predicted-outside-level V=1.500");
        assert_eq!(back[0].verdict_value, -2);
        assert!(back[0].go_around);
        assert_eq!(back[1].text, "PERCH GO inside-funnel V=0.250");
        assert_eq!((back[1].verdict_value, back[1].time_us), (1, 20));
        assert!(!back[1].go_around);
    }
}
