//! A funnel's storage that a binary artifact is decoded into in place: the firmware's boot
//! path, where the by-value [`Funnel::decode`] would put an artifact-sized temporary (and the
//! postcard frames that build it) on a stack of a few KiB.
//!
//! [`FunnelSlot::decode_into`] runs the same header checks, reads the postcard body field by
//! field straight into the slot's [`FunnelData`] (the barrier, step and check vectors element
//! by element, as heapless decodes them, with the same errors), then validates and rebuilds
//! the derived fields in place. Its result is the one [`Funnel::decode`] gives for the same
//! bytes: the same funnel, or the same error.
//!
//! The slot hands out its funnel only while the last decode passed validation: a failed or
//! partial decode leaves a refused slot, never a half-decoded funnel that can be used. Never
//! allocates, never panics.

use core::fmt;

use heapless::{String, Vec};
use serde::de::{self, Deserialize, DeserializeSeed, Deserializer, SeqAccess, Visitor};

use super::codec::{HEADER_LEN, checked_body};
use super::membership::Packed;
use super::{
    Certificate, Coordinates, Funnel, FunnelData, FunnelError, Header, MonomialOrder, ProofRecord,
    Summary,
};
use crate::basin::Basin;
use crate::coords::StateMap;
use crate::model::{Airframe, ParameterBox};
use crate::poly::Poly2;

/// Storage for one funnel, refused until a decode into it passes validation (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct FunnelSlot {
    /// The storage; meaningful only while `status` is `Ok`.
    funnel: Funnel,
    status: Result<(), FunnelError>,
}

impl Default for FunnelSlot {
    fn default() -> Self {
        Self::empty()
    }
}

impl FunnelSlot {
    /// An empty slot, refused as an empty artifact is (`Truncated`, no bytes).
    pub fn empty() -> Self {
        Self {
            funnel: placeholder(),
            status: Err(FunnelError::Truncated {
                needed: HEADER_LEN,
                found: 0,
            }),
        }
    }

    /// Decode and validate the binary artifact `bytes` into this slot, as [`Funnel::decode`]
    /// does (same checks in the same order, same result). On an error the slot is refused
    /// with it, whatever it held before.
    pub fn decode_into(&mut self, bytes: &[u8]) -> Result<&Funnel, &FunnelError> {
        // Refused first: whatever happens below, a half-written funnel is never handed out.
        self.status = Err(FunnelError::Truncated {
            needed: HEADER_LEN,
            found: 0,
        });
        self.status = decode_in_place(&mut self.funnel, bytes);
        self.get()
    }

    /// Refuse the slot with `error` (e.g. the artifact's seal was refused before decoding).
    pub fn refuse(&mut self, error: FunnelError) {
        self.status = Err(error);
    }

    /// The funnel, or why the slot is refused.
    #[inline]
    pub fn get(&self) -> Result<&Funnel, &FunnelError> {
        match &self.status {
            Ok(()) => Ok(&self.funnel),
            Err(e) => Err(e),
        }
    }

    /// The funnel, if the last decode was accepted.
    #[inline]
    pub fn funnel(&self) -> Option<&Funnel> {
        self.get().ok()
    }

    /// Why the slot is refused, if it is.
    #[inline]
    pub fn error(&self) -> Option<&FunnelError> {
        self.get().err()
    }
}

/// The slot's initial storage (never handed out: the slot starts refused).
fn placeholder() -> Funnel {
    let data = FunnelData {
        header: Header {
            magic: String::new(),
            format_version: 0,
            model_id: String::new(),
            monomial_order: MonomialOrder::GrlexX1GtX2,
            airframe: Airframe::nominal(),
            airframe_hash: 0,
        },
        coordinates: Coordinates::Pitch,
        scaling: [1.0; 2],
        equilibrium: [0.0; 2],
        v: Poly2::default(),
        level: 1.0,
        barriers: Vec::new(),
        certificate: Certificate {
            steps: Vec::new(),
            worst_coefficient_residual: 0.0,
            min_gram_eigenvalue: 0.0,
            alternation_steps: 0,
            checks: Vec::new(),
        },
        summary: Summary {
            certified_area_deg2_s: 0.0,
            funnel_area_deg2_s: 0.0,
            true_area_deg2_s: None,
            coverage: None,
        },
        proof: ProofRecord {
            method: String::new(),
            proved: false,
            boxes: 0,
            smallest_box: 0.0,
            time_s: 0.0,
            parameter_box: ParameterBox::exact(),
        },
        basin: Basin::empty(),
    };
    let packed = Packed::new(&data);
    Funnel {
        data,
        map: StateMap::Pitch,
        max_degree: 0,
        inv_scaling: [1.0; 2],
        packed,
    }
}

/// The in-place counterpart of `Funnel::decode`: header checks, body, trailing bytes,
/// validation. Not inlined, so its frames stay off the caller's.
#[inline(never)]
fn decode_in_place(funnel: &mut Funnel, bytes: &[u8]) -> Result<(), FunnelError> {
    let body = checked_body(bytes)?;
    let mut de = postcard::Deserializer::from_bytes(body);
    Fields(DataInPlace(&mut funnel.data))
        .deserialize(&mut de)
        .map_err(FunnelError::BodyDecode)?;
    let tail = de.finalize().map_err(FunnelError::BodyDecode)?;
    if !tail.is_empty() {
        return Err(FunnelError::TrailingBytes { extra: tail.len() });
    }
    funnel.validate_in_place()
}

/// A field decoded by value and stored (a small field: its temporary is its own size).
struct Assign<'a, T>(&'a mut T);

impl<'de, T: Deserialize<'de>> DeserializeSeed<'de> for Assign<'_, T> {
    type Value = ();
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        *self.0 = T::deserialize(d)?;
        Ok(())
    }
}

/// A fixed-capacity vector decoded element by element into its existing storage, as
/// heapless's own `Deserialize` decodes it (one more element than fits is `invalid_length`).
struct Elements<'a, T, const N: usize>(&'a mut Vec<T, N>);

impl<'de, T: Deserialize<'de>, const N: usize> DeserializeSeed<'de> for Elements<'_, T, N> {
    type Value = ();
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        d.deserialize_seq(self)
    }
}

impl<'de, T: Deserialize<'de>, const N: usize> Visitor<'de> for Elements<'_, T, N> {
    type Value = ();
    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a sequence")
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
        self.0.clear();
        while let Some(value) = seq.next_element::<T>()? {
            if self.0.push(value).is_err() {
                return Err(de::Error::invalid_length(N + 1, &self));
            }
        }
        Ok(())
    }
}

/// The next field of a struct decoded as a sequence (the binary encoding), as the derived
/// visitor reads it: a missing one is `invalid_length`.
fn field<'de, A, S>(seq: &mut A, index: usize, what: &'static str, seed: S) -> Result<(), A::Error>
where
    A: SeqAccess<'de>,
    S: DeserializeSeed<'de, Value = ()>,
{
    seq.next_element_seed(seed)?
        .ok_or_else(|| de::Error::invalid_length(index, &what))
}

/// A struct of the schema decoded field by field into existing storage: its binary encoding
/// is the sequence of its fields (`deserialize_struct`, as the derive asks for it).
trait InPlace<'de> {
    /// The struct's name, as the derive gives it.
    const NAME: &'static str;
    /// Its fields, in declaration order.
    const FIELDS: &'static [&'static str];
    /// Read every field from `seq` into the storage.
    fn read<A: SeqAccess<'de>>(self, seq: &mut A) -> Result<(), A::Error>;
}

/// The seed and visitor of an [`InPlace`] struct.
struct Fields<S>(S);

impl<'de, S: InPlace<'de>> DeserializeSeed<'de> for Fields<S> {
    type Value = ();
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        d.deserialize_struct(S::NAME, S::FIELDS, self)
    }
}

impl<'de, S: InPlace<'de>> Visitor<'de> for Fields<S> {
    type Value = ();
    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(S::NAME)
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
        self.0.read(&mut seq)
    }
}

/// [`FunnelData`] decoded into existing storage.
struct DataInPlace<'a>(&'a mut FunnelData);

impl<'de> InPlace<'de> for DataInPlace<'_> {
    const NAME: &'static str = "FunnelData";
    const FIELDS: &'static [&'static str] = &[
        "header",
        "coordinates",
        "scaling",
        "equilibrium",
        "v",
        "level",
        "barriers",
        "certificate",
        "summary",
        "proof",
        "basin",
    ];
    fn read<A: SeqAccess<'de>>(self, seq: &mut A) -> Result<(), A::Error> {
        const WHAT: &str = "struct FunnelData with 11 elements";
        // Exhaustive: a field added to the schema fails to compile here until it is read.
        let FunnelData {
            header,
            coordinates,
            scaling,
            equilibrium,
            v,
            level,
            barriers,
            certificate,
            summary,
            proof,
            basin,
        } = self.0;
        field(seq, 0, WHAT, Assign(header))?;
        field(seq, 1, WHAT, Assign(coordinates))?;
        field(seq, 2, WHAT, Assign(scaling))?;
        field(seq, 3, WHAT, Assign(equilibrium))?;
        field(seq, 4, WHAT, Assign(v))?;
        field(seq, 5, WHAT, Assign(level))?;
        field(seq, 6, WHAT, Elements(barriers))?;
        field(seq, 7, WHAT, Fields(CertificateInPlace(certificate)))?;
        field(seq, 8, WHAT, Assign(summary))?;
        field(seq, 9, WHAT, Assign(proof))?;
        field(seq, 10, WHAT, Fields(BasinInPlace(basin)))
    }
}

/// [`Basin`] decoded into existing storage (its cell list is the artifact's largest vector).
struct BasinInPlace<'a>(&'a mut Basin);

impl<'de> InPlace<'de> for BasinInPlace<'_> {
    const NAME: &'static str = "Basin";
    const FIELDS: &'static [&'static str] = &["region", "depth", "cells", "record"];
    fn read<A: SeqAccess<'de>>(self, seq: &mut A) -> Result<(), A::Error> {
        const WHAT: &str = "struct Basin with 4 elements";
        let Basin {
            region,
            depth,
            cells,
            record,
        } = self.0;
        field(seq, 0, WHAT, Assign(region))?;
        field(seq, 1, WHAT, Assign(depth))?;
        field(seq, 2, WHAT, crate::basin::cells_codec::IntoCells(cells))?;
        field(seq, 3, WHAT, Assign(record))
    }
}

/// [`Certificate`] decoded into existing storage (its step list is the artifact's second
/// largest vector).
struct CertificateInPlace<'a>(&'a mut Certificate);

impl<'de> InPlace<'de> for CertificateInPlace<'_> {
    const NAME: &'static str = "Certificate";
    const FIELDS: &'static [&'static str] = &[
        "steps",
        "worst_coefficient_residual",
        "min_gram_eigenvalue",
        "alternation_steps",
        "checks",
    ];
    fn read<A: SeqAccess<'de>>(self, seq: &mut A) -> Result<(), A::Error> {
        const WHAT: &str = "struct Certificate with 5 elements";
        let Certificate {
            steps,
            worst_coefficient_residual,
            min_gram_eigenvalue,
            alternation_steps,
            checks,
        } = self.0;
        field(seq, 0, WHAT, Elements(steps))?;
        field(seq, 1, WHAT, Assign(worst_coefficient_residual))?;
        field(seq, 2, WHAT, Assign(min_gram_eigenvalue))?;
        field(seq, 3, WHAT, Assign(alternation_steps))?;
        field(seq, 4, WHAT, Elements(checks))
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use std::vec::Vec as StdVec;

    use super::*;
    use crate::funnel::codec::artifact_crc;
    use crate::funnel::{MAX_ENCODED_LEN, example};

    fn encoded(f: &Funnel) -> StdVec<u8> {
        let mut buf = [0u8; MAX_ENCODED_LEN];
        let n = f.encode(&mut buf).unwrap();
        buf[..n].to_vec()
    }

    /// Recompute the length field and CRC after a deliberate edit, so it reaches the body.
    fn reseal(a: &mut [u8]) {
        let len = (a.len() - HEADER_LEN) as u32;
        a[8..12].copy_from_slice(&len.to_le_bytes());
        let crc = artifact_crc(&a[0..12], &a[HEADER_LEN..]);
        a[12..16].copy_from_slice(&crc.to_le_bytes());
    }

    /// Decoding `bytes` into `slot` (reused: nothing of an earlier decode may leak into a
    /// later one) gives what `Funnel::decode` gives: the same funnel, bit for bit (its
    /// re-encoding is the same bytes), or the same error, and a refused slot then.
    fn same(slot: &mut FunnelSlot, bytes: &[u8]) -> bool {
        let by_value = Funnel::decode(bytes);
        let in_place = slot.decode_into(bytes).cloned().map_err(Clone::clone);
        assert_eq!(by_value, in_place, "{} bytes", bytes.len());
        match &by_value {
            Ok(f) => {
                assert_eq!(encoded(f), encoded(slot.funnel().unwrap()));
                assert!(slot.error().is_none());
            }
            Err(e) => {
                assert!(slot.funnel().is_none());
                assert_eq!(slot.error(), Some(e));
            }
        }
        by_value.is_ok()
    }

    /// Every single-bit edit at both ends of each byte (resealed, so the body decoder and
    /// validation see it; and as is, so the CRC refuses it), every truncation of the body
    /// (resealed) and of the whole artifact, and the artifact itself, decoded both ways.
    fn battery(slot: &mut FunnelSlot, good: &[u8]) -> (usize, usize) {
        let (mut accepted, mut total) = (0, 0);
        let mut count = |ok: bool| {
            total += 1;
            accepted += usize::from(ok);
        };
        count(same(slot, good));
        for i in 0..good.len() {
            for bit in [0x01u8, 0x80] {
                let mut a = good.to_vec();
                a[i] ^= bit;
                count(same(slot, &a));
                if i >= HEADER_LEN {
                    reseal(&mut a);
                    count(same(slot, &a));
                }
            }
        }
        for len in 0..good.len() {
            count(same(slot, &good[..len]));
            if len >= HEADER_LEN {
                let mut a = good[..len].to_vec();
                reseal(&mut a);
                count(same(slot, &a));
            }
        }
        let mut longer = good.to_vec();
        longer.push(0);
        count(same(slot, &longer));
        reseal(&mut longer);
        count(same(slot, &longer));
        // After all of that, the good artifact again decodes to the same funnel.
        assert!(same(slot, good));
        (accepted, total)
    }

    #[test]
    fn in_place_decode_equals_decode_on_the_example() {
        let mut slot = FunnelSlot::empty();
        assert!(slot.funnel().is_none());
        let f = example::ellipse_with_nose_barrier().unwrap();
        let good = encoded(&f);
        let (accepted, total) = battery(&mut slot, &good);
        // Some edits are accepted (e.g. a flipped low bit of a summary float) and most are
        // refused: both outcomes are compared, not only errors.
        assert!(accepted > 1 && accepted < total, "{accepted} of {total}");
        assert_eq!(slot.funnel(), Some(&f));
        // A failed decode after a good one refuses the slot.
        assert!(slot.decode_into(&good[..good.len() - 1]).is_err());
        assert!(slot.funnel().is_none());
        slot.refuse(FunnelError::ReservedNotZero);
        assert_eq!(slot.error(), Some(&FunnelError::ReservedNotZero));
    }

    /// The real artifacts (JSON under tests/data), through their binary encoding.
    #[cfg(feature = "std")]
    #[test]
    fn in_place_decode_equals_decode_on_the_real_artifacts() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
        let mut slot = FunnelSlot::empty();
        for name in [
            "nominal.funnel.json",
            "200g.funnel.json",
            "robust_mu_alpha.funnel.json",
        ] {
            let loaded = crate::funnel::file::load(&dir.join(name)).unwrap();
            let good = encoded(&loaded.funnel);
            let (accepted, total) = battery(&mut slot, &good);
            assert!(
                accepted > 1 && accepted < total,
                "{name}: {accepted} of {total}"
            );
            assert_eq!(slot.funnel(), Some(&loaded.funnel), "{name}");
        }
    }
}
