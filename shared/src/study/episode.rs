//! One episode of the plant under the RS law applied continuously, sampled
//! at chosen times with the mode-matched error `e_R` and the Euclidean error.

use crate::control::RsLaw;
use crate::hybrid::Mode;
use crate::model::MechanicalSystem;
use crate::reference::{ExtendedReference, SegmentKey};
use crate::sim::{
    ContactForceLog, Event, EventSimulator, HybridState, InputLaw, Observer, SimError,
};
use nalgebra::SVector;

/// The plant at one sample time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample<const NX: usize, const NU: usize> {
    /// Time.
    pub t: f64,
    /// State.
    pub x: SVector<f64, NX>,
    /// Mode.
    pub mode: Mode,
    /// The reference segment the state is compared with (mode-matched).
    pub key: SegmentKey,
    /// `e_R = x - alphabar(t, key)`.
    pub e_r: SVector<f64, NX>,
    /// `e_C = x - alpha(t)` (3.2).
    pub e_euclid: SVector<f64, NX>,
    /// The input applied at `t`.
    pub u: SVector<f64, NU>,
    /// True while the nominal event is initiated but not completed.
    pub unspecified: bool,
}

/// What an episode produced.
#[derive(Debug, Clone)]
pub struct Episode<const NX: usize, const NU: usize> {
    /// One sample per requested time.
    pub samples: Vec<Sample<NX, NU>>,
    /// Every event, in time order.
    pub events: Vec<Event<NX>>,
    /// Contact forces of closed contacts.
    pub forces: ContactForceLog,
    /// Why the episode stopped before the last sample time, if it did.
    pub stopped: Option<SimError>,
}

struct Collect<const NX: usize>(Vec<Event<NX>>);
impl<const NX: usize> Observer<NX> for Collect<NX> {
    fn on_event(&mut self, e: &Event<NX>) {
        self.0.push(*e);
    }
}

/// Simulate from `x0` at `reference.t0` under `law`, sampling at `times`
/// (increasing). An episode that leaves the model's validity domain keeps
/// its samples and events up to that point and says why it stopped.
pub fn run_episode<S, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    sim: &mut EventSimulator<S, NQ, NX, NC, NU>,
    reference: &ExtendedReference<NX, NU>,
    law: &mut RsLaw<'_, NX, NU>,
    x0: &SVector<f64, NX>,
    times: &[f64],
) -> Episode<NX, NU>
where
    S: MechanicalSystem<NQ, NC, NU>,
{
    let mode0 = reference.events.first().map_or(Mode::FREE, |e| e.before);
    let mut state = HybridState {
        t: reference.t0,
        x: *x0,
        mode: mode0,
    };
    let mut events = Collect(Vec::new());
    let mut samples = Vec::with_capacity(times.len());
    let mut stopped = None;
    for &t in times {
        if let Err(e) = sim.advance(&mut state, t, law, &mut events) {
            stopped = Some(e);
            break;
        }
        let phase = law.clock().phase();
        let key = phase.reporting_key();
        let alpha_bar = reference.segment(key).map(|s| s.state(t));
        samples.push(Sample {
            t,
            x: state.x,
            mode: state.mode,
            key,
            e_r: alpha_bar.map_or(SVector::from_element(f64::NAN), |a| state.x - a),
            e_euclid: state.x - reference.nominal_state(t),
            u: law.input(t, &state.x, state.mode),
            unspecified: !law.clock().measurable(),
        });
    }
    Episode {
        samples,
        events: events.0,
        forces: sim.forces.clone(),
        stopped,
    }
}
