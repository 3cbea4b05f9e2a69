//! The `perch-sitl supervisor` process over iceoryx2: loads the funnel, hosts the firmware
//! until SIGINT/SIGTERM with a wall-clock watchdog (stale telemetry, dead publishers), and
//! writes its statistics. The watchdog only ever says NO-GO.

use core::time::Duration;
use std::path::PathBuf;
use std::time::Instant;

use perch_shared::funnel::file::{self, FileError};

use super::engine::{DecisionEngine, EngineCounters, FirmwareEngine, report_signer};
use super::session::SupervisorCore;
use crate::error::Exit;
use crate::funnel_io::FunnelIoError;
use crate::reason;
use crate::report::{self, ReportError};
use crate::transport::{self, DecisionPublisher, TelemetrySubscriber, Transport, TransportError};

/// Why the supervisor process could not serve, or stopped on a failure.
#[derive(Debug, thiserror::Error)]
pub enum SupervisorError {
    /// Bad input: a funnel or configuration the firmware refuses.
    #[error("{0}")]
    Input(String),
    /// The funnel file.
    #[error(transparent)]
    Funnel(#[from] FunnelIoError),
    /// Transport.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// Its statistics could not be written.
    #[error(transparent)]
    Report(#[from] ReportError),
}

impl From<FileError> for SupervisorError {
    fn from(e: FileError) -> Self {
        SupervisorError::Funnel(e.into())
    }
}

impl Exit for SupervisorError {
    fn is_input(&self) -> bool {
        match self {
            SupervisorError::Input(_) | SupervisorError::Funnel(_) => true,
            SupervisorError::Transport(e) => e.is_input(),
            SupervisorError::Report(e) => e.is_input(),
        }
    }
}

/// Settings of the supervisor loop. Defaults are documented per field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SupervisorOptions {
    /// No frame for this long (wall clock) is NO-GO, stale (ms). Default 100.
    pub stale_ms: u64,
    /// Busy-poll this long after the last frame before sleeping between polls (µs). Default
    /// 20 000: frames at ≥ 100 Hz keep the loop spinning, so latency stays in microseconds.
    pub spin_us: u64,
    /// Sleep between polls once idle (µs). Default 200.
    pub idle_sleep_us: u64,
    /// Interval of the dead-node scan while silent (ms). Default 50.
    pub liveness_check_ms: u64,
    /// On silence, also tick the engine at the extrapolated time so its own staleness rules
    /// apply (default true). Replay turns it off: its decisions then depend on frames only.
    pub tick_engine_on_silence: bool,
}

impl Default for SupervisorOptions {
    fn default() -> Self {
        Self {
            stale_ms: 100,
            spin_us: 20_000,
            idle_sleep_us: 200,
            liveness_check_ms: 50,
            tick_engine_on_silence: true,
        }
    }
}

/// What a supervisor run did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct SupervisorStats {
    /// Frames processed.
    pub frames: u64,
    /// Engine counters (CRC-valid frames, bad CRC, garbage bytes, decisions).
    pub engine: EngineCounters,
    /// Sessions (flights) started.
    pub sessions: u64,
    /// Records published (frame and watchdog).
    pub records: u64,
    /// Watchdog stale events.
    pub stale_events: u64,
    /// Dead nodes detected and cleaned up while the telemetry was silent.
    pub dead_nodes_cleaned: u64,
    /// Frames the subscriber lost to buffer overflow (gaps in the frame index).
    pub lost_frames: u64,
}

/// One supervisor process: the funnel it serves, the firmware's configuration, the loop's
/// settings and where its statistics go.
#[derive(Debug, Clone, PartialEq)]
pub struct SupervisorRun {
    /// Isolation prefix (else $PERCH_SITL_PREFIX).
    pub service_prefix: Option<String>,
    /// Funnel artifact (binary or JSON).
    pub funnel: PathBuf,
    /// The firmware's configuration.
    pub firmware: perch_firmware::SupervisorConfig,
    /// The loop's settings.
    pub options: SupervisorOptions,
    /// Write the run's statistics here on exit (JSON).
    pub stats: Option<PathBuf>,
}

/// The supervisor process: loads the funnel, hosts the firmware on it until SIGINT/SIGTERM,
/// then reports its statistics. A funnel or configuration the firmware refuses is an error
/// before anything is served.
pub fn serve(s: &SupervisorRun) -> Result<(), SupervisorError> {
    let prefix = transport::checked_prefix(s.service_prefix.as_deref())?;
    let loaded = file::load(&s.funnel)?;
    let artifact = loaded.sealed_binary().map_err(FileError::Encode)?;
    let engine = FirmwareEngine::new(s.firmware, &artifact).map_err(SupervisorError::Input)?;
    report_signer(&s.funnel, &s.firmware, &artifact);
    let node = format!("perch_supervisor_{}", std::process::id());
    let t = Transport::open(&node, prefix.as_deref())?;
    let mut core = SupervisorCore::new(engine);
    eprintln!(
        "supervisor: serving {} (funnel {})",
        transport::service_name(prefix.as_deref(), transport::TELEMETRY_SERVICE),
        s.funnel.display()
    );
    let stats = run(&t, &mut core, s.options)?;
    report::report_supervisor_stats(&stats, s.stats.as_deref())?;
    Ok(())
}

/// Runs the supervisor until SIGINT/SIGTERM.
pub fn run<E: DecisionEngine>(
    transport: &Transport,
    core: &mut SupervisorCore<E>,
    options: SupervisorOptions,
) -> Result<SupervisorStats, TransportError> {
    let subscriber = transport.telemetry_subscriber()?;
    let publisher = transport.decision_publisher()?;
    run_with(transport, &subscriber, &publisher, core, options)
}

fn micros(d: Duration) -> u64 {
    u64::try_from(d.as_micros()).unwrap_or(u64::MAX)
}

/// Runs with given ports (the loop body of [`run`]).
pub fn run_with<E: DecisionEngine>(
    transport: &Transport,
    subscriber: &TelemetrySubscriber,
    publisher: &DecisionPublisher,
    core: &mut SupervisorCore<E>,
    options: SupervisorOptions,
) -> Result<SupervisorStats, TransportError> {
    let mut stats = SupervisorStats::default();
    let mut last_frame_at: Option<Instant> = None;
    let mut stale_reported = false;
    let mut last_liveness = Instant::now();
    let mut last_index: Option<(u32, u32)> = None;
    let mut polls: u32 = 0;
    let mut send_error: Option<TransportError> = None;
    let stale = Duration::from_millis(options.stale_ms);
    let spin = Duration::from_micros(options.spin_us);
    let liveness = Duration::from_millis(options.liveness_check_ms);
    loop {
        let mut got = false;
        while let Some(frame) = transport::receive_frame(subscriber)? {
            got = true;
            if let Some((f, i)) = last_index
                && f == frame.flight_id
                && frame.frame_index > i.saturating_add(1)
            {
                stats.lost_frames += u64::from(frame.frame_index - i - 1);
            }
            last_index = Some((frame.flight_id, frame.frame_index));
            core.on_frame(&frame, |rec| {
                if send_error.is_none() {
                    match transport::publish_decision(publisher, rec) {
                        Ok(()) => stats.records += 1,
                        Err(e) => send_error = Some(e),
                    }
                }
            });
            if let Some(e) = send_error.take() {
                return Err(e);
            }
        }
        let now = Instant::now();
        if got {
            last_frame_at = Some(now);
            stale_reported = false;
            polls = polls.wrapping_add(1);
            // Signals are checked every few hundred polls while busy (the check takes a lock).
            if polls.is_multiple_of(256) && transport::shutdown_requested() {
                break;
            }
            continue;
        }
        let idle_for = last_frame_at.map(|t| now.duration_since(t));
        // Watchdog: silence after frames is stale.
        if let Some(idle) = idle_for
            && idle >= stale
            && !stale_reported
        {
            stale_reported = true;
            stats.stale_events += 1;
            for rec in core.on_silence(
                reason::WATCHDOG_STALE,
                micros(idle),
                options.tick_engine_on_silence,
            ) {
                transport::publish_decision(publisher, rec)?;
                stats.records += 1;
            }
            eprintln!(
                "supervisor: NO-GO stale: no telemetry for {} ms (flight {})",
                idle.as_millis(),
                core.session_flight().unwrap_or(0)
            );
        }
        // Liveness: a dead publisher's node is cleaned so its restart can connect.
        if idle_for.is_none_or(|i| i >= stale) && now.duration_since(last_liveness) >= liveness {
            last_liveness = now;
            if transport.dead_nodes() > 0 {
                let cleaned = transport.cleanup_dead_nodes();
                if cleaned > 0 {
                    stats.dead_nodes_cleaned += cleaned;
                    let silent = idle_for.map_or(0, micros);
                    for rec in core.on_silence(
                        reason::WATCHDOG_PUBLISHER_DEAD,
                        silent,
                        options.tick_engine_on_silence,
                    ) {
                        transport::publish_decision(publisher, rec)?;
                        stats.records += 1;
                    }
                    eprintln!("supervisor: NO-GO: a peer died; cleaned up {cleaned} dead node(s)");
                }
            }
        }
        if idle_for.is_some_and(|i| i < spin) {
            std::hint::spin_loop();
            polls = polls.wrapping_add(1);
            if polls.is_multiple_of(4096) && transport::shutdown_requested() {
                break;
            }
        } else if !transport.cycle(Duration::from_micros(options.idle_sleep_us)) {
            break;
        }
    }
    stats.frames = core.frames();
    stats.sessions = core.sessions();
    stats.engine = core.engine().counters();
    Ok(stats)
}
