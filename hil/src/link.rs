//! Links between the aircraft and a supervisor: in-process (tests, the deterministic core of a
//! campaign), lockstep over iceoryx2 (campaigns and fast replay: each frame waits for its
//! answer, so nothing depends on scheduling), and paced over iceoryx2 (real time or a
//! multiple of it, answers collected as they arrive).
//!
//! The [`Link`] trait lives here beside its implementations (and the MAVLink one,
//! `crate::mav::aircraft_link`); the aircraft flies through any of them.
//!
//! A link never invents a decision: a missing answer is an error (lockstep) or simply absent
//! (paced), and an absent decision is a NO-GO for whoever reads it.

use core::time::Duration;
use std::time::Instant;

use crate::error::Exit;
use crate::supervisor::{DecisionEngine, SupervisorCore};
use crate::transport::{self, DecisionSubscriber, TelemetryPublisher, Transport};
use crate::wire::{DecisionRecord, TelemetryFrame};

/// Where telemetry frames go, and decisions come from.
pub trait Link {
    /// Delivers one frame (already faulted) and returns the decisions that came back for it
    /// (lockstep links wait for them; others return what has arrived so far).
    fn send(&mut self, frame: TelemetryFrame) -> Result<Vec<DecisionRecord>, LinkError>;
}

/// A link failure.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// The transport failed.
    #[error(transparent)]
    Transport(#[from] transport::TransportError),
    /// The supervisor did not answer in time.
    #[error("no decision for flight {flight_id} frame {frame_index} within {timeout_ms} ms")]
    Timeout {
        /// Flight.
        flight_id: u32,
        /// Frame.
        frame_index: u32,
        /// The bound.
        timeout_ms: u64,
    },
    /// A MAVLink link failed (I/O on its socket).
    #[error("MAVLink link: {0}")]
    Mavlink(String),
    /// A shutdown was requested.
    #[error("interrupted by a termination signal")]
    Interrupted,
    /// Nobody to talk to.
    #[error(
        "no supervisor after {waited_ms} ms: {subscribers} of {wanted} telemetry subscribers, or no decision publisher"
    )]
    NoPeer {
        /// How long we waited.
        waited_ms: u64,
        /// Telemetry subscribers seen.
        subscribers: usize,
        /// Telemetry subscribers wanted.
        wanted: usize,
    },
}

/// The supervisor core called directly (no transport), lockstep by construction: the
/// in-process campaign mode. The frame is stamped with the monotonic clock as it is handed to
/// the core, so the latency the aircraft measures is the in-process frame → decision time
/// (decoding, estimation, judging).
#[derive(Debug)]
pub struct DirectLink<E> {
    /// The hosted core.
    pub core: SupervisorCore<E>,
}

impl<E: DecisionEngine> Link for DirectLink<E> {
    fn send(&mut self, mut frame: TelemetryFrame) -> Result<Vec<DecisionRecord>, LinkError> {
        let mut out = Vec::with_capacity(1);
        frame.published_mono_ns = transport::monotonic_ns_or_zero();
        self.core.on_frame(&frame, |r| out.push(r));
        Ok(out)
    }
}

/// Default time to wait for a frame's answer in lockstep (ms).
pub const DEFAULT_ANSWER_TIMEOUT_MS: u64 = 2_000;

/// Publish a frame, then wait (spinning) for the record that ends its answer.
#[derive(Debug)]
pub struct LockstepLink {
    publisher: TelemetryPublisher,
    subscriber: DecisionSubscriber,
    timeout: Duration,
    /// Records that arrived but belong to no frame we wait for (watchdog records).
    pub stray: Vec<DecisionRecord>,
}

impl LockstepLink {
    /// Ports on `transport`; waits up to `connect_timeout` for `subscribers` telemetry
    /// subscribers (the supervisor, plus a recorder if one is expected) and a decision
    /// publisher, so no frame is published into the void.
    pub fn connect(
        transport: &Transport,
        subscribers: usize,
        connect_timeout: Duration,
        answer_timeout: Duration,
    ) -> Result<Self, LinkError> {
        let publisher = transport.telemetry_publisher()?;
        let subscriber = transport.decision_subscriber()?;
        let start = Instant::now();
        while transport.telemetry_subscribers() < subscribers || transport.decision_publishers() < 1
        {
            if start.elapsed() > connect_timeout {
                return Err(LinkError::NoPeer {
                    waited_ms: u64::try_from(connect_timeout.as_millis()).unwrap_or(u64::MAX),
                    subscribers: transport.telemetry_subscribers(),
                    wanted: subscribers,
                });
            }
            if !transport.cycle(Duration::from_millis(5)) {
                return Err(LinkError::Interrupted);
            }
        }
        Ok(Self {
            publisher,
            subscriber,
            timeout: answer_timeout,
            stray: Vec::new(),
        })
    }
}

impl Link for LockstepLink {
    fn send(&mut self, frame: TelemetryFrame) -> Result<Vec<DecisionRecord>, LinkError> {
        transport::publish_frame(&self.publisher, frame)?;
        let start = Instant::now();
        let mut out = Vec::with_capacity(1);
        let mut spins: u32 = 0;
        loop {
            while let Some(rec) = transport::receive_decision(&self.subscriber)? {
                if rec.source == 0
                    && rec.flight_id == frame.flight_id
                    && rec.frame_index == frame.frame_index
                {
                    let last = rec.frame_last == 1;
                    out.push(rec);
                    if last {
                        return Ok(out);
                    }
                } else {
                    self.stray.push(rec);
                }
            }
            spins = spins.wrapping_add(1);
            if spins.is_multiple_of(1024) {
                if transport::shutdown_requested() {
                    return Err(LinkError::Interrupted);
                }
                if start.elapsed() > self.timeout {
                    return Err(LinkError::Timeout {
                        flight_id: frame.flight_id,
                        frame_index: frame.frame_index,
                        timeout_ms: u64::try_from(self.timeout.as_millis()).unwrap_or(u64::MAX),
                    });
                }
                // Past a millisecond the peer is not keeping up: stop burning the core.
                if start.elapsed() > Duration::from_millis(1) {
                    std::thread::yield_now();
                }
            } else {
                std::hint::spin_loop();
            }
        }
    }
}

/// Slowest pace a paced link accepts (× real time): a second of log per 1000 s.
pub const MIN_SPEED: f64 = 1e-3;
/// Fastest pace a paced link accepts (× real time); beyond it use lockstep (`--fast`).
pub const MAX_SPEED: f64 = 1e6;

/// `speed` if it is a pace a paced link accepts ([`MIN_SPEED`] ..= [`MAX_SPEED`]), else why not.
pub fn check_speed(speed: f64) -> Result<f64, String> {
    if (MIN_SPEED..=MAX_SPEED).contains(&speed) {
        Ok(speed)
    } else {
        Err(format!(
            "--speed {speed}: must be between {MIN_SPEED} and {MAX_SPEED} (× real time; --fast for lockstep)"
        ))
    }
}

/// The longest single sleep of a paced wait, so a termination request ends it promptly.
const PACED_SLEEP_SLICE: Duration = Duration::from_millis(20);

/// Publish frames at the pace of their receive times (scaled by `speed`), returning whatever
/// answers have arrived so far. Every wait is cut into short sleeps that check for a
/// termination request, however far off the next frame is due.
#[derive(Debug)]
pub struct PacedLink<'t> {
    transport: &'t Transport,
    publisher: TelemetryPublisher,
    subscriber: DecisionSubscriber,
    speed: f64,
    origin: Option<(Instant, u64)>,
}

impl<'t> PacedLink<'t> {
    /// Ports on `transport`, paced at `speed` × real time ([`check_speed`]; callers check it
    /// first, an unchecked value is clamped into range).
    pub fn new(transport: &'t Transport, speed: f64) -> Result<Self, LinkError> {
        Ok(Self {
            transport,
            publisher: transport.telemetry_publisher()?,
            subscriber: transport.decision_subscriber()?,
            speed: if speed.is_nan() {
                1.0
            } else {
                speed.clamp(MIN_SPEED, MAX_SPEED)
            },
            origin: None,
        })
    }

    /// Records that arrived since the last call.
    pub fn drain(&mut self) -> Result<Vec<DecisionRecord>, LinkError> {
        let mut out = Vec::new();
        while let Some(rec) = transport::receive_decision(&self.subscriber)? {
            out.push(rec);
        }
        Ok(out)
    }

    /// Keeps collecting answers for `wait` after the last frame.
    pub fn linger(&mut self, wait: Duration) -> Result<Vec<DecisionRecord>, LinkError> {
        let start = Instant::now();
        let mut out = Vec::new();
        while start.elapsed() < wait {
            out.extend(self.drain()?);
            if !self.transport.cycle(Duration::from_micros(500)) {
                break;
            }
        }
        Ok(out)
    }
}

impl Link for PacedLink<'_> {
    fn send(&mut self, frame: TelemetryFrame) -> Result<Vec<DecisionRecord>, LinkError> {
        let (t0, us0) = *self
            .origin
            .get_or_insert((Instant::now(), frame.receive_time_us));
        let offset_us = frame.receive_time_us.saturating_sub(us0) as f64 / self.speed;
        // Past the clock's range the frame is never due: wait until interrupted.
        let due = t0.checked_add(Duration::from_micros(offset_us as u64));
        loop {
            let now = Instant::now();
            if due.is_some_and(|due| now >= due) {
                break;
            }
            if transport::shutdown_requested() {
                return Err(LinkError::Interrupted);
            }
            let left = due.map_or(PACED_SLEEP_SLICE, |due| due - now);
            if left > Duration::from_micros(300) {
                std::thread::sleep((left - Duration::from_micros(200)).min(PACED_SLEEP_SLICE));
            } else {
                std::hint::spin_loop();
            }
        }
        transport::publish_frame(&self.publisher, frame)?;
        self.drain()
    }
}

impl Exit for LinkError {
    fn is_input(&self) -> bool {
        false
    }

    fn is_interrupt(&self) -> bool {
        matches!(self, LinkError::Interrupted)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::aircraft::{FlightPlan, fly};
    use crate::approach::ApproachConfig;
    use crate::funnel_io::{TestFunnelSpec, test_funnel_at_scale};
    use crate::supervisor::FirmwareEngine;
    use crate::telemetry::{Faults, TelemetryConfig};
    use crate::truth::{SharedSimTruth, TouchdownState};
    use crate::wire::{DecisionEvent, Verdict};
    use perch_shared::funnel::file::encode_binary;
    use perch_shared::model::Airframe;

    fn fly_one(
        q: f64,
        qd: f64,
        config: perch_firmware::SupervisorConfig,
    ) -> crate::aircraft::FlightReport {
        let af = Airframe::nominal();
        let truth = SharedSimTruth::new(af).unwrap();
        let funnel = test_funnel_at_scale(
            &af,
            truth.equilibrium().q_a_rad,
            &TestFunnelSpec::default(),
            0.6,
        )
        .unwrap();
        let engine = FirmwareEngine::new(config, &encode_binary(&funnel).unwrap()).unwrap();
        let mut link = DirectLink {
            core: SupervisorCore::new(engine),
        };
        let plan = FlightPlan::new(
            0,
            TouchdownState {
                q_a_deg: q,
                q_a_dot_deg_s: qd,
            },
            ApproachConfig::default(),
            5,
        );
        fly(
            &plan,
            TelemetryConfig::default(),
            Faults::default(),
            6,
            &truth,
            &mut link,
        )
        .unwrap()
    }

    #[test]
    fn firmware_in_the_loop_says_go_at_the_centre_and_no_go_far_outside() {
        // The test funnel is unsigned: development trust (perch-sitl's --allow-unsigned).
        let cfg = perch_firmware::SupervisorConfig {
            artifact_trust: perch_shared::funnel::signature::Trust::none().allowing_unsigned(),
            ..crate::supervisor::sitl_firmware_config()
        };
        // the test funnel's centre
        let spec = TestFunnelSpec::default();
        let eq_deg = SharedSimTruth::new(Airframe::nominal())
            .unwrap()
            .equilibrium()
            .q_a_rad
            .to_degrees();
        let centre = fly_one(eq_deg + spec.centre_offset_deg, spec.centre_rate_deg_s, cfg);
        assert!(centre.outcome.perched, "{:?}", centre.outcome);
        assert_eq!(
            (centre.verdict, centre.decided_by),
            (Verdict::Go, DecisionEvent::ContactVerdict),
            "{}",
            centre.reason
        );
        let judged = centre.judged.unwrap();
        assert!(
            (judged.q_a_deg - centre.actual.q_a_deg).abs() < 0.5,
            "{judged:?} vs {:?}",
            centre.actual
        );
        let far = fly_one(112.0, -60.0, cfg);
        assert!(!far.outcome.perched, "{:?}", far.outcome);
        assert_eq!(far.verdict, Verdict::NoGo);
        assert_eq!(
            far.decided_by,
            DecisionEvent::EarlyGoAround,
            "{}",
            far.reason
        );
        assert_eq!(far.action, crate::aircraft::Action::WentAround);
    }
}
