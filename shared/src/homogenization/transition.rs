//! State-transition matrices of the local model's flow over one interval
//! `[a, b]`: `z(b) = Phi z(a) + Gamma v` for an input `v` held constant on
//! the interval (zero-order hold), with `d/dt [Phi, Gamma] = A [Phi, Gamma] + [0, B]`.
//!
//! Integrated with the classical 4th-order Runge-Kutta method on `m` equal
//! substeps, `A(t)`, `B(t)` evaluated by automatic differentiation at the
//! substep nodes. The error per substep is about `(h |A|)^5 / 120`; with
//! substeps of at most 0.5 ms and `|A|` about 100 1/s in contact this is
//! about `3e-9` relative per substep (the Bundle test checks the per-tick
//! model against the continuous one to `1e-7` over the whole horizon).

use crate::hybrid::HybridModel;
use crate::model::MechanicalSystem;
use crate::reference::{ExtendedReference, SegmentKey};
use nalgebra::SMatrix;

/// `Phi` and `Gamma` of one interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickTransition<const NX: usize, const NU: usize> {
    /// `Phi(b, a)`.
    pub phi: SMatrix<f64, NX, NX>,
    /// `int_a^b Phi(b, s) B(s) ds`.
    pub gamma: SMatrix<f64, NX, NU>,
}

impl<const NX: usize, const NU: usize> TickTransition<NX, NU> {
    /// No flow (an empty interval).
    pub fn identity() -> Self {
        Self {
            phi: SMatrix::identity(),
            gamma: SMatrix::zeros(),
        }
    }
}

/// Largest RK4 substep [s].
pub const MAX_SUBSTEP: f64 = 5e-4;

/// `Phi`, `Gamma` of segment `key` over `[a, b]`.
pub fn transition<S, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    model: &HybridModel<S, NQ, NX, NC, NU>,
    reference: &ExtendedReference<NX, NU>,
    key: SegmentKey,
    a: f64,
    b: f64,
) -> TickTransition<NX, NU>
where
    S: MechanicalSystem<NQ, NC, NU>,
{
    if b <= a {
        return TickTransition::identity();
    }
    let m = ((b - a) / MAX_SUBSTEP).ceil().max(1.0) as usize;
    let h = (b - a) / m as f64;
    let lin = |t: f64| {
        let l = model.linearize(key.mode, &reference.state(key, t), &reference.input(key, t));
        (l.a, l.b)
    };
    let mut phi = SMatrix::<f64, NX, NX>::identity();
    let mut gamma = SMatrix::<f64, NX, NU>::zeros();
    let mut left = lin(a);
    for j in 0..m {
        let t = a + j as f64 * h;
        let mid = lin(t + 0.5 * h);
        let right = lin(if j + 1 == m { b } else { t + h });
        rk4_substep(&mut phi, &mut gamma, [&left, &mid, &right], h);
        left = right;
    }
    TickTransition { phi, gamma }
}

/// One classical RK4 substep of length `h` for `Phi' = A Phi` and
/// `Gamma' = A Gamma + B`, with `(A, B)` at the substep's start, middle and end.
fn rk4_substep<const NX: usize, const NU: usize>(
    phi: &mut SMatrix<f64, NX, NX>,
    gamma: &mut SMatrix<f64, NX, NU>,
    [(a0, b0), (a1, b1), (a2, b2)]: [&(SMatrix<f64, NX, NX>, SMatrix<f64, NX, NU>); 3],
    h: f64,
) {
    let k1p = a0 * *phi;
    let k1g = a0 * *gamma + b0;
    let k2p = a1 * (*phi + k1p * (0.5 * h));
    let k2g = a1 * (*gamma + k1g * (0.5 * h)) + b1;
    let k3p = a1 * (*phi + k2p * (0.5 * h));
    let k3g = a1 * (*gamma + k2g * (0.5 * h)) + b1;
    let k4p = a2 * (*phi + k3p * h);
    let k4g = a2 * (*gamma + k3g * h) + b2;
    *phi += (k1p + (k2p + k3p) * 2.0 + k4p) * (h / 6.0);
    *gamma += (k1g + (k2g + k3g) * 2.0 + k4g) * (h / 6.0);
}

/// Transitions of segment `key` over consecutive intervals `[t_j, t_{j+1}]` of `grid`.
pub fn tick_transitions<S, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    model: &HybridModel<S, NQ, NX, NC, NU>,
    reference: &ExtendedReference<NX, NU>,
    key: SegmentKey,
    grid: &[f64],
) -> Vec<TickTransition<NX, NU>>
where
    S: MechanicalSystem<NQ, NC, NU>,
{
    grid.windows(2)
        .map(|w| transition(model, reference, key, w[0], w[1]))
        .collect()
}

/// Transitions of segment `key` over the `n` consecutive intervals
/// `[a + k h, a + (k+1) h]`, sharing the linearization nodes of adjacent
/// intervals. The first and second halves of the ticks are integrated on
/// two threads (the machines have two cores); the node between them is
/// evaluated by both, so the result does not depend on the split.
pub fn grid_transitions<S, const NQ: usize, const NX: usize, const NC: usize, const NU: usize>(
    model: &HybridModel<S, NQ, NX, NC, NU>,
    reference: &ExtendedReference<NX, NU>,
    key: SegmentKey,
    a: f64,
    h: f64,
    n: usize,
) -> Vec<TickTransition<NX, NU>>
where
    S: MechanicalSystem<NQ, NC, NU>,
{
    if n == 0 {
        return Vec::new();
    }
    let m = (h / MAX_SUBSTEP).ceil().max(1.0) as usize;
    let node_time =
        |j: usize| a + (j / (2 * m)) as f64 * h + (j % (2 * m)) as f64 * h / (2 * m) as f64;
    let lin = |j: usize| {
        let t = node_time(j);
        let l = model.linearize(key.mode, &reference.state(key, t), &reference.input(key, t));
        (l.a, l.b)
    };
    let hs = h / m as f64;
    let ticks = |ticks: std::ops::Range<usize>| {
        let first = 2 * m * ticks.start;
        let nodes: Vec<_> = (first..=2 * m * ticks.end).map(lin).collect();
        ticks
            .map(|k| {
                let mut phi = SMatrix::<f64, NX, NX>::identity();
                let mut gamma = SMatrix::<f64, NX, NU>::zeros();
                for j in 0..m {
                    let base = 2 * m * k + 2 * j - first;
                    let nodes = [&nodes[base], &nodes[base + 1], &nodes[base + 2]];
                    rk4_substep(&mut phi, &mut gamma, nodes, hs);
                }
                TickTransition { phi, gamma }
            })
            .collect::<Vec<_>>()
    };
    let half = n / 2;
    let (mut first, second) = std::thread::scope(|s| {
        let second = s.spawn(|| ticks(half..n));
        (ticks(0..half), second.join().expect("transition thread"))
    });
    first.extend(second);
    first
}
