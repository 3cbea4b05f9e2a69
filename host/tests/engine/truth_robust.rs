//! The robust true ROA (`perch truth --uncertain`, `truth::robust`): an exact box gives the
//! nominal truth bit for bit, the robust set lies inside the nominal one and more samples
//! never grow it; bad box text is refused with status 2 and nothing written, a small run
//! writes every file, and the robust labels agree with an independent re-simulation of
//! states at every parameter sample.

use std::process::Command;

use perch_host::truth::robust::{self, RobustSettings, RobustTruth, SampleKind};
use perch_host::truth::{self, CellLabel, Truth, TruthSettings};
use perch_shared::model::uncertain::{ParameterBox, UncertainParameter};
use perch_shared::model::{AIRFRAME_FIELDS, Airframe, RAD_PER_DEG};
use perch_shared::sim::{self, SimSettings};

fn perch() -> Command {
    Command::new(env!("CARGO_BIN_EXE_perch"))
}

/// Coarse settings: a truth in a few tens of milliseconds, fine enough to show shrinkage.
fn quick() -> TruthSettings {
    TruthSettings {
        base_cells: 24,
        max_levels: 4,
        ..TruthSettings::default()
    }
}

fn quick_truth(af: &Airframe) -> Truth {
    truth::compute(af, &quick(), &|_, _, _| {}).expect("nominal truth")
}

fn robust(nominal: &Truth, b: &ParameterBox, interior: usize) -> RobustTruth {
    let settings = RobustSettings {
        truth: quick(),
        interior_samples: interior,
        seed: 7,
    };
    robust::compute(nominal, b, &settings, &|_, _| {}).expect("robust truth")
}

fn parse_box(af: &Airframe, texts: &[&str]) -> ParameterBox {
    let ps: Vec<_> = texts
        .iter()
        .map(|t| UncertainParameter::parse(t).unwrap())
        .collect();
    ParameterBox::new(af, &ps).unwrap()
}

/// Asserts that every successful leaf of `inner` has its centre in a successful leaf of
/// `outer`; returns how many there are.
fn assert_success_inside(inner: &Truth, outer: &Truth) -> usize {
    let index = robust::LeafIndex::new(outer);
    let mut n = 0;
    for c in inner.cells.iter().filter(|c| c.label == CellLabel::Success) {
        let (q, qd) = inner.grid.centre(c.level, c.i, c.j);
        assert_eq!(
            index.label_at(q, qd),
            Some(CellLabel::Success),
            "({q}, {qd})"
        );
        n += 1;
    }
    n
}

/// An airframe whose friction and adhesion are the exact centres of dyadic intervals, so
/// that the box's centre sample is bit for bit the nominal airframe.
fn dyadic_nominal() -> (Airframe, ParameterBox) {
    let mut af = Airframe::nominal();
    af.friction_mu = 0.3125;
    af.adhesion_alpha = 1.0;
    let b = parse_box(&af, &["friction_mu=0.25:0.375", "adhesion_alpha=0.75:1.25"]);
    (af, b)
}

#[test]
fn an_exact_box_gives_the_nominal_truth_bit_for_bit() {
    let af = Airframe::nominal();
    let nominal = quick_truth(&af);
    for b in [ParameterBox::exact(), parse_box(&af, &["mass_kg=0.4:0.4"])] {
        let r = robust(&nominal, &b, 3);
        assert_eq!(r.truth().cells, nominal.cells);
        assert_eq!(r.area().to_bits(), nominal.area_deg2_per_s.to_bits());
        assert_eq!(r.truth().grid.levels, nominal.grid.levels);
        // Every sample after the first is the same airframe, reused, not recomputed.
        assert!(r.samples.iter().skip(1).all(|s| s.same_as == Some(0)));
        assert_eq!(r.truth().simulated, r.samples[0].trajectories);
        assert!(r.convergence.iter().all(|c| c.removed_fraction == 0.0));
    }
}

#[test]
fn the_robust_set_lies_inside_the_nominal_one_and_is_smaller() {
    let (af, b) = dyadic_nominal();
    let nominal = quick_truth(&af);
    let r = robust(&nominal, &b, 2);
    assert!(
        r.samples
            .iter()
            .any(|s| s.kind == SampleKind::Centre && s.same_as.is_none())
    );
    let robust_leaves = assert_success_inside(r.truth(), &nominal);
    assert!(robust_leaves > 0);
    // ±20 % friction and ±25 % adhesion must cost some area (the adhesion bound moves).
    assert!(
        r.area() < 0.99 * nominal.area_deg2_per_s,
        "{} vs {}",
        r.area(),
        nominal.area_deg2_per_s
    );
    assert!(r.area() > 0.3 * nominal.area_deg2_per_s);
    // The robust set is no larger than the smallest sample's ROA (up to rounding of
    // the two sums, 1e-9 relative).
    let smallest = r
        .samples
        .iter()
        .map(|s| s.area_deg2_per_s)
        .fold(f64::INFINITY, f64::min);
    assert!(r.area() <= smallest * (1.0 + 1e-9));
}

#[test]
fn more_samples_never_grow_the_robust_set() {
    let (af, b) = dyadic_nominal();
    let nominal = quick_truth(&af);
    let few = robust(&nominal, &b, 1);
    let many = robust(&nominal, &b, 5);
    // The same seed gives the same first samples, so the tables agree on their prefix.
    for (a, m) in few.convergence.iter().zip(&many.convergence) {
        assert_eq!(a.area_deg2_per_s.to_bits(), m.area_deg2_per_s.to_bits());
    }
    for w in many.convergence.windows(2) {
        assert!(w[1].area_deg2_per_s <= w[0].area_deg2_per_s, "{w:?}");
        assert!(w[1].removed_fraction >= 0.0);
    }
    assert_success_inside(many.truth(), few.truth());
    assert_eq!(many.convergence.len(), 4 + 1 + 5);
}

#[test]
fn a_robust_set_cut_by_the_grid_is_flagged() {
    let af = Airframe::nominal();
    let whole = quick_truth(&af);
    assert!(!robust(&whole, &ParameterBox::exact(), 0).reaches_rate_edge);
    // The ROA spans about −85 to 30 deg/s: a range of −40 to 10 cuts it on both sides.
    let cut = truth::compute_on(
        &af,
        &quick(),
        Some(truth::FixedGrid {
            q_a_deg: whole.grid.q_a_deg,
            q_a_dot_deg_s: (-40.0, 10.0),
        }),
        &|_, _, _| {},
    )
    .unwrap();
    assert!(robust(&cut, &ParameterBox::exact(), 0).reaches_rate_edge);
}

#[test]
fn bad_uncertain_text_exits_2_naming_the_problem_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("truth");
    for (args, says) in [
        (vec!["--uncertain", "mass_kg"], "KEY=LO:HI"),
        (vec!["--uncertain", "mass_kg=0.3"], "KEY=LO:HI"),
        (vec!["--uncertain", "mass_kg=a:b"], "KEY=LO:HI"),
        (
            vec!["--uncertain", "wingspan_m=1:2"],
            "unknown airframe key",
        ),
        (vec!["--uncertain", "mass_kg=0.5:0.4"], "LO <= HI"),
        (vec!["--uncertain", "mass_kg=0.3:inf"], "mass_kg"),
        (vec!["--uncertain", "mass_kg=-0.1:0.4"], "physical range"),
        (
            vec![
                "--uncertain",
                "mass_kg=0.3:0.4",
                "--uncertain",
                "mass_kg=0.3:0.5",
            ],
            "uncertain twice",
        ),
        (
            vec![
                "--uncertain",
                "mass_kg=0.3:0.4",
                "--param-samples",
                "100000",
            ],
            "--param-samples",
        ),
        (vec!["--param-samples", "3"], "--uncertain"),
        (vec!["--seed", "3"], "--uncertain"),
    ] {
        let o = perch()
            .arg("truth")
            .args(&args)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(says), "{args:?}: {stderr}");
        assert!(!out.exists(), "{args:?} wrote {}", out.display());
    }
}

#[test]
fn a_sample_whose_truth_fails_exits_1_naming_it_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("truth");
    // Spines that hold 5 % of Table I's adhesion cannot keep even the perched state safe.
    let o = perch()
        .args([
            "truth",
            "--uncertain",
            "adhesion_alpha=0.05:1.0",
            "--param-samples",
            "0",
            "--base-cells",
            "16",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("vertex 0 (adhesion_alpha=0.05)"),
        "{stderr}"
    );
    assert!(stderr.contains("robust true ROA is empty"), "{stderr}");
    assert!(!out.exists());
}

#[test]
fn a_small_robust_run_writes_the_robust_and_the_nominal_files() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("robust");
    let o = perch()
        .args([
            "truth",
            "--uncertain",
            "friction_mu=0.27:0.33",
            "--uncertain",
            "adhesion_alpha=0.9:1.1",
            "--param-samples",
            "2",
            "--seed",
            "5",
            "--base-cells",
            "24",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.contains("robust area"), "{stdout}");
    let mut names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "labels.csv",
            "nominal_labels.csv",
            "nominal_truth.json",
            "phase.png",
            "phase.svg",
            "truth.json"
        ]
    );
    let read = |name: &str| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(out.join(name)).unwrap()).unwrap()
    };
    let (robust, nominal) = (read("truth.json"), read("nominal_truth.json"));
    let area = robust["area_deg2_per_s"].as_f64().unwrap();
    let nominal_area = nominal["area_deg2_per_s"].as_f64().unwrap();
    assert!(nominal.get("robust").is_none());
    let r = &robust["robust"];
    assert_eq!(r["nominal_area_deg2_per_s"].as_f64(), Some(nominal_area));
    assert!(
        0.0 < area && area < nominal_area,
        "{area} vs {nominal_area}"
    );
    assert_eq!(r["seed"].as_u64(), Some(5));
    // 4 vertices, the centre, 2 random points, in that order; the area never grows.
    let rows = r["convergence"].as_array().unwrap();
    assert_eq!(rows.len(), 7);
    assert_eq!(rows[4]["added"]["kind"], "centre");
    assert_eq!(rows[6]["added"]["kind"], "random");
    let areas: Vec<f64> = rows
        .iter()
        .map(|row| row["area_deg2_per_s"].as_f64().unwrap())
        .collect();
    assert!(areas.windows(2).all(|w| w[1] <= w[0]), "{areas:?}");
    // The table counts finest cells, the area sums leaves: equal to rounding (1e-9).
    assert!(
        (areas[6] - area).abs() <= 1e-9 * area,
        "{areas:?} vs {area}"
    );
    let box_keys: Vec<&str> = r["parameter_box"]["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["key"].as_str().unwrap())
        .collect();
    assert_eq!(box_keys, ["adhesion_alpha", "friction_mu"]);
    // labels.csv is the robust set in today's format, on the nominal grid.
    let labels = std::fs::read_to_string(out.join("labels.csv")).unwrap();
    let mut lines = labels.lines();
    assert_eq!(lines.next(), Some("q_a_deg,q_a_dot_deg_s,label"));
    let success = lines.filter(|l| l.ends_with(",success")).count();
    assert!(success > 0);
}

/// The airframe at one sample, rebuilt from the values the report gives in user units.
fn airframe_at(nominal: &Airframe, values: &[robust::ParameterValue]) -> Airframe {
    let mut af = *nominal;
    for v in values {
        let field = AIRFRAME_FIELDS.iter().find(|f| f.key == v.key).unwrap();
        field.set_user_value(&mut af, v.value);
    }
    af
}

fn perches(af: &Airframe, q_a_deg: f64, q_a_dot_deg_s: f64) -> bool {
    let eq = perch_shared::model::equilibrium(af).unwrap();
    let x = [q_a_deg * RAD_PER_DEG, q_a_dot_deg_s * RAD_PER_DEG];
    sim::simulate(af, &eq, x, &SimSettings::default(), |_, _| {}).is_perched()
}

/// A lattice of states over the grid, each re-simulated with `perch_shared::sim` at every
/// sample: a state the robust truth calls perched perches at all of them; one it calls
/// failed fails at one of them at least. States within two finest cells of a change of the
/// robust label are left out: there the label is that of a leaf's centre, not of the state.
#[test]
fn robust_labels_agree_with_re_simulation_at_every_sample() {
    let settings = TruthSettings {
        base_cells: 32,
        max_levels: 5,
        ..TruthSettings::default()
    };
    let af = Airframe::nominal();
    let nominal = truth::compute(&af, &settings, &|_, _, _| {}).unwrap();
    let ps: Vec<_> = [
        "mass_kg=0.36:0.44",
        "friction_mu=0.24:0.36",
        "adhesion_alpha=0.8:1.2",
    ]
    .iter()
    .map(|t| UncertainParameter::parse(t).unwrap())
    .collect();
    let b = ParameterBox::new(&af, &ps).unwrap();
    let r = robust::compute(
        &nominal,
        &b,
        &RobustSettings {
            truth: settings,
            interior_samples: 3,
            seed: 11,
        },
        &|_, _| {},
    )
    .unwrap();
    // The samples are the box's own vertices and centre, then the reported random points.
    let airframes: Vec<Airframe> = r
        .samples
        .iter()
        .map(|s| match s.kind {
            SampleKind::Vertex { index } => b.vertex(&af, index),
            SampleKind::Centre => b.centre(&af),
            SampleKind::Random { .. } => airframe_at(&af, &s.values),
        })
        .collect();
    assert_eq!(airframes.len(), 8 + 1 + 3);
    let g = r.truth().grid;
    let (dq, dr) = g.finest_cell;
    let (mut robust_in, mut robust_out, mut in_nominal_only) = (0, 0, 0);
    let nominal_index = robust::LeafIndex::new(&nominal);
    for a in 0..40 {
        for k in 0..40 {
            let q = g.q_a_deg.0 + (a as f64 + 0.5) / 40.0 * (g.q_a_deg.1 - g.q_a_deg.0);
            let qd = g.q_a_dot_deg_s.0
                + (k as f64 + 0.5) / 40.0 * (g.q_a_dot_deg_s.1 - g.q_a_dot_deg_s.0);
            let Some(label) = r.label_at(q, qd) else {
                continue;
            };
            let inside = label == CellLabel::Success;
            let clear = (-2..=2).all(|u| {
                (-2..=2).all(|v| {
                    r.label_at(q + f64::from(u) * dq, qd + f64::from(v) * dr)
                        .is_none_or(|l| (l == CellLabel::Success) == inside)
                })
            });
            if !clear {
                continue;
            }
            let all = airframes.iter().all(|s| perches(s, q, qd));
            assert_eq!(
                all, inside,
                "state ({q:.3}°, {qd:.3}°/s): robust says {label:?}"
            );
            if inside {
                robust_in += 1;
            } else {
                robust_out += 1;
                if nominal_index.label_at(q, qd) == Some(CellLabel::Success) {
                    in_nominal_only += 1;
                }
            }
        }
    }
    // The lattice must have tested both sides, and the states the box removes.
    assert!(robust_in > 50, "{robust_in}");
    assert!(robust_out > 50, "{robust_out}");
    assert!(in_nominal_only > 5, "{in_nominal_only}");
}
