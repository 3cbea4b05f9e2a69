//! The proof on the true dynamics driven on the host: `perch_shared::proof` over its grid
//! cells in parallel (rayon), timed, and its outcome told in the state's own units.
//!
//! Uses only `perch_shared` (the artifact and the prover), never the synthesis code, so
//! `perch verify` audits an artifact independently of how it was made. Decides nothing
//! itself: every "proved" comes from the shared prover.

use std::time::Instant;

use perch_shared::funnel::Funnel;
use perch_shared::model::RAD_PER_DEG;
use perch_shared::proof::{Outcome, ProofReport, Prover, Settings};
use rayon::prelude::*;

/// A proof and its wall time.
#[derive(Debug, Clone, Copy)]
pub struct TimedProof {
    /// The prover's report.
    pub report: ProofReport,
    /// Wall time (s).
    pub time_s: f64,
}

/// Proves `funnel` with the default settings, grid cells in parallel.
pub fn prove(funnel: &Funnel) -> TimedProof {
    prove_in_batches(funnel, false)
}

/// Cells proved together by [`prove_until_failure`] before it looks for a failure.
const CELLS_PER_BATCH: usize = 24;

/// Like [`prove`], but stops after the first batch of cells (in index order) that holds a
/// failing cell. The outcome is the same as [`prove`]'s: the report names the first failing
/// cell in index order, and every cell before it is in this or an earlier batch. Only the
/// box count and smallest box of a failed proof are smaller (the cells after the batch are
/// not searched); a proved report is [`prove`]'s exactly. For the level search, where most
/// failed attempts are only needed for their counterexample.
pub fn prove_until_failure(funnel: &Funnel) -> TimedProof {
    prove_in_batches(funnel, true)
}

/// The grid's cells in parallel: all in one batch, or with `stop_at_failure` in batches of
/// [`CELLS_PER_BATCH`] in index order until one holds a failing cell.
fn prove_in_batches(funnel: &Funnel, stop_at_failure: bool) -> TimedProof {
    let t0 = Instant::now();
    let settings = Settings::default();
    let report = match Prover::new(funnel, settings) {
        Err(report) => report,
        Ok(prover) => {
            let n = prover.n_cells();
            let batch = if stop_at_failure {
                CELLS_PER_BATCH
            } else {
                n.max(1)
            };
            let mut results = Vec::with_capacity(n);
            for start in (0..n).step_by(batch) {
                let cells: Vec<_> = (start..(start + batch).min(n))
                    .into_par_iter()
                    .map(|i| prover.prove_cell(i, settings.max_boxes))
                    .collect();
                let failed = stop_at_failure && cells.iter().any(|r| !r.end.is_proved());
                results.extend(cells);
                if failed {
                    break;
                }
            }
            prover.report(results)
        }
    };
    TimedProof {
        report,
        time_s: t0.elapsed().as_secs_f64(),
    }
}

/// The state (q_A °, q̇_A °/s) at the normalised point z of `funnel`, if z names one.
pub fn state_deg(funnel: &Funnel, z: [f64; 2]) -> Option<[f64; 2]> {
    let d = funnel.data();
    let y = [
        d.equilibrium[0] + d.scaling[0] * z[0],
        d.equilibrium[1] + d.scaling[1] * z[1],
    ];
    funnel
        .state_map()
        .inverse(y)
        .map(|x| [x[0] / RAD_PER_DEG, x[1] / RAD_PER_DEG])
}

/// One line on the outcome: "proved", or the condition, the box and the point.
pub fn describe(funnel: &Funnel, outcome: &Outcome) -> String {
    let at = |z: [f64; 2]| match state_deg(funnel, z) {
        Some([q, r]) => format!("q_A = {q:.6}°, q̇_A = {r:.6}°/s"),
        None => "no state of the modelled branch".to_string(),
    };
    match outcome {
        Outcome::Proved => "proved".to_string(),
        Outcome::Refuted {
            condition,
            zbox,
            point,
            value,
        } => format!(
            "refuted: {condition} fails at z = ({:.9}, {:.9}) ({}), value {value:.6e}, in the box z1 ∈ [{:.9}, {:.9}], z2 ∈ [{:.9}, {:.9}]",
            point[0],
            point[1],
            at(*point),
            zbox[0][0],
            zbox[0][1],
            zbox[1][0],
            zbox[1][1]
        ),
        Outcome::Undecided { condition, zbox } => format!(
            "undecided: {condition} not decided on the box z1 ∈ [{:.9}, {:.9}], z2 ∈ [{:.9}, {:.9}] (near {})",
            zbox[0][0],
            zbox[0][1],
            zbox[1][0],
            zbox[1][1],
            at([
                0.5 * (zbox[0][0] + zbox[0][1]),
                0.5 * (zbox[1][0] + zbox[1][1])
            ])
        ),
    }
}

/// What re-proving an artifact's basin found.
#[derive(Debug, Clone)]
pub struct BasinCheck {
    /// Cells re-proved.
    pub cells: usize,
    /// The first cell (in the artifact's order) whose flow could not be shown to reach F or
    /// an earlier round's cells safely, with how its integration ended.
    pub failed: Option<(
        perch_shared::basin::BasinCell,
        perch_shared::basin::CellOutcome,
    )>,
    /// Wall time (s).
    pub time_s: f64,
}

/// Re-proves every cell of `funnel`'s basin with `perch_shared::basin::prove_cell` against
/// F and the cells of earlier rounds, with the settings the artifact records (the horizon
/// in full): independently of the synthesis, in parallel over the cells.
pub fn verify_basin(funnel: &Funnel) -> BasinCheck {
    use perch_shared::basin::{RankedTarget, prove_cell};
    let start = Instant::now();
    let data = funnel.data();
    let b = &data.basin;
    let n = b.fine_per_axis() as usize;
    let mut ranks = vec![u8::MAX; n * n];
    b.fill_ranks(&mut ranks);
    let sys = perch_shared::flow::System {
        airframe: &data.header.airframe,
        coordinates: data.coordinates,
        y0: data.equilibrium,
        d: data.scaling,
    };
    let inside = perch_shared::proof::InsideFunnel::new(funnel);
    let settings = b.record.settings;
    let failed = b
        .cells
        .par_iter()
        .map(|c| {
            let target = RankedTarget {
                funnel: inside,
                grid: b,
                ranks: &ranks,
                round: c.round,
            };
            let o = prove_cell(&sys, &target, &b.cell_box(c), &settings, settings.horizon_s);
            (*c, o)
        })
        .find_first(|(_, o)| !o.is_reached());
    BasinCheck {
        cells: b.cells.len(),
        failed,
        time_s: start.elapsed().as_secs_f64(),
    }
}
