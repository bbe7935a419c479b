//! refspread functional core.
