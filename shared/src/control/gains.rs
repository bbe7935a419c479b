//! Feedback gains `K(t, i, 1)` of the RS law (3.15): any gain schedule over
//! the reference segments. The plank-block's design (Appendix F.3) lives with
//! its reference, in `reference::plank_block::gains`.

use crate::reference::SegmentKey;
use nalgebra::{SMatrix, SVector};

/// A gain for every measurable segment of the reference: the segment's key,
/// the time and the reference state at that time determine `K`. Hand gains
/// (the thesis's PD designs) depend on the reference state only; designed
/// time-varying gains (`crate::design`) on the time.
pub trait GainSchedule<const NX: usize, const NU: usize>: Send + Sync {
    /// `K(t, i, 1)` for segment `key` at time `t` and reference state
    /// `alpha = alphabar(t)` of that segment, or `None` for segments without
    /// feedback (the unspecified modes): the same answer, `Some` or `None`,
    /// for every time of a segment.
    fn gain(
        &self,
        key: SegmentKey,
        t: f64,
        alpha: &SVector<f64, NX>,
    ) -> Option<SMatrix<f64, NU, NX>>;
}
