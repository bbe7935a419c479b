//! The plank-block benchmark of Chapter 5 in local coordinates
//! `q_l = (x_l, y_l, theta_l, phi)` (5.1): the block's position and angle in
//! the plank frame, and the plank angle.
//!
//! The closed forms below are (5.3)-(5.5) and (5.7) with the linear plank
//! damping of ERRATA. They are *checked*, not trusted: the tests in this
//! module compare them with the Lagrangian in global coordinates transformed
//! by (C.17), see [`super::GlobalPlankBlock`].

use super::corners::BlockCorners;
use super::{DomainViolation, MechanicalSystem};
use crate::hybrid::Mode;
use crate::math::{Real, SpdFactor};
use crate::scenario::Scenario;
use nalgebra::{Matrix4, Matrix4x2, Matrix4x3, Vector2, Vector4};

/// Physical parameters of Tables 5.1 and 5.2.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlankBlock {
    /// `L_B`: block length (width) [m].
    pub block_length: f64,
    /// `l_B`: block height [m].
    pub block_height: f64,
    /// `m_B` [kg].
    pub block_mass: f64,
    /// `J_B` [kg m^2].
    pub block_inertia: f64,
    /// `L_P` [m].
    pub plank_length: f64,
    /// `l_P` [m].
    pub plank_height: f64,
    /// `m_P` [kg].
    pub plank_mass: f64,
    /// `J_P` [kg m^2], about the plank's centre.
    pub plank_inertia: f64,
    /// `b_P` [N m s/rad], linear damping (ERRATA).
    pub damping: f64,
    /// `k_P` [N m/rad].
    pub stiffness: f64,
    /// `g` [m/s^2].
    pub gravity: f64,
}

impl PlankBlock {
    /// The plank-block of a scenario.
    pub fn from_scenario(s: &Scenario) -> Self {
        Self {
            block_length: s.block.length,
            block_height: s.block.height,
            block_mass: s.block.mass,
            block_inertia: s.block.inertia,
            plank_length: s.plank.length,
            plank_height: s.plank.height,
            plank_mass: s.plank.mass,
            plank_inertia: s.plank.inertia,
            damping: s.plank.damping,
            stiffness: s.plank.stiffness,
            gravity: s.gravity,
        }
    }

    /// Plank inertia about the hinge, `m_P L_P^2 / 4 + J_P` (C.9).
    pub fn plank_hinge_inertia(&self) -> f64 {
        self.plank_mass * self.plank_length * self.plank_length / 4.0 + self.plank_inertia
    }

    /// The block's centre height above the plank axis in contact, `(l_P + l_B)/2`.
    pub fn contact_height(&self) -> f64 {
        0.5 * (self.plank_height + self.block_height)
    }

    /// The interval of `x_l` on which the contact model (5.7) holds:
    /// `[L_B/2, L_P - L_B/2]`.
    pub fn x_range(&self) -> (f64, f64) {
        (
            0.5 * self.block_length,
            self.plank_length - 0.5 * self.block_length,
        )
    }

    /// The block's corners above the plank's top surface.
    fn corners(&self) -> BlockCorners {
        BlockCorners {
            half_length: 0.5 * self.block_length,
            half_height: 0.5 * self.block_height,
            surface: 0.5 * self.plank_height,
        }
    }

    /// Total inertia about the hinge with the block resting at `x_l`, (F.3).
    pub fn total_inertia(&self, x_l: f64) -> f64 {
        let a = self.contact_height();
        self.plank_hinge_inertia() + self.block_inertia + self.block_mass * (x_l * x_l + a * a)
    }
}

impl MechanicalSystem<4, 2, 3> for PlankBlock {
    /// (5.3).
    fn mass_matrix<T: Real>(&self, q: &Vector4<T>) -> Matrix4<T> {
        let (x, y) = (q[0], q[1]);
        let mb = self.block_mass;
        let jb = T::from(self.block_inertia);
        let m44 = (x * x + y * y) * mb + self.plank_hinge_inertia() + self.block_inertia;
        let z = T::zero();
        Matrix4::new(
            T::from(mb),
            z,
            z,
            -y * mb,
            z,
            T::from(mb),
            z,
            x * mb,
            z,
            z,
            jb,
            jb,
            -y * mb,
            x * mb,
            jb,
            m44,
        )
    }

    /// The Cholesky factor of (5.3). Its zeros `M_10 = M_20 = M_21 = 0`
    /// give `L_10 = L_20 = L_21 = 0`, and the general factorization's other
    /// steps reduce to the ones below (it subtracts only those zeros'
    /// products), so the factor equals [`SpdFactor::new`]'s bit for bit.
    #[inline]
    fn mass_factor<T: Real>(&self, m: &Matrix4<T>) -> Option<SpdFactor<T, 4>> {
        let root = |d: T| (d > T::zero() && d.is_finite()).then(|| d.sqrt());
        let (l00, l11, l22) = (root(m[(0, 0)])?, root(m[(1, 1)])?, root(m[(2, 2)])?);
        let (l30, l31, l32) = (m[(3, 0)] / l00, m[(3, 1)] / l11, m[(3, 2)] / l22);
        let l33 = root(m[(3, 3)] - l30 * l30 - l31 * l31 - l32 * l32)?;
        let z = T::zero();
        Some(SpdFactor::from_lower(Matrix4::new(
            l00, z, z, z, z, l11, z, z, z, z, l22, z, l30, l31, l32, l33,
        )))
    }

    /// (5.4) with linear damping `-b_P phidot` (ERRATA on (C.11)).
    fn bias_forces<T: Real>(&self, q: &Vector4<T>, v: &Vector4<T>) -> Vector4<T> {
        let (x, y, phi) = (q[0], q[1], q[3]);
        let (xd, yd, phid) = (v[0], v[1], v[3]);
        let (mb, mp, g) = (self.block_mass, self.plank_mass, self.gravity);
        let (s, c) = (phi.sin(), phi.cos());
        let two = T::from(2.0);
        Vector4::new(
            (x * phid * phid + two * yd * phid - s * g) * mb,
            -((-y * phid * phid + two * xd * phid + c * g) * mb),
            T::zero(),
            y * s * (g * mb)
                - phi * self.stiffness
                - phid * xd * x * (2.0 * mb)
                - phid * yd * y * (2.0 * mb)
                - c * (0.5 * g * mp * self.plank_length)
                - x * c * (g * mb)
                - phid * self.damping,
        )
    }

    /// (5.5).
    fn input_matrix<T: Real>(&self, q: &Vector4<T>) -> Matrix4x3<T> {
        let (x, y, phi) = (q[0], q[1], q[3]);
        let (s, c) = (phi.sin(), phi.cos());
        let (z, o) = (T::zero(), T::one());
        Matrix4x3::new(c, s, z, -s, c, z, z, z, o, -y * c - x * s, x * c - y * s, o)
    }

    /// (5.7): left corner `C_L` (guard 1) and right corner `C_R` (guard 2).
    fn contact_distances<T: Real>(&self, q: &Vector4<T>) -> Vector2<T> {
        self.corners().distances(q[1], q[2])
    }

    fn contact_jacobian<T: Real>(&self, q: &Vector4<T>) -> Matrix4x2<T> {
        let d = self.corners().d_theta(q[2]);
        let (z, o) = (T::zero(), T::one());
        Matrix4x2::new(z, z, o, o, d[0], d[1], z, z)
    }

    fn contact_curvature<T: Real>(&self, q: &Vector4<T>, v: &Vector4<T>) -> Vector2<T> {
        self.corners().curvature(q[2], v[2])
    }

    fn energy(&self, q: &Vector4<f64>, v: &Vector4<f64>) -> f64 {
        let m = self.mass_matrix(q);
        let kinetic = 0.5 * v.dot(&(m * v));
        let (x, y, phi) = (q[0], q[1], q[3]);
        let y_g = phi.sin() * x + phi.cos() * y;
        let potential = self.block_mass * self.gravity * y_g
            + self.plank_mass * self.gravity * 0.5 * self.plank_length * phi.sin()
            + 0.5 * self.stiffness * phi * phi;
        kinetic + potential
    }

    /// (F.4): `eta = min over x_l of sqrt(k_P / J_total(x_l))`, attained at
    /// the far end of the plank (ERRATA: min, not argmin).
    fn baumgarte_eta(&self) -> f64 {
        let (lo, hi) = self.x_range();
        let j = self.total_inertia(lo).max(self.total_inertia(hi));
        (self.stiffness / j).sqrt()
    }

    fn validity(
        &self,
        q: &Vector4<f64>,
        v: &Vector4<f64>,
        mode: Mode,
    ) -> Result<(), DomainViolation> {
        if !(q.iter().chain(v.iter()).all(|e| e.is_finite())) {
            return Err(DomainViolation("the state is not finite".into()));
        }
        let (lo, hi) = self.x_range();
        if mode != Mode::FREE && (q[0] < lo || q[0] > hi) {
            return Err(DomainViolation(format!(
                "the block is not on the plank: x_l = {:.4} m outside [{lo:.3}, {hi:.3}] where the contact model (5.7) holds",
                q[0]
            )));
        }
        if q[3].abs() >= std::f64::consts::FRAC_PI_2 || q[2].abs() >= std::f64::consts::FRAC_PI_2 {
            return Err(DomainViolation(format!(
                "the block or plank turned over: theta_l = {:.3} rad, phi = {:.3} rad",
                q[2], q[3]
            )));
        }
        Ok(())
    }

    fn coordinate_names(&self) -> [&'static str; 4] {
        ["x_l", "y_l", "theta_l", "phi"]
    }

    fn contact_names(&self) -> [&'static str; 2] {
        ["left corner C_L", "right corner C_R"]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::samples;
    use crate::model::GlobalPlankBlock;
    use crate::scenario::Scenario;

    fn thesis() -> PlankBlock {
        PlankBlock::from_scenario(&Scenario::builtin("thesis").unwrap())
    }

    #[test]
    fn local_closed_form_equals_transformed_global_lagrangian() {
        let pb = thesis();
        let global = GlobalPlankBlock(pb);
        let r = samples(7, 8 * 50, -1.0, 1.0);
        for k in 0..50 {
            let e = &r[8 * k..8 * k + 8];
            let q = Vector4::new(1.0 + e[0], 0.5 + e[1], 0.5 * e[2], 0.4 * e[3]);
            let v = Vector4::new(2.0 * e[4], 2.0 * e[5], 3.0 * e[6], 2.0 * e[7]);
            let (m, h, s) = global.local_terms(&q, &v);
            let tol = 1e-12;
            assert!((pb.mass_matrix(&q) - m).amax() < tol, "M_l mismatch at {q}");
            assert!(
                (pb.bias_forces(&q, &v) - h).amax() < tol * 1e3,
                "H_l mismatch at {q} {v}"
            );
            assert!((pb.input_matrix(&q) - s).amax() < tol, "S_l mismatch");
        }
    }

    #[test]
    fn contact_jacobian_matches_finite_differences_of_h() {
        let pb = thesis();
        let r = samples(11, 4 * 20, -1.0, 1.0);
        for k in 0..20 {
            let q = Vector4::new(
                1.0 + r[4 * k],
                0.2 + 0.1 * r[4 * k + 1],
                0.6 * r[4 * k + 2],
                0.3 * r[4 * k + 3],
            );
            let w = pb.contact_jacobian(&q);
            for j in 0..4 {
                let d = 1e-6;
                let mut qp = q;
                let mut qm = q;
                qp[j] += d;
                qm[j] -= d;
                let fd = (pb.contact_distances(&qp) - pb.contact_distances(&qm)) / (2.0 * d);
                for i in 0..2 {
                    assert!((fd[i] - w[(j, i)]).abs() < 1e-9, "W[{j},{i}]");
                }
            }
        }
    }

    #[test]
    fn contact_curvature_is_the_time_derivative_of_w_transpose() {
        let pb = thesis();
        let q = Vector4::new(1.1, 0.2, 0.3, -0.1);
        let v = Vector4::new(0.3, -1.0, 2.0, 0.5);
        let d = 1e-6;
        let wdot =
            (pb.contact_jacobian(&(q + v * d)) - pb.contact_jacobian(&(q - v * d))) / (2.0 * d);
        let expected = wdot.transpose() * v;
        assert!((pb.contact_curvature(&q, &v) - expected).amax() < 1e-8);
    }

    #[test]
    fn mass_matrix_is_symmetric_positive_definite() {
        let pb = thesis();
        let m = pb.mass_matrix(&Vector4::new(2.0, 0.15, 0.0, -0.3));
        assert_eq!(m, m.transpose());
        assert!(m.cholesky().is_some());
    }

    /// The structured factor of (5.3) against the general Cholesky, bit for
    /// bit, at random configurations of random plank-blocks (and so are the
    /// solves through it).
    #[test]
    fn structured_mass_factor_equals_the_general_cholesky_bit_for_bit() {
        let r = crate::math::samples(17, 8 * 200, 0.0, 1.0);
        for e in r.chunks(8) {
            let pb = PlankBlock {
                block_mass: 0.1 + 5.0 * e[0],
                block_inertia: 0.01 + e[1],
                plank_inertia: 0.1 + 3.0 * e[2],
                ..thesis()
            };
            let q = Vector4::new(4.0 * e[3] - 1.0, 2.0 * e[4] - 1.0, e[5], e[6] - 0.5);
            let m = pb.mass_matrix(&q);
            let general = SpdFactor::new(&m).unwrap();
            let structured = pb.mass_factor(&m).unwrap();
            assert_eq!(structured.lower(), general.lower(), "at {q}");
            let b = Vector4::new(e[7], -1.0, 2.0, 0.5 - e[0]);
            assert_eq!(structured.solve(&b), general.solve(&b));
        }
        // Not positive definite: refused as the general factorization does.
        let mut m = thesis().mass_matrix(&Vector4::new(1.0, 0.2, 0.0, 0.1));
        m[(3, 3)] = 0.0;
        assert!(thesis().mass_factor(&m).is_none() && SpdFactor::new(&m).is_none());
    }

    #[test]
    fn baumgarte_eta_follows_f4() {
        let pb = thesis();
        // J_total(2.7) = 1.12625 + 3.375 + 0.0667 + 2 (2.7^2 + 0.15^2) = 19.1929...
        let j = 1.12625 + 3.375 + 2.0 / 12.0 * 0.4 + 2.0 * (2.7f64.powi(2) + 0.0225);
        assert!((pb.baumgarte_eta() - (500.0 / j).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn validity_refuses_a_block_off_the_plank() {
        let pb = thesis();
        let v = Vector4::zeros();
        let closed = Mode::full(2);
        assert!(
            pb.validity(&Vector4::new(1.0, 0.15, 0.0, 0.0), &v, closed)
                .is_ok()
        );
        let e = pb
            .validity(&Vector4::new(2.8, 0.15, 0.0, 0.0), &v, closed)
            .unwrap_err();
        assert!(e.0.contains("not on the plank"), "{e}");
        // In the air the block may be anywhere.
        assert!(
            pb.validity(&Vector4::new(2.8, 1.0, 0.0, 0.0), &v, Mode::FREE)
                .is_ok()
        );
    }
}
