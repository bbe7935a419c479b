//! The `refspread` binary; everything is in the library (`refspread_bench`).
fn main() {
    std::process::exit(refspread_bench::main());
}
