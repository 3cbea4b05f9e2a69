//! `perch sign FUNNEL --key KEY`: signs an existing funnel artifact, and with it the other
//! file of its set (`funnel.bin` beside `funnel.json`, or a directory holding both): one seal
//! over the canonical binary artifact, carried by both (`docs/security.md`).
//!
//! Before signing it re-proves the funnel on the true dynamics, as `perch verify` does: a
//! key holder's signature must never vouch for a funnel that does not hold. It never signs
//! two files of a set that hold different funnels, and never writes a file it has not fully
//! encoded: both are encoded and signed first. A funnel output directory (`perch funnel
//! --out`) is signed under that directory's lock and published whole, as `perch funnel`
//! publishes it (`shared::output_set`): a `perch funnel` writing it meanwhile is refused, and
//! a failure leaves the previous set. A loose pair elsewhere is locked beside it and replaced
//! together, the first file put back if the second cannot be.

use std::path::{Path, PathBuf};

use perch_shared::funnel::file::{self, Encoding, Envelope, write_atomic};
use perch_shared::funnel::signature::{SECRET_KEY_LEN, Seal};
use perch_shared::funnel::{Funnel, FunnelError};
use perch_shared::output_set::{OutputSet, RunLock};

use super::CliError;
use super::funnel::FUNNEL_FILES;
use super::truth::output_error;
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

/// Where `perch sign` writes: a funnel output directory (what `perch funnel --out` writes,
/// holding only the files of its set), signed and published whole under its lock; or a loose
/// pair of files in a directory holding other files too, locked by `.<stem>.sign.lock` beside
/// them and replaced together ([`replace_pair`]).
#[derive(Debug)]
enum Target {
    /// A funnel output directory.
    Set(PathBuf),
    /// The files of a loose pair that exist (one or two), and the lock beside them.
    Loose(Vec<PathBuf>, PathBuf),
}

impl Target {
    fn of(path: &Path) -> Result<Target, CliError> {
        if path.is_dir() {
            if holds_only_funnel_files(path) {
                return Ok(Target::Set(path.to_path_buf()));
            }
            // a directory of other files too: its pair, as a loose one
            let files = vec![path.join("funnel.json"), path.join("funnel.bin")];
            return Ok(Target::Loose(files, path.join(".funnel.sign.lock")));
        }
        if !path.is_file() {
            return Err(CliError::Input(format!(
                "{}: no such artifact",
                path.display()
            )));
        }
        let name = path.file_name().and_then(|n| n.to_str());
        let parent = path.parent().filter(|p| !p.as_os_str().is_empty());
        if let (Some(n), Some(dir)) = (name, parent)
            && FUNNEL_FILES.contains(&n)
            && holds_only_funnel_files(dir)
        {
            return Ok(Target::Set(dir.to_path_buf()));
        }
        let other = match path.extension().and_then(|e| e.to_str()) {
            Some("json") => Some(path.with_extension("bin")),
            Some("bin") => Some(path.with_extension("json")),
            _ => None,
        };
        let files = std::iter::once(path.to_path_buf())
            .chain(other.filter(|p| p.is_file()))
            .collect();
        let stem = path
            .file_stem()
            .map_or_else(String::new, |s| s.to_string_lossy().into_owned());
        let lock = path.with_file_name(format!(".{stem}.sign.lock"));
        Ok(Target::Loose(files, lock))
    }
}

/// True when `dir` holds nothing but files of `perch funnel`'s output set.
fn holds_only_funnel_files(dir: &Path) -> bool {
    std::fs::read_dir(dir).is_ok_and(|entries| {
        entries.into_iter().all(|e| {
            e.is_ok_and(|e| {
                e.file_type().is_ok_and(|t| t.is_file())
                    && e.file_name()
                        .to_str()
                        .is_some_and(|n| FUNNEL_FILES.contains(&n))
            })
        })
    })
}

/// The funnel files of the set, with their encodings (those that exist), read after the
/// lock is held.
fn read_set(files: &[PathBuf]) -> Result<Vec<(PathBuf, Encoding)>, CliError> {
    let mut set = Vec::new();
    for p in files.iter().filter(|p| p.is_file()) {
        let bytes = perch_shared::input::read_bounded(
            p,
            perch_shared::input::ARTIFACT_MAX_BYTES,
            "funnel artifact",
        )
        .map_err(|e| CliError::Input(e.to_string()))?;
        set.push((p.clone(), Encoding::sniff(&bytes)));
    }
    if set.is_empty() {
        return Err(CliError::Input(format!(
            "{}: holds neither funnel.json nor funnel.bin",
            files
                .first()
                .and_then(|p| p.parent())
                .map_or_else(String::new, |p| p.display().to_string())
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
    // The lock is taken before anything is read: a `perch funnel` writing the same set is
    // refused here, never raced.
    let (set, out, _lock) = match Target::of(&args.funnel)? {
        Target::Set(dir) => {
            let out =
                OutputSet::prepare_with_optional(&dir, &[], FUNNEL_FILES).map_err(output_error)?;
            let files = [dir.join("funnel.json"), dir.join("funnel.bin")];
            (read_set(&files)?, Some(out), None)
        }
        Target::Loose(files, lock) => {
            let lock = RunLock::take(&lock).map_err(|e| {
                CliError::Input(format!(
                    "{}: another perch run is signing it: {e}",
                    args.funnel.display()
                ))
            })?;
            (read_set(&files)?, None, Some(lock))
        }
    };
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
        encoded.push((path.clone(), bytes));
    }
    match out {
        Some(out) => publish_signed_set(out, &encoded)?,
        None => replace_pair(&encoded)?,
    }
    println!("{line}");
    for (path, _) in &encoded {
        println!("signed {} with key {}", path.display(), seal.key_id());
    }
    Ok(())
}

/// Stages the signed files and a copy of every other file of the set (its pictures), then
/// publishes the set whole: a failure anywhere leaves the previous set as it was.
fn publish_signed_set(out: OutputSet, encoded: &[(PathBuf, Vec<u8>)]) -> Result<(), CliError> {
    let failed = |p: &Path, e: std::io::Error| CliError::Failed(format!("{}: {e}", p.display()));
    for (path, bytes) in encoded {
        let name = path
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or_default();
        let staged = out.path(name);
        write_atomic(&staged, bytes).map_err(|e| failed(path, e))?;
    }
    for name in FUNNEL_FILES {
        let from = out.out().join(name);
        let signed = encoded
            .iter()
            .any(|(p, _)| p.file_name().is_some_and(|n| n == *name));
        if !signed && from.is_file() {
            let to = out.path(name);
            std::fs::copy(&from, &to).map_err(|e| failed(&from, e))?;
        }
    }
    out.publish().map_err(output_error)
}

/// Replaces a loose pair of files (or one) as nearly together as the file system allows: both
/// written and flushed beside their targets first, the first target kept as a hard link, then
/// both renamed; if the second rename fails, the first file is put back. The lock is held.
fn replace_pair(encoded: &[(PathBuf, Vec<u8>)]) -> Result<(), CliError> {
    let failed = |p: &Path, e: std::io::Error| CliError::Failed(format!("{}: {e}", p.display()));
    let beside = |p: &Path, tag: &str| {
        let name = p
            .file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
        p.with_file_name(format!(".{name}.{tag}-{}", std::process::id()))
    };
    let mut staged = Vec::new();
    let cleanup = |staged: &[PathBuf]| {
        for t in staged {
            let _ = std::fs::remove_file(t);
        }
    };
    for (path, bytes) in encoded {
        file::refuse_to_replace_a_secret_key(path).map_err(|e| failed(path, e))?;
        let tmp = beside(path, "sign");
        let written = write_atomic(&tmp, bytes);
        staged.push(tmp);
        if let Err(e) = written {
            cleanup(&staged);
            return Err(failed(path, e));
        }
    }
    let mut backup = None;
    for (i, ((path, _), tmp)) in encoded.iter().zip(&staged).enumerate() {
        if i == 0 && encoded.len() > 1 {
            let b = beside(path, "old");
            let _ = std::fs::remove_file(&b);
            std::fs::hard_link(path, &b).map_err(|e| {
                cleanup(&staged);
                failed(path, e)
            })?;
            backup = Some(b);
        }
        if let Err(e) = std::fs::rename(tmp, path) {
            if let (Some(b), Some((first, _))) = (&backup, encoded.first())
                && i > 0
            {
                let _ = std::fs::rename(b, first);
            }
            cleanup(&staged);
            if let Some(b) = &backup {
                let _ = std::fs::remove_file(b);
            }
            return Err(failed(path, e));
        }
    }
    if let Some(b) = backup {
        let _ = std::fs::remove_file(b);
    }
    Ok(())
}
