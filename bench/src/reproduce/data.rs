//! The runs behind the figures: scenario variants, local-model trajectories
//! and plant episodes on a 1 ms grid with the exact event points inserted.

use nalgebra::SVector;
use refspread::control::{HybridClock, RsLaw};
use refspread::homogenization::{EventGains, LocalModel, LocalTrajectory};
use refspread::hybrid::Mode;
use refspread::reference::SegmentKey;
use refspread::scenario::{Case, ContactMapping, Scenario, UnspecifiedStrategy};
use refspread::sim::{ContactForceLog, Event, EventSimulator, SimError};
use refspread::study::{PlankBlockSetup, run_episode};

use crate::common::{LOCAL_TOL, SIMULTANEITY, eps_z, label, sim_options};
use crate::error::CliError;

/// Resolution of the time series [s].
pub const DT: f64 = 1e-3;

/// The feedback configuration of one run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Config {
    /// Perturbation direction.
    pub case: Case,
    /// Free-motion gain K_p = K_d (5.29).
    pub free: f64,
    /// Contact gain K_p = K_d (F.25).
    pub contact: f64,
    /// Which inverse of (F.21).
    pub mapping: ContactMapping,
    /// (3.18) or (3.19).
    pub strategy: UnspecifiedStrategy,
}

impl Config {
    /// Free-motion gain 0 (as in Section 5.4), contact gain `k`, (3.18).
    pub fn contact(case: Case, k: f64) -> Self {
        Config {
            case,
            free: 0.0,
            contact: k,
            mapping: ContactMapping::Corrected,
            strategy: UnspecifiedStrategy::Feedforward,
        }
    }

    /// The scenario `base` with this configuration.
    pub fn scenario(&self, base: &Scenario) -> Scenario {
        let mut s = base.clone().with_case(self.case);
        s.control.free.kp = self.free;
        s.control.free.kd = self.free;
        s.control.contact.kp = self.contact;
        s.control.contact.kd = self.contact;
        s.control.contact_mapping = self.mapping;
        s.control.unspecified = self.strategy;
        s
    }

    /// Design the setup.
    pub fn setup(&self, base: &Scenario) -> Result<PlankBlockSetup, CliError> {
        Ok(PlankBlockSetup::new(&self.scenario(base))?)
    }
}

/// The jump gains with the two sequence gains swapped: the thesis's
/// "incorrect jump gain" (reversed jump shaping condition, Section 5.3.1).
pub fn swapped(gains: &EventGains<8>) -> EventGains<8> {
    let mut wrong = gains.clone();
    if wrong.sequences.len() == 2 {
        let (a, b) = (wrong.sequences[0].gain, wrong.sequences[1].gain);
        wrong.sequences[0].gain = b;
        wrong.sequences[1].gain = a;
    }
    wrong
}

/// The local model from `z(t0) = direction`, open loop or with `v = -K z`.
pub fn local(
    setup: &PlankBlockSetup,
    gains: &EventGains<8>,
    closed: bool,
) -> Result<LocalTrajectory<8>, CliError> {
    let lm = LocalModel {
        model: &setup.model,
        reference: &setup.reference,
        gains: std::slice::from_ref(gains),
        feedback: if closed { Some(&setup.gains) } else { None },
    };
    Ok(lm.simulate(
        &SVector::from(setup.scenario.perturbation.direction),
        LOCAL_TOL,
    )?)
}

/// One point of a local-model series.
#[derive(Debug, Clone, Copy)]
pub struct LocalPt {
    /// Time [s].
    pub t: f64,
    /// `z(t)`.
    pub z: SVector<f64, 8>,
    /// `alpha(t) + eps z(t)` needs the nominal segment of the same piece.
    pub alpha: SVector<f64, 8>,
    /// True for the first point after a jump (lines break here).
    pub jump: bool,
}

/// The local model on the 1 ms grid, with `z(tau-)` and `z(tau+)` both present.
pub fn local_series(setup: &PlankBlockSetup, traj: &LocalTrajectory<8>) -> Vec<LocalPt> {
    let r = &setup.reference;
    let taus: Vec<f64> = r.events.iter().map(|e| e.tau).collect();
    let mut out = Vec::new();
    for (i, (key, piece)) in traj.pieces.iter().enumerate() {
        let start = if i == 0 { r.t0 } else { taus[i - 1] };
        let end = taus.get(i).copied().unwrap_or(r.tf);
        let seg = r.segment(*key).expect("local-model segment");
        let k0 = ((start - r.t0) / DT).ceil() as usize;
        let k1 = ((end - r.t0) / DT).floor() as usize;
        let mut push = |t: f64, jump: bool| {
            out.push(LocalPt {
                t,
                z: piece.eval(t),
                alpha: seg.state(t),
                jump,
            });
        };
        if i > 0 {
            push(start, true);
        }
        for k in k0..=k1 {
            let t = r.t0 + k as f64 * DT;
            if (i > 0 && t <= start) || t > end {
                continue;
            }
            if i + 1 < traj.pieces.len() && t >= end {
                continue;
            }
            push(t, false);
        }
        if i + 1 < traj.pieces.len() {
            push(end, false);
        }
    }
    out
}

/// One point of a plant series.
#[derive(Debug, Clone, Copy)]
pub struct PlantPt {
    /// Time [s].
    pub t: f64,
    /// State.
    pub x: SVector<f64, 8>,
    /// Mode.
    pub mode: Mode,
    /// `e_R = x - alphabar` (mode-matched, 3.16).
    pub e_r: SVector<f64, 8>,
    /// `e_C = x - alpha` (3.2).
    pub e_c: SVector<f64, 8>,
    /// `eps z`, mode-matched (absent without a local model).
    pub eps_z: Option<SVector<f64, 8>>,
    /// Inside the unspecified modes.
    pub unspecified: bool,
    /// True for the point just after an event (lines break here).
    pub jump: bool,
}

/// A plant episode on the 1 ms grid with every event's pre/post state.
pub struct PlantRun {
    /// Points in time order.
    pub pts: Vec<PlantPt>,
    /// Every event.
    pub events: Vec<Event<8>>,
    /// Why the run stopped early.
    pub stopped: Option<SimError>,
    /// Contact forces seen.
    pub forces: ContactForceLog,
    /// Perturbation size.
    pub eps: f64,
}

impl PlantRun {
    /// When the block left the validity domain, if it did.
    pub fn exit_time(&self) -> Option<f64> {
        match &self.stopped {
            Some(SimError::Domain { t, .. }) => Some(*t),
            _ => None,
        }
    }

    /// Why the run stopped, in words (None if it reached tf).
    pub fn stop_text(&self) -> Option<String> {
        self.stopped.as_ref().map(|e| match e {
            SimError::Domain { t, .. } => format!("leaves the plank at t = {t:.3} s"),
            SimError::Integration(_) => {
                let t = self.pts.last().map_or(f64::NAN, |p| p.t);
                format!("diverges: not finite after t = {t:.2} s")
            }
        })
    }

    /// The same, short enough for a legend.
    pub fn stop_short(&self) -> Option<String> {
        self.stopped.as_ref().map(|e| match e {
            SimError::Domain { t, .. } => format!("off the plank at {t:.2} s"),
            SimError::Integration(_) => {
                let t = self.pts.last().map_or(f64::NAN, |p| p.t);
                format!("diverges at {t:.2} s")
            }
        })
    }

    /// The grid point nearest to `t` (exact grid times only; None if the run stopped before).
    pub fn at(&self, t: f64) -> Option<&PlantPt> {
        self.pts
            .iter()
            .filter(|p| !p.jump)
            .find(|p| (p.t - t).abs() < 1e-9)
    }

    /// Time of the event that completed the nominal event (the last event).
    pub fn completion(&self) -> Option<f64> {
        self.events.last().map(|e| e.t)
    }

    /// The minimum contact force per visited mode, e.g. `[("01", -3.26), ("11", 56.4)]`.
    pub fn min_forces(&self) -> Vec<(String, f64)> {
        self.forces
            .visited_minima()
            .into_iter()
            .map(|(m, v)| (label(m), v))
            .collect()
    }

    /// Mode intervals `(from, to, mode)` of the run.
    pub fn mode_intervals(&self) -> Vec<(f64, f64, Mode)> {
        let (Some(first), Some(last)) = (self.pts.first(), self.pts.last()) else {
            return Vec::new();
        };
        let mut out = Vec::new();
        let (mut from, mut mode) = (first.t, first.mode);
        for e in &self.events {
            out.push((from, e.t, mode));
            from = e.t;
            mode = e.after;
        }
        out.push((from, last.t, mode));
        out
    }
}

/// Simulate `setup` from `alpha(t0) + eps direction` (closed loop with the
/// setup's gains, or open loop), on the 1 ms grid; `traj` adds `eps z`.
pub fn plant(
    setup: &PlankBlockSetup,
    closed: bool,
    eps: f64,
    check_domain: bool,
    traj: Option<&LocalTrajectory<8>>,
) -> PlantRun {
    let r = &setup.reference;
    let x0 = setup.initial_state(eps, &setup.scenario.perturbation.direction);
    let n = ((r.tf - r.t0) / DT).round() as usize;
    let times: Vec<f64> = (0..=n).map(|k| r.t0 + k as f64 * DT).collect();
    let mut sim = EventSimulator::new(setup.model.clone(), sim_options(check_domain, SIMULTANEITY));
    let mut law = if closed {
        RsLaw::new(r, &setup.gains, setup.scenario.control.unspecified)
    } else {
        RsLaw::open_loop(r)
    };
    let ep = run_episode(&mut sim, r, &mut law, &x0, &times);
    let ez = |key: SegmentKey, t: f64| traj.map(|tr| eps_z(tr, key, t, eps));
    let mut pts: Vec<PlantPt> = ep
        .samples
        .iter()
        .map(|s| PlantPt {
            t: s.t,
            x: s.x,
            mode: s.mode,
            e_r: s.e_r,
            e_c: s.e_euclid,
            eps_z: ez(s.key, s.t),
            unspecified: s.unspecified,
            jump: false,
        })
        .collect();
    // Insert the exact pre/post states of every event.
    let mut clock = HybridClock::new(&r.events);
    let mut extra = Vec::new();
    for e in &ep.events {
        let pre_key = clock.phase().reporting_key();
        let pre_unspec = !clock.measurable();
        clock.observe(e.after);
        let post_key = clock.phase().reporting_key();
        let post_unspec = !clock.measurable();
        for (x, key, mode, unspecified, jump) in [
            (e.pre, pre_key, e.before, pre_unspec, false),
            (e.post, post_key, e.after, post_unspec, true),
        ] {
            let alpha_bar = r.segment(key).map(|s| s.state(e.t));
            extra.push(PlantPt {
                t: e.t,
                x,
                mode,
                e_r: alpha_bar.map_or(SVector::from_element(f64::NAN), |a| x - a),
                e_c: x - r.nominal_state(e.t),
                eps_z: ez(key, e.t),
                unspecified,
                jump,
            });
        }
    }
    // A stable sort keeps each pre point before its post point.
    pts.extend(extra);
    pts.sort_by(|a, b| a.t.total_cmp(&b.t).then(a.jump.cmp(&b.jump)));
    PlantRun {
        pts,
        events: ep.events,
        stopped: ep.stopped,
        forces: ep.forces,
        eps,
    }
}
