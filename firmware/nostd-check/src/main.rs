//! no_std link check of perch-firmware: exercises the real API (funnel encode/decode, frame
//! decoding, supervisor step, decision encoding) so that all of it is linked. It must never
//! use std or an allocator; if either sneaks in through a dependency, the build or the symbol
//! check in scripts/nostd-check.sh fails.
#![no_std]
#![no_main]

use core::hint::black_box;
use core::panic::PanicInfo;

use perch_firmware::perch_shared::funnel::signature::{self, Seal, TRAILER_LEN, Trust};
use perch_firmware::perch_shared::funnel::{MAX_ENCODED_LEN, example};
use perch_firmware::{Decision, Input, LandedState, Supervisor, SupervisorConfig, Verdict};

#[panic_handler]
fn panic(_: &PanicInfo) -> ! {
    loop {
        core::hint::spin_loop();
    }
}

/// Unwinding is disabled (panic = "abort"); some host toolchains still reference it.
#[cfg(target_arch = "x86_64")]
#[unsafe(no_mangle)]
pub extern "C" fn rust_eh_personality() {}

/// Boot: decode the artifact into a supervisor (measured as its own root by
/// scripts/stack-sizes.sh: the boot path's stack).
#[inline(never)]
fn boot(sup: &mut Supervisor, config: SupervisorConfig, artifact: &[u8]) {
    sup.init(config, black_box(artifact));
}

/// One frame through the supervisor (raw bytes, then the contact verdict): measured as its own
/// root by scripts/stack-sizes.sh (the decision path's stack).
#[inline(never)]
fn decide(sup: &mut Supervisor, bytes: &[u8], now_us: u64) -> Option<Decision> {
    let mut last = None;
    sup.push_bytes_with(black_box(bytes), now_us, |d| last = Some(d));
    last.or_else(|| sup.step(Input::Landed(LandedState::OnGround), now_us))
}

fn run() -> i32 {
    let mut artifact = [0u8; MAX_ENCODED_LEN + TRAILER_LEN];
    let Ok(funnel) = example::ellipse_with_nose_barrier() else { return 2 };
    let Ok(n) = funnel.encode(&mut artifact) else { return 3 };
    // Signed with a fixed (public, test-only) key that the configuration trusts, so the
    // signature check and Ed25519 verification are linked and run too.
    let secret = black_box([0x42u8; 32]);
    let Some((canonical, trailer)) = artifact.split_at_mut_checked(n) else { return 8 };
    let seal = Seal::sign(&secret, canonical);
    let Some(t) = trailer.get_mut(..TRAILER_LEN) else { return 8 };
    t.copy_from_slice(&seal.to_trailer());
    let Ok(trust) = Trust::none().with_key(&signature::public_key_of(&secret)) else { return 9 };
    let config = SupervisorConfig { artifact_trust: trust, ..SupervisorConfig::default() };
    // The supervisor lives where the application places it (here: this frame, built on an
    // empty artifact, a permanent NO-GO); boot checks the seal and decodes the artifact into
    // it in place.
    let mut sup = Supervisor::new(SupervisorConfig::default(), &[]);
    boot(&mut sup, config, &artifact[..n + TRAILER_LEN]);
    if sup.funnel_error().is_some() {
        return 4;
    }
    let _ = sup.step(Input::Heartbeat, 0);
    let _ = sup.step(Input::Landed(LandedState::Landing), 0);
    // 97° nose-up (yaw 0, pitch 97°), no rates: inside the example funnel; 20 samples at
    // 200 Hz for the estimator's window.
    let half = 97.0f64.to_radians() / 2.0;
    let q = [libm_cos(half) as f32, 0.0, libm_sin(half) as f32, 0.0];
    for k in 1..=20u64 {
        let _ = sup.step(Input::Attitude { quaternion: q, body_rates_rad_s: [0.0; 3] }, k * 5_000);
    }
    // Raw bytes (garbage here, only to link the decoder), then ON_GROUND.
    let garbage = [0xFD, 0x09, 0x00, 0x00, 0x00, 0x01, 0x01, 0x00, 0x00, 0x00];
    let Some(d) = decide(&mut sup, &garbage, 105_000) else { return 5 };
    let mut out = [0u8; perch_firmware::decision::MAX_DECISION_BYTES];
    let header = perch_firmware::mavlink::MavHeader { system_id: 1, component_id: 191, sequence: 0 };
    if d.write_mavlink(header, 12, 1, 1, &mut out).is_err() {
        return 6;
    }
    if black_box(d.verdict) == Verdict::Go { 0 } else { 7 }
}

fn libm_cos(x: f64) -> f64 {
    // Taylor series: enough for a link check (the value only needs to be close to cos).
    let x2 = x * x;
    1.0 - x2 / 2.0 + x2 * x2 / 24.0 - x2 * x2 * x2 / 720.0 + x2 * x2 * x2 * x2 / 40320.0
}

fn libm_sin(x: f64) -> f64 {
    let x2 = x * x;
    x * (1.0 - x2 / 6.0 + x2 * x2 / 120.0 - x2 * x2 * x2 / 5040.0 + x2 * x2 * x2 * x2 / 362880.0)
}

#[cfg(target_os = "linux")]
unsafe extern "C" {
    fn _exit(code: i32) -> !;
}

/// The check proper: run it and exit with its result. On the host the exit code is the check
/// result: 0 = the supervisor said GO for a state inside the example funnel.
extern "C" fn start_rust() -> ! {
    let code = run();
    #[cfg(target_os = "linux")]
    // SAFETY: libc `_exit` takes an int, needs no libc initialisation and never returns.
    unsafe {
        _exit(code)
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = black_box(code);
        loop {
            core::hint::spin_loop();
        }
    }
}

/// Entry point without a C runtime. The kernel enters `_start` with the stack 16-byte aligned
/// and no return address, so a plain function would run misaligned: realign and call.
#[cfg(target_arch = "x86_64")]
#[unsafe(naked)]
#[unsafe(no_mangle)]
pub extern "C" fn _start() -> ! {
    core::arch::naked_asm!("xor ebp, ebp", "and rsp, -16", "call {entry}", "ud2", entry = sym start_rust)
}

/// Entry point on other targets (linked and measured, not run here).
#[cfg(not(target_arch = "x86_64"))]
#[unsafe(no_mangle)]
pub extern "C" fn _start() -> ! {
    start_rust()
}
