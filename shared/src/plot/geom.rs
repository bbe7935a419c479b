//! Point filtering and polyline clipping, in axis space (`log10` applied on
//! log axes).
//!
//! plotters clamps out-of-range coordinates to the edge of the plotting area,
//! which would draw spurious lines along the frame; we therefore clip every
//! polyline to the visible rectangle ourselves before handing it over.

use super::axis::to_axis;
use super::figure::Scale;

/// A point in axis space.
type Pt = (f64, f64);

/// Visible rectangle in axis space (`x0 < x1`, `y0 < y1`, all finite).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Rect {
    pub x0: f64,
    pub x1: f64,
    pub y0: f64,
    pub y1: f64,
}

impl Rect {
    pub(crate) fn contains(&self, (x, y): (f64, f64)) -> bool {
        self.x0 <= x && x <= self.x1 && self.y0 <= y && y <= self.y1
    }
}

/// Transform points to axis space and split them into runs of consecutive
/// valid points: NaN/inf coordinates and non-positive values on a log axis
/// end a run (they leave a gap in the line instead of being bridged).
pub(crate) fn runs(points: &[(f64, f64)], xs: Scale, ys: Scale) -> Vec<Vec<(f64, f64)>> {
    let mut out = Vec::new();
    let mut cur = Vec::new();
    for &(x, y) in points {
        match (to_axis(xs, x), to_axis(ys, y)) {
            (Some(u), Some(v)) => cur.push((u, v)),
            _ => {
                if !cur.is_empty() {
                    out.push(std::mem::take(&mut cur));
                }
            }
        }
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

/// Clip a polyline to `r`; returns the visible pieces (each with >= 2 points).
pub(crate) fn clip_polyline(run: &[(f64, f64)], r: Rect) -> Vec<Vec<(f64, f64)>> {
    // Work at half scale so that differences of finite values cannot overflow.
    let h = Rect {
        x0: r.x0 * 0.5,
        x1: r.x1 * 0.5,
        y0: r.y0 * 0.5,
        y1: r.y1 * 0.5,
    };
    let mut pieces: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut cur: Vec<(f64, f64)> = Vec::new();
    let mut open = false; // the previous segment reached its end point inside `r`
    for w in run.windows(2) {
        let p = (w[0].0 * 0.5, w[0].1 * 0.5);
        let q = (w[1].0 * 0.5, w[1].1 * 0.5);
        match clip_segment(p, q, h) {
            Some((a, b, ends_inside)) => {
                if !open {
                    if cur.len() >= 2 {
                        pieces.push(std::mem::take(&mut cur));
                    } else {
                        cur.clear();
                    }
                    cur.push((a.0 * 2.0, a.1 * 2.0));
                }
                cur.push((b.0 * 2.0, b.1 * 2.0));
                open = ends_inside;
            }
            None => open = false,
        }
    }
    if cur.len() >= 2 {
        pieces.push(cur);
    }
    pieces
}

/// Liang–Barsky. Returns the visible part of `p`–`q` and whether `q` itself
/// is visible (so the next segment continues the same piece).
fn clip_segment(p: Pt, q: Pt, r: Rect) -> Option<(Pt, Pt, bool)> {
    let d = (q.0 - p.0, q.1 - p.1);
    let mut t0 = 0.0_f64;
    let mut t1 = 1.0_f64;
    let checks = [
        (-d.0, p.0 - r.x0),
        (d.0, r.x1 - p.0),
        (-d.1, p.1 - r.y0),
        (d.1, r.y1 - p.1),
    ];
    for (pk, qk) in checks {
        if !(pk.is_finite() && qk.is_finite()) {
            return None;
        }
        if pk == 0.0 {
            if qk < 0.0 {
                return None;
            }
        } else {
            let t = qk / pk;
            if pk < 0.0 {
                if t > t1 {
                    return None;
                }
                t0 = t0.max(t);
            } else {
                if t < t0 {
                    return None;
                }
                t1 = t1.min(t);
            }
        }
    }
    let a = if t0 > 0.0 {
        (p.0 + t0 * d.0, p.1 + t0 * d.1)
    } else {
        p
    };
    let (b, inside) = if t1 < 1.0 {
        ((p.0 + t1 * d.0, p.1 + t1 * d.1), false)
    } else {
        (q, true)
    };
    Some((a, b, inside))
}

/// Drop points closer than `min_dist` pixels to the previously kept one
/// (the last point is always kept). Dense data would otherwise turn into
/// ragged wide lines, since plotters rounds every vertex to whole pixels.
pub(crate) fn decimate(points: &[(i32, i32)], min_dist: i32) -> Vec<(i32, i32)> {
    let Some((&first, rest)) = points.split_first() else {
        return Vec::new();
    };
    let min2 = i64::from(min_dist) * i64::from(min_dist);
    let mut out = vec![first];
    let mut last = first;
    for (i, &p) in rest.iter().enumerate() {
        let dx = i64::from(p.0) - i64::from(last.0);
        let dy = i64::from(p.1) - i64::from(last.1);
        if dx.saturating_mul(dx).saturating_add(dy.saturating_mul(dy)) >= min2
            || (i + 1 == rest.len() && p != last)
        {
            out.push(p);
            last = p;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const R: Rect = Rect {
        x0: 0.0,
        x1: 10.0,
        y0: 0.0,
        y1: 10.0,
    };

    #[test]
    fn plot_runs_split_at_invalid_points() {
        let pts = [
            (1.0, 1.0),
            (2.0, f64::NAN),
            (3.0, 3.0),
            (4.0, 4.0),
            (f64::INFINITY, 1.0),
        ];
        let r = runs(&pts, Scale::Linear, Scale::Linear);
        assert_eq!(r, vec![vec![(1.0, 1.0)], vec![(3.0, 3.0), (4.0, 4.0)]]);
        let r = runs(
            &[(1.0, 10.0), (2.0, 0.0), (3.0, -1.0), (100.0, 1000.0)],
            Scale::Log10,
            Scale::Log10,
        );
        assert_eq!(r, vec![vec![(0.0, 1.0)], vec![(2.0, 3.0)]]);
    }

    #[test]
    fn plot_clip_keeps_inside_and_cuts_outside() {
        let inside = [(1.0, 1.0), (2.0, 5.0), (9.0, 9.0)];
        assert_eq!(clip_polyline(&inside, R), vec![inside.to_vec()]);

        // Leaves through the right edge and comes back: two pieces.
        let out_and_back = [(5.0, 5.0), (15.0, 5.0), (5.0, 6.0)];
        let p = clip_polyline(&out_and_back, R);
        assert_eq!(p.len(), 2);
        assert_eq!(p[0], vec![(5.0, 5.0), (10.0, 5.0)]);
        assert_eq!(p[1][1], (5.0, 6.0));
        assert!((p[1][0].0 - 10.0).abs() < 1e-12);

        // Entirely outside.
        assert!(clip_polyline(&[(-5.0, -5.0), (-1.0, 20.0)], R).is_empty());
        // Crossing the whole rectangle.
        let p = clip_polyline(&[(-10.0, 5.0), (20.0, 5.0)], R);
        assert_eq!(p, vec![vec![(0.0, 5.0), (10.0, 5.0)]]);
    }

    #[test]
    fn plot_decimate_keeps_ends_and_spikes() {
        assert!(decimate(&[], 2).is_empty());
        assert_eq!(decimate(&[(1, 1)], 2), [(1, 1)]);
        let dense: Vec<(i32, i32)> = (0..100).map(|i| (i / 10, 0)).collect();
        let d = decimate(&dense, 2);
        assert_eq!(d.first(), Some(&(0, 0)));
        assert_eq!(d.last(), Some(&(9, 0)));
        assert!(d.len() <= 6, "{d:?}");
        let spike = [(0, 0), (1, 0), (1, 50), (2, 0), (3, 0)];
        assert!(decimate(&spike, 2).contains(&(1, 50)));
        assert_eq!(
            decimate(&[(i32::MIN, i32::MIN), (i32::MAX, i32::MAX)], 2).len(),
            2
        );
    }

    #[test]
    fn plot_clip_survives_huge_values() {
        let p = clip_polyline(
            &[(5.0, 5.0), (f64::MAX, -f64::MAX), (-f64::MAX, f64::MAX)],
            R,
        );
        for piece in &p {
            for &(x, y) in piece {
                assert!(x.is_finite() && y.is_finite());
                assert!((-1e-9..=10.0 + 1e-9).contains(&x), "{x}");
                assert!((-1e-9..=10.0 + 1e-9).contains(&y), "{y}");
            }
        }
        assert!(!p.is_empty());
        // Degenerate segments and single points.
        assert!(clip_polyline(&[(1.0, 1.0)], R).is_empty());
        assert_eq!(clip_polyline(&[(1.0, 1.0), (1.0, 1.0)], R).len(), 1);
    }
}
