//! The closed-loop local model advanced tick by tick with the Bundle's
//! transition matrices: `z_{k+1} = Phi_b (G (Phi_a z_k + Gamma_a v_k)) + Gamma_b v_k`,
//! `v_k = -K(t_k) z_k` held over the tick (the jump `G` only in the tick
//! that contains a nominal event).
//!
//! One refinement for sampled control: when `tau` falls exactly on a tick
//! `t_K`, the controller's law at `t_K` depends on whether the perturbed
//! plant has initiated or completed the event by then, i.e. on the signs of
//! the predicted shifts `Delta_1`, `Delta_c` of the first and completing
//! events (4.36). The local model applies the same law at `t_K`: the
//! post-event feedback if `Delta_c <= 0`, the pre-event feedback on
//! `z(tau-)` if `Delta_1 > 0`, and otherwise the unspecified-mode law
//! ((3.18): none; (3.19): the held feedback). Without this the sampled plant
//! and the local model would differ by one tick of feedback, a first-order
//! effect of size `O(h)`.

use nalgebra::SVector;
use refspread::bundle::LoadedBundle;
use refspread::hybrid::Mode;
use refspread::reference::SegmentKey;
use refspread::scenario::UnspecifiedStrategy;

/// `eps z` of the positive homogenization, in absolute units (scaled by eps).
pub struct LocalModelRunner<'b, const NX: usize, const NU: usize> {
    bundle: &'b LoadedBundle<NX, NU>,
    strategy: UnspecifiedStrategy,
    z: SVector<f64, NX>,
    tick: Option<u64>,
    jumped: usize,
    /// The input of the tick that starts exactly at a nominal event.
    boundary_input: Option<(u64, SVector<f64, NU>)>,
}

impl<'b, const NX: usize, const NU: usize> LocalModelRunner<'b, NX, NU> {
    /// Not yet initialized.
    pub fn new(bundle: &'b LoadedBundle<NX, NU>, strategy: UnspecifiedStrategy) -> Self {
        Self {
            bundle,
            strategy,
            z: SVector::zeros(),
            tick: None,
            jumped: 0,
            boundary_input: None,
        }
    }

    /// Forget the state: the next [`LocalModelRunner::advance_to`] starts from the given error.
    pub fn reset(&mut self) {
        self.tick = None;
    }

    /// Nominal events the local model has jumped through.
    pub fn events_jumped(&self) -> usize {
        self.jumped
    }

    fn segment_of(&self, jumped: usize) -> usize {
        let ev = self.bundle.events();
        let mode = if jumped == 0 {
            ev.first().map_or(Mode::FREE, |e| e.before)
        } else {
            ev[jumped - 1].after
        };
        self.bundle
            .segment(SegmentKey {
                macro_index: jumped as u32,
                mode,
            })
            .expect("local-model segment")
    }

    fn feedback(&self, jumped: usize, k: u64, z: &SVector<f64, NX>) -> SVector<f64, NU> {
        self.bundle
            .gain(self.segment_of(jumped), k)
            .map_or(SVector::zeros(), |g| -(g * z))
    }

    fn step(&mut self, k: u64) {
        let v = match self.boundary_input {
            Some((tick, v)) if tick == k => v,
            _ => self.feedback(self.jumped, k, &self.z),
        };
        let t = self.bundle.local_tick(k);
        let mut z = t.a.phi * self.z + t.a.gamma * v;
        if let Some(e) = t.event {
            let before = self.jumped;
            let (post, sel) = self.bundle.jump_gains(e).jump(&z);
            if (self.bundle.events()[e - 1].tau - self.bundle.tick_time(k + 1)).abs() <= 1e-12 {
                let next = k + 1;
                let v_next = if sel.completion_shift <= 0.0 {
                    self.feedback(e, next, &post)
                } else if sel.first_shift > 0.0 {
                    self.feedback(before, next, &z)
                } else {
                    match self.strategy {
                        UnspecifiedStrategy::Feedforward => SVector::zeros(),
                        UnspecifiedStrategy::HoldFeedback => v,
                    }
                };
                self.boundary_input = Some((next, v_next));
            }
            z = post;
            self.jumped = e;
        }
        self.z = t.b.phi * z + t.b.gamma * v;
    }

    /// Advance to tick `k` (initializing from `error` the first time) and return `eps z(t_k)`.
    pub fn advance_to(&mut self, k: u64, error: &SVector<f64, NX>) -> SVector<f64, NX> {
        match self.tick {
            None => {
                self.z = *error;
                let t = self.bundle.tick_time(k);
                self.jumped = self
                    .bundle
                    .events()
                    .iter()
                    .take_while(|e| e.tau <= t)
                    .count();
                self.tick = Some(k);
            }
            Some(mut j) => {
                while j < k {
                    self.step(j);
                    j += 1;
                }
                self.tick = Some(k);
            }
        }
        self.z
    }
}
