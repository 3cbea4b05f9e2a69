//! `perch roa SYSTEM.json`: region of attraction of any polynomial system.
//!
//! Reads the system ([`crate::roa::PolySystem`]), takes the quadratic Lyapunov function from
//! A'P + PA = −I at the equilibrium, certifies the largest level ρ of it (inside the barriers
//! if any) and prints V, ρ, the certificate record and the solve time; `--json OUT` also
//! writes them, atomically. Bad input (unreadable file, JSON or expression errors, a point
//! that is not an equilibrium, an unstable equilibrium) is [`CliError::Input`]; a level that
//! cannot be certified or an output that cannot be written is [`CliError::Failed`].
//! It never prints a level that did not pass validation.

use std::path::{Path, PathBuf};

use nalgebra::DMatrix;
use perch_shared::funnel::file::write_atomic;
use serde::Serialize;

use super::CliError;
use crate::roa::{
    LevelCertificate, LevelOptions, LevelOutcome, LevelProblem, PolySystem, RoaError, SizeLimit,
    maximize_level, quadratic_lyapunov,
};

/// Arguments of `perch roa`.
#[derive(Debug, clap::Args)]
pub struct RoaArgs {
    /// The system, as JSON: {"variables": [...], "dynamics": [...], "equilibrium": [...],
    /// "barriers": [...] (optional, B ≥ 0 is safe)}.
    pub system: PathBuf,
    /// Also write the result as JSON to this file (atomically).
    #[arg(long, value_name = "OUT")]
    pub json: Option<PathBuf>,
    /// Decay rate ε: certify V̇ ≤ −εV instead of V̇ < 0.
    #[arg(long, default_value_t = 0.0)]
    pub decay_rate: f64,
    /// Degree of the free multiplier of the decrease condition (default: deg V̇).
    #[arg(long)]
    pub lambda_degree: Option<u32>,
    /// Largest Gram basis one SOS condition may need.
    #[arg(long, default_value_t = LevelOptions::default().max_gram_size)]
    pub max_gram_size: usize,
    /// Most monomials (coefficient rows) one SOS condition may have.
    #[arg(long, default_value_t = LevelOptions::default().max_monomials)]
    pub max_monomials: usize,
    /// Largest estimated memory of the solver's factorisation, in MiB.
    #[arg(long, default_value_t = LevelOptions::default().max_factor_memory_bytes >> 20)]
    pub max_memory_mib: u64,
}

/// What to do about a size limit: the flag of `perch roa` that moves it.
fn remedy(limit: SizeLimit) -> &'static str {
    match limit {
        SizeLimit::MultiplierDegree => "lower --lambda-degree",
        SizeLimit::GramSize => "raise the limit with --max-gram-size",
        SizeLimit::Monomials => "raise the limit with --max-monomials",
        SizeLimit::FactorMemory => "raise the limit with --max-memory-mib",
    }
}

/// One term of a polynomial in the output.
#[derive(Debug, Serialize)]
struct TermOut {
    exponents: Vec<u8>,
    coefficient: f64,
}

/// What `--json` writes.
#[derive(Debug, Serialize)]
struct RoaReport {
    system: String,
    variables: Vec<String>,
    equilibrium: Vec<f64>,
    /// P of V(x) = (x − x0)' P (x − x0), row-major.
    lyapunov_p: Vec<Vec<f64>>,
    /// V as an expression in the system's variables.
    lyapunov_v: String,
    /// V's terms in the fixed graded lexicographic order.
    lyapunov_terms: Vec<TermOut>,
    barriers: Vec<String>,
    /// Certified level: {x : V(x) ≤ rho} is in the region of attraction.
    rho: f64,
    certificate: LevelCertificate,
    solve_time_s: f64,
}

/// Runs `perch roa`.
pub fn run(args: &RoaArgs) -> Result<(), CliError> {
    let text = perch_shared::input::read_text_bounded(
        &args.system,
        perch_shared::input::TEXT_MAX_BYTES,
        "polynomial system",
    )
    .map_err(|e| CliError::Input(e.to_string()))?;
    let system = PolySystem::from_json(&text)
        .map_err(|e| CliError::Input(format!("{}: {e}", args.system.display())))?;
    if !(args.decay_rate.is_finite() && args.decay_rate >= 0.0) {
        return Err(CliError::Input(format!(
            "--decay-rate must be ≥ 0, got {}",
            args.decay_rate
        )));
    }
    let n = system.variables.len();
    let (p, v) = quadratic_lyapunov(
        &system.dynamics,
        &system.equilibrium,
        &DMatrix::identity(n, n),
    )
    .map_err(|e| roa_error(&args.system, e))?;
    let problem = LevelProblem {
        dynamics: system.dynamics.clone(),
        equilibrium: system.equilibrium.clone(),
        v: v.clone(),
        barriers: system.barriers.clone(),
    };
    let opts = LevelOptions {
        decay_rate: args.decay_rate,
        lambda_degree: args.lambda_degree,
        max_gram_size: args.max_gram_size,
        max_monomials: args.max_monomials,
        max_factor_memory_bytes: args.max_memory_mib.saturating_mul(1 << 20),
        ..LevelOptions::default()
    };
    let cert = match maximize_level(&problem, &opts).map_err(|e| roa_error(&args.system, e))? {
        LevelOutcome::Certified(c) => *c,
        LevelOutcome::NotCertified {
            reason, attempts, ..
        } => {
            let tried: Vec<String> = attempts
                .iter()
                .map(|a| format!("rho {:.6} {:?}", a.rho, a.status))
                .collect();
            return Err(CliError::Failed(format!(
                "no level could be certified: {reason} (attempts: {})",
                if tried.is_empty() {
                    "none".into()
                } else {
                    tried.join(", ")
                }
            )));
        }
    };
    let report = RoaReport {
        system: args.system.display().to_string(),
        variables: system.variables.clone(),
        equilibrium: system.equilibrium.clone(),
        lyapunov_p: (0..n)
            .map(|i| (0..n).map(|j| p[(i, j)]).collect())
            .collect(),
        lyapunov_v: v.to_string_with(&system.variables),
        lyapunov_terms: v
            .terms()
            .map(|(m, c)| TermOut {
                exponents: m.exponents()[..n].to_vec(),
                coefficient: c,
            })
            .collect(),
        barriers: system
            .barriers
            .iter()
            .map(|b| b.to_string_with(&system.variables))
            .collect(),
        rho: cert.rho,
        solve_time_s: cert.solve_time_s,
        certificate: cert,
    };
    print_report(&report);
    if let Some(out) = &args.json {
        let mut json = serde_json::to_vec_pretty(&report)
            .map_err(|e| CliError::Failed(format!("cannot encode the result: {e}")))?;
        json.push(b'\n');
        write_atomic(out, &json)
            .map_err(|e| CliError::Failed(format!("cannot write {}: {e}", out.display())))?;
    }
    Ok(())
}

fn roa_error(path: &Path, e: RoaError) -> CliError {
    match e {
        RoaError::TooLarge(refusal) => CliError::Failed(format!(
            "{}: program too large: {refusal} ({}); refused before building it",
            path.display(),
            remedy(refusal.limit)
        )),
        RoaError::Sos(_) => CliError::Failed(format!("{}: {e}", path.display())),
        _ => CliError::Input(format!("{}: {e}", path.display())),
    }
}

fn print_report(r: &RoaReport) {
    let c = &r.certificate;
    println!("system:      {}", r.system);
    println!("equilibrium: {:?}", r.equilibrium);
    println!("P (A'P + PA = -I):");
    for row in &r.lyapunov_p {
        let cells: Vec<String> = row.iter().map(|v| format!("{v:>14.8}")).collect();
        println!("  [{}]", cells.join(" "));
    }
    println!("V = {}", r.lyapunov_v);
    for b in &r.barriers {
        println!("barrier: {b} >= 0");
    }
    let how = if c.backoff > 0.0 {
        format!(
            "optimiser {:.6}, backed off by {:.0e}",
            c.rho_optimum, c.backoff
        )
    } else {
        format!("optimum with every Gram matrix >= {:.0e} I", c.gram_margin)
    };
    let capped = if c.capped {
        "; the level hit the program's cap, the true one may be larger"
    } else {
        ""
    };
    println!("rho = {:.6}   (certified: {how}{capped})", r.rho);
    println!("region: V(x) <= {:.6}", r.rho);
    println!(
        "certificate: {}",
        if c.certificate.valid {
            "valid"
        } else {
            "INVALID"
        }
    );
    for s in &c.certificate.sos {
        println!(
            "  {:<48} basis {:>3}  max residual {:.2e}  min eig {:.2e}  margin {:.2e}  {}",
            s.name,
            s.basis_size,
            s.max_residual,
            s.min_eigenvalue,
            s.margin,
            if s.passed { "ok" } else { "FAIL" }
        );
    }
    println!(
        "solver: {:?} after {} + {} iterations",
        c.certificate_info.status, c.optimum_info.iterations, c.certificate_info.iterations
    );
    println!("solve time: {:.3} ms", r.solve_time_s * 1e3);
}
