//! Funnel artifact files (feature `std`): the one place where a funnel meets the file system.
//!
//! - [`load`] reads a file and picks the encoding by its first bytes: the binary artifact
//!   starts with [`MAGIC`], anything else is read as JSON. Both end in the one
//!   validating loader of [`Funnel`], so an extension never decides what is trusted.
//! - [`save`] encodes a funnel in the encoding asked for and writes it with [`write_atomic`].
//! - [`write_atomic`] is the one atomic writer of the workspace: a temporary file beside the
//!   target, flushed to disk, renamed over the target, and the directory flushed, so a reader
//!   never sees half a file and a failed write leaves the previous file intact.
//!
//! This module never writes anything that it has not fully encoded first.

extern crate std;

use std::format;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::string::{String, ToString};
use std::vec;
use std::vec::Vec;

use super::signature::{self, SECRET_KEY_LEN, Seal};
use super::{Funnel, FunnelData, FunnelError, MAGIC, MAX_ENCODED_LEN};

/// The two encodings of a funnel artifact.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    /// The compact binary artifact (magic, version, length, CRC-32, postcard body).
    Binary,
    /// Pretty-printed JSON of the same schema.
    Json,
}

impl Encoding {
    /// The encoding of an artifact's bytes, by its magic: binary if it starts with
    /// [`MAGIC`], JSON otherwise.
    pub fn sniff(bytes: &[u8]) -> Self {
        if bytes.starts_with(&MAGIC) {
            Encoding::Binary
        } else {
            Encoding::Json
        }
    }

    /// Lower-case name, for messages.
    pub fn name(self) -> &'static str {
        match self {
            Encoding::Binary => "binary",
            Encoding::Json => "JSON",
        }
    }
}

/// Why a funnel file could not be read, refused or written.
#[derive(Debug)]
pub enum FileError {
    /// Reading or writing the file failed.
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The file was read but its content is not a valid funnel artifact.
    Refused {
        /// The file.
        path: PathBuf,
        /// The encoding its first bytes announced.
        encoding: Encoding,
        /// What the loader found wrong.
        detail: String,
    },
    /// The funnel could not be encoded (it does not fit the binary format).
    Encode(FunnelError),
    /// The funnel could not be written as JSON (the serialiser's message).
    EncodeJson(String),
    /// The file is not a regular file, or larger than an artifact or key can be
    /// ([`crate::input`]).
    Input(crate::input::InputError),
    /// A key file is not what it should be.
    Key {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        detail: String,
    },
}

impl core::fmt::Display for FileError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            FileError::Io { path, source } => write!(f, "{}: {source}", path.display()),
            FileError::Refused {
                path,
                encoding,
                detail,
            } => write!(
                f,
                "{}: refused as a {} funnel artifact: {detail}",
                path.display(),
                encoding.name()
            ),
            FileError::Encode(e) => write!(f, "cannot encode the funnel: {e}"),
            FileError::EncodeJson(e) => write!(f, "cannot write the funnel as JSON: {e}"),
            FileError::Key { path, detail } => write!(f, "{}: {detail}", path.display()),
            FileError::Input(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for FileError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            FileError::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}

/// A funnel read from a file, with the bytes it was read from.
#[derive(Debug, Clone, PartialEq)]
pub struct Loaded {
    /// The validated funnel.
    pub funnel: Funnel,
    /// The file's bytes, exactly as read.
    pub bytes: Vec<u8>,
    /// The encoding the bytes were in.
    pub encoding: Encoding,
    /// The seal, if the artifact is signed; already checked to be whole (a valid signature
    /// by its own key). Whether that key is trusted is the reader's decision
    /// ([`signature::Trust`]).
    pub seal: Option<Seal>,
}

impl Loaded {
    /// The binary artifact with its seal, whatever the file's encoding: what the firmware
    /// loads. A JSON artifact's seal covers the same canonical bytes, so it moves over whole.
    pub fn sealed_binary(&self) -> Result<Vec<u8>, FunnelError> {
        sealed_binary(&self.funnel, self.seal.as_ref())
    }

    /// What the envelope says (signed by whom, or unsigned), for reports.
    pub fn envelope(&self) -> Envelope {
        self.seal.map_or(Envelope::Unsigned, Envelope::Signed)
    }
}

/// The JSON artifact: the schema's fields, then the envelope field `integrity`.
#[derive(serde::Serialize)]
struct JsonOut<'a> {
    #[serde(flatten)]
    data: &'a FunnelData,
    integrity: Integrity,
}

/// A JSON artifact as read: the schema's fields and, if written by this build, `integrity`.
#[derive(serde::Deserialize)]
struct JsonIn {
    #[serde(flatten)]
    data: FunnelData,
    integrity: Option<Integrity>,
}

/// The JSON artifact's envelope: SHA-256 of the canonical binary artifact and the seal.
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Integrity {
    /// Hex SHA-256 of the canonical binary artifact (`signature::digest`).
    sha256: String,
    /// The seal over the same canonical bytes, if signed.
    signature: Option<JsonSeal>,
}

#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct JsonSeal {
    /// Always `ed25519`.
    algorithm: String,
    /// The signer's key ID (hex), for people; checked against `public_key`.
    key_id: String,
    /// The signer's public key (hex).
    public_key: String,
    /// The signature (hex).
    value: String,
}

const ALGORITHM: &str = "ed25519";

impl JsonSeal {
    fn new(seal: &Seal) -> Self {
        Self {
            algorithm: ALGORITHM.to_string(),
            key_id: seal.key_id().to_string(),
            public_key: hex::encode(seal.public_key),
            value: hex::encode(seal.signature),
        }
    }

    fn seal(&self) -> Result<Seal, FunnelError> {
        let bad = |field| FunnelError::BadIntegrityField { field };
        let mut public_key = [0u8; signature::PUBLIC_KEY_LEN];
        let mut value = [0u8; signature::SIGNATURE_LEN];
        if self.algorithm != ALGORITHM {
            return Err(bad("signature.algorithm"));
        }
        hex::decode_to_slice(&self.public_key, &mut public_key)
            .map_err(|_| bad("signature.public_key"))?;
        hex::decode_to_slice(&self.value, &mut value).map_err(|_| bad("signature.value"))?;
        let seal = Seal {
            public_key,
            signature: value,
        };
        if seal.key_id().to_string() != self.key_id {
            return Err(bad("signature.key_id"));
        }
        Ok(seal)
    }
}

/// An artifact parsed from bytes: the validated funnel and its checked seal.
#[derive(Debug, Clone, PartialEq)]
pub struct Parsed {
    /// The validated funnel.
    pub funnel: Funnel,
    /// The seal, checked to be whole.
    pub seal: Option<Seal>,
}

/// What an artifact's envelope says of its content, as [`examine`] found it.
#[derive(Debug, Clone, PartialEq)]
pub enum Envelope {
    /// Sealed, and the seal is a valid signature of the content by its own key.
    Signed(Seal),
    /// Not signed; the content matches its check (the JSON digest, the binary CRC).
    Unsigned,
    /// The envelope refuses the content (no digest, digest mismatch, a seal that does not
    /// verify): the reason.
    Broken(FunnelError),
}

impl core::fmt::Display for Envelope {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Envelope::Signed(seal) => {
                write!(f, "signed by key {} (signature valid)", seal.key_id())
            }
            Envelope::Unsigned => f.write_str("unsigned (integrity check passed)"),
            Envelope::Broken(why) => write!(f, "refused by its envelope: {why}"),
        }
    }
}

/// An artifact examined without trusting its envelope: the content (validated, or why not)
/// and what the envelope says. For `perch verify`, which judges the content itself.
#[derive(Debug, Clone, PartialEq)]
pub struct Examined {
    /// The content, validated by the one loader's validation.
    pub funnel: Result<Funnel, String>,
    /// The envelope's verdict.
    pub envelope: Envelope,
}

/// Examines an artifact in either encoding: the binary envelope ([`signature::open`], the
/// CRC, the seal) or the JSON's digest over the re-encoded canonical bytes and its seal,
/// and, independently, the content's validation. Fails only when there is no content to
/// judge (not JSON of the schema, a binary that does not decode).
pub fn examine(bytes: &[u8]) -> Result<Examined, (Encoding, String)> {
    let encoding = Encoding::sniff(bytes);
    let fail = |e: String| (encoding, e);
    match encoding {
        Encoding::Binary => {
            let env = signature::open(bytes).map_err(|e| fail(e.to_string()))?;
            let funnel = Funnel::decode(env.canonical).map_err(|e| fail(e.to_string()))?;
            let envelope = match env.seal {
                Some(seal) => match seal.check(env.canonical) {
                    Ok(()) => Envelope::Signed(seal),
                    Err(e) => Envelope::Broken(e),
                },
                None => Envelope::Unsigned,
            };
            Ok(Examined {
                funnel: Ok(funnel),
                envelope,
            })
        }
        Encoding::Json => {
            let json: JsonIn = serde_json::from_slice(bytes).map_err(|e| fail(e.to_string()))?;
            refuse_unknown_fields(bytes, &json.data).map_err(fail)?;
            let canonical = canonical_bytes(&json.data).map_err(|e| fail(e.to_string()))?;
            let envelope = match &json.integrity {
                None => Envelope::Broken(FunnelError::MissingDigest),
                Some(integrity) => json_envelope(integrity, &canonical),
            };
            Ok(Examined {
                funnel: Funnel::new(json.data).map_err(|e| e.to_string()),
                envelope,
            })
        }
    }
}

/// Refuses a JSON artifact holding a field the schema does not know, at any depth (`"Level"`
/// beside `level`, `"mass_g"` in the airframe): the seal covers the canonical binary, so such
/// text would sit unsigned inside a "signed" file. The known fields are those `data`
/// serialises to (the envelope's own `integrity` is checked by its type); the error names the
/// field's path.
fn refuse_unknown_fields(bytes: &[u8], data: &FunnelData) -> Result<(), String> {
    fn walk(input: &serde_json::Value, known: &serde_json::Value, at: &str) -> Result<(), String> {
        use serde_json::Value;
        match (input, known) {
            (Value::Object(i), Value::Object(k)) => {
                for (key, value) in i {
                    let path = if at.is_empty() {
                        key.clone()
                    } else {
                        format!("{at}.{key}")
                    };
                    match k.get(key) {
                        Some(known) => walk(value, known, &path)?,
                        None if at.is_empty() && key == "integrity" => {}
                        None => return Err(format!("unknown field `{path}`")),
                    }
                }
                Ok(())
            }
            (Value::Array(i), Value::Array(k)) => i
                .iter()
                .zip(k)
                .enumerate()
                .try_for_each(|(n, (i, k))| walk(i, k, &format!("{at}[{n}]"))),
            _ => Ok(()),
        }
    }
    let input: serde_json::Value = serde_json::from_slice(bytes).map_err(|e| e.to_string())?;
    let known = serde_json::to_value(data).map_err(|e| e.to_string())?;
    walk(&input, &known, "")
}

/// The JSON envelope's verdict on the canonical bytes of its content.
fn json_envelope(integrity: &Integrity, canonical: &[u8]) -> Envelope {
    let mut stored = [0u8; 32];
    if hex::decode_to_slice(&integrity.sha256, &mut stored).is_err() {
        return Envelope::Broken(FunnelError::BadIntegrityField { field: "sha256" });
    }
    if signature::digest(canonical) != stored {
        return Envelope::Broken(FunnelError::DigestMismatch);
    }
    match integrity.signature.as_ref().map(JsonSeal::seal) {
        None => Envelope::Unsigned,
        Some(Err(e)) => Envelope::Broken(e),
        Some(Ok(seal)) => match seal.check(canonical) {
            Ok(()) => Envelope::Signed(seal),
            Err(e) => Envelope::Broken(e),
        },
    }
}

/// Parses an artifact from bytes in either encoding (chosen by [`Encoding::sniff`]) and
/// accepts it only if its envelope does ([`examine`]): the JSON digest is checked against
/// the re-encoded canonical bytes, and an envelope's refusal is reported before any problem
/// of the content. A seal is checked to be a valid signature by its own key (whether that
/// key is trusted is the reader's [`signature::Trust`]). The error names the encoding and
/// what is wrong.
pub fn parse(bytes: &[u8]) -> Result<Parsed, (Encoding, String)> {
    let encoding = Encoding::sniff(bytes);
    let e = examine(bytes)?;
    let seal = match e.envelope {
        Envelope::Broken(why) => return Err((encoding, why.to_string())),
        Envelope::Signed(seal) => Some(seal),
        Envelope::Unsigned => None,
    };
    let funnel = e.funnel.map_err(|why| (encoding, why))?;
    Ok(Parsed { funnel, seal })
}

/// Parses a JSON artifact written before artifacts carried an integrity digest (validated
/// like any other). Only for re-sealing it deliberately (`perch sign`): its content is
/// vouched for by nobody until then.
pub fn parse_undigested_json(bytes: &[u8]) -> Result<Funnel, String> {
    let json: JsonIn = serde_json::from_slice(bytes).map_err(|e| e.to_string())?;
    if json.integrity.is_some() {
        return Err("it has an integrity digest: load it normally".into());
    }
    refuse_unknown_fields(bytes, &json.data)?;
    Funnel::new(json.data).map_err(|e| e.to_string())
}

/// Reads an artifact or key file through the one bounded input reader.
fn read(path: &Path, limit_bytes: u64, what: &'static str) -> Result<Vec<u8>, FileError> {
    crate::input::read_bounded(path, limit_bytes, what).map_err(|e| match e {
        crate::input::InputError::Io { path, source } => FileError::Io { path, source },
        other => FileError::Input(other),
    })
}

/// Reads a funnel artifact file (bounded by [`crate::input::ARTIFACT_MAX_BYTES`]).
fn read_artifact(path: &Path) -> Result<Vec<u8>, FileError> {
    read(path, crate::input::ARTIFACT_MAX_BYTES, "funnel artifact")
}

/// Reads and validates a funnel artifact, binary or JSON by its magic bytes.
pub fn load(path: &Path) -> Result<Loaded, FileError> {
    let bytes = read_artifact(path)?;
    match parse(&bytes) {
        Ok(p) => Ok(Loaded {
            funnel: p.funnel,
            seal: p.seal,
            encoding: Encoding::sniff(&bytes),
            bytes,
        }),
        Err((encoding, detail)) => Err(FileError::Refused {
            path: path.to_path_buf(),
            encoding,
            detail,
        }),
    }
}

/// Reads and [`examine`]s a funnel artifact without trusting its envelope.
pub fn examine_file(path: &Path) -> Result<Examined, FileError> {
    let bytes = read_artifact(path)?;
    examine(&bytes).map_err(|(encoding, detail)| FileError::Refused {
        path: path.to_path_buf(),
        encoding,
        detail,
    })
}

/// The canonical binary artifact of `data` (validated or not).
fn canonical_bytes(data: &FunnelData) -> Result<Vec<u8>, FunnelError> {
    let mut buf = vec![0u8; MAX_ENCODED_LEN];
    let n = data.encode_canonical(&mut buf)?;
    buf.truncate(n);
    Ok(buf)
}

/// The binary artifact of a funnel, unsigned (the canonical bytes).
pub fn encode_binary(funnel: &Funnel) -> Result<Vec<u8>, FunnelError> {
    canonical_bytes(funnel.data())
}

/// The binary artifact of a funnel followed by its seal's trailer, if any.
pub fn sealed_binary(funnel: &Funnel, seal: Option<&Seal>) -> Result<Vec<u8>, FunnelError> {
    let mut bytes = encode_binary(funnel)?;
    if let Some(seal) = seal {
        bytes.extend_from_slice(&seal.to_trailer());
    }
    Ok(bytes)
}

/// The pretty-printed JSON artifact of a funnel with its integrity digest and, if given,
/// its seal (no trailing newline).
pub fn sealed_json(funnel: &Funnel, seal: Option<&Seal>) -> Result<Vec<u8>, FileError> {
    let canonical = encode_binary(funnel).map_err(FileError::Encode)?;
    let out = JsonOut {
        data: funnel.data(),
        integrity: Integrity {
            sha256: hex::encode(signature::digest(&canonical)),
            signature: seal.map(JsonSeal::new),
        },
    };
    serde_json::to_vec_pretty(&out).map_err(|e| FileError::EncodeJson(e.to_string()))
}

/// The pretty-printed JSON artifact of a funnel, unsigned, with its integrity digest.
pub fn encode_json(funnel: &Funnel) -> Result<Vec<u8>, FileError> {
    sealed_json(funnel, None)
}

/// The bytes of a funnel in `encoding`, sealed if `seal` is given.
pub fn encode_sealed(
    funnel: &Funnel,
    encoding: Encoding,
    seal: Option<&Seal>,
) -> Result<Vec<u8>, FileError> {
    match encoding {
        Encoding::Binary => sealed_binary(funnel, seal).map_err(FileError::Encode),
        Encoding::Json => sealed_json(funnel, seal),
    }
}

/// The bytes of a funnel in `encoding`, unsigned.
pub fn encode(funnel: &Funnel, encoding: Encoding) -> Result<Vec<u8>, FileError> {
    encode_sealed(funnel, encoding, None)
}

/// The seal of `funnel` by a secret key.
pub fn seal_with(funnel: &Funnel, secret_key: &[u8; SECRET_KEY_LEN]) -> Result<Seal, FileError> {
    let canonical = encode_binary(funnel).map_err(FileError::Encode)?;
    Ok(Seal::sign(secret_key, &canonical))
}

/// Encodes `funnel` in `encoding` and writes it to `path` atomically.
pub fn save(path: &Path, funnel: &Funnel, encoding: Encoding) -> Result<(), FileError> {
    let bytes = encode(funnel, encoding)?;
    write_atomic(path, &bytes).map_err(|source| FileError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Why a key file was refused.
fn key_refused(path: &Path, what: &str) -> FileError {
    FileError::Key {
        path: path.to_path_buf(),
        detail: format!(
            "not a perch {what} key file (one line: `{}<64 hex digits>`)",
            match what {
                "public" => signature::PUBLIC_KEY_FILE_PREFIX,
                _ => signature::SECRET_KEY_FILE_PREFIX,
            }
        ),
    }
}

/// Reads a public key file (`perch keygen` writes `KEY.pub`).
pub fn read_public_key(path: &Path) -> Result<[u8; signature::PUBLIC_KEY_LEN], FileError> {
    let bytes = read(path, crate::input::KEY_MAX_BYTES, "key file")?;
    let text = String::from_utf8(bytes).map_err(|_| key_refused(path, "public"))?;
    signature::parse_key_line(&text, signature::PUBLIC_KEY_FILE_PREFIX)
        .ok_or_else(|| key_refused(path, "public"))
}

/// Reads a secret key file (`perch keygen` writes it, mode 0600). A key that its group or
/// others may read is refused, as OpenSSH refuses one, naming the `chmod 600` that fixes it.
pub fn read_secret_key(path: &Path) -> Result<[u8; SECRET_KEY_LEN], FileError> {
    use std::os::unix::fs::PermissionsExt as _;
    // read first: a FIFO, a device or a huge file is refused as such, before its mode
    let bytes = read(path, crate::input::KEY_MAX_BYTES, "key file")?;
    let mode = std::fs::metadata(path)
        .map_err(|source| FileError::Io {
            path: path.to_path_buf(),
            source,
        })?
        .permissions()
        .mode();
    if mode & OTHERS_MAY_ACCESS != 0 {
        return Err(FileError::Key {
            path: path.to_path_buf(),
            detail: format!(
                "the secret key is readable by others (mode {:04o}): refusing to use it; run `chmod 600 {}`",
                mode & 0o7777,
                path.display()
            ),
        });
    }
    let text = String::from_utf8(bytes).map_err(|_| key_refused(path, "secret"))?;
    signature::parse_key_line(&text, signature::SECRET_KEY_FILE_PREFIX)
        .ok_or_else(|| key_refused(path, "secret"))
}

/// Permission bits of a file's group and others (a secret key has none of them).
const OTHERS_MAY_ACCESS: u32 = 0o077;

/// Refuses to replace `path` when it holds a perch secret key: no output of any command
/// overwrites a key (`perch keygen` itself never overwrites). An error of kind
/// `AlreadyExists` naming the file; `Ok` when `path` is absent or anything else.
pub fn refuse_to_replace_a_secret_key(path: &Path) -> std::io::Result<()> {
    let Ok(mut f) = crate::input::open_file(path) else {
        return Ok(());
    };
    let prefix = signature::SECRET_KEY_FILE_PREFIX.as_bytes();
    let mut head = Vec::with_capacity(prefix.len());
    let _ = std::io::Read::read_to_end(
        &mut std::io::Read::take(&mut f, prefix.len() as u64),
        &mut head,
    );
    if head == prefix {
        return Err(std::io::Error::new(
            std::io::ErrorKind::AlreadyExists,
            format!(
                "{} holds a perch secret key: refusing to replace it with an output (choose another path)",
                path.display()
            ),
        ));
    }
    Ok(())
}

/// Writes `bytes` to `path` atomically, creating the parent directory if needed: a temporary
/// file in the same directory, written and flushed to disk, renamed over `path`, then the
/// directory flushed so the rename itself survives a crash. On failure the temporary file is
/// removed and any previous file at `path` is untouched. Never replaces a secret key file
/// ([`refuse_to_replace_a_secret_key`]).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    refuse_to_replace_a_secret_key(path)?;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let name = path.file_name().ok_or_else(|| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!("{}: not a file name", path.display()),
        )
    })?;
    std::fs::create_dir_all(dir)?;
    let tmp = dir.join(format!(
        ".{}.tmp-{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)?;
        // The rename is durable once the directory entry is: flush the directory too. Not
        // every file system lets a directory be opened for that; the rename has happened
        // either way.
        if let Ok(d) = std::fs::File::open(dir) {
            let _ = d.sync_all();
        }
        Ok(())
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::funnel::example;

    fn scratch(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("perch-shared-file-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    /// Issue 26, finding 9: no output replaces a secret key, and a key others may read is
    /// refused naming `chmod 600`.
    #[test]
    fn secret_keys_are_never_replaced_and_must_be_private() {
        use std::os::unix::fs::PermissionsExt as _;
        let dir = scratch("secret");
        std::fs::create_dir_all(&dir).unwrap();
        let key = dir.join("k");
        let line = std::format!("{}{}\n", signature::SECRET_KEY_FILE_PREFIX, "ab".repeat(32));
        std::fs::write(&key, &line).unwrap();
        std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600)).unwrap();
        assert!(read_secret_key(&key).is_ok());
        let e = write_atomic(&key, b"{}").unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::AlreadyExists);
        assert!(e.to_string().contains("secret key"), "{e}");
        assert_eq!(std::fs::read_to_string(&key).unwrap(), line);
        std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o644)).unwrap();
        let e = read_secret_key(&key).unwrap_err().to_string();
        assert!(e.contains("chmod 600"), "{e}");
        // anything else is replaced as before
        let other = dir.join("o");
        std::fs::write(&other, "perch-ed25519-public-key 00").unwrap();
        write_atomic(&other, b"new").unwrap();
        assert_eq!(std::fs::read(&other).unwrap(), b"new");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn writes_replace_whole_files_and_leave_no_temporaries() {
        let dir = scratch("atomic");
        let path = dir.join("sub").join("out.json");
        write_atomic(&path, b"first").unwrap();
        write_atomic(&path, b"second").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"second");
        let entries: Vec<_> = std::fs::read_dir(path.parent().unwrap()).unwrap().collect();
        assert_eq!(entries.len(), 1);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_path_without_a_file_name_is_refused_before_writing() {
        assert!(write_atomic(Path::new("/"), b"x").is_err());
    }

    #[test]
    fn load_picks_the_encoding_by_magic_not_by_extension() {
        let dir = scratch("magic");
        let funnel = example::ellipse_with_nose_barrier().unwrap();
        // Deliberately misleading extensions: the content decides.
        let bin_path = dir.join("funnel.json");
        let json_path = dir.join("funnel.bin");
        save(&bin_path, &funnel, Encoding::Binary).unwrap();
        save(&json_path, &funnel, Encoding::Json).unwrap();
        let b = load(&bin_path).unwrap();
        let j = load(&json_path).unwrap();
        assert_eq!(b.encoding, Encoding::Binary);
        assert_eq!(j.encoding, Encoding::Json);
        assert_eq!(b.funnel, funnel);
        assert_eq!(j.funnel, funnel);
        assert_eq!(b.bytes, encode_binary(&funnel).unwrap());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn refusals_name_the_file_the_encoding_and_the_problem() {
        let dir = scratch("refused");
        std::fs::create_dir_all(&dir).unwrap();
        let funnel = example::ellipse_with_nose_barrier().unwrap();
        let mut bin = encode_binary(&funnel).unwrap();
        let mid = bin.len() / 2;
        bin[mid] ^= 1;
        let path = dir.join("flipped.bin");
        std::fs::write(&path, &bin).unwrap();
        let msg = load(&path).unwrap_err().to_string();
        assert!(msg.contains("flipped.bin") && msg.contains("binary") && msg.contains("CRC"));

        let path = dir.join("junk.json");
        std::fs::write(&path, b"{\"not\": \"a funnel\"}").unwrap();
        let msg = load(&path).unwrap_err().to_string();
        assert!(msg.contains("junk.json") && msg.contains("JSON"), "{msg}");

        let missing = dir.join("missing.bin");
        assert!(matches!(load(&missing), Err(FileError::Io { .. })));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
