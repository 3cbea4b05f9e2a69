//! `perch roa` through the real binary: the known Van der Pol answer, `--json`, exit status
//! 2 with line and column for bad input.

use std::path::Path;
use std::process::{Command, Output};

fn perch(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_perch"))
        .args(args)
        .output()
        .expect("the perch binary runs")
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path.to_string_lossy().into_owned()
}

const VDP: &str = r#"{"variables": ["x1","x2"], "dynamics": ["-x2", "x1 + (x1^2 - 1)*x2"], "equilibrium": [0, 0]}"#;

#[test]
fn van_der_pol_through_the_front_door() {
    let dir = tempfile::tempdir().unwrap();
    let system = write(dir.path(), "vdp.json", VDP);
    let out_path = dir.path().join("out.json");
    let out = perch(&["roa", &system, "--json", out_path.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("rho = 2.304"), "{stdout}");
    assert!(stdout.contains("certificate: valid"), "{stdout}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out_path).unwrap()).unwrap();
    let rho = report["rho"].as_f64().unwrap();
    // the known level, relative 1e-3
    assert!((rho - 2.3045).abs() / 2.3045 < 1e-3, "rho = {rho}");
    // P from A'P + PA = −I is [[1.5, −0.5], [−0.5, 1]] (exact rationals; LU roundings)
    let p = &report["lyapunov_p"];
    assert!((p[0][0].as_f64().unwrap() - 1.5).abs() < 1e-12);
    assert!((p[0][1].as_f64().unwrap() + 0.5).abs() < 1e-12);
    assert!((p[1][1].as_f64().unwrap() - 1.0).abs() < 1e-12);
    assert_eq!(report["certificate"]["certificate"]["valid"], true);
    assert!(report["solve_time_s"].as_f64().unwrap() > 0.0);
    // the write was atomic: only the two files are left
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 2, "{names:?}");
}

#[test]
fn barrier_limits_the_level() {
    let dir = tempfile::tempdir().unwrap();
    let system = write(
        dir.path(),
        "vdp_barrier.json",
        r#"{"variables": ["x1","x2"], "dynamics": ["-x2", "x1 + (x1^2 - 1)*x2"], "equilibrium": [0, 0], "barriers": ["x1 + 1"]}"#,
    );
    let out = perch(&["roa", &system]);
    assert!(out.status.success());
    // min of V on x1 = −1 is 1.25
    assert!(String::from_utf8_lossy(&out.stdout).contains("rho = 1.24"));
}

#[test]
fn bad_input_exits_2_with_position() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (
            "parse.json",
            "{\n  \"variables\": [\"x1\", \"x2\"],\n  \"dynamics\": [\"-x2\", \"x1 + (x1^2 - 1)*\"],\n  \"equilibrium\": [0, 0]\n}",
            "line 3, column 40",
        ),
        (
            "json.json",
            "{\n  \"variables\": [\"x1\"],\n  \"dynamics\": [\"-x1\"],,\n}",
            "line 3",
        ),
        (
            "unknown_var.json",
            r#"{"variables": ["x"], "dynamics": ["-y"], "equilibrium": [0]}"#,
            "unknown variable 'y'",
        ),
        (
            "not_equilibrium.json",
            r#"{"variables": ["x"], "dynamics": ["-x + 1"], "equilibrium": [0]}"#,
            "not an equilibrium",
        ),
        (
            "unstable.json",
            r#"{"variables": ["x"], "dynamics": ["x - x^3"], "equilibrium": [0]}"#,
            "not exponentially stable",
        ),
        (
            "dims.json",
            r#"{"variables": ["x", "y"], "dynamics": ["-x"], "equilibrium": [0, 0]}"#,
            "2 variables but 1 dynamics",
        ),
    ];
    for (name, text, expected) in cases {
        let path = write(dir.path(), name, text);
        let out = perch(&["roa", &path]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {stderr}");
        assert!(stderr.contains(expected), "{name}: {stderr}");
    }
    let out = perch(&["roa", dir.path().join("missing.json").to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    // well-formed but beyond the engine: refused before any allocation, exit 1
    let path = write(
        dir.path(),
        "too_large.json",
        r#"{"variables": ["a","b","c","d","e","f","g","h"], "dynamics": ["-a", "-b", "-c", "-d", "-e", "-f", "-g", "-h"], "equilibrium": [0,0,0,0,0,0,0,0], "barriers": ["1 - a^12"]}"#,
    );
    let out = perch(&["roa", &path]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("program too large"));
}

#[test]
fn example_systems_give_the_documented_levels() {
    // host/examples/systems/README.md lists these levels; relative 1e-3 as in the known
    // answers
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/systems");
    let out_dir = tempfile::tempdir().unwrap();
    for (file, expected) in [
        ("van_der_pol.json", 2.3045),
        ("van_der_pol_barrier.json", 2.3045),
        ("shifted_cubic.json", 0.5),
        ("parrilo.json", 4.0247),
    ] {
        let out = out_dir.path().join(format!("{file}.out.json"));
        let run = perch(&[
            "roa",
            dir.join(file).to_str().unwrap(),
            "--json",
            out.to_str().unwrap(),
        ]);
        assert!(
            run.status.success(),
            "{file}: {}",
            String::from_utf8_lossy(&run.stderr)
        );
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
        let rho = report["rho"].as_f64().unwrap();
        assert!(
            (rho - expected).abs() / expected < 1e-3,
            "{file}: rho = {rho}"
        );
    }
}

#[test]
fn hostile_systems_are_refused_promptly_with_the_limit_and_its_flag() {
    let dir = tempfile::tempdir().unwrap();
    // 74 bytes of degree 12: the program needs a Gram basis of 105 (about 1.2 GiB in the
    // solver); it used to run for minutes with more than 1 GB resident
    let path = write(
        dir.path(),
        "d12.json",
        r#"{"variables":["x","y"],"dynamics":["-x+y","-y-x^12"],"equilibrium":[0,0]}"#,
    );
    let started = std::time::Instant::now();
    let out = perch(&["roa", &path]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("program too large"), "{stderr}");
    assert!(stderr.contains("--max-memory-mib"), "{stderr}");
    assert!(started.elapsed().as_secs_f64() < 5.0);
    let out = perch(&[
        "roa",
        &path,
        "--max-memory-mib",
        "100000",
        "--max-gram-size",
        "50",
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("--max-gram-size"), "{stderr}");
    // a multiplier degree that used to wrap around and hang
    let vdp = write(dir.path(), "vdp.json", VDP);
    let started = std::time::Instant::now();
    let out = perch(&["roa", &vdp, "--lambda-degree", "4294967295"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("lower --lambda-degree"), "{stderr}");
    assert!(started.elapsed().as_secs_f64() < 5.0);
    // 20,000 nested parentheses: a parse error (exit 2), not a stack overflow (abort, 134)
    let deep = format!(
        r#"{{"variables":["x"],"dynamics":["{}-x{}"],"equilibrium":[0]}}"#,
        "(".repeat(20_000),
        ")".repeat(20_000)
    );
    let path = write(dir.path(), "deep.json", &deep);
    let out = perch(&["roa", &path]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("nested deeper than the limit"), "{stderr}");
}

#[test]
fn taylor_series_with_division_by_constants() {
    // ẋ = −sin x ≈ −(x − x³/6): the same level as with 0.1666…
    let dir = tempfile::tempdir().unwrap();
    let divided = write(
        dir.path(),
        "divided.json",
        r#"{"variables":["x"],"dynamics":["-(x - x^3/6)"],"equilibrium":[0]}"#,
    );
    let out = perch(&["roa", &divided]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("certificate: valid"), "{stdout}");
    let zero = write(
        dir.path(),
        "zero.json",
        r#"{"variables":["x"],"dynamics":["-x/(1-1)"],"equilibrium":[0]}"#,
    );
    let out = perch(&["roa", &zero]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("division by zero"), "{stderr}");
}
