//! Tests of the event-based simulator on the plank-block and the ground model.

use super::*;
use crate::hybrid::{HybridModel, Mode};
use crate::model::{Ground, MechanicalSystem, PlankBlock};
use crate::scenario::Scenario;
use nalgebra::{SVector, Vector3};

type Pb = HybridModel<PlankBlock, 4, 8, 2, 3>;

fn plank_block(damping: f64) -> Pb {
    let mut p = PlankBlock::from_scenario(&Scenario::builtin("thesis").unwrap());
    p.damping = damping;
    HybridModel::new(p)
}

#[derive(Default)]
struct Recorder {
    events: Vec<Event<8>>,
}
impl Observer<8> for Recorder {
    fn on_event(&mut self, e: &Event<8>) {
        self.events.push(*e);
    }
}

fn tight() -> SimOptions {
    SimOptions {
        tol: Tolerances {
            rtol: 1e-12,
            atol: 1e-12,
        },
        ..SimOptions::default()
    }
}

#[test]
fn free_flight_conserves_energy_without_damping_and_input() {
    let m = plank_block(0.0);
    let sys = m.system;
    let mut sim = EventSimulator::new(m, tight());
    let x0 = SVector::<f64, 8>::from([0.8, 2.0, 0.3, -0.2, 0.1, 0.0, 0.5, 0.3]);
    let e0 = sys.energy(
        &x0.fixed_rows::<4>(0).into_owned(),
        &x0.fixed_rows::<4>(4).into_owned(),
    );
    let mut st = HybridState {
        t: 0.0,
        x: x0,
        mode: Mode::FREE,
    };
    let mut u = Vector3::zeros();
    let mut rec = Recorder::default();
    sim.advance(&mut st, 0.4, &mut u, &mut rec).unwrap();
    assert!(rec.events.is_empty());
    let e1 = sys.energy(
        &st.x.fixed_rows::<4>(0).into_owned(),
        &st.x.fixed_rows::<4>(4).into_owned(),
    );
    assert!(
        (e1 - e0).abs() < 1e-9 * e0.abs().max(1.0),
        "energy drift {}",
        e1 - e0
    );
}

#[test]
fn ideal_held_contacts_do_no_work() {
    let m = plank_block(0.0);
    let sys = m.system;
    // Both corners on the plank with a consistent (constrained) velocity.
    let x_pre = SVector::<f64, 8>::from([1.0, 0.15, 0.0, -0.1, 0.3, 0.0, 0.0, -0.2]);
    let x0 = m.jump_map(Mode::full(2), &x_pre);
    let energy = |x: &SVector<f64, 8>| {
        sys.energy(
            &x.fixed_rows::<4>(0).into_owned(),
            &x.fixed_rows::<4>(4).into_owned(),
        )
    };
    let mut sim = EventSimulator::new(m, tight());
    let mut st = HybridState {
        t: 0.0,
        x: x0,
        mode: Mode::full(2),
    };
    sim.advance(&mut st, 1.0, &mut Vector3::zeros(), &mut ())
        .unwrap();
    assert!(
        (energy(&st.x) - energy(&x0)).abs() < 1e-8,
        "{} vs {}",
        energy(&st.x),
        energy(&x0)
    );
    assert!(sim.model.guard_values(&st.x).amax() < 1e-10);
}

#[test]
fn falling_block_on_ground_impacts_at_the_analytic_time() {
    let g = Ground::from_scenario(&Scenario::builtin("ground").unwrap());
    let m: HybridModel<Ground, 3, 6, 2, 3> = HybridModel::new(g);
    let (y0, th) = (1.0, 0.2);
    let x0 = SVector::<f64, 6>::from([1.0, y0, th, 0.0, 0.0, 0.0]);
    // The left corner C_L is lowest for theta > 0 (5.7):
    // h_1 = y - l_P/2 - l_B/2 cos(theta) - L_B/2 sin(theta).
    let drop = y0
        - g.floor_height
        - 0.5 * g.block_height * th.cos()
        - 0.5 * g.block_length * th.sin().abs();
    let t_exact = (2.0 * drop / g.gravity).sqrt();
    let mut sim = EventSimulator::new(m, tight());
    let mut st = HybridState {
        t: 0.0,
        x: x0,
        mode: Mode::FREE,
    };
    struct First(Option<Event<6>>);
    impl Observer<6> for First {
        fn on_event(&mut self, e: &Event<6>) {
            self.0.get_or_insert(*e);
        }
    }
    let mut first = First(None);
    sim.advance(&mut st, t_exact + 0.05, &mut Vector3::zeros(), &mut first)
        .unwrap();
    let e = first.0.expect("an impact");
    assert_eq!(
        e.guards,
        Mode::guard(0),
        "left corner C_L is lower for theta > 0"
    );
    assert!(
        (e.t - t_exact).abs() < 1e-12,
        "event at {} vs {}",
        e.t,
        t_exact
    );
}

#[test]
fn open_loop_drop_f5_hits_one_corner_then_closes_both() {
    // (F.5): mu = 0, x0 = (0.8, 2, 0.4, -0.2, 0, 0, 0, 0). The thesis's text says
    // the right corner is touched first, but with (5.7) a positive theta_l
    // lowers the *left* corner C_L (h_{l,1}), and theta_l stays positive during
    // the fall (theta_g = 0.2 is constant without input while phi rises from
    // -0.2 towards its equilibrium near -0.044): C_L impacts first (mode 01).
    let m = plank_block(500.0);
    let mut sim = EventSimulator::new(m, SimOptions::default());
    let mut st = HybridState {
        t: 0.0,
        x: SVector::<f64, 8>::from([0.8, 2.0, 0.4, -0.2, 0.0, 0.0, 0.0, 0.0]),
        mode: Mode::FREE,
    };
    let mut rec = Recorder::default();
    sim.advance(&mut st, 1.5, &mut Vector3::zeros(), &mut rec)
        .unwrap();
    let labels: Vec<String> = rec.events.iter().map(|e| e.after.label(2)).collect();
    assert_eq!(
        labels,
        vec!["01", "11"],
        "events {:?}",
        rec.events.iter().map(|e| e.t).collect::<Vec<_>>()
    );
    assert!(rec.events[0].t < rec.events[1].t);
    assert_eq!(st.mode, Mode::full(2));
}

/// Event-based reference for (F.5), sampled on a grid.
fn f5_event_based(t_end: f64, grid: &[f64]) -> Vec<SVector<f64, 8>> {
    f5_event_based_with(t_end, grid, Contacts::Held, &mut ())
}

/// [`f5_event_based`] with a contact law, its events to `observer`.
fn f5_event_based_with(
    t_end: f64,
    grid: &[f64],
    contacts: Contacts,
    observer: &mut impl Observer<8>,
) -> Vec<SVector<f64, 8>> {
    let m = plank_block(500.0);
    let mut sim = EventSimulator::new(
        m,
        SimOptions {
            contacts,
            ..tight()
        },
    );
    let mut st = HybridState {
        t: 0.0,
        x: SVector::<f64, 8>::from([0.8, 2.0, 0.4, -0.2, 0.0, 0.0, 0.0, 0.0]),
        mode: Mode::FREE,
    };
    let mut out = Vec::new();
    for &t in grid {
        sim.advance(&mut st, t.min(t_end), &mut Vector3::zeros(), observer)
            .unwrap();
        out.push(st.x);
    }
    out
}

/// The largest position error of Moreau-Jean with step `h` against the
/// event-based solution on `grid`.
pub(crate) fn f5_time_stepping_error(h: f64, grid: &[f64], reference: &[SVector<f64, 8>]) -> f64 {
    let ts = MoreauJean {
        model: plank_block(500.0),
        h,
    };
    let traj = ts.simulate(
        0.0,
        &SVector::<f64, 8>::from([0.8, 2.0, 0.4, -0.2, 0.0, 0.0, 0.0, 0.0]),
        *grid.last().unwrap(),
        &Vector3::zeros(),
    );
    grid.iter()
        .zip(reference)
        .map(|(&t, xr)| {
            let k = (t / h).round() as usize;
            (traj[k].1.fixed_rows::<4>(0) - xr.fixed_rows::<4>(0)).amax()
        })
        .fold(0.0, f64::max)
}

#[test]
fn time_stepping_converges_to_the_event_based_solution() {
    // Open loop (F.5), compared on a 10 ms grid over [0, 1.5] s.
    let grid: Vec<f64> = (1..=150).map(|k| k as f64 * 0.01).collect();
    let reference = f5_event_based(1.5, &grid);
    let errs: Vec<f64> = [1e-2, 1e-3, 5e-4, 1e-4]
        .iter()
        .map(|&h| f5_time_stepping_error(h, &grid, &reference))
        .collect();
    eprintln!("Moreau-Jean max position error vs event-based: {errs:?}");
    assert!(errs.windows(2).all(|w| w[1] < w[0]), "{errs:?}");
    assert!(
        errs[3] < errs[0] / 20.0,
        "first-order convergence expected: {errs:?}"
    );
}

#[test]
fn a_pulling_contact_after_completion_leaves_the_model() {
    // Both corners closed and the block lifted with 100 N: the contacts would pull.
    let m = plank_block(500.0);
    let x0 = m.jump_map(
        Mode::full(2),
        &SVector::<f64, 8>::from([1.0, 0.15, 0.0, -0.05, 0.0, 0.0, 0.0, 0.0]),
    );
    let mut sim = EventSimulator::new(m, SimOptions::default());
    let mut st = HybridState {
        t: 0.0,
        x: x0,
        mode: Mode::full(2),
    };
    let err = sim
        .advance(&mut st, 0.1, &mut Vector3::new(0.0, 100.0, 0.0), &mut ())
        .unwrap_err()
        .to_string();
    assert!(err.contains("pulls") && err.contains("lift off"), "{err}");
    // Without the domain check the mathematical model holds the contact and goes on.
    let mut sim = EventSimulator::new(
        plank_block(500.0),
        SimOptions {
            check_domain: false,
            ..SimOptions::default()
        },
    );
    let mut st = HybridState {
        t: 0.0,
        x: x0,
        mode: Mode::full(2),
    };
    sim.advance(&mut st, 0.1, &mut Vector3::new(0.0, 100.0, 0.0), &mut ())
        .unwrap();
    assert!(sim.forces.pulled);
}

type Gm = HybridModel<Ground, 3, 6, 2, 3>;

fn ground() -> Gm {
    HybridModel::new(Ground::from_scenario(&Scenario::builtin("ground").unwrap()))
}

/// A block in free flight over the floor, spinning at `omega`, whose left
/// corner C_L is lowest at `t_d`: then `depth` below the floor, with the
/// centre moving at `vy_d`. C_L's distance is `y - s - R cos(theta - phi)`
/// with `R = |(L_B/2, l_B/2)|`, `tan phi = L_B / l_B` ((5.7)).
fn spinning(g: &Ground, omega: f64, t_d: f64, depth: f64, vy_d: f64) -> SVector<f64, 6> {
    let (hl, hh) = (0.5 * g.block_length, 0.5 * g.block_height);
    let (r, phi) = (hl.hypot(hh), hl.atan2(hh));
    let y_d = g.floor_height + r - depth;
    let y0 = y_d - vy_d * t_d - 0.5 * g.gravity * t_d * t_d;
    SVector::<f64, 6>::from([
        1.0,
        y0,
        phi - omega * t_d,
        0.0,
        vy_d + g.gravity * t_d,
        omega,
    ])
}

/// Every event of the free (zero-input) motion from `x0` over `[0, t_end]`,
/// with steps of at most `h_max`, advanced in pieces of at most `piece`.
fn events_of(x0: SVector<f64, 6>, t_end: f64, h_max: f64, piece: f64) -> Vec<Event<6>> {
    let mut sim = EventSimulator::new(ground(), SimOptions { h_max, ..tight() });
    let mut st = HybridState {
        t: 0.0,
        x: x0,
        mode: Mode::FREE,
    };
    struct All(Vec<Event<6>>);
    impl Observer<6> for All {
        fn on_event(&mut self, e: &Event<6>) {
            self.0.push(*e);
        }
    }
    let mut all = All(vec![]);
    while st.t < t_end {
        let to = (st.t + piece).min(t_end);
        sim.advance(&mut st, to, &mut Vector3::zeros(), &mut all)
            .unwrap();
    }
    all.0
}

#[test]
fn a_corner_that_grazes_the_floor_inside_one_step_is_an_impact() {
    // C_L dips 1 um below the floor for about 0.4 ms around t = 0.1 s; free
    // flight is integrated exactly, so the steps grow to h_max = 0.05 s and
    // one of them spans the whole dip with the corner above the floor at
    // both of its ends.
    let g = ground().system;
    let x0 = spinning(&g, 10.0, 0.1, 1e-6, 0.0);
    assert!(ground().guard_values(&x0).min() > 0.05);
    let fine = events_of(x0, 0.15, 1e-4, 0.15);
    let coarse = events_of(x0, 0.15, 0.05, 0.15);
    assert_eq!(fine.len(), 1, "the fine-step reference sees the graze");
    assert!((fine[0].t - 0.1).abs() < 1e-3, "{}", fine[0].t);
    let first = coarse
        .first()
        .expect("the graze inside a 50 ms step is found");
    assert_eq!(first.guards, Mode::guard(0));
    assert!(
        (first.t - fine[0].t).abs() < 1e-10,
        "impact at {} vs the fine-step {}",
        first.t,
        fine[0].t
    );
}

#[test]
fn a_guard_with_several_roots_in_one_step_closes_at_the_first() {
    // Spinning at 150 rad/s while falling at 1 m/s, C_L dips 0.1 mm below the
    // floor at 0.205 s (two roots), comes back up and crosses again near
    // 0.245 s: three roots in the step [0.2, 0.25] (steps are 50 ms there).
    let g = ground().system;
    let x0 = spinning(&g, 150.0, 0.205, 1e-4, -1.0);
    let m = ground();
    assert!(m.guard_values(&x0).min() > 0.0);
    let fine = events_of(x0, 0.25, 1e-4, 0.25);
    assert!(
        (fine[0].t - 0.205).abs() < 1e-3 && fine[0].guards == Mode::guard(0),
        "{:?}",
        fine.iter().map(|e| (e.t, e.guards)).collect::<Vec<_>>()
    );
    // Advance to 0.2 s, then one call over [0.2, 0.25]: one 50 ms step.
    let mut sim = EventSimulator::new(m, tight());
    let mut st = HybridState {
        t: 0.0,
        x: x0,
        mode: Mode::FREE,
    };
    let mut rec = Recorder6::default();
    sim.advance(&mut st, 0.2, &mut Vector3::zeros(), &mut rec)
        .unwrap();
    assert!(rec.0.is_empty());
    sim.advance(&mut st, 0.25, &mut Vector3::zeros(), &mut rec)
        .unwrap();
    let first = rec.0.first().expect("an impact in [0.2, 0.25]");
    assert!(
        (first.t - fine[0].t).abs() < 1e-10,
        "impact at {} vs the first root {}",
        first.t,
        fine[0].t
    );
}

#[derive(Default)]
struct Recorder6(Vec<Event<6>>);
impl Observer<6> for Recorder6 {
    fn on_event(&mut self, e: &Event<6>) {
        self.0.push(*e);
    }
}

#[test]
fn a_guard_at_or_below_zero_but_separating_at_a_step_start_stays_open() {
    // Both corners 1 um into the floor, the block moving up at 0.5 m/s: it
    // leaves the floor and lands again near t = 2 * 0.5 / g = 0.102 s. The
    // first call is a 1 us tick, so that both ends of its step are below zero.
    let m = ground();
    let g = m.system;
    let y = g.floor_height + 0.5 * g.block_height - 1e-6;
    let x0 = SVector::<f64, 6>::from([1.0, y, 0.0, 0.0, 0.5, 0.0]);
    assert!(m.guard_values(&x0).max() < 0.0 && m.guard_rates(&x0).min() > 0.0);
    let mut sim = EventSimulator::new(m, tight());
    let mut st = HybridState {
        t: 0.0,
        x: x0,
        mode: Mode::FREE,
    };
    let mut rec = Recorder6::default();
    sim.advance(&mut st, 1e-6, &mut Vector3::zeros(), &mut rec)
        .unwrap();
    assert!(
        m_guard_below(&sim, &st.x),
        "still below the floor after 1 us"
    );
    sim.advance(&mut st, 0.09, &mut Vector3::zeros(), &mut rec)
        .unwrap();
    assert!(
        rec.0.is_empty(),
        "closed at {:?}",
        rec.0.iter().map(|e| e.t).collect::<Vec<_>>()
    );
    let t = 0.09;
    let y_exact = y + 0.5 * t - 0.5 * g.gravity * t * t;
    assert!(
        (st.x[1] - y_exact).abs() < 1e-12,
        "{} vs {y_exact}",
        st.x[1]
    );
    // It lands where free flight says: both corners at once.
    sim.advance(&mut st, 0.12, &mut Vector3::zeros(), &mut rec)
        .unwrap();
    let t_land = (0.5 + (0.25 - 2.0 * g.gravity * 1e-6f64).sqrt()) / g.gravity;
    assert_eq!(rec.0.len(), 1);
    assert_eq!(rec.0[0].guards, Mode::full(2));
    assert!(
        (rec.0[0].t - t_land).abs() < 1e-10,
        "{} vs {t_land}",
        rec.0[0].t
    );
}

fn m_guard_below(sim: &EventSimulator<Ground, 3, 6, 2, 3>, x: &SVector<f64, 6>) -> bool {
    sim.model.guard_values(x).max() < 0.0
}

/// When Moreau-Jean with step `h` first has contact `guard` pushing
/// (`closes`) or not pushing (`!closes`) after `after` on the (F.5) drop:
/// the midpoint of that step, where the scheme evaluates its contacts.
fn moreau_jean_contact_change(h: f64, guard: usize, closes: bool, after: f64) -> f64 {
    let ts = MoreauJean {
        model: plank_block(500.0),
        h,
    };
    let mut x = SVector::<f64, 8>::from([0.8, 2.0, 0.4, -0.2, 0.0, 0.0, 0.0, 0.0]);
    let mut mode = Mode::FREE;
    for k in 0..(1.5 / h) as usize {
        let t = k as f64 * h;
        (x, mode, _) = ts.step(t, &x, mode, &Vector3::zeros());
        if t + h > after && mode.is_closed(guard) == closes {
            return t + 0.5 * h;
        }
    }
    f64::INFINITY
}

#[test]
fn with_complementary_contacts_the_f5_drop_releases_and_moreau_jean_converges_to_it() {
    // (F.5): after C_L lands its held force pulls (about -2.5 N) until C_R
    // lands. With complementary contacts C_L opens instead, C_R lands, then
    // C_L again. Moreau-Jean releases by complementarity too: its contact
    // changes converge to these event times, and its positions to this
    // solution, to first order in dt.
    let grid: Vec<f64> = (1..=150).map(|k| k as f64 * 0.01).collect();
    let mut rec = Recorder::default();
    let released = f5_event_based_with(1.5, &grid, Contacts::Complementary, &mut rec);
    let kinds: Vec<(&str, String)> = rec
        .events
        .iter()
        .map(|e| (e.kind(), e.after.label(2)))
        .collect();
    let expected = [
        ("impact", "01"),
        ("release", "00"),
        ("impact", "10"),
        ("impact", "11"),
    ];
    assert_eq!(
        kinds,
        expected.map(|(k, m)| (k, m.to_string())),
        "{:?}",
        rec.events.iter().map(|e| e.t).collect::<Vec<_>>()
    );
    let release = rec.events[1];
    assert!(release.pre == release.post && release.guards == Mode::guard(0));
    let (land, open, right) = (rec.events[0].t, release.t, rec.events[2].t);
    assert!(
        open - land > 5e-3 && right - open > 5e-3,
        "{land} {open} {right}"
    );
    let hs = [1e-3, 5e-4, 2.5e-4, 1.25e-4];
    for &h in &hs {
        let mj = [
            moreau_jean_contact_change(h, 0, true, 0.0),
            moreau_jean_contact_change(h, 0, false, land + 2.0 * h),
            moreau_jean_contact_change(h, 1, true, 0.0),
        ];
        for (got, want) in mj.iter().zip([land, open, right]) {
            assert!(
                (got - want).abs() <= 2.0 * h,
                "h = {h}: Moreau-Jean's contact changes {mj:?} vs events {:?}",
                [land, open, right]
            );
        }
    }
    let errs: Vec<f64> = hs
        .iter()
        .map(|&h| f5_time_stepping_error(h, &grid, &released))
        .collect();
    // Least-squares slope of log(error) over log(h).
    let (lx, ly): (Vec<f64>, Vec<f64>) =
        hs.iter().zip(&errs).map(|(h, e)| (h.ln(), e.ln())).unzip();
    let (mx, my) = (lx.iter().sum::<f64>() / 4.0, ly.iter().sum::<f64>() / 4.0);
    let slope = lx
        .iter()
        .zip(&ly)
        .map(|(x, y)| (x - mx) * (y - my))
        .sum::<f64>()
        / lx.iter().map(|x| (x - mx).powi(2)).sum::<f64>();
    assert!(
        slope > 0.8 && errs[3] < errs[0] / 3.0,
        "first order expected: slope {slope:.2}, errors {errs:?}"
    );
}

/// Checks every accepted step and event of a run (the property tests).
#[derive(Default)]
struct Audit {
    events: Vec<Event<8>>,
    /// Largest |h_s| of a closed contact at the end of a step.
    worst_closed_gap: f64,
}

impl Observer<8> for Audit {
    fn on_step(&mut self, dense: &DenseStep<8>, t_stop: f64, mode: Mode) {
        let m = plank_block(500.0);
        let g = m.guard_values(&dense.eval(t_stop));
        for i in (0..2).filter(|&i| mode.is_closed(i)) {
            self.worst_closed_gap = self.worst_closed_gap.max(g[i].abs());
        }
    }
    fn on_event(&mut self, e: &Event<8>) {
        self.events.push(*e);
    }
}

mod properties {
    use super::*;
    use proptest::prelude::*;
    use proptest::test_runner::{Config, RngSeed};

    proptest! {
        #![proptest_config(Config {
            cases: 6,
            rng_seed: RngSeed::Fixed(15),
            failure_persistence: None,
            ..Config::default()
        })]
        /// Drops near (F.5) with complementary contacts: Moreau-Jean at
        /// dt = 1e-4 agrees with the event-based solution to first order
        /// (its error is about 6 dt on (F.5)); closed contacts stay within
        /// the Baumgarte tolerance; every impacting guard approaches, except
        /// the partners of a simultaneous closing.
        #[test]
        fn drops_near_f5(
            dq in proptest::array::uniform4(-0.05f64..0.05),
            dv in proptest::array::uniform4(-0.2f64..0.2),
        ) {
            let mut x0 = SVector::<f64, 8>::from([0.8, 2.0, 0.4, -0.2, 0.0, 0.0, 0.0, 0.0]);
            for i in 0..4 {
                x0[i] += dq[i];
                x0[4 + i] += dv[i];
            }
            let model = plank_block(500.0);
            let grid: Vec<f64> = (1..=120).map(|k| k as f64 * 0.01).collect();
            let mut sim = EventSimulator::new(
                model.clone(),
                SimOptions { contacts: Contacts::Complementary, check_domain: false, ..tight() },
            );
            let mut st = HybridState { t: 0.0, x: x0, mode: Mode::FREE };
            let mut audit = Audit::default();
            let mut reference = vec![];
            for &t in &grid {
                sim.advance(&mut st, t, &mut Vector3::zeros(), &mut audit).unwrap();
                reference.push(st.x);
            }
            let h = 1e-4;
            let mj = MoreauJean { model: model.clone(), h }
                .simulate(0.0, &x0, 1.2, &Vector3::zeros());
            let err = grid.iter().zip(&reference).map(|(&t, xr)| {
                (mj[(t / h).round() as usize].1.fixed_rows::<4>(0) - xr.fixed_rows::<4>(0)).amax()
            }).fold(0.0, f64::max);
            prop_assert!(err < 30.0 * h, "Moreau-Jean error {err:.3e} at dt = {h}");
            prop_assert!(!audit.events.is_empty());
            prop_assert!(audit.worst_closed_gap < 1e-6, "closed gap {:.3e}", audit.worst_closed_gap);
            for e in audit.events.iter().filter(|e| !e.is_release()) {
                let rate = model.guard_rates(&e.pre);
                for i in (0..2).filter(|&i| e.guards.is_closed(i)) {
                    prop_assert!(
                        rate[i] < 0.0 || e.guards.count() > 1,
                        "guard {i} closes at {} with rate {}", e.t, rate[i]
                    );
                }
            }
        }
    }
}
