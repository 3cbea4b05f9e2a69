//! `perch truth`: the true region of attraction of an airframe, by simulation.

use std::path::PathBuf;

use indicatif::{ProgressBar, ProgressStyle};

use super::CliError;
use crate::airframe;
use crate::truth::{self, TruthSettings};
use perch_shared::output_set::{OutputError, OutputSet};

/// Which airframe: the built-in nominal one, a TOML file, and `--set` overrides.
#[derive(Debug, Clone, clap::Args)]
pub struct AirframeArgs {
    /// TOML airframe file (flat table with the same keys as --set).
    #[arg(long, value_name = "FILE")]
    pub airframe: Option<PathBuf>,
    /// Override one parameter (repeatable); the help lists the keys of the airframe table.
    #[arg(long = "set", value_name = "KEY=VALUE", help = airframe::set_help())]
    pub set: Vec<String>,
}

impl AirframeArgs {
    /// The airframe these arguments describe, or an input error.
    pub fn resolve(&self) -> Result<perch_shared::model::Airframe, CliError> {
        airframe::resolve(self.airframe.as_deref(), &self.set)
            .map_err(|e| CliError::Input(e.to_string()))
    }
}

/// Arguments of `perch truth`.
#[derive(Debug, clap::Args)]
pub struct TruthArgs {
    /// The airframe.
    #[command(flatten)]
    pub airframe: AirframeArgs,
    /// Output directory.
    #[arg(long, default_value = "out/truth")]
    pub out: PathBuf,
    /// Base grid cells per axis.
    #[arg(long, default_value_t = 64)]
    pub base_cells: usize,
    /// Convergence tolerance on the area between refinement levels (fraction).
    #[arg(long, default_value_t = 0.005)]
    pub tolerance: f64,
}

/// A progress bar on stderr (hidden when stderr is not a terminal).
pub fn progress_bar() -> ProgressBar {
    let bar = ProgressBar::new(0);
    if let Ok(style) = ProgressStyle::with_template("{msg:>12} [{bar:40}] {pos}/{len}") {
        bar.set_style(style.progress_chars("=> "));
    }
    bar
}

/// An output-set error as the exit status it maps to: 2 for the user's `--out` (a file, a
/// foreign directory, another run's lock), 1 for failed I/O.
pub fn output_error(e: OutputError) -> CliError {
    if e.is_input() {
        CliError::Input(e.to_string())
    } else {
        CliError::Failed(e.to_string())
    }
}

/// Runs `perch truth`.
pub fn run(args: &TruthArgs) -> Result<(), CliError> {
    let af = args.airframe.resolve()?;
    if !(args.tolerance.is_finite() && args.tolerance > 0.0 && args.tolerance < 1.0) {
        return Err(CliError::Input("--tolerance must be in (0, 1)".into()));
    }
    // the output directory is checked and locked before any work
    let set = OutputSet::prepare(&args.out, truth::report::FILES).map_err(output_error)?;
    let settings = TruthSettings {
        base_cells: args.base_cells,
        rel_tolerance: args.tolerance,
        ..TruthSettings::default()
    };
    let bar = progress_bar();
    let on_progress = |done: usize, total: usize, level: u32| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
        bar.set_message(format!("level {level}"));
    };
    let started = std::time::Instant::now();
    let result = truth::compute(&af, &settings, &on_progress);
    bar.finish_and_clear();
    let t = result.map_err(|e| match e {
        truth::TruthError::Settings(m) => CliError::Input(m),
        other => CliError::Failed(other.to_string()),
    })?;
    let compute_s = started.elapsed().as_secs_f64();
    truth::report::write_all(&t, &settings.sim, &|name| set.path(name))
        .map_err(CliError::Failed)?;
    set.publish().map_err(output_error)?;
    let eq = &t.equilibrium;
    println!("true ROA of the airframe (m_A = {} kg)", af.mass_kg);
    println!(
        "  area            {:.1} deg²/s ({})",
        t.area_deg2_per_s,
        if t.converged {
            "converged"
        } else {
            "NOT converged"
        }
    );
    println!(
        "  equilibrium     q_A = {:.3}°, q_H = {:.3}°, eigenvalues {:.3} ± {:.3}i /s",
        eq.q_a_rad.to_degrees(),
        eq.q_h_rad.to_degrees(),
        eq.eigenvalues[0].0,
        eq.eigenvalues[0].1.abs()
    );
    for l in &t.levels {
        println!(
            "  level {}         {:>6} trajectories, area {:.1}{}",
            l.level,
            l.simulated,
            l.area_deg2_per_s,
            l.rel_change
                .map(|c| format!(" (change {:.2} %)", 100.0 * c))
                .unwrap_or_default()
        );
    }
    let bounds: Vec<String> = t
        .boundary
        .iter()
        .map(|b| format!("{} {:.0} %", b.constraint, 100.0 * b.share))
        .collect();
    println!("  bounded by      {}", bounds.join(", "));
    println!(
        "  backward check  lower boundary within {:.2} deg/s ({:.2} finest cells) of the backward trajectory over {} columns",
        t.backward_check.max_gap_deg_s,
        t.backward_check.max_gap_cells,
        t.backward_check.columns_compared
    );
    println!(
        "  time            {:.2} s for {} trajectories",
        compute_s, t.simulated
    );
    println!(
        "  wrote           {}/{{truth.json,labels.csv,phase.png,phase.svg}}",
        args.out.display()
    );
    Ok(())
}
