//! `perch-sitl mirror --gcs URL`: shows a run to a ground station. Subscribes to a run's
//! iceoryx2 telemetry and decisions (as `record` does) and sends them on a MAVLink link: every
//! telemetry frame as the aircraft sent it (component 1, with its HEARTBEAT of a fixed-wing
//! vehicle, so QGroundControl creates the vehicle), every decision as the firmware's messages
//! from component 191, and a HEARTBEAT of the supervisor (an onboard controller) every second.
//!
//! It only listens on iceoryx2 and only forwards: it never changes a frame or a decision, and
//! it paces nothing (the run it mirrors does: `campaign --gcs` flies paced, `replay` replays
//! paced). What a ground station sends back is read and dropped.

use std::time::{Duration, Instant};

use super::error::MavError as RunError;
use super::frames;
use super::socket::MAX_DATAGRAM_BYTES;
use crate::decision_frames::{DECISION_COMPONENT_ID, DECISION_SYSTEM_ID, frames_for};
use crate::report::is_decision;
use crate::transport::{self, Transport};

/// How often the link is read (to learn a `udpin` peer and drop what it sends).
const READ_PERIOD: Duration = Duration::from_millis(10);

/// Mirrors the run under `service_prefix` to `url` until SIGINT/SIGTERM.
pub fn mirror(service_prefix: Option<&str>, url: &str) -> Result<(), RunError> {
    let prefix = transport::checked_prefix(service_prefix)?;
    // The link first: a bad string or a port in use exits 2 before any work.
    let mut socket = super::open_link(url)?;
    let node = format!("perch_mirror_{}", std::process::id());
    let t = Transport::open(&node, prefix.as_deref())?;
    let telemetry = t.telemetry_subscriber()?;
    let decisions = t.decision_subscriber()?;
    let io =
        |e: std::io::Error| RunError::Link(crate::link::LinkError::Mavlink(format!("{url}: {e}")));
    let mut seq = 0u8;
    let (mut frames_sent, mut decisions_sent) = (0u64, 0u64);
    let mut last_heartbeat: Option<Instant> = None;
    let mut last_read = Instant::now();
    let mut buf = vec![0u8; MAX_DATAGRAM_BYTES];
    loop {
        let now = Instant::now();
        if last_heartbeat.is_none_or(|t| now - t >= Duration::from_secs(1)) {
            last_heartbeat = Some(now);
            let hb = frames::frame(
                DECISION_SYSTEM_ID,
                DECISION_COMPONENT_ID,
                &mut seq,
                &frames::supervisor_heartbeat(),
            );
            socket.send(&hb).map_err(io)?;
        }
        if now - last_read >= READ_PERIOD {
            last_read = now;
            while socket
                .recv(&mut buf, Duration::from_micros(1))
                .map_err(io)?
                > 0
            {}
        }
        let mut got = false;
        while let Some(f) = transport::receive_frame(&telemetry)? {
            got = true;
            socket.send(f.frame_bytes()).map_err(io)?;
            frames_sent += 1;
        }
        while let Some(d) = transport::receive_decision(&decisions)? {
            if is_decision(&d) {
                got = true;
                for frame in frames_for(&d, DECISION_SYSTEM_ID, (DECISION_SYSTEM_ID, 1), &mut seq) {
                    socket.send(&frame).map_err(io)?;
                }
                decisions_sent += 1;
            }
        }
        if !got && !t.cycle(Duration::from_micros(200)) {
            break;
        }
    }
    eprintln!(
        "mirror: sent {frames_sent} telemetry frames and {decisions_sent} decisions to {} ({} dropped before a peer was known)",
        socket.url(),
        socket.dropped_sends
    );
    Ok(())
}
