//! Adversarial checks of `shared::proof` on the two real funnels (`tests/data/`): the grid of
//! cells over R leaves no uncovered strip between neighbours (it did: 1–5 ulps, before cells
//! shared their edges), both funnels are proved, and every state the firmware's membership
//! accepts on a fine grid of z perches in the f64 truth simulation.

use std::path::PathBuf;

use perch_shared::funnel::{Funnel, file};
use perch_shared::model;
use perch_shared::proof::{self, Outcome, Prover, Settings};
use perch_shared::sim::{self, SimSettings};

/// The real funnels `perch funnel` and `perch funnel --set mass_kg=0.2` wrote (format 4), kept
/// under `tests/data/` so these tests always run. A format change refuses them loudly: then
/// regenerate them with those two commands. `PERCH_RV_DIR` points at other artifacts
/// (`<dir>/<name>/funnel.json`).
fn artifact(name: &str) -> Option<Funnel> {
    let path = match std::env::var("PERCH_RV_DIR") {
        Ok(dir) => PathBuf::from(dir).join(name).join("funnel.json"),
        Err(_) => {
            let file = if name == "nom" { "nominal" } else { "200g" };
            PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                .join("tests/data")
                .join(format!("{file}.funnel.json"))
        }
    };
    match file::load(&path) {
        Ok(l) => Some(l.funnel),
        Err(e) => panic!("{name}: {e} (regenerate tests/data with perch funnel)"),
    }
}

/// Adjacent grid cells of R must share their end points, or a strip of R is never examined.
fn cell_gaps(p: &Prover<'_>) -> Vec<(usize, f64, f64)> {
    let n = p.settings().grid;
    let mut gaps = Vec::new();
    for j in 0..n - 1 {
        // Row index j: cell(j * n) has side j on axis 0; cell(j) has side j on axis 1.
        let a = p.cell(j * n)[0];
        let b = p.cell((j + 1) * n)[0];
        if a.hi() < b.lo() {
            gaps.push((j, a.hi(), b.lo()));
        }
        let a = p.cell(j)[1];
        let b = p.cell(j + 1)[1];
        if a.hi() < b.lo() {
            gaps.push((j, a.hi(), b.lo()));
        }
    }
    gaps
}

#[test]
fn grid_cells_tile_r_without_gaps_for_the_real_funnels() {
    for name in ["nom", "f200"] {
        let Some(f) = artifact(name) else { continue };
        let p = Prover::new(&f, Settings::default()).expect("prover");
        let gaps = cell_gaps(&p);
        assert!(
            gaps.is_empty(),
            "{name}: uncovered strips between cells: {gaps:?}"
        );
    }
}

/// For each proved real funnel, every membership-accepted state on a fine grid of z
/// perches in the f64 truth simulation.
#[test]
fn dense_simulation_of_the_real_funnels() {
    let n: usize = std::env::var("PERCH_RV_GRID")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(160);
    for name in ["nom", "f200"] {
        let Some(f) = artifact(name) else { continue };
        let report = proof::prove(&f, Settings::default());
        assert!(report.outcome.is_proved(), "{name}: {:?}", report.outcome);
        let af = f.data().header.airframe;
        let eq = model::equilibrium(&af).unwrap();
        let d = f.data();
        let r = report.radius;
        let (mut inside, mut perched) = (0usize, 0usize);
        let mut failures = Vec::new();
        for i in 0..=n {
            for k in 0..=n {
                let z = [
                    -r + 2.0 * r * i as f64 / n as f64,
                    -r + 2.0 * r * k as f64 / n as f64,
                ];
                let y = [
                    d.equilibrium[0] + d.scaling[0] * z[0],
                    d.equilibrium[1] + d.scaling[1] * z[1],
                ];
                let Some(x) = f.state_map().inverse(y) else {
                    continue;
                };
                if !f.inside(x) {
                    continue;
                }
                inside += 1;
                match sim::simulate(&af, &eq, x, &SimSettings::default(), |_, _| {}) {
                    sim::Outcome::Perched { .. } => perched += 1,
                    o => failures.push((x, o)),
                }
            }
        }
        eprintln!("{name}: R = {r:.3}, {inside} states inside on a {n}² grid, {perched} perched");
        assert!(inside > 100, "{name}: too few states inside ({inside})");
        assert!(
            failures.is_empty(),
            "{name}: {} of {inside} do not perch, e.g. {:?}",
            failures.len(),
            &failures[..failures.len().min(5)]
        );
    }
}

/// Sanity: the proof outcome of each real funnel.
#[test]
fn the_real_funnels_are_proved() {
    for name in ["nom", "f200"] {
        let Some(f) = artifact(name) else { continue };
        let r = proof::prove(&f, Settings::default());
        eprintln!(
            "{name}: {:?}, boxes {}, R {}, delta {}, b {}",
            r.outcome, r.boxes, r.radius, r.delta, r.local_half_width
        );
        assert!(matches!(r.outcome, Outcome::Proved));
    }
}
