//! End-to-end tests of `perch-sitl` on live MAVLink links (issue 25), loopback only: bad URLs
//! and ports in use, an idle link and SIGINT, a garbage flood, foreign systems, a UDP campaign
//! that decides as iceoryx2 and in-process do, a pymavlink script playing a foreign autopilot,
//! MAVProxy as the router between the aircraft and the supervisor, and serial links
//! (`serial:DEV:BAUD`) over pseudo-terminal pairs standing in for the cable (no hardware).
//!
//! The Python tools come from the project's `scripts/py-venv.sh` (`perch_tests::python_tools`):
//! when they cannot be installed the tests that need them FAIL. Every child process is ended
//! when its guard drops, also when an assertion fails.

use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use serde_json::Value;

/// The `perch-sitl` binary (built with this test's profile, or `$PERCH_SITL_BIN`).
fn bin() -> &'static Path {
    perch_tests::sitl_bin()
}

fn target_dir() -> &'static Path {
    bin().parent().and_then(Path::parent).expect("target dir")
}

/// A child process, SIGTERM then SIGKILL when dropped.
struct Proc {
    name: String,
    child: Option<Child>,
}

impl Proc {
    fn spawn(name: &str, program: &Path, args: &[&str], cwd: Option<&Path>) -> Proc {
        let mut cmd = Command::new(program);
        cmd.args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        if let Some(d) = cwd {
            cmd.current_dir(d);
        }
        let child = cmd.spawn().unwrap_or_else(|e| panic!("start {name}: {e}"));
        Proc {
            name: name.to_owned(),
            child: Some(child),
        }
    }

    fn sitl(name: &str, args: &[&str]) -> Proc {
        Proc::spawn(name, bin(), args, None)
    }

    /// Waits for the end within `limit` (else kills and panics); the output.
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
                    "{} did not finish within {limit:?}:\n{}",
                    self.name,
                    String::from_utf8_lossy(&out.stderr)
                );
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// SIGINT, then the time to exit and the output.
    fn interrupt(mut self) -> (Duration, std::process::Output) {
        let child = self.child.take().expect("child");
        let sent = Command::new("kill")
            .args(["-INT", &child.id().to_string()])
            .status()
            .expect("run kill");
        assert!(sent.success());
        let start = Instant::now();
        let out = Proc {
            name: self.name.clone(),
            child: Some(child),
        }
        .finish(Duration::from_secs(10));
        (start.elapsed(), out)
    }

    /// SIGTERM and the output.
    /// SIGTERM; a router that has not exited within 10 s is killed (MAVProxy was seen to
    /// hang on SIGTERM under a loaded test run; its log writer has flushed by then). The
    /// output either way.
    fn stop_router(mut self) -> std::process::Output {
        let mut child = self.child.take().expect("child");
        perch_hil::transport::send_terminate(child.id());
        let start = Instant::now();
        while child.try_wait().expect("try_wait").is_none() {
            if start.elapsed() > Duration::from_secs(10) {
                let _ = child.kill();
                break;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        child.wait_with_output().expect("output")
    }

    fn stop(mut self) -> std::process::Output {
        let child = self.child.take().expect("child");
        perch_hil::transport::send_terminate(child.id());
        Proc {
            name: self.name.clone(),
            child: Some(child),
        }
        .finish(Duration::from_secs(10))
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            perch_hil::transport::send_terminate(c.id());
            let start = Instant::now();
            while matches!(c.try_wait(), Ok(None)) && start.elapsed() < Duration::from_secs(5) {
                std::thread::sleep(Duration::from_millis(10));
            }
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn text(out: &std::process::Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

fn run_ok(args: &[&str], limit: Duration) -> String {
    let out = Proc::sitl("perch-sitl", args).finish(limit);
    let t = text(&out);
    assert!(out.status.success(), "perch-sitl {args:?} failed:\n{t}");
    t
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// The unsigned test funnel, built once (`--allow-unsigned` in every run below).
fn funnel_in(dir: &Path) -> PathBuf {
    static F: OnceLock<Vec<u8>> = OnceLock::new();
    let bytes = F.get_or_init(|| {
        let d = tempfile::tempdir().expect("tempdir");
        let p = d.path().join("f.json");
        run_ok(&["test-funnel", "--out", s(&p)], Duration::from_secs(300));
        std::fs::read(&p).expect("test funnel")
    });
    let path = dir.join("sitl-test-funnel.json");
    std::fs::write(&path, bytes).expect("write funnel");
    path
}

/// A free UDP port on loopback.
fn free_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .expect("free port")
        .port()
}

fn read_json(path: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(path).unwrap_or_else(|e| panic!("{path:?}: {e}")))
        .unwrap_or_else(|e| panic!("{path:?}: {e}"))
}

fn read_lines(path: &Path) -> Vec<Value> {
    std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("{path:?}: {e}"))
        .lines()
        .map(|l| serde_json::from_str(l).expect("JSON line"))
        .collect()
}

/// The test funnel's centre (deg, deg/s): a state it surely contains.
fn centre() -> (f64, f64) {
    let spec = perch_hil::funnel_io::TestFunnelSpec::default();
    let truth = perch_hil::aircraft::SharedSimTruth::new(perch_shared::model::Airframe::nominal())
        .expect("equilibrium");
    (
        truth.equilibrium().q_a_rad.to_degrees() + spec.centre_offset_deg,
        spec.centre_rate_deg_s,
    )
}

/// What a decision line says that a MAVLink link carries: flight, frame, time, event, verdict,
/// reason, and sup V as the f32 of NAMED_VALUE_FLOAT.
fn on_the_link(d: &Value) -> (Value, Value, Value, Value, Value, Value, Option<f32>) {
    (
        d["flight"].clone(),
        d["frame"].clone(),
        d["time_us"].clone(),
        d["event"].clone(),
        d["verdict"].clone(),
        d["reason"].clone(),
        d["v_upper"].as_f64().map(|v| v as f32),
    )
}

/// A flight report without the judged box (which the MAVLink messages do not carry).
fn flight_without_box(f: &Value) -> Value {
    let mut f = f.clone();
    if let Some(o) = f.as_object_mut() {
        o.remove("judged");
    }
    f
}

#[test]
fn bad_urls_and_ports_in_use_exit_2_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("no-such-funnel.json");
    let taken = UdpSocket::bind("127.0.0.1:0").unwrap();
    let taken_url = format!("udpin:{}", taken.local_addr().unwrap());
    for (url, says) in [
        ("udp:127.0.0.1:14550", "not a MAVLink connection string"),
        ("udpin:127.0.0.1:99999", "port"),
        ("udpin:127.0.0.1", "ADDR:PORT"),
        ("serial:/dev/ttyUSB0", "serial:DEV:BAUD"),
        ("serial:/dev/ttyUSB0:fast", "not a number"),
        (
            "serial:/dev/perch-no-such-tty:57600",
            "/dev/perch-no-such-tty: no such device",
        ),
        ("serial:/dev/null:57600", "/dev/null: not a terminal"),
        (taken_url.as_str(), "in use"),
    ] {
        // The funnel does not even exist: the link is refused first.
        let start = Instant::now();
        let out = Proc::sitl(
            "supervisor",
            &[
                "supervisor",
                "--funnel",
                s(&missing),
                "--allow-unsigned",
                "--mavlink",
                url,
            ],
        )
        .finish(Duration::from_secs(10));
        let t = text(&out);
        assert_eq!(out.status.code(), Some(2), "{url}: {t}");
        assert!(t.contains(says), "{url}: {t}");
        assert!(!t.contains("no-such-funnel"), "{url}: {t}");
        assert!(start.elapsed() < Duration::from_secs(5));
        let out = Proc::sitl("aircraft", &["aircraft", "--n", "1", "--mavlink", url])
            .finish(Duration::from_secs(10));
        let t = text(&out);
        if url.starts_with("udpin:127.0.0.1:") && url == taken_url {
            assert_eq!(out.status.code(), Some(2), "aircraft {url}: {t}");
        } else {
            assert_eq!(out.status.code(), Some(2), "aircraft {url}: {t}");
            assert!(t.contains(says), "aircraft {url}: {t}");
        }
    }
}

#[test]
fn an_idle_link_says_so_and_sigint_ends_it_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let f = funnel_in(dir.path());
    let port = free_port().to_string();
    let url = format!("udpin:127.0.0.1:{port}");
    let sup = Proc::sitl(
        "supervisor",
        &[
            "supervisor",
            "--funnel",
            s(&f),
            "--allow-unsigned",
            "--mavlink",
            &url,
            "--no-traffic-s",
            "0.5",
        ],
    );
    std::thread::sleep(Duration::from_millis(1500));
    let (took, out) = sup.interrupt();
    let t = text(&out);
    // A signal is the supervisor's normal stop (as over iceoryx2): its statistics, status 0.
    assert!(out.status.success(), "{t}");
    assert!(t.contains("supervisor: stopped"), "{t}");
    assert!(took < Duration::from_secs(1), "SIGINT took {took:?}");
    assert!(t.contains("no MAVLink traffic on"), "{t}");
}

/// 10⁵ random datagrams (and 1000 valid frames of a foreign system) then one real touchdown
/// at the funnel's centre: the supervisor neither crashes nor stalls, counts the foreign
/// frames, and judges the touchdown GO.
#[test]
fn a_garbage_flood_then_one_real_touchdown_is_judged() {
    use mavlink::dialects::common::{
        HEARTBEAT_DATA, MavAutopilot, MavMessage, MavModeFlag, MavState, MavType,
    };
    use rand::{RngExt, SeedableRng};
    let dir = tempfile::tempdir().unwrap();
    let f = funnel_in(dir.path());
    let port = free_port();
    let url = format!("udpin:127.0.0.1:{port}");
    let stats = dir.path().join("supervisor.json");
    let sup = Proc::sitl(
        "supervisor",
        &[
            "supervisor",
            "--funnel",
            s(&f),
            "--allow-unsigned",
            "--mavlink",
            &url,
            "--clock",
            "source",
            "--stats",
            s(&stats),
        ],
    );
    std::thread::sleep(Duration::from_millis(300));
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(25);
    let mut buf = [0u8; 300];
    for i in 0..100_000u32 {
        let n = rng.random_range(1..buf.len());
        rng.fill(&mut buf[..n]);
        if i % 3 == 0 {
            buf[0] = 0xFD; // looks like a frame start
        }
        let _ = sock.send_to(&buf[..n], ("127.0.0.1", port));
        if i % 2_000 == 0 {
            std::thread::sleep(Duration::from_millis(2)); // let the receive buffer drain
        }
    }
    let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_FIXED_WING,
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    });
    for seq in 0..1000u32 {
        let mut raw = mavlink::MAVLinkV2MessageRaw::new();
        raw.serialize_message(
            mavlink::MavHeader {
                system_id: 77,
                component_id: 1,
                sequence: seq as u8,
            },
            &hb,
        );
        sock.send_to(raw.raw_bytes(), ("127.0.0.1", port)).unwrap();
        if seq % 10 == 0 {
            std::thread::sleep(Duration::from_millis(1)); // no loss in the receive buffer
        }
    }
    let (q, qd) = centre();
    let report = dir.path().join("flights.jsonl");
    let out = Proc::sitl(
        "aircraft",
        &[
            "aircraft",
            "--command",
            &format!("{q},{qd}"),
            "--noise",
            "none",
            "--mavlink",
            &format!("udpout:127.0.0.1:{port}"),
            "--report",
            s(&report),
        ],
    )
    .finish(Duration::from_secs(120));
    assert!(out.status.success(), "{}", text(&out));
    let flights = read_lines(&report);
    assert_eq!(flights.len(), 1);
    assert_eq!(flights[0]["verdict"], "GO", "{}", flights[0]);
    assert_eq!(flights[0]["decided_by"], "contact-verdict");
    let out = sup.stop();
    assert!(out.status.success(), "{}", text(&out));
    let st = read_json(&stats);
    assert!(st["datagrams"].as_u64().unwrap() > 1000, "{st}");
    assert!(st["link_garbage_bytes"].as_u64().unwrap() > 100_000, "{st}");
    // Every foreign frame that arrived was counted and ignored. UDP may drop a datagram when
    // the receive buffer overflows on a loaded machine (seen once: 999 at load average 10),
    // so a few may never arrive; none may be counted twice.
    let foreign = st["foreign_system_frames"].as_u64().unwrap();
    assert!((990..=1000).contains(&foreign), "{st}");
    assert!(st["decisions_sent"].as_u64().unwrap() >= 1, "{st}");
}

fn campaign(dir: &Path, f: &Path, name: &str, n: &str, extra: &[&str]) -> PathBuf {
    let out = dir.join(name);
    let mut args = vec![
        "campaign",
        "--funnel",
        s(f),
        "--allow-unsigned",
        "--n",
        n,
        "--seed",
        "21",
        "--quiet",
        "--no-plot",
        "--out",
        s(&out),
    ];
    args.extend_from_slice(extra);
    run_ok(&args, Duration::from_secs(900));
    out
}

/// The same seed over MAVLink/UDP, over iceoryx2 and in-process: the same decisions (what the
/// link carries of them) and the same flights.
#[test]
fn udp_campaign_decides_as_iceoryx2_and_in_process() {
    let dir = tempfile::tempdir().unwrap();
    let f = funnel_in(dir.path());
    let udp = campaign(dir.path(), &f, "udp", "40", &["--transport", "udp"]);
    let ipc = campaign(dir.path(), &f, "ipc", "40", &[]);
    let local = campaign(dir.path(), &f, "local", "40", &["--in-process"]);
    let (du, di, dl) = (
        read_lines(&udp.join("decisions.jsonl")),
        read_lines(&ipc.join("decisions.jsonl")),
        read_lines(&local.join("decisions.jsonl")),
    );
    assert!(du.len() >= 40, "{} decisions", du.len());
    let link = |v: &[Value]| v.iter().map(on_the_link).collect::<Vec<_>>();
    assert_eq!(link(&du), link(&di), "UDP vs iceoryx2 decisions");
    assert_eq!(link(&du), link(&dl), "UDP vs in-process decisions");
    let flights = |p: &Path| {
        read_lines(&p.join("flights.jsonl"))
            .iter()
            .map(flight_without_box)
            .collect::<Vec<_>>()
    };
    assert_eq!(flights(&udp), flights(&ipc), "UDP vs iceoryx2 flights");
    let (a, b) = (
        read_json(&udp.join("campaign.json")),
        read_json(&ipc.join("campaign.json")),
    );
    assert_eq!(a["mode"], "udp");
    assert_eq!(a["confusion"], b["confusion"]);
    assert_eq!(a["go_failed"].as_u64(), Some(0));
    let sup = read_json(&udp.join("supervisor.json"));
    assert!(sup["timesync_answered"].as_u64().unwrap() > 1000, "{sup}");
    assert_eq!(sup["foreign_system_frames"].as_u64(), Some(0), "{sup}");
}

/// A pymavlink script plays ArduPilot: ATTITUDE (Euler) only, in real time, one safe and one
/// unsafe touchdown. The supervisor asks it for rates, says GO then NO-GO, with the severities
/// ground stations speak.
#[test]
fn a_foreign_autopilot_streaming_attitude_gets_go_and_no_go() {
    let tools = perch_tests::python_tools(target_dir());
    let dir = tempfile::tempdir().unwrap();
    let f = funnel_in(dir.path());
    let port = free_port().to_string();
    let stats = dir.path().join("supervisor.json");
    let sup = Proc::sitl(
        "supervisor",
        &[
            "supervisor",
            "--funnel",
            s(&f),
            "--allow-unsigned",
            "--mavlink",
            &format!("udpin:127.0.0.1:{port}"),
            "--stats",
            s(&stats),
        ],
    );
    std::thread::sleep(Duration::from_millis(300));
    let (q, qd) = centre();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/foreign_autopilot.py");
    let args = [
        s(&script).to_owned(),
        port.clone(),
        q.to_string(),
        qd.to_string(),
        "112".into(),
        "-60".into(),
    ];
    let arg_refs: Vec<&str> = args.iter().map(String::as_str).collect();
    let out = Proc::spawn("foreign autopilot", &tools.python, &arg_refs, None)
        .finish(Duration::from_secs(60));
    let t = text(&out);
    assert!(out.status.success(), "{t}");
    let lines: Vec<Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("JSON line"))
        .collect();
    let decisions: Vec<&Value> = lines
        .iter()
        .filter(|l| l["verdict_value"].as_i64().is_some_and(|v| v > -200))
        .collect();
    assert_eq!(decisions.len(), 2, "{t}");
    assert_eq!(decisions[0]["verdict_value"].as_i64(), Some(1), "{t}");
    assert!(
        decisions[0]["text"]
            .as_str()
            .unwrap()
            .starts_with("PERCH GO")
    );
    assert_eq!(decisions[0]["severity"].as_i64(), Some(5)); // NOTICE: spoken
    assert!(decisions[1]["verdict_value"].as_i64().unwrap() < 0, "{t}");
    assert!(
        decisions[1]["text"]
            .as_str()
            .unwrap()
            .starts_with("PERCH NOGO")
    );
    assert_eq!(decisions[1]["severity"].as_i64(), Some(3)); // ERROR: spoken and shown
    let summary = &lines.last().unwrap()["summary"];
    let intervals = summary["intervals"].as_array().unwrap();
    // ATTITUDE (30) at the declared 200 Hz, among the requests.
    assert!(
        intervals.iter().any(|i| i[0] == 30 && i[1] == 5000),
        "{summary}"
    );
    assert!(
        summary["heartbeats_191"].as_u64().unwrap() >= 1,
        "{summary}"
    );
    let out = sup.stop();
    assert!(out.status.success(), "{}", text(&out));
    let st = read_json(&stats);
    assert!(st["interval_requests"].as_u64().unwrap() >= 5, "{st}");
}

/// As ArduPilot SITL users do: aircraft → MAVProxy (--master udpin, --out udpout) →
/// supervisor; the decisions travel back through MAVProxy, are in MAVProxy's own log (read
/// back with pymavlink) and equal the iceoryx2 campaign's on the same seed.
#[test]
fn decisions_through_mavproxy_equal_the_iceoryx2_campaign() {
    let tools = perch_tests::python_tools(target_dir());
    let dir = tempfile::tempdir().unwrap();
    let f = funnel_in(dir.path());
    let ipc = campaign(dir.path(), &f, "ipc", "3", &[]);
    let (a, b) = (free_port().to_string(), free_port().to_string());
    let sup = Proc::sitl(
        "supervisor",
        &[
            "supervisor",
            "--funnel",
            s(&f),
            "--allow-unsigned",
            "--sensors",
            s(&ipc.join("sensors.toml")),
            "--mavlink",
            &format!("udpin:127.0.0.1:{b}"),
            "--clock",
            "source",
        ],
    );
    let tlog = dir.path().join("mavproxy.tlog");
    let mavproxy = Proc::spawn(
        "mavproxy",
        &tools.mavproxy,
        &[
            &format!("--master=udpin:127.0.0.1:{a}"),
            &format!("--out=udpout:127.0.0.1:{b}"),
            "--daemon",
            "--non-interactive",
            &format!("--logfile={}", s(&tlog)),
        ],
        Some(dir.path()),
    );
    let decisions = dir.path().join("decisions.jsonl");
    let out = Proc::sitl(
        "aircraft",
        &[
            "aircraft",
            "--commands",
            s(&ipc.join("commands.json")),
            "--seed",
            "21",
            "--sensors",
            s(&ipc.join("sensors.toml")),
            "--airframe-of",
            s(&f),
            "--mavlink",
            &format!("udpout:127.0.0.1:{a}"),
            "--connect-timeout-s",
            "30",
            "--decisions",
            s(&decisions),
        ],
    )
    .finish(Duration::from_secs(600));
    assert!(out.status.success(), "{}", text(&out));
    // MAVProxy flushes its log on SIGTERM.
    let mp = mavproxy.stop_router();
    drop(sup);
    assert!(tlog.exists(), "MAVProxy wrote no log: {}", text(&mp));
    let want = read_lines(&ipc.join("decisions.jsonl"));
    let got = read_lines(&decisions);
    let link = |v: &[Value]| v.iter().map(on_the_link).collect::<Vec<_>>();
    assert!(!want.is_empty());
    assert_eq!(link(&got), link(&want), "through MAVProxy vs iceoryx2");
    // MAVProxy's own log holds them, read back with pymavlink.
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/read_decisions.py");
    let out = Command::new(&tools.python)
        .arg(&script)
        .arg(&tlog)
        .output()
        .expect("run read_decisions.py");
    assert!(out.status.success(), "{}", text(&out));
    let logged: Vec<Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("JSON line"))
        .filter(|d: &Value| d["verdict_value"].as_i64().is_some_and(|v| v > -200))
        .collect();
    assert_eq!(logged.len(), want.len(), "MAVProxy's log: {logged:?}");
    for (l, w) in logged.iter().zip(&want) {
        let go = w["verdict"] == "GO";
        assert_eq!(l["verdict_value"].as_i64() == Some(1), go, "{l} {w}");
        let prefix = format!(
            "PERCH {} {}",
            if go { "GO" } else { "NOGO" },
            w["reason"].as_str().unwrap()
        );
        assert!(l["text"].as_str().unwrap().starts_with(&prefix), "{l} {w}");
        assert_eq!(
            l["v"].as_f64().map(|v| v as f32),
            w["v_upper"].as_f64().map(|v| v as f32),
            "{l} {w}"
        );
    }
}

/// A pseudo-terminal pair standing in for a serial cable: the slave's path is what a
/// `serial:` link opens; the master is the cable's other end. The test holds the slave open
/// itself, raw, so nothing is echoed or edited before the program under test opens it and the
/// master never sees a hang-up between programs.
struct Pty {
    master: std::fs::File,
    slave: String,
    _held: rustix::fd::OwnedFd,
}

impl Pty {
    fn open() -> Pty {
        use rustix::fs::{Mode, OFlags};
        use rustix::pty::{OpenptFlags, grantpt, openpt, ptsname, unlockpt};
        let master = openpt(OpenptFlags::RDWR | OpenptFlags::NOCTTY).expect("openpt");
        grantpt(&master).expect("grantpt");
        unlockpt(&master).expect("unlockpt");
        let slave = ptsname(&master, Vec::new())
            .expect("ptsname")
            .into_string()
            .expect("utf-8 pts name");
        let held = rustix::fs::open(
            slave.as_str(),
            OFlags::RDWR | OFlags::NOCTTY | OFlags::NONBLOCK,
            Mode::empty(),
        )
        .expect("open the pts");
        let mut t = rustix::termios::tcgetattr(&held).expect("tcgetattr");
        t.make_raw();
        rustix::termios::tcsetattr(&held, rustix::termios::OptionalActions::Now, &t)
            .expect("tcsetattr");
        Pty {
            master: master.into(),
            slave,
            _held: held,
        }
    }

    /// `serial:SLAVE:BAUD`.
    fn url(&self, baud: u32) -> String {
        format!("serial:{}:{baud}", self.slave)
    }

    /// Reads what the master gets within `wait`.
    fn read_for(&mut self, wait: Duration) -> Vec<u8> {
        use rustix::event::{PollFd, PollFlags, Timespec, poll};
        use std::io::Read;
        let mut out = Vec::new();
        let mut buf = [0u8; 4096];
        let end = Instant::now() + wait;
        while Instant::now() < end {
            let mut fds = [PollFd::new(&self.master, PollFlags::IN)];
            let slice = Timespec::try_from(Duration::from_millis(20)).unwrap();
            if poll(&mut fds, Some(&slice)).unwrap_or(0) > 0 {
                let n = self.master.read(&mut buf).expect("read the pty master");
                out.extend_from_slice(&buf[..n]);
            }
        }
        out
    }
}

/// Copies bytes between two pty masters (a null-modem cable between two serial ports) until
/// dropped; the bytes moved each way.
struct Bridge {
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<(u64, u64)>>,
}

impl Bridge {
    fn between(a: &Pty, b: &Pty) -> Bridge {
        use rustix::event::{PollFd, PollFlags, Timespec, poll};
        use std::io::{Read, Write};
        use std::sync::atomic::Ordering;
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let (mut a, mut b) = (
            a.master.try_clone().expect("dup"),
            b.master.try_clone().expect("dup"),
        );
        let flag = stop.clone();
        let thread = std::thread::spawn(move || {
            let mut buf = vec![0u8; 65_536];
            let (mut ab, mut ba) = (0u64, 0u64);
            let slice = Timespec::try_from(Duration::from_millis(20)).unwrap();
            while !flag.load(Ordering::Relaxed) {
                let mut fds = [
                    PollFd::new(&a, PollFlags::IN),
                    PollFd::new(&b, PollFlags::IN),
                ];
                if poll(&mut fds, Some(&slice)).unwrap_or(0) == 0 {
                    continue;
                }
                let (ra, rb) = (
                    fds[0].revents().contains(PollFlags::IN),
                    fds[1].revents().contains(PollFlags::IN),
                );
                if ra {
                    let n = a.read(&mut buf).expect("read master a");
                    b.write_all(&buf[..n]).expect("write master b");
                    ab += n as u64;
                }
                if rb {
                    let n = b.read(&mut buf).expect("read master b");
                    a.write_all(&buf[..n]).expect("write master a");
                    ba += n as u64;
                }
            }
            (ab, ba)
        });
        Bridge {
            stop,
            thread: Some(thread),
        }
    }

    fn finish(mut self) -> (u64, u64) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        self.thread
            .take()
            .expect("bridge thread")
            .join()
            .expect("bridge thread panicked")
    }
}

impl Drop for Bridge {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// `serial:` links that cannot be used exit 2 naming the device and the problem, before any
/// work (the funnel does not exist): a missing device, one that is no tty, one in use by a
/// running supervisor.
#[test]
fn serial_devices_that_cannot_be_used_exit_2_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let f = funnel_in(dir.path());
    let missing = dir.path().join("no-such-funnel.json");
    let pty = Pty::open();
    let url = pty.url(57_600);
    let first = Proc::sitl(
        "supervisor",
        &[
            "supervisor",
            "--funnel",
            s(&f),
            "--allow-unsigned",
            "--mavlink",
            &url,
        ],
    );
    std::thread::sleep(Duration::from_millis(500));
    let in_use = format!("{}: in use", pty.slave);
    for (url, says) in [
        (
            "serial:/dev/perch-no-such-tty:57600",
            "serial device /dev/perch-no-such-tty: no such device",
        ),
        (
            "serial:/dev/null:115200",
            "serial device /dev/null: not a terminal",
        ),
        (url.as_str(), in_use.as_str()),
    ] {
        for role in ["supervisor", "aircraft"] {
            let args: Vec<&str> = if role == "supervisor" {
                vec![
                    "supervisor",
                    "--funnel",
                    s(&missing),
                    "--allow-unsigned",
                    "--mavlink",
                    url,
                ]
            } else {
                vec!["aircraft", "--n", "1", "--mavlink", url]
            };
            let start = Instant::now();
            let out = Proc::sitl(role, &args).finish(Duration::from_secs(10));
            let t = text(&out);
            assert_eq!(out.status.code(), Some(2), "{role} {url}: {t}");
            assert!(t.contains(says), "{role} {url}: {t}");
            assert!(!t.contains("no-such-funnel"), "{role} {url}: {t}");
            assert!(start.elapsed() < Duration::from_secs(5), "{role} {url}");
        }
    }
    let out = first.stop();
    assert!(out.status.success(), "{}", text(&out));
}

/// An idle serial link says so after `--no-traffic-s`, sends its HEARTBEAT on the line all the
/// same (a serial peer is always there), and SIGINT or SIGTERM ends it at once.
#[test]
fn an_idle_serial_link_says_so_and_a_signal_ends_it_at_once() {
    use mavlink::dialects::common::{MavMessage, MavType};
    let dir = tempfile::tempdir().unwrap();
    let f = funnel_in(dir.path());
    for signal in ["INT", "TERM"] {
        let mut pty = Pty::open();
        let sup = Proc::sitl(
            "supervisor",
            &[
                "supervisor",
                "--funnel",
                s(&f),
                "--allow-unsigned",
                "--mavlink",
                &pty.url(57_600),
                "--no-traffic-s",
                "0.5",
            ],
        );
        let line = pty.read_for(Duration::from_millis(1500));
        let pid = sup.child.as_ref().map(Child::id).expect("child");
        let sent = Command::new("kill")
            .args([format!("-{signal}"), pid.to_string()])
            .status()
            .expect("run kill");
        assert!(sent.success());
        let start = Instant::now();
        let out = sup.finish(Duration::from_secs(10));
        let took = start.elapsed();
        let t = text(&out);
        assert!(out.status.success(), "SIG{signal}: {t}");
        assert!(t.contains("supervisor: stopped"), "SIG{signal}: {t}");
        assert!(took < Duration::from_secs(1), "SIG{signal} took {took:?}");
        assert!(
            t.contains(&format!("no MAVLink traffic on {}", pty.url(57_600))),
            "{t}"
        );
        // The supervisor's HEARTBEAT (an onboard controller, component 191) came out raw.
        let mut frames = Vec::new();
        perch_hil::mav::frames::Splitter::default().push(&line, &mut frames);
        assert!(
            frames.iter().any(|f| f.component_id == 191
                && matches!(f.parse(), Some(MavMessage::HEARTBEAT(hb)) if hb.mavtype == MavType::MAV_TYPE_ONBOARD_CONTROLLER)),
            "no HEARTBEAT from 191 in {} bytes",
            line.len()
        );
    }
}

/// Touchdowns flown over a serial link: `aircraft --mavlink serial:B` and
/// `supervisor --mavlink serial:A --clock source` on two pseudo-terminals bridged as a
/// null-modem cable. The decisions the aircraft gets back on the line, and its flights, equal
/// the iceoryx2 campaign's on the same seed, GO and NO-GO among them.
///
/// By default the last 40 flights of a 200-flight campaign (seed 21) are flown: in flight 168
/// a corrupted frame announces a length that runs past the frames behind it, so the stream
/// stalls on it (on a lockstep link nothing more comes) until the supervisor rescans what it
/// held (`frames::STREAM_STALL`); before that rescan existed this test timed out there.
/// `PERCH_SERIAL_N=N` flies all N flights instead (the latency figures in docs/gcs.md).
#[test]
fn serial_touchdowns_decide_as_iceoryx2() {
    let all: Option<u32> = std::env::var("PERCH_SERIAL_N")
        .ok()
        .map(|v| v.parse().expect("PERCH_SERIAL_N is a number"));
    let (n, from): (u32, u32) = all.map_or((200, 160), |n| (n, 0));
    let dir = tempfile::tempdir().unwrap();
    let f = funnel_in(dir.path());
    let ipc = campaign(dir.path(), &f, "ipc", &n.to_string(), &[]);
    let in_range = |v: &Value, key: &str| v[key].as_u64().is_some_and(|i| i >= u64::from(from));
    let commands: Vec<Value> = serde_json::from_slice::<Vec<Value>>(
        &std::fs::read(ipc.join("commands.json")).expect("commands.json"),
    )
    .expect("command list")
    .into_iter()
    .filter(|c| in_range(c, "flight_id"))
    .collect();
    let flown = dir.path().join("commands.json");
    std::fs::write(&flown, serde_json::to_vec(&commands).unwrap()).unwrap();
    let (sup_end, air_end) = (Pty::open(), Pty::open());
    let bridge = Bridge::between(&sup_end, &air_end);
    let stats = dir.path().join("supervisor.json");
    let sup = Proc::sitl(
        "supervisor",
        &[
            "supervisor",
            "--funnel",
            s(&f),
            "--allow-unsigned",
            "--sensors",
            s(&ipc.join("sensors.toml")),
            "--mavlink",
            &sup_end.url(57_600),
            "--clock",
            "source",
            "--stats",
            s(&stats),
        ],
    );
    let (decisions, report, summary) = (
        dir.path().join("decisions.jsonl"),
        dir.path().join("flights.jsonl"),
        dir.path().join("aircraft.json"),
    );
    let out = Proc::sitl(
        "aircraft",
        &[
            "aircraft",
            "--commands",
            s(&flown),
            "--seed",
            "21",
            "--sensors",
            s(&ipc.join("sensors.toml")),
            "--airframe-of",
            s(&f),
            "--mavlink",
            &air_end.url(57_600),
            "--connect-timeout-s",
            "30",
            "--decisions",
            s(&decisions),
            "--report",
            s(&report),
            "--summary",
            s(&summary),
        ],
    )
    .finish(Duration::from_secs(1200));
    assert!(out.status.success(), "{}", text(&out));
    let sup_out = sup.stop();
    assert!(sup_out.status.success(), "{}", text(&sup_out));
    let (to_aircraft, to_supervisor) = bridge.finish();
    let want: Vec<Value> = read_lines(&ipc.join("decisions.jsonl"))
        .into_iter()
        .filter(|d| in_range(d, "flight"))
        .collect();
    let got = read_lines(&decisions);
    let link = |v: &[Value]| v.iter().map(on_the_link).collect::<Vec<_>>();
    assert!(want.len() >= 2, "{} decisions", want.len());
    assert_eq!(link(&got), link(&want), "serial vs iceoryx2 decisions");
    let contact = |verdict: &str| {
        got.iter()
            .filter(|d| d["event"] == "contact-verdict" && d["verdict"] == verdict)
            .count()
    };
    assert!(contact("GO") >= 1 && contact("NO-GO") >= 1, "{got:?}");
    let flights = |p: &Path| {
        read_lines(p)
            .iter()
            .filter(|f| in_range(f, "flight_id"))
            .map(flight_without_box)
            .collect::<Vec<_>>()
    };
    assert_eq!(flights(&report).len(), commands.len());
    assert_eq!(
        flights(&report),
        flights(&ipc.join("flights.jsonl")),
        "serial vs iceoryx2 flights"
    );
    let st = read_json(&stats);
    assert_eq!(st["foreign_system_frames"].as_u64(), Some(0), "{st}");
    if all.is_none() {
        // Flight 168's corrupted frame stalled the stream (the byte stream is seeded).
        assert!(st["stream_stalls"].as_u64().unwrap() >= 1, "{st}");
    }
    assert_eq!(
        st["decisions_sent"].as_u64(),
        Some(want.len() as u64),
        "{st}"
    );
    eprintln!(
        "serial: {} touchdowns, {} decisions, {to_supervisor} bytes to the supervisor, {to_aircraft} back, {} stream stalls\nsupervisor decision_latency {}\nsupervisor frame_latency {}\naircraft {}",
        commands.len(),
        want.len(),
        st["stream_stalls"],
        st["decision_latency"],
        st["frame_latency"],
        read_json(&summary)
    );
}
