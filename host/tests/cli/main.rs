//! The `perch` command line as a user runs it: one test binary (one link of clarabel and
//! OpenBLAS) holding a module per subcommand or concern. Each module spawns the built `perch`
//! binary and reads what it writes.

mod cli_funnel;
mod cli_hardening;
mod cli_output_sets;
mod cli_signing;
mod cli_stdout;
mod cli_truth;
mod cli_verify;
mod roa_cli;
mod sweep_cli;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The nominal `perch funnel` (with its basin) as a user runs it: its stdout and the files of
/// its set, computed once per run of this binary (the directory is gone afterwards) and
/// written into `dir/name` for each test that reads it, so that the tests of what the run
/// writes, of `perch verify` and of `perch sign` share one run.
pub fn nominal_set(dir: &Path, name: &str) -> (PathBuf, String) {
    /// Each file's name and bytes, and the run's stdout.
    type Set = (Vec<(String, Vec<u8>)>, String);
    static SET: OnceLock<Set> = OnceLock::new();
    let (files, stdout) = SET.get_or_init(|| {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("nominal");
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_perch"))
            .args(["funnel", "--out", out.to_str().unwrap()])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let files = ["funnel.json", "funnel.bin", "funnel.png", "funnel.svg"]
            .map(|f| (f.to_string(), std::fs::read(out.join(f)).unwrap()))
            .to_vec();
        (files, String::from_utf8_lossy(&o.stdout).into_owned())
    });
    let out = dir.join(name);
    std::fs::create_dir_all(&out).unwrap();
    for (f, bytes) in files {
        std::fs::write(out.join(f), bytes).unwrap();
    }
    (out, stdout.clone())
}
