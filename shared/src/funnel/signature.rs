//! Signed funnel artifacts: the seal (an Ed25519 signature and the key that made it), the
//! envelope that carries it after the binary artifact, key IDs, and the trust policy the
//! firmware judges a seal by ([`Trust`]).
//!
//! What is signed is the **canonical binary artifact**: the 16-byte header and the postcard
//! body of [`super::FunnelData`], exactly the bytes of an unsigned `funnel.bin`. The message
//! given to Ed25519 is [`DOMAIN`] followed by the SHA-256 digest of those bytes ([`digest`]),
//! so a key used for perch funnels signs nothing else by accident. The JSON artifact carries
//! the same digest and the same seal (`shared::funnel::file`): JSON and binary verify
//! identically because both verify the same canonical bytes.
//!
//! Binary envelope: the canonical artifact, then, when signed, a trailer of
//! [`TRAILER_LEN`] bytes:
//!
//! | bytes   | field                                            |
//! |---------|--------------------------------------------------|
//! | 0..4    | magic `b"PSIG"`                                  |
//! | 4..6    | seal version (u16 LE, [`SEAL_VERSION`])          |
//! | 6..8    | reserved (u16, must be 0)                        |
//! | 8..40   | Ed25519 public key of the signer                 |
//! | 40..104 | Ed25519 signature over `DOMAIN ‖ SHA-256(canonical)` |
//!
//! The public key is in the seal so that anyone can check a seal is whole; whether the key is
//! *trusted* is the reader's decision ([`Trust::check`]), never the artifact's. Verification
//! uses `verify_strict` (no malleable signatures, no weak keys). This module never allocates,
//! never panics, and never calls a seal good that it did not verify.

use core::fmt;

use ed25519_dalek::{Signature, Signer as _, SigningKey, VerifyingKey};
use sha2::{Digest as _, Sha256};

use super::{FunnelError, HEADER_LEN, MAGIC};

/// Magic of the seal trailer.
pub const SEAL_MAGIC: [u8; 4] = *b"PSIG";

/// Seal format version this build writes and reads.
pub const SEAL_VERSION: u16 = 1;

/// Length of an Ed25519 public key.
pub const PUBLIC_KEY_LEN: usize = 32;

/// Length of an Ed25519 secret key (its seed).
pub const SECRET_KEY_LEN: usize = 32;

/// Length of an Ed25519 signature.
pub const SIGNATURE_LEN: usize = 64;

/// Length of the seal trailer after a signed binary artifact.
pub const TRAILER_LEN: usize = 8 + PUBLIC_KEY_LEN + SIGNATURE_LEN;

/// Length of a key ID.
pub const KEY_ID_LEN: usize = 8;

/// Most trusted keys a [`Trust`] holds (an old and a new key while rotating, and spares).
pub const MAX_TRUSTED_KEYS: usize = 4;

/// Domain separation: prefixed to the digest in every signed message.
pub const DOMAIN: &[u8; 25] = b"perch funnel artifact v1\n";

/// Prefix of a public key file's one line (then the key in hex).
pub const PUBLIC_KEY_FILE_PREFIX: &str = "perch-ed25519-public-key ";

/// Prefix of a secret key file's one line (then the seed in hex).
pub const SECRET_KEY_FILE_PREFIX: &str = "perch-ed25519-secret-key ";

/// A key's short name: the first 8 bytes of SHA-256 of the public key, shown in hex.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct KeyId(pub [u8; KEY_ID_LEN]);

impl KeyId {
    /// The ID of a public key.
    pub fn of(public_key: &[u8; PUBLIC_KEY_LEN]) -> Self {
        let d = Sha256::digest(public_key);
        let mut id = [0u8; KEY_ID_LEN];
        for (o, b) in id.iter_mut().zip(d.iter()) {
            *o = *b;
        }
        Self(id)
    }
}

impl fmt::Display for KeyId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.0.iter().try_for_each(|b| write!(f, "{b:02x}"))
    }
}

/// SHA-256 of the canonical binary artifact: the JSON artifact's integrity digest, and what a
/// seal signs (after [`DOMAIN`]).
pub fn digest(canonical: &[u8]) -> [u8; 32] {
    Sha256::digest(canonical).into()
}

/// The message a seal signs: [`DOMAIN`] ‖ [`digest`].
fn message(canonical: &[u8]) -> [u8; 57] {
    let mut m = [0u8; 57];
    let (head, tail) = m.split_at_mut(DOMAIN.len());
    head.copy_from_slice(DOMAIN);
    tail.copy_from_slice(&digest(canonical));
    m
}

/// A signature over a canonical artifact and the public key that made it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Seal {
    /// The signer's Ed25519 public key.
    pub public_key: [u8; PUBLIC_KEY_LEN],
    /// The Ed25519 signature over `DOMAIN ‖ SHA-256(canonical)`.
    pub signature: [u8; SIGNATURE_LEN],
}

impl Seal {
    /// Signs the canonical artifact bytes with the secret key (its 32-byte seed).
    pub fn sign(secret_key: &[u8; SECRET_KEY_LEN], canonical: &[u8]) -> Self {
        let key = SigningKey::from_bytes(secret_key);
        Self {
            public_key: key.verifying_key().to_bytes(),
            signature: key.sign(&message(canonical)).to_bytes(),
        }
    }

    /// The signer's key ID.
    pub fn key_id(&self) -> KeyId {
        KeyId::of(&self.public_key)
    }

    /// Whether this seal is a valid signature of `canonical` by its own public key (says
    /// nothing about whether that key is trusted). A malformed or weak key is not valid.
    pub fn is_valid_for(&self, canonical: &[u8]) -> bool {
        match VerifyingKey::from_bytes(&self.public_key) {
            Ok(key) => verify(&key, &self.signature, canonical),
            Err(_) => false,
        }
    }

    /// Checks the seal is whole: a valid signature of `canonical` by its own key, else
    /// [`FunnelError::BadSignature`].
    pub fn check(&self, canonical: &[u8]) -> Result<(), FunnelError> {
        if self.is_valid_for(canonical) {
            Ok(())
        } else {
            Err(FunnelError::BadSignature {
                key_id: self.key_id().0,
            })
        }
    }

    /// The trailer that follows a signed binary artifact.
    pub fn to_trailer(&self) -> [u8; TRAILER_LEN] {
        let mut t = [0u8; TRAILER_LEN];
        let (head, rest) = t.split_at_mut(8);
        let (key, sig) = rest.split_at_mut(PUBLIC_KEY_LEN);
        let mut h = [0u8; 8];
        h[..4].copy_from_slice(&SEAL_MAGIC);
        h[4..6].copy_from_slice(&SEAL_VERSION.to_le_bytes());
        head.copy_from_slice(&h);
        key.copy_from_slice(&self.public_key);
        sig.copy_from_slice(&self.signature);
        t
    }

    /// Reads a trailer of exactly [`TRAILER_LEN`] bytes.
    fn from_trailer(t: &[u8]) -> Result<Self, FunnelError> {
        let Some((head, rest)) = t.split_first_chunk::<8>() else {
            return Err(FunnelError::SealTruncated { found: t.len() });
        };
        let Some((key, sig)) = rest.split_first_chunk::<PUBLIC_KEY_LEN>() else {
            return Err(FunnelError::SealTruncated { found: t.len() });
        };
        let Ok(signature) = <[u8; SIGNATURE_LEN]>::try_from(sig) else {
            return Err(FunnelError::SealTruncated { found: t.len() });
        };
        let [_, _, _, _, v0, v1, r0, r1] = *head;
        let version = u16::from_le_bytes([v0, v1]);
        if version != SEAL_VERSION {
            return Err(FunnelError::UnsupportedSealVersion { found: version });
        }
        if [r0, r1] != [0, 0] {
            return Err(FunnelError::ReservedNotZero);
        }
        Ok(Self {
            public_key: *key,
            signature,
        })
    }
}

fn verify(key: &VerifyingKey, signature: &[u8; SIGNATURE_LEN], canonical: &[u8]) -> bool {
    key.verify_strict(&message(canonical), &Signature::from_bytes(signature))
        .is_ok()
}

/// A binary artifact split into its canonical bytes and its seal, if it has one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Envelope<'a> {
    /// The canonical artifact (header and body), not yet decoded or CRC-checked.
    pub canonical: &'a [u8],
    /// The seal after it.
    pub seal: Option<Seal>,
}

/// Splits a binary artifact at the end its header announces. Bytes that are not an
/// artifact's header are left whole as `canonical` for the decoder to refuse by name. After
/// the announced end: nothing (unsigned), exactly one trailer (signed), a trailer cut short
/// ([`FunnelError::SealTruncated`]) or anything else ([`FunnelError::TrailingBytes`]).
pub fn open(bytes: &[u8]) -> Result<Envelope<'_>, FunnelError> {
    let unsealed = Envelope {
        canonical: bytes,
        seal: None,
    };
    if !bytes.starts_with(&MAGIC) {
        return Ok(unsealed);
    }
    let body_len = match bytes.get(8..12) {
        Some(&[a, b, c, d]) => u32::from_le_bytes([a, b, c, d]) as usize,
        _ => return Ok(unsealed),
    };
    let end = HEADER_LEN.saturating_add(body_len);
    let Some((canonical, rest)) = bytes.split_at_checked(end) else {
        return Ok(unsealed);
    };
    if rest.is_empty() {
        return Ok(unsealed);
    }
    let looks_like_seal = rest.starts_with(&SEAL_MAGIC) || SEAL_MAGIC.starts_with(rest);
    if !looks_like_seal {
        return Err(FunnelError::TrailingBytes { extra: rest.len() });
    }
    if rest.len() < TRAILER_LEN {
        return Err(FunnelError::SealTruncated { found: rest.len() });
    }
    if rest.len() > TRAILER_LEN {
        return Err(FunnelError::TrailingBytes {
            extra: rest.len() - TRAILER_LEN,
        });
    }
    Ok(Envelope {
        canonical,
        seal: Some(Seal::from_trailer(rest)?),
    })
}

/// Who vouches for an artifact that a [`Trust`] accepted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Signer {
    /// No seal; accepted only because unsigned artifacts are allowed (development).
    Unsigned,
    /// Sealed and verified with this trusted key.
    Trusted(KeyId),
    /// Sealed by a key that is not trusted here; its seal is whole, and accepted only
    /// because unsigned artifacts are allowed (development).
    Untrusted(KeyId),
}

impl fmt::Display for Signer {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Unsigned => f.write_str("unsigned (allowed: allow_unsigned)"),
            Self::Trusted(id) => write!(f, "signed by trusted key {id}"),
            Self::Untrusted(id) => {
                write!(
                    f,
                    "signed by key {id}, not trusted here (allowed: allow_unsigned)"
                )
            }
        }
    }
}

/// An artifact a [`Trust`] accepted: its canonical bytes (to decode) and who vouches for it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Accepted<'a> {
    /// The canonical artifact, without the seal.
    pub canonical: &'a [u8],
    /// Who vouches for it.
    pub signer: Signer,
}

/// Which artifacts a reader accepts: sealed by one of its trusted keys, or, only when
/// `allow_unsigned` is set (development), any artifact whose seal, if it has one, is whole.
/// The default trusts no key and allows nothing unsigned: it refuses every artifact.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Trust {
    /// Trusted public keys, checked to be valid and non-weak when added; kept compressed
    /// (32 bytes each, not the 192 of a decompressed key: the supervisor's RAM budget).
    keys: [Option<[u8; PUBLIC_KEY_LEN]>; MAX_TRUSTED_KEYS],
    allow_unsigned: bool,
}

impl Trust {
    /// Trusts no key, allows nothing unsigned (the default): refuses every artifact.
    pub const fn none() -> Self {
        Self {
            keys: [None; MAX_TRUSTED_KEYS],
            allow_unsigned: false,
        }
    }

    /// Development: accepts unsigned artifacts (and whole seals of keys it does not trust).
    pub const fn allowing_unsigned(mut self) -> Self {
        self.allow_unsigned = true;
        self
    }

    /// Adds a trusted public key. Refuses a key that is not a valid, non-weak Ed25519 point
    /// ([`FunnelError::BadPublicKey`]) and more than [`MAX_TRUSTED_KEYS`]
    /// ([`FunnelError::TooManyTrustedKeys`]).
    pub fn with_key(mut self, public_key: &[u8; PUBLIC_KEY_LEN]) -> Result<Self, FunnelError> {
        let key = VerifyingKey::from_bytes(public_key).map_err(|_| FunnelError::BadPublicKey)?;
        if key.is_weak() {
            return Err(FunnelError::BadPublicKey);
        }
        let slot = self
            .keys
            .iter_mut()
            .find(|k| k.is_none_or(|k| &k == public_key))
            .ok_or(FunnelError::TooManyTrustedKeys)?;
        *slot = Some(*public_key);
        Ok(self)
    }

    /// Whether unsigned artifacts are accepted (development).
    pub fn allows_unsigned(&self) -> bool {
        self.allow_unsigned
    }

    /// The IDs of the trusted keys.
    pub fn key_ids(&self) -> impl Iterator<Item = KeyId> + '_ {
        self.keys.iter().flatten().map(KeyId::of)
    }

    /// Judges a binary artifact (canonical bytes and trailer) before it is decoded: a seal
    /// that is there is always verified; a seal of a trusted key must verify with it; a
    /// missing or untrusted seal is refused unless unsigned artifacts are allowed. Every
    /// refusal is named: [`FunnelError::Unsigned`], [`FunnelError::UntrustedKey`],
    /// [`FunnelError::BadSignature`], or the envelope's own errors ([`open`]).
    pub fn check<'a>(&self, bytes: &'a [u8]) -> Result<Accepted<'a>, FunnelError> {
        let envelope = open(bytes)?;
        let canonical = envelope.canonical;
        let Some(seal) = envelope.seal else {
            return if self.allow_unsigned {
                Ok(Accepted {
                    canonical,
                    signer: Signer::Unsigned,
                })
            } else {
                Err(FunnelError::Unsigned)
            };
        };
        let key_id = seal.key_id();
        let trusted = self.keys.iter().flatten().any(|k| k == &seal.public_key);
        let signer = match trusted {
            // The key was checked when it was added; the seal carries the same bytes.
            true if seal.is_valid_for(canonical) => Signer::Trusted(key_id),
            true => return Err(FunnelError::BadSignature { key_id: key_id.0 }),
            false if !self.allow_unsigned => {
                return Err(FunnelError::UntrustedKey { key_id: key_id.0 });
            }
            false => {
                seal.check(canonical)?;
                Signer::Untrusted(key_id)
            }
        };
        Ok(Accepted { canonical, signer })
    }
}

/// Reads 32 bytes from the one line `PREFIX<64 hex digits>` (surrounding white space
/// ignored); `None` for anything else.
pub fn parse_key_line(text: &str, prefix: &str) -> Option<[u8; 32]> {
    let hex_digits = text.trim().strip_prefix(prefix)?;
    let mut key = [0u8; 32];
    hex::decode_to_slice(hex_digits, &mut key).ok()?;
    Some(key)
}

/// Writes `PREFIX<64 hex digits>` for a key file.
pub struct KeyLine<'a> {
    /// The file kind's prefix ([`PUBLIC_KEY_FILE_PREFIX`] or [`SECRET_KEY_FILE_PREFIX`]).
    pub prefix: &'a str,
    /// The key.
    pub key: &'a [u8; 32],
}

impl fmt::Display for KeyLine<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.prefix)?;
        self.key.iter().try_for_each(|b| write!(f, "{b:02x}"))
    }
}

impl fmt::Debug for KeyLine<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // Never prints a secret key by accident.
        write!(f, "KeyLine({})", self.prefix.trim())
    }
}

/// The public key of a secret key (its 32-byte seed).
pub fn public_key_of(secret_key: &[u8; SECRET_KEY_LEN]) -> [u8; PUBLIC_KEY_LEN] {
    SigningKey::from_bytes(secret_key)
        .verifying_key()
        .to_bytes()
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use crate::funnel::{MAX_ENCODED_LEN, example};
    use proptest::prelude::*;
    use std::string::ToString;

    const SECRET_A: [u8; 32] = [7; 32];
    const SECRET_B: [u8; 32] = [9; 32];

    fn canonical() -> std::vec::Vec<u8> {
        let f = example::ellipse_with_nose_barrier().unwrap();
        let mut buf = [0u8; MAX_ENCODED_LEN];
        let n = f.encode(&mut buf).unwrap();
        buf[..n].to_vec()
    }

    fn sealed(secret: &[u8; 32]) -> std::vec::Vec<u8> {
        let c = canonical();
        let mut out = c.clone();
        out.extend_from_slice(&Seal::sign(secret, &c).to_trailer());
        out
    }

    fn trusting(secret: &[u8; 32]) -> Trust {
        Trust::none().with_key(&public_key_of(secret)).unwrap()
    }

    #[test]
    fn a_seal_of_a_trusted_key_is_accepted_and_names_it() {
        let bytes = sealed(&SECRET_A);
        let a = trusting(&SECRET_A).check(&bytes).unwrap();
        assert_eq!(a.canonical, &canonical()[..]);
        assert_eq!(
            a.signer,
            Signer::Trusted(KeyId::of(&public_key_of(&SECRET_A)))
        );
    }

    #[test]
    fn the_default_trust_refuses_everything() {
        let t = Trust::default();
        assert_eq!(t.check(&canonical()).unwrap_err(), FunnelError::Unsigned);
        let id = KeyId::of(&public_key_of(&SECRET_A)).0;
        assert_eq!(
            t.check(&sealed(&SECRET_A)).unwrap_err(),
            FunnelError::UntrustedKey { key_id: id }
        );
    }

    #[test]
    fn a_wrong_key_is_refused_even_with_a_whole_seal() {
        let id = KeyId::of(&public_key_of(&SECRET_B)).0;
        assert_eq!(
            trusting(&SECRET_A).check(&sealed(&SECRET_B)).unwrap_err(),
            FunnelError::UntrustedKey { key_id: id }
        );
    }

    #[test]
    fn a_seal_moved_onto_other_content_is_refused() {
        // Reseal the CRC after an edit, as the attacker did: the seal still refuses.
        let mut bytes = sealed(&SECRET_A);
        let n = bytes.len() - TRAILER_LEN;
        bytes[n - 1] ^= 1;
        let id = KeyId::of(&public_key_of(&SECRET_A)).0;
        assert_eq!(
            trusting(&SECRET_A).check(&bytes).unwrap_err(),
            FunnelError::BadSignature { key_id: id }
        );
        // Development mode still refuses a seal that is not whole.
        assert_eq!(
            Trust::none().allowing_unsigned().check(&bytes).unwrap_err(),
            FunnelError::BadSignature { key_id: id }
        );
    }

    #[test]
    fn allow_unsigned_accepts_unsigned_and_untrusted_whole_seals() {
        let t = Trust::none().allowing_unsigned();
        assert_eq!(t.check(&canonical()).unwrap().signer, Signer::Unsigned);
        let id = KeyId::of(&public_key_of(&SECRET_B));
        assert_eq!(
            t.check(&sealed(&SECRET_B)).unwrap().signer,
            Signer::Untrusted(id)
        );
    }

    #[test]
    fn every_truncated_trailer_is_refused() {
        let bytes = sealed(&SECRET_A);
        let n = bytes.len() - TRAILER_LEN;
        let t = trusting(&SECRET_A);
        for cut in 1..TRAILER_LEN {
            let e = t.check(&bytes[..n + cut]).unwrap_err();
            assert_eq!(e, FunnelError::SealTruncated { found: cut }, "cut {cut}");
        }
        // Cut to nothing: an unsigned artifact, refused as such.
        assert_eq!(t.check(&bytes[..n]).unwrap_err(), FunnelError::Unsigned);
        let mut long = bytes.clone();
        long.push(0);
        assert_eq!(
            t.check(&long).unwrap_err(),
            FunnelError::TrailingBytes { extra: 1 }
        );
    }

    #[test]
    fn trust_holds_at_most_its_capacity_and_refuses_bad_keys() {
        let mut t = Trust::none();
        for i in 0..MAX_TRUSTED_KEYS {
            t = t.with_key(&public_key_of(&[i as u8 + 1; 32])).unwrap();
        }
        // The same key again takes no slot.
        t = t.with_key(&public_key_of(&[1; 32])).unwrap();
        assert_eq!(t.key_ids().count(), MAX_TRUSTED_KEYS);
        assert_eq!(
            t.with_key(&public_key_of(&[99; 32])).unwrap_err(),
            FunnelError::TooManyTrustedKeys
        );
        // The identity point is a weak key.
        let mut identity = [0u8; 32];
        identity[0] = 1;
        assert_eq!(
            Trust::none().with_key(&identity).unwrap_err(),
            FunnelError::BadPublicKey
        );
    }

    #[test]
    fn key_lines_round_trip_and_refuse_the_other_kind() {
        let key = public_key_of(&SECRET_A);
        let line = std::format!(
            "{}\n",
            KeyLine {
                prefix: PUBLIC_KEY_FILE_PREFIX,
                key: &key
            }
        );
        assert_eq!(parse_key_line(&line, PUBLIC_KEY_FILE_PREFIX), Some(key));
        assert_eq!(parse_key_line(&line, SECRET_KEY_FILE_PREFIX), None);
        assert_eq!(parse_key_line(&line[..40], PUBLIC_KEY_FILE_PREFIX), None);
        assert_eq!(KeyId::of(&key).to_string().len(), 2 * KEY_ID_LEN);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        #[test]
        fn the_envelope_round_trips(secret in any::<[u8; 32]>()) {
            let c = canonical();
            let seal = Seal::sign(&secret, &c);
            let mut bytes = c.clone();
            bytes.extend_from_slice(&seal.to_trailer());
            let env = open(&bytes).unwrap();
            prop_assert_eq!(env.canonical, &c[..]);
            prop_assert_eq!(env.seal, Some(seal));
            prop_assert!(seal.is_valid_for(&c));
            let t = Trust::none().with_key(&public_key_of(&secret)).unwrap();
            prop_assert_eq!(t.check(&bytes).unwrap().signer, Signer::Trusted(seal.key_id()));
        }

        #[test]
        fn any_flipped_byte_is_refused(at in 0usize..4096, bit in 0u8..8) {
            let mut bytes = sealed(&SECRET_A);
            let at = at % bytes.len();
            bytes[at] ^= 1 << bit;
            // Refused by the trust check or, for a byte of the canonical part that the
            // signature covers, at the latest by the decoder's CRC.
            let t = trusting(&SECRET_A);
            let accepted = t
                .check(&bytes)
                .ok()
                .and_then(|a| crate::funnel::Funnel::decode(a.canonical).ok());
            prop_assert!(accepted.is_none(), "flip at {} bit {} accepted", at, bit);
        }
    }
}
