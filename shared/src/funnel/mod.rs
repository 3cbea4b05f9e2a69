//! The certified funnel artifact: schema, validation, membership; JSON and binary encodings.
//!
//! One schema ([`FunnelData`]), two encodings:
//! - **JSON** through the serde derives (the host writes it with `serde_json`). Deserialising
//!   a [`Funnel`] goes through [`Funnel::new`], so a JSON funnel is validated exactly like a
//!   binary one. For bit-exact float round trips the JSON reader must parse floats correctly
//!   rounded (`serde_json` feature `float_roundtrip`).
//! - **Binary** ([`Funnel::encode`] / [`Funnel::decode`], see [`codec`]): a 16-byte header
//!   (magic `PFNL`, format version, body length, CRC-32) and a postcard body of the same
//!   [`FunnelData`]. Decoding works from a `&[u8]` without allocation.
//!
//! Both loaders end in the one [`FunnelData::validate`], and membership is evaluated by the one
//! no_std code path here, on the host and on the aircraft alike.
//!
//! State is SI: `x = (q_A [rad], q̇_A [rad/s])`. The polynomials live in normalised
//! coordinates `z = D⁻¹ (y − y0)`, D diagonal, where `y` is the state in the artifact's
//! [`Coordinates`]: the pitch itself (`y = x`) or the leg angle and its rate (`y = (φ, φ̇)`,
//! see [`crate::coords`]), in which the dynamics are analytic through the straight leg. Membership: `V(z) ≤ level` (the certified
//! level, normally 1) and every barrier `B_i(z) ≥ 0`. Robust membership for a box of states uses sound
//! interval bounds ([`crate::interval`]): inside only if the upper bound of V is ≤ level and
//! the lower bound of every barrier is ≥ 0 over the whole box.
//!
//! ```
//! use perch_shared::funnel::{Funnel, MAX_ENCODED_LEN, example};
//! use perch_shared::model::RAD_PER_DEG;
//!
//! // The host builds a funnel (here a hand-built example) and writes the binary artifact.
//! let funnel = example::ellipse_with_nose_barrier()?;
//! let mut buf = [0u8; MAX_ENCODED_LEN];
//! let n = funnel.encode(&mut buf)?;
//!
//! // The firmware loads it from a byte slice, validated, without allocation.
//! let loaded = Funnel::decode(&buf[..n])?;
//! assert_eq!(loaded, funnel);
//!
//! // Membership of an SI state (97°, 0°/s), its V and margins, and of a ±δ box.
//! let x = [97.0 * RAD_PER_DEG, 0.0];
//! assert!(loaded.inside(x));
//! let e = loaded.evaluate(x);
//! assert!(e.v <= e.level && e.margins().iter().all(|m| *m >= 0.0));
//! assert!(loaded.inside_box(x, [1.0 * RAD_PER_DEG, 3.0 * RAD_PER_DEG]));
//!
//! // A flipped byte is refused with the problem named.
//! buf[n / 2] ^= 1;
//! let err = Funnel::decode(&buf[..n]).unwrap_err();
//! assert!(err.to_string().contains("CRC"));
//! # Ok::<(), perch_shared::funnel::FunnelError>(())
//! ```
//!
//! This module never allocates, never panics, and never reports "inside" for a NaN state or a
//! box it could not bound.

// `!(a <= b)` is deliberate throughout: it is true for NaN, so NaN always fails membership.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use heapless::{String, Vec};
use serde::{Deserialize, Serialize};

use crate::basin::Basin;
pub use crate::coords::Coordinates;
use crate::coords::StateMap;
use crate::model::{AIRFRAME_FIELDS, Airframe, ModelError, ParameterBox};
use crate::poly::Poly2;

pub mod codec;
mod error;
pub mod example;
#[cfg(feature = "std")]
pub mod file;
mod membership;
pub mod signature;
mod slot;

pub use codec::{HEADER_LEN, MAGIC, MAX_ENCODED_LEN};
pub use error::{FunnelError, PolyRole};
use membership::Packed;
pub use membership::{BoxEvaluation, Evaluation, Membership, Part};
pub use slot::FunnelSlot;

/// Binary and JSON format version this build writes and reads (2: the `coordinates` field;
/// 3: the `proof` record; 4: the proof's parameter box; 5: the proved basin and F's own area
/// in the summary). Every other version is refused by
/// name.
pub const FORMAT_VERSION: u16 = 5;

/// The magic string in the schema header (JSON and binary body).
pub const MAGIC_STRING: &str = "perch-funnel";

/// Maximum number of barriers in a funnel.
pub const MAX_BARRIERS: usize = 6;

/// Maximum number of solver steps recorded in the certificate.
pub const MAX_SOLVER_STEPS: usize = 32;

/// Maximum number of post-hoc checks recorded in the certificate.
pub const MAX_CHECKS: usize = 8;

/// Capacity of the model identifier.
pub const MODEL_ID_LEN: usize = 32;

/// Capacity of a barrier name.
pub const BARRIER_NAME_LEN: usize = 24;

/// Capacity of a solver step label.
pub const STEP_LABEL_LEN: usize = 24;

/// Capacity of a check name.
pub const CHECK_NAME_LEN: usize = 32;

/// The monomial order of every polynomial in the artifact (only one exists; recorded so a
/// reader can refuse anything else).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum MonomialOrder {
    /// Graded lexicographic, x1 = q_A > x2 = q̇_A: see [`crate::poly`].
    GrlexX1GtX2,
}

/// Artifact header: what the funnel is and for which airframe.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// Always [`MAGIC_STRING`].
    pub magic: String<16>,
    /// Always [`FORMAT_VERSION`].
    pub format_version: u16,
    /// Identifier of the dynamics model the certificate was computed for.
    pub model_id: String<MODEL_ID_LEN>,
    /// The monomial order of the polynomials.
    pub monomial_order: MonomialOrder,
    /// Airframe parameters (SI) the certificate holds for.
    pub airframe: Airframe,
    /// [`airframe_hash`] of `airframe`.
    pub airframe_hash: u64,
}

impl Header {
    /// A header for `model_id` (at most 32 bytes) and `airframe`, hash computed.
    pub fn new(model_id: &str, airframe: Airframe) -> Result<Self, FunnelError> {
        let model_id = String::try_from(model_id).map_err(|_| FunnelError::ModelIdTooLong {
            capacity: MODEL_ID_LEN,
        })?;
        let mut magic = String::new();
        magic
            .push_str(MAGIC_STRING)
            .map_err(|_| FunnelError::BadMagicString)?;
        Ok(Self {
            magic,
            format_version: FORMAT_VERSION,
            model_id,
            monomial_order: MonomialOrder::GrlexX1GtX2,
            airframe,
            airframe_hash: airframe_hash(&airframe),
        })
    }
}

/// The CRC of [`airframe_hash`], its table built at compile time (in flash, not a 2 KiB table
/// on the stack at each call).
const AIRFRAME_CRC: crc::Crc<u64> = crc::Crc::<u64>::new(&crc::CRC_64_XZ);

/// Identifier of an airframe parameter set: CRC-64/XZ over the 13 SI parameters as
/// little-endian IEEE-754 bytes, in `Airframe` declaration order ([`AIRFRAME_FIELDS`]).
/// Detects a funnel used with other parameters; not a cryptographic hash.
pub fn airframe_hash(a: &Airframe) -> u64 {
    let mut d = AIRFRAME_CRC.digest();
    for field in &AIRFRAME_FIELDS {
        d.update(&field.get(a).to_le_bytes());
    }
    d.finalize()
}

/// The Table II constraint (or the nose condition) a barrier stands for: the model's one
/// constraint type, serialised under its artifact names (`"NoseHitting"`, …).
pub use crate::model::Constraint;

/// One barrier `B(z) ≥ 0` bounding the funnel.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Barrier {
    /// Human-readable name.
    pub name: String<BARRIER_NAME_LEN>,
    /// The constraint it stands for.
    pub constraint: Constraint,
    /// Whether the polynomial is the constraint itself (e.g. linear q_A ≥ 90°) rather than a
    /// conservative polynomial fit of it.
    pub exact: bool,
    /// The barrier polynomial in z.
    pub poly: Poly2,
}

/// How a solver step ended: the one status type of perch (the host's SOS engine reports it,
/// the artifact records it). Mirrors clarabel's statuses; the host converts them in
/// `perch_host::sos::status`. Variants keep their order: postcard encodes the index.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum SolverStatus {
    /// Converged to the requested accuracy (the only status that can lead to a certificate,
    /// and only after validation).
    Solved,
    /// Converged to reduced accuracy only: never a certificate.
    AlmostSolved,
    /// Primal infeasible: no certificate of this form exists.
    PrimalInfeasible,
    /// Dual infeasible: the objective is unbounded.
    DualInfeasible,
    /// Primal infeasible to reduced accuracy.
    AlmostPrimalInfeasible,
    /// Dual infeasible to reduced accuracy.
    AlmostDualInfeasible,
    /// Iteration limit reached.
    MaxIterations,
    /// Time limit reached.
    MaxTime,
    /// Numerical failure.
    NumericalError,
    /// Stalled.
    InsufficientProgress,
    /// A status this build does not name (format-2 artifacts written before `Unsolved` and
    /// `CallbackTerminated` existed recorded those as this).
    Other,
    /// The solver did not run.
    Unsolved,
    /// Stopped by a callback.
    CallbackTerminated,
}

/// One solver step of the certificate's history.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolverStep {
    /// What the step was (e.g. `"alg1"`, `"mult-3"`, `"V-3"`).
    pub label: String<STEP_LABEL_LEN>,
    /// How it ended.
    pub status: SolverStatus,
}

/// A post-hoc validation run on the certificate after the solver claimed success.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PostHocCheck {
    /// What was checked (e.g. `"gram-psd"`, `"sampled-decrease"`, `"truth-containment"`).
    pub name: String<CHECK_NAME_LEN>,
    /// Whether it passed. A funnel with a failed check is refused by the loaders.
    pub passed: bool,
    /// The worst value the check saw, if it has one (finite).
    pub worst_value: Option<f64>,
}

/// What was proved and how well: the certificate record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Certificate {
    /// Solver status per step.
    pub steps: Vec<SolverStep, MAX_SOLVER_STEPS>,
    /// Worst coefficient-matching residual of the accepted certificate (≥ 0).
    pub worst_coefficient_residual: f64,
    /// Smallest eigenvalue over the accepted Gram matrices.
    pub min_gram_eigenvalue: f64,
    /// Number of alternation steps of Algorithm 2.
    pub alternation_steps: u16,
    /// The post-hoc checks run, with their results.
    pub checks: Vec<PostHocCheck, MAX_CHECKS>,
}

/// Size of the certified region and how it compares to the truth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Area of the certified set F ∪ basin in the (q_A, q̇_A) plane, deg²/s.
    pub certified_area_deg2_s: f64,
    /// Area of the proved funnel F = {V ≤ level} ∩ {B_i ≥ 0} alone, deg²/s.
    pub funnel_area_deg2_s: f64,
    /// Area of the true ROA, deg²/s, if computed.
    pub true_area_deg2_s: Option<f64>,
    /// Fraction of the true ROA covered (0..=1), if computed.
    pub coverage: Option<f64>,
}

/// Capacity of the proof method's name.
pub const PROOF_METHOD_LEN: usize = 24;

/// The proof on the true dynamics that `perch funnel` ran on this artifact
/// (`crate::proof`, `docs/proof.md`). A record, not a certificate: `perch verify` re-proves.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProofRecord {
    /// The method (`crate::proof::METHOD`), or `"none"`.
    pub method: String<PROOF_METHOD_LEN>,
    /// Whether the prover returned "proved" for exactly this artifact.
    pub proved: bool,
    /// Boxes the branch-and-bound evaluated.
    pub boxes: u64,
    /// The narrowest decided box (z units; finite, ≥ 0).
    pub smallest_box: f64,
    /// Wall time of the proof (s, finite, ≥ 0).
    pub time_s: f64,
    /// The uncertain parameters the proof covers, around the header's airframe (which lies
    /// in the box; for `perch funnel --uncertain`, its centre). Empty: the airframe is exact.
    pub parameter_box: ParameterBox,
}

/// The artifact schema, field for field (both encodings serialise exactly this).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FunnelData {
    /// Header.
    pub header: Header,
    /// The coordinates y the polynomials are written in (through z = D⁻¹ (y − y0)).
    pub coordinates: Coordinates,
    /// Diagonal of D (rad, rad/s), strictly positive: z = D⁻¹ (y − y0).
    pub scaling: [f64; 2],
    /// Equilibrium y0 in the coordinates y (rad, rad/s).
    pub equilibrium: [f64; 2],
    /// Lyapunov function V(z).
    pub v: Poly2,
    /// Certified level (1 for the paper's normalisation): inside needs V ≤ level.
    pub level: f64,
    /// Barriers B_i(z) ≥ 0.
    pub barriers: Vec<Barrier, MAX_BARRIERS>,
    /// Certificate record.
    pub certificate: Certificate,
    /// Summary.
    pub summary: Summary,
    /// The proof on the true dynamics.
    pub proof: ProofRecord,
    /// The proved basin: states outside F whose flow provably reaches F safely
    /// ([`crate::basin`]); empty when none was built.
    pub basin: Basin,
}

fn finite_nonneg(v: f64) -> bool {
    v.is_finite() && v >= 0.0
}

impl FunnelData {
    /// The one validation both loaders use: magic, version, model id, airframe (finite,
    /// hash), scaling (finite, > 0), equilibrium (finite), level (finite, > 0), every
    /// polynomial (degree, dimension, finite coefficients), barrier names, certificate
    /// numbers and checks (all passed), summary numbers.
    pub fn validate(&self) -> Result<(), FunnelError> {
        self.validate_header()?;
        self.validate_geometry()?;
        self.validate_certificate()?;
        self.validate_summary()
    }

    /// The header: magic, version, model id, the airframe (finite, its hash).
    fn validate_header(&self) -> Result<(), FunnelError> {
        let h = &self.header;
        if h.magic.as_str() != MAGIC_STRING {
            return Err(FunnelError::BadMagicString);
        }
        if h.format_version != FORMAT_VERSION {
            return Err(FunnelError::UnsupportedVersion {
                found: h.format_version,
                supported: FORMAT_VERSION,
            });
        }
        if h.model_id.is_empty() {
            return Err(FunnelError::EmptyModelId);
        }
        for field in &AIRFRAME_FIELDS {
            if !field.get(&h.airframe).is_finite() {
                return Err(FunnelError::NonFiniteAirframe {
                    field: field.si_name,
                });
            }
        }
        let computed = airframe_hash(&h.airframe);
        if computed != h.airframe_hash {
            return Err(FunnelError::AirframeHashMismatch {
                stored: h.airframe_hash,
                computed,
            });
        }
        Ok(())
    }

    /// The set's geometry: scaling, equilibrium, level, V and the barriers (polynomials and
    /// names).
    fn validate_geometry(&self) -> Result<(), FunnelError> {
        for (axis, d) in (0u8..).zip(self.scaling) {
            if !(d.is_finite() && d > 0.0) {
                return Err(FunnelError::BadScaling { axis });
            }
        }
        for (axis, e) in (0u8..).zip(self.equilibrium) {
            if !e.is_finite() {
                return Err(FunnelError::NonFiniteEquilibrium { axis });
            }
        }
        if !(self.level.is_finite() && self.level > 0.0) {
            return Err(FunnelError::BadLevel);
        }
        self.v
            .check()
            .map_err(|e| FunnelError::from_poly(PolyRole::Lyapunov, e))?;
        if self.barriers.len() > MAX_BARRIERS {
            return Err(FunnelError::TooManyBarriers);
        }
        for (i, b) in (0u8..).zip(self.barriers.iter()) {
            b.poly
                .check()
                .map_err(|e| FunnelError::from_poly(PolyRole::Barrier(i), e))?;
            if b.name.is_empty() {
                return Err(FunnelError::EmptyBarrierName { index: i });
            }
        }
        Ok(())
    }

    /// The certificate's numbers and checks (every one passed) and the proof record (its
    /// smallest box, its parameter box, its time).
    fn validate_certificate(&self) -> Result<(), FunnelError> {
        let h = &self.header;
        let c = &self.certificate;
        if !finite_nonneg(c.worst_coefficient_residual) {
            return Err(FunnelError::BadCertificateValue {
                field: "worst_coefficient_residual",
            });
        }
        if !c.min_gram_eigenvalue.is_finite() {
            return Err(FunnelError::BadCertificateValue {
                field: "min_gram_eigenvalue",
            });
        }
        for (i, check) in (0u8..).zip(c.checks.iter()) {
            if check.worst_value.is_some_and(|v| !v.is_finite()) {
                return Err(FunnelError::BadCertificateValue {
                    field: "checks.worst_value",
                });
            }
            if !check.passed {
                return Err(FunnelError::FailedCheck { index: i });
            }
        }
        if !finite_nonneg(self.proof.smallest_box) {
            return Err(FunnelError::BadCertificateValue {
                field: "proof.smallest_box",
            });
        }
        // The box: checked as `ParameterBox::new` checks it (keys once, in field order, finite
        // lo ≤ hi, every vertex physical), with the header's airframe inside it.
        let pb = &self.proof.parameter_box;
        let well_formed = pb.is_exact()
            || pb
                .parameters
                .windows(2)
                .all(|w| matches!(w, [a, b] if a.key < b.key))
                && ParameterBox::new(&h.airframe, &pb.parameters).is_ok_and(|b| b == *pb)
                && pb.contains(&h.airframe, &h.airframe);
        if !well_formed {
            return Err(FunnelError::BadCertificateValue {
                field: "proof.parameter_box",
            });
        }
        if !finite_nonneg(self.proof.time_s) {
            return Err(FunnelError::BadCertificateValue {
                field: "proof.time_s",
            });
        }
        Ok(())
    }

    /// The summary's numbers and the basin (valid, and only beside an exact proof).
    fn validate_summary(&self) -> Result<(), FunnelError> {
        let s = &self.summary;
        if !finite_nonneg(s.certified_area_deg2_s) {
            return Err(FunnelError::BadSummary {
                field: "certified_area_deg2_s",
            });
        }
        if !finite_nonneg(s.funnel_area_deg2_s) {
            return Err(FunnelError::BadSummary {
                field: "funnel_area_deg2_s",
            });
        }
        self.basin.validate().map_err(FunnelError::InvalidBasin)?;
        if !self.basin.is_empty() && !self.proof.parameter_box.is_exact() {
            return Err(FunnelError::InvalidBasin(crate::basin::BasinError::Record));
        }
        if s.true_area_deg2_s.is_some_and(|v| !finite_nonneg(v)) {
            return Err(FunnelError::BadSummary {
                field: "true_area_deg2_s",
            });
        }
        if s.coverage
            .is_some_and(|v| !(v.is_finite() && (0.0..=1.0).contains(&v)))
        {
            return Err(FunnelError::BadSummary { field: "coverage" });
        }
        Ok(())
    }
}

/// A validated funnel: the only way to evaluate membership.
///
/// Constructed by [`Funnel::new`] (host), [`Funnel::decode`] (binary), serde
/// deserialisation (JSON) or decoded in place into a [`FunnelSlot`] (binary, the firmware's
/// boot); all four validate. Serialises as its [`FunnelData`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "FunnelData", into = "FunnelData")]
pub struct Funnel {
    data: FunnelData,
    /// The map x ↦ y of `data.coordinates` for the header's airframe.
    map: StateMap,
    /// Highest degree over V and the barriers (monomials computed once per evaluation).
    max_degree: u8,
    /// 1 / D, computed once: z = (x − x0) · D⁻¹.
    inv_scaling: [f64; 2],
    /// The coefficients of V and every barrier side by side, per monomial (see `Packed`).
    packed: Packed,
}

/// Validate `data` and compute what [`Funnel`] derives from it: the state map, the highest
/// degree over V and the barriers, and 1 / D.
fn derived(data: &FunnelData) -> Result<(StateMap, u8, [f64; 2]), FunnelError> {
    data.validate()?;
    let map = StateMap::new(data.coordinates, &data.header.airframe).map_err(|e| match e {
        ModelError::InvalidParameter(field) => FunnelError::InvalidAirframe { field },
        _ => FunnelError::InvalidAirframe { field: "airframe" },
    })?;
    let max_degree = data
        .barriers
        .iter()
        .map(|b| b.poly.degree())
        .fold(data.v.degree(), u8::max);
    Ok((
        map,
        max_degree,
        [1.0 / data.scaling[0], 1.0 / data.scaling[1]],
    ))
}

impl TryFrom<FunnelData> for Funnel {
    type Error = FunnelError;
    fn try_from(data: FunnelData) -> Result<Self, FunnelError> {
        Self::new(data)
    }
}

impl From<Funnel> for FunnelData {
    fn from(f: Funnel) -> Self {
        f.data
    }
}

impl Funnel {
    /// Validate `data` into a funnel.
    pub fn new(data: FunnelData) -> Result<Self, FunnelError> {
        let (map, max_degree, inv_scaling) = derived(&data)?;
        let packed = Packed::new(&data);
        Ok(Self {
            data,
            map,
            max_degree,
            inv_scaling,
            packed,
        })
    }

    /// Validate the data decoded into this storage and rebuild the derived fields in place,
    /// as [`Funnel::new`] builds them. Only [`FunnelSlot`] calls it, and it hands the funnel
    /// out only when this returned `Ok`.
    fn validate_in_place(&mut self) -> Result<(), FunnelError> {
        let (map, max_degree, inv_scaling) = derived(&self.data)?;
        self.map = map;
        self.max_degree = max_degree;
        self.inv_scaling = inv_scaling;
        self.packed.fill(&self.data);
        Ok(())
    }

    /// The same set at V ≤ `level` with `proof` as its proof record: the step of the proof's
    /// level search, and of stating the parameter box the proof covers. The header, V, the
    /// barriers and the scaling are as this funnel's (already valid, and what the derived
    /// fields come from); only the level and what depends on the record are checked again.
    pub fn with_proof(&self, level: f64, proof: ProofRecord) -> Result<Self, FunnelError> {
        if !(level.is_finite() && level > 0.0) {
            return Err(FunnelError::BadLevel);
        }
        let mut f = self.clone();
        f.data.level = level;
        f.data.proof = proof;
        f.data.validate_certificate()?;
        // A basin stands only beside a proof for one airframe.
        f.data.validate_summary()?;
        Ok(f)
    }

    /// The same funnel with `basin` as its basin (checked; a basin stands only beside a proof
    /// for one airframe). Membership is then F ∪ basin.
    pub fn with_basin(mut self, basin: Basin) -> Result<Self, FunnelError> {
        self.data.basin = basin;
        self.data.validate_summary()?;
        Ok(self)
    }

    /// The same funnel with `summary` as its summary (checked: finite areas, a coverage in
    /// [0, 1]). The summary reports; it changes no membership.
    pub fn with_summary(mut self, summary: Summary) -> Result<Self, FunnelError> {
        self.data.summary = summary;
        self.data.validate_summary()?;
        Ok(self)
    }

    /// The schema contents.
    pub fn data(&self) -> &FunnelData {
        &self.data
    }

    /// Number of barriers.
    pub fn n_barriers(&self) -> usize {
        self.data.barriers.len()
    }

    /// Barrier `i`, if any.
    pub fn barrier(&self, i: usize) -> Option<&Barrier> {
        self.data.barriers.get(i)
    }

    /// The map from the SI state x to the artifact's coordinates y.
    pub fn state_map(&self) -> &StateMap {
        &self.map
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use crate::model::RAD_PER_DEG;

    fn deg(q: f64, qd: f64) -> [f64; 2] {
        [q * RAD_PER_DEG, qd * RAD_PER_DEG]
    }

    /// Each typed step gives what validating the edited data from scratch gives, and refuses
    /// what it refuses.
    #[test]
    fn typed_steps_agree_with_validating_from_scratch() {
        let f = example::ellipse_with_nose_barrier().unwrap();
        let from_scratch = |edit: &dyn Fn(&mut FunnelData)| {
            let mut d = f.data().clone();
            edit(&mut d);
            Funnel::new(d)
        };
        let mut record = f.data().proof.clone();
        record.time_s = 2.5;
        for level in [0.5, 1.0, 3.0, 0.0, -1.0, f64::NAN, f64::INFINITY] {
            let r = record.clone();
            assert_eq!(
                f.with_proof(level, r.clone()),
                from_scratch(&|d| {
                    d.level = level;
                    d.proof = r.clone();
                }),
                "level {level}"
            );
        }
        assert!(f.with_proof(0.5, record.clone()).is_ok());
        let mut bad_record = record.clone();
        bad_record.time_s = f64::NAN;
        assert!(f.with_proof(1.0, bad_record).is_err());

        let mut summary = f.data().summary;
        summary.coverage = Some(0.5);
        for coverage in [Some(0.5), Some(1.5), Some(f64::NAN), None] {
            summary.coverage = coverage;
            assert_eq!(
                f.clone().with_summary(summary),
                from_scratch(&|d| d.summary = summary),
                "coverage {coverage:?}"
            );
        }
        summary.coverage = Some(0.5);
        assert!(f.clone().with_summary(summary).is_ok());
        let mut basin = Basin::empty();
        basin.depth = 3;
        basin.region = [[-1.0, 1.0], [-1.0, 1.0]];
        assert_eq!(
            f.clone().with_basin(basin.clone()),
            from_scratch(&|d| d.basin = basin.clone())
        );
        basin.region = [[1.0, -1.0], [-1.0, 1.0]];
        assert_eq!(
            f.clone().with_basin(basin.clone()),
            from_scratch(&|d| d.basin = basin.clone())
        );

        // A non-empty basin, then a proof over a parameter box beside it: refused by both
        // (a basin stands only beside a proof for one airframe).
        let mut cells = Basin::empty();
        cells.region = [[-2.0, 2.0], [-1.5, 1.5]];
        cells.depth = 3;
        cells
            .cells
            .push(crate::basin::BasinCell {
                i: 0,
                j: 0,
                size_log2: 1,
                round: 0,
            })
            .unwrap();
        cells.record.method = String::try_from(crate::basin::METHOD).unwrap();
        cells.record.rounds = 1;
        let with_cells = f.clone().with_basin(cells.clone());
        assert_eq!(with_cells, from_scratch(&|d| d.basin = cells.clone()));
        let with_cells = with_cells.expect("a valid basin");
        let mut boxed = with_cells.data().proof.clone();
        let mass = crate::model::UncertainParameter::parse("mass_kg=0.39:0.41").unwrap();
        boxed.parameter_box =
            ParameterBox::new(&with_cells.data().header.airframe, &[mass]).unwrap();
        let level = with_cells.data().level;
        let edited = with_cells.with_proof(level, boxed.clone());
        assert!(edited.is_err());
        let mut d = with_cells.data().clone();
        d.proof = boxed;
        assert_eq!(edited, Funnel::new(d));
    }

    #[test]
    fn example_membership_matches_its_geometry() {
        let f = example::ellipse_with_nose_barrier().unwrap();
        // Centre (97°, 0) is inside.
        assert!(f.inside(deg(97.0, 0.0)));
        assert_eq!(f.evaluate(deg(97.0, 0.0)).membership(), Membership::Inside);
        // 89° is outside the nose barrier but inside the ellipse.
        let e = f.evaluate(deg(89.0, 0.0));
        assert!(e.v <= 1.0);
        assert_eq!(
            e.membership(),
            Membership::Barrier {
                index: 0,
                constraint: Constraint::Nose
            }
        );
        // Far away: outside the level.
        assert_eq!(
            f.evaluate(deg(120.0, 0.0)).membership(),
            Membership::OutsideLevel
        );
        // High rate: the second barrier.
        assert_eq!(
            f.evaluate(deg(97.0, 75.0)).membership(),
            Membership::Barrier {
                index: 1,
                constraint: Constraint::Tail
            }
        );
        assert_eq!(
            f.evaluate([f64::NAN, 0.0]).membership(),
            Membership::NotFinite
        );
        assert!(!f.inside([f64::NAN, 0.0]));
    }

    #[test]
    fn box_membership_is_stricter_than_point() {
        let f = example::ellipse_with_nose_barrier().unwrap();
        // 91° ± 0.5° is inside; 91° ± 2° crosses the nose barrier.
        assert!(f.inside_box(deg(91.0, 0.0), deg(0.5, 1.0)));
        assert!(f.inside(deg(91.0, 0.0)));
        assert_eq!(
            f.evaluate_around(deg(91.0, 0.0), deg(2.0, 1.0))
                .membership(),
            Membership::Barrier {
                index: 0,
                constraint: Constraint::Nose
            }
        );
        assert!(!f.inside_box(deg(97.0, 0.0), [f64::NAN, 0.0]));
        assert!(!f.inside_box(deg(97.0, 0.0), [f64::INFINITY, 0.0]));
    }

    /// The example's polynomials written in leg coordinates: applied to
    /// z = D⁻¹(y(x) − y0). Membership follows the map, the box evaluation encloses every
    /// point of the box, and a state beyond the straight leg is never inside.
    #[test]
    fn leg_angle_funnel_evaluates_through_the_map() {
        let ex = example::ellipse_with_nose_barrier().unwrap();
        let f = Funnel::new(example::in_leg_coordinates(ex.data()).unwrap()).unwrap();
        let af = f.data().header.airframe;
        let map = StateMap::new(Coordinates::LegAngle, &af).unwrap();
        let eq = ex.data().equilibrium[0];
        let x = deg(95.0, -10.0);
        let y = map.forward(x).unwrap();
        let z = f.normalise(x);
        let fd = f.data();
        assert!((z[0] - (y[0] - fd.equilibrium[0]) / fd.scaling[0]).abs() < 1e-15);
        assert!((z[1] - (y[1] - fd.equilibrium[1]) / fd.scaling[1]).abs() < 1e-15);
        assert!(f.inside([eq, 0.0]));
        let beyond = [af.kinematic_limit_rad() + 1e-6, 0.0];
        assert!(!f.inside(beyond));
        assert_eq!(f.evaluate(beyond).membership(), Membership::OutsideDomain);
        assert_eq!(
            f.evaluate([f64::NAN, 0.0]).membership(),
            Membership::NotFinite
        );
        let across = f.evaluate_around([af.kinematic_limit_rad() - 1e-3, 0.0], [2e-3, 0.0]);
        assert_eq!(across.membership(), Membership::OutsideDomain);
        assert_eq!(
            f.evaluate_around([eq, 0.0], [f64::INFINITY, 0.0])
                .membership(),
            Membership::NotFinite
        );
        let b = f.evaluate_around(x, deg(0.5, 5.0));
        for (s, t) in [
            (-1.0, -1.0),
            (1.0, -1.0),
            (-1.0, 1.0),
            (1.0, 1.0),
            (0.3, -0.7),
        ] {
            let p = f.evaluate([x[0] + s * 0.5 * RAD_PER_DEG, x[1] + t * 5.0 * RAD_PER_DEG]);
            assert!(b.v.contains(p.v), "{:?} vs {}", b.v, p.v);
        }
        assert!(f.inside_box([eq, 0.0], deg(0.2, 2.0)));
    }

    /// The airframe hash of the two airframes the paper certifies, as every artifact written
    /// so far carries it: the field table must keep it bit-identical.
    #[test]
    fn airframe_hashes_are_pinned() {
        let nominal = Airframe::nominal();
        assert_eq!(airframe_hash(&nominal), 14_578_041_362_301_822_084);
        let light = Airframe {
            mass_kg: 0.2,
            ..nominal
        };
        assert_eq!(airframe_hash(&light), 6_369_720_784_561_101_117);
    }

    #[test]
    fn validate_names_each_problem() {
        let good = example::ellipse_with_nose_barrier().unwrap().data().clone();
        let mut d = good.clone();
        d.scaling[1] = 0.0;
        assert_eq!(
            Funnel::new(d).unwrap_err(),
            FunnelError::BadScaling { axis: 1 }
        );
        let mut d = good.clone();
        d.equilibrium[0] = f64::NAN;
        assert_eq!(
            Funnel::new(d).unwrap_err(),
            FunnelError::NonFiniteEquilibrium { axis: 0 }
        );
        let mut d = good.clone();
        d.level = f64::INFINITY;
        assert_eq!(Funnel::new(d).unwrap_err(), FunnelError::BadLevel);
        let mut d = good.clone();
        d.header.airframe.mass_kg = 0.5;
        assert!(matches!(
            Funnel::new(d).unwrap_err(),
            FunnelError::AirframeHashMismatch { .. }
        ));
        let mut d = good.clone();
        d.header.airframe.mass_kg = f64::NAN;
        assert_eq!(
            Funnel::new(d).unwrap_err(),
            FunnelError::NonFiniteAirframe { field: "mass_kg" }
        );
        for version in [1, 2] {
            let mut d = good.clone();
            d.header.format_version = version;
            assert_eq!(
                Funnel::new(d).unwrap_err(),
                FunnelError::UnsupportedVersion {
                    found: version,
                    supported: FORMAT_VERSION
                }
            );
        }
        // A finite but unphysical airframe (the tail no farther from the hip than the leg is
        // long) cannot carry a leg-angle map.
        let mut d = good.clone();
        d.header.airframe.tail_length_m = 0.1;
        d.header.airframe_hash = airframe_hash(&d.header.airframe);
        d.coordinates = Coordinates::LegAngle;
        assert_eq!(
            Funnel::new(d).unwrap_err(),
            FunnelError::InvalidAirframe {
                field: "tail_length_m"
            }
        );
        let mut d = good.clone();
        d.certificate
            .checks
            .push(PostHocCheck {
                name: String::try_from("x").unwrap(),
                passed: false,
                worst_value: None,
            })
            .unwrap();
        assert_eq!(
            Funnel::new(d).unwrap_err(),
            FunnelError::FailedCheck { index: 1 }
        );
        let mut d = good.clone();
        d.summary.coverage = Some(1.5);
        assert_eq!(
            Funnel::new(d).unwrap_err(),
            FunnelError::BadSummary { field: "coverage" }
        );
        let mut d = good.clone();
        d.header.magic = String::try_from("perch-fennel").unwrap();
        assert_eq!(Funnel::new(d).unwrap_err(), FunnelError::BadMagicString);
        assert!(Funnel::new(good).is_ok());
        assert_eq!(
            Header::new(&"m".repeat(MODEL_ID_LEN + 1), Airframe::nominal()).unwrap_err(),
            FunnelError::ModelIdTooLong {
                capacity: MODEL_ID_LEN
            }
        );
    }
}
