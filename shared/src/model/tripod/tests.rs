//! The tripod's closed forms against its Lagrangian, finite differences,
//! energy conservation and the plank's own equation (D.3).

use super::*;
use crate::hybrid::HybridModel;
use crate::math::samples;
use crate::scenario::TripodScenario;
use crate::sim::{DenseTrajectory, EventSimulator, HybridState, SimOptions, Tolerances};
use nalgebra::Vector2;

type Model = HybridModel<Tripod, 7, 14, 3, 6>;

fn tripod() -> Tripod {
    Tripod::from_scenario(&TripodScenario::builtin())
}

/// Random states: the body anywhere above the plank in any moderate
/// orientation, the plank tilted, every velocity of order 1.
fn random_states(seed: u64, n: usize) -> Vec<(SVector<f64, 7>, SVector<f64, 7>)> {
    let r = samples(seed, 14 * n, -1.0, 1.0);
    r.chunks(14)
        .map(|e| {
            let q = SVector::<f64, 7>::from([
                1.5 + e[0],
                0.3 * e[1],
                0.4 + 0.3 * e[2],
                1.5 * e[3],
                0.8 * e[4],
                0.8 * e[5],
                0.4 * e[6],
            ]);
            let v = SVector::<f64, 7>::from_fn(|i, _| 2.0 * e[7 + i]);
            (q, v)
        })
        .collect()
}

const TIGHT: Tolerances = Tolerances {
    rtol: 1e-12,
    atol: 1e-12,
};

#[test]
fn mass_matrix_is_symmetric_positive_definite() {
    let t = tripod();
    for (q, _) in random_states(3, 50) {
        let m = t.mass_matrix(&q);
        assert!((m - m.transpose()).amax() < 1e-15, "{m}");
        let eig = m.symmetric_eigenvalues();
        assert!(eig.min() > 1e-3, "eigenvalues {eig} at {q}");
    }
}

#[test]
fn closed_forms_equal_the_world_frame_lagrangian() {
    let t = tripod();
    let world = WorldTripod(t);
    for (q, v) in random_states(5, 30) {
        let w = world.terms(&q, &v);
        let scale = |a: f64| 1e-12 * (1.0 + a);
        let m = t.mass_matrix(&q);
        assert!((m - w.mass_matrix).amax() < scale(m.amax()), "M at {q}");
        let h = t.bias_forces(&q, &v);
        assert!(
            (h - w.bias_forces).amax() < scale(h.amax()),
            "H at {q} {v}: {h} vs {}",
            w.bias_forces
        );
        let s = t.input_matrix(&q);
        assert!((s - w.input_matrix).amax() < scale(1.0), "S at {q}");
        assert!((t.contact_distances(&q) - w.contact_distances).amax() < 1e-14);
        assert!((t.contact_jacobian(&q) - w.contact_jacobian).amax() < 1e-14);
        let c = t.contact_curvature(&q, &v);
        assert!((c - w.contact_curvature).amax() < scale(c.amax()));
    }
}

#[test]
fn contact_jacobian_matches_finite_differences_of_h() {
    let t = tripod();
    for (q, v) in random_states(11, 20) {
        let w = t.contact_jacobian(&q);
        for j in 0..7 {
            let d = 1e-6;
            let mut qp = q;
            let mut qm = q;
            qp[j] += d;
            qm[j] -= d;
            let fd = (t.contact_distances(&qp) - t.contact_distances(&qm)) / (2.0 * d);
            for i in 0..3 {
                assert!((fd[i] - w[(j, i)]).abs() < 1e-9, "W[{j},{i}] at {q}");
            }
        }
        // The curvature is (d/dt W^T) v.
        let d = 1e-6;
        let wdot =
            (t.contact_jacobian(&(q + v * d)) - t.contact_jacobian(&(q - v * d))) / (2.0 * d);
        assert!((t.contact_curvature(&q, &v) - wdot.transpose() * v).amax() < 1e-8);
    }
}

fn split(x: &TripodState) -> (SVector<f64, 7>, SVector<f64, 7>) {
    Model::split(x)
}

#[test]
fn free_flight_conserves_energy_without_damping_and_input() {
    let mut t = tripod();
    t.damping = 0.0;
    let mut sim = EventSimulator::new(
        Model::new(t),
        // The flow itself, wherever the angles go (no domain check).
        SimOptions {
            tol: TIGHT,
            check_domain: false,
            ..SimOptions::default()
        },
    );
    for (q, v) in random_states(17, 5) {
        let mut q = q;
        q[2] += 10.0; // high above the plank: no foot lands within the horizon
        let x0 = Model::join(&q, &v);
        let mut st = HybridState {
            t: 0.0,
            x: x0,
            mode: Mode::FREE,
        };
        let e0 = t.energy(&q, &v);
        sim.advance(&mut st, 0.3, &mut SVector::<f64, 6>::zeros(), &mut ())
            .unwrap();
        assert_eq!(st.mode, Mode::FREE);
        let (q1, v1) = split(&st.x);
        let e1 = t.energy(&q1, &v1);
        assert!(
            (e1 - e0).abs() < 1e-9 * e0.abs().max(1.0),
            "energy {e0} -> {e1}"
        );
        assert!((st.x - x0).amax() > 0.1, "the state moved");
    }
}

/// The free plank (D.3).
fn d3(t: &Tripod, x: &Vector2<f64>) -> Vector2<f64> {
    let acc = (-t.damping * x[1]
        - 0.5 * t.plank_mass * t.gravity * t.plank_size[0] * x[0].cos()
        - t.stiffness * x[0])
        / t.plank_hinge_inertia();
    Vector2::new(x[1], acc)
}

#[test]
fn the_plank_alone_is_d3() {
    // Without the body the phi equation is (D.3) and nothing couples to it.
    let mut alone = tripod();
    alone.body_mass = 0.0;
    alone.body_inertia = [0.0; 3];
    for (q, v) in random_states(23, 20) {
        let m = alone.mass_matrix(&q);
        let h = alone.bias_forces(&q, &v);
        assert!((m[(PHI, PHI)] - alone.plank_hinge_inertia()).abs() < 1e-12);
        assert!(m.row(PHI).iter().take(PHI).all(|e| e.abs() < 1e-15));
        let phidd = d3(&alone, &Vector2::new(q[PHI], v[PHI]))[1];
        assert!((m[(PHI, PHI)] * phidd - h[PHI]).abs() < 1e-12, "{q} {v}");
    }
    // With the body in free flight under any input (the actuator is
    // grounded) the plank still moves exactly as (D.3): the coupling terms
    // of the local coordinates cancel.
    let t = tripod();
    let mut sim = EventSimulator::new(
        Model::new(t),
        // The flow itself, wherever the angles go (no domain check).
        SimOptions {
            tol: TIGHT,
            check_domain: false,
            ..SimOptions::default()
        },
    );
    let (q, v) = random_states(29, 1)[0];
    let mut q = q;
    q[2] += 10.0;
    let mut st = HybridState {
        t: 0.0,
        x: Model::join(&q, &v),
        mode: Mode::FREE,
    };
    let mut u = SVector::<f64, 6>::from([3.0, -2.0, 30.0, 0.5, -0.4, 0.3]);
    sim.advance(&mut st, 0.5, &mut u, &mut ()).unwrap();
    let mut f = |_t: f64, x: &Vector2<f64>| d3(&t, x);
    let plank =
        DenseTrajectory::integrate(&mut f, 0.0, &Vector2::new(q[PHI], v[PHI]), 0.5, TIGHT, 0.01)
            .unwrap();
    let expected = plank.eval(0.5);
    assert!(
        (st.x[PHI] - expected[0]).abs() < 1e-9 && (st.x[7 + PHI] - expected[1]).abs() < 1e-8,
        "phi {} vs {}",
        st.x[PHI],
        expected[0]
    );
}

#[test]
fn baumgarte_eta_follows_f4_at_the_far_end() {
    let t = tripod();
    // J_h = 1.5 * 9/4 + 1.5/12 (9 + 0.01); body at x = 3 - 0.3, a = 0.15.
    let jh = 1.5 * 9.0 / 4.0 + 1.5 / 12.0 * (9.0 + 0.01);
    let jb = 2.0 / 12.0 * (0.36 + 0.04);
    let j = jh + jb + 2.0 * (2.7f64.powi(2) + 0.0225);
    assert!((t.baumgarte_eta() - (500.0 / j).sqrt()).abs() < 1e-12);
}

#[test]
fn validity_refuses_a_closed_foot_off_the_plank() {
    let t = tripod();
    let v = SVector::zeros();
    let flat = |x: f64, y: f64| SVector::<f64, 7>::from([x, y, 0.15, 0.0, 0.0, 0.0, 0.0]);
    assert!(t.validity(&flat(1.0, 0.0), &v, Mode::full(3)).is_ok());
    // Foot 3 (x = +0.3) beyond the far end.
    let e = t.validity(&flat(2.8, 0.0), &v, Mode(0b100)).unwrap_err();
    assert!(e.0.contains("foot 3 is off the plank"), "{e}");
    // Feet 1 and 2 are still on it, and an open foot may be anywhere.
    assert!(t.validity(&flat(2.8, 0.0), &v, Mode(0b011)).is_ok());
    let e = t.validity(&flat(1.0, 0.35), &v, Mode(0b010)).unwrap_err();
    assert!(e.0.contains("foot 2"), "{e}");
    let e = t
        .validity(
            &SVector::from([1.0, 0.0, 0.15, 0.0, 1.6, 0.0, 0.0]),
            &v,
            Mode::FREE,
        )
        .unwrap_err();
    assert!(e.0.contains("turned over"), "{e}");
}

/// The closed-form body inverse dynamics against the general solve it
/// replaced: `S_body u = (M a - H)_body` by Gaussian elimination on the
/// full matrices, at random states and accelerations.
#[test]
fn body_feedforward_equals_the_general_solve_of_the_body_rows() {
    let t = tripod();
    let accelerations = samples(11, 7 * 40, -3.0, 3.0);
    for ((q, v), a) in random_states(9, 40)
        .into_iter()
        .zip(accelerations.chunks(7))
    {
        let a = SVector::<f64, 7>::from_column_slice(a);
        let rhs = t.mass_matrix(&q) * a - t.bias_forces(&q, &v);
        let body = t.input_matrix(&q).fixed_rows::<6>(0).into_owned();
        let general = crate::math::lu_solve(&body, &rhs.fixed_rows::<6>(0).into_owned()).unwrap();
        let closed = t.body_feedforward(&q, &v, &a);
        let err = (closed - general).amax();
        assert!(
            err < 1e-12 * general.amax(),
            "at {q}: {closed} vs {general} ({err:e})"
        );
        // And it solves the six body rows (the design's equations).
        let residual = (body * closed - rhs.fixed_rows::<6>(0)).amax();
        assert!(residual < 1e-12 * (1.0 + rhs.amax()), "{residual:e}");
    }
}

/// `equation_terms` shares one evaluation of the kinematics between the
/// terms and must give exactly the single-term methods' values.
#[test]
fn equation_terms_equal_the_single_terms_bit_for_bit() {
    let t = tripod();
    for (q, v) in random_states(13, 20) {
        let e = t.equation_terms(&q, &v, true);
        assert_eq!(e.mass, t.mass_matrix(&q));
        assert_eq!(e.bias, t.bias_forces(&q, &v));
        assert_eq!(e.input, t.input_matrix(&q));
        let c = e.contacts.expect("asked for");
        assert_eq!(c.jacobian, t.contact_jacobian(&q));
        assert_eq!(c.curvature, t.contact_curvature(&q, &v));
        assert_eq!(c.distances, t.contact_distances(&q));
        assert!(t.equation_terms(&q, &v, false).contacts.is_none());
    }
}
