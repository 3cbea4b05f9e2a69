//! The artifact envelope on the real nominal funnel (`tests/data/`): JSON and binary carry
//! one seal over one canonical encoding and verify identically; the JSON digest refuses an
//! accidental edit; a signature refuses a deliberate one whose digest (or CRC) was
//! recomputed; and the issue's findings (a raised level, a scaled, zeroed or negated V, a
//! removed barrier, a step marked infeasible) are each refused by the loader.

use std::path::PathBuf;

use perch_shared::funnel::file::{self, Encoding, Envelope};
use perch_shared::funnel::signature::{self, Seal, Signer, Trust};
use perch_shared::funnel::{Funnel, FunnelData, FunnelError, MAX_ENCODED_LEN};
use serde_json::Value;

/// An edit of a JSON artifact.
type Edit = Box<dyn Fn(&mut Value)>;

const SECRET: [u8; 32] = [0x5a; 32];
const OTHER_SECRET: [u8; 32] = [0xa5; 32];

fn nominal() -> Funnel {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/nominal.funnel.json");
    file::load(&p).unwrap().funnel
}

fn sealed(f: &Funnel, secret: &[u8; 32]) -> Seal {
    file::seal_with(f, secret).unwrap()
}

fn trust(secret: &[u8; 32]) -> Trust {
    Trust::none()
        .with_key(&signature::public_key_of(secret))
        .unwrap()
}

fn envelope_of(bytes: &[u8]) -> Envelope {
    file::examine(bytes).unwrap().envelope
}

/// The JSON artifact as a value, edited by `edit`, written back (no digest recomputed).
fn edited_json(json: &[u8], edit: impl Fn(&mut Value)) -> Vec<u8> {
    let mut v: Value = serde_json::from_slice(json).unwrap();
    edit(&mut v);
    serde_json::to_vec_pretty(&v).unwrap()
}

/// As an attacker would: recompute the digest over the edited content (the CRC analogue).
fn redigest(json: &[u8]) -> Vec<u8> {
    let mut v: Value = serde_json::from_slice(json).unwrap();
    let integrity = v.as_object_mut().unwrap().remove("integrity").unwrap();
    let data: FunnelData = serde_json::from_value(v.clone()).unwrap();
    let mut buf = vec![0u8; MAX_ENCODED_LEN];
    let n = data.encode_canonical(&mut buf).unwrap();
    let mut integrity = integrity;
    integrity["sha256"] = hex::encode(signature::digest(&buf[..n])).into();
    v["integrity"] = integrity;
    serde_json::to_vec_pretty(&v).unwrap()
}

#[test]
fn json_and_binary_carry_one_seal_and_verify_identically() {
    let f = nominal();
    let seal = sealed(&f, &SECRET);
    let json = file::encode_sealed(&f, Encoding::Json, Some(&seal)).unwrap();
    let bin = file::encode_sealed(&f, Encoding::Binary, Some(&seal)).unwrap();
    let pj = file::parse(&json).unwrap();
    let pb = file::parse(&bin).unwrap();
    assert_eq!(pj.funnel, f);
    assert_eq!(pb.funnel, f);
    assert_eq!(pj.seal, Some(seal));
    assert_eq!(pb.seal, Some(seal));
    // The firmware's bytes from either file are the same, and the trust check accepts both.
    let from_json = file::sealed_binary(&pj.funnel, pj.seal.as_ref()).unwrap();
    assert_eq!(from_json, bin);
    let t = trust(&SECRET);
    assert_eq!(
        t.check(&from_json).unwrap().signer,
        Signer::Trusted(seal.key_id())
    );
    // The wrong key refuses both alike.
    let wrong = trust(&OTHER_SECRET);
    assert_eq!(
        wrong.check(&bin).unwrap_err(),
        FunnelError::UntrustedKey {
            key_id: seal.key_id().0
        }
    );
}

#[test]
fn an_unsigned_artifact_is_refused_where_a_key_is_required() {
    let f = nominal();
    let bin = file::encode(&f, Encoding::Binary).unwrap();
    assert!(file::parse(&bin).unwrap().seal.is_none());
    assert_eq!(
        trust(&SECRET).check(&bin).unwrap_err(),
        FunnelError::Unsigned
    );
}

#[test]
fn the_json_digest_refuses_the_issues_level_edit() {
    // The issue's reproduction: `"level": 1.0` raised to `100.0` in funnel.json, as text.
    let f = nominal();
    let json = String::from_utf8(file::encode_json(&f).unwrap()).unwrap();
    let level = format!("\"level\": {:?},", f.data().level);
    assert!(json.contains(&level), "{level}");
    let edited = json.replacen(&level, "\"level\": 100.0,", 1);
    assert_eq!(
        envelope_of(edited.as_bytes()),
        Envelope::Broken(FunnelError::DigestMismatch)
    );
    assert!(file::parse(edited.as_bytes()).is_err());
}

/// The issue's findings as edits of the JSON artifact's content.
fn findings() -> Vec<(&'static str, Edit)> {
    fn coefficients(v: &mut Value, map: fn(f64) -> f64) {
        for c in v["v"]["coefficients"].as_array_mut().unwrap() {
            *c = map(c.as_f64().unwrap()).into();
        }
    }
    vec![
        (
            "level ×100",
            Box::new(|v: &mut Value| v["level"] = 100.0.into()),
        ),
        (
            "scaling ×10",
            Box::new(|v: &mut Value| {
                for d in v["scaling"].as_array_mut().unwrap() {
                    *d = (d.as_f64().unwrap() * 10.0).into();
                }
            }),
        ),
        (
            "all-zero V",
            Box::new(|v: &mut Value| coefficients(v, |_| 0.0)),
        ),
        (
            "negated V",
            Box::new(|v: &mut Value| coefficients(v, |c| -c)),
        ),
        (
            "barrier removed",
            Box::new(|v: &mut Value| {
                v["barriers"].as_array_mut().unwrap().remove(1);
            }),
        ),
        (
            "step infeasible",
            Box::new(|v: &mut Value| {
                v["certificate"]["steps"][0]["status"] = "PrimalInfeasible".into();
            }),
        ),
    ]
}

#[test]
fn every_finding_is_refused_by_the_digest_and_a_recomputed_digest_by_the_seal() {
    let f = nominal();
    let unsigned = file::encode_json(&f).unwrap();
    let seal = sealed(&f, &SECRET);
    let signed = file::encode_sealed(&f, Encoding::Json, Some(&seal)).unwrap();
    for (what, edit) in findings() {
        // An accidental (or careless) edit: the digest refuses it, signed or not.
        for json in [&unsigned, &signed] {
            let e = edited_json(json, &edit);
            assert_eq!(
                envelope_of(&e),
                Envelope::Broken(FunnelError::DigestMismatch),
                "{what}"
            );
            assert!(file::parse(&e).is_err(), "{what}");
        }
        // A deliberate edit with the digest recomputed: only the seal refuses it.
        let forged = redigest(&edited_json(&signed, &edit));
        assert_eq!(
            envelope_of(&forged),
            Envelope::Broken(FunnelError::BadSignature {
                key_id: seal.key_id().0
            }),
            "{what}"
        );
        assert!(file::parse(&forged).is_err(), "{what}");
        // Without a seal, the re-digested edit loads (content checks aside): a reader that
        // requires a key refuses it as unsigned.
        let forged_unsigned = redigest(&edited_json(&unsigned, &edit));
        if let Ok(p) = file::parse(&forged_unsigned) {
            assert!(p.seal.is_none());
            let bin = file::sealed_binary(&p.funnel, None).unwrap();
            assert_eq!(
                trust(&SECRET).check(&bin).unwrap_err(),
                FunnelError::Unsigned,
                "{what}"
            );
        }
    }
}

#[test]
fn a_binary_edit_with_its_crc_recomputed_is_refused_by_the_seal() {
    let f = nominal();
    let seal = sealed(&f, &SECRET);
    let mut bin = file::encode_sealed(&f, Encoding::Binary, Some(&seal)).unwrap();
    let n = bin.len() - signature::TRAILER_LEN;
    // Raise the level: the f64 in the body, found by value, then the CRC recomputed.
    let needle = f.data().level.to_le_bytes();
    let at = bin[..n].windows(8).position(|w| w == needle).unwrap();
    bin[at..at + 8].copy_from_slice(&100.0f64.to_le_bytes());
    let crc = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);
    let mut d = crc.digest();
    d.update(&bin[0..12]);
    d.update(&bin[16..n]);
    let c = d.finalize();
    bin[12..16].copy_from_slice(&c.to_le_bytes());
    // The content decodes (the CRC matches), but the seal does not verify.
    let decoded = Funnel::decode(&bin[..n]).unwrap();
    assert_eq!(decoded.data().level, 100.0);
    let bad = FunnelError::BadSignature {
        key_id: seal.key_id().0,
    };
    assert_eq!(trust(&SECRET).check(&bin).unwrap_err(), bad);
    assert_eq!(envelope_of(&bin), Envelope::Broken(bad));
    assert!(file::parse(&bin).is_err());
}

#[test]
fn a_json_without_a_digest_is_refused_with_the_way_to_fix_it() {
    let f = nominal();
    let old = edited_json(&file::encode_json(&f).unwrap(), |v| {
        v.as_object_mut().unwrap().remove("integrity");
    });
    assert_eq!(
        envelope_of(&old),
        Envelope::Broken(FunnelError::MissingDigest)
    );
    let (encoding, msg) = file::parse(&old).unwrap_err();
    assert_eq!(encoding, Encoding::Json);
    assert!(
        msg.contains("perch sign") && msg.contains("perch funnel"),
        "{msg}"
    );
    // `perch sign` adopts it deliberately: the content is the same.
    assert_eq!(file::parse_undigested_json(&old).unwrap(), f);
}

#[test]
fn malformed_integrity_fields_are_named() {
    let f = nominal();
    let seal = sealed(&f, &SECRET);
    let signed = file::encode_sealed(&f, Encoding::Json, Some(&seal)).unwrap();
    let cases: [(&str, &str, Value); 4] = [
        ("sha256", "sha256", "00".into()),
        ("signature.key_id", "key_id", "0011223344556677".into()),
        ("signature.algorithm", "algorithm", "rsa".into()),
        ("signature.value", "value", "zz".into()),
    ];
    for (field, key, value) in cases {
        let e = edited_json(&signed, |v| {
            if key == "sha256" {
                v["integrity"][key] = value.clone();
            } else {
                v["integrity"]["signature"][key] = value.clone();
            }
        });
        assert_eq!(
            envelope_of(&e),
            Envelope::Broken(FunnelError::BadIntegrityField { field }),
            "{field}"
        );
    }
}

/// The fuzz seeds (`shared/fuzz/seeds/signed_artifact`, the nominal funnel sealed by the fuzz
/// target's fixed key) still load: both encodings parse to one funnel under one seal by that
/// key, and the binary passes the firmware's check with only that key trusted. The fuzz
/// target's set-up expects exactly this; an artifact format change that orphans the seeds
/// fails here, in the default suite, not only under the nightly fuzzer.
#[test]
fn the_fuzz_seeds_still_load() {
    const FUZZ_SECRET: [u8; 32] = [0x6b; 32];
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fuzz/seeds/signed_artifact");
    let read = |name: &str| std::fs::read(dir.join(name)).unwrap();
    let (bin, json) = (read("nominal.signed.bin"), read("nominal.signed.json"));
    let from_bin = file::parse(&bin).unwrap();
    let from_json = file::parse(&json).unwrap();
    assert_eq!(from_bin.funnel, from_json.funnel);
    let key = signature::public_key_of(&FUZZ_SECRET);
    for (name, bytes) in [("bin", &bin), ("json", &json)] {
        match envelope_of(bytes) {
            Envelope::Signed(seal) => assert_eq!(seal.public_key, key, "{name}"),
            other => panic!("the {name} seed is not signed: {other:?}"),
        }
    }
    assert_eq!(from_bin.seal, from_json.seal);
    let accepted = trust(&FUZZ_SECRET).check(&bin).unwrap();
    assert!(matches!(accepted.signer, Signer::Trusted(_)));
    assert_eq!(
        accepted.canonical,
        &file::encode_binary(&from_bin.funnel).unwrap()[..]
    );
    // The seed is the real nominal funnel with its proved basin (format 5).
    assert!(!from_bin.funnel.data().basin.is_empty());
}
