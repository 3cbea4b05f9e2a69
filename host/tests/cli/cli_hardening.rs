//! Issue 26, "Hardening, second pass": `perch sign` and the sweep commands under the output
//! rules `perch funnel` keeps (one run per `--out`, whole sets or nothing, no foreign files
//! replaced, exit 2 on bad input), and inputs that cannot hang or crash a command. One test
//! per finding (named `fNN_…`); each failed on the code before the fix (the report of the
//! change says how, per test).
//!
//! Every command runs with a deadline: a command that hangs fails its test instead of holding
//! the suite. Sweeps run at the resolution `fast`, and most tests never run a design at all.

use std::os::unix::fs::PermissionsExt as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use perch_host::sweep::rows::{FunnelKind, Proof, Row, RowTimes, SpecRecord, SweepDir};
use perch_host::sweep::run::settings_fingerprint;
use perch_host::sweep::spec::{Plan, Resolution, Shard, SweepSpec, parse_axis};
use perch_shared::funnel::file::{self, Encoding};
use perch_shared::model::Airframe;
use perch_shared::output_set::RunLock;

const PERCH: &str = env!("CARGO_BIN_EXE_perch");

/// Longest any command here may take (most take well under a second).
const DEADLINE: Duration = Duration::from_secs(120);

/// The real nominal funnel (`perch funnel`'s, kept under the shared crate's test data).
const NOMINAL_JSON: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../shared/tests/data/nominal.funnel.json"
);

fn command(args: &[&str]) -> Command {
    let mut c = Command::new(PERCH);
    c.args(args)
        .env("RAYON_NUM_THREADS", "2")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    for v in [
        "SLURM_ARRAY_TASK_ID",
        "SLURM_ARRAY_TASK_MIN",
        "SLURM_ARRAY_TASK_MAX",
        "SLURM_ARRAY_TASK_COUNT",
        "SLURM_ARRAY_TASK_STEP",
        perch_shared::output_set::TEST_UNWRITABLE_ENV,
    ] {
        c.env_remove(v);
    }
    c
}

/// Runs `c` to its end, or kills it at the deadline and fails the test.
fn finish(mut c: Command, deadline: Duration, what: &str) -> Output {
    let mut child = c.spawn().unwrap();
    let started = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        if started.elapsed() > deadline {
            let _ = child.kill();
            let o = child.wait_with_output().unwrap();
            panic!(
                "{what}: still running after {deadline:?} (killed): {}",
                text(&o)
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn perch(args: &[&str]) -> Output {
    finish(command(args), DEADLINE, &args.join(" "))
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn assert_exit(o: &Output, code: i32, needle: &str, what: &str) {
    let t = text(o);
    assert_eq!(o.status.code(), Some(code), "{what}: {t}");
    assert!(t.contains(needle), "{what}: expected `{needle}` in: {t}");
    assert!(!t.contains("panicked"), "{what}: {t}");
}

fn listing(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

fn keygen(dir: &Path) -> PathBuf {
    let key = dir.join("k");
    let o = perch(&["keygen", "--out", s(&key)]);
    assert!(o.status.success(), "{}", text(&o));
    key
}

/// A funnel output directory like `perch funnel`'s: the nominal funnel unsigned, and a
/// stand-in picture.
fn funnel_set(dir: &Path, name: &str) -> PathBuf {
    let out = dir.join(name);
    std::fs::create_dir(&out).unwrap();
    let funnel = file::load(Path::new(NOMINAL_JSON)).unwrap().funnel;
    file::save(&out.join("funnel.json"), &funnel, Encoding::Json).unwrap();
    file::save(&out.join("funnel.bin"), &funnel, Encoding::Binary).unwrap();
    std::fs::write(out.join("funnel.png"), b"picture of this funnel").unwrap();
    out
}

fn snapshot(dir: &Path) -> Vec<(String, Vec<u8>)> {
    listing(dir)
        .into_iter()
        .map(|n| {
            let bytes = std::fs::read(dir.join(&n)).unwrap();
            (n, bytes)
        })
        .collect()
}

/// The lock `perch funnel --out out` takes.
fn lock_of(out: &Path) -> PathBuf {
    out.with_file_name(format!(
        ".{}.lock",
        out.file_name().unwrap().to_string_lossy()
    ))
}

/// Finding 1: `perch sign` takes the set's lock, so a `perch funnel` writing the set (here:
/// a holder of its lock) is never raced; once free, the set is signed and published whole,
/// its picture kept.
#[test]
fn f01_sign_takes_the_output_lock_and_publishes_the_whole_set() {
    let dir = tempfile::tempdir().unwrap();
    let key = keygen(dir.path());
    let out = funnel_set(dir.path(), "funnel");
    let before = snapshot(&out);
    let held = RunLock::take(&lock_of(&out)).unwrap();
    for target in [out.join("funnel.json"), out.clone()] {
        let o = perch(&["sign", s(&target), "--key", s(&key)]);
        assert_exit(&o, 2, "another perch run", "sign while the set is locked");
        assert!(
            text(&o).contains(&format!("PID {}", std::process::id())),
            "{}",
            text(&o)
        );
        assert_eq!(snapshot(&out), before, "nothing written under a held lock");
    }
    drop(held);
    let o = perch(&["sign", s(&out.join("funnel.json")), "--key", s(&key)]);
    assert!(o.status.success(), "{}", text(&o));
    for f in ["funnel.json", "funnel.bin"] {
        assert!(file::load(&out.join(f)).unwrap().seal.is_some(), "{f}");
    }
    assert_eq!(
        std::fs::read(out.join("funnel.png")).unwrap(),
        b"picture of this funnel"
    );
    assert_eq!(
        listing(dir.path()),
        [".funnel.lock", "funnel", "k", "k.pub"]
    );
    // A directory holding other files too is signed as a loose pair, its files kept.
    let mixed = funnel_set(dir.path(), "mixed");
    std::fs::write(mixed.join("notes.txt"), "mine").unwrap();
    let o = perch(&["sign", s(&mixed), "--key", s(&key)]);
    assert!(o.status.success(), "{}", text(&o));
    for f in ["funnel.json", "funnel.bin"] {
        assert!(file::load(&mixed.join(f)).unwrap().seal.is_some(), "{f}");
    }
    assert_eq!(std::fs::read(mixed.join("notes.txt")).unwrap(), b"mine");
}

/// Finding 11: when one file of the set cannot be written, nothing of the set changes (it
/// used to leave `funnel.json` signed and `funnel.bin` not, exit 1).
#[test]
fn f11_sign_is_all_or_nothing_over_the_set() {
    let dir = tempfile::tempdir().unwrap();
    let key = keygen(dir.path());
    let out = funnel_set(dir.path(), "funnel");
    let before = snapshot(&out);
    for unwritable in ["funnel.bin", "funnel.json"] {
        let mut c = command(&["sign", s(&out), "--key", s(&key)]);
        c.env(perch_shared::output_set::TEST_UNWRITABLE_ENV, unwritable);
        let o = finish(c, DEADLINE, "sign with an unwritable file");
        assert_eq!(o.status.code(), Some(1), "{unwritable}: {}", text(&o));
        assert_eq!(snapshot(&out), before, "{unwritable}: the set changed");
        assert_eq!(
            listing(dir.path()),
            [".funnel.lock", "funnel", "k", "k.pub"]
        );
    }
}

/// Finding 2: a shard with no design (more array tasks than designs) ends at once, exit 0
/// (it used to spin forever drawing a picture of zero rows).
#[test]
fn f02_a_shard_with_no_design_ends() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("shard5");
    let c = command(&[
        "sweep",
        "--grid",
        "mass_kg=0.3:0.5:2",
        "--shard",
        "5/10",
        "--resolution",
        "fast",
        "--out",
        s(&out),
    ]);
    let o = finish(c, Duration::from_secs(60), "an empty shard");
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("0 in this directory"), "{}", text(&o));
    assert!(out.join("sweep.png").is_file());
}

/// Finding 5: sizes that overflow or cannot be allocated exit 2 with the bound, at once.
#[test]
fn f05_huge_sweep_sizes_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sweep");
    fn grid<'a>(g: &[&'a str]) -> Vec<&'a str> {
        let mut a = vec!["sweep"];
        for x in g {
            a.extend(["--grid", x]);
        }
        a
    }
    let cases: Vec<Vec<&str>> = vec![
        grid(&["mass_kg=0.3:0.5:9223372036854775807"]),
        grid(&["mass_kg=0.3:0.5:1000000000000"]),
        grid(&["mass_kg=0.3:0.5:99999999999999999999999999"]),
        vec![
            "sweep",
            "--lhs",
            "100000000000",
            "--vary",
            "mass_kg=0.3:0.5",
        ],
        grid(&[
            "mass_kg=0.3:0.5:65536",
            "stiffness_nm_per_deg=0.003:0.006:65536",
            "damping_nms_per_deg=0.0008:0.0016:65536",
            "inertia_kgm2=0.01:0.02:65536",
        ]),
        grid(&[
            "mass_kg=0.3:0.5:100000",
            "stiffness_nm_per_deg=0.003:0.006:100000",
        ]),
    ];
    for mut args in cases {
        args.extend(["--resolution", "fast", "--out", s(&out)]);
        let what = args.join(" ");
        let o = finish(command(&args), Duration::from_secs(30), &what);
        assert_exit(&o, 2, "designs", &what);
        assert!(!out.exists(), "{what}: wrote {out:?}");
    }
}

/// The 4-design spec of the journal tests, as `perch sweep` builds it from [`SPEC_ARGS`].
fn four_designs() -> SweepSpec {
    SweepSpec {
        base: Airframe::nominal(),
        plan: Plan::Grid(vec![parse_axis("mass_kg=0.3:0.6:4").unwrap()]),
        resolution: Resolution::Fast,
        basin: true,
    }
}

const SPEC_ARGS: &[&str] = &[
    "sweep",
    "--grid",
    "mass_kg=0.3:0.6:4",
    "--resolution",
    "fast",
];

/// A finished-looking row of design `d` of [`four_designs`].
fn row(spec: &SweepSpec, d: usize, area: f64) -> Row {
    let designs = spec.designs().unwrap();
    let values = designs.get(d).map_or(vec![0.35], |x| x.values.clone());
    Row {
        design: d,
        params: spec.keys().into_iter().zip(values).collect(),
        true_area_deg2_s: Some(area),
        certified_area_deg2_s: Some(0.8 * area),
        funnel_area_deg2_s: Some(0.8 * area),
        funnel_kind: Some(FunnelKind::Polynomial),
        coverage: Some(0.8),
        coordinates: None,
        proved: Proof::Yes,
        failed_in: None,
        reason: None,
        times: RowTimes::default(),
    }
}

/// A sweep directory of `spec` and `shard` whose journal holds `rows`.
fn sweep_dir(dir: &Path, spec: &SweepSpec, shard: Shard, rows: &[Row]) -> PathBuf {
    let record = SpecRecord {
        spec: spec.clone(),
        shard,
        settings: settings_fingerprint(spec.resolution, spec.basin),
    };
    SweepDir::new(dir).open(&record).unwrap();
    let mut text = String::new();
    for r in rows {
        text.push_str(&serde_json::to_string(r).unwrap());
        text.push('\n');
    }
    std::fs::write(SweepDir::new(dir).journal(), text).unwrap();
    dir.to_path_buf()
}

/// Finding 6: journal rows are checked against the spec: a duplicated row, a conflicting
/// second row, a design outside the spec or the shard, or values that are not the design's
/// are refused by a resume and by a merge (exit 2, naming the line), never counted.
#[test]
fn f06_journal_rows_are_checked_against_the_spec() {
    let root = tempfile::tempdir().unwrap();
    let spec = four_designs();
    let whole: Vec<Row> = (0..4).map(|d| row(&spec, d, 1000.0 + d as f64)).collect();
    let mut wrong_values = row(&spec, 2, 1002.0);
    wrong_values.params.insert("mass_kg".into(), 0.45);
    let cases: Vec<(&str, Vec<Row>, &str)> = vec![
        (
            "duplicated",
            [&whole[..], &whole[1..2]].concat(),
            "second row for design 1",
        ),
        (
            "conflicting",
            [&whole[..], &[row(&spec, 3, 5.0)]].concat(),
            "second row for design 3",
        ),
        (
            "design 99",
            [&whole[..], &[row(&spec, 99, 5.0)]].concat(),
            "design 99 is not in the sweep",
        ),
        (
            "wrong values",
            vec![
                whole[0].clone(),
                whole[1].clone(),
                wrong_values,
                whole[3].clone(),
            ],
            "values are not the spec's",
        ),
    ];
    for (i, (what, rows, needle)) in cases.into_iter().enumerate() {
        // resumed
        let out = sweep_dir(&root.path().join(format!("r{i}")), &spec, Shard::ALL, &rows);
        let mut args = SPEC_ARGS.to_vec();
        args.extend(["--out", s(&out)]);
        let o = perch(&args);
        assert_exit(&o, 2, needle, &format!("resume, {what}"));
        // merged
        let shard = sweep_dir(&root.path().join(format!("m{i}")), &spec, Shard::ALL, &rows);
        let merged = root.path().join(format!("merged{i}"));
        let o = perch(&["sweep", "merge", s(&shard), "--out", s(&merged)]);
        assert_exit(&o, 2, needle, &format!("merge, {what}"));
        assert!(!merged.exists(), "{what}: a merge was written");
    }
    // A row of another shard in a shard's journal.
    let half = Shard { index: 0, count: 2 };
    let d = sweep_dir(
        &root.path().join("half"),
        &spec,
        half,
        &[whole[0].clone(), whole[1].clone()],
    );
    let o = perch(&["sweep", "merge", s(&d), "--out", s(&root.path().join("mh"))]);
    assert_exit(&o, 2, "is not shard 0/2's", "merge, another shard's row");
    // The whole journal merges: 4 of 4.
    let good = sweep_dir(&root.path().join("good"), &spec, Shard::ALL, &whole);
    let o = perch(&[
        "sweep",
        "merge",
        s(&good),
        "--out",
        s(&root.path().join("mg")),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("4 of 4 designs"), "{}", text(&o));
}

/// Finding 3: `sweep merge` never replaces a different sweep held in `--out`, nor writes into
/// a directory of foreign files; merging again into its own output is fine.
#[test]
fn f03_merge_keeps_another_sweep_and_foreign_files() {
    let root = tempfile::tempdir().unwrap();
    let spec = four_designs();
    let whole: Vec<Row> = (0..4).map(|d| row(&spec, d, 1000.0 + d as f64)).collect();
    let shard = sweep_dir(&root.path().join("shard"), &spec, Shard::ALL, &whole);
    let other_spec = SweepSpec {
        plan: Plan::Grid(vec![parse_axis("mass_kg=0.3:0.6:2").unwrap()]),
        ..four_designs()
    };
    let other_rows: Vec<Row> = (0..2).map(|d| row(&other_spec, d, 7.0)).collect();
    let other = sweep_dir(
        &root.path().join("other"),
        &other_spec,
        Shard::ALL,
        &other_rows,
    );
    // a merged sweep of the other spec in --out
    let out = root.path().join("out");
    let o = perch(&["sweep", "merge", s(&other), "--out", s(&out)]);
    assert!(o.status.success(), "{}", text(&o));
    let before = snapshot(&out);
    let o = perch(&["sweep", "merge", s(&shard), "--out", s(&out)]);
    assert_exit(&o, 2, "holds a different sweep", "merge over another sweep");
    assert_eq!(snapshot(&out), before);
    // again the same merge: replaced with the same sweep
    let o = perch(&["sweep", "merge", s(&other), "--out", s(&out)]);
    assert!(o.status.success(), "{}", text(&o));
    // a directory of foreign files
    let home = root.path().join("home");
    std::fs::create_dir(&home).unwrap();
    std::fs::write(home.join("thesis.tex"), "x").unwrap();
    let o = perch(&["sweep", "merge", s(&shard), "--out", s(&home)]);
    assert_exit(&o, 2, "thesis.tex", "merge into foreign files");
    assert_eq!(listing(&home), ["thesis.tex"]);
}

/// Finding 13: one sweep per `--out` (a second is refused naming the holder), and `sweep`
/// and `optimize` refuse a directory of foreign files as `funnel` does.
#[test]
fn f13_one_sweep_per_out_and_no_foreign_directories() {
    let root = tempfile::tempdir().unwrap();
    let out = root.path().join("sweep");
    let held = RunLock::take(&lock_of(&out)).unwrap();
    let mut args = SPEC_ARGS.to_vec();
    args.extend(["--out", s(&out)]);
    let o = perch(&args);
    assert_exit(&o, 2, "another perch run", "a second sweep");
    assert!(text(&o).contains(&format!("PID {}", std::process::id())));
    assert!(!out.exists());
    drop(held);
    let home = root.path().join("home");
    std::fs::create_dir(&home).unwrap();
    std::fs::write(home.join("thesis.tex"), "x").unwrap();
    let mut args = SPEC_ARGS.to_vec();
    args.extend(["--out", s(&home)]);
    let o = perch(&args);
    assert_exit(&o, 2, "thesis.tex", "sweep into foreign files");
    let o = perch(&[
        "optimize",
        "--vary",
        "mass_kg=0.3:0.5",
        "--resolution",
        "fast",
        "--out",
        s(&home),
    ]);
    assert_exit(&o, 2, "thesis.tex", "optimize into foreign files");
    assert_eq!(listing(&home), ["thesis.tex"]);
}

/// Finding 14: a `funnel.json` edited after it was written, whose content still proves,
/// exits with the envelope's own status (3), the content and the envelope reported apart.
#[test]
fn f14_verify_exits_0_only_when_content_and_envelope_hold() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good.json");
    std::fs::copy(NOMINAL_JSON, &good).unwrap();
    let o = perch(&["verify", s(&good)]);
    assert!(o.status.success(), "{}", text(&o));
    // a smaller level: a smaller funnel, still proved; its digest no longer matches
    let mut v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(NOMINAL_JSON).unwrap()).unwrap();
    let level = v["level"].as_f64().unwrap();
    v["level"] = (0.9 * level).into();
    let edited = dir.path().join("edited.json");
    std::fs::write(&edited, serde_json::to_vec_pretty(&v).unwrap()).unwrap();
    let o = perch(&["verify", s(&edited)]);
    assert_exit(&o, 3, "envelope refuses it", "verify an edited JSON");
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.starts_with("proved"), "{out}");
    assert!(out.contains("envelope refused by its envelope"), "{out}");
}

/// Finding 12: fields the schema does not know are refused, at any depth, by every loader.
#[test]
fn f12_unknown_fields_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let key = keygen(dir.path());
    let set = funnel_set(dir.path(), "set");
    let o = perch(&["sign", s(&set), "--key", s(&key)]);
    assert!(o.status.success(), "{}", text(&o));
    let signed: serde_json::Value =
        serde_json::from_slice(&std::fs::read(set.join("funnel.json")).unwrap()).unwrap();
    let airframe_path = find_key(&signed, "mass_kg").expect("the airframe holds mass_kg");
    let mut top = signed.clone();
    top["Level"] = 100.into();
    let mut nested = signed.clone();
    pointer_parent(&mut nested, &airframe_path)["mass_g"] = 200.into();
    for (what, v, field) in [("top", top, "`Level`"), ("airframe", nested, "mass_g`")] {
        let path = dir.path().join(format!("{what}.json"));
        std::fs::write(&path, serde_json::to_vec_pretty(&v).unwrap()).unwrap();
        let o = perch(&["verify", s(&path)]);
        assert_exit(&o, 2, field, &format!("verify, unknown field in {what}"));
        assert_exit(&o, 2, "unknown field", &format!("verify, {what}"));
        assert!(file::load(&path).is_err(), "{what}: the loader accepted it");
    }
}

/// The JSON pointer of the first object holding `key`, with `/key` at its end.
fn find_key(v: &serde_json::Value, key: &str) -> Option<String> {
    match v {
        serde_json::Value::Object(m) => {
            if m.contains_key(key) {
                return Some(format!("/{key}"));
            }
            m.iter()
                .find_map(|(k, v)| find_key(v, key).map(|p| format!("/{k}{p}")))
        }
        _ => None,
    }
}

/// The object a pointer's last segment is in.
fn pointer_parent<'a>(v: &'a mut serde_json::Value, pointer: &str) -> &'a mut serde_json::Value {
    let parent = &pointer[..pointer.rfind('/').unwrap()];
    v.pointer_mut(parent).unwrap()
}

/// Finding 9: no output replaces a secret key, and a secret key others may read is refused
/// naming `chmod 600`.
#[test]
fn f09_secret_keys_are_protected() {
    let dir = tempfile::tempdir().unwrap();
    let key = keygen(dir.path());
    let secret = std::fs::read(&key).unwrap();
    let system = dir.path().join("vdp.json");
    std::fs::write(
        &system,
        r#"{"variables": ["x1","x2"], "dynamics": ["-x2", "x1 + (x1^2 - 1)*x2"], "equilibrium": [0, 0]}"#,
    )
    .unwrap();
    let o = perch(&["roa", s(&system), "--json", s(&key)]);
    assert_ne!(o.status.code(), Some(0), "{}", text(&o));
    assert!(text(&o).contains("secret key"), "{}", text(&o));
    assert_eq!(std::fs::read(&key).unwrap(), secret);
    assert_eq!(
        std::fs::metadata(&key).unwrap().permissions().mode() & 0o777,
        0o600
    );
    // world-readable: refused before any work, with the fix
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o644)).unwrap();
    let set = funnel_set(dir.path(), "set");
    let before = snapshot(&set);
    let o = perch(&["sign", s(&set), "--key", s(&key)]);
    assert_exit(&o, 2, &format!("chmod 600 {}", key.display()), "a 0644 key");
    assert_eq!(snapshot(&set), before);
}

/// Findings 7 and 10: a FIFO, a device or a huge file as an input is refused at once (exit
/// 2), never read whole and never waited on.
#[test]
fn f07_f10_inputs_are_bounded_and_never_block() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("fifo");
    assert!(
        Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success()
    );
    let sparse = dir.path().join("sparse.json");
    std::fs::File::create(&sparse)
        .unwrap()
        .set_len(1 << 30)
        .unwrap();
    let points = dir.path().join("points.csv");
    std::fs::write(&points, "q_a_deg,q_a_dot_deg_s\n0,0\n").unwrap();
    let set = funnel_set(dir.path(), "set");
    let good = set.join("funnel.json");
    for (input, needle) in [
        (&fifo, "FIFO"),
        (&PathBuf::from("/dev/zero"), "character device"),
        (&sparse, "larger than"),
    ] {
        let i = s(input);
        let cases: Vec<Vec<&str>> = vec![
            vec!["verify", i],
            vec!["eval", i, "--points", s(&points)],
            vec!["eval", s(&good), "--points", i],
            vec!["sign", s(&set), "--key", i],
        ];
        for args in cases {
            if needle == "larger than" && args[0] == "eval" && args[1] == s(&good) {
                continue; // the points are streamed, not read whole
            }
            let what = args.join(" ");
            let started = Instant::now();
            let o = finish(command(&args), Duration::from_secs(10), &what);
            assert_exit(&o, 2, needle, &what);
            assert!(started.elapsed() < Duration::from_secs(5), "{what}");
        }
    }
}

/// Finding 15 (the `perch` part): `optimize --tolerance=-1` and `optimize --out FILE` are
/// bad input (exit 2), refused before any work.
#[test]
fn f15_optimize_bad_input_exits_2() {
    let dir = tempfile::tempdir().unwrap();
    let file_out = dir.path().join("file");
    std::fs::write(&file_out, "x").unwrap();
    let o = perch(&[
        "optimize",
        "--vary",
        "mass_kg=0.3:0.5",
        "--tolerance=-1",
        "--out",
        s(&dir.path().join("o")),
    ]);
    assert_exit(&o, 2, "--tolerance", "optimize --tolerance=-1");
    let o = perch(&[
        "optimize",
        "--vary",
        "mass_kg=0.3:0.5",
        "--out",
        s(&file_out),
    ]);
    assert_exit(&o, 2, "not a directory", "optimize --out FILE");
    assert_eq!(std::fs::read(&file_out).unwrap(), b"x");
}

/// Finding 8 and 15's `--uncertain leg_length_m=0.01:10`: a key given to both `--set` and
/// `--uncertain` is refused (the `--set` was dropped silently), and a corner of the box that
/// makes another parameter non-physical names the box as the cause, not only the other key.
/// Both exit before any work.
#[test]
fn f08_f15_uncertain_boxes_name_the_right_airframe() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("f");
    let o = perch(&[
        "funnel",
        "--set",
        "mass_kg=0.2",
        "--uncertain",
        "mass_kg=0.39:0.41",
        "--out",
        s(&out),
    ]);
    assert_exit(
        &o,
        2,
        "--set mass_kg=0.2 and --uncertain mass_kg",
        "--set and --uncertain",
    );
    let o = perch(&[
        "funnel",
        "--uncertain",
        "leg_length_m=0.01:10",
        "--out",
        s(&out),
    ]);
    assert_exit(
        &o,
        2,
        "--uncertain leg_length_m=0.01:10: at a corner",
        "a long leg",
    );
    assert!(!out.exists());
}

/// Finding 8: with `--uncertain`, the summary names the airframe the artifact is certified
/// for, the box's centre (0.45 kg here), not the `--set`/nominal one (it printed 0.4 kg). A
/// narrow box and one coordinate system keep the robust run short.
#[test]
fn f08_the_summary_names_the_certified_airframe() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("robust");
    let c = command(&[
        "funnel",
        "--uncertain",
        "mass_kg=0.44:0.46",
        "--coordinates",
        "pitch",
        "--max-iterations",
        "2",
        "--out",
        s(&out),
    ]);
    let o = finish(c, Duration::from_secs(900), "a robust funnel");
    assert!(o.status.success(), "{}", text(&o));
    let header_mass = file::load(&out.join("funnel.json"))
        .unwrap()
        .funnel
        .data()
        .header
        .airframe
        .mass_kg;
    assert!((header_mass - 0.45).abs() < 1e-12, "{header_mass}");
    assert!(
        text(&o).contains(&format!("m_A = {header_mass} kg")),
        "{}",
        text(&o)
    );
}
