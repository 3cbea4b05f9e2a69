//! `perch funnel` proves what it writes: the chosen funnel goes through the proof on the true
//! dynamics (`crate::proof`, `docs/proof.md`); while it fails, the level is cut below the
//! counterexample's V and, once a level is proved, bisected toward the last refuted one. The
//! proved artifact records the method, boxes, smallest box, time and `proved`; a funnel that
//! cannot be proved is refused with the condition that failed and where.
//!
//! Never writes an unproved funnel: every artifact this returns was proved as it stands.

use super::certify::Candidate;
use super::pipeline::PipelineError;
use perch_shared::funnel::{Funnel, PROOF_METHOD_LEN, ProofRecord};
use perch_shared::model::ParameterBox;
use perch_shared::proof::{Condition, METHOD, Outcome};

use super::barrier::Region;
use crate::proof::{self, TimedProof};

/// Most proofs one funnel may take.
const MAX_ROUNDS: usize = 16;

/// How far the level search refines once a level is proved: bisection toward the last
/// refuted level, at most `refine_steps` proofs, stopping once the bracket is narrower than
/// `refine_tolerance` of the proved level. Only the area is at stake: every level written is
/// one that was proved.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LevelSearch {
    /// Most bisection proofs after the first proved level (default 3).
    pub refine_steps: usize,
    /// Stop once (refuted − proved) < this × proved (default 0.005).
    pub refine_tolerance: f64,
}

impl Default for LevelSearch {
    fn default() -> Self {
        Self {
            refine_steps: 3,
            refine_tolerance: 0.005,
        }
    }
}
/// Points per axis of the grid that measures the area before and after the proof.
const AREA_GRID: usize = 400;

/// What the proof did to the funnel.
#[derive(Debug, Clone)]
pub struct ProofSummary {
    /// The level proved (of the validated V, whose level was 1).
    pub level: f64,
    /// The final proof.
    pub proof: TimedProof,
    /// Every level tried, with the outcome's one-line description.
    pub attempts: Vec<(f64, String)>,
    /// Area before the proof (deg²/s, the membership grid).
    pub area_before_deg2_s: f64,
    /// Area after the proof (deg²/s, the same grid).
    pub area_after_deg2_s: f64,
    /// Total proof time over every attempt (s).
    pub total_time_s: f64,
}

/// Why no proved funnel exists.
#[derive(Debug, thiserror::Error)]
#[error("the proof on the true dynamics failed at every level tried; last: {0}")]
pub struct NotProved(pub String);

/// `funnel` at `level`, with the proof record.
fn at_level(funnel: &Funnel, level: f64, record: ProofRecord) -> Option<Funnel> {
    funnel.with_proof(level, record).ok()
}

/// The record of a funnel not yet proved, over `funnel`'s parameter box.
fn unproved(funnel: &Funnel) -> ProofRecord {
    ProofRecord {
        method: heapless::String::try_from("none").unwrap_or_default(),
        proved: false,
        boxes: 0,
        smallest_box: 0.0,
        time_s: 0.0,
        parameter_box: funnel.data().proof.parameter_box.clone(),
    }
}

/// Area (deg²/s) of the funnel's points on an `AREA_GRID`² grid over `region`.
pub fn area_deg2_s(funnel: &Funnel, region: &Region) -> f64 {
    area_inside_deg2_s(funnel, region, &|_, _| true)
}

/// Area (deg²/s) of the funnel's points on an `AREA_GRID`² grid over `region` for which
/// `also(q_A °, q̇_A °/s)` holds (e.g. inside the robust true ROA).
pub fn area_inside_deg2_s(
    funnel: &Funnel,
    region: &Region,
    also: &(dyn Fn(f64, f64) -> bool + Sync),
) -> f64 {
    let (q0, q1) = region.q_a_deg;
    let (r0, r1) = region.q_a_dot_deg_s;
    let (dq, dr) = ((q1 - q0) / AREA_GRID as f64, (r1 - r0) / AREA_GRID as f64);
    let deg = perch_shared::model::RAD_PER_DEG;
    let inside = (0..AREA_GRID)
        .flat_map(|i| (0..AREA_GRID).map(move |k| (i, k)))
        .filter(|&(i, k)| {
            let q = q0 + (i as f64 + 0.5) * dq;
            let r = r0 + (k as f64 + 0.5) * dr;
            funnel.inside([q * deg, r * deg]) && also(q, r)
        })
        .count();
    inside as f64 * dq * dr
}

/// The level below which the counterexample of `outcome` is no longer in the funnel, if
/// cutting the level can help at all.
fn cut_below(funnel: &Funnel, outcome: &Outcome) -> Option<f64> {
    let v = &funnel.data().v;
    let (condition, p) = match outcome {
        Outcome::Proved => return None,
        Outcome::Refuted {
            condition, point, ..
        } => (*condition, *point),
        Outcome::Undecided { condition, zbox } => (
            *condition,
            [
                0.5 * (zbox[0][0] + zbox[0][1]),
                0.5 * (zbox[1][0] + zbox[1][1]),
            ],
        ),
    };
    match condition {
        Condition::LocalArgument => None,
        _ => {
            let level = funnel.data().level;
            let at = v.eval(p[0], p[1]);
            let cut = if at.is_finite() && at > 0.0 && at < level {
                (0.995 * at).min(0.99 * level)
            } else {
                0.9 * level
            };
            Some(cut)
        }
    }
}

/// Proves `funnel` (level 1 after validation), cutting its level until the proof holds, then
/// refining as `search` says.
pub fn prove_and_shrink(
    funnel: &Funnel,
    region: &Region,
    search: &LevelSearch,
) -> Result<(Funnel, ProofSummary), NotProved> {
    let area_before = area_deg2_s(funnel, region);
    let mut attempts = Vec::new();
    let mut total = 0.0;
    let mut level = funnel.data().level;
    let mut refuted: Option<f64> = None;
    let mut proved: Option<(f64, TimedProof)> = None;
    let mut last = String::from("no attempt");
    let try_level = |level: f64, attempts: &mut Vec<(f64, String)>, total: &mut f64| {
        let f = at_level(funnel, level, unproved(funnel))?;
        let p = proof::prove_until_failure(&f);
        *total += p.time_s;
        attempts.push((level, proof::describe(&f, &p.report.outcome)));
        Some((f, p))
    };
    // Over a parameter box every proof costs more, and where some airframe's V̇ ≥ 0 on a
    // band the counterexamples come one percent of level at a time: from the second
    // refutation in a row each cut is at least twice the last (2 %, 4 %, ... 32 %). The
    // bisection below wins back the area between the last refuted and the proved level.
    let robust = !funnel.data().proof.parameter_box.is_exact();
    for round in 0..MAX_ROUNDS {
        let Some((f, p)) = try_level(level, &mut attempts, &mut total) else {
            break;
        };
        if p.report.outcome.is_proved() {
            proved = Some((level, p));
            break;
        }
        last = proof::describe(&f, &p.report.outcome);
        refuted = Some(level);
        match cut_below(&f, &p.report.outcome) {
            Some(next) if next > 1e-3 => {
                level = if robust && round > 0 {
                    next.min(level * (1.0 - 0.01 * f64::from(1u32 << round.min(5))))
                } else {
                    next
                };
            }
            _ => break,
        }
    }
    let Some((mut good, mut good_proof)) = proved else {
        return Err(NotProved(last));
    };
    if let Some(mut bad) = refuted {
        for _ in 0..search.refine_steps {
            if bad - good < search.refine_tolerance * good {
                break;
            }
            let mid = 0.5 * (good + bad);
            match try_level(mid, &mut attempts, &mut total) {
                Some((_, p)) if p.report.outcome.is_proved() => {
                    good = mid;
                    good_proof = p;
                }
                Some(_) => bad = mid,
                None => break,
            }
        }
    }
    let r = &good_proof.report;
    let record = ProofRecord {
        method: heapless::String::<PROOF_METHOD_LEN>::try_from(METHOD).unwrap_or_default(),
        proved: true,
        boxes: r.boxes,
        smallest_box: if r.smallest_box.is_finite() {
            r.smallest_box
        } else {
            0.0
        },
        time_s: good_proof.time_s,
        parameter_box: funnel.data().proof.parameter_box.clone(),
    };
    let out = at_level(funnel, good, record).ok_or_else(|| NotProved(last.clone()))?;
    // Proved at the level it came with: the same set, so the same count.
    let area_after = if good == funnel.data().level {
        area_before
    } else {
        area_deg2_s(&out, region)
    };
    Ok((
        out,
        ProofSummary {
            level: good,
            proof: good_proof,
            attempts,
            area_before_deg2_s: area_before,
            area_after_deg2_s: area_after,
            total_time_s: total,
        },
    ))
}
/// A certified candidate with its proved funnel and the proof's record; boxed where it is
/// passed on (two funnels with their basin storage are about 100 KiB: too much to move
/// through the frames of a worker thread's 2 MiB stack).
pub(super) struct Proved {
    pub(super) c: Candidate,
    pub(super) funnel: Funnel,
    pub(super) proof: ProofSummary,
}

/// The proof on the true dynamics of a certified candidate, over the whole parameter box
/// (the sampled validation was the pre-filter; the proof decides what is written).
pub(super) fn prove_certified(
    c: Candidate,
    parameter_box: &ParameterBox,
    search: &LevelSearch,
) -> Result<Box<Proved>, PipelineError> {
    let record = ProofRecord {
        parameter_box: parameter_box.clone(),
        ..unproved(&c.funnel)
    };
    let with_box = c
        .funnel
        .with_proof(c.funnel.data().level, record)
        .map_err(super::artifact::ArtifactError::from)?;
    let (funnel, proof) = prove_and_shrink(&with_box, &c.region, search)?;
    Ok(Box::new(Proved { c, funnel, proof }))
}
