//! `perch funnel` and `perch eval` end to end: outputs, identical evaluation of both
//! encodings, refusal of corrupted artifacts and bad input.

use std::path::Path;
use std::process::{Command, Output};

fn perch(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_perch"))
        .args(args)
        .output()
        .unwrap()
}

fn eval(funnel: &Path, points: &Path) -> Output {
    perch(&[
        "eval",
        funnel.to_str().unwrap(),
        "--points",
        points.to_str().unwrap(),
    ])
}

#[test]
fn funnel_writes_artifacts_that_evaluate_identically_and_refuse_corruption() {
    let dir = tempfile::tempdir().unwrap();
    let (out, summary) = crate::nominal_set(dir.path(), "funnel");
    assert!(summary.contains("unsound states   0"), "{summary}");
    for f in ["funnel.json", "funnel.bin", "funnel.png", "funnel.svg"] {
        assert!(out.join(f).metadata().unwrap().len() > 100, "{f}");
    }
    let points = dir.path().join("points.csv");
    let mut csv = String::from("q_a_deg,q_a_dot_deg_s\n");
    for i in 0..40 {
        csv.push_str(&format!(
            "{},{}\n",
            90.0 + 0.35 * i as f64,
            -90.0 + 3.0 * i as f64
        ));
    }
    std::fs::write(&points, &csv).unwrap();
    let from_json = eval(&out.join("funnel.json"), &points);
    let from_bin = eval(&out.join("funnel.bin"), &points);
    assert!(
        from_json.status.success(),
        "{}",
        String::from_utf8_lossy(&from_json.stderr)
    );
    assert_eq!(from_json.stdout, from_bin.stdout);
    // The encoding is told by the first bytes, not the name: a binary artifact named .json and
    // a JSON artifact named .bin evaluate exactly like the originals.
    let bin_as_json = dir.path().join("renamed-binary.json");
    let json_as_bin = dir.path().join("renamed-json.bin");
    std::fs::copy(out.join("funnel.bin"), &bin_as_json).unwrap();
    std::fs::copy(out.join("funnel.json"), &json_as_bin).unwrap();
    for renamed in [&bin_as_json, &json_as_bin] {
        let o = eval(renamed, &points);
        assert!(
            o.status.success(),
            "{}: {}",
            renamed.display(),
            String::from_utf8_lossy(&o.stderr)
        );
        assert_eq!(o.stdout, from_bin.stdout, "{}", renamed.display());
    }
    let text = String::from_utf8_lossy(&from_json.stdout);
    assert!(
        text.starts_with("q_a_deg,q_a_dot_deg_s,inside,part,v,b_nose,b_tail,b_adhesion\n"),
        "{text}"
    );
    assert_eq!(text.lines().count(), 41);
    assert!(
        text.contains(",true,") && text.contains(",false,"),
        "{text}"
    );

    // Corrupted binaries: a flipped byte, a truncation, a wrong version. All refused, exit 2.
    let bin = std::fs::read(out.join("funnel.bin")).unwrap();
    let mut flipped = bin.clone();
    flipped[bin.len() / 2] ^= 0x40;
    let mut version = bin.clone();
    version[4] = version[4].wrapping_add(1);
    for (name, bytes) in [
        ("flipped", flipped),
        ("truncated", bin[..bin.len() - 7].to_vec()),
        ("version", version),
    ] {
        let path = dir.path().join(format!("{name}.bin"));
        std::fs::write(&path, bytes).unwrap();
        let o = eval(&path, &points);
        assert_eq!(o.status.code(), Some(2), "{name}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("refused"), "{name}: {err}");
        assert!(err.contains(&format!("{name}.bin")), "{name}: {err}");
        assert!(!err.contains("panicked"));
    }
    // A JSON artifact with a coefficient made non-finite is refused too.
    let json = std::fs::read_to_string(out.join("funnel.json")).unwrap();
    // The proof may have cut the level below 1: replace whatever it is.
    let mut value: serde_json::Value = serde_json::from_str(&json).unwrap();
    value["level"] = (-1.0).into();
    let broken = serde_json::to_string_pretty(&value).unwrap();
    assert_ne!(broken, json);
    let path = dir.path().join("broken.json");
    std::fs::write(&path, broken).unwrap();
    let o = eval(&path, &points);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("broken.json") && err.contains("refused as a JSON"),
        "{err}"
    );
    // A file that is not there is named too, and is bad input as before.
    let o = eval(&dir.path().join("missing.bin"), &points);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("cannot read") && err.contains("missing.bin"),
        "{err}"
    );
    // Bad points files name the line.
    std::fs::write(&points, "q_a_deg,q_a_dot_deg_s\n95,abc\n").unwrap();
    let o = eval(&out.join("funnel.bin"), &points);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("line 2"));
}

#[test]
fn bad_funnel_arguments_exit_2_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("funnel");
    for args in [
        ["--v-degree", "3"],
        ["--taylor-order", "9"],
        ["--set", "mass_kg=0"],
    ] {
        let o = perch(&["funnel", args[0], args[1], "--out", out.to_str().unwrap()]);
        assert_eq!(
            o.status.code(),
            Some(2),
            "{args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(!out.exists());
    }
}
