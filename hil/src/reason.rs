//! Reason codes on the wire and their names. A decision record carries the firmware's stable
//! `Reason::code()` (0..=9, barriers from 10, predicted barriers from 20, 30, 31 and 32: see
//! `perch_firmware::Reason`) or one of the codes the host adds (≥ 200, below). Firmware codes
//! are named by the firmware's own table (`Reason::name_of_code`); this module names only the
//! host's codes and never keeps a copy of the firmware's.
//!
//! Only [`INSIDE_FUNNEL`] goes with a GO.

/// GO: the whole judged box is inside the funnel.
pub const INSIDE_FUNNEL: u8 = 0;
/// First host code: firmware codes are below it.
pub const WATCHDOG_BASE: u8 = 200;
/// Watchdog: no frame for longer than the staleness bound.
pub const WATCHDOG_STALE: u8 = 200;
/// Watchdog: the telemetry publisher's process died (its node was found dead).
pub const WATCHDOG_PUBLISHER_DEAD: u8 = 201;
/// A flight that was scored without any decision (no contact verdict, no early NO-GO): NO-GO.
/// Only flight reports carry it, never the wire.
pub const NO_CONTACT_VERDICT: u8 = 253;
/// A status record with no decision yet in this session.
pub const NO_DECISION: u8 = 254;
/// A firmware code outside the range the wire carries.
pub const UNKNOWN: u8 = 255;

/// The name of a reason code: the firmware's kebab-case name for its codes, `stale`,
/// `publisher-dead`, `no-contact-verdict` and `no-decision` for the host's, `unknown` for any
/// other number.
pub fn name(code: u8) -> &'static str {
    match code {
        WATCHDOG_STALE => "stale",
        WATCHDOG_PUBLISHER_DEAD => "publisher-dead",
        NO_CONTACT_VERDICT => "no-contact-verdict",
        NO_DECISION => "no-decision",
        c if c < WATCHDOG_BASE => {
            perch_firmware::Reason::name_of_code(i32::from(c)).unwrap_or("unknown")
        }
        _ => "unknown",
    }
}

/// A reason code as reports carry it (a flight's scored decision): the code itself, written
/// as its name ([`name`]) so the files read as before. Read back from a name, it is the
/// lowest code of that name: the name of every barrier code is `barrier`, so a file keeps the
/// kind of reason, not the barrier's index.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Code(pub u8);

/// What a NO-GO reason says about the judged box, for grouping decisions (plots).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// GO: the box is inside the funnel.
    Inside,
    /// The box reaches beyond the certified level of V.
    OutsideLevel,
    /// The box crosses a barrier.
    Barrier,
    /// The attitude samples do not follow the declared sensor model.
    SensorMismatch,
    /// Any other reason.
    Other,
}

impl Code {
    /// Its name ([`name`]).
    pub fn name(self) -> &'static str {
        name(self.0)
    }

    /// The lowest code named `text`, if any.
    pub fn from_name(text: &str) -> Option<Code> {
        (0..=u8::MAX).map(Code).find(|c| c.name() == text)
    }

    /// What the reason says about the judged box, from the firmware's own codes.
    pub fn kind(self) -> Kind {
        use perch_firmware::Reason;
        use perch_firmware::decision::BARRIER_CODE_BASE;
        use perch_shared::funnel::MAX_BARRIERS;
        let code = i32::from(self.0);
        let barriers = BARRIER_CODE_BASE..BARRIER_CODE_BASE + MAX_BARRIERS as i32;
        if self.0 >= WATCHDOG_BASE {
            Kind::Other
        } else if code == Reason::InsideFunnel.code() {
            Kind::Inside
        } else if code == Reason::OutsideLevel.code() {
            Kind::OutsideLevel
        } else if barriers.contains(&code) {
            Kind::Barrier
        } else if code == Reason::SensorMismatch.code() {
            Kind::SensorMismatch
        } else {
            Kind::Other
        }
    }
}

impl std::fmt::Display for Code {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl serde::Serialize for Code {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl<'de> serde::Deserialize<'de> for Code {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let text = String::deserialize(d)?;
        Code::from_name(&text).ok_or_else(|| {
            serde::de::Error::invalid_value(serde::de::Unexpected::Str(&text), &"a reason name")
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reason_names_cover_the_firmware_codes() {
        for (code, reason_name) in [
            (0, "inside-funnel"),
            (1, "outside-level"),
            (2, "predicted-outside-level"),
            (3, "stale-attitude"),
            (7, "invalid-timing"),
            (12, "barrier"),
            (21, "predicted-barrier"),
            (30, "outside-kinematic-range"),
            (31, "predicted-outside-kinematic-range"),
            (32, "sensor-mismatch"),
            (200, "stale"),
            (201, "publisher-dead"),
            (253, "no-contact-verdict"),
            (254, "no-decision"),
            (99, "unknown"),
        ] {
            assert_eq!(name(code), reason_name);
        }
    }

    /// A code is written as its name and read back as the lowest code of that name; its kind
    /// follows the firmware's codes.
    #[test]
    fn codes_round_trip_through_their_names() {
        for code in 0..=u8::MAX {
            let c = Code(code);
            let text = serde_json::to_string(&c).unwrap();
            assert_eq!(text, format!("\"{}\"", name(code)));
            let back: Code = serde_json::from_str(&text).unwrap();
            assert_eq!(back.name(), c.name());
            assert!(back.0 <= code);
        }
        assert_eq!(Code::from_name("barrier"), Some(Code(10)));
        assert_eq!(Code(12).kind(), Kind::Barrier);
        assert_eq!(Code(0).kind(), Kind::Inside);
        assert_eq!(Code(1).kind(), Kind::OutsideLevel);
        assert_eq!(Code(32).kind(), Kind::SensorMismatch);
        assert_eq!(Code(22).kind(), Kind::Other);
        assert_eq!(Code(NO_CONTACT_VERDICT).kind(), Kind::Other);
        assert!(serde_json::from_str::<Code>("\"no-such-reason\"").is_err());
    }
}
