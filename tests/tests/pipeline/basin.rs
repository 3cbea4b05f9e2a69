//! The proved basin end to end (`docs/basin.md`): `perch funnel`'s pipeline proves F and its
//! basin for the nominal airframe and for the high-damping design where F alone collapses
//! (b_h = 0.003 N m s/deg); then
//! - 10,000 states drawn uniformly from the basin's cells are simulated on the true dynamics
//!   (`shared::sim`, the truth's integrator): every one perches;
//! - the artifact round-trips through both encodings and the in-place decoder with its basin;
//! - `perch verify`'s basin check re-proves it, and refutes it once a cell outside the true
//!   ROA is added, also when the tampered artifact is re-sealed by a new key;
//! - the coverage of the true ROA on the truth's cells is at least a floor a little below what
//!   was measured (nominal 0.96: measured 0.976; b_h 0.003: 0.93, measured 0.959; commit
//!   d244016), with no failing truth cell inside.

use perch_host::funnel::pipeline::FunnelOutcome;
use perch_host::proof::verify_basin;
use perch_shared::basin::{BasinCell, morton};
use perch_shared::funnel::file::{self, Encoding};
use perch_shared::funnel::signature::Seal;
use perch_shared::funnel::{Funnel, FunnelSlot, MAX_ENCODED_LEN};
use perch_shared::model::{self, Airframe, RAD_PER_DEG};
use perch_shared::sim::{self, Outcome, SimSettings};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The pitch state (rad, rad/s) of the point z of `funnel`.
fn x_of(funnel: &Funnel, z: [f64; 2]) -> Option<[f64; 2]> {
    let d = funnel.data();
    let y = [
        d.equilibrium[0] + d.scaling[0] * z[0],
        d.equilibrium[1] + d.scaling[1] * z[1],
    ];
    funnel.state_map().inverse(y)
}

/// Draws `n` states uniformly (by z area) from the basin's cells and simulates each.
fn every_basin_state_perches(funnel: &Funnel, n: usize, seed: u64) {
    let b = &funnel.data().basin;
    assert!(!b.is_empty(), "no basin to sample");
    let af = funnel.data().header.airframe;
    let eq = model::equilibrium(&af).unwrap();
    let weights: Vec<f64> = b
        .cells
        .iter()
        .map(|c| f64::from(c.side()) * f64::from(c.side()))
        .collect();
    let total: f64 = weights.iter().sum();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let settings = SimSettings::default();
    let mut simulated = 0;
    while simulated < n {
        let mut pick = rng.random::<f64>() * total;
        let mut cell = &b.cells[0];
        for (c, w) in b.cells.iter().zip(&weights) {
            cell = c;
            if pick < *w {
                break;
            }
            pick -= w;
        }
        let bx = b.cell_box(cell);
        let z = [
            bx[0].lo() + rng.random::<f64>() * bx[0].width(),
            bx[1].lo() + rng.random::<f64>() * bx[1].width(),
        ];
        let Some(x) = x_of(funnel, z) else {
            panic!("a basin state outside the kinematic range: z {z:?}");
        };
        let o = sim::simulate(&af, &eq, x, &settings, |_, _| {});
        assert!(
            matches!(o, Outcome::Perched { .. }),
            "basin state q_A {:.4}°, q̇_A {:.3}°/s (cell {cell:?}): {o:?}",
            x[0] / RAD_PER_DEG,
            x[1] / RAD_PER_DEG
        );
        simulated += 1;
    }
}

/// A cell of side 1 outside the true ROA, free in the basin, with round 0, inserted in
/// Morton order: the tampered basin still validates.
fn with_cell_outside_the_roa(o: &FunnelOutcome) -> Funnel {
    let funnel = &o.funnel;
    let mut data = funnel.data().clone();
    let b = &data.basin;
    let n = b.fine_per_axis();
    let truth_fails = |c: &BasinCell| {
        let bx = b.cell_box(c);
        let z = [bx[0].midpoint(), bx[1].midpoint()];
        x_of(funnel, z).is_some_and(|x| {
            let eq = model::equilibrium(&data.header.airframe).unwrap();
            !matches!(
                sim::simulate(
                    &data.header.airframe,
                    &eq,
                    x,
                    &SimSettings::default(),
                    |_, _| {}
                ),
                Outcome::Perched { .. }
            )
        })
    };
    let free = |c: &BasinCell| {
        let (i, j) = (u32::from(c.i), u32::from(c.j));
        !b.cells.iter().any(|d| {
            let (di, dj, s) = (u32::from(d.i), u32::from(d.j), d.side());
            i >= di && i < di + s && j >= dj && j < dj + s
        })
    };
    let added = (0..n)
        .flat_map(|j| (0..n).map(move |i| (i, j)))
        .map(|(i, j)| BasinCell {
            i: i as u16,
            j: j as u16,
            size_log2: 0,
            round: 0,
        })
        .find(|c| free(c) && truth_fails(c))
        .expect("a failing state in the basin's grid");
    let mut cells: Vec<BasinCell> = data.basin.cells.iter().copied().collect();
    if cells.len() == data.basin.cells.capacity() {
        // At capacity: drop a cell of the last round (no cell leans on it) to make room.
        let last = cells.iter().map(|c| c.round).max().unwrap_or(0);
        let k = cells.iter().position(|c| c.round == last).unwrap();
        cells.remove(k);
    }
    cells.push(added);
    cells.sort_by_key(|c| morton(u32::from(c.i), u32::from(c.j)));
    data.basin.cells.clear();
    for c in cells {
        data.basin.cells.push(c).unwrap();
    }
    Funnel::new(data).expect("the tampered basin still validates")
}

fn check_design(o: &FunnelOutcome, floor: f64, seed: u64) {
    let af = &o.funnel.data().header.airframe;
    let funnel = &o.funnel;
    let b = &funnel.data().basin;
    let basin_outcome = o
        .basin
        .as_ref()
        .expect("the basin was asked for")
        .as_ref()
        .expect("the basin was built");
    let c = basin_outcome.coverage;
    eprintln!(
        "m_A {} kg, b_h {:.4} N m s/deg: F {:.3}, F ∪ basin {:.3} of {:.1} deg²/s, {} cells, {} unsound",
        af.mass_kg,
        af.damping_nms_per_rad * RAD_PER_DEG,
        c.funnel_deg2_s / c.true_area_deg2_s,
        c.certified_deg2_s / c.true_area_deg2_s,
        c.true_area_deg2_s,
        b.cells.len(),
        c.unsound_cells
    );
    assert_eq!(c.unsound_cells, 0);
    assert!(c.certified_deg2_s / c.true_area_deg2_s >= floor);

    every_basin_state_perches(funnel, 10_000, seed);

    // Both encodings and the in-place decoder keep the basin.
    let bin = file::encode_binary(funnel).unwrap();
    assert!(
        bin.len() <= MAX_ENCODED_LEN && bin.len() <= 32 * 1024,
        "{} bytes",
        bin.len()
    );
    assert_eq!(&Funnel::decode(&bin).unwrap(), funnel);
    let mut slot = FunnelSlot::empty();
    assert_eq!(slot.decode_into(&bin).unwrap(), funnel);
    let json = file::encode(funnel, Encoding::Json).unwrap();
    assert_eq!(&file::parse(&json).unwrap().funnel, funnel);

    // The basin re-proves, and a cell outside the true ROA is refuted, re-sealed or not.
    let check = verify_basin(funnel);
    assert!(check.failed.is_none(), "{:?}", check.failed);
    assert_eq!(check.cells, b.cells.len());
    let tampered = with_cell_outside_the_roa(o);
    assert!(verify_basin(&tampered).failed.is_some());
    let canonical = file::encode_binary(&tampered).unwrap();
    let seal = Seal::sign(&[0x5a; 32], &canonical);
    let resealed = file::sealed_json(&tampered, Some(&seal)).unwrap();
    let reloaded = file::parse(&resealed).expect("a re-sealed artifact loads");
    assert!(reloaded.seal.is_some());
    assert!(verify_basin(&reloaded.funnel).failed.is_some());
}

#[test]
fn the_nominal_basin_perches_reproves_and_refutes_a_cell_outside_the_roa() {
    check_design(super::nominal(), 0.96, 1);
}

#[test]
fn the_high_damping_basin_perches_reproves_and_refutes_a_cell_outside_the_roa() {
    let af = Airframe {
        damping_nms_per_rad: 0.003 / RAD_PER_DEG,
        ..Airframe::nominal()
    };
    check_design(&super::outcome(&af), 0.93, 2);
}

/// The synthesis never keeps a cell the truth marks as failing at its centre, whatever the
/// design: the basin's own coverage check (its unsound count) on the lighter airframe.
#[test]
fn the_200g_basin_holds_no_failing_truth_cell() {
    let b = super::light().basin.as_ref().unwrap().as_ref().unwrap();
    assert_eq!(b.coverage.unsound_cells, 0);
    assert!(b.coverage.certified_deg2_s >= b.coverage.funnel_deg2_s);
}
