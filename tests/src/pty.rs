//! A pseudo-terminal pair standing in for a serial line: serpd opens the terminal side by its
//! path (`/dev/pts/N`), the test reads and writes the raw bytes on the controller side.

use std::fs::File;
use std::io;
use std::os::fd::{FromRawFd, OwnedFd};
use std::path::PathBuf;

/// An open pseudo-terminal: the controller side as a file, the terminal side's path.
pub struct Pty {
    /// The controller side: what is written here arrives on the serial line.
    pub controller: File,
    /// The terminal side's path, for serpd's `serial:PATH:BAUD`.
    pub path: PathBuf,
    /// Kept open so the line does not hang up before serpd opens it.
    _terminal: OwnedFd,
}

impl Pty {
    /// Opens a pair in raw mode (no echo, no line editing: bytes pass as they are).
    pub fn open() -> io::Result<Pty> {
        let (mut controller, mut terminal) = (-1, -1);
        let mut name = [0 as libc::c_char; 128];
        // SAFETY: openpty writes two descriptors and a NUL-terminated name into the buffers
        // given; no termios or window size is passed.
        let rc = unsafe {
            libc::openpty(
                &mut controller,
                &mut terminal,
                name.as_mut_ptr(),
                std::ptr::null(),
                std::ptr::null(),
            )
        };
        if rc != 0 {
            return Err(io::Error::last_os_error());
        }
        // SAFETY: both descriptors were just opened by openpty and are owned here alone.
        let (controller, terminal) = unsafe {
            (
                File::from_raw_fd(controller),
                OwnedFd::from_raw_fd(terminal),
            )
        };
        raw(&terminal)?;
        // SAFETY: openpty wrote a NUL-terminated path into `name`.
        let path = unsafe { std::ffi::CStr::from_ptr(name.as_ptr()) }
            .to_string_lossy()
            .into_owned();
        Ok(Pty {
            controller,
            path: PathBuf::from(path),
            _terminal: terminal,
        })
    }
}

fn raw(fd: &OwnedFd) -> io::Result<()> {
    use std::os::fd::AsRawFd;
    // SAFETY: a zeroed termios is filled by tcgetattr before use; fd is a terminal.
    unsafe {
        let mut t: libc::termios = std::mem::zeroed();
        if libc::tcgetattr(fd.as_raw_fd(), &mut t) != 0 {
            return Err(io::Error::last_os_error());
        }
        libc::cfmakeraw(&mut t);
        if libc::tcsetattr(fd.as_raw_fd(), libc::TCSANOW, &t) != 0 {
            return Err(io::Error::last_os_error());
        }
    }
    Ok(())
}
