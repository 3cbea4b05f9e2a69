//! `--gcs`: a campaign and a replay mirrored to a ground station on a MAVLink link (issue 25),
//! loopback only. The "ground station" is a UDP socket of the test: it must see the vehicle's
//! HEARTBEAT (fixed wing, component 1) and attitude, the supervisor's HEARTBEAT (component 191)
//! and every decision's STATUSTEXT; a bad `--gcs` string exits 2 before any work.

use std::net::UdpSocket;
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use mavlink::dialects::common::{MavMessage, MavType};
use perch_firmware::FrameDecoder;

fn bin() -> &'static Path {
    perch_tests::sitl_bin()
}

fn run(args: &[&str], limit: Duration) -> std::process::Output {
    let mut child = Command::new(bin())
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start perch-sitl");
    let start = Instant::now();
    while child.try_wait().expect("try_wait").is_none() {
        if start.elapsed() > limit {
            let _ = child.kill();
            panic!("perch-sitl {args:?} did not finish within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().expect("output")
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// What the ground station saw: (component, message) of every CRC-valid frame.
fn listen(sock: UdpSocket, stop: mpsc::Receiver<()>) -> Vec<(u8, MavMessage)> {
    sock.set_read_timeout(Some(Duration::from_millis(50)))
        .unwrap();
    let mut seen = Vec::new();
    let mut buf = vec![0u8; 65_536];
    loop {
        if let Ok(n) = sock.recv(&mut buf) {
            let mut dec = FrameDecoder::new();
            dec.push(&buf[..n], |f| {
                if let Ok(m) = f.parse() {
                    seen.push((f.component_id, m));
                }
            });
        } else if stop.try_recv().is_ok() {
            return seen;
        }
    }
}

#[test]
fn a_campaign_and_a_replay_are_mirrored_to_a_ground_station() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("f.json");
    let out = run(&["test-funnel", "--out", s(&f)], Duration::from_secs(300));
    assert!(out.status.success());
    // A bad string: exit 2 before any work (no output directory is made).
    let bad_out = dir.path().join("never");
    let out = run(
        &[
            "campaign",
            "--funnel",
            s(&f),
            "--allow-unsigned",
            "--n",
            "1",
            "--out",
            s(&bad_out),
            "--gcs",
            "udp:127.0.0.1:1",
        ],
        Duration::from_secs(30),
    );
    assert_eq!(
        out.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(!bad_out.exists());

    let gcs = UdpSocket::bind("127.0.0.1:0").unwrap();
    let url = format!("udpout:{}", gcs.local_addr().unwrap());
    let (tx, rx) = mpsc::channel();
    let ground = std::thread::spawn(move || listen(gcs, rx));
    let watched = dir.path().join("watched");
    let tlog = dir.path().join("watched.tlog");
    let out = run(
        &[
            "campaign",
            "--funnel",
            s(&f),
            "--allow-unsigned",
            "--n",
            "2",
            "--seed",
            "4",
            "--quiet",
            "--no-plot",
            "--out",
            s(&watched),
            "--record",
            s(&tlog),
            "--gcs",
            &url,
            "--gcs-speed",
            "4",
        ],
        Duration::from_secs(300),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = run(
        &[
            "replay",
            s(&tlog),
            "--funnel",
            s(&f),
            "--allow-unsigned",
            "--speed",
            "8",
            "--decisions",
            s(&dir.path().join("replayed.jsonl")),
            "--gcs",
            &url,
        ],
        Duration::from_secs(300),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    std::thread::sleep(Duration::from_millis(300));
    tx.send(()).unwrap();
    let seen = ground.join().unwrap();
    let vehicle = seen.iter().any(|(c, m)| {
        *c == 1
            && matches!(m, MavMessage::HEARTBEAT(h) if h.mavtype == MavType::MAV_TYPE_FIXED_WING)
    });
    assert!(vehicle, "no vehicle HEARTBEAT");
    let attitude = seen
        .iter()
        .filter(|(c, m)| *c == 1 && matches!(m, MavMessage::ATTITUDE_QUATERNION(_)))
        .count();
    assert!(attitude > 500, "{attitude} attitude frames");
    let supervisor = seen.iter().any(|(c, m)| {
        *c == 191
            && matches!(m, MavMessage::HEARTBEAT(h) if h.mavtype == MavType::MAV_TYPE_ONBOARD_CONTROLLER)
    });
    assert!(supervisor, "no supervisor HEARTBEAT");
    let texts: Vec<String> = seen
        .iter()
        .filter_map(|(c, m)| match m {
            MavMessage::STATUSTEXT(t) if *c == 191 => Some(
                String::from_utf8_lossy(&t.text[..])
                    .trim_end_matches('\0')
                    .to_owned(),
            ),
            _ => None,
        })
        .filter(|t| t.starts_with("PERCH GO ") || t.starts_with("PERCH NOGO "))
        .collect();
    // Two touchdowns each decided at least once, live and again in the replay.
    assert!(texts.len() >= 4, "{texts:?}");
}

/// An autopilot streaming ATTITUDE at 20 Hz where the sensor model declares 200 Hz: the
/// supervisor asks it for the declared rates and says in a STATUSTEXT WARNING that the stream
/// is too slow.
#[test]
fn a_slow_attitude_stream_is_reported_on_the_link() {
    use mavlink::dialects::common::{
        ATTITUDE_DATA, HEARTBEAT_DATA, MavAutopilot, MavCmd, MavModeFlag, MavSeverity, MavState,
    };
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("f.json");
    let out = run(&["test-funnel", "--out", s(&f)], Duration::from_secs(300));
    assert!(out.status.success());
    let port = UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let mut sup = Command::new(bin())
        .args([
            "supervisor",
            "--funnel",
            s(&f),
            "--allow-unsigned",
            "--mavlink",
            &format!("udpin:127.0.0.1:{port}"),
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start the supervisor");
    std::thread::sleep(Duration::from_millis(300));
    let ap = UdpSocket::bind("127.0.0.1:0").unwrap();
    ap.set_read_timeout(Some(Duration::from_millis(1))).unwrap();
    let frame = |seq: u8, m: &MavMessage| {
        let mut raw = mavlink::MAVLinkV2MessageRaw::new();
        raw.serialize_message(
            mavlink::MavHeader {
                system_id: 1,
                component_id: 1,
                sequence: seq,
            },
            m,
        );
        raw.raw_bytes().to_vec()
    };
    let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_FIXED_WING,
        autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    });
    let mut seen = Vec::new();
    let mut buf = vec![0u8; 65_536];
    let start = Instant::now();
    let mut seq = 0u8;
    while start.elapsed() < Duration::from_millis(2_500) {
        seq = seq.wrapping_add(1);
        let att = MavMessage::ATTITUDE(ATTITUDE_DATA {
            time_boot_ms: 0,
            roll: 0.0,
            pitch: 0.2,
            yaw: 0.0,
            rollspeed: 0.0,
            pitchspeed: 0.0,
            yawspeed: 0.0,
        });
        if seq % 10 == 1 {
            ap.send_to(&frame(seq, &hb), ("127.0.0.1", port)).unwrap();
            seq = seq.wrapping_add(1);
        }
        ap.send_to(&frame(seq, &att), ("127.0.0.1", port)).unwrap();
        let until = Instant::now() + Duration::from_millis(50); // 20 Hz
        while Instant::now() < until {
            if let Ok(n) = ap.recv(&mut buf) {
                let mut dec = FrameDecoder::new();
                dec.push(&buf[..n], |fr| {
                    if let Ok(m) = fr.parse() {
                        seen.push((fr.component_id, m));
                    }
                });
            }
        }
    }
    perch_hil::transport::send_terminate(sup.id());
    let _ = sup.wait();
    let asked = seen.iter().any(|(c, m)| {
        *c == 191
            && matches!(m, MavMessage::COMMAND_LONG(cmd)
                if cmd.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL
                    && cmd.param1 == 30.0 && cmd.param2 == 5_000.0)
    });
    assert!(asked, "no SET_MESSAGE_INTERVAL for ATTITUDE at 200 Hz");
    let slow = seen.iter().any(|(c, m)| {
        *c == 191
            && matches!(m, MavMessage::STATUSTEXT(t)
                if t.severity == MavSeverity::MAV_SEVERITY_WARNING
                    && String::from_utf8_lossy(&t.text[..]).contains("attitude")
                    && String::from_utf8_lossy(&t.text[..]).contains("< 200 Hz declared"))
    });
    assert!(slow, "no slow-stream STATUSTEXT");
}
