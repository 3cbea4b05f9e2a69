//! Simulation of the true post-touchdown dynamics to an outcome: perched, or failed with the
//! constraint of Table II that failed first.
//!
//! An adaptive Dormand–Prince 5(4) integrator with error control and its 4th-order continuous
//! extension; constraint crossings are located on the continuous extension by bisection.
//! Shared by the host's truth computation and the SITL aircraft so both judge a touchdown
//! identically. Never allocates, never panics; a trajectory observer sees every accepted step.

use crate::model::{self, Airframe, Constraint, Equilibrium, Margins, ModelError};

/// Settings of the truth integrator. Defaults are documented per field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimSettings {
    /// Relative tolerance of the local error (default 1e-8).
    pub rel_tol: f64,
    /// Absolute tolerance of the local error, rad and rad/s (default 1e-10).
    pub abs_tol: f64,
    /// Give up after this much simulated time (s) without settling (default 60 s).
    pub max_time_s: f64,
    /// Give up after this many accepted steps (default 200 000).
    pub max_steps: u32,
    /// Settled: |q_A − q_A*| below this (rad; default 1e-3 ≈ 0.057°) ...
    pub settle_angle_rad: f64,
    /// ... and |q̇_A| below this (rad/s; default 1e-2 ≈ 0.57°/s). Trust in the box is
    /// checked by [`settle_region_is_safe`] before a truth is computed.
    pub settle_rate_rad_s: f64,
    /// Constraint margins are checked at this many interior points of every step, besides
    /// its end (default 3), so a margin that dips and recovers within a step is still seen.
    pub interior_checks: u32,
}

impl Default for SimSettings {
    fn default() -> Self {
        Self {
            rel_tol: 1e-8,
            abs_tol: 1e-10,
            max_time_s: 60.0,
            max_steps: 200_000,
            settle_angle_rad: 1e-3,
            settle_rate_rad_s: 1e-2,
            interior_checks: 3,
        }
    }
}

/// How a simulated touchdown ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outcome {
    /// Converged to the perched equilibrium without violating any constraint.
    Perched {
        /// Time to settle (s).
        time_s: f64,
    },
    /// A constraint was violated first.
    Failed {
        /// Which one.
        constraint: Constraint,
        /// When (s), located to 1e-9 s on the continuous extension.
        time_s: f64,
        /// The state at the crossing (rad, rad/s).
        state: [f64; 2],
        /// True when the leg reached its straight limit (the tail must leave the wall).
        kinematic_limit: bool,
    },
    /// Neither settled nor failed within the time or step budget.
    Undecided {
        /// Simulated time reached (s).
        time_s: f64,
    },
}

impl Outcome {
    /// True for [`Outcome::Perched`].
    pub fn is_perched(&self) -> bool {
        matches!(self, Outcome::Perched { .. })
    }

    /// Its [`Fate`]: the outcome without its times and states.
    pub fn fate(&self) -> Fate {
        match self {
            Outcome::Perched { .. } => Fate::Success,
            Outcome::Failed { constraint, .. } => Fate::Failed(*constraint),
            Outcome::Undecided { .. } => Fate::Undecided,
        }
    }

    /// The label used in files: `success` or the failed constraint's label.
    pub fn label(&self) -> &'static str {
        self.fate().label()
    }
}

/// What a touchdown truly led to: perched, failed with a Table II constraint, or undecided
/// (counted as not perched). The one truth outcome the host's truth (its cell labels), the
/// SITL campaign's scoring, its plots and its reports share. Serialised as its file label
/// ([`Fate::label`]: `success`, `nose`, `tail`, `adhesion`, `sliding`, `max_force`,
/// `undecided`), and read back only from one of those.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Fate {
    /// Perched.
    Success,
    /// Failed with this constraint first.
    Failed(Constraint),
    /// Neither within the time budget.
    Undecided,
}

impl Fate {
    /// Every fate, in a fixed order.
    pub const ALL: [Fate; 2 + Constraint::ALL.len()] = [
        Fate::Success,
        Fate::Failed(Constraint::Nose),
        Fate::Failed(Constraint::Tail),
        Fate::Failed(Constraint::Adhesion),
        Fate::Failed(Constraint::Sliding),
        Fate::Failed(Constraint::MaxForce),
        Fate::Undecided,
    ];

    /// The label used in files (`labels.csv`, `flights.jsonl`, `campaign.json`).
    pub const fn label(self) -> &'static str {
        match self {
            Fate::Success => "success",
            Fate::Failed(c) => c.label(),
            Fate::Undecided => "undecided",
        }
    }

    /// The fate a file label names, if any.
    pub fn from_label(label: &str) -> Option<Fate> {
        Fate::ALL.into_iter().find(|f| f.label() == label)
    }

    /// True for [`Fate::Success`].
    pub fn is_success(self) -> bool {
        self == Fate::Success
    }
}

impl core::fmt::Display for Fate {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.label())
    }
}

impl serde::Serialize for Fate {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.label())
    }
}

impl<'de> serde::Deserialize<'de> for Fate {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct LabelVisitor;
        impl serde::de::Visitor<'_> for LabelVisitor {
            type Value = Fate;
            fn expecting(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
                f.write_str("a truth label such as \"success\" or \"nose\"")
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Fate, E> {
                Fate::from_label(v)
                    .ok_or_else(|| E::invalid_value(serde::de::Unexpected::Str(v), &self))
            }
        }
        d.deserialize_str(LabelVisitor)
    }
}

/// Direction of time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// Forward: the physical flow.
    Forward,
    /// Backward: the flow of −f (for the boundary trajectory from (90°, 0)).
    Backward,
}

// Dormand–Prince 5(4) tableau (Hairer, Nørsett & Wanner, Table 5.2) and its dense output.
// The system is autonomous, so the nodes c_i are not needed.
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const A71: f64 = 35.0 / 384.0;
const A73: f64 = 500.0 / 1113.0;
const A74: f64 = 125.0 / 192.0;
const A75: f64 = -2187.0 / 6784.0;
const A76: f64 = 11.0 / 84.0;
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;
const D1: f64 = -12715105075.0 / 11282082432.0;
const D3: f64 = 87487479700.0 / 32700410799.0;
const D4: f64 = -10690763975.0 / 1880347072.0;
const D5: f64 = 701980252875.0 / 199316789632.0;
const D6: f64 = -1453857185.0 / 822651844.0;
const D7: f64 = 69997945.0 / 29380423.0;

/// Smallest step (s) before a trajectory that keeps leaving the kinematic range is declared
/// to have reached the straight-leg limit.
const MIN_STEP_S: f64 = 1e-12;
/// Bisection iterations when locating a constraint crossing within a step.
const EVENT_BISECTIONS: u32 = 50;

type State = [f64; 2];

fn axpy(y: &State, h: f64, terms: &[(f64, &State)]) -> State {
    let mut out = *y;
    for (a, k) in terms {
        out[0] += h * a * k[0];
        out[1] += h * a * k[1];
    }
    out
}

/// The components of `states`, one array per component: `[[s[0] for s], [s[1] for s]]`.
fn components<const N: usize>(states: [State; N]) -> [[f64; N]; 2] {
    [states.map(|[x, _]| x), states.map(|[_, y]| y)]
}

/// The continuous extension of one accepted step: y(t0 + θ h) for θ ∈ [0, 1].
#[derive(Debug, Clone, Copy)]
pub struct StepInterpolant {
    /// Start time of the step (s).
    pub t0: f64,
    /// Signed step (s).
    pub h: f64,
    /// The extension's five coefficients, per state component.
    rcont: [[f64; 5]; 2],
}

impl StepInterpolant {
    /// The state at fraction `theta` of the step.
    pub fn at(&self, theta: f64) -> State {
        let t1 = 1.0 - theta;
        self.rcont
            .map(|[r0, r1, r2, r3, r4]| r0 + theta * (r1 + t1 * (r2 + theta * (r3 + t1 * r4))))
    }
}

/// One Dormand–Prince integrator over a vector field that may refuse a state.
#[derive(Debug)]
pub struct Integrator<F> {
    field: F,
    rel_tol: f64,
    abs_tol: f64,
    /// Current time (s).
    pub t: f64,
    /// Current state.
    pub y: State,
    k1: State,
    h: f64,
}

impl<F: FnMut(&State) -> Result<State, ModelError>> Integrator<F> {
    /// Starts at `(t, y)` with an initial step guess `h0` (its sign sets the direction).
    pub fn new(
        mut field: F,
        t: f64,
        y: State,
        h0: f64,
        rel_tol: f64,
        abs_tol: f64,
    ) -> Result<Self, ModelError> {
        let k1 = field(&y)?;
        Ok(Self {
            field,
            rel_tol,
            abs_tol,
            t,
            y,
            k1,
            h: h0,
        })
    }

    /// Takes one accepted step, shrinking it as the error control (or the kinematic range)
    /// demands. `Err(OutsideKinematicRange)` when even the smallest step leaves the range.
    pub fn step(&mut self) -> Result<StepInterpolant, ModelError> {
        loop {
            let h = self.h;
            if h.abs() < MIN_STEP_S {
                return Err(ModelError::OutsideKinematicRange);
            }
            match self.try_step(h) {
                Ok(Some(interp)) => return Ok(interp),
                Ok(None) => {}
                Err(ModelError::OutsideKinematicRange) => self.h = 0.25 * h,
                Err(e) => return Err(e),
            }
        }
    }

    fn try_step(&mut self, h: f64) -> Result<Option<StepInterpolant>, ModelError> {
        let y = self.y;
        let k1 = self.k1;
        let f = &mut self.field;
        let k2 = f(&axpy(&y, h, &[(A21, &k1)]))?;
        let k3 = f(&axpy(&y, h, &[(A31, &k1), (A32, &k2)]))?;
        let k4 = f(&axpy(&y, h, &[(A41, &k1), (A42, &k2), (A43, &k3)]))?;
        let k5 = f(&axpy(
            &y,
            h,
            &[(A51, &k1), (A52, &k2), (A53, &k3), (A54, &k4)],
        ))?;
        let k6 = f(&axpy(
            &y,
            h,
            &[(A61, &k1), (A62, &k2), (A63, &k3), (A64, &k4), (A65, &k5)],
        ))?;
        let y1 = axpy(
            &y,
            h,
            &[(A71, &k1), (A73, &k3), (A74, &k4), (A75, &k5), (A76, &k6)],
        );
        let k7 = f(&y1)?;
        let per_component = components([y, y1, k1, k3, k4, k5, k6, k7]);
        let mut err_sq = 0.0;
        for [y, y1, k1, k3, k4, k5, k6, k7] in per_component {
            let e = h * (E1 * k1 + E3 * k3 + E4 * k4 + E5 * k5 + E6 * k6 + E7 * k7);
            let scale = self.abs_tol + self.rel_tol * y.abs().max(y1.abs());
            err_sq += (e / scale) * (e / scale);
        }
        let err = libm::sqrt(0.5 * err_sq);
        if !err.is_finite() {
            self.h = 0.2 * h;
            return Ok(None);
        }
        let factor = if err == 0.0 {
            5.0
        } else {
            (0.9 * libm::pow(err, -0.2)).clamp(0.2, 5.0)
        };
        if err > 1.0 {
            self.h = h * factor.min(1.0);
            return Ok(None);
        }
        let rcont = per_component.map(|[y, y1, k1, k3, k4, k5, k6, k7]| {
            let dy = y1 - y;
            let bspl = h * k1 - dy;
            [
                y,
                dy,
                bspl,
                dy - h * k7 - bspl,
                h * (D1 * k1 + D3 * k3 + D4 * k4 + D5 * k5 + D6 * k6 + D7 * k7),
            ]
        });
        let interp = StepInterpolant {
            t0: self.t,
            h,
            rcont,
        };
        self.t += h;
        self.y = y1;
        self.k1 = k7;
        self.h = h * factor;
        Ok(Some(interp))
    }
}

/// The first constraint violated at `x`, or a kinematic failure.
fn violation(af: &Airframe, x: &State) -> Option<(Constraint, bool)> {
    match Margins::at(af, x[0], x[1]) {
        Ok(m) => m.violated(x[1]).map(|c| (c, false)),
        Err(_) => Some((Constraint::Tail, true)),
    }
}

/// How much larger than the settle box the checked region is: a trajectory that enters the
/// box near a stable focus can still swing out by the ratio of the Lyapunov ellipse's axes,
/// so the checked region is larger than the box by this margin (a chosen safety factor, not
/// derived from the eigenvectors).
pub const SETTLE_CHECK_FACTOR: f64 = 3.0;

/// True when every constraint margin is positive on an 11 × 11 grid over the settle box
/// enlarged by [`SETTLE_CHECK_FACTOR`], so that "entered the box" may stand for "perched".
pub fn settle_region_is_safe(af: &Airframe, eq: &Equilibrium, s: &SimSettings) -> bool {
    (0..=10).all(|i| {
        (0..=10).all(|j| {
            let u = (f64::from(i) / 5.0 - 1.0) * SETTLE_CHECK_FACTOR;
            let v = (f64::from(j) / 5.0 - 1.0) * SETTLE_CHECK_FACTOR;
            let x = [eq.q_a_rad + u * s.settle_angle_rad, v * s.settle_rate_rad_s];
            violation(af, &x).is_none()
        })
    })
}

/// Simulates the true dynamics forward from `x0` (rad, rad/s) to an outcome.
///
/// `observer` sees `(t, state)` at the start and after every accepted step (for plots and
/// energy checks); pass `|_, _| {}` when not needed.
pub fn simulate(
    af: &Airframe,
    eq: &Equilibrium,
    x0: [f64; 2],
    settings: &SimSettings,
    mut observer: impl FnMut(f64, &[f64; 2]),
) -> Outcome {
    observer(0.0, &x0);
    if let Some((constraint, kinematic_limit)) = violation(af, &x0) {
        return Outcome::Failed {
            constraint,
            time_s: 0.0,
            state: x0,
            kinematic_limit,
        };
    }
    let field = |x: &State| model::vector_field(af, x);
    let mut integ = match Integrator::new(field, 0.0, x0, 1e-3, settings.rel_tol, settings.abs_tol)
    {
        Ok(i) => i,
        Err(_) => {
            return Outcome::Failed {
                constraint: Constraint::Tail,
                time_s: 0.0,
                state: x0,
                kinematic_limit: true,
            };
        }
    };
    let mut steps = 0u32;
    while integ.t < settings.max_time_s && steps < settings.max_steps {
        steps += 1;
        let interp = match integ.step() {
            Ok(i) => i,
            Err(_) => {
                return Outcome::Failed {
                    constraint: Constraint::Tail,
                    time_s: integ.t,
                    state: integ.y,
                    kinematic_limit: true,
                };
            }
        };
        // Interior checks, then the end point; the first bad sample is bracketed with the
        // last good one and bisected on the continuous extension.
        let n = settings.interior_checks + 1;
        let mut good = 0.0;
        for j in 1..=n {
            let theta = j as f64 / n as f64;
            let x = interp.at(theta);
            if let Some(first) = violation(af, &x) {
                let (mut lo, mut hi, mut hit) = (good, theta, first);
                for _ in 0..EVENT_BISECTIONS {
                    let mid = 0.5 * (lo + hi);
                    match violation(af, &interp.at(mid)) {
                        Some(v) => {
                            hi = mid;
                            hit = v;
                        }
                        None => lo = mid,
                    }
                }
                let state = interp.at(hi);
                return Outcome::Failed {
                    constraint: hit.0,
                    time_s: interp.t0 + hi * interp.h,
                    state,
                    kinematic_limit: hit.1,
                };
            }
            good = theta;
        }
        observer(integ.t, &integ.y);
        if (integ.y[0] - eq.q_a_rad).abs() < settings.settle_angle_rad
            && integ.y[1].abs() < settings.settle_rate_rad_s
        {
            return Outcome::Perched { time_s: integ.t };
        }
    }
    Outcome::Undecided { time_s: integ.t }
}

/// Integrates the flow from `x0` in `direction`, handing every accepted state to `observer`,
/// until `stop(state)` says so, the kinematic range ends, or `max_time_s` passes.
/// Returns the final time and state.
pub fn trace(
    af: &Airframe,
    x0: [f64; 2],
    direction: Direction,
    settings: &SimSettings,
    mut stop: impl FnMut(&[f64; 2]) -> bool,
    mut observer: impl FnMut(f64, &[f64; 2]),
) -> (f64, [f64; 2]) {
    let sign = match direction {
        Direction::Forward => 1.0,
        Direction::Backward => -1.0,
    };
    let field = |x: &State| model::vector_field(af, x).map(|f| [sign * f[0], sign * f[1]]);
    observer(0.0, &x0);
    let Ok(mut integ) = Integrator::new(field, 0.0, x0, 1e-3, settings.rel_tol, settings.abs_tol)
    else {
        return (0.0, x0);
    };
    let mut steps = 0u32;
    while integ.t < settings.max_time_s && steps < settings.max_steps {
        steps += 1;
        if integ.step().is_err() {
            break;
        }
        observer(integ.t, &integ.y);
        if stop(&integ.y) {
            break;
        }
    }
    (integ.t, integ.y)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A harmonic oscillator: the integrator and its continuous extension against the exact
    /// solution. Tolerance 1e-7: 10× the requested relative tolerance over one period.
    #[test]
    fn dopri5_and_dense_output_match_harmonic_oscillator() {
        let field = |x: &State| -> Result<State, ModelError> { Ok([x[1], -x[0]]) };
        let mut integ = Integrator::new(field, 0.0, [1.0, 0.0], 1e-2, 1e-9, 1e-12).unwrap();
        let mut worst: f64 = 0.0;
        while integ.t < 2.0 * core::f64::consts::PI {
            let interp = integ.step().unwrap();
            for j in 0..=4 {
                let theta = j as f64 / 4.0;
                let t = interp.t0 + theta * interp.h;
                let y = interp.at(theta);
                worst = worst
                    .max((y[0] - libm::cos(t)).abs())
                    .max((y[1] + libm::sin(t)).abs());
            }
        }
        assert!(worst < 1e-7, "worst error {worst}");
    }
}

#[cfg(test)]
mod energy_tests {
    use super::*;
    use crate::model::{RAD_PER_DEG, damper_power, energy, equilibrium, vector_field};

    /// Along a true trajectory the energy lost equals the damper's dissipation. The power is
    /// integrated with 5-point Gauss–Legendre on the continuous extension of every step; the
    /// tolerance, 1e-6 of the energy lost, is a few hundred times the integrator's relative
    /// tolerance: the continuous extension is one order less accurate than the steps.
    #[test]
    fn energy_lost_equals_damper_dissipation() {
        let af = Airframe::nominal();
        let x0 = [96.0 * RAD_PER_DEG, -60.0 * RAD_PER_DEG];
        let field = |x: &State| vector_field(&af, x);
        let mut integ = Integrator::new(field, 0.0, x0, 1e-3, 1e-10, 1e-12).unwrap();
        let nodes = [
            (0.046_910_077_030_668, 0.118_463_442_528_095),
            (0.230_765_344_947_158, 0.239_314_335_249_683),
            (0.5, 0.284_444_444_444_444),
            (0.769_234_655_052_842, 0.239_314_335_249_683),
            (0.953_089_922_969_332, 0.118_463_442_528_095),
        ];
        let mut dissipated = 0.0;
        while integ.t < 1.5 {
            let step = integ.step().unwrap();
            for (theta, w) in nodes {
                let x = step.at(theta);
                dissipated += step.h * w * damper_power(&af, x[0], x[1]).unwrap();
            }
        }
        let lost =
            energy(&af, x0[0], x0[1]).unwrap() - energy(&af, integ.y[0], integ.y[1]).unwrap();
        assert!(lost > 0.0);
        assert!(
            (lost - dissipated).abs() < 1e-6 * lost,
            "lost {lost}, dissipated {dissipated}"
        );
    }

    /// Every fate is written as its file label and read back from it; every constraint has
    /// its fate; nothing else reads back.
    #[test]
    fn fates_round_trip_through_their_labels() {
        extern crate std;
        for c in Constraint::ALL {
            assert!(Fate::ALL.contains(&Fate::Failed(c)));
        }
        for (i, fate) in Fate::ALL.iter().enumerate() {
            let text = serde_json::to_string(fate).unwrap();
            assert_eq!(text, std::format!("\"{}\"", fate.label()));
            assert_eq!(serde_json::from_str::<Fate>(&text).unwrap(), *fate);
            assert!(Fate::ALL[..i].iter().all(|f| f.label() != fate.label()));
        }
        assert!(serde_json::from_str::<Fate>("\"perched\"").is_err());
    }

    #[test]
    fn simulate_labels_the_paper_failure_modes() {
        let af = Airframe::nominal();
        let eq = equilibrium(&af).unwrap();
        let s = SimSettings::default();
        let run =
            |q: f64, r: f64| simulate(&af, &eq, [q * RAD_PER_DEG, r * RAD_PER_DEG], &s, |_, _| {});
        assert!(run(95.0, -20.0).is_perched());
        assert_eq!(run(91.0, -80.0).label(), "nose");
        assert_eq!(run(95.0, 60.0).label(), "tail");
        assert_eq!(run(103.5, -20.0).label(), "adhesion");
    }
}
