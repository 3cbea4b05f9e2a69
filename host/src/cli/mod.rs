//! The `perch` subcommands. Each lives in its own module; this one only dispatches, and
//! owns standard output.
//!
//! Exit status: 0 on success, 2 for bad input (unknown keys, parse errors, non-physical
//! values), 1 for a computation that failed (a solver that did not certify, an I/O error),
//! 3 for `perch verify`'s proved content in an envelope that refuses it.
//!
//! Standard output is written in one place, [`write_stdout`]: the `print!` and `println!`
//! macros defined here shadow std's in every subcommand module (they are declared before
//! the modules), so a reader that went away (`perch eval … | head -1`) ends the command
//! quietly with status 0 instead of a panic. A subcommand never writes to stdout otherwise
//! (`perch eval` streams through its own buffer and hands write errors to
//! [`stdout_failed`]).

use std::io::Write as _;

use clap::{Parser, Subcommand};

/// `print!` through [`write_stdout`] (shadows std's in the subcommand modules; unused
/// today, here so that a future `print!` cannot panic on a closed pipe either).
#[allow(unused_macros)]
macro_rules! print {
    ($($arg:tt)*) => {
        $crate::cli::write_stdout(format_args!($($arg)*))
    };
}

/// `println!` through [`write_stdout`] (shadows std's in the subcommand modules).
macro_rules! println {
    () => {
        $crate::cli::write_stdout(format_args!("\n"))
    };
    ($($arg:tt)*) => {
        $crate::cli::write_stdout(format_args!("{}\n", format_args!($($arg)*)))
    };
}

/// Writes to standard output; a failed write ends the process through [`stdout_failed`].
pub fn write_stdout(args: std::fmt::Arguments<'_>) {
    let mut out = std::io::stdout().lock();
    if let Err(e) = out.write_fmt(args) {
        stdout_failed(&e);
    }
}

/// Ends the process after standard output failed: quietly with status 0 when the reader
/// went away (a closed pipe: everything it wanted was written), with status 1 and a
/// message otherwise (a full disk behind a redirection). Output comes last in every
/// subcommand, after its files are published, so nothing is left half done.
pub fn stdout_failed(e: &std::io::Error) -> ! {
    if e.kind() == std::io::ErrorKind::BrokenPipe {
        std::process::exit(0);
    }
    eprintln!("perch: cannot write to standard output: {e}");
    std::process::exit(1);
}

pub mod funnel;
pub mod keygen;
pub mod optimize;
pub mod roa;
pub mod sign;
pub mod sweep;
pub mod truth;
pub mod verify;

/// perch: certified touchdown funnels for a perching aircraft.
#[derive(Debug, Parser)]
#[command(name = "perch", version, about)]
pub struct Cli {
    /// What to run.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// The certified touchdown funnel of an airframe (the main job).
    Funnel(funnel::FunnelArgs),
    /// Membership of points in a funnel artifact (CSV to stdout).
    Eval(funnel::EvalArgs),
    /// The true region of attraction of an airframe, by simulation.
    Truth(truth::TruthArgs),
    /// Region of attraction of any polynomial system given as JSON.
    Roa(roa::RoaArgs),
    /// Many designs through the pipeline: a grid, a Latin hypercube or a TOML spec.
    Sweep(sweep::SweepArgs),
    /// The design within bounds with the largest certified (or true) area.
    Optimize(optimize::OptimizeArgs),
    /// Re-prove a funnel artifact on the true dynamics (exit 0 proved with a whole envelope,
    /// 1 refuted, 2 bad input, 3 proved but refused by its envelope).
    Verify(verify::VerifyArgs),
    /// A new Ed25519 signing key: KEY (secret, mode 0600) and KEY.pub; never overwrites.
    Keygen(keygen::KeygenArgs),
    /// Sign an existing funnel artifact (both files of a set), after re-proving it.
    Sign(sign::SignArgs),
}

/// An error that ends a subcommand, with the exit status it maps to.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// The user's input is wrong: exit status 2.
    #[error("{0}")]
    Input(String),
    /// The computation failed: exit status 1.
    #[error("{0}")]
    Failed(String),
    /// `perch verify`: the content is proved but its envelope (digest, seal) refuses it:
    /// exit status [`ENVELOPE_REFUSED_EXIT`].
    #[error("{0}")]
    Envelope(String),
}

/// Exit status of `perch verify` for proved content in an envelope that refuses it.
pub const ENVELOPE_REFUSED_EXIT: i32 = 3;

impl CliError {
    /// The process exit status for this error.
    pub fn exit_code(&self) -> i32 {
        match self {
            CliError::Input(_) => 2,
            CliError::Failed(_) => 1,
            CliError::Envelope(_) => ENVELOPE_REFUSED_EXIT,
        }
    }
}

/// Runs one parsed command line.
pub fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Command::Funnel(args) => funnel::run(&args),
        Command::Eval(args) => funnel::run_eval(&args),
        Command::Truth(args) => truth::run(&args),
        Command::Roa(args) => roa::run(&args),
        Command::Sweep(args) => sweep::run(&args),
        Command::Optimize(args) => optimize::run(&args),
        Command::Verify(args) => verify::run(&args),
        Command::Keygen(args) => keygen::run(&args),
        Command::Sign(args) => sign::run(&args),
    }
}
