//! MAVLink -> [`Input`]: the six messages the supervisor uses, reduced to the fields it
//! judges with. The attitude comes as `ATTITUDE_QUATERNION` or as `ATTITUDE` (Euler angles,
//! what ArduPilot streams by default), both mapped to the same quaternion input.
//!
//! A pure mapping from a CRC-valid frame (or a decoded message) to one input. It never judges
//! staleness or plausibility (the supervisor does), never keeps state, never panics: a payload
//! that does not parse is a [`ParserError`], any other message is `None`.

use mavlink::dialects::common::{
    ATTITUDE_DATA, ATTITUDE_QUATERNION_DATA, DISTANCE_SENSOR_DATA, EXTENDED_SYS_STATE_DATA,
    HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA, MavLandedState, MavMessage, MavSensorOrientation,
};
use mavlink::error::ParserError;
use mavlink::{MavlinkVersion, MessageData};

use crate::decoder::RawFrame;

/// `EXTENDED_SYS_STATE.landed_state`, as the supervisor uses it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LandedState {
    /// MAV_LANDED_STATE_UNDEFINED.
    Undefined,
    /// MAV_LANDED_STATE_ON_GROUND: from the instant of wall contact.
    OnGround,
    /// MAV_LANDED_STATE_IN_AIR.
    InAir,
    /// MAV_LANDED_STATE_TAKEOFF.
    Takeoff,
    /// MAV_LANDED_STATE_LANDING: final approach.
    Landing,
}

impl LandedState {
    /// In the air (IN_AIR, TAKEOFF or LANDING).
    pub(crate) fn airborne(self) -> bool {
        matches!(self, Self::InAir | Self::Takeoff | Self::Landing)
    }
}

impl From<MavLandedState> for LandedState {
    fn from(s: MavLandedState) -> Self {
        match s {
            MavLandedState::MAV_LANDED_STATE_ON_GROUND => Self::OnGround,
            MavLandedState::MAV_LANDED_STATE_IN_AIR => Self::InAir,
            MavLandedState::MAV_LANDED_STATE_TAKEOFF => Self::Takeoff,
            MavLandedState::MAV_LANDED_STATE_LANDING => Self::Landing,
            MavLandedState::MAV_LANDED_STATE_UNDEFINED => Self::Undefined,
        }
    }
}

/// One decoded telemetry input (the fields of the MAVLink messages the supervisor uses).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Input {
    /// ATTITUDE_QUATERNION: `[q1, q2, q3, q4]` = `[w, x, y, z]` (body FRD → NED) and body
    /// rates `[rollspeed, pitchspeed, yawspeed]` (rad/s); or ATTITUDE, its Euler angles turned
    /// into that quaternion ([`quaternion_of_euler`]).
    Attitude {
        /// Quaternion `[w, x, y, z]`.
        quaternion: [f32; 4],
        /// Body rates `[p, q, r]`, rad/s.
        body_rates_rad_s: [f32; 3],
    },
    /// EXTENDED_SYS_STATE.landed_state.
    Landed(LandedState),
    /// DISTANCE_SENSOR (forward-facing, orientation ROTATION_NONE), centimetres.
    Range {
        /// current_distance, cm.
        current_cm: u16,
        /// min_distance, cm.
        min_cm: u16,
        /// max_distance, cm.
        max_cm: u16,
    },
    /// LOCAL_POSITION_NED velocity, m/s.
    Velocity {
        /// vx (north), m/s.
        north_mps: f32,
        /// vy (east), m/s.
        east_mps: f32,
        /// vz (down), m/s.
        down_mps: f32,
    },
    /// HEARTBEAT.
    Heartbeat,
    /// No message: only time passed (lets staleness be noticed).
    Tick,
}

/// The supervisor input carried by a CRC-valid frame, parsing only the six messages the
/// supervisor uses (each with its own `MessageData::deser`, so the firmware does not link a
/// parser for the whole dialect). `Ok(None)` for any other message.
pub fn input_from_frame(frame: &RawFrame<'_>) -> Result<Option<Input>, ParserError> {
    let v = MavlinkVersion::V2;
    let p = frame.payload;
    let msg = match frame.message_id {
        ATTITUDE_QUATERNION_DATA::ID => {
            MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA::deser(v, p)?)
        }
        ATTITUDE_DATA::ID => MavMessage::ATTITUDE(ATTITUDE_DATA::deser(v, p)?),
        EXTENDED_SYS_STATE_DATA::ID => {
            MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA::deser(v, p)?)
        }
        DISTANCE_SENSOR_DATA::ID => MavMessage::DISTANCE_SENSOR(DISTANCE_SENSOR_DATA::deser(v, p)?),
        LOCAL_POSITION_NED_DATA::ID => {
            MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA::deser(v, p)?)
        }
        HEARTBEAT_DATA::ID => MavMessage::HEARTBEAT(HEARTBEAT_DATA::deser(v, p)?),
        _ => return Ok(None),
    };
    Ok(input_from_message(&msg))
}

/// The supervisor input carried by a decoded message, if it uses that message.
pub fn input_from_message(msg: &MavMessage) -> Option<Input> {
    match msg {
        MavMessage::ATTITUDE_QUATERNION(a) => Some(Input::Attitude {
            quaternion: [a.q1, a.q2, a.q3, a.q4],
            body_rates_rad_s: [a.rollspeed, a.pitchspeed, a.yawspeed],
        }),
        MavMessage::ATTITUDE(a) => Some(Input::Attitude {
            quaternion: quaternion_of_euler(a.roll, a.pitch, a.yaw),
            body_rates_rad_s: [a.rollspeed, a.pitchspeed, a.yawspeed],
        }),
        MavMessage::EXTENDED_SYS_STATE(s) => Some(Input::Landed(s.landed_state.into())),
        MavMessage::DISTANCE_SENSOR(d)
            if d.orientation == MavSensorOrientation::MAV_SENSOR_ROTATION_NONE =>
        {
            Some(Input::Range {
                current_cm: d.current_distance,
                min_cm: d.min_distance,
                max_cm: d.max_distance,
            })
        }
        MavMessage::LOCAL_POSITION_NED(p) => Some(Input::Velocity {
            north_mps: p.vx,
            east_mps: p.vy,
            down_mps: p.vz,
        }),
        MavMessage::HEARTBEAT(_) => Some(Input::Heartbeat),
        _ => None,
    }
}

/// The message ids that carry an attitude sample (`ATTITUDE_QUATERNION`, `ATTITUDE`).
pub fn is_attitude_message(message_id: u32) -> bool {
    message_id == ATTITUDE_QUATERNION_DATA::ID || message_id == ATTITUDE_DATA::ID
}

/// The quaternion `[w, x, y, z]` (body FRD → NED) of MAVLink's `ATTITUDE` Euler angles (rad):
/// yaw ψ about down, then pitch θ about the new right axis, then roll φ about forward
/// (q = q_z(ψ) · q_y(θ) · q_x(φ)). Computed in f64; a non-finite angle gives a non-finite
/// quaternion, which the supervisor refuses as it refuses any invalid attitude.
///
/// ATTITUDE keeps the pitch within ±90°: a nose past the vertical (q_A > 90° when perching)
/// arrives as roll 180°, pitch 180° − θ and yaw ψ + 180°, which is the same rotation, so the
/// same quaternion up to sign.
pub fn quaternion_of_euler(roll_rad: f32, pitch_rad: f32, yaw_rad: f32) -> [f32; 4] {
    let (sr, cr) = half_sin_cos(roll_rad);
    let (sp, cp) = half_sin_cos(pitch_rad);
    let (sy, cy) = half_sin_cos(yaw_rad);
    [
        (cr * cp * cy + sr * sp * sy) as f32,
        (sr * cp * cy - cr * sp * sy) as f32,
        (cr * sp * cy + sr * cp * sy) as f32,
        (cr * cp * sy - sr * sp * cy) as f32,
    ]
}

fn half_sin_cos(angle_rad: f32) -> (f64, f64) {
    let half = f64::from(angle_rad) / 2.0;
    (libm::sin(half), libm::cos(half))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_frames::{frame_bytes, yaw_pitch_quaternion};

    fn same_rotation(a: [f32; 4], b: [f32; 4]) -> bool {
        let dot: f32 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
        (dot.abs() - 1.0).abs() < 1e-5
    }

    #[test]
    fn euler_angles_give_the_quaternion_of_the_same_rotation() {
        for yaw_deg in [-160.0f64, 0.0, 35.0] {
            for pitch_deg in [-30.0f64, 0.0, 45.0, 89.0] {
                let q = quaternion_of_euler(
                    0.0,
                    pitch_deg.to_radians() as f32,
                    yaw_deg.to_radians() as f32,
                );
                let want = yaw_pitch_quaternion(yaw_deg.to_radians(), pitch_deg.to_radians());
                assert!(
                    same_rotation(q, want),
                    "{yaw_deg} {pitch_deg}: {q:?} {want:?}"
                );
            }
        }
        // The nose past the vertical, as ATTITUDE reports it: roll 180°, pitch 180° − 97°,
        // yaw + 180°.
        let q = quaternion_of_euler(
            180f32.to_radians(),
            83f32.to_radians(),
            (20f32 + 180.0).to_radians(),
        );
        let want = yaw_pitch_quaternion(20f64.to_radians(), 97f64.to_radians());
        assert!(same_rotation(q, want), "{q:?} {want:?}");
        // A non-finite angle gives a non-finite quaternion (refused downstream).
        assert!(
            quaternion_of_euler(f32::NAN, 0.0, 0.0)
                .iter()
                .any(|v| !v.is_finite())
        );
    }

    #[test]
    fn an_attitude_frame_is_the_same_input_as_its_quaternion_frame() {
        let euler = ATTITUDE_DATA {
            time_boot_ms: 10,
            roll: 180f32.to_radians(),
            pitch: 80f32.to_radians(),
            yaw: 180f32.to_radians(),
            rollspeed: 0.25,
            pitchspeed: -1.5,
            yawspeed: 0.125,
        };
        let bytes = frame_bytes(3, &MavMessage::ATTITUDE(euler));
        let mut decoder = crate::decoder::FrameDecoder::new();
        let mut got = None;
        decoder.push(&bytes, |f| {
            assert!(is_attitude_message(f.message_id));
            got = Some(input_from_frame(&f));
        });
        let Some(Ok(Some(Input::Attitude {
            quaternion,
            body_rates_rad_s,
        }))) = got
        else {
            panic!("{got:?}")
        };
        assert_eq!(body_rates_rad_s, [0.25, -1.5, 0.125]);
        let want = yaw_pitch_quaternion(0.0, 100f64.to_radians());
        assert!(same_rotation(quaternion, want), "{quaternion:?} {want:?}");
        assert!(!is_attitude_message(HEARTBEAT_DATA::ID));
    }
}
