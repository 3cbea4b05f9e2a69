//! The decision engine a supervisor process hosts: the [`DecisionEngine`] trait (bytes and
//! `now_us` in, decisions out), `perch-firmware`'s supervisor behind it ([`FirmwareEngine`]),
//! and the firmware configuration SITL uses. It never changes a decision the firmware made.

use crate::reason;
use crate::wire::{DecisionEvent, Verdict};

/// One decision as the engine reports it, already in wire terms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EngineDecision {
    /// Early go-around or contact verdict.
    pub event: DecisionEvent,
    /// GO or NO-GO.
    pub verdict: Verdict,
    /// Reason code.
    pub reason: u8,
    /// Judged box `[q, q̇, radius q, radius q̇]` (SI), if any.
    pub state: Option<[f64; 4]>,
    /// V at the centre, sup V over the box, level, smallest barrier lower bound (NaN if not
    /// evaluated).
    pub funnel_values: [f64; 4],
}

/// Counters an engine keeps.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct EngineCounters {
    /// Frames that passed the CRC.
    pub frames_ok: u64,
    /// Frames dropped for a bad CRC.
    pub bad_crc: u64,
    /// Bytes outside any frame.
    pub garbage_bytes: u64,
    /// Decisions emitted.
    pub decisions: u64,
}

/// A touchdown decision engine: bytes and `now_us` in, decisions out. Implemented for the
/// firmware core; anything implementing it is driven identically live and in replay.
pub trait DecisionEngine {
    /// Forgets everything (a new flight); counters keep running.
    fn reset(&mut self);
    /// Processes one received frame (possibly corrupted) at receive time `now_us`, appending
    /// the decisions it caused.
    fn process(&mut self, frame: &[u8], now_us: u64, out: &mut Vec<EngineDecision>);
    /// Only time passed (staleness); appends any decision that caused.
    fn tick(&mut self, now_us: u64, out: &mut Vec<EngineDecision>);
    /// The standing verdict and its reason and values (the latched contact verdict, if any).
    fn standing(&self) -> Option<EngineDecision>;
    /// Counters since creation.
    fn counters(&self) -> EngineCounters;
}

/// `perch-firmware`'s supervisor as a [`DecisionEngine`].
#[derive(Debug, Clone)]
pub struct FirmwareEngine {
    pristine: perch_firmware::Supervisor,
    live: perch_firmware::Supervisor,
    carried: EngineCounters,
}

impl FirmwareEngine {
    /// An engine for a binary funnel artifact and a firmware configuration. A refused artifact
    /// or configuration is an error here (the firmware itself would only ever say NO-GO).
    pub fn new(config: perch_firmware::SupervisorConfig, artifact: &[u8]) -> Result<Self, String> {
        let sup = perch_firmware::Supervisor::new(config, artifact);
        if let Some(e) = sup.funnel_error() {
            return Err(format!("the firmware refused the funnel artifact: {e}"));
        }
        if let Some(e) = sup.config_error() {
            return Err(format!("the firmware refused its configuration: {e}"));
        }
        Ok(Self {
            pristine: sup.clone(),
            live: sup,
            carried: EngineCounters::default(),
        })
    }

    fn convert(d: &perch_firmware::Decision) -> EngineDecision {
        let code = d.reason.code();
        let reason = u8::try_from(code)
            .ok()
            .filter(|c| *c < reason::WATCHDOG_BASE)
            .unwrap_or(reason::UNKNOWN);
        let s = d.state;
        let state_known = [s.q_a_rad, s.q_a_dot_rad_s].iter().all(|v| v.is_finite());
        let n = usize::from(d.n_barriers).min(d.margins_lower.len());
        let margin = d
            .margins_lower
            .get(..n)
            .unwrap_or(&[])
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        let margin = if n == 0 || !d.v_upper.is_finite() {
            f64::NAN
        } else {
            margin
        };
        EngineDecision {
            event: match d.kind {
                perch_firmware::DecisionKind::EarlyGoAround => DecisionEvent::EarlyGoAround,
                perch_firmware::DecisionKind::ContactVerdict => DecisionEvent::ContactVerdict,
            },
            // GO only when the firmware says GO for the one GO reason.
            verdict: if d.verdict == perch_firmware::Verdict::Go && reason == reason::INSIDE_FUNNEL
            {
                Verdict::Go
            } else {
                Verdict::NoGo
            },
            reason,
            state: state_known.then_some([
                s.q_a_rad,
                s.q_a_dot_rad_s,
                s.q_a_radius_rad,
                s.q_a_dot_radius_rad_s,
            ]),
            funnel_values: [d.v, d.v_upper, d.level, margin],
        }
    }

    fn live_counters(&self) -> EngineCounters {
        let c = self.live.counters();
        EngineCounters {
            frames_ok: u64::from(c.decoder.frames_ok),
            bad_crc: u64::from(c.decoder.bad_crc),
            garbage_bytes: u64::from(c.decoder.garbage_bytes),
            decisions: u64::from(c.decisions),
        }
    }
}

impl DecisionEngine for FirmwareEngine {
    fn reset(&mut self) {
        let c = self.live_counters();
        self.carried.frames_ok += c.frames_ok;
        self.carried.bad_crc += c.bad_crc;
        self.carried.garbage_bytes += c.garbage_bytes;
        self.carried.decisions += c.decisions;
        self.live = self.pristine.clone();
    }

    fn process(&mut self, frame: &[u8], now_us: u64, out: &mut Vec<EngineDecision>) {
        self.live
            .push_bytes_with(frame, now_us, |d| out.push(Self::convert(&d)));
    }

    fn tick(&mut self, now_us: u64, out: &mut Vec<EngineDecision>) {
        if let Some(d) = self.live.step(perch_firmware::Input::Tick, now_us) {
            out.push(Self::convert(&d));
        }
    }

    fn standing(&self) -> Option<EngineDecision> {
        self.live.latched().map(Self::convert)
    }

    fn counters(&self) -> EngineCounters {
        let c = self.live_counters();
        EngineCounters {
            frames_ok: self.carried.frames_ok + c.frames_ok,
            bad_crc: self.carried.bad_crc + c.bad_crc,
            garbage_bytes: self.carried.garbage_bytes + c.garbage_bytes,
            decisions: self.carried.decisions + c.decisions,
        }
    }
}

/// Says on stderr who vouches for the funnel the firmware accepted (the key ID, or that it is
/// unsigned and allowed for development).
pub fn report_signer(
    path: &std::path::Path,
    config: &perch_firmware::SupervisorConfig,
    artifact: &[u8],
) {
    if let Ok(accepted) = config.artifact_trust.check(artifact) {
        eprintln!("funnel {}: {}", path.display(), accepted.signer);
    }
}

/// Prediction horizon SITL gives the firmware by default (s); see [`sitl_firmware_config`].
pub const SITL_PREDICTION_HORIZON_S: f64 = 0.1;

/// The firmware configuration SITL uses by default: the firmware's defaults, except a
/// prediction horizon of 100 ms. The early go-around fires only on a predicted box certainly
/// outside the funnel, so a longer horizon sends more doomed approaches around without costing
/// GOs. Measured (`campaign --in-process --n 2000 --seed 5`, nominal certified funnel): horizon
/// 30 ms → 32 go-arounds, 100 ms → 781, 150 ms → 781, all with go_recall_inside 87.7 % and no
/// false go-around (further out the window may still hold the pitch-up manoeuvre, and the
/// firmware makes no prediction from samples that fail its residual test). At 3 m/s, 100 ms is
/// 30 cm from the wall.
pub fn sitl_firmware_config() -> perch_firmware::SupervisorConfig {
    perch_firmware::SupervisorConfig {
        prediction_horizon_s: SITL_PREDICTION_HORIZON_S,
        ..Default::default()
    }
}
