//! The proved basin: the touchdown states outside the proved funnel F whose true flow
//! provably reaches F without violating a constraint on the way (`docs/basin.md`).
//!
//! The basin is a set of square cells of a fine grid laid over a rectangle of the artifact's
//! normalised coordinates z: 2^depth × 2^depth fine cells, each basin cell a dyadic square of
//! 2^s × 2^s of them (a quadtree leaf). Every cell carries the *round* it was proved in: the
//! flow from every state of a round-r cell reaches, within the horizon and with every
//! Table II margin ≥ 0 on the way, F or a cell of a round before r ([`prove_cell`], by the
//! validated integrator of [`crate::flow`]). By induction over the rounds every state of the
//! basin reaches F safely, and F is invariant and leads to the perched state (the proof of
//! [`crate::proof`]): so every state of F ∪ basin perches.
//!
//! In the artifact the cells are stored in Morton (Z-) order of their lower-left fine cell,
//! which makes disjointness checkable in one pass ([`Basin::validate`]); membership of a box
//! is one pass over the cells summing their overlap with the box's fine cells
//! ([`Basin::covers`]): the cells are disjoint, so the box is covered exactly when the sum is
//! the box's own count. Never allocates, never panics, never calls a box covered that a
//! cell's closed square does not hold.

// `!(a <= b)` is deliberate throughout: it is true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use heapless::{String, Vec};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::flow::{FlowSet, IVec, StepError, System};
use crate::interval::Interval;

/// Most cells a basin holds: 2 to 3 bytes each in the binary artifact at depth 9, at most
/// [`cells_codec::CELL_BYTES_MAX`] ([`cells_codec`]); 6 bytes each in memory (48 KiB).
pub const MAX_BASIN_CELLS: usize = 8192;
/// Deepest fine grid: 2^12 = 4096 fine cells per axis.
pub const MAX_BASIN_DEPTH: u8 = 12;
/// Most rounds (the round is stored in a byte).
pub const MAX_ROUNDS: u8 = u8::MAX;
/// Capacity of the basin method's name.
pub const METHOD_LEN: usize = 24;
/// The method recorded in basins proved by [`prove_cell`].
pub const METHOD: &str = "lohner-c1-v1";
/// The method of an empty basin.
pub const NO_METHOD: &str = "none";

/// One cell: the dyadic square of 2^`size_log2` fine cells per side whose lower-left fine
/// cell is (`i`, `j`), proved in `round`. Encoded as the tuple `[i, j, size_log2, round]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BasinCell {
    /// Fine column (along z₁) of the lower-left fine cell; a multiple of the side.
    pub i: u16,
    /// Fine row (along z₂) of the lower-left fine cell; a multiple of the side.
    pub j: u16,
    /// log₂ of the side in fine cells.
    pub size_log2: u8,
    /// The round it was proved in.
    pub round: u8,
}

impl Serialize for BasinCell {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        (self.i, self.j, self.size_log2, self.round).serialize(s)
    }
}

impl<'de> Deserialize<'de> for BasinCell {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let (i, j, size_log2, round) = <(u16, u16, u8, u8)>::deserialize(d)?;
        Ok(Self {
            i,
            j,
            size_log2,
            round,
        })
    }
}

/// The basin cells' serde form.
///
/// A human-readable format (JSON) gets the `[i, j, size_log2, round]` tuples. A binary one
/// (postcard) gets one sequence of bytes: per cell, in Morton order, the LEB128 varint of
/// `gap << 4 | size_log2`, where `gap` is the Morton distance from the end of the previous
/// cell (0 for a cell that follows on), then the round byte. Neighbouring cells are close in
/// Morton order, so a cell takes 2 to 3 bytes at depth 9 (6 as tuples); at most
/// [`cells_codec::CELL_BYTES_MAX`]. Decoding streams the bytes into the cells without a
/// buffer, and
/// refuses a varint that runs on, a cell past the capacity, a coordinate past 16 bits or a
/// sequence that ends inside a cell; [`Basin::validate`] then checks the rest.
pub mod cells_codec {
    use super::{BasinCell, MAX_BASIN_CELLS, unmorton};
    use core::fmt;
    use heapless::Vec;
    use serde::de::{self, DeserializeSeed, SeqAccess, Visitor};
    use serde::ser::{self, SerializeSeq};
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    /// Most bytes one cell takes: a varint of up to 4 bytes (gap < 2^24 at depth 12, shifted
    /// by 4 bits: 28 bits) and the round.
    pub const CELL_BYTES_MAX: usize = 5;
    /// Longest varint accepted (a 32-bit value).
    const VARINT_MAX_BYTES: usize = 5;

    fn varint_len(mut v: u64) -> usize {
        let mut n = 1;
        while v >= 0x80 {
            v >>= 7;
            n += 1;
        }
        n
    }

    /// The (gap << 4 | size_log2) words of the cells, or `None` if out of order.
    fn words(cells: &[BasinCell]) -> impl Iterator<Item = Option<(u64, u8)>> + '_ {
        let mut end = 0u64;
        cells.iter().map(move |c| {
            let start = c.morton();
            let gap = start.checked_sub(end)?;
            end = start + u64::from(c.side()) * u64::from(c.side());
            Some(((gap << 4) | u64::from(c.size_log2 & 0x0f), c.round))
        })
    }

    /// Serialises the cells (see the module).
    pub fn serialize<S: Serializer>(
        cells: &Vec<BasinCell, MAX_BASIN_CELLS>,
        s: S,
    ) -> Result<S::Ok, S::Error> {
        if s.is_human_readable() {
            return cells.serialize(s);
        }
        let mut len = 0;
        for w in words(cells) {
            let (word, _) =
                w.ok_or_else(|| ser::Error::custom("basin cells out of Morton order"))?;
            len += varint_len(word) + 1;
        }
        let mut seq = s.serialize_seq(Some(len))?;
        for (word, round) in words(cells).flatten() {
            let mut v = word;
            loop {
                let byte = (v & 0x7f) as u8;
                v >>= 7;
                if v == 0 {
                    seq.serialize_element(&byte)?;
                    break;
                }
                seq.serialize_element(&(byte | 0x80))?;
            }
            seq.serialize_element(&round)?;
        }
        seq.end()
    }

    /// Reads the packed cells of `seq` into `cells` (cleared first).
    fn read_packed<'de, A: SeqAccess<'de>>(
        seq: &mut A,
        cells: &mut Vec<BasinCell, MAX_BASIN_CELLS>,
    ) -> Result<(), A::Error> {
        cells.clear();
        let mut end = 0u64;
        loop {
            let mut word = 0u64;
            let mut shift = 0;
            let Some(mut byte) = seq.next_element::<u8>()? else {
                return Ok(());
            };
            loop {
                word |= u64::from(byte & 0x7f) << shift;
                shift += 7;
                if byte & 0x80 == 0 {
                    break;
                }
                if shift >= 7 * VARINT_MAX_BYTES {
                    return Err(de::Error::custom("a basin cell's varint runs on"));
                }
                byte = seq
                    .next_element::<u8>()?
                    .ok_or_else(|| de::Error::custom("the basin's cells end inside a cell"))?;
            }
            let round = seq
                .next_element::<u8>()?
                .ok_or_else(|| de::Error::custom("the basin's cells end inside a cell"))?;
            let size_log2 = (word & 0x0f) as u8;
            let start = end + (word >> 4);
            let (i, j) = unmorton(start);
            let (Ok(i), Ok(j)) = (u16::try_from(i), u16::try_from(j)) else {
                return Err(de::Error::custom(
                    "a basin cell lies past 16-bit coordinates",
                ));
            };
            end = start + (1u64 << (2 * u32::from(size_log2)));
            cells
                .push(BasinCell {
                    i,
                    j,
                    size_log2,
                    round,
                })
                .map_err(|_| de::Error::custom("more basin cells than the capacity"))?;
        }
    }

    /// The packed cells of a binary format decoded into existing storage (the firmware's
    /// in-place decoder: no temporary of the capacity's size, so no human-readable branch).
    #[derive(Debug)]
    pub struct IntoCells<'a>(pub &'a mut Vec<BasinCell, MAX_BASIN_CELLS>);

    impl<'de> DeserializeSeed<'de> for IntoCells<'_> {
        type Value = ();
        fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
            d.deserialize_seq(self)
        }
    }

    impl<'de> Visitor<'de> for IntoCells<'_> {
        type Value = ();

        fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
            f.write_str("the basin's packed cells")
        }

        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
            read_packed(&mut seq, self.0)
        }
    }

    struct Packed;

    impl<'de> Visitor<'de> for Packed {
        type Value = Vec<BasinCell, MAX_BASIN_CELLS>;

        fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
            f.write_str("the basin's packed cells")
        }

        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
            let mut cells = Vec::new();
            read_packed(&mut seq, &mut cells)?;
            Ok(cells)
        }
    }

    /// Deserialises the cells (see the module).
    pub fn deserialize<'de, D: Deserializer<'de>>(
        d: D,
    ) -> Result<Vec<BasinCell, MAX_BASIN_CELLS>, D::Error> {
        if d.is_human_readable() {
            Vec::<BasinCell, MAX_BASIN_CELLS>::deserialize(d)
        } else {
            d.deserialize_seq(Packed)
        }
    }

    #[cfg(test)]
    mod tests {
        use super::super::morton;
        use super::*;

        #[test]
        fn morton_round_trips() {
            for (i, j) in [(0, 0), (1, 0), (0, 1), (511, 3), (4095, 4095), (65535, 1)] {
                assert_eq!(unmorton(morton(i, j)), (i, j));
            }
        }
    }
}

/// Interleaves the bits of `i` (even bits) and `j` (odd bits).
pub fn morton(i: u32, j: u32) -> u64 {
    let spread = |mut x: u64| {
        x &= 0xffff_ffff;
        x = (x | (x << 16)) & 0x0000_ffff_0000_ffff;
        x = (x | (x << 8)) & 0x00ff_00ff_00ff_00ff;
        x = (x | (x << 4)) & 0x0f0f_0f0f_0f0f_0f0f;
        x = (x | (x << 2)) & 0x3333_3333_3333_3333;
        (x | (x << 1)) & 0x5555_5555_5555_5555
    };
    spread(u64::from(i)) | (spread(u64::from(j)) << 1)
}

/// The inverse of [`morton`]: the (i, j) whose bits `code` interleaves.
pub fn unmorton(code: u64) -> (u32, u32) {
    let compact = |mut x: u64| {
        x &= 0x5555_5555_5555_5555;
        x = (x | (x >> 1)) & 0x3333_3333_3333_3333;
        x = (x | (x >> 2)) & 0x0f0f_0f0f_0f0f_0f0f;
        x = (x | (x >> 4)) & 0x00ff_00ff_00ff_00ff;
        x = (x | (x >> 8)) & 0x0000_ffff_0000_ffff;
        x = (x | (x >> 16)) & 0x0000_0000_ffff_ffff;
        x as u32
    };
    (compact(code), compact(code >> 1))
}

impl BasinCell {
    /// The side in fine cells.
    pub fn side(&self) -> u32 {
        1u32 << self.size_log2.min(31)
    }

    /// The Morton code of its lower-left fine cell; its fine cells are the codes
    /// `[morton, morton + side²)`.
    pub fn morton(&self) -> u64 {
        morton(u32::from(self.i), u32::from(self.j))
    }
}

/// How the basin was proved: a record, not a certificate (`perch verify` re-proves).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BasinRecord {
    /// [`METHOD`], or [`NO_METHOD`] for an empty basin.
    pub method: String<METHOD_LEN>,
    /// The settings each cell was proved with.
    pub settings: CellSettings,
    /// Rounds used (the largest cell round + 1; 0 when empty).
    pub rounds: u8,
    /// Side of the smallest cell the synthesis could split to, in fine cells (log₂).
    pub min_cell_log2: u8,
    /// Wall time of the synthesis (s, finite, ≥ 0).
    pub time_s: f64,
}

/// The basin section of the artifact.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Basin {
    /// The rectangle of z the fine grid tiles: `[[z₁ lo, z₁ hi], [z₂ lo, z₂ hi]]`.
    pub region: [[f64; 2]; 2],
    /// log₂ of the fine cells per axis (≤ [`MAX_BASIN_DEPTH`]).
    pub depth: u8,
    /// The cells, in strictly increasing Morton order, disjoint. Encoded compactly in the
    /// binary artifact ([`cells_codec`]), as `[i, j, size_log2, round]` tuples in JSON.
    #[serde(with = "cells_codec")]
    pub cells: Vec<BasinCell, MAX_BASIN_CELLS>,
    /// How it was proved.
    pub record: BasinRecord,
}

/// Why a basin section is invalid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum BasinError {
    /// The region is not a finite, non-empty rectangle.
    Region,
    /// The depth is beyond [`MAX_BASIN_DEPTH`].
    Depth,
    /// A cell is misaligned, beyond the grid, or its round is past the record's rounds.
    Cell {
        /// Its index.
        index: usize,
    },
    /// Two cells overlap or are out of Morton order.
    Order {
        /// The index of the second.
        index: usize,
    },
    /// The record's numbers or method are invalid (or a non-empty basin names no method).
    Record,
}

impl core::fmt::Display for BasinError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            BasinError::Region => f.write_str("its region is not a finite, non-empty rectangle"),
            BasinError::Depth => write!(f, "its depth is beyond {MAX_BASIN_DEPTH}"),
            BasinError::Cell { index } => {
                write!(
                    f,
                    "cell {index} is misaligned, off the grid or of a later round"
                )
            }
            BasinError::Order { index } => {
                write!(f, "cell {index} overlaps or precedes the one before it")
            }
            BasinError::Record => f.write_str("its proof record is invalid"),
        }
    }
}

impl Basin {
    /// The empty basin (no cell, method [`NO_METHOD`]).
    pub fn empty() -> Self {
        Self {
            region: [[-1.0, 1.0], [-1.0, 1.0]],
            depth: 0,
            cells: Vec::new(),
            record: BasinRecord {
                method: String::try_from(NO_METHOD).unwrap_or_default(),
                settings: CellSettings::default(),
                rounds: 0,
                min_cell_log2: 0,
                time_s: 0.0,
            },
        }
    }

    /// Whether it holds no cell.
    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }

    /// Fine cells per axis.
    pub fn fine_per_axis(&self) -> u32 {
        1u32 << self.depth.min(MAX_BASIN_DEPTH)
    }

    /// Checks region, depth, every cell, their order and disjointness, and the record.
    pub fn validate(&self) -> Result<(), BasinError> {
        for [lo, hi] in self.region {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(BasinError::Region);
            }
        }
        if self.depth > MAX_BASIN_DEPTH {
            return Err(BasinError::Depth);
        }
        let r = &self.record;
        let s = &r.settings;
        let method_ok = if self.cells.is_empty() {
            r.method.as_str() == NO_METHOD || r.method.as_str() == METHOD
        } else {
            r.method.as_str() == METHOD
        };
        let record_ok = method_ok
            && r.time_s.is_finite()
            && r.time_s >= 0.0
            && r.min_cell_log2 <= self.depth
            && s.is_valid();
        if !record_ok {
            return Err(BasinError::Record);
        }
        let n = self.fine_per_axis();
        let mut end: u64 = 0;
        for (index, c) in self.cells.iter().enumerate() {
            let side = c.side();
            let aligned = c.size_log2 <= self.depth
                && u32::from(c.i) % side == 0
                && u32::from(c.j) % side == 0
                && u32::from(c.i) + side <= n
                && u32::from(c.j) + side <= n
                && c.round < r.rounds;
            if !aligned {
                return Err(BasinError::Cell { index });
            }
            let m = c.morton();
            if index > 0 && m < end {
                return Err(BasinError::Order { index });
            }
            end = m + u64::from(side) * u64::from(side);
        }
        Ok(())
    }

    /// The edge `k` (0..=2^depth) of the fine grid along `axis`: one expression for both
    /// cells that share it, so the cells tile the region without gaps.
    pub fn edge(&self, axis: usize, k: u32) -> f64 {
        let [lo, hi] = self.region.get(axis).copied().unwrap_or([f64::NAN; 2]);
        let n = self.fine_per_axis();
        if k == 0 {
            lo
        } else if k >= n {
            hi
        } else {
            lo + (hi - lo) * (f64::from(k) / f64::from(n))
        }
    }

    /// The closed z box of fine cells `[i, i + side) × [j, j + side)`.
    pub fn fine_box(&self, i: u32, j: u32, side: u32) -> IVec {
        let side_of = |axis: usize, k: u32| {
            Interval::new(self.edge(axis, k), self.edge(axis, k + side)).unwrap_or(Interval::ENTIRE)
        };
        [side_of(0, i), side_of(1, j)]
    }

    /// The closed z box of a cell.
    pub fn cell_box(&self, c: &BasinCell) -> IVec {
        self.fine_box(u32::from(c.i), u32::from(c.j), c.side())
    }

    /// The fine cells `[k0, k1)`, k1 > k0, whose closed union along `axis` holds `z`; `None`
    /// when `z` reaches outside the region or is not bounded.
    pub fn span(&self, axis: usize, z: Interval) -> Option<(u32, u32)> {
        let n = self.fine_per_axis();
        if !z.is_bounded() || !(self.edge(axis, 0) <= z.lo()) || !(z.hi() <= self.edge(axis, n)) {
            return None;
        }
        let [lo, hi] = self.region.get(axis).copied()?;
        let guess = |x: f64| {
            let t = libm::floor((x - lo) / (hi - lo) * f64::from(n));
            if t >= 0.0 { (t as u32).min(n) } else { 0 }
        };
        let mut k0 = guess(z.lo()).min(n - 1);
        while k0 > 0 && self.edge(axis, k0) > z.lo() {
            k0 -= 1;
        }
        while k0 + 1 < n && self.edge(axis, k0 + 1) <= z.lo() {
            k0 += 1;
        }
        let mut k1 = guess(z.hi()).max(k0 + 1).min(n);
        while k1 < n && self.edge(axis, k1) < z.hi() {
            k1 += 1;
        }
        while k1 > k0 + 1 && self.edge(axis, k1 - 1) >= z.hi() {
            k1 -= 1;
        }
        Some((k0, k1))
    }

    /// Summed overlap (in fine cells) of the cells with `[i0, i1) × [j0, j1)`, stopping once
    /// it reaches `stop`.
    fn overlap(&self, (i0, i1): (u32, u32), (j0, j1): (u32, u32), stop: u64) -> u64 {
        let mut sum = 0u64;
        for c in &self.cells {
            let (ci, cj, side) = (u32::from(c.i), u32::from(c.j), c.side());
            let ox = i1.min(ci + side).saturating_sub(i0.max(ci));
            let oy = j1.min(cj + side).saturating_sub(j0.max(cj));
            sum += u64::from(ox) * u64::from(oy);
            if sum >= stop {
                break;
            }
        }
        sum
    }

    /// Both answers about a z box in one pass over the cells: whether every state of it lies
    /// in a cell (`covers`), and whether some state may (`touches`, false only when certainly
    /// none does). The box judgement of the firmware asks both for every leaf.
    pub fn meet(&self, z: &IVec) -> Meet {
        let none = Meet {
            covers: false,
            touches: false,
        };
        if self.cells.is_empty() {
            return none;
        }
        if !(z[0].is_bounded() && z[1].is_bounded()) {
            return Meet {
                covers: false,
                touches: true,
            };
        }
        let n = self.fine_per_axis();
        let clamp = |axis: usize, s: Interval| {
            let (lo, hi) = (self.edge(axis, 0), self.edge(axis, n));
            Interval::new(s.lo().max(lo), s.hi().min(hi))
        };
        let (Some(a), Some(b)) = (clamp(0, z[0]), clamp(1, z[1])) else {
            return none;
        };
        let (Some(si), Some(sj)) = (self.span(0, a), self.span(1, b)) else {
            return Meet {
                covers: false,
                touches: true,
            };
        };
        // The box inside the region: its span is the clamped one, and the cells (disjoint)
        // cover it exactly when their overlaps sum to its fine-cell count.
        let inside = a == z[0] && b == z[1];
        let need = u64::from(si.1 - si.0) * u64::from(sj.1 - sj.0);
        let sum = self.overlap(si, sj, need);
        Meet {
            covers: inside && sum == need,
            touches: sum > 0,
        }
    }

    /// Whether every state of the z box lies in a cell.
    pub fn covers(&self, z: &IVec) -> bool {
        self.meet(z).covers
    }

    /// Whether some state of the z box may lie in a cell (false only when certainly not).
    pub fn overlaps(&self, z: &IVec) -> bool {
        self.meet(z).touches
    }

    /// Whether the point z lies in a cell.
    pub fn contains(&self, z: [f64; 2]) -> bool {
        self.covers(&[Interval::point(z[0]), Interval::point(z[1])])
    }

    /// Writes each fine cell's rank into `ranks` (row-major, 2^depth × 2^depth): the round of
    /// the cell that holds it, `u8::MAX` where none does. Returns `false` (and writes
    /// nothing) when `ranks` has the wrong length.
    pub fn fill_ranks(&self, ranks: &mut [u8]) -> bool {
        let n = self.fine_per_axis() as usize;
        if ranks.len() != n * n {
            return false;
        }
        ranks.fill(u8::MAX);
        for c in &self.cells {
            self.mark_rank(ranks, c);
        }
        true
    }

    /// Writes `c`'s round into the rank of each fine cell it holds (`ranks` row-major,
    /// 2^depth × 2^depth; fine cells beyond it are left alone).
    pub fn mark_rank(&self, ranks: &mut [u8], c: &BasinCell) {
        let n = self.fine_per_axis() as usize;
        let side = c.side() as usize;
        for dj in 0..side {
            let row = (usize::from(c.j) + dj) * n + usize::from(c.i);
            if let Some(cells) = ranks.get_mut(row..row + side) {
                cells.fill(c.round);
            }
        }
    }

    /// The area of the cells in z (z₁ · z₂ units).
    pub fn area_z(&self) -> f64 {
        let n = f64::from(self.fine_per_axis());
        let fine = (self.region[0][1] - self.region[0][0])
            * (self.region[1][1] - self.region[1][0])
            / (n * n);
        self.cells
            .iter()
            .map(|c| f64::from(c.side()) * f64::from(c.side()) * fine)
            .sum()
    }
}

/// What [`Basin::meet`] found about a box.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Meet {
    /// Every state of the box lies in a cell.
    pub covers: bool,
    /// Some state of the box may lie in a cell.
    pub touches: bool,
}

/// The set a cell's flow must reach: F, and the cells of earlier rounds.
pub trait Target {
    /// Whether every state of the z box is in the target (`true` only when certain).
    fn holds(&self, z: &IVec) -> bool;
    /// Whether some state of the z box may be in the target (`false` only when certain); a
    /// set that cannot be in the target is not bisected to look for it.
    fn may_hold(&self, z: &IVec) -> bool;
}

/// The target of a round-`round` cell: F, and the fine cells whose rank (the round of the
/// basin cell that holds them, [`Basin::fill_ranks`]) is below `round`.
#[derive(Debug, Clone, Copy)]
pub struct RankedTarget<'a> {
    /// F's box test.
    pub funnel: crate::proof::InsideFunnel<'a>,
    /// The fine grid.
    pub grid: &'a Basin,
    /// Row-major ranks of the fine cells (`u8::MAX`: in no cell).
    pub ranks: &'a [u8],
    /// The round being proved.
    pub round: u8,
}

impl RankedTarget<'_> {
    /// Whether every (`every`) or some fine cell the z box meets is of an earlier round.
    fn fine_cells(&self, z: &IVec, every: bool) -> bool {
        let (Some((i0, i1)), Some((j0, j1))) = (self.grid.span(0, z[0]), self.grid.span(1, z[1]))
        else {
            return false;
        };
        let n = self.grid.fine_per_axis() as usize;
        let earlier = |i: u32, j: u32| {
            self.ranks
                .get(j as usize * n + i as usize)
                .is_some_and(|&r| r < self.round)
        };
        if every {
            (j0..j1).all(|j| (i0..i1).all(|i| earlier(i, j)))
        } else {
            (j0..j1).any(|j| (i0..i1).any(|i| earlier(i, j)))
        }
    }
}

impl Target for RankedTarget<'_> {
    fn holds(&self, z: &IVec) -> bool {
        self.funnel.holds(z) || self.fine_cells(z, true)
    }

    fn may_hold(&self, z: &IVec) -> bool {
        self.funnel.may_hold(z) || self.fine_cells(z, false)
    }
}

/// How one cell is proved.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CellSettings {
    /// The flow must reach the target within this time (s).
    pub horizon_s: f64,
    /// Largest step of the integrator (s).
    pub max_step_s: f64,
    /// The step size aims at h‖Df‖∞ ≤ this.
    pub step_norm: f64,
    /// How many times the set may be bisected to show that it landed in the target.
    pub landing_splits: u8,
    /// A set wider than this (z, either side of its hull) is given up.
    pub max_width: f64,
}

impl Default for CellSettings {
    fn default() -> Self {
        Self {
            horizon_s: 6.0,
            max_step_s: 0.005,
            step_norm: 0.05,
            landing_splits: 4,
            max_width: 2.0,
        }
    }
}

impl CellSettings {
    /// Finite, positive, and within bounds a proof can use.
    pub fn is_valid(&self) -> bool {
        self.horizon_s.is_finite()
            && self.horizon_s > 0.0
            && self.horizon_s <= 60.0
            && self.max_step_s.is_finite()
            && self.max_step_s > 0.0
            && self.max_step_s <= 0.1
            && self.step_norm.is_finite()
            && self.step_norm > 0.0
            && self.step_norm <= 1.0
            && self.landing_splits <= 8
            && self.max_width.is_finite()
            && self.max_width > 0.0
    }
}

/// How the flow from one cell ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CellOutcome {
    /// Every trajectory reached the target safely.
    Reached {
        /// Time at which the set was inside the target (s).
        time_s: f64,
        /// Steps taken.
        steps: u32,
    },
    /// A step could not be proved safe (a margin, the kinematic range) or taken.
    Failed(StepError),
    /// The horizon passed with the set not yet inside the target.
    Horizon,
    /// The set grew past `max_width`.
    TooWide,
}

impl CellOutcome {
    /// Whether the cell is proved.
    pub fn is_reached(&self) -> bool {
        matches!(self, CellOutcome::Reached { .. })
    }
}

/// Whether the set lies in the target, bisecting its frame box up to `splits` times.
fn lands(target: &impl Target, set: &FlowSet, splits: u8) -> bool {
    if target.holds(&set.hull()) {
        return true;
    }
    if splits == 0 || !target.may_hold(&set.hull()) {
        return false;
    }
    // Split the frame coordinate of larger extent |A e_k| · width(r_k).
    let [[a00, a01], [a10, a11]] = set.frame;
    let [r0, r1] = set.extent;
    let k = if libm::hypot(a00, a10) * r0.width() >= libm::hypot(a01, a11) * r1.width() {
        0
    } else {
        1
    };
    let Some(&r) = set.extent.get(k) else {
        return false;
    };
    let m = r.midpoint();
    let (Some(lo), Some(hi)) = (Interval::new(r.lo(), m), Interval::new(m, r.hi())) else {
        return false;
    };
    let (mut e0, mut e1) = (set.extent, set.extent);
    if let (Some(x), Some(y)) = (e0.get_mut(k), e1.get_mut(k)) {
        *x = lo;
        *y = hi;
    }
    lands(target, &set.with_extent(e0), splits - 1)
        && lands(target, &set.with_extent(e1), splits - 1)
}

/// Integrates the flow from every state of the z box `cell` until the set lies in `target`
/// ([`CellOutcome::Reached`]: the cell is proved), a step cannot be proved safe, `horizon_s`
/// (at most the settings') passes, or the set grows too wide.
pub fn prove_cell(
    sys: &System<'_>,
    target: &impl Target,
    cell: &IVec,
    settings: &CellSettings,
    horizon_s: f64,
) -> CellOutcome {
    if !settings.is_valid() {
        return CellOutcome::Horizon;
    }
    let mut set = FlowSet::from_box(cell);
    if let Err(e) = sys.safe_on(cell) {
        return CellOutcome::Failed(e);
    }
    let horizon = horizon_s.min(settings.horizon_s);
    let mut t = 0.0;
    let mut steps = 0u32;
    while t < horizon {
        let (step, h) = match sys.step_adaptive(&set, settings.max_step_s, settings.step_norm) {
            Ok(s) => s,
            Err(e) => return CellOutcome::Failed(e),
        };
        set = step.set;
        t += h;
        steps += 1;
        if lands(target, &set, settings.landing_splits) {
            return CellOutcome::Reached { time_s: t, steps };
        }
        let hull = set.hull();
        if !(hull[0].width() <= settings.max_width && hull[1].width() <= settings.max_width) {
            return CellOutcome::TooWide;
        }
    }
    CellOutcome::Horizon
}

#[cfg(test)]
mod tests {
    use super::*;

    fn basin(cells: &[(u16, u16, u8, u8)]) -> Basin {
        let mut b = Basin::empty();
        b.region = [[-1.0, 1.0], [-2.0, 2.0]];
        b.depth = 4;
        b.record.method = String::try_from(METHOD).unwrap();
        b.record.rounds = 3;
        for &(i, j, size_log2, round) in cells {
            b.cells
                .push(BasinCell {
                    i,
                    j,
                    size_log2,
                    round,
                })
                .unwrap();
        }
        b
    }

    fn iv(lo: f64, hi: f64) -> Interval {
        Interval::new(lo, hi).unwrap()
    }

    #[test]
    fn validation_refuses_overlap_misalignment_and_disorder() {
        assert_eq!(basin(&[(0, 0, 1, 0), (2, 0, 1, 1)]).validate(), Ok(()));
        // (1, 0) is not a multiple of its side 2.
        assert_eq!(
            basin(&[(1, 0, 1, 0)]).validate(),
            Err(BasinError::Cell { index: 0 })
        );
        // (1, 1) size 1 lies inside (0, 0) size 2: overlap.
        assert_eq!(
            basin(&[(0, 0, 1, 0), (1, 1, 0, 0)]).validate(),
            Err(BasinError::Order { index: 1 })
        );
        // Out of Morton order.
        assert_eq!(
            basin(&[(2, 0, 1, 0), (0, 0, 1, 0)]).validate(),
            Err(BasinError::Order { index: 1 })
        );
        // Round past the record's rounds, cell off the grid.
        assert_eq!(
            basin(&[(0, 0, 0, 3)]).validate(),
            Err(BasinError::Cell { index: 0 })
        );
        assert_eq!(
            basin(&[(16, 0, 0, 0)]).validate(),
            Err(BasinError::Cell { index: 0 })
        );
    }

    #[test]
    fn covers_needs_every_fine_cell_and_overlaps_needs_one() {
        // Fine cells are 0.125 × 0.25; cells (0,0) side 2 and (2,0) side 2 cover
        // z₁ ∈ [-1, -0.5], z₂ ∈ [-2, -1.5].
        let b = basin(&[(0, 0, 1, 0), (2, 0, 1, 1)]);
        assert!(b.covers(&[iv(-1.0, -0.5), iv(-2.0, -1.5)]));
        assert!(b.covers(&[iv(-0.9, -0.6), iv(-1.9, -1.6)]));
        assert!(!b.covers(&[iv(-0.9, -0.4), iv(-1.9, -1.6)]));
        assert!(!b.covers(&[iv(-1.1, -0.6), iv(-1.9, -1.6)]));
        assert!(b.contains([-0.51, -1.51]));
        assert!(!b.contains([-0.49, -1.5]));
        assert!(b.overlaps(&[iv(-0.6, 0.5), iv(-1.6, 1.0)]));
        assert!(!b.overlaps(&[iv(-0.4, 0.5), iv(-1.6, 1.0)]));
        assert!(!b.covers(&[Interval::ENTIRE, iv(-1.9, -1.6)]));
        assert!(b.overlaps(&[Interval::ENTIRE, iv(-1.9, -1.6)]));
        assert!(!basin(&[]).covers(&[iv(0.0, 0.1), iv(0.0, 0.1)]));
    }

    #[test]
    fn a_point_on_an_edge_is_judged_by_a_cell_that_holds_it() {
        // Cell (0, 0) side 1 only: its closed square is z₁ ∈ [-1, -0.875]. A point on the
        // shared edge is judged by the next cell's closed square, which holds it too (and is
        // not in the basin): conservative, never a wrong "inside".
        let b = basin(&[(0, 0, 0, 0)]);
        assert!(b.contains([-0.8751, -1.9]));
        assert!(!b.contains([-0.875, -1.9]));
        assert!(!b.contains([-0.8749, -1.9]));
        let both = basin(&[(0, 0, 0, 0), (1, 0, 0, 0)]);
        assert!(both.contains([-0.875, -1.9]));
        assert!(both.covers(&[iv(-0.95, -0.8), iv(-1.95, -1.8)]));
    }

    #[test]
    fn morton_interleaves() {
        assert_eq!(morton(0, 0), 0);
        assert_eq!(morton(1, 0), 1);
        assert_eq!(morton(0, 1), 2);
        assert_eq!(morton(3, 3), 15);
        assert_eq!(morton(4, 0), 16);
    }
}
