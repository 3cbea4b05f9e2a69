//! Fuzz the signed-artifact loaders: `file::parse` (both encodings: the binary envelope and
//! its seal, the JSON digest and seal over the re-encoded canonical bytes) and the firmware's
//! `Trust::check`, seeded with the real nominal funnel (`perch funnel`'s output) sealed by a
//! fixed key: its two files in `seeds/signed_artifact`, also built in for the patch modes.
//!
//! The first byte picks the mode: the rest as a whole artifact; the rest as the trailer after
//! the real canonical binary artifact; XOR patches (u16 position, byte) on the sealed binary;
//! the same on the sealed JSON text. Invariants: never panic; an artifact accepted by
//! `parse` re-encodes (sealed, in its own encoding) to bytes `parse` accepts as the same
//! funnel and seal, and its binary form passes the same trust; whatever a trust holding only
//! the fixed key accepts is exactly the canonical artifact that key signed (no forgery), and
//! a development trust accepts nothing whose seal does not verify.
#![no_main]

use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use perch_shared::funnel::file::{self, Encoding};
use perch_shared::funnel::signature::{self, Seal, Signer, Trust};
use perch_shared::funnel::Funnel;

const SECRET: [u8; 32] = [0x6b; 32];

struct Seeds {
    canonical: Vec<u8>,
    sealed_bin: Vec<u8>,
    sealed_json: Vec<u8>,
    strict: Trust,
    dev: Trust,
}

fn seeds() -> &'static Seeds {
    static S: OnceLock<Seeds> = OnceLock::new();
    S.get_or_init(|| {
        let json = include_bytes!("../seeds/signed_artifact/nominal.signed.json");
        let funnel = file::parse(json).expect("the real funnel loads").funnel;
        let canonical = file::encode_binary(&funnel).expect("encodes");
        let seal = Seal::sign(&SECRET, &canonical);
        let strict = Trust::none()
            .with_key(&signature::public_key_of(&SECRET))
            .expect("a valid key");
        Seeds {
            sealed_bin: file::sealed_binary(&funnel, Some(&seal)).expect("encodes"),
            sealed_json: file::sealed_json(&funnel, Some(&seal)).expect("encodes"),
            canonical,
            strict,
            dev: Trust::none().allowing_unsigned(),
        }
    })
}

fn check(bytes: &[u8]) {
    let s = seeds();
    // The firmware's check on raw bytes (a JSON artifact is never handed to it, but the
    // check must refuse it by name, not panic).
    if let Ok(a) = s.strict.check(bytes) {
        assert_eq!(a.canonical, &s.canonical[..], "a forged artifact was trusted");
        assert!(matches!(a.signer, Signer::Trusted(_)));
    }
    if let Ok(a) = s.dev.check(bytes) {
        if let Some(seal) = signature::open(bytes).ok().and_then(|e| e.seal) {
            assert!(seal.is_valid_for(a.canonical), "a broken seal was accepted");
        }
        let _ = Funnel::decode(a.canonical);
    }
    let Ok(p) = file::parse(bytes) else { return };
    let encoding = Encoding::sniff(bytes);
    let again = file::encode_sealed(&p.funnel, encoding, p.seal.as_ref()).expect("re-encodes");
    let q = file::parse(&again).expect("a re-encoded artifact loads");
    assert_eq!(q.funnel, p.funnel);
    assert_eq!(q.seal, p.seal);
    let bin = file::sealed_binary(&p.funnel, p.seal.as_ref()).expect("encodes");
    if let Some(seal) = p.seal {
        assert!(seal.is_valid_for(&bin[..bin.len() - signature::TRAILER_LEN]));
        if s.strict.check(&bin).is_ok() {
            assert_eq!(&bin[..bin.len() - signature::TRAILER_LEN], &s.canonical[..]);
        }
    }
}

fn patched(base: &[u8], patches: &[u8]) -> Vec<u8> {
    let mut out = base.to_vec();
    for p in patches.chunks_exact(3) {
        let at = usize::from(u16::from_le_bytes([p[0], p[1]])) % out.len();
        out[at] ^= p[2];
    }
    out
}

fuzz_target!(|data: &[u8]| {
    let Some((&mode, rest)) = data.split_first() else {
        return;
    };
    let s = seeds();
    match mode % 4 {
        0 => check(rest),
        1 => {
            let mut bytes = s.canonical.clone();
            bytes.extend_from_slice(rest);
            check(&bytes);
        }
        2 => check(&patched(&s.sealed_bin, rest)),
        _ => check(&patched(&s.sealed_json, rest)),
    }
});
