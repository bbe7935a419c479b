//! `refspread simulate`: one perturbed run of any registered system (the
//! plank-block, the tripod) under the open-loop feedforward or the RS law,
//! compared with the local model of the positive homogenization (Sections
//! 5.2-5.4). The scenario's system is chosen once ([`prepare`]); everything
//! below it is generic in the system's sizes.

use std::path::PathBuf;

use clap::{Args, ValueEnum};
use nalgebra::SVector;
use refspread::control::{ControllerKind, RsLaw};
use refspread::homogenization::Selection;
use refspread::hybrid::{HybridModel, Mode};
use refspread::model::{DomainViolation, MechanicalSystem};
use refspread::reference::ExtendedReference;
use refspread::sim::{
    ContactForceLog, Contacts, Event, EventSimulator, InputLaw, IntegrationError, MoreauJean,
    SimError, SimOptions, Tolerances,
};
use refspread::study::{Episode, Sample, run_episode};
use refspread::system::{Setup, SetupVisitor, System, prepare};
use refspread::thesis::{IMPACT_TIMES_CASE2, IMPACT_TIMES_CASE3};
use serde_json::{Value, json};

use crate::common::{
    CaseArg, LoopArg, ScenarioArg, check_eps, check_times, default_times, eps_z, initial_state,
    law, load_system_scenario, local_trajectory, sim_options, state_names,
};
use crate::error::{CliError, sim_error};
use crate::gains_file::GainsArg;
use crate::output::{Csv, ensure_dir, f, g, num, print_json, table, vec_json};

pub mod free;
pub mod sampled;

use free::{ContactsArg, SimLoop};

/// How the control law reaches the plant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ControlArg {
    /// The RS law evaluated at every integrator stage, as in the thesis
    /// (Section 5.4): feedforward and feedback in continuous time.
    Continuous,
    /// The pipeline's components at --rate: the controller's feedback is
    /// held over each tick (zero-order hold) while the plant's drive applies
    /// the extended feedforward continuously and switches it at the plant's
    /// own events; eps z is the analyzer's tick-by-tick local model.
    Sampled,
}

impl ControlArg {
    /// `"continuous"` / `"sampled"`.
    pub fn as_str(self) -> &'static str {
        match self {
            ControlArg::Continuous => "continuous",
            ControlArg::Sampled => "sampled",
        }
    }
}

/// Which simulator integrates the plant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum EngineArg {
    /// Event-based: Dormand-Prince 5(4) at tolerance 1e-10 with every impact
    /// located exactly, Baumgarte-stabilized contacts (F.1), closed contacts
    /// held closed (Assumption 3.2), as in Section 5.2.
    Event,
    /// Moreau-Jean time-stepping (F.2) with a fixed step --dt: contacts may
    /// open, impacts are impulses inside a step. Open loop only.
    Timestep,
}

/// `refspread simulate`.
#[derive(Debug, Clone, Args)]
#[command(
    about = "Simulate one perturbed run and compare it with the local model eps z (Figures 5.9-5.26)",
    long_about = "Simulates the plank-block from x(t0) = alpha(t0) + eps * direction \
(the perturbation of Section 5.2; --case picks the direction (5.27), (5.28) or (5.32)) to tf, \
open loop (the extended feedforward only, (3.18) in the unspecified modes 01 and 10) or closed \
loop (the RS law (3.15)-(3.19) applied continuously with the scenario's gains (5.29), (F.25)). \
It reports every impact (guard 1 = left corner C_L = h_{l,1}, guard 2 = right corner C_R = \
h_{l,2}, (5.7), (5.14)), the state at tf, and at t = 0.8, 1.2, 1.8, 3.0 s the Euclidean error \
|x - alpha| (3.2), the mode-matched error e_R = x - alphabar (3.16), the local model's \
prediction eps z(t) of the positive homogenization (4.31) (open or closed loop, as --loop) \
started from z(t0) = direction, the prediction error |e_R - eps z|, and the input u. It also \
reports the smallest contact force per mode: with Assumption 3.2 a held corner can pull \
(negative force, flagged `pulled`; ERRATA), which is reported, not refused.\n\n\
If the plant leaves the model's validity domain (the block slides off the plank or lands off \
it, (5.7) holds only for x_l in [L_B/2, L_P - L_B/2]), the reason is printed on stderr and the \
exit code is 2; with --json the JSON object is still printed, with what was computed so far \
and an `error` key. --ignore-domain treats the plank as unbounded, as the thesis's \
simulations did.",
    after_help = "Examples:\n  \
refspread simulate --case case3 --eps 1 --loop closed\n  \
refspread simulate --case case2 --eps 1 --json            # impact times; exits 2: slides off after both impacts\n  \
refspread simulate --case case2 --eps 1 --ignore-domain   # run to tf on an unbounded plank\n  \
refspread simulate --case case1 --eps 0.01 --out out/case1   # 1 ms CSV trace + events CSV\n  \
refspread simulate --case case1 --engine timestep --dt 1e-4  # Moreau-Jean (F.2)"
)]
pub struct SimulateCmd {
    #[command(flatten)]
    scenario: ScenarioArg,
    #[command(flatten)]
    gains: GainsArg,
    /// Perturbation direction of Section 5.2 (default: the scenario's
    /// `perturbation.direction`, which for `thesis` is case1 (5.27)).
    #[arg(long, value_enum)]
    case: Option<CaseArg>,
    /// Perturbation size eps >= 0 in x(t0) = alpha(t0) + eps * direction
    /// (default: the scenario's `perturbation.eps`, 0.01 for `thesis`).
    #[arg(long, value_name = "E", allow_negative_numbers = true)]
    eps: Option<f64>,
    /// Plant integrator: event-based (Section 5.2) or Moreau-Jean time-stepping (F.2).
    #[arg(long, value_enum, default_value = "event")]
    engine: EngineArg,
    /// Time step of --engine timestep [s] (Appendix F.2 uses 1e-3 ... 1e-4).
    #[arg(
        long,
        value_name = "H",
        default_value_t = 1e-4,
        allow_negative_numbers = true
    )]
    dt: f64,
    /// open: feedforward only; closed: RS feedback (3.15)-(3.19); none: no
    /// input at all (a free drop: events and the state at tf).
    #[arg(
        long = "loop",
        value_enum,
        default_value = "open",
        value_name = "open|closed|none"
    )]
    loop_: SimLoop,
    /// The whole initial state x(t0) = (x_l, y_l, theta_l, phi, xdot_l,
    /// ydot_l, thetadot_l, phidot), comma separated, instead of alpha(t0) +
    /// eps * direction. With --loop none only (the local model's prediction
    /// needs the perturbation form).
    #[arg(
        long,
        value_delimiter = ',',
        value_name = "V,...",
        allow_negative_numbers = true
    )]
    x0: Option<Vec<f64>>,
    /// Closed contacts of the event-based engine: held (Assumption 3.2, the
    /// thesis) or complementary (a contact opens when its force crosses zero,
    /// a release event). Moreau-Jean always releases by complementarity.
    #[arg(long, value_enum, value_name = "held|complementary")]
    contacts: Option<ContactsArg>,
    /// continuous: the RS law in continuous time (the thesis); sampled: the
    /// plant/controller/analyzer components at --rate with a zero-order-hold
    /// feedback (event-based engine only).
    #[arg(
        long,
        value_enum,
        default_value = "continuous",
        value_name = "continuous|sampled"
    )]
    control: ControlArg,
    /// The controller of --control sampled: `rs` (reference spreading) or `classic` (the
    /// time-switched tracking baseline of the non-extended reference alpha(t), mu(t),
    /// switching at the nominal tau whatever the plant's mode; not in the thesis).
    #[arg(long, default_value = "rs", value_name = "rs|classic")]
    controller: ControllerKind,
    /// Control rate of --control sampled [Hz] (default: the scenario's
    /// control.rate_hz, 1000 for `thesis`); samples are the ticks nearest
    /// to the sample times.
    #[arg(long, value_name = "HZ", allow_negative_numbers = true)]
    rate: Option<f64>,
    /// Treat the plank as unbounded: do not stop when the block leaves
    /// [L_B/2, L_P - L_B/2] (the thesis's simulations did not check it).
    #[arg(long)]
    ignore_domain: bool,
    /// Guards closing within S seconds of each other are one simultaneous
    /// impact (one jump (5.17); event entries share t). Event-based engine.
    #[arg(long, value_name = "S", default_value_t = crate::common::SIMULTANEITY)]
    simultaneity: f64,
    /// Relative and absolute tolerance of the event-based integrator
    /// (Dormand-Prince 5(4)); the thesis used 1e-3 (Section 5.2).
    #[arg(long, value_name = "TOL", default_value_t = 1e-10)]
    tol: f64,
    /// Sample times [s], comma separated (default 0.8,1.2,1.8,3.0 as in Figures 5.12-5.24).
    #[arg(long, value_delimiter = ',', value_name = "T,T,...")]
    times: Option<Vec<f64>>,
    /// Write DIR/trace.csv (1 ms resolution: t, mode, x, e_R, |e_R|, |e_C|, u, ...) and DIR/events.csv.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Print one JSON object: events, final, samples, min_contact_force, pulled (and error).
    #[arg(long)]
    json: bool,
}

/// The trace resolution of `--out` [s].
const TRACE_DT: f64 = 1e-3;

/// What one run produced.
/// What one run produced.
struct Run<const NX: usize, const NU: usize> {
    episode: Episode<NX, NU>,
    /// `eps z` at every sample, mode-matched.
    eps_z: Vec<SVector<f64, NX>>,
    /// Whether contact forces were tracked (event-based engine).
    forces_tracked: bool,
    /// Indices of the reported samples (the sample times, or the ticks nearest to them).
    picked: Vec<usize>,
    /// Index of the sample at tf, if the run got there.
    final_idx: Option<usize>,
    /// Control rate of a sampled run [Hz].
    rate_hz: Option<f64>,
}

impl<const NX: usize, const NU: usize> Run<NX, NU> {
    /// A continuous-time run: samples at exactly the requested times.
    fn continuous(
        episode: Episode<NX, NU>,
        eps_z: Vec<SVector<f64, NX>>,
        forces_tracked: bool,
        samples_at: &[f64],
        tf: f64,
    ) -> Self {
        let picked = (0..episode.samples.len())
            .filter(|&i| samples_at.contains(&episode.samples[i].t))
            .collect();
        let final_idx = episode.samples.iter().position(|s| s.t == tf);
        Run {
            episode,
            eps_z,
            forces_tracked,
            picked,
            final_idx,
            rate_hz: None,
        }
    }
}

/// The generic part of `simulate`, run on the scenario's prepared system.
struct Simulate<'a> {
    cmd: &'a SimulateCmd,
    eps: f64,
    /// The designed gains table to use instead of the hand gains.
    gains: Option<PathBuf>,
}

impl SetupVisitor for Simulate<'_> {
    type Output = Result<(), CliError>;
    fn visit<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
        self,
        mut setup: Setup<Y, NQ, NX, NC, NU>,
    ) -> Self::Output
    where
        Y: System<NQ, NX, NC, NU>,
    {
        if let Some(path) = &self.gains {
            let rate = (self.cmd.control == ControlArg::Sampled).then(|| setup.control().rate_hz);
            setup.designed = Some(crate::gains_file::load_for(&setup, path, rate)?);
        }
        self.cmd.simulate(&setup, self.eps)
    }
}

impl SimulateCmd {
    /// Run the command.
    pub fn run(&self) -> Result<(), CliError> {
        let mut scenario = load_system_scenario(&self.scenario.scenario, self.case)?;
        let eps = self.eps.unwrap_or(scenario.eps());
        check_eps("--eps", eps)?;
        let (t0, tf) = scenario.horizon();
        if self.x0.is_some() && self.loop_ != SimLoop::None {
            return Err(CliError::bad(
                "--x0 sets the whole initial state, but the local model's prediction needs x(t0) = alpha(t0) + eps * direction: add --loop none, or use --eps/--case",
            ));
        }
        if self.contacts.is_some() && self.engine == EngineArg::Timestep {
            return Err(CliError::bad(
                "--contacts applies to --engine event; Moreau-Jean (--engine timestep) always releases by complementarity",
            ));
        }
        if self.loop_ == SimLoop::None && self.control == ControlArg::Sampled {
            return Err(CliError::bad(
                "--loop none has no controller to sample; drop --control sampled",
            ));
        }
        if self.engine == EngineArg::Timestep {
            if self.loop_ == SimLoop::Closed {
                return Err(CliError::bad(
                    "--engine timestep runs open loop only (the thesis's cross-check (F.5)); drop --loop closed or use --engine event",
                ));
            }
            check_dt(self.dt, tf - t0)?;
        }
        if !(self.tol.is_finite() && (1e-14..=1e-2).contains(&self.tol)) {
            return Err(CliError::bad(format!(
                "--tol: must be in [1e-14, 1e-2] (got {})",
                self.tol
            )));
        }
        if !(self.simultaneity.is_finite() && (0.0..=1e-3).contains(&self.simultaneity)) {
            return Err(CliError::bad(format!(
                "--simultaneity: must be in [0, 1e-3] s (got {})",
                self.simultaneity
            )));
        }
        if self.control == ControlArg::Sampled {
            if self.engine == EngineArg::Timestep {
                return Err(CliError::bad(
                    "--control sampled runs the event-based plant component; drop --engine timestep",
                ));
            }
            let control = scenario.control_mut();
            let rate = self.rate.unwrap_or(*control.rate_hz);
            check_rate(rate, tf - t0)?;
            *control.rate_hz = rate;
            if self.loop_ == SimLoop::Open {
                // Open loop: the controller's feedback is zero, the plant runs the feedforward.
                *control.free = refspread::scenario::Gains { kp: 0.0, kd: 0.0 };
                *control.contact = refspread::scenario::Gains { kp: 0.0, kd: 0.0 };
            }
        } else if self.rate.is_some() {
            return Err(CliError::bad(
                "--rate applies to --control sampled only; add --control sampled",
            ));
        } else if self.controller == ControllerKind::Classic {
            return Err(CliError::bad(
                "--controller classic runs the pipeline's components: add --control sampled (the continuous law is the thesis's RS law)",
            ));
        }
        if self.gains.gains.is_some() && self.loop_ != SimLoop::Closed {
            return Err(CliError::bad(
                "--gains replaces the feedback gains: add --loop closed",
            ));
        }
        // A scenario's `[control] gains` applies in closed loop only.
        let gains = match self.loop_ {
            SimLoop::Closed => self.gains.gains.clone().or(scenario.gains_file().cloned()),
            _ => None,
        };
        prepare(
            &scenario,
            Simulate {
                cmd: self,
                eps,
                gains,
            },
        )?
    }

    /// The run on the prepared system.
    fn simulate<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
        &self,
        setup: &Setup<Y, NQ, NX, NC, NU>,
        eps: f64,
    ) -> Result<(), CliError>
    where
        Y: System<NQ, NX, NC, NU>,
    {
        let (t0, tf) = (setup.reference.t0, setup.reference.tf);
        let samples_at = match &self.times {
            Some(t) => check_times(t, t0, tf)?,
            None => default_times(t0, tf),
        };
        let x0 = match &self.x0 {
            Some(v) => free::parse_x0(v, &setup.model, !self.ignore_domain)?,
            None => initial_state(setup, eps)?,
        };
        if let Some(dir) = &self.out {
            ensure_dir(dir)?;
        }
        let mut times: Vec<f64> = samples_at.clone();
        times.push(tf);
        if self.out.is_some() {
            let n = ((tf - t0) / TRACE_DT).floor() as usize;
            times.extend((0..=n).map(|k| t0 + k as f64 / 1000.0));
        }
        times.sort_by(f64::total_cmp);
        times.dedup();

        let options = SimOptions {
            tol: Tolerances {
                rtol: self.tol,
                atol: self.tol,
            },
            contacts: self.contacts.map_or(Contacts::Held, ContactsArg::law),
            ..sim_options(!self.ignore_domain, self.simultaneity)
        };
        let Some(loop_) = self.loop_.law() else {
            return self.free_drop(setup, &x0, options, &samples_at);
        };
        let closed = loop_ == LoopArg::Closed;
        // The local model's cone at tau: which impact sequence it predicts and
        // when (tau + eps Delta, (4.36)-(4.41)).
        let traj = local_trajectory(setup, closed)?;
        let cone = traj.jumps.first().map(|j| j.2);
        let run = match (self.control, self.engine) {
            (ControlArg::Sampled, _) => {
                let bundle = sampled::bundle_of(setup)?;
                let r = sampled::run_with(setup, &bundle, options, &x0, self.controller);
                let mut picked: Vec<usize> =
                    samples_at.iter().filter_map(|&t| r.nearest(t)).collect();
                picked.dedup();
                let n = bundle.ticks() as usize;
                let final_idx = (r.episode.samples.len() == n + 1).then_some(n);
                Run {
                    episode: r.episode,
                    eps_z: r.eps_z,
                    forces_tracked: true,
                    picked,
                    final_idx,
                    rate_hz: Some(bundle.rate_hz()),
                }
            }
            (ControlArg::Continuous, EngineArg::Event) => {
                let mut sim = EventSimulator::new(setup.model.clone(), options);
                let mut law = law(setup, loop_);
                let episode = run_episode(&mut sim, &setup.reference, &mut law, &x0, &times);
                let ez = episode
                    .samples
                    .iter()
                    .map(|s| eps_z(&traj, s.key, s.t, eps))
                    .collect();
                Run::continuous(episode, ez, true, &samples_at, tf)
            }
            (ControlArg::Continuous, EngineArg::Timestep) => {
                let episode = timestep_episode(setup, &x0, self.dt, &times, !self.ignore_domain);
                let ez = episode
                    .samples
                    .iter()
                    .map(|s| eps_z(&traj, s.key, s.t, eps))
                    .collect();
                Run::continuous(episode, ez, false, &samples_at, tf)
            }
        };

        let report = Report {
            cmd: self,
            setup,
            eps,
            run: &run,
            cone,
        };
        if let Some(dir) = &self.out {
            report.write_trace(dir)?;
        }
        if self.json {
            print_json(&report.json())?;
        } else {
            report.print();
        }
        match &run.episode.stopped {
            Some(e) => Err(sim_error(e)),
            None => Ok(()),
        }
    }
}

/// Highest `--rate` accepted: the Bundle stores two transition matrices per tick.
pub const MAX_RATE_HZ: f64 = 100_000.0;

/// `--rate`: finite, in [1, MAX_RATE_HZ] Hz, a whole number of ticks over the horizon.
pub fn check_rate(rate: f64, horizon: f64) -> Result<(), CliError> {
    if !rate.is_finite() || !(1.0..=MAX_RATE_HZ).contains(&rate) {
        return Err(CliError::bad(format!(
            "--rate: the control rate must be in [1, {MAX_RATE_HZ}] Hz (got {rate})"
        )));
    }
    let ticks = horizon * rate;
    if (ticks - ticks.round()).abs() > 1e-6 {
        return Err(CliError::bad(format!(
            "--rate {rate}: the horizon of {horizon} s is not a whole number of control periods ({ticks:.3} ticks); pick a rate that divides it, e.g. 250, 1000, 4000, 16000"
        )));
    }
    Ok(())
}

fn check_dt(dt: f64, horizon: f64) -> Result<(), CliError> {
    if !dt.is_finite() || dt <= 0.0 || dt > 0.1 {
        return Err(CliError::bad(format!(
            "--dt: the time step must be in (0, 0.1] s (got {dt})"
        )));
    }
    if horizon / dt > 2e7 {
        return Err(CliError::bad(format!(
            "--dt {dt}: {:.0} steps over the horizon is more than the 2e7 allowed; use --dt >= {:.1e}",
            horizon / dt,
            horizon / 2e7
        )));
    }
    Ok(())
}

/// Moreau-Jean (F.2) under the open-loop law; an event is the first step in
/// which a contact transmits an impulse (reported at the step's midpoint,
/// where the scheme evaluates the contact distances).
/// Moreau-Jean (F.2) under the open-loop law; an event is the first step in
/// which a contact transmits an impulse (reported at the step's midpoint,
/// where the scheme evaluates the contact distances).
fn timestep_episode<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    setup: &Setup<Y, NQ, NX, NC, NU>,
    x0: &SVector<f64, NX>,
    h: f64,
    times: &[f64],
    check_domain: bool,
) -> Episode<NX, NU>
where
    Y: System<NQ, NX, NC, NU>,
{
    let mj = MoreauJean {
        model: setup.model.clone(),
        h,
    };
    let reference = &setup.reference;
    let mut law = RsLaw::open_loop(reference);
    let t0 = reference.t0;
    let mut x = *x0;
    let mut seen = Mode::FREE;
    let mut events = Vec::new();
    let mut samples = Vec::with_capacity(times.len());
    let mut stopped = None;
    let mut next = 0;
    let last = times.last().map_or(0, |&t| ((t - t0) / h).round() as usize);
    for k in 0..=last {
        let t = t0 + k as f64 * h;
        while next < times.len() && ((times[next] - t0) / h).round() as usize == k {
            samples.push(sample(&law, reference, times[next], &x, seen));
            next += 1;
        }
        if k == last {
            break;
        }
        let (xn, pushing, _) = mj.step(t, &x, seen, &law);
        if !xn.iter().all(|v| v.is_finite()) {
            stopped = Some(SimError::Integration(IntegrationError::NotFinite { t }));
            break;
        }
        let new = Mode(pushing.0 & !seen.0);
        if new != Mode::FREE {
            let event = Event {
                t: t + 0.5 * h,
                guards: new,
                before: seen,
                after: seen.union(new),
                pre: x,
                post: xn,
            };
            law.on_event(&event);
            events.push(event);
            seen = event.after;
        }
        x = xn;
        if check_domain {
            let (q, v) = HybridModel::<Y::Mechanics, NQ, NX, NC, NU>::split(&x);
            if let Err(violation) = setup.model.system.validity(&q, &v, seen) {
                stopped = Some(SimError::Domain {
                    t: t + h,
                    violation: DomainViolation(violation.0),
                });
                break;
            }
        }
    }
    Episode {
        samples,
        events,
        forces: ContactForceLog::new(NC),
        stopped,
    }
}

fn sample<const NX: usize, const NU: usize>(
    law: &RsLaw<'_, NX, NU>,
    reference: &ExtendedReference<NX, NU>,
    t: f64,
    x: &SVector<f64, NX>,
    mode: Mode,
) -> Sample<NX, NU> {
    let key = law.clock().phase().reporting_key();
    let alpha_bar = reference.segment(key).map(|s| s.state(t));
    Sample {
        t,
        x: *x,
        mode,
        key,
        e_r: alpha_bar.map_or(SVector::from_element(f64::NAN), |a| x - a),
        e_euclid: x - reference.nominal_state(t),
        u: law.input(t, x, mode),
        unspecified: !law.clock().measurable(),
    }
}

/// Names of the plank-block's state components in the order of (5.19).
pub const STATE_NAMES: [&str; 8] = [
    "x_l",
    "y_l",
    "theta_l",
    "phi",
    "xdot_l",
    "ydot_l",
    "thetadot_l",
    "phidot",
];

/// One guard closing.
pub struct EventRow {
    /// Time [s].
    pub t: f64,
    /// The guard, 1-based (plank-block: 1 = left corner C_L (h_{l,1}), 2 =
    /// right corner C_R (h_{l,2}); tripod: foot 1..3).
    pub guard: usize,
    /// The mode entered (`nc` characters, guard 1 rightmost).
    pub mode: String,
    /// `"impact"` or `"release"`.
    pub kind: &'static str,
}

/// One row per guard of a system with `nc` guards; simultaneous closings
/// share `t` and the mode entered.
pub fn event_rows<const NX: usize>(events: &[Event<NX>], nc: usize) -> Vec<EventRow> {
    let mut out = Vec::new();
    for e in events {
        for i in (0..nc).filter(|&i| e.guards.is_closed(i)) {
            out.push(EventRow {
                t: e.t,
                guard: i + 1,
                mode: e.after.label(nc),
                kind: e.kind(),
            });
        }
    }
    out
}

struct Report<'a, Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>
where
    Y: System<NQ, NX, NC, NU>,
{
    cmd: &'a SimulateCmd,
    setup: &'a Setup<Y, NQ, NX, NC, NU>,
    eps: f64,
    run: &'a Run<NX, NU>,
    cone: Option<Selection>,
}

impl<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>
    Report<'_, Y, NQ, NX, NC, NU>
where
    Y: System<NQ, NX, NC, NU>,
{
    fn picked(&self) -> impl Iterator<Item = (&Sample<NX, NU>, &SVector<f64, NX>)> {
        self.run
            .picked
            .iter()
            .map(|&i| (&self.run.episode.samples[i], &self.run.eps_z[i]))
    }

    fn final_sample(&self) -> Option<&Sample<NX, NU>> {
        self.run.final_idx.map(|i| &self.run.episode.samples[i])
    }

    fn label(m: Mode) -> String {
        m.label(NC)
    }

    fn contact_name(&self, guard: usize) -> &'static str {
        self.setup.model.system.contact_names()[guard - 1]
    }

    fn min_forces(&self) -> Vec<(String, f64)> {
        self.run
            .episode
            .forces
            .visited_minima()
            .into_iter()
            .map(|(m, v)| (Self::label(m), v))
            .collect()
    }

    fn thesis_times(&self) -> Option<[f64; 2]> {
        if self.eps != 1.0 || self.cmd.scenario.scenario != "thesis" {
            return None;
        }
        match self.cmd.case {
            Some(CaseArg::Case2) => Some(IMPACT_TIMES_CASE2),
            Some(CaseArg::Case3) => Some(IMPACT_TIMES_CASE3),
            _ => None,
        }
    }

    /// DIR/trace.csv (t, mode, x, e_R, |e_R|, |e_C|, u, unspecified,
    /// |eps z|) and DIR/events.csv.
    fn write_trace(&self, dir: &std::path::Path) -> Result<(), CliError> {
        let names = state_names(&self.setup.model.system);
        let mut header: Vec<String> = vec!["t".into(), "mode".into()];
        header.extend(names.iter().cloned());
        header.extend(names.iter().map(|s| format!("e_R_{s}")));
        header.extend(["abs_e_R", "abs_e_C"].map(String::from));
        header.extend(Y::INPUT_NAMES.map(String::from));
        header.extend(["unspecified", "abs_eps_z"].map(String::from));
        let h: Vec<&str> = header.iter().map(String::as_str).collect();
        let mut csv = Csv::create(&dir.join("trace.csv"), &h)?;
        for (s, ez) in self.run.episode.samples.iter().zip(&self.run.eps_z) {
            let mut row = vec![f(s.t), Self::label(s.mode)];
            row.extend(s.x.iter().map(|&v| f(v)));
            row.extend(s.e_r.iter().map(|&v| f(v)));
            row.push(f(s.e_r.norm()));
            row.push(f(s.e_euclid.norm()));
            row.extend(s.u.iter().map(|&v| f(v)));
            row.push(if s.unspecified { "1" } else { "0" }.to_owned());
            row.push(f(ez.norm()));
            csv.row(&row)?;
        }
        csv.finish()?;
        let mut ev = Csv::create(&dir.join("events.csv"), &["t", "guard", "contact", "mode"])?;
        for e in event_rows(&self.run.episode.events, NC) {
            ev.row(&[
                f(e.t),
                e.guard.to_string(),
                self.contact_name(e.guard).to_owned(),
                e.mode.clone(),
            ])?;
        }
        ev.finish()
    }

    fn json(&self) -> Value {
        let ep = &self.run.episode;
        let events: Vec<Value> = event_rows(&ep.events, NC)
            .iter()
            .map(|e| json!({"t": num(e.t), "guard": e.guard, "mode": e.mode, "kind": e.kind}))
            .collect();
        let samples: Vec<Value> = self
            .picked()
            .map(|(s, ez)| {
                json!({
                    "t": num(s.t),
                    "mode": Self::label(s.mode),
                    "unspecified": s.unspecified,
                    "x": vec_json(&s.x),
                    "e_euclid": num(s.e_euclid.norm()),
                    "e_R": vec_json(&s.e_r),
                    "e_R_norm": num(s.e_r.norm()),
                    "eps_z": vec_json(ez),
                    "eps_z_norm": num(ez.norm()),
                    "pred_err": num((s.e_r - ez).norm()),
                    "u": vec_json(&s.u),
                })
            })
            .collect();
        let final_ = self.final_sample().map_or(
            Value::Null,
            |s| json!({"t": num(s.t), "mode": Self::label(s.mode), "x": vec_json(&s.x)}),
        );
        let mut forces = serde_json::Map::new();
        for (m, v) in self.min_forces() {
            forces.insert(m, num(v));
        }
        let mut obj = json!({
            "scenario": Y::name(&self.setup.scenario),
            "system": Y::ID.name(),
            "case": self.cmd.case.map(crate::common::case_name),
            "eps": num(self.eps),
            "engine": match self.cmd.engine { EngineArg::Event => "event", EngineArg::Timestep => "timestep" },
            "loop": self.cmd.loop_.as_str(),
            "ignore_domain": self.cmd.ignore_domain,
            "events": events,
            "final": final_,
            "samples": samples,
            "min_contact_force": if self.run.forces_tracked { Value::Object(forces) } else { Value::Null },
            "pulled": ep.forces.pulled,
        });
        if self.cmd.engine == EngineArg::Timestep {
            obj["dt"] = num(self.cmd.dt);
        }
        obj["control"] = Value::String(self.cmd.control.as_str().to_owned());
        obj["controller"] = Value::String(self.cmd.controller.as_str().to_owned());
        if let Some(r) = self.run.rate_hz {
            obj["rate_hz"] = num(r);
        }
        if let Some(c) = self.cone {
            let tau = self.setup.jump_gains.tau;
            obj["cone"] = json!({
                "sequence": self.setup.jump_gains.sequences[c.sequence].sequence.notation(NC),
                "tie": c.tie,
                "margin": num(self.eps * c.margin),
                "predicted_first_impact": num(tau + self.eps * c.first_shift),
                "predicted_final_impact": num(tau + self.eps * c.completion_shift),
            });
        }
        if let Some(e) = &ep.stopped {
            obj["error"] = Value::String(sim_error(e).to_string());
        }
        obj
    }
    fn print(&self) {
        let ep = &self.run.episode;
        let (d, _) = self.setup.perturbation();
        println!(
            "simulate: scenario `{}` ({}), {}, eps = {}, {} loop, {}{}",
            Y::name(&self.setup.scenario),
            Y::ID.name(),
            self.cmd
                .case
                .map_or("direction from the scenario".to_owned(), |c| {
                    crate::common::case_name(c).to_string()
                }),
            self.eps,
            self.cmd.loop_.as_str(),
            match (self.cmd.engine, self.run.rate_hz) {
                (EngineArg::Event, None) => "event-based, continuous control".to_owned(),
                (EngineArg::Event, Some(r)) => format!(
                    "event-based, sampled control at {r} Hz ({} controller, zero-order-hold feedback, feedforward by the plant's drive)",
                    self.cmd.controller
                ),
                (EngineArg::Timestep, _) => format!("Moreau-Jean h = {}", self.cmd.dt),
            },
            if self.cmd.ignore_domain {
                ", plank unbounded (--ignore-domain)"
            } else {
                ""
            }
        );
        println!(
            "direction ({}) = ({})",
            state_names(&self.setup.model.system).join(", "),
            d.iter()
                .map(|v| format!("{v}"))
                .collect::<Vec<_>>()
                .join(", ")
        );
        println!();
        let rows: Vec<Vec<String>> = event_rows(&ep.events, NC)
            .iter()
            .map(|e| {
                vec![
                    format!("{:.6}", e.t),
                    e.guard.to_string(),
                    self.contact_name(e.guard).to_owned(),
                    e.mode.clone(),
                ]
            })
            .collect();
        if rows.is_empty() {
            println!("events: none");
        } else {
            println!("events:");
            print!(
                "{}",
                table(&["t [s]", "guard", "contact", "mode entered"], &rows)
            );
        }
        if let Some(c) = self.cone {
            let g = &self.setup.jump_gains;
            println!(
                "local model: cone {}{}, first-order impact times tau + eps Delta (4.36): {:.6} s then {:.6} s",
                g.sequences[c.sequence].sequence.notation(NC),
                if c.tie {
                    " (on a cone boundary: the lowest guard was taken)"
                } else {
                    ""
                },
                g.tau + self.eps * c.first_shift,
                g.tau + self.eps * c.completion_shift
            );
        }
        if let Some(th) = self.thesis_times() {
            println!(
                "thesis (ode45 at 1e-3): {:.4} s then {:.4} s; a tolerance of 1e-10 moves them by a few ms (ERRATA)",
                th[0], th[1]
            );
        }
        println!();
        let rows: Vec<Vec<String>> = self
            .picked()
            .map(|(s, ez)| {
                vec![
                    format!("{}", s.t),
                    Self::label(s.mode) + if s.unspecified { "*" } else { "" },
                    g(s.e_euclid.norm()),
                    g(s.e_r.norm()),
                    g(ez.norm()),
                    g((s.e_r - ez).norm()),
                    format!(
                        "({})",
                        s.u.iter()
                            .map(|v| format!("{v:.3}"))
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                ]
            })
            .collect();
        let u_head = format!("u = ({})", Y::INPUT_NAMES.join(", "));
        print!(
            "{}",
            table(
                &[
                    "t [s]",
                    "mode",
                    "|x - alpha|",
                    "|e_R|",
                    "|eps z|",
                    "|e_R - eps z|",
                    &u_head
                ],
                &rows
            )
        );
        if let Some(SimError::Domain { t, .. }) = &ep.stopped {
            println!(
                "stopped at t = {t:.6} s (validity domain, reason on stderr): later samples are missing"
            );
        }
        if self.picked().any(|(s, _)| s.unspecified) {
            println!("* inside the unspecified modes (event initiated, not completed)");
        }
        println!();
        if let Some(s) = self.final_sample() {
            println!(
                "final state at tf = {} s (mode {}): {}",
                s.t,
                Self::label(s.mode),
                crate::output::vec_text(&s.x, 4)
            );
        }
        if self.run.forces_tracked {
            let forces: Vec<String> = self
                .min_forces()
                .iter()
                .map(|(m, v)| format!("{m}: {v:.3} N"))
                .collect();
            if !forces.is_empty() {
                println!("minimum contact force per mode: {}", forces.join(", "));
            }
            if ep.forces.pulled {
                println!(
                    "note: a held contact pulled (negative force): the model holds closed contacts closed until the event completes (Assumption 3.2; ERRATA). Reported, not an error."
                );
            }
        }
        if let Some(dir) = &self.cmd.out {
            println!(
                "wrote {} and {}",
                dir.join("trace.csv").display(),
                dir.join("events.csv").display()
            );
        }
    }
}
