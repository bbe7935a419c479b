//! A Bundle's bytes that nobody can change: a memfd sealed against writing,
//! shrinking and growing (memfd_create(2), fcntl(2) `F_ADD_SEALS`).

use std::fs::File;
use std::io::{Seek, SeekFrom};
use std::os::fd::{AsRawFd, FromRawFd};

/// The seals that make a file's bytes immutable for as long as it exists.
const SEALS: libc::c_int = libc::F_SEAL_WRITE | libc::F_SEAL_SHRINK | libc::F_SEAL_GROW;

fn check(ret: libc::c_int) -> std::io::Result<libc::c_int> {
    if ret < 0 {
        Err(std::io::Error::last_os_error())
    } else {
        Ok(ret)
    }
}

/// Whether `file` already carries [`SEALS`] (a sealed memfd).
fn is_sealed(file: &File) -> bool {
    // SAFETY: F_GET_SEALS reads only the descriptor; -1 (EINVAL) on files
    // that cannot be sealed.
    let seals = unsafe { libc::fcntl(file.as_raw_fd(), libc::F_GET_SEALS) };
    seals >= 0 && seals & SEALS == SEALS
}

/// The memfd's name for a copy of `origin`: `bundle:<origin>` (it shows
/// in `/proc/<pid>/maps` as `/memfd:bundle:<origin> (deleted)`), at most
/// the 249 bytes memfd_create(2) takes.
pub(super) fn memfd_name(origin: &str) -> std::ffi::CString {
    let mut name: Vec<u8> = format!("bundle:{origin}").into_bytes();
    name.retain(|&b| b != 0);
    name.truncate(240);
    std::ffi::CString::new(name).expect("no NUL left")
}

/// `file` itself if it is sealed already, else a sealed memfd holding a
/// copy of its bytes, positioned at its start (`origin` names it). A file
/// changed while it is copied gives a copy whose checksum does not match
/// (refused later).
pub(super) fn sealed(mut file: File, origin: &str) -> std::io::Result<File> {
    if is_sealed(&file) {
        file.seek(SeekFrom::Start(0))?;
        return Ok(file);
    }
    let name = memfd_name(origin);
    // SAFETY: the name is a NUL-terminated string; the flags are valid.
    let fd = check(unsafe {
        libc::memfd_create(name.as_ptr(), libc::MFD_CLOEXEC | libc::MFD_ALLOW_SEALING)
    })?;
    // SAFETY: a new descriptor that nothing else owns.
    let mut copy = unsafe { File::from_raw_fd(fd) };
    std::io::copy(&mut file, &mut copy)?;
    // SAFETY: F_ADD_SEALS reads only its integer argument. F_SEAL_SEAL last:
    // no seal can be removed, none added.
    check(unsafe { libc::fcntl(fd, libc::F_ADD_SEALS, SEALS | libc::F_SEAL_SEAL) })?;
    copy.seek(SeekFrom::Start(0))?;
    Ok(copy)
}
