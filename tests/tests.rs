//! End-to-end tests of the `refspread` binary.
