//! Feedback gains `K(t, i, 1)` of the RS law (3.15): any gain schedule over
//! the reference segments. The plank-block's design (Appendix F.3) lives with
//! its reference, in `reference::plank_block::gains`.

use crate::reference::SegmentKey;
use nalgebra::{SMatrix, SVector};

/// A gain for every measurable segment of the reference: the segment's key
/// and its reference state at the time of evaluation determine `K`.
pub trait GainSchedule<const NX: usize, const NU: usize>: Send + Sync {
    /// `K(t, i, 1)` for segment `key` at reference state `alpha`, or `None`
    /// for segments without feedback (the unspecified modes): the same
    /// answer, `Some` or `None`, for every state of a segment.
    fn gain(&self, key: SegmentKey, alpha: &SVector<f64, NX>) -> Option<SMatrix<f64, NU, NX>>;
}
