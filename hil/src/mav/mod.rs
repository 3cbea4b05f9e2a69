//! Live MAVLink links: the supervisor and the simulated aircraft on the connection strings
//! this ecosystem uses (`udpin:`, `udpout:`, `tcpin:`, `tcpout:`, `serial:`), so a
//! ground station (QGroundControl, MAVProxy) can watch and any autopilot (ArduPilot, PX4,
//! real or simulated) can feed the supervisor. iceoryx2 stays the campaigns' default
//! transport; this is the same firmware core behind another door.
//!
//! - [`url`]: the connection-string grammar (rust-mavlink's), parsed.
//! - [`socket`]: an open link (`std::net`, or a serial device).
//! - [`serial`]: a serial device (a tty) opened raw at its baud, through rustix's termios.
//! - [`frames`]: the link layer's own frames (HEARTBEAT 191, TIMESYNC, rate requests, clock).
//! - [`host`]: the supervisor loop on a link.
//! - [`aircraft_link`]: the aircraft's lockstep link.
//! - [`mirror`]: a run's telemetry and decisions to a ground station (`--gcs`).
//!
//! Nothing here decides: every GO / NO-GO is the firmware's, carried as its own messages.

pub mod aircraft_link;
pub mod error;
pub mod frames;
pub mod host;
pub mod mirror;
pub mod serial;
pub mod socket;
pub mod url;

use perch_shared::funnel::file::{self, FileError};

use crate::report;
use crate::supervisor::{FirmwareEngine, SupervisorCore, SupervisorRun, report_signer};
use error::MavError as RunError;

pub use host::{Clock, HostOptions, LinkStats, NeededRates};
pub use socket::{MavSocket, OpenError};
pub use url::{LinkUrl, UrlError};

/// Parses and opens a link; a bad string, a port in use, a refused connection, or a serial
/// device that is missing, no tty, in use or refuses the baud is bad input (exit status 2),
/// before any other work.
pub fn open_link(url: &str) -> Result<MavSocket, RunError> {
    let parsed = LinkUrl::parse(url).map_err(|e| RunError::Input(format!("--mavlink: {e}")))?;
    MavSocket::open(&parsed).map_err(|e| RunError::Input(format!("--mavlink: {e}")))
}

/// `perch-sitl supervisor --mavlink URL`: opens the link first (bad input exits before the
/// funnel is even read), loads the funnel, hosts the firmware on the link until
/// SIGINT/SIGTERM, then reports its statistics.
pub fn serve(s: &SupervisorRun, url: &str, options: HostOptions) -> Result<(), RunError> {
    let mut socket = open_link(url)?;
    let loaded = file::load(&s.funnel)?;
    let artifact = loaded.sealed_binary().map_err(FileError::Encode)?;
    let engine = FirmwareEngine::new(s.firmware, &artifact).map_err(RunError::Input)?;
    report_signer(&s.funnel, &s.firmware, &artifact);
    let mut core = SupervisorCore::new(engine);
    eprintln!(
        "supervisor: serving MAVLink on {} (local {}, source system {}, clock {:?}, funnel {})",
        socket.url(),
        socket.local_name(),
        options.source_system,
        options.clock,
        s.funnel.display()
    );
    let stats = host::run(&mut socket, &mut core, options)
        .map_err(|e| RunError::Link(crate::link::LinkError::Mavlink(format!("{url}: {e}"))))?;
    report::report_supervisor_stats(&stats, s.stats.as_deref())?;
    Ok(())
}
