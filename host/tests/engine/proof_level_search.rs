//! The level search's early-stopping proof (`proof::prove_until_failure`) against the full
//! proof (`proof::prove`) on the nominal funnel at its proved level and above: the same
//! outcome, and for a proved funnel the same report.
use perch_host::funnel::pipeline::{self, FunnelSettings};
use perch_host::proof;
use perch_shared::funnel::Funnel;
use perch_shared::model::Airframe;

#[test]
fn early_stopping_proof_has_the_full_proofs_outcome() {
    let o = pipeline::generate(
        &Airframe::nominal(),
        &FunnelSettings::default(),
        &|_, _, _| {},
    )
    .expect("the nominal funnel is certified");
    let proved_level = o.funnel.data().level;
    let mut refuted = 0;
    // At the proved level and above it (the funnel then reaches states where a condition
    // fails): exact equality, both run the same shared prover on the same cells.
    for factor in [1.0, 1.02, 1.2, 2.0, 4.0] {
        let mut d = o.funnel.data().clone();
        d.level = proved_level * factor;
        let f = Funnel::new(d).expect("a valid artifact");
        let (full, early) = (
            proof::prove(&f).report,
            proof::prove_until_failure(&f).report,
        );
        assert_eq!(full.outcome, early.outcome, "level × {factor}");
        if full.outcome.is_proved() {
            assert_eq!(full, early, "level × {factor}");
        } else {
            refuted += 1;
            assert!(early.boxes <= full.boxes, "level × {factor}");
        }
    }
    // The comparison must have covered failed proofs, or it tested nothing of the early stop.
    assert!(refuted >= 2, "only {refuted} of the raised levels failed");
}
