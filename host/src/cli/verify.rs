//! `perch verify FUNNEL`: re-proves, for any artifact (`.json` or `.bin`), that from every
//! state of the funnel the true system perches without violating a constraint.
//!
//! Uses only `perch_shared` (the loader, the prover and the basin's cell proof, through
//! [`crate::proof`]), never the synthesis code. After F's proof every basin cell is
//! re-proved: its flow reaches the funnel or the cells of earlier rounds safely. It judges
//! the content itself, whoever signed it and whether its envelope (digest, seal) holds: the
//! last line says what the envelope says. The content and the envelope are reported
//! separately, and exit 0 needs both: 0 `proved` (funnel and basin) with a whole envelope; 1
//! refuted or undecided, with the condition and the box, or a basin cell not re-proved
//! (whatever the envelope); 3 proved content in an envelope that refuses it (a JSON edited
//! after it was written, a broken seal), which every loader refuses; 2 for an unreadable or
//! invalid artifact.

use std::path::PathBuf;

use perch_shared::funnel::file::{self, Envelope};

use super::CliError;
use crate::proof;

/// Arguments of `perch verify`.
#[derive(Debug, clap::Args)]
pub struct VerifyArgs {
    /// The funnel artifact (binary or JSON, told apart by its first bytes).
    pub funnel: PathBuf,
}

/// Runs `perch verify`.
pub fn run(args: &VerifyArgs) -> Result<(), CliError> {
    let examined = file::examine_file(&args.funnel).map_err(|e| CliError::Input(e.to_string()))?;
    let funnel = examined.funnel.map_err(|e| {
        CliError::Input(format!(
            "{}: refused as a funnel artifact: {e}",
            args.funnel.display()
        ))
    })?;
    let p = proof::prove(&funnel);
    let r = &p.report;
    let line = proof::describe(&funnel, &r.outcome);
    println!("{line}");
    println!(
        "method {}, {} boxes, smallest box {:.3e} (z), R = [-{:.4}, {:.4}]², delta {:.4e}, local box ±{}, {:.3} s",
        perch_shared::proof::METHOD,
        r.boxes,
        r.smallest_box,
        r.radius,
        r.radius,
        r.delta,
        r.local_half_width,
        p.time_s
    );
    if !r.outcome.is_proved() {
        println!("envelope {}", examined.envelope);
        return Err(CliError::Failed(format!(
            "{}: {line}",
            args.funnel.display()
        )));
    }
    let b = proof::verify_basin(&funnel);
    let basin_line = match &b.failed {
        None if b.cells == 0 => "basin: none".to_string(),
        None => format!(
            "basin: proved: all {} cells reach the funnel or an earlier round's cells safely ({}, {:.3} s)",
            b.cells,
            perch_shared::basin::METHOD,
            b.time_s
        ),
        Some((c, o)) => format!(
            "basin: NOT proved: cell (i {}, j {}, side 2^{}, round {}) at {}: {}",
            c.i,
            c.j,
            c.size_log2,
            c.round,
            cell_where(&funnel, c),
            describe_cell(o)
        ),
    };
    println!("{basin_line}");
    println!("envelope {}", examined.envelope);
    if b.failed.is_some() {
        return Err(CliError::Failed(format!(
            "{}: {basin_line}",
            args.funnel.display()
        )));
    }
    match &examined.envelope {
        Envelope::Signed(_) | Envelope::Unsigned => Ok(()),
        Envelope::Broken(why) => Err(CliError::Envelope(format!(
            "{}: the content is proved, but its envelope refuses it ({why}): the supervisor and every loader will refuse this file",
            args.funnel.display()
        ))),
    }
}

/// The cell's centre in (q_A °, q̇_A °/s).
fn cell_where(funnel: &perch_shared::funnel::Funnel, c: &perch_shared::basin::BasinCell) -> String {
    let b = funnel.data().basin.cell_box(c);
    match proof::state_deg(funnel, [b[0].midpoint(), b[1].midpoint()]) {
        Some([q, r]) => format!("q_A {q:.3}°, q̇_A {r:.2}°/s"),
        None => "a state outside the kinematic range".into(),
    }
}

/// How a cell's re-proof ended, in words.
fn describe_cell(o: &perch_shared::basin::CellOutcome) -> String {
    use perch_shared::basin::CellOutcome;
    match o {
        CellOutcome::Reached { time_s, .. } => format!("reached in {time_s:.3} s"),
        CellOutcome::Failed(e) => format!("{e} on the way"),
        CellOutcome::Horizon => "the horizon passed before the flow reached the target".into(),
        CellOutcome::TooWide => "the enclosure of its flow grew too wide".into(),
    }
}
