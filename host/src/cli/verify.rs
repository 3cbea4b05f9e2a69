//! `perch verify FUNNEL`: re-proves, for any artifact (`.json` or `.bin`), that from every
//! state of the funnel the true system perches without violating a constraint.
//!
//! Uses only `perch_shared` (the loader and the prover, through [`crate::proof`]), never the
//! synthesis code. It judges the content itself, whoever signed it and whether its envelope
//! (digest, seal) holds: the last line says what the envelope says. The content and the
//! envelope are reported separately, and exit 0 needs both: 0 `proved` with a whole envelope;
//! 1 refuted or undecided, with the condition and the box (whatever the envelope); 3 proved
//! content in an envelope that refuses it (a JSON edited after it was written, a broken
//! seal), which every loader refuses; 2 for an unreadable or invalid artifact.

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
    println!("envelope {}", examined.envelope);
    if !r.outcome.is_proved() {
        return Err(CliError::Failed(format!(
            "{}: {line}",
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
