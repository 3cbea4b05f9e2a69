//! The `perch-sitl` command line: `aircraft`, `supervisor`, `campaign`, `record`, `replay`,
//! `test-funnel`, `clean` and `mirror`, one module each with its arguments and a thin `run`
//! that hands them to the room doing the work. This module only dispatches and turns the outcome into an exit status.
//!
//! Every subcommand validates its arguments before any work, ends cleanly on SIGINT/SIGTERM
//! (exit status 130 for SIGINT, 143 for SIGTERM), reports bad input as an error (never a panic; exit status 2, other
//! failures 1) and writes its files atomically. Processes started by `campaign` and `replay`
//! are always terminated before they return, and die with their parent (see
//! `crate::children`).

use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};

use crate::error::Exit;
use crate::transport;

pub use error::CliError;

pub mod aircraft;
pub mod campaign;
pub mod clean;
pub mod error;
pub mod mirror;
pub mod record;
pub mod replay;
pub mod supervisor;
pub mod test_funnel;

/// Software-in-the-loop for the perch touchdown supervisor.
#[derive(Debug, Parser)]
#[command(name = "perch-sitl", version, about)]
pub struct Cli {
    /// What to run.
    #[command(subcommand)]
    pub command: Cmd,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Cmd {
    /// Fly touchdowns, publishing telemetry on perch/v1/telemetry.
    Aircraft(aircraft::AircraftArgs),
    /// Host perch-firmware: telemetry in, decisions out on perch/v1/decision.
    Supervisor(supervisor::SupervisorArgs),
    /// Start a supervisor and an aircraft, fly N touchdowns, score them against the truth.
    Campaign(campaign::CampaignArgs),
    /// Record the telemetry of any run as a .tlog.
    Record(record::RecordArgs),
    /// Replay a .tlog through a supervisor and write its decisions.
    Replay(replay::ReplayArgs),
    /// Build the conservative, uncertified test funnel (for runs without a certified one).
    TestFunnel(test_funnel::TestFunnelArgs),
    /// Remove what dead runs left in shared memory (nothing of live runs).
    Clean(clean::CleanArgs),
    /// Show a run's telemetry and decisions to a ground station on a MAVLink link.
    Mirror(mirror::MirrorArgs),
}

/// Options every process shares.
#[derive(Debug, Clone, Args)]
pub struct Common {
    /// Isolation prefix for service names and shared-memory files (else $PERCH_SITL_PREFIX).
    #[arg(long, global = true)]
    pub service_prefix: Option<String>,
}

/// Runs the command line; the process exit code.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    transport::install_signal_handler();
    if let Some(parent) = std::env::var(transport::PARENT_PID_ENV)
        .ok()
        .and_then(|p| p.parse::<i32>().ok())
    {
        transport::watch_parent(parent);
    }
    match run(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if e.is_interrupt() => {
            eprintln!("perch-sitl: interrupted");
            ExitCode::from(transport::interrupted_exit_status())
        }
        Err(e) => {
            eprintln!("perch-sitl: error: {e}");
            if e.is_input() {
                ExitCode::from(2)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}

/// Runs one subcommand.
pub fn run(cmd: Cmd) -> Result<(), CliError> {
    match cmd {
        Cmd::Aircraft(a) => aircraft::run(&a),
        Cmd::Supervisor(s) => supervisor::run(&s),
        Cmd::Campaign(c) => campaign::run(&c),
        Cmd::Record(r) => record::run(&r),
        Cmd::Replay(r) => replay::run(&r),
        Cmd::TestFunnel(t) => test_funnel::run(&t),
        Cmd::Clean(c) => clean::run(&c),
        Cmd::Mirror(m) => mirror::run(&m),
    }
}

#[cfg(test)]
mod tests {
    use super::aircraft::parse_state;
    use super::supervisor::FirmwareArgs;
    use super::*;
    use crate::aircraft::TouchdownState;
    use crate::campaign::run::parse_window;

    #[test]
    fn negative_numbers_are_values_not_flags() {
        let cli = Cli::try_parse_from([
            "perch-sitl",
            "aircraft",
            "--command",
            "-5,-35",
            "--wall-heading-deg",
            "-160",
        ])
        .unwrap();
        let Cmd::Aircraft(a) = cli.command else {
            panic!("not aircraft")
        };
        assert_eq!(
            a.command,
            vec![TouchdownState {
                q_a_deg: -5.0,
                q_a_dot_deg_s: -35.0
            }]
        );
        assert_eq!(a.wall_heading_deg, -160.0);
        let f = FirmwareArgs {
            prediction_horizon_s: 0.03,
            attitude_stale_ms: 30,
            wall_heading_deg: -160.0,
            sensors: None,
            public_key: vec!["k.pub".into()],
            allow_unsigned: true,
        };
        let mut args = vec![
            "perch-sitl".to_owned(),
            "supervisor".into(),
            "--funnel".into(),
            "f".into(),
        ];
        args.extend(f.to_args());
        let Cmd::Supervisor(s) = Cli::try_parse_from(args).unwrap().command else {
            panic!()
        };
        assert_eq!(s.firmware.wall_heading_deg, -160.0);
        // The trust flags pass on to the supervisor a campaign or replay starts.
        assert_eq!(s.firmware.public_key, f.public_key);
        assert!(s.firmware.allow_unsigned);
    }

    #[test]
    fn states_and_windows_parse() {
        assert_eq!(
            parse_state("97,-30").unwrap(),
            TouchdownState {
                q_a_deg: 97.0,
                q_a_dot_deg_s: -30.0
            }
        );
        assert!(parse_state("97").is_err());
        assert!(parse_state("a,b").is_err());
        assert!(parse_window("85,110,-120,40").is_ok());
        assert!(parse_window("110,85,-120,40").is_err());
        assert!(parse_window("1,2,3").is_err());
    }
}
