//! End-to-end tests of `perch-sitl` over real iceoryx2 between separate processes.
//!
//! Every test uses its own generated service prefix (service names and shared-memory file
//! prefix), so parallel runs never see each other; every child process is terminated when its
//! guard drops, also when an assertion fails. Time bounds are stated at each wait.
//!
//! The binary is built once per test run with the same profile as this test (`cargo build -p
//! perch-hil --bin perch-sitl`), or taken from `$PERCH_SITL_BIN`.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use perch_hil::transport::{self, Transport, generated_prefix};
use perch_hil::wire::{DecisionSource, Verdict};
use serde_json::Value;

/// The `perch-sitl` binary.
fn bin() -> &'static Path {
    perch_tests::sitl_bin()
}

/// A child process killed (SIGTERM, then SIGKILL after 5 s) when dropped.
struct Proc {
    name: &'static str,
    child: Option<Child>,
}

impl Proc {
    /// Starts `perch-sitl args`, under `prefix` if given (campaign and replay generate their
    /// own, private prefix otherwise, and remove what iceoryx2 leaves of it when done).
    fn spawn(name: &'static str, args: &[&str], prefix: Option<&str>) -> Proc {
        let prefix_args: Vec<&str> = prefix.map_or_else(Vec::new, |p| vec!["--service-prefix", p]);
        let child = Command::new(bin())
            .args(args)
            .args(&prefix_args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("start {name}: {e}"));
        Proc {
            name,
            child: Some(child),
        }
    }

    fn pid(&self) -> u32 {
        self.child.as_ref().map_or(0, Child::id)
    }

    /// Waits for the process to end by itself within `limit`; its output.
    fn finish(mut self, limit: Duration) -> std::process::Output {
        let mut child = self.child.take().expect("child");
        let start = Instant::now();
        loop {
            if child.try_wait().expect("try_wait").is_some() {
                return child.wait_with_output().expect("output");
            }
            if start.elapsed() > limit {
                let _ = child.kill();
                let out = child.wait_with_output().expect("output");
                panic!(
                    "{} did not finish within {limit:?}; stderr:\n{}",
                    self.name,
                    String::from_utf8_lossy(&out.stderr)
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// SIGTERM and wait (5 s bound); the output.
    fn stop(mut self) -> std::process::Output {
        let mut child = self.child.take().expect("child");
        transport::send_terminate(child.id());
        let start = Instant::now();
        while child.try_wait().expect("try_wait").is_none() {
            if start.elapsed() > Duration::from_secs(5) {
                let _ = child.kill();
                break;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        child.wait_with_output().expect("output")
    }

    /// SIGKILL (a crash: no cleanup).
    fn crash(mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            transport::send_terminate(c.id());
            let start = Instant::now();
            while matches!(c.try_wait(), Ok(None)) && start.elapsed() < Duration::from_secs(5) {
                std::thread::sleep(Duration::from_millis(10));
            }
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// A private iceoryx2 domain, removed when dropped (after every process using it ended).
struct Domain(String);

impl Drop for Domain {
    fn drop(&mut self) {
        // its leftovers in shared memory and its prefix lock file
        let _ = perch_hil::domain::clean_prefixes([self.0.clone()]);
    }
}

/// Runs `perch-sitl args` to completion within `limit`; asserts success; its stdout+stderr.
fn run_ok(args: &[&str], prefix: Option<&str>, limit: Duration) -> String {
    let out = Proc::spawn("perch-sitl", args, prefix).finish(limit);
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        out.status.success(),
        "perch-sitl {args:?} failed ({}):\n{text}",
        out.status
    );
    text
}

/// The conservative test funnel, built once per test run (its bytes; each test writes its own
/// copy into its own temporary directory, so nothing outlives the tests).
fn funnel_bytes() -> &'static [u8] {
    static F: OnceLock<Vec<u8>> = OnceLock::new();
    F.get_or_init(|| {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("sitl-test-funnel.json");
        let p = path.to_str().expect("utf-8 path").to_owned();
        run_ok(
            &["test-funnel", "--out", &p],
            None,
            Duration::from_secs(300),
        );
        std::fs::read(&path).expect("read the test funnel")
    })
}

/// The test signing key (public: it signs only test funnels).
const TEST_SECRET: [u8; 32] = [0x3c; 32];

/// The test funnel written into `dir`, signed by the test key, with the public key beside
/// it ([`public_key_of`]): every run below trusts that key, as a flight would.
fn funnel_in(dir: &Path) -> PathBuf {
    let funnel = perch_shared::funnel::file::parse(funnel_bytes())
        .expect("the test funnel")
        .funnel;
    let path = dir.join("sitl-test-funnel.json");
    write_signed(&funnel, &path);
    path
}

/// Writes `funnel` to `path` (its encoding by the extension) signed by the test key, and
/// the public key beside it ([`public_key_of`]).
fn write_signed(funnel: &perch_shared::funnel::Funnel, path: &Path) {
    use perch_shared::funnel::file::{self, Encoding};
    use perch_shared::funnel::signature::{self, KeyLine, PUBLIC_KEY_FILE_PREFIX};
    let seal = file::seal_with(funnel, &TEST_SECRET).expect("sign the funnel");
    let encoding = match path.extension().and_then(|e| e.to_str()) {
        Some("bin") => Encoding::Binary,
        _ => Encoding::Json,
    };
    let bytes = file::encode_sealed(funnel, encoding, Some(&seal)).expect("encode");
    std::fs::write(path, bytes).expect("write the funnel");
    let key = KeyLine {
        prefix: PUBLIC_KEY_FILE_PREFIX,
        key: &signature::public_key_of(&TEST_SECRET),
    };
    std::fs::write(public_key_of(path), format!("{key}\n")).expect("write the public key");
}

/// The unsigned test funnel written into `dir` (for `--allow-unsigned` and refusals).
fn unsigned_funnel_in(dir: &Path) -> PathBuf {
    let path = dir.join("sitl-test-funnel-unsigned.json");
    std::fs::write(&path, funnel_bytes()).expect("write the test funnel");
    path
}

/// The public key file [`funnel_in`] wrote beside `funnel`.
fn public_key_of(funnel: &Path) -> String {
    funnel
        .with_extension("pub")
        .to_str()
        .expect("utf-8 path")
        .to_owned()
}

/// The centre of the test funnel (deg, deg/s): a state it surely contains.
fn centre() -> (f64, f64) {
    let spec = perch_hil::funnel_io::TestFunnelSpec::default();
    let truth = perch_hil::aircraft::SharedSimTruth::new(perch_shared::model::Airframe::nominal())
        .expect("equilibrium");
    (
        truth.equilibrium().q_a_rad.to_degrees() + spec.centre_offset_deg,
        spec.centre_rate_deg_s,
    )
}

fn centre_arg() -> String {
    let (q, qd) = centre();
    format!("{q},{qd}")
}

fn read_json(path: &Path) -> Value {
    serde_json::from_slice(
        &std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())),
    )
    .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn read_lines(path: &Path) -> Vec<Value> {
    std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .lines()
        .map(|l| serde_json::from_str(l).expect("JSON line"))
        .collect()
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// perch-sitl flies only funnels its trust flags accept: neither flag is exit 2 naming
/// them; an unsigned funnel or another key's is refused by the firmware with the reason named;
/// `--allow-unsigned` flies the unsigned test funnel and says so; the trusted key's funnel
/// flies and its key ID is reported.
#[test]
fn campaigns_fly_only_funnels_their_trust_flags_accept() {
    let dir = tempfile::tempdir().unwrap();
    let signed = funnel_in(dir.path());
    let unsigned = unsigned_funnel_in(dir.path());
    let other_key = dir.path().join("other.pub");
    std::fs::write(
        &other_key,
        format!(
            "{}\n",
            perch_shared::funnel::signature::KeyLine {
                prefix: perch_shared::funnel::signature::PUBLIC_KEY_FILE_PREFIX,
                key: &perch_shared::funnel::signature::public_key_of(&[0x11; 32]),
            }
        ),
    )
    .unwrap();
    let out = dir.path().join("campaign");
    let campaign = |funnel: &Path, trust: &[&str]| {
        let mut args = vec![
            "campaign",
            "--funnel",
            s(funnel),
            "--n",
            "4",
            "--in-process",
            "--quiet",
            "--no-plot",
            "--out",
            s(&out),
        ];
        args.extend_from_slice(trust);
        let o = Proc::spawn("campaign", &args, None).finish(Duration::from_secs(120));
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert!(!err.contains("panicked"), "{err}");
        (o.status.code(), err)
    };
    let (code, err) = campaign(&signed, &[]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("--public-key"), "{err}");
    let key = public_key_of(&signed);
    let (code, err) = campaign(&unsigned, &["--public-key", &key]);
    assert_ne!(code, Some(0), "{err}");
    assert!(err.contains("is not signed"), "{err}");
    let (code, err) = campaign(&signed, &["--public-key", s(&other_key)]);
    assert_ne!(code, Some(0), "{err}");
    assert!(err.contains("not trusted here"), "{err}");
    let (code, err) = campaign(&unsigned, &["--allow-unsigned"]);
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("unsigned (allowed"), "{err}");
    let (code, err) = campaign(&signed, &["--public-key", &key]);
    assert_eq!(code, Some(0), "{err}");
    let id = perch_shared::funnel::signature::KeyId::of(
        &perch_shared::funnel::signature::public_key_of(&TEST_SECRET),
    );
    assert!(
        err.contains(&format!("signed by trusted key {id}")),
        "{err}"
    );
}

#[test]
fn campaign_of_200_touchdowns_over_iceoryx2_has_no_go_and_failed() {
    let dir = tempfile::tempdir().unwrap();
    let f = funnel_in(dir.path());
    let out = dir.path().join("campaign");
    let text = run_ok(
        &[
            "campaign",
            "--funnel",
            s(&f),
            "--public-key",
            &public_key_of(&f),
            "--n",
            "200",
            "--seed",
            "11",
            "--out",
            s(&out),
            "--quiet",
        ],
        None,
        Duration::from_secs(900),
    );
    let c = read_json(&out.join("campaign.json"));
    let m = &c["confusion"];
    let count = |k: &str| m[k].as_u64().unwrap_or_else(|| panic!("{k} missing: {c}"));
    // The soundness assertion: no GO on a touchdown that truly fails.
    assert_eq!(
        count("go_failed"),
        0,
        "GO & failed flights: {}",
        c["soundness_violations"]
    );
    assert_eq!(
        count("go_perched") + count("go_failed") + count("no_go_perched") + count("no_go_failed"),
        200
    );
    // ...and the check is not vacuous: the funnel was used and failures were flown.
    assert!(count("go_perched") > 0, "no GO at all: {c}");
    assert!(
        count("no_go_failed") > 0,
        "no failing touchdowns were flown: {c}"
    );
    assert!(
        c["by_stratum"]["safe-outside"]["no_go_perched"]
            .as_u64()
            .unwrap_or(0)
            > 0,
        "no truly safe state outside the funnel: {c}"
    );
    assert!(
        c["coverage_of_truly_safe"]
            .as_f64()
            .is_some_and(|v| (0.0..=1.0).contains(&v))
    );
    // every published frame was answered and measured; the default noise drops and corrupts
    let frames = c["frames"].as_u64().unwrap();
    let dropped = c["dropped_frames"].as_u64().unwrap();
    assert!(
        c["corrupted_frames"].as_u64().unwrap() > 0 && dropped > 0,
        "{c}"
    );
    assert_eq!(c["latency"]["samples"].as_u64().unwrap(), frames - dropped);
    assert!(c["latency"]["p50_us"].as_f64().unwrap() > 0.0);
    assert!(c["frames_per_second"].as_f64().unwrap() > 0.0);
    assert_eq!(c["transport_lost_frames"].as_u64(), Some(0));
    assert!(c["crc_rejected_by_supervisor"].as_u64().unwrap() > 0);
    let png = std::fs::read(out.join("campaign.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    assert!(text.contains("GO&failed 0"), "{text}");
}

/// A campaign flies the airframe its funnel was certified for. With the certified 200 g
/// funnel (leg-angle coordinates, from `perch funnel --set mass_kg=0.2`), every reported
/// outcome is the 200 g airframe's true outcome from the actual touchdown state (re-simulated
/// here), and every actual touchdown inside the funnel perched. (Before the aircraft took its
/// airframe from the funnel it flew the nominal one: in a 200-flight campaign, seed 3, 32 of
/// the 75 touchdowns inside this funnel were reported failed.)
#[test]
fn campaign_judges_touchdowns_on_the_funnels_airframe() {
    use perch_host::funnel::pipeline::{self, FunnelSettings};
    use perch_shared::model::{self, Airframe, RAD_PER_DEG};
    use perch_shared::sim::{self, SimSettings};
    let af = Airframe {
        mass_kg: 0.2,
        ..Airframe::nominal()
    };
    let o = pipeline::generate(&af, &FunnelSettings::default(), &|_, _, _| {}).expect("funnel");
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("funnel-200g.bin");
    write_signed(&o.funnel, &f);
    let out = dir.path().join("campaign");
    run_ok(
        &[
            "campaign",
            "--funnel",
            s(&f),
            "--public-key",
            &public_key_of(&f),
            "--n",
            "60",
            "--seed",
            "3",
            "--out",
            s(&out),
            "--quiet",
            "--no-plot",
        ],
        None,
        Duration::from_secs(600),
    );
    let eq = model::equilibrium(&af).unwrap();
    let flights = read_lines(&out.join("flights.jsonl"));
    assert_eq!(flights.len(), 60);
    let mut inside = 0;
    for fl in &flights {
        let a = &fl["actual"];
        let x = [
            a["q_a_deg"].as_f64().unwrap() * RAD_PER_DEG,
            a["q_a_dot_deg_s"].as_f64().unwrap() * RAD_PER_DEG,
        ];
        let perched = fl["outcome"]["perched"].as_bool().unwrap();
        let truth = sim::simulate(&af, &eq, x, &SimSettings::default(), |_, _| {}).is_perched();
        assert_eq!(
            perched, truth,
            "flight {}: reported {perched}",
            fl["flight_id"]
        );
        if o.funnel.inside(x) {
            inside += 1;
            assert!(
                perched,
                "flight {} is inside the funnel but failed",
                fl["flight_id"]
            );
        }
    }
    assert!(inside > 10, "only {inside} touchdowns inside the funnel");
}

#[test]
fn record_then_replay_is_deterministic_and_identical_to_the_live_run() {
    let dir = tempfile::tempdir().unwrap();
    let f = funnel_in(dir.path());
    let out = dir.path().join("live");
    let tlog = dir.path().join("live.tlog");
    run_ok(
        &[
            "campaign",
            "--funnel",
            s(&f),
            "--public-key",
            &public_key_of(&f),
            "--n",
            "12",
            "--seed",
            "5",
            "--out",
            s(&out),
            "--record",
            s(&tlog),
            "--quiet",
            "--no-plot",
        ],
        None,
        Duration::from_secs(300),
    );
    let live = read_lines(&out.join("decisions.jsonl"));
    assert!(
        live.len() >= 12,
        "expected at least one decision per flight, got {}",
        live.len()
    );
    assert!(
        live.iter().any(|d| d["verdict"] == "GO"),
        "no GO in the live run"
    );
    let key = public_key_of(&f);
    let replay = |name: &str, mode: &[&str]| {
        let path = dir.path().join(name);
        let mut args = vec![
            "replay",
            s(&tlog),
            "--funnel",
            s(&f),
            "--public-key",
            &key,
            "--decisions",
            s(&path),
        ];
        args.extend_from_slice(mode);
        run_ok(&args, None, Duration::from_secs(300));
        read_lines(&path)
    };
    let a = replay("a.jsonl", &["--fast"]);
    let b = replay("b.jsonl", &["--fast"]);
    assert_eq!(a, b, "two replays differ");
    assert_eq!(a, live, "the replay differs from the live run");
    // the live run itself is deterministic for its seed (all but the timing figures)...
    let again = dir.path().join("again");
    run_ok(
        &[
            "campaign",
            "--funnel",
            s(&f),
            "--public-key",
            &public_key_of(&f),
            "--n",
            "12",
            "--seed",
            "5",
            "--out",
            s(&again),
            "--quiet",
            "--no-plot",
        ],
        None,
        Duration::from_secs(300),
    );
    assert_eq!(
        read_lines(&again.join("decisions.jsonl")),
        live,
        "same seed, other decisions"
    );
    let strip = |mut v: Value| {
        for k in ["latency", "frames_per_second", "wall_time_s"] {
            v.as_object_mut().expect("object").remove(k);
        }
        v
    };
    let first = strip(read_json(&out.join("campaign.json")));
    assert_eq!(strip(read_json(&again.join("campaign.json"))), first);
    // ...and the seed matters
    let other = dir.path().join("other");
    run_ok(
        &[
            "campaign",
            "--funnel",
            s(&f),
            "--public-key",
            &public_key_of(&f),
            "--n",
            "12",
            "--seed",
            "6",
            "--out",
            s(&other),
            "--quiet",
            "--no-plot",
        ],
        None,
        Duration::from_secs(300),
    );
    assert_ne!(
        read_json(&other.join("commands.json")),
        read_json(&out.join("commands.json"))
    );
    assert_ne!(read_lines(&other.join("decisions.jsonl")), live);

    // paced replay (50× real time) through the same path gives the same decisions
    let paced = replay("paced.jsonl", &["--speed", "50"]);
    assert_eq!(paced, live, "paced replay differs from the live run");
    // The decisions are in the log too, as standard MAVLink: replay and pymavlink read them.
    check_decisions_in_the_log(dir.path(), &f, &tlog, &live);
}

// --- a .tlog written the way pymavlink writes it (`struct.pack('>Q', usec) + msg.get_msgbuf()`)

mod foreign {
    use mavlink::dialects::common::*;
    use mavlink::{MAVLinkV1MessageRaw, MAVLinkV2MessageRaw, MavHeader};

    pub const T0_US: u64 = 1_700_000_000_000_000;

    pub fn v2(sys: u8, comp: u8, seq: u8, msg: &MavMessage) -> Vec<u8> {
        let mut raw = MAVLinkV2MessageRaw::new();
        raw.serialize_message(
            MavHeader {
                system_id: u32::from(sys),
                component_id: comp,
                sequence: seq,
            },
            msg,
        );
        raw.raw_bytes().to_vec()
    }

    pub fn v1(sys: u8, comp: u8, seq: u8, msg: &MavMessage) -> Vec<u8> {
        let mut raw = MAVLinkV1MessageRaw::new();
        raw.serialize_message(
            MavHeader {
                system_id: u32::from(sys),
                component_id: comp,
                sequence: seq,
            },
            msg,
        );
        raw.raw_bytes().to_vec()
    }

    fn heartbeat(mavtype: MavType) -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype,
            autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            base_mode: MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED,
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        })
    }

    fn landed(s: MavLandedState) -> MavMessage {
        MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
            vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
            landed_state: s,
        })
    }

    /// A stretch of attitude telemetry (and heartbeats) with no landed state at all: nothing
    /// in it asks the supervisor for a decision.
    pub fn attitude_only(out: &mut Vec<u8>, start_us: u64, pitch_deg: f64) {
        let mut seq = 0u8;
        out.extend_from_slice(&start_us.to_be_bytes());
        out.extend_from_slice(&v2(1, 1, seq, &heartbeat(MavType::MAV_TYPE_FIXED_WING)));
        for k in 1..=150u64 {
            seq = seq.wrapping_add(1);
            let t_us = start_us + k * 10_000;
            out.extend_from_slice(&t_us.to_be_bytes());
            out.extend_from_slice(&v2(
                1,
                1,
                seq,
                &attitude((t_us / 1000) as u32, pitch_deg, 0.0),
            ));
        }
    }

    pub fn attitude(t_ms: u32, pitch_deg: f64, rate_deg_s: f64) -> MavMessage {
        let h = 0.5 * pitch_deg.to_radians();
        MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA {
            time_boot_ms: t_ms,
            q1: h.cos() as f32,
            q2: 0.0,
            q3: h.sin() as f32,
            q4: 0.0,
            rollspeed: 0.0,
            pitchspeed: rate_deg_s.to_radians() as f32,
            yawspeed: 0.0,
        })
    }

    /// One approach: 1.5 s of attitude at 100 Hz gliding into (q_td, q̇_td) at contact, a
    /// ground station's v1 heartbeat and unrelated messages mixed in, then ON_GROUND.
    pub fn flight(out: &mut Vec<u8>, start_us: u64, q_td: f64, qd_td: f64) {
        let mut seq = 0u8;
        let rec = |out: &mut Vec<u8>, t_us: u64, frame: Vec<u8>| {
            out.extend_from_slice(&t_us.to_be_bytes());
            out.extend_from_slice(&frame);
        };
        let mut next = || {
            seq = seq.wrapping_add(1);
            seq
        };
        rec(
            out,
            start_us,
            v2(1, 1, next(), &heartbeat(MavType::MAV_TYPE_FIXED_WING)),
        );
        rec(
            out,
            start_us + 100,
            v1(255, 190, 0, &heartbeat(MavType::MAV_TYPE_GCS)),
        );
        rec(
            out,
            start_us + 200,
            v2(
                1,
                1,
                next(),
                &landed(MavLandedState::MAV_LANDED_STATE_LANDING),
            ),
        );
        let contact_us = start_us + 1_500_000;
        for k in 0..=150u64 {
            let t_us = start_us + 1_000 + k * 10_000;
            let dt = (t_us as f64 - contact_us as f64) * 1e-6;
            let frame = v2(
                1,
                1,
                next(),
                &attitude((t_us / 1000) as u32, q_td + qd_td * dt, qd_td),
            );
            rec(out, t_us, frame);
            if k % 10 == 0 {
                let status = MavMessage::SYS_STATUS(SYS_STATUS_DATA::default());
                rec(out, t_us + 50, v2(1, 1, next(), &status));
            }
            if k % 100 == 0 && k > 0 {
                rec(
                    out,
                    t_us + 80,
                    v2(1, 1, next(), &heartbeat(MavType::MAV_TYPE_FIXED_WING)),
                );
            }
        }
        // contact, right after the attitude sample at 1.491 s... the last one is at 1.501 s
        rec(
            out,
            start_us + 1_502_000,
            v2(
                1,
                1,
                next(),
                &landed(MavLandedState::MAV_LANDED_STATE_ON_GROUND),
            ),
        );
        for k in 0..10u64 {
            let t_us = start_us + 1_511_000 + k * 10_000;
            rec(
                out,
                t_us,
                v2(1, 1, next(), &attitude((t_us / 1000) as u32, q_td, 0.0)),
            );
        }
    }
}

/// Issue 26, finding 15: a replay whose log leads the supervisor to no decision at all is a
/// failure (exit 1, the reason named), not a silent success; its outputs are still written.
#[test]
fn a_replay_that_makes_no_decision_exits_1() {
    let dir = tempfile::tempdir().unwrap();
    let f = funnel_in(dir.path());
    let mut bytes = Vec::new();
    foreign::attitude_only(&mut bytes, foreign::T0_US, 97.0);
    let tlog = dir.path().join("no-landing.tlog");
    std::fs::write(&tlog, &bytes).unwrap();
    let decisions = dir.path().join("d.jsonl");
    let out = Proc::spawn(
        "replay without a landing",
        &[
            "replay",
            s(&tlog),
            "--funnel",
            s(&f),
            "--public-key",
            &public_key_of(&f),
            "--fast",
            "--decisions",
            s(&decisions),
        ],
        None,
    )
    .finish(Duration::from_secs(120));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("made no decision"), "{err}");
    assert!(decisions.exists());
}

/// Issue 26, finding 15: SIGTERM ends a campaign with the conventional 143 (128 + 15), SIGINT
/// with 130.
#[test]
fn sigterm_ends_a_campaign_with_143() {
    let dir = tempfile::tempdir().unwrap();
    let f = funnel_in(dir.path());
    let out = dir.path().join("set");
    let p = Proc::spawn("campaign", &campaign_args(&f, &out, "5000", &[]), None);
    std::thread::sleep(Duration::from_millis(2500));
    let status = Command::new("kill")
        .args(["-TERM", &p.pid().to_string()])
        .status()
        .expect("run kill");
    assert!(status.success());
    let o = p.finish(Duration::from_secs(30));
    assert_eq!(
        o.status.code(),
        Some(143),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn a_foreign_pymavlink_style_tlog_replays_and_bad_records_are_reported_not_fatal() {
    let dir = tempfile::tempdir().unwrap();
    let f = funnel_in(dir.path());
    // Flight 0 at the funnel's centre region, flight 1 far outside, 10 s apart.
    let mut bytes = Vec::new();
    let (cq, cqd) = centre();
    foreign::flight(&mut bytes, foreign::T0_US, cq, cqd);
    let first_len = bytes.len();
    foreign::flight(&mut bytes, foreign::T0_US + 10_000_000, 110.0, -70.0);
    let clean = dir.path().join("foreign.tlog");
    std::fs::write(&clean, &bytes).unwrap();

    let replay = |tlog: &Path, name: &str| {
        let path = dir.path().join(name);
        let text = run_ok(
            &[
                "replay",
                s(tlog),
                "--funnel",
                s(&f),
                "--public-key",
                &public_key_of(&f),
                "--fast",
                "--decisions",
                s(&path),
            ],
            None,
            Duration::from_secs(300),
        );
        (read_lines(&path), text)
    };
    let (d, _) = replay(&clean, "clean.jsonl");
    let verdicts: Vec<(u64, &str, &str)> = d
        .iter()
        .map(|x| {
            (
                x["flight"].as_u64().unwrap(),
                x["event"].as_str().unwrap(),
                x["verdict"].as_str().unwrap(),
            )
        })
        .collect();
    assert_eq!(
        verdicts,
        vec![
            (0, "contact-verdict", "GO"),
            (1, "contact-verdict", "NO-GO")
        ],
        "{d:?}"
    );
    let q = d[0]["q_a_deg"].as_f64().unwrap();
    assert!((q - cq).abs() < 0.2, "judged q_A {q}, flown {cq}");

    // The same log with garbage between the flights and a truncated last record: the good
    // records still replay to the same decisions, and both problems are named.
    let mut damaged = bytes[..first_len].to_vec();
    damaged.extend_from_slice(b"\x00\x01garbage from a broken link\xfd\x09\xff");
    damaged.extend_from_slice(&bytes[first_len..bytes.len() - 5]);
    let bad = dir.path().join("damaged.tlog");
    std::fs::write(&bad, &damaged).unwrap();
    let (d2, text) = replay(&bad, "damaged.jsonl");
    assert_eq!(d2, d, "damaged log decided differently");
    assert!(text.contains("garbage at bytes"), "{text}");
    assert!(text.contains("truncated record at byte"), "{text}");

    // Pure garbage is a clear error, not a panic.
    let junk = dir.path().join("junk.tlog");
    std::fs::File::create(&junk)
        .unwrap()
        .write_all(b"not a telemetry log\n")
        .unwrap();
    let out = Proc::spawn(
        "replay",
        &[
            "replay",
            s(&junk),
            "--funnel",
            s(&f),
            "--public-key",
            &public_key_of(&f),
            "--fast",
        ],
        None,
    )
    .finish(Duration::from_secs(60));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("no valid tlog record"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

/// Waits up to `limit` for a decision record matching `pred`.
fn wait_for(
    sub: &perch_hil::transport::DecisionSubscriber,
    limit: Duration,
    mut pred: impl FnMut(&perch_hil::wire::DecisionRecord) -> bool,
    seen: &mut Vec<perch_hil::wire::DecisionRecord>,
) -> Option<perch_hil::wire::DecisionRecord> {
    let start = Instant::now();
    while start.elapsed() < limit {
        while let Some(r) = transport::receive_decision(sub).expect("receive") {
            seen.push(r);
            if pred(&r) {
                return Some(r);
            }
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    None
}

#[test]
fn killed_aircraft_is_no_go_stale_and_restarts_are_served() {
    let dir = tempfile::tempdir().unwrap();
    let f = funnel_in(dir.path());
    let prefix = generated_prefix("kill");
    // Dropped last: removes what iceoryx2 leaves of the private domain once all is stopped.
    let _domain = Domain(prefix.clone());
    let stats = dir.path().join("supervisor.json");
    let key = public_key_of(&f);
    let supervisor_args = [
        "supervisor",
        "--funnel",
        s(&f),
        "--public-key",
        &key,
        "--stats",
        s(&stats),
    ];
    let supervisor = Proc::spawn("supervisor", &supervisor_args, Some(&prefix));
    let observer = Transport::open("sitl_test_observer", Some(&prefix)).unwrap();
    let sub = observer.decision_subscriber().unwrap();
    let mut seen = Vec::new();

    // A real-time approach (contact at 2 s), killed 0.5 s in: mid-approach.
    let c = centre_arg();
    let aircraft = Proc::spawn(
        "aircraft",
        &["aircraft", "--command", &c, "--speed", "1"],
        Some(&prefix),
    );
    let first = wait_for(
        &sub,
        Duration::from_secs(20),
        |r| r.source() == DecisionSource::Frame,
        &mut seen,
    );
    assert!(
        first.is_some(),
        "the supervisor never answered the aircraft"
    );
    std::thread::sleep(Duration::from_millis(500));
    let pid = aircraft.pid();
    aircraft.crash();
    let killed_at = Instant::now();
    let stale = wait_for(
        &sub,
        Duration::from_secs(3),
        |r| r.source() == DecisionSource::Watchdog && r.reason == 200,
        &mut seen,
    )
    .unwrap_or_else(|| panic!("no stale NO-GO within 3 s of killing pid {pid}"));
    assert_eq!(stale.verdict(), Verdict::NoGo);
    // stale bound 100 ms; 3 s allows for a loaded machine
    assert!(killed_at.elapsed() < Duration::from_secs(3));
    let dead = wait_for(&sub, Duration::from_secs(5), |r| r.reason == 201, &mut seen);
    assert!(
        dead.is_some_and(|r| r.verdict() == Verdict::NoGo),
        "the dead publisher was not noticed"
    );
    let before_restart = seen.len();
    assert!(
        seen.iter().all(|r| r.verdict() == Verdict::NoGo),
        "a GO before any contact"
    );

    // A restarted aircraft is served.
    let decisions = dir.path().join("restart.jsonl");
    run_ok(
        &[
            "aircraft",
            "--command",
            &c,
            "--flight-offset",
            "1",
            "--decisions",
            s(&decisions),
        ],
        Some(&prefix),
        Duration::from_secs(120),
    );
    let d = read_lines(&decisions);
    assert!(
        d.iter()
            .any(|x| x["flight"] == 1 && x["event"] == "contact-verdict" && x["verdict"] == "GO"),
        "restarted aircraft not served: {d:?}"
    );
    let _ = wait_for(&sub, Duration::from_millis(200), |_| false, &mut seen);
    assert!(seen.len() > before_restart);

    // Crash the supervisor too: its stale shared memory must not block the next one.
    supervisor.crash();
    let supervisor2 = Proc::spawn("supervisor", &supervisor_args, Some(&prefix));
    let decisions2 = dir.path().join("after-crash.jsonl");
    run_ok(
        &[
            "aircraft",
            "--command",
            &c,
            "--flight-offset",
            "2",
            "--decisions",
            s(&decisions2),
        ],
        Some(&prefix),
        Duration::from_secs(120),
    );
    let d2 = read_lines(&decisions2);
    assert!(
        d2.iter()
            .any(|x| x["flight"] == 2 && x["event"] == "contact-verdict"),
        "not served after a supervisor crash: {d2:?}"
    );
    let out = supervisor2.stop();
    assert!(
        out.status.success(),
        "supervisor did not end cleanly on SIGTERM: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let st = read_json(&stats);
    assert!(st["frames"].as_u64().unwrap() > 0, "{st}");
}

/// The in-process lockstep mode (firmware core driven directly, for statistics) and the
/// reference iceoryx2 path give the same decisions and the same flights on the same seed.
#[test]
fn in_process_and_iceoryx2_campaigns_decide_identically() {
    let dir = tempfile::tempdir().unwrap();
    let f = funnel_in(dir.path());
    let key = public_key_of(&f);
    let run = |name: &str, extra: &[&str]| {
        let out = dir.path().join(name);
        let mut args = vec![
            "campaign",
            "--funnel",
            s(&f),
            "--public-key",
            &key,
            "--n",
            "40",
            "--seed",
            "21",
            "--quiet",
            "--no-plot",
            "--out",
        ];
        args.push(s(&out));
        args.extend_from_slice(extra);
        run_ok(&args, None, Duration::from_secs(600));
        out
    };
    let ipc = run("iceoryx2", &[]);
    let local = run("in-process", &["--in-process", "--threads", "2"]);
    for file in ["decisions.jsonl", "flights.jsonl"] {
        let a = std::fs::read(ipc.join(file)).unwrap();
        let b = std::fs::read(local.join(file)).unwrap();
        assert!(!a.is_empty());
        assert!(a == b, "{file} differs between iceoryx2 and in-process");
    }
    let (a, b) = (
        read_json(&ipc.join("campaign.json")),
        read_json(&local.join("campaign.json")),
    );
    assert_eq!(a["mode"], "iceoryx2");
    assert_eq!(b["mode"], "in-process");
    for k in [
        "confusion",
        "go_recall_inside",
        "false_go_around_inside",
        "inside_by_stratum",
    ] {
        assert_eq!(a[k], b[k], "{k}");
    }
    assert_eq!(b["go_failed"].as_u64(), Some(0));
}

/// Noise three times the declared model: the estimator's residual test says NO-GO with its own
/// reason, and nothing unsound gets through.
#[test]
fn noise_beyond_the_declared_model_is_refused_as_sensor_mismatch() {
    let dir = tempfile::tempdir().unwrap();
    let f = funnel_in(dir.path());
    let out = dir.path().join("noisy");
    run_ok(
        &[
            "campaign",
            "--funnel",
            s(&f),
            "--public-key",
            &public_key_of(&f),
            "--n",
            "60",
            "--seed",
            "4",
            "--quiet",
            "--no-plot",
            "--in-process",
            "--out",
            s(&out),
            "--noise",
            "pitch=0.3,rate=1.5,range=0.01,velocity=0.05,drop=0.002,corrupt=0.002",
        ],
        None,
        Duration::from_secs(600),
    );
    let c = read_json(&out.join("campaign.json"));
    assert_eq!(c["go_failed"].as_u64(), Some(0), "{c}");
    let by = c["decided_by"].as_object().unwrap();
    let mismatches: u64 = by
        .iter()
        .filter(|(k, _)| k.ends_with(":sensor-mismatch"))
        .map(|(_, v)| v.as_u64().unwrap())
        .sum();
    assert!(
        mismatches >= 50,
        "only {mismatches} sensor-mismatch decisions: {c}"
    );
}

/// A ground-station tool reads the decisions from a recorded .tlog: pymavlink (installed here
/// into a local venv under the target directory) finds one STATUSTEXT "PERCH …" with its
/// PERCH_VRD and PERCH_V per decision, and `replay` reads the same decisions back.
fn check_decisions_in_the_log(dir: &Path, f: &Path, tlog: &Path, decisions: &[Value]) {
    assert!(!decisions.is_empty());
    // replay reads the recorded decisions back
    let recorded = dir.join("recorded.jsonl");
    run_ok(
        &[
            "replay",
            s(tlog),
            "--funnel",
            s(f),
            "--public-key",
            &public_key_of(f),
            "--fast",
            "--recorded-decisions",
            s(&recorded),
            "--decisions",
            s(&dir.join("replay-again.jsonl")),
        ],
        None,
        Duration::from_secs(600),
    );
    let back = read_lines(&recorded);
    assert_eq!(back.len(), decisions.len());
    for (d, r) in decisions.iter().zip(&back) {
        let go = d["verdict"] == "GO";
        assert_eq!(r["verdict_value"].as_i64() == Some(1), go, "{d} {r}");
        let text = r["text"].as_str().unwrap();
        let want = format!(
            "PERCH {} {}",
            if go { "GO" } else { "NOGO" },
            d["reason"].as_str().unwrap()
        );
        assert!(text.starts_with(&want), "{text} vs {want}");
    }
    // pymavlink, from the project's venv (scripts/py-venv.sh; a missing one FAILS the test)
    let python =
        perch_tests::python_tools(bin().parent().and_then(Path::parent).expect("target dir"))
            .python;
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/read_decisions.py");
    let out = Command::new(&python)
        .arg(&script)
        .arg(tlog)
        .output()
        .expect("run pymavlink");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let seen: Vec<Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("JSON line"))
        .collect();
    assert_eq!(seen.len(), decisions.len(), "pymavlink saw {seen:?}");
    for (d, p) in decisions.iter().zip(&seen) {
        let go = d["verdict"] == "GO";
        assert_eq!(p["verdict_value"].as_i64() == Some(1), go, "{d} {p}");
        // ERROR for a NO-GO at touchdown, WARNING for a go-around, NOTICE for a GO.
        let severity = match (d["event"].as_str(), go) {
            (Some("contact-verdict"), false) => 3,
            (Some("contact-verdict"), true) => 5,
            _ => 4,
        };
        assert_eq!(p["severity"].as_i64(), Some(severity), "{d} {p}");
        assert!(p["text"].as_str().unwrap().starts_with("PERCH "));
        assert!(p["v"].is_number());
    }
}

// --- hardening (issue 11): whole output sets, one run per directory and prefix, signals and
// children, no silent success, arguments checked before any work.

/// PIDs of the processes whose command line holds `needle` (an argument such as a prefix).
/// The public key file beside `funnel` ([`funnel_in`]), as a flag value that lives as long as
/// the test process (argument lists borrow it).
fn trusted(funnel: &Path) -> &'static str {
    Box::leak(public_key_of(funnel).into_boxed_str())
}

fn processes_with(needle: &str) -> Vec<u32> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        if let Ok(cmd) = std::fs::read(e.path().join("cmdline"))
            && cmd.split(|b| *b == 0).any(|a| a == needle.as_bytes())
        {
            out.push(pid);
        }
    }
    out
}

/// Waits up to `limit` until no process holds `needle` on its command line; those left.
fn wait_gone(needle: &str, limit: Duration) -> Vec<u32> {
    let start = Instant::now();
    loop {
        let left = processes_with(needle);
        if left.is_empty() || start.elapsed() > limit {
            return left;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Sends SIGINT to a process we started.
fn interrupt(pid: u32) {
    let status = Command::new("kill")
        .args(["-INT", &pid.to_string()])
        .status()
        .expect("run kill");
    assert!(status.success());
}

/// Names in a directory, sorted.
fn names_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// Asserts that `out` holds one complete campaign set of `n` touchdowns (`--no-plot`, over
/// iceoryx2) and returns its `commands.json` (deterministic for a seed).
fn assert_complete_set(out: &Path, n: usize) -> Vec<u8> {
    let names = names_in(out);
    assert_eq!(
        names,
        [
            "aircraft.json",
            "campaign.json",
            "commands.json",
            "decisions.jsonl",
            "flights.jsonl",
            "sensors.toml",
            "supervisor.json"
        ],
        "{}",
        out.display()
    );
    assert_eq!(read_json(&out.join("campaign.json"))["n"], n as u64);
    assert_eq!(read_lines(&out.join("flights.jsonl")).len(), n);
    std::fs::read(out.join("commands.json")).unwrap()
}

/// `campaign --n N --no-plot --quiet --out OUT --funnel F` and `extra` arguments.
fn campaign_args<'a>(f: &'a Path, out: &'a Path, n: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut a = vec![
        "campaign",
        "--funnel",
        s(f),
        "--n",
        n,
        "--seed",
        "3",
        "--out",
        s(out),
        "--quiet",
        "--no-plot",
        "--public-key",
        trusted(f),
    ];
    a.extend_from_slice(extra);
    a
}

/// Runs a campaign of `n` touchdowns into `out` and checks its set ([`assert_complete_set`]).
fn published_set(f: &Path, out: &Path, n: usize) -> Vec<u8> {
    let n_arg = n.to_string();
    run_ok(
        &campaign_args(f, out, &n_arg, &[]),
        None,
        Duration::from_secs(300),
    );
    assert_complete_set(out, n)
}

#[test]
fn an_interrupted_or_refused_campaign_leaves_the_previous_set_whole() {
    let dir = tempfile::tempdir().unwrap();
    let f = funnel_in(dir.path());
    let out = dir.path().join("set");
    let old = published_set(&f, &out, 3);
    let old_report = std::fs::read(out.join("campaign.json")).unwrap();
    // A bigger campaign into the same directory (longer than the wait below), interrupted: before
    // its commands.json (5000 touchdowns) replaced the old one beside the old flights.
    let p = Proc::spawn("campaign", &campaign_args(&f, &out, "5000", &[]), None);
    std::thread::sleep(Duration::from_millis(2500));
    interrupt(p.pid());
    let o = p.finish(Duration::from_secs(30));
    assert_eq!(
        o.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(assert_complete_set(&out, 3), old);
    assert_eq!(
        std::fs::read(out.join("campaign.json")).unwrap(),
        old_report
    );
    // no stray temporaries beside it: only the set and its lock
    assert_eq!(
        names_in(dir.path()),
        [
            ".set.lock",
            "set",
            "sitl-test-funnel.json",
            "sitl-test-funnel.pub"
        ]
    );
}

#[test]
fn two_campaigns_into_one_directory_or_one_prefix_exactly_one_runs() {
    let dir = tempfile::tempdir().unwrap();
    let f = funnel_in(dir.path());
    let check_pair = |a: Proc, b: Proc, what: &str| {
        let (pa, pb) = (a.pid(), b.pid());
        let (oa, ob) = (
            a.finish(Duration::from_secs(300)),
            b.finish(Duration::from_secs(300)),
        );
        let codes = (oa.status.code(), ob.status.code());
        let (refused, holder) = match codes {
            (Some(0), Some(2)) => (&ob, pa),
            (Some(2), Some(0)) => (&oa, pb),
            _ => panic!(
                "{what}: exit codes {codes:?}\n{}\n{}",
                String::from_utf8_lossy(&oa.stderr),
                String::from_utf8_lossy(&ob.stderr)
            ),
        };
        let err = String::from_utf8_lossy(&refused.stderr);
        assert!(
            err.contains(&format!("PID {holder}")) && err.contains("lock"),
            "{what}: {err}"
        );
    };
    // one --out, two prefixes (generated)
    let out = dir.path().join("shared-out");
    let a = Proc::spawn("campaign a", &campaign_args(&f, &out, "20", &[]), None);
    let b = Proc::spawn("campaign b", &campaign_args(&f, &out, "20", &[]), None);
    check_pair(a, b, "one --out");
    assert_complete_set(&out, 20);
    // one prefix, two outputs
    let prefix = generated_prefix("oneprefix");
    let _domain = Domain(prefix.clone());
    let (o1, o2) = (dir.path().join("o1"), dir.path().join("o2"));
    let a = Proc::spawn(
        "campaign a",
        &campaign_args(&f, &o1, "20", &[]),
        Some(&prefix),
    );
    let b = Proc::spawn(
        "campaign b",
        &campaign_args(&f, &o2, "20", &[]),
        Some(&prefix),
    );
    check_pair(a, b, "one --service-prefix");
    let done = if o1.exists() { &o1 } else { &o2 };
    assert_complete_set(done, 20);
    assert!(
        !(o1.exists() && o2.exists()),
        "the refused run wrote its output"
    );
}

/// SIGINT must end a command within this (the bound), children included.
const SIGNAL_BOUND: Duration = Duration::from_millis(200);

/// Time from SIGINT to the process's exit, and its exit code.
fn time_to_exit(p: Proc) -> (Duration, Option<i32>) {
    let pid = p.pid();
    interrupt(pid);
    let t = Instant::now();
    let o = p.finish(Duration::from_secs(30));
    (t.elapsed(), o.status.code())
}

#[test]
fn signals_end_paced_replays_and_campaigns_at_once_and_children_follow() {
    let dir = tempfile::tempdir().unwrap();
    let f = funnel_in(dir.path());
    // A log whose second flight is due an hour after the first (paced at real time).
    let mut bytes = Vec::new();
    let (cq, cqd) = centre();
    foreign::flight(&mut bytes, foreign::T0_US, cq, cqd);
    foreign::flight(&mut bytes, foreign::T0_US + 3_600_000_000, cq, cqd);
    let tlog = dir.path().join("far.tlog");
    std::fs::write(&tlog, &bytes).unwrap();
    let prefix = generated_prefix("paced");
    let _domain = Domain(prefix.clone());
    let p = Proc::spawn(
        "paced replay",
        &[
            "replay",
            s(&tlog),
            "--funnel",
            s(&f),
            "--speed",
            "1",
            "--public-key",
            trusted(&f),
        ],
        Some(&prefix),
    );
    std::thread::sleep(Duration::from_secs(4)); // the first flight is replayed (1.6 s of log)
    let (t, code) = time_to_exit(p);
    assert_eq!(code, Some(130));
    assert!(t < SIGNAL_BOUND, "paced replay took {t:?} to end");
    assert_eq!(
        wait_gone(&prefix, Duration::from_secs(2)),
        Vec::<u32>::new()
    );
    // an absurd pace is refused at once instead of waiting forever
    let o = Proc::spawn(
        "replay",
        &[
            "replay",
            s(&tlog),
            "--funnel",
            s(&f),
            "--speed",
            "1e-300",
            "--public-key",
            trusted(&f),
        ],
        None,
    )
    .finish(Duration::from_secs(5));
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // a campaign, its aircraft and supervisor busy flying
    let prefix = generated_prefix("sigcamp");
    let _domain2 = Domain(prefix.clone());
    let out = dir.path().join("c");
    let p = Proc::spawn(
        "campaign",
        &campaign_args(&f, &out, "5000", &[]),
        Some(&prefix),
    );
    std::thread::sleep(Duration::from_millis(2500));
    let (t, code) = time_to_exit(p);
    assert_eq!(code, Some(130));
    assert!(t < SIGNAL_BOUND, "campaign took {t:?} to end");
    assert_eq!(
        wait_gone(&prefix, Duration::from_secs(2)),
        Vec::<u32>::new()
    );
    assert!(
        !out.exists(),
        "an interrupted first campaign published a set"
    );
}

/// SIGKILLs a campaign `kills` times at pseudo-random moments (seeded, so a failure repeats)
/// of its run into one directory, each under its own prefix. After every kill: the directory
/// holds the complete previous set; within 2 s no process of the run is left (its children
/// got SIGTERM from PR_SET_PDEATHSIG); and after `perch-sitl clean`, neither `/dev/shm` nor
/// iceoryx2's directories hold a file of its prefix. Finally a run publishes a new set and
/// removes what the kills left beside the directory.
fn kill_campaigns(kills: u32) {
    let dir = tempfile::tempdir().unwrap();
    let f = funnel_in(dir.path());
    let out = dir.path().join("killed");
    let old = published_set(&f, &out, 5);
    let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
    let iox = perch_hil::transport::config_for(None).unwrap();
    let iox_dirs = [
        PathBuf::from("/dev/shm"),
        PathBuf::from(iox.global.node_dir().to_string()),
        PathBuf::from(iox.global.service_dir().to_string()),
    ];
    for k in 0..kills {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        // a run of --n 5 takes about 2 to 5 s here: kill anywhere in its first 4 s
        let after = Duration::from_millis(state % 4000);
        let prefix = generated_prefix(&format!("kill{k}"));
        let p = Proc::spawn(
            "campaign",
            &campaign_args(&f, &out, "5", &[]),
            Some(&prefix),
        );
        std::thread::sleep(after);
        p.crash();
        let left = wait_gone(&prefix, Duration::from_secs(2));
        assert!(
            left.is_empty(),
            "kill {k} at {after:?}: processes {left:?} left over"
        );
        // the old set (a run that finished before the kill published an equal new one)
        assert_eq!(assert_complete_set(&out, 5), old, "kill {k} at {after:?}");
        run_ok(&["clean"], None, Duration::from_secs(30));
        for d in &iox_dirs {
            assert!(
                !perch_hil::domain::has_files_in(d, &prefix),
                "kill {k} at {after:?}: {} holds files of {prefix}",
                d.display()
            );
        }
        assert!(!perch_hil::domain::lock_path(&prefix).exists());
    }
    assert_eq!(published_set(&f, &out, 5), old);
    assert_eq!(
        names_in(dir.path()),
        [
            ".killed.lock",
            "killed",
            "sitl-test-funnel.json",
            "sitl-test-funnel.pub"
        ]
    );
}

/// Two kills in the default suite; the loop of 50 is the soak's.
#[test]
fn killed_campaigns_leave_a_whole_set_no_process_and_nothing_in_shared_memory() {
    kill_campaigns(2);
}

/// The soak: 50 kills (about two minutes; `scripts/soak.sh` runs it).
#[test]
#[ignore = "soak, minutes: scripts/soak.sh"]
fn fifty_killed_campaigns_leave_a_whole_set_no_process_and_nothing_in_shared_memory() {
    kill_campaigns(50);
}

#[test]
fn an_interrupted_record_without_traffic_keeps_the_old_log() {
    let dir = tempfile::tempdir().unwrap();
    let tlog = dir.path().join("old.tlog");
    std::fs::write(&tlog, b"an earlier recording").unwrap();
    let prefix = generated_prefix("recnone");
    let _domain = Domain(prefix.clone());
    let p = Proc::spawn("record", &["record", "--out", s(&tlog)], Some(&prefix));
    std::thread::sleep(Duration::from_millis(1500));
    let (_, code) = time_to_exit(p);
    assert_eq!(code, Some(130));
    assert_eq!(std::fs::read(&tlog).unwrap(), b"an earlier recording");
    assert_eq!(names_in(dir.path()), ["old.tlog"]);
}

/// Replays `bytes` as a log; exit code and stderr.
fn replay_bytes(dir: &Path, f: &Path, name: &str, bytes: &[u8]) -> (Option<i32>, String) {
    let tlog = dir.join(name);
    std::fs::write(&tlog, bytes).unwrap();
    let o = Proc::spawn(
        "replay",
        &[
            "replay",
            s(&tlog),
            "--funnel",
            s(f),
            "--fast",
            "--public-key",
            trusted(f),
        ],
        None,
    )
    .finish(Duration::from_secs(120));
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

#[test]
fn a_replay_that_cannot_decide_fails_with_the_counts() {
    use mavlink::dialects::common::MavMessage;
    let dir = tempfile::tempdir().unwrap();
    let f = funnel_in(dir.path());
    let (cq, cqd) = centre();
    let mut good = Vec::new();
    foreign::flight(&mut good, foreign::T0_US, cq, cqd);
    let records = perch_hil::tlog::parse(&good).records;
    let encode = |recs: &[(u64, Vec<u8>)]| {
        let mut out = Vec::new();
        for (t, frame) in recs {
            perch_hil::tlog::encode_record(&mut out, *t, frame).unwrap();
        }
        out
    };
    // only MAVLink v1 frames: the attitude of a whole approach
    let v1: Vec<(u64, Vec<u8>)> = (0..150u64)
        .map(|k| {
            let t = foreign::T0_US + k * 10_000;
            let msg = foreign::attitude((k * 10) as u32, cq, cqd);
            (t, foreign::v1(1, 1, k as u8, &msg))
        })
        .collect();
    let (code, err) = replay_bytes(dir.path(), &f, "v1.tlog", &encode(&v1));
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("150 MAVLink v1 frames") && err.contains("0 attitude"),
        "{err}"
    );
    // every CRC fails
    let broken: Vec<(u64, Vec<u8>)> = records
        .iter()
        .map(|r| {
            let mut frame = r.frame.clone();
            let n = frame.len();
            frame[n - 1] ^= 0x5A;
            (r.timestamp_us, frame)
        })
        .collect();
    let (code, err) = replay_bytes(dir.path(), &f, "crc.tlog", &encode(&broken));
    assert_eq!(code, Some(2), "{err}");
    let v2 = records.iter().filter(|r| r.frame[0] == 0xFD).count();
    assert!(err.contains(&format!("{v2} CRC failures")), "{err}");
    // only a foreign system's frames (a ground station), no attitude
    let gcs: Vec<(u64, Vec<u8>)> = (0..20u64)
        .map(|k| {
            let msg = MavMessage::SYS_STATUS(Default::default());
            (
                foreign::T0_US + k * 1000,
                foreign::v2(255, 190, k as u8, &msg),
            )
        })
        .collect();
    let (code, err) = replay_bytes(dir.path(), &f, "gcs.tlog", &encode(&gcs));
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("20 decodable of which 0 attitude"), "{err}");
    // 20 flights whose timestamps are all one: refused, not merged into one session
    let mut twenty = Vec::new();
    for k in 0..20 {
        foreign::flight(&mut twenty, foreign::T0_US + k * 10_000_000, cq, cqd);
    }
    let frozen: Vec<(u64, Vec<u8>)> = perch_hil::tlog::parse(&twenty)
        .records
        .into_iter()
        .map(|r| (foreign::T0_US, r.frame))
        .collect();
    let (code, err) = replay_bytes(dir.path(), &f, "frozen.tlog", &encode(&frozen));
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("timestamps do not advance"), "{err}");
    // the same flights with their own timestamps replay
    let (code, err) = replay_bytes(dir.path(), &f, "twenty.tlog", &twenty);
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("20 sessions"), "{err}");
}

#[test]
fn arguments_and_outputs_are_checked_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let f = funnel_in(dir.path());
    let a_file = dir.path().join("a-file");
    std::fs::write(&a_file, "x").unwrap();
    let out = dir.path().join("never");
    let tlog = dir.path().join("x.tlog");
    let mut bytes = Vec::new();
    let (cq, cqd) = centre();
    foreign::flight(&mut bytes, foreign::T0_US, cq, cqd);
    std::fs::write(&tlog, &bytes).unwrap();
    let missing_dir = dir.path().join("no-such-dir").join("d.jsonl");
    let cases: Vec<Vec<&str>> = vec![
        campaign_args(&f, &out, "5", &["--prediction-horizon-s", "NaN"]),
        campaign_args(&f, &out, "5", &["--wall-heading-deg", "inf"]),
        campaign_args(&f, &out, "5", &["--window", "1,2,3"]),
        campaign_args(&f, &out, "5", &["--record", s(dir.path())]),
        campaign_args(&f, &a_file, "5", &[]),
        vec![
            "replay",
            s(&tlog),
            "--funnel",
            s(&f),
            "--prediction-horizon-s",
            "NaN",
            "--public-key",
            trusted(&f),
        ],
        vec![
            "replay",
            s(&tlog),
            "--funnel",
            s(&f),
            "--fast",
            "--decisions",
            s(&missing_dir),
            "--public-key",
            trusted(&f),
        ],
        vec![
            "replay",
            s(&tlog),
            "--funnel",
            s(&a_file),
            "--fast",
            "--public-key",
            trusted(&f),
        ],
        vec![
            "replay",
            s(&tlog),
            "--funnel",
            s(&f),
            "--speed",
            "0",
            "--public-key",
            trusted(&f),
        ],
        vec!["record", "--out", s(dir.path())],
    ];
    for args in cases {
        let t = Instant::now();
        let o = Proc::spawn("bad arguments", &args, None).finish(Duration::from_secs(30));
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        // before any work: no 10 s wait for a supervisor that refused its options
        assert!(
            t.elapsed() < Duration::from_secs(2),
            "{args:?} took {:?}",
            t.elapsed()
        );
        assert!(!err.contains("panicked"), "{err}");
    }
    assert!(!out.exists());
    assert_eq!(std::fs::read(&a_file).unwrap(), b"x");
}
