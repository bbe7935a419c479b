use super::*;
use crate::reference::SegmentKey;
use crate::scenario::TripodScenario;
use crate::sim::{Event, EventSimulator, HybridState, InputLaw, Observer, SimOptions};

fn setup() -> (TripodModel, ExtendedReference<14, 6>, TripodImpact) {
    let s = TripodScenario::builtin();
    let model = TripodModel::new(Tripod::from_scenario(&s));
    let (r, imp) = design(&model, &s).unwrap();
    (model, r, imp)
}

const FREE: SegmentKey = SegmentKey {
    macro_index: 0,
    mode: Mode::FREE,
};
const CONTACT: SegmentKey = SegmentKey {
    macro_index: 1,
    mode: Mode(0b111),
};

const TIGHT: Tolerances = Tolerances {
    rtol: 1e-12,
    atol: 1e-12,
};

fn assert_close(label: &str, got: f64, want: f64) {
    assert!((got - want).abs() < 1e-12, "{label}: {got} vs {want}");
}

#[test]
fn boundary_conditions_of_tripod_md_hold() {
    let (m, r, imp) = setup();
    let a0 = r.state(FREE, 0.0);
    for (k, want) in [0.8, 0.1, 2.0, 0.2, 0.3, -0.2, -0.2]
        .into_iter()
        .enumerate()
    {
        assert_close(&format!("alpha(t0)[{k}]"), a0[k], want);
    }
    assert!(a0.fixed_rows::<7>(7).amax() < 1e-15, "starts at rest");
    // Landing flat: z_l = (l_P + l_B)/2, beta = gamma = 0, the given pose and rates.
    let pre = imp.pre;
    for (k, want) in [(0, 0.8), (1, 0.15), (2, 0.15), (3, 0.1), (4, 0.0), (5, 0.0)] {
        assert_close(&format!("alpha(tau-)[{k}]"), pre[k], want);
    }
    for (k, want) in [
        (7, 0.0),
        (8, 0.0),
        (9, -3.0),
        (10, 0.0),
        (11, 0.0),
        (12, 0.0),
    ] {
        assert_close(&format!("alphadot(tau-)[{k}]"), pre[k], want);
    }
    assert!(
        m.guard_values(&pre).amax() < 1e-12,
        "all three feet on the plank at tau"
    );
    // After the impact the held coordinates rest; positions are kept.
    let post = imp.post;
    assert_eq!(post.fixed_rows::<7>(0), pre.fixed_rows::<7>(0));
    assert!(post[9].abs() < 1e-12 && post[11].abs() < 1e-12 && post[12].abs() < 1e-12);
    assert!((r.state(CONTACT, 1.0) - post).amax() < 1e-12);
    // End (x, y, alpha, phi(tau+) - phi_drop), every rate zero.
    let end = r.state(CONTACT, 3.0);
    for (k, want) in [(0, 2.4), (1, -0.1), (2, 0.15), (3, 0.3), (4, 0.0), (5, 0.0)] {
        assert_close(&format!("alpha(tf)[{k}]"), end[k], want);
    }
    assert_close("phi(tf)", end[6], post[6] - std::f64::consts::FRAC_PI_6);
    assert!(end.fixed_rows::<7>(7).amax() < 1e-12);
    // Impulses and contact forces are positive (the design refuses otherwise).
    assert!(imp.impulses.min() > 0.0, "{}", imp.impulses);
    assert!(imp.min_contact_force > 0.0);
}

#[test]
fn the_free_plank_row_holds_by_itself_whatever_the_body_input() {
    // The feedforward solves only the six body rows (TRIPOD.md step 2); the
    // plank row then holds by itself because the actuator is grounded: in
    // free flight nothing acts on the plank, so under the feedforward, or
    // any other input, the plank moves exactly as (D.3). (That the body rows
    // hold is design_segments_satisfy_their_mode_vector_fields_....)
    let (m, r, _) = setup();
    let other = Input::from([3.0, -2.0, 5.0, 0.4, -0.3, 0.2]);
    for k in 0..=30 {
        let t = 0.1 * k as f64;
        let x = r.state(FREE, t);
        let d3 = segments::plank_rate(&m.system, &nalgebra::Vector2::new(x[6], x[13]))[1];
        for u in [r.input(FREE, t), r.input(FREE, t) + other] {
            let f = m.vector_field(Mode::FREE, &x, &u);
            assert!(
                (f[13] - d3).abs() < 1e-10 * (1.0 + d3.abs()),
                "t = {t}, u = {u}: {} vs {d3}",
                f[13]
            );
        }
    }
}

/// Central difference of a segment's state.
fn rate(r: &ExtendedReference<14, 6>, key: SegmentKey, t: f64) -> State {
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
fn the_feedforward_rate_is_the_derivative_of_the_feedforward() {
    let (_, r, _) = setup();
    for key in [FREE, CONTACT] {
        let seg = r.segment(key).unwrap();
        for k in 1..30 {
            let t = 0.1 * k as f64;
            let d = 1e-4;
            let fd = (seg.input(t - 2.0 * d) - seg.input(t - d) * 8.0 + seg.input(t + d) * 8.0
                - seg.input(t + 2.0 * d))
                / (12.0 * d);
            let exact = seg.input_rate(t);
            assert!(
                (fd - exact).amax() < 1e-6 * (1.0 + exact.amax()),
                "{key:?} t = {t}: {fd} vs {exact}"
            );
        }
    }
}

#[test]
fn extensions_agree_with_forward_and_backward_integration() {
    let (m, r, imp) = setup();
    let mut f000 = |t: f64, x: &State| m.vector_field(Mode::FREE, x, &r.input(FREE, t));
    let fwd = DenseTrajectory::integrate(&mut f000, 1.0, &imp.pre, 1.5, TIGHT, 0.01).unwrap();
    assert!(
        (fwd.eval(1.5) - r.state(FREE, 1.5)).amax() < 1e-7,
        "000 forward"
    );
    // Backward in contact, briefly: the damped contact flow amplifies errors
    // backward (as for the plank-block), so the design itself is the extension.
    let mut f111 = |t: f64, x: &State| m.vector_field(CONTACT.mode, x, &r.input(CONTACT, t));
    let back = DenseTrajectory::integrate(&mut f111, 1.0, &imp.post, 0.95, TIGHT, 0.01).unwrap();
    assert!(
        (back.eval(0.95) - r.state(CONTACT, 0.95)).amax() < 1e-7,
        "111 backward"
    );
}

#[test]
fn the_six_unspecified_segments_start_at_the_associative_jump() {
    let (m, r, imp) = setup();
    let keys: Vec<Mode> = r
        .keys()
        .iter()
        .filter(|k| k.macro_index == 1)
        .map(|k| k.mode)
        .collect();
    assert_eq!(keys, (1..8).map(Mode).collect::<Vec<_>>());
    for mode in (1..7).map(Mode) {
        let key = SegmentKey {
            macro_index: 1,
            mode,
        };
        assert!((r.state(key, 1.0) - m.jump_map(mode, &imp.pre)).amax() < 1e-14);
        assert!((m.jump_map(Mode(7), &r.state(key, 1.0)) - imp.post).amax() < 1e-12);
        assert_eq!(r.input(key, 0.7), r.input(FREE, 0.7));
        assert_eq!(
            r.segment(key).unwrap().input_rate(0.9),
            r.segment(FREE).unwrap().input_rate(0.9)
        );
        // Integrated both ways: defined a little before and after tau.
        assert!(
            r.state(key, 0.99).iter().all(|v| v.is_finite()),
            "{mode:?} before tau"
        );
        assert!(
            r.state(key, 1.01).iter().all(|v| v.is_finite()),
            "{mode:?} after tau"
        );
    }
}

/// The open-loop feedforward (3.18).
struct Feedforward<'a>(&'a ExtendedReference<14, 6>);
impl InputLaw<14, 6> for Feedforward<'_> {
    fn input(&self, t: f64, _x: &State, mode: Mode) -> Input {
        self.0
            .input(if mode == Mode(7) { CONTACT } else { FREE }, t)
    }
}

#[derive(Default)]
struct Events(Vec<Event<14>>);
impl Observer<14> for Events {
    fn on_event(&mut self, e: &Event<14>) {
        self.0.push(*e);
    }
}

#[test]
fn the_nominal_plant_closes_all_three_feet_at_tau_and_tracks_alpha() {
    let (m, r, _) = setup();
    let mut sim = EventSimulator::new(
        m,
        SimOptions {
            tol: TIGHT,
            ..SimOptions::default()
        },
    );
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
    assert_eq!(st.mode, Mode(7));
    assert_eq!(
        ev.0.len(),
        1,
        "one simultaneous event: {:?}",
        ev.0.iter().map(|e| (e.t, e.guards)).collect::<Vec<_>>()
    );
    assert_eq!(ev.0[0].guards, Mode(7));
    assert!((ev.0[0].t - 1.0).abs() < 1e-6, "event at {}", ev.0[0].t);
    assert!(worst < 1e-6, "tracking error {worst}");
    // The held feet push all along, as the design's contact forces say.
    assert!(sim.forces.min_by_mode[7] > 0.0 && !sim.forces.pulled);
}

#[test]
fn the_reported_minimum_contact_force_is_the_minimum_along_the_contact_design() {
    let (m, r, imp) = setup();
    let mut lowest = f64::INFINITY;
    for k in 0..=2000 {
        let t = 1.0 + 1e-3 * k as f64;
        let x = r.state(CONTACT, t);
        let l = m
            .dynamics(Mode(7), &x, &r.input(CONTACT, t))
            .unwrap()
            .contact_forces;
        lowest = lowest.min(l.min());
    }
    assert!(
        imp.min_contact_force <= lowest + 1e-9,
        "{} vs {lowest}",
        imp.min_contact_force
    );
    assert!(
        imp.min_contact_force > lowest - 1e-3,
        "{} vs {lowest}",
        imp.min_contact_force
    );
    assert!((1.0..=3.0).contains(&imp.min_contact_force_time));
    assert!((1..=3).contains(&imp.min_contact_force_foot));
}

fn refused(edit: impl Fn(&mut TripodScenario)) -> String {
    let mut s = TripodScenario::builtin();
    edit(&mut s);
    let model = TripodModel::new(Tripod::from_scenario(&s));
    match design(&model, &s) {
        Err(e) => e.to_string(),
        Ok(_) => panic!("expected a refusal"),
    }
}

#[test]
fn a_contact_reference_that_pulls_is_refused_naming_the_time() {
    // Raising the plank by 0.3 rad in 0.4 s: the feet would have to pull it
    // up (the body only rests on it), from t = 1.065 s on.
    let e = refused(|s| {
        s.reference.tf = 1.4;
        s.reference.end.phi_drop = -0.3;
    });
    assert!(
        e.contains("foot 2 turns negative at t = 1.065") && e.contains("reference.end"),
        "{e}"
    );
}

#[test]
fn a_landing_that_would_pull_a_foot_is_refused() {
    // Foot 2 moving away from the plank at tau (its normal velocity
    // zdot - f_x betadot + f_y gammadot = +1.4 m/s, which the scenario's
    // validation refuses first; the design checks on its own).
    let e = refused(|s| {
        s.reference.impact.betadot = 8.0;
        s.reference.impact.gammadot = 10.0;
    });
    assert!(e.contains("foot 2's impulse is -0.08"), "{e}");
}
