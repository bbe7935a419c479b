//! Jump gains of one nominal event.

use crate::hybrid::{HybridModel, Mode, ModeSequence, mode_sequences};
use crate::model::MechanicalSystem;
use crate::reference::{ExtendedReference, SegmentKey};
use nalgebra::{SMatrix, SVector};

/// Why the positive homogenization does not exist.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HomogenizationError {
    /// Assumption 3.1 fails: a guard is hit tangentially.
    #[error(
        "guard {guard} ({name}) is not transversal at t = {t:.6} s in mode {mode}: gamma_dot = {gamma_dot:.3e} (Assumption 3.1 requires |gamma_dot| > {tol:.1e})"
    )]
    NotTransversal {
        /// Guard index (1-based, as in the thesis).
        guard: usize,
        /// The contact's name.
        name: &'static str,
        /// Mode label.
        mode: String,
        /// Event time.
        t: f64,
        /// `D1 gamma . f + D2 gamma`.
        gamma_dot: f64,
        /// The threshold.
        tol: f64,
    },
}

/// An individual jump gain `sigma_k <- sigma_{k-1} G(tau)` (4.46)/(B.25) and
/// the a-vector of its guard (4.39).
#[derive(Debug, Clone, PartialEq)]
pub struct IndividualGain<const NX: usize> {
    /// `sigma_{k-1}`.
    pub from: Mode,
    /// The guard that closes (0-based).
    pub guard: usize,
    /// `sigma_k = sigma_{k-1} + s`.
    pub to: Mode,
    /// The gain.
    pub gain: SMatrix<f64, NX, NX>,
    /// `gamma_dot = D1 gamma . f^{k-1}` (the guards do not depend on time).
    pub gamma_dot: f64,
    /// `a = -D1 gamma / gamma_dot`: the predicted event time shift is `eps a^T z` (4.38)-(4.39).
    pub a: SVector<f64, NX>,
}

/// The constant jump gain of one full mode sequence (4.49).
#[derive(Debug, Clone, PartialEq)]
pub struct SequenceGain<const NX: usize> {
    /// `sigma_0 -> sigma_1 -> ... -> sigma_c`.
    pub sequence: ModeSequence,
    /// `G = G_c ... G_2 G_1`.
    pub gain: SMatrix<f64, NX, NX>,
}

/// Which cone a pre-event state falls in, and the predicted event times.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Selection {
    /// Index into [`EventGains::sequences`].
    pub sequence: usize,
    /// True when a first-event comparison was tied (the state lies on a cone
    /// boundary); the lowest guard index was taken.
    pub tie: bool,
    /// `Delta_1`: the first event is predicted at `tau + eps Delta_1` (4.36), (B.21).
    pub first_shift: f64,
    /// `Delta_c`: the event completing the nominal event is predicted at `tau + eps Delta_c`.
    pub completion_shift: f64,
    /// The gap between the second and the first `a^T z` of the first step
    /// (4.41): how far `z` is from the nearest cone boundary, in predicted
    /// event time per unit `eps` [s]; `+inf` for an event of one guard.
    pub margin: f64,
    /// The smallest such gap over every step with a choice (`c - 1` steps):
    /// small when a later sub-event is nearly simultaneous.
    pub min_margin: f64,
}

/// The jump shaping conditions (4.41)-(4.43) of one mode sequence, for any
/// number of guards: the sequence is selected when `n^T z(tau-) <= 0` for
/// every normal `n`. Step `k` of the sequence closes guard `s_k` before each
/// other open guard `s'`, which (4.41) predicts when
/// `(a^{sigma_{k-1}+s_k <- sigma_{k-1}} - a^{sigma_{k-1}+s' <- sigma_{k-1}})^T
/// G_{k-1} ... G_1 z <= 0`, so the normal is that difference mapped back
/// through the individual gains of the earlier steps. A sequence of `c`
/// guards has `c (c - 1) / 2` normals; for two guards the one normal of
/// `11<-01<-00` is (4.42)/(5.21).
#[derive(Debug, Clone, PartialEq)]
pub struct ShapingCone<const NX: usize> {
    /// Index into [`EventGains::sequences`].
    pub sequence: usize,
    /// The normals, step by step, each step's in increasing order of `s'`.
    pub normals: Vec<SVector<f64, NX>>,
}

/// All jump gains of one nominal event `i`.
#[derive(Debug, Clone, PartialEq)]
pub struct EventGains<const NX: usize> {
    /// Nominal event time.
    pub tau: f64,
    /// `sigma_0`.
    pub before: Mode,
    /// `sigma_c`.
    pub after: Mode,
    /// Number of guards of the model.
    pub guards: usize,
    /// Every individual gain of the lattice between `before` and `after`.
    pub individual: Vec<IndividualGain<NX>>,
    /// The `c!` sequence gains, in lexicographic order of the guards closed.
    pub sequences: Vec<SequenceGain<NX>>,
}

/// Relative threshold of the transversality check (Assumption 3.1).
pub const TRANSVERSALITY_TOL: f64 = 1e-8;

impl<const NX: usize> EventGains<NX> {
    /// Compute the gains of nominal event `event` (1-based) of `reference`.
    ///
    /// Intermediate modes flow with the ante-event input at `tau` (B.28); the
    /// final mode uses the post-event input `mu(tau+)`.
    pub fn compute<S, const NQ: usize, const NC: usize, const NU: usize>(
        model: &HybridModel<S, NQ, NX, NC, NU>,
        reference: &ExtendedReference<NX, NU>,
        event: usize,
    ) -> Result<Self, HomogenizationError>
    where
        S: MechanicalSystem<NQ, NC, NU>,
    {
        let ev = reference.events[event - 1];
        let tau = ev.tau;
        let ante = reference.input(
            SegmentKey {
                macro_index: (event - 1) as u32,
                mode: ev.before,
            },
            tau,
        );
        let post = reference.input(
            SegmentKey {
                macro_index: event as u32,
                mode: ev.after,
            },
            tau,
        );
        let pre_state = reference.pre_event(event);
        let names = model.system.contact_names();
        // Reference point and vector field of every mode of the lattice (Assumption 4.1).
        let point = |mode: Mode| {
            if mode == ev.before {
                pre_state
            } else {
                model.jump_map(mode, &pre_state)
            }
        };
        let field = |mode: Mode, x: &SVector<f64, NX>| {
            model.vector_field(mode, x, if mode == ev.after { &post } else { &ante })
        };

        let mut individual = Vec::new();
        for from in ev.before.lattice(ev.after).filter(|m| *m != ev.after) {
            let x_from = point(from);
            let f_from = field(from, &x_from);
            for guard in (0..NC).filter(|&i| ev.guards().is_closed(i) && !from.is_closed(i)) {
                let to = from.union(Mode::guard(guard));
                let d_gamma = model.guard_gradient(guard, &x_from);
                let gamma_dot = d_gamma.dot(&f_from);
                let scale = d_gamma.norm() * f_from.norm();
                if gamma_dot.is_nan() || gamma_dot.abs() <= TRANSVERSALITY_TOL * scale.max(1e-300) {
                    return Err(HomogenizationError::NotTransversal {
                        guard: guard + 1,
                        name: names[guard],
                        mode: from.label(NC),
                        t: tau,
                        gamma_dot,
                        tol: TRANSVERSALITY_TOL * scale,
                    });
                }
                let x_to = model.jump_map(to, &x_from);
                let f_to = field(to, &x_to);
                let dg = model.jump_jacobian(to, &x_from);
                let g_dot = dg * f_from; // D2 g = 0
                let gain = (f_to - g_dot) * d_gamma.transpose() / gamma_dot + dg;
                individual.push(IndividualGain {
                    from,
                    guard,
                    to,
                    gain,
                    gamma_dot,
                    a: -d_gamma / gamma_dot,
                });
            }
        }
        let c = ev.guards().count() as usize;
        let sequences = mode_sequences(c)
            .into_iter()
            .map(|local| {
                // Map the sequence over the event's own guards onto the model's guard indices.
                let idx: Vec<usize> = (0..NC).filter(|&i| ev.guards().is_closed(i)).collect();
                let modes: Vec<Mode> = local
                    .0
                    .iter()
                    .map(|m| {
                        (0..c)
                            .filter(|&b| m.is_closed(b))
                            .fold(ev.before, |acc, b| acc.union(Mode::guard(idx[b])))
                    })
                    .collect();
                let gain = modes
                    .windows(2)
                    .fold(SMatrix::<f64, NX, NX>::identity(), |acc, w| {
                        let g = individual
                            .iter()
                            .find(|g| g.from == w[0] && g.to == w[1])
                            .expect("lattice gain");
                        g.gain * acc
                    });
                SequenceGain {
                    sequence: ModeSequence(modes),
                    gain,
                }
            })
            .collect();
        Ok(Self {
            tau,
            before: ev.before,
            after: ev.after,
            guards: NC,
            individual,
            sequences,
        })
    }

    /// True when every step of the lattice between `before` and `after` has
    /// exactly one individual gain and every one of the `c!` sequences is
    /// present, so [`EventGains::select`] and [`EventGains::jump`] cannot fail
    /// (checked on data read from a Bundle file).
    pub fn is_complete(&self) -> bool {
        let guards = Mode(self.after.0 & !self.before.0);
        if self.guards > 32
            || !self.before.is_subset_of(self.after)
            || self.before == self.after
            || u64::from(self.after.0) >> self.guards != 0
        {
            return false;
        }
        let c = guards.count() as usize;
        for from in self.before.lattice(self.after).filter(|m| *m != self.after) {
            for guard in (0..self.guards).filter(|&i| guards.is_closed(i) && !from.is_closed(i)) {
                let n = self
                    .individual
                    .iter()
                    .filter(|g| {
                        g.from == from && g.guard == guard && g.to == from.union(Mode::guard(guard))
                    })
                    .count();
                if n != 1 {
                    return false;
                }
            }
        }
        let factorial: usize = (1..=c).product();
        self.sequences.len() == factorial
            && self.sequences.iter().enumerate().all(|(i, s)| {
                let m = &s.sequence.0;
                m.len() == c + 1
                    && m[0] == self.before
                    && m[c] == self.after
                    && m.windows(2)
                        .all(|w| w[0].is_subset_of(w[1]) && w[1].count() == w[0].count() + 1)
                    && self.sequences[..i].iter().all(|o| o.sequence != s.sequence)
            })
    }

    fn step(&self, from: Mode, guard: usize) -> &IndividualGain<NX> {
        self.individual
            .iter()
            .find(|g| g.from == from && g.guard == guard)
            .expect("gain of the lattice")
    }

    /// The guards that take part in the event, in index order.
    fn event_guards(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.guards).filter(|&i| self.after.is_closed(i) && !self.before.is_closed(i))
    }

    /// The cone of `z = z(tau-)`: iterate (4.41), taking at each step the open
    /// guard with the earliest predicted event `a^T z`, and propagating `z`
    /// through the individual gain of that step. Ties go to the lowest guard index.
    pub fn select(&self, z: &SVector<f64, NX>) -> Selection {
        let mut mode = self.before;
        let mut zk = *z;
        let mut tie = false;
        let (mut first_shift, mut completion_shift) = (f64::NAN, f64::NAN);
        let (mut margin, mut min_margin) = (f64::INFINITY, f64::INFINITY);
        let mut closed = [Mode::FREE; 33];
        let mut steps = 0;
        while mode != self.after {
            // The earliest predicted event and the runner-up's a^T z.
            let mut best: Option<(usize, f64)> = None;
            let mut second = f64::INFINITY;
            for guard in self.event_guards().filter(|&i| !mode.is_closed(i)) {
                let delta = self.step(mode, guard).a.dot(&zk);
                match best {
                    None => best = Some((guard, delta)),
                    Some((_, d)) if delta < d && !tied(d, delta) => {
                        second = d;
                        best = Some((guard, delta));
                    }
                    Some(_) => second = second.min(delta),
                }
            }
            let (guard, delta) = best.expect("an open guard remains");
            if second.is_finite() {
                tie |= tied(delta, second);
                let gap = (second - delta).abs();
                if steps == 0 {
                    margin = gap;
                }
                min_margin = min_margin.min(gap);
            }
            if steps == 0 {
                first_shift = delta;
            }
            completion_shift = delta;
            zk = self.step(mode, guard).gain * zk;
            mode = mode.union(Mode::guard(guard));
            closed[steps] = mode;
            steps += 1;
        }
        let sequence = self
            .sequences
            .iter()
            .position(|s| s.sequence.0[1..] == closed[..steps])
            .expect("the selected path is one of the sequences");
        Selection {
            sequence,
            tie,
            first_shift,
            completion_shift,
            margin,
            min_margin,
        }
    }

    /// The conewise constant jump `z(tau+) = G(tau, z(tau-)) z(tau-)` (4.31), (4.33).
    pub fn jump(&self, z: &SVector<f64, NX>) -> (SVector<f64, NX>, Selection) {
        let s = self.select(z);
        (self.sequences[s.sequence].gain * z, s)
    }

    /// The a-vector of the first step `sigma_0 + s <- sigma_0` for guard `guard`.
    pub fn first_a(&self, guard: usize) -> SVector<f64, NX> {
        self.step(self.before, guard).a
    }

    /// The jump shaping conditions of every sequence (4.41)-(4.43), in the
    /// order of [`EventGains::sequences`]. Together the cones cover the
    /// whole space of `z(tau-)`, and [`EventGains::select`] picks the
    /// sequence whose cone holds `z` (up to ties on the boundaries).
    pub fn shaping_cones(&self) -> Vec<ShapingCone<NX>> {
        self.sequences
            .iter()
            .enumerate()
            .map(|(index, s)| {
                let mut back = SMatrix::<f64, NX, NX>::identity();
                let mut normals = Vec::new();
                for w in s.sequence.0.windows(2) {
                    let (from, to) = (w[0], w[1]);
                    let chosen = self.step(from, Mode(to.0 & !from.0).0.trailing_zeros() as usize);
                    for other in self.event_guards().filter(|&i| !to.is_closed(i)) {
                        normals.push(back.transpose() * (chosen.a - self.step(from, other).a));
                    }
                    back = chosen.gain * back;
                }
                ShapingCone {
                    sequence: index,
                    normals,
                }
            })
            .collect()
    }

    /// For two guards, the one shaping normal of (4.42)/(5.21):
    /// `(a^{01<-00} - a^{10<-00})^T z <= 0` selects `11<-01<-00` (the first
    /// of [`EventGains::shaping_cones`]; the other sequence's is its negative).
    pub fn shaping(&self) -> Option<SVector<f64, NX>> {
        (self.event_guards().count() == 2).then(|| self.shaping_cones()[0].normals[0])
    }
}

/// Two predicted event times equal to 12 digits: a cone boundary.
fn tied(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * (a.abs() + b.abs()).max(1e-300)
}
