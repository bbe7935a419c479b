//! A trajectory stored as the dense interpolants of its accepted steps, so it
//! can be evaluated anywhere on its interval (used for the free plank motion
//! and for extended reference segments obtained by integration).

use super::dopri::{DenseStep, Dopri5, IntegrationError, MAX_STEPS, Ode, Tolerances};
use nalgebra::SVector;

/// A smooth solution on `[t_lo, t_hi]`, forward or backward integrated.
#[derive(Debug, Clone, PartialEq)]
pub struct DenseTrajectory<const N: usize> {
    /// Steps sorted by increasing time.
    steps: Vec<DenseStep<N>>,
}

impl<const N: usize> DenseTrajectory<N> {
    /// Integrate `f` from `(t_from, x_from)` to `t_to` (either direction).
    pub fn integrate<F: Ode<N>>(
        f: &mut F,
        t_from: f64,
        x_from: &SVector<f64, N>,
        t_to: f64,
        tol: Tolerances,
        h_max: f64,
    ) -> Result<Self, IntegrationError> {
        Self::integrate_capped(f, t_from, x_from, t_to, tol, h_max, MAX_STEPS)
    }

    /// [`DenseTrajectory::integrate`] giving up after `max_steps` accepted
    /// steps ([`IntegrationError::TooManySteps`]): for continuations that
    /// may run into a singularity, where the full cap would be spent
    /// creeping towards it.
    pub fn integrate_capped<F: Ode<N>>(
        f: &mut F,
        t_from: f64,
        x_from: &SVector<f64, N>,
        t_to: f64,
        tol: Tolerances,
        h_max: f64,
        max_steps: u64,
    ) -> Result<Self, IntegrationError> {
        Self::integrate_or_shorten(f, (t_from, x_from), t_to, (tol, h_max, max_steps), |_| None)
    }

    /// [`DenseTrajectory::integrate_capped`] of a flow that may fail before
    /// `t_to`: when the integration towards its end fails with error `e`,
    /// `shorten(e)` gives a nearer end to integrate to instead (`None`: give
    /// up with `e`). The steps already taken that an integration from
    /// `t_from` to the nearer end would take as well (every step up to the
    /// first one that is shortened to land on it: the end enters a step only
    /// there) are kept, with the step-size controller's state before each,
    /// and the integration goes on from the first one that differs. So the
    /// result is that of a fresh integration to the end finally reached, bit
    /// for bit, at the cost of the steps after that point only. `f` must
    /// depend on `(t, x)` only (the first stage the integrator caches is
    /// evaluated again where it goes on).
    pub fn integrate_or_shorten<F: Ode<N>>(
        f: &mut F,
        (t_from, x_from): (f64, &SVector<f64, N>),
        t_to: f64,
        (tol, h_max, max_steps): (Tolerances, f64, u64),
        mut shorten: impl FnMut(&IntegrationError) -> Option<f64>,
    ) -> Result<Self, IntegrationError> {
        let mut solver = Dopri5::new(tol);
        solver.h_max = h_max;
        let (mut t, mut x) = (t_from, *x_from);
        let mut end = t_to;
        if t != end {
            solver.begin(f, t, &x, end);
        }
        let mut steps = Vec::new();
        // `controls[k]`: the controller's state before `steps[k]`.
        let mut controls = Vec::new();
        while t != end {
            let control = solver.control();
            let failure = if solver.stats.accepted >= max_steps {
                IntegrationError::TooManySteps {
                    t,
                    steps: solver.stats.accepted,
                }
            } else {
                match solver.step(f, t, &x, end) {
                    Ok(st) => {
                        t = landed(st.dense.t1(), end);
                        x = st.x1;
                        steps.push(st.dense);
                        controls.push(control);
                        continue;
                    }
                    Err(e) => e,
                }
            };
            end = shorten(&failure).ok_or(failure)?;
            let kept = steps
                .iter()
                .zip(&controls)
                .take_while(|(s, c)| c.repeats_towards(h_max, s.t0, end))
                .count();
            if kept < steps.len() {
                t = steps[kept].t0;
                x = *steps[kept].x0();
                solver.restore(controls[kept]);
                steps.truncate(kept);
                controls.truncate(kept);
            }
            if !steps.is_empty() {
                t = landed(t, end);
            }
        }
        if t_to < t_from {
            steps.reverse();
        }
        Ok(Self { steps })
    }

    /// Join a backward and a forward trajectory that meet at the same point.
    pub fn join(backward: Self, forward: Self) -> Self {
        let mut steps = backward.steps;
        steps.extend(forward.steps);
        Self { steps }
    }

    /// The number of accepted steps it is made of.
    pub fn step_count(&self) -> usize {
        self.steps.len()
    }

    /// The covered interval.
    pub fn interval(&self) -> (f64, f64) {
        match (self.steps.first(), self.steps.last()) {
            (Some(a), Some(b)) => (a.t0.min(a.t1()), b.t0.max(b.t1())),
            _ => (f64::NAN, f64::NAN),
        }
    }

    fn locate(&self, t: f64) -> &DenseStep<N> {
        let i = self.steps.partition_point(|s| s.t0.max(s.t1()) < t);
        &self.steps[i.min(self.steps.len() - 1)]
    }

    /// The state at `t` (clamped to the nearest step outside the interval).
    pub fn eval(&self, t: f64) -> SVector<f64, N> {
        self.locate(t).eval(t)
    }

    /// The time derivative at `t`.
    pub fn eval_rate(&self, t: f64) -> SVector<f64, N> {
        self.locate(t).eval_rate(t)
    }
}

/// `t`, or `end` when the step that reached `t` was meant to land there and
/// missed it by rounding.
fn landed(t: f64, end: f64) -> f64 {
    if (t - end).abs() <= 1e-15 * end.abs().max(1.0) {
        end
    } else {
        t
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    #[test]
    fn forward_and_backward_pieces_join() {
        let mut f = |_t: f64, x: &Vector2<f64>| Vector2::new(x[1], -x[0]);
        let tol = Tolerances {
            rtol: 1e-12,
            atol: 1e-12,
        };
        let x1 = Vector2::new(1f64.cos(), -1f64.sin());
        let back = DenseTrajectory::integrate(&mut f, 1.0, &x1, -2.0, tol, 0.1).unwrap();
        let fwd = DenseTrajectory::integrate(&mut f, 1.0, &x1, 4.0, tol, 0.1).unwrap();
        let traj = DenseTrajectory::join(back, fwd);
        assert_eq!(traj.interval(), (-2.0, 4.0));
        for k in 0..=60 {
            let t = -2.0 + 0.1 * k as f64;
            assert!(
                (traj.eval(t) - Vector2::new(t.cos(), -t.sin())).amax() < 1e-10,
                "t = {t}"
            );
        }
    }
}

#[cfg(test)]
mod explosion {
    use super::*;
    use nalgebra::Vector1;

    #[test]
    fn an_exploding_solution_is_an_error_not_a_hang() {
        // xdot = 1e4 x grows by e^30000 over 3 s: finite for a while, then not.
        let mut f = |_t: f64, x: &Vector1<f64>| x * 1e4;
        let r = DenseTrajectory::integrate(
            &mut f,
            0.0,
            &Vector1::new(1.0),
            3.0,
            Tolerances::default(),
            0.01,
        );
        assert!(r.is_err(), "must stop");
    }
}

#[cfg(test)]
mod shortening {
    use super::*;
    use nalgebra::Vector1;
    use std::cell::Cell;

    #[test]
    fn a_shortened_integration_is_the_fresh_one_to_its_end_and_keeps_the_steps_taken() {
        // x' = x^2 from x(0) = s: x = s / (1 - s t), which does not exist at
        // t = 1/s; its field is NaN beyond |x| = 50 (a validity domain), so
        // the integration towards t = 2 s fails near t = 0.98 s, and is
        // shortened to 0.9 of the way there, forward (s = 1) and backward (s = -1).
        for s in [1.0, -1.0] {
            let evaluations = Cell::new(0u32);
            let mut f = |_t: f64, x: &Vector1<f64>| {
                evaluations.set(evaluations.get() + 1);
                if x[0].abs() > 50.0 {
                    Vector1::new(f64::NAN)
                } else {
                    Vector1::new(x[0] * x[0])
                }
            };
            let (x0, tol) = (Vector1::new(s), Tolerances::default());
            let cost = |f: &mut dyn FnMut() -> Option<DenseTrajectory<1>>| {
                let before = evaluations.get();
                (f(), evaluations.get() - before)
            };
            let (failed, failing) =
                cost(&mut || DenseTrajectory::integrate(&mut f, 0.0, &x0, 2.0 * s, tol, 0.01).ok());
            assert!(failed.is_none());
            let mut end = None;
            let (shortened, shortening) = cost(&mut || {
                DenseTrajectory::integrate_or_shorten(
                    &mut f,
                    (0.0, &x0),
                    2.0 * s,
                    (tol, 0.01, MAX_STEPS),
                    |e| match (e, end) {
                        (&IntegrationError::NotFinite { t }, None) => {
                            end = Some(0.9 * t);
                            end
                        }
                        _ => None,
                    },
                )
                .ok()
            });
            let end = end.expect("the flow failed");
            assert!((0.85..0.9).contains(&(end * s)), "end {end}");
            let (fresh, from_scratch) =
                cost(&mut || DenseTrajectory::integrate(&mut f, 0.0, &x0, end, tol, 0.01).ok());
            let shortened = shortened.expect("the shortened integration succeeds");
            assert_eq!(shortened.interval(), (end.min(0.0), end.max(0.0)));
            assert_eq!(Some(shortened), fresh, "s = {s}");
            // The shortened integration re-took one step (with its retries),
            // not the `from_scratch` evaluations of the fresh one.
            assert!(
                shortening - failing < 30 && from_scratch > 300,
                "s = {s}: {shortening} evaluations against {failing} + {from_scratch}"
            );
        }
    }
}
