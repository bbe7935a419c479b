use super::*;
use crate::reference::SegmentKey;
use crate::scenario::Scenario;
use crate::sim::{Event, EventSimulator, HybridState, InputLaw, Observer, SimOptions};

fn setup() -> (PlankBlockModel, ExtendedReference<8, 3>, ImpactSummary) {
    let s = Scenario::builtin("thesis").unwrap();
    let model = PlankBlockModel::new(PlankBlock::from_scenario(&s));
    let (r, sum) = design(&model, &s.reference).unwrap();
    (model, r, sum)
}

const FREE: SegmentKey = SegmentKey {
    macro_index: 0,
    mode: Mode::FREE,
};
const CONTACT: SegmentKey = SegmentKey {
    macro_index: 1,
    mode: Mode(3),
};

#[test]
fn boundary_conditions_of_table_5_3_hold() {
    let (_, r, sum) = setup();
    let a0 = r.state(FREE, 0.0);
    let want0 = [0.8, 2.0, 0.3, -0.2, 0.0, 0.0, 0.0, 0.0];
    for k in 0..8 {
        assert!(
            (a0[k] - want0[k]).abs() < 1e-12,
            "alpha(t0)[{k}] = {}",
            a0[k]
        );
    }
    let pre = sum.pre;
    for (k, want) in [(0, 0.8), (1, 0.15), (2, 0.0), (4, 0.0), (5, -3.0), (6, 0.0)] {
        assert!(
            (pre[k] - want).abs() < 1e-12,
            "alpha(tau-)[{k}] = {}",
            pre[k]
        );
    }
    // After the simultaneous impact y_l, theta_l and their rates are zero.
    let post = sum.post;
    for k in [1, 2] {
        assert!((post[k] - pre[k]).abs() < 1e-15);
    }
    assert!(post[5].abs() < 1e-12 && post[6].abs() < 1e-12);
    assert!(
        (r.state(CONTACT, 1.0) - post).amax() < 1e-12,
        "contact phase starts at the reset state"
    );
    let end = r.state(CONTACT, 3.0);
    assert!((end[0] - 2.6).abs() < 1e-12 && (end[1] - 0.15).abs() < 1e-12);
    assert!((end[3] - (post[3] - std::f64::consts::FRAC_PI_6)).abs() < 1e-12);
    assert!(end.fixed_rows::<4>(4).amax() < 1e-12);
}

/// Central difference of a segment's state.
fn rate(r: &ExtendedReference<8, 3>, key: SegmentKey, t: f64) -> State {
    let d = 1e-5;
    (r.state(key, t + d) - r.state(key, t - d)) / (2.0 * d)
}

#[test]
fn design_segments_satisfy_their_mode_vector_fields_on_the_whole_horizon() {
    let (m, r, _) = setup();
    for key in [FREE, CONTACT] {
        for k in 1..60 {
            let t = 0.05 * k as f64;
            let f = m.vector_field(key.mode, &r.state(key, t), &r.input(key, t));
            let d = rate(&r, key, t);
            assert!(
                (f - d).amax() < 1e-5 * (1.0 + d.amax()),
                "{key:?} at t = {t}: f = {f}, d/dt alpha = {d}"
            );
        }
    }
}

#[test]
fn extensions_agree_with_forward_and_backward_integration() {
    let (m, r, sum) = setup();
    let tol = Tolerances {
        rtol: 1e-12,
        atol: 1e-12,
    };
    // Mode 00 forward past tau under its extended feedforward.
    let mut f00 = |t: f64, x: &State| m.vector_field(Mode::FREE, x, &r.input(FREE, t));
    let fwd = DenseTrajectory::integrate(&mut f00, 1.0, &sum.pre, 1.5, tol, 0.01).unwrap();
    assert!(
        (fwd.eval(1.5) - r.state(FREE, 1.5)).amax() < 1e-7,
        "00 forward"
    );
    // Mode 11 backward before tau under its extended feedforward. The contact
    // dynamics are strongly damped (plank damping under the large contact
    // feedforward), so backward integration amplifies the integration error
    // roughly like exp(100 (tau - t)): it agrees with the design near tau
    // (2e-9 at 0.1 s) and departs from it further back (1e-5 at 0.2 s, O(1)
    // at 0.3 s). That is why the contact design itself is the extension.
    let mut f11 = |t: f64, x: &State| m.vector_field(Mode(3), x, &r.input(CONTACT, t));
    let back = DenseTrajectory::integrate(&mut f11, 1.0, &sum.post, 0.9, tol, 0.01).unwrap();
    assert!(
        (back.eval(0.9) - r.state(CONTACT, 0.9)).amax() < 1e-7,
        "11 backward"
    );
}

#[test]
fn intermediate_segments_start_at_the_associative_jump() {
    let (m, r, sum) = setup();
    for mode in [Mode(1), Mode(2)] {
        let key = SegmentKey {
            macro_index: 1,
            mode,
        };
        assert!((r.state(key, 1.0) - m.jump_map(mode, &sum.pre)).amax() < 1e-14);
        // Jumping the intermediate point into 11 lands on the contact reference.
        assert!((m.jump_map(Mode(3), &r.state(key, 1.0)) - sum.post).amax() < 1e-12);
        assert_eq!(r.input(key, 0.7), r.input(FREE, 0.7));
    }
}

/// Open-loop feedforward (3.18): the ante-event feedforward until the event
/// is completed, then the contact feedforward.
struct Feedforward<'a>(&'a ExtendedReference<8, 3>);
impl InputLaw<8, 3> for Feedforward<'_> {
    fn input(&self, t: f64, _x: &State, mode: Mode) -> Input {
        let key = if mode == Mode(3) { CONTACT } else { FREE };
        self.0.input(key, t)
    }
}

#[derive(Default)]
struct Events(Vec<Event<8>>);
impl Observer<8> for Events {
    fn on_event(&mut self, e: &Event<8>) {
        self.0.push(*e);
    }
}

#[test]
fn the_nominal_plant_hits_both_guards_at_tau_and_tracks_alpha() {
    let (m, r, _) = setup();
    let opts = SimOptions {
        tol: Tolerances {
            rtol: 1e-12,
            atol: 1e-12,
        },
        ..SimOptions::default()
    };
    let mut sim = EventSimulator::new(m, opts);
    let mut st = HybridState {
        t: 0.0,
        x: r.state(FREE, 0.0),
        mode: Mode::FREE,
    };
    let mut ev = Events::default();
    let mut worst: f64 = 0.0;
    for k in 1..=300 {
        let t = 0.01 * k as f64;
        sim.advance(&mut st, t, &mut Feedforward(&r), &mut ev)
            .unwrap();
        if (t - 1.0).abs() > 1e-9 {
            worst = worst.max((st.x - r.nominal_state(t)).amax());
        }
    }
    assert_eq!(st.mode, Mode(3));
    assert!(!ev.0.is_empty() && ev.0.len() <= 2, "{} events", ev.0.len());
    for e in &ev.0 {
        assert!((e.t - 1.0).abs() < 1e-6, "event at {}", e.t);
    }
    assert!(worst < 1e-6, "tracking error {worst}");
}

#[test]
fn psi_from_the_models_mass_matrix_and_the_thesis_value() {
    let (_, _, sum) = setup();
    // ERRATA: with the model's own mass matrix psi is about 1.941 rad.
    assert!((sum.psi - 1.941).abs() < 5e-4, "psi = {}", sum.psi);
    assert!(sum.psi > std::f64::consts::FRAC_PI_2);
    // (E.1)/(E.3) are reproduced when the plank's hinge inertia is counted twice:
    // m_P L_P^2/2 + J_P instead of m_P L_P^2/4 + J_P.
    let s = Scenario::builtin("thesis").unwrap();
    let mut doubled = PlankBlock::from_scenario(&s);
    doubled.plank_inertia += doubled.plank_mass * doubled.plank_length.powi(2) / 4.0;
    let c = superfluous_contact_angle::<PlankBlock, 4, 2, 3>(
        &doubled,
        &sum.pre.fixed_rows::<4>(0).into_owned(),
        0,
        1,
    );
    assert!((c.psi - 1.9843).abs() < 5e-5, "psi = {}", c.psi);
    assert!(
        (c.gradient[0] - -0.1596).abs() < 5e-5 && c.gradient[1].abs() < 1e-12,
        "{}",
        c.gradient
    );
    assert!(
        (c.gradient[2] - -0.0096).abs() < 5e-5 && c.gradient[3].abs() < 1e-12,
        "{}",
        c.gradient
    );
}

#[test]
fn the_nominal_impact_is_one_simultaneous_event() {
    // With the default simultaneity window (1e-9 s) both corners close in one
    // jump, even when the second root falls just past the end of the step.
    let (m, r, _) = setup();
    for tol in [1e-10, 1e-12] {
        let opts = SimOptions {
            tol: Tolerances {
                rtol: tol,
                atol: tol,
            },
            ..SimOptions::default()
        };
        let mut sim = EventSimulator::new(m.clone(), opts);
        let mut st = HybridState {
            t: 0.0,
            x: r.state(FREE, 0.0),
            mode: Mode::FREE,
        };
        let mut ev = Events::default();
        sim.advance(&mut st, 1.5, &mut Feedforward(&r), &mut ev)
            .unwrap();
        assert_eq!(
            ev.0.len(),
            1,
            "tol {tol}: {:?}",
            ev.0.iter().map(|e| (e.t, e.guards)).collect::<Vec<_>>()
        );
        assert_eq!(ev.0[0].guards, Mode(3));
    }
}
