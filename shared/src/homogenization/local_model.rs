//! The local model (4.31): `z` flows with `A = D1 f`, `B = D2 f` of the
//! ante-event mode along its extended reference until `tau`, jumps once with
//! the conewise constant gain `G(tau, z(tau-))`, and flows with the
//! post-event mode's `A`, `B` afterwards. With a gain schedule the input is
//! `v = -K z` (B.4), (B.51); without, `v = 0` (open loop).

use super::EventGains;
use crate::control::GainSchedule;
use crate::hybrid::HybridModel;
use crate::model::MechanicalSystem;
use crate::reference::{
    ExtendedReference, SegmentKey, TRUNCATION_KEEP, TRUNCATION_MIN, failure_time,
};
use crate::sim::{DenseTrajectory, IntegrationError, Tolerances};
use nalgebra::SVector;

/// The positive homogenization of a reference.
pub struct LocalModel<'a, S, const NQ: usize, const NX: usize, const NC: usize, const NU: usize> {
    /// The hybrid system.
    pub model: &'a HybridModel<S, NQ, NX, NC, NU>,
    /// The extended reference.
    pub reference: &'a ExtendedReference<NX, NU>,
    /// Jump gains of every nominal event, in order.
    pub gains: &'a [EventGains<NX>],
    /// `v = -K z` when present.
    pub feedback: Option<&'a dyn GainSchedule<NX, NU>>,
}

/// A solution of the local model.
#[derive(Debug, Clone)]
pub struct LocalTrajectory<const NX: usize> {
    /// Flows between nominal events: segment `i` starts at `tau_i` (with
    /// `tau_0 = t0`) and is extended forward to `tf`, so `z̄^{sigma}` can be
    /// compared with a plant that has not jumped yet. (Not backward: the
    /// contact flow is strongly damped, so backward integration is ill-conditioned.)
    /// An extension whose linearization fails past its event (the tripod's
    /// free-flight quintic continued past `tau` reaches the Euler angles'
    /// singularity `beta = -pi/2` near `t = 1.62 s`) ends short of the
    /// failure, as the reference's extended segments do ([`TRUNCATION_KEEP`]).
    pub pieces: Vec<(SegmentKey, DenseTrajectory<NX>)>,
    /// `z(tau_i-)` and `z(tau_i+)`, with the selected sequence.
    pub jumps: Vec<(SVector<f64, NX>, SVector<f64, NX>, super::Selection)>,
    breaks: Vec<f64>,
}

impl<const NX: usize> LocalTrajectory<NX> {
    /// `z(t)` on the nominal time domain (jumps at every `tau_i`, right-continuous).
    pub fn z(&self, t: f64) -> SVector<f64, NX> {
        let i = self.breaks.iter().take_while(|&&tau| t >= tau).count();
        self.pieces[i].1.eval(t)
    }

    /// The extended `z̄` of segment `key` at `t`, if the trajectory has that
    /// segment and it has started by `t`.
    pub fn extended(&self, key: SegmentKey, t: f64) -> Option<SVector<f64, NX>> {
        self.pieces
            .iter()
            .find(|(k, p)| *k == key && p.interval().0 <= t && t <= p.interval().1)
            .map(|(_, p)| p.eval(t))
    }
}

impl<S, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>
    LocalModel<'_, S, NQ, NX, NC, NU>
where
    S: MechanicalSystem<NQ, NC, NU>,
{
    /// `zdot = (A - B K) z` (or `A z`) of segment `key`.
    pub fn rate(&self, key: SegmentKey, t: f64, z: &SVector<f64, NX>) -> SVector<f64, NX> {
        let alpha = self.reference.state(key, t);
        let lin = self
            .model
            .linearize(key.mode, &alpha, &self.reference.input(key, t));
        let v = match self.feedback.and_then(|f| f.gain(key, t, &alpha)) {
            Some(k) => -(k * z),
            None => SVector::zeros(),
        };
        lin.a * z + lin.b * v
    }

    /// Integrate from `z(t0) = z0` over the horizon.
    pub fn simulate(
        &self,
        z0: &SVector<f64, NX>,
        tol: Tolerances,
    ) -> Result<LocalTrajectory<NX>, IntegrationError> {
        let (t0, tf) = (self.reference.t0, self.reference.tf);
        let mut pieces = Vec::new();
        let mut jumps = Vec::new();
        let mut breaks = Vec::new();
        let mut key = SegmentKey {
            macro_index: 0,
            mode: self
                .reference
                .events
                .first()
                .map_or(crate::hybrid::Mode::FREE, |e| e.before),
        };
        let (mut t_start, mut z_start) = (t0, *z0);
        for (i, gains) in self.gains.iter().enumerate() {
            let mut f = |t: f64, z: &SVector<f64, NX>| self.rate(key, t, z);
            let piece = Self::continued_past(&mut f, (t_start, z_start), gains.tau, tf, tol)?;
            let z_pre = piece.eval(gains.tau);
            let (z_post, sel) = gains.jump(&z_pre);
            pieces.push((key, piece));
            jumps.push((z_pre, z_post, sel));
            breaks.push(gains.tau);
            key = SegmentKey {
                macro_index: (i + 1) as u32,
                mode: gains.after,
            };
            t_start = gains.tau;
            z_start = z_post;
        }
        let mut f = |t: f64, z: &SVector<f64, NX>| self.rate(key, t, z);
        let fwd = DenseTrajectory::integrate(&mut f, t_start, &z_start, tf, tol, STEP_MAX)?;
        pieces.push((key, fwd));
        Ok(LocalTrajectory {
            pieces,
            jumps,
            breaks,
        })
    }

    /// The piece of a segment from `(t_start, z_start)` through its event
    /// at `tau` (which it must reach) and continued to `tf`. A continuation
    /// whose flow fails ends short of the failure ([`TRUNCATION_KEEP`]). It
    /// may take at most [`CONTINUATION_DENSITY`] times the steps per second
    /// of the piece before `tau`: more means it is creeping towards a
    /// singularity, and the full step cap would be spent there (for the
    /// tripod, 200 000 steps, 95 % of the local model's cost).
    fn continued_past<F: crate::sim::Ode<NX>>(
        f: &mut F,
        (t_start, z_start): (f64, SVector<f64, NX>),
        tau: f64,
        tf: f64,
        tol: Tolerances,
    ) -> Result<DenseTrajectory<NX>, IntegrationError> {
        let before = DenseTrajectory::integrate(f, t_start, &z_start, tau, tol, STEP_MAX)?;
        if tf <= tau {
            return Ok(before);
        }
        let z_tau = before.eval(tau);
        let density = before.step_count() as f64 / (tau - t_start).max(STEP_MAX);
        let budget = (CONTINUATION_DENSITY * density * (tf - tau)).ceil() as u64 + 1000;
        let after =
            match DenseTrajectory::integrate_capped(f, tau, &z_tau, tf, tol, STEP_MAX, budget) {
                Err(e) if failure_time(&e) - tau > TRUNCATION_MIN => {
                    let end = tau + TRUNCATION_KEEP * (failure_time(&e) - tau);
                    DenseTrajectory::integrate(f, tau, &z_tau, end, tol, STEP_MAX)?
                }
                result => result?,
            };
        Ok(DenseTrajectory::join(before, after))
    }
}

/// The local model's largest step [s].
const STEP_MAX: f64 = 0.01;

/// How many times the step density of the piece before its event a
/// continuation past the event may use before it counts as failing.
pub const CONTINUATION_DENSITY: f64 = 20.0;
