//! The `refspread` launcher.
pub fn main() -> i32 {
    0
}
