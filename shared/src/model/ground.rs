//! The block on a fixed flat floor (Appendix E.2, Figure E.1): the plank-block
//! with the plank removed. `q = (x, y, theta)`; the floor surface is at the
//! height `l_P/2` where the plank's top would be, so the thesis's reference
//! boundary conditions apply unchanged. Its jump gains are all equal (E.13),
//! which makes it the linear counterpart of the plank-block.

use super::corners::BlockCorners;
use super::{DomainViolation, MechanicalSystem};
use crate::hybrid::Mode;
use crate::math::Real;
use crate::scenario::Scenario;
use nalgebra::{Matrix3, Matrix3x2, SVector, Vector2, Vector3};

/// Block parameters of Table 5.1 and the floor geometry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ground {
    /// `L_B` [m].
    pub block_length: f64,
    /// `l_B` [m].
    pub block_height: f64,
    /// `m_B` [kg].
    pub block_mass: f64,
    /// `J_B` [kg m^2].
    pub block_inertia: f64,
    /// Height of the floor surface, `l_P / 2` [m].
    pub floor_height: f64,
    /// Usable floor length, `L_P` [m] (the block must stay on it, like on the plank).
    pub floor_length: f64,
    /// `g` [m/s^2].
    pub gravity: f64,
}

impl Ground {
    /// The floor variant of a scenario.
    pub fn from_scenario(s: &Scenario) -> Self {
        Self {
            block_length: s.block.length,
            block_height: s.block.height,
            block_mass: s.block.mass,
            block_inertia: s.block.inertia,
            floor_height: 0.5 * s.plank.height,
            floor_length: s.plank.length,
            gravity: s.gravity,
        }
    }

    /// The block's corners above the floor.
    fn corners(&self) -> BlockCorners {
        BlockCorners {
            half_length: 0.5 * self.block_length,
            half_height: 0.5 * self.block_height,
            surface: self.floor_height,
        }
    }

    /// `[L_B/2, L_P - L_B/2]`, as for the plank.
    pub fn x_range(&self) -> (f64, f64) {
        (
            0.5 * self.block_length,
            self.floor_length - 0.5 * self.block_length,
        )
    }
}

impl MechanicalSystem<3, 2, 3> for Ground {
    fn mass_matrix<T: Real>(&self, _q: &Vector3<T>) -> Matrix3<T> {
        Matrix3::from_diagonal(&Vector3::new(
            T::from(self.block_mass),
            T::from(self.block_mass),
            T::from(self.block_inertia),
        ))
    }

    fn bias_forces<T: Real>(&self, _q: &Vector3<T>, _v: &Vector3<T>) -> Vector3<T> {
        Vector3::new(
            T::zero(),
            T::from(-self.block_mass * self.gravity),
            T::zero(),
        )
    }

    fn input_matrix<T: Real>(&self, _q: &Vector3<T>) -> Matrix3<T> {
        Matrix3::identity()
    }

    fn contact_distances<T: Real>(&self, q: &Vector3<T>) -> Vector2<T> {
        self.corners().distances(q[1], q[2])
    }

    fn contact_jacobian<T: Real>(&self, q: &Vector3<T>) -> Matrix3x2<T> {
        let d = self.corners().d_theta(q[2]);
        let (z, o) = (T::zero(), T::one());
        Matrix3x2::new(z, z, o, o, d[0], d[1])
    }

    fn contact_curvature<T: Real>(&self, q: &Vector3<T>, v: &Vector3<T>) -> Vector2<T> {
        self.corners().curvature(q[2], v[2])
    }

    fn energy(&self, q: &Vector3<f64>, v: &Vector3<f64>) -> f64 {
        0.5 * v.dot(&(self.mass_matrix(q) * v)) + self.block_mass * self.gravity * q[1]
    }

    /// A rigid floor has no natural frequency; use the plank-block's order of
    /// magnitude (5 rad/s) so both variants stabilise their constraints alike.
    fn baumgarte_eta(&self) -> f64 {
        5.0
    }

    fn validity(
        &self,
        q: &SVector<f64, 3>,
        v: &SVector<f64, 3>,
        mode: Mode,
    ) -> Result<(), DomainViolation> {
        if !(q.iter().chain(v.iter()).all(|e| e.is_finite())) {
            return Err(DomainViolation("the state is not finite".into()));
        }
        let (lo, hi) = self.x_range();
        if mode != Mode::FREE && (q[0] < lo || q[0] > hi) {
            return Err(DomainViolation(format!(
                "the block is not on the floor: x = {:.4} m outside [{lo:.3}, {hi:.3}]",
                q[0]
            )));
        }
        Ok(())
    }

    fn coordinate_names(&self) -> [&'static str; 3] {
        ["x", "y", "theta"]
    }

    fn contact_names(&self) -> [&'static str; 2] {
        ["left corner C_L", "right corner C_R"]
    }
}
