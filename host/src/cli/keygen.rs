//! `perch keygen --out KEY`: a new Ed25519 signing key for funnel artifacts, from the
//! operating system's randomness: the secret key in `KEY` (mode 0600) and the public key in
//! `KEY.pub`, each one line of hex (`docs/security.md`).
//!
//! It never overwrites a file: if `KEY` or `KEY.pub` exists it exits 2 and writes nothing.
//! Both files are written whole beside their names first and then linked into place, so an
//! interruption leaves no half key and no key without its other half.

use std::io::Write as _;
use std::os::unix::fs::OpenOptionsExt as _;
use std::path::{Path, PathBuf};

use perch_shared::funnel::signature::{
    self, KeyId, KeyLine, PUBLIC_KEY_FILE_PREFIX, SECRET_KEY_FILE_PREFIX, SECRET_KEY_LEN,
};

use super::CliError;

/// Arguments of `perch keygen`.
#[derive(Debug, clap::Args)]
pub struct KeygenArgs {
    /// The secret key file to create (mode 0600); the public key goes to `KEY.pub`.
    #[arg(long, value_name = "KEY")]
    pub out: PathBuf,
}

/// The public key file of a secret key file: `KEY.pub`.
pub fn public_path(secret: &Path) -> PathBuf {
    let mut name = secret.as_os_str().to_owned();
    name.push(".pub");
    PathBuf::from(name)
}

/// Runs `perch keygen`.
pub fn run(args: &KeygenArgs) -> Result<(), CliError> {
    let secret_path = &args.out;
    let public_path = public_path(secret_path);
    for p in [secret_path, &public_path] {
        if p.symlink_metadata().is_ok() {
            return Err(CliError::Input(format!(
                "{} exists: perch keygen never overwrites a key (remove it, or choose another --out)",
                p.display()
            )));
        }
    }
    let mut secret = zeroize::Zeroizing::new([0u8; SECRET_KEY_LEN]);
    getrandom::fill(secret.as_mut())
        .map_err(|e| CliError::Failed(format!("no randomness from the operating system: {e}")))?;
    let public = signature::public_key_of(&secret);
    let secret_line = zeroize::Zeroizing::new(format!(
        "{}\n",
        KeyLine {
            prefix: SECRET_KEY_FILE_PREFIX,
            key: &secret
        }
    ));
    let public_line = format!(
        "{}\n",
        KeyLine {
            prefix: PUBLIC_KEY_FILE_PREFIX,
            key: &public
        }
    );
    let staged_secret = stage(secret_path, secret_line.as_bytes(), 0o600)?;
    let staged_public = match stage(&public_path, public_line.as_bytes(), 0o644) {
        Ok(p) => p,
        Err(e) => {
            let _ = std::fs::remove_file(&staged_secret);
            return Err(e);
        }
    };
    // Link the public key first: a secret key never exists without its public half.
    let published = publish(&staged_public, &public_path).and_then(|()| {
        publish(&staged_secret, secret_path).inspect_err(|_| {
            let _ = std::fs::remove_file(&public_path);
        })
    });
    let _ = std::fs::remove_file(&staged_secret);
    let _ = std::fs::remove_file(&staged_public);
    published?;
    println!("key ID {}", KeyId::of(&public));
    println!(
        "  secret key  {} (mode 0600: keep it off the aircraft)",
        secret_path.display()
    );
    println!(
        "  public key  {} (give it to the firmware and perch-sitl --public-key)",
        public_path.display()
    );
    Ok(())
}

/// Writes `bytes` to a new hidden file beside `target` with `mode`, flushed to disk.
fn stage(target: &Path, bytes: &[u8], mode: u32) -> Result<PathBuf, CliError> {
    let dir = match target.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let name = target
        .file_name()
        .ok_or_else(|| CliError::Input(format!("{}: not a file name", target.display())))?;
    let staged = dir.join(format!(
        ".{}.keygen-{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    let write = || -> std::io::Result<()> {
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(mode)
            .open(&staged)?;
        f.write_all(bytes)?;
        f.sync_all()
    };
    write().map_err(|e| {
        let _ = std::fs::remove_file(&staged);
        CliError::Input(format!("cannot write {}: {e}", target.display()))
    })?;
    Ok(staged)
}

/// Links `staged` to `target`, failing if `target` exists (never overwrites).
fn publish(staged: &Path, target: &Path) -> Result<(), CliError> {
    std::fs::hard_link(staged, target).map_err(|e| match e.kind() {
        std::io::ErrorKind::AlreadyExists => CliError::Input(format!(
            "{} exists: perch keygen never overwrites a key",
            target.display()
        )),
        _ => CliError::Failed(format!("cannot write {}: {e}", target.display())),
    })
}
