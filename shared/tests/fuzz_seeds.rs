//! The fuzz seeds (`shared/fuzz/seeds`) load in the artifact's current format, and their seal
//! verifies with the fuzz target's fixed key: a format change that forgot to regenerate them
//! fails here, not at the start of a fuzzing run.

use perch_shared::funnel::file;
use perch_shared::funnel::signature::{self, Signer, Trust};

/// The fixed key of `shared/fuzz/fuzz_targets/signed_artifact.rs`.
const SECRET: [u8; 32] = [0x6b; 32];

#[test]
fn the_signed_artifact_seeds_load_and_verify() {
    let trust = Trust::none()
        .with_key(&signature::public_key_of(&SECRET))
        .unwrap();
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/fuzz/seeds/signed_artifact");
    let json = std::fs::read(format!("{dir}/nominal.signed.json")).unwrap();
    let bin = std::fs::read(format!("{dir}/nominal.signed.bin")).unwrap();
    let from_json = file::parse(&json).expect("the JSON seed loads").funnel;
    let from_bin = file::parse(&bin).expect("the binary seed loads").funnel;
    assert_eq!(from_json, from_bin);
    let checked = trust.check(&bin).expect("the seal verifies");
    assert!(matches!(checked.signer, Signer::Trusted(_)));
    assert_eq!(
        checked.canonical,
        &file::encode_binary(&from_bin).unwrap()[..]
    );
    // The seed is the real nominal funnel with its proved basin.
    assert!(!from_bin.data().basin.is_empty());
}
