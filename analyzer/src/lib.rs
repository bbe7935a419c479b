//! The analyzer component of refspread.
