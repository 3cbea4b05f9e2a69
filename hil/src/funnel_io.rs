//! Funnel artifacts in SITL: the error of reading and writing them, and the conservative
//! hand-built test funnel for campaigns without a certified one.
//!
//! Reading and writing go through `perch_shared::funnel::file`, the one artifact I/O path of
//! the workspace: the encoding is picked by the file's magic bytes, never by its extension, and
//! files are written atomically. This module never reads or writes a funnel file by itself.
//!
//! The test funnel is a rotated ellipse `V(z) = z₁² + 2ρ z₁z₂ + z₂²` plus the exact nose
//! barrier `q_A ≥ 90°` (a `perch_shared::funnel::example` ellipse), shrunk until the true
//! simulation perches from every grid state inside it *and* from every corner of a margin box
//! around each of those states. It is labelled `sitl-test-uncertified`: it proves nothing and
//! exists only so that the soundness assertion (zero GO & failed) can be tested against the
//! truth without a certified funnel.

use perch_shared::funnel::example::{self, Ellipse};
use perch_shared::funnel::file::FileError;
use perch_shared::funnel::{Funnel, FunnelError};
use perch_shared::model::{Airframe, RAD_PER_DEG};

use crate::error::Exit;
use crate::truth::TouchdownTruth;

/// Errors loading or writing a funnel, or building the test funnel.
#[derive(Debug, thiserror::Error)]
pub enum FunnelIoError {
    /// Reading, validating or writing a funnel file.
    #[error(transparent)]
    File(#[from] FileError),
    /// Building the test funnel failed.
    #[error("test funnel: {0}")]
    Build(String),
}

/// Model identifier of the test funnel.
pub const TEST_FUNNEL_MODEL_ID: &str = "sitl-test-uncertified";

/// Shape and safety margins of the test funnel. Defaults are documented per field; the shape
/// defaults were chosen by a search over centre, radii and ρ (4 × 4 × 4 × 4 candidates) for the
/// largest share of truly safe states whose firmware prediction box (±1.6°, ±11°/s) fits
/// inside, against the nominal airframe's truth: about 54 % of the true region is inside.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TestFunnelSpec {
    /// Centre offset from the perched equilibrium angle (deg). Default +3.
    pub centre_offset_deg: f64,
    /// Centre rate (deg/s). Default −35: the true region reaches much further into negative
    /// rates (the nose barrier only bites while q̇_A ≤ 0) than into positive ones.
    pub centre_rate_deg_s: f64,
    /// Initial half-axis scale in q_A (deg). Default 6.
    pub radius_deg: f64,
    /// Initial half-axis scale in q̇_A (deg/s). Default 70.
    pub radius_deg_s: f64,
    /// Correlation ρ of the ellipse in normalised coordinates (|ρ| < 1). Default 0.5: the
    /// true region is slanted (higher pitch needs lower rate).
    pub rho: f64,
    /// Margin box half-width in q_A (deg) that must be safe around every funnel state.
    /// Default 0.5, more than twice the grid spacing at the default grid: the check says
    /// nothing about states between grid points, the margin does.
    pub margin_deg: f64,
    /// Margin box half-width in q̇_A (deg/s). Default 5 (more than twice the grid spacing).
    pub margin_deg_s: f64,
    /// Grid points per axis of the soundness check. Default 41.
    pub grid: u32,
    /// Shrink factor per failed check. Default 0.9.
    pub shrink: f64,
    /// Give up after this many shrinks. Default 40.
    pub max_shrinks: u32,
}

impl Default for TestFunnelSpec {
    fn default() -> Self {
        Self {
            centre_offset_deg: 3.0,
            centre_rate_deg_s: -35.0,
            radius_deg: 6.0,
            radius_deg_s: 70.0,
            rho: 0.5,
            margin_deg: 0.5,
            margin_deg_s: 5.0,
            grid: 41,
            shrink: 0.9,
            max_shrinks: 40,
        }
    }
}

/// How the test funnel came out.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TestFunnelReport {
    /// Final scale applied to the radii.
    pub scale: f64,
    /// Shrinks needed.
    pub shrinks: u32,
    /// Grid states inside the final funnel that were checked.
    pub states_checked: u32,
    /// Simulations run in the last (passing) check.
    pub simulations: u32,
}

/// Name of the test funnel's one post-hoc check: how it was made.
pub const TEST_FUNNEL_CHECK: &str = "sitl-truth-grid-with-margin";

/// The test funnel at a given scale (no soundness check).
pub fn test_funnel_at_scale(
    airframe: &Airframe,
    equilibrium_q_rad: f64,
    spec: &TestFunnelSpec,
    scale: f64,
) -> Result<Funnel, FunnelIoError> {
    let build = |e: FunnelError| FunnelIoError::Build(format!("{e:?}"));
    let centre = [
        equilibrium_q_rad + spec.centre_offset_deg * RAD_PER_DEG,
        spec.centre_rate_deg_s * RAD_PER_DEG,
    ];
    let scaling = [
        spec.radius_deg * scale * RAD_PER_DEG,
        spec.radius_deg_s * scale * RAD_PER_DEG,
    ];
    let data = example::ellipse(&Ellipse {
        model_id: TEST_FUNNEL_MODEL_ID,
        airframe: *airframe,
        centre,
        scaling,
        weight: 1.0,
        rho: spec.rho,
        nose_offset: Ellipse::exact_nose_offset(centre[0], scaling[0]),
        check: TEST_FUNNEL_CHECK,
    })
    .map_err(build)?;
    Funnel::new(data).map_err(build)
}

/// Bounding box of a funnel's inside, found on a grid over `window` (SI), or None if no grid
/// point is inside. Returned as `[[q_lo, q_hi], [qd_lo, qd_hi]]` (SI).
pub fn bounding_box(funnel: &Funnel, window: [[f64; 2]; 2], n: u32) -> Option<[[f64; 2]; 2]> {
    let mut bb: Option<[[f64; 2]; 2]> = None;
    let n = n.max(2);
    for i in 0..n {
        let q = window[0][0] + (window[0][1] - window[0][0]) * f64::from(i) / f64::from(n - 1);
        for j in 0..n {
            let qd = window[1][0] + (window[1][1] - window[1][0]) * f64::from(j) / f64::from(n - 1);
            if funnel.inside([q, qd]) {
                let b = bb.get_or_insert([[q, q], [qd, qd]]);
                b[0][0] = b[0][0].min(q);
                b[0][1] = b[0][1].max(q);
                b[1][0] = b[1][0].min(qd);
                b[1][1] = b[1][1].max(qd);
            }
        }
    }
    bb
}

/// Builds the test funnel: the largest scale (from 1, shrinking) at which every grid state
/// inside, and every corner of its margin box, perches under the true dynamics.
pub fn build_test_funnel(
    airframe: &Airframe,
    equilibrium_q_rad: f64,
    truth: &dyn TouchdownTruth,
    spec: &TestFunnelSpec,
) -> Result<(Funnel, TestFunnelReport), FunnelIoError> {
    let valid = spec.rho.abs() < 1.0 && spec.shrink > 0.0 && spec.shrink < 1.0 && spec.grid >= 5;
    if !valid {
        return Err(FunnelIoError::Build(
            "need |rho| < 1, 0 < shrink < 1, grid >= 5".into(),
        ));
    }
    let margin = [
        spec.margin_deg * RAD_PER_DEG,
        spec.margin_deg_s * RAD_PER_DEG,
    ];
    let mut scale = 1.0;
    for shrinks in 0..=spec.max_shrinks {
        let funnel = test_funnel_at_scale(airframe, equilibrium_q_rad, spec, scale)?;
        // The ellipse lies within centre ± D·(1/√(1−ρ²)) on each axis.
        let data = funnel.data();
        let reach = 1.0 / (1.0 - spec.rho * spec.rho).sqrt();
        let window = [
            [
                data.equilibrium[0] - reach * data.scaling[0],
                data.equilibrium[0] + reach * data.scaling[0],
            ],
            [
                data.equilibrium[1] - reach * data.scaling[1],
                data.equilibrium[1] + reach * data.scaling[1],
            ],
        ];
        let mut states = 0u32;
        let mut sims = 0u32;
        let mut sound = true;
        'grid: for i in 0..spec.grid {
            for j in 0..spec.grid {
                let t = |k: u32| f64::from(k) / f64::from(spec.grid - 1);
                let x = [
                    window[0][0] + (window[0][1] - window[0][0]) * t(i),
                    window[1][0] + (window[1][1] - window[1][0]) * t(j),
                ];
                if !funnel.inside(x) {
                    continue;
                }
                states += 1;
                for (sq, sd) in [
                    (0.0, 0.0),
                    (-1.0, -1.0),
                    (-1.0, 1.0),
                    (1.0, -1.0),
                    (1.0, 1.0),
                ] {
                    let probe = [x[0] + sq * margin[0], x[1] + sd * margin[1]];
                    sims += 1;
                    if !truth.simulate(probe, &mut |_, _| {}).perched {
                        sound = false;
                        break 'grid;
                    }
                }
            }
        }
        if sound && states > 0 {
            return Ok((
                funnel,
                TestFunnelReport {
                    scale,
                    shrinks,
                    states_checked: states,
                    simulations: sims,
                },
            ));
        }
        scale *= spec.shrink;
    }
    Err(FunnelIoError::Build(format!(
        "no sound test funnel after {} shrinks (scale {scale:.3})",
        spec.max_shrinks
    )))
}

impl Exit for FunnelIoError {
    /// A funnel that cannot be read, built or used is always the user's input.
    fn is_input(&self) -> bool {
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::truth::{SharedSimTruth, TrueOutcome};

    /// A made-up truth: perched inside a disc around (95°, −20°/s) of radius 8 in (deg, deg/s/10).
    struct Disc;
    impl TouchdownTruth for Disc {
        fn simulate(&self, x: [f64; 2], _: &mut dyn FnMut(f64, [f64; 2])) -> TrueOutcome {
            let dq = x[0] / RAD_PER_DEG - 95.0;
            let dv = (x[1] / RAD_PER_DEG + 20.0) / 10.0;
            let perched = dq * dq + dv * dv <= 64.0;
            TrueOutcome {
                perched,
                label: if perched {
                    perch_shared::sim::Fate::Success
                } else {
                    perch_shared::sim::Fate::Failed(perch_shared::model::Constraint::Tail)
                },
                time_s: 1.0,
            }
        }
    }

    #[test]
    fn test_funnel_shrinks_until_sound_against_the_given_truth() {
        let af = Airframe::nominal();
        let spec = TestFunnelSpec {
            grid: 21,
            ..TestFunnelSpec::default()
        };
        let (f, report) = build_test_funnel(&af, 93.0 * RAD_PER_DEG, &Disc, &spec).unwrap();
        assert!(report.states_checked > 10);
        // independent check on a finer grid, with the margins
        let bb = bounding_box(
            &f,
            [[80.0 * RAD_PER_DEG, 110.0 * RAD_PER_DEG], [-3.0, 3.0]],
            101,
        )
        .unwrap();
        for i in 0..=60 {
            for j in 0..=60 {
                let x = [
                    bb[0][0] + (bb[0][1] - bb[0][0]) * f64::from(i) / 60.0,
                    bb[1][0] + (bb[1][1] - bb[1][0]) * f64::from(j) / 60.0,
                ];
                if f.inside(x) {
                    assert!(Disc.simulate(x, &mut |_, _| {}).perched, "unsound at {x:?}");
                    assert!(x[0] >= 90.0 * RAD_PER_DEG - 1e-12);
                }
            }
        }
    }

    #[test]
    fn funnels_round_trip_through_both_encodings() {
        use perch_shared::funnel::file::{self, Encoding};
        let af = Airframe::nominal();
        let f =
            test_funnel_at_scale(&af, 93.4 * RAD_PER_DEG, &TestFunnelSpec::default(), 0.5).unwrap();
        let dir = tempfile::tempdir().unwrap();
        for (name, encoding) in [("f.json", Encoding::Json), ("f.bin", Encoding::Binary)] {
            let p = dir.path().join(name);
            file::save(&p, &f, encoding).unwrap();
            let g = file::load(&p).unwrap().funnel;
            assert_eq!(f, g, "{name}");
        }
        std::fs::write(dir.path().join("bad.json"), b"{").unwrap();
        assert!(matches!(
            file::load(&dir.path().join("bad.json")),
            Err(FileError::Refused {
                encoding: Encoding::Json,
                ..
            })
        ));
        let mut bin = file::encode_binary(&f).unwrap();
        let last = bin.len() - 1;
        bin[last] ^= 1;
        std::fs::write(dir.path().join("bad.bin"), &bin).unwrap();
        assert!(matches!(
            file::load(&dir.path().join("bad.bin")),
            Err(FileError::Refused {
                encoding: Encoding::Binary,
                ..
            })
        ));
        assert!(matches!(
            file::load(&dir.path().join("missing")),
            Err(FileError::Io { .. })
        ));
    }

    #[test]
    fn test_funnel_is_sound_against_the_shared_simulator() {
        let af = Airframe::nominal();
        let truth = SharedSimTruth::new(af).unwrap();
        let eq = truth.equilibrium().q_a_rad;
        let (_, report) = build_test_funnel(&af, eq, &truth, &TestFunnelSpec::default()).unwrap();
        eprintln!("test funnel: {report:?}");
        assert!(report.states_checked > 50, "{report:?}");
        assert!(report.scale > 0.2, "the test funnel collapsed: {report:?}");
    }
}
