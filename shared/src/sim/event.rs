//! The event-based simulator of the hybrid system (Section 5.2): integrate the
//! current mode's vector field with [`Dopri5`], locate every guard crossing on
//! the step's dense output, refine the event time by re-stepping from the start
//! of the step with Newton's method on the guard, apply the jump map, switch
//! mode and restart. Guards that cross within `simultaneity` seconds of each
//! other are closed together (one simultaneous jump, which equals the
//! sequential ones by associativity, Definition 4.1); others are applied in
//! time order. Closed contacts stay closed (Assumptions 3.2 and 4.1).

use super::complementarity::impact_lcp;
use super::dopri::{DenseStep, Dopri5, IntegrationError, Tolerances};
use super::locate;
use crate::hybrid::{HybridModel, Mode};
use crate::model::{DomainViolation, MechanicalSystem};
use nalgebra::SVector;

/// How close to zero [m] a guard must be at a located impact (a picometre:
/// far below the integrator's tolerance, far above rounding in `h_s(q)`).
pub const GUARD_TOL: f64 = 1e-12;

/// Where the hybrid system is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HybridState<const NX: usize> {
    /// Time [s].
    pub t: f64,
    /// State `x = (q, v)`.
    pub x: SVector<f64, NX>,
    /// Current mode.
    pub mode: Mode,
}

/// The hybrid system at a time the integration passed without stopping
/// there ([`EventSimulator::advance_through`]), with the contact-force window
/// ([`ContactForceLog::clear_recent`]) that closed there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Passed<const NX: usize> {
    /// The state at the passed time, from the dense output of the step that
    /// contains it (or the state itself where a step or an event ends there).
    pub state: HybridState<NX>,
    /// [`ContactForceLog::recent_min`] up to the passed time.
    pub recent_min: f64,
    /// [`ContactForceLog::pulled`] up to the passed time.
    pub pulled: bool,
}

/// A located event: one or more guards became active at `t` (an impact),
/// or, with complementary contacts, one became inactive (a release: `after`
/// lacks it, `pre == post`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Event<const NX: usize> {
    /// Event time [s].
    pub t: f64,
    /// The guards that became active (several when simultaneous).
    pub guards: Mode,
    /// Mode before the event.
    pub before: Mode,
    /// Mode entered.
    pub after: Mode,
    /// State just before the jump.
    pub pre: SVector<f64, NX>,
    /// State just after the jump.
    pub post: SVector<f64, NX>,
}

impl<const NX: usize> Event<NX> {
    /// True when the event opens its guards (a release with complementary
    /// contacts, [`Contacts::Complementary`]); false for an impact.
    pub fn is_release(&self) -> bool {
        !self.before.is_subset_of(self.after)
    }

    /// `"impact"` or `"release"`.
    pub fn kind(&self) -> &'static str {
        if self.is_release() {
            "release"
        } else {
            "impact"
        }
    }
}

/// The input applied to the plant: a function of `(t, x, mode)` for
/// continuous control, or a constant (zero-order hold between ticks).
pub trait InputLaw<const NX: usize, const NU: usize> {
    /// The input at `(t, x, mode)`.
    fn input(&self, t: f64, x: &SVector<f64, NX>, mode: Mode) -> SVector<f64, NU>;
    /// Told about every event, in time order (for event-dependent laws such as (3.19)).
    fn on_event(&mut self, _event: &Event<NX>) {}
    /// Whether `mode` completes the current nominal event (Section 3.2.2), for
    /// a law that tracks the nominal events; `None` (the default) lets the
    /// simulator take "every guard closed" as completion.
    fn event_completed(&self, _mode: Mode) -> Option<bool> {
        None
    }
    /// The integration passed `t` without stopping there
    /// ([`EventSimulator::advance_through`]): a law that keeps per-sample
    /// bookkeeping closes it at `t`.
    fn on_pass(&mut self, _t: f64) {}
}

/// A zero-order hold: the same input whatever the state.
impl<const NX: usize, const NU: usize> InputLaw<NX, NU> for SVector<f64, NU> {
    fn input(&self, _t: f64, _x: &SVector<f64, NX>, _mode: Mode) -> SVector<f64, NU> {
        *self
    }
}

/// Receives the accepted steps and events (traces, plots, tests).
pub trait Observer<const NX: usize> {
    /// An accepted step whose interpolant is valid on `[dense.t0, t_stop]`, in `mode`.
    fn on_step(&mut self, _dense: &DenseStep<NX>, _t_stop: f64, _mode: Mode) {}
    /// An event.
    fn on_event(&mut self, _event: &Event<NX>) {}
}

impl<const NX: usize> Observer<NX> for () {}

/// Simulator settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimOptions {
    /// Integration tolerances (default `1e-10`).
    pub tol: Tolerances,
    /// Guards crossing within this many seconds of the first are closed together.
    pub simultaneity: f64,
    /// Refuse states outside the model's validity domain.
    pub check_domain: bool,
    /// Track contact forces of closed contacts (minimum per mode).
    pub track_contact_forces: bool,
    /// Largest step size [s].
    pub h_max: f64,
    /// Whether closed contacts are held (Assumption 3.2) or released when
    /// their force would pull.
    pub contacts: Contacts,
}

/// The contact law of closed contacts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Contacts {
    /// Closed contacts stay closed (Assumptions 3.2 and 4.1), also where
    /// their force is negative (a held contact pulls; reported in
    /// [`ContactForceLog`]). The thesis's model, and the default.
    #[default]
    Held,
    /// Signorini's complementarity `0 <= h_s ⟂ lambda_s >= 0`: a closed
    /// contact opens when its force crosses zero (located like an impact,
    /// reported as a release event), and an impact is the LCP of
    /// [`impact_lcp`], so a closed contact whose impulse would pull opens
    /// too. A released contact may close again by a new impact.
    Complementary,
}

impl Default for SimOptions {
    fn default() -> Self {
        Self {
            tol: Tolerances::default(),
            simultaneity: 1e-9,
            check_domain: true,
            track_contact_forces: true,
            h_max: 0.05,
            contacts: Contacts::Held,
        }
    }
}

/// Why a simulation stopped early.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// The integrator failed.
    #[error(transparent)]
    Integration(#[from] IntegrationError),
    /// The state left the model's validity domain.
    #[error("at t = {t:.6} s: {violation}")]
    Domain {
        /// When.
        t: f64,
        /// What.
        violation: DomainViolation,
    },
}

/// Contact forces seen by the simulator.
#[derive(Debug, Clone, PartialEq)]
pub struct ContactForceLog {
    /// Minimum contact force over the closed contacts, per mode (indexed by
    /// the mode's bitmask); `+inf` where the mode was never visited.
    pub min_by_mode: Vec<f64>,
    /// True when a closed contact pulled (negative force) since [`ContactForceLog::clear_recent`].
    pub pulled: bool,
    /// Minimum contact force of a closed contact since [`ContactForceLog::clear_recent`].
    pub recent_min: f64,
}

impl ContactForceLog {
    /// Nothing seen yet, for a system with `guards` contacts.
    pub fn new(guards: usize) -> Self {
        Self {
            min_by_mode: vec![f64::INFINITY; 1 << guards],
            pulled: false,
            recent_min: f64::INFINITY,
        }
    }

    /// The minimum contact force of every visited mode, in bitmask order.
    pub fn visited_minima(&self) -> Vec<(Mode, f64)> {
        self.min_by_mode
            .iter()
            .enumerate()
            .filter(|(_, v)| v.is_finite())
            .map(|(m, &v)| (Mode(m as u32), v))
            .collect()
    }

    /// Start a new observation window (e.g. a control tick).
    pub fn clear_recent(&mut self) {
        self.pulled = false;
        self.recent_min = f64::INFINITY;
    }
}

/// Guard values `h_s(q)` and rates `W^T v` at one state.
#[derive(Debug, Clone, Copy)]
struct GuardsAt<const NX: usize, const NC: usize> {
    x: SVector<f64, NX>,
    g: SVector<f64, NC>,
    r: SVector<f64, NC>,
}

impl<const NX: usize, const NC: usize> GuardsAt<NX, NC> {
    fn of<S, const NQ: usize, const NU: usize>(
        model: &HybridModel<S, NQ, NX, NC, NU>,
        x: &SVector<f64, NX>,
    ) -> Self
    where
        S: MechanicalSystem<NQ, NC, NU>,
    {
        Self {
            x: *x,
            g: model.guard_values(x),
            r: model.guard_rates(x),
        }
    }
}

/// The event-based hybrid simulator. Owns only its integrator workspace.
#[derive(Debug, Clone)]
pub struct EventSimulator<S, const NQ: usize, const NX: usize, const NC: usize, const NU: usize> {
    /// The hybrid system.
    pub model: HybridModel<S, NQ, NX, NC, NU>,
    /// Settings.
    pub options: SimOptions,
    solver: Dopri5<NX>,
    /// The guards' values and rates at the end of the last step, reused at
    /// the start of the next (the same state, also across calls, e.g. ticks).
    guards_at_end: Option<GuardsAt<NX, NC>>,
    /// Contact force bookkeeping.
    pub forces: ContactForceLog,
}

impl<S, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>
    EventSimulator<S, NQ, NX, NC, NU>
where
    S: MechanicalSystem<NQ, NC, NU>,
{
    /// A simulator for `model`.
    pub fn new(model: HybridModel<S, NQ, NX, NC, NU>, options: SimOptions) -> Self {
        let mut solver = Dopri5::new(options.tol);
        solver.h_max = options.h_max;
        Self {
            model,
            options,
            solver,
            guards_at_end: None,
            forces: ContactForceLog::new(NC),
        }
    }

    /// Integrator work counters.
    pub fn stats(&self) -> super::dopri::Stats {
        self.solver.stats
    }

    /// Advance `state` to `t_end` under `input`, handling every event on the way.
    pub fn advance<I, O>(
        &mut self,
        state: &mut HybridState<NX>,
        t_end: f64,
        input: &mut I,
        observer: &mut O,
    ) -> Result<(), SimError>
    where
        I: InputLaw<NX, NU>,
        O: Observer<NX>,
    {
        self.advance_through(state, None, t_end, input, observer)
            .map(|_| ())
    }

    /// [`EventSimulator::advance`], passing `t_pass` (in `(state.t, t_end)`)
    /// without stopping the integrator there: a step that contains it gives
    /// the state at `t_pass` by its dense output, so an input that does not
    /// switch at `t_pass` costs no extra step. At `t_pass`, before anything
    /// later in that step (an event, the step's end), the contact-force
    /// window closes (returned in [`Passed`], and a new one starts) and
    /// `input` is told ([`InputLaw::on_pass`]). An event exactly at `t_pass`
    /// happens before it. `None` when the integration stopped short of
    /// `t_pass` (never on success) or no `t_pass` was given.
    pub fn advance_through<I, O>(
        &mut self,
        state: &mut HybridState<NX>,
        t_pass: Option<f64>,
        t_end: f64,
        input: &mut I,
        observer: &mut O,
    ) -> Result<Option<Passed<NX>>, SimError>
    where
        I: InputLaw<NX, NU>,
        O: Observer<NX>,
    {
        self.solver.reset();
        let mut pending = t_pass;
        let mut passed = None;
        loop {
            if let Some(tp) = pending
                && state.t >= tp
            {
                passed = Some(self.pass(*state, input));
                pending = None;
            }
            let before_end = state.t < t_end;
            if !before_end {
                break;
            }
            let mode = state.mode;
            let (t0, x0) = (state.t, state.x);
            let step = {
                let model = &self.model;
                let law = &*input;
                let mut rhs = |t: f64, x: &SVector<f64, NX>| {
                    model.vector_field(mode, x, &law.input(t, x, mode))
                };
                self.solver.step(&mut rhs, t0, &x0, t_end)?
            };
            let t1 = step.dense.t1();
            let crossing = self.first_crossing(&step.dense, &x0, &step.x1, mode);
            let release = match self.options.contacts {
                Contacts::Held => None,
                Contacts::Complementary => {
                    self.first_release(&step.dense, &x0, &step.x1, mode, &*input)
                }
            };
            if let Some((t_r, guard, at_start)) = release
                && crossing.is_none_or(|c| t_r < c.0)
            {
                let (t_r, x_r) = if at_start {
                    (t0, x0)
                } else {
                    self.land_on_release(&step.dense, &x0, guard, mode, &*input)
                };
                self.pass_inside(&step.dense, t_r, mode, &mut pending, &mut passed, input)?;
                self.after_step(t_r, &x_r, mode, &*input)?;
                observer.on_step(&step.dense, t_r, mode);
                let after = without(mode, guard);
                let event = Event {
                    t: t_r,
                    guards: Mode::guard(guard),
                    before: mode,
                    after,
                    pre: x_r,
                    post: x_r,
                };
                input.on_event(&event);
                observer.on_event(&event);
                *state = HybridState {
                    t: t_r,
                    x: x_r,
                    mode: after,
                };
                self.solver.reset();
                continue;
            }
            match crossing {
                None => {
                    self.pass_inside(&step.dense, t1, mode, &mut pending, &mut passed, input)?;
                    self.after_step(t1, &step.x1, mode, &*input)?;
                    observer.on_step(&step.dense, t1, mode);
                    state.t = if (t1 - t_end).abs() <= 1e-15 * t_end.abs().max(1.0) {
                        t_end
                    } else {
                        t1
                    };
                    state.x = step.x1;
                }
                Some((t_guess, guards, lead, at_start)) => {
                    let (t_e, x_e) = if at_start {
                        (t0, x0)
                    } else {
                        self.refine(&step.dense, &x0, t_guess, lead, mode, &*input)?
                    };
                    self.pass_inside(&step.dense, t_e, mode, &mut pending, &mut passed, input)?;
                    self.after_step(t_e, &x_e, mode, &*input)?;
                    observer.on_step(&step.dense, t_e, mode);
                    let (after, post) = self.jump(mode.union(guards), &x_e);
                    self.check_domain(t_e, &post, after)?;
                    // The contacts that took an impulse close (an impact);
                    // with complementary contacts, closed ones whose impulse
                    // would pull open at the same instant (releases).
                    let closed = Mode(after.0 & !mode.0);
                    let mut current = mode;
                    if closed != Mode::FREE {
                        current = mode.union(closed);
                        let e = Event {
                            t: t_e,
                            guards: closed,
                            before: mode,
                            after: current,
                            pre: x_e,
                            post,
                        };
                        input.on_event(&e);
                        observer.on_event(&e);
                    }
                    let opened = Mode(current.0 & !after.0);
                    for i in (0..NC).filter(|&i| opened.is_closed(i)) {
                        let e = Event {
                            t: t_e,
                            guards: Mode::guard(i),
                            before: current,
                            after: without(current, i),
                            pre: post,
                            post,
                        };
                        current = e.after;
                        input.on_event(&e);
                        observer.on_event(&e);
                    }
                    *state = HybridState {
                        t: t_e,
                        x: post,
                        mode: after,
                    };
                    self.solver.reset();
                }
            }
        }
        Ok(passed)
    }

    /// Close the contact-force window and tell `input`: the integration is at
    /// [`Passed::state`].
    fn pass<I: InputLaw<NX, NU>>(&mut self, state: HybridState<NX>, input: &mut I) -> Passed<NX> {
        let p = Passed {
            state,
            recent_min: self.forces.recent_min,
            pulled: self.forces.pulled,
        };
        self.forces.clear_recent();
        input.on_pass(state.t);
        p
    }

    /// Pass the pending time if it lies strictly inside the step's processed
    /// part `(dense.t0, t_stop)`, at its dense output, checked there as a
    /// step's end is (domain, contact forces): the window closes with the
    /// same checks as when the integrator stops at the passed time.
    fn pass_inside<I: InputLaw<NX, NU>>(
        &mut self,
        dense: &DenseStep<NX>,
        t_stop: f64,
        mode: Mode,
        pending: &mut Option<f64>,
        passed: &mut Option<Passed<NX>>,
        input: &mut I,
    ) -> Result<(), SimError> {
        if let Some(tp) = *pending
            && dense.t0 < tp
            && tp < t_stop
        {
            let state = HybridState {
                t: tp,
                x: dense.eval(tp),
                mode,
            };
            self.after_step(tp, &state.x, mode, &*input)?;
            *passed = Some(self.pass(state, input));
            *pending = None;
        }
        Ok(())
    }

    /// The jump at an impact that closes `closing` (the mode's closed
    /// contacts and the crossing guards): with held contacts the jump map
    /// (5.17) into `closing`; with complementary contacts the impact LCP
    /// over them ([`impact_lcp`]), which keeps only the contacts that push.
    fn jump(&self, closing: Mode, x: &SVector<f64, NX>) -> (Mode, SVector<f64, NX>) {
        match self.options.contacts {
            Contacts::Held => (closing, self.model.jump_map(closing, x)),
            Contacts::Complementary => {
                let (q, v) = HybridModel::<S, NQ, NX, NC, NU>::split(x);
                let (pushing, dv, _) = impact_lcp(&self.model, closing, &q, &v);
                (
                    pushing,
                    HybridModel::<S, NQ, NX, NC, NU>::join(&q, &(v + dv)),
                )
            }
        }
    }

    /// The contact forces `lambda` of the closed contacts at `(t, x)`.
    fn contact_forces<I: InputLaw<NX, NU>>(
        &self,
        t: f64,
        x: &SVector<f64, NX>,
        mode: Mode,
        input: &I,
    ) -> Option<SVector<f64, NC>> {
        self.model
            .dynamics(mode, x, &input.input(t, x, mode))
            .map(|d| d.contact_forces)
    }

    /// With complementary contacts: the earliest closed contact whose force
    /// falls below zero inside the step, its time on the dense output, and
    /// whether it pulled already at the start of the step (then it opens
    /// there). A force that dips below zero and recovers inside one step is
    /// not seen (only the step's ends are compared).
    fn first_release<I: InputLaw<NX, NU>>(
        &self,
        dense: &DenseStep<NX>,
        x0: &SVector<f64, NX>,
        x1: &SVector<f64, NX>,
        mode: Mode,
        input: &I,
    ) -> Option<(f64, usize, bool)> {
        if mode == Mode::FREE {
            return None;
        }
        let (t0, t1) = (dense.t0, dense.t1());
        let f0 = self.contact_forces(t0, x0, mode, input)?;
        let f1 = self.contact_forces(t1, x1, mode, input)?;
        let mut first: Option<(f64, usize, bool)> = None;
        for i in (0..NC).filter(|&i| mode.is_closed(i)) {
            let found = if f0[i] <= 0.0 && f1[i] < 0.0 {
                Some((t0, true))
            } else if f1[i] < 0.0 {
                let along = |t: f64| {
                    self.contact_forces(t, &dense.eval(t), mode, input)
                        .map_or(f64::NAN, |f| f[i])
                };
                Some((locate::bracketed_root(along, t0, t1, f0[i], f1[i]), false))
            } else {
                None
            };
            if let Some((t, at_start)) = found
                && first.is_none_or(|b| t < b.0)
            {
                first = Some((t, i, at_start));
            }
        }
        first
    }

    /// Land exactly on a release: the time at which the force of contact
    /// `guard`, evaluated on the integrator's own solution re-stepped from
    /// the start of the step, crosses zero (regula falsi over the step, to
    /// the time accuracy of an impact), and the state there.
    fn land_on_release<I: InputLaw<NX, NU>>(
        &mut self,
        dense: &DenseStep<NX>,
        x0: &SVector<f64, NX>,
        guard: usize,
        mode: Mode,
        input: &I,
    ) -> (f64, SVector<f64, NX>) {
        let ta = dense.t0;
        let at = |sim: &mut Self, t: f64| {
            let model = &sim.model;
            let mut rhs = |t: f64, x: &SVector<f64, NX>| {
                model.vector_field(mode, x, &input.input(t, x, mode))
            };
            let x = sim.solver.step_exact(&mut rhs, ta, x0, t - ta);
            let f = sim
                .contact_forces(t, &x, mode, input)
                .map_or(f64::NAN, |f| f[guard]);
            (x, f)
        };
        let f_start = self
            .contact_forces(ta, x0, mode, input)
            .map_or(f64::NAN, |f| f[guard]);
        let (_, f_end) = at(self, dense.t1());
        let t_r = locate::bracketed_root(|t| at(self, t).1, ta, dense.t1(), f_start, f_end);
        let (x_r, _) = at(self, t_r);
        (t_r, x_r)
    }

    /// The earliest guard crossing inside the step, the set of guards crossing
    /// within `simultaneity` of it, the guard that leads, and whether it
    /// crossed already at the start of the step (an open guard at or below
    /// zero and approaching: closed at once, nothing to refine).
    ///
    /// Each open guard is screened from its values and rates `W^T v` at the
    /// two ends of the step ([`locate::may_cross`]); a guard that passes is
    /// scanned on the dense output for its first crossing from above
    /// ([`locate::first_root`]), so a corner that dips below the surface and
    /// comes back inside one step (grazing) is an impact, the first of
    /// several roots is the one taken, and a guard that starts at or below
    /// zero but separates is left open.
    fn first_crossing(
        &mut self,
        dense: &DenseStep<NX>,
        x0: &SVector<f64, NX>,
        x1: &SVector<f64, NX>,
        mode: Mode,
    ) -> Option<(f64, Mode, usize, bool)> {
        let model = &self.model;
        let start = match self.guards_at_end {
            Some(at) if at.x == *x0 => at,
            _ => GuardsAt::of(model, x0),
        };
        let end = GuardsAt::of(model, x1);
        self.guards_at_end = Some(end);
        let (g0, r0, g1, r1) = (start.g, start.r, end.g, end.r);
        let (t0, t1) = (dense.t0, dense.t1());
        let mut roots = [f64::INFINITY; NC];
        let mut at_start = false;
        for i in mode.open_guards(NC) {
            if g0[i] <= 0.0 && r0[i] < -self.options.tol.atol {
                roots[i] = t0;
                at_start = true;
            } else if locate::may_cross(g0[i], r0[i], g1[i], r1[i], dense.h) {
                let along = |t: f64| {
                    let x = dense.eval(t);
                    (model.guard_values(&x)[i], model.guard_rates(&x)[i])
                };
                if let Some(t) = locate::first_root(along, t0, t1, (g0[i], r0[i]), (g1[i], r1[i])) {
                    roots[i] = t;
                }
            }
        }
        let (lead, t_first) =
            roots.iter().enumerate().fold(
                (0, f64::INFINITY),
                |acc, (i, &t)| if t < acc.1 { (i, t) } else { acc },
            );
        if !t_first.is_finite() {
            return None;
        }
        let mut guards = Mode::FREE;
        let horizon = t_first + self.options.simultaneity;
        for i in mode.open_guards(NC) {
            let t = roots[i];
            // A guard whose root falls just past the end of the step, within
            // the simultaneity window, closes with the others: judged on the
            // step's interpolant extended to the end of the window.
            let late = !t.is_finite()
                && horizon > t1
                && model.guard_values(&dense.eval(horizon))[i] <= 0.0;
            if (t.is_finite() && t <= horizon) || late {
                guards = guards.union(Mode::guard(i));
            }
        }
        Some((t_first, guards, lead, at_start && t_first == t0))
    }

    /// Land exactly on the event: re-step from the start of the step with the
    /// integrator's own formula and correct the time by Newton's method on the
    /// leading guard, so the event state is the integrator's, not the
    /// interpolant's. The guard must reach [`GUARD_TOL`] or the event is an
    /// error: a time at which the guard is not zero would be a wrong answer.
    fn refine<I: InputLaw<NX, NU>>(
        &mut self,
        dense: &DenseStep<NX>,
        x0: &SVector<f64, NX>,
        t_guess: f64,
        lead: usize,
        mode: Mode,
        input: &I,
    ) -> Result<(f64, SVector<f64, NX>), IntegrationError> {
        let model = &self.model;
        let solver = &mut self.solver;
        let mut rhs =
            |t: f64, x: &SVector<f64, NX>| model.vector_field(mode, x, &input.input(t, x, mode));
        let ta = dense.t0;
        let mut x_e = *x0;
        let guard_at = |t: f64| {
            x_e = if t > ta {
                solver.step_exact(&mut rhs, ta, x0, t - ta)
            } else {
                *x0
            };
            (
                model.guard_values(&x_e)[lead],
                model.guard_rates(&x_e)[lead],
            )
        };
        match locate::newton(guard_at, t_guess, ta, dense.t1(), GUARD_TOL) {
            Ok(t_e) => Ok((t_e, x_e)),
            Err((t, residual)) => Err(IntegrationError::EventNotLocated {
                t,
                guard: lead,
                residual,
            }),
        }
    }

    fn check_domain(&self, t: f64, x: &SVector<f64, NX>, mode: Mode) -> Result<(), SimError> {
        if self.options.check_domain {
            let (q, v) = HybridModel::<S, NQ, NX, NC, NU>::split(x);
            self.model
                .system
                .validity(&q, &v, mode)
                .map_err(|violation| SimError::Domain { t, violation })?;
        }
        Ok(())
    }

    fn after_step<I: InputLaw<NX, NU>>(
        &mut self,
        t: f64,
        x: &SVector<f64, NX>,
        mode: Mode,
        input: &I,
    ) -> Result<(), SimError> {
        self.check_domain(t, x, mode)?;
        if self.options.track_contact_forces
            && mode != Mode::FREE
            && let Some(d) = self.model.dynamics(mode, x, &input.input(t, x, mode))
        {
            let lo = (0..NC)
                .filter(|&i| mode.is_closed(i))
                .fold(f64::INFINITY, |lo, i| lo.min(d.contact_forces[i]));
            let slot = &mut self.forces.min_by_mode[mode.0 as usize];
            *slot = slot.min(lo);
            self.forces.recent_min = self.forces.recent_min.min(lo);
            if lo < 0.0 && self.options.contacts == Contacts::Held {
                self.forces.pulled = true;
                // A held contact may pull during the short single-contact
                // phase (ERRATA: the thesis's model holds it, Assumption 3.2);
                // once the current nominal event is completed a pulling
                // contact means the block would lift off: the model
                // no longer describes the motion.
                let completed = input
                    .event_completed(mode)
                    .unwrap_or(mode == Mode::full(NC));
                if self.options.check_domain && completed {
                    return Err(SimError::Domain {
                        t,
                        violation: DomainViolation(format!(
                            "a closed contact pulls (force {lo:.3} N) after the nominal event completed: the block would lift off, outside the inelastic contact model (Assumption 3.2)"
                        )),
                    });
                }
            }
        }
        Ok(())
    }
}

/// `mode` with guard `i` open.
fn without(mode: Mode, i: usize) -> Mode {
    Mode(mode.0 & !Mode::guard(i).0)
}
