//! Output sets of `perch funnel` and `perch truth` through the real binary: `--out` checked
//! before any work (exit 2), whole sets or nothing under an injected failure, one run per
//! directory (a second one exits 2 naming the holder's PID), and SIGKILL at random moments
//! never leaving a mixed set or a process behind.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use perch_shared::funnel::file;

const FUNNEL_FILES: [&str; 4] = ["funnel.bin", "funnel.json", "funnel.png", "funnel.svg"];
const TRUTH_FILES: [&str; 4] = ["labels.csv", "phase.png", "phase.svg", "truth.json"];

fn perch() -> Command {
    Command::new(env!("CARGO_BIN_EXE_perch"))
}

fn run(args: &[&str], env: Option<(&str, &str)>) -> Output {
    let mut c = perch();
    c.args(args);
    if let Some((k, v)) = env {
        c.env(k, v);
    }
    c.output().expect("the perch binary runs")
}

/// A short funnel run (one alternation, pitch coordinates, no basin: about 1 s).
fn funnel_args(out: &Path, mass_kg: &str) -> Vec<String> {
    [
        "funnel",
        "--max-iterations",
        "1",
        "--coordinates",
        "pitch",
        "--no-basin",
        "--set",
        &format!("mass_kg={mass_kg}"),
        "--out",
        out.to_str().unwrap(),
    ]
    .map(String::from)
    .to_vec()
}

fn listing(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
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

/// The directory holds one whole funnel set: all four files, and the binary and JSON
/// artifacts are the same funnel (one run's).
fn assert_whole_funnel_set(out: &Path, context: &str) {
    assert_eq!(listing(out), FUNNEL_FILES, "{context}");
    let bin = file::load(&out.join("funnel.bin")).unwrap();
    let json = file::load(&out.join("funnel.json")).unwrap();
    assert_eq!(bin.funnel, json.funnel, "{context}: a mixed set");
}

#[test]
fn out_is_checked_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let a_file = dir.path().join("a_file");
    std::fs::write(&a_file, "mine").unwrap();
    let foreign = dir.path().join("home");
    std::fs::create_dir(&foreign).unwrap();
    std::fs::write(foreign.join("thesis.tex"), "mine").unwrap();
    let under_a_file = a_file.join("sub");
    let unwritable = Path::new("/proc/perch-out");
    let cases: [(&Path, &str); 4] = [
        (&a_file, "not a directory"),
        (&foreign, "thesis.tex"),
        (&under_a_file, "Not a directory"),
        (unwritable, "cannot create the lock"),
    ];
    for (out, expected) in cases {
        for cmd in ["funnel", "truth"] {
            let started = Instant::now();
            let o = run(&[cmd, "--out", out.to_str().unwrap()], None);
            let stderr = String::from_utf8_lossy(&o.stderr);
            assert_eq!(
                o.status.code(),
                Some(2),
                "{cmd} {}: {stderr}",
                out.display()
            );
            assert!(stderr.contains(expected), "{cmd}: {stderr}");
            // refused before the truth or the SOS programs ran
            assert!(started.elapsed() < Duration::from_millis(1500), "{cmd}");
        }
    }
    assert_eq!(std::fs::read_to_string(&a_file).unwrap(), "mine");
    assert_eq!(listing(&foreign), ["thesis.tex"]);
}

#[test]
fn a_failure_while_writing_leaves_the_previous_set_and_no_temporaries() {
    let dir = tempfile::tempdir().unwrap();
    // perch truth: the set, then a run whose labels.csv cannot be written
    let out = dir.path().join("truth");
    let o = run(&["truth", "--out", out.to_str().unwrap()], None);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let before = snapshot(&out);
    assert_eq!(listing(&out), TRUTH_FILES);
    let o = run(
        &[
            "truth",
            "--base-cells",
            "32",
            "--out",
            out.to_str().unwrap(),
        ],
        Some(("PERCH_TEST_UNWRITABLE", "labels.csv")),
    );
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(snapshot(&out), before, "the previous truth set changed");
    assert_eq!(listing(dir.path()), [".truth.lock", "truth"]);

    // perch funnel: the last file of the set fails (it used to leave a new funnel.bin
    // beside the old funnel.json)
    let out = dir.path().join("funnel");
    let args = funnel_args(&out, "0.4");
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = run(&args, None);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let before = snapshot(&out);
    let heavier = funnel_args(&out, "0.45");
    let heavier: Vec<&str> = heavier.iter().map(String::as_str).collect();
    let o = run(&heavier, Some(("PERCH_TEST_UNWRITABLE", "funnel.json")));
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(snapshot(&out), before, "the previous funnel set changed");
    assert_whole_funnel_set(&out, "after the failure");
    assert_eq!(
        listing(dir.path()),
        [".funnel.lock", ".truth.lock", "funnel", "truth"]
    );
}

fn spawn_funnel(out: &Path, mass_kg: &str) -> Child {
    perch()
        .args(funnel_args(out, mass_kg))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Waits until the lock beside `out` names `pid` (the run has started and holds it).
fn wait_for_lock(out: &Path, pid: u32) {
    let lock: PathBuf = out.with_file_name(format!(
        ".{}.lock",
        out.file_name().unwrap().to_string_lossy()
    ));
    let deadline = Instant::now() + Duration::from_secs(10);
    while std::fs::read_to_string(&lock).map_or(true, |s| s.trim() != pid.to_string()) {
        assert!(
            Instant::now() < deadline,
            "the first run never took the lock"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn a_second_run_into_the_same_directory_exits_2_naming_the_holder() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("funnel");
    let first = spawn_funnel(&out, "0.4");
    wait_for_lock(&out, first.id());
    let started = Instant::now();
    let second = spawn_funnel(&out, "0.2").wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&second.stderr);
    assert_eq!(second.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains(&format!("PID {}", first.id())), "{stderr}");
    assert!(started.elapsed() < Duration::from_millis(1500));
    // the same for perch truth into the funnel's directory's lock
    let truth = run(&["truth", "--out", out.to_str().unwrap()], None);
    assert_eq!(truth.status.code(), Some(2));
    let first = first.wait_with_output().unwrap();
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    assert_whole_funnel_set(&out, "the first run's set");
    let bin = file::load(&out.join("funnel.bin")).unwrap();
    assert_eq!(bin.funnel.data().header.airframe.mass_kg, 0.4);
}

/// Processes whose command line names `needle` (none may be left over).
fn processes_naming(needle: &str) -> Vec<String> {
    let mut found = Vec::new();
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        if !name.bytes().all(|b| b.is_ascii_digit()) {
            continue;
        }
        if let Ok(cmdline) = std::fs::read(entry.path().join("cmdline"))
            && String::from_utf8_lossy(&cmdline).contains(needle)
        {
            found.push(name);
        }
    }
    found
}

/// Four kills in the default suite: two anywhere in a run, two in its last 30 %.
#[test]
fn sigkill_at_random_moments_leaves_a_whole_old_or_new_set() {
    sigkill_funnel_runs(4);
}

/// The soak: 50 kills (`scripts/soak.sh` runs it).
#[test]
#[ignore = "soak, minutes: scripts/soak.sh"]
fn fifty_sigkills_at_random_moments_leave_a_whole_old_or_new_set() {
    sigkill_funnel_runs(50);
}

/// SIGKILLs `kills` runs of `perch funnel` into one directory at pseudo-random moments (a
/// fixed sequence, so a failure repeats): after each, the directory holds a whole old or new
/// set and no process is left; a last run removes what the kills left.
fn sigkill_funnel_runs(kills: usize) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("killed");
    let needle = out.to_string_lossy().into_owned();
    // the first set, and how long a run takes
    let started = Instant::now();
    let first = spawn_funnel(&out, "0.4").wait_with_output().unwrap();
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    let run_s = started.elapsed().as_secs_f64();
    // a fixed pseudo-random sequence (xorshift): kills spread over the run, half of them
    // in its last 30 %, where the files are written and published
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut published = 0;
    let mut expected_mass = 0.4;
    for i in 0..kills {
        let mass = if i % 2 == 0 { "0.2" } else { "0.4" };
        let at = if i % 2 == 0 {
            next() * run_s
        } else {
            run_s * (0.7 + 0.35 * next())
        };
        let mut child = spawn_funnel(&out, mass);
        let spawned = Instant::now();
        let mut finished = None;
        while spawned.elapsed().as_secs_f64() < at {
            if let Some(status) = child.try_wait().unwrap() {
                finished = Some(status);
                break;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        if finished.is_none() {
            let _ = child.kill(); // SIGKILL
        }
        let status = child.wait().unwrap();
        if status.success() {
            published += 1;
        }
        assert!(
            processes_naming(&needle).is_empty(),
            "run {i}: a process is left"
        );
        let context = format!("run {i} (killed at {at:.2} s of {run_s:.2} s)");
        assert_whole_funnel_set(&out, &context);
        let mass_now = file::load(&out.join("funnel.bin"))
            .unwrap()
            .funnel
            .data()
            .header
            .airframe
            .mass_kg;
        // the old set, or this run's (a run killed while printing has published)
        let this_mass: f64 = mass.parse().unwrap();
        assert!(
            mass_now == expected_mass || mass_now == this_mass,
            "{context}: {mass_now} kg is neither the old nor the new set"
        );
        assert!(!status.success() || mass_now == this_mass, "{context}");
        expected_mass = mass_now;
    }
    // the next run removes whatever a kill left beside the output
    let last = spawn_funnel(&out, "0.4").wait_with_output().unwrap();
    assert!(last.status.success());
    assert_whole_funnel_set(&out, "after the kills");
    assert_eq!(listing(dir.path()), [".killed.lock", "killed"]);
    eprintln!("{kills} kills, {published} runs finished before their kill");
}
