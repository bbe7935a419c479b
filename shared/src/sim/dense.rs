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
        let mut solver = Dopri5::new(tol);
        solver.h_max = h_max;
        let (mut t, mut x) = (t_from, *x_from);
        let mut steps = Vec::new();
        while t != t_to {
            if solver.stats.accepted >= max_steps {
                return Err(IntegrationError::TooManySteps {
                    t,
                    steps: solver.stats.accepted,
                });
            }
            let st = solver.step(f, t, &x, t_to)?;
            t = st.dense.t1();
            if (t - t_to).abs() <= 1e-15 * t_to.abs().max(1.0) {
                t = t_to;
            }
            x = st.x1;
            steps.push(st.dense);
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
