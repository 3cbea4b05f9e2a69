//! `perch funnel`: the certified touchdown funnel of an airframe (the main job), and
//! `perch eval`: membership of points in a funnel artifact.

use std::fmt::Write as _;
use std::io::{BufRead, Read as _, Write};
use std::path::{Path, PathBuf};

use perch_shared::funnel::Funnel;
use perch_shared::funnel::file::{self, Encoding, FileError, write_atomic};
use perch_shared::model::{Airframe, ParameterBox, RAD_PER_DEG, UncertainParameter};

use super::CliError;
use super::truth::{AirframeArgs, output_error, progress_bar};
use crate::funnel::pipeline::{self, CoordinateChoice, FunnelSettings};
use crate::funnel::report::FunnelReport;
use perch_shared::output_set::OutputSet;

/// Arguments of `perch funnel`.
#[derive(Debug, clap::Args)]
pub struct FunnelArgs {
    /// The airframe.
    #[command(flatten)]
    pub airframe: AirframeArgs,
    /// Degree of the Lyapunov function V (2, 4 or 6).
    #[arg(long, default_value_t = 4)]
    pub v_degree: u32,
    /// Taylor order of the polynomial dynamics (1 to 6).
    #[arg(long, default_value_t = 3)]
    pub taylor_order: u32,
    /// Most alternations of Algorithm 2.
    #[arg(long, default_value_t = 40)]
    pub max_iterations: usize,
    /// Coordinates of the certificate: the pitch, the leg angle (analytic through the
    /// straight leg), or both in parallel, keeping the larger validated funnel.
    #[arg(long, value_enum, default_value_t = CoordinateChoice::Both)]
    pub coordinates: CoordinateChoice,
    /// An uncertain parameter, `KEY=LO:HI` in the key's unit (repeatable; the keys of
    /// --set): one funnel is proved for every parameter value in the box, synthesised for
    /// its centre.
    #[arg(long = "uncertain", value_name = "KEY=LO:HI")]
    pub uncertain: Vec<String>,
    /// Output directory.
    #[arg(long, default_value = "out/funnel")]
    pub out: PathBuf,
    /// Sign both artifacts with this secret key (`perch keygen`); read before any work.
    #[arg(long, value_name = "KEY")]
    pub sign: Option<PathBuf>,
    /// Skip the proved basin (the states outside the funnel whose true flow provably
    /// reaches it safely): the artifact then certifies the funnel alone.
    #[arg(long)]
    pub no_basin: bool,
}

/// The parameter box of `--uncertain` around `af`, or an input error naming the problem. A
/// key both `--set` and `--uncertain` is refused (the box would replace the `--set` value
/// silently); a corner of the box that makes another parameter non-physical (a leg too long
/// for the tail) names the box's keys as the cause.
fn parameter_box(
    af: &Airframe,
    sets: &[String],
    texts: &[String],
) -> Result<ParameterBox, CliError> {
    let parsed = texts
        .iter()
        .map(|t| {
            UncertainParameter::parse(t)
                .map_err(|e| CliError::Input(format!("--uncertain {t}: {e}")))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let keys: Vec<&str> = parsed.iter().map(|p| p.key.field().key).collect();
    for set in sets {
        let key = set.split_once('=').map_or(set.as_str(), |(k, _)| k).trim();
        if keys.contains(&key) {
            return Err(CliError::Input(format!(
                "--set {set} and --uncertain {key}=…: the box replaces the --set value; give the key once"
            )));
        }
    }
    ParameterBox::new(af, &parsed).map_err(|e| match e {
        perch_shared::model::uncertain::UncertainError::NonPhysical(other) if !keys.contains(&other) => {
            CliError::Input(format!(
                "--uncertain {}: at a corner of the box, {other} leaves its physical range (it depends on the box's parameters): narrow the interval",
                texts.join(" --uncertain ")
            ))
        }
        e => CliError::Input(format!("--uncertain: {e}")),
    })
}

/// The files of `perch funnel`'s output set.
pub const FUNNEL_FILES: &[&str] = &["funnel.json", "funnel.bin", "funnel.png", "funnel.svg"];

/// Runs `perch funnel`.
pub fn run(args: &FunnelArgs) -> Result<(), CliError> {
    let af = args.airframe.resolve()?;
    if ![2, 4, 6].contains(&args.v_degree) {
        return Err(CliError::Input(format!(
            "--v-degree must be 2, 4 or 6, got {}",
            args.v_degree
        )));
    }
    if !(1..=6).contains(&args.taylor_order) {
        return Err(CliError::Input(format!(
            "--taylor-order must be 1 to 6, got {}",
            args.taylor_order
        )));
    }
    let parameter_box = parameter_box(&af, &args.airframe.set, &args.uncertain)?;
    if let Some(key) = perch_shared::proof::geometry_parameter(&parameter_box)
        && args.coordinates == CoordinateChoice::Leg
    {
        return Err(CliError::Input(format!(
            "--uncertain {key} needs --coordinates pitch or both: the leg angle's coordinate map depends on it"
        )));
    }
    let mut settings = FunnelSettings {
        taylor_order: args.taylor_order,
        coordinates: args.coordinates,
        parameter_box,
        ..FunnelSettings::default()
    };
    settings.algorithm.v_degree = args.v_degree;
    settings.algorithm.max_iterations = args.max_iterations;
    if args.no_basin {
        settings.basin = None;
    }
    let secret_key = args
        .sign
        .as_deref()
        .map(super::sign::read_secret)
        .transpose()?;
    // the output directory is checked and locked before any work
    let set = OutputSet::prepare(&args.out, FUNNEL_FILES).map_err(output_error)?;
    let bar = progress_bar();
    let on_progress = |done: usize, total: usize, level: u32| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
        bar.set_message(format!("truth {level}"));
    };
    let started = std::time::Instant::now();
    let result = pipeline::generate(&af, &settings, &on_progress);
    bar.finish_and_clear();
    let o = result.map_err(|e| CliError::Failed(format!("no funnel written: {e}")))?;
    let total_s = started.elapsed().as_secs_f64();

    // Everything is encoded (and signed) before anything is written.
    let seal = secret_key
        .map(|k| file::seal_with(&o.funnel, &k))
        .transpose()
        .map_err(|e| CliError::Failed(e.to_string()))?;
    let json = file::encode_sealed(&o.funnel, Encoding::Json, seal.as_ref())
        .map_err(|e| CliError::Failed(format!("funnel.json: {e}")))?;
    let bin = file::encode_sealed(&o.funnel, Encoding::Binary, seal.as_ref())
        .map_err(|e| CliError::Failed(format!("encoding funnel.bin: {e}")))?;
    // Every file into the staging directory, then the whole set published at once.
    crate::funnel::plot::write_pictures(&o, &set.path("funnel.png"), &set.path("funnel.svg"))
        .map_err(|e| CliError::Failed(e.to_string()))?;
    write_atomic(&set.path("funnel.bin"), &bin)
        .map_err(|e| CliError::Failed(format!("funnel.bin: {e}")))?;
    write_atomic(&set.path("funnel.json"), &json)
        .map_err(|e| CliError::Failed(format!("funnel.json: {e}")))?;
    set.publish().map_err(output_error)?;

    let report = FunnelReport {
        outcome: &o,
        v_degree: args.v_degree,
        taylor_order: args.taylor_order,
        total_s,
        out: &args.out,
        signed_by: super::sign::signed_by(seal.as_ref()),
    };
    print!("{report}");
    Ok(())
}

/// Arguments of `perch eval`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// The funnel artifact, binary or JSON (told apart by its first bytes, not its name).
    pub funnel: PathBuf,
    /// CSV of points: header line, then `q_a_deg,q_a_dot_deg_s` rows. A point a leg-angle
    /// funnel's coordinates cannot take (beyond the straight-leg limit) is `inside = false`
    /// with NaN for V and every barrier.
    #[arg(long)]
    pub points: PathBuf,
}

/// Loads a funnel artifact, binary or JSON by its first bytes (never by its extension); the
/// one validating loader checks everything, its envelope (digest, seal) first. Every refusal
/// names the file. Says on stderr who signed it (stdout is the CSV).
pub fn load_funnel(path: &Path) -> Result<Funnel, CliError> {
    let loaded = file::load(path).map_err(|e| match e {
        FileError::Io { path, source } => {
            CliError::Input(format!("cannot read {}: {source}", path.display()))
        }
        other => CliError::Input(other.to_string()),
    })?;
    eprintln!("perch eval: {}: {}", path.display(), loaded.envelope());
    Ok(loaded.funnel)
}

/// Runs `perch eval`: streams the points file line by line and writes each CSV row as it is
/// computed (buffered), so memory does not grow with the input. A bad line ends the command
/// with status 2 naming the line; the rows before it have been written.
pub fn run_eval(args: &EvalArgs) -> Result<(), CliError> {
    let funnel = load_funnel(&args.funnel)?;
    // Opened without blocking and only if a regular file (`perch_shared::input`).
    let points =
        perch_shared::input::open_file(&args.points).map_err(|e| CliError::Input(e.to_string()))?;
    let input = std::io::BufReader::with_capacity(1 << 16, points);
    let mut out = std::io::BufWriter::with_capacity(1 << 16, std::io::stdout().lock());
    let result = eval_stream(&funnel, input, &mut out).and_then(|()| {
        out.flush().map_err(EvalError::Write)?;
        Ok(())
    });
    match result {
        Ok(()) => Ok(()),
        Err(EvalError::Points(m)) => Err(CliError::Input(m)),
        Err(EvalError::Read(e)) => Err(CliError::Input(format!(
            "cannot read {}: {e}",
            args.points.display()
        ))),
        Err(EvalError::Write(e)) => super::stdout_failed(&e),
    }
}

/// Longest line of a points file (bytes): a file of one endless line is refused, not held.
pub const MAX_POINTS_LINE_BYTES: usize = 4096;

/// Why `perch eval`'s stream stopped.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A line of the points file is wrong (the message names it).
    #[error("{0}")]
    Points(String),
    /// The points file could not be read.
    #[error("reading the points: {0}")]
    Read(std::io::Error),
    /// The output could not be written.
    #[error("writing the CSV: {0}")]
    Write(std::io::Error),
}

/// The next line of `input` without its line ending, `None` at the end; at most
/// [`MAX_POINTS_LINE_BYTES`] bytes are ever held.
fn next_line(
    input: &mut impl BufRead,
    buf: &mut String,
    number: usize,
) -> Result<Option<()>, EvalError> {
    buf.clear();
    let limit = MAX_POINTS_LINE_BYTES as u64 + 1;
    let n = input
        .by_ref()
        .take(limit)
        .read_line(buf)
        .map_err(|e| match e.kind() {
            std::io::ErrorKind::InvalidData => {
                EvalError::Points(format!("line {number}: not UTF-8 text"))
            }
            _ => EvalError::Read(e),
        })?;
    if n == 0 {
        return Ok(None);
    }
    if buf.ends_with('\n') {
        buf.pop();
        if buf.ends_with('\r') {
            buf.pop();
        }
    } else if n as u64 == limit {
        return Err(EvalError::Points(format!(
            "line {number}: longer than {MAX_POINTS_LINE_BYTES} bytes"
        )));
    }
    Ok(Some(()))
}

/// Streams the `perch eval` CSV of the points in `input` to `out`, row by row.
pub fn eval_stream(
    funnel: &Funnel,
    mut input: impl BufRead,
    out: &mut impl Write,
) -> Result<(), EvalError> {
    let mut line = String::new();
    if next_line(&mut input, &mut line, 1)?.is_none() {
        return Err(EvalError::Points(
            "points file is empty: expected the header q_a_deg,q_a_dot_deg_s".into(),
        ));
    }
    let cols: Vec<&str> = line.split(',').map(str::trim).collect();
    if cols != ["q_a_deg", "q_a_dot_deg_s"] {
        return Err(EvalError::Points(format!(
            "line 1: expected the header q_a_deg,q_a_dot_deg_s, found `{line}`"
        )));
    }
    let mut header = String::from("q_a_deg,q_a_dot_deg_s,inside,part,v");
    for i in 0..funnel.n_barriers() {
        if let Some(b) = funnel.barrier(i) {
            let _ = write!(header, ",b_{}", b.name);
        }
    }
    writeln!(out, "{header}").map_err(EvalError::Write)?;
    let mut number = 1;
    let mut row = String::new();
    loop {
        number += 1;
        if next_line(&mut input, &mut line, number)?.is_none() {
            return Ok(());
        }
        if line.trim().is_empty() {
            continue;
        }
        let parse = |s: &str| s.trim().parse::<f64>().ok().filter(|v| v.is_finite());
        let mut fields = line.split(',');
        let (Some(q), Some(r), None) = (
            fields.next().and_then(parse),
            fields.next().and_then(parse),
            fields.next(),
        ) else {
            return Err(EvalError::Points(format!(
                "line {number}: expected two finite numbers, found `{line}`"
            )));
        };
        let e = funnel.evaluate([q * RAD_PER_DEG, r * RAD_PER_DEG]);
        row.clear();
        let _ = write!(row, "{q},{r},{},{},{:e}", e.inside(), e.part().name(), e.v);
        for m in e.margins() {
            let _ = write!(row, ",{m:e}");
        }
        writeln!(out, "{row}").map_err(EvalError::Write)?;
    }
}
