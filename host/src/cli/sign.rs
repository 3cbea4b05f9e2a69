//! `perch sign FUNNEL --key KEY`: signs an existing funnel artifact, and with it the other
//! file of its set (`funnel.bin` beside `funnel.json`, or a directory holding both): one seal
//! over the canonical binary artifact, carried by both (`docs/security.md`).
//!
//! Before signing it re-proves the funnel on the true dynamics, as `perch verify` does: a
//! key holder's signature must never vouch for a funnel that does not hold. It never signs
//! two files of a set that hold different funnels, and never writes a file it has not fully
//! encoded: both are encoded and signed first, then each replaced atomically.

use std::path::{Path, PathBuf};

use perch_shared::funnel::file::{self, Encoding, Envelope, write_atomic};
use perch_shared::funnel::signature::{SECRET_KEY_LEN, Seal};
use perch_shared::funnel::{Funnel, FunnelError};

use super::CliError;
use crate::proof;

/// Arguments of `perch sign`.
#[derive(Debug, clap::Args)]
pub struct SignArgs {
    /// The artifact (`.bin` or `.json`; the other of the pair beside it is signed too), or a
    /// directory holding `funnel.json` and/or `funnel.bin`.
    pub funnel: PathBuf,
    /// The secret key file (`perch keygen`).
    #[arg(long, value_name = "KEY")]
    pub key: PathBuf,
    /// Also accept a JSON artifact written before artifacts carried an integrity digest
    /// (its content is validated and re-proved like any other, then sealed).
    #[arg(long)]
    pub adopt_undigested: bool,
}

/// Reads a secret key file, as exit-2 input errors.
pub fn read_secret(path: &Path) -> Result<zeroize::Zeroizing<[u8; SECRET_KEY_LEN]>, CliError> {
    file::read_secret_key(path)
        .map(zeroize::Zeroizing::new)
        .map_err(|e| CliError::Input(e.to_string()))
}

/// "signed by key …" or "unsigned", for summaries.
pub fn signed_by(seal: Option<&Seal>) -> String {
    match seal {
        Some(s) => format!("signed by key {}", s.key_id()),
        None => "unsigned".to_string(),
    }
}

/// The files of the set `path` names, with their encodings (those that exist).
fn set_of(path: &Path) -> Result<Vec<(PathBuf, Encoding)>, CliError> {
    let candidates: Vec<PathBuf> = if path.is_dir() {
        vec![path.join("funnel.json"), path.join("funnel.bin")]
    } else {
        let other = match path.extension().and_then(|e| e.to_str()) {
            Some("json") => Some(path.with_extension("bin")),
            Some("bin") => Some(path.with_extension("json")),
            _ => None,
        };
        if !path.is_file() {
            return Err(CliError::Input(format!(
                "{}: no such artifact",
                path.display()
            )));
        }
        std::iter::once(path.to_path_buf()).chain(other).collect()
    };
    let mut set = Vec::new();
    for p in candidates.into_iter().filter(|p| p.is_file()) {
        let bytes = std::fs::read(&p)
            .map_err(|e| CliError::Input(format!("cannot read {}: {e}", p.display())))?;
        set.push((p, Encoding::sniff(&bytes)));
    }
    if set.is_empty() {
        return Err(CliError::Input(format!(
            "{}: holds neither funnel.json nor funnel.bin",
            path.display()
        )));
    }
    Ok(set)
}

/// Loads one file of the set for signing: its envelope must be whole (a digest that matches,
/// a seal that verifies by its own key), or, with `--adopt-undigested`, a JSON without one.
fn load_for_signing(path: &Path, adopt_undigested: bool) -> Result<Funnel, CliError> {
    let refused =
        |detail: String| CliError::Input(format!("{}: not signed: {detail}", path.display()));
    let e = file::examine_file(path).map_err(|e| CliError::Input(e.to_string()))?;
    match e.envelope {
        Envelope::Signed(_) | Envelope::Unsigned => {}
        Envelope::Broken(FunnelError::MissingDigest) if adopt_undigested => {}
        Envelope::Broken(FunnelError::MissingDigest) => {
            return Err(refused(format!(
                "{}; to vouch for its content anyway, add --adopt-undigested",
                FunnelError::MissingDigest
            )));
        }
        Envelope::Broken(why) => return Err(refused(why.to_string())),
    }
    e.funnel.map_err(refused)
}

/// Runs `perch sign`.
pub fn run(args: &SignArgs) -> Result<(), CliError> {
    let secret = read_secret(&args.key)?;
    let set = set_of(&args.funnel)?;
    let mut funnels = Vec::new();
    for (p, _) in &set {
        funnels.push(load_for_signing(p, args.adopt_undigested)?);
    }
    let Some((funnel, rest)) = funnels.split_first() else {
        return Err(CliError::Input("nothing to sign".into()));
    };
    if rest.iter().any(|f| f != funnel) {
        return Err(CliError::Input(format!(
            "{} and {} hold different funnels: regenerate the set with perch funnel",
            set[0].0.display(),
            set[1].0.display()
        )));
    }
    let p = proof::prove(funnel);
    let line = proof::describe(funnel, &p.report.outcome);
    if !p.report.outcome.is_proved() {
        return Err(CliError::Failed(format!(
            "{}: not signed: the funnel does not hold on the true dynamics: {line}",
            args.funnel.display()
        )));
    }
    let seal = file::seal_with(funnel, &secret).map_err(|e| CliError::Failed(e.to_string()))?;
    let mut encoded = Vec::new();
    for (path, encoding) in &set {
        let bytes = file::encode_sealed(funnel, *encoding, Some(&seal))
            .map_err(|e| CliError::Failed(format!("{}: {e}", path.display())))?;
        encoded.push((path, bytes));
    }
    for (path, bytes) in &encoded {
        write_atomic(path, bytes)
            .map_err(|e| CliError::Failed(format!("{}: {e}", path.display())))?;
    }
    println!("{line}");
    for (path, _) in &encoded {
        println!("signed {} with key {}", path.display(), seal.key_id());
    }
    Ok(())
}
