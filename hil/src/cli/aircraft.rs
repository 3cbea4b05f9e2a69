//! `perch-sitl aircraft`: flies touchdowns, publishing telemetry on perch/v1/telemetry (the
//! work is `crate::aircraft::process`).

use std::path::PathBuf;

use clap::Args;

use super::Common;
use super::error::CliError;
use crate::aircraft::TouchdownState;
use crate::aircraft::process::{self, AircraftRun, Flights};
use crate::approach::ApproachConfig;
use crate::sensors::SensorFile;
use crate::telemetry::{NoiseSpec, TelemetryConfig};

/// `perch-sitl aircraft`.
#[derive(Debug, Clone, Args)]
pub struct AircraftArgs {
    /// Common options.
    #[command(flatten)]
    pub common: Common,
    /// JSON list of commands (as `campaign` writes them); else `--command` or `--n`.
    #[arg(long)]
    pub commands: Option<PathBuf>,
    /// One commanded touchdown state `Q_DEG,QDOT_DEG_S` (repeatable).
    #[arg(long, value_parser = parse_state, allow_hyphen_values = true)]
    pub command: Vec<TouchdownState>,
    /// Number of flights drawn uniformly over 90..105 deg, -90..30 deg/s (without commands).
    #[arg(long, default_value_t = 1)]
    pub n: u32,
    /// Seed of every random choice.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// First flight id.
    #[arg(long, default_value_t = 0)]
    pub flight_offset: u32,
    /// Sensor and link faults (see `campaign --help`); overrides the noise of `--sensors`.
    /// Default: the noise of `--sensors` if given, else none.
    #[arg(long)]
    pub noise: Option<NoiseSpec>,
    /// The declared sensor model (TOML): the aircraft draws its sensor noise from it (1σ as
    /// declared, a bias per flight uniformly within its bound, default link faults) and flies
    /// its telemetry rates.
    #[arg(long)]
    pub sensors: Option<PathBuf>,
    /// Publish at real time × this (paced, decisions collected as they come) instead of lockstep.
    #[arg(long)]
    pub speed: Option<f64>,
    /// Telemetry subscribers to wait for before the first frame (supervisor, recorder).
    #[arg(long, default_value_t = 1)]
    pub wait_subscribers: usize,
    /// How long to wait for them (s).
    #[arg(long, default_value_t = 10.0)]
    pub connect_timeout_s: f64,
    /// Flight reports, one JSON line per flight.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Decisions, one JSON line each.
    #[arg(long)]
    pub decisions: Option<PathBuf>,
    /// Summary JSON (frames, faults, latency).
    #[arg(long)]
    pub summary: Option<PathBuf>,
    /// Print `progress DONE TOTAL` lines on stdout.
    #[arg(long)]
    pub progress: bool,
    /// Attitude rate (Hz, at least 100).
    #[arg(long, default_value_t = 200)]
    pub attitude_hz: u32,
    /// Closing speed (m/s).
    #[arg(long, default_value_t = 3.0)]
    pub closing_speed_mps: f64,
    /// Pitch disturbance, 1 sigma (deg).
    #[arg(long, default_value_t = 0.3)]
    pub gust_pitch_deg: f64,
    /// Closing-speed gust, 1 sigma (m/s).
    #[arg(long, default_value_t = 0.05)]
    pub gust_speed_mps: f64,
    /// Wall normal heading (deg, NED yaw).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub wall_heading_deg: f64,
    /// Fly the airframe this funnel artifact was certified for (its header's parameters);
    /// default: the nominal airframe. `campaign` passes its own funnel, so touchdowns are
    /// judged on the airframe the funnel is for.
    #[arg(long)]
    pub airframe_of: Option<PathBuf>,
    /// Fly on this MAVLink link instead of iceoryx2 (lockstep: each frame waits for the
    /// supervisor's TIMESYNC answer): udpout:ADDR:PORT, udpin:ADDR:PORT, tcpout:, tcpin:,
    /// serial:DEV:BAUD. The supervisor needs `--clock source`. A bad string, a port in use or a
    /// serial device that cannot be used exits 2 before any work.
    #[arg(long, value_name = "URL", conflicts_with = "speed")]
    pub mavlink: Option<String>,
}

/// Parses `Q_DEG,QDOT_DEG_S`.
pub fn parse_state(s: &str) -> Result<TouchdownState, String> {
    let (a, b) = s
        .split_once(',')
        .ok_or_else(|| format!("{s:?}: expected Q_DEG,QDOT_DEG_S"))?;
    let q: f64 = a
        .trim()
        .parse()
        .map_err(|_| format!("{a:?} is not a number"))?;
    let qd: f64 = b
        .trim()
        .parse()
        .map_err(|_| format!("{b:?} is not a number"))?;
    if !(q.is_finite() && qd.is_finite()) {
        return Err("state must be finite".into());
    }
    Ok(TouchdownState {
        q_a_deg: q,
        q_a_dot_deg_s: qd,
    })
}

/// Runs `perch-sitl aircraft`.
pub fn run(a: &AircraftArgs) -> Result<(), CliError> {
    let flights = match (&a.commands, a.command.is_empty()) {
        (Some(path), _) => Flights::File(path.clone()),
        (None, true) => Flights::Uniform(a.n),
        (None, false) => Flights::States(a.command.clone()),
    };
    let sensors = match &a.sensors {
        Some(p) => Some(SensorFile::load(Some(p))?),
        None => None,
    };
    let (faults, flight_biases) = match (a.noise, sensors) {
        (Some(n), _) => (n.0, None),
        (None, Some(s)) => (s.faults(), Some(s)),
        (None, None) => (crate::telemetry::Faults::default(), None),
    };
    let rates = sensors.map_or(
        TelemetryConfig {
            attitude_hz: a.attitude_hz,
            ..TelemetryConfig::default()
        },
        |s| s.telemetry(),
    );
    Ok(process::run(&AircraftRun {
        service_prefix: a.common.service_prefix.clone(),
        flights,
        seed: a.seed,
        flight_offset: a.flight_offset,
        faults,
        flight_biases,
        in_process: None,
        speed: a.speed,
        wait_subscribers: a.wait_subscribers,
        connect_timeout_s: a.connect_timeout_s,
        report: a.report.clone(),
        decisions: a.decisions.clone(),
        summary: a.summary.clone(),
        progress: a.progress,
        telemetry: TelemetryConfig {
            wall_heading_deg: a.wall_heading_deg,
            ..rates
        },
        approach: ApproachConfig {
            closing_speed_mps: a.closing_speed_mps,
            gust_pitch_deg: a.gust_pitch_deg,
            gust_speed_mps: a.gust_speed_mps,
            ..ApproachConfig::default()
        },
        airframe_of: a.airframe_of.clone(),
        mavlink: a.mavlink.clone(),
    })?)
}
