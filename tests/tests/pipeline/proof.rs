//! End to end: a funnel written by the pipeline is proved on the true dynamics by the shared
//! prover alone, and a dense set of states inside it, re-simulated with `shared::sim`, all
//! perch.

use perch_shared::proof::{self, Settings};

#[test]
fn a_proved_funnel_perches_from_every_sampled_state() {
    let o = super::nominal();
    assert!(o.funnel.data().proof.proved);
    // The shared prover, single-threaded, on the artifact as written.
    let report = proof::prove(&o.funnel, Settings::default());
    assert!(report.outcome.is_proved(), "{report:?}");
    let inside = perch_tests::assert_grid_inside_perches(o, 120, 0.41);
    assert!(inside > 1000, "{inside} states inside");
}
