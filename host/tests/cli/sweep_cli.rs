//! `perch sweep` and `perch optimize` as a user runs them: a sweep killed with SIGKILL and
//! restarted equals an uninterrupted one; shards merge into the whole sweep and a missing or
//! overlapping shard is refused; the optimum over the stiffness agrees with a 1-D sweep.
//!
//! Designs run at the resolution `fast` to keep the suite quick; what is checked (resume,
//! merge, agreement) does not depend on it.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

const PERCH: &str = env!("CARGO_BIN_EXE_perch");

fn perch(args: &[&str]) -> Command {
    let mut c = Command::new(PERCH);
    c.args(args).env("RAYON_NUM_THREADS", "2");
    for v in [
        "SLURM_ARRAY_TASK_ID",
        "SLURM_ARRAY_TASK_MIN",
        "SLURM_ARRAY_TASK_MAX",
        "SLURM_ARRAY_TASK_COUNT",
    ] {
        c.env_remove(v);
    }
    c
}

fn ok(out: Output) -> String {
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "perch failed: {text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    text
}

/// The CSV without its timing columns (the last four of every line).
fn without_timing(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines()
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            f[..f.len() - 4].join(",")
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// Four designs of the nominal airframe over stiffness × damping (fast resolution, F alone:
/// what is tested is the journal, the resume and the shards, not the basin, which
/// `a_sweep_certifies_f_and_its_basin` covers).
fn sweep_args(out: &Path) -> Vec<String> {
    [
        "sweep",
        "--grid",
        "stiffness_nm_per_deg=0.003:0.006:2",
        "--grid",
        "damping_nms_per_deg=0.0008:0.0016:2:log",
        "--resolution",
        "fast",
        "--no-basin",
        "--out",
    ]
    .iter()
    .map(ToString::to_string)
    .chain([out.display().to_string()])
    .collect()
}

fn args_ref(v: &[String]) -> Vec<&str> {
    v.iter().map(String::as_str).collect()
}

fn journal_lines(dir: &Path) -> usize {
    std::fs::read_to_string(dir.join("sweep.jsonl"))
        .map(|t| t.matches('\n').count())
        .unwrap_or(0)
}

#[test]
fn a_killed_sweep_resumes_to_the_uninterrupted_result_and_shards_merge_strictly() {
    let tmp = tempfile::tempdir().unwrap();
    let whole = tmp.path().join("whole");
    let text = ok(perch(&args_ref(&sweep_args(&whole))).output().unwrap());
    assert!(text.contains("4 run now, 0 resumed"), "{text}");
    let reference = without_timing(&whole.join("sweep.csv"));
    assert_eq!(reference.lines().count(), 5, "{reference}");
    // F alone: the certified area is F's.
    for row in csv_rows(&whole.join("sweep.csv")) {
        assert_eq!(
            row["certified_area_deg2_s"], row["funnel_area_deg2_s"],
            "{row:?}"
        );
    }
    assert!(whole.join("sweep.png").exists() && whole.join("sweep.svg").exists());

    // Killed (SIGKILL) once the first design is in the journal, then restarted.
    let killed = tmp.path().join("killed");
    let mut child = perch(&args_ref(&sweep_args(&killed))).spawn().unwrap();
    let t0 = Instant::now();
    while journal_lines(&killed) == 0 {
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "no design finished"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let done = journal_lines(&killed);
    assert!(done < 4, "the sweep finished before it was killed");
    let text = ok(perch(&args_ref(&sweep_args(&killed))).output().unwrap());
    assert!(
        text.contains(&format!("{} run now, {done} resumed", 4 - done)),
        "{text}"
    );
    assert_eq!(without_timing(&killed.join("sweep.csv")), reference);
    // Run again: nothing left to do, same table.
    let text = ok(perch(&args_ref(&sweep_args(&killed))).output().unwrap());
    assert!(text.contains("0 run now, 4 resumed"), "{text}");
    assert_eq!(without_timing(&killed.join("sweep.csv")), reference);

    // The same sweep with the basin is another sweep: refused before any design runs.
    let with_basin: Vec<String> = sweep_args(&killed)
        .into_iter()
        .filter(|a| a != "--no-basin")
        .collect();
    let out = perch(&args_ref(&with_basin)).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("holds a different sweep"));

    // A different sweep in the same directory is refused.
    let mut other = sweep_args(&killed);
    other[2] = "stiffness_nm_per_deg=0.003:0.006:3".into();
    let out = perch(&args_ref(&other)).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("holds a different sweep"));

    // Shards: the real thing runs one shard; the others are cut from the whole sweep's rows.
    let shard = |i: usize| -> PathBuf { tmp.path().join(format!("shard-{i}")) };
    let mut a = sweep_args(&shard(1));
    a.extend(["--shard".to_string(), "1/3".to_string()]);
    ok(perch(&args_ref(&a)).output().unwrap());
    let rows = std::fs::read_to_string(whole.join("sweep.jsonl")).unwrap();
    let spec: serde_json::Value =
        serde_json::from_slice(&std::fs::read(whole.join("sweep-spec.json")).unwrap()).unwrap();
    for i in [0usize, 2] {
        std::fs::create_dir_all(shard(i)).unwrap();
        let mut s = spec.clone();
        s["shard"] = serde_json::json!({"index": i, "count": 3});
        std::fs::write(shard(i).join("sweep-spec.json"), s.to_string()).unwrap();
        let mine: String = rows
            .lines()
            .filter(|l| {
                let v: serde_json::Value = serde_json::from_str(l).unwrap();
                v["design"].as_u64().unwrap() as usize % 3 == i
            })
            .map(|l| format!("{l}\n"))
            .collect();
        std::fs::write(shard(i).join("sweep.jsonl"), mine).unwrap();
    }
    let merged = tmp.path().join("merged");
    let m = |dirs: &[PathBuf]| {
        let mut args = vec!["sweep".to_string(), "merge".to_string()];
        args.extend(dirs.iter().map(|d| d.display().to_string()));
        args.extend(["--out".to_string(), merged.display().to_string()]);
        perch(&args_ref(&args)).output().unwrap()
    };
    ok(m(&[shard(0), shard(1), shard(2)]));
    assert_eq!(without_timing(&merged.join("sweep.csv")), reference);
    assert!(merged.join("sweep.png").exists());

    let missing = m(&[shard(0), shard(2)]);
    assert_eq!(missing.status.code(), Some(2));
    let err = String::from_utf8_lossy(&missing.stderr);
    assert!(
        err.contains("missing designs: 1 of 4") && err.contains("missing shards: 1/3"),
        "{err}"
    );
    let overlap = m(&[shard(0), shard(1), shard(0)]);
    assert_eq!(overlap.status.code(), Some(2));
    let err = String::from_utf8_lossy(&overlap.stderr);
    assert!(err.contains("overlapping shards: design 0"), "{err}");
}

/// The rows of a `sweep.csv`, by column name.
fn csv_rows(path: &Path) -> Vec<std::collections::HashMap<String, String>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    lines
        .map(|l| {
            header
                .iter()
                .cloned()
                .zip(l.split(',').map(String::from))
                .collect()
        })
        .collect()
}

/// A sweep certifies F ∪ basin by default: on both designs the certified area is F's and
/// more, the basin's share of the true area is in the coverage, and F's own area has its
/// column.
#[test]
fn a_sweep_certifies_f_and_its_basin() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("sweep");
    ok(perch(&[
        "sweep",
        "--grid",
        "stiffness_nm_per_deg=0.004:0.006:2",
        "--resolution",
        "fast",
        "--out",
        &out.display().to_string(),
    ])
    .output()
    .unwrap());
    let rows = csv_rows(&out.join("sweep.csv"));
    assert_eq!(rows.len(), 2);
    for row in rows {
        let num = |k: &str| row[k].parse::<f64>().unwrap();
        let (f, certified, truth) = (
            num("funnel_area_deg2_s"),
            num("certified_area_deg2_s"),
            num("true_area_deg2_s"),
        );
        assert_eq!(row["proved"], "yes", "{row:?}");
        assert_eq!(row["funnel_kind"], "polynomial", "{row:?}");
        // The basin adds at least 2 % of the true area beyond F (it adds about 10 % at the
        // nominal airframe), and the coverage is the certified set's.
        assert!(certified >= f + 0.02 * truth, "{row:?}");
        assert!(
            (num("coverage") - certified / truth).abs() < 1e-9,
            "{row:?}"
        );
    }
}

/// `perch optimize` certifies F ∪ basin by default: its sweep identity records no `basin`
/// key (the default), and the best design's artifact carries basin cells.
#[test]
fn optimize_certifies_f_and_its_basin_by_default() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("opt");
    ok(perch(&[
        "optimize",
        "--vary",
        "stiffness_nm_per_deg=0.004:0.006",
        "--resolution",
        "fast",
        "--max-iterations",
        "1",
        "--out",
        &out.display().to_string(),
    ])
    .output()
    .unwrap());
    let spec: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("sweep-spec.json")).unwrap()).unwrap();
    assert!(spec["spec"].get("basin").is_none(), "{spec}");
    let funnel: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("funnel.json")).unwrap()).unwrap();
    assert!(!funnel["basin"]["cells"].as_array().unwrap().is_empty());
    for row in csv_rows(&out.join("sweep.csv")) {
        let num = |k: &str| row[k].parse::<f64>().unwrap();
        assert!(
            num("certified_area_deg2_s") > num("funnel_area_deg2_s"),
            "{row:?}"
        );
    }
}

/// The stiffness alone: Nelder–Mead's optimum of the certified area (of F, `--no-basin`, both
/// sides) lies within one grid step of the best design of a 1-D sweep over the same bounds (the certified area peaks inside
/// them, near 0.016 N m/deg). The search starts near the lower bound.
#[test]
fn the_optimum_stiffness_agrees_with_a_one_dimensional_sweep() {
    let tmp = tempfile::tempdir().unwrap();
    let (lo, hi, n) = (0.010, 0.022, 7);
    let step = (hi - lo) / (n - 1) as f64;
    let sweep = tmp.path().join("sweep");
    ok(perch(&[
        "sweep",
        "--grid",
        &format!("stiffness_nm_per_deg={lo}:{hi}:{n}"),
        "--resolution",
        "fast",
        "--no-basin",
        "--out",
        &sweep.display().to_string(),
    ])
    .output()
    .unwrap());
    let rows: Vec<(f64, f64)> = std::fs::read_to_string(sweep.join("sweep.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[1].parse().unwrap(), f[3].parse().unwrap_or(0.0))
        })
        .collect();
    let (best_k, best_area) = rows
        .iter()
        .copied()
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap();

    let out = tmp.path().join("opt");
    let text = ok(perch(&[
        "optimize",
        "--set",
        "stiffness_nm_per_deg=0.011",
        "--vary",
        &format!("stiffness_nm_per_deg={lo}:{hi}"),
        "--resolution",
        "fast",
        "--no-basin",
        "--max-iterations",
        "15",
        "--tolerance",
        "5",
        "--out",
        &out.display().to_string(),
    ])
    .output()
    .unwrap());
    let best: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("best.json")).unwrap()).unwrap();
    let k = best["design"]["stiffness_nm_per_deg"].as_f64().unwrap();
    let area = best["certified_area_deg2_s"].as_f64().unwrap();
    assert!(
        (k - best_k).abs() <= step + 1e-12,
        "optimum {k} ({area:.1} deg²/s) vs the sweep's best {best_k} ({best_area:.1} deg²/s), grid step {step}\n{text}"
    );
    for f in [
        "funnel.json",
        "funnel.bin",
        "funnel.png",
        "sweep.csv",
        "sweep.png",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
}
