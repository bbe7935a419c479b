//! One row of the analyzer's per-tick trace.

/// The science and flags of one tick.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct TraceRow {
    /// Tick.
    pub tick: u64,
    /// `t_k`.
    pub t: f64,
    /// Plant mode bitmask.
    pub mode: u32,
    /// Sample flags.
    pub flags: u32,
    /// True while the nominal event is incomplete (unspecified modes).
    pub unspecified: bool,
    /// `|e_R|`, mode-matched.
    pub e_r: f64,
    /// `|e_C|`.
    pub e_euclid: f64,
    /// `|eps z|`.
    pub eps_z: f64,
    /// `|e_R - eps z|` (NaN when plant and local model are in different phases).
    pub prediction_error: f64,
    /// `|feedback|` applied over the previous tick.
    pub feedback: f64,
    /// Smallest closed-contact force over the previous tick.
    pub min_contact_force: f64,
}

impl TraceRow {
    /// CSV header.
    pub const CSV_HEADER: &'static str =
        "tick,t,mode,flags,unspecified,e_R,e_euclid,eps_z,pred_err,feedback,min_contact_force";

    /// This row as CSV.
    pub fn csv(&self) -> String {
        format!(
            "{},{:.9},{},{},{},{:.9e},{:.9e},{:.9e},{:.9e},{:.9e},{:.6e}",
            self.tick,
            self.t,
            self.mode,
            self.flags,
            self.unspecified as u8,
            self.e_r,
            self.e_euclid,
            self.eps_z,
            self.prediction_error,
            self.feedback,
            self.min_contact_force
        )
    }
}
