//! The plant component of refspread.
