//! The free motion of any registered system (no input at all) from any initial
//! state, with either engine: `simulate --loop none` and the drop (F.5) of
//! `compare-timestep`. Both engines report the same events: a contact that
//! closes (an impact) and, with complementary contacts or Moreau-Jean, one
//! that opens (a release).

use clap::ValueEnum;
use nalgebra::SVector;
use refspread::hybrid::{HybridModel, Mode};
use refspread::model::MechanicalSystem;
use refspread::sim::{
    Contacts, Event, EventSimulator, HybridState, MoreauJean, Observer, SimError, SimOptions,
};
use serde_json::{Value, json};

use super::event_rows;
use crate::common::{LoopArg, state_names};
use crate::error::{CliError, sim_error};
use crate::output::{num, print_json, table, vec_json};
use refspread::system::{Setup, System};

/// `simulate --loop`: the law that drives the plank, or none at all.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SimLoop {
    /// Extended feedforward only: mubar of the current segment, (3.18) in the
    /// unspecified modes (Figures 5.9-5.16).
    Open,
    /// RS law (3.15)-(3.19) with the scenario's `[control]` gains, (5.29),
    /// (F.16), (F.22), (F.25) (Figures 5.17-5.26).
    Closed,
    /// No input at all (u = 0): the free drop from x(t0), as in (F.5); reports
    /// the events and the state at tf only (there is no reference to follow).
    None,
}

impl SimLoop {
    /// The control law, `None` for `--loop none`.
    pub fn law(self) -> Option<LoopArg> {
        match self {
            SimLoop::Open => Some(LoopArg::Open),
            SimLoop::Closed => Some(LoopArg::Closed),
            SimLoop::None => None,
        }
    }

    /// `"open"` / `"closed"` / `"none"`.
    pub fn as_str(self) -> &'static str {
        self.law().map_or("none", LoopArg::as_str)
    }
}

/// What a free motion did: its events, and its state at the grid's times
/// (the last one is the end of the horizon) unless it stopped before.
pub struct FreeRun<const NX: usize> {
    /// The number of guards.
    pub nc: usize,
    /// Impacts and releases, in time order.
    pub events: Vec<Event<NX>>,
    /// `(t, x, mode)` at every grid time reached.
    pub states: Vec<(f64, SVector<f64, NX>, Mode)>,
    /// Why it stopped before the end, if it did.
    pub stopped: Option<SimError>,
}

struct Events<const NX: usize>(Vec<Event<NX>>);
impl<const NX: usize> Observer<NX> for Events<NX> {
    fn on_event(&mut self, e: &Event<NX>) {
        self.0.push(*e);
    }
}

/// The event-based engine with `options` from `(t0, x0)`, sampled at `grid`.
pub fn event_based<S, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    model: &HybridModel<S, NQ, NX, NC, NU>,
    options: SimOptions,
    t0: f64,
    x0: &SVector<f64, NX>,
    grid: &[f64],
) -> FreeRun<NX>
where
    S: MechanicalSystem<NQ, NC, NU>,
{
    let mut sim = EventSimulator::new(model.clone(), options);
    let mut st = HybridState {
        t: t0,
        x: *x0,
        mode: Mode::FREE,
    };
    let mut events = Events(Vec::new());
    let mut states = Vec::with_capacity(grid.len());
    let mut stopped = None;
    for &t in grid {
        if let Err(e) = sim.advance(&mut st, t, &mut SVector::<f64, NU>::zeros(), &mut events) {
            stopped = Some(e);
            break;
        }
        states.push((t, st.x, st.mode));
    }
    FreeRun {
        nc: NC,
        events: events.0,
        states,
        stopped,
    }
}

/// Moreau-Jean (F.2) with step `h` from `(t0, x0)`, sampled at the steps
/// nearest to `grid`. An event is a step in which a contact starts (impact)
/// or stops (release) transmitting an impulse, reported at the step's
/// midpoint, where the scheme evaluates the contacts. With `check_domain`
/// it stops where the state leaves the model's validity domain.
pub fn moreau_jean<S, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    model: &HybridModel<S, NQ, NX, NC, NU>,
    h: f64,
    t0: f64,
    x0: &SVector<f64, NX>,
    grid: &[f64],
    check_domain: bool,
) -> FreeRun<NX>
where
    S: MechanicalSystem<NQ, NC, NU>,
{
    let mj = MoreauJean {
        model: model.clone(),
        h,
    };
    let (mut x, mut mode) = (*x0, Mode::FREE);
    let (mut events, mut states, mut stopped) = (Vec::new(), Vec::new(), None);
    let mut next = 0;
    let last = grid.last().map_or(0, |&t| ((t - t0) / h).round() as usize);
    for k in 0..=last {
        let t = t0 + k as f64 * h;
        while next < grid.len() && ((grid[next] - t0) / h).round() as usize == k {
            states.push((grid[next], x, mode));
            next += 1;
        }
        if k == last {
            break;
        }
        let (xn, pushing, _) = mj.step(t, &x, mode, &SVector::<f64, NU>::zeros());
        let closed = Mode(pushing.0 & !mode.0);
        if closed != Mode::FREE {
            let after = mode.union(closed);
            events.push(Event {
                t: t + 0.5 * h,
                guards: closed,
                before: mode,
                after,
                pre: x,
                post: xn,
            });
            mode = after;
        }
        let opened = Mode(mode.0 & !pushing.0);
        for i in (0..NC).filter(|&i| opened.is_closed(i)) {
            let after = Mode(mode.0 & !Mode::guard(i).0);
            events.push(Event {
                t: t + 0.5 * h,
                guards: Mode::guard(i),
                before: mode,
                after,
                pre: xn,
                post: xn,
            });
            mode = after;
        }
        x = xn;
        let (q, v) = HybridModel::<S, NQ, NX, NC, NU>::split(&x);
        if check_domain && let Err(violation) = model.system.validity(&q, &v, mode) {
            stopped = Some(SimError::Domain {
                t: t + h,
                violation,
            });
            break;
        }
    }
    FreeRun {
        nc: NC,
        events,
        states,
        stopped,
    }
}

/// One JSON object per guard that changed: `{t, guard, mode, kind}`
/// (guard 1-based, plank-block: 1 = C_L, 2 = C_R; `mode` is the mode
/// entered, `nc` characters; `kind` is `"impact"` or `"release"`).
pub fn events_json<const NX: usize>(events: &[Event<NX>], nc: usize) -> Vec<Value> {
    event_rows(events, nc)
        .iter()
        .map(|e| json!({"t": num(e.t), "guard": e.guard, "mode": e.mode, "kind": e.kind}))
        .collect()
}

/// `{events, end: {t, mode, x}}` of a run (`end` null when it stopped
/// before the end of the horizon), plus `error` when it stopped.
pub fn run_json<const NX: usize>(run: &FreeRun<NX>, t_end: f64) -> Value {
    let end = run
        .states
        .last()
        .filter(|s| s.0 == t_end && run.stopped.is_none())
        .map_or(
            Value::Null,
            |(t, x, m)| json!({"t": num(*t), "mode": m.label(run.nc), "x": vec_json(x)}),
        );
    let mut v = json!({"events": events_json(&run.events, run.nc), "end": end});
    if let Some(e) = &run.stopped {
        v["error"] = Value::String(e.to_string());
    }
    v
}

/// `--contacts`: the event-based engine's law for closed contacts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ContactsArg {
    /// Closed contacts stay closed, also while they pull (Assumption 3.2,
    /// the thesis's model).
    Held,
    /// A closed contact opens when its force crosses zero (a release event),
    /// and an impact is the inelastic impact LCP, as in Moreau-Jean (F.2).
    Complementary,
}

impl ContactsArg {
    /// The simulator's setting.
    pub fn law(self) -> Contacts {
        match self {
            ContactsArg::Held => Contacts::Held,
            ContactsArg::Complementary => Contacts::Complementary,
        }
    }

    /// `"held"` / `"complementary"`.
    pub fn as_str(self) -> &'static str {
        match self {
            ContactsArg::Held => "held",
            ContactsArg::Complementary => "complementary",
        }
    }
}

/// `--x0 V,...`: the whole initial state `(q, qdot)`, finite and inside
/// the model's validity domain unless `check_domain` is off.
pub fn parse_x0<S, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    values: &[f64],
    model: &HybridModel<S, NQ, NX, NC, NU>,
    check_domain: bool,
) -> Result<SVector<f64, NX>, CliError>
where
    S: MechanicalSystem<NQ, NC, NU>,
{
    if values.len() != NX || !values.iter().all(|v| v.is_finite()) {
        return Err(CliError::bad(format!(
            "--x0: give the {NX} finite numbers {} (got {values:?})",
            state_names(&model.system).join(",")
        )));
    }
    let x0 = SVector::<f64, NX>::from_column_slice(values);
    let (q, v) = HybridModel::<S, NQ, NX, NC, NU>::split(&x0);
    if check_domain && let Err(e) = model.system.validity(&q, &v, Mode::FREE) {
        return Err(CliError::bad(format!(
            "--x0: outside the validity domain: {e} (--ignore-domain treats the plank as unbounded)"
        )));
    }
    Ok(x0)
}

impl super::SimulateCmd {
    /// `simulate --loop none`: the free motion from `x0` over the
    /// scenario's horizon with the chosen engine; prints the events, the
    /// state at the sample times and at tf.
    pub(super) fn free_drop<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
        &self,
        setup: &Setup<Y, NQ, NX, NC, NU>,
        x0: &SVector<f64, NX>,
        options: SimOptions,
        samples_at: &[f64],
    ) -> Result<(), CliError>
    where
        Y: System<NQ, NX, NC, NU>,
    {
        let scenario = Y::name(&setup.scenario);
        let (t0, tf) = (setup.reference.t0, setup.reference.tf);
        let mut grid: Vec<f64> = samples_at.to_vec();
        grid.push(tf);
        grid.sort_by(f64::total_cmp);
        grid.dedup();
        let (engine, run) = match self.engine {
            super::EngineArg::Event => ("event", event_based(&setup.model, options, t0, x0, &grid)),
            super::EngineArg::Timestep => (
                "timestep",
                moreau_jean(&setup.model, self.dt, t0, x0, &grid, !self.ignore_domain),
            ),
        };
        let contacts = match self.engine {
            super::EngineArg::Event => self.contacts.unwrap_or(ContactsArg::Held).as_str(),
            super::EngineArg::Timestep => "complementary",
        };
        if self.json {
            let mut v = run_json(&run, tf);
            // `final`, as in the other loops' output.
            if let Some(o) = v.as_object_mut()
                && let Some(end) = o.remove("end")
            {
                o.insert("final".into(), end);
            }
            v["scenario"] = json!(scenario);
            v["engine"] = json!(engine);
            v["contacts"] = json!(contacts);
            v["loop"] = json!("none");
            v["x0"] = vec_json(x0);
            v["t0"] = num(t0);
            v["tf"] = num(tf);
            v["system"] = json!(Y::ID.name());
            v["samples"] = run
                .states
                .iter()
                .map(|(t, x, m)| json!({"t": num(*t), "mode": m.label(NC), "x": vec_json(x)}))
                .collect();
            print_json(&v)?;
        } else {
            println!(
                "free motion (u = 0) from x0 = {}\nengine {engine}, contacts {contacts}, scenario `{scenario}`, [{t0}, {tf}] s",
                fmt_state(x0)
            );
            let rows: Vec<Vec<String>> = event_rows(&run.events, NC)
                .iter()
                .map(|e| {
                    vec![
                        format!("{:.6}", e.t),
                        e.guard.to_string(),
                        e.kind.into(),
                        e.mode.clone(),
                    ]
                })
                .collect();
            print!(
                "{}",
                table(&["t [s]", "guard", "kind", "mode entered"], &rows)
            );
            if let Some((t, x, m)) = run.states.last().filter(|_| run.stopped.is_none()) {
                println!(
                    "state at t = {t} s (mode {}): {}",
                    m.label(NC),
                    fmt_state(x)
                );
            }
        }
        match &run.stopped {
            Some(e) => Err(sim_error(e)),
            None => Ok(()),
        }
    }
}

/// `(a, b, ...)` with 6 decimals.
fn fmt_state<const NX: usize>(x: &SVector<f64, NX>) -> String {
    let parts: Vec<String> = x.iter().map(|v| format!("{v:.6}")).collect();
    format!("({})", parts.join(", "))
}
