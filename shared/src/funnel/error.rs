//! The one error type of the funnel artifact: every reason a loader refuses an artifact.
//!
//! Flat and descriptive so the firmware can report the exact reason a funnel was refused
//! (its NO-GO reason) and the host can print it. Never carries heap data.

use core::fmt;

use super::signature::KeyId;
use crate::poly::PolyError;

/// Which polynomial of the artifact an error is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PolyRole {
    /// The Lyapunov function V.
    Lyapunov,
    /// Barrier number `i` (0-based, artifact order).
    Barrier(u8),
}

impl fmt::Display for PolyRole {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Lyapunov => f.write_str("V"),
            Self::Barrier(i) => write!(f, "barrier {i}"),
        }
    }
}

/// Why a funnel artifact was refused (or could not be written).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum FunnelError {
    /// Fewer bytes than the binary header or the body length it announces.
    #[error("funnel artifact truncated: needs {needed} bytes, has {found}")]
    Truncated {
        /// Bytes required.
        needed: usize,
        /// Bytes present.
        found: usize,
    },
    /// More bytes after the body than the header announces.
    #[error("funnel artifact has {extra} unexpected trailing bytes")]
    TrailingBytes {
        /// Number of unexpected bytes.
        extra: usize,
    },
    /// The binary magic is not `PFNL`.
    #[error("not a funnel artifact: magic {found:02x?}, expected \"PFNL\"")]
    BadMagic {
        /// The first four bytes found.
        found: [u8; 4],
    },
    /// The JSON/body magic string is not `perch-funnel`.
    #[error("not a funnel artifact: magic string is not \"perch-funnel\"")]
    BadMagicString,
    /// A format version this loader does not read.
    #[error(
        "funnel format version {found} is not supported (this build reads version {supported})"
    )]
    UnsupportedVersion {
        /// Version found in the artifact.
        found: u16,
        /// The one version this build reads.
        supported: u16,
    },
    /// The reserved header field is not zero.
    #[error("funnel artifact header: reserved field is not zero")]
    ReservedNotZero,
    /// The CRC-32 over header and body does not match.
    #[error("funnel artifact CRC mismatch: stored {stored:#010x}, computed {computed:#010x}")]
    BadCrc {
        /// CRC stored in the artifact.
        stored: u32,
        /// CRC computed over the bytes.
        computed: u32,
    },
    /// The postcard body could not be decoded (malformed, or a capacity exceeded).
    #[error("funnel artifact body does not decode: {0}")]
    BodyDecode(postcard::Error),
    /// The output buffer is too small for the encoded artifact.
    #[error("buffer too small for the funnel artifact: needs {needed} bytes, has {available}")]
    BufferTooSmall {
        /// Bytes needed (at least).
        needed: usize,
        /// Bytes available.
        available: usize,
    },
    /// The body could not be encoded (larger than the format allows).
    #[error("funnel artifact body does not encode: {0}")]
    BodyEncode(postcard::Error),
    /// The model identifier is empty.
    #[error("funnel model identifier is empty")]
    EmptyModelId,
    /// The model identifier is longer than its capacity (construction only).
    #[error("funnel model identifier longer than {capacity} bytes")]
    ModelIdTooLong {
        /// The capacity in bytes.
        capacity: usize,
    },
    /// An airframe parameter is NaN or infinite.
    #[error("airframe parameter {field} is not finite")]
    NonFiniteAirframe {
        /// The field name (as in `perch_shared::model::Airframe`).
        field: &'static str,
    },
    /// The basin section is invalid.
    #[error("basin: {0}")]
    InvalidBasin(crate::basin::BasinError),
    /// An airframe parameter is not physical, so the state map cannot be built.
    #[error("airframe parameter {field} is not physical")]
    InvalidAirframe {
        /// The parameter (as `perch_shared::model::Airframe::validate` names it).
        field: &'static str,
    },
    /// The stored airframe hash does not match the airframe parameters.
    #[error("airframe hash mismatch: stored {stored:#018x}, parameters hash to {computed:#018x}")]
    AirframeHashMismatch {
        /// Hash stored.
        stored: u64,
        /// Hash of the stored parameters.
        computed: u64,
    },
    /// A scaling entry D_i is not finite and strictly positive.
    #[error("scaling D[{axis}] is not finite and positive")]
    BadScaling {
        /// State axis (0 = q_A, 1 = q̇_A).
        axis: u8,
    },
    /// An equilibrium entry is not finite.
    #[error("equilibrium x0[{axis}] is not finite")]
    NonFiniteEquilibrium {
        /// State axis (0 = q_A, 1 = q̇_A).
        axis: u8,
    },
    /// The certified level is not finite and strictly positive.
    #[error("certified level is not finite and positive")]
    BadLevel,
    /// A polynomial has a degree above the capacity.
    #[error(
        "{polynomial}: degree {degree} exceeds the maximum {}",
        crate::poly::MAX_DEGREE
    )]
    PolyDegreeTooHigh {
        /// Which polynomial.
        polynomial: PolyRole,
        /// Its degree.
        degree: u32,
    },
    /// A polynomial's coefficient count does not match its degree.
    #[error(
        "{polynomial}: needs {expected} coefficients for its degree, has {found} (dimension mismatch)"
    )]
    PolyWrongTermCount {
        /// Which polynomial.
        polynomial: PolyRole,
        /// Expected count.
        expected: usize,
        /// Count found.
        found: usize,
    },
    /// A polynomial coefficient is NaN or infinite.
    #[error("{polynomial}: coefficient {index} is not finite")]
    NonFiniteCoefficient {
        /// Which polynomial.
        polynomial: PolyRole,
        /// Coefficient index in grlex order.
        index: usize,
    },
    /// A polynomial has a monomial twice (construction only).
    #[error("{polynomial}: a monomial is given twice")]
    PolyDuplicateTerm {
        /// Which polynomial.
        polynomial: PolyRole,
    },
    /// A barrier has an empty name.
    #[error("barrier {index} has an empty name")]
    EmptyBarrierName {
        /// Barrier index.
        index: u8,
    },
    /// A certificate number (residual, eigenvalue, check value) is not finite or out of range.
    #[error("certificate {field} is not finite or out of range")]
    BadCertificateValue {
        /// Which field.
        field: &'static str,
    },
    /// A post-hoc check recorded in the certificate did not pass: not a certified funnel.
    #[error("certificate post-hoc check {index} did not pass: the funnel is not certified")]
    FailedCheck {
        /// Index of the check in the certificate record.
        index: u8,
    },
    /// A summary number is not finite or out of range.
    #[error("summary {field} is not finite or out of range")]
    BadSummary {
        /// Which field.
        field: &'static str,
    },
    /// More barriers than the fixed capacity.
    #[error("more than {} barriers", super::MAX_BARRIERS)]
    TooManyBarriers,
    /// The artifact has no seal and the reader requires one (its trust allows nothing
    /// unsigned).
    #[error(
        "funnel artifact is not signed, and a signature is required (sign it with `perch sign`)"
    )]
    Unsigned,
    /// The artifact is sealed by a key the reader does not trust.
    #[error("funnel artifact is signed by key {}, which is not trusted here", KeyId(*.key_id))]
    UntrustedKey {
        /// The signer's key ID ([`super::signature::KeyId`]).
        key_id: [u8; 8],
    },
    /// The seal's signature does not verify over the artifact: tampered, or re-signed badly.
    #[error("funnel artifact signature (key {}) does not verify: the artifact was changed after signing", KeyId(*.key_id))]
    BadSignature {
        /// The key ID the seal names.
        key_id: [u8; 8],
    },
    /// A seal trailer is cut short.
    #[error(
        "funnel artifact signature trailer is cut short ({found} of {} bytes)",
        super::signature::TRAILER_LEN
    )]
    SealTruncated {
        /// Trailer bytes present.
        found: usize,
    },
    /// A seal format version this loader does not read.
    #[error(
        "funnel artifact signature version {found} is not supported (this build reads version {})",
        super::signature::SEAL_VERSION
    )]
    UnsupportedSealVersion {
        /// Version found.
        found: u16,
    },
    /// A trusted public key is not a valid (non-weak) Ed25519 key (configuration).
    #[error("a trusted public key is not a valid Ed25519 key")]
    BadPublicKey,
    /// More trusted keys than [`super::signature::MAX_TRUSTED_KEYS`] (configuration).
    #[error("more than {} trusted public keys", super::signature::MAX_TRUSTED_KEYS)]
    TooManyTrustedKeys,
    /// A JSON artifact has no integrity digest (written before artifacts were sealed).
    #[error(
        "JSON funnel artifact has no integrity digest (written before artifacts carried one): regenerate it with `perch funnel`, or re-seal it with `perch sign`"
    )]
    MissingDigest,
    /// A JSON artifact's content does not match its integrity digest: it was edited.
    #[error(
        "JSON funnel artifact does not match its integrity digest: it was edited after it was written"
    )]
    DigestMismatch,
    /// A JSON artifact's integrity field is malformed (digest or seal not hex of the right
    /// length, an algorithm other than Ed25519, a key ID that is not its key's).
    #[error("JSON funnel artifact integrity field {field} is malformed")]
    BadIntegrityField {
        /// Which field.
        field: &'static str,
    },
}

impl FunnelError {
    /// Whether this refusal is about who vouches for the artifact (seal, key, digest)
    /// rather than about its content: the firmware names these `untrusted-funnel`.
    pub fn is_untrusted(&self) -> bool {
        matches!(
            self,
            Self::Unsigned
                | Self::UntrustedKey { .. }
                | Self::BadSignature { .. }
                | Self::SealTruncated { .. }
                | Self::UnsupportedSealVersion { .. }
                | Self::BadPublicKey
                | Self::TooManyTrustedKeys
                | Self::MissingDigest
                | Self::DigestMismatch
                | Self::BadIntegrityField { .. }
        )
    }
}

impl FunnelError {
    pub(crate) fn from_poly(polynomial: PolyRole, e: PolyError) -> Self {
        match e {
            PolyError::DegreeTooHigh { degree } => Self::PolyDegreeTooHigh { polynomial, degree },
            PolyError::WrongTermCount {
                expected, found, ..
            } => Self::PolyWrongTermCount {
                polynomial,
                expected,
                found,
            },
            PolyError::NonFiniteCoefficient { index } => {
                Self::NonFiniteCoefficient { polynomial, index }
            }
            PolyError::DuplicateTerm { .. } => Self::PolyDuplicateTerm { polynomial },
        }
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use std::format;
    use std::string::ToString;

    use super::*;

    /// Every variant's message, word for word: the firmware reports them as NO-GO reasons
    /// and the host prints them, so a change of wording is a change of interface.
    #[test]
    fn every_message_is_as_written() {
        let key = [0x01, 0x23, 0x45, 0x67, 0x89, 0xab, 0xcd, 0xef];
        let decode = postcard::Error::DeserializeUnexpectedEnd;
        let encode = postcard::Error::SerializeBufferFull;
        let basin = crate::basin::BasinError::Record;
        let cases: [(FunnelError, std::string::String); 41] = [
            (
                FunnelError::Truncated {
                    needed: 64,
                    found: 3,
                },
                "funnel artifact truncated: needs 64 bytes, has 3".into(),
            ),
            (
                FunnelError::TrailingBytes { extra: 5 },
                "funnel artifact has 5 unexpected trailing bytes".into(),
            ),
            (
                FunnelError::BadMagic {
                    found: [0x50, 0x46, 0x0a, 0xff],
                },
                "not a funnel artifact: magic [50, 46, 0a, ff], expected \"PFNL\"".into(),
            ),
            (
                FunnelError::BadMagicString,
                "not a funnel artifact: magic string is not \"perch-funnel\"".into(),
            ),
            (
                FunnelError::UnsupportedVersion {
                    found: 9,
                    supported: 5,
                },
                "funnel format version 9 is not supported (this build reads version 5)".into(),
            ),
            (
                FunnelError::ReservedNotZero,
                "funnel artifact header: reserved field is not zero".into(),
            ),
            (
                FunnelError::BadCrc {
                    stored: 0xdead_beef,
                    computed: 0x12,
                },
                "funnel artifact CRC mismatch: stored 0xdeadbeef, computed 0x00000012".into(),
            ),
            (
                FunnelError::BodyDecode(decode.clone()),
                format!("funnel artifact body does not decode: {decode}"),
            ),
            (
                FunnelError::BufferTooSmall {
                    needed: 100,
                    available: 10,
                },
                "buffer too small for the funnel artifact: needs 100 bytes, has 10".into(),
            ),
            (
                FunnelError::BodyEncode(encode.clone()),
                format!("funnel artifact body does not encode: {encode}"),
            ),
            (
                FunnelError::EmptyModelId,
                "funnel model identifier is empty".into(),
            ),
            (
                FunnelError::ModelIdTooLong { capacity: 32 },
                "funnel model identifier longer than 32 bytes".into(),
            ),
            (
                FunnelError::NonFiniteAirframe { field: "mass_kg" },
                "airframe parameter mass_kg is not finite".into(),
            ),
            (FunnelError::InvalidBasin(basin), format!("basin: {basin}")),
            (
                FunnelError::InvalidAirframe {
                    field: "leg_length_m",
                },
                "airframe parameter leg_length_m is not physical".into(),
            ),
            (
                FunnelError::AirframeHashMismatch {
                    stored: 0xabc,
                    computed: 0x1_0000_0000,
                },
                "airframe hash mismatch: stored 0x0000000000000abc, parameters hash to \
                 0x0000000100000000"
                    .into(),
            ),
            (
                FunnelError::BadScaling { axis: 1 },
                "scaling D[1] is not finite and positive".into(),
            ),
            (
                FunnelError::NonFiniteEquilibrium { axis: 0 },
                "equilibrium x0[0] is not finite".into(),
            ),
            (
                FunnelError::BadLevel,
                "certified level is not finite and positive".into(),
            ),
            (
                FunnelError::PolyDegreeTooHigh {
                    polynomial: PolyRole::Lyapunov,
                    degree: 99,
                },
                format!(
                    "V: degree 99 exceeds the maximum {}",
                    crate::poly::MAX_DEGREE
                ),
            ),
            (
                FunnelError::PolyWrongTermCount {
                    polynomial: PolyRole::Barrier(2),
                    expected: 15,
                    found: 14,
                },
                "barrier 2: needs 15 coefficients for its degree, has 14 (dimension mismatch)"
                    .into(),
            ),
            (
                FunnelError::NonFiniteCoefficient {
                    polynomial: PolyRole::Barrier(0),
                    index: 7,
                },
                "barrier 0: coefficient 7 is not finite".into(),
            ),
            (
                FunnelError::PolyDuplicateTerm {
                    polynomial: PolyRole::Lyapunov,
                },
                "V: a monomial is given twice".into(),
            ),
            (
                FunnelError::EmptyBarrierName { index: 3 },
                "barrier 3 has an empty name".into(),
            ),
            (
                FunnelError::BadCertificateValue {
                    field: "min_gram_eigenvalue",
                },
                "certificate min_gram_eigenvalue is not finite or out of range".into(),
            ),
            (
                FunnelError::FailedCheck { index: 4 },
                "certificate post-hoc check 4 did not pass: the funnel is not certified".into(),
            ),
            (
                FunnelError::BadSummary { field: "coverage" },
                "summary coverage is not finite or out of range".into(),
            ),
            (
                FunnelError::TooManyBarriers,
                format!("more than {} barriers", super::super::MAX_BARRIERS),
            ),
            (
                FunnelError::Unsigned,
                "funnel artifact is not signed, and a signature is required (sign it with \
                 `perch sign`)"
                    .into(),
            ),
            (
                FunnelError::UntrustedKey { key_id: key },
                format!(
                    "funnel artifact is signed by key {}, which is not trusted here",
                    KeyId(key)
                ),
            ),
            (
                FunnelError::BadSignature { key_id: key },
                format!(
                    "funnel artifact signature (key {}) does not verify: the artifact was \
                     changed after signing",
                    KeyId(key)
                ),
            ),
            (
                FunnelError::SealTruncated { found: 12 },
                format!(
                    "funnel artifact signature trailer is cut short (12 of {} bytes)",
                    super::super::signature::TRAILER_LEN
                ),
            ),
            (
                FunnelError::UnsupportedSealVersion { found: 7 },
                format!(
                    "funnel artifact signature version 7 is not supported (this build reads \
                     version {})",
                    super::super::signature::SEAL_VERSION
                ),
            ),
            (
                FunnelError::BadPublicKey,
                "a trusted public key is not a valid Ed25519 key".into(),
            ),
            (
                FunnelError::TooManyTrustedKeys,
                format!(
                    "more than {} trusted public keys",
                    super::super::signature::MAX_TRUSTED_KEYS
                ),
            ),
            (
                FunnelError::MissingDigest,
                "JSON funnel artifact has no integrity digest (written before artifacts \
                 carried one): regenerate it with `perch funnel`, or re-seal it with `perch \
                 sign`"
                    .into(),
            ),
            (
                FunnelError::DigestMismatch,
                "JSON funnel artifact does not match its integrity digest: it was edited \
                 after it was written"
                    .into(),
            ),
            (
                FunnelError::BadIntegrityField { field: "sha256" },
                "JSON funnel artifact integrity field sha256 is malformed".into(),
            ),
            // The values that fill the messages above, in the forms they take.
            (
                FunnelError::BadCrc {
                    stored: 0,
                    computed: u32::MAX,
                },
                "funnel artifact CRC mismatch: stored 0x00000000, computed 0xffffffff".into(),
            ),
            (
                FunnelError::BadMagic { found: [0; 4] },
                "not a funnel artifact: magic [00, 00, 00, 00], expected \"PFNL\"".into(),
            ),
            (
                FunnelError::PolyDegreeTooHigh {
                    polynomial: PolyRole::Barrier(1),
                    degree: 9,
                },
                format!(
                    "barrier 1: degree 9 exceeds the maximum {}",
                    crate::poly::MAX_DEGREE
                ),
            ),
        ];
        for (e, want) in cases {
            assert_eq!(e.to_string(), want, "{e:?}");
        }
    }
}
