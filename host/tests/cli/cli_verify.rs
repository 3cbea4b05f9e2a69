//! `perch verify` end to end: `perch funnel` writes proved funnels for both airframes, which
//! `perch verify` proves again; artifacts edited to break the theorem are refuted with a
//! counterexample (exit 1), and unreadable input is exit 2.

use std::path::Path;
use std::process::{Command, Output};

fn perch(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_perch"))
        .args(args)
        .output()
        .unwrap()
}

fn verify(path: &Path) -> Output {
    perch(&["verify", path.to_str().unwrap()])
}

fn write_json(path: &Path, v: &serde_json::Value) {
    std::fs::write(path, serde_json::to_vec(v).unwrap()).unwrap();
}

/// Exit 1, "refuted", a condition, a point and a box.
fn assert_refuted(o: &Output, what: &str) {
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(1), "{what}: {out}");
    assert!(out.starts_with("refuted: ("), "{what}: {out}");
    assert!(
        out.contains("fails at z = (") && out.contains("in the box z1 ∈"),
        "{what}: {out}"
    );
}

#[test]
fn funnels_are_proved_and_edited_ones_refuted() {
    let dir = tempfile::tempdir().unwrap();
    let light = dir.path().join("f200");
    let (nominal, summary) = crate::nominal_set(dir.path(), "nominal");
    assert!(
        summary.contains("proof            proved at level"),
        "{summary}"
    );
    // The 200 g funnel without its basin: the basin's re-proof is tested on the nominal one.
    let o = perch(&[
        "funnel",
        "--set",
        "mass_kg=0.2",
        "--no-basin",
        "--out",
        light.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for out in [&nominal, &light] {
        for f in ["funnel.json", "funnel.bin"] {
            let o = verify(&out.join(f));
            let text = String::from_utf8_lossy(&o.stdout);
            assert!(o.status.success(), "{f}: {text}");
            assert!(text.starts_with("proved"), "{text}");
        }
        let json: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("funnel.json")).unwrap()).unwrap();
        assert_eq!(json["proof"]["proved"], true);
        assert_eq!(json["header"]["format_version"], 5);
        let cells = json["basin"]["cells"].as_array().unwrap().len();
        assert_eq!(cells > 0, out == &nominal, "{cells} basin cells");
    }

    let good: serde_json::Value =
        serde_json::from_slice(&std::fs::read(nominal.join("funnel.json")).unwrap()).unwrap();
    let edited = dir.path().join("edited.json");

    // The level raised 1 %.
    let mut v = good.clone();
    v["level"] = (v["level"].as_f64().unwrap() * 1.01).into();
    write_json(&edited, &v);
    assert_refuted(&verify(&edited), "level +1 %");

    // A barrier removed (the tail's, then the adhesion's).
    for i in [1, 2] {
        let mut v = good.clone();
        v["barriers"].as_array_mut().unwrap().remove(i);
        write_json(&edited, &v);
        assert_refuted(&verify(&edited), "barrier removed");
    }

    // A level set reaching past the straight leg (104.5° nominal): V's level ×6.
    let mut v = good.clone();
    v["level"] = (v["level"].as_f64().unwrap() * 6.0).into();
    write_json(&edited, &v);
    assert_refuted(&verify(&edited), "past the straight leg");

    // A hand-edited coefficient of V.
    let mut v = good.clone();
    let c = v["v"]["coefficients"][4].as_f64().unwrap();
    v["v"]["coefficients"][4] = (c * 1.2).into();
    write_json(&edited, &v);
    assert_refuted(&verify(&edited), "coefficient edited");

    // Bad input: exit 2.
    assert_eq!(
        verify(&dir.path().join("missing.json")).status.code(),
        Some(2)
    );
    std::fs::write(&edited, b"{ not json").unwrap();
    assert_eq!(verify(&edited).status.code(), Some(2));
}
