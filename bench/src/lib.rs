//! The `refspread` launcher.
pub mod inprocess;
pub fn main() -> i32 {
    0
}
