//! `perch-sitl test-funnel`: builds the conservative, uncertified test funnel (the work is
//! `crate::funnel_io`) and writes it, binary for `.bin`/`.pfnl`, JSON otherwise.

use std::path::{Path, PathBuf};

use clap::Args;

use perch_shared::funnel::file::{self, Encoding};

use super::Common;
use super::error::CliError;
use crate::funnel_io;
use crate::truth::{SharedSimTruth, TouchdownTruth};

/// `perch-sitl test-funnel`.
#[derive(Debug, Clone, Args)]
pub struct TestFunnelArgs {
    /// Common options (accepted for uniformity; nothing is published).
    #[command(flatten)]
    pub common: Common,
    /// Where to write it (`.bin`/`.pfnl`: binary, else JSON).
    #[arg(long)]
    pub out: PathBuf,
    /// Margin box half-width in q_A that must be safe around every state (deg).
    #[arg(long, default_value_t = 0.5)]
    pub margin_deg: f64,
    /// Margin box half-width in q̇_A (deg/s).
    #[arg(long, default_value_t = 5.0)]
    pub margin_deg_s: f64,
}

/// The encoding `test-funnel --out` writes: binary for `.bin` and `.pfnl`, JSON otherwise.
fn test_funnel_encoding(out: &Path) -> Encoding {
    if out.extension().is_some_and(|e| e == "bin" || e == "pfnl") {
        Encoding::Binary
    } else {
        Encoding::Json
    }
}

/// Runs `perch-sitl test-funnel`.
pub fn run(a: &TestFunnelArgs) -> Result<(), CliError> {
    let af = perch_shared::model::Airframe::nominal();
    let truth = SharedSimTruth::new(af).map_err(CliError::Input)?;
    let spec = funnel_io::TestFunnelSpec {
        margin_deg: a.margin_deg,
        margin_deg_s: a.margin_deg_s,
        ..funnel_io::TestFunnelSpec::default()
    };
    let (funnel, report) = funnel_io::build_test_funnel(
        &af,
        truth.equilibrium().q_a_rad,
        &truth as &dyn TouchdownTruth,
        &spec,
    )?;
    file::save(&a.out, &funnel, test_funnel_encoding(&a.out))?;
    eprintln!(
        "test-funnel: wrote {} (UNCERTIFIED, for SITL only): scale {:.3} after {} shrinks, {} grid states and {} simulations checked",
        a.out.display(),
        report.scale,
        report.shrinks,
        report.states_checked,
        report.simulations
    );
    Ok(())
}
