//! The wire messages as bytes, for transports that copy them (zenoh, the
//! sockets of `refspread latency`): the same bytes iceoryx2 moves in place.

use crate::wire::{Command, Hello, Report, StateSample};

/// `#[repr(C)]` wire messages of plain integers and floats with explicit
/// padding fields.
///
/// # Safety
/// Every byte of a value is initialized and every bit pattern is a valid value.
pub unsafe trait Plain: Copy {}
// SAFETY: `#[repr(C)]`, integers, floats and arrays of them, explicit padding fields.
unsafe impl<const NX: usize, const NU: usize> Plain for StateSample<NX, NU> {}
// SAFETY: as above.
unsafe impl<const NX: usize, const NU: usize> Plain for Command<NX, NU> {}
// SAFETY: as above.
unsafe impl Plain for Report {}
// SAFETY: as above.
unsafe impl Plain for Hello {}
// SAFETY: an integer (the analyzer's progress message).
unsafe impl Plain for u64 {}

/// The bytes of `v`.
pub fn bytes_of<T: Plain>(v: &T) -> &[u8] {
    // SAFETY: `Plain` types have no uninitialized bytes.
    unsafe { std::slice::from_raw_parts((v as *const T).cast::<u8>(), size_of::<T>()) }
}

/// The message, if `b` has the size of a `T` (a message of another build or
/// system has another size).
pub fn from_bytes<T: Plain>(b: &[u8]) -> Option<T> {
    // SAFETY: the length is checked, and every bit pattern is a `Plain` value.
    (b.len() == size_of::<T>()).then(|| unsafe { std::ptr::read_unaligned(b.as_ptr().cast::<T>()) })
}
