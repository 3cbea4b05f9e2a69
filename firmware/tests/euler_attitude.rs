//! ArduPilot's default attitude stream: the supervisor decides on `ATTITUDE` (Euler angles)
//! frames exactly as on the `ATTITUDE_QUATERNION` frames of the same rotation, a nose past the
//! vertical included (roll 180°, pitch 180° − q_A, yaw + 180°).
#![allow(clippy::unwrap_used, clippy::indexing_slicing)]

#[path = "../src/test_frames.rs"]
mod test_frames;

use mavlink::dialects::common::{ATTITUDE_DATA, MavLandedState, MavMessage};
use perch_firmware::perch_shared::funnel::signature::Trust;
use perch_firmware::perch_shared::funnel::{MAX_ENCODED_LEN, example};
use perch_firmware::{Decision, Reason, Supervisor, SupervisorConfig, Verdict};
use test_frames::*;

const DEG: f64 = std::f64::consts::PI / 180.0;

fn supervisor() -> Supervisor {
    let f = example::ellipse_with_nose_barrier().unwrap();
    let mut buf = vec![0u8; MAX_ENCODED_LEN];
    let n = f.encode(&mut buf).unwrap();
    let config = SupervisorConfig {
        artifact_trust: Trust::none().allowing_unsigned(),
        ..SupervisorConfig::default()
    };
    Supervisor::new(config, &buf[..n])
}

/// ATTITUDE of pitch `q_deg` from the wall-normal horizontal (wall heading 0), as an autopilot
/// reports it: within ±90° of pitch.
fn euler_msg(q_deg: f64, rate_deg_s: f64) -> MavMessage {
    let (roll, pitch, yaw) = if q_deg > 90.0 {
        (180.0, 180.0 - q_deg, 180.0)
    } else {
        (0.0, q_deg, 0.0)
    };
    MavMessage::ATTITUDE(ATTITUDE_DATA {
        time_boot_ms: 0,
        roll: (roll * DEG) as f32,
        pitch: (pitch * DEG) as f32,
        yaw: (yaw * DEG) as f32,
        rollspeed: 0.0,
        pitchspeed: (rate_deg_s * DEG) as f32,
        yawspeed: 0.0,
    })
}

/// Heartbeat, LANDING, 20 attitude frames at 200 Hz gliding into (q, q̇) at 100 ms, then
/// ON_GROUND: the contact verdict.
fn touchdown(q_deg: f64, rate_deg_s: f64, euler: bool) -> Decision {
    let mut s = supervisor();
    let mut seq = 0u8;
    let mut next = || {
        seq = seq.wrapping_add(1);
        seq
    };
    assert!(
        s.push_bytes(&frame_bytes(next(), &heartbeat_msg()), 0)
            .is_none()
    );
    let landing = landed_msg(MavLandedState::MAV_LANDED_STATE_LANDING);
    assert!(s.push_bytes(&frame_bytes(next(), &landing), 0).is_none());
    for k in 1..=20u64 {
        let t = k as f64 * 0.005 - 0.1;
        let q = q_deg + rate_deg_s * t;
        let msg = if euler {
            euler_msg(q, rate_deg_s)
        } else {
            attitude_msg(q * DEG, rate_deg_s * DEG)
        };
        assert!(
            s.push_bytes(&frame_bytes(next(), &msg), k * 5_000)
                .is_none()
        );
    }
    let ground = landed_msg(MavLandedState::MAV_LANDED_STATE_ON_GROUND);
    s.push_bytes(&frame_bytes(next(), &ground), 105_000)
        .expect("contact verdict")
}

#[test]
fn euler_attitude_frames_decide_as_quaternion_frames() {
    // Inside the example funnel, past the vertical; then far outside it.
    for (q, qd, want) in [(97.0, 0.0, Verdict::Go), (120.0, -80.0, Verdict::NoGo)] {
        let e = touchdown(q, qd, true);
        let w = touchdown(q, qd, false);
        assert_eq!(e.verdict, want, "{q} {qd}: {:?}", e.reason);
        assert_eq!((e.verdict, e.reason, e.kind), (w.verdict, w.reason, w.kind));
        assert!(
            (e.state.q_a_rad - w.state.q_a_rad).abs() < 1e-5,
            "{e:?} {w:?}"
        );
        assert!((e.state.q_a_dot_rad_s - w.state.q_a_dot_rad_s).abs() < 1e-4);
        if want == Verdict::Go {
            assert_eq!(e.reason, Reason::InsideFunnel);
            assert!((e.state.q_a_rad - q * DEG).abs() < 1e-3);
        }
    }
}
