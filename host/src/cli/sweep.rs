//! `perch sweep`: many designs through the funnel pipeline (grid, Latin hypercube or a TOML
//! spec), resumable and shardable; `perch sweep merge`: shard directories into one sweep.

use std::path::PathBuf;

use indicatif::{ProgressBar, ProgressStyle};

use super::CliError;
use super::truth::AirframeArgs;
use crate::airframe;
use crate::sweep::merge;
use crate::sweep::run::{self, RunOptions};
use crate::sweep::spec::{self, Plan, Resolution, Shard, SpecFile, SweepSpec};

/// Arguments of `perch sweep`.
#[derive(Debug, clap::Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct SweepArgs {
    /// `merge`: shard directories into one sweep.
    #[command(subcommand)]
    pub command: Option<SweepCommand>,
    /// The base airframe every design starts from.
    #[command(flatten)]
    pub airframe: AirframeArgs,
    /// A TOML sweep file (`[[grid]]` axes or an `[lhs]` table; see the README).
    #[arg(long, value_name = "FILE", conflicts_with_all = ["grid", "lhs"])]
    pub spec: Option<PathBuf>,
    /// A grid axis (repeatable, full factorial; first axis slowest); `:log` spaces it
    /// geometrically.
    #[arg(long, value_name = "KEY=LO:HI:N[:log]")]
    pub grid: Vec<String>,
    /// A Latin hypercube of N designs over the `--vary` ranges.
    #[arg(long, value_name = "N", requires = "vary", conflicts_with = "grid")]
    pub lhs: Option<usize>,
    /// A range of the Latin hypercube (repeatable).
    #[arg(long, value_name = "KEY=LO:HI")]
    pub vary: Vec<String>,
    /// Seed of the Latin hypercube.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// How finely each design is computed (default full: `perch funnel`'s settings).
    #[arg(long, value_enum)]
    pub resolution: Option<Resolution>,
    /// Certify F alone, without the proved basin (several times cheaper per design; the
    /// certified area is then F's).
    #[arg(long)]
    pub no_basin: bool,
    /// Output directory (a sweep restarted with the same command and directory resumes).
    #[arg(long, default_value = "out/sweep")]
    pub out: PathBuf,
    /// Run only the I-th of N slices (designs with index ≡ I mod N). Inside a Slurm job
    /// array, without this flag, the slice comes from SLURM_ARRAY_TASK_ID/MIN/MAX (or COUNT).
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    /// Also write each certified design's artifact under DIR/funnels/design-NNNNN/.
    #[arg(long)]
    pub keep_funnels: bool,
}

/// Subcommands of `perch sweep`.
#[derive(Debug, clap::Subcommand)]
pub enum SweepCommand {
    /// Merge shard directories of one sweep into one sweep.csv and picture.
    Merge(MergeArgs),
}

/// Arguments of `perch sweep merge`.
#[derive(Debug, clap::Args)]
pub struct MergeArgs {
    /// The shard directories.
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// Output directory of the merged sweep.
    #[arg(long, default_value = "out/sweep")]
    pub out: PathBuf,
}

fn input(e: impl ToString) -> CliError {
    CliError::Input(e.to_string())
}

/// The sweep these arguments describe.
pub fn build_spec(args: &SweepArgs) -> Result<SweepSpec, CliError> {
    let (file, mut sets, plan, resolution) = if let Some(path) = &args.spec {
        let text = perch_shared::input::read_text_bounded(
            path,
            perch_shared::input::TEXT_MAX_BYTES,
            "sweep file",
        )
        .map_err(input)?;
        let f: SpecFile = spec::parse_spec_file(&text)
            .map_err(|e| input(format!("{} is not a sweep file: {e}", path.display())))?;
        let sets: Vec<String> = f.set.iter().map(|(k, v)| format!("{k}={v}")).collect();
        let plan = f
            .plan()
            .map_err(|e| input(format!("{}: {e}", path.display())))?;
        (
            f.airframe.or(args.airframe.airframe.clone()),
            sets,
            plan,
            f.resolution,
        )
    } else {
        let plan = match args.lhs {
            Some(n) => Plan::Lhs {
                n,
                seed: args.seed,
                vary: args
                    .vary
                    .iter()
                    .map(|v| spec::parse_range(v))
                    .collect::<Result<_, _>>()
                    .map_err(input)?,
            },
            None => Plan::Grid(
                args.grid
                    .iter()
                    .map(|g| spec::parse_axis(g))
                    .collect::<Result<_, _>>()
                    .map_err(input)?,
            ),
        };
        (args.airframe.airframe.clone(), Vec::new(), plan, None)
    };
    sets.extend(args.airframe.set.iter().cloned());
    let base = airframe::resolve(file.as_deref(), &sets).map_err(input)?;
    let spec = SweepSpec {
        base,
        plan,
        resolution: args.resolution.or(resolution).unwrap_or_default(),
        basin: !args.no_basin,
    };
    spec.check().map_err(input)?;
    Ok(spec)
}

/// The shard: `--shard`, else a Slurm array task's, else the whole sweep.
fn shard(args: &SweepArgs) -> Result<Shard, CliError> {
    match &args.shard {
        Some(s) => Shard::parse(s).map_err(input),
        None => Ok(Shard::from_slurm_env(|k| std::env::var(k).ok())
            .map_err(input)?
            .unwrap_or(Shard::ALL)),
    }
}

/// A progress bar with ETA on stderr (hidden when stderr is not a terminal).
fn sweep_bar() -> ProgressBar {
    let bar = ProgressBar::new(0);
    if let Ok(style) =
        ProgressStyle::with_template("designs [{bar:40}] {pos}/{len} {elapsed} eta {eta}")
    {
        bar.set_style(style.progress_chars("=> "));
    }
    bar
}

/// Runs `perch sweep` (or `perch sweep merge`).
pub fn run(args: &SweepArgs) -> Result<(), CliError> {
    if let Some(SweepCommand::Merge(m)) = &args.command {
        return run_merge(m);
    }
    let spec = build_spec(args)?;
    let designs = spec.designs().map_err(input)?;
    let shard = shard(args)?;
    let options = RunOptions {
        out: args.out.clone(),
        shard,
        keep_funnels: args.keep_funnels,
    };
    let bar = sweep_bar();
    let progress = |done: usize, total: usize| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    };
    let result = run::run_sweep(&spec, &designs, &options, &progress);
    bar.finish_and_clear();
    let s = result.map_err(|e| {
        // Another sweep's directory, a journal not of this sweep, a busy or foreign --out:
        // the user's mistake, not a failed computation.
        if e.is_input() {
            CliError::Input(e.to_string())
        } else {
            CliError::Failed(e.to_string())
        }
    })?;
    let failed = s.rows.iter().filter(|r| r.failed_in.is_some()).count();
    println!(
        "sweep of {} designs{} ({} varied: {})",
        spec.len(),
        if shard.count > 1 {
            format!(", shard {}/{}", shard.index, shard.count)
        } else {
            String::new()
        },
        spec.keys().len(),
        spec.keys().join(", ")
    );
    println!(
        "  designs          {} in this directory: {} run now, {} resumed from the journal, {failed} failed",
        s.rows.len(),
        s.ran,
        s.resumed
    );
    if s.ran > 0 {
        println!(
            "  time             {:.1} s wall for {} designs: {:.2} designs/s, {:.2} s per design",
            s.wall_s,
            s.ran,
            s.ran as f64 / s.wall_s,
            s.wall_s / s.ran as f64
        );
    }
    if let Some(best) = s
        .rows
        .iter()
        .filter(|r| r.certified_area_deg2_s.is_some())
        .max_by(|a, b| {
            a.certified_area_deg2_s
                .unwrap_or(0.0)
                .total_cmp(&b.certified_area_deg2_s.unwrap_or(0.0))
        })
    {
        println!(
            "  best certified   {:.1} deg²/s (true {:.1}) at design {}: {}",
            best.certified_area_deg2_s.unwrap_or(0.0),
            best.true_area_deg2_s.unwrap_or(0.0),
            best.design,
            best.params
                .iter()
                .map(|(k, v)| format!("{k}={v}"))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    println!(
        "  wrote            {}/{{sweep.csv,sweep.jsonl,sweep-spec.json,sweep.png,sweep.svg}}",
        args.out.display()
    );
    Ok(())
}

fn run_merge(m: &MergeArgs) -> Result<(), CliError> {
    let (spec, rows) = merge::merge(&m.dirs, &m.out).map_err(|e| {
        if e.is_input() {
            CliError::Input(e.to_string())
        } else {
            CliError::Failed(e.to_string())
        }
    })?;
    println!(
        "merged {} shard directories: {} of {} designs",
        m.dirs.len(),
        rows.len(),
        spec.len()
    );
    println!(
        "  wrote            {}/{{sweep.csv,sweep.jsonl,sweep-spec.json,sweep.png,sweep.svg}}",
        m.out.display()
    );
    Ok(())
}
