//! RS control of the tripod applied continuously: the feedback with the
//! control mapping of TRIPOD.md tracks the reference through the three
//! feet's impacts, where the Euclidean error peaks.

use super::{Episode, TripodSetup, run_episode};
use crate::hybrid::Mode;
use crate::scenario::{TripodCase, TripodScenario};
use crate::sim::{EventSimulator, SimOptions};

fn grid() -> Vec<f64> {
    (1..=3000).map(|k| k as f64 * 1e-3).collect()
}

fn episode(s: &TripodSetup, case: TripodCase, eps: f64, closed: bool) -> Episode<14, 6> {
    let mut sim = EventSimulator::new(s.model.clone(), SimOptions::default());
    run_episode(
        &mut sim,
        &s.reference,
        &mut s.law(closed),
        &s.initial_state(eps, &case.direction()),
        &grid(),
    )
}

#[test]
fn rs_control_tracks_the_tripod_through_its_impacts() {
    let s = TripodSetup::new(&TripodScenario::builtin()).unwrap();
    for case in TripodCase::ALL {
        let eps = 0.1;
        let closed = episode(&s, case, eps, true);
        let open = episode(&s, case, eps, false);
        assert!(closed.stopped.is_none(), "{case}: {:?}", closed.stopped);
        assert_eq!(
            closed.samples.last().unwrap().mode,
            Mode(7),
            "{case}: all feet closed"
        );
        assert!(closed.events.len() >= 2, "{case}: a sequence of impacts");
        let done = closed.events.last().unwrap().t;
        let after_sample = closed
            .samples
            .iter()
            .find(|p| p.t > done + 0.01)
            .expect("a sample after the impacts");
        let (t_after, after) = (after_sample.t, after_sample.e_r.norm());
        let last = closed.samples.last().unwrap().e_r.norm();
        let open_last = open.samples.last().map_or(f64::NAN, |p| p.e_r.norm());
        let max_rs = closed
            .samples
            .iter()
            .filter(|p| !p.unspecified)
            .map(|p| p.e_r.norm())
            .fold(0.0, f64::max);
        let max_c = closed
            .samples
            .iter()
            .map(|p| p.e_euclid.norm())
            .fold(0.0, f64::max);
        eprintln!(
            "{case} eps {eps}: events {:?}, |e_R| after impacts {after:.4}, at tf {last:.2e} (open loop {open_last:.3}), peak ratio {:.1}",
            closed
                .events
                .iter()
                .map(|e| (e.t, e.after.label(3)))
                .collect::<Vec<_>>(),
            max_c / max_rs
        );
        // In contact the error obeys M_R e'' + K_d e' + K_p e = 0 near the
        // reference with K_p = K_d (the contact gains and the hinge's
        // k_P = b_P are equal): every mode's slow root lies beyond
        // -kp/kd (roots r1 r2 = kp/m, |r2| < kd/m), so the error decays at
        // least like exp(-(kp/kd) t) once the impacts are done.
        let g = &s.scenario.control.contact;
        let tf = closed.samples.last().unwrap().t;
        let decay = (-(g.kp / g.kd) * (tf - t_after)).exp();
        assert!(
            last < decay * after,
            "{case}: |e_R(tf)| = {last} vs {after} after the impacts (decay bound {decay:.3})"
        );
        assert!(
            last < 0.05 * open_last,
            "{case}: closed {last} vs open {open_last}"
        );
        assert!(
            max_c > 3.0 * max_rs,
            "{case}: the Euclidean error peaks between the impacts"
        );
    }
}
