//! `perch optimize`: the design within bounds with the largest certified (or true) area, by
//! Nelder–Mead (argmin's), every evaluated design a sweep row.
//!
//! Nelder–Mead because the objective has no derivative worth the name: the certified area
//! comes out of an alternation of SDPs and a validation that shrinks levels, so it is
//! piecewise smooth at best, and each evaluation is a whole pipeline run, so a method that
//! needs few evaluations in two or three dimensions is what counts. argmin is maintained,
//! pure Rust, and its Nelder–Mead works on plain `Vec<f64>`.
//!
//! The search runs in the unit box u ∈ [0, 1]ᵈ (value = lo + u (hi − lo)); a point outside
//! it is evaluated at its projection and pays a penalty growing with the distance, so the
//! simplex comes back in. Designs are memoised: the simplex revisits points. A failed design
//! scores zero area. Never writes anything: the caller writes the best design and the trace.

use std::sync::Mutex;

use argmin::core::{CostFunction, Error as ArgminError, Executor, State};
use argmin::solver::neldermead::NelderMead;
use perch_shared::model::{Airframe, AirframeField};

use super::rows::Row;
use super::run::{airframe_of, design_settings, run_design};
use super::spec::{Design, Range, Resolution};
use crate::funnel::pipeline::FunnelOutcome;
use crate::truth;

/// What to maximise.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Objective {
    /// The certified funnel's area.
    CertifiedArea,
    /// The true ROA's area (only the truth runs per design).
    TrueArea,
}

/// Settings of a search.
#[derive(Debug, Clone)]
pub struct OptimizeSettings {
    /// The base airframe.
    pub base: Airframe,
    /// The bounds.
    pub vary: Vec<Range>,
    /// What to maximise.
    pub objective: Objective,
    /// Most Nelder–Mead iterations.
    pub max_iterations: u64,
    /// Stop when the standard deviation of the simplex's areas falls below this (deg²/s).
    pub area_tolerance: f64,
    /// How finely each design is computed.
    pub resolution: Resolution,
    /// F ∪ basin (true) or F alone.
    pub basin: bool,
}

/// The result of a search.
#[derive(Debug)]
pub struct Optimum {
    /// The best design's values, in `vary` order.
    pub values: Vec<f64>,
    /// Its row.
    pub row: Row,
    /// Its funnel (for the certified-area objective; otherwise run after the search).
    pub outcome: Option<FunnelOutcome>,
    /// Every evaluated design, in evaluation order (its `design` is that order).
    pub trace: Vec<Row>,
    /// Nelder–Mead iterations.
    pub iterations: u64,
    /// Why it stopped.
    pub termination: String,
}

struct Search<'a> {
    settings: &'a OptimizeSettings,
    keys: Vec<String>,
    evaluated: Mutex<Evaluated>,
}

#[derive(Default)]
struct Evaluated {
    trace: Vec<(Vec<u64>, Row)>,
    best: Option<(f64, Vec<f64>, Row, Option<FunnelOutcome>)>,
}

fn objective_value(objective: Objective, row: &Row) -> f64 {
    match objective {
        Objective::CertifiedArea => row.certified_area_deg2_s,
        Objective::TrueArea => row.true_area_deg2_s,
    }
    .unwrap_or(0.0)
}

/// Penalty per unit distance outside the unit box (deg²/s): more than any area.
const OUTSIDE_PENALTY: f64 = 1.0e5;

impl Search<'_> {
    fn values(&self, u: &[f64]) -> Vec<f64> {
        self.settings
            .vary
            .iter()
            .zip(u)
            .map(|(r, &x)| r.lo + x.clamp(0.0, 1.0) * (r.hi - r.lo))
            .collect()
    }

    fn evaluate(&self, values: Vec<f64>) -> Result<f64, ArgminError> {
        let bits: Vec<u64> = values.iter().map(|v| v.to_bits()).collect();
        let objective = self.settings.objective;
        {
            let e = self
                .evaluated
                .lock()
                .map_err(|_| ArgminError::msg("poisoned"))?;
            if let Some((_, row)) = e.trace.iter().find(|(b, _)| *b == bits) {
                return Ok(objective_value(objective, row));
            }
        }
        let index = self
            .evaluated
            .lock()
            .map_err(|_| ArgminError::msg("poisoned"))?
            .trace
            .len();
        let design = Design {
            index,
            airframe: airframe_of(&self.settings.base, &self.keys, &values),
            values: values.clone(),
        };
        let settings = design_settings(self.settings.resolution, self.settings.basin);
        let (row, outcome) = match objective {
            Objective::CertifiedArea => run_design(&self.keys, &design, &settings),
            Objective::TrueArea => (truth_row(&self.keys, &design, &settings.truth), None),
        };
        let score = objective_value(objective, &row);
        let mut e = self
            .evaluated
            .lock()
            .map_err(|_| ArgminError::msg("poisoned"))?;
        if e.best.as_ref().is_none_or(|(b, ..)| score > *b) {
            e.best = Some((score, values, row.clone(), outcome));
        }
        e.trace.push((bits, row));
        Ok(score)
    }
}

/// A row of the truth alone (the true-area objective).
fn truth_row(keys: &[String], design: &Design, s: &truth::TruthSettings) -> Row {
    let started = std::time::Instant::now();
    let t = truth::compute(&design.airframe, s, &|_, _, _| {});
    let total_s = started.elapsed().as_secs_f64();
    Row {
        design: design.index,
        params: keys
            .iter()
            .cloned()
            .zip(design.values.iter().copied())
            .collect(),
        true_area_deg2_s: t.as_ref().ok().map(|t| t.area_deg2_per_s),
        certified_area_deg2_s: None,
        funnel_area_deg2_s: None,
        funnel_kind: None,
        coverage: None,
        coordinates: None,
        proved: super::rows::Proof::NotRun,
        failed_in: t.as_ref().err().map(|_| super::rows::Phase::Truth),
        reason: t.err().map(|e| e.to_string()),
        times: super::rows::RowTimes {
            truth_s: total_s,
            total_s,
            ..Default::default()
        },
    }
}

impl CostFunction for Search<'_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, u: &Self::Param) -> Result<f64, ArgminError> {
        let outside: f64 = u
            .iter()
            .map(|&x| (x - x.clamp(0.0, 1.0)).powi(2))
            .sum::<f64>()
            .sqrt();
        let area = self.evaluate(self.values(u))?;
        Ok(-area + OUTSIDE_PENALTY * outside)
    }
}

/// The start of the search in the unit box: the base airframe's values where they are
/// inside the bounds, else the middle.
fn start(settings: &OptimizeSettings) -> Vec<f64> {
    settings
        .vary
        .iter()
        .map(|r| {
            let v =
                AirframeField::by_key(&r.key).map_or(f64::NAN, |f| f.user_value(&settings.base));
            let u = (v - r.lo) / (r.hi - r.lo);
            if u.is_finite() && (0.0..=1.0).contains(&u) {
                u
            } else {
                0.5
            }
        })
        .collect()
}

/// Runs the search.
pub fn optimize(settings: &OptimizeSettings) -> Result<Optimum, String> {
    let keys: Vec<String> = settings.vary.iter().map(|r| r.key.clone()).collect();
    let x0 = start(settings);
    // The initial simplex: the start and one step of a quarter box along each axis, toward
    // the side with more room.
    let mut simplex = vec![x0.clone()];
    for i in 0..x0.len() {
        let mut v = x0.clone();
        v[i] += if x0[i] <= 0.5 { 0.25 } else { -0.25 };
        simplex.push(v);
    }
    let solver = NelderMead::new(simplex)
        .with_sd_tolerance(settings.area_tolerance)
        .map_err(|e| e.to_string())?;
    let search = Search {
        settings,
        keys,
        evaluated: Mutex::new(Evaluated::default()),
    };
    let result = Executor::new(search, solver)
        .configure(|s| s.max_iters(settings.max_iterations))
        .run()
        .map_err(|e| e.to_string())?;
    let iterations = result.state().get_iter();
    let termination = result.state().get_termination_status().to_string();
    let evaluated = result
        .problem
        .problem
        .ok_or("the search lost its problem")?
        .evaluated
        .into_inner()
        .map_err(|_| "poisoned".to_string())?;
    let (_, values, row, outcome) = evaluated.best.ok_or("no design was evaluated")?;
    Ok(Optimum {
        values,
        row,
        outcome,
        trace: evaluated.trace.into_iter().map(|(_, r)| r).collect(),
        iterations,
        termination,
    })
}
