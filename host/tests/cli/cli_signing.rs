//! Signed artifacts end to end: `perch keygen` (never overwrites, secret mode 0600), `perch
//! sign` (both files of a set, one seal; re-proves first; refuses an undigested JSON unless
//! adopted, and a set whose files differ), `perch funnel --sign`, what `perch eval` and `perch
//! verify` report, and the issue's content findings refuted by `perch verify` whatever their
//! envelope says.

use std::os::unix::fs::PermissionsExt as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use perch_shared::funnel::FunnelData;
use perch_shared::funnel::file::{self, Encoding};
use perch_shared::funnel::signature::{self, KeyId};
use perch_shared::poly::Poly2;
use serde_json::Value;

fn perch(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_perch"))
        .args(args)
        .output()
        .unwrap()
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

/// The real nominal funnel: `perch funnel`'s `funnel.json` (the binary's one nominal run,
/// `crate::nominal_set`).
fn nominal_json() -> Vec<u8> {
    let dir = tempfile::tempdir().unwrap();
    let (out, _) = crate::nominal_set(dir.path(), "nominal");
    std::fs::read(out.join("funnel.json")).unwrap()
}

/// A key made by `perch keygen` in `dir`; its secret file and key ID.
fn keygen(dir: &Path, name: &str) -> (PathBuf, KeyId) {
    let key = dir.join(name);
    let o = perch(&["keygen", "--out", s(&key)]);
    assert!(o.status.success(), "{}", text(&o));
    let public = file::read_public_key(&dir.join(format!("{name}.pub"))).unwrap();
    let id = KeyId::of(&public);
    assert!(text(&o).contains(&id.to_string()), "{}", text(&o));
    (key, id)
}

/// The funnel's JSON edited (its digest left as it was).
fn edited(json: &[u8], edit: impl Fn(&mut Value)) -> Vec<u8> {
    let mut v: Value = serde_json::from_slice(json).unwrap();
    edit(&mut v);
    serde_json::to_vec_pretty(&v).unwrap()
}

#[test]
fn keygen_writes_a_private_secret_and_never_overwrites() {
    let dir = tempfile::tempdir().unwrap();
    let (key, _) = keygen(dir.path(), "perch.key");
    let mode = std::fs::metadata(&key).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o600);
    let secret = std::fs::read(&key).unwrap();
    let public = std::fs::read(dir.path().join("perch.key.pub")).unwrap();
    // A second keygen onto either file: exit 2, both files untouched.
    let o = perch(&["keygen", "--out", s(&key)]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("never overwrites"), "{}", text(&o));
    std::fs::remove_file(&key).unwrap();
    let o = perch(&["keygen", "--out", s(&key)]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(!key.exists());
    assert_eq!(
        std::fs::read(dir.path().join("perch.key.pub")).unwrap(),
        public
    );
    assert_ne!(secret, public);
    // The public key is not a secret key, and the reverse.
    let pub_path = dir.path().join("perch.key.pub");
    assert!(file::read_secret_key(&pub_path).is_err());
    // Two keys are different keys.
    let (_, a) = keygen(dir.path(), "a.key");
    let (_, b) = keygen(dir.path(), "b.key");
    assert_ne!(a, b);
    // No temporaries are left.
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.starts_with('.')), "{names:?}");
}

#[test]
fn sign_seals_both_files_of_a_set_and_eval_and_verify_report_it() {
    let dir = tempfile::tempdir().unwrap();
    let (key, id) = keygen(dir.path(), "k");
    let set = dir.path().join("set");
    std::fs::create_dir(&set).unwrap();
    let json = set.join("funnel.json");
    let bin = set.join("funnel.bin");
    std::fs::write(&json, nominal_json()).unwrap();
    let funnel = file::load(&json).unwrap().funnel;
    file::save(&bin, &funnel, Encoding::Binary).unwrap();

    let o = perch(&["sign", s(&json), "--key", s(&key)]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).starts_with("proved"), "{}", text(&o));
    let lj = file::load(&json).unwrap();
    let lb = file::load(&bin).unwrap();
    assert_eq!(lj.funnel, funnel);
    assert_eq!(lb.funnel, funnel);
    assert_eq!(lj.seal, lb.seal);
    assert_eq!(lj.seal.unwrap().key_id(), id);
    // The firmware's bytes are the same from either file.
    assert_eq!(lj.sealed_binary().unwrap(), lb.bytes);

    let points = dir.path().join("points.csv");
    std::fs::write(&points, "q_a_deg,q_a_dot_deg_s\n97,0\n").unwrap();
    for f in [&json, &bin] {
        let o = perch(&["eval", s(f), "--points", s(&points)]);
        assert!(o.status.success(), "{}", text(&o));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(&format!("signed by key {id}")), "{err}");
        let o = perch(&["verify", s(f)]);
        assert!(o.status.success(), "{}", text(&o));
        assert!(
            text(&o).contains(&format!("envelope signed by key {id}")),
            "{}",
            text(&o)
        );
    }

    // Re-signing with another key (rotation) replaces the seal in both files.
    let (key2, id2) = keygen(dir.path(), "k2");
    let o = perch(&["sign", s(&set), "--key", s(&key2)]);
    assert!(o.status.success(), "{}", text(&o));
    for f in [&json, &bin] {
        assert_eq!(file::load(f).unwrap().seal.unwrap().key_id(), id2);
    }
}

#[test]
fn sign_refuses_what_it_cannot_vouch_for() {
    let dir = tempfile::tempdir().unwrap();
    let (key, _) = keygen(dir.path(), "k");
    let json = dir.path().join("funnel.json");

    // Written before artifacts carried a digest: refused, with the way out; adopted on request.
    let old = edited(&nominal_json(), |v| {
        v.as_object_mut().unwrap().remove("integrity");
    });
    std::fs::write(&json, &old).unwrap();
    let o = perch(&["sign", s(&json), "--key", s(&key)]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("--adopt-undigested"), "{}", text(&o));
    assert_eq!(std::fs::read(&json).unwrap(), old);
    let o = perch(&["sign", s(&json), "--key", s(&key), "--adopt-undigested"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(file::load(&json).unwrap().seal.is_some());

    // An edited file (digest mismatch) is never signed.
    let tampered = edited(&nominal_json(), |v| v["level"] = 100.0.into());
    std::fs::write(&json, &tampered).unwrap();
    let o = perch(&["sign", s(&json), "--key", s(&key)]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("integrity digest"), "{}", text(&o));
    assert_eq!(std::fs::read(&json).unwrap(), tampered);

    // A funnel that does not hold on the true dynamics is never signed, even with a good
    // digest (V's level ×6, re-encoded so its envelope is whole): exit 1, nothing written.
    let f = file::parse(&nominal_json()).unwrap().funnel;
    let mut data = f.data().clone();
    data.level *= 6.0;
    let wrong = perch_shared::funnel::Funnel::new(data).unwrap();
    file::save(&json, &wrong, Encoding::Json).unwrap();
    let before = std::fs::read(&json).unwrap();
    let o = perch(&["sign", s(&json), "--key", s(&key)]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(text(&o).contains("does not hold"), "{}", text(&o));
    assert_eq!(std::fs::read(&json).unwrap(), before);

    // The two files of a set hold different funnels: refused, nothing written.
    let bin = dir.path().join("funnel.bin");
    file::save(&json, &f, Encoding::Json).unwrap();
    file::save(&bin, &wrong, Encoding::Binary).unwrap();
    let o = perch(&["sign", s(&json), "--key", s(&key)]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("different funnels"), "{}", text(&o));
    assert!(file::load(&json).unwrap().seal.is_none());

    // A public key is not a secret key.
    let o = perch(&["sign", s(&json), "--key", s(&dir.path().join("k.pub"))]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
}

#[test]
fn funnel_sign_reads_its_key_before_any_work_and_signs_both_files() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("f");
    let o = perch(&[
        "funnel",
        "--out",
        s(&out),
        "--sign",
        s(&dir.path().join("missing.key")),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(!out.exists());
    let (key, id) = keygen(dir.path(), "k");
    // Without the basin: what is tested is the signing of the set, not its contents.
    let o = perch(&["funnel", "--no-basin", "--out", s(&out), "--sign", s(&key)]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains(&format!("signed by key {id}")),
        "{}",
        text(&o)
    );
    let lj = file::load(&out.join("funnel.json")).unwrap();
    let lb = file::load(&out.join("funnel.bin")).unwrap();
    assert_eq!(lj.seal, lb.seal);
    let trust = signature::Trust::none()
        .with_key(&file::read_public_key(&dir.path().join("k.pub")).unwrap())
        .unwrap();
    assert_eq!(
        trust.check(&lb.bytes).unwrap().signer,
        signature::Signer::Trusted(id)
    );
}

/// The issue's content findings: each refused by the loader (`perch eval`, exit 2, the digest
/// named) and refuted by `perch verify` (exit 1), whose last line names the broken envelope.
#[test]
fn the_issues_content_findings_are_refused_by_the_loader_and_refuted_by_verify() {
    let dir = tempfile::tempdir().unwrap();
    let points = dir.path().join("points.csv");
    std::fs::write(&points, "q_a_deg,q_a_dot_deg_s\n97,0\n").unwrap();
    // Each finding as an edit of the content; the JSON keeps the digest it was written with.
    fn mapped_v(d: &mut FunnelData, map: fn(f64) -> f64) {
        let c: Vec<f64> = d.v.coefficients().iter().copied().map(map).collect();
        d.v = Poly2::from_coefficients(d.v.degree(), &c).unwrap();
    }
    type ContentEdit = fn(&mut FunnelData);
    let findings: [(&str, ContentEdit); 5] = [
        ("level 100", |d| d.level = 100.0),
        ("scaling ×10", |d| d.scaling = d.scaling.map(|x| x * 10.0)),
        ("all-zero V", |d| mapped_v(d, |_| 0.0)),
        ("negated V", |d| mapped_v(d, |c| -c)),
        ("barrier removed", |d| {
            d.barriers.remove(1);
        }),
    ];
    let original = file::parse(&nominal_json()).unwrap().funnel;
    let with_content = |edit: ContentEdit| {
        let mut data = original.data().clone();
        edit(&mut data);
        edited(&nominal_json(), |v| {
            let integrity = v["integrity"].clone();
            *v = serde_json::to_value(&data).unwrap();
            v["integrity"] = integrity;
        })
    };
    let path = dir.path().join("edited.json");
    for (what, edit) in findings {
        std::fs::write(&path, with_content(edit)).unwrap();
        let o = perch(&["eval", s(&path), "--points", s(&points)]);
        assert_eq!(o.status.code(), Some(2), "{what}: {}", text(&o));
        assert!(
            text(&o).contains("integrity digest"),
            "{what}: {}",
            text(&o)
        );
        let o = perch(&["verify", s(&path)]);
        assert_eq!(o.status.code(), Some(1), "{what}: {}", text(&o));
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(out.starts_with("refuted"), "{what}: {out}");
        assert!(
            out.contains("envelope refused by its envelope"),
            "{what}: {out}"
        );
    }
    // A solver step marked infeasible is not content the theorem uses: the loader refuses the
    // edit, and verify proves the content and says the envelope is broken.
    std::fs::write(
        &path,
        edited(&nominal_json(), |v| {
            v["certificate"]["steps"][0]["status"] = "PrimalInfeasible".into();
        }),
    )
    .unwrap();
    let o = perch(&["eval", s(&path), "--points", s(&points)]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let o = perch(&["verify", s(&path)]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.starts_with("proved"), "{out}");
    assert!(out.contains("envelope refused by its envelope"), "{out}");
}
