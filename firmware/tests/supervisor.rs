//! The supervisor end to end: every NO-GO reason triggered, GO only inside, early go-around
//! from the prediction, MAVLink encoding of decisions, and a property test that no input
//! sequence yields GO unless the last trusted touchdown box is inside the funnel.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)]

#[path = "../src/test_frames.rs"]
mod test_frames;

use mavlink::dialects::common::{MavCmd, MavLandedState, MavMessage};
use perch_firmware::decoder::FrameDecoder;
use perch_firmware::perch_shared::funnel::signature::{self, Seal, Trust};
use perch_firmware::perch_shared::funnel::{
    Constraint, Funnel, FunnelError, MAX_ENCODED_LEN, example,
};
use perch_firmware::{
    DecisionKind, Input, LandedState, Phase, Reason, Supervisor, SupervisorConfig, Verdict,
};
use proptest::prelude::*;
use test_frames::*;

const DEG: f64 = std::f64::consts::PI / 180.0;

/// The test signing key (public: it signs only test artifacts).
const TEST_SECRET: [u8; 32] = [0x42; 32];

/// The canonical artifact followed by its seal by the test key.
fn signed(canonical: &[u8]) -> Vec<u8> {
    let mut out = canonical.to_vec();
    out.extend_from_slice(&Seal::sign(&TEST_SECRET, canonical).to_trailer());
    out
}

fn unsigned_artifact() -> Vec<u8> {
    let f = example::ellipse_with_nose_barrier().unwrap();
    let mut buf = vec![0u8; MAX_ENCODED_LEN];
    let n = f.encode(&mut buf).unwrap();
    buf.truncate(n);
    buf
}

/// The example artifact, signed by the test key.
fn artifact() -> Vec<u8> {
    signed(&unsigned_artifact())
}

/// The default configuration, trusting the test key.
fn config() -> SupervisorConfig {
    SupervisorConfig {
        artifact_trust: Trust::none()
            .with_key(&signature::public_key_of(&TEST_SECRET))
            .unwrap(),
        ..SupervisorConfig::default()
    }
}

/// The unsigned artifact with one bit flipped in the middle (its CRC fails).
fn corrupted_artifact() -> Vec<u8> {
    let mut bytes = unsigned_artifact();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x40;
    bytes
}

fn supervisor() -> Supervisor {
    Supervisor::new(config(), &artifact())
}

fn attitude(pitch_deg: f64, rate_deg_s: f64) -> Input {
    let q = yaw_pitch_quaternion(0.0, pitch_deg * DEG);
    Input::Attitude {
        quaternion: q,
        body_rates_rad_s: [0.0, (rate_deg_s * DEG) as f32, 0.0],
    }
}

/// Heartbeat, LANDING, then 20 attitude samples at 200 Hz of a constant-rate glide that
/// reaches `pitch_deg` at t = 100 ms; no range, so no prediction. Returns every decision.
fn approach(s: &mut Supervisor, pitch_deg: f64, rate_deg_s: f64) -> Vec<perch_firmware::Decision> {
    let mut out = Vec::new();
    out.extend(s.step(Input::Heartbeat, 0));
    out.extend(s.step(Input::Landed(LandedState::Landing), 0));
    for k in 1..=20u64 {
        let t = k as f64 * 0.005 - 0.1;
        out.extend(s.step(attitude(pitch_deg + rate_deg_s * t, rate_deg_s), k * 5_000));
    }
    out
}

fn contact(s: &mut Supervisor, now_us: u64) -> perch_firmware::Decision {
    s.step(Input::Landed(LandedState::OnGround), now_us)
        .expect("contact verdict")
}

#[test]
fn go_inside_the_funnel_end_to_end_over_bytes() {
    let mut s = supervisor();
    assert!(s.funnel_error().is_none());
    let mut stream = Vec::new();
    stream.extend(frame_bytes(0, &heartbeat_msg()));
    stream.extend(frame_bytes(
        1,
        &landed_msg(MavLandedState::MAV_LANDED_STATE_LANDING),
    ));
    for k in 0..10u8 {
        stream.extend(frame_bytes(2 + k, &attitude_msg(97.0 * DEG, 0.0)));
    }
    // Any chunking gives the same result (one chunk of everything would put every sample at
    // one instant, which no estimate can use). The bytes arrive at 10 µs each (an attitude frame
    // about every 0.5 ms: the estimator needs samples spread over time).
    for chunk in [1usize, 7, 64] {
        let mut s2 = supervisor();
        let mut decisions = Vec::new();
        let mut t = 0u64;
        for c in stream.chunks(chunk) {
            t += 10 * c.len() as u64;
            s2.push_bytes_with(c, t, |d| decisions.push(d));
        }
        assert!(decisions.is_empty(), "{decisions:?}");
        let d = s2
            .push_bytes(
                &frame_bytes(12, &landed_msg(MavLandedState::MAV_LANDED_STATE_ON_GROUND)),
                t + 5_000,
            )
            .unwrap();
        assert_eq!(
            (d.verdict, d.reason, d.kind),
            (
                Verdict::Go,
                Reason::InsideFunnel,
                DecisionKind::ContactVerdict
            )
        );
        assert!((d.state.q_a_rad - 97.0 * DEG).abs() < 1e-3);
        assert!(d.v_upper <= d.level && d.margins_lower[..2].iter().all(|m| *m >= 0.0));
        assert_eq!(s2.verdict(), Verdict::Go);
        assert_eq!(s2.phase(), Phase::Contact);
        assert_eq!(s2.counters().decoder.frames_ok, 13);
    }
    let _ = s.push_bytes(&stream, 0);
}

#[test]
fn outside_level() {
    let mut s = supervisor();
    assert!(approach(&mut s, 110.0, 0.0).is_empty());
    let d = contact(&mut s, 105_000);
    assert_eq!((d.verdict, d.reason), (Verdict::NoGo, Reason::OutsideLevel));
    assert!(d.v_upper > 1.0);
    assert_eq!(s.verdict(), Verdict::NoGo);
}

#[test]
fn nose_barrier_and_tail_barrier() {
    let mut s = supervisor();
    approach(&mut s, 89.0, 0.0);
    let d = contact(&mut s, 105_000);
    assert_eq!(
        d.reason,
        Reason::Barrier {
            index: 0,
            constraint: Constraint::Nose
        }
    );
    let mut s = supervisor();
    approach(&mut s, 97.0, 76.0);
    let d = contact(&mut s, 105_000);
    assert_eq!(
        d.reason,
        Reason::Barrier {
            index: 1,
            constraint: Constraint::Tail
        }
    );
}

#[test]
fn box_not_point_decides() {
    // 90.05°: the point is inside (q_A ≥ 90°), the estimated box (wider than ±0.05°) is not.
    let f = example::ellipse_with_nose_barrier().unwrap();
    assert!(f.inside([90.05 * DEG, 0.0]));
    let mut s = supervisor();
    approach(&mut s, 90.05, 0.0);
    let d = contact(&mut s, 105_000);
    assert!(d.state.q_a_radius_rad > 0.05 * DEG, "{:?}", d.state);
    assert_eq!(
        d.reason,
        Reason::Barrier {
            index: 0,
            constraint: Constraint::Nose
        }
    );
    assert!(d.margins[0] > 0.0 && d.margins_lower[0] < 0.0);
}

#[test]
fn verdict_is_latched_until_airborne_again() {
    let mut s = supervisor();
    approach(&mut s, 97.0, 0.0);
    assert_eq!(contact(&mut s, 105_000).verdict, Verdict::Go);
    // More data after contact changes nothing.
    assert!(s.step(attitude(60.0, 0.0), 110_000).is_none());
    assert!(
        s.step(Input::Landed(LandedState::OnGround), 120_000)
            .is_none()
    );
    assert_eq!(s.verdict(), Verdict::Go);
    // Airborne again: a new approach.
    assert!(s.step(Input::Landed(LandedState::InAir), 130_000).is_none());
    assert_eq!(s.verdict(), Verdict::NoGo);
    assert_eq!(s.phase(), Phase::Approach);
}

#[test]
fn no_verdict_without_having_been_airborne() {
    let mut s = supervisor();
    s.step(Input::Heartbeat, 0);
    s.step(attitude(97.0, 0.0), 1000);
    assert!(s.step(Input::Landed(LandedState::OnGround), 2000).is_none());
    assert_eq!(s.verdict(), Verdict::NoGo);
}

/// A glide of 12 samples at 200 Hz ending at t = 60 ms at `pitch_deg`, then range 30 cm and
/// closing speed 5 m/s (T ≈ 60 ms), then one more sample: its decision.
fn prediction_inputs(
    s: &mut Supervisor,
    pitch_deg: f64,
    rate_deg_s: f64,
) -> Option<perch_firmware::Decision> {
    s.step(Input::Heartbeat, 0);
    s.step(Input::Landed(LandedState::Landing), 0);
    for k in 1..=12u64 {
        let t = k as f64 * 0.005 - 0.065;
        assert!(
            s.step(attitude(pitch_deg + rate_deg_s * t, rate_deg_s), k * 5_000)
                .is_none()
        );
    }
    s.step(
        Input::Range {
            current_cm: 30,
            min_cm: 5,
            max_cm: 1000,
        },
        64_000,
    );
    s.step(
        Input::Velocity {
            north_mps: 5.0,
            east_mps: 0.0,
            down_mps: 0.0,
        },
        64_000,
    );
    s.step(attitude(pitch_deg, rate_deg_s), 65_000)
}

#[test]
fn early_no_go_from_prediction() {
    // T ≈ 0.3/5 = 0.06 s. The early go-around fires only when the predicted touchdown box is
    // certainly outside the funnel: 88.5° is wholly below the nose barrier (q_A ≥ 90°).
    let mut s = supervisor();
    let d = prediction_inputs(&mut s, 88.5, 0.0).unwrap();
    assert_eq!(d.kind, DecisionKind::EarlyGoAround);
    assert_eq!(
        d.reason,
        Reason::PredictedBarrier {
            index: 0,
            constraint: Constraint::Nose
        },
        "{d:?}"
    );
    assert!(d.margins[0] < 0.0);
    assert!(d.state.q_a_rad + d.state.q_a_radius_rad < 90.0 * DEG);
    // Only once per approach.
    assert!(s.step(attitude(88.5, 0.0), 70_000).is_none());
    // After the go-around (IN_AIR), a new LANDING gets its own early decision.
    assert!(s.step(Input::Landed(LandedState::InAir), 71_000).is_none());
    assert!(
        s.step(Input::Landed(LandedState::Landing), 72_000)
            .is_none()
    );
    // (the range and speed of before are still fresh: the check may fire on any sample)
    let mut again = Vec::new();
    for k in 1..=12u64 {
        again.extend(s.step(attitude(88.5, 0.0), 72_000 + k * 5_000));
    }
    s.step(
        Input::Range {
            current_cm: 30,
            min_cm: 5,
            max_cm: 1000,
        },
        133_000,
    );
    s.step(
        Input::Velocity {
            north_mps: 5.0,
            east_mps: 0.0,
            down_mps: 0.0,
        },
        133_000,
    );
    again.extend(s.step(attitude(88.5, 0.0), 134_000));
    assert_eq!(again.len(), 1, "{again:?}");
    assert_eq!(again[0].kind, DecisionKind::EarlyGoAround);
    // A box that straddles the nose barrier is not certainly outside: no go-around, the
    // contact verdict will judge.
    let mut s = supervisor();
    assert!(prediction_inputs(&mut s, 90.0, 0.0).is_none());
    // Very fast pitch rate: outside the level of V first.
    let mut s = supervisor();
    let d = prediction_inputs(&mut s, 97.0, 150.0).unwrap();
    assert_eq!(d.reason, Reason::PredictedOutsideLevel);
    // A touchdown predicted inside: no early decision.
    let mut s = supervisor();
    assert!(prediction_inputs(&mut s, 96.0, 10.0).is_none());
    // Far from the wall (T beyond the horizon): no prediction, no early decision.
    let mut s = supervisor();
    s.step(Input::Heartbeat, 0);
    s.step(Input::Landed(LandedState::Landing), 0);
    s.step(
        Input::Range {
            current_cm: 900,
            min_cm: 5,
            max_cm: 1000,
        },
        5_000,
    );
    s.step(
        Input::Velocity {
            north_mps: 5.0,
            east_mps: 0.0,
            down_mps: 0.0,
        },
        5_000,
    );
    assert!(s.step(attitude(60.0, 0.0), 5_000).is_none());
}

#[test]
fn early_go_around_is_encoded_as_command_long_and_named_value() {
    let mut s = supervisor();
    let d = prediction_inputs(&mut s, 80.0, 0.0).unwrap();
    assert_eq!(d.kind, DecisionKind::EarlyGoAround);
    let mut buf = [0u8; perch_firmware::decision::MAX_DECISION_BYTES];
    let header = mavlink::MavHeader {
        system_id: 42,
        component_id: 191,
        sequence: 7,
    };
    let n = d.write_mavlink(header, 1234, 1, 1, &mut buf).unwrap();
    let mut dec = FrameDecoder::new();
    let mut msgs = Vec::new();
    dec.push(&buf[..n], |f| {
        msgs.push((f.sequence, f.system_id, f.parse().unwrap()))
    });
    assert_eq!(msgs.len(), 4);
    let MavMessage::STATUSTEXT(t) = &msgs[3].2 else {
        panic!()
    };
    let text = t.text.to_str().unwrap().trim_end_matches('\0').to_owned();
    assert!(text.starts_with("PERCH NOGO predicted-"), "{text}");
    assert_eq!(
        t.severity,
        mavlink::dialects::common::MavSeverity::MAV_SEVERITY_WARNING
    );
    let MavMessage::COMMAND_LONG(c) = &msgs[0].2 else {
        panic!()
    };
    assert_eq!(c.command, MavCmd::MAV_CMD_DO_GO_AROUND);
    assert_eq!((c.target_system, c.target_component), (1, 1));
    let MavMessage::NAMED_VALUE_INT(v) = &msgs[1].2 else {
        panic!()
    };
    assert_eq!(v.value, -d.reason.code());
    assert_eq!(v.name.to_str().unwrap().trim_end_matches('\0'), "PERCH_VRD");
    assert_eq!((msgs[0].0, msgs[1].0, msgs[2].0, msgs[3].0), (7, 8, 9, 10));
    assert_eq!(msgs[0].1, 42);
    assert!(d.write_mavlink(header, 0, 1, 1, &mut buf[..10]).is_err());
}

#[test]
fn stale_attitude_early_and_at_contact() {
    let mut s = supervisor();
    approach(&mut s, 97.0, 0.0);
    // Last sample at 100 ms; 131 ms is beyond the 30 ms bound.
    assert!(s.step(Input::Tick, 129_000).is_none());
    let d = s.step(Input::Tick, 131_000).unwrap();
    assert_eq!(
        (d.kind, d.reason),
        (DecisionKind::EarlyGoAround, Reason::StaleAttitude)
    );
    let d = contact(&mut s, 140_000);
    assert_eq!(
        (d.kind, d.reason),
        (DecisionKind::ContactVerdict, Reason::StaleAttitude)
    );
    // No attitude at all.
    let mut s = supervisor();
    s.step(Input::Heartbeat, 0);
    s.step(Input::Landed(LandedState::InAir), 0);
    assert_eq!(contact(&mut s, 10).reason, Reason::StaleAttitude);
}

#[test]
fn stale_heartbeat() {
    let mut s = supervisor();
    s.step(Input::Landed(LandedState::InAir), 0);
    s.step(attitude(97.0, 0.0), 1000);
    assert_eq!(contact(&mut s, 2000).reason, Reason::StaleHeartbeat);
    let mut s = supervisor();
    approach(&mut s, 97.0, 0.0);
    for k in 0..400u64 {
        let _ = s.step(attitude(97.0, 0.0), 100_000 + k * 10_000);
    }
    // Heartbeat at 0, now 4.1 s.
    assert_eq!(contact(&mut s, 4_100_000).reason, Reason::StaleHeartbeat);
}

#[test]
fn invalid_data_and_out_of_plane() {
    let mut s = supervisor();
    approach(&mut s, 97.0, 0.0);
    // A NaN sample during LANDING is an early NO-GO; at contact the latest sample decides,
    // an older good one is not used.
    let d = s
        .step(
            Input::Attitude {
                quaternion: [f32::NAN, 0.0, 0.0, 0.0],
                body_rates_rad_s: [0.0; 3],
            },
            105_000,
        )
        .unwrap();
    assert_eq!(
        (d.kind, d.reason),
        (DecisionKind::EarlyGoAround, Reason::InvalidData)
    );
    assert_eq!(contact(&mut s, 106_000).reason, Reason::InvalidData);

    let mut s = supervisor();
    approach(&mut s, 97.0, 0.0);
    s.step(
        Input::Attitude {
            quaternion: [0.5, 0.0, 0.0, 0.0],
            body_rates_rad_s: [0.0; 3],
        },
        105_000,
    );
    assert_eq!(contact(&mut s, 106_000).reason, Reason::InvalidData);

    let mut s = supervisor();
    approach(&mut s, 97.0, 0.0);
    // Nose pointing east along a north-facing wall.
    let q = yaw_pitch_quaternion(90.0 * DEG, 10.0 * DEG);
    let d = s
        .step(
            Input::Attitude {
                quaternion: q,
                body_rates_rad_s: [0.0; 3],
            },
            105_000,
        )
        .unwrap();
    assert_eq!(d.reason, Reason::AttitudeOutOfPlane);
    assert_eq!(contact(&mut s, 106_000).reason, Reason::AttitudeOutOfPlane);
}

#[test]
fn time_going_backwards() {
    let mut s = supervisor();
    approach(&mut s, 97.0, 0.0);
    let d = s.step(attitude(97.0, 0.0), 50_000).unwrap();
    assert_eq!(d.reason, Reason::InvalidTiming);
    assert_eq!(contact(&mut s, 110_000).reason, Reason::InvalidTiming);
}

#[test]
fn refused_artifact_is_a_permanent_no_go() {
    // Development trust (unsigned allowed), so the corruption reaches the decoder's CRC.
    let dev = SupervisorConfig {
        artifact_trust: Trust::none().allowing_unsigned(),
        ..config()
    };
    let bytes = corrupted_artifact();
    let mut s = Supervisor::new(dev, &bytes);
    assert!(matches!(s.funnel_error(), Some(FunnelError::BadCrc { .. })));
    let d = approach(&mut s, 97.0, 0.0);
    assert_eq!(d.len(), 1);
    assert_eq!(
        (d[0].kind, d[0].reason),
        (DecisionKind::EarlyGoAround, Reason::NoValidFunnel)
    );
    assert_eq!(contact(&mut s, 105_000).reason, Reason::NoValidFunnel);
    let s = Supervisor::new(dev, &[]);
    assert!(matches!(
        s.funnel_error(),
        Some(FunnelError::Truncated { .. })
    ));
}

#[test]
fn unsigned_wrongly_signed_and_tampered_artifacts_are_refused_before_decoding() {
    let key_id = |secret: &[u8; 32]| signature::KeyId::of(&signature::public_key_of(secret)).0;
    let other = [0x24u8; 32];
    let mut by_other = unsigned_artifact();
    by_other.extend_from_slice(&Seal::sign(&other, &unsigned_artifact()).to_trailer());
    // The level's bytes changed and the CRC recomputed: the seal no longer verifies.
    let mut tampered = artifact();
    let n = unsigned_artifact().len();
    tampered[n - 1] ^= 0x01;
    let mut truncated = artifact();
    truncated.truncate(truncated.len() - 1);
    let cases = [
        (
            "unsigned",
            config(),
            unsigned_artifact(),
            FunnelError::Unsigned,
        ),
        (
            "wrong key",
            config(),
            by_other,
            FunnelError::UntrustedKey {
                key_id: key_id(&other),
            },
        ),
        (
            "tampered",
            config(),
            tampered,
            FunnelError::BadSignature {
                key_id: key_id(&TEST_SECRET),
            },
        ),
        (
            "truncated signature",
            config(),
            truncated,
            FunnelError::SealTruncated {
                found: signature::TRAILER_LEN - 1,
            },
        ),
        (
            "default configuration, signed",
            SupervisorConfig::default(),
            artifact(),
            FunnelError::UntrustedKey {
                key_id: key_id(&TEST_SECRET),
            },
        ),
        (
            "default configuration, unsigned",
            SupervisorConfig::default(),
            unsigned_artifact(),
            FunnelError::Unsigned,
        ),
    ];
    for (what, cfg, bytes, error) in cases {
        let mut s = Supervisor::new(cfg, &bytes);
        assert_eq!(s.funnel_error(), Some(&error), "{what}");
        approach(&mut s, 97.0, 0.0);
        let d = contact(&mut s, 105_000);
        assert_eq!(
            (d.verdict, d.reason),
            (Verdict::NoGo, Reason::UntrustedFunnel),
            "{what}"
        );
        assert_eq!(d.reason.name(), "untrusted-funnel");
    }
    // The same bytes with their key trusted: GO inside.
    let mut s = supervisor();
    assert!(s.funnel_error().is_none());
    approach(&mut s, 97.0, 0.0);
    assert_eq!(contact(&mut s, 105_000).verdict, Verdict::Go);
}

#[test]
fn init_in_place_boots_like_new_and_forgets_the_flight() {
    // A supervisor booted on a refused artifact, flown into a NO-GO contact verdict, then
    // re-initialised in place with a good artifact: it decides exactly as a new one does.
    // Development trust (unsigned allowed), so the corruption reaches the decoder's CRC.
    let dev = SupervisorConfig {
        artifact_trust: Trust::none().allowing_unsigned(),
        ..config()
    };
    let bytes = corrupted_artifact();
    let mut s = Supervisor::new(dev, &bytes);
    approach(&mut s, 97.0, 0.0);
    assert_eq!(contact(&mut s, 105_000).reason, Reason::NoValidFunnel);
    s.init(config(), &artifact());
    assert!(s.funnel_error().is_none() && s.latched().is_none());
    assert_eq!(s.phase(), perch_firmware::Phase::NoData);
    let mut fresh = supervisor();
    assert_eq!(approach(&mut s, 97.0, 0.0), approach(&mut fresh, 97.0, 0.0));
    let (a, b) = (contact(&mut s, 105_000), contact(&mut fresh, 105_000));
    // Debug text: the unused margins are NaN, which `==` never equates.
    assert_eq!(format!("{a:?}"), format!("{b:?}"));
    assert_eq!((a.verdict, a.reason), (Verdict::Go, Reason::InsideFunnel));
    // ... and a refused artifact at init is a permanent NO-GO again.
    s.init(dev, &bytes);
    assert!(matches!(s.funnel_error(), Some(FunnelError::BadCrc { .. })));
}

#[test]
fn init_over_a_good_funnel_with_an_invalid_one_refuses_it() {
    // The body decodes completely into the supervisor's storage and only then fails
    // validation (a signed artifact with a negative level): the in-place decode must leave
    // a refused funnel, never the half-valid one it overwrote, and the contact is NO-GO.
    let mut s = supervisor();
    assert!(s.funnel().is_some());
    let mut data = example::ellipse_with_nose_barrier().unwrap().data().clone();
    data.level = -1.0;
    let mut buf = vec![0u8; MAX_ENCODED_LEN];
    let n = data.encode_canonical(&mut buf).unwrap();
    s.init(config(), &signed(&buf[..n]));
    assert_eq!(s.funnel_error(), Some(&FunnelError::BadLevel));
    assert!(s.funnel().is_none());
    approach(&mut s, 97.0, 0.0);
    assert_eq!(contact(&mut s, 105_000).reason, Reason::NoValidFunnel);
    assert_eq!(s.verdict(), Verdict::NoGo);
    // And a good artifact after it boots as a new supervisor does.
    s.init(config(), &artifact());
    assert_eq!(
        s.funnel(),
        Some(&Funnel::decode(&unsigned_artifact()).unwrap())
    );
}

#[test]
fn invalid_config() {
    let mut cfg = config();
    cfg.sensors.pitch_noise_rad = f64::NAN;
    let mut s = Supervisor::new(cfg, &artifact());
    assert_eq!(s.config_error().unwrap().field, "sensors.pitch_noise_rad");
    approach(&mut s, 97.0, 0.0);
    assert_eq!(contact(&mut s, 105_000).reason, Reason::InvalidConfig);
}

#[test]
fn corrupted_frames_are_counted_and_never_decide() {
    let mut s = supervisor();
    let mut stream = Vec::new();
    stream.extend(frame_bytes(0, &heartbeat_msg()));
    stream.extend(frame_bytes(
        1,
        &landed_msg(MavLandedState::MAV_LANDED_STATE_LANDING),
    ));
    stream.extend(frame_bytes(2, &attitude_msg(97.0 * DEG, 0.0)));
    let mut onground = frame_bytes(3, &landed_msg(MavLandedState::MAV_LANDED_STATE_ON_GROUND));
    let last = onground.len() - 1;
    onground[last] ^= 1;
    stream.extend(onground);
    assert!(s.push_bytes(&stream, 1000).is_none());
    assert_eq!(s.counters().decoder.bad_crc, 1);
    assert_eq!(s.phase(), Phase::Approach);
}

#[test]
fn foreign_system_is_ignored() {
    let cfg = SupervisorConfig {
        source_system: Some(1),
        ..config()
    };
    let mut s = Supervisor::new(cfg, &artifact());
    let _ = s.push_bytes(&frame_bytes_from(2, 0, &heartbeat_msg()), 0);
    assert_eq!(s.counters().foreign_system, 1);
}

// ---------------------------------------------------------------- property tests

#[derive(Debug, Clone)]
enum Ev {
    /// A sample of the sequence's glide (pitch base + rate·t), with bounded noise in units of
    /// the declared σ.
    Glide {
        noise_q: f64,
        noise_r: f64,
    },
    Att {
        pitch_deg: f64,
        rate_deg_s: f64,
        roll_deg: f64,
        bad: u8,
    },
    Landed(u8),
    Heartbeat,
    Range(u16),
    Vel(f32),
    Tick,
}

fn arb_ev() -> impl Strategy<Value = Ev> {
    prop_oneof![
        40 => (-0.6f64..0.6, -0.6f64..0.6).prop_map(|(noise_q, noise_r)| Ev::Glide { noise_q, noise_r }),
        6 => (75.0f64..120.0, -90.0f64..90.0, -25.0f64..25.0, 0u8..20).prop_map(|(p, r, roll, bad)| Ev::Att { pitch_deg: p, rate_deg_s: r, roll_deg: roll, bad }),
        2 => (0u8..5).prop_map(Ev::Landed),
        1 => Just(Ev::Heartbeat),
        1 => (0u16..600).prop_map(Ev::Range),
        1 => (-2.0f32..10.0).prop_map(Ev::Vel),
        1 => Just(Ev::Tick),
    ]
}

fn arb_glide() -> impl Strategy<Value = Glide> {
    (88.0f64..106.0, -20.0f64..20.0).prop_map(|(base_deg, rate_deg_s)| Glide {
        base_deg,
        rate_deg_s,
    })
}

fn landed(k: u8) -> LandedState {
    [
        LandedState::Undefined,
        LandedState::OnGround,
        LandedState::InAir,
        LandedState::Takeoff,
        LandedState::Landing,
    ][usize::from(k % 5)]
}

/// Quaternion of yaw 0, pitch θ, roll φ (pitch may exceed 90°).
fn quat(pitch: f64, roll: f64) -> [f32; 4] {
    let (cp, sp) = ((pitch / 2.0).cos(), (pitch / 2.0).sin());
    let (cr, sr) = ((roll / 2.0).cos(), (roll / 2.0).sin());
    // (cp, 0, sp, 0) ⊗ (cr, sr, 0, 0)
    [
        (cp * cr) as f32,
        (cp * sr) as f32,
        (sp * cr) as f32,
        (-sp * sr) as f32,
    ]
}

/// The glide of a random sequence: pitch at t = 0 (deg) and its constant rate (deg/s).
#[derive(Debug, Clone, Copy)]
struct Glide {
    base_deg: f64,
    rate_deg_s: f64,
}

impl Glide {
    /// True (q_A, q̇_A) at `now_us` (rad, rad/s).
    fn at(&self, now_us: u64) -> (f64, f64) {
        let t = now_us as f64 * 1e-6;
        (
            (self.base_deg + self.rate_deg_s * t) * DEG,
            self.rate_deg_s * DEG,
        )
    }
}

fn input_of(ev: &Ev, now_us: u64, glide: Glide) -> Input {
    let cfg = config();
    match *ev {
        Ev::Glide { noise_q, noise_r } => {
            let (q, qd) = glide.at(now_us);
            let q = q + noise_q * cfg.sensors.pitch_noise_rad;
            let qd = qd + noise_r * cfg.sensors.rate_noise_rad_s;
            Input::Attitude {
                quaternion: quat(q, 0.0),
                body_rates_rad_s: [0.0, qd as f32, 0.0],
            }
        }
        Ev::Att {
            pitch_deg,
            rate_deg_s,
            roll_deg,
            bad,
        } => {
            let mut q = quat(pitch_deg * DEG, roll_deg * DEG);
            let mut w = [0.0f32, (rate_deg_s * DEG) as f32, 0.0];
            match bad {
                0 => q[0] = f32::NAN,
                1 => q[0] *= 1.5,
                2 => w[2] = f32::INFINITY,
                _ => {}
            }
            Input::Attitude {
                quaternion: q,
                body_rates_rad_s: w,
            }
        }
        Ev::Landed(k) => Input::Landed(landed(k)),
        Ev::Heartbeat => Input::Heartbeat,
        Ev::Range(cm) => Input::Range {
            current_cm: cm,
            min_cm: 5,
            max_cm: 1000,
        },
        Ev::Vel(v) => Input::Velocity {
            north_mps: v,
            east_mps: 0.0,
            down_mps: 0.0,
        },
        Ev::Tick => Input::Tick,
    }
}

/// The oracle's view of the last attitude sample: time and the pitch/rate it encodes (by
/// construction, yaw 0 = wall heading, so q_A is the applied pitch), or None if the sample
/// was corrupted on purpose.
struct Oracle {
    last_att: Option<(u64, Option<(f64, f64)>)>,
    heartbeat: Option<u64>,
    went_backwards: bool,
    last_now: u64,
    /// The sequence's glide, and when the last attitude that was not a glide sample came.
    glide: Glide,
    last_foreign: Option<u64>,
}

impl Oracle {
    fn new(glide: Glide) -> Self {
        Self {
            last_att: None,
            heartbeat: None,
            went_backwards: false,
            last_now: 0,
            glide,
            last_foreign: None,
        }
    }

    /// Note an attitude input at `now` (glide sample or not).
    fn attitude(&mut self, now: u64, ev: &Ev) {
        if !matches!(ev, Ev::Glide { .. }) {
            self.last_foreign = Some(now);
        }
    }
}

fn check_go(
    o: &Oracle,
    funnel: &Funnel,
    cfg: &SupervisorConfig,
    now: u64,
    d: &perch_firmware::Decision,
) -> Result<(), TestCaseError> {
    prop_assert!(!o.went_backwards, "GO after time went backwards");
    let hb = o
        .heartbeat
        .ok_or_else(|| TestCaseError::fail("GO without heartbeat"))?;
    prop_assert!(now - hb <= cfg.heartbeat_stale_us);
    let (t, sample) = o
        .last_att
        .ok_or_else(|| TestCaseError::fail("GO without attitude"))?;
    prop_assert!(now - t <= cfg.attitude_stale_us, "GO on stale attitude");
    let (q, qd) = sample.ok_or_else(|| TestCaseError::fail("GO on an untrusted latest sample"))?;
    let _ = (q, qd);
    // When every sample the estimate can have used is a glide sample (noise within ±0.6σ,
    // no jerk, no bias), the judged box must contain the glide's true state at contact:
    // |Σ wᵢ nᵢ| ≤ 0.6·σ·Σ|wᵢ| ≤ 0.6·√64·σ_est < k·σ_est.
    let m = &cfg.sensors;
    let span = m.estimator_window_us + m.contact_latency_us + cfg.attitude_stale_us;
    if o.last_foreign.is_none_or(|t| now.saturating_sub(t) > span) {
        let (q, qd) = o.glide.at(now);
        let b = d.state;
        prop_assert!(
            (q - b.q_a_rad).abs() <= b.q_a_radius_rad
                && (qd - b.q_a_dot_rad_s).abs() <= b.q_a_dot_radius_rad_s,
            "GO box {:?} misses the glide's true state ({}, {})",
            b,
            q,
            qd
        );
    }
    // Every point of the judged box must be inside (a grid that includes the corners), and
    // the box must be at least as wide as k·σ of the declared noise averaged over the whole
    // window (no estimate can be surer than that).
    let b = d.state;
    let k = cfg.sensors.box_sigmas();
    let window_samples = 2.0 * (cfg.sensors.estimator_window_us as f64 / 1_000.0 + 1.0); // ≤ 1 kHz, 2 channels
    prop_assert!(b.q_a_radius_rad >= k * cfg.sensors.pitch_noise_rad / window_samples.sqrt());
    prop_assert!(
        b.q_a_dot_radius_rad_s >= k * cfg.sensors.rate_noise_rad_s / window_samples.sqrt()
    );
    for i in 0..=4 {
        for j in 0..=4 {
            let x = [
                b.q_a_rad + b.q_a_radius_rad * (f64::from(i) / 2.0 - 1.0) * 0.999,
                b.q_a_dot_rad_s + b.q_a_dot_radius_rad_s * (f64::from(j) / 2.0 - 1.0) * 0.999,
            ];
            prop_assert!(
                funnel.inside(x),
                "GO but {:?} (deg {:?}) is outside",
                x,
                [x[0] / DEG, x[1] / DEG]
            );
        }
    }
    Ok(())
}

/// One random input sequence through `step`; returns how many GO decisions it produced.
fn run_sequence(evs: &[(Ev, u64, u8)], glide: Glide) -> Result<usize, TestCaseError> {
    let funnel = example::ellipse_with_nose_barrier().unwrap();
    let cfg = config();
    let mut s = Supervisor::new(cfg, &artifact());
    let mut o = Oracle::new(glide);
    let mut now = 0u64;
    let mut gos = 0;
    // Every sequence starts as an approach (heartbeat, LANDING); the random events follow.
    s.step(Input::Heartbeat, 0);
    o.heartbeat = Some(0);
    s.step(Input::Landed(LandedState::Landing), 0);
    for (ev, dt, back) in evs {
        // Occasionally step time backwards.
        now = if *back == 0 {
            now.saturating_sub(*dt)
        } else {
            now + dt
        };
        if now < o.last_now {
            o.went_backwards = true;
        }
        o.last_now = o.last_now.max(now);
        match ev {
            Ev::Glide { .. } => {
                o.attitude(now, ev);
                if let Input::Attitude {
                    quaternion,
                    body_rates_rad_s,
                } = input_of(ev, now, glide)
                {
                    let st = perch_firmware::attitude::touchdown_state(
                        quaternion.map(f64::from),
                        body_rates_rad_s.map(f64::from),
                        0.0,
                        &perch_firmware::attitude::AttitudeLimits {
                            quaternion_norm_tolerance: cfg.quaternion_norm_tolerance,
                            max_body_rate_rad_s: cfg.max_body_rate_rad_s,
                            max_out_of_plane_rad: cfg.max_out_of_plane_rad,
                        },
                    );
                    o.last_att = Some((now, st.ok().map(|s| (s.q_a_rad, s.q_a_dot_rad_s))));
                }
            }
            Ev::Att {
                pitch_deg,
                rate_deg_s,
                roll_deg,
                bad,
            } => {
                o.attitude(now, ev);
                let ok = *bad > 2;
                // Nose in the wall plane (yaw = wall heading), rolled by φ: a body pitch rate
                // q moves the nose in the plane by q·cos φ (the q·sin φ part moves it out of
                // the plane, not changing q_A to first order).
                let q_a_dot = rate_deg_s * DEG * (roll_deg * DEG).cos();
                o.last_att = Some((now, ok.then_some((pitch_deg * DEG, q_a_dot))));
            }
            Ev::Heartbeat => o.heartbeat = Some(now),
            _ => {}
        }
        if let Some(d) = s.step(input_of(ev, now, glide), now)
            && d.verdict == Verdict::Go
        {
            gos += 1;
            prop_assert_eq!(d.kind, DecisionKind::ContactVerdict);
            check_go(&o, &funnel, &cfg, now, &d)?;
        }
        if s.verdict() == Verdict::Go {
            prop_assert_eq!(s.latched().map(|d| d.verdict), Some(Verdict::Go));
        }
    }
    Ok(gos)
}

#[test]
fn no_go_unless_last_trusted_box_inside() {
    use proptest::test_runner::{Config, TestRunner};
    use std::sync::atomic::{AtomicUsize, Ordering};
    let total = AtomicUsize::new(0);
    let mut runner = TestRunner::new(Config {
        cases: 600,
        ..Config::default()
    });
    let strategy = (
        arb_glide(),
        proptest::collection::vec((arb_ev(), 0u64..6_000, 0u8..50), 1..120),
    );
    runner
        .run(&strategy, |(glide, evs)| {
            total.fetch_add(run_sequence(&evs, glide)?, Ordering::Relaxed);
            Ok(())
        })
        .unwrap();
    // The property must have been exercised: some random sequences do reach a GO.
    let gos = total.load(Ordering::Relaxed);
    eprintln!("{gos} GO decisions in 600 random sequences");
    assert!(
        gos >= 5,
        "only {gos} GO decisions in 600 random sequences: the property is not exercised"
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    /// The same through bytes, with random corruption of the byte stream: a GO still needs
    /// the last trusted sample (as decoded) inside.
    #[test]
    fn corrupted_byte_streams_never_go_outside(
        glide in arb_glide(),
        evs in proptest::collection::vec((arb_ev(), 0u64..15_000), 1..80),
        flips in proptest::collection::vec((any::<prop::sample::Index>(), 1u8..=255), 0..6),
        chunk in 1usize..300,
    ) {
        let funnel = example::ellipse_with_nose_barrier().unwrap();
        let cfg = config();
        let mut s = Supervisor::new(cfg, &artifact());
        // Build the stream and remember each frame's receive time.
        let mut stream = Vec::new();
        let mut times = Vec::new();
        let mut now = 0u64;
        for (seq, (ev, dt)) in evs.iter().enumerate() {
            now += dt;
            let msg = match input_of(ev, now, glide) {
                Input::Attitude { quaternion: q, body_rates_rad_s: w } => MavMessage::ATTITUDE_QUATERNION(mavlink::dialects::common::ATTITUDE_QUATERNION_DATA {
                    time_boot_ms: 0, q1: q[0], q2: q[1], q3: q[2], q4: q[3], rollspeed: w[0], pitchspeed: w[1], yawspeed: w[2],
                }),
                Input::Landed(l) => landed_msg(match l {
                    LandedState::Undefined => MavLandedState::MAV_LANDED_STATE_UNDEFINED,
                    LandedState::OnGround => MavLandedState::MAV_LANDED_STATE_ON_GROUND,
                    LandedState::InAir => MavLandedState::MAV_LANDED_STATE_IN_AIR,
                    LandedState::Takeoff => MavLandedState::MAV_LANDED_STATE_TAKEOFF,
                    LandedState::Landing => MavLandedState::MAV_LANDED_STATE_LANDING,
                }),
                Input::Heartbeat => heartbeat_msg(),
                Input::Range { current_cm, .. } => range_msg(current_cm),
                Input::Velocity { north_mps, .. } => velocity_msg(north_mps),
                Input::Tick => continue,
            };
            let f = frame_bytes(seq as u8, &msg);
            times.extend(std::iter::repeat_n(now, f.len()));
            stream.extend(f);
        }
        for (at, x) in &flips {
            if !stream.is_empty() {
                let i = at.index(stream.len());
                stream[i] ^= x;
            }
        }
        // Oracle: decode the same (corrupted) bytes with an independent decoder instance and
        // track what the supervisor can have seen, frame by frame.
        // (Chunking moves receive times off the glide's own times: no glide check here.)
        let mut o = Oracle::new(glide);
        // The supervisor's own decoder and state machine, frame by frame, so the oracle is
        // updated in lock-step with the supervisor (push_bytes is this loop plus the
        // source-system filter); a Tick after every chunk as push_bytes does.
        let mut dec = FrameDecoder::new();
        for (k, c) in stream.chunks(chunk).enumerate() {
            let t = times[(k * chunk + c.len() - 1).min(stream.len() - 1)];
            let mut inputs = Vec::new();
            dec.push(c, |f| {
                if let Ok(m) = f.parse() {
                    inputs.extend(perch_firmware::input::input_from_message(&m));
                }
            });
            inputs.push(Input::Tick);
            for input in inputs {
                match input {
                    Input::Heartbeat => o.heartbeat = Some(t),
                    Input::Attitude { quaternion, body_rates_rad_s } => {
                        let st = perch_firmware::attitude::touchdown_state(
                            quaternion.map(f64::from), body_rates_rad_s.map(f64::from), 0.0,
                            &perch_firmware::attitude::AttitudeLimits { quaternion_norm_tolerance: cfg.quaternion_norm_tolerance, max_body_rate_rad_s: cfg.max_body_rate_rad_s, max_out_of_plane_rad: cfg.max_out_of_plane_rad },
                        );
                        o.last_att = Some((t, st.ok().map(|s| (s.q_a_rad, s.q_a_dot_rad_s))));
                        o.last_foreign = Some(t);
                    }
                    _ => {}
                }
                if let Some(d) = s.step(input, t)
                    && d.verdict == Verdict::Go
                {
                    check_go(&o, &funnel, &cfg, t, &d)?;
                }
            }
        }
    }
}

#[test]
fn memory_footprint_is_bounded() {
    // Everything is inline and fixed: the whole supervisor (funnel, decoder buffer, state)
    // must fit a small MCU's RAM budget. Stated bound: 10 KiB for the supervisor (the
    // estimator's ring of 32 samples is 768 B of it), 8 KiB for
    // a funnel (about 2.6 KiB of polynomials, 2.8 KiB of the packed evaluation table, the
    // certificate record and names), 256 B for a decision. Measured on x86_64: 8680, 7880,
    // 168 bytes before the estimator; 9584, 7904, 168 with it. Format 5 adds the proved
    // basin's cells inline, 6 B each at full capacity (`MAX_BASIN_CELLS`): measured 34744,
    // 32840, 168 at 4096 cells (24 KiB of them); 59320, 57416, 168 at 8192 (48 KiB).
    let basin = 6 * perch_firmware::perch_shared::basin::MAX_BASIN_CELLS + 256;
    let sup = std::mem::size_of::<Supervisor>();
    let funnel = std::mem::size_of::<Funnel>();
    let decision = std::mem::size_of::<perch_firmware::Decision>();
    eprintln!("size_of Supervisor = {sup} B, Funnel = {funnel} B, Decision = {decision} B");
    assert!(
        sup <= 10240 + basin && funnel <= 8192 + basin && decision <= 256,
        "{sup} {funnel} {decision}"
    );
}

/// A leg-angle funnel (the example's polynomials, in leg coordinates): a contact
/// whose box reaches past the straight-leg limit (104.48°) is NO-GO `OutsideKinematicRange`, not
/// invalid data; the equilibrium is GO through the same map.
#[test]
fn beyond_the_straight_leg_is_its_own_reason() {
    let ex = example::ellipse_with_nose_barrier().unwrap();
    let f = Funnel::new(example::in_leg_coordinates(ex.data()).unwrap()).unwrap();
    let eq = ex.data().equilibrium[0];
    let mut buf = vec![0u8; MAX_ENCODED_LEN];
    let n = f.encode(&mut buf).unwrap();
    let leg = |pitch_deg: f64| {
        let mut s = Supervisor::new(config(), &signed(&buf[..n]));
        assert!(s.funnel_error().is_none());
        approach(&mut s, pitch_deg, 0.0);
        contact(&mut s, 105_000)
    };
    let beyond = leg(104.45);
    assert_eq!(beyond.verdict, Verdict::NoGo);
    assert_eq!(beyond.reason, Reason::OutsideKinematicRange);
    assert_eq!(beyond.reason.code(), 30);
    let home = leg(eq / DEG);
    assert_eq!(
        (home.verdict, home.reason),
        (Verdict::Go, Reason::InsideFunnel)
    );
    // Before contact: the predicted box around 106° lies wholly past the limit.
    let mut s = Supervisor::new(config(), &signed(&buf[..n]));
    let early = prediction_inputs(&mut s, 106.0, 0.0).unwrap();
    assert_eq!(
        (early.kind, early.reason),
        (
            DecisionKind::EarlyGoAround,
            Reason::PredictedOutsideKinematicRange
        )
    );
    assert_eq!(early.reason.code(), 31);
}

/// Noise far beyond the declared model fails the estimator's residual test: NO-GO with its own
/// reason at contact (before contact it only suppresses the prediction).
#[test]
fn noise_beyond_the_declared_model_is_sensor_mismatch() {
    let cfg = config();
    let sigma = cfg.sensors.pitch_noise_rad / DEG;
    let mut s = supervisor();
    s.step(Input::Heartbeat, 0);
    s.step(Input::Landed(LandedState::Landing), 0);
    let mut early = Vec::new();
    for k in 1..=20u64 {
        // ±4σ alternating: a residual sum of squares about 16× its expectation
        let e = if k % 2 == 0 { 4.0 } else { -4.0 } * sigma;
        early.extend(s.step(attitude(97.0 + e, 0.0), k * 5_000));
    }
    // No range yet: no prediction, so no early decision either.
    assert!(early.is_empty(), "{early:?}");
    let d = contact(&mut s, 105_000);
    assert_eq!(
        (d.verdict, d.reason),
        (Verdict::NoGo, Reason::SensorMismatch)
    );
    assert_eq!(d.reason.code(), 32);
    assert_eq!(d.reason.name(), "sensor-mismatch");
    // With range and speed, the early check makes no prediction from such samples.
    let mut s = supervisor();
    s.step(Input::Heartbeat, 0);
    s.step(Input::Landed(LandedState::Landing), 0);
    let mut early = Vec::new();
    for k in 1..=13u64 {
        if k == 12 {
            s.step(
                Input::Range {
                    current_cm: 30,
                    min_cm: 5,
                    max_cm: 1000,
                },
                56_000,
            );
            s.step(
                Input::Velocity {
                    north_mps: 5.0,
                    east_mps: 0.0,
                    down_mps: 0.0,
                },
                56_000,
            );
        }
        let e = if k % 2 == 0 { 4.0 } else { -4.0 } * sigma;
        early.extend(s.step(attitude(97.0 + e, 0.0), 5_000 * k));
    }
    // Before contact a failed residual test makes no prediction (the window may still hold the
    // end of the pitch-up manoeuvre): no go-around; the contact verdict says it.
    assert!(early.is_empty(), "{early:?}");
    let d = contact(&mut s, 70_000);
    assert_eq!(
        (d.kind, d.reason),
        (DecisionKind::ContactVerdict, Reason::SensorMismatch)
    );
    // The same samples within the declared noise (±0.5σ) give GO.
    let mut s = supervisor();
    s.step(Input::Heartbeat, 0);
    s.step(Input::Landed(LandedState::Landing), 0);
    for k in 1..=20u64 {
        let e = if k % 2 == 0 { 0.5 } else { -0.5 } * sigma;
        s.step(attitude(97.0 + e, 0.0), k * 5_000);
    }
    assert_eq!(contact(&mut s, 105_000).verdict, Verdict::Go);
}

/// A frame lost just before the ON_GROUND report may have been the first report: the samples
/// after it may be post-contact and are not used, so the contact box spans back to the sample
/// before the gap (a glide at −60°/s: the box is wider in q_A by the drift over the extra
/// attitude period) and still contains the state at the sample before the gap.
#[test]
fn a_sequence_gap_before_the_report_widens_the_contact_span() {
    let rate = -60.0;
    let run = |lose_frame: bool| {
        let mut s = supervisor();
        let mut seq = 0u8;
        let mut send = |s: &mut Supervisor, msg: &MavMessage, t: u64, lost: bool| {
            let bytes = frame_bytes(seq, msg);
            seq = seq.wrapping_add(1);
            if lost { None } else { s.push_bytes(&bytes, t) }
        };
        send(&mut s, &heartbeat_msg(), 0, false);
        send(
            &mut s,
            &landed_msg(MavLandedState::MAV_LANDED_STATE_LANDING),
            0,
            false,
        );
        for k in 1..=20u64 {
            let t = k as f64 * 0.005 - 0.1;
            let msg = attitude_msg((97.0 + rate * t) * DEG, rate * DEG);
            send(&mut s, &msg, k * 5_000, false);
            if k == 20 {
                // the first report, lost (or not) right after the last attitude of the tick
                send(
                    &mut s,
                    &landed_msg(MavLandedState::MAV_LANDED_STATE_ON_GROUND),
                    k * 5_000 + 20,
                    lose_frame,
                );
            }
        }
        if lose_frame {
            // the repeat one tick later, after the next (post-contact) attitude
            send(&mut s, &attitude_msg(97.3 * DEG, 0.0), 105_000, false);
            send(
                &mut s,
                &landed_msg(MavLandedState::MAV_LANDED_STATE_ON_GROUND),
                105_020,
                false,
            )
        } else {
            s.latched().copied()
        }
        .expect("contact verdict")
    };
    let clean = run(false);
    let gap = run(true);
    assert_eq!(clean.kind, DecisionKind::ContactVerdict);
    assert_eq!(gap.kind, DecisionKind::ContactVerdict);
    // the post-contact sample (97.3°, rate 0) was not used: the box follows the glide
    let at_gap = 97.0 * DEG; // the glide's state at the last sample before the gap
    assert!((gap.state.q_a_rad - at_gap).abs() <= gap.state.q_a_radius_rad);
    assert!((gap.state.q_a_dot_rad_s - rate * DEG).abs() <= gap.state.q_a_dot_radius_rad_s);
    assert!(
        gap.state.q_a_radius_rad > clean.state.q_a_radius_rad + 0.1 * DEG,
        "{:?} vs {:?}",
        gap.state,
        clean.state
    );
}
