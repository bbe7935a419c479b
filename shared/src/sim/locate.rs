//! Locating where a function of the state crosses zero inside one accepted
//! step: a guard `gamma^s(x) = h_s(q)` (5.14) closing (an impact) or, with
//! complementary contacts, a contact force `lambda_s` falling to zero (a
//! release).
//!
//! A step is accepted on its error estimate alone, so a guard can dip below
//! zero and come back inside it (grazing), cross several times, or start at
//! or below zero. [`may_cross`] screens each step from the values and rates at
//! its two ends (no model evaluation); only a step that passes the screen is
//! scanned on its dense output by [`first_root`], which returns the earliest
//! crossing. [`newton`] then lands on the integrator's own solution and says
//! when it could not.

/// Subintervals in which [`first_root`] samples a step.
pub(crate) const SCAN_PARTS: usize = 8;

/// Newton iterations of [`newton`] before it gives up.
pub(crate) const NEWTON_ITERATIONS: usize = 8;

/// The smallest value of the cubic Hermite interpolant of `(g0, r0)` at the
/// start and `(g1, r1)` at the end of a step of length `h` (value and time
/// derivative at both ends), over the step.
fn hermite_min(g0: f64, r0: f64, g1: f64, r1: f64, h: f64) -> f64 {
    // p(s) = a s^3 + b s^2 + c s + d on s in [0, 1], p'(s) = h * rate.
    let (m0, m1) = (r0 * h, r1 * h);
    let a = 2.0 * (g0 - g1) + m0 + m1;
    let b = 3.0 * (g1 - g0) - 2.0 * m0 - m1;
    let c = m0;
    let p = |s: f64| ((a * s + b) * s + c) * s + g0;
    // Critical points: 3 a s^2 + 2 b s + c = 0.
    let (qa, qb, qc) = (3.0 * a, 2.0 * b, c);
    let mut lo = g0.min(g1);
    let mut consider = |s: f64| {
        if s > 0.0 && s < 1.0 {
            lo = lo.min(p(s));
        }
    };
    if qa.abs() <= 1e-300 {
        if qb != 0.0 {
            consider(-qc / qb);
        }
    } else {
        let disc = qb * qb - 4.0 * qa * qc;
        if disc >= 0.0 {
            let sq = disc.sqrt();
            consider((-qb - sq) / (2.0 * qa));
            consider((-qb + sq) / (2.0 * qa));
        }
    }
    lo
}

/// Whether a function with value `g0` and rate `r0` at the start of a step
/// of length `h`, and `g1`, `r1` at its end, may be zero inside the step:
/// it ends at or below zero, it turns around (approaching at the start,
/// separating at the end: a possible graze), or the cubic through the end
/// values and rates dips to zero. A step that fails all three keeps its sign
/// unless its rate changes sign twice inside it, which an accepted
/// fifth-order step does not leave unresolved.
pub(crate) fn may_cross(g0: f64, r0: f64, g1: f64, r1: f64, h: f64) -> bool {
    g1 <= 0.0 || (r0 < 0.0 && r1 > 0.0) || hermite_min(g0, r0, g1, r1, h) <= 0.0
}

/// The earliest time in `[t0, t1]` at which `f` (value and rate at `t`, from
/// the step's dense output) goes from positive to `<= 0`, given its values
/// at the ends (`start`, `end`). The step is cut into [`SCAN_PARTS`]; in the
/// first part where the value changes sign, or where it turns around
/// (rate from negative to positive) with a minimum at or below zero, the
/// root is bracketed and found by [`bracketed_root`]. Where the value starts
/// at or below zero, only a later crossing from above counts (a guard that
/// is touching but separating is not an impact).
pub(crate) fn first_root(
    mut f: impl FnMut(f64) -> (f64, f64),
    t0: f64,
    t1: f64,
    start: (f64, f64),
    end: (f64, f64),
) -> Option<f64> {
    let (mut a, (mut ga, mut ra)) = (t0, start);
    for j in 1..=SCAN_PARTS {
        let b = if j == SCAN_PARTS {
            t1
        } else {
            t0 + (t1 - t0) * j as f64 / SCAN_PARTS as f64
        };
        let (gb, rb) = if j == SCAN_PARTS { end } else { f(b) };
        if ga > 0.0 {
            if gb <= 0.0 {
                return Some(bracketed_root(|t| f(t).0, a, b, ga, gb));
            }
            if ra < 0.0 && rb > 0.0 {
                let t_min = bracketed_root(|t| -f(t).1, a, b, -ra, -rb);
                let g_min = f(t_min).0;
                if g_min <= 0.0 {
                    return Some(bracketed_root(|t| f(t).0, a, t_min, ga, g_min));
                }
            }
        }
        (a, ga, ra) = (b, gb, rb);
    }
    None
}

/// Newton's method on `f` (value and rate at `t`) from `t_guess`, kept
/// inside `[ta, tb]`: the time at which `|value| <= tol`, or, when it does
/// not get there within [`NEWTON_ITERATIONS`] (a rate of zero or of the
/// wrong sign, a step that leaves the interval, divergence), the last time
/// and value, so that the caller reports a failure instead of a wrong time.
/// On success the last evaluation of `f` was at the returned time.
pub(crate) fn newton(
    mut f: impl FnMut(f64) -> (f64, f64),
    t_guess: f64,
    ta: f64,
    tb: f64,
    tol: f64,
) -> Result<f64, (f64, f64)> {
    let mut t = t_guess;
    for _ in 0..NEWTON_ITERATIONS {
        let (value, rate) = f(t);
        if value.abs() <= tol {
            return Ok(t);
        }
        let t_new = (t - value / rate).clamp(ta, tb);
        if !t_new.is_finite() || t_new == t {
            return Err((t, value));
        }
        t = t_new;
    }
    let (value, _) = f(t);
    if value.abs() <= tol {
        Ok(t)
    } else {
        Err((t, value))
    }
}

/// A root of `g` on `[a, b]` with `g(a) > 0 >= g(b)`, by the Illinois variant
/// of regula falsi, to a relative time accuracy of about `1e-15`.
pub(crate) fn bracketed_root(
    mut g: impl FnMut(f64) -> f64,
    mut a: f64,
    mut b: f64,
    mut ga: f64,
    mut gb: f64,
) -> f64 {
    let mut side = 0i8;
    for _ in 0..200 {
        if gb == 0.0 {
            return b;
        }
        let t = (a * gb - b * ga) / (gb - ga);
        let t = if t.is_finite() && t > a.min(b) && t < a.max(b) {
            t
        } else {
            0.5 * (a + b)
        };
        if (b - a).abs() <= 1e-15 * t.abs().max(1.0) {
            return b;
        }
        let gt = g(t);
        if gt > 0.0 {
            a = t;
            ga = gt;
            if side == -1 {
                gb *= 0.5;
            }
            side = -1;
        } else {
            b = t;
            gb = gt;
            if side == 1 {
                ga *= 0.5;
            }
            side = 1;
        }
    }
    b
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn newton_that_does_not_converge_is_an_error_not_a_time() {
        // g(t) = cbrt(t - 0.5): Newton's step doubles the distance to the root
        // and flips its side, from any start but the root itself.
        let g = |t: f64| {
            let d: f64 = t - 0.5;
            (d.cbrt(), d.abs().powf(-2.0 / 3.0) / 3.0)
        };
        let got = newton(g, 0.5 + 1e-3, 0.0, 1.0, 1e-12);
        assert!(
            got.is_err(),
            "a diverging Newton iteration returned a time: {got:?}"
        );
        // The same iteration on a well-behaved guard converges to its root.
        let lin = |t: f64| (0.3 - t, -1.0);
        assert_eq!(newton(lin, 0.29, 0.0, 1.0, 1e-12), Ok(0.3));
    }

    #[test]
    fn the_scan_finds_the_first_of_several_roots() {
        // 0.2 + cos(60 t) on [0, 0.25] starts above zero, ends below it and
        // crosses five times; regula falsi on the whole window may land on any.
        let f = |t: f64| (0.2 + (60.0 * t).cos(), -60.0 * (60.0 * t).sin());
        let (t0, t1) = (0.0, 0.25);
        let first = (std::f64::consts::PI - 0.2f64.acos()) / 60.0;
        let got = first_root(f, t0, t1, f(t0), f(t1)).expect("a root");
        assert!(f(t1).0 <= 0.0, "the window ends below zero");
        assert!((got - first).abs() < 1e-12, "{got} vs first root {first}");
    }
}
