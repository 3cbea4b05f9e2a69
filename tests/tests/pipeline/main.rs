//! The pipeline end to end, in one test binary (one link of clarabel and OpenBLAS): the
//! funnels of the paper's two airframes (`funnel`), the shared prover on what was written
//! (`proof`), and the proved basin (`basin`). The nominal and 200 g outcomes are computed once
//! per run of this binary and shared by every module.

mod basin;
mod funnel;
mod proof;

use std::sync::OnceLock;

use perch_host::funnel::pipeline::{self, FunnelOutcome, FunnelSettings};
use perch_shared::model::Airframe;

/// `perch funnel`'s pipeline, default settings, for `af`.
fn outcome(af: &Airframe) -> FunnelOutcome {
    pipeline::generate(af, &FunnelSettings::default(), &|_, _, _| {}).expect("a proved funnel")
}

/// The nominal airframe's outcome (400 g), computed once.
fn nominal() -> &'static FunnelOutcome {
    static O: OnceLock<FunnelOutcome> = OnceLock::new();
    O.get_or_init(|| outcome(&Airframe::nominal()))
}

/// The 200 g airframe's outcome, computed once.
fn light() -> &'static FunnelOutcome {
    static O: OnceLock<FunnelOutcome> = OnceLock::new();
    O.get_or_init(|| {
        outcome(&Airframe {
            mass_kg: 0.2,
            ..Airframe::nominal()
        })
    })
}
