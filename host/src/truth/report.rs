//! The files of `perch truth`: `truth.json`, `labels.csv` and the phase portrait; with
//! `--uncertain`, those of the robust set plus the nominal truth's beside them.
//!
//! Everything is rendered in memory first and each file is written atomically, into the
//! paths the caller gives (the staging directory of an output set, published whole by
//! `perch_shared::output_set`), so a failed run leaves no partial output.

use std::fmt::Write as _;
use std::path::PathBuf;

use perch_shared::funnel::file::write_atomic;
use perch_shared::model::{Airframe, RAD_PER_DEG};
use perch_shared::sim::SimSettings;
use serde::Serialize;

use super::robust::{ConvergenceRow, RobustTruth, SampleReport};
use super::{BackwardCheck, BoundaryStretch, GridSpec, LevelReport, Timings, Truth};
use perch_shared::model::uncertain::ParameterBox;

/// The schema of `truth.json`.
#[derive(Debug, Serialize)]
pub struct TruthReport<'a> {
    /// Schema identifier.
    pub schema: &'static str,
    /// Area of the true ROA (deg²/s).
    pub area_deg2_per_s: f64,
    /// True when the refinement met its tolerance.
    pub converged: bool,
    /// Perched equilibrium (q_A, q_H) in degrees.
    pub equilibrium_deg: EquilibriumDeg,
    /// Jacobian of the vector field at rest, in SI (rad, rad/s), row-major.
    pub jacobian: [[f64; 2]; 2],
    /// Its eigenvalues as [real, imaginary] (1/s).
    pub jacobian_eigenvalues: [[f64; 2]; 2],
    /// Straight-leg limit (deg).
    pub kinematic_limit_deg: f64,
    /// Which constraint bounds which share of the boundary.
    pub boundary: &'a [BoundaryStretch],
    /// The grid and its refinement.
    pub grid: &'a GridSpec,
    /// Area per refinement level.
    pub refinement: &'a [LevelReport],
    /// Lower boundary against the backward trajectory from (90°, 0).
    pub backward_check: &'a BackwardCheck,
    /// Trajectories simulated.
    pub trajectories: usize,
    /// Cells whose trajectory neither settled nor failed (counted as failures).
    pub undecided: usize,
    /// Integrator settings.
    pub integrator: IntegratorReport,
    /// Wall-clock time per phase (s).
    pub timings: &'a Timings,
    /// All parameters in SI.
    pub airframe_si: &'a Airframe,
    /// With `--uncertain`: this report is of the robust set, and how it was found.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub robust: Option<RobustReport<'a>>,
}

/// The robust part of `truth.json`.
#[derive(Debug, Serialize)]
pub struct RobustReport<'a> {
    /// What the area is: the states that perched at every parameter sample.
    pub meaning: &'static str,
    /// The uncertain parameters (SI), around `airframe_si`.
    pub parameter_box: &'a ParameterBox,
    /// Seed of the random interior points.
    pub seed: u64,
    /// Area of the nominal truth (deg²/s), written beside as `nominal_truth.json`.
    pub nominal_area_deg2_per_s: f64,
    /// The robust area as a fraction of the nominal one.
    pub fraction_of_nominal: f64,
    /// True when the robust set touches the pitch-rate edge of the grid (its area is then a
    /// lower bound).
    pub reaches_rate_edge: bool,
    /// The robust area after 1, 2, … samples (vertices, centre, random).
    pub convergence: &'a [ConvergenceRow],
    /// Every sample's own truth.
    pub samples: &'a [SampleReport],
    /// Wall-clock time of the robust computation (s).
    pub time_s: f64,
}

/// The equilibrium in degrees.
#[derive(Debug, Serialize)]
pub struct EquilibriumDeg {
    /// Pitch (deg).
    pub q_a: f64,
    /// Hip angle (deg).
    pub q_h: f64,
}

/// The integrator settings, as reported.
#[derive(Debug, Serialize)]
pub struct IntegratorReport {
    /// Method.
    pub method: &'static str,
    /// Relative tolerance.
    pub rel_tol: f64,
    /// Absolute tolerance.
    pub abs_tol: f64,
    /// Settle box half-width in pitch (deg).
    pub settle_angle_deg: f64,
    /// Settle box half-width in rate (deg/s).
    pub settle_rate_deg_s: f64,
    /// Time budget per trajectory (s).
    pub max_time_s: f64,
}

impl IntegratorReport {
    fn new(s: &SimSettings) -> Self {
        Self {
            method: "Dormand-Prince 5(4), error-controlled, events bisected on the continuous extension",
            rel_tol: s.rel_tol,
            abs_tol: s.abs_tol,
            settle_angle_deg: s.settle_angle_rad / RAD_PER_DEG,
            settle_rate_deg_s: s.settle_rate_rad_s / RAD_PER_DEG,
            max_time_s: s.max_time_s,
        }
    }
}

/// The JSON report of a truth.
pub fn to_json(truth: &Truth, sim: &SimSettings) -> String {
    // Serialising plain numbers and strings cannot fail.
    serde_json::to_string_pretty(&report_of(truth, sim)).unwrap_or_default()
}

/// The JSON report of a robust truth: the robust set's report with its `robust` part.
pub fn to_json_robust(r: &RobustTruth, sim: &SimSettings) -> String {
    let report = TruthReport {
        robust: Some(RobustReport {
            meaning: "states that perch at every parameter sample (vertices, centre, seeded interior points); exact at the samples only",
            parameter_box: &r.parameter_box,
            seed: r.seed,
            nominal_area_deg2_per_s: r.nominal_area_deg2_per_s,
            fraction_of_nominal: r.area() / r.nominal_area_deg2_per_s.max(f64::MIN_POSITIVE),
            reaches_rate_edge: r.reaches_rate_edge,
            convergence: &r.convergence,
            samples: &r.samples,
            time_s: r.time_s,
        }),
        ..report_of(r.truth(), sim)
    };
    serde_json::to_string_pretty(&report).unwrap_or_default()
}

fn report_of<'a>(truth: &'a Truth, sim: &SimSettings) -> TruthReport<'a> {
    let eq = &truth.equilibrium;
    TruthReport {
        schema: "perch.truth.v1",
        area_deg2_per_s: truth.area_deg2_per_s,
        converged: truth.converged,
        equilibrium_deg: EquilibriumDeg {
            q_a: eq.q_a_rad / RAD_PER_DEG,
            q_h: eq.q_h_rad / RAD_PER_DEG,
        },
        jacobian: eq.jacobian,
        jacobian_eigenvalues: eq.eigenvalues.map(|(re, im)| [re, im]),
        kinematic_limit_deg: truth.airframe.kinematic_limit_rad() / RAD_PER_DEG,
        boundary: &truth.boundary,
        grid: &truth.grid,
        refinement: &truth.levels,
        backward_check: &truth.backward_check,
        trajectories: truth.simulated,
        undecided: truth.undecided,
        integrator: IntegratorReport::new(sim),
        timings: &truth.timings,
        airframe_si: &truth.airframe,
        robust: None,
    }
}

/// `labels.csv`: every quadtree leaf's centre and label.
pub fn to_csv(truth: &Truth) -> String {
    let mut out = String::with_capacity(truth.cells.len() * 32);
    out.push_str("q_a_deg,q_a_dot_deg_s,label\n");
    for c in &truth.cells {
        let (q, r) = truth.grid.centre(c.level, c.i, c.j);
        let _ = writeln!(out, "{q:.6},{r:.6},{}", c.label.label());
    }
    out
}

/// The files of `perch truth`, in the order [`write_all`] writes them.
pub const FILES: &[&str] = &["phase.png", "phase.svg", "labels.csv", "truth.json"];

/// The files of `perch truth --uncertain`, in the order [`write_all_robust`] writes them:
/// [`FILES`] of the robust set, then the nominal truth's `labels.csv` and `truth.json`.
pub const ROBUST_FILES: &[&str] = &[
    "phase.png",
    "phase.svg",
    "labels.csv",
    "truth.json",
    "nominal_labels.csv",
    "nominal_truth.json",
];

/// Writes all outputs, each file `name` of [`FILES`] to `path_of(name)`.
pub fn write_all(
    truth: &Truth,
    sim: &SimSettings,
    path_of: &dyn Fn(&str) -> PathBuf,
) -> Result<(), String> {
    let json = to_json(truth, sim);
    let csv = to_csv(truth);
    super::plot::write_phase(truth, &path_of("phase.png"), &path_of("phase.svg"))
        .map_err(|e| e.to_string())?;
    write_atomic(&path_of("labels.csv"), csv.as_bytes()).map_err(|e| format!("labels.csv: {e}"))?;
    write_atomic(&path_of("truth.json"), json.as_bytes())
        .map_err(|e| format!("truth.json: {e}"))?;
    Ok(())
}

/// Writes all outputs of a robust truth, each file `name` of [`ROBUST_FILES`] to
/// `path_of(name)`: the phase portrait shows the nominal and the robust ROA.
pub fn write_all_robust(
    nominal: &Truth,
    robust: &RobustTruth,
    sim: &SimSettings,
    path_of: &dyn Fn(&str) -> PathBuf,
) -> Result<(), String> {
    super::plot::write_phase_robust(
        nominal,
        robust,
        &path_of("phase.png"),
        &path_of("phase.svg"),
    )
    .map_err(|e| e.to_string())?;
    let files = [
        ("labels.csv", to_csv(robust.truth())),
        ("truth.json", to_json_robust(robust, sim)),
        ("nominal_labels.csv", to_csv(nominal)),
        ("nominal_truth.json", to_json(nominal, sim)),
    ];
    for (name, text) in files {
        write_atomic(&path_of(name), text.as_bytes()).map_err(|e| format!("{name}: {e}"))?;
    }
    Ok(())
}
