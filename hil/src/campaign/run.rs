//! A campaign run: starts a supervisor, an aircraft and (with a log) a recorder under one
//! service prefix, follows the aircraft's progress, stops every child, and scores the flights
//! into `campaign.json` (and `campaign.png`). The children are always terminated before this
//! returns, and a soundness violation (GO & failed) is an error after the outputs are written.
//!
//! Every argument is checked before any work (exit status 2). The files of `--out` are one
//! output set ([`perch_shared::output_set`]): locked for the run, written into a staging
//! directory beside it (the children write there too) and published whole at the end, so an
//! interrupted or failed campaign leaves the previous set as it was. The service prefix is
//! locked too ([`crate::domain`]). This never writes into `--out` itself.

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::Stdio;
use std::sync::mpsc;

use perch_shared::funnel::file::{self, FileError};
use perch_shared::output_set::OutputSet;
use std::time::Duration;

use super::error::CampaignError;
use super::scoring;
use crate::aircraft::process::{AircraftRun, Flights, InProcess};
use crate::aircraft::{Command, FlightReport};
use crate::approach::ApproachConfig;
use crate::children::{ChildError, ChildGuard, path_arg, spawn_mirror, with_prefix};
use crate::error::io_err;
use crate::report::{self, AircraftSummary, CampaignReport, Window};
use crate::sensors::SensorFile;
use crate::supervisor::SupervisorStats;
use crate::telemetry::{Faults, TelemetryConfig, noise_to_string};
use crate::transport;
use crate::truth::SharedSimTruth;

/// One campaign: what to fly, where to write, and the options handed to the children.
#[derive(Debug, Clone, PartialEq)]
pub struct CampaignRun {
    /// Isolation prefix (else $PERCH_SITL_PREFIX, else a generated one, cleaned up after).
    pub service_prefix: Option<String>,
    /// Funnel artifact (binary or JSON).
    pub funnel: PathBuf,
    /// Touchdowns.
    pub n: u32,
    /// Seed.
    pub seed: u64,
    /// Sensor and link faults overriding the sensor model's (fault injection), if any.
    pub noise: Option<Faults>,
    /// The declared sensor model file (default: the built-in one).
    pub sensors: Option<PathBuf>,
    /// The firmware configuration (for `in_process`; the children get `firmware_flags`).
    pub firmware: perch_firmware::SupervisorConfig,
    /// Fly in this process with this many worker threads instead of over iceoryx2.
    pub in_process: Option<usize>,
    /// Output directory.
    pub out: PathBuf,
    /// Also record the telemetry to this .tlog.
    pub record: Option<PathBuf>,
    /// The firmware options as `supervisor` flags.
    pub firmware_flags: Vec<String>,
    /// Wall normal heading (deg, NED yaw), for the aircraft.
    pub wall_heading_deg: f64,
    /// No progress bar.
    pub quiet: bool,
    /// Sampling window `QLO,QHI,QDLO,QDHI` (deg, deg/s); default: the funnel's box widened.
    pub window: Option<String>,
    /// Skip the picture (and its truth grid).
    pub no_plot: bool,
    /// How the supervisor and aircraft processes talk (not `in_process`).
    pub transport: CampaignTransport,
    /// Mirror the telemetry and the decisions to a ground station on this MAVLink link, the
    /// aircraft paced at `gcs_speed` × real time (iceoryx2 only).
    pub gcs: Option<String>,
    /// Pace of a mirrored campaign (× real time).
    pub gcs_speed: f64,
}

/// How a campaign's supervisor and aircraft processes talk.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum CampaignTransport {
    /// iceoryx2 shared memory (the default, and the reference).
    #[default]
    Iceoryx2,
    /// MAVLink over UDP on a free loopback port (`supervisor --mavlink udpin:… --clock
    /// source`, `aircraft --mavlink udpout:…`).
    Udp,
}

/// A free UDP port on 127.0.0.1 (bound and released: the supervisor binds it next, and a
/// port taken in between makes it exit 2 naming the port).
fn free_udp_port() -> Result<u16, CampaignError> {
    std::net::UdpSocket::bind(("127.0.0.1", 0))
        .and_then(|s| s.local_addr())
        .map(|a| a.port())
        .map_err(|e| CampaignError::Input(format!("no free UDP port on 127.0.0.1: {e}")))
}

/// The files of a campaign's output set.
pub const CAMPAIGN_FILES: &[&str] = &[
    "campaign.json",
    "sensors.toml",
    "commands.json",
    "flights.jsonl",
    "decisions.jsonl",
    "aircraft.json",
];
/// Files a campaign writes only in some modes: the picture (not with `--no-plot`) and the
/// supervisor's statistics (not `--in-process`).
pub const CAMPAIGN_OPTIONAL_FILES: &[&str] = &["campaign.png", "supervisor.json"];

/// Everything a campaign needs, checked before any work.
#[derive(Debug)]
struct Checked {
    funnel: perch_shared::funnel::Funnel,
    /// The firmware's bytes: the binary artifact and its seal, whichever file it came from.
    artifact: Vec<u8>,
    window: Option<Window>,
    sensors_text: String,
    sensors: SensorFile,
}

fn check(c: &CampaignRun) -> Result<Checked, CampaignError> {
    if c.n == 0 {
        return Err(CampaignError::Input("--n must be at least 1".into()));
    }
    if c.in_process == Some(0) {
        return Err(CampaignError::Input("--threads must be at least 1".into()));
    }
    if !c.wall_heading_deg.is_finite() {
        return Err(CampaignError::Input(
            "--wall-heading-deg must be finite".into(),
        ));
    }
    let window = c.window.as_deref().map(parse_window).transpose()?;
    let loaded = file::load(&c.funnel)?;
    let artifact = loaded.sealed_binary().map_err(FileError::Encode)?;
    let funnel = loaded.funnel;
    // Refused here, before any work, if the firmware would refuse it.
    crate::supervisor::FirmwareEngine::new(c.firmware, &artifact).map_err(CampaignError::Input)?;
    crate::supervisor::report_signer(&c.funnel, &c.firmware, &artifact);
    let sensors_text = match &c.sensors {
        Some(p) => perch_shared::input::read_text_bounded(
            p,
            perch_shared::input::TEXT_MAX_BYTES,
            "sensor file",
        )
        .map_err(|e| CampaignError::Input(format!("--sensors: {e}")))?,
        None => crate::sensors::DEFAULT_TOML.to_owned(),
    };
    let sensors = SensorFile::parse(&sensors_text).map_err(CampaignError::Input)?;
    if let Some(url) = &c.gcs {
        if c.transport == CampaignTransport::Udp || c.in_process.is_some() {
            return Err(CampaignError::Input(
                "--gcs mirrors iceoryx2 traffic: not with --transport udp or --in-process".into(),
            ));
        }
        crate::link::check_speed(c.gcs_speed)
            .map_err(|e| CampaignError::Input(format!("--gcs-speed: {e}")))?;
        // Opened and closed here, so a bad string or a port in use exits 2 before any work.
        drop(crate::mav::open_link(url).map_err(|e| CampaignError::Input(format!("--gcs {e}")))?);
    }
    if let Some(tlog) = &c.record {
        report::check_writable_file("--record", tlog)?;
        if c.transport == CampaignTransport::Udp {
            return Err(CampaignError::Input(
                "--record records iceoryx2 telemetry: not with --transport udp".into(),
            ));
        }
    }
    Ok(Checked {
        funnel,
        artifact,
        window,
        sensors_text,
        sensors,
    })
}

/// Runs a campaign.
pub fn run(c: &CampaignRun) -> Result<(), CampaignError> {
    let checked = check(c)?;
    let prefix = transport::checked_prefix(c.service_prefix.as_deref())?;
    crate::domain::own(prefix, "campaign", |prefix| {
        let set =
            OutputSet::prepare_with_optional(&c.out, CAMPAIGN_FILES, CAMPAIGN_OPTIONAL_FILES)?;
        let result = campaign_in(c, prefix, checked, &set);
        // a soundness violation is reported with its outputs published
        if matches!(result, Ok(()) | Err(CampaignError::Soundness(_))) {
            set.publish()?;
        }
        result
    })
}

/// Parses `--window QLO,QHI,QDLO,QDHI` (deg, deg/s).
pub fn parse_window(s: &str) -> Result<Window, CampaignError> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| CampaignError::Input(format!("--window {s:?}: expected QLO,QHI,QDLO,QDHI")))?;
    match v.as_slice() {
        [a, b, c, d] if a < b && c < d => Ok(Window {
            q_a_deg: [*a, *b],
            q_a_dot_deg_s: [*c, *d],
        }),
        _ => Err(CampaignError::Input(format!(
            "--window {s:?}: expected QLO<QHI,QDLO<QDHI"
        ))),
    }
}

/// Where a campaign writes its files: in the output set's staging directory.
#[derive(Debug)]
struct Paths {
    commands: PathBuf,
    sensors: PathBuf,
    flights: PathBuf,
    decisions: PathBuf,
    summary: PathBuf,
    sup_stats: PathBuf,
    campaign: PathBuf,
    picture: PathBuf,
}

impl Paths {
    fn of(set: &OutputSet) -> Self {
        Self {
            commands: set.path("commands.json"),
            sensors: set.path("sensors.toml"),
            flights: set.path("flights.jsonl"),
            decisions: set.path("decisions.jsonl"),
            summary: set.path("aircraft.json"),
            sup_stats: set.path("supervisor.json"),
            campaign: set.path("campaign.json"),
            picture: set.path("campaign.png"),
        }
    }
}

fn campaign_in(
    c: &CampaignRun,
    prefix: &str,
    checked: Checked,
    set: &OutputSet,
) -> Result<(), CampaignError> {
    let Checked {
        funnel,
        artifact,
        window,
        sensors_text,
        sensors,
    } = checked;
    let paths = Paths::of(set);
    let airframe = funnel.data().header.airframe;
    let truth = SharedSimTruth::new(airframe).map_err(CampaignError::Input)?;
    let window = match window {
        Some(w) => w,
        None => scoring::default_window(&funnel)?,
    };
    let commands = scoring::commands(&funnel, &truth, window, c.n, c.seed, 0)?;
    let commands_path = paths.commands.clone();
    report::write_atomic(&commands_path, &report::pretty_json(&commands)?)?;
    // The sensor model both sides use, as a file next to the outputs.
    let sensors_path = paths.sensors.clone();
    report::write_atomic(&sensors_path, sensors_text.as_bytes())?;
    let faults = c.noise.unwrap_or_else(|| sensors.faults());
    let flights_path = paths.flights.clone();
    let decisions_path = paths.decisions.clone();
    let summary_path = paths.summary.clone();
    let sup_stats = paths.sup_stats.clone();
    if let Some(threads) = c.in_process {
        crate::aircraft::process::run(&AircraftRun {
            service_prefix: None,
            flights: Flights::File(commands_path.clone()),
            seed: c.seed,
            flight_offset: 0,
            faults,
            flight_biases: c.noise.is_none().then_some(sensors),
            in_process: Some(InProcess {
                firmware: c.firmware,
                artifact,
                threads,
            }),
            speed: None,
            wait_subscribers: 0,
            connect_timeout_s: 0.0,
            report: Some(flights_path.clone()),
            decisions: Some(decisions_path.clone()),
            summary: Some(summary_path.clone()),
            progress: false,
            telemetry: TelemetryConfig {
                wall_heading_deg: c.wall_heading_deg,
                ..sensors.telemetry()
            },
            approach: ApproachConfig::default(),
            airframe_of: Some(c.funnel.clone()),
            mavlink: None,
        })?;
    } else {
        fly_over_iceoryx2(c, prefix, &paths)?;
    }
    finish(
        c,
        &paths,
        &funnel,
        &truth,
        window,
        &commands,
        faults,
        &sensors,
        &flights_path,
        &summary_path,
        &sup_stats,
    )
}

/// The `aircraft` child's arguments: the campaign's commands, seed and sensor model, its
/// report paths, `subscribers` to wait for, the MAVLink link on `udp_port` if any, and paced
/// at `--gcs-speed` when `paced` (a mirrored campaign).
fn aircraft_args(
    c: &CampaignRun,
    paths: &Paths,
    subscribers: usize,
    udp_port: Option<u16>,
    paced: bool,
) -> Vec<String> {
    let mut air_args = vec![
        "aircraft".into(),
        "--commands".into(),
        path_arg(&paths.commands),
        "--seed".into(),
        c.seed.to_string(),
        "--sensors".into(),
        path_arg(&paths.sensors),
        "--wait-subscribers".into(),
        subscribers.to_string(),
        "--report".into(),
        path_arg(&paths.flights),
        "--decisions".into(),
        path_arg(&paths.decisions),
        "--summary".into(),
        path_arg(&paths.summary),
        format!("--wall-heading-deg={}", c.wall_heading_deg),
        "--airframe-of".into(),
        path_arg(&c.funnel),
        "--progress".into(),
    ];
    if let Some(n) = &c.noise {
        air_args.extend(["--noise".to_owned(), noise_to_string(n)]);
    }
    if let Some(port) = udp_port {
        air_args.extend(["--mavlink".to_owned(), format!("udpout:127.0.0.1:{port}")]);
    }
    if paced {
        air_args.extend(["--speed".to_owned(), c.gcs_speed.to_string()]);
    }
    air_args
}

/// Flies the campaign's commands through a supervisor, an aircraft and (with `--record`) a
/// recorder, each its own process under `prefix`; every child is stopped before this returns.
fn fly_over_iceoryx2(c: &CampaignRun, prefix: &str, paths: &Paths) -> Result<(), CampaignError> {
    let (sensors_path, sup_stats) = (&paths.sensors, &paths.sup_stats);
    let mut sup_args = vec![
        "supervisor".into(),
        "--funnel".into(),
        path_arg(&c.funnel),
        "--stats".into(),
        path_arg(sup_stats),
    ];
    sup_args.extend(c.firmware_flags.iter().cloned());
    sup_args.extend(["--sensors".to_owned(), path_arg(sensors_path)]);
    let udp_port = match c.transport {
        CampaignTransport::Udp => Some(free_udp_port()?),
        CampaignTransport::Iceoryx2 => None,
    };
    if let Some(port) = udp_port {
        sup_args.extend([
            "--mavlink".to_owned(),
            format!("udpin:127.0.0.1:{port}"),
            "--clock".to_owned(),
            "source".to_owned(),
        ]);
    }
    let mut supervisor =
        ChildGuard::spawn("supervisor", &with_prefix(sup_args, prefix), Stdio::null())?;
    let mut recorder = match &c.record {
        Some(tlog_path) => Some(ChildGuard::spawn(
            "recorder",
            &with_prefix(
                vec!["record".into(), "--out".into(), path_arg(tlog_path)],
                prefix,
            ),
            Stdio::null(),
        )?),
        None => None,
    };
    let mut mirror = spawn_mirror(c.gcs.as_deref(), prefix)?;
    let subscribers = 1 + usize::from(recorder.is_some()) + usize::from(mirror.is_some());
    let air_args = aircraft_args(c, paths, subscribers, udp_port, mirror.is_some());
    let mut aircraft =
        ChildGuard::spawn("aircraft", &with_prefix(air_args, prefix), Stdio::piped())?;
    let bar = if c.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        let b = indicatif::ProgressBar::new(u64::from(c.n));
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} touchdowns {pos}/{len} [{bar:40}] {elapsed} eta {eta}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    };
    if let Some(out) = aircraft.take_stdout() {
        // Read on a thread, so a signal ends the wait at once whatever the aircraft does.
        let (tx, rx) = mpsc::channel::<u64>();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines() {
                let Ok(line) = line else { break };
                if let Some(rest) = line.strip_prefix("progress ")
                    && let Some(done) = rest
                        .split_whitespace()
                        .next()
                        .and_then(|d| d.parse::<u64>().ok())
                    && tx.send(done).is_err()
                {
                    break;
                }
            }
        });
        loop {
            match rx.recv_timeout(Duration::from_millis(20)) {
                Ok(done) => bar.set_position(done),
                Err(mpsc::RecvTimeoutError::Timeout) => {}
                Err(mpsc::RecvTimeoutError::Disconnected) => break,
            }
            if transport::shutdown_requested() {
                break;
            }
        }
    }
    bar.finish_and_clear();
    let status = if transport::shutdown_requested() {
        // all children end at once: a signal ends the campaign within 200 ms
        supervisor.signal_terminate();
        if let Some(r) = recorder.as_mut() {
            r.signal_terminate();
        }
        if let Some(m) = mirror.as_mut() {
            m.signal_terminate();
        }
        aircraft.terminate();
        return Err(CampaignError::Interrupted);
    } else {
        aircraft.wait(Duration::from_secs(60))?
    };
    // The recorder drains its buffer on SIGTERM; a failure means the log is incomplete.
    let recorded = recorder.as_mut().map(ChildGuard::terminate);
    if let Some(m) = mirror.as_mut() {
        m.terminate();
    }
    supervisor.terminate();
    if let Some(rec) = recorded
        && !rec.is_some_and(|s| s.success())
    {
        return Err(ChildError::Failed(format!(
            "the recorder failed ({rec:?}): {} is incomplete",
            c.record
                .as_deref()
                .map_or_else(String::new, |p| p.display().to_string())
        ))
        .into());
    }
    if !status.success() {
        return Err(ChildError::Failed(format!("the aircraft process failed ({status})")).into());
    }
    Ok(())
}

/// Scores the flights a run wrote and writes `campaign.json` (and `campaign.png`).
#[allow(clippy::too_many_arguments)]
fn finish(
    c: &CampaignRun,
    paths: &Paths,
    funnel: &perch_shared::funnel::Funnel,
    truth: &SharedSimTruth,
    window: Window,
    commands: &[Command],
    faults: Faults,
    sensors: &SensorFile,
    flights_path: &std::path::Path,
    summary_path: &std::path::Path,
    sup_stats: &std::path::Path,
) -> Result<(), CampaignError> {
    let flights: Vec<FlightReport> = report::read_jsonl(flights_path)?;
    let summary: AircraftSummary =
        serde_json::from_slice(&std::fs::read(summary_path).map_err(io_err(summary_path))?)
            .map_err(|e| CampaignError::Input(format!("{}: {e}", summary_path.display())))?;
    let sup: Option<SupervisorStats> = std::fs::read(sup_stats)
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok());
    let score = scoring::score(&flights, commands, funnel);
    let campaign = CampaignReport {
        seed: c.seed,
        n: c.n,
        funnel: path_arg(&c.funnel),
        funnel_model_id: funnel.data().header.model_id.as_str().to_owned(),
        noise: faults,
        sensors: *sensors,
        mode: match (c.in_process.is_some(), c.transport) {
            (true, _) => "in-process",
            (false, CampaignTransport::Iceoryx2) => "iceoryx2",
            (false, CampaignTransport::Udp) => "udp",
        }
        .to_owned(),
        approach: ApproachConfig::default(),
        window,
        score: score.clone(),
        latency: summary.latency,
        frames_per_second: summary.frames_per_second,
        frames: summary.frames,
        dropped_frames: summary.dropped,
        corrupted_frames: summary.corrupted,
        crc_rejected_by_supervisor: sup.map(|s| s.engine.bad_crc),
        transport_lost_frames: sup.map(|s| s.lost_frames),
        wall_time_s: summary.wall_time_s,
    };
    report::write_atomic(&paths.campaign, &report::pretty_json(&campaign)?)?;
    if !c.no_plot {
        let title = format!(
            "perch SITL: {} touchdowns, seed {}, funnel {}",
            c.n,
            c.seed,
            funnel.data().header.model_id.as_str()
        );
        crate::plot::campaign_png(
            &paths.picture,
            funnel,
            truth,
            window,
            &flights,
            &score.confusion,
            &title,
        )?;
    }
    let m = score.confusion;
    println!(
        "campaign: GO&perched {} GO&failed {} NO-GO&perched {} NO-GO&failed {}; coverage of truly safe {}; latency p50 {:.1} us p99 {:.1} us max {:.1} us; {:.0} frames/s; {} dropped, {} corrupted",
        m.go_perched,
        m.go_failed,
        m.no_go_perched,
        m.no_go_failed,
        score
            .coverage_of_truly_safe
            .map_or("n/a".into(), |c| format!("{:.1} %", 100.0 * c)),
        summary.latency.p50_us,
        summary.latency.p99_us,
        summary.latency.max_us,
        summary.frames_per_second,
        summary.dropped,
        summary.corrupted
    );
    let pct = |v: Option<f64>| v.map_or("n/a".into(), |v| format!("{:.2} %", 100.0 * v));
    println!(
        "campaign: touchdowns inside the funnel {}: go_recall_inside {}, false_go_around_inside {}, go_failed {}; wall time {:.1} s",
        score.inside.touchdowns_inside,
        pct(score.go_recall_inside),
        pct(score.false_go_around_inside),
        score.go_failed,
        summary.wall_time_s
    );
    println!("campaign: wrote {}", c.out.join("campaign.json").display());
    if !score.soundness_violations.is_empty() {
        return Err(CampaignError::Soundness(score.soundness_violations.clone()));
    }
    Ok(())
}
