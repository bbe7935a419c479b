//! Tests of the gain design and the certificate.

use super::*;
use crate::control::RsLaw;
use crate::scenario::{Case, Scenario};
use crate::sim::{EventSimulator, SimOptions};
use crate::study::{PlankBlockSetup, run_episode};

fn thesis(kp: f64, kd: f64) -> PlankBlockSetup {
    let mut sc = Scenario::builtin("thesis").unwrap();
    sc.control.free.kp = kp;
    sc.control.free.kd = kd;
    sc.control.contact.kp = kp;
    sc.control.contact.kd = kd;
    PlankBlockSetup::new(&sc).unwrap()
}

fn e_r(s: &PlankBlockSetup, gains: &dyn crate::control::GainSchedule<8, 3>, case: Case, times: &[f64]) -> (Vec<f64>, Option<String>) {
    let mut sim = EventSimulator::new(s.model.clone(), SimOptions::default());
    let mut law = RsLaw::new(&s.reference, gains, s.scenario.control.unspecified);
    let ep = run_episode(&mut sim, &s.reference, &mut law, &s.initial_state(1.0, &case.direction()), times);
    (ep.samples.iter().map(|x| x.e_r.norm()).collect(), ep.stopped.map(|e| e.to_string()))
}

#[test]
fn explore() {
    let s = thesis(40.0, 40.0);
    let t = std::time::Instant::now();
    let w = Weights::defaults(&s.reference);
    eprintln!("weights {:?}", w);
    let table = design_table(&s, "thesis", &w).unwrap();
    eprintln!("design {:?}", t.elapsed());
    for seg in &table.segments {
        let mid = seg.times.len() / 2;
        eprintln!("seg {:?} K(mid) = {:.2}", seg.key, seg.k[mid]);
        eprintln!("K(start) = {:.2}", seg.k[0]);
    }
    let t = std::time::Instant::now();
    let c = certify_setup(&s, Some(&table));
    eprintln!("cert {:?} {:?}", t.elapsed(), c);
    let c = certify_setup(&s, None);
    eprintln!("cert hand {:?}", c);
    let times = [1.8, 3.0];
    for case in [Case::Case1, Case::Case2, Case::Case3] {
        eprintln!("{case:?} hand {:?}", e_r(&s, &s.gains, case, &times));
        eprintln!("{case:?} lqr {:?}", e_r(&s, &table, case, &times));
    }
}
