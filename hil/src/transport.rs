//! The iceoryx2 side of SITL: nodes, the two versioned services and their ports, stale-node
//! cleanup, the shared monotonic clock and signal-driven shutdown.
//!
//! Every process opens the services through [`Transport`], so the quality-of-service settings
//! always match (iceoryx2 refuses to open a service with incompatible settings). A transport
//! can be isolated with a prefix: it goes in front of the service names *and* into the iceoryx2
//! file prefix, so parallel test runs never see each other's services or nodes.
//!
//! A child process of a campaign or a replay also treats the death of its parent as a
//! termination request ([`watch_parent`]).
//!
//! This module never blocks without a bound and never decides anything about telemetry.

use core::time::Duration;
use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};

use iceoryx2::node::NodeState;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use iceoryx2_bb_posix::clock::{ClockType, Time};
use iceoryx2_bb_posix::signal::{NonFatalFetchableSignal, SignalHandler};

use crate::error::Exit;
use crate::wire::{DecisionRecord, TelemetryFrame};

/// Telemetry service name (MAVLink frames, aircraft → supervisor, recorder).
pub const TELEMETRY_SERVICE: &str = "perch/v1/telemetry";
/// Decision service name (supervisor → aircraft, replay).
pub const DECISION_SERVICE: &str = "perch/v1/decision";
/// Environment variable that sets the isolation prefix when `--service-prefix` is not given.
pub const PREFIX_ENV: &str = "PERCH_SITL_PREFIX";

/// Samples a subscriber can buffer before the oldest is overwritten. Large enough that a
/// recorder or a supervisor that falls behind for a few hundred milliseconds at full frame rate
/// loses nothing; losses are detected through the frame index and reported.
pub const SUBSCRIBER_BUFFER: usize = 4096;
/// Publishers per service: one live plus room for a restarted one while the dead one's
/// resources are being reclaimed.
pub const MAX_PUBLISHERS: usize = 4;
/// Subscribers per service (supervisor, recorder, tests).
pub const MAX_SUBSCRIBERS: usize = 8;
/// Nodes per service.
pub const MAX_NODES: usize = 16;

/// Transport errors. iceoryx2's own errors are kept as their debug text: they are not `Clone`
/// and we only report them.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    /// An iceoryx2 call failed.
    #[error("iceoryx2: {what} failed: {detail}")]
    Iceoryx {
        /// What was being done.
        what: &'static str,
        /// iceoryx2's error.
        detail: String,
    },
    /// The prefix cannot be used in service or file names.
    #[error(
        "invalid service prefix {0:?}: use 1 to 40 ASCII letters, digits, '-' or '_' (it also names shared-memory files)"
    )]
    BadPrefix(String),
    /// The monotonic clock is unavailable.
    #[error("monotonic clock unavailable: {0}")]
    Clock(String),
}

fn iox<E: core::fmt::Debug>(what: &'static str) -> impl FnOnce(E) -> TransportError {
    move |e| TransportError::Iceoryx {
        what,
        detail: format!("{e:?}"),
    }
}

/// The telemetry service type.
pub type TelemetryService = PubSubFactory<ipc::Service, TelemetryFrame, ()>;
/// The decision service type.
pub type DecisionService = PubSubFactory<ipc::Service, DecisionRecord, ()>;
/// A telemetry publisher.
pub type TelemetryPublisher = Publisher<ipc::Service, TelemetryFrame, ()>;
/// A telemetry subscriber.
pub type TelemetrySubscriber = Subscriber<ipc::Service, TelemetryFrame, ()>;
/// A decision publisher.
pub type DecisionPublisher = Publisher<ipc::Service, DecisionRecord, ()>;
/// A decision subscriber.
pub type DecisionSubscriber = Subscriber<ipc::Service, DecisionRecord, ()>;

/// One process's connection to the SITL services.
#[derive(Debug)]
pub struct Transport {
    node: Node<ipc::Service>,
    telemetry: TelemetryService,
    decision: DecisionService,
    prefix: Option<String>,
}

/// Checks an isolation prefix (also used in file names, so kept to a safe alphabet).
pub fn validate_prefix(prefix: &str) -> Result<(), TransportError> {
    let ok = !prefix.is_empty()
        && prefix.len() <= 40
        && prefix
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_');
    if ok {
        Ok(())
    } else {
        Err(TransportError::BadPrefix(prefix.to_owned()))
    }
}

/// The prefix to use: the explicit one, else [`PREFIX_ENV`], else none.
pub fn resolve_prefix(explicit: Option<&str>) -> Option<String> {
    explicit
        .map(str::to_owned)
        .or_else(|| std::env::var(PREFIX_ENV).ok().filter(|s| !s.is_empty()))
}

/// The prefix a process uses, [`resolve_prefix`]d and validated.
pub fn checked_prefix(explicit: Option<&str>) -> Result<Option<String>, TransportError> {
    let p = resolve_prefix(explicit);
    if let Some(p) = &p {
        validate_prefix(p)?;
    }
    Ok(p)
}

/// The full service name under an optional prefix.
pub fn service_name(prefix: Option<&str>, base: &str) -> String {
    match prefix {
        Some(p) => format!("{p}/{base}"),
        None => base.to_owned(),
    }
}

/// The iceoryx2 configuration of a domain: the global one with the file prefix `iox2_<P>_`.
pub fn config_for(prefix: Option<&str>) -> Result<Config, TransportError> {
    set_log_level_from_env_or(LogLevel::Error);
    let mut config = Config::global_config().clone();
    if let Some(p) = prefix {
        validate_prefix(p)?;
        config.global.prefix =
            FileName::new(format!("iox2_{p}_").as_bytes()).map_err(iox("file prefix"))?;
    }
    Ok(config)
}

/// The nodes of a domain after [`clean_dead_nodes_of`]: how many are alive, how many dead
/// ones had their resources removed, and how many dead ones could not be removed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DomainNodes {
    /// Nodes whose process is alive.
    pub alive: usize,
    /// Dead nodes whose resources were removed.
    pub cleaned: usize,
    /// Dead nodes that could not be removed (permissions, or another process is removing them).
    pub failed: usize,
}

/// Removes the stale resources of every dead node of `prefix`'s domain (iceoryx2's own
/// dead-node cleanup, `DeadNodeView::try_remove_stale_resources`); never touches a live node.
pub fn clean_dead_nodes_of(prefix: Option<&str>) -> Result<DomainNodes, TransportError> {
    let config = config_for(prefix)?;
    let mut nodes = DomainNodes::default();
    let listed = Node::<ipc::Service>::list(&config, |state| {
        match state {
            NodeState::Alive(_) => nodes.alive += 1,
            NodeState::Dead(dead) => match dead.try_remove_stale_resources() {
                Ok(()) => nodes.cleaned += 1,
                Err(_) => nodes.failed += 1,
            },
            // Inaccessible or undefined: not ours to judge, count it as alive.
            _ => nodes.alive += 1,
        }
        CallbackProgression::Continue
    });
    listed.map_err(iox("listing the nodes"))?;
    Ok(nodes)
}

impl Transport {
    /// Opens (or creates) both services under `prefix`, as a node named `node_name`.
    ///
    /// Dead nodes of earlier crashed runs are cleaned up first, so their stale shared memory
    /// never blocks this run.
    pub fn open(node_name: &str, prefix: Option<&str>) -> Result<Self, TransportError> {
        install_signal_handler();
        set_log_level_from_env_or(LogLevel::Error);
        let mut config = config_for(prefix)?;
        // iceoryx2 cleans dead nodes on node creation and service open by default; we say so
        // explicitly because the supervisor's restart handling relies on it.
        config.global.node.cleanup_dead_nodes_on_creation = true;
        config.global.service.cleanup_dead_nodes_on_open = true;
        let node = NodeBuilder::new()
            .name(&NodeName::new(node_name).map_err(iox("node name"))?)
            .config(&config)
            // Signals are handled by us (see `shutdown_requested`), the same handler iceoryx2
            // installs, so `node.wait` and our spin loops agree.
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<ipc::Service>()
            .map_err(iox("node creation"))?;
        cleanup_dead_nodes(&node);
        let telemetry_name = service_name(prefix, TELEMETRY_SERVICE);
        let telemetry = node
            .service_builder(
                &ServiceName::new(&telemetry_name).map_err(iox("telemetry service name"))?,
            )
            .publish_subscribe::<TelemetryFrame>()
            .max_publishers(MAX_PUBLISHERS)
            .max_subscribers(MAX_SUBSCRIBERS)
            .max_nodes(MAX_NODES)
            .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
            .history_size(0)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(iox("telemetry service"))?;
        let decision_name = service_name(prefix, DECISION_SERVICE);
        let decision = node
            .service_builder(
                &ServiceName::new(&decision_name).map_err(iox("decision service name"))?,
            )
            .publish_subscribe::<DecisionRecord>()
            .max_publishers(MAX_PUBLISHERS)
            .max_subscribers(MAX_SUBSCRIBERS)
            .max_nodes(MAX_NODES)
            .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
            .history_size(0)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(iox("decision service"))?;
        Ok(Self {
            node,
            telemetry,
            decision,
            prefix: prefix.map(str::to_owned),
        })
    }

    /// The node.
    pub fn node(&self) -> &Node<ipc::Service> {
        &self.node
    }

    /// The isolation prefix, if any.
    pub fn prefix(&self) -> Option<&str> {
        self.prefix.as_deref()
    }

    /// A telemetry publisher.
    pub fn telemetry_publisher(&self) -> Result<TelemetryPublisher, TransportError> {
        self.telemetry
            .publisher_builder()
            .max_loaned_samples(4)
            .create()
            .map_err(iox("telemetry publisher"))
    }

    /// A telemetry subscriber with the full buffer.
    pub fn telemetry_subscriber(&self) -> Result<TelemetrySubscriber, TransportError> {
        self.telemetry
            .subscriber_builder()
            .buffer_size(SUBSCRIBER_BUFFER)
            .create()
            .map_err(iox("telemetry subscriber"))
    }

    /// A decision publisher.
    pub fn decision_publisher(&self) -> Result<DecisionPublisher, TransportError> {
        self.decision
            .publisher_builder()
            .max_loaned_samples(4)
            .create()
            .map_err(iox("decision publisher"))
    }

    /// A decision subscriber with the full buffer.
    pub fn decision_subscriber(&self) -> Result<DecisionSubscriber, TransportError> {
        self.decision
            .subscriber_builder()
            .buffer_size(SUBSCRIBER_BUFFER)
            .create()
            .map_err(iox("decision subscriber"))
    }

    /// Publishers currently registered on the telemetry service (dead ones count until cleaned).
    pub fn telemetry_publishers(&self) -> usize {
        self.telemetry.dynamic_config().number_of_publishers()
    }

    /// Subscribers currently registered on the telemetry service.
    pub fn telemetry_subscribers(&self) -> usize {
        self.telemetry.dynamic_config().number_of_subscribers()
    }

    /// Publishers currently registered on the decision service.
    pub fn decision_publishers(&self) -> usize {
        self.decision.dynamic_config().number_of_publishers()
    }

    /// Subscribers currently registered on the decision service.
    pub fn decision_subscribers(&self) -> usize {
        self.decision.dynamic_config().number_of_subscribers()
    }

    /// Removes the resources of dead nodes under this transport's config; returns how many.
    pub fn cleanup_dead_nodes(&self) -> u64 {
        cleanup_dead_nodes(&self.node)
    }

    /// Number of dead nodes visible under this transport's config.
    pub fn dead_nodes(&self) -> usize {
        let mut dead = 0;
        let _ = Node::<ipc::Service>::list(self.node.config(), |state| {
            if matches!(state, NodeState::Dead(_)) {
                dead += 1;
            }
            CallbackProgression::Continue
        });
        dead
    }

    /// Sleeps one cycle through `node.wait`; false once a termination was requested.
    pub fn cycle(&self, period: Duration) -> bool {
        if shutdown_requested() {
            return false;
        }
        match self.node.wait(period) {
            Ok(()) => !shutdown_requested(),
            Err(_) => {
                request_shutdown();
                false
            }
        }
    }
}

fn cleanup_dead_nodes(node: &Node<ipc::Service>) -> u64 {
    node.try_cleanup_dead_nodes().cleanups
}

static SHUTDOWN: AtomicBool = AtomicBool::new(false);

/// The number of the terminating signal that arrived first (0: none yet).
static SIGNAL: AtomicI32 = AtomicI32::new(0);

/// SIGINT's and SIGTERM's numbers (POSIX).
const SIGINT: i32 = 2;
const SIGTERM: i32 = 15;

/// Reads the handler's last signal: true, with the signal latched, for SIGINT or SIGTERM.
fn termination_signal() -> bool {
    let number = match SignalHandler::last_signal() {
        Some(NonFatalFetchableSignal::Interrupt) => SIGINT,
        Some(NonFatalFetchableSignal::Terminate) => SIGTERM,
        _ => return false,
    };
    let _ = SIGNAL.compare_exchange(0, number, Ordering::Relaxed, Ordering::Relaxed);
    true
}

/// The exit status of a run ended by a signal: 128 + its number (130 for SIGINT, 143 for
/// SIGTERM), 130 when the shutdown came from a dead parent.
pub fn interrupted_exit_status() -> u8 {
    let number = match SIGNAL.load(Ordering::Relaxed) {
        0 => SIGINT,
        n => n,
    };
    u8::try_from(128 + number).unwrap_or(130)
}

/// Installs the SIGINT/SIGTERM handler (idempotent).
pub fn install_signal_handler() {
    // The first call of any `SignalHandler` function registers the capture handler.
    if termination_signal() {
        request_shutdown();
    }
}

/// The parent process this one watches (0: none).
static PARENT_PID: AtomicI32 = AtomicI32::new(0);

/// Environment variable through which a campaign or replay tells its children its PID.
pub const PARENT_PID_ENV: &str = "PERCH_SITL_PARENT_PID";

/// From now on, [`shutdown_requested`] is also true once `parent` is no longer this process's
/// parent (it died: the process was re-parented), in addition to the `PR_SET_PDEATHSIG` the
/// parent asked for when it started this process.
pub fn watch_parent(parent: i32) {
    PARENT_PID.store(parent, Ordering::Relaxed);
}

/// True once SIGINT or SIGTERM arrived, or the watched parent died (latched: the underlying
/// handler reports a signal once).
pub fn shutdown_requested() -> bool {
    if SHUTDOWN.load(Ordering::Relaxed) {
        return true;
    }
    if termination_signal() {
        request_shutdown();
        return true;
    }
    let parent = PARENT_PID.load(Ordering::Relaxed);
    if parent != 0 && rustix::process::Pid::as_raw(rustix::process::getppid()) != parent {
        request_shutdown();
        return true;
    }
    false
}

/// Latches a shutdown request (also used when a loop's own end condition is met).
pub fn request_shutdown() {
    SHUTDOWN.store(true, Ordering::Relaxed);
}

/// The monotonic clock in ns, the same clock in every process on this host.
pub fn monotonic_ns() -> Result<u64, TransportError> {
    let t = Time::now_with_clock(ClockType::Monotonic)
        .map_err(|e| TransportError::Clock(format!("{e:?}")))?;
    Ok(t.seconds()
        .saturating_mul(1_000_000_000)
        .saturating_add(u64::from(t.nanoseconds())))
}

/// The monotonic clock, or 0 if it is unavailable (latency bookkeeping only).
pub fn monotonic_ns_or_zero() -> u64 {
    monotonic_ns().unwrap_or(0)
}

/// Publishes one telemetry frame, stamping its publish time just before sending.
pub fn publish_frame(
    publisher: &TelemetryPublisher,
    mut frame: TelemetryFrame,
) -> Result<(), TransportError> {
    let sample = publisher.loan_uninit().map_err(iox("telemetry loan"))?;
    frame.published_mono_ns = monotonic_ns_or_zero();
    sample
        .write_payload(frame)
        .send()
        .map_err(iox("telemetry send"))?;
    Ok(())
}

/// Publishes one decision record.
pub fn publish_decision(
    publisher: &DecisionPublisher,
    record: DecisionRecord,
) -> Result<(), TransportError> {
    let sample = publisher.loan_uninit().map_err(iox("decision loan"))?;
    sample
        .write_payload(record)
        .send()
        .map_err(iox("decision send"))?;
    Ok(())
}

/// Receives one telemetry frame, if any.
pub fn receive_frame(
    subscriber: &TelemetrySubscriber,
) -> Result<Option<TelemetryFrame>, TransportError> {
    Ok(subscriber
        .receive()
        .map_err(iox("telemetry receive"))?
        .map(|s| *s))
}

/// Receives one decision record, if any.
pub fn receive_decision(
    subscriber: &DecisionSubscriber,
) -> Result<Option<DecisionRecord>, TransportError> {
    Ok(subscriber
        .receive()
        .map_err(iox("decision receive"))?
        .map(|s| *s))
}

/// Removes the one file iceoryx2 keeps per domain after its last node has gone (a 16-byte
/// node counter, `iox2_<prefix>_…node…global_mgmt` in shared memory). Call it only for a
/// generated prefix, after every process that used it has ended; anything else in the domain
/// (nodes, services) must already be gone. Returns whether a file was removed.
#[allow(unsafe_code)] // iceoryx2 marks the removal unsafe: no process may still use the domain.
pub fn remove_domain_leftovers(prefix: &str) -> Result<bool, TransportError> {
    let config = config_for(Some(prefix))?;
    let mut alive = 0;
    let _ = Node::<ipc::Service>::list(&config, |_| {
        alive += 1;
        CallbackProgression::Continue
    });
    if alive > 0 {
        return Ok(false);
    }
    // SAFETY: the caller guarantees that no process uses this (generated, private) domain any
    // more, and we just checked that no node of it is registered.
    unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(&config) }
        .map_err(iox("removing the domain's management segment"))
}

/// Sends SIGTERM to a process (a child we started); false if it does not exist or the signal
/// could not be sent.
pub fn send_terminate(pid: u32) -> bool {
    use iceoryx2_bb_posix::process::{Process, ProcessId};
    let Ok(pid) = i32::try_from(pid) else {
        return false;
    };
    Process::from_pid(ProcessId::new(pid))
        .send_signal(iceoryx2_bb_posix::signal::Signal::Terminate)
        .is_ok()
}

/// A unique isolation prefix for tests and campaigns: process id, time and a counter.
pub fn generated_prefix(tag: &str) -> String {
    use std::sync::atomic::AtomicU32;
    static COUNTER: AtomicU32 = AtomicU32::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let t = monotonic_ns_or_zero() % 1_000_000_000;
    let tag: String = tag
        .chars()
        .filter(|c| c.is_ascii_alphanumeric())
        .take(12)
        .collect();
    format!("{tag}{}x{t}x{n}", std::process::id())
}

impl Exit for TransportError {
    /// A bad `--service-prefix` is the user's input; every other transport failure is not.
    fn is_input(&self) -> bool {
        matches!(self, TransportError::BadPrefix(_))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prefixes_are_validated() {
        assert!(validate_prefix("t123_ab-c").is_ok());
        for bad in ["", "a/b", "a b", "ä", &"x".repeat(41)] {
            assert!(validate_prefix(bad).is_err(), "{bad:?} accepted");
        }
        assert!(validate_prefix(&generated_prefix("sitl test")).is_ok());
    }

    #[test]
    fn service_names_are_versioned_and_prefixed() {
        assert_eq!(service_name(None, TELEMETRY_SERVICE), "perch/v1/telemetry");
        assert_eq!(
            service_name(Some("t1"), DECISION_SERVICE),
            "t1/perch/v1/decision"
        );
    }

    #[test]
    fn frames_and_decisions_cross_the_transport() {
        let prefix = generated_prefix("unit");
        let a = Transport::open("unit_a", Some(&prefix)).unwrap();
        let b = Transport::open("unit_b", Some(&prefix)).unwrap();
        let sub = b.telemetry_subscriber().unwrap();
        let publisher = a.telemetry_publisher().unwrap();
        let frame = TelemetryFrame::new(42, 7, 3, &[0xFD, 9, 9]).unwrap();
        publish_frame(&publisher, frame).unwrap();
        let got = receive_frame(&sub).unwrap().expect("frame delivered");
        assert_eq!(got.frame_bytes(), &[0xFD, 9, 9]);
        assert_eq!(
            (got.receive_time_us, got.flight_id, got.frame_index),
            (42, 7, 3)
        );
        assert!(got.published_mono_ns > 0);
        assert_eq!(a.telemetry_publishers(), 1);
        assert_eq!(a.telemetry_subscribers(), 1);

        let dsub = a.decision_subscriber().unwrap();
        let dpub = b.decision_publisher().unwrap();
        let mut rec = DecisionRecord::empty();
        rec.verdict = 1;
        rec.frame_index = 3;
        publish_decision(&dpub, rec).unwrap();
        assert_eq!(receive_decision(&dsub).unwrap(), Some(rec));
        assert_eq!(receive_decision(&dsub).unwrap(), None);
        drop((sub, publisher, dsub, dpub, a, b));
        assert!(remove_domain_leftovers(&prefix).unwrap());
    }

    #[test]
    fn a_finished_domain_leaves_nothing_behind() {
        let prefix = generated_prefix("gone");
        {
            let t = Transport::open("gone_a", Some(&prefix)).unwrap();
            assert!(
                !remove_domain_leftovers(&prefix).unwrap(),
                "removed while a node is alive"
            );
            drop(t);
        }
        assert!(remove_domain_leftovers(&prefix).unwrap());
        assert!(!remove_domain_leftovers(&prefix).unwrap());
        let leftovers = std::fs::read_dir("/dev/shm")
            .map(|d| {
                d.filter_map(Result::ok)
                    .filter(|e| e.file_name().to_string_lossy().contains(&prefix))
                    .count()
            })
            .unwrap_or(0);
        assert_eq!(leftovers, 0);
    }

    #[test]
    fn isolated_prefixes_do_not_see_each_other() {
        let (pa, pb) = (generated_prefix("isoa"), generated_prefix("isob"));
        let a = Transport::open("iso_a", Some(&pa)).unwrap();
        let b = Transport::open("iso_b", Some(&pb)).unwrap();
        let sub = b.telemetry_subscriber().unwrap();
        let publisher = a.telemetry_publisher().unwrap();
        publish_frame(&publisher, TelemetryFrame::new(1, 1, 0, &[1]).unwrap()).unwrap();
        assert_eq!(
            receive_frame(&sub).unwrap().map(|f| f.receive_time_us),
            None
        );
        drop((sub, publisher, a, b));
        assert!(remove_domain_leftovers(&pa).unwrap() && remove_domain_leftovers(&pb).unwrap());
    }
}
