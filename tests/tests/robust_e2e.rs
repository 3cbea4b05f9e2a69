//! End to end, robust: `perch funnel --uncertain` proves one funnel for every parameter value
//! of a box; random states inside it, each re-simulated with `shared::sim` at random parameter
//! values of the box (vertices included), must all perch. The acceptance run (the issue's
//! ±10 % mass, ±20 % friction and adhesion box, 10,000 states × 10 parameter values) is the
//! ignored test at the end: a measurement, not part of the suite.

use perch_host::funnel::pipeline::{self, FunnelOutcome, FunnelSettings};
use perch_shared::model::{self, Airframe, ParameterBox, RAD_PER_DEG, UncertainParameter};
use perch_shared::proof::{self, Settings};
use perch_shared::sim::{self, SimSettings};

/// A reproducible uniform [0, 1) stream (an LCG: no dependency, the same draws every run).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn robust_funnel(keys: &[&str]) -> (FunnelOutcome, ParameterBox) {
    let af = Airframe::nominal();
    let ps: Vec<UncertainParameter> = keys
        .iter()
        .map(|k| UncertainParameter::parse(k).unwrap())
        .collect();
    let parameter_box = ParameterBox::new(&af, &ps).unwrap();
    let settings = FunnelSettings {
        parameter_box: parameter_box.clone(),
        ..FunnelSettings::default()
    };
    let o = pipeline::generate(&af, &settings, &|_, _, _| {}).expect("a proved robust funnel");
    assert!(o.funnel.data().proof.proved);
    assert_eq!(o.funnel.data().proof.parameter_box, parameter_box);
    (o, parameter_box)
}

/// Draws `states` random states inside the funnel (rejection over its region) and simulates
/// each at `per_state` parameter values: the vertices in turn, then uniform interior points.
/// Panics naming the first that does not perch; returns the number of simulations.
fn assert_random_states_perch(
    o: &FunnelOutcome,
    parameter_box: &ParameterBox,
    states: usize,
    per_state: usize,
    seed: u64,
) -> usize {
    let centre = o.funnel.data().header.airframe;
    let (q, r) = (o.region.q_a_deg, o.region.q_a_dot_deg_s);
    let mut rng = Lcg(seed);
    let mut runs = 0;
    let mut found = 0;
    let mut tries = 0;
    while found < states {
        tries += 1;
        assert!(tries < 1000 * states, "the funnel is nearly empty");
        let x = [
            (q.0 + (q.1 - q.0) * rng.next()) * RAD_PER_DEG,
            (r.0 + (r.1 - r.0) * rng.next()) * RAD_PER_DEG,
        ];
        if !o.funnel.inside(x) {
            continue;
        }
        found += 1;
        for k in 0..per_state {
            let af = if k < parameter_box.vertex_count() && found % 2 == 0 {
                parameter_box.vertex(&centre, k)
            } else {
                let u: Vec<f64> = (0..parameter_box.parameters.len())
                    .map(|_| rng.next())
                    .collect();
                parameter_box.at(&centre, &u)
            };
            let eq = model::equilibrium(&af).expect("equilibrium");
            let out = sim::simulate(&af, &eq, x, &SimSettings::default(), |_, _| {});
            runs += 1;
            assert!(
                out.is_perched(),
                "({:.3}°, {:.2}°/s) is inside the robust funnel but at {af:?}: {out:?}",
                x[0] / RAD_PER_DEG,
                x[1] / RAD_PER_DEG
            );
        }
    }
    runs
}

#[test]
fn a_robust_funnel_perches_from_random_states_at_random_parameter_values() {
    let (o, b) = robust_funnel(&["friction_mu=0.24:0.36", "adhesion_alpha=0.8:1.2"]);
    // The shared prover, single-threaded, on the artifact as written, over its box.
    let report = proof::prove(&o.funnel, Settings::default());
    assert!(report.outcome.is_proved(), "{report:?}");
    let robust = o.robust.as_ref().expect("the robust truth");
    assert!(robust.coverage > 0.5, "coverage {}", robust.coverage);
    let runs = assert_random_states_perch(&o, &b, 400, 5, 11);
    assert_eq!(runs, 2000);
}

/// The acceptance run: run with `cargo test --release -p perch-tests --test robust_e2e --
/// --ignored`; it prints the coverage and the number of simulations.
#[test]
#[ignore = "acceptance measurement: minutes, not part of the suite"]
fn acceptance_box_ten_thousand_states_at_ten_parameter_values() {
    let (o, b) = robust_funnel(&[
        "mass_kg=0.36:0.44",
        "friction_mu=0.24:0.36",
        "adhesion_alpha=0.8:1.2",
    ]);
    let robust = o.robust.as_ref().expect("the robust truth");
    println!(
        "coverage of the robust true ROA: {:.1} %",
        100.0 * robust.coverage
    );
    let runs = assert_random_states_perch(&o, &b, 10_000, 10, 23);
    println!("{runs} simulations, every one perched");
}
