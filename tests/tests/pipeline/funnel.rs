//! End to end: a funnel generated for each airframe of the paper, judged against the truth
//! by fresh true simulations, and carried through both encodings to the firmware's membership
//! code.

use perch_host::funnel::pipeline;
use perch_shared::funnel::{Funnel, MAX_ENCODED_LEN};
use perch_shared::model::RAD_PER_DEG;

/// Every state of a dense grid inside the funnel perches under the true dynamics: the
/// soundness the aircraft relies on, checked by simulations the pipeline did not run.
fn assert_sound(o: &pipeline::FunnelOutcome) {
    // Offset by a third of a cell from the pipeline's own grids.
    let inside = perch_tests::assert_grid_inside_perches(o, 90, 0.33);
    assert!(inside > 500, "only {inside} grid states inside");
}

#[test]
fn funnels_are_sound_cover_the_roa_and_keep_the_paper_ordering() {
    let (heavy, light) = (super::nominal(), super::light());
    for o in [heavy, light] {
        assert_eq!(o.validation.unsound_cells, 0);
        assert_sound(o);
    }
    let coverage = |o: &pipeline::FunnelOutcome| o.funnel.data().summary.coverage.unwrap();
    // The paper certifies 78 % of both ROAs; we must do at least as well.
    for o in [heavy, light] {
        assert!(
            coverage(o) >= 0.78,
            "m = {}: coverage {}",
            o.truth.airframe.mass_kg,
            coverage(o)
        );
    }
    // The lighter airframe has the larger funnel (the paper's design conclusion).
    let area = |o: &pipeline::FunnelOutcome| o.funnel.data().summary.certified_area_deg2_s;
    assert!(
        area(light) > area(heavy),
        "{} vs {}",
        area(light),
        area(heavy)
    );

    // JSON and binary round-trip bit-exactly and evaluate identically, in whichever
    // coordinates each funnel was certified (the two airframes differ here: see
    // `CoordinateChoice`).
    for o in [heavy, light] {
        let json = serde_json::to_string(&o.funnel).unwrap();
        let from_json: Funnel = serde_json::from_str(&json).unwrap();
        let mut buf = vec![0u8; MAX_ENCODED_LEN];
        let n = o.funnel.encode(&mut buf).unwrap();
        let from_bin = Funnel::decode(&buf[..n]).unwrap();
        assert_eq!(from_json, o.funnel);
        assert_eq!(from_bin, o.funnel);
        assert_eq!(serde_json::to_string(&from_bin).unwrap(), json);
        for k in 0..1000 {
            let x = [
                (90.0 + 0.015 * k as f64) * RAD_PER_DEG,
                (-100.0 + 0.15 * k as f64) * RAD_PER_DEG,
            ];
            let (a, b) = (from_json.evaluate(x), from_bin.evaluate(x));
            assert_eq!(a.v.to_bits(), b.v.to_bits());
            assert_eq!(a.inside(), b.inside());
        }
    }
}
