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

use crate::aircraft::{Command, FlightReport, Stratum};
use crate::error::Exit;
use crate::funnel_io::bounding_box;
use crate::report::{InsideScore, Score, Window};
use crate::seed::{flight_seed, stream};
use crate::truth::{TouchdownState, TouchdownTruth};
use crate::wire::{DecisionEvent, Verdict};

/// Errors choosing a campaign's commands (always bad input).
#[derive(Debug, thiserror::Error)]
pub enum ScoringError {
    /// The funnel has no inside at all.
    #[error("the funnel contains no state in the search window (60..150 deg, ±400 deg/s)")]
    EmptyFunnel,
    /// Bad parameters.
    #[error("{0}")]
    Invalid(String),
}

impl Exit for ScoringError {
    fn is_input(&self) -> bool {
        true
    }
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
pub fn funnel_box_deg(funnel: &Funnel) -> Result<Window, ScoringError> {
    let w = SEARCH_WINDOW_DEG.map(|r| r.map(|v| v * RAD_PER_DEG));
    let bb = bounding_box(funnel, w, SEARCH_GRID).ok_or(ScoringError::EmptyFunnel)?;
    Ok(Window {
        q_a_deg: bb[0].map(|v| v / RAD_PER_DEG),
        q_a_dot_deg_s: bb[1].map(|v| v / RAD_PER_DEG),
    })
}

/// The default sampling window: the funnel's box widened by [`WINDOW_HALF_WIDTHS`].
pub fn default_window(funnel: &Funnel) -> Result<Window, ScoringError> {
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
) -> Result<Vec<Command>, ScoringError> {
    if !(window.q_a_deg[0] < window.q_a_deg[1] && window.q_a_dot_deg_s[0] < window.q_a_dot_deg_s[1])
    {
        return Err(ScoringError::Invalid(format!(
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
        let mut rng = ChaCha8Rng::seed_from_u64(flight_seed(seed, id, stream::COMMAND));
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

/// Files one flight whose true state is inside the funnel.
fn add_inside(s: &mut InsideScore, f: &FlightReport) {
    s.touchdowns_inside += 1;
    if f.verdict == Verdict::Go {
        s.go += 1;
    }
    if f.decided_by == DecisionEvent::EarlyGoAround {
        s.early_no_go += 1;
    }
    let n = s.touchdowns_inside as f64;
    s.go_recall_inside = Some(s.go as f64 / n);
    s.false_go_around_inside = Some(s.early_no_go as f64 / n);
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
            add_inside(&mut s.inside, f);
        }
        if let Some(st) = by_id.get(&f.flight_id) {
            s.by_stratum
                .entry(kebab(st))
                .or_default()
                .add(f.verdict, perched);
            if inside {
                add_inside(s.inside_by_stratum.entry(kebab(st)).or_default(), f);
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
}
