//! `perch-sitl replay`: replays a .tlog through a fresh supervisor and writes its decisions
//! (the work is `crate::replay`).

use std::path::PathBuf;

use clap::Args;

use super::Common;
use super::error::CliError;
use super::supervisor::FirmwareArgs;
use crate::replay::{self, ReplayRun};

/// `perch-sitl replay`.
#[derive(Debug, Clone, Args)]
pub struct ReplayArgs {
    /// Common options (a generated prefix is used when none is given).
    #[command(flatten)]
    pub common: Common,
    /// The .tlog to replay.
    pub tlog: PathBuf,
    /// Funnel artifact (binary or JSON).
    #[arg(long)]
    pub funnel: PathBuf,
    /// Replay at this multiple of real time.
    #[arg(long, conflicts_with = "fast")]
    pub speed: Option<f64>,
    /// Replay as fast as the supervisor answers (lockstep).
    #[arg(long)]
    pub fast: bool,
    /// Write the decisions here (JSON lines); default: stdout.
    #[arg(long)]
    pub decisions: Option<PathBuf>,
    /// Firmware options.
    #[command(flatten)]
    pub firmware: FirmwareArgs,
    /// Write a summary (records, sessions, decisions, frame-to-decision latency) here (JSON).
    #[arg(long)]
    pub summary: Option<PathBuf>,
    /// Write the decisions recorded in the log (STATUSTEXT / PERCH_VRD / PERCH_V frames of the
    /// supervisor's component) here (JSON lines).
    #[arg(long)]
    pub recorded_decisions: Option<PathBuf>,
    /// Replay the log this many times in a row (latency measurements; decisions are written
    /// once, from the first pass).
    #[arg(long, default_value_t = 1)]
    pub repeat: u32,
    /// Mirror the replayed telemetry and the decisions to a ground station on this MAVLink
    /// link (e.g. udpout:127.0.0.1:14550), at `--speed` (default real time). A bad string or a
    /// port in use exits 2 before any work.
    #[arg(long, value_name = "URL")]
    pub gcs: Option<String>,
}

/// Runs `perch-sitl replay`.
pub fn run(r: &ReplayArgs) -> Result<(), CliError> {
    // The supervisor's options (its trust flags too) are checked here, before anything starts.
    r.firmware.config()?;
    Ok(replay::run(&ReplayRun {
        service_prefix: r.common.service_prefix.clone(),
        tlog: r.tlog.clone(),
        funnel: r.funnel.clone(),
        speed: r.speed,
        fast: r.fast,
        decisions: r.decisions.clone(),
        firmware_flags: r.firmware.to_args(),
        summary: r.summary.clone(),
        repeat: r.repeat,
        recorded_decisions: r.recorded_decisions.clone(),
        gcs: r.gcs.clone(),
    })?)
}
