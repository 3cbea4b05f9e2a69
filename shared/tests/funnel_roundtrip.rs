//! The funnel artifact across its two encodings: JSON and binary round-trip bit-exactly and
//! evaluate identically; corrupted artifacts are refused with the problem named.
use perch_shared::funnel::{
    Barrier, Constraint, Funnel, FunnelData, FunnelError, MAX_BARRIERS, MAX_ENCODED_LEN, PolyRole,
    PostHocCheck, SolverStatus, SolverStep, example,
};
use perch_shared::interval::Interval;
use perch_shared::model::RAD_PER_DEG;
use perch_shared::poly::{EXPONENTS, MAX_DEGREE, Poly2, n_monomials};
use proptest::prelude::*;

fn encode(f: &Funnel) -> Vec<u8> {
    let mut buf = vec![0u8; MAX_ENCODED_LEN];
    let n = f.encode(&mut buf).unwrap();
    buf.truncate(n);
    buf
}

/// Coefficients that stress float printing/parsing: random magnitudes over many decades,
/// negative zero and subnormals.
fn arb_coefficient() -> impl Strategy<Value = f64> {
    prop_oneof![
        8 => (-1.0f64..1.0, -30i32..30).prop_map(|(m, e)| m * 10f64.powi(e)),
        1 => Just(-0.0),
        1 => Just(f64::MIN_POSITIVE / 3.0),
        1 => any::<f64>().prop_filter("finite", |v| v.is_finite()),
    ]
}

fn arb_poly() -> impl Strategy<Value = Poly2> {
    (0u8..=MAX_DEGREE).prop_flat_map(|d| {
        proptest::collection::vec(arb_coefficient(), n_monomials(d))
            .prop_map(move |c| Poly2::from_coefficients(d, &c).unwrap())
    })
}

fn arb_constraint() -> impl Strategy<Value = Constraint> {
    prop_oneof![
        Just(Constraint::Nose),
        Just(Constraint::Tail),
        Just(Constraint::Adhesion),
        Just(Constraint::Sliding),
        Just(Constraint::MaxForce),
    ]
}

fn arb_funnel() -> impl Strategy<Value = Funnel> {
    (
        arb_poly(),
        proptest::collection::vec(
            (arb_poly(), arb_constraint(), any::<bool>()),
            0..=MAX_BARRIERS,
        ),
        (1e-3f64..10.0, 1e-3f64..10.0, -3.0f64..3.0, -3.0f64..3.0),
        (
            0.0f64..1e-3,
            -1.0f64..1.0,
            0u16..50,
            proptest::option::of(0.0f64..=1.0),
        ),
    )
        .prop_map(|(v, barriers, (d0, d1, e0, e1), (res, eig, steps, cov))| {
            let mut data = example::ellipse_with_nose_barrier().unwrap().data().clone();
            data.v = v;
            data.scaling = [d0, d1];
            data.equilibrium = [e0, e1];
            data.barriers.clear();
            for (k, (p, c, exact)) in barriers.into_iter().enumerate() {
                let name = heapless::String::try_from(format!("b{k}").as_str()).unwrap();
                data.barriers
                    .push(Barrier {
                        name,
                        constraint: c,
                        exact,
                        poly: p,
                    })
                    .unwrap();
            }
            data.certificate.worst_coefficient_residual = res;
            data.certificate.min_gram_eigenvalue = eig;
            data.certificate.alternation_steps = steps;
            data.certificate
                .steps
                .push(SolverStep {
                    label: heapless::String::try_from("V-1").unwrap(),
                    status: SolverStatus::AlmostSolved,
                })
                .unwrap();
            data.certificate
                .checks
                .push(PostHocCheck {
                    name: heapless::String::try_from("gram-psd").unwrap(),
                    passed: true,
                    worst_value: Some(eig),
                })
                .unwrap();
            data.summary.coverage = cov;
            Funnel::new(data).unwrap()
        })
}

fn bits(f: &Funnel) -> Vec<u64> {
    let d = f.data();
    let mut out: Vec<u64> = d.v.coefficients().iter().map(|c| c.to_bits()).collect();
    for b in &d.barriers {
        out.extend(b.poly.coefficients().iter().map(|c| c.to_bits()));
    }
    out.extend(d.scaling.iter().chain(&d.equilibrium).map(|c| c.to_bits()));
    out
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    #[test]
    fn json_and_binary_round_trip_bit_exactly(f in arb_funnel(), pts in proptest::collection::vec((-4.0f64..4.0, -10.0f64..10.0), 8)) {
        let bin = encode(&f);
        let from_bin = Funnel::decode(&bin).unwrap();
        let json = serde_json::to_string(&f).unwrap();
        let from_json: Funnel = serde_json::from_str(&json).unwrap();
        prop_assert_eq!(&from_bin, &f);
        prop_assert_eq!(&from_json, &f);
        // Bit-exact (PartialEq would accept -0.0 == 0.0): compare bit patterns and bytes.
        prop_assert_eq!(bits(&from_bin), bits(&f));
        prop_assert_eq!(bits(&from_json), bits(&f));
        prop_assert_eq!(encode(&from_json), bin.clone());
        // JSON -> binary -> JSON gives the same text.
        prop_assert_eq!(serde_json::to_string(&from_bin).unwrap(), json);
        // Identical evaluation, bit for bit, point and box.
        for (q, qd) in pts {
            let x = [q, qd];
            let a = f.evaluate(x);
            let b = from_bin.evaluate(x);
            let c = from_json.evaluate(x);
            prop_assert_eq!(a.v.to_bits(), b.v.to_bits());
            prop_assert_eq!(a.v.to_bits(), c.v.to_bits());
            for ((ma, mb), mc) in a.margins().iter().zip(b.margins()).zip(c.margins()) {
                prop_assert_eq!(ma.to_bits(), mb.to_bits());
                prop_assert_eq!(ma.to_bits(), mc.to_bits());
            }
            prop_assert_eq!(f.inside(x), from_json.inside(x));
            let r = [0.01, 0.1];
            prop_assert_eq!(f.evaluate_around(x, r), from_bin.evaluate_around(x, r));
        }
    }

    #[test]
    fn any_single_byte_change_is_refused(f in arb_funnel(), at in any::<prop::sample::Index>(), flip in 1u8..=255) {
        let mut bin = encode(&f);
        let i = at.index(bin.len());
        bin[i] ^= flip;
        prop_assert!(Funnel::decode(&bin).is_err());
    }

    #[test]
    fn any_truncation_is_refused(f in arb_funnel(), at in any::<prop::sample::Index>()) {
        let bin = encode(&f);
        let n = at.index(bin.len());
        prop_assert!(Funnel::decode(&bin[..n]).is_err());
    }

    #[test]
    fn funnel_evaluation_matches_each_polynomial(f in arb_funnel(), q in -3.0f64..3.0, qd in -8.0f64..8.0) {
        // The packed all-polynomials fast path against each polynomial's own evaluation at
        // the same z; both are sums of rounded products: agree to 1e-12 of the absolute sum.
        let e = f.evaluate([q, qd]);
        let z = f.normalise([q, qd]);
        let abs_sum = |p: &Poly2| p.terms().map(|([i, j], c)| (c * z[0].powi(i32::from(i)) * z[1].powi(i32::from(j))).abs()).sum::<f64>();
        let tol = |p: &Poly2| 1e-12 * abs_sum(p) + 1e-300;
        let v = f.data().v.eval(z[0], z[1]);
        if v.is_finite() && e.v.is_finite() {
            prop_assert!((e.v - v).abs() <= tol(&f.data().v), "V {} vs {}", e.v, v);
        }
        for (m, b) in e.margins().iter().zip(&f.data().barriers) {
            let want = b.poly.eval(z[0], z[1]);
            if want.is_finite() && m.is_finite() {
                prop_assert!((m - want).abs() <= tol(&b.poly), "{m} vs {want}");
            }
        }
        prop_assert_eq!(e.margins().len(), f.n_barriers());
    }

    #[test]
    fn decoder_never_panics_on_garbage(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
        let _ = Funnel::decode(&bytes);
    }

    #[test]
    fn box_evaluation_contains_point_evaluations(
        f in arb_funnel(),
        c in (-2.0f64..2.0, -5.0f64..5.0), r in (0.0f64..0.05, 0.0f64..0.5),
        t in proptest::collection::vec((0.0f64..=1.0, 0.0f64..=1.0), 12),
    ) {
        let bx = f.evaluate_around([c.0, c.1], [r.0, r.1]);
        let xs = Interval::around(c.0, r.0);
        let ys = Interval::around(c.1, r.1);
        for (s, u) in t {
            let x = [xs.lo() + s * (xs.hi() - xs.lo()), ys.lo() + u * (ys.hi() - ys.lo())];
            let e = f.evaluate(x);
            // The enclosures hold the exact polynomial values; the f64 point evaluation differs
            // from those by rounding, relative 1e-12 of the value magnitude (stated tolerance:
            // normalised coordinates here reach |z| ~ 1e3 and coefficients 1e30, so absolute
            // slack would be meaningless).
            let slack = |v: f64, iv: Interval| 1e-12 * v.abs().max(iv.lo().abs()).max(iv.hi().abs());
            if bx.v.is_bounded() && e.v.is_finite() {
                prop_assert!(bx.v.lo() - slack(e.v, bx.v) <= e.v && e.v <= bx.v.hi() + slack(e.v, bx.v), "V {} not in {:?}", e.v, bx.v);
            }
            for (m, iv) in e.margins().iter().zip(bx.margins()) {
                if iv.is_bounded() && m.is_finite() {
                    prop_assert!(iv.lo() - slack(*m, *iv) <= *m && *m <= iv.hi() + slack(*m, *iv));
                }
            }
            // Soundness of the verdict: box inside ⇒ every point inside.
            if bx.inside() {
                prop_assert!(e.inside() || e.v > e.level - 1e-9 || e.margins().iter().any(|m| m.abs() < 1e-9));
            }
        }
    }
}

#[test]
fn json_is_readable_and_names_the_schema() {
    let f = example::ellipse_with_nose_barrier().unwrap();
    let json = serde_json::to_string_pretty(&f).unwrap();
    for key in [
        "\"magic\": \"perch-funnel\"",
        "\"format_version\": 5",
        "\"basin\"",
        "\"funnel_area_deg2_s\"",
        "\"parameter_box\"",
        "\"coordinates\": \"Pitch\"",
        "\"monomial_order\": \"GrlexX1GtX2\"",
        "\"NoseHitting\"",
        "\"certified_area_deg2_s\"",
    ] {
        assert!(json.contains(key), "{key} missing in\n{json}");
    }
}

/// The one constraint type keeps the artifact's format: its JSON name is its artifact name
/// (as it was when the artifact had its own enum), and postcard stores its index in Table II
/// order.
#[test]
fn constraint_names_and_order_are_the_artifact_format() {
    let names = [
        "NoseHitting",
        "TailForce",
        "SpineAdhesion",
        "UpwardSliding",
        "MaxForce",
    ];
    for (i, (c, name)) in Constraint::ALL.iter().zip(names).enumerate() {
        assert_eq!(c.artifact_name(), name);
        assert_eq!(serde_json::to_string(c).unwrap(), format!("\"{name}\""));
        let back: Constraint = serde_json::from_str(&format!("\"{name}\"")).unwrap();
        assert_eq!(back, *c);
        let mut buf = [0u8; 4];
        assert_eq!(postcard::to_slice(c, &mut buf).unwrap(), &[i as u8][..]);
    }
}

/// The solver status is one type from the SOS engine to the artifact: its JSON names and
/// postcard indices are the artifact format, and statuses added later come after `Other`.
#[test]
fn solver_status_names_and_order_are_the_artifact_format() {
    use perch_shared::funnel::SolverStatus as S;
    let all = [
        (S::Solved, "Solved"),
        (S::AlmostSolved, "AlmostSolved"),
        (S::PrimalInfeasible, "PrimalInfeasible"),
        (S::DualInfeasible, "DualInfeasible"),
        (S::AlmostPrimalInfeasible, "AlmostPrimalInfeasible"),
        (S::AlmostDualInfeasible, "AlmostDualInfeasible"),
        (S::MaxIterations, "MaxIterations"),
        (S::MaxTime, "MaxTime"),
        (S::NumericalError, "NumericalError"),
        (S::InsufficientProgress, "InsufficientProgress"),
        (S::Other, "Other"),
        (S::Unsolved, "Unsolved"),
        (S::CallbackTerminated, "CallbackTerminated"),
    ];
    for (i, (s, name)) in all.iter().enumerate() {
        assert_eq!(serde_json::to_string(s).unwrap(), format!("\"{name}\""));
        let mut buf = [0u8; 4];
        assert_eq!(postcard::to_slice(s, &mut buf).unwrap(), &[i as u8][..]);
    }
}

fn json_value() -> serde_json::Value {
    serde_json::to_value(example::ellipse_with_nose_barrier().unwrap()).unwrap()
}

fn load(v: serde_json::Value) -> Result<Funnel, String> {
    serde_json::from_value::<Funnel>(v).map_err(|e| e.to_string())
}

#[test]
fn json_loader_refuses_with_the_problem_named() {
    let mut v = json_value();
    v["header"]["format_version"] = 7.into();
    assert!(load(v).unwrap_err().contains("version 7 is not supported"));

    let mut v = json_value();
    v["header"]["magic"] = "perch-fennel".into();
    assert!(load(v).unwrap_err().contains("magic"));

    let mut v = json_value();
    v["v"]["coefficients"].as_array_mut().unwrap().pop();
    let e = load(v).unwrap_err();
    assert!(
        e.contains("V: needs 6 coefficients") && e.contains("dimension"),
        "{e}"
    );

    let mut v = json_value();
    v["barriers"][1]["poly"]["coefficients"][0] = serde_json::Value::Null; // serde_json's NaN
    assert!(load(v).is_err());

    let mut v = json_value();
    v["scaling"][0] = (-1.0).into();
    assert!(load(v).unwrap_err().contains("scaling D[0]"));

    let mut v = json_value();
    v["header"]["airframe"]["mass_kg"] = 0.2.into();
    assert!(load(v).unwrap_err().contains("airframe hash mismatch"));

    // Too many barriers: capacity 6.
    let mut v = json_value();
    let b = v["barriers"][0].clone();
    v["barriers"] = serde_json::Value::Array(vec![b; MAX_BARRIERS + 1]);
    assert!(load(v).is_err());

    let mut v = json_value();
    v["v"]["degree"] = 9.into();
    assert!(load(v).unwrap_err().contains("exceeds the maximum"));

    assert!(load(json_value()).is_ok());
}

#[test]
fn binary_non_finite_error_names_the_polynomial() {
    let e = FunnelError::NonFiniteCoefficient {
        polynomial: PolyRole::Barrier(2),
        index: 4,
    };
    assert_eq!(e.to_string(), "barrier 2: coefficient 4 is not finite");
}

#[test]
fn full_capacity_funnel_fits_the_maximum_encoded_length() {
    let mut data: FunnelData = example::ellipse_with_nose_barrier().unwrap().data().clone();
    let full = || Poly2::from_coefficients(MAX_DEGREE, &[f64::MAX; 45]).unwrap();
    data.v = full();
    data.barriers.clear();
    let name = heapless::String::try_from("x".repeat(24).as_str()).unwrap();
    for _ in 0..MAX_BARRIERS {
        data.barriers
            .push(Barrier {
                name: name.clone(),
                constraint: Constraint::MaxForce,
                exact: false,
                poly: full(),
            })
            .unwrap();
    }
    data.certificate.steps.clear();
    while data
        .certificate
        .steps
        .push(SolverStep {
            label: heapless::String::try_from("y".repeat(24).as_str()).unwrap(),
            status: SolverStatus::Other,
        })
        .is_ok()
    {}
    data.certificate.checks.clear();
    while data
        .certificate
        .checks
        .push(PostHocCheck {
            name: heapless::String::try_from("z".repeat(32).as_str()).unwrap(),
            passed: true,
            worst_value: Some(f64::MAX),
        })
        .is_ok()
    {}
    data.header.model_id = heapless::String::try_from("m".repeat(32).as_str()).unwrap();
    data.certificate.alternation_steps = u16::MAX;
    data.summary.true_area_deg2_s = Some(f64::MAX);
    data.summary.coverage = Some(1.0);
    // A full parameter box: MAX_UNCERTAIN keys, with the longest key names.
    let af = data.header.airframe;
    let keys = [
        "damping_nms_per_deg",
        "stiffness_nm_per_deg",
        "inertia_kgm2",
        "adhesion_alpha",
        "friction_mu",
        "mass_kg",
    ];
    assert_eq!(keys.len(), perch_shared::model::uncertain::MAX_UNCERTAIN);
    let ps: Vec<perch_shared::model::UncertainParameter> = keys
        .iter()
        .map(|k| {
            let field = perch_shared::model::AIRFRAME_FIELDS
                .iter()
                .find(|f| f.key == *k)
                .unwrap();
            let v = field.unit.from_si(field.get(&af));
            perch_shared::model::UncertainParameter::parse(&format!(
                "{k}={}:{}",
                0.99 * v,
                1.01 * v
            ))
            .unwrap()
        })
        .collect();
    data.proof.parameter_box = perch_shared::model::ParameterBox::new(&af, &ps).unwrap();
    let f = Funnel::new(data).unwrap();
    let bin = encode(&f);
    assert!(bin.len() <= MAX_ENCODED_LEN, "{}", bin.len());
    assert_eq!(Funnel::decode(&bin).unwrap(), f);
}

#[test]
fn example_geometry_in_degrees() {
    let f = example::ellipse_with_nose_barrier().unwrap();
    let at = |q: f64, qd: f64| f.inside([q * RAD_PER_DEG, qd * RAD_PER_DEG]);
    assert!(at(90.5, 0.0));
    assert!(!at(89.5, 0.0));
    assert!(at(106.0, 0.0));
    assert!(!at(107.5, 0.0)); // 97 + 7√2 = 106.9
    assert!(at(97.0, 71.0));
    assert!(!at(97.0, 73.0)); // tail barrier at 72°/s
    assert!(at(97.0, -84.0));
    assert!(!at(97.0, -85.5)); // ellipse at -84.85°/s
    // Monomial order is the documented grlex one.
    assert_eq!(EXPONENTS[3..6], [[2, 0], [1, 1], [0, 2]]);
}
