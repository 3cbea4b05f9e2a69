//! The supervisor on a live MAVLink link (`perch-sitl supervisor --mavlink URL`): hosts the
//! firmware core ([`SupervisorCore`]) on frames that arrive from any MAVLink source — a SITL
//! aircraft, MAVProxy, ArduPilot or PX4 — and answers on the same link with the firmware's
//! decision messages (`crate::decision_frames`) and its own HEARTBEAT as an onboard
//! controller (component 191).
//!
//! What it does around the firmware, and never more: drops frames of foreign systems (counted),
//! answers TIMESYNC, asks an autopilot for the message rates the declared sensor model needs
//! (MAV_CMD_SET_MESSAGE_INTERVAL, once per autopilot heartbeat source), says in a STATUSTEXT
//! when the attitude stream is slower than declared, says on stderr when the link is silent,
//! and NO-GOs on staleness through the same watchdog as the iceoryx2 supervisor. It never turns
//! a NO-GO into a GO and never invents a decision.
//!
//! Time: with [`Clock::Wall`] (live sources) a frame's `now_us` is the wall clock at its
//! arrival; with [`Clock::Source`] (a SITL aircraft or a replay) it is the time of the source's
//! latest `SYSTEM_TIME` from [`SIM_CLOCK_COMPONENT_ID`], so decisions depend on the frames and
//! their simulated receive times only and equal the iceoryx2 and in-process runs.

use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use mavlink::MessageData;
use mavlink::dialects::common::{
    ATTITUDE_DATA, ATTITUDE_QUATERNION_DATA, DISTANCE_SENSOR_DATA, EXTENDED_SYS_STATE_DATA,
    LOCAL_POSITION_NED_DATA, MavMessage, MavSeverity, TIMESYNC_DATA,
};

use super::frames::{
    self, HEARTBEAT_ID, OwnedFrame, SIM_CLOCK_COMPONENT_ID, STREAM_STALL, SYSTEM_TIME_ID, Splitter,
    TIMESYNC_ID,
};
use super::socket::{MAX_DATAGRAM_BYTES, MavSocket};
use crate::decision_frames::{self, DECISION_COMPONENT_ID};
use crate::reason;
use crate::report::is_decision;
use crate::report::{LatencySummary, latency_summary};
use crate::supervisor::{DecisionEngine, SupervisorCore, SupervisorStats};
use crate::transport;
use crate::wire::{DecisionRecord, TelemetryFrame};

/// Where a frame's `now_us` comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Clock {
    /// The wall clock at arrival (live autopilots).
    Wall,
    /// The source's simulation clock: `SYSTEM_TIME` from component 25 before each frame
    /// (perch-sitl's aircraft).
    Source,
}

/// The message rates the supervisor needs (from the declared sensor model).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NeededRates {
    /// Attitude (ATTITUDE or ATTITUDE_QUATERNION) and landed state (Hz).
    pub attitude_hz: u32,
    /// DISTANCE_SENSOR and LOCAL_POSITION_NED (Hz).
    pub range_hz: u32,
}

/// Settings of the MAVLink supervisor loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HostOptions {
    /// Where `now_us` comes from.
    pub clock: Clock,
    /// The source's system id; frames of other systems are dropped and counted.
    pub source_system: u8,
    /// The supervisor's own system id (its frames carry it, component 191).
    pub own_system: u8,
    /// No frame for this long is NO-GO, stale (ms).
    pub stale_ms: u64,
    /// No traffic at all for this long is reported on stderr (s).
    pub no_traffic_s: f64,
    /// The rates the declared sensor model needs.
    pub rates: NeededRates,
}

/// What a MAVLink supervisor run did (written with `--stats`).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LinkStats {
    /// The supervisor's counters, as for iceoryx2.
    #[serde(flatten)]
    pub supervisor: SupervisorStats,
    /// Datagrams (or stream reads) received.
    pub datagrams: u64,
    /// Bytes received.
    pub bytes: u64,
    /// Bytes outside any CRC-valid frame (garbage, bad CRC, unknown ids) on the link.
    pub link_garbage_bytes: u64,
    /// CRC-valid frames of foreign systems, dropped.
    pub foreign_system_frames: u64,
    /// Times a stream (TCP, serial) stalled on a frame candidate that was none, and what it
    /// held was rescanned (`frames::STREAM_STALL`).
    pub stream_stalls: u64,
    /// Simulation-clock frames (`SYSTEM_TIME` from component 25).
    pub clock_frames: u64,
    /// TIMESYNC requests answered.
    pub timesync_answered: u64,
    /// MAV_CMD_SET_MESSAGE_INTERVAL requests sent.
    pub interval_requests: u64,
    /// STATUSTEXTs saying the attitude stream is slower than declared.
    pub slow_stream_warnings: u64,
    /// Times the link was reported silent.
    pub no_traffic_reports: u64,
    /// Decisions sent.
    pub decisions_sent: u64,
    /// From the arrival of a frame that caused a decision to the send of its decision frames.
    pub decision_latency: LatencySummary,
    /// From the arrival of any frame to the end of its processing (answers sent).
    pub frame_latency: LatencySummary,
}

/// Period of the supervisor's own HEARTBEAT.
const HEARTBEAT_PERIOD: Duration = Duration::from_secs(1);
/// Longest single wait for traffic, so a termination request ends the loop promptly.
const POLL_SLICE: Duration = Duration::from_millis(20);
/// Window over which the attitude rate is measured (µs of `now_us`).
const RATE_WINDOW_US: u64 = 1_000_000;
/// A gap between attitude samples that restarts the rate window (µs).
const RATE_GAP_US: u64 = 250_000;
/// The start of the link layer's own STATUSTEXTs (never `"PERCH "`, which starts a decision).
pub const LINK_TEXT_PREFIX: &str = "perch link: ";
/// A stream slower than this fraction of the declared rate is reported.
const SLOW_FRACTION: f64 = 0.9;
/// Frames' latencies kept for the summary (the newest are dropped past this).
const MAX_LATENCY_SAMPLES: usize = 2_000_000;

fn wall_us() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_micros()).unwrap_or(u64::MAX))
}

/// The loop's state besides the core.
struct Host<'a> {
    socket: &'a mut MavSocket,
    options: HostOptions,
    stats: LinkStats,
    seq: u8,
    clock_us: u64,
    frame_index: u32,
    autopilots_asked: Vec<(u8, u8)>,
    rate_window: Option<(u64, u32)>,
    last_attitude_us: Option<u64>,
    decision_ns: Vec<u64>,
    frame_ns: Vec<u64>,
    /// The wall clock (µs) when the bytes of the frames being handled arrived.
    arrival_wall_us: u64,
}

impl Host<'_> {
    fn send_msg<D: MessageData>(&mut self, msg: &D) -> std::io::Result<()> {
        let bytes = frames::frame(
            self.options.own_system,
            DECISION_COMPONENT_ID,
            &mut self.seq,
            msg,
        );
        self.socket.send(&bytes)
    }

    fn send_record(&mut self, rec: &DecisionRecord) -> std::io::Result<()> {
        let autopilot = (self.options.source_system, 1);
        for f in decision_frames::frames_for(rec, self.options.own_system, autopilot, &mut self.seq)
        {
            self.socket.send(&f)?;
        }
        Ok(())
    }

    /// Asks an autopilot once for the rates the sensor model needs.
    fn ask_rates(&mut self, system: u8, component: u8) -> std::io::Result<()> {
        if self.autopilots_asked.contains(&(system, component)) {
            return Ok(());
        }
        self.autopilots_asked.push((system, component));
        let r = self.options.rates;
        let interval = |hz: u32| 1_000_000 / hz.max(1);
        for (id, hz) in [
            (ATTITUDE_DATA::ID, r.attitude_hz),
            (ATTITUDE_QUATERNION_DATA::ID, r.attitude_hz),
            (EXTENDED_SYS_STATE_DATA::ID, r.attitude_hz),
            (DISTANCE_SENSOR_DATA::ID, r.range_hz),
            (LOCAL_POSITION_NED_DATA::ID, r.range_hz),
        ] {
            let cmd = frames::set_message_interval(system, component, id, interval(hz));
            self.send_msg(&cmd)?;
            self.stats.interval_requests += 1;
        }
        eprintln!(
            "supervisor: asked autopilot {system}/{component} for attitude at {} Hz, range and velocity at {} Hz",
            r.attitude_hz, r.range_hz
        );
        Ok(())
    }

    /// Counts an attitude sample at `now_us`; once per window, reports a slow stream. A gap
    /// of [`RATE_GAP_US`] or a step back in time restarts the window: silence is the stale
    /// watchdog's to report, not a slow stream.
    fn count_attitude(&mut self, now_us: u64) -> std::io::Result<()> {
        let last = self.last_attitude_us.replace(now_us);
        if last.is_none_or(|t| now_us < t || now_us - t >= RATE_GAP_US) {
            self.rate_window = None;
        }
        let (start, n) = self.rate_window.get_or_insert((now_us, 0));
        *n += 1;
        let elapsed = now_us - *start;
        if elapsed < RATE_WINDOW_US {
            return Ok(());
        }
        let hz = f64::from(*n) * 1e6 / elapsed as f64;
        self.rate_window = Some((now_us, 0));
        let need = f64::from(self.options.rates.attitude_hz);
        if hz < SLOW_FRACTION * need {
            self.stats.slow_stream_warnings += 1;
            let text = format!("{LINK_TEXT_PREFIX}attitude {hz:.0} Hz < {need:.0} Hz declared");
            eprintln!("supervisor: {text}");
            self.send_msg(&frames::status_text(
                MavSeverity::MAV_SEVERITY_WARNING,
                &text,
            ))?;
        }
        Ok(())
    }

    /// A frame's time: the arrival of its bytes (wall), or the source's clock.
    fn now_us(&self) -> u64 {
        match self.options.clock {
            Clock::Wall => self.arrival_wall_us,
            Clock::Source => self.clock_us,
        }
    }

    /// One CRC-valid frame. Returns false when it was not the firmware's.
    fn on_frame<E: DecisionEngine>(
        &mut self,
        core: &mut SupervisorCore<E>,
        f: &OwnedFrame,
        arrival: Instant,
    ) -> std::io::Result<()> {
        if f.system_id == self.options.own_system && f.component_id == DECISION_COMPONENT_ID {
            return Ok(()); // our own frames, echoed
        }
        if f.system_id != self.options.source_system {
            self.stats.foreign_system_frames += 1;
            return Ok(());
        }
        match f.message_id {
            SYSTEM_TIME_ID if f.component_id == SIM_CLOCK_COMPONENT_ID => {
                if let Some(MavMessage::SYSTEM_TIME(t)) = f.parse() {
                    self.stats.clock_frames += 1;
                    self.clock_us = t.time_unix_usec;
                }
                return Ok(());
            }
            TIMESYNC_ID => {
                if let Some(MavMessage::TIMESYNC(t)) = f.parse()
                    && t.tc1 == 0
                {
                    let now_ns = i64::try_from(self.now_us())
                        .unwrap_or(i64::MAX)
                        .saturating_mul(1000);
                    self.send_msg(&TIMESYNC_DATA {
                        tc1: now_ns.max(1),
                        ts1: t.ts1,
                    })?;
                    self.stats.timesync_answered += 1;
                }
                return Ok(());
            }
            HEARTBEAT_ID => {
                if let Some(MavMessage::HEARTBEAT(hb)) = f.parse()
                    && frames::is_autopilot(&hb)
                {
                    self.ask_rates(f.system_id, f.component_id)?;
                }
            }
            _ => {}
        }
        let now_us = self.now_us();
        if perch_firmware::input::is_attitude_message(f.message_id) {
            self.count_attitude(now_us)?;
        }
        let Ok(frame) = TelemetryFrame::new(now_us, 0, self.frame_index, &f.bytes) else {
            return Ok(());
        };
        self.frame_index = self.frame_index.wrapping_add(1);
        let mut records = Vec::with_capacity(1);
        core.on_frame(&frame, |r| records.push(r));
        self.stats.supervisor.records += records.len() as u64;
        let mut decided = false;
        for rec in records.iter().filter(|r| is_decision(r)) {
            self.send_record(rec)?;
            self.stats.decisions_sent += 1;
            decided = true;
        }
        let took = u64::try_from(arrival.elapsed().as_nanos()).unwrap_or(u64::MAX);
        if decided && self.decision_ns.len() < MAX_LATENCY_SAMPLES {
            self.decision_ns.push(took);
        }
        if self.frame_ns.len() < MAX_LATENCY_SAMPLES {
            self.frame_ns.push(took);
        }
        Ok(())
    }

    fn on_silence<E: DecisionEngine>(
        &mut self,
        core: &mut SupervisorCore<E>,
        idle: Duration,
    ) -> std::io::Result<()> {
        self.stats.supervisor.stale_events += 1;
        let silent_us = u64::try_from(idle.as_micros()).unwrap_or(u64::MAX);
        // The source clock does not advance with the wall clock: only a live link ticks the
        // engine at the extrapolated time.
        let tick = self.options.clock == Clock::Wall;
        for rec in core.on_silence(reason::WATCHDOG_STALE, silent_us, tick) {
            self.send_record(&rec)?;
            self.stats.supervisor.records += 1;
        }
        eprintln!(
            "supervisor: NO-GO stale: no telemetry for {} ms",
            idle.as_millis()
        );
        Ok(())
    }
}

/// Runs the supervisor on `socket` until SIGINT/SIGTERM.
pub fn run<E: DecisionEngine>(
    socket: &mut MavSocket,
    core: &mut SupervisorCore<E>,
    options: HostOptions,
) -> std::io::Result<LinkStats> {
    let mut host = Host {
        socket,
        options,
        stats: LinkStats::default(),
        seq: 0,
        clock_us: 0,
        frame_index: 0,
        autopilots_asked: Vec::new(),
        rate_window: None,
        last_attitude_us: None,
        decision_ns: Vec::new(),
        frame_ns: Vec::new(),
        arrival_wall_us: 0,
    };
    let mut splitter = Splitter::default();
    let mut buf = vec![0u8; MAX_DATAGRAM_BYTES];
    let mut frames_in: Vec<OwnedFrame> = Vec::new();
    let started = Instant::now();
    let mut last_traffic: Option<Instant> = None;
    let mut last_source_frame: Option<Instant> = None;
    let mut stale_reported = false;
    let mut silence_reported_at = started;
    let mut last_heartbeat: Option<Instant> = None;
    let stale = Duration::from_millis(options.stale_ms);
    let no_traffic = Duration::from_secs_f64(options.no_traffic_s.max(0.001));
    while !transport::shutdown_requested() {
        let now = Instant::now();
        if host.socket.has_peer() && last_heartbeat.is_none_or(|t| now - t >= HEARTBEAT_PERIOD) {
            last_heartbeat = Some(now);
            host.send_msg(&frames::supervisor_heartbeat())?;
        }
        let n = host.socket.recv(&mut buf, POLL_SLICE)?;
        let mut arrival = Instant::now();
        let arrival_wall_us = wall_us();
        host.arrival_wall_us = arrival_wall_us;
        frames_in.clear();
        let quiet_since = last_traffic.unwrap_or(started);
        if n == 0
            && !host.socket.is_datagram()
            && splitter.has_pending()
            && arrival - quiet_since >= STREAM_STALL
        {
            // The frames a stalled candidate held arrived with the stream's last bytes.
            host.stats.stream_stalls += 1;
            splitter.flush_stalled(&mut frames_in);
            if !frames_in.is_empty() {
                let late = arrival - quiet_since;
                let late_us = u64::try_from(late.as_micros()).unwrap_or(u64::MAX);
                host.arrival_wall_us = arrival_wall_us.saturating_sub(late_us);
                arrival = quiet_since;
            }
        }
        if n == 0 && frames_in.is_empty() {
            if arrival - quiet_since >= no_traffic && arrival - silence_reported_at >= no_traffic {
                silence_reported_at = arrival;
                host.stats.no_traffic_reports += 1;
                eprintln!(
                    "supervisor: no MAVLink traffic on {} for {:.1} s",
                    host.socket.url(),
                    (arrival - quiet_since).as_secs_f64()
                );
            }
            if let Some(t) = last_source_frame
                && arrival - t >= stale
                && !stale_reported
            {
                stale_reported = true;
                host.on_silence(core, arrival - t)?;
            }
            continue;
        }
        if n > 0 {
            last_traffic = Some(arrival);
            host.stats.datagrams += 1;
            host.stats.bytes += n as u64;
            let bytes = buf.get(..n).unwrap_or(&[]);
            if host.socket.is_datagram() {
                splitter.push_datagram(bytes, &mut frames_in);
            } else {
                splitter.push(bytes, &mut frames_in);
            }
        }
        for f in &frames_in {
            if f.system_id == options.source_system {
                last_source_frame = Some(arrival);
                stale_reported = false;
            }
            host.on_frame(core, f, arrival)?;
        }
    }
    let c = splitter.counters();
    host.stats.link_garbage_bytes = u64::from(c.garbage_bytes) + splitter.cut_bytes();
    host.stats.supervisor.frames = core.frames();
    host.stats.supervisor.sessions = core.sessions();
    host.stats.supervisor.engine = core.engine().counters();
    host.stats.decision_latency = latency_summary(&mut host.decision_ns);
    host.stats.frame_latency = latency_summary(&mut host.frame_ns);
    Ok(host.stats)
}
