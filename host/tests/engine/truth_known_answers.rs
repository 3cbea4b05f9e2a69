//! Known answers of the true ROA against the paper (Section III-A, Fig. 5 left).

use perch_host::truth::{self, BoundarySide, TruthSettings};
use perch_shared::model::{Airframe, Constraint};

fn truth_of(mass_kg: f64) -> truth::Truth {
    let af = Airframe {
        mass_kg,
        ..Airframe::nominal()
    };
    truth::compute(&af, &TruthSettings::default(), &|_, _, _| {}).expect("truth")
}

fn share(t: &truth::Truth, side: BoundarySide) -> f64 {
    t.boundary
        .iter()
        .find(|b| b.constraint == side)
        .map(|b| b.share)
        .unwrap_or(0.0)
}

/// The paper reports 1153 deg²/s (400 g) and 2211 deg²/s (200 g), bounded by spine adhesion,
/// tail force and nose hitting, with upward sliding, max force and tail rebound inactive.
/// Tolerance 1 % (the acceptance bound): the paper gives four significant figures
/// and its own grid resolution is unknown; ours converges to 0.5 %.
#[test]
fn areas_match_the_paper_within_one_percent() {
    for (mass, paper) in [(0.4, 1153.0), (0.2, 2211.0)] {
        let t = truth_of(mass);
        let rel = (t.area_deg2_per_s - paper).abs() / paper;
        assert!(
            rel < 0.01,
            "m = {mass}: {} deg²/s vs {paper} (rel {rel})",
            t.area_deg2_per_s
        );
        assert!(t.converged, "m = {mass} did not converge");
        assert_eq!(t.undecided, 0);
        for bounding in [Constraint::Nose, Constraint::Tail, Constraint::Adhesion] {
            let bounding = BoundarySide::Constraint(bounding);
            assert!(
                share(&t, bounding) > 0.05,
                "m = {mass}: {bounding} does not bound the ROA: {:?}",
                t.boundary
            );
        }
        for inactive in [
            BoundarySide::Constraint(Constraint::Sliding),
            BoundarySide::Constraint(Constraint::MaxForce),
            BoundarySide::GridEdge,
        ] {
            assert_eq!(
                share(&t, inactive),
                0.0,
                "m = {mass}: {inactive} bounds the ROA: {:?}",
                t.boundary
            );
        }
    }
}

/// The lower boundary found by forward simulation on the grid agrees with the backward
/// trajectory from (90°, 0). Tolerance 1.5 finest cells: the grid places the boundary
/// between two cell centres, so it is known to one cell; the half cell is for the backward
/// trajectory's own integration and interpolation error.
#[test]
fn lower_boundary_agrees_with_backward_simulation() {
    for mass in [0.4, 0.2] {
        let t = truth_of(mass);
        assert!(
            t.backward_check.columns_compared > 100,
            "{:?}",
            t.backward_check
        );
        assert!(
            t.backward_check.max_gap_cells < 1.5,
            "m = {mass}: {:?}",
            t.backward_check
        );
    }
}

/// The lighter airframe has the larger true ROA (the paper's design conclusion).
#[test]
fn lighter_airframe_has_the_larger_roa() {
    assert!(truth_of(0.2).area_deg2_per_s > truth_of(0.4).area_deg2_per_s);
}

/// Refinement is monotone in effort and the reported area is the finest level's.
#[test]
fn refinement_report_is_consistent() {
    let t = truth_of(0.4);
    assert!(t.levels.len() >= 4, "{:?}", t.levels);
    let last = t.levels.last().unwrap();
    assert_eq!(last.area_deg2_per_s, t.area_deg2_per_s);
    assert!(last.rel_change.unwrap() < 0.005);
    let csv = truth::report::to_csv(&t);
    assert_eq!(csv.lines().count(), t.cells.len() + 1);
    assert!(csv.starts_with("q_a_deg,q_a_dot_deg_s,label\n"));
}
