//! `perch-sitl campaign`: flies N touchdowns through a supervisor and scores them against the
//! truth (the work is `crate::campaign::run`).

use std::path::PathBuf;

use clap::Args;

use super::Common;
use super::error::CliError;
use super::supervisor::FirmwareArgs;
use crate::campaign::run::{self as campaign_run, CampaignRun};
use crate::telemetry::NoiseSpec;

/// `perch-sitl campaign`.
#[derive(Debug, Clone, Args)]
pub struct CampaignArgs {
    /// Common options (a generated prefix is used when none is given).
    #[command(flatten)]
    pub common: Common,
    /// Funnel artifact (binary or JSON).
    #[arg(long)]
    pub funnel: PathBuf,
    /// Touchdowns.
    #[arg(long, default_value_t = 200)]
    pub n: u32,
    /// Seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Faults, overriding the aircraft's noise from the sensor model (fault injection): `none`
    /// or key=value list (pitch, pitch-bias in deg; rate, rate-bias in deg/s; range, range-bias
    /// in m; velocity, velocity-bias in m/s; drop, corrupt as probabilities), e.g. the declared
    /// default as a fixed set: `pitch=0.1,rate=0.5,range=0.01,velocity=0.05,drop=0.002,corrupt=0.002`.
    /// Default: the sensor model's noise (`--sensors`), a bias per flight within its bounds, and
    /// 0.2 % dropped and 0.2 % corrupted frames.
    #[arg(long)]
    pub noise: Option<NoiseSpec>,
    /// Fly in this process against the firmware core directly (lockstep, no iceoryx2, no
    /// recorder): for statistics over many touchdowns. Same decisions as over iceoryx2.
    #[arg(long, conflicts_with = "record")]
    pub in_process: bool,
    /// Worker threads of `--in-process` (default: the available cores, at most 2).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Output directory.
    #[arg(long, default_value = "sitl-campaign")]
    pub out: PathBuf,
    /// Also record the telemetry to this .tlog.
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// Firmware options.
    #[command(flatten)]
    pub firmware: FirmwareArgs,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Sampling window `QLO,QHI,QDLO,QDHI` (deg, deg/s); default: the funnel's box widened.
    #[arg(long, allow_hyphen_values = true)]
    pub window: Option<String>,
    /// Skip the picture (and its truth grid).
    #[arg(long)]
    pub no_plot: bool,
    /// How the supervisor and aircraft processes talk: iceoryx2 (default) or udp (MAVLink on
    /// a free loopback port; same decisions).
    #[arg(long, value_enum, default_value_t = campaign_run::CampaignTransport::Iceoryx2, conflicts_with = "in_process")]
    pub transport: campaign_run::CampaignTransport,
    /// Mirror the telemetry and the decisions to a ground station on this MAVLink link (e.g.
    /// udpout:127.0.0.1:14550 for QGroundControl); the campaign then flies paced, at
    /// `--gcs-speed` × real time. A bad string or a port in use exits 2 before any work.
    #[arg(long, value_name = "URL", conflicts_with = "in_process")]
    pub gcs: Option<String>,
    /// Pace of a `--gcs` campaign (× real time).
    #[arg(long, default_value_t = 1.0, requires = "gcs")]
    pub gcs_speed: f64,
}

/// Runs `perch-sitl campaign`.
pub fn run(c: &CampaignArgs) -> Result<(), CliError> {
    Ok(campaign_run::run(&CampaignRun {
        service_prefix: c.common.service_prefix.clone(),
        funnel: c.funnel.clone(),
        n: c.n,
        seed: c.seed,
        noise: c.noise.map(|n| n.0),
        sensors: c.firmware.sensors.clone(),
        firmware: c.firmware.config()?,
        in_process: c.in_process.then(|| {
            c.threads.unwrap_or_else(|| {
                std::thread::available_parallelism().map_or(1, |n| n.get().min(2))
            })
        }),
        out: c.out.clone(),
        record: c.record.clone(),
        firmware_flags: c.firmware.to_args(),
        wall_heading_deg: c.firmware.wall_heading_deg,
        quiet: c.quiet,
        window: c.window.clone(),
        no_plot: c.no_plot,
        transport: c.transport,
        gcs: c.gcs.clone(),
        gcs_speed: c.gcs_speed,
    })?)
}
