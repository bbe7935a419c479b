//! Tests of the gain design and the certificate on the plank-block.

use super::*;
use crate::control::{GainSchedule, RsLaw};
use crate::homogenization::TickTransition;
use crate::scenario::{Case, Scenario};
use crate::sim::{EventSimulator, SimOptions};
use crate::study::{PlankBlockSetup, run_episode};
use nalgebra::{DMatrix, SMatrix};
use std::sync::OnceLock;

/// The thesis scenario with the same `(kp, kd)` in free motion and contact.
fn thesis(kp: f64, kd: f64) -> PlankBlockSetup {
    let mut sc = Scenario::builtin("thesis").unwrap();
    sc.control.free.kp = kp;
    sc.control.free.kd = kd;
    sc.control.contact.kp = kp;
    sc.control.contact.kd = kd;
    PlankBlockSetup::new(&sc).unwrap()
}

/// The K = 40 setup and the default continuous design on it, computed once.
fn designed() -> &'static (PlankBlockSetup, GainTable<8, 3>) {
    static D: OnceLock<(PlankBlockSetup, GainTable<8, 3>)> = OnceLock::new();
    D.get_or_init(|| {
        let s = thesis(40.0, 40.0);
        let t = design_table(&s, "thesis", &Weights::defaults(&s.reference), None).unwrap();
        (s, t)
    })
}

/// The default design for control sampled at 1 kHz on the K = 40 setup.
fn designed_1khz() -> &'static GainTable<8, 3> {
    static D: OnceLock<GainTable<8, 3>> = OnceLock::new();
    D.get_or_init(|| {
        let s = &designed().0;
        design_table(s, "thesis", &Weights::defaults(&s.reference), Some(1000.0)).unwrap()
    })
}

/// `exp(m)` by scaling and squaring of the Taylor series (to rounding).
fn expm(m: &DMatrix<f64>) -> DMatrix<f64> {
    let norm = m.abs().row_sum().max();
    let squarings = (norm / 0.25).log2().ceil().max(0.0) as i32;
    let a = m / 2f64.powi(squarings);
    let id = DMatrix::<f64>::identity(m.nrows(), m.ncols());
    let (mut sum, mut term) = (id.clone(), id);
    for j in 1..=24 {
        term = &term * &a / j as f64;
        sum += &term;
    }
    for _ in 0..squarings {
        sum = &sum * &sum;
    }
    sum
}

/// The largest relative difference between `riccati_backward` (RK4, the
/// design's knots and steps) with the frozen `(A, B)` over `[0, span]` and
/// the exact solution: with the Hamiltonian `H = [[A, -S], [-Q, -A^T]]`,
/// `S = B R^-1 B^T`, one knot interval back `[X; Y] = exp(-H h) [I; P(t + h)]`
/// and `P(t) = Y X^-1`.
///
/// `S` (~7e7: `R^-1 ~ c_u^2`) and `Q` (~0.3) differ by eight orders, so `H`
/// is first balanced by `T = diag(I, c I)`, `c = sqrt(|Q| / |S|)`: the similar
/// `T^-1 H T = [[A, -c S], [-Q / c, -A^T]]` has both off-diagonal blocks
/// ~ `sqrt(|Q| |S|)` and propagates `P / c`. Unbalanced, `|H h| ~ 1e5` takes
/// 19 squarings whose rounding, amplified by the Hamiltonian's unstable
/// half, overflows `Y X^-1`.
fn riccati_vs_exponential(
    a: &SMatrix<f64, 8, 8>,
    b: &SMatrix<f64, 8, 3>,
    q: &SMatrix<f64, 8, 8>,
    r_inv: &SMatrix<f64, 3, 3>,
    p_end: &SMatrix<f64, 8, 8>,
    span: f64,
) -> f64 {
    let (times, p) = riccati_backward(
        |_| (*a, *b),
        q,
        r_inv,
        0.0,
        span,
        p_end,
        riccati::KNOT_STEP,
        riccati::SUBSTEPS,
    );
    let d = |m: &SMatrix<f64, 8, 8>| DMatrix::from_column_slice(8, 8, m.as_slice());
    let sm = b * r_inv * b.transpose();
    let c = (q.amax() / sm.amax()).sqrt();
    let mut h = DMatrix::<f64>::zeros(16, 16);
    h.view_mut((0, 0), (8, 8)).copy_from(&d(a));
    h.view_mut((0, 8), (8, 8)).copy_from(&(-d(&sm) * c));
    h.view_mut((8, 0), (8, 8)).copy_from(&(-d(q) / c));
    h.view_mut((8, 8), (8, 8)).copy_from(&-d(&a.transpose()));
    let mut exact = d(p_end) / c;
    let mut worst = 0.0f64;
    for k in (0..times.len() - 1).rev() {
        let phi = expm(&(&h * -(times[k + 1] - times[k])));
        let x = phi.view((0, 0), (8, 8)) + phi.view((0, 8), (8, 8)) * &exact;
        let y = phi.view((8, 0), (8, 8)) + phi.view((8, 8), (8, 8)) * &exact;
        exact = y * x.try_inverse().unwrap();
        let diff = (d(&p[k]) - &exact * c).amax() / (&exact * c).amax();
        assert!(diff.is_finite(), "knot {k}: {diff}");
        worst = worst.max(diff);
    }
    worst
}

#[test]
fn riccati_agrees_with_the_hamiltonian_exponential() {
    // Frozen coefficients make the Riccati equation exactly solvable. Each
    // segment in the design's own regime: its mode's linearization (at the
    // segment's start) on its coordinates, and its terminal condition (the
    // post segment from Q_f on the reduced coordinates of mode 11, the
    // ante segment from the jump bound P(tau-)).
    let (s, table) = designed();
    let w = Weights::defaults(&s.reference);
    let tau = s.jump_gains.tau;
    let mut worst = 0.0f64;
    for (seg, from, p_end) in [
        (
            &table.segments[0],
            s.reference.t0,
            table.segments[0].p_at(tau),
        ),
        (&table.segments[1], tau, w.qf_matrix()),
    ] {
        let key = seg.key;
        let alpha = s.reference.state(key, from);
        let hand = s.gains.gain(key, from, &alpha).unwrap();
        let c = Coordinates::of(&s.model, key.mode, &alpha, &hand);
        let pi = c.projector;
        let l = s
            .model
            .linearize(key.mode, &alpha, &s.reference.input(key, from));
        let diff = riccati_vs_exponential(
            &(pi * l.a * pi),
            &(pi * l.b),
            &(pi * w.q_matrix() * pi),
            &c.input_weight_inverse(&w.r),
            &(pi * p_end * pi),
            1.0,
        );
        eprintln!(
            "segment {}: Riccati RK4 vs exp(H h), max relative difference {diff:.2e}",
            key.mode.label(2)
        );
        worst = worst.max(diff);
    }
    assert!(worst < 1e-8, "{worst:e}");
}

#[test]
fn designed_gains_satisfy_the_jump_condition_in_every_cone_and_are_certified() {
    let (s, continuous) = designed();
    for table in [continuous, designed_1khz()] {
        let c = certify_setup(s, Some(table));
        eprintln!("{c:#?}");
        assert_eq!(c.rate_hz, table.rate_hz);
        assert_eq!(c.jump.len(), 2);
        for j in &c.jump {
            assert!(j.margin <= certificate::JUMP_TOL, "{j:?}");
        }
        for f in &c.flow {
            assert!(f.margin < 0.0 && f.definite, "{f:?}");
        }
        assert!(c.certified, "{}", c.worst);
        // P(tau-) dominates each cone's G_s^T P(tau+) G_s directly, too.
        let (ante, post) = (&table.segments[0], &table.segments[1]);
        let tau = s.jump_gains.tau;
        for sg in &s.jump_gains.sequences {
            let gap = ante.p_at(tau) - sg.gain.transpose() * post.p_at(tau) * sg.gain;
            assert!(gap.symmetric_eigenvalues().min() >= -1e-9 * ante.p_at(tau).amax());
        }
    }
}

/// `(A_d, B_d)` of the frozen `(A, B)` over `h`: `exp([[A, B], [0, 0]] h)`.
fn zoh(a: &SMatrix<f64, 8, 8>, b: &SMatrix<f64, 8, 3>, h: f64) -> TickTransition<8, 3> {
    let mut m = DMatrix::<f64>::zeros(11, 11);
    m.view_mut((0, 0), (8, 8)).copy_from(a);
    m.view_mut((0, 8), (8, 3)).copy_from(b);
    let e = expm(&(m * h));
    TickTransition {
        phi: SMatrix::from_fn(|r, c| e[(r, c)]),
        gamma: SMatrix::from_fn(|r, c| e[(r, 8 + c)]),
    }
}

#[test]
fn the_discrete_riccati_recursion_converges_to_the_riccati_equation_at_first_order() {
    // Frozen coefficients of each segment (its linearization at its start,
    // on its coordinates, with its inputs), R = 100 x default so that the
    // closed loop (~500 /s) is resolved by the periods below. The discrete
    // recursion (exact zero-order hold by the exponential, stage cost h Q,
    // h R) is an O(h) discretization of the Riccati differential equation:
    // against the RK4 solution (checked against the Hamiltonian exponential
    // above) at the 2 ms knots, the error halves with h.
    let (s, _) = designed();
    let mut w = Weights::defaults(&s.reference);
    w.r *= 100.0;
    let span = 0.1;
    for key in [needed_segments(s)[0].0, needed_segments(s)[1].0] {
        let from = if key.macro_index == 0 {
            s.reference.t0
        } else {
            s.jump_gains.tau
        };
        let alpha = s.reference.state(key, from);
        let c = Coordinates::of(
            &s.model,
            key.mode,
            &alpha,
            &s.gains.gain(key, from, &alpha).unwrap(),
        );
        let pi = c.projector;
        let l = s
            .model
            .linearize(key.mode, &alpha, &s.reference.input(key, from));
        let (a, b, q) = (pi * l.a * pi, pi * l.b, pi * w.q_matrix() * pi);
        let (times, exact) = riccati_backward(
            |_| (a, b),
            &q,
            &c.input_weight_inverse(&w.r),
            0.0,
            span,
            &q,
            riccati::KNOT_STEP,
            riccati::SUBSTEPS,
        );
        let errors: Vec<f64> = [16usize, 32, 64]
            .iter()
            .map(|&per_knot| {
                let n = per_knot * (times.len() - 1);
                let h = span / n as f64;
                let step = zoh(&a, &b, h);
                let (p, _) = sampled::discrete_riccati_backward(
                    &vec![step; n],
                    &vec![h; n],
                    &q,
                    &w.r,
                    &c.inputs,
                    &q,
                );
                exact
                    .iter()
                    .enumerate()
                    .map(|(j, e)| (p[j * per_knot] - e).amax() / e.amax())
                    .fold(0.0, f64::max)
            })
            .collect();
        eprintln!(
            "mode {}: discrete vs continuous P, h = 2 ms / (16, 32, 64): {errors:?}",
            key.mode.label(2)
        );
        for pair in errors.windows(2) {
            let order = (pair[0] / pair[1]).log2();
            assert!((order - 1.0).abs() < 0.1, "{errors:?}: order {order}");
        }
        assert!(errors[2] < 1e-2, "{errors:?}");
    }
}

#[test]
fn continuous_gains_sampled_at_1khz_fail_the_step_certificate_at_a_named_place() {
    // The continuous design's K(t) and P(t) at the 1 kHz ticks: the gains
    // (entries up to ~1e4) are too stiff for a 1 ms hold (the plant leaves
    // the plank in 40 ms), and V = z^T P z increases over a period.
    let (s, continuous) = designed();
    let mut resampled = continuous.clone();
    resampled.rate_hz = Some(1000.0);
    for seg in &mut resampled.segments {
        let (from, to) = seg.span();
        let grid = sampled::sample_grid(s.reference.t0, 1000.0, from, to);
        let k = grid.iter().map(|&t| seg.k_at(t)).collect();
        let p = grid.iter().map(|&t| seg.p_at(t)).collect();
        *seg = GainSegment::new(seg.key, grid, k, p);
    }
    let c = certify_setup(s, Some(&resampled));
    eprintln!("{c:#?}");
    assert!(!c.certified);
    assert!(c.flow.iter().any(|f| f.margin > 0.0), "{:?}", c.flow);
    assert!(c.worst.starts_with("step in mode"), "{}", c.worst);
    // Designed for the hold, the same weights pass (the test above).
    assert!(certify_setup(s, Some(designed_1khz())).certified);
}

#[test]
fn the_sampled_grid_is_the_controllers_ticks_with_the_segment_ends() {
    let g = sampled::sample_grid(0.0, 1000.0, 0.0, 1.2004);
    assert_eq!(g.len(), 1202);
    assert_eq!(g[1], 1e-3);
    assert_eq!(g[1200], 1200.0 * 1e-3);
    assert_eq!(g[1201], 1.2004);
    let g = sampled::sample_grid(0.0, 1000.0, 1.2004, 3.0);
    assert_eq!((g[0], g[1], g.len()), (1.2004, 1201.0 * 1e-3, 1801));
    assert_eq!(g[1800], 3.0);
}

#[test]
fn a_negative_kd_fails_the_certificate_at_a_named_place() {
    let bad = thesis(40.0, -5.0);
    let c = certify_setup(&bad, None);
    eprintln!("{c:#?}");
    assert!(!c.certified);
    assert!(
        c.worst.contains("mode 00") || c.worst.contains("mode 11"),
        "{}",
        c.worst
    );
    assert!(c.flow.iter().any(|f| f.margin > 0.0));
}

#[test]
fn a_decreasing_but_indefinite_v_is_not_a_flow_certificate() {
    // V = z^T P z with P = diag(1, -1) and Vdot = z^T M z, M = -I: V
    // decreases along every solution, but it is unbounded below, so z may
    // grow along the second axis. lambda_max(M) / lambda_max(P) = -1 would
    // pass; only the definiteness check fails it. (A saddle hand gain, kp =
    // -40, is no sharper test: its frozen-Lyapunov M is not negative
    // definite either, the flow margin stays +92 /s without the check.)
    let p = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![1.0, -1.0]));
    let m = -DMatrix::<f64>::identity(2, 2);
    let (margin, definite) = certificate::flow_margin(&p, &m);
    assert!(margin > 0.0, "{margin}");
    assert!(!definite);
    // The same M with a positive definite P holds, with margin -1 / 2.
    let p = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![1.0, 2.0]));
    let (margin, definite) = certificate::flow_margin(&p, &m);
    assert!(definite);
    assert!((margin + 0.5).abs() < 1e-15, "{margin}");
}

/// `|e_R|` at `times` of the continuous RS law with `gains` at eps = 1, and
/// whether the plant left the validity domain.
fn tracking(
    s: &PlankBlockSetup,
    gains: &dyn GainSchedule<8, 3>,
    case: Case,
    times: &[f64],
) -> (Vec<f64>, bool) {
    let mut sim = EventSimulator::new(s.model.clone(), SimOptions::default());
    let mut law = RsLaw::new(&s.reference, gains, s.scenario.control.unspecified);
    let x0 = s.initial_state(1.0, &case.direction());
    let ep = run_episode(&mut sim, &s.reference, &mut law, &x0, times);
    (
        ep.samples.iter().map(|x| x.e_r.norm()).collect(),
        ep.stopped.is_some(),
    )
}

#[test]
fn designed_gains_track_case2_and_case3_better_than_k40() {
    let (s, table) = designed();
    for case in [Case::Case2, Case::Case3] {
        let (hand, hand_off) = tracking(s, &s.gains, case, &[1.8, 3.0]);
        let (lqr, lqr_off) = tracking(s, table, case, &[1.8, 3.0]);
        eprintln!("{case:?}: K = 40 {hand:?} (left the plank: {hand_off}), designed {lqr:?}");
        assert!(
            !lqr_off && lqr.len() == 2,
            "{case:?}: designed gains left the domain"
        );
        assert!(
            hand_off || lqr[1] < hand[1],
            "{case:?}: {lqr:?} vs {hand:?}"
        );
    }
}

#[test]
fn the_gains_file_round_trips_and_refuses_another_scenario_or_a_short_table() {
    let (s, table) = designed();
    let text = table.to_toml(2);
    let back = GainTable::<8, 3>::from_toml(&text).unwrap();
    assert_eq!(&back, table, "bit-identical round trip");
    assert!(check_table(s, "thesis", &back).is_ok());
    // Another plank stiffness: another model, another design hash.
    let mut other = Scenario::builtin("thesis").unwrap();
    other.plank.stiffness *= 1.5;
    let o = PlankBlockSetup::new(&other).unwrap();
    let e = check_table(&o, "stiff", &back).unwrap_err().to_string();
    assert!(
        e.contains("designed for scenario `thesis`") && e.contains("`stiff`"),
        "{e}"
    );
    // The gains and perturbation do not enter the hash.
    let k400 = thesis(400.0, 400.0);
    assert!(check_table(&k400, "k400", &back).is_ok());
    // A table that stops short of tf.
    let mut short = back.clone();
    let post = &mut short.segments[1];
    let n = post.times.len() - 10;
    post.times.truncate(n);
    post.k.truncate(n);
    post.p.truncate(n);
    let e = check_table(s, "thesis", &short).unwrap_err().to_string();
    assert!(e.contains("segment 11") && e.contains("needs ["), "{e}");
}

#[test]
fn weights_refuse_r_not_positive_definite_and_negative_q() {
    let q = [1.0; 8];
    assert!(matches!(
        Weights::<8, 3>::from_diagonals(&q, &[1.0, 0.0, 1.0], &q),
        Err(WeightsError::NotPositiveDefinite { index: 1, .. })
    ));
    let mut neg = q;
    neg[3] = -1.0;
    assert!(matches!(
        Weights::<8, 3>::from_diagonals(&neg, &[1.0; 3], &q),
        Err(WeightsError::Negative {
            flag: "q",
            index: 3,
            ..
        })
    ));
    assert!(Weights::<8, 3>::from_diagonals(&q, &[1.0; 3], &q).is_ok());
}

#[test]
fn the_tripod_designed_at_1khz_is_certified_per_step_and_in_every_cone() {
    // Mode 111 (full contact) on the reduced coordinates: 14 - 2 x 3
    // constrained directions. (The continuous design of the tripod is finite
    // but not certified: its mode-111 gains reach 3e5, beyond what the
    // 0.1 ms RK4 resolves; docs/gains.md.)
    use crate::scenario::TripodScenario;
    use crate::study::TripodSetup;
    let s = TripodSetup::new(&TripodScenario::builtin()).unwrap();
    let t = design_table(&s, "tripod", &Weights::defaults(&s.reference), Some(1000.0)).unwrap();
    let c = certify_setup(&s, Some(&t));
    eprintln!("{c:#?}");
    assert_eq!(c.jump.len(), 6, "3! sequences");
    for j in &c.jump {
        assert!(j.margin <= certificate::JUMP_TOL, "{j:?}");
    }
    for f in &c.flow {
        assert!(f.margin < 0.0 && f.definite, "{f:?}");
    }
    assert!(c.certified, "{}", c.worst);
}
