//! `perch truth`: the true region of attraction of an airframe, by simulation; with
//! `--uncertain`, the robust one over a box of parameters.

use std::path::PathBuf;

use indicatif::{ProgressBar, ProgressStyle};

use super::CliError;
use crate::airframe;
use crate::truth::robust::{self, RobustSettings, RobustTruth};
use crate::truth::{self, Truth, TruthSettings};
use perch_shared::model::Airframe;
use perch_shared::model::uncertain::{ParameterBox, UncertainParameter};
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

/// Uncertain airframe parameters, a box around the airframe.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct UncertainArgs {
    /// An uncertain parameter, LO and HI in the key's unit (repeatable; the keys of --set).
    #[arg(long = "uncertain", value_name = "KEY=LO:HI")]
    pub uncertain: Vec<String>,
}

impl UncertainArgs {
    /// The box these arguments describe around `nominal` (empty: exact), or an input error
    /// naming the text and the problem.
    pub fn resolve(&self, nominal: &Airframe) -> Result<ParameterBox, CliError> {
        let parameters = self
            .uncertain
            .iter()
            .map(|text| {
                UncertainParameter::parse(text)
                    .map_err(|e| CliError::Input(format!("--uncertain {text}: {e}")))
            })
            .collect::<Result<Vec<_>, _>>()?;
        ParameterBox::new(nominal, &parameters)
            .map_err(|e| CliError::Input(format!("--uncertain: {e}")))
    }
}

/// Arguments of `perch truth`.
#[derive(Debug, clap::Args)]
pub struct TruthArgs {
    /// The airframe.
    #[command(flatten)]
    pub airframe: AirframeArgs,
    /// Uncertain parameters: the robust true ROA, states that perch at every parameter sample.
    #[command(flatten)]
    pub uncertain: UncertainArgs,
    /// Random interior parameter samples after the box's vertices and centre.
    #[arg(long, default_value_t = 32, requires = "uncertain")]
    pub param_samples: usize,
    /// Seed of the random interior parameter samples.
    #[arg(long, default_value_t = 0, requires = "uncertain")]
    pub seed: u64,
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
    let parameter_box = args.uncertain.resolve(&af)?;
    if args.param_samples > robust::MAX_INTERIOR_SAMPLES {
        return Err(CliError::Input(format!(
            "--param-samples must be at most {}",
            robust::MAX_INTERIOR_SAMPLES
        )));
    }
    let files = if args.uncertain.uncertain.is_empty() {
        truth::report::FILES
    } else {
        truth::report::ROBUST_FILES
    };
    // the output directory is checked and locked before any work
    let set = OutputSet::prepare(&args.out, files).map_err(output_error)?;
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
    if !args.uncertain.uncertain.is_empty() {
        let settings = RobustSettings {
            truth: settings,
            interior_samples: args.param_samples,
            seed: args.seed,
        };
        let bar = progress_bar();
        let on_progress = |done: usize, total: usize| {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
            bar.set_message("samples");
        };
        let result = robust::compute(&t, &parameter_box, &settings, &on_progress);
        bar.finish_and_clear();
        let r = result.map_err(|e| match e {
            robust::RobustError::Settings(m) => CliError::Input(m),
            other => CliError::Failed(other.to_string()),
        })?;
        truth::report::write_all_robust(&t, &r, &settings.truth.sim, &|name| set.path(name))
            .map_err(CliError::Failed)?;
        set.publish().map_err(output_error)?;
        print_robust(args, &t, compute_s, &r);
        return Ok(());
    }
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

/// The rows of the convergence table worth printing: after each vertex (after the first and
/// the last when there are more than 16), after the centre, after 1, 2, 4, 8, … random
/// points, and the last.
fn milestones(r: &RobustTruth) -> Vec<usize> {
    let vertices = r.parameter_box.vertex_count();
    let total = r.convergence.len();
    let mut rows = if vertices <= 16 {
        (1..=vertices).collect()
    } else {
        vec![1, vertices]
    };
    rows.push(vertices + 1);
    let mut extra = 1;
    while vertices + 1 + extra < total {
        rows.push(vertices + 1 + extra);
        extra *= 2;
    }
    rows.push(total);
    rows.retain(|&k| k >= 1 && k <= total);
    rows.dedup();
    rows
}

fn print_robust(args: &TruthArgs, nominal: &Truth, nominal_s: f64, r: &RobustTruth) {
    let keys: Vec<&str> = args
        .uncertain
        .uncertain
        .iter()
        .map(String::as_str)
        .collect();
    println!("robust true ROA over {}", keys.join(", "));
    println!(
        "  nominal area    {:.1} deg²/s ({}, {:.2} s)",
        nominal.area_deg2_per_s,
        if nominal.converged {
            "converged"
        } else {
            "NOT converged"
        },
        nominal_s
    );
    println!(
        "  robust area     {:.1} deg²/s = {:.1} % of nominal, over {} parameter samples ({} vertices, centre, {} random, seed {})",
        r.area(),
        100.0 * r.area() / r.nominal_area_deg2_per_s.max(f64::MIN_POSITIVE),
        r.samples.len(),
        r.parameter_box.vertex_count(),
        args.param_samples,
        r.seed
    );
    println!("  convergence     samples  last added   robust area (deg²/s)  % of nominal");
    for k in milestones(r) {
        let Some(row) = r.convergence.get(k - 1) else {
            continue;
        };
        println!(
            "                  {:>6}  {:<11}  {:>20.1}  {:>11.1}",
            row.samples,
            row.added.to_string(),
            row.area_deg2_per_s,
            100.0 * row.area_deg2_per_s / r.nominal_area_deg2_per_s.max(f64::MIN_POSITIVE)
        );
    }
    if let Some(last) = r.convergence.last().filter(|l| l.samples > 1) {
        println!(
            "  last sample     removed {:.3} % of the robust area",
            100.0 * last.removed_fraction
        );
    }
    let smallest = r
        .samples
        .iter()
        .min_by(|a, b| a.area_deg2_per_s.total_cmp(&b.area_deg2_per_s));
    if let Some(s) = smallest {
        println!(
            "  smallest sample {} at {:.1} deg²/s",
            s.kind, s.area_deg2_per_s
        );
    }
    let bounds: Vec<String> = r
        .truth()
        .boundary
        .iter()
        .map(|b| format!("{} {:.0} %", b.constraint, 100.0 * b.share))
        .collect();
    println!("  bounded by      {}", bounds.join(", "));
    let undecided: usize = r.samples.iter().map(|s| s.undecided).sum();
    if undecided > 0 {
        println!(
            "  warning         {undecided} sample leaves were undecided within the time budget (counted as failures)"
        );
    }
    if !r.truth().converged {
        println!("  warning         a parameter sample's truth did not converge");
    }
    if r.reaches_rate_edge {
        println!(
            "  warning         the robust ROA touches the pitch-rate edge of the grid: its area is a lower bound"
        );
    }
    println!(
        "  time            {:.2} s for {} trajectories",
        r.time_s,
        r.truth().simulated
    );
    println!(
        "  wrote           {}/{{truth.json,labels.csv,phase.png,phase.svg}} (robust), nominal_{{truth.json,labels.csv}}",
        args.out.display()
    );
}
