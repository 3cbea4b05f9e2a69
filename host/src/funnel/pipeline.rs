//! `perch funnel` end to end: truth → scaling and region → barriers → Taylor model →
//! Algorithms 1 and 2 → validation on the true dynamics → the artifact.
//!
//! The truth is computed first because it is the referee: it fixes the region of interest
//! and the normalisation, decides which constraints bound the region, and every candidate
//! funnel is checked against it. A candidate whose checks fail has its level shrunk until
//! they pass; nothing unvalidated reaches the artifact, and a failed step writes nothing.
//!
//! Orchestration only: the referee is [`super::validation`], the artifact is assembled by
//! [`super::artifact`], and Algorithms 1 and 2 are [`crate::roa`]'s.

use std::time::Instant;

use perch_shared::coords::{Coordinates, StateMap};
use perch_shared::funnel::Funnel;
use perch_shared::model::{Airframe, Constraint, ParameterBox, RAD_PER_DEG};
use serde::Serialize;

use super::artifact::ArtifactError;
use super::barrier::{self, Barrier, BarrierSettings, MarginGrids, Region};
use super::certify::Candidate;
use super::proved::{self, NotProved, ProofSummary, Proved, prove_certified};
use super::taylor::{self, Scaling};
use super::validation::Validation;
use crate::poly::Poly;
use crate::roa::{AlgorithmError, AlgorithmResult, AlgorithmSettings};
use crate::truth::robust::RobustTruth;
use crate::truth::{self, CellLabel, Truth, TruthSettings};

/// Stack of the thread each pipeline runs on (reserved, not committed, memory).
pub const PIPELINE_STACK_BYTES: usize = 64 << 20;

/// A rayon pool whose workers have the pipeline's stack, for running many designs at once
/// (as many threads as the global pool: `RAYON_NUM_THREADS` or the cores).
pub fn pipeline_pool() -> Result<rayon::ThreadPool, PipelineError> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(rayon::current_num_threads())
        .stack_size(PIPELINE_STACK_BYTES)
        .thread_name(|i| format!("perch-design-{i}"))
        .build()
        .map_err(|e| PipelineError::Thread(e.to_string()))
}

/// Below this fraction of the true area, a proved polynomial funnel is compared with the
/// quadratic core ([`super::quadratic`]) and the larger is F.
const CORE_TRY_COVERAGE: f64 = 0.25;

/// Settings of the whole pipeline.
#[derive(Debug, Clone)]
pub struct FunnelSettings {
    /// Taylor order of the polynomial dynamics (default 3).
    pub taylor_order: u32,
    /// Barrier fitting.
    pub barriers: BarrierSettings,
    /// Algorithms 1 and 2.
    pub algorithm: AlgorithmSettings,
    /// The truth.
    pub truth: TruthSettings,
    /// Points per axis of the validation and area grid (default 300).
    pub validation_grid: usize,
    /// Padding of the region of interest around the true ROA, as a fraction of its extent
    /// (default 0.15).
    pub region_padding: f64,
    /// The coordinates the certificate is computed in (default: both, keeping the larger
    /// validated funnel; see [`CoordinateChoice`]).
    pub coordinates: CoordinateChoice,
    /// Uncertain parameters around the airframe (default: none). With a box, the funnel is
    /// synthesised for the box's centre and proved for every parameter value of the box.
    pub parameter_box: ParameterBox,
    /// How finely the proof's level search refines a proved level (default: 3 bisections to
    /// 0.5 %).
    pub proof_search: proved::LevelSearch,
    /// The proved basin around the proved funnel (default: on; `None` skips it).
    pub basin: Option<crate::basin::BasinSettings>,
    /// Where no polynomial funnel fits or is proved, the quadratic core of the linearisation
    /// stands for F ([`super::quadratic`]).
    pub quadratic_core: bool,
}

/// The coordinates to certify in.
///
/// Neither wins everywhere. In the pitch q_A the region is compact and a quartic V covers the
/// nominal ROA well, but the dynamics have a branch point at the straight leg, so where an
/// airframe's ROA reaches toward it (the 200 g one) the Taylor model is wrong and validation
/// must cut the funnel down. In the leg angle φ the model is right everywhere, but the same
/// corner is stretched (φ̇ = G q̇ with |G| growing like 1/sin φ) into a lobe a quartic V follows
/// less well. `Both` certifies in each (in parallel) and keeps the larger validated funnel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
pub enum CoordinateChoice {
    /// The pitch and its rate.
    Pitch,
    /// The leg angle and its rate.
    Leg,
    /// Both; the larger validated funnel wins.
    Both,
    /// The leg angle, then the pitch only where the leg angle's validated funnel covers less
    /// than [`LEG_FIRST_COVERAGE`] of the true ROA and the true ROA comes within
    /// [`LEG_FIRST_REACH_DEG`] of the straight leg (or the leg angle failed); the larger
    /// wins. One run after the other: for sweeps, whose designs already fill the cores.
    LegFirst,
}

/// The coverage of the true ROA by the leg angle's validated funnel above which
/// [`CoordinateChoice::LegFirst`] does not try the pitch. At 0.7, on the README's 20 × 20
/// stiffness × damping grid, the designs whose pitch run it skipped lost up to 9 % against
/// `Both` (every loss of 3 % or more but one at coverage 0.70–0.76), and Table I 15 % (leg
/// angle 850.3 against pitch 998.5 deg²/s at coverage 0.737); at 0.8 all of those but one
/// try the pitch (`docs/funnel.md`).
pub const LEG_FIRST_COVERAGE: f64 = 0.8;

/// How near (deg of pitch) the true ROA must come to the straight-leg limit for
/// [`CoordinateChoice::LegFirst`] to try the pitch after a leg-angle funnel below
/// [`LEG_FIRST_COVERAGE`]. Away from the straight leg the two coordinates are a smooth change
/// of variables of each other, and the difference between them is the corner near the
/// straight leg (the branch point of the pitch form, the stretched lobe of the leg angle's).
/// Measured on an 8 × 8 stiffness × damping grid over the README sweep's ranges (`fast`
/// settings, each design certified in both coordinates): of the 26 designs whose ROA stays
/// 2.5° or more from the straight leg, the pitch gave at most 3 % more than the leg angle on
/// all but one (+11 %, 416 against 376 deg²/s); every other pitch win above 3 % (+5 % to
/// +74 %, 13 designs) came within 1.5° (`docs/funnel.md`).
pub const LEG_FIRST_REACH_DEG: f64 = 2.5;

/// How far (deg of pitch) the true ROA's successful cell centres stay from the straight-leg
/// limit.
pub fn straight_leg_gap_deg(t: &Truth) -> f64 {
    let reach = t
        .cells
        .iter()
        .filter(|c| c.label == CellLabel::Success)
        .map(|c| t.grid.centre(c.level, c.i, c.j).0)
        .fold(f64::NEG_INFINITY, f64::max);
    t.airframe.kinematic_limit_rad() / RAD_PER_DEG - reach
}

impl CoordinateChoice {
    fn candidates(self) -> &'static [Coordinates] {
        match self {
            Self::Pitch => &[Coordinates::Pitch],
            Self::Leg => &[Coordinates::LegAngle],
            Self::Both => &[Coordinates::Pitch, Coordinates::LegAngle],
            Self::LegFirst => &[Coordinates::LegAngle, Coordinates::Pitch],
        }
    }
}

impl Default for FunnelSettings {
    fn default() -> Self {
        Self {
            taylor_order: 3,
            barriers: BarrierSettings::default(),
            algorithm: AlgorithmSettings {
                multiplier_extra_degree: 0,
                max_iterations: 40,
                ..AlgorithmSettings::default()
            },
            truth: TruthSettings::default(),
            validation_grid: 300,
            region_padding: 0.15,
            coordinates: CoordinateChoice::Both,
            parameter_box: ParameterBox::exact(),
            proof_search: proved::LevelSearch::default(),
            basin: Some(crate::basin::BasinSettings::default()),
            quadratic_core: true,
        }
    }
}

/// Why no funnel was produced.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// The truth failed.
    #[error("truth: {0}")]
    Truth(#[from] truth::TruthError),
    /// A barrier fit failed.
    #[error("barriers: {0}")]
    Barrier(#[from] barrier::BarrierError),
    /// The Taylor expansion failed.
    #[error("taylor: {0}")]
    Taylor(#[from] taylor::TaylorError),
    /// An SOS step failed.
    #[error("{0}")]
    Algorithm(#[from] AlgorithmError),
    /// The coordinates cannot be built for the airframe.
    #[error("coordinates: {0}")]
    Coordinates(perch_shared::model::ModelError),
    /// No iterate survived validation.
    #[error("no certified iterate survived validation on the true dynamics")]
    NoValidIterate,
    /// The artifact could not be built.
    #[error("artifact: {0}")]
    Artifact(#[from] ArtifactError),
    /// The proof on the true dynamics failed at every level tried.
    #[error("{0}")]
    NotProved(#[from] NotProved),
    /// The robust true ROA could not be computed.
    #[error("robust truth: {0}")]
    RobustTruth(String),
    /// The parameter box cannot be certified in the coordinates asked for.
    /// The rest state admits no funnel at all (unstable, or a margin violated there).
    #[error("{0}")]
    RestState(#[from] super::quadratic::RestStateError),
    /// No polynomial funnel fitted, and the quadratic core failed too.
    #[error("{0}")]
    Core(String),
    /// The pipeline's thread could not be started.
    #[error("cannot start the pipeline's thread: {0}")]
    Thread(String),
    #[error(
        "{0} is uncertain: the leg angle's coordinate map depends on it, so a box of it can be certified only in the pitch (--coordinates pitch)"
    )]
    GeometryInLegAngle(&'static str),
}

/// Wall-clock time per phase (s).
#[derive(Debug, Clone, Default, Serialize)]
pub struct PhaseTimes {
    /// The truth.
    pub truth_s: f64,
    /// Barrier fits.
    pub barriers_s: f64,
    /// Taylor expansion.
    pub taylor_s: f64,
    /// Algorithms 1 and 2.
    pub sos_s: f64,
    /// Validation on the true dynamics.
    pub validation_s: f64,
}

/// Everything `perch funnel` produced.
#[derive(Debug, Clone)]
pub struct FunnelOutcome {
    /// The artifact.
    pub funnel: Funnel,
    /// The truth it was judged against.
    pub truth: Truth,
    /// The barriers (nose first).
    pub barriers: Vec<Barrier>,
    /// Scaling and equilibrium.
    pub scaling: Scaling,
    /// Region of interest.
    pub region: Region,
    /// The polynomial dynamics (in z).
    pub dynamics: [Poly; 2],
    /// The algorithm's record.
    pub algorithm: AlgorithmResult,
    /// Index of the chosen iterate.
    pub chosen: usize,
    /// Validation of the chosen iterate.
    pub validation: Validation,
    /// Certified area per iterate after validation (deg²/s); None where validation was
    /// skipped because a validated iterate already beat the iterate's unvalidated area.
    pub iterate_areas: Vec<Option<f64>>,
    /// Time per phase (the truth, then the phases of the chosen coordinates' run).
    pub times: PhaseTimes,
    /// Every coordinate system tried: its validated area (deg²/s), or why it gave none.
    pub tried: Vec<(Coordinates, Result<f64, String>)>,
    /// The proof on the true dynamics of the written funnel.
    pub proof: ProofSummary,
    /// With a parameter box: the robust true ROA (states that perch at every sampled
    /// parameter value) and the funnel's coverage of it.
    pub robust: Option<RobustCoverage>,
    /// The proved basin's synthesis, or why none was built (`None`: not asked for).
    pub basin: Option<Result<crate::basin::BasinOutcome, crate::basin::BasinError>>,
    /// Why no polynomial funnel was written, when F is the quadratic core
    /// ([`super::quadratic`]); `None` for a polynomial funnel.
    pub core: Option<String>,
}

/// A robust funnel against the robust true ROA.
#[derive(Debug, Clone)]
pub struct RobustCoverage {
    /// The robust true ROA.
    pub truth: RobustTruth,
    /// Area of the funnel ∩ the robust true ROA (deg²/s, the proof's membership grid).
    pub inside_deg2_s: f64,
    /// `inside_deg2_s` over the robust true area.
    pub coverage: f64,
}

/// The constraints that bound the true ROA (and so get a barrier), besides the exact nose:
/// those that label some stretch of the truth's boundary. A constraint that bounds no part
/// of the ROA is satisfied on all of it, which `constraints_left_out_hold_on_the_roa` tests.
pub fn bounding_constraints(t: &Truth) -> Vec<Constraint> {
    Constraint::ALL
        .into_iter()
        .filter(|c| {
            *c != Constraint::Nose
                && t.boundary
                    .iter()
                    .any(|b| b.constraint.constraint() == Some(*c) && b.share > 0.0)
        })
        .collect()
}

/// The region of interest stops this far short of the straight-leg limit (deg): there the
/// forces vary like 1/sin φ and no fixed grid can vouch for a fitted barrier.
pub const LIMIT_CLEARANCE_DEG: f64 = 0.25;

/// The true ROA's extent: the pitch and rate ranges (deg, deg/s) of its successful cell
/// centres.
fn roa_extent(t: &Truth) -> ((f64, f64), (f64, f64)) {
    let (mut ql, mut qh, mut rl, mut rh) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for c in t.cells.iter().filter(|c| c.label == CellLabel::Success) {
        let (q, r) = t.grid.centre(c.level, c.i, c.j);
        ql = ql.min(q);
        qh = qh.max(q);
        rl = rl.min(r);
        rh = rh.max(r);
    }
    ((ql, qh), (rl, rh))
}

/// Region of interest, in x, from the true ROA's extent padded by `padding` of it: the same
/// in every coordinate system, so the barriers' margin grids are computed on it once.
pub fn region_of(t: &Truth, padding: f64) -> Region {
    let ((ql, qh), (rl, rh)) = roa_extent(t);
    let limit = t.airframe.kinematic_limit_rad() / RAD_PER_DEG;
    let (pq, pr) = (padding * (qh - ql), padding * (rh - rl));
    Region {
        q_a_deg: (t.grid.q_a_deg.0, (qh + pq).min(limit - LIMIT_CLEARANCE_DEG)),
        q_a_dot_deg_s: (rl - pr, rh + pr),
    }
}

/// Normalisation in the coordinates y of `map` from the true ROA's extent; y0 is the
/// equilibrium.
pub fn scaling_of(t: &Truth, map: StateMap) -> Scaling {
    let ((ql, qh), (rl, rh)) = roa_extent(t);
    let y0 = map
        .forward([t.equilibrium.q_a_rad, 0.0])
        .unwrap_or([t.equilibrium.q_a_rad, 0.0]);
    // Normalised coordinates keep the programs well conditioned (`docs/sos-notes.md`).
    // D is the ROA's half-extent in x carried through the map's slope at the equilibrium,
    // |dφ/dq_A| = 4.11 (nominal) for the leg angle: near the equilibrium z is then the same in
    // either coordinates. (The ROA's own extent in φ̇ is no measure: its corner near the
    // straight leg stretches to 1500°/s and would squash the rest of the region into
    // |z₂| < 0.3; measured, that cost the 200 g funnel 12 points of coverage.)
    let slope = map
        .push_forward([t.equilibrium.q_a_rad, 0.0], [1.0, 0.0])
        .map_or(1.0, |v| v[0].abs());
    let d = [
        slope * 0.5 * (qh - ql) * RAD_PER_DEG,
        slope * 0.5 * (rh - rl) * RAD_PER_DEG,
    ];
    Scaling { map, x0: y0, d }
}

/// [`region_of`] and [`scaling_of`] together.
pub fn region_and_scaling(t: &Truth, padding: f64, map: StateMap) -> (Region, Scaling) {
    (region_of(t, padding), scaling_of(t, map))
}

/// Points per axis of the grid that measures the area of each iterate for the stopping rule.
pub(super) const AREA_GRID: usize = 120;

/// Runs the whole pipeline for one airframe.
pub fn generate(
    af: &Airframe,
    settings: &FunnelSettings,
    progress: truth::Progress<'_>,
) -> Result<FunnelOutcome, PipelineError> {
    generate_noting_truth(af, settings, progress).map_err(|failed| failed.error)
}

/// A design for which the pipeline wrote no funnel: why, and its true area (deg²/s) when the
/// truth was computed before the later phase failed (a sweep's failed row reports it, without
/// a second truth).
#[derive(Debug, thiserror::Error)]
#[error("{error}")]
pub struct Failed {
    /// Why no funnel was written.
    pub error: PipelineError,
    /// The true area, if the truth was computed.
    pub true_area_deg2_s: Option<f64>,
}

impl From<PipelineError> for Failed {
    fn from(error: PipelineError) -> Self {
        Self {
            error,
            true_area_deg2_s: None,
        }
    }
}

/// [`generate`], with the true area also when a phase after the truth failed.
pub fn generate_noting_truth(
    af: &Airframe,
    settings: &FunnelSettings,
    progress: truth::Progress<'_>,
) -> Result<FunnelOutcome, Failed> {
    // A funnel with its basin storage is about 50 KiB inline (`shared::basin::MAX_BASIN_CELLS`),
    // and the proof and the basin pass a few of them down their frames, past a test thread's
    // 2 MiB: the pipeline runs on a thread of its own with a deep stack. Not from a rayon
    // worker, which must not block on a thread whose rayon work its pool would then run (a
    // sweep's designs: their pool has workers of this stack instead, `pipeline_pool`).
    if rayon::current_thread_index().is_some() {
        return run(af, settings, progress);
    }
    std::thread::scope(|scope| {
        let worker = std::thread::Builder::new()
            .name("perch-pipeline".into())
            .stack_size(PIPELINE_STACK_BYTES)
            .spawn_scoped(scope, || run(af, settings, progress));
        match worker {
            Ok(handle) => handle
                .join()
                .unwrap_or_else(|panic| std::panic::resume_unwind(panic)),
            Err(e) => Err(PipelineError::Thread(e.to_string()).into()),
        }
    })
}

/// The chain: the truth, a candidate per coordinate system, the largest proved (or the
/// quadratic core), then the artifact, assembled once.
fn run(
    af: &Airframe,
    settings: &FunnelSettings,
    progress: truth::Progress<'_>,
) -> Result<FunnelOutcome, Failed> {
    let parameter_box = &settings.parameter_box;
    // A robust funnel is synthesised for the box's centre, which the artifact's header names.
    let centre;
    let af = if parameter_box.is_exact() {
        af
    } else {
        centre = parameter_box.centre(af);
        &centre
    };
    let candidates = coordinate_candidates(settings.coordinates, parameter_box)?;
    let t0 = Instant::now();
    let t = truth::compute(af, &settings.truth, progress).map_err(PipelineError::from)?;
    let truth_s = t0.elapsed().as_secs_f64();
    let true_area_deg2_s = Some(t.area_deg2_per_s);
    let noting_truth = |error| Failed {
        error,
        true_area_deg2_s,
    };

    let runs = certify_each(af, &t, candidates, settings);
    let (tried, best) = largest(runs);
    // The polynomial funnel, proved; where none fits or none is proved, the quadratic core.
    let polynomial = best.and_then(|c| prove_certified(c, parameter_box, &settings.proof_search));
    let (proved, core) =
        choose_f(af, &t, candidates, settings, polynomial).map_err(noting_truth)?;
    super::assemble::assemble(*proved, t, truth_s, tried, core, settings).map_err(noting_truth)
}

/// Algorithm 2's funnel certified in each coordinate system of `candidates` (both in
/// parallel, or the leg angle first and the pitch only where it may win by much).
fn certify_each(
    af: &Airframe,
    t: &Truth,
    candidates: &[Coordinates],
    settings: &FunnelSettings,
) -> Vec<(Coordinates, Result<Candidate, PipelineError>)> {
    let parameter_box = &settings.parameter_box;
    // The region is the truth's (in x), the same in every coordinate system, and so are the
    // constraint margins on its grids: computed once, for every barrier fit of every run.
    let region = region_of(t, settings.region_padding);
    let margins = MarginGrids::new(
        &super::certify::barrier_airframes(af, parameter_box),
        &region,
        &settings.barriers,
    );
    let run = |c: Coordinates| -> Result<Candidate, PipelineError> {
        let map = StateMap::new(c, af).map_err(PipelineError::Coordinates)?;
        super::certify::certify(af, t, map, settings, &margins)
    };
    match candidates {
        [a, b] if settings.coordinates == CoordinateChoice::LegFirst => {
            let first = run(*a);
            let far_from_straight_leg = straight_leg_gap_deg(t) >= LEG_FIRST_REACH_DEG;
            let enough = first.as_ref().is_ok_and(|c| {
                far_from_straight_leg
                    || c.validation.area_deg2_per_s >= LEG_FIRST_COVERAGE * t.area_deg2_per_s
            });
            let mut runs = vec![(*a, first)];
            if !enough {
                runs.push((*b, run(*b)));
            }
            runs
        }
        [a, b] => {
            let (ra, rb) = rayon::join(|| run(*a), || run(*b));
            vec![(*a, ra), (*b, rb)]
        }
        cs => cs.iter().map(|c| (*c, run(*c))).collect(),
    }
}

/// Each coordinate system tried, with its validated area (deg²/s) or why it gave none.
pub(super) type Tried = Vec<(Coordinates, Result<f64, String>)>;

/// What each run gave (its validated area or its error), and the largest validated funnel;
/// if none, the first run's error.
fn largest(
    runs: Vec<(Coordinates, Result<Candidate, PipelineError>)>,
) -> (Tried, Result<Candidate, PipelineError>) {
    let tried = runs
        .iter()
        .map(|(c, r)| {
            (
                *c,
                r.as_ref()
                    .map(|x| x.validation.area_deg2_per_s)
                    .map_err(ToString::to_string),
            )
        })
        .collect();
    let mut best: Option<Candidate> = None;
    let mut first_error = None;
    for (_, r) in runs {
        match r {
            Ok(x) => {
                if best
                    .as_ref()
                    .is_none_or(|b| x.validation.area_deg2_per_s > b.validation.area_deg2_per_s)
                {
                    best = Some(x);
                }
            }
            Err(e) => {
                first_error.get_or_insert(e);
            }
        }
    }
    let best = best.ok_or_else(|| first_error.unwrap_or(PipelineError::NoValidIterate));
    (tried, best)
}

/// F: the proved polynomial funnel, or the quadratic core where none was proved (or it
/// covers less than [`CORE_TRY_COVERAGE`] and the core more), with why it is the core.
fn choose_f(
    af: &Airframe,
    t: &Truth,
    candidates: &[Coordinates],
    settings: &FunnelSettings,
    polynomial: Result<Box<Proved>, PipelineError>,
) -> Result<(Box<Proved>, Option<String>), PipelineError> {
    Ok(match polynomial {
        // A polynomial funnel that covers little (the barrier pinned near the rest state) may
        // be a poorer target for the basin than the core: the larger proved set is F.
        Ok(p)
            if settings.quadratic_core
                && p.proof.area_after_deg2_s < CORE_TRY_COVERAGE * t.area_deg2_per_s =>
        {
            let why = format!(
                "the polynomial funnel proved {:.1} deg²/s, {:.1} % of the true area, and the core more",
                p.proof.area_after_deg2_s,
                100.0 * p.proof.area_after_deg2_s / t.area_deg2_per_s
            );
            match super::quadratic::prove_core(af, t, candidates, settings, &why) {
                Ok(core) if core.proof.area_after_deg2_s > p.proof.area_after_deg2_s => {
                    (core, Some(why))
                }
                _ => (p, None),
            }
        }
        Ok(p) => (p, None),
        Err(e) if settings.quadratic_core && e.core_may_help() => {
            let why = e.to_string();
            (
                super::quadratic::prove_core(af, t, candidates, settings, &why)?,
                Some(why),
            )
        }
        Err(e) => return Err(e),
    })
}

/// The coordinates to try: `choice`'s, without the leg angle when a parameter that enters
/// the leg angle's coordinate map (the geometry: leg length, hip offset, tail length) is
/// uncertain; asking for the leg angle alone with such a box is an error.
fn coordinate_candidates(
    choice: CoordinateChoice,
    parameter_box: &ParameterBox,
) -> Result<&'static [Coordinates], PipelineError> {
    let Some(geometric) = perch_shared::proof::geometry_parameter(parameter_box) else {
        return Ok(choice.candidates());
    };
    match choice {
        CoordinateChoice::Leg => Err(PipelineError::GeometryInLegAngle(geometric)),
        _ => Ok(CoordinateChoice::Pitch.candidates()),
    }
}
