//! The positive homogenization with three guards (the tripod): six sequence
//! gains, the jump shaping cones, the continuity of the conewise gain and,
//! decisively, the first-order prediction of the hybrid plant.

use super::tests::{TIGHT, assert_first_order, first_order_residuals};
use super::{EventGains, LocalModel, LocalTrajectory};
use crate::hybrid::{Mode, mode_sequences};
use crate::math::samples;
use crate::scenario::{TripodCase, TripodScenario};
use crate::sim::{Event, EventSimulator, HybridState, Observer, SimOptions};
use crate::study::TripodSetup;
use nalgebra::{SMatrix, SVector};
use std::sync::OnceLock;

/// The built-in tripod, designed once for the whole module.
fn setup() -> &'static TripodSetup {
    static SETUP: OnceLock<TripodSetup> = OnceLock::new();
    SETUP.get_or_init(|| TripodSetup::new(&TripodScenario::builtin()).unwrap())
}

/// The local model from `z(t0) = direction` of `case`, open or closed
/// loop, computed once for the whole module (the first-order tests and
/// tcase2's order share it).
fn local(case: TripodCase, closed: bool) -> &'static LocalTrajectory<14> {
    static CELLS: [[OnceLock<LocalTrajectory<14>>; 3]; 2] = [
        [OnceLock::new(), OnceLock::new(), OnceLock::new()],
        [OnceLock::new(), OnceLock::new(), OnceLock::new()],
    ];
    let i = TripodCase::ALL.iter().position(|c| *c == case).unwrap();
    CELLS[usize::from(closed)][i].get_or_init(|| {
        let s = setup();
        let lm = LocalModel {
            feedback: if closed { Some(&s.gains) } else { None },
            ..s.local_model(false)
        };
        lm.simulate(&SVector::from(case.direction()), TIGHT)
            .unwrap()
    })
}

fn random_z(seed: u64, n: usize) -> Vec<SVector<f64, 14>> {
    samples(seed, 14 * n, -1.0, 1.0)
        .chunks(14)
        .map(SVector::<f64, 14>::from_column_slice)
        .collect()
}

#[test]
fn there_are_six_sequence_gains_each_the_product_of_its_steps() {
    let g = &setup().jump_gains;
    assert_eq!(g.individual.len(), 12, "3 first steps, 6 second, 3 third");
    assert_eq!(g.sequences.len(), 6);
    let expected: Vec<_> = mode_sequences(3).into_iter().map(|s| s.0).collect();
    for (s, want) in g.sequences.iter().zip(&expected) {
        assert_eq!(&s.sequence.0, want);
        // (4.49): G = G_3 G_2 G_1, each an individual gain (4.46).
        let product = s
            .sequence
            .0
            .windows(2)
            .fold(SMatrix::<f64, 14, 14>::identity(), |acc, w| {
                let step = g
                    .individual
                    .iter()
                    .find(|i| i.from == w[0] && i.to == w[1])
                    .unwrap();
                step.gain * acc
            });
        assert_eq!(product, s.gain);
    }
    // a = -D1 gamma / gamma_dot: a^T f = -1 along the step's own flow
    // direction, so a flow shifted by eps dt reaches the guard eps dt earlier.
    for ig in &g.individual {
        assert!(ig.gamma_dot < 0.0, "{:?}: the foot approaches", ig.to);
        assert!(
            ig.a.fixed_rows::<7>(7).amax() == 0.0,
            "guards depend on positions only"
        );
    }
    // The sequences differ: the order of the feet matters.
    assert!((g.sequences[0].gain - g.sequences[5].gain).amax() > 1e-2);
}

#[test]
fn the_shaping_cones_hold_exactly_the_states_the_selection_sends_there() {
    let g = &setup().jump_gains;
    let cones = g.shaping_cones();
    assert_eq!(cones.len(), 6);
    assert!(
        cones.iter().all(|c| c.normals.len() == 3),
        "c (c - 1) / 2 normals each"
    );
    for z in random_z(5, 300) {
        let inside: Vec<usize> = cones
            .iter()
            .filter(|c| c.normals.iter().all(|n| n.dot(&z) <= 0.0))
            .map(|c| c.sequence)
            .collect();
        assert_eq!(inside, vec![g.select(&z).sequence], "{z}");
    }
    // Two guards: the one normal is (4.42)'s, sequence 1's is its negative.
    assert!(
        g.shaping().is_none(),
        "no single shaping vector for three guards"
    );
}

/// Pairs of sequences that differ by swapping two consecutive closings, and
/// the step at which they differ.
fn adjacent_pairs(g: &EventGains<14>) -> Vec<(usize, usize, usize)> {
    let mut out = Vec::new();
    for (i, a) in g.sequences.iter().enumerate() {
        for (j, b) in g.sequences.iter().enumerate().skip(i + 1) {
            let differ: Vec<usize> = (1..3)
                .filter(|&k| a.sequence.0[k] != b.sequence.0[k])
                .collect();
            if differ.len() == 1 {
                out.push((i, j, differ[0]));
            }
        }
    }
    out
}

#[test]
fn the_conewise_gain_is_continuous_across_cone_boundaries() {
    // On the boundary between two cones the two guards' events coincide; by
    // associativity both sequences jump alike: G_a z = G_b z there.
    let g = &setup().jump_gains;
    let pairs = adjacent_pairs(g);
    assert_eq!(pairs.len(), 6, "each sequence has two neighbours");
    for &(a, b, k) in &pairs {
        let (sa, sb) = (&g.sequences[a].sequence.0, &g.sequences[b].sequence.0);
        let from = sa[k - 1];
        let (ga, gb) = (
            Mode(sa[k].0 & !from.0).0.trailing_zeros() as usize,
            Mode(sb[k].0 & !from.0).0.trailing_zeros() as usize,
        );
        // z_{k-1} = G_{k-1} ... G_1 z: the state when the two guards compete.
        let back = sa[..k]
            .windows(2)
            .fold(SMatrix::<f64, 14, 14>::identity(), |acc, w| {
                g.individual
                    .iter()
                    .find(|i| i.from == w[0] && i.to == w[1])
                    .unwrap()
                    .gain
                    * acc
            });
        let step = |guard: usize| {
            g.individual
                .iter()
                .find(|i| i.from == from && i.guard == guard)
                .unwrap()
        };
        let n = back.transpose() * (step(ga).a - step(gb).a);
        for z in random_z(11 + k as u64, 20) {
            let on = z - n * (n.dot(&z) / n.dot(&n));
            let (ja, jb) = (g.sequences[a].gain * on, g.sequences[b].gain * on);
            assert!(
                (ja - jb).amax() < 1e-10 * (1.0 + ja.amax()),
                "sequences {a} and {b}: {:e}",
                (ja - jb).amax()
            );
            // Off the boundary they differ.
            let off = on + n * 0.1;
            assert!((g.sequences[a].gain * off - g.sequences[b].gain * off).amax() > 1e-6);
        }
    }
}

/// The sample times of the plank-block's validation, away from the impacts.
const TIMES: [f64; 4] = [0.8, 1.2, 1.8, 3.0];
const EPS: [f64; 3] = [1e-2, 1e-3, 1e-4];

fn first_order(closed: bool) {
    let s = setup();
    for case in TripodCase::ALL {
        let traj = local(case, closed);
        let errs: Vec<Vec<f64>> = EPS
            .iter()
            .map(|&e| first_order_residuals(s, traj, &case.direction(), closed, e, &TIMES))
            .collect();
        eprintln!("{case} closed={closed}: |e_R/eps - z| = {errs:?}");
        assert_first_order(&format!("{case} closed={closed}"), &EPS, &errs, &TIMES);
    }
}

#[test]
fn the_local_model_predicts_the_open_loop_plant_to_first_order() {
    first_order(false);
}

#[test]
fn the_local_model_predicts_the_closed_loop_plant_to_first_order() {
    first_order(true);
}

#[derive(Default)]
struct Events(Vec<Event<14>>);
impl Observer<14> for Events {
    fn on_event(&mut self, e: &Event<14>) {
        self.0.push(*e);
    }
}

#[test]
fn tcase2_closes_foot_3_first_and_feet_1_and_2_in_a_near_tie() {
    let s = setup();
    let (z_pre, _, sel) = local(TripodCase::TCase2, false).jumps[0];
    let modes = s.jump_gains.sequences[sel.sequence].sequence.labels(3);
    eprintln!(
        "tcase2: {modes:?}, margin {:.3e} s, tightest {:.3e} s",
        sel.margin, sel.min_margin
    );
    assert_eq!(modes[1], "100", "foot 3 first");
    assert_eq!(s.jump_gains.select(&z_pre).sequence, sel.sequence);
    // Feet 1 and 2 are much closer to each other than foot 3 is to them.
    assert!(sel.min_margin < 0.1 * sel.margin, "{sel:?}");
    // The plant: three events, in the predicted order, at tau + eps Delta.
    let eps = 1e-3;
    for simultaneity in [1e-12, 1e-9] {
        let mut sim = EventSimulator::new(
            s.model.clone(),
            SimOptions {
                tol: TIGHT,
                simultaneity,
                ..SimOptions::default()
            },
        );
        let mut st = HybridState {
            t: 0.0,
            x: s.initial_state(eps, &TripodCase::TCase2.direction()),
            mode: Mode::FREE,
        };
        let mut ev = Events::default();
        sim.advance(&mut st, 1.5, &mut s.law(false), &mut ev)
            .unwrap();
        let labels: Vec<String> = ev.0.iter().map(|e| e.after.label(3)).collect();
        assert_eq!(labels[0], "100");
        assert_eq!(labels.last().unwrap(), "111");
        let first = ev.0[0].t - s.reference.events[0].tau;
        assert!(
            (first / eps - sel.first_shift).abs() < 0.05 * sel.first_shift.abs(),
            "{first}"
        );
        let gap = ev.0.last().unwrap().t - ev.0[ev.0.len() - 2].t;
        eprintln!(
            "tcase2 eps {eps}, simultaneity {simultaneity:e}: {labels:?}, feet 1-2 gap {gap:.3e} s"
        );
        assert!(ev.0.len() == 3 || ev.0.len() == 2, "{labels:?}");
    }
}
