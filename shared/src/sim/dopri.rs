//! Dormand-Prince 5(4) with Hairer's step-size control and 4th-order dense
//! output (Hairer, Nørsett, Wanner, *Solving ODEs I*, II.5 and `dopri5.f`).
//!
//! Written here rather than taken from a crate because the event-based
//! simulator needs three things together that the available crates do not
//! offer without allocation: fixed-size `nalgebra` states, access to each
//! accepted step's dense interpolant (for guard location), and re-stepping
//! from the start of a step to an exact event time. It integrates forward or
//! backward in time (for extended reference segments).

use nalgebra::SVector;

/// A right-hand side `xdot = f(t, x)`.
pub trait Ode<const N: usize> {
    /// Evaluate `f(t, x)`.
    fn rhs(&mut self, t: f64, x: &SVector<f64, N>) -> SVector<f64, N>;
}

impl<const N: usize, F: FnMut(f64, &SVector<f64, N>) -> SVector<f64, N>> Ode<N> for F {
    fn rhs(&mut self, t: f64, x: &SVector<f64, N>) -> SVector<f64, N> {
        self(t, x)
    }
}

/// Relative and absolute error tolerances (per component, mixed test).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerances {
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute tolerance.
    pub atol: f64,
}

impl Default for Tolerances {
    /// `1e-10` for both, as the thesis's `1e-3` spoils the eps -> 0 validation (ERRATA).
    fn default() -> Self {
        Self {
            rtol: 1e-10,
            atol: 1e-10,
        }
    }
}

/// Why integration stopped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IntegrationError {
    /// The right-hand side returned a non-finite value.
    #[error("the vector field is not finite at t = {t:.9} s")]
    NotFinite {
        /// Where.
        t: f64,
    },
    /// More steps than the cap: the solution explodes or the problem is too stiff.
    #[error(
        "gave up after {steps} steps at t = {t:.9} s (the solution grows without bound or the problem is stiff)"
    )]
    TooManySteps {
        /// Where.
        t: f64,
        /// Steps taken.
        steps: u64,
    },
    /// Newton's method did not land on an event located inside a step: the
    /// event time is not known to the guard tolerance, so no time is reported.
    #[error(
        "could not locate the impact of guard {} near t = {t:.9} s (the guard is still {residual:.3e} m there after Newton's method)",
        guard + 1
    )]
    EventNotLocated {
        /// The last time tried.
        t: f64,
        /// The guard (0-based).
        guard: usize,
        /// Its value there.
        residual: f64,
    },
    /// The step size fell below its floor (the problem is stiff or singular here).
    #[error("step size underflow at t = {t:.9} s (h = {h:.3e})")]
    StepUnderflow {
        /// Where.
        t: f64,
        /// The last step size tried.
        h: f64,
    },
}

/// The dense interpolant of one accepted step (Hairer's `contd5`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DenseStep<const N: usize> {
    /// Step start.
    pub t0: f64,
    /// Signed step size.
    pub h: f64,
    r: [SVector<f64, N>; 5],
}

impl<const N: usize> DenseStep<N> {
    /// Step end.
    pub fn t1(&self) -> f64 {
        self.t0 + self.h
    }

    /// The state the step starts from, as given to it.
    pub fn x0(&self) -> &SVector<f64, N> {
        &self.r[0]
    }

    /// The interpolated state at `t` (inside the step; extrapolates outside).
    pub fn eval(&self, t: f64) -> SVector<f64, N> {
        let th = (t - self.t0) / self.h;
        let th1 = 1.0 - th;
        self.r[0] + (self.r[1] + (self.r[2] + (self.r[3] + self.r[4] * th1) * th) * th1) * th
    }

    /// The interpolated time derivative at `t`.
    pub fn eval_rate(&self, t: f64) -> SVector<f64, N> {
        // d/dth of r0 + th (r1 + th1 (r2 + th (r3 + th1 r4))).
        let th = (t - self.t0) / self.h;
        let th1 = 1.0 - th;
        let inner3 = self.r[3] + self.r[4] * th1; // r3 + th1 r4
        let inner2 = self.r[2] + inner3 * th; // r2 + th inner3
        let inner1 = self.r[1] + inner2 * th1; // r1 + th1 inner2
        let d_inner3 = -self.r[4];
        let d_inner2 = inner3 + d_inner3 * th;
        let d_inner1 = -inner2 + d_inner2 * th1;
        (inner1 + d_inner1 * th) / self.h
    }
}

/// One accepted step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Accepted<const N: usize> {
    /// State at the end of the step.
    pub x1: SVector<f64, N>,
    /// The step's interpolant (its `t0`, `h` give the interval).
    pub dense: DenseStep<N>,
}

/// Counters for benchmarks and tests.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Stats {
    /// Accepted steps.
    pub accepted: u64,
    /// Rejected steps.
    pub rejected: u64,
    /// Right-hand-side evaluations.
    pub evaluations: u64,
}

const C: [f64; 7] = [0.0, 0.2, 0.3, 0.8, 8.0 / 9.0, 1.0, 1.0];
const A21: f64 = 0.2;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const A71: f64 = 35.0 / 384.0;
const A73: f64 = 500.0 / 1113.0;
const A74: f64 = 125.0 / 192.0;
const A75: f64 = -2187.0 / 6784.0;
const A76: f64 = 11.0 / 84.0;
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;
const D1: f64 = -12715105075.0 / 11282082432.0;
const D3: f64 = 87487479700.0 / 32700410799.0;
const D4: f64 = -10690763975.0 / 1880347072.0;
const D5: f64 = 701980252875.0 / 199316789632.0;
const D6: f64 = -1453857185.0 / 822651844.0;
const D7: f64 = 69997945.0 / 29380423.0;

/// What a step depends on besides its start point, the right-hand side and
/// the end time: the proposed step size (`hnew` of dopri5.f, 0 before the
/// first step), the previous error (`facold`) and the accepted step count.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct StepControl {
    h_next: f64,
    fac_old: f64,
    accepted: u64,
}

impl StepControl {
    /// The first trial step size from `t` towards `t_end` (after the first
    /// step's size is chosen), or `None` when the step is the last one,
    /// shortened to land on `t_end`: the only way `t_end` enters a step.
    fn first_trial(&self, h_max: f64, t: f64, t_end: f64) -> Option<f64> {
        let h = self.h_next.min(h_max);
        if h >= (t_end - t).abs() * (1.0 - 1e-12) {
            None
        } else {
            Some(h)
        }
    }

    /// Whether the step from `t` with this controller state, which ended
    /// short of `t_end` before, is taken the same towards `t_end`: not the
    /// first step and not shortened to land on `t_end`.
    pub(super) fn repeats_towards(&self, h_max: f64, t: f64, t_end: f64) -> bool {
        self.h_next > 0.0 && self.first_trial(h_max, t, t_end).is_some()
    }
}

/// The integrator: tolerances, the proposed next step size and the FSAL stage.
#[derive(Debug, Clone)]
pub struct Dopri5<const N: usize> {
    /// Error tolerances.
    pub tol: Tolerances,
    /// Largest step magnitude.
    pub h_max: f64,
    h_next: f64,
    fac_old: f64,
    /// Stage 1 at the current point, valid until [`Dopri5::reset`].
    fsal: Option<(f64, SVector<f64, N>)>,
    /// Work counters.
    pub stats: Stats,
}

impl<const N: usize> Dopri5<N> {
    /// A fresh integrator.
    pub fn new(tol: Tolerances) -> Self {
        Self {
            tol,
            h_max: f64::INFINITY,
            h_next: 0.0,
            fac_old: 1e-4,
            fsal: None,
            stats: Stats::default(),
        }
    }

    /// The step-size controller's state before the next step.
    pub(super) fn control(&self) -> StepControl {
        StepControl {
            h_next: self.h_next,
            fac_old: self.fac_old,
            accepted: self.stats.accepted,
        }
    }

    /// Return to the controller state `c` taken by [`Dopri5::control`]
    /// before an earlier step, to take that step again from its start. The
    /// cached first stage is dropped: re-evaluated there, it is the same
    /// value for a right-hand side that depends on `(t, x)` only.
    pub(super) fn restore(&mut self, c: StepControl) {
        self.h_next = c.h_next;
        self.fac_old = c.fac_old;
        self.stats.accepted = c.accepted;
        self.fsal = None;
    }

    /// Forget the cached first stage: the right-hand side changed
    /// discontinuously at the current point (a jump, a new input, ...).
    pub fn reset(&mut self) {
        self.fsal = None;
    }

    fn stage1<F: Ode<N>>(&mut self, f: &mut F, t: f64, x: &SVector<f64, N>) -> SVector<f64, N> {
        if let Some((tc, k)) = self.fsal
            && tc == t
        {
            return k;
        }
        self.stats.evaluations += 1;
        f.rhs(t, x)
    }

    /// Choose the first step's size from `(t, x)` towards `t_end` as
    /// [`Dopri5::step`] would (it depends on the direction only), keeping the
    /// first stage for it: the controller's state before the first step
    /// then holds its size ([`StepControl`]).
    pub(super) fn begin<F: Ode<N>>(&mut self, f: &mut F, t: f64, x: &SVector<f64, N>, t_end: f64) {
        let k1 = self.stage1(f, t, x);
        self.fsal = Some((t, k1));
        if self.h_next <= 0.0 && k1.iter().all(|v| v.is_finite()) {
            let dir = if t_end >= t { 1.0 } else { -1.0 };
            self.h_next = self.initial_step(f, t, x, &k1, dir);
        }
    }

    /// Hairer's starting step size (`hinit` in dopri5.f).
    fn initial_step<F: Ode<N>>(
        &mut self,
        f: &mut F,
        t: f64,
        x: &SVector<f64, N>,
        k1: &SVector<f64, N>,
        dir: f64,
    ) -> f64 {
        let sk = x.map(|v| self.tol.atol + self.tol.rtol * v.abs());
        let dnf = (k1.component_div(&sk)).norm_squared() / N as f64;
        let dny = (x.component_div(&sk)).norm_squared() / N as f64;
        let mut h = if dnf <= 1e-10 || dny <= 1e-10 {
            1e-6
        } else {
            (dny / dnf).sqrt() * 0.01
        };
        h = h.min(self.h_max);
        let x1 = x + k1 * (h * dir);
        self.stats.evaluations += 1;
        let k2 = f.rhs(t + h * dir, &x1);
        let der2 = ((k2 - k1).component_div(&sk)).norm() / (N as f64).sqrt() / h;
        let der12 = der2.max(dnf.sqrt());
        let h1 = if der12 <= 1e-15 {
            (h * 1e-3).max(1e-6)
        } else {
            (0.01 / der12).powf(0.2)
        };
        (100.0 * h).min(h1).min(self.h_max)
    }

    /// The 7 stages of a step of signed size `h` from `(t, x)` with first stage `k1`.
    fn stages<F: Ode<N>>(
        &mut self,
        f: &mut F,
        t: f64,
        x: &SVector<f64, N>,
        k1: &SVector<f64, N>,
        h: f64,
    ) -> ([SVector<f64, N>; 7], SVector<f64, N>) {
        let k2 = f.rhs(t + C[1] * h, &(x + k1 * (h * A21)));
        let k3 = f.rhs(t + C[2] * h, &(x + (k1 * A31 + k2 * A32) * h));
        let k4 = f.rhs(t + C[3] * h, &(x + (k1 * A41 + k2 * A42 + k3 * A43) * h));
        let k5 = f.rhs(
            t + C[4] * h,
            &(x + (k1 * A51 + k2 * A52 + k3 * A53 + k4 * A54) * h),
        );
        let k6 = f.rhs(
            t + h,
            &(x + (k1 * A61 + k2 * A62 + k3 * A63 + k4 * A64 + k5 * A65) * h),
        );
        let x1 = x + (k1 * A71 + k3 * A73 + k4 * A74 + k5 * A75 + k6 * A76) * h;
        let k7 = f.rhs(t + h, &x1);
        self.stats.evaluations += 6;
        ([*k1, k2, k3, k4, k5, k6, k7], x1)
    }

    fn dense(
        x0: &SVector<f64, N>,
        x1: &SVector<f64, N>,
        k: &[SVector<f64, N>; 7],
        t0: f64,
        h: f64,
    ) -> DenseStep<N> {
        let ydiff = x1 - x0;
        let bspl = k[0] * h - ydiff;
        let r4 = ydiff - k[6] * h - bspl;
        let r5 = (k[0] * D1 + k[2] * D3 + k[3] * D4 + k[4] * D5 + k[5] * D6 + k[6] * D7) * h;
        DenseStep {
            t0,
            h,
            r: [*x0, ydiff, bspl, r4, r5],
        }
    }

    /// One accepted step from `(t, x)` towards `t_end` (forward or backward),
    /// never past it. Rejected trial steps are retried internally.
    pub fn step<F: Ode<N>>(
        &mut self,
        f: &mut F,
        t: f64,
        x: &SVector<f64, N>,
        t_end: f64,
    ) -> Result<Accepted<N>, IntegrationError> {
        let dir = if t_end >= t { 1.0 } else { -1.0 };
        let k1 = self.stage1(f, t, x);
        if !k1.iter().all(|v| v.is_finite()) {
            return Err(IntegrationError::NotFinite { t });
        }
        if self.h_next <= 0.0 {
            self.h_next = self.initial_step(f, t, x, &k1, dir);
        }
        let span = (t_end - t).abs();
        let h_min = 1e-14 * t.abs().max(1.0);
        let (mut h, mut last) = match self.control().first_trial(self.h_max, t, t_end) {
            Some(h) => (h, false),
            None => (span, true),
        };
        loop {
            if h < h_min && !last {
                return Err(IntegrationError::StepUnderflow { t, h });
            }
            let hs = h * dir;
            let (k, x1) = self.stages(f, t, x, &k1, hs);
            let err = self.error_norm(x, &x1, &k, hs);
            if !err.is_finite() {
                self.stats.rejected += 1;
                h *= 0.1;
                last = false;
                if h < h_min {
                    return Err(IntegrationError::NotFinite { t: t + hs });
                }
                continue;
            }
            let fac11 = err.powf(0.2 - 0.04 * 0.75);
            if err <= 1.0 {
                let fac = (fac11 / self.fac_old.powf(0.04) / 0.9).clamp(0.1, 5.0);
                self.fac_old = err.max(1e-4);
                let h_new = (h / fac).min(self.h_max);
                // Do not let the last (possibly truncated) step shrink the proposal.
                if !last || h_new > self.h_next {
                    self.h_next = h_new;
                }
                self.stats.accepted += 1;
                let t1 = if last { t_end } else { t + hs };
                self.fsal = Some((t1, k[6]));
                return Ok(Accepted {
                    x1,
                    dense: Self::dense(x, &x1, &k, t, hs),
                });
            }
            self.stats.rejected += 1;
            h /= (fac11 / 0.9).min(5.0);
            last = false;
        }
    }

    /// A single step of exactly signed size `h` from `(t, x)` without error
    /// control, for landing on an event time inside an accepted step (so `|h|`
    /// is no larger than an accepted step and the error stays within tolerance).
    pub fn step_exact<F: Ode<N>>(
        &mut self,
        f: &mut F,
        t: f64,
        x: &SVector<f64, N>,
        h: f64,
    ) -> SVector<f64, N> {
        let k1 = self.stage1(f, t, x);
        self.stages(f, t, x, &k1, h).1
    }

    fn error_norm(
        &self,
        x0: &SVector<f64, N>,
        x1: &SVector<f64, N>,
        k: &[SVector<f64, N>; 7],
        h: f64,
    ) -> f64 {
        let e = (k[0] * E1 + k[2] * E3 + k[3] * E4 + k[4] * E5 + k[5] * E6 + k[6] * E7) * h;
        let mut s = 0.0;
        for i in 0..N {
            let sc = self.tol.atol + self.tol.rtol * x0[i].abs().max(x1[i].abs());
            s += (e[i] / sc).powi(2);
        }
        (s / N as f64).sqrt()
    }
}

/// Largest number of accepted steps of one [`integrate`] or
/// [`super::DenseTrajectory::integrate`] call (a 3 s horizon at tolerance
/// 1e-13 needs a few thousand).
pub const MAX_STEPS: u64 = 200_000;

/// Integrate from `(t0, x0)` to `t1` and return the final state (convenience
/// for smooth problems without events).
pub fn integrate<const N: usize, F: Ode<N>>(
    f: &mut F,
    t0: f64,
    x0: &SVector<f64, N>,
    t1: f64,
    tol: Tolerances,
) -> Result<SVector<f64, N>, IntegrationError> {
    let mut solver = Dopri5::new(tol);
    let (mut t, mut x) = (t0, *x0);
    while t != t1 {
        if solver.stats.accepted >= MAX_STEPS {
            return Err(IntegrationError::TooManySteps {
                t,
                steps: solver.stats.accepted,
            });
        }
        let step = solver.step(f, t, &x, t1)?;
        x = step.x1;
        t = step.dense.t1();
        if (t - t1).abs() <= 1e-15 * t1.abs().max(1.0) {
            t = t1;
        }
    }
    Ok(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    fn oscillator(_t: f64, x: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new(x[1], -x[0])
    }

    #[test]
    fn reaches_the_exact_solution_at_tight_tolerance() {
        let mut f = oscillator;
        let x = integrate(
            &mut f,
            0.0,
            &Vector2::new(1.0, 0.0),
            10.0,
            Tolerances {
                rtol: 1e-12,
                atol: 1e-12,
            },
        )
        .unwrap();
        assert!((x - Vector2::new(10f64.cos(), -10f64.sin())).amax() < 1e-10);
    }

    #[test]
    fn integrates_backward() {
        let mut f = oscillator;
        let x = integrate(
            &mut f,
            3.0,
            &Vector2::new(3f64.cos(), -3f64.sin()),
            0.5,
            Tolerances {
                rtol: 1e-12,
                atol: 1e-12,
            },
        )
        .unwrap();
        assert!((x - Vector2::new(0.5f64.cos(), -0.5f64.sin())).amax() < 1e-10);
    }

    #[test]
    fn dense_output_is_accurate_inside_steps() {
        let mut f = oscillator;
        let mut s = Dopri5::new(Tolerances {
            rtol: 1e-10,
            atol: 1e-10,
        });
        let (mut t, mut x) = (0.0, Vector2::new(1.0, 0.0));
        let mut worst: f64 = 0.0;
        let mut worst_rate: f64 = 0.0;
        while t < 5.0 {
            let st = s.step(&mut f, t, &x, 5.0).unwrap();
            for j in 1..10 {
                let tm = st.dense.t0 + st.dense.h * j as f64 / 10.0;
                let exact = Vector2::new(tm.cos(), -tm.sin());
                worst = worst.max((st.dense.eval(tm) - exact).amax());
                worst_rate = worst_rate
                    .max((st.dense.eval_rate(tm) - Vector2::new(-tm.sin(), -tm.cos())).amax());
            }
            t = st.dense.t1();
            x = st.x1;
        }
        assert!(worst < 1e-9, "dense output error {worst}");
        assert!(worst_rate < 1e-7, "dense derivative error {worst_rate}");
        assert!(
            s.stats.accepted > 5 && s.stats.accepted < 400,
            "{:?}",
            s.stats
        );
    }

    #[test]
    fn tolerance_controls_the_global_error() {
        // Error should shrink roughly like tol when tightening tolerances.
        let exact = Vector2::new(10f64.cos(), -10f64.sin());
        let errs: Vec<f64> = [1e-6, 1e-8, 1e-10]
            .iter()
            .map(|&tol| {
                let mut f = oscillator;
                (integrate(
                    &mut f,
                    0.0,
                    &Vector2::new(1.0, 0.0),
                    10.0,
                    Tolerances {
                        rtol: tol,
                        atol: tol,
                    },
                )
                .unwrap()
                    - exact)
                    .amax()
            })
            .collect();
        assert!(
            errs[1] < errs[0] / 20.0 && errs[2] < errs[1] / 20.0,
            "{errs:?}"
        );
    }

    #[test]
    fn reports_a_non_finite_field() {
        let mut f = |_t: f64, _x: &Vector2<f64>| Vector2::new(f64::NAN, 0.0);
        assert!(matches!(
            integrate(
                &mut f,
                0.0,
                &Vector2::new(1.0, 0.0),
                1.0,
                Tolerances::default()
            ),
            Err(IntegrationError::NotFinite { .. })
        ));
    }
}
