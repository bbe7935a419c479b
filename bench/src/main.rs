//! The `refspread` binary; everything is in the library (`refspread_bench`).

/// Counts heap allocations per thread (the shells report them per tick).
#[global_allocator]
static ALLOCATOR: refspread::transport::CountingAllocator = refspread::transport::CountingAllocator;
fn main() {
    // Behave like other Unix tools when stdout is closed early (`refspread ... | head`):
    // die quietly on SIGPIPE instead of panicking on the failed write.
    // SAFETY: restoring the default disposition of SIGPIPE before any thread exists.
    unsafe { libc::signal(libc::SIGPIPE, libc::SIG_DFL) };
    std::process::exit(refspread_bench::main());
}
