//! The binary funnel artifact the firmware loads: fixed header + postcard body.
//!
//! Layout (all integers little-endian):
//!
//! | bytes   | field                                                        |
//! |---------|--------------------------------------------------------------|
//! | 0..4    | magic `b"PFNL"`                                              |
//! | 4..6    | format version (u16, [`super::FORMAT_VERSION`])              |
//! | 6..8    | reserved (u16, must be 0)                                    |
//! | 8..12   | body length in bytes (u32)                                   |
//! | 12..16  | CRC-32/ISO-HDLC over bytes 0..12 followed by the body (u32)  |
//! | 16..    | body: postcard encoding of [`super::FunnelData`]             |
//!
//! The decoder checks, in this order: length of the header, magic, version (so a newer
//! artifact is reported as such, not as a CRC error), reserved field, exact total length,
//! CRC, body decoding (capacities are enforced by the fixed-capacity types), trailing body
//! bytes, then [`super::FunnelData::validate`]. It reads only from the given slice, never
//! allocates and never panics.

use super::{FORMAT_VERSION, Funnel, FunnelData, FunnelError};

/// Binary magic.
pub const MAGIC: [u8; 4] = *b"PFNL";

/// Length of the fixed binary header.
pub const HEADER_LEN: usize = 16;

/// Upper bound on an encoded artifact (header + body at full capacity); a buffer this long
/// always suffices for [`Funnel::encode`]: 4608 bytes for F (format 4's bound) plus the basin
/// at full capacity, [`crate::basin::cells_codec::CELL_BYTES_MAX`] bytes a cell at most, and
/// 128 for its region, depth, length and record. A basin's cell takes 2 to 3 bytes at the
/// default depth 9 (`crate::basin::cells_codec`).
pub const MAX_ENCODED_LEN: usize =
    4608 + crate::basin::cells_codec::CELL_BYTES_MAX * crate::basin::MAX_BASIN_CELLS + 128;

const CRC32: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);

/// CRC of an artifact: header bytes 0..12 followed by the body.
pub(super) fn artifact_crc(header12: &[u8], body: &[u8]) -> u32 {
    let mut d = CRC32.digest();
    d.update(header12);
    d.update(body);
    d.finalize()
}

fn read_u16(b: &[u8], at: usize) -> u16 {
    match b.get(at..at + 2) {
        Some(&[a, c]) => u16::from_le_bytes([a, c]),
        _ => 0,
    }
}

fn read_u32(b: &[u8], at: usize) -> u32 {
    match b.get(at..at + 4) {
        Some(&[a, c, d, e]) => u32::from_le_bytes([a, c, d, e]),
        _ => 0,
    }
}

impl Funnel {
    /// Write the binary artifact into `buf`; returns the number of bytes written.
    /// A buffer of [`MAX_ENCODED_LEN`] bytes always suffices.
    pub fn encode(&self, buf: &mut [u8]) -> Result<usize, FunnelError> {
        self.data().encode_canonical(buf)
    }
}

impl FunnelData {
    /// The canonical binary artifact of this data, validated or not: what the integrity
    /// digest and the signature cover (`funnel::signature`). A loader encodes a JSON
    /// artifact's data this way to check its digest *before* trusting its content; only
    /// [`Funnel::encode`] writes artifacts.
    pub fn encode_canonical(&self, buf: &mut [u8]) -> Result<usize, FunnelError> {
        let available = buf.len();
        let Some((header, body_buf)) = buf.split_at_mut_checked(HEADER_LEN) else {
            return Err(FunnelError::BufferTooSmall {
                needed: HEADER_LEN,
                available,
            });
        };
        let body_len = match postcard::to_slice(self, body_buf) {
            Ok(body) => body.len(),
            Err(postcard::Error::SerializeBufferFull) => {
                let needed = postcard::experimental::serialized_size(self)
                    .map_err(FunnelError::BodyEncode)?;
                return Err(FunnelError::BufferTooSmall {
                    needed: HEADER_LEN + needed,
                    available,
                });
            }
            Err(e) => return Err(FunnelError::BodyEncode(e)),
        };
        let len32 = u32::try_from(body_len)
            .map_err(|_| FunnelError::BodyEncode(postcard::Error::SerializeBufferFull))?;
        let mut h = [0u8; HEADER_LEN];
        h[0..4].copy_from_slice(&MAGIC);
        h[4..6].copy_from_slice(&FORMAT_VERSION.to_le_bytes());
        h[6..8].copy_from_slice(&0u16.to_le_bytes());
        h[8..12].copy_from_slice(&len32.to_le_bytes());
        let body = body_buf.get(..body_len).unwrap_or(&[]);
        let crc = artifact_crc(&h[0..12], body);
        h[12..16].copy_from_slice(&crc.to_le_bytes());
        header.copy_from_slice(&h);
        Ok(HEADER_LEN + body_len)
    }
}

impl Funnel {
    /// Load and validate a binary artifact from `bytes` (exactly one artifact, nothing after).
    /// Returns the funnel by value; [`super::FunnelSlot::decode_into`] decodes the same
    /// artifact, with the same result, into existing storage.
    pub fn decode(bytes: &[u8]) -> Result<Self, FunnelError> {
        let body = checked_body(bytes)?;
        let (data, tail) =
            postcard::take_from_bytes::<FunnelData>(body).map_err(FunnelError::BodyDecode)?;
        if !tail.is_empty() {
            return Err(FunnelError::TrailingBytes { extra: tail.len() });
        }
        Funnel::new(data)
    }
}

/// The body of a binary artifact after the header checks (length, magic, version, reserved
/// field, exact total length, CRC), in that order.
pub(super) fn checked_body(bytes: &[u8]) -> Result<&[u8], FunnelError> {
    if bytes.len() < HEADER_LEN {
        return Err(FunnelError::Truncated {
            needed: HEADER_LEN,
            found: bytes.len(),
        });
    }
    let (header, rest) = bytes.split_at(HEADER_LEN);
    let magic = match header.get(0..4) {
        Some(&[a, b, c, d]) => [a, b, c, d],
        _ => [0; 4],
    };
    if magic != MAGIC {
        return Err(FunnelError::BadMagic { found: magic });
    }
    let version = read_u16(header, 4);
    if version != FORMAT_VERSION {
        return Err(FunnelError::UnsupportedVersion {
            found: version,
            supported: FORMAT_VERSION,
        });
    }
    if read_u16(header, 6) != 0 {
        return Err(FunnelError::ReservedNotZero);
    }
    let body_len = read_u32(header, 8) as usize;
    if rest.len() < body_len {
        return Err(FunnelError::Truncated {
            needed: HEADER_LEN.saturating_add(body_len),
            found: bytes.len(),
        });
    }
    if rest.len() > body_len {
        return Err(FunnelError::TrailingBytes {
            extra: rest.len() - body_len,
        });
    }
    let stored = read_u32(header, 12);
    let computed = artifact_crc(header.get(0..12).unwrap_or(&[]), rest);
    if stored != computed {
        return Err(FunnelError::BadCrc { stored, computed });
    }
    Ok(rest)
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use crate::funnel::example;

    fn encoded() -> ([u8; MAX_ENCODED_LEN], usize) {
        let f = example::ellipse_with_nose_barrier().unwrap();
        let mut buf = [0u8; MAX_ENCODED_LEN];
        let n = f.encode(&mut buf).unwrap();
        (buf, n)
    }

    /// Recompute the CRC after a deliberate edit, so the edit reaches validation.
    fn reseal(a: &mut [u8]) {
        let crc = artifact_crc(&a[0..12], &a[HEADER_LEN..]);
        a[12..16].copy_from_slice(&crc.to_le_bytes());
    }

    #[test]
    fn round_trip_is_bit_exact() {
        let f = example::ellipse_with_nose_barrier().unwrap();
        let (buf, n) = encoded();
        let g = Funnel::decode(&buf[..n]).unwrap();
        assert_eq!(f, g);
        let mut buf2 = [0u8; MAX_ENCODED_LEN];
        let n2 = g.encode(&mut buf2).unwrap();
        assert_eq!(&buf[..n], &buf2[..n2]);
    }

    #[test]
    fn header_layout() {
        let (buf, n) = encoded();
        assert_eq!(&buf[0..4], b"PFNL");
        assert_eq!(u16::from_le_bytes([buf[4], buf[5]]), FORMAT_VERSION);
        assert_eq!(
            u32::from_le_bytes([buf[8], buf[9], buf[10], buf[11]]) as usize,
            n - HEADER_LEN
        );
    }

    #[test]
    fn every_single_flipped_byte_is_refused() {
        let (buf, n) = encoded();
        for i in 0..n {
            for bit in [0x01u8, 0x80] {
                let mut a = buf;
                a[i] ^= bit;
                assert!(
                    Funnel::decode(&a[..n]).is_err(),
                    "flip {bit:#x} at byte {i} accepted"
                );
            }
        }
    }

    #[test]
    fn every_truncation_is_refused() {
        let (buf, n) = encoded();
        for len in 0..n {
            let e = Funnel::decode(&buf[..len]).unwrap_err();
            assert!(
                matches!(e, FunnelError::Truncated { .. }),
                "len {len}: {e:?}"
            );
        }
        let e = Funnel::decode(&buf[..n + 1]).unwrap_err();
        assert_eq!(e, FunnelError::TrailingBytes { extra: 1 });
    }

    #[test]
    fn wrong_magic_version_and_crc_are_named() {
        let (buf, n) = encoded();
        let mut a = buf;
        a[0] = b'X';
        assert_eq!(
            Funnel::decode(&a[..n]).unwrap_err(),
            FunnelError::BadMagic { found: *b"XFNL" }
        );
        // Version 1 (before the `coordinates` field) and any later version are refused.
        for v in [1u16, 2, FORMAT_VERSION + 1] {
            let mut a = buf;
            a[4..6].copy_from_slice(&v.to_le_bytes());
            reseal(&mut a[..n]);
            assert_eq!(
                Funnel::decode(&a[..n]).unwrap_err(),
                FunnelError::UnsupportedVersion {
                    found: v,
                    supported: FORMAT_VERSION
                }
            );
        }
        let mut a = buf;
        a[n - 1] ^= 0xff;
        assert!(matches!(
            Funnel::decode(&a[..n]).unwrap_err(),
            FunnelError::BadCrc { .. }
        ));
        let mut a = buf;
        a[6] = 1;
        reseal(&mut a[..n]);
        assert_eq!(
            Funnel::decode(&a[..n]).unwrap_err(),
            FunnelError::ReservedNotZero
        );
    }

    #[test]
    fn non_finite_coefficient_with_valid_crc_is_refused() {
        let (buf, n) = encoded();
        // The example's V has the unique coefficient 0.5 on z1^2 (first 0.5 in the body).
        let needle = 0.5f64.to_le_bytes();
        let body = &buf[HEADER_LEN..n];
        let at = body.windows(8).position(|w| w == needle).unwrap() + HEADER_LEN;
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut a = buf;
            a[at..at + 8].copy_from_slice(&bad.to_le_bytes());
            reseal(&mut a[..n]);
            let e = Funnel::decode(&a[..n]).unwrap_err();
            assert!(
                matches!(
                    e,
                    FunnelError::NonFiniteCoefficient {
                        polynomial: crate::funnel::PolyRole::Lyapunov,
                        ..
                    }
                ),
                "{e:?}"
            );
        }
    }

    #[test]
    fn small_buffer_reports_needed_size() {
        let f = example::ellipse_with_nose_barrier().unwrap();
        let mut small = [0u8; 40];
        let (_, n) = encoded();
        assert_eq!(
            f.encode(&mut small).unwrap_err(),
            FunnelError::BufferTooSmall {
                needed: n,
                available: 40
            }
        );
        assert_eq!(
            f.encode(&mut small[..3]).unwrap_err(),
            FunnelError::BufferTooSmall {
                needed: HEADER_LEN,
                available: 3
            }
        );
    }
}
