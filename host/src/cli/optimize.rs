//! `perch optimize`: the design within bounds with the largest certified (or true) area,
//! written with its funnel artifact and picture, and the trace of evaluated designs as a
//! sweep.

use std::path::PathBuf;

use perch_shared::funnel::file::{self, Encoding, write_atomic};

use perch_shared::output_set::OutputSet;

use super::CliError;
use super::truth::{AirframeArgs, output_error};
use crate::funnel::pipeline;
use crate::sweep::optimize::{self, Objective, OptimizeSettings};
use crate::sweep::rows::{SpecRecord, SweepDir};
use crate::sweep::run::{airframe_of, design_settings};
use crate::sweep::spec::{self, Plan, Resolution, Shard, SweepSpec};

/// Arguments of `perch optimize`.
#[derive(Debug, clap::Args)]
pub struct OptimizeArgs {
    /// The base airframe (the search starts from its values where they are in bounds).
    #[command(flatten)]
    pub airframe: AirframeArgs,
    /// Bounds of one key (repeatable).
    #[arg(long, value_name = "KEY=LO:HI", required = true)]
    pub vary: Vec<String>,
    /// What to maximise.
    #[arg(long, value_enum, default_value_t = Objective::CertifiedArea)]
    pub objective: Objective,
    /// Most Nelder–Mead iterations.
    #[arg(long, default_value_t = 30)]
    pub max_iterations: u64,
    /// Stop when the simplex's areas agree to this standard deviation (deg²/s).
    #[arg(long, default_value_t = 2.0)]
    pub tolerance: f64,
    /// How finely each design is computed during the search (the best design's funnel is
    /// always written at this resolution too).
    #[arg(long, value_enum, default_value_t = Resolution::Full)]
    pub resolution: Resolution,
    /// Maximise F alone, without the proved basin (several times cheaper per design).
    #[arg(long)]
    pub no_basin: bool,
    /// Output directory (published whole, as `perch funnel`'s).
    #[arg(long, default_value = "out/optimize")]
    pub out: PathBuf,
}

/// The files of `perch optimize`'s output set.
pub const OPTIMIZE_FILES: &[&str] = &[
    "best.json",
    "funnel.json",
    "funnel.bin",
    "funnel.png",
    "funnel.svg",
    "sweep.csv",
    "sweep.jsonl",
    "sweep-spec.json",
    "sweep.png",
    "sweep.svg",
];

fn failed(e: impl ToString) -> CliError {
    CliError::Failed(e.to_string())
}

/// Runs `perch optimize`.
pub fn run(args: &OptimizeArgs) -> Result<(), CliError> {
    let base = args.airframe.resolve()?;
    let vary: Vec<spec::Range> = args
        .vary
        .iter()
        .map(|v| spec::parse_range(v))
        .collect::<Result<_, _>>()
        .map_err(|e| CliError::Input(e.to_string()))?;
    let check = SweepSpec {
        base,
        plan: Plan::Lhs {
            n: 1,
            seed: 0,
            vary: vary.clone(),
        },
        resolution: args.resolution,
        basin: !args.no_basin,
    };
    check
        .designs()
        .map_err(|e| CliError::Input(e.to_string()))?;
    if vary.iter().any(|r| r.lo >= r.hi) {
        return Err(CliError::Input("--vary needs LO < HI".into()));
    }
    if !(args.tolerance.is_finite() && args.tolerance >= 0.0) {
        return Err(CliError::Input(format!(
            "--tolerance must be a finite area ≥ 0 (deg²/s), got {}",
            args.tolerance
        )));
    }
    // The output directory is checked and locked before any work, and published whole.
    let set = OutputSet::prepare(&args.out, OPTIMIZE_FILES).map_err(output_error)?;
    let settings = OptimizeSettings {
        base,
        vary: vary.clone(),
        objective: args.objective,
        max_iterations: args.max_iterations,
        area_tolerance: args.tolerance,
        resolution: args.resolution,
        basin: !args.no_basin,
    };
    let started = std::time::Instant::now();
    let best = optimize::optimize(&settings).map_err(failed)?;
    let keys: Vec<String> = vary.iter().map(|r| r.key.clone()).collect();
    // The best design's funnel: kept from the search, or run now (true-area objective).
    let outcome = match best.outcome {
        Some(o) => o,
        None => pipeline::generate(
            &airframe_of(&base, &keys, &best.values),
            &design_settings(args.resolution, !args.no_basin),
            &|_, _, _| {},
        )
        .map_err(|e| failed(format!("the best design has no funnel: {e}")))?,
    };
    let wall_s = started.elapsed().as_secs_f64();

    // The trace as a sweep of the listed designs.
    let trace_spec = SweepSpec {
        base,
        plan: Plan::List {
            keys: keys.clone(),
            designs: best
                .trace
                .iter()
                .map(|r| keys.iter().map(|k| r.params[k]).collect())
                .collect(),
        },
        resolution: args.resolution,
        basin: !args.no_basin,
    };
    let dir = SweepDir::new(set.staging());
    let record = SpecRecord {
        spec: trace_spec.clone(),
        shard: Shard::ALL,
        settings: crate::sweep::run::settings_fingerprint(args.resolution, !args.no_basin),
    };
    write_atomic(
        &dir.spec_path(),
        &serde_json::to_vec_pretty(&record).map_err(failed)?,
    )
    .map_err(failed)?;
    dir.write_tables(&keys, &best.trace).map_err(failed)?;
    crate::sweep::plot::write_sweep_picture(&trace_spec, &best.trace, set.staging())
        .map_err(failed)?;
    for (name, enc) in [
        ("funnel.json", Encoding::Json),
        ("funnel.bin", Encoding::Binary),
    ] {
        file::save(&set.path(name), &outcome.funnel, enc).map_err(failed)?;
    }
    crate::funnel::plot::write_pictures(&outcome, &set.path("funnel.png"), &set.path("funnel.svg"))
        .map_err(failed)?;
    let summary = outcome.funnel.data().summary;
    let best_json = serde_json::json!({
        "objective": format!("{:?}", args.objective),
        "design": keys.iter().cloned().zip(best.values.iter().copied()).collect::<std::collections::BTreeMap<_, _>>(),
        "certified_area_deg2_s": summary.certified_area_deg2_s,
        "true_area_deg2_s": outcome.truth.area_deg2_per_s,
        "coverage": summary.coverage,
        "evaluations": best.trace.len(),
        "iterations": best.iterations,
        "termination": best.termination,
    });
    write_atomic(
        &set.path("best.json"),
        &serde_json::to_vec_pretty(&best_json).map_err(failed)?,
    )
    .map_err(failed)?;
    set.publish().map_err(output_error)?;

    let search = format!(
        "{} designs in {} iterations, {wall_s:.1} s ({})",
        best.trace.len(),
        best.iterations,
        best.termination
    );
    print_best(args, &keys, &best.values, &outcome, &search);
    Ok(())
}

/// The lines `perch optimize` prints: the best design, its areas, the search, the files.
fn print_best(
    args: &OptimizeArgs,
    keys: &[String],
    values: &[f64],
    outcome: &pipeline::FunnelOutcome,
    search: &str,
) {
    let summary = outcome.funnel.data().summary;
    println!("best design ({:?}, Nelder–Mead)", args.objective);
    for (k, v) in keys.iter().zip(values) {
        println!("  {k:<22} {v}");
    }
    println!(
        "  certified area         {:.1} deg²/s",
        summary.certified_area_deg2_s
    );
    println!(
        "  true area              {:.1} deg²/s",
        outcome.truth.area_deg2_per_s
    );
    println!(
        "  coverage               {:.1} %",
        100.0 * summary.coverage.unwrap_or(0.0)
    );
    println!("  search                 {search}");
    println!(
        "  wrote                  {}/{{best.json,funnel.json,funnel.bin,funnel.png,funnel.svg,sweep.csv,sweep.jsonl,sweep.png}}",
        args.out.display()
    );
}
