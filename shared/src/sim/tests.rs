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
    // Right corner C_R is lowest for theta > 0: h_2 = y - l_P/2 - l_B/2 cos - L_B/2 sin(-theta)...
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
    let m = plank_block(500.0);
    let mut sim = EventSimulator::new(m, tight());
    let mut st = HybridState {
        t: 0.0,
        x: SVector::<f64, 8>::from([0.8, 2.0, 0.4, -0.2, 0.0, 0.0, 0.0, 0.0]),
        mode: Mode::FREE,
    };
    let mut out = Vec::new();
    for &t in grid {
        sim.advance(&mut st, t.min(t_end), &mut Vector3::zeros(), &mut ())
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
