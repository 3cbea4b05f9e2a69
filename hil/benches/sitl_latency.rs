//! Frame published → decision received, over real iceoryx2 to a `perch-sitl supervisor` child
//! process hosting perch-firmware, and the firmware's share of it in-process.
//!
//! `cargo bench -p perch-hil --bench sitl_latency`. Criterion reports the mean and median per
//! round trip; for p50/p99 use `perch-sitl replay LOG --fast --repeat N` (see docs/sitl.md).

use std::process::{Command, Stdio};
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};

use perch_hil::aircraft::{ApproachConfig, FlightPlan, Link, SharedSimTruth, TouchdownState, fly};
use perch_hil::funnel_io::{TestFunnelSpec, test_funnel_at_scale};
use perch_hil::link::{DirectLink, LockstepLink};
use perch_hil::supervisor::{DecisionEngine, FirmwareEngine, SupervisorCore, sitl_firmware_config};
use perch_hil::telemetry::{Faults, TelemetryConfig};
use perch_hil::transport::{self, Transport};
use perch_hil::wire::{DecisionRecord, TelemetryFrame};
use perch_shared::funnel::file::{self, Encoding, encode_binary};
use perch_shared::model::Airframe;

/// Records every frame a flight sends (for replaying the same frames in the benchmark).
struct Tap<'a, L: Link>(&'a mut L, Vec<TelemetryFrame>);
impl<L: Link> Link for Tap<'_, L> {
    fn send(
        &mut self,
        f: TelemetryFrame,
    ) -> Result<Vec<DecisionRecord>, perch_hil::aircraft::LinkError> {
        self.1.push(f);
        self.0.send(f)
    }
}

/// The SITL configuration with development trust, as `--allow-unsigned`: the uncertified
/// test funnel is unsigned.
fn dev_config() -> perch_firmware::SupervisorConfig {
    perch_firmware::SupervisorConfig {
        artifact_trust: perch_shared::funnel::signature::Trust::none().allowing_unsigned(),
        ..sitl_firmware_config()
    }
}

fn setup() -> (Vec<u8>, Vec<TelemetryFrame>, perch_shared::funnel::Funnel) {
    let af = Airframe::nominal();
    let truth = SharedSimTruth::new(af).expect("equilibrium");
    let funnel = test_funnel_at_scale(
        &af,
        truth.equilibrium().q_a_rad,
        &TestFunnelSpec::default(),
        0.6,
    )
    .expect("funnel");
    let artifact = encode_binary(&funnel).expect("encode");
    let engine = FirmwareEngine::new(dev_config(), &artifact).expect("engine");
    let mut direct = DirectLink {
        core: SupervisorCore::new(engine),
    };
    let mut tap = Tap(&mut direct, Vec::new());
    let spec = TestFunnelSpec::default();
    let centre = TouchdownState {
        q_a_deg: truth.equilibrium().q_a_rad.to_degrees() + spec.centre_offset_deg,
        q_a_dot_deg_s: spec.centre_rate_deg_s,
    };
    let plan = FlightPlan::new(0, centre, ApproachConfig::default(), 1);
    fly(
        &plan,
        TelemetryConfig::default(),
        Faults::default(),
        2,
        &truth,
        &mut tap,
    )
    .expect("flight");
    let frames = tap.1;
    (artifact, frames, funnel)
}

fn bench(c: &mut Criterion) {
    let (artifact, frames, funnel) = setup();

    // The firmware's share: one frame through SupervisorCore<FirmwareEngine>, in-process.
    let mut core =
        SupervisorCore::new(FirmwareEngine::new(dev_config(), &artifact).expect("engine"));
    let mut i = 0usize;
    let mut shift = 0u64;
    c.bench_function("firmware on_frame (in-process)", |b| {
        b.iter(|| {
            let mut f = frames[i];
            f.receive_time_us += shift;
            core.on_frame(&f, |r| {
                std::hint::black_box(r);
            });
            i += 1;
            if i == frames.len() {
                i = 0;
                shift += 20_000_000;
            }
        })
    });

    // The worst frame: the ON_GROUND frame that makes the contact verdict (estimate over the
    // window, time pieces, subdivided judgement), on the engine state just before it.
    let mut engine = FirmwareEngine::new(dev_config(), &artifact).expect("engine");
    let mut out = Vec::new();
    let mut verdict_frame = None;
    for f in &frames {
        let before = engine.clone();
        out.clear();
        engine.process(f.frame_bytes(), f.receive_time_us, &mut out);
        if out
            .iter()
            .any(|d| d.event == perch_hil::wire::DecisionEvent::ContactVerdict)
        {
            verdict_frame = Some((before, *f));
            break;
        }
    }
    let (before, f) = verdict_frame.expect("the flight has a contact verdict");
    c.bench_function("firmware contact verdict frame (in-process)", |b| {
        b.iter_batched_ref(
            || (before.clone(), Vec::with_capacity(4)),
            |(e, out)| e.process(f.frame_bytes(), f.receive_time_us, out),
            criterion::BatchSize::SmallInput,
        )
    });

    // The whole path between processes.
    let dir = std::env::temp_dir().join(format!("perch-sitl-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let funnel_path = dir.join("funnel.json");
    file::save(&funnel_path, &funnel, Encoding::Json).expect("write funnel");
    let prefix = transport::generated_prefix("bench");
    let mut child = Command::new(env!("CARGO_BIN_EXE_perch-sitl"))
        .args(["supervisor", "--funnel"])
        .arg(&funnel_path)
        .args(["--allow-unsigned", "--service-prefix", &prefix])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start the supervisor");
    let t = Transport::open("perch_bench", Some(&prefix)).expect("transport");
    let mut link = LockstepLink::connect(&t, 1, Duration::from_secs(10), Duration::from_secs(2))
        .expect("supervisor up");
    let mut i = 0usize;
    let mut shift = 0u64;
    c.bench_function(
        "frame published -> decision received (iceoryx2, two processes)",
        |b| {
            b.iter(|| {
                let mut f = frames[i];
                f.receive_time_us += shift;
                f.flight_id += u32::try_from(shift / 20_000_000).unwrap_or(0);
                std::hint::black_box(link.send(f).expect("answer"));
                i += 1;
                if i == frames.len() {
                    i = 0;
                    shift += 20_000_000;
                }
            })
        },
    );
    drop(link);
    transport::send_terminate(child.id());
    let _ = child.wait();
    drop(t);
    let _ = transport::remove_domain_leftovers(&prefix);
    let _ = std::fs::remove_dir_all(&dir);
}

criterion_group!(benches, bench);
criterion_main!(benches);
