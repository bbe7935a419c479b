//! The hybrid layer and the simulator with three guards (the tripod): the
//! jump maps are associative over every ordering and grouping of the feet,
//! and the simulator closes any subset of feet that lands together in one
//! simultaneous event.

use super::{HybridModel, Mode};
use crate::math::samples;
use crate::model::{MechanicalSystem, Tripod};
use crate::scenario::TripodScenario;
use crate::sim::{Event, EventSimulator, HybridState, Observer, SimOptions, Tolerances};
use nalgebra::{Rotation3, SVector, Unit, Vector3};

type Model = HybridModel<Tripod, 7, 14, 3, 6>;

fn model() -> Model {
    Model::new(Tripod::from_scenario(&TripodScenario::builtin()))
}

/// Every ordered partition of the guards `{0, 1, 2}` into non-empty groups:
/// the ways the three feet can close, one group at a time (13 of them).
fn orderings() -> Vec<Vec<Mode>> {
    fn extend(rest: u32, prefix: &mut Vec<Mode>, out: &mut Vec<Vec<Mode>>) {
        if rest == 0 {
            out.push(prefix.clone());
            return;
        }
        for group in (1..=rest).filter(|g| g & !rest == 0) {
            prefix.push(Mode(group));
            extend(rest & !group, prefix, out);
            prefix.pop();
        }
    }
    let mut out = Vec::new();
    extend(0b111, &mut Vec::new(), &mut out);
    out
}

/// Configurations near a flat landing (feet within a few centimetres of the
/// plank, tilted and turned) with velocities of order 1.
fn pre_impact_states() -> Vec<SVector<f64, 14>> {
    let r = samples(41, 14 * 40, -1.0, 1.0);
    r.chunks(14)
        .map(|e| {
            SVector::<f64, 14>::from_fn(|i, _| match i {
                0 => 1.4 + 0.8 * e[0],
                1 => 0.2 * e[1],
                2 => 0.15 + 0.03 * e[2],
                3 => e[3],
                4 | 5 => 0.1 * e[i],
                6 => 0.3 * e[6],
                9 => -3.0 + e[9],
                _ => 2.0 * e[i],
            })
        })
        .collect()
}

#[test]
fn there_are_thirteen_ways_for_three_feet_to_close() {
    let all = orderings();
    assert_eq!(all.len(), 13);
    assert!(
        all.iter()
            .all(|o| o.iter().fold(0, |acc, g| acc | g.0) == 0b111)
    );
}

#[test]
fn jump_maps_are_associative_over_every_ordering_and_grouping() {
    // Definition 4.1 for three guards: 111<-000 equals every composition,
    // e.g. 111<-011<-001<-000, 111<-101<-000 or 111<-110<-010<-000.
    let m = model();
    for x in pre_impact_states() {
        let direct = m.jump_map(Mode(0b111), &x);
        for order in orderings() {
            let (mut y, mut mode) = (x, Mode::FREE);
            for group in &order {
                mode = mode.union(*group);
                y = m.jump_map(mode, &y);
            }
            let err = (direct - y).amax();
            assert!(err < 1e-12, "{order:?}: {err:e}");
        }
        // Closed feet stop, positions are kept, kinetic energy does not grow.
        let xi = m.guard_rates(&direct);
        assert!(xi.amax() < 1e-12, "{xi}");
        assert_eq!(direct.fixed_rows::<7>(0), x.fixed_rows::<7>(0));
        let (q, v) = Model::split(&x);
        let (_, vp) = Model::split(&direct);
        let mm = m.system.mass_matrix(&q);
        assert!(vp.dot(&(mm * vp)) <= v.dot(&(mm * v)) + 1e-12);
    }
}

#[derive(Default)]
struct First(Option<Event<14>>);
impl Observer<14> for First {
    fn on_event(&mut self, e: &Event<14>) {
        self.0.get_or_insert(*e);
    }
}

/// A small rotation that brings exactly the feet of `subset` lowest and level.
fn tilt(feet: &[[f64; 3]; 3], subset: Mode) -> Rotation3<f64> {
    let f = |i: usize| Vector3::from(feet[i]);
    let inside: Vec<usize> = (0..3).filter(|&i| subset.is_closed(i)).collect();
    let axis = match inside.as_slice() {
        // About the horizontal axis that lowers foot i the most.
        [i] => Vector3::z().cross(&f(*i)),
        // About the line through the two feet, raising the third.
        [i, j] => {
            let a = f(*j) - f(*i);
            let k = 3 - i - j;
            if a.cross(&(f(k) - f(*i))).z >= 0.0 {
                a
            } else {
                -a
            }
        }
        _ => return Rotation3::identity(),
    };
    Rotation3::from_axis_angle(&Unit::new_normalize(axis), 0.05)
}

#[test]
fn any_subset_of_feet_landing_together_closes_in_one_simultaneous_event() {
    // No gravity and the plank level at rest: the body translates towards the
    // plank, tilted so that exactly the feet of the subset are lowest.
    let mut sys = Tripod::from_scenario(&TripodScenario::builtin());
    sys.gravity = 0.0;
    let m = Model::new(sys);
    let options = SimOptions {
        tol: Tolerances {
            rtol: 1e-12,
            atol: 1e-12,
        },
        ..SimOptions::default()
    };
    for subset in (1..8).map(Mode) {
        let r = tilt(&sys.feet, subset);
        let (alpha, beta, gamma) = (
            r[(1, 0)].atan2(r[(0, 0)]),
            -r[(2, 0)].asin(),
            r[(2, 1)].atan2(r[(2, 2)]),
        );
        let mut q = SVector::<f64, 7>::from([1.5, 0.0, 0.0, alpha, beta, gamma, 0.0]);
        let gap = 0.02;
        let lowest = m.system.contact_distances(&q).min();
        q[2] += gap - lowest;
        let h = m.system.contact_distances(&q);
        for i in 0..3 {
            let lands = (h[i] - gap).abs() < 1e-12;
            assert_eq!(lands, subset.is_closed(i), "{subset:?}: h = {h}");
        }
        let mut v = SVector::<f64, 7>::zeros();
        v[2] = -1.0;
        let mut sim = EventSimulator::new(m.clone(), options);
        let mut st = HybridState {
            t: 0.0,
            x: Model::join(&q, &v),
            mode: Mode::FREE,
        };
        let mut first = First::default();
        sim.advance(&mut st, 0.03, &mut SVector::<f64, 6>::zeros(), &mut first)
            .unwrap();
        let e = first.0.expect("an impact");
        assert_eq!(e.guards, subset, "{subset:?}");
        assert!((e.t - gap).abs() < 1e-12, "{subset:?} at {}", e.t);
        let xi = m.guard_rates(&e.post);
        for i in (0..3).filter(|&i| subset.is_closed(i)) {
            assert!(
                xi[i].abs() < 1e-12,
                "{subset:?}: foot {} still moves {}",
                i + 1,
                xi[i]
            );
        }
    }
}
