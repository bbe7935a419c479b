//! Quintic polynomials through position, velocity and acceleration boundary
//! conditions, (D.7)-(D.8) (with the ERRATA: the coefficients are the
//! *inverse* of the boundary matrix times the boundary values).

/// `p(t) = sum_k c_k (t - t0)^k`, `k = 0..5`, on a design interval
/// `[t0, t1]`; it is evaluated outside the interval too (extended segments).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quintic {
    /// Start of the design interval.
    pub t0: f64,
    /// Coefficients in powers of `t - t0`.
    pub c: [f64; 6],
}

/// Value and first three time derivatives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Jet {
    /// `p`.
    pub p: f64,
    /// `p'`.
    pub v: f64,
    /// `p''`.
    pub a: f64,
    /// `p'''`.
    pub j: f64,
}

impl Quintic {
    /// The quintic with `p, p', p''` equal to `start` at `t0` and to `end` at `t1`.
    pub fn through(t0: f64, start: [f64; 3], t1: f64, end: [f64; 3]) -> Self {
        let t = t1 - t0;
        let [p0, v0, a0] = start;
        let [p1, v1, a1] = end;
        // Closed form of (D.8) solved for the coefficients in powers of (t - t0).
        let c3 = (20.0 * (p1 - p0) - (8.0 * v1 + 12.0 * v0) * t - (3.0 * a0 - a1) * t * t)
            / (2.0 * t.powi(3));
        let c4 = (30.0 * (p0 - p1) + (14.0 * v1 + 16.0 * v0) * t + (3.0 * a0 - 2.0 * a1) * t * t)
            / (2.0 * t.powi(4));
        let c5 =
            (12.0 * (p1 - p0) - (6.0 * v1 + 6.0 * v0) * t - (a0 - a1) * t * t) / (2.0 * t.powi(5));
        Self {
            t0,
            c: [p0, v0, 0.5 * a0, c3, c4, c5],
        }
    }

    /// `p` and its first three derivatives at `t`.
    pub fn jet(&self, t: f64) -> Jet {
        let s = t - self.t0;
        let c = &self.c;
        Jet {
            p: c[0] + s * (c[1] + s * (c[2] + s * (c[3] + s * (c[4] + s * c[5])))),
            v: c[1] + s * (2.0 * c[2] + s * (3.0 * c[3] + s * (4.0 * c[4] + s * 5.0 * c[5]))),
            a: 2.0 * c[2] + s * (6.0 * c[3] + s * (12.0 * c[4] + s * 20.0 * c[5])),
            j: 6.0 * c[3] + s * (24.0 * c[4] + s * 60.0 * c[5]),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn meets_all_six_boundary_conditions() {
        let q = Quintic::through(0.5, [2.0, -1.0, 0.3], 1.7, [0.15, -3.0, 0.0]);
        let a = q.jet(0.5);
        let b = q.jet(1.7);
        for (got, want) in [
            (a.p, 2.0),
            (a.v, -1.0),
            (a.a, 0.3),
            (b.p, 0.15),
            (b.v, -3.0),
            (b.a, 0.0),
        ] {
            assert!((got - want).abs() < 1e-12, "{got} vs {want}");
        }
        // Derivatives are consistent with finite differences.
        let (t, d) = (1.1, 1e-6);
        assert!(((q.jet(t + d).p - q.jet(t - d).p) / (2.0 * d) - q.jet(t).v).abs() < 1e-8);
        assert!(((q.jet(t + d).a - q.jet(t - d).a) / (2.0 * d) - q.jet(t).j).abs() < 1e-7);
    }
}
