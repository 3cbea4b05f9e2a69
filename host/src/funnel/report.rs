//! The report `perch funnel` prints: what was certified, how, and what it cost, from the
//! pipeline's outcome. Presentation only: it computes nothing the outcome does not hold.

use std::fmt;
use std::path::Path;

use perch_shared::funnel::Coordinates;

use super::pipeline::FunnelOutcome;

/// `perch funnel`'s report of one written funnel.
#[derive(Debug)]
pub struct FunnelReport<'a> {
    /// What the pipeline produced.
    pub outcome: &'a FunnelOutcome,
    /// Degree of V asked for.
    pub v_degree: u32,
    /// Taylor order asked for.
    pub taylor_order: u32,
    /// Wall time of the whole pipeline (s).
    pub total_s: f64,
    /// The output directory.
    pub out: &'a Path,
    /// Who signed the artifacts (`unsigned`, or the key).
    pub signed_by: String,
}

impl fmt::Display for FunnelReport<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.areas(f)?;
        self.proof(f)?;
        self.rest(f)
    }
}

impl FunnelReport<'_> {
    /// The areas, the coordinates tried and the coverage.
    fn areas(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let o = self.outcome;
        let s = o.funnel.data().summary;
        // the airframe the artifact is certified for (a box's centre with --uncertain)
        writeln!(
            f,
            "certified funnel (m_A = {} kg, V degree {}, Taylor order {})",
            o.funnel.data().header.airframe.mass_kg,
            self.v_degree,
            self.taylor_order
        )?;
        writeln!(
            f,
            "  certified area   {:.1} deg²/s (F ∪ basin; the funnel F alone {:.1})",
            s.certified_area_deg2_s, s.funnel_area_deg2_s
        )?;
        let tried: Vec<String> = o
            .tried
            .iter()
            .map(|(c, r)| match r {
                Ok(a) => format!("{} {a:.1} deg²/s", coordinates_label(*c)),
                Err(e) => format!("{} failed ({e})", coordinates_label(*c)),
            })
            .collect();
        writeln!(
            f,
            "  coordinates      {} (tried: {})",
            coordinates_label(o.funnel.data().coordinates),
            tried.join(", ")
        )?;
        writeln!(
            f,
            "  true area        {:.1} deg²/s",
            o.truth.area_deg2_per_s
        )?;
        match &o.robust {
            None => writeln!(
                f,
                "  coverage         {:.1} %",
                100.0 * s.coverage.unwrap_or(0.0)
            )?,
            Some(r) => {
                let keys: Vec<String> = o
                    .funnel
                    .data()
                    .proof
                    .parameter_box
                    .parameters
                    .iter()
                    .map(|p| {
                        let f = p.key.field();
                        format!(
                            "{}={}:{}",
                            f.key,
                            f.unit.from_si(p.lo),
                            f.unit.from_si(p.hi)
                        )
                    })
                    .collect();
                writeln!(
                    f,
                    "  parameter box    {} (proved for every value; synthesised at the centre)",
                    keys.join(" ")
                )?;
                writeln!(
                    f,
                    "  robust true area {:.1} deg²/s ({} parameter samples)",
                    r.truth.area(),
                    r.truth.samples.len()
                )?;
                writeln!(
                    f,
                    "  coverage         {:.1} % of the robust true ROA ({:.1} deg²/s of the funnel inside it); {:.1} % of the centre's true area",
                    100.0 * r.coverage,
                    r.inside_deg2_s,
                    100.0 * o.proof.area_after_deg2_s / o.truth.area_deg2_per_s
                )?;
            }
        }
        Ok(())
    }

    /// The validation, the barriers and the proof on the true dynamics.
    fn proof(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let o = self.outcome;
        writeln!(
            f,
            "  unsound states   {} (of {} truth cells inside the funnel)",
            o.validation.unsound_cells, o.validation.truth_cells_inside
        )?;
        writeln!(
            f,
            "  level            {:.4} after validation on the true dynamics (at level 1: {} decrease, {} barrier, {} truth, {} domain failures)",
            o.validation.level,
            o.validation.decrease_failures,
            o.validation.barrier_failures,
            o.validation.truth_failures,
            o.validation.domain_failures
        )?;
        let barriers: Vec<String> = o
            .barriers
            .iter()
            .map(|b| match &b.report {
                Some(r) => format!(
                    "{} (gives up {:.1} deg²/s)",
                    b.constraint.label(),
                    r.lost_area_deg2_per_s
                ),
                None => format!("{} (exact)", b.constraint.label()),
            })
            .collect();
        writeln!(f, "  barriers         {}", barriers.join(", "))?;
        let pr = &o.proof;
        let r = &pr.proof.report;
        writeln!(
            f,
            "  proof            proved at level {:.4} on the true dynamics ({}, {} boxes, smallest box {:.2e}, {:.3} s; {} attempt(s), {:.3} s in all)",
            pr.level,
            perch_shared::proof::METHOD,
            r.boxes,
            r.smallest_box,
            pr.proof.time_s,
            pr.attempts.len(),
            pr.total_time_s
        )?;
        writeln!(
            f,
            "  coverage proof   {:.1} % before the proof, {:.1} % after (membership grid, of the true area)",
            100.0 * pr.area_before_deg2_s / o.truth.area_deg2_per_s,
            100.0 * pr.area_after_deg2_s / o.truth.area_deg2_per_s
        )?;
        Ok(())
    }

    /// The basin, the algorithm's record, the times and the files.
    fn rest(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let o = self.outcome;
        match &o.basin {
            None => writeln!(f, "  basin            not built (--no-basin)")?,
            Some(Err(e)) => writeln!(f, "  basin            not built: {e}")?,
            Some(Ok(b)) => write!(f, "{b}")?,
        }
        writeln!(
            f,
            "  iterations       {} of Algorithm 2, iterate {} chosen; {}",
            o.algorithm.iterates.len() - 1,
            o.chosen,
            o.algorithm.stop_reason
        )?;
        writeln!(f, "  SDP solves       {}", o.algorithm.steps.len())?;
        let t = &o.times;
        writeln!(
            f,
            "  time             {:.2} s: truth {:.2}, then {}barriers {:.2}, taylor {:.3}, SOS {:.2}, validation {:.2}",
            self.total_s,
            t.truth_s,
            if o.tried.len() > 1 {
                "in parallel per coordinate system, the chosen one: "
            } else {
                ""
            },
            t.barriers_s,
            t.taylor_s,
            t.sos_s,
            t.validation_s
        )?;
        writeln!(
            f,
            "  wrote            {}/{{funnel.json,funnel.bin,funnel.png,funnel.svg}}, {}",
            self.out.display(),
            self.signed_by
        )?;
        Ok(())
    }
}

fn coordinates_label(c: Coordinates) -> &'static str {
    match c {
        Coordinates::Pitch => "pitch",
        Coordinates::LegAngle => "leg angle",
    }
}
