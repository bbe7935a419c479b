//! Closed-loop behaviour of the RS law applied continuously (Section 5.4).

use super::{Episode, PlankBlockSetup, run_episode};
use crate::control::RsLaw;
use crate::homogenization::LocalModel;
use crate::scenario::{Case, ContactMapping, Scenario, UnspecifiedStrategy};
use crate::sim::{EventSimulator, SimOptions, Tolerances};
use nalgebra::SVector;

fn setup(
    free: f64,
    contact: f64,
    mapping: ContactMapping,
    strategy: UnspecifiedStrategy,
) -> PlankBlockSetup {
    let mut sc = Scenario::builtin("thesis").unwrap();
    sc.control.free.kp = free;
    sc.control.free.kd = free;
    sc.control.contact.kp = contact;
    sc.control.contact.kd = contact;
    sc.control.contact_mapping = mapping;
    sc.control.unspecified = strategy;
    PlankBlockSetup::new(&sc).unwrap()
}

fn grid() -> Vec<f64> {
    (0..=3000).map(|k| k as f64 * 1e-3).collect()
}

fn closed_loop(s: &PlankBlockSetup, case: Case, eps: f64, options: SimOptions) -> Episode<8, 3> {
    let mut sim = EventSimulator::new(s.model.clone(), options);
    let mut law = RsLaw::new(&s.reference, &s.gains, s.scenario.control.unspecified);
    run_episode(
        &mut sim,
        &s.reference,
        &mut law,
        &s.initial_state(eps, &case.direction()),
        &grid(),
    )
}

/// `(|e_R| just after the final impact, |e_R(tf)|, max |e_C| / max |e_R|)`.
fn tracking(ep: &Episode<8, 3>) -> (f64, f64, f64) {
    let done = ep.events.last().expect("impacts").t;
    let after = ep
        .samples
        .iter()
        .find(|s| s.t > done && !s.unspecified)
        .expect("a sample after the impacts")
        .e_r
        .norm();
    let last = ep.samples.last().unwrap().e_r.norm();
    let max_rs = ep
        .samples
        .iter()
        .filter(|s| !s.unspecified)
        .map(|s| s.e_r.norm())
        .fold(0.0, f64::max);
    let max_c = ep
        .samples
        .iter()
        .map(|s| s.e_euclid.norm())
        .fold(0.0, f64::max);
    (after, last, max_c / max_rs)
}

#[test]
fn rs_control_tracks_case3_and_case2_without_peaking() {
    for (case, gain) in [(Case::Case3, 40.0), (Case::Case2, 400.0)] {
        let s = setup(
            0.0,
            gain,
            ContactMapping::Corrected,
            UnspecifiedStrategy::Feedforward,
        );
        let ep = closed_loop(&s, case, 1.0, SimOptions::default());
        assert!(ep.stopped.is_none(), "{case}: {:?}", ep.stopped);
        assert_eq!(
            ep.events.len(),
            2,
            "{case}: a short sequence of single impacts"
        );
        let (after, last, ratio) = tracking(&ep);
        eprintln!(
            "{case} K={gain}: |e_R| after impact {after:.4}, at tf {last:.4}, peak ratio {ratio:.2}"
        );
        // The feedback brings the error after the impacts down by more than
        // a factor 3 by tf (0.15 for case3, 0.20 for case2 here).
        assert!(
            last < 0.3 * after,
            "{case}: |e_R(tf)| = {last} not below 0.3 * {after}"
        );
        assert!(
            ratio > 3.0,
            "{case}: the Euclidean error must peak between the impacts (ratio {ratio})"
        );
    }
}

#[test]
fn the_closed_loop_local_model_predicts_the_plant_to_first_order() {
    let s = setup(
        0.0,
        40.0,
        ContactMapping::Corrected,
        UnspecifiedStrategy::Feedforward,
    );
    let tight = SimOptions {
        tol: Tolerances {
            rtol: 1e-12,
            atol: 1e-12,
        },
        simultaneity: 1e-12,
        ..SimOptions::default()
    };
    let lm = LocalModel {
        model: &s.model,
        reference: &s.reference,
        gains: std::slice::from_ref(&s.jump_gains),
        feedback: Some(&s.gains),
    };
    for case in [Case::Case2, Case::Case3] {
        let traj = lm
            .simulate(&SVector::from(case.direction()), tight.tol)
            .unwrap();
        let errs: Vec<Vec<f64>> = [1e-2, 1e-3, 1e-4]
            .iter()
            .map(|&eps| {
                let ep = closed_loop(&s, case, eps, tight);
                assert!(ep.stopped.is_none());
                [1200usize, 1800, 3000]
                    .iter()
                    .map(|&k| (ep.samples[k].e_r / eps - traj.z(ep.samples[k].t)).norm())
                    .collect()
            })
            .collect();
        for j in 0..3 {
            let e: Vec<f64> = errs.iter().map(|v| v[j]).collect();
            assert!(
                e[2] / e[1] <= 0.12 && e[1] / e[0] <= 0.25,
                "{case} sample {j}: {e:?}"
            );
        }
    }
}

#[test]
fn both_unspecified_mode_strategies_give_near_identical_results() {
    // Figure 5.26: case3, eps = 1, free and contact gains K_p = K_d = 40.
    let a = setup(
        40.0,
        40.0,
        ContactMapping::Corrected,
        UnspecifiedStrategy::Feedforward,
    );
    let b = setup(
        40.0,
        40.0,
        ContactMapping::Corrected,
        UnspecifiedStrategy::HoldFeedback,
    );
    let ea = closed_loop(&a, Case::Case3, 1.0, SimOptions::default());
    let eb = closed_loop(&b, Case::Case3, 1.0, SimOptions::default());
    assert!(ea.stopped.is_none() && eb.stopped.is_none());
    let diff = ea
        .samples
        .iter()
        .zip(&eb.samples)
        .map(|(p, q)| (p.x - q.x).norm())
        .fold(0.0, f64::max);
    let scale = ea.samples.iter().map(|p| p.x.norm()).fold(0.0, f64::max);
    eprintln!("(3.18) vs (3.19): max state difference {diff:.3e} (state norm up to {scale:.2})");
    assert!(diff < 0.01 * scale, "{diff}");
    // The frozen feedback at the first impact, next to the thesis's
    // (-0.1276, -0.1383, -0.0065) (Figure 5.26): the same magnitudes, to
    // 1e-3 (the third, small, component to 1e-3 absolute). The sign is
    // opposite: the thesis writes "-K(t1) e_R(t1) =" but its vector has the
    // sign of K e_R, while `frozen_feedback` is the -K e_R that (3.19) adds to
    // the feedforward, the sign with which every closed-loop test here tracks
    // (README, Reproducing Chapter 5, row 5.26).
    let mut sim = EventSimulator::new(b.model.clone(), SimOptions::default());
    let mut law = RsLaw::new(&b.reference, &b.gains, UnspecifiedStrategy::HoldFeedback);
    let first = b.reference.events[0].tau + 0.2;
    let _ = run_episode(
        &mut sim,
        &b.reference,
        &mut law,
        &b.initial_state(1.0, &Case::Case3.direction()),
        &[first],
    );
    let frozen = law.frozen_feedback();
    eprintln!(
        "frozen feedback at the first impact: {:?}",
        frozen.as_slice()
    );
    for (got, thesis) in frozen.iter().zip([-0.1276, -0.1383, -0.0065]) {
        assert!(
            (got.abs() - f64::abs(thesis)).abs() < 1e-3,
            "frozen feedback {:?} vs the thesis's magnitudes",
            frozen.as_slice()
        );
    }
}

#[test]
fn case2_with_low_contact_gains_slides_off_the_plank_under_both_mappings() {
    // ERRATA open question: with K = 40 the block slides off the plank at
    // eps = 1 and 0.3, with the corrected (F.22) inverse and with the
    // printed one: the run stops with the domain error, after the first impact.
    for mapping in [ContactMapping::Corrected, ContactMapping::Printed] {
        let s = setup(0.0, 40.0, mapping, UnspecifiedStrategy::Feedforward);
        for eps in [1.0, 0.3] {
            let ep = closed_loop(&s, Case::Case2, eps, SimOptions::default());
            let why = ep.stopped.as_ref().map(|e| e.to_string());
            eprintln!("case2 K=40 {mapping:?} eps={eps}: {why:?}");
            match &ep.stopped {
                Some(crate::sim::SimError::Domain { t, violation }) => {
                    assert!(violation.0.contains("not on the plank"), "{violation}");
                    let first = ep.events.first().expect("an impact first").t;
                    assert!(
                        *t > first,
                        "{mapping:?} eps={eps}: stopped at {t} before {first}"
                    );
                }
                other => panic!("{mapping:?} eps={eps}: expected to slide off, got {other:?}"),
            }
        }
    }
}
