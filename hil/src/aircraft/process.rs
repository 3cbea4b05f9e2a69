//! The `perch-sitl aircraft` process: flies a list of touchdowns through the supervisor over
//! iceoryx2 (lockstep, or paced at a multiple of real time), then writes one report per flight,
//! the firmware's decisions and a summary (frames, faults, latency). It never decides anything:
//! the verdicts it reports are the supervisor's, the outcomes the truth's.

use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use perch_shared::funnel::file::{self, FileError};

use super::flight::{FlightReport, fly};
use super::plan::{Command as FlightCommand, FlightPlan, Stratum};
use crate::approach::ApproachConfig;
use crate::error::{Exit, FileIoError, io_err};
use crate::funnel_io::FunnelIoError;
use crate::link::{
    DEFAULT_ANSWER_TIMEOUT_MS, DirectLink, Link, LinkError, LockstepLink, PacedLink,
};
use crate::mav::aircraft_link::MavlinkLink;
use crate::mav::error::MavError;
use crate::report::{
    self, AircraftSummary, DecisionLine, ReportError, is_decision, latency_summary,
};
use crate::seed::{flight_seed, stream};
use crate::sensors::SensorFile;
use crate::supervisor::{FirmwareEngine, SupervisorCore};
use crate::telemetry::{Faults, TelemetryConfig};
use crate::transport::{self, Transport, TransportError};
use crate::truth::{SharedSimTruth, TouchdownState};
use crate::wire::{DecisionRecord, DecisionSource};

/// Why an aircraft run ended without flying its flights.
#[derive(Debug, thiserror::Error)]
pub enum AircraftError {
    /// Bad input.
    #[error("{0}")]
    Input(String),
    /// File I/O.
    #[error(transparent)]
    Io(#[from] FileIoError),
    /// The funnel the airframe is read from.
    #[error(transparent)]
    Funnel(#[from] FunnelIoError),
    /// The link to the supervisor failed.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// A MAVLink link could not be opened.
    #[error(transparent)]
    Mav(#[from] MavError),
    /// Transport.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// Its reports could not be written.
    #[error(transparent)]
    Report(#[from] ReportError),
    /// An in-process worker thread panicked.
    #[error("an in-process worker panicked")]
    WorkerPanicked,
    /// Interrupted by a signal (the reports of the flights flown are written).
    #[error("interrupted")]
    Interrupted,
}

impl From<FileError> for AircraftError {
    fn from(e: FileError) -> Self {
        AircraftError::Funnel(e.into())
    }
}

impl Exit for AircraftError {
    fn is_input(&self) -> bool {
        match self {
            AircraftError::Input(_) | AircraftError::Funnel(_) => true,
            AircraftError::Io(e) => e.is_input(),
            AircraftError::Link(e) => e.is_input(),
            AircraftError::Mav(e) => e.is_input(),
            AircraftError::Transport(e) => e.is_input(),
            AircraftError::Report(e) => e.is_input(),
            AircraftError::WorkerPanicked | AircraftError::Interrupted => false,
        }
    }

    fn is_interrupt(&self) -> bool {
        match self {
            AircraftError::Interrupted => true,
            AircraftError::Link(e) => e.is_interrupt(),
            AircraftError::Mav(e) => e.is_interrupt(),
            _ => false,
        }
    }
}

/// The supervisor of an in-process run: the firmware configuration and the funnel artifact's
/// bytes (each worker thread hosts its own engine on them).
#[derive(Debug, Clone, PartialEq)]
pub struct InProcess {
    /// Firmware configuration.
    pub firmware: perch_firmware::SupervisorConfig,
    /// The binary funnel artifact.
    pub artifact: Vec<u8>,
    /// Worker threads (each flies a contiguous share of the flights).
    pub threads: usize,
}

/// Which touchdowns an aircraft process flies.
#[derive(Debug, Clone, PartialEq)]
pub enum Flights {
    /// A JSON list of commands, as a campaign writes them.
    File(PathBuf),
    /// These commanded states, one flight each.
    States(Vec<TouchdownState>),
    /// This many states drawn uniformly over 90..105 deg, -90..30 deg/s.
    Uniform(u32),
}

/// One aircraft process: what it flies, how, and where it reports.
#[derive(Debug, Clone, PartialEq)]
pub struct AircraftRun {
    /// Isolation prefix (else $PERCH_SITL_PREFIX).
    pub service_prefix: Option<String>,
    /// The touchdowns.
    pub flights: Flights,
    /// Seed of every random choice.
    pub seed: u64,
    /// First flight id (of [`Flights::States`] and [`Flights::Uniform`]).
    pub flight_offset: u32,
    /// Sensor and link faults.
    pub faults: Faults,
    /// Draw each flight's sensor biases within this model's bounds (else `faults`' biases).
    pub flight_biases: Option<SensorFile>,
    /// Fly against a firmware engine in this process (no transport) instead of over iceoryx2.
    pub in_process: Option<InProcess>,
    /// Publish at real time × this (paced) instead of lockstep.
    pub speed: Option<f64>,
    /// Telemetry subscribers to wait for before the first frame.
    pub wait_subscribers: usize,
    /// How long to wait for them (s).
    pub connect_timeout_s: f64,
    /// Flight reports, one JSON line per flight.
    pub report: Option<PathBuf>,
    /// Decisions, one JSON line each.
    pub decisions: Option<PathBuf>,
    /// Summary JSON (frames, faults, latency).
    pub summary: Option<PathBuf>,
    /// Print `progress DONE TOTAL` lines on stdout.
    pub progress: bool,
    /// Telemetry rates and wall heading (validated by [`run`]).
    pub telemetry: TelemetryConfig,
    /// Approach and disturbances (validated by [`run`]).
    pub approach: ApproachConfig,
    /// Fly the airframe of this funnel artifact's header; default: the nominal airframe.
    pub airframe_of: Option<PathBuf>,
    /// Fly on this MAVLink link (lockstep) instead of iceoryx2.
    pub mavlink: Option<String>,
}

/// The flights' commands, flight ids counting from the offset (a file keeps its own).
fn commands(r: &AircraftRun) -> Result<Vec<FlightCommand>, AircraftError> {
    let states: Vec<TouchdownState> = match &r.flights {
        Flights::File(path) => {
            let bytes = std::fs::read(path).map_err(io_err(path))?;
            return serde_json::from_slice(&bytes).map_err(|e| {
                AircraftError::Input(format!("{}: not a command list: {e}", path.display()))
            });
        }
        Flights::Uniform(n) => {
            use rand::{RngExt, SeedableRng};
            (0..*n)
                .map(|i| {
                    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(flight_seed(
                        r.seed,
                        r.flight_offset + i,
                        stream::COMMAND,
                    ));
                    TouchdownState {
                        q_a_deg: rng.random_range(90.0..105.0),
                        q_a_dot_deg_s: rng.random_range(-90.0..30.0),
                    }
                })
                .collect()
        }
        Flights::States(states) => states.clone(),
    };
    Ok(states
        .into_iter()
        .zip(r.flight_offset..)
        .map(|(state, flight_id)| FlightCommand {
            flight_id,
            state,
            stratum: Stratum::Uniform,
        })
        .collect())
}

/// Flies an aircraft process's flights and writes its reports.
pub fn run(r: &AircraftRun) -> Result<(), AircraftError> {
    let prefix = transport::checked_prefix(r.service_prefix.as_deref())?;
    let faults = r.faults;
    let telemetry = r.telemetry;
    telemetry.validate().map_err(AircraftError::Input)?;
    let approach = r.approach;
    approach.validate().map_err(AircraftError::Input)?;
    // A MAVLink link is opened before any work: a bad string or a port in use exits 2.
    let socket = match &r.mavlink {
        Some(url) if r.in_process.is_none() => Some(crate::mav::open_link(url)?),
        _ => None,
    };
    let commands = commands(r)?;
    let airframe = match &r.airframe_of {
        Some(path) => file::load(path)?.funnel.data().header.airframe,
        None => perch_shared::model::Airframe::nominal(),
    };
    let truth = SharedSimTruth::new(airframe).map_err(AircraftError::Input)?;
    let fly_one = |c: &FlightCommand, link: &mut dyn Link| {
        let plan = FlightPlan::new(
            c.flight_id,
            c.state,
            approach,
            flight_seed(r.seed, c.flight_id, stream::GUSTS),
        );
        let noise_seed = flight_seed(r.seed, c.flight_id, stream::NOISE);
        let faults = r
            .flight_biases
            .map_or(faults, |s| s.flight_biases(faults, r.seed, c.flight_id));
        let mut report = fly(&plan, telemetry, faults, noise_seed, &truth, link)?;
        // Only the decisions are written; a status record per frame would hold the whole
        // run in memory (8.6 GB for 10⁵ flights).
        report.decisions.retain(is_decision);
        report.decisions.shrink_to_fit();
        Ok(report)
    };
    if let Some(ip) = &r.in_process {
        let started = Instant::now();
        let reports = fly_in_process(ip, &commands, r.progress, &fly_one)?;
        let wall = started.elapsed().as_secs_f64();
        return write_outputs(r, reports, 0, wall, false);
    }
    let connect = Duration::from_secs_f64(r.connect_timeout_s.max(0.0));
    let answer = Duration::from_millis(DEFAULT_ANSWER_TIMEOUT_MS);
    if let Some(socket) = socket {
        let link = MavlinkLink::connect(socket, telemetry.system_id, connect, answer)?;
        return fly_on_mavlink(r, &commands, link, &fly_one);
    }
    let node = format!("perch_aircraft_{}", std::process::id());
    let t = Transport::open(&node, prefix.as_deref())?;
    enum AnyLink<'t> {
        Lockstep(LockstepLink),
        Paced(PacedLink<'t>),
    }
    let mut link = match r.speed {
        None => AnyLink::Lockstep(LockstepLink::connect(
            &t,
            r.wait_subscribers,
            connect,
            answer,
        )?),
        Some(speed) => {
            crate::link::check_speed(speed).map_err(AircraftError::Input)?;
            wait_for_subscribers(&t, r.wait_subscribers, connect)?;
            AnyLink::Paced(PacedLink::new(&t, speed)?)
        }
    };
    let started = Instant::now();
    let mut reports: Vec<FlightReport> = Vec::with_capacity(commands.len());
    let mut late_decisions: Vec<DecisionRecord> = Vec::new();
    let mut watchdog = 0u64;
    let total = commands.len();
    let mut interrupted = false;
    for (done, c) in commands.iter().enumerate() {
        let any: &mut dyn Link = match &mut link {
            AnyLink::Lockstep(l) => l,
            AnyLink::Paced(l) => l,
        };
        let result = fly_one(c, any);
        let report = match result {
            Ok(r) => r,
            Err(LinkError::Interrupted) => {
                interrupted = true;
                break;
            }
            Err(e) => return Err(e.into()),
        };
        if let AnyLink::Lockstep(l) = &mut link {
            watchdog += l
                .stray
                .iter()
                .filter(|r| r.source() == DecisionSource::Watchdog)
                .count() as u64;
            l.stray.clear();
        }
        reports.push(report);
        if r.progress {
            let mut out = std::io::stdout().lock();
            let _ = writeln!(out, "progress {} {}", done + 1, total);
            let _ = out.flush();
        }
    }
    if let AnyLink::Paced(l) = &mut link {
        // Paced: answers may still be in flight; collect them for a moment.
        let late = l.linger(Duration::from_millis(300))?;
        late_decisions.extend(late.iter().filter(|r| is_decision(r)).copied());
        watchdog += late
            .iter()
            .filter(|r| r.source() == DecisionSource::Watchdog)
            .count() as u64;
    }
    let wall = started.elapsed().as_secs_f64();
    let mut out = write_outputs_with(r, reports, late_decisions, watchdog, wall);
    if interrupted {
        out = Err(AircraftError::Interrupted);
    }
    out
}

/// Waits up to `connect` for `wanted` telemetry subscribers (a paced aircraft publishes into
/// the void otherwise).
fn wait_for_subscribers(
    t: &Transport,
    wanted: usize,
    connect: Duration,
) -> Result<(), AircraftError> {
    let start = Instant::now();
    while t.telemetry_subscribers() < wanted {
        if start.elapsed() > connect {
            return Err(AircraftError::Link(LinkError::NoPeer {
                waited_ms: connect.as_millis() as u64,
                subscribers: t.telemetry_subscribers(),
                wanted,
            }));
        }
        if !t.cycle(Duration::from_millis(5)) {
            return Err(AircraftError::Interrupted);
        }
    }
    Ok(())
}

/// Flies `commands` one after the other on a lockstep MAVLink link and writes the reports.
fn fly_on_mavlink<F>(
    r: &AircraftRun,
    commands: &[FlightCommand],
    mut link: MavlinkLink,
    fly_one: &F,
) -> Result<(), AircraftError>
where
    F: Fn(&FlightCommand, &mut dyn Link) -> Result<FlightReport, LinkError>,
{
    let started = Instant::now();
    let mut reports = Vec::with_capacity(commands.len());
    let mut interrupted = false;
    for (done, c) in commands.iter().enumerate() {
        match fly_one(c, &mut link) {
            Ok(report) => reports.push(report),
            Err(LinkError::Interrupted) => {
                interrupted = true;
                break;
            }
            Err(e) => return Err(e.into()),
        }
        if r.progress {
            let mut out = std::io::stdout().lock();
            let _ = writeln!(out, "progress {} {}", done + 1, commands.len());
            let _ = out.flush();
        }
    }
    let wall = started.elapsed().as_secs_f64();
    write_outputs(r, reports, link.watchdog, wall, interrupted)
}

/// Flies `commands` against in-process firmware engines, `ip.threads` workers each with its
/// own engine and a contiguous share of the flights; reports in flight order. Deterministic:
/// every flight starts a new session and draws from its own seeds.
fn fly_in_process<F>(
    ip: &InProcess,
    commands: &[FlightCommand],
    progress: bool,
    fly_one: &F,
) -> Result<Vec<FlightReport>, AircraftError>
where
    F: Fn(&FlightCommand, &mut dyn Link) -> Result<FlightReport, LinkError> + Sync,
{
    let threads = ip.threads.clamp(1, 64).min(commands.len().max(1));
    let share = commands.len().div_ceil(threads);
    let done = std::sync::atomic::AtomicUsize::new(0);
    let total = commands.len();
    let results: Vec<Result<Vec<FlightReport>, AircraftError>> = std::thread::scope(|scope| {
        let handles: Vec<_> = commands
            .chunks(share.max(1))
            .map(|part| {
                let done = &done;
                scope.spawn(move || -> Result<Vec<FlightReport>, AircraftError> {
                    let engine = FirmwareEngine::new(ip.firmware, &ip.artifact)
                        .map_err(AircraftError::Input)?;
                    let mut link = DirectLink {
                        core: SupervisorCore::new(engine),
                    };
                    let mut out = Vec::with_capacity(part.len());
                    for c in part {
                        if transport::shutdown_requested() {
                            return Err(AircraftError::Interrupted);
                        }
                        out.push(fly_one(c, &mut link)?);
                        let n = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                        if progress && (n.is_multiple_of(100) || n == total) {
                            let mut o = std::io::stdout().lock();
                            let _ = writeln!(o, "progress {n} {total}");
                            let _ = o.flush();
                        }
                    }
                    Ok(out)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or(Err(AircraftError::WorkerPanicked)))
            .collect()
    });
    let mut reports = Vec::with_capacity(commands.len());
    for r in results {
        reports.extend(r?);
    }
    Ok(reports)
}

fn write_outputs(
    r: &AircraftRun,
    reports: Vec<FlightReport>,
    watchdog: u64,
    wall: f64,
    interrupted: bool,
) -> Result<(), AircraftError> {
    let out = write_outputs_with(r, reports, Vec::new(), watchdog, wall);
    if interrupted {
        Err(AircraftError::Interrupted)
    } else {
        out
    }
}

/// Writes the flight reports, the decisions and the summary of a run.
fn write_outputs_with(
    r: &AircraftRun,
    mut reports: Vec<FlightReport>,
    late_decisions: Vec<DecisionRecord>,
    watchdog: u64,
    wall: f64,
) -> Result<(), AircraftError> {
    let mut latencies: Vec<u64> = Vec::new();
    let mut decision_latencies: Vec<u64> = Vec::new();
    let mut decisions: Vec<DecisionRecord> = Vec::new();
    for report in &mut reports {
        latencies.append(&mut report.latencies_ns);
        decision_latencies.append(&mut report.decision_latencies_ns);
        decisions.extend(report.decisions.iter().filter(|r| is_decision(r)).copied());
    }
    decisions.extend(late_decisions);
    let mut summary = AircraftSummary {
        flights: reports.len() as u64,
        wall_time_s: wall,
        watchdog_records: watchdog,
        ..AircraftSummary::default()
    };
    for r in &reports {
        summary.frames += r.frames;
        summary.dropped += r.dropped;
        summary.corrupted += r.corrupted;
    }
    summary.published = summary.frames - summary.dropped;
    summary.frames_per_second = if wall > 0.0 {
        summary.published as f64 / wall
    } else {
        0.0
    };
    summary.latency = latency_summary(&mut latencies);
    summary.decision_latency = latency_summary(&mut decision_latencies);
    if let Some(p) = &r.report {
        report::write_atomic(p, &report::jsonl(reports.iter())?)?;
    }
    if let Some(p) = &r.decisions {
        report::write_atomic(
            p,
            &report::jsonl(decisions.iter().map(DecisionLine::from_record))?,
        )?;
    }
    let text = report::pretty_json(&summary)?;
    if let Some(p) = &r.summary {
        report::write_atomic(p, &text)?;
    }
    eprintln!(
        "aircraft: {} flights, {} frames ({} dropped, {} corrupted), latency p50 {:.1} us p99 {:.1} us max {:.1} us (decision frames p50 {:.1} us p99 {:.1} us), {:.0} frames/s",
        summary.flights,
        summary.frames,
        summary.dropped,
        summary.corrupted,
        summary.latency.p50_us,
        summary.latency.p99_us,
        summary.latency.max_us,
        summary.decision_latency.p50_us,
        summary.decision_latency.p99_us,
        summary.frames_per_second
    );
    Ok(())
}
