//! The controller component of refspread.
