//! Running a sweep: each design through the funnel pipeline (truth, funnel, proof), rayon
//! over designs, each finished design appended to the journal at once, then the sorted
//! tables and the picture.
//!
//! A design that fails is a row with the phase and the reason, never an abort. A resumed
//! sweep runs only the designs its journal lacks. Never writes a row for a design it did not
//! finish, and never touches another shard's designs.

use std::collections::BTreeSet;
use std::path::PathBuf;
use std::sync::Mutex;
use std::time::Instant;

use clap::ValueEnum as _;
use perch_shared::funnel::file::{self, Encoding};
use perch_shared::model::Airframe;
use perch_shared::sim::SimSettings;
use rayon::prelude::*;

use super::rows::{
    FunnelKind, Journal, Phase, Proof, Row, RowTimes, RowsError, SWEEP_DIRS, SWEEP_FILES,
    SpecRecord, SweepDir,
};
use super::spec::{Design, Resolution, Shard, SweepSpec};
use crate::basin::BasinSettings;
use crate::funnel::barrier::BarrierSettings;
use crate::funnel::pipeline::{
    self, CoordinateChoice, FunnelOutcome, FunnelSettings, PipelineError,
};
use crate::funnel::proved::LevelSearch;
use crate::roa::AlgorithmSettings;
use crate::truth::TruthSettings;
use perch_shared::basin::CellSettings;
use perch_shared::output_set::{LockedDir, OutputError};

/// The pipeline settings of a resolution.
///
/// `Full` is `perch funnel`'s. `Fast` keeps its Taylor model, Algorithm 2 and prover, and
/// trims steps whose outcome is only area, never soundness (the proof on the true dynamics
/// still decides every row):
/// - the coordinates [`CoordinateChoice::LegFirst`]: the leg angle, and the pitch only where
///   the leg angle covers less than 80 % of the true ROA and the true ROA comes within 2.5° of
///   the straight leg (both are tried where either could win by much; one after the other, as
///   a sweep's designs already fill the cores);
/// - the sampled validation, the pre-filter before the proof, on a 200 × 200 grid instead of
///   300 × 300;
/// - the extrapolated alternation (from its 5th iteration the multiplier step is first tried
///   one V-step further on; `roa::algorithm2`), capped at 30 iterations instead of 40;
/// - the proof's level search stops refining once the bracket is under 2 % of the proved
///   level instead of 0.5 %;
/// - the barrier-fitting LP summed rather than averaged over its samples (the same optimum,
///   better scaled: fewer interior-point iterations), without iterative refinement, to 1e-6
///   instead of 1e-8 (the fine-grid check and shift, not the LP's optimum, make a barrier
///   conservative);
/// - a cheaper truth: a 32 × 32 base grid (instead of 64 × 64; refined up to 8 levels, so its
///   finest possible cell is the full truth's, but it converges at the same level as the full
///   one, so its finest cells are then twice as wide), and the integrator at relative
///   tolerance 1e-6 and absolute 1e-8 (instead of 1e-8 and 1e-10). Measured on a 5 × 5
///   stiffness × damping grid over the README sweep's ranges: 4.9× less truth time, true areas within 0.26 % of the full truth
///   (its own convergence tolerance is 0.5 %). The truth's cells also fix the region and
///   referee the validation, so certified areas move more: −1.1 % summed over those designs,
///   single designs by −26 % to +15 % (the alternation is sensitive to its start;
///   `docs/funnel.md`).
///
/// - the basin on a coarser grid: 256 × 256 fine cells instead of 512 × 512, first cells of
///   16 × 16 of them (so four passes bring a cell to the smallest size, against five), a 3 s
///   horizon instead of 6 (`docs/basin.md` has what each costs).
///
/// Both certify F ∪ basin, and keep F's own area in the row.
///
/// The README reports what `Fast` saves and costs, measured.
pub fn funnel_settings(resolution: Resolution) -> FunnelSettings {
    let full = FunnelSettings::default();
    match resolution {
        Resolution::Full => full,
        Resolution::Fast => FunnelSettings {
            coordinates: CoordinateChoice::LegFirst,
            validation_grid: 200,
            // Measured on a 6 × 6 stiffness × damping grid over the README sweep's ranges,
            // both coordinates certified: the summed certified area rose 10 % (the
            // high-damping designs that crawled to the cap of 40) for 3 % more SDPs, and no
            // design lost more than 3 %.
            algorithm: AlgorithmSettings {
                extrapolation: 1.0,
                max_iterations: 30,
                ..full.algorithm.clone()
            },
            proof_search: LevelSearch {
                refine_tolerance: 0.02,
                ..full.proof_search
            },
            barriers: BarrierSettings {
                lp_tolerance: 1e-6,
                lp_iterative_refinement: false,
                lp_mean_loss: false,
                ..full.barriers
            },
            truth: TruthSettings {
                base_cells: 32,
                max_levels: 8,
                sim: SimSettings {
                    rel_tol: 1e-6,
                    abs_tol: 1e-8,
                    ..full.truth.sim
                },
                ..full.truth
            },
            basin: Some(fast_basin()),
            ..full
        },
    }
}

/// The pipeline settings of a sweep's designs: `resolution`'s, without the basin when
/// `basin` is false (F alone: `perch sweep --no-basin`).
pub fn design_settings(resolution: Resolution, basin: bool) -> FunnelSettings {
    let mut settings = funnel_settings(resolution);
    if !basin {
        settings.basin = None;
    }
    settings
}

/// The fast resolution's basin (see [`funnel_settings`]).
fn fast_basin() -> BasinSettings {
    let full = BasinSettings::default();
    BasinSettings {
        depth: 8,
        coarse_log2: 4,
        // Enough for a coarse cell to be split down to the smallest (16 → 8 → 4 → 2 fine
        // cells): see `BasinSettings::max_passes`.
        max_passes: 4,
        cell: CellSettings {
            horizon_s: 3.0,
            ..full.cell
        },
        ..full
    }
}

/// A short fingerprint of the pipeline settings `resolution` (with or without the basin)
/// stands for in this build: the first 8 bytes of the SHA-256 of their debug form, in hex,
/// after `resolution`'s name. Kept in `sweep-spec.json`, so that rows computed with other
/// settings are never resumed or merged into this build's sweep.
pub fn settings_fingerprint(resolution: Resolution, basin: bool) -> String {
    let text = format!("{:?}", design_settings(resolution, basin));
    let digest = perch_shared::funnel::signature::digest(text.as_bytes());
    let hex: String = digest.iter().take(8).map(|b| format!("{b:02x}")).collect();
    let name = resolution
        .to_possible_value()
        .map_or_else(String::new, |v| v.get_name().to_string());
    format!("{name}-{hex}")
}

/// The proof state of a certified funnel: the pipeline writes only proved funnels (a funnel
/// it cannot prove is a [`PipelineError::NotProved`]), so every outcome is proved.
fn proof_of(_outcome: &FunnelOutcome) -> Proof {
    Proof::Yes
}

/// One design through the pipeline: its row, and its outcome when a funnel was certified.
pub fn run_design(
    spec_keys: &[String],
    design: &Design,
    settings: &FunnelSettings,
) -> (Row, Option<FunnelOutcome>) {
    let started = Instant::now();
    let params = spec_keys
        .iter()
        .cloned()
        .zip(design.values.iter().copied())
        .collect();
    let result = pipeline::generate_noting_truth(&design.airframe, settings, &|_, _, _| {});
    let total_s = started.elapsed().as_secs_f64();
    match result {
        Ok(o) => {
            let s = o.funnel.data().summary;
            let truth_s = o.times.truth_s;
            let proof_s = o.proof.total_time_s;
            let row = Row {
                design: design.index,
                params,
                true_area_deg2_s: Some(o.truth.area_deg2_per_s),
                certified_area_deg2_s: Some(s.certified_area_deg2_s),
                funnel_area_deg2_s: Some(s.funnel_area_deg2_s),
                funnel_kind: Some(if o.core.is_some() {
                    FunnelKind::QuadraticCore
                } else {
                    FunnelKind::Polynomial
                }),
                coverage: s.coverage,
                coordinates: Some(o.funnel.data().coordinates),
                proved: proof_of(&o),
                failed_in: None,
                reason: None,
                times: RowTimes {
                    truth_s,
                    funnel_s: (total_s - truth_s - proof_s).max(0.0),
                    proof_s,
                    total_s,
                },
            };
            (row, Some(o))
        }
        Err(pipeline::Failed {
            error: e,
            true_area_deg2_s: true_area,
        }) => {
            let (failed_in, proved) = match &e {
                PipelineError::Truth(_) => (Phase::Truth, Proof::NotRun),
                PipelineError::NotProved(_) => (Phase::Proof, Proof::No),
                _ => (Phase::Funnel, Proof::NotRun),
            };
            let row = Row {
                design: design.index,
                params,
                true_area_deg2_s: true_area,
                certified_area_deg2_s: None,
                funnel_area_deg2_s: None,
                funnel_kind: None,
                coverage: None,
                coordinates: None,
                proved,
                failed_in: Some(failed_in),
                reason: Some(e.to_string()),
                times: RowTimes {
                    truth_s: 0.0,
                    funnel_s: total_s,
                    proof_s: 0.0,
                    total_s,
                },
            };
            (row, None)
        }
    }
}

/// Options of one sweep run.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Output directory.
    pub out: PathBuf,
    /// Which designs.
    pub shard: Shard,
    /// Also write each certified design's artifact under `funnels/design-NNNNN/`.
    pub keep_funnels: bool,
}

/// What a sweep run did.
#[derive(Debug, Clone)]
pub struct RunSummary {
    /// This shard's rows, sorted by design (resumed ones included).
    pub rows: Vec<Row>,
    /// Designs run by this process.
    pub ran: usize,
    /// Designs found done in the journal.
    pub resumed: usize,
    /// Wall time of this process' designs (s).
    pub wall_s: f64,
}

/// Why a sweep could not run.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The output directory.
    #[error(transparent)]
    Rows(#[from] RowsError),
    /// A design's artifact could not be written.
    #[error("{0}")]
    Artifact(String),
    /// The picture.
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
    /// The output directory is unusable or held by another run.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// The designs' threads could not be started.
    #[error("{0}")]
    Threads(String),
}

impl RunError {
    /// True for errors of the user's input (exit status 2).
    pub fn is_input(&self) -> bool {
        match self {
            RunError::Rows(e) => e.is_input(),
            RunError::Output(e) => e.is_input(),
            _ => false,
        }
    }
}

/// Runs this shard's designs of `spec` not yet in the journal of `options.out`; `progress` is
/// told (done, total) after each design.
pub fn run_sweep(
    spec: &SweepSpec,
    designs: &[Design],
    options: &RunOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<RunSummary, RunError> {
    // One run per directory, and never into a directory of other files (`shared::output_set`).
    let _lock = LockedDir::take(&options.out, SWEEP_FILES, SWEEP_DIRS)?;
    let dir = SweepDir::new(&options.out);
    let record = SpecRecord {
        spec: spec.clone(),
        shard: options.shard,
        settings: settings_fingerprint(spec.resolution, spec.basin),
    };
    let done_rows = dir.open(&record)?;
    let done: BTreeSet<usize> = done_rows.iter().map(|r| r.design).collect();
    let todo: Vec<&Design> = designs
        .iter()
        .filter(|d| options.shard.contains(d.index) && !done.contains(&d.index))
        .collect();
    let keys = spec.keys();
    let settings = design_settings(spec.resolution, spec.basin);
    let journal = Mutex::new(Journal::open(&dir)?);
    let rows = Mutex::new(done_rows);
    let total = todo.len();
    let finished = std::sync::atomic::AtomicUsize::new(0);
    let started = Instant::now();
    let pool = pipeline::pipeline_pool().map_err(|e| RunError::Threads(e.to_string()))?;
    pool.install(|| {
        todo.par_iter().try_for_each(|d| -> Result<(), RunError> {
            let (row, outcome) = run_design(&keys, d, &settings);
            if let (true, Some(o)) = (options.keep_funnels, &outcome) {
                let at = options
                    .out
                    .join("funnels")
                    .join(format!("design-{:05}", d.index));
                for (name, enc) in [
                    ("funnel.json", Encoding::Json),
                    ("funnel.bin", Encoding::Binary),
                ] {
                    file::save(&at.join(name), &o.funnel, enc)
                        .map_err(|e| RunError::Artifact(e.to_string()))?;
                }
            }
            journal
                .lock()
                .map_err(|_| RunError::Artifact("journal lock poisoned".into()))?
                .append(&row)?;
            rows.lock()
                .map_err(|_| RunError::Artifact("rows lock poisoned".into()))?
                .push(row);
            let n = finished.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            progress(n, total);
            Ok(())
        })
    })?;
    let wall_s = started.elapsed().as_secs_f64();
    let mut rows = rows
        .into_inner()
        .map_err(|_| RunError::Artifact("rows lock poisoned".into()))?;
    rows.sort_by_key(|r| r.design);
    dir.write_tables(&keys, &rows)?;
    super::plot::write_sweep_picture(spec, &rows, &options.out)?;
    Ok(RunSummary {
        ran: total,
        resumed: done.len(),
        rows,
        wall_s,
    })
}

/// The airframe of a design's values over `base` (for `perch optimize`'s best design).
pub fn airframe_of(base: &Airframe, keys: &[String], values: &[f64]) -> Airframe {
    let mut af = *base;
    for (k, v) in keys.iter().zip(values) {
        if let Some(f) = perch_shared::model::AirframeField::by_key(k) {
            f.set_user_value(&mut af, *v);
        }
    }
    af
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `fast` must keep the search of `full`: the same Algorithm 2 but for its extrapolation
    /// and lower cap, and the same Taylor order (compared through `Debug`, field by field
    /// exactly), the same coordinate systems tried (the leg angle first, then the pitch where
    /// it is needed), and the same truth but for its base grid and integrator tolerances,
    /// with the same finest possible cell.
    #[test]
    fn fast_keeps_the_algorithm_of_full_and_its_truth_but_for_grid_and_tolerance() {
        let (full, fast) = (
            funnel_settings(Resolution::Full),
            funnel_settings(Resolution::Fast),
        );
        let expected = TruthSettings {
            base_cells: fast.truth.base_cells,
            max_levels: fast.truth.max_levels,
            sim: SimSettings {
                rel_tol: fast.truth.sim.rel_tol,
                abs_tol: fast.truth.sim.abs_tol,
                ..full.truth.sim
            },
            ..full.truth.clone()
        };
        assert_eq!(format!("{expected:?}"), format!("{:?}", fast.truth));
        assert_eq!(
            fast.truth.base_cells << fast.truth.max_levels,
            full.truth.base_cells << full.truth.max_levels
        );
        assert!(fast.truth.sim.rel_tol > full.truth.sim.rel_tol);
        let expected = AlgorithmSettings {
            extrapolation: fast.algorithm.extrapolation,
            max_iterations: fast.algorithm.max_iterations,
            ..full.algorithm.clone()
        };
        assert_eq!(format!("{expected:?}"), format!("{:?}", fast.algorithm));
        assert_eq!(
            full.algorithm.extrapolation, 0.0,
            "perch funnel does not extrapolate"
        );
        assert!(fast.algorithm.extrapolation > 0.0);
        assert!(fast.algorithm.max_iterations < full.algorithm.max_iterations);
        assert_eq!(full.coordinates, CoordinateChoice::Both);
        assert_eq!(fast.coordinates, CoordinateChoice::LegFirst);
        assert_eq!(full.taylor_order, fast.taylor_order);
        assert_eq!(
            format!("{:?}", full),
            format!("{:?}", FunnelSettings::default()),
            "full is perch funnel's settings"
        );
        // Both build a basin; the fast one on a coarser grid with a shorter horizon, the way
        // each cell is proved otherwise the same.
        let (bf, bs) = (full.basin.unwrap(), fast.basin.unwrap());
        assert!(bs.depth < bf.depth && bs.coarse_log2 < bf.coarse_log2);
        // Each has the passes to split a coarse cell down to the smallest.
        for b in [bf, bs] {
            assert_eq!(
                b.max_passes,
                usize::from(b.coarse_log2 - b.min_cell_log2) + 1
            );
        }
        assert!(bs.cell.horizon_s < bf.cell.horizon_s);
        assert_eq!(bs.cell.max_step_s, bf.cell.max_step_s);
        assert_eq!(bs.cell.step_norm, bf.cell.step_norm);
        assert!(full.quadratic_core && fast.quadratic_core);
        assert!(fast.validation_grid < full.validation_grid);
    }

    /// The fingerprint names the resolution, differs between them and with the basin off,
    /// and is the same on every call (the settings' debug form is deterministic).
    #[test]
    fn settings_fingerprints_tell_the_resolutions_apart() {
        let (full, fast) = (
            settings_fingerprint(Resolution::Full, true),
            settings_fingerprint(Resolution::Fast, true),
        );
        assert!(
            full.starts_with("full-") && fast.starts_with("fast-"),
            "{full} {fast}"
        );
        assert_eq!(full.len(), "full-".len() + 16);
        assert_ne!(full[5..], fast[5..]);
        assert_eq!(fast, settings_fingerprint(Resolution::Fast, true));
        assert_ne!(fast, settings_fingerprint(Resolution::Fast, false));
        assert!(design_settings(Resolution::Fast, false).basin.is_none());
    }
}
