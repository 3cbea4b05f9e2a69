//! The firmware's box judgement against F ∪ basin (`membership::judge`, heap-free, on the
//! fixed leaf stack): a box wholly in basin cells is inside; a box that straddles F and the
//! basin is split until each leaf lies in one of them and is inside; a box reaching past the
//! cells is not; a box away from both is certainly outside. The funnel is the hand-built
//! example ellipse (V = ½|z|² ≤ 1, |z| ≤ √2) with a hand-built basin of four cells to its right
//! (z₁ ∈ [1, 3], z₂ ∈ [−1, 1]); the artifact round-trips through the binary with its basin.

use perch_firmware::membership::{Question, judge};
use perch_firmware::perch_shared::basin::{BasinCell, METHOD};
use perch_firmware::perch_shared::funnel::{Funnel, MAX_ENCODED_LEN, Membership, Part, example};
use perch_firmware::perch_shared::interval::Interval;

/// Interval evaluations a judgement may spend (the supervisor's default budget order).
const BUDGET: u32 = 256;

fn with_basin() -> Funnel {
    let mut data = example::ellipse_with_nose_barrier().unwrap().data().clone();
    let b = &mut data.basin;
    b.region = [[-4.0, 4.0], [-4.0, 4.0]];
    b.depth = 4; // fine cells of 0.5 in z
    b.record.method = heapless::String::try_from(METHOD).unwrap();
    b.record.rounds = 1;
    let mut cells: Vec<BasinCell> = [(10, 6), (12, 6), (10, 8), (12, 8)]
        .into_iter()
        .map(|(i, j)| BasinCell {
            i,
            j,
            size_log2: 1,
            round: 0,
        })
        .collect();
    cells.sort_by_key(BasinCell::morton);
    for c in cells {
        b.cells.push(c).unwrap();
    }
    Funnel::new(data).unwrap()
}

/// The SI box of a z box (pitch coordinates: y = x).
fn si_box(f: &Funnel, z1: (f64, f64), z2: (f64, f64)) -> [Interval; 2] {
    let d = f.data();
    let side = |k: usize, (lo, hi): (f64, f64)| {
        Interval::new(
            d.equilibrium[k] + d.scaling[k] * lo,
            d.equilibrium[k] + d.scaling[k] * hi,
        )
        .unwrap()
    };
    [side(0, z1), side(1, z2)]
}

#[test]
fn a_box_in_the_basin_is_inside() {
    let f = with_basin();
    let bx = si_box(&f, (2.0, 2.5), (-0.5, 0.5));
    assert_eq!(f.evaluate_box(bx).part(), Part::Basin);
    let j = judge(&f, bx, BUDGET, Question::Inside);
    assert_eq!(j.membership, Membership::Inside);
}

#[test]
fn a_box_across_the_funnel_and_the_basin_is_split_and_inside() {
    let f = with_basin();
    let bx = si_box(&f, (0.5, 2.5), (-0.3, 0.3));
    // Neither part holds it whole ...
    assert_eq!(f.evaluate_box(bx).part(), Part::Outside);
    // ... but every leaf of the judgement lies in one of them.
    let j = judge(&f, bx, BUDGET, Question::Inside);
    assert_eq!(j.membership, Membership::Inside, "{j:?}");
    assert!(j.evaluations > 1);
}

#[test]
fn a_box_past_the_cells_is_not_inside() {
    let f = with_basin();
    let bx = si_box(&f, (2.0, 3.5), (-0.5, 0.5));
    let j = judge(&f, bx, BUDGET, Question::Inside);
    assert_ne!(j.membership, Membership::Inside);
    assert!(!j.certainly_outside);
    // Without the basin the same box is not inside either, and the basin's box is not.
    let plain = example::ellipse_with_nose_barrier().unwrap();
    let j = judge(
        &plain,
        si_box(&f, (2.0, 2.5), (-0.5, 0.5)),
        BUDGET,
        Question::Inside,
    );
    assert_ne!(j.membership, Membership::Inside);
}

#[test]
fn a_box_away_from_both_is_certainly_outside() {
    let f = with_basin();
    let bx = si_box(&f, (-3.5, -3.0), (3.0, 3.5));
    let e = f.evaluate_box(bx);
    assert!(!e.touches_basin);
    let j = judge(&f, bx, BUDGET, Question::Outside);
    assert!(j.certainly_outside, "{j:?}");
}

#[test]
fn points_report_their_part() {
    let f = with_basin();
    let d = f.data();
    let x = |z: [f64; 2]| {
        [
            d.equilibrium[0] + d.scaling[0] * z[0],
            d.equilibrium[1] + d.scaling[1] * z[1],
        ]
    };
    assert_eq!(f.evaluate(x([0.0, 0.0])).part(), Part::Funnel);
    assert_eq!(f.evaluate(x([2.2, 0.1])).part(), Part::Basin);
    assert!(f.inside(x([2.2, 0.1])) && !f.inside_funnel(x([2.2, 0.1])));
    assert_eq!(f.evaluate(x([3.2, 0.1])).part(), Part::Outside);
    assert!(!f.inside([f64::NAN, 0.0]));
}

#[test]
fn the_basin_survives_the_binary_round_trip() {
    let f = with_basin();
    let mut buf = vec![0u8; MAX_ENCODED_LEN];
    let n = f.encode(&mut buf).unwrap();
    let back = Funnel::decode(&buf[..n]).unwrap();
    assert_eq!(back, f);
    assert_eq!(back.data().basin.cells.len(), 4);
}
