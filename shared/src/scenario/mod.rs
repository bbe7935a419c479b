//! Scenario files (see SCENARIO.md).
