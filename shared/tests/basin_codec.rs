//! The basin's packed cell encoding (`shared::basin::cells_codec`): any valid set of cells
//! round-trips through the binary, the JSON and the firmware's in-place decoder bit for bit,
//! a full basin at the deepest grid fits `MAX_ENCODED_LEN`, and a cell takes 2 to 3 bytes
//! where cells are neighbours.

use perch_shared::basin::{self, Basin, BasinCell, BasinRecord, CellSettings, MAX_BASIN_CELLS};
use perch_shared::funnel::file::{self, Encoding};
use perch_shared::funnel::{Funnel, FunnelSlot, MAX_ENCODED_LEN, example};
use proptest::prelude::*;

/// The example funnel with a basin of `cells` (Morton-ordered, disjoint) at `depth`.
fn with_cells(depth: u8, cells: &[BasinCell]) -> Funnel {
    let mut data = example::ellipse_with_nose_barrier().unwrap().data().clone();
    let rounds = cells.iter().map(|c| c.round).max().map_or(0, |r| r + 1);
    data.basin = Basin {
        region: [[-2.0, 2.0], [-1.5, 1.5]],
        depth,
        cells: heapless::Vec::from_slice(cells).unwrap(),
        record: BasinRecord {
            method: heapless::String::try_from(basin::METHOD).unwrap(),
            settings: CellSettings::default(),
            rounds,
            min_cell_log2: 0,
            time_s: 1.0,
        },
    };
    Funnel::new(data).expect("a valid basin")
}

fn encoded(f: &Funnel) -> Vec<u8> {
    file::encode_binary(f).unwrap()
}

fn round_trips(f: &Funnel) {
    let bin = encoded(f);
    assert!(bin.len() <= MAX_ENCODED_LEN, "{} bytes", bin.len());
    assert_eq!(&Funnel::decode(&bin).unwrap(), f);
    let mut slot = FunnelSlot::empty();
    assert_eq!(slot.decode_into(&bin).unwrap(), f);
    let json = file::encode(f, Encoding::Json).unwrap();
    assert_eq!(&file::parse(&json).unwrap().funnel, f);
}

/// Disjoint dyadic cells: distinct fine cells of a depth-`depth` grid at the given side, in
/// Morton order.
fn cells_from(depth: u8, picks: &[(u32, u32, u8, u8)]) -> Vec<BasinCell> {
    let n = 1u32 << depth;
    let mut cells: Vec<BasinCell> = Vec::new();
    for &(a, b, size, round) in picks {
        let size = size.min(depth);
        let side = 1u32 << size;
        let (i, j) = ((a % n) / side * side, (b % n) / side * side);
        let c = BasinCell {
            i: i as u16,
            j: j as u16,
            size_log2: size,
            round,
        };
        let (lo, hi) = (c.morton(), c.morton() + u64::from(side) * u64::from(side));
        if cells.iter().all(|o| {
            let s = u64::from(o.side());
            o.morton() + s * s <= lo || hi <= o.morton()
        }) {
            cells.push(c);
        }
    }
    cells.sort_by_key(BasinCell::morton);
    cells
}

proptest! {
    #[test]
    fn any_valid_basin_round_trips(
        depth in 1u8..=12,
        picks in proptest::collection::vec((any::<u32>(), any::<u32>(), 0u8..6, 0u8..40), 1..300),
    ) {
        let cells = cells_from(depth, &picks);
        round_trips(&with_cells(depth, &cells));
    }

    /// Bytes changed inside the basin's own encoding (postcard, below the artifact's CRC,
    /// which would refuse them first) decode to an error or to a basin that validation then
    /// judges: never a panic.
    #[test]
    fn garbage_in_the_cells_never_panics(
        flips in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..8),
    ) {
        let cells = cells_from(9, &[(3, 5, 1, 0), (100, 7, 2, 1), (300, 400, 0, 2), (511, 511, 0, 3)]);
        let basin = with_cells(9, &cells).data().basin.clone();
        let mut buf = vec![0u8; MAX_ENCODED_LEN];
        let mut bytes = postcard::to_slice(&basin, &mut buf).unwrap().to_vec();
        let n = bytes.len();
        for (at, byte) in flips {
            bytes[at.index(n)] = byte;
        }
        if let Ok(b) = postcard::from_bytes::<Basin>(&bytes) {
            let _ = b.validate();
        }
    }
}

/// The packed cells as postcard writes them: the sequence's length, then its bytes.
fn packed(bytes: &[u8]) -> Vec<u8> {
    let mut out = vec![u8::try_from(bytes.len()).unwrap()];
    out.extend_from_slice(bytes);
    out
}

/// Malformed cells are refused by name: a varint that runs on, a sequence that ends inside a
/// cell, a coordinate past 16 bits; well-formed ones decode to the cells they describe.
#[test]
fn malformed_cells_are_refused() {
    use perch_shared::basin::cells_codec;
    let decode = |bytes: &[u8]| -> Result<Vec<BasinCell>, String> {
        let mut de = postcard::Deserializer::from_bytes(bytes);
        cells_codec::deserialize(&mut de)
            .map(|c| c.to_vec())
            .map_err(|e| format!("{e:?}"))
    };
    // Two cells: (0, 0) of side 2, round 0; then the next 2 × 2 block, (2, 0), round 1.
    assert_eq!(
        decode(&packed(&[0x01, 0, 0x01, 1])).unwrap(),
        vec![
            BasinCell {
                i: 0,
                j: 0,
                size_log2: 1,
                round: 0
            },
            BasinCell {
                i: 2,
                j: 0,
                size_log2: 1,
                round: 1
            },
        ]
    );
    for bad in [
        packed(&[0x80, 0x80, 0x80, 0x80, 0x80, 0x01, 0]), // six varint bytes
        packed(&[0x01]),                                  // no round byte
        packed(&[0x80]),                                  // ends inside the varint
        // Two cells of the longest gap (2³¹ − 1) and side 2¹⁵: the second lies past 16 bits.
        packed(&[
            0xff, 0xff, 0xff, 0xff, 0x7f, 0, 0xff, 0xff, 0xff, 0xff, 0x7f, 0,
        ]),
    ] {
        assert!(decode(&bad).is_err(), "{bad:?}");
    }
}

/// The worst case: a full basin of single fine cells spread over the deepest grid (every gap
/// long), the largest rounds: it fits the bound and round-trips.
#[test]
fn a_full_basin_on_the_deepest_grid_fits_the_bound() {
    let depth = 12;
    let total = 1u64 << (2 * depth);
    let stride = total / MAX_BASIN_CELLS as u64;
    let cells: Vec<BasinCell> = (0..MAX_BASIN_CELLS as u64)
        .map(|k| {
            let (i, j) = basin::unmorton(k * stride + stride - 1);
            BasinCell {
                i: i as u16,
                j: j as u16,
                size_log2: 0,
                round: 254,
            }
        })
        .collect();
    let f = with_cells(depth, &cells);
    round_trips(&f);
    eprintln!("full basin, depth 12: {} bytes", encoded(&f).len());
}

/// Neighbouring cells (a solid 64 × 64 block of 2 × 2 cells at depth 9, rounds in bands):
/// 2 bytes a cell, against 6 as postcard tuples.
#[test]
fn neighbouring_cells_take_two_bytes() {
    let mut cells = Vec::new();
    for a in 0..64u32 {
        for b in 0..64u32 {
            cells.push(BasinCell {
                i: (2 * a) as u16,
                j: (2 * b) as u16,
                size_log2: 1,
                round: ((a + b) / 8) as u8,
            });
        }
    }
    cells.sort_by_key(BasinCell::morton);
    let empty = encoded(&with_cells(9, &[]));
    let full = encoded(&with_cells(9, &cells));
    let per_cell = (full.len() - empty.len()) as f64 / cells.len() as f64;
    assert!(per_cell <= 2.01, "{per_cell} bytes a cell");
}
