//! perch-tests: cross-crate end-to-end tests live in `tests/tests/`; what several of them share
//! lives here.

use perch_host::funnel::pipeline::FunnelOutcome;
use perch_shared::model::RAD_PER_DEG;
use perch_shared::sim::{self, SimSettings};

/// Simulates every state of an `n × n` grid over the funnel's region that the funnel accepts
/// (offset by `offset` of a cell from the pipeline's own grids) with the true dynamics, and
/// panics naming the first one that does not perch. Returns how many states were inside.
pub fn assert_grid_inside_perches(o: &FunnelOutcome, n: usize, offset: f64) -> usize {
    let af = &o.truth.airframe;
    let eq = &o.truth.equilibrium;
    let (q, r) = (o.region.q_a_deg, o.region.q_a_dot_deg_s);
    let mut inside = 0;
    for i in 0..n {
        for j in 0..n {
            let qd = q.0 + (q.1 - q.0) * (i as f64 + offset) / n as f64;
            let rd = r.0 + (r.1 - r.0) * (j as f64 + offset) / n as f64;
            let x = [qd * RAD_PER_DEG, rd * RAD_PER_DEG];
            if !o.funnel.inside(x) {
                continue;
            }
            inside += 1;
            let out = sim::simulate(af, eq, x, &SimSettings::default(), |_, _| {});
            assert!(
                out.is_perched(),
                "m = {}: ({qd:.3}, {rd:.2}) is inside the funnel but {out:?}",
                af.mass_kg
            );
        }
    }
    inside
}

/// The Python ground-station tools of the MAVLink tests, from the project's own
/// `scripts/py-venv.sh` (a venv under the target directory with pinned pymavlink and MAVProxy).
#[derive(Debug, Clone)]
pub struct PythonTools {
    /// The venv's interpreter (imports pymavlink).
    pub python: std::path::PathBuf,
    /// `mavproxy.py`.
    pub mavproxy: std::path::PathBuf,
    /// `mavlogdump.py`.
    pub mavlogdump: std::path::PathBuf,
}

/// Makes (once) and returns the tools' venv `target_dir/py-tools-venv`. Panics, so the calling
/// test FAILS, when the venv cannot be made or pymavlink or MAVProxy cannot be installed: a
/// missing tool is never a silent pass.
pub fn python_tools(target_dir: &std::path::Path) -> PythonTools {
    let venv = target_dir.join("py-tools-venv");
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/py-venv.sh");
    let out = std::process::Command::new("bash")
        .arg(&script)
        .arg(&venv)
        .output()
        .unwrap_or_else(|e| panic!("run {}: {e}", script.display()));
    assert!(
        out.status.success(),
        "FAILED to provide pymavlink and MAVProxy ({}): {}{}",
        script.display(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let bin = venv.join("bin");
    PythonTools {
        python: bin.join("python"),
        mavproxy: bin.join("mavproxy.py"),
        mavlogdump: bin.join("mavlogdump.py"),
    }
}

/// The `perch-sitl` binary of this build: `PERCH_SITL_BIN` if set, else built once per test
/// binary with the same profile and target directory as the test itself (cargo gives an
/// integration test only its own package's binaries).
pub fn sitl_bin() -> &'static std::path::Path {
    use std::path::{Path, PathBuf};
    static BIN: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    BIN.get_or_init(|| {
        if let Ok(p) = std::env::var("PERCH_SITL_BIN") {
            return PathBuf::from(p);
        }
        let exe = std::env::current_exe().expect("test executable path");
        // target/<profile>/deps/<test> -> target/<profile>
        let profile_dir = exe
            .parent()
            .and_then(Path::parent)
            .expect("target profile dir")
            .to_path_buf();
        let profile = profile_dir
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or("debug")
            .to_owned();
        let target_dir = profile_dir.parent().expect("target dir").to_path_buf();
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let mut cmd = std::process::Command::new(cargo);
        cmd.args(["build", "--quiet", "-p", "perch-hil", "--bin", "perch-sitl"]);
        match profile.as_str() {
            "debug" => {}
            "release" => {
                cmd.arg("--release");
            }
            other => {
                cmd.args(["--profile", other]);
            }
        }
        cmd.env("CARGO_TARGET_DIR", &target_dir);
        let status = cmd.status().expect("run cargo build for perch-sitl");
        assert!(status.success(), "building perch-sitl failed");
        profile_dir.join("perch-sitl")
    })
}
