//! The reference of Table 5.3 for the block on a fixed floor (the `ground`
//! variant, Appendix E.2): the same free-motion quintics (local and global
//! coordinates coincide without a plank), the simultaneous impact, and a
//! sliding contact phase in `x` with `tau_rot = 0` and no vertical force
//! (the floor carries the weight). Used to check that the jump gains of a
//! flat floor are all equal (E.13): a linear local model.

use super::{
    ExtendedReference, ExtensionDomain, NominalEvent, Quintic, Segment, SegmentKey,
    constrained_inverse_dynamics, insert_unspecified_segments,
};
use crate::hybrid::{HybridModel, Mode};
use crate::model::Ground;
use crate::scenario::ReferenceSpec;
use crate::sim::{IntegrationError, Tolerances};
use nalgebra::{SVector, Vector3};
use std::sync::Arc;

/// The hybrid floor model: 3 coordinates, 6 states, 2 guards, 3 inputs.
pub type GroundModel = HybridModel<Ground, 3, 6, 2, 3>;

struct Free {
    sys: Ground,
    q: [Quintic; 3],
}

impl Segment<6, 3> for Free {
    fn state(&self, t: f64) -> SVector<f64, 6> {
        let j = self.q.map(|q| q.jet(t));
        SVector::<f64, 6>::from([j[0].p, j[1].p, j[2].p, j[0].v, j[1].v, j[2].v])
    }
    fn input(&self, t: f64) -> Vector3<f64> {
        let j = self.q.map(|q| q.jet(t));
        Vector3::new(
            self.sys.block_mass * j[0].a,
            self.sys.block_mass * (j[1].a + self.sys.gravity),
            self.sys.block_inertia * j[2].a,
        )
    }
}

struct Contact {
    sys: Ground,
    x: Quintic,
    height: f64,
}

impl Segment<6, 3> for Contact {
    fn state(&self, t: f64) -> SVector<f64, 6> {
        let j = self.x.jet(t);
        SVector::<f64, 6>::from([j.p, self.height, 0.0, j.v, 0.0, 0.0])
    }
    fn input(&self, t: f64) -> Vector3<f64> {
        let j = self.x.jet(t);
        let q = Vector3::new(j.p, self.height, 0.0);
        let v = Vector3::new(j.v, 0.0, 0.0);
        let a = Vector3::new(j.a, 0.0, 0.0);
        constrained_inverse_dynamics::<Ground, 3, 2, 3>(&self.sys, &q, &v, &a, Mode::full(2), &[0])
            .map_or(Vector3::from_element(f64::NAN), |(u, _)| u)
    }
}

/// Design the floor reference from the same boundary conditions.
pub fn design(
    model: &GroundModel,
    spec: &ReferenceSpec,
) -> Result<ExtendedReference<6, 3>, IntegrationError> {
    let sys = model.system;
    let (t0, tau, tf) = (spec.t0, spec.tau, spec.tf);
    let height = sys.floor_height + 0.5 * sys.block_height;
    let start = [spec.start.x, spec.start.y, spec.start.theta];
    let impact = [
        (spec.impact.x, spec.impact.xdot),
        (height, spec.impact.ydot),
        (0.0, spec.impact.thetadot),
    ];
    let q = [0, 1, 2].map(|k| {
        Quintic::through(
            t0,
            [start[k], 0.0, 0.0],
            tau,
            [impact[k].0, impact[k].1, 0.0],
        )
    });
    let free = Arc::new(Free { sys, q });
    let pre = free.state(tau);
    let post = model.jump_map(Mode::full(2), &pre);
    let contact = Contact {
        sys,
        x: Quintic::through(tau, [post[0], post[3], 0.0], tf, [spec.end.x, 0.0, 0.0]),
        height,
    };
    let mut r = ExtendedReference::new(
        t0,
        tf,
        vec![NominalEvent {
            tau,
            before: Mode::FREE,
            after: Mode::full(2),
        }],
    );
    let ante: Arc<dyn Segment<6, 3>> = free.clone();
    r.insert(
        SegmentKey {
            macro_index: 0,
            mode: Mode::FREE,
        },
        Box::new(free),
    );
    r.insert(
        SegmentKey {
            macro_index: 1,
            mode: Mode::full(2),
        },
        Box::new(contact),
    );
    insert_unspecified_segments(
        &mut r,
        model,
        1,
        ante,
        Tolerances {
            rtol: 1e-13,
            atol: 1e-13,
        },
        ExtensionDomain::Window,
    )?;
    Ok(r)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::homogenization::EventGains;
    use crate::scenario::Scenario;

    #[test]
    fn a_flat_floor_has_equal_jump_gains_e13() {
        let s = Scenario::builtin("ground").unwrap();
        let model = GroundModel::new(Ground::from_scenario(&s));
        let r = design(&model, &s.reference).unwrap();
        let g = EventGains::compute(&model, &r, 1).unwrap();
        assert_eq!(g.sequences.len(), 2);
        let (a, b) = (g.sequences[0].gain, g.sequences[1].gain);
        assert!(
            (a - b).amax() < 1e-10,
            "the two sequence gains differ:\n{a}\n{b}"
        );
        let mut expected = nalgebra::SMatrix::<f64, 6, 6>::zeros();
        expected[(0, 0)] = 1.0;
        expected[(3, 3)] = 1.0;
        assert!(
            (a - expected).amax() < 1e-10,
            "(E.13) expects diag(1, 0, 0, 1, 0, 0):\n{a}"
        );
        // The local model is linear: the jump of a sum is the sum of the jumps.
        let z1 = SVector::<f64, 6>::from([0.1, 0.0, 0.5, 0.2, 0.0, 0.3]);
        let z2 = SVector::<f64, 6>::from([0.0, 0.1, -0.3, -0.1, 0.2, 0.0]);
        let sum = g.jump(&(z1 + z2)).0;
        assert!((g.jump(&z1).0 + g.jump(&z2).0 - sum).amax() < 1e-12);
    }
}
