//! `perch truth` end to end: outputs written, bad input refused with status 2 and nothing
//! written.

use std::process::Command;

fn perch() -> Command {
    Command::new(env!("CARGO_BIN_EXE_perch"))
}

#[test]
fn truth_writes_all_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("truth");
    let status = perch().args(["truth", "--out"]).arg(&out).output().unwrap();
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    for f in ["truth.json", "labels.csv", "phase.png", "phase.svg"] {
        assert!(
            out.join(f).metadata().unwrap().len() > 100,
            "{f} missing or empty"
        );
    }
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("truth.json")).unwrap()).unwrap();
    let area = json["area_deg2_per_s"].as_f64().unwrap();
    assert!((area - 1153.0).abs() < 11.53, "{area}");
    assert_eq!(json["airframe_si"]["mass_kg"].as_f64(), Some(0.4));
    assert!(json["jacobian_eigenvalues"][0][0].as_f64().unwrap() < 0.0);
    // No temporaries are left behind.
    let names: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 4, "{names:?}");
}

#[test]
fn bad_airframe_input_exits_2_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("truth");
    for args in [
        vec!["--set", "wingspan_m=1"],
        vec!["--set", "mass_kg=-0.4"],
        vec!["--set", "mass_kg=nan"],
        vec!["--set", "leg_length_m"],
        vec!["--airframe", "/nonexistent/airframe.toml"],
    ] {
        let o = perch()
            .arg("truth")
            .args(&args)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert_eq!(
            o.status.code(),
            Some(2),
            "{args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(!String::from_utf8_lossy(&o.stderr).contains("panicked"));
        assert!(!out.exists(), "{args:?} wrote output");
    }
}
