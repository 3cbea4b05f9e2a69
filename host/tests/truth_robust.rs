//! The robust true ROA (`perch truth --uncertain`): bad box text refused with status 2 and
//! nothing written, a small run writes every file, and the robust labels agree with an
//! independent re-simulation of states at every parameter sample.

use std::process::Command;

use perch_host::truth::robust::{self, RobustSettings, SampleKind};
use perch_host::truth::{self, CellLabel, TruthSettings};
use perch_shared::model::uncertain::{ParameterBox, UncertainParameter};
use perch_shared::model::{AIRFRAME_FIELDS, Airframe, RAD_PER_DEG};
use perch_shared::sim::{self, SimSettings};

fn perch() -> Command {
    Command::new(env!("CARGO_BIN_EXE_perch"))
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
