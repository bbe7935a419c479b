//! Sampled control for `simulate --control sampled` and `reproduce`: the
//! plant, controller and analyzer components called in turn at the control
//! rate ([`drive_episode`], as `InProcess::run_direct` does, for any
//! registered system), with the outcome turned into the same [`Episode`]
//! the continuous path produces, so one report serves both.
//!
//! The components keep only norms in their trace; the vectors reported here
//! (`e_R`, `e_C`, `eps z`, `u` per tick) are recomputed from the plant's
//! samples with the same Bundle and the same pure state machines
//! (controller and tick-by-tick local model replayed on the recorded
//! samples give the commands and `eps z` of the run, bit for bit, as they
//! are deterministic functions of the sample stream).

use nalgebra::SVector;
use refspread::bundle::LoadedBundle;
use refspread::control::ControllerKind;
use refspread::control::{HybridClock, Phase};
use refspread::hybrid::Mode;
use refspread::sim::{ContactForceLog, Event, SimOptions};
use refspread::study::{Episode, Sample};
use refspread::system::{Setup, System};
use refspread::wire::{StateSample, flags};
use refspread_analyzer::{Analyzer, LocalModelRunner};
use refspread_controller::AnyController;
use refspread_plant::timing::Schedule;
use refspread_plant::{Actuation, Plant, PlantError};
use std::ops::ControlFlow;

use crate::inprocess::{Feed, drive_episode};

/// One sampled episode: every tick as a [`Sample`], with `eps z` of the
/// analyzer's tick-by-tick local model (zero-order-hold `v = -K z`).
pub struct SampledEpisode<const NX: usize, const NU: usize> {
    /// One sample per tick `t_k = t0 + k h`, `k = 0..=N` (fewer if the plant stopped).
    pub episode: Episode<NX, NU>,
    /// `eps z(t_k)`, absolute units, one per sample.
    pub eps_z: Vec<SVector<f64, NX>>,
    /// The analyzer's `|e_R - eps z|` per tick (NaN while plant and model are in different phases).
    pub prediction_error: Vec<f64>,
    /// Control period [s].
    pub period: f64,
}

impl<const NX: usize, const NU: usize> SampledEpisode<NX, NU> {
    /// The index of the tick nearest to `t` (None past the last sample).
    pub fn nearest(&self, t: f64) -> Option<usize> {
        let s = &self.episode.samples;
        let t0 = s.first()?.t;
        let k = ((t - t0) / self.period).round().max(0.0) as usize;
        (k < s.len()).then_some(k)
    }
}

/// The Bundle of `setup` at its scenario's `control.rate_hz`.
pub fn bundle_of<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    setup: &Setup<Y, NQ, NX, NC, NU>,
) -> Result<LoadedBundle<NX, NU>, crate::error::CliError>
where
    Y: System<NQ, NX, NC, NU>,
{
    LoadedBundle::from_bundle(&setup.bundle())
        .map_err(|e| crate::error::CliError::internal(format!("cannot load the Bundle: {e}")))
}

/// Run plant, RS controller and analyzer at the Bundle's rate from `x0`.
pub fn run<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    setup: &Setup<Y, NQ, NX, NC, NU>,
    bundle: &LoadedBundle<NX, NU>,
    sim: SimOptions,
    x0: &SVector<f64, NX>,
) -> SampledEpisode<NX, NU>
where
    Y: System<NQ, NX, NC, NU>,
{
    run_with(setup, bundle, sim, x0, ControllerKind::Rs)
}

/// [`run`] with the controller `kind`: no latency, no loss, no limits.
pub fn run_with<Y, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    setup: &Setup<Y, NQ, NX, NC, NU>,
    bundle: &LoadedBundle<NX, NU>,
    sim: SimOptions,
    x0: &SVector<f64, NX>,
    kind: ControllerKind,
) -> SampledEpisode<NX, NU>
where
    Y: System<NQ, NX, NC, NU>,
{
    let strategy = setup.control().unspecified;
    let actuation = Actuation {
        controller: kind,
        ..Actuation::default()
    };
    let mut plant = Plant::with(setup.model.clone(), sim, bundle, *x0, actuation);
    let mut analyzer = Analyzer::new(bundle, None, strategy);
    let mut plant_samples = Vec::with_capacity(bundle.ticks() as usize + 1);
    let schedule = Schedule::default();
    let mut feed = Feed::Schedule(schedule.episode(1));
    let error = drive_episode(
        &mut plant,
        &mut AnyController::new(kind, bundle, strategy),
        &mut feed,
        |s, c| {
            plant_samples.push(*s);
            analyzer.on_sample(s, 0);
            if let Some(c) = c {
                analyzer.on_command(c, 0);
            }
            ControlFlow::Continue(())
        },
    );
    let mut controller = AnyController::new(kind, bundle, strategy);
    let mut local = LocalModelRunner::new(bundle, strategy);
    let events = bundle.events();
    let n = plant_samples.len();
    let mut samples = Vec::with_capacity(n);
    let mut eps_z = Vec::with_capacity(n);
    let mut plant_events = Vec::new();
    let mut forces = ContactForceLog::new(NC);
    let mut prev_mode = Mode::FREE;
    for s in &plant_samples {
        let x = SVector::<f64, NX>::from_row_slice(&s.x);
        let mode = Mode(s.mode);
        let phase = HybridClock::phase_of(events, s.macro_index, mode);
        let key = phase.reporting_key();
        let seg = bundle.segment(key).expect("the Bundle has every segment");
        let e_r = x - bundle.alpha(seg, s.tick);
        let e_euclid = x - bundle.alpha(bundle.nominal_segment(s.t), s.tick);
        eps_z.push(local.advance_to(s.tick, &e_r));
        // The input applied from t_k on: the drive's feedforward (RS: of
        // the phase's segment; classic: of the nominal segment) plus the
        // command's held feedback.
        let ff_seg = match (kind, phase) {
            (ControllerKind::Classic, _) => bundle.nominal_segment(s.t),
            (_, Phase::Measurable { key }) | (_, Phase::Unspecified { ante: key, .. }) => {
                bundle.segment(key).expect("the Bundle has every segment")
            }
        };
        let ff = bundle.feedforward(ff_seg, s.t);
        let feedback = controller
            .on_sample(s, 0)
            .map_or(SVector::zeros(), |c| SVector::from_row_slice(&c.feedback));
        samples.push(Sample {
            t: s.t,
            x,
            mode,
            key,
            e_r,
            e_euclid,
            u: ff + feedback,
            unspecified: matches!(phase, Phase::Unspecified { .. }),
        });
        collect_events(s, &mut plant_events);
        note_force(s, prev_mode, &mut forces);
        prev_mode = mode;
    }
    let prediction_error = analyzer
        .trace()
        .iter()
        .map(|r| r.prediction_error)
        .collect();
    SampledEpisode {
        episode: Episode {
            samples,
            events: plant_events,
            forces,
            stopped: error.and_then(|e| match e {
                PlantError::Simulation(s) => Some(s),
                PlantError::Finished(_) => None,
            }),
        },
        eps_z,
        prediction_error,
        period: bundle.period(),
    }
}

/// The plant's events of one tick as simulator events (pre/post states are
/// not on the wire: NaN).
fn collect_events<const NX: usize, const NU: usize>(
    s: &StateSample<NX, NU>,
    out: &mut Vec<Event<NX>>,
) {
    for e in &s.events[..(s.n_events as usize).min(s.events.len())] {
        let before = out.last().map_or(Mode::FREE, |p: &Event<NX>| p.after);
        out.push(Event {
            t: e.t,
            guards: Mode(e.guards),
            before,
            after: Mode(e.mode_after),
            pre: SVector::from_element(f64::NAN),
            post: SVector::from_element(f64::NAN),
        });
    }
}

/// The smallest contact force of the tick that ended at `s`, attributed to
/// the mode the tick started in (or ended in, when it started in free flight).
fn note_force<const NX: usize, const NU: usize>(
    s: &StateSample<NX, NU>,
    start: Mode,
    log: &mut ContactForceLog,
) {
    if !s.min_contact_force.is_finite() {
        return;
    }
    let m = if start == Mode::FREE {
        Mode(s.mode)
    } else {
        start
    };
    let slot = &mut log.min_by_mode[m.0 as usize];
    *slot = slot.min(s.min_contact_force);
    if s.flags & flags::PULLED != 0 {
        log.pulled = true;
    }
}
