//! The proof on the true dynamics: that from every state of a funnel artifact the true
//! system perches without violating a constraint (`docs/proof.md`, "The theorem").
//!
//! For F = {z : V(z) ≤ ℓ, B_i(z) ≥ 0} in the artifact's coordinates, by interval
//! branch-and-bound on the true model ([`crate::enclosure`] through [`crate::coords`]):
//! (0) F is bounded (`bound`); (a) V̇ < 0 on F ∩ {V ≥ δ}; (b) Ḃ_i > 0 on F ∩ {B_i = 0};
//! (c) every Table II margin ≥ 0 on F; (d) F inside the kinematic range; (e) the local
//! argument near the equilibrium (`local`) and F ∩ {V ≤ δ} ⊂ E. The search itself is
//! `search`, the per-box enclosures `evaluate`.
//!
//! [`Prover::new`] does (0) and (e)'s box part and lays the grid over R = [−r, r]²;
//! [`Prover::prove_cell`] runs one grid cell (the host runs cells in parallel);
//! [`prove`] runs them all in order. Every floating-point step that decides "proved" goes
//! through outward-rounded intervals. Single-threaded, no allocation, no panics.

use core::fmt;

use crate::coords::Coordinates;
use crate::funnel::Funnel;
use crate::interval::Interval;
use crate::model::{Constraint, FieldRole, ParameterBox};

mod bound;
mod evaluate;
mod local;
mod search;

pub use evaluate::ZBox;
pub use search::CellResult;

/// The method recorded in artifacts proved by this module.
pub const METHOD: &str = "interval-bnb-v1";

/// A condition of the theorem.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Condition {
    /// (0) F is bounded.
    Bounded,
    /// (a) V̇ < 0 on F ∩ {V ≥ δ}.
    Decrease,
    /// (b) Ḃ_i > 0 on F ∩ {B_i = 0}.
    Inflow {
        /// The barrier's index in the artifact.
        barrier: u8,
    },
    /// (c) a Table II margin ≥ 0 on F.
    Safety(Constraint),
    /// (d) F inside the kinematic range.
    Domain,
    /// (e) F ∩ {V ≤ δ} inside the invariant ellipse E.
    Local,
    /// (e) the contraction argument on the box B near the equilibrium.
    LocalArgument,
    /// The parameter box names a geometric parameter (leg length, hip offset, tail length)
    /// and the funnel is in the leg angle, whose coordinate map depends on it: not proved.
    UnsupportedParameters,
}

/// The user key of the first geometric parameter ([`FieldRole::Geometry`]: it enters the
/// kinematics, and so the leg angle's coordinate map φ = acos(κ cos q_A),
/// κ = −(l_t − l_h)/l_f) the box makes uncertain, if any. In the pitch such parameters are
/// ordinary interval parameters; in the leg angle the funnel's coordinates would depend on
/// them.
pub fn geometry_parameter(parameter_box: &ParameterBox) -> Option<&'static str> {
    parameter_box
        .parameters
        .iter()
        .map(|p| p.key.field())
        .find(|f| f.role == FieldRole::Geometry)
        .map(|f| f.key)
}

impl fmt::Display for Condition {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Bounded => f.write_str("(0) boundedness: V <= level beyond the proof's disc"),
            Self::Decrease => f.write_str("(a) decrease: true dV/dt < 0"),
            Self::Inflow { barrier } => {
                write!(
                    f,
                    "(b) barrier inflow: dB/dt > 0 on B = 0 (barrier {barrier})"
                )
            }
            Self::Safety(c) => write!(f, "(c) safety: {} margin >= 0", c.label()),
            Self::Domain => {
                f.write_str("(d) domain: inside the kinematic range (|kappa cos q_A| < 1)")
            }
            Self::Local => f.write_str("(e) local: F ∩ {V <= delta} inside the invariant ellipse"),
            Self::LocalArgument => {
                f.write_str("(e) local argument: P J + J'P negative definite near the equilibrium")
            }
            Self::UnsupportedParameters => f.write_str(
                "parameters: a geometric parameter is uncertain in the leg angle, whose coordinate map depends on it (prove it in the pitch)",
            ),
        }
    }
}

/// Settings of the search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// Cells per axis of the initial grid over R.
    pub grid: usize,
    /// Below this width (z) a failing box is tested for a counterexample.
    pub min_box: f64,
    /// Below this width (z) a failing box without a counterexample ends the proof undecided.
    pub floor_box: f64,
    /// Boxes the whole proof may use.
    pub max_boxes: u64,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            grid: 24,
            min_box: 1e-5,
            floor_box: 1e-9,
            max_boxes: 20_000_000,
        }
    }
}

/// How the proof ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outcome {
    /// (0) and (a)–(e) hold: from every state of F the true system perches safely.
    Proved,
    /// A true counterexample: `point` (z) in `zbox` violates `condition` by `value`.
    Refuted {
        /// The condition.
        condition: Condition,
        /// The box (z), `[[z₁ lo, hi], [z₂ lo, hi]]`.
        zbox: [[f64; 2]; 2],
        /// The point (z).
        point: [f64; 2],
        /// The value that violates the condition there.
        value: f64,
    },
    /// Neither: `condition` could not be decided on `zbox` within the limits.
    Undecided {
        /// The condition.
        condition: Condition,
        /// The box (z).
        zbox: [[f64; 2]; 2],
    },
}

impl Outcome {
    /// Whether it is [`Outcome::Proved`].
    pub fn is_proved(&self) -> bool {
        matches!(self, Outcome::Proved)
    }
}

/// What the proof did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProofReport {
    /// The outcome.
    pub outcome: Outcome,
    /// Boxes evaluated by the main search.
    pub boxes: u64,
    /// The narrowest decided box (z).
    pub smallest_box: f64,
    /// R = [−r, r]² (z).
    pub radius: f64,
    /// δ of (a) and (e).
    pub delta: f64,
    /// Half-width (z) of the local box B.
    pub local_half_width: f64,
}

/// A prepared proof: (0) and (e)'s box part done, the grid laid.
#[derive(Debug, Clone, Copy)]
pub struct Prover<'a> {
    geometry: evaluate::Geometry<'a>,
    local: local::Local,
    radius: f64,
    settings: Settings,
}

impl<'a> Prover<'a> {
    /// Proves (0) and the local box of (e), or returns the report that ends the proof.
    pub fn new(funnel: &'a Funnel, settings: Settings) -> Result<Self, ProofReport> {
        let geometry = evaluate::Geometry::new(funnel);
        let report = |outcome| ProofReport {
            outcome,
            boxes: 0,
            smallest_box: f64::INFINITY,
            radius: f64::NAN,
            delta: f64::NAN,
            local_half_width: f64::NAN,
        };
        if funnel.data().coordinates == Coordinates::LegAngle
            && geometry_parameter(&funnel.data().proof.parameter_box).is_some()
        {
            return Err(report(Outcome::Undecided {
                condition: Condition::UnsupportedParameters,
                zbox: [[0.0; 2]; 2],
            }));
        }
        let radius = match bound::bound(&funnel.data().v, geometry.level()) {
            bound::Bound::Radius(r) => r,
            bound::Bound::Unbounded { point, value } => {
                return Err(report(Outcome::Refuted {
                    condition: Condition::Bounded,
                    zbox: [[point[0]; 2], [point[1]; 2]],
                    point,
                    value,
                }));
            }
            bound::Bound::Undecided { radius } => {
                return Err(report(Outcome::Undecided {
                    condition: Condition::Bounded,
                    zbox: [[-radius, radius], [-radius, radius]],
                }));
            }
        };
        let local = local::local(&geometry).map_err(|e| {
            let zero = [[0.0; 2]; 2];
            report(match e {
                // Over a parameter box the equilibrium moves: ż(0) ≠ 0 is no refutation.
                local::LocalFailure::NotAnEquilibrium { .. } if geometry.is_uncertain() => {
                    Outcome::Undecided {
                        condition: Condition::LocalArgument,
                        zbox: zero,
                    }
                }
                local::LocalFailure::NotAnEquilibrium { r_eps } => Outcome::Refuted {
                    condition: Condition::LocalArgument,
                    zbox: zero,
                    point: [0.0; 2],
                    value: r_eps,
                },
                local::LocalFailure::NoLyapunovMatrix => Outcome::Undecided {
                    condition: Condition::LocalArgument,
                    zbox: zero,
                },
                local::LocalFailure::NoBox { zbox, .. } => Outcome::Undecided {
                    condition: Condition::LocalArgument,
                    zbox: [[zbox[0].lo(), zbox[0].hi()], [zbox[1].lo(), zbox[1].hi()]],
                },
            })
        })?;
        Ok(Self {
            geometry,
            local,
            radius,
            settings,
        })
    }

    /// Number of cells of the grid.
    pub fn n_cells(&self) -> usize {
        self.settings.grid * self.settings.grid
    }

    /// The cell `index` (row-major) of the grid over R.
    pub fn cell(&self, index: usize) -> ZBox {
        let n = self.settings.grid.max(1);
        let (i, k) = (index / n, index % n);
        let step = 2.0 * self.radius / n as f64;
        // Each edge is computed once, by the same expression, for both cells that share it:
        // `lo + step` can round below the next cell's `lo` and leave a strip of R unexamined.
        let edge = |j: usize| {
            if j == 0 {
                -self.radius
            } else if j >= n {
                self.radius
            } else {
                -self.radius + step * j as f64
            }
        };
        let side = |j: usize| Interval::new(edge(j), edge(j + 1)).unwrap_or(Interval::ENTIRE);
        [side(i), side(k)]
    }

    /// The branch-and-bound on the cell `index`, with at most `budget` boxes.
    pub fn prove_cell(&self, index: usize, budget: u64) -> CellResult {
        search::prove_cell(
            &self.geometry,
            &self.local,
            &self.settings,
            self.cell(index),
            budget,
        )
    }

    /// The report from every cell's result (in any order; the first failing cell in
    /// `results` order names the outcome).
    pub fn report(&self, results: impl IntoIterator<Item = CellResult>) -> ProofReport {
        let mut boxes = 0u64;
        let mut smallest = f64::INFINITY;
        let mut outcome = Outcome::Proved;
        for r in results {
            boxes += r.boxes;
            smallest = smallest.min(r.smallest_box);
            if outcome.is_proved() {
                outcome = r.end;
            }
        }
        ProofReport {
            outcome,
            boxes,
            smallest_box: smallest,
            radius: self.radius,
            delta: self.local.delta,
            local_half_width: self.local.half_width,
        }
    }

    /// One box evaluation of the search: the first condition not decided on `z`, or `None`
    /// when the box is outside F or every condition holds on it.
    pub fn first_undecided(&self, z: &ZBox) -> Option<Condition> {
        search::classify(&self.geometry, &self.local, z)
    }

    /// The settings.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }
}

/// The prover's box-in-funnel evaluation: whether every state of a z box is in F, by the
/// interval bounds of V and every barrier the branch-and-bound uses (`Shape`). The target of
/// the basin's cells ([`crate::basin`]).
#[derive(Debug, Clone, Copy)]
pub struct InsideFunnel<'a> {
    geometry: evaluate::Geometry<'a>,
}

impl<'a> InsideFunnel<'a> {
    /// The evaluation for `funnel`.
    pub fn new(funnel: &'a Funnel) -> Self {
        Self {
            geometry: evaluate::Geometry::new(funnel),
        }
    }

    /// Whether every state of the z box is in F: V ≤ level and every B_i ≥ 0 over it.
    pub fn holds(&self, z: &ZBox) -> bool {
        let g = &self.geometry;
        let shape = evaluate::Shape::of(g, z);
        shape.v.hi() <= g.level() && shape.b.iter().take(g.n_barriers()).all(|b| b.lo() >= 0.0)
    }

    /// Whether some state of the z box may be in F (false when V > level or some B_i < 0
    /// over all of it).
    pub fn may_hold(&self, z: &ZBox) -> bool {
        !evaluate::Shape::of(&self.geometry, z).outside(&self.geometry)
    }
}

/// The whole proof, single-threaded, stopping at the first cell that fails.
pub fn prove(funnel: &Funnel, settings: Settings) -> ProofReport {
    let prover = match Prover::new(funnel, settings) {
        Ok(p) => p,
        Err(report) => return report,
    };
    let mut spent = 0u64;
    let mut results = [CellResult {
        boxes: 0,
        smallest_box: f64::INFINITY,
        end: Outcome::Proved,
    }; 1];
    let mut boxes = 0u64;
    let mut smallest = f64::INFINITY;
    for index in 0..prover.n_cells() {
        let r = prover.prove_cell(index, settings.max_boxes.saturating_sub(spent));
        spent += r.boxes;
        boxes += r.boxes;
        smallest = smallest.min(r.smallest_box);
        if !matches!(r.end, Outcome::Proved) {
            results[0] = r;
            break;
        }
    }
    let mut report = prover.report(results);
    report.boxes = boxes;
    report.smallest_box = smallest;
    report
}
