//! `perch-sitl supervisor`: hosts perch-firmware on a funnel, telemetry in, decisions out
//! (the work is `crate::supervisor::serve`). Also the firmware options that `campaign` and
//! `replay` hand to the supervisor they start.

use std::path::PathBuf;

use clap::Args;

use perch_shared::funnel::file;
use perch_shared::funnel::signature::Trust;
use perch_shared::model::RAD_PER_DEG;

use super::Common;
use super::error::CliError;
use crate::sensors::SensorFile;
use crate::supervisor::{self, SupervisorOptions, SupervisorRun};

/// Firmware configuration overrides (SI defaults from `sitl_firmware_config`).
#[derive(Debug, Clone, Args)]
pub struct FirmwareArgs {
    /// Prediction horizon of the early go-around check (s).
    #[arg(long, default_value_t = supervisor::SITL_PREDICTION_HORIZON_S)]
    pub prediction_horizon_s: f64,
    /// Attitude older than this is stale (ms).
    #[arg(long, default_value_t = 30)]
    pub attitude_stale_ms: u64,
    /// Wall normal heading (deg, NED yaw).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub wall_heading_deg: f64,
    /// The declared sensor model (TOML, see `hil/sensors/default.toml`); default: that file,
    /// built in.
    #[arg(long)]
    pub sensors: Option<PathBuf>,
    /// Trust funnel artifacts signed by this public key (`perch keygen` writes `KEY.pub`);
    /// repeatable (up to 4, e.g. the old and the new key while rotating). This or
    /// `--allow-unsigned` is required (exit 2 without either).
    #[arg(long, value_name = "FILE", required_unless_present = "allow_unsigned")]
    pub public_key: Vec<PathBuf>,
    /// Development only: also accept unsigned funnel artifacts (and signatures by keys not
    /// given with `--public-key`). A signature that does not verify is still refused.
    #[arg(long)]
    pub allow_unsigned: bool,
}

impl FirmwareArgs {
    /// The firmware configuration these options give (the sensor model from `--sensors`),
    /// validated as the firmware validates it: a bad value is bad input before any work.
    pub fn config(&self) -> Result<perch_firmware::SupervisorConfig, CliError> {
        let artifact_trust = self.trust()?;
        let sensors = SensorFile::load(self.sensors.as_deref())?;
        let config = perch_firmware::SupervisorConfig {
            artifact_trust,
            prediction_horizon_s: self.prediction_horizon_s,
            attitude_stale_us: self.attitude_stale_ms.saturating_mul(1000),
            wall_heading_rad: self.wall_heading_deg * RAD_PER_DEG,
            sensors: sensors.model(),
            ..supervisor::sitl_firmware_config()
        };
        config.validate().map_err(|e| {
            CliError::Input(format!(
                "firmware options (--prediction-horizon-s, --attitude-stale-ms, --wall-heading-deg, --sensors): {e}"
            ))
        })?;
        Ok(config)
    }

    /// The firmware's artifact trust from `--public-key` and `--allow-unsigned`; neither is
    /// an input error (exit 2) naming both: perch-sitl never picks a trust by default.
    pub fn trust(&self) -> Result<Trust, CliError> {
        if self.public_key.is_empty() && !self.allow_unsigned {
            return Err(CliError::Input(
                "which funnel artifacts to trust: give --public-key FILE (the signer's KEY.pub from perch keygen) or, for development, --allow-unsigned".into(),
            ));
        }
        let mut trust = Trust::none();
        if self.allow_unsigned {
            trust = trust.allowing_unsigned();
        }
        for path in &self.public_key {
            let key = file::read_public_key(path).map_err(|e| CliError::Input(e.to_string()))?;
            trust = trust
                .with_key(&key)
                .map_err(|e| CliError::Input(format!("--public-key {}: {e}", path.display())))?;
        }
        Ok(trust)
    }

    /// The options as `supervisor` flags (for the supervisor a campaign or replay starts).
    pub fn to_args(&self) -> Vec<String> {
        let mut args = vec![
            "--prediction-horizon-s".into(),
            self.prediction_horizon_s.to_string(),
            "--attitude-stale-ms".into(),
            self.attitude_stale_ms.to_string(),
            format!("--wall-heading-deg={}", self.wall_heading_deg),
        ];
        if let Some(p) = &self.sensors {
            args.push("--sensors".into());
            args.push(p.display().to_string());
        }
        for p in &self.public_key {
            args.push("--public-key".into());
            args.push(p.display().to_string());
        }
        if self.allow_unsigned {
            args.push("--allow-unsigned".into());
        }
        args
    }
}

/// `perch-sitl supervisor`.
#[derive(Debug, Clone, Args)]
pub struct SupervisorArgs {
    /// Common options.
    #[command(flatten)]
    pub common: Common,
    /// Funnel artifact (binary or JSON).
    #[arg(long)]
    pub funnel: PathBuf,
    /// Firmware options.
    #[command(flatten)]
    pub firmware: FirmwareArgs,
    /// No telemetry for this long is NO-GO, stale (ms).
    #[arg(long, default_value_t = 100)]
    pub stale_ms: u64,
    /// Do not tick the firmware on silence (replay: decisions then depend on frames only).
    #[arg(long)]
    pub no_watchdog_tick: bool,
    /// Write the run's statistics here on exit (JSON).
    #[arg(long)]
    pub stats: Option<PathBuf>,
    /// Live MAVLink link options (`--mavlink URL` instead of iceoryx2).
    #[command(flatten)]
    pub link: MavlinkArgs,
}

/// `supervisor --mavlink`: the firmware on a live MAVLink link (see `docs/gcs.md`).
#[derive(Debug, Clone, Args)]
pub struct MavlinkArgs {
    /// Serve on this MAVLink link instead of iceoryx2: udpin:ADDR:PORT, udpout:ADDR:PORT,
    /// tcpin:ADDR:PORT, tcpout:ADDR:PORT, serial:DEV:BAUD (e.g. serial:/dev/ttyAMA0:921600).
    /// A bad string, a port in use, or a serial device that is missing, not a tty, in use or
    /// refuses the baud exits 2 before any work.
    #[arg(long, value_name = "URL")]
    pub mavlink: Option<String>,
    /// Time of a frame on the link: `wall` (arrival; live autopilots) or `source` (the
    /// perch-sitl aircraft's SYSTEM_TIME from component 25 before each frame).
    #[arg(long, value_enum, default_value_t = crate::mav::Clock::Wall, requires = "mavlink")]
    pub clock: crate::mav::Clock,
    /// MAVLink system id of the autopilot to supervise; frames of other systems are dropped
    /// and counted.
    #[arg(long, default_value_t = 1, requires = "mavlink")]
    pub source_system: u8,
    /// The supervisor's own system id (its frames come from component 191 of it).
    #[arg(long, default_value_t = 1, requires = "mavlink")]
    pub system_id: u8,
    /// Say on stderr when the link has carried nothing for this long (s).
    #[arg(long, default_value_t = 5.0, requires = "mavlink")]
    pub no_traffic_s: f64,
}

/// Runs `perch-sitl supervisor`.
pub fn run(s: &SupervisorArgs) -> Result<(), CliError> {
    if let Some(url) = &s.link.mavlink {
        return run_mavlink(s, url);
    }
    Ok(supervisor::serve(&SupervisorRun {
        service_prefix: s.common.service_prefix.clone(),
        funnel: s.funnel.clone(),
        firmware: s.firmware.config()?,
        options: SupervisorOptions {
            stale_ms: s.stale_ms,
            tick_engine_on_silence: !s.no_watchdog_tick,
            ..SupervisorOptions::default()
        },
        stats: s.stats.clone(),
    })?)
}

/// `perch-sitl supervisor --mavlink URL`.
fn run_mavlink(s: &SupervisorArgs, url: &str) -> Result<(), CliError> {
    if !(s.link.no_traffic_s.is_finite() && s.link.no_traffic_s > 0.0) {
        return Err(CliError::Input(format!(
            "--no-traffic-s {}: must be a positive number of seconds",
            s.link.no_traffic_s
        )));
    }
    // `serve` opens the link before it reads the funnel: a bad string or a port in use is
    // refused before any work.
    let firmware = s.firmware.config()?;
    let sensors = SensorFile::load(s.firmware.sensors.as_deref())?;
    Ok(crate::mav::serve(
        &SupervisorRun {
            service_prefix: None,
            funnel: s.funnel.clone(),
            firmware,
            options: SupervisorOptions::default(),
            stats: s.stats.clone(),
        },
        url,
        crate::mav::HostOptions {
            clock: s.link.clock,
            source_system: s.link.source_system,
            own_system: s.link.system_id,
            stale_ms: s.stale_ms,
            no_traffic_s: s.link.no_traffic_s,
            rates: crate::mav::NeededRates {
                attitude_hz: sensors.attitude.rate_hz,
                range_hz: sensors.range.rate_hz,
            },
        },
    )?)
}
