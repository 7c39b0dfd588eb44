//! Reading a file an operator names (configuration, parameter dump, memory import dump)
//! safely: only a regular file, only up to a size limit.
//!
//! A plain `read_to_string` follows a link to `/dev/zero` until memory runs out and blocks
//! forever on a FIFO nobody writes to. [`read_to_string`] instead opens with `O_NONBLOCK`
//! (opening a FIFO then returns at once), asks the opened file what it is (`fstat` on the
//! descriptor, not the path, so the file cannot be swapped between the check and the read),
//! refuses anything but a regular file and any file larger than the limit, and reads at most
//! one byte past the limit (a file growing meanwhile is refused too). Symbolic links to
//! regular files are followed as usual.

use std::fs::{File, FileType, OpenOptions};
use std::io::{self, Read};
use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
use std::path::Path;

/// Size limit for the text files an operator hands the daemon: configuration and
/// parameter dumps [bytes] (1 MiB; the largest real one is a few kB).
pub const TEXT_LIMIT: u64 = 1 << 20;

/// The contents of the regular file at `path` as UTF-8, if it has at most `limit` bytes.
/// Errors are the operating system's (missing file, no permission) or, of kind
/// `InvalidInput`, "not a regular file (a FIFO)" and "larger than the limit of …".
pub fn read_to_string(path: &Path, limit: u64) -> io::Result<String> {
    let bytes = read(path, limit)?;
    String::from_utf8(bytes).map_err(|e| io::Error::new(io::ErrorKind::InvalidData, e))
}

/// The bytes of the regular file at `path`, if it has at most `limit` bytes (see the module
/// doc).
pub fn read(path: &Path, limit: u64) -> io::Result<Vec<u8>> {
    let file = OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK | libc::O_NOCTTY)
        .open(path)?;
    let metadata = file.metadata()?;
    if !metadata.is_file() {
        return Err(refused(format!(
            "not a regular file ({})",
            kind(metadata.file_type())
        )));
    }
    if metadata.len() > limit {
        return Err(refused(format!(
            "{} bytes: larger than the limit of {limit} bytes",
            metadata.len()
        )));
    }
    read_at_most(file, metadata.len(), limit)
}

/// Reads `file` (`len` bytes when it was checked) up to one byte past `limit`.
fn read_at_most(file: File, len: u64, limit: u64) -> io::Result<Vec<u8>> {
    let mut bytes = Vec::with_capacity(usize::try_from(len).unwrap_or(0));
    file.take(limit.saturating_add(1)).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > limit {
        return Err(refused(format!(
            "grew past the limit of {limit} bytes while read"
        )));
    }
    Ok(bytes)
}

/// What a file that is not a regular file is, in words.
fn kind(file_type: FileType) -> &'static str {
    if file_type.is_dir() {
        "a directory"
    } else if file_type.is_fifo() {
        "a FIFO"
    } else if file_type.is_char_device() {
        "a character device"
    } else if file_type.is_block_device() {
        "a block device"
    } else if file_type.is_socket() {
        "a socket"
    } else {
        "of an unknown type"
    }
}

fn refused(why: String) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidInput, why)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::ffi::CString;
    use std::os::unix::ffi::OsStrExt;
    use std::sync::mpsc;
    use std::time::Duration;

    /// `read` of `path` in a thread, so a read that blocks fails the test instead of
    /// hanging it.
    fn read_within_seconds(path: &Path, limit: u64) -> io::Result<Vec<u8>> {
        let (tx, rx) = mpsc::channel();
        let path = path.to_path_buf();
        std::thread::spawn(move || {
            let _ = tx.send(read(&path, limit));
        });
        rx.recv_timeout(Duration::from_secs(10))
            .expect("the read returned (did not block)")
    }

    fn refused_with(result: io::Result<Vec<u8>>, words: &str) {
        let e = result.unwrap_err();
        assert_eq!(e.kind(), io::ErrorKind::InvalidInput, "{e}");
        assert!(e.to_string().contains(words), "{e} lacks {words}");
    }

    #[test]
    fn a_fifo_is_refused_at_once() {
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("serpd.toml");
        let name = CString::new(fifo.as_os_str().as_bytes()).unwrap();
        // SAFETY: a valid NUL-terminated path; mkfifo only creates a file.
        assert_eq!(unsafe { libc::mkfifo(name.as_ptr(), 0o600) }, 0);
        refused_with(
            read_within_seconds(&fifo, TEXT_LIMIT),
            "not a regular file (a FIFO)",
        );
    }

    #[test]
    fn a_link_to_dev_zero_is_refused_and_a_link_to_a_file_followed() {
        let dir = tempfile::tempdir().unwrap();
        let zero = dir.path().join("zero.parm");
        std::os::unix::fs::symlink("/dev/zero", &zero).unwrap();
        refused_with(read_within_seconds(&zero, TEXT_LIMIT), "a character device");
        let real = dir.path().join("real.parm");
        std::fs::write(&real, "MPC_ETA 2\n").unwrap();
        let link = dir.path().join("link.parm");
        std::os::unix::fs::symlink(&real, &link).unwrap();
        assert_eq!(read_to_string(&link, TEXT_LIMIT).unwrap(), "MPC_ETA 2\n");
    }

    #[test]
    fn a_directory_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        refused_with(read_within_seconds(dir.path(), TEXT_LIMIT), "a directory");
    }

    #[test]
    fn a_file_over_the_limit_is_refused_and_one_at_it_read() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("big.toml");
        std::fs::write(&path, vec![b'#'; 101]).unwrap();
        refused_with(read(&path, 100), "larger than the limit of 100 bytes");
        assert_eq!(read(&path, 101).unwrap().len(), 101);
        let e = read_to_string(&dir.path().join("missing"), 100).unwrap_err();
        assert_eq!(e.kind(), io::ErrorKind::NotFound, "{e}");
    }

    #[test]
    fn a_file_that_grew_past_the_limit_after_the_check_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("growing.parm");
        std::fs::write(&path, vec![b'#'; 200]).unwrap();
        // Checked at 50 bytes, 200 there when read.
        let file = File::open(&path).unwrap();
        refused_with(
            read_at_most(file, 50, 100),
            "grew past the limit of 100 bytes",
        );
    }
}
