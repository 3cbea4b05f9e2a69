//! Standard output of every printing `perch` command: a reader that went away (a closed
//! pipe, `| head -1`) ends the command quietly with status 0, never a panic; `perch eval`
//! streams its rows.

use std::path::Path;
use std::process::{Command, Output, Stdio};

/// Runs perch with its stdout a pipe whose reading end is already closed.
fn perch_into_closed_pipe(args: &[&str]) -> Output {
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let child = Command::new(env!("CARGO_BIN_EXE_perch"))
        .args(args)
        .stdout(writer)
        .stderr(Stdio::piped())
        .spawn()
        .expect("the perch binary runs");
    child.wait_with_output().unwrap()
}

fn assert_quiet(out: &Output, what: &str) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{what}: {stderr}");
    assert!(!stderr.contains("panicked"), "{what}: {stderr}");
    assert!(!stderr.contains("Broken pipe"), "{what}: {stderr}");
}

#[test]
fn a_closed_stdout_ends_every_printing_command_quietly() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let truth_out = d.join("truth");
    let out = perch_into_closed_pipe(&["truth", "--out", truth_out.to_str().unwrap()]);
    assert_quiet(&out, "truth");
    assert!(truth_out.join("truth.json").exists());

    let vdp = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/systems/van_der_pol.json");
    let out = perch_into_closed_pipe(&["roa", vdp.to_str().unwrap()]);
    assert_quiet(&out, "roa");

    let funnel = d.join("funnel.bin");
    perch_shared::funnel::file::save(
        &funnel,
        &perch_shared::funnel::example::ellipse_with_nose_barrier().unwrap(),
        perch_shared::funnel::file::Encoding::Binary,
    )
    .unwrap();
    let points = d.join("points.csv");
    let mut csv = String::from("q_a_deg,q_a_dot_deg_s\n");
    for i in 0..20_000 {
        csv.push_str(&format!(
            "{},{}\n",
            80.0 + (i % 40) as f64,
            -100.0 + (i % 200) as f64
        ));
    }
    std::fs::write(&points, csv).unwrap();
    let args = [
        "eval",
        funnel.to_str().unwrap(),
        "--points",
        points.to_str().unwrap(),
    ];
    let out = perch_into_closed_pipe(&args);
    assert_quiet(&out, "eval");

    // a reader that takes one line and goes away, as `| head -1` does
    let mut child = Command::new(env!("CARGO_BIN_EXE_perch"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdout = std::io::BufReader::new(child.stdout.take().unwrap());
    let mut first = String::new();
    std::io::BufRead::read_line(&mut stdout, &mut first).unwrap();
    assert!(first.starts_with("q_a_deg,q_a_dot_deg_s,inside,part,v"));
    drop(stdout);
    let out = child.wait_with_output().unwrap();
    assert_quiet(&out, "eval | head -1");
}

#[test]
fn eval_streams_rows_and_bounds_its_lines() {
    let dir = tempfile::tempdir().unwrap();
    let funnel = dir.path().join("funnel.bin");
    perch_shared::funnel::file::save(
        &funnel,
        &perch_shared::funnel::example::ellipse_with_nose_barrier().unwrap(),
        perch_shared::funnel::file::Encoding::Binary,
    )
    .unwrap();
    let points = dir.path().join("points.csv");
    let eval = || {
        Command::new(env!("CARGO_BIN_EXE_perch"))
            .args(["eval", funnel.to_str().unwrap(), "--points"])
            .arg(&points)
            .output()
            .unwrap()
    };
    // CRLF line endings and blank lines as before
    std::fs::write(&points, "q_a_deg,q_a_dot_deg_s\r\n90,0\r\n\r\n95,10\r\n").unwrap();
    let out = eval();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(text.lines().count(), 3, "{text}");
    assert!(text.lines().nth(1).unwrap().starts_with("90,0,"), "{text}");
    // one endless line is refused, not held in memory
    let long = format!("q_a_deg,q_a_dot_deg_s\n90,{}\n", "0".repeat(1 << 20));
    std::fs::write(&points, long).unwrap();
    let out = eval();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("line 2: longer than 4096 bytes"),
        "{stderr}"
    );
    // a bad line is named; the rows before it were streamed out
    std::fs::write(&points, "q_a_deg,q_a_dot_deg_s\n90,0\n95,abc\n").unwrap();
    let out = eval();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("line 3"));
    assert_eq!(String::from_utf8_lossy(&out.stdout).lines().count(), 2);
    std::fs::write(&points, b"q_a_deg,q_a_dot_deg_s\n\xff\xfe\n").unwrap();
    let out = eval();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("line 2: not UTF-8"));
}
