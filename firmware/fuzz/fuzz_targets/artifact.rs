//! Fuzz the funnel artifact loader (`Funnel::decode`, postcard body, `validate`).
//!
//! The first byte picks the mode: raw bytes (header checks); an arbitrary body behind a
//! correct header and CRC (body decoding and validation, which a random CRC would hide); or
//! XOR patches on the valid example artifact, resealed (near-valid artifacts). Invariants:
//! never panic; an accepted artifact re-encodes to bytes that decode to the same funnel;
//! membership on an accepted funnel never panics and NaN is never inside.
#![no_main]

use libfuzzer_sys::fuzz_target;
use perch_firmware::perch_shared::funnel::{
    FORMAT_VERSION, Funnel, HEADER_LEN, MAX_ENCODED_LEN, example,
};

fn crc32(parts: &[&[u8]]) -> u32 {
    // CRC-32/ISO-HDLC, bitwise (independent of the crc crate used by the loader).
    let mut crc = 0xFFFF_FFFFu32;
    for p in parts {
        for &b in *p {
            crc ^= u32::from(b);
            for _ in 0..8 {
                crc = if crc & 1 != 0 {
                    (crc >> 1) ^ 0xEDB8_8320
                } else {
                    crc >> 1
                };
            }
        }
    }
    !crc
}

fn seal(body: &[u8]) -> Vec<u8> {
    let mut h = [0u8; HEADER_LEN];
    h[0..4].copy_from_slice(b"PFNL");
    h[4..6].copy_from_slice(&FORMAT_VERSION.to_le_bytes());
    h[8..12].copy_from_slice(&(body.len() as u32).to_le_bytes());
    let crc = crc32(&[&h[0..12], body]);
    h[12..16].copy_from_slice(&crc.to_le_bytes());
    let mut out = h.to_vec();
    out.extend_from_slice(body);
    out
}

fn check(bytes: &[u8]) {
    let Ok(f) = Funnel::decode(bytes) else { return };
    let mut buf = vec![0u8; MAX_ENCODED_LEN];
    let n = f.encode(&mut buf).expect("an accepted funnel re-encodes");
    let g = Funnel::decode(&buf[..n]).expect("a re-encoded funnel decodes");
    assert_eq!(f, g);
    for x in [
        [0.0, 0.0],
        [1.7, 0.3],
        [1.823, -2.0],
        [f64::MAX, -1.0],
        [-3.0, 1e300],
    ] {
        let _ = f.evaluate(x);
        let _ = f.inside_box(x, [0.01, 0.1]);
    }
    assert!(!f.inside([f64::NAN, 0.0]));
    assert!(!f.inside_box([0.0, 0.0], [f64::NAN, 0.0]));
}

fuzz_target!(|data: &[u8]| {
    let Some((&mode, rest)) = data.split_first() else {
        return;
    };
    match mode % 4 {
        0 => check(rest),
        1 => check(&seal(rest)),
        m => {
            // Patches on the example in pitch (2) or leg-angle (3) coordinates.
            let Ok(mut f) = example::ellipse_with_nose_barrier() else {
                return;
            };
            if m == 3 {
                let Ok(d) = example::in_leg_coordinates(f.data()) else {
                    return;
                };
                let Ok(g) = Funnel::new(d) else { return };
                f = g;
            }
            let mut buf = vec![0u8; MAX_ENCODED_LEN];
            let Ok(n) = f.encode(&mut buf) else { return };
            let mut body = buf[HEADER_LEN..n].to_vec();
            // Patches: (position u16, xor byte) triples.
            for p in rest.chunks_exact(3) {
                if body.is_empty() {
                    break;
                }
                let at = usize::from(u16::from_le_bytes([p[0], p[1]])) % body.len();
                body[at] ^= p[2];
            }
            check(&seal(&body));
        }
    }
});
