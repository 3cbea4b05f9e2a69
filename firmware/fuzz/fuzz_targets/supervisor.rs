//! Fuzz the frame decoder and supervisor together.
//!
//! The input is a program: each op either pushes raw fuzzer bytes, or encodes a well-formed
//! MAVLink frame of one of the messages the supervisor uses (fields from the fuzzer, NaN and
//! extremes included), optionally corrupted, pushed in fuzzer-chosen chunks with a
//! fuzzer-chosen time step (occasionally backwards). Invariants checked on every decision:
//! never panic; a GO is only a contact verdict, with every corner and the centre of its
//! recorded state box inside the funnel by point evaluation; a GO's reason is InsideFunnel;
//! `verdict()` is GO only with a latched GO.
#![no_main]

use libfuzzer_sys::fuzz_target;
use perch_firmware::mavlink::dialects::common::*;
use perch_firmware::mavlink::{MAVLinkV2MessageRaw, MavHeader};
use perch_firmware::perch_shared::funnel::{Funnel, MAX_ENCODED_LEN, example};
use perch_firmware::{Decision, DecisionKind, Reason, Supervisor, SupervisorConfig, Verdict};

struct Bytes<'a>(&'a [u8]);

impl Bytes<'_> {
    fn u8(&mut self) -> Option<u8> {
        let (&b, rest) = self.0.split_first()?;
        self.0 = rest;
        Some(b)
    }
    fn u16(&mut self) -> Option<u16> {
        Some(u16::from_le_bytes([self.u8()?, self.u8()?]))
    }
    fn f32(&mut self) -> Option<f32> {
        Some(f32::from_le_bytes([self.u8()?, self.u8()?, self.u8()?, self.u8()?]))
    }
    /// A float that is usually in a meaningful range, sometimes raw bits (NaN, ∞, huge).
    fn value(&mut self, scale: f32) -> Option<f32> {
        let sel = self.u8()?;
        let raw = self.f32()?;
        Some(if sel < 200 { (f32::from(self.u8()?) / 127.5 - 1.0) * scale } else { raw })
    }
    fn take(&mut self, n: usize) -> &[u8] {
        let n = n.min(self.0.len());
        let (a, b) = self.0.split_at(n);
        self.0 = b;
        a
    }
}

fn frame(seq: u8, msg: &MavMessage) -> Vec<u8> {
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message(MavHeader { system_id: 1, component_id: 1, sequence: seq }, msg);
    raw.raw_bytes().to_vec()
}

fn message(b: &mut Bytes<'_>) -> Option<MavMessage> {
    Some(match b.u8()? % 5 {
        0 => {
            // Attitude around a perch: pitch 60..140° about y, with a fuzzed roll/yaw tilt.
            let pitch = 1.05 + (f64::from(b.u8()?) / 255.0) * 1.4;
            let tilt = (f64::from(b.u8()?) / 255.0 - 0.5) * 0.8;
            let (cp, sp) = ((pitch / 2.0).cos(), (pitch / 2.0).sin());
            let (ct, st) = ((tilt / 2.0).cos(), (tilt / 2.0).sin());
            let mut q = [(cp * ct) as f32, (cp * st) as f32, (sp * ct) as f32, (-sp * st) as f32];
            if b.u8()? > 240 {
                q[usize::from(b.u8()? % 4)] = b.f32()?;
            }
            MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA {
                time_boot_ms: 0,
                q1: q[0],
                q2: q[1],
                q3: q[2],
                q4: q[3],
                rollspeed: b.value(2.0)?,
                pitchspeed: b.value(3.0)?,
                yawspeed: b.value(2.0)?,
            })
        }
        1 => MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
            vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
            landed_state: match b.u8()? % 5 {
                0 => MavLandedState::MAV_LANDED_STATE_UNDEFINED,
                1 => MavLandedState::MAV_LANDED_STATE_ON_GROUND,
                2 => MavLandedState::MAV_LANDED_STATE_IN_AIR,
                3 => MavLandedState::MAV_LANDED_STATE_TAKEOFF,
                _ => MavLandedState::MAV_LANDED_STATE_LANDING,
            },
        }),
        2 => MavMessage::DISTANCE_SENSOR(DISTANCE_SENSOR_DATA {
            time_boot_ms: 0,
            min_distance: 5,
            max_distance: 1000,
            current_distance: b.u16()? % 1200,
            mavtype: MavDistanceSensor::MAV_DISTANCE_SENSOR_LASER,
            id: 0,
            orientation: MavSensorOrientation::MAV_SENSOR_ROTATION_NONE,
            covariance: 0,
        }),
        3 => MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
            time_boot_ms: 0,
            x: 0.0,
            y: 0.0,
            z: 0.0,
            vx: b.value(10.0)?,
            vy: b.value(3.0)?,
            vz: b.value(3.0)?,
        }),
        _ => MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_FIXED_WING,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        }),
    })
}

fn check(d: &Decision, funnel: &Funnel) {
    if d.verdict != Verdict::Go {
        return;
    }
    assert_eq!(d.kind, DecisionKind::ContactVerdict, "GO before contact: {d:?}");
    assert_eq!(d.reason, Reason::InsideFunnel, "{d:?}");
    let s = d.state;
    for (i, j) in [(0.0, 0.0), (-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0)] {
        // The recorded radius is rounded up: shrink by a hair to stay within the judged box.
        let x = [
            s.q_a_rad + i * s.q_a_radius_rad * (1.0 - 1e-9),
            s.q_a_dot_rad_s + j * s.q_a_dot_radius_rad_s * (1.0 - 1e-9),
        ];
        assert!(funnel.inside(x), "GO but {x:?} of the judged box is outside: {d:?}");
    }
    // `PERCH_FUZZ_REPORT_GO=1 cargo fuzz run supervisor corpus/supervisor -- -runs=0` lists the
    // GO decisions the corpus reaches (evidence that the GO path is fuzzed at all).
    if std::env::var_os("PERCH_FUZZ_REPORT_GO").is_some() {
        eprintln!("PERCH_FUZZ_GO q_A={:.2}deg q_A_dot={:.2}deg/s", s.q_a_rad.to_degrees(), s.q_a_dot_rad_s.to_degrees());
    }
}

fuzz_target!(|data: &[u8]| {
    let Ok(funnel) = example::ellipse_with_nose_barrier() else { return };
    let mut art = vec![0u8; MAX_ENCODED_LEN];
    let Ok(n) = funnel.encode(&mut art) else { return };
    // The example artifact is unsigned: development trust, so the decisions are fuzzed (the
    // default configuration refuses every artifact; the trust check is the host fuzz target
    // signed_artifact's).
    let config = SupervisorConfig {
        artifact_trust: perch_firmware::perch_shared::funnel::signature::Trust::none().allowing_unsigned(),
        ..SupervisorConfig::default()
    };
    let mut sup = Supervisor::new(config, &art[..n]);
    let mut b = Bytes(data);
    let mut now = 1_000_000u64;
    let mut seq = 0u8;
    while let Some(op) = b.u8() {
        let dt = u64::from(b.u8().unwrap_or(0)) * 100;
        now = if op & 0x80 != 0 && op & 0x40 != 0 && dt > 20_000 { now.saturating_sub(dt) } else { now + dt };
        let bytes = if op % 8 == 0 {
            let len = usize::from(b.u8().unwrap_or(0));
            b.take(len).to_vec()
        } else {
            let Some(msg) = message(&mut b) else { break };
            seq = seq.wrapping_add(1);
            let mut f = frame(seq, &msg);
            if op % 8 == 1 {
                // Corrupt one byte.
                let at = usize::from(b.u8().unwrap_or(0)) % f.len();
                f[at] ^= b.u8().unwrap_or(1) | 1;
            }
            f
        };
        let chunk = usize::from(b.u8().unwrap_or(255)).max(1);
        for c in bytes.chunks(chunk) {
            sup.push_bytes_with(c, now, |d| check(&d, &funnel));
        }
        if sup.verdict() == Verdict::Go {
            assert!(sup.latched().is_some_and(|d| d.verdict == Verdict::Go));
        }
    }
});
