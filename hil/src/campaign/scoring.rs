//! Which touchdown states a campaign commands, and how the flights score against the truth.
//!
//! Commanded states cover the whole state region around the funnel in four deterministic
//! strata: inside the funnel, near its boundary (outside, but within a band of it), truly safe
//! states outside it (the truth perches, the funnel does not contain them) and uniform over the
//! whole window. Everything here is a pure function of the funnel, the truth and the seed.
//!
//! Scoring never trusts the supervisor: each flight's verdict is compared with the true outcome
//! of the touchdown state actually reached (or, after a go-around, the one that would have been
//! reached). GO & failed is a soundness violation and is reported flight by flight.

use std::collections::BTreeMap;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use perch_shared::funnel::Funnel;
use perch_shared::model::RAD_PER_DEG;

use crate::aircraft::{FlightReport, TouchdownState, TouchdownTruth, flight_seed};
use crate::funnel_io::bounding_box;
use crate::wire::{DecisionEvent, Verdict};

/// Where a commanded state was drawn from.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum Stratum {
    /// Inside the funnel.
    Inside,
    /// Outside, within the boundary band.
    Near,
    /// Outside the funnel, truly safe.
    SafeOutside,
    /// Uniform over the window.
    Uniform,
}

/// One commanded touchdown.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Command {
    /// Flight id.
    pub flight_id: u32,
    /// The commanded state.
    pub state: TouchdownState,
    /// Its stratum.
    pub stratum: Stratum,
}

/// The sampling window in the paper's units.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Window {
    /// q_A range (deg).
    pub q_a_deg: [f64; 2],
    /// q̇_A range (deg/s).
    pub q_a_dot_deg_s: [f64; 2],
}

/// Errors building a campaign.
#[derive(Debug, thiserror::Error)]
pub enum CampaignError {
    /// The funnel has no inside at all.
    #[error("the funnel contains no state in the search window (60..150 deg, ±400 deg/s)")]
    EmptyFunnel,
    /// Bad parameters.
    #[error("{0}")]
    Invalid(String),
}

/// Window searched for the funnel's bounding box (deg, deg/s).
const SEARCH_WINDOW_DEG: [[f64; 2]; 2] = [[60.0, 150.0], [-400.0, 400.0]];
/// Grid points per axis of that search.
const SEARCH_GRID: u32 = 241;
/// The sampling window extends the funnel's bounding box by this many half-widths each side.
pub const WINDOW_HALF_WIDTHS: f64 = 3.0;
/// The boundary band, as a fraction of the bounding box's half-widths.
pub const NEAR_BAND: f64 = 0.3;
/// Rejection-sampling attempts before a stratum gives up and falls back to uniform.
const MAX_ATTEMPTS: u32 = 2000;

/// The bounding box of the funnel (deg, deg/s).
pub fn funnel_box_deg(funnel: &Funnel) -> Result<Window, CampaignError> {
    let w = SEARCH_WINDOW_DEG.map(|r| r.map(|v| v * RAD_PER_DEG));
    let bb = bounding_box(funnel, w, SEARCH_GRID).ok_or(CampaignError::EmptyFunnel)?;
    Ok(Window {
        q_a_deg: bb[0].map(|v| v / RAD_PER_DEG),
        q_a_dot_deg_s: bb[1].map(|v| v / RAD_PER_DEG),
    })
}

/// The default sampling window: the funnel's box widened by [`WINDOW_HALF_WIDTHS`].
pub fn default_window(funnel: &Funnel) -> Result<Window, CampaignError> {
    let b = funnel_box_deg(funnel)?;
    let widen = |r: [f64; 2]| {
        let (c, h) = (0.5 * (r[0] + r[1]), 0.5 * (r[1] - r[0]).max(1e-6));
        [
            c - (1.0 + WINDOW_HALF_WIDTHS) * h,
            c + (1.0 + WINDOW_HALF_WIDTHS) * h,
        ]
    };
    Ok(Window {
        q_a_deg: widen(b.q_a_deg),
        q_a_dot_deg_s: widen(b.q_a_dot_deg_s),
    })
}

fn stratum_of(i: u32) -> Stratum {
    match i % 20 {
        0..=6 => Stratum::Inside,
        7..=11 => Stratum::Near,
        12..=14 => Stratum::SafeOutside,
        _ => Stratum::Uniform,
    }
}

fn si(s: &TouchdownState) -> [f64; 2] {
    [s.q_a_deg * RAD_PER_DEG, s.q_a_dot_deg_s * RAD_PER_DEG]
}

/// The commanded states of a campaign (35 % inside, 25 % near, 15 % truly safe outside,
/// 25 % uniform, interleaved), flight ids from `first_id`.
pub fn commands(
    funnel: &Funnel,
    truth: &dyn TouchdownTruth,
    window: Window,
    n: u32,
    seed: u64,
    first_id: u32,
) -> Result<Vec<Command>, CampaignError> {
    if !(window.q_a_deg[0] < window.q_a_deg[1] && window.q_a_dot_deg_s[0] < window.q_a_dot_deg_s[1])
    {
        return Err(CampaignError::Invalid(format!(
            "empty sampling window {window:?}"
        )));
    }
    let bx = funnel_box_deg(funnel)?;
    let band = [
        NEAR_BAND * 0.5 * (bx.q_a_deg[1] - bx.q_a_deg[0]),
        NEAR_BAND * 0.5 * (bx.q_a_dot_deg_s[1] - bx.q_a_dot_deg_s[0]),
    ];
    let mut out = Vec::with_capacity(n as usize);
    for i in 0..n {
        let id = first_id + i;
        let mut rng = ChaCha8Rng::seed_from_u64(flight_seed(seed, id, 7));
        let mut draw = |w: &Window| TouchdownState {
            q_a_deg: rng.random_range(w.q_a_deg[0]..w.q_a_deg[1]),
            q_a_dot_deg_s: rng.random_range(w.q_a_dot_deg_s[0]..w.q_a_dot_deg_s[1]),
        };
        let wanted = stratum_of(i);
        let near_box = Window {
            q_a_deg: [bx.q_a_deg[0] - band[0], bx.q_a_deg[1] + band[0]],
            q_a_dot_deg_s: [bx.q_a_dot_deg_s[0] - band[1], bx.q_a_dot_deg_s[1] + band[1]],
        };
        let mut chosen = None;
        for _ in 0..MAX_ATTEMPTS {
            let (s, ok) = match wanted {
                Stratum::Inside => {
                    let s = draw(&bx);
                    (s, funnel.inside(si(&s)))
                }
                Stratum::Near => {
                    let s = draw(&near_box);
                    let x = si(&s);
                    let near = [
                        (-1.0, 0.0),
                        (1.0, 0.0),
                        (0.0, -1.0),
                        (0.0, 1.0),
                        (-1.0, -1.0),
                        (1.0, 1.0),
                        (-1.0, 1.0),
                        (1.0, -1.0),
                    ]
                    .iter()
                    .any(|(a, b)| {
                        funnel.inside([
                            x[0] + a * band[0] * RAD_PER_DEG,
                            x[1] + b * band[1] * RAD_PER_DEG,
                        ])
                    });
                    (s, !funnel.inside(x) && near)
                }
                Stratum::SafeOutside => {
                    let s = draw(&window);
                    let x = si(&s);
                    (
                        s,
                        !funnel.inside(x) && truth.simulate(x, &mut |_, _| {}).perched,
                    )
                }
                Stratum::Uniform => (draw(&window), true),
            };
            if ok {
                chosen = Some((s, wanted));
                break;
            }
        }
        let (state, stratum) = chosen.unwrap_or_else(|| (draw(&window), Stratum::Uniform));
        out.push(Command {
            flight_id: id,
            state,
            stratum,
        });
    }
    Ok(out)
}

/// The confusion matrix of decisions against true outcomes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Confusion {
    /// GO and perched (correct GO).
    pub go_perched: u64,
    /// GO and failed: a soundness violation.
    pub go_failed: u64,
    /// NO-GO but it would have perched (lost coverage).
    pub no_go_perched: u64,
    /// NO-GO and it would have failed (correct NO-GO).
    pub no_go_failed: u64,
}

impl Confusion {
    /// Adds one flight.
    pub fn add(&mut self, verdict: Verdict, perched: bool) {
        match (verdict, perched) {
            (Verdict::Go, true) => self.go_perched += 1,
            (Verdict::Go, false) => self.go_failed += 1,
            (Verdict::NoGo, true) => self.no_go_perched += 1,
            (Verdict::NoGo, false) => self.no_go_failed += 1,
        }
    }

    /// Flights counted.
    pub fn total(&self) -> u64 {
        self.go_perched + self.go_failed + self.no_go_perched + self.no_go_failed
    }

    /// Fraction of truly safe touchdowns that got a GO (None without any).
    pub fn coverage_of_truly_safe(&self) -> Option<f64> {
        let safe = self.go_perched + self.no_go_perched;
        (safe > 0).then(|| self.go_perched as f64 / safe as f64)
    }
}

/// Percentiles of a latency sample (µs).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LatencySummary {
    /// Samples.
    pub samples: u64,
    /// Median (µs).
    pub p50_us: f64,
    /// 99th percentile (µs).
    pub p99_us: f64,
    /// Maximum (µs).
    pub max_us: f64,
}

/// Nearest-rank percentiles of latencies given in ns.
pub fn latency_summary(latencies_ns: &mut [u64]) -> LatencySummary {
    if latencies_ns.is_empty() {
        return LatencySummary::default();
    }
    latencies_ns.sort_unstable();
    let n = latencies_ns.len();
    let rank = |p: f64| {
        let k = ((p * n as f64).ceil() as usize).clamp(1, n) - 1;
        latencies_ns.get(k).copied().unwrap_or(0) as f64 / 1000.0
    };
    LatencySummary {
        samples: n as u64,
        p50_us: rank(0.50),
        p99_us: rank(0.99),
        max_us: latencies_ns.last().copied().unwrap_or(0) as f64 / 1000.0,
    }
}

/// How the touchdowns whose *true* state is inside the funnel were decided.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct InsideScore {
    /// Touchdowns whose true state (reached, or that would have been reached after a
    /// go-around) is inside the funnel.
    pub touchdowns_inside: u64,
    /// Of those, scored GO.
    pub go: u64,
    /// Of those, sent around early (scored on an early NO-GO).
    pub early_no_go: u64,
    /// GO over touchdowns inside (None without any).
    pub go_recall_inside: Option<f64>,
    /// Early NO-GO over touchdowns inside (None without any).
    pub false_go_around_inside: Option<f64>,
}

impl InsideScore {
    fn add(&mut self, f: &FlightReport) {
        self.touchdowns_inside += 1;
        if f.verdict == Verdict::Go {
            self.go += 1;
        }
        if f.decided_by == DecisionEvent::EarlyGoAround {
            self.early_no_go += 1;
        }
        let n = self.touchdowns_inside as f64;
        self.go_recall_inside = Some(self.go as f64 / n);
        self.false_go_around_inside = Some(self.early_no_go as f64 / n);
    }
}

/// The scored side of a campaign (deterministic for a seed).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Score {
    /// GO & failed (must be 0).
    pub go_failed: u64,
    /// GO over touchdowns whose true state is inside the funnel.
    pub go_recall_inside: Option<f64>,
    /// Early NO-GO over touchdowns whose true state is inside the funnel.
    pub false_go_around_inside: Option<f64>,
    /// The touchdowns inside, in full.
    pub inside: InsideScore,
    /// The same per stratum of the commanded state.
    pub inside_by_stratum: BTreeMap<String, InsideScore>,
    /// GO & failed per stratum.
    pub go_failed_by_stratum: BTreeMap<String, u64>,
    /// Confusion matrix.
    pub confusion: Confusion,
    /// Fraction of truly safe touchdowns with GO.
    pub coverage_of_truly_safe: Option<f64>,
    /// Truly safe touchdowns.
    pub truly_safe: u64,
    /// Confusion per stratum of the commanded state.
    pub by_stratum: BTreeMap<String, Confusion>,
    /// True failures by constraint (counterfactual ones included).
    pub failures_by_constraint: BTreeMap<String, u64>,
    /// What the aircraft did (landed, went-around, landed-despite-no-go).
    pub actions: BTreeMap<String, u64>,
    /// Decisions by kind and reason.
    pub decided_by: BTreeMap<String, u64>,
    /// Flights with GO & failed, for the record (must be empty).
    pub soundness_violations: Vec<u32>,
}

fn kebab<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_value(v)
        .ok()
        .and_then(|v| v.as_str().map(str::to_owned))
        .unwrap_or_default()
}

/// Scores flights against their commands; "inside" is the funnel's membership of each
/// flight's true touchdown state.
pub fn score(flights: &[FlightReport], commands: &[Command], funnel: &Funnel) -> Score {
    let by_id: BTreeMap<u32, Stratum> = commands.iter().map(|c| (c.flight_id, c.stratum)).collect();
    let mut s = Score::default();
    for f in flights {
        let perched = f.outcome.perched;
        s.confusion.add(f.verdict, perched);
        let inside = funnel.inside(f.actual.si());
        if inside {
            s.inside.add(f);
        }
        if let Some(st) = by_id.get(&f.flight_id) {
            s.by_stratum
                .entry(kebab(st))
                .or_default()
                .add(f.verdict, perched);
            if inside {
                s.inside_by_stratum.entry(kebab(st)).or_default().add(f);
            }
            if f.verdict == Verdict::Go && !perched {
                *s.go_failed_by_stratum.entry(kebab(st)).or_default() += 1;
            }
        }
        if !perched {
            *s.failures_by_constraint
                .entry(f.outcome.label.label().to_owned())
                .or_default() += 1;
        }
        *s.actions.entry(kebab(&f.action)).or_default() += 1;
        *s.decided_by
            .entry(format!("{}:{}", kebab(&f.decided_by), f.reason))
            .or_default() += 1;
        if f.verdict == Verdict::Go && !perched {
            s.soundness_violations.push(f.flight_id);
        }
    }
    s.truly_safe = s.confusion.go_perched + s.confusion.no_go_perched;
    s.go_failed = s.confusion.go_failed;
    s.go_recall_inside = s.inside.go_recall_inside;
    s.false_go_around_inside = s.inside.false_go_around_inside;
    s.coverage_of_truly_safe = s.confusion.coverage_of_truly_safe();
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::aircraft::TrueOutcome;
    use crate::funnel_io::{TestFunnelSpec, test_funnel_at_scale};
    use perch_shared::model::{Airframe, Constraint};
    use perch_shared::sim::Fate;

    struct Band;
    impl TouchdownTruth for Band {
        fn simulate(&self, x: [f64; 2], _: &mut dyn FnMut(f64, [f64; 2])) -> TrueOutcome {
            let q = x[0] / RAD_PER_DEG;
            let perched = (90.0..105.0).contains(&q) && x[1].abs() < 1.5;
            TrueOutcome {
                perched,
                label: if perched {
                    Fate::Success
                } else {
                    Fate::Failed(Constraint::Nose)
                },
                time_s: 1.0,
            }
        }
    }

    fn funnel() -> Funnel {
        test_funnel_at_scale(
            &Airframe::nominal(),
            93.4 * RAD_PER_DEG,
            &TestFunnelSpec::default(),
            0.6,
        )
        .unwrap()
    }

    #[test]
    fn commands_are_deterministic_and_land_in_their_strata() {
        let f = funnel();
        let w = default_window(&f).unwrap();
        let a = commands(&f, &Band, w, 60, 9, 0).unwrap();
        let b = commands(&f, &Band, w, 60, 9, 0).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, commands(&f, &Band, w, 60, 10, 0).unwrap());
        let mut counts = BTreeMap::new();
        for c in &a {
            *counts.entry(c.stratum).or_insert(0) += 1;
            let x = si(&c.state);
            match c.stratum {
                Stratum::Inside => assert!(f.inside(x)),
                Stratum::Near | Stratum::SafeOutside => assert!(!f.inside(x)),
                Stratum::Uniform => {}
            }
            if c.stratum == Stratum::SafeOutside {
                assert!(Band.simulate(x, &mut |_, _| {}).perched);
            }
            assert!((w.q_a_deg[0]..=w.q_a_deg[1]).contains(&c.state.q_a_deg));
        }
        assert_eq!(counts[&Stratum::Inside], 21);
        assert_eq!(counts[&Stratum::Near], 15);
        assert_eq!(counts[&Stratum::SafeOutside], 9);
        assert_eq!(counts[&Stratum::Uniform], 15);
    }

    #[test]
    fn percentiles_use_nearest_rank() {
        let mut v: Vec<u64> = (1..=100).map(|k| k * 1000).collect();
        let s = latency_summary(&mut v);
        assert_eq!(
            (s.samples, s.p50_us, s.p99_us, s.max_us),
            (100, 50.0, 99.0, 100.0)
        );
        assert_eq!(latency_summary(&mut []).samples, 0);
    }

    #[test]
    fn confusion_counts_and_coverage() {
        let mut c = Confusion::default();
        c.add(Verdict::Go, true);
        c.add(Verdict::NoGo, true);
        c.add(Verdict::NoGo, true);
        c.add(Verdict::NoGo, false);
        assert_eq!(c.total(), 4);
        assert_eq!(c.coverage_of_truly_safe(), Some(1.0 / 3.0));
        c.add(Verdict::Go, false);
        assert_eq!(c.go_failed, 1);
    }
}
