//! The jump gains do not depend on how many guards the model has besides
//! the event's own: a block edge with 2 contact points and the same edge
//! with 32 (30 of them raised, never reached) give the same gains, and a
//! gain table whose modes name guards the model does not have is refused.

use super::EventGains;
use crate::hybrid::{HybridModel, Mode};
use crate::math::Real;
use crate::model::{DomainViolation, MechanicalSystem};
use crate::reference::{ExtendedReference, NominalEvent, Segment, SegmentKey};
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

const MASS: f64 = 2.0;
const INERTIA: f64 = 0.07;
const G: f64 = 9.81;
const HALF_HEIGHT: f64 = 0.1;

/// A planar block `q = (x, y, theta)` with contact points at body-frame
/// `(s_i, r_i - l/2)` above the floor `y = 0`.
#[derive(Debug, Clone, Copy)]
struct Edge<const NC: usize> {
    points: [(f64, f64); NC],
}

impl<const NC: usize> Edge<NC> {
    /// The two lower corners at guard indices `0` and `NC - 1`; every other
    /// point is raised by 1 m.
    fn new() -> Self {
        let mut points = [(0.0, 1.0); NC];
        points[0] = (-0.3, 0.0);
        points[NC - 1] = (0.3, 0.0);
        Self { points }
    }
}

impl<const NC: usize> MechanicalSystem<3, NC, 3> for Edge<NC> {
    fn mass_matrix<T: Real>(&self, _q: &Vector3<T>) -> Matrix3<T> {
        Matrix3::from_diagonal(&Vector3::new(MASS, MASS, INERTIA).map(T::from))
    }
    fn bias_forces<T: Real>(&self, _q: &Vector3<T>, _v: &Vector3<T>) -> Vector3<T> {
        Vector3::new(0.0, -MASS * G, 0.0).map(T::from)
    }
    fn input_matrix<T: Real>(&self, _q: &Vector3<T>) -> Matrix3<T> {
        Matrix3::identity()
    }
    fn contact_distances<T: Real>(&self, q: &Vector3<T>) -> SVector<T, NC> {
        let (s, c) = (q[2].sin(), q[2].cos());
        SVector::from_fn(|i, _| {
            let (a, b) = self.points[i];
            q[1] + s * a + c * (b - HALF_HEIGHT)
        })
    }
    fn contact_jacobian<T: Real>(&self, q: &Vector3<T>) -> SMatrix<T, 3, NC> {
        let (s, c) = (q[2].sin(), q[2].cos());
        SMatrix::from_fn(|r, i| {
            let (a, b) = self.points[i];
            match r {
                0 => T::zero(),
                1 => T::one(),
                _ => c * a - s * (b - HALF_HEIGHT),
            }
        })
    }
    fn contact_curvature<T: Real>(&self, q: &Vector3<T>, v: &Vector3<T>) -> SVector<T, NC> {
        let (s, c) = (q[2].sin(), q[2].cos());
        SVector::from_fn(|i, _| {
            let (a, b) = self.points[i];
            -(s * a + c * (b - HALF_HEIGHT)) * v[2] * v[2]
        })
    }
    fn energy(&self, q: &Vector3<f64>, v: &Vector3<f64>) -> f64 {
        0.5 * (MASS * (v[0] * v[0] + v[1] * v[1]) + INERTIA * v[2] * v[2]) + MASS * G * q[1]
    }
    fn baumgarte_eta(&self) -> f64 {
        5.0
    }
    fn validity(
        &self,
        _q: &Vector3<f64>,
        _v: &Vector3<f64>,
        _mode: Mode,
    ) -> Result<(), DomainViolation> {
        Ok(())
    }
    fn coordinate_names(&self) -> [&'static str; 3] {
        ["x", "y", "theta"]
    }
    fn contact_names(&self) -> [&'static str; NC] {
        ["point"; NC]
    }
}

/// Falls flat without input, both corners touching at `t = 1` with
/// `ydot = -1` (and drifting in x and theta so the gains are not trivial).
struct Fall;
impl Segment<6, 3> for Fall {
    fn state(&self, t: f64) -> SVector<f64, 6> {
        let s = t - 1.0;
        SVector::from([
            0.4 * s,
            HALF_HEIGHT - s - 0.5 * G * s * s,
            0.0,
            0.4,
            -1.0 - G * s,
            0.0,
        ])
    }
    fn input(&self, _t: f64) -> Vector3<f64> {
        Vector3::zeros()
    }
}

/// Rests on both corners, its weight carried by the floor.
struct Rest;
impl Segment<6, 3> for Rest {
    fn state(&self, t: f64) -> SVector<f64, 6> {
        SVector::from([0.4 * (t - 1.0), HALF_HEIGHT, 0.0, 0.4, 0.0, 0.0])
    }
    fn input(&self, _t: f64) -> Vector3<f64> {
        Vector3::new(0.0, 5.0, 0.3)
    }
}

fn gains<const NC: usize>() -> EventGains<6> {
    let model: HybridModel<Edge<NC>, 3, 6, NC, 3> = HybridModel::new(Edge::<NC>::new());
    let after = Mode::guard(0).union(Mode::guard(NC - 1));
    let mut r = ExtendedReference::new(
        0.0,
        2.0,
        vec![NominalEvent {
            tau: 1.0,
            before: Mode::FREE,
            after,
        }],
    );
    r.insert(
        SegmentKey {
            macro_index: 0,
            mode: Mode::FREE,
        },
        Box::new(Fall),
    );
    r.insert(
        SegmentKey {
            macro_index: 1,
            mode: after,
        },
        Box::new(Rest),
    );
    EventGains::compute(&model, &r, 1).expect("the corners close transversally")
}

#[test]
fn a_model_with_32_guards_has_the_gains_of_its_two_event_guards() {
    let two = gains::<2>();
    let wide = gains::<32>();
    assert!(two.is_complete() && wide.is_complete());
    assert_eq!(wide.individual.len(), 4);
    assert_eq!(wide.sequences.len(), 2);
    for (a, b) in two.sequences.iter().zip(&wide.sequences) {
        assert_eq!(a.sequence.0.len(), b.sequence.0.len());
        assert!((a.gain - b.gain).amax() < 1e-14, "{}\n{}", a.gain, b.gain);
    }
    // Not trivially equal: the first impact differs between the corners
    // (the sequence gains agree, as on any flat floor (E.13)).
    let first = |g: &EventGains<6>, i: usize| g.individual[i].gain;
    assert!((first(&wide, 0) - first(&wide, 1)).amax() > 0.1);
    for (a, b) in two.individual.iter().zip(&wide.individual) {
        assert!((a.gain - b.gain).amax() < 1e-14 && (a.a - b.a).amax() < 1e-14);
    }
}

#[test]
fn gains_naming_a_guard_beyond_the_model_are_incomplete() {
    let mut g = gains::<2>();
    assert!(g.is_complete());
    // The completed mode 11 names guard 2, which a one-guard model does not have.
    g.guards = 1;
    assert!(!g.is_complete());
    let mut g = gains::<32>();
    g.guards = 31;
    assert!(!g.is_complete(), "guard 32 is beyond a 31-guard model");
}
