//! Test helpers: MAVLink v2 frames built with the mavlink crate's own writer
//! (`MAVLinkV2MessageRaw::serialize_message`), and a golden frame computed independently.
#![allow(dead_code, missing_docs, clippy::unwrap_used, clippy::indexing_slicing)]

extern crate std;
use std::vec::Vec;

use mavlink::dialects::common::*;
use mavlink::{MAVLinkV2MessageRaw, MavHeader};

/// HEARTBEAT, sys 1 comp 1 seq 0, FIXED_WING / PX4 / base_mode 0x81 / ACTIVE / version 3;
/// CRC computed by hand (CRC-16/MCRF4XX over bytes 1.. plus CRC_EXTRA 50) in Python.
pub const GOLDEN_HEARTBEAT: &[u8] = &[
    0xFD, 0x09, 0x00, 0x00, 0x00, 0x01, 0x01, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x01, 0x0C,
    0x81, 0x04, 0x03, 0x1E, 0x80,
];

/// ATTITUDE_QUATERNION (id 31, CRC_EXTRA 246), sys 1 comp 1 seq 7: time_boot_ms 123456,
/// q = (0.75, 0, 0.625, −0.25), rates (0.125, −1.5, 0.5); packed with Python `struct` and
/// CRC-16/MCRF4XX by hand.
pub const GOLDEN_ATTITUDE: &[u8] = &[
    0xFD, 0x20, 0x00, 0x00, 0x07, 0x01, 0x01, 0x1F, 0x00, 0x00, 0x40, 0xE2, 0x01, 0x00, 0x00, 0x00,
    0x40, 0x3F, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x20, 0x3F, 0x00, 0x00, 0x80, 0xBE, 0x00, 0x00,
    0x00, 0x3E, 0x00, 0x00, 0xC0, 0xBF, 0x00, 0x00, 0x00, 0x3F, 0x98, 0x94,
];

/// LOCAL_POSITION_NED (id 32, CRC_EXTRA 185), seq 8: time 1000, x 1.5, y −2, z −10, vx 5,
/// vy 0.25, vz 0 — so the last four payload bytes are zero and MAVLink 2 truncates them
/// (payload length 24, not 28).
pub const GOLDEN_LOCAL_POSITION: &[u8] = &[
    0xFD, 0x18, 0x00, 0x00, 0x08, 0x01, 0x01, 0x20, 0x00, 0x00, 0xE8, 0x03, 0x00, 0x00, 0x00, 0x00,
    0xC0, 0x3F, 0x00, 0x00, 0x00, 0xC0, 0x00, 0x00, 0x20, 0xC1, 0x00, 0x00, 0xA0, 0x40, 0x00, 0x00,
    0x80, 0x3E, 0x4C, 0x07,
];

/// EXTENDED_SYS_STATE (id 245, CRC_EXTRA 130), seq 9: VTOL undefined, landed ON_GROUND.
pub const GOLDEN_ON_GROUND: &[u8] = &[
    0xFD, 0x02, 0x00, 0x00, 0x09, 0x01, 0x01, 0xF5, 0x00, 0x00, 0x00, 0x01, 0x21, 0xDB,
];

pub fn frame_bytes_from(system_id: u8, seq: u8, msg: &MavMessage) -> Vec<u8> {
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message(
        MavHeader {
            system_id: u32::from(system_id),
            component_id: 1,
            sequence: seq,
        },
        msg,
    );
    raw.raw_bytes().to_vec()
}

pub fn frame_bytes(seq: u8, msg: &MavMessage) -> Vec<u8> {
    frame_bytes_from(1, seq, msg)
}

/// Quaternion [w, x, y, z] for yaw ψ then pitch θ (any θ, also beyond 90°), roll 0.
pub fn yaw_pitch_quaternion(yaw_rad: f64, pitch_rad: f64) -> [f32; 4] {
    let (cy, sy) = ((yaw_rad / 2.0).cos(), (yaw_rad / 2.0).sin());
    let (cp, sp) = ((pitch_rad / 2.0).cos(), (pitch_rad / 2.0).sin());
    // q_yaw ⊗ q_pitch = (cy, 0, 0, sy) ⊗ (cp, 0, sp, 0)
    [
        (cy * cp) as f32,
        (-sy * sp) as f32,
        (cy * sp) as f32,
        (sy * cp) as f32,
    ]
}

pub fn attitude_msg(pitch_rad: f64, pitch_rate_rad_s: f64) -> MavMessage {
    let q = yaw_pitch_quaternion(0.0, pitch_rad);
    MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA {
        time_boot_ms: 0,
        q1: q[0],
        q2: q[1],
        q3: q[2],
        q4: q[3],
        rollspeed: 0.0,
        pitchspeed: pitch_rate_rad_s as f32,
        yawspeed: 0.0,
    })
}

pub fn heartbeat_msg() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_FIXED_WING,
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        base_mode: MavModeFlag::from_bits_truncate(0x81),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

pub fn landed_msg(s: MavLandedState) -> MavMessage {
    MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
        vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
        landed_state: s,
    })
}

pub fn range_msg(cm: u16) -> MavMessage {
    MavMessage::DISTANCE_SENSOR(DISTANCE_SENSOR_DATA {
        time_boot_ms: 0,
        min_distance: 5,
        max_distance: 1000,
        current_distance: cm,
        mavtype: MavDistanceSensor::MAV_DISTANCE_SENSOR_LASER,
        id: 0,
        orientation: MavSensorOrientation::MAV_SENSOR_ROTATION_NONE,
        covariance: 0,
    })
}

pub fn velocity_msg(north: f32) -> MavMessage {
    MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
        time_boot_ms: 0,
        x: 0.0,
        y: 0.0,
        z: 0.0,
        vx: north,
        vy: 0.0,
        vz: 0.0,
    })
}

/// Six frames of different types with garbage in between.
pub fn sample_stream() -> Vec<u8> {
    let mut s = Vec::new();
    s.extend_from_slice(GOLDEN_HEARTBEAT);
    s.extend_from_slice(&[0x11, 0x22]);
    s.extend(frame_bytes(1, &attitude_msg(1.2, 0.1)));
    s.extend(frame_bytes(
        2,
        &landed_msg(MavLandedState::MAV_LANDED_STATE_LANDING),
    ));
    s.push(0xFD); // a lone marker: a candidate that fails and is rescanned
    s.extend(frame_bytes(3, &range_msg(250)));
    s.extend(frame_bytes(4, &velocity_msg(5.0)));
    s.extend(frame_bytes(5, &attitude_msg(1.6, -0.2)));
    s
}
