//! The signing key on disk: exactly 32 bytes in a file only its owner may read.
//!
//! [`load`] refuses a file that group or others can read or write (as ssh refuses such a
//! private key), anything but a regular file, and any length but 32. [`create`] writes a new
//! key with mode 0600 through a temporary file and a rename, and never replaces an existing
//! key unless asked to.

use crate::signing::SecretKey;
use std::fmt;
use std::fs::{self, File, OpenOptions};
use std::io::{self, Read, Write};
use std::os::unix::fs::{MetadataExt, OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};

/// A key file that cannot be used.
#[derive(Debug)]
pub struct KeyFileError {
    /// The file.
    pub path: PathBuf,
    /// What is wrong with it.
    pub problem: KeyProblem,
}

/// What is wrong with a key file.
#[derive(Debug)]
pub enum KeyProblem {
    /// It could not be read or written.
    Io(io::Error),
    /// Not a regular file (a directory, a device, a FIFO…).
    NotRegular,
    /// Group or others may read or write it.
    Permissions(u32),
    /// Not 32 bytes long.
    Length(u64),
    /// [`create`] found a key there and was not asked to replace it.
    Exists,
}

impl fmt::Display for KeyFileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let path = self.path.display();
        match &self.problem {
            KeyProblem::Io(e) => write!(f, "signing key {path}: {e}"),
            KeyProblem::NotRegular => write!(f, "signing key {path}: not a regular file"),
            KeyProblem::Permissions(mode) => write!(
                f,
                "signing key {path}: mode {mode:04o} lets others read or change it; \
                 `chmod 600 {path}` (and keep its owner serpd's user)"
            ),
            KeyProblem::Length(n) => write!(
                f,
                "signing key {path}: {n} bytes, a MAVLink key is exactly 32 \
                 (write one with `serpd keys gen`)"
            ),
            KeyProblem::Exists => write!(
                f,
                "signing key {path} exists; pass --force to replace it \
                 (every ground station then needs the new key)"
            ),
        }
    }
}

impl std::error::Error for KeyFileError {}

fn error(path: &Path, problem: KeyProblem) -> KeyFileError {
    KeyFileError {
        path: path.to_path_buf(),
        problem,
    }
}

/// Reads the key at `path`.
pub fn load(path: &Path) -> Result<SecretKey, KeyFileError> {
    let io = |e| error(path, KeyProblem::Io(e));
    // O_NONBLOCK: opening a FIFO must not wait for a writer.
    let mut file = OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK)
        .open(path)
        .map_err(io)?;
    let meta = file.metadata().map_err(io)?;
    if !meta.is_file() {
        return Err(error(path, KeyProblem::NotRegular));
    }
    let mode = meta.mode() & 0o7777;
    if mode & 0o077 != 0 {
        return Err(error(path, KeyProblem::Permissions(mode)));
    }
    if meta.len() != 32 {
        return Err(error(path, KeyProblem::Length(meta.len())));
    }
    let mut bytes = [0u8; 32];
    file.read_exact(&mut bytes).map_err(io)?;
    Ok(SecretKey::from_bytes(bytes))
}

/// Writes `key` to `path` with mode 0600, atomically; an existing file is replaced only if
/// `replace`.
pub fn create(path: &Path, key: &SecretKey, replace: bool) -> Result<(), KeyFileError> {
    let io = |e| error(path, KeyProblem::Io(e));
    if !replace && fs::symlink_metadata(path).is_ok() {
        return Err(error(path, KeyProblem::Exists));
    }
    let tmp = path.with_extension(format!("tmp.{}", std::process::id()));
    let written = write_private(&tmp, key.as_bytes()).and_then(|()| fs::rename(&tmp, path));
    if written.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    written.map_err(io)?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        File::open(dir).and_then(|d| d.sync_all()).map_err(io)?;
    }
    Ok(())
}

/// Creates `path` (which must not exist) with mode 0600 and `bytes`, synced.
fn write_private(path: &Path, bytes: &[u8]) -> io::Result<()> {
    let mut file = OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(path)?;
    // The umask cannot widen 0600, but a narrower one must not hide the owner's own bits.
    file.set_permissions(fs::Permissions::from_mode(0o600))?;
    file.write_all(bytes)?;
    file.sync_all()
}

/// A new random key (from the operating system's generator).
pub fn random_key() -> io::Result<SecretKey> {
    let mut bytes = [0u8; 32];
    File::open("/dev/urandom")?.read_exact(&mut bytes)?;
    Ok(SecretKey::from_bytes(bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_created_key_loads_back_and_is_private() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("mavlink.key");
        let key = random_key().unwrap();
        create(&path, &key, false).unwrap();
        let mode = fs::metadata(&path).unwrap().mode() & 0o777;
        assert_eq!(mode, 0o600);
        assert_eq!(load(&path).unwrap(), key);
        let again = create(&path, &random_key().unwrap(), false).unwrap_err();
        assert!(matches!(again.problem, KeyProblem::Exists), "{again}");
        create(&path, &SecretKey::from_passphrase("x"), true).unwrap();
        assert_eq!(load(&path).unwrap(), SecretKey::from_passphrase("x"));
    }

    #[test]
    fn open_permissions_wrong_lengths_and_odd_files_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("k");
        fs::write(&path, [7u8; 32]).unwrap();
        fs::set_permissions(&path, fs::Permissions::from_mode(0o644)).unwrap();
        let e = load(&path).unwrap_err();
        assert!(matches!(e.problem, KeyProblem::Permissions(0o644)), "{e}");
        assert!(e.to_string().contains("chmod 600"), "{e}");
        fs::write(&path, [7u8; 31]).unwrap();
        fs::set_permissions(&path, fs::Permissions::from_mode(0o600)).unwrap();
        assert!(matches!(
            load(&path).unwrap_err().problem,
            KeyProblem::Length(31)
        ));
        assert!(matches!(
            load(dir.path()).unwrap_err().problem,
            KeyProblem::NotRegular
        ));
        let fifo = dir.path().join("fifo");
        let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
        // SAFETY: a valid NUL-terminated path.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        assert!(matches!(
            load(&fifo).unwrap_err().problem,
            KeyProblem::NotRegular
        ));
        let missing = load(&dir.path().join("none")).unwrap_err();
        assert!(matches!(missing.problem, KeyProblem::Io(_)));
    }
}
