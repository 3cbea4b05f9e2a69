//! What the basin's synthesis reports: the coverage of the true ROA on the truth's cells (F
//! alone and F ∪ basin, and any failing cell inside), and the lines `perch funnel` prints.
//! Measures and presents; proves nothing.

use perch_shared::basin::{Basin, CellOutcome, METHOD};
use perch_shared::funnel::Funnel;
use perch_shared::model::RAD_PER_DEG;

use super::{BasinReport, Frame, UnprovedCell};
use crate::truth::{CellLabel, Truth};

/// A basin attached to an artifact: the synthesis's report and the coverage it gives.
#[derive(Debug, Clone)]
pub struct BasinOutcome {
    /// What the synthesis did.
    pub report: BasinReport,
    /// Coverage of the true ROA on the truth's cells, F alone and F ∪ basin.
    pub coverage: Coverage,
}

impl std::fmt::Display for BasinOutcome {
    /// The lines `perch funnel` prints.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let r = &self.report;
        let c = &self.coverage;
        let share = |a: f64| 100.0 * a / c.true_area_deg2_s.max(f64::MIN_POSITIVE);
        writeln!(
            f,
            "  basin            {} cells proved in {} rounds ({} attempts, {METHOD}, {:.2} s){}",
            r.proved,
            r.rounds,
            r.attempts,
            r.time_s,
            if r.capacity_reached {
                "; the cell capacity was reached"
            } else {
                ""
            }
        )?;
        writeln!(
            f,
            "  coverage (truth) {:.1} % F ∪ basin, {:.1} % F alone, of the true area on the truth's cells; {} failing truth cells inside",
            share(c.certified_deg2_s),
            share(c.funnel_deg2_s),
            c.unsound_cells
        )?;
        let missing = c.true_area_deg2_s - c.certified_deg2_s;
        if let Some((lo, hi)) = unproved_extent(&r.unproved) {
            writeln!(
                f,
                "  not certified    {missing:.1} deg²/s of the true ROA; {} unproved cells with true-ROA states, within q_A {:.1}..{:.1}°, q̇_A {:.0}..{:.0}°/s ({})",
                r.unproved.len(),
                lo[0],
                hi[0],
                lo[1],
                hi[1],
                unproved_reasons(&r.unproved)
            )?;
        }
        Ok(())
    }
}

/// The bounding box of the unproved cells' centres (deg, deg/s).
fn unproved_extent(cells: &[UnprovedCell]) -> Option<([f64; 2], [f64; 2])> {
    let first = cells.first()?;
    let mut lo = first.centre_deg;
    let mut hi = first.centre_deg;
    for c in cells {
        for k in 0..2 {
            lo[k] = lo[k].min(c.centre_deg[k]);
            hi[k] = hi[k].max(c.centre_deg[k]);
        }
    }
    Some((lo, hi))
}

/// How many unproved cells ended each way, e.g. "612 a margin, 40 the horizon".
fn unproved_reasons(cells: &[UnprovedCell]) -> String {
    let mut counts: std::collections::BTreeMap<String, usize> = Default::default();
    for c in cells {
        let why = match c.reason {
            CellOutcome::Failed(perch_shared::flow::StepError::Margin(k)) => {
                format!("{} margin", k.label())
            }
            CellOutcome::Failed(e) => e.to_string(),
            CellOutcome::Horizon => "horizon".into(),
            CellOutcome::TooWide => "too wide".into(),
            CellOutcome::Reached { .. } => "reached".into(),
        };
        *counts.entry(why).or_default() += 1;
    }
    counts
        .iter()
        .map(|(k, n)| format!("{n} {k}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Coverage of the true ROA on the truth's own cells: the safe cells' area whose centre is
/// in F, in F ∪ basin, and the failing cells whose centre is in F ∪ basin (unsound).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Coverage {
    /// True area (deg²/s): the safe cells'.
    pub true_area_deg2_s: f64,
    /// Of it, in F (deg²/s).
    pub funnel_deg2_s: f64,
    /// Of it, in F ∪ basin (deg²/s).
    pub certified_deg2_s: f64,
    /// Truth cells that fail but whose centre is in F ∪ basin (must be 0).
    pub unsound_cells: usize,
}

/// The coverage of `funnel` with `basin` on the truth's cells.
pub fn coverage(funnel: &Funnel, basin: &Basin, truth: &Truth) -> Coverage {
    let g = &truth.grid;
    let frame = Frame::new(funnel);
    let mut out = Coverage {
        true_area_deg2_s: 0.0,
        funnel_deg2_s: 0.0,
        certified_deg2_s: 0.0,
        unsound_cells: 0,
    };
    for c in &truth.cells {
        let n = g.base_cells as f64 * f64::from(1u32 << c.level);
        let area = (g.q_a_deg.1 - g.q_a_deg.0) / n * (g.q_a_dot_deg_s.1 - g.q_a_dot_deg_s.0) / n;
        let (q, r) = g.centre(c.level, c.i, c.j);
        let x = [q * RAD_PER_DEG, r * RAD_PER_DEG];
        let in_f = funnel.inside_funnel(x);
        let in_basin = !in_f && frame.z_of([q, r]).is_some_and(|z| basin.contains(z));
        if c.label == CellLabel::Success {
            out.true_area_deg2_s += area;
            if in_f {
                out.funnel_deg2_s += area;
            }
            if in_f || in_basin {
                out.certified_deg2_s += area;
            }
        } else if in_f || in_basin {
            out.unsound_cells += 1;
        }
    }
    out
}
