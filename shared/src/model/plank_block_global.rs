//! The plank-block derived from its Lagrangian in *global* coordinates
//! `q_g = (x_g, y_g, theta_g, phi)` (Appendix C.1) and transformed to local
//! coordinates by the principle of virtual work with (C.17)-(C.20).
//!
//! This is the derivation the closed forms of [`super::PlankBlock`] are checked
//! against, and the coordinate map the reference design (Appendix D) uses to
//! move boundary conditions between the frames.

use super::PlankBlock;
use crate::math::Real;
use nalgebra::{Matrix4, Matrix4x3, Vector4};

/// The plank-block seen in global coordinates.
#[derive(Debug, Clone, Copy)]
pub struct GlobalPlankBlock(pub PlankBlock);

impl GlobalPlankBlock {
    /// (C.13): block mass and inertia, plank inertia about the hinge.
    pub fn global_mass_matrix(&self) -> Matrix4<f64> {
        let p = &self.0;
        Matrix4::from_diagonal(&Vector4::new(
            p.block_mass,
            p.block_mass,
            p.block_inertia,
            p.plank_hinge_inertia(),
        ))
    }

    /// (C.14) with the ERRATA: the `phi` row is `-b_P phidot - m_P g L_P cos(phi)/2 - k_P phi`,
    /// i.e. `-dV/dphi` of (C.10) plus linear damping.
    pub fn global_bias<T: Real>(&self, q_g: &Vector4<T>, v_g: &Vector4<T>) -> Vector4<T> {
        let p = &self.0;
        let phi = q_g[3];
        Vector4::new(
            T::zero(),
            T::from(-p.block_mass * p.gravity),
            T::zero(),
            -(v_g[3] * p.damping)
                - phi.cos() * (0.5 * p.plank_length * p.gravity * p.plank_mass)
                - phi * p.stiffness,
        )
    }

    /// (C.15): the block is actuated in `x_g`, `y_g` and `theta_g`.
    pub fn global_input_matrix(&self) -> Matrix4x3<f64> {
        Matrix4x3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
    }

    /// (C.17): `q_g(q_l)`.
    pub fn global_position<T: Real>(q_l: &Vector4<T>) -> Vector4<T> {
        let (x, y, th, phi) = (q_l[0], q_l[1], q_l[2], q_l[3]);
        let (s, c) = (phi.sin(), phi.cos());
        Vector4::new(c * x - s * y, s * x + c * y, th + phi, phi)
    }

    /// `T_l = dq_g/dq_l` (C.18).
    pub fn transform<T: Real>(q_l: &Vector4<T>) -> Matrix4<T> {
        let (x, y, phi) = (q_l[0], q_l[1], q_l[3]);
        let (s, c) = (phi.sin(), phi.cos());
        let (z, o) = (T::zero(), T::one());
        Matrix4::new(
            c,
            -s,
            z,
            -(s * x + c * y),
            s,
            c,
            z,
            c * x - s * y,
            z,
            z,
            o,
            o,
            z,
            z,
            z,
            o,
        )
    }

    /// `d/dt T_l` along `(q_l, v_l)`.
    pub fn transform_rate<T: Real>(q_l: &Vector4<T>, v_l: &Vector4<T>) -> Matrix4<T> {
        let (x, y, phi) = (q_l[0], q_l[1], q_l[3]);
        let (xd, yd, pd) = (v_l[0], v_l[1], v_l[3]);
        let (s, c) = (phi.sin(), phi.cos());
        let z = T::zero();
        Matrix4::new(
            -s * pd,
            -c * pd,
            z,
            -(s * xd + c * yd) - pd * (c * x - s * y),
            c * pd,
            -s * pd,
            z,
            (c * xd - s * yd) - pd * (s * x + c * y),
            z,
            z,
            z,
            z,
            z,
            z,
            z,
            z,
        )
    }

    /// `(M_l, H_l, S_l)` by (C.20): `T^T M_g T`, `T^T H_g - T^T M_g Tdot v_l`, `T^T S_g`.
    pub fn local_terms(
        &self,
        q_l: &Vector4<f64>,
        v_l: &Vector4<f64>,
    ) -> (Matrix4<f64>, Vector4<f64>, Matrix4x3<f64>) {
        let t = Self::transform(q_l);
        let td = Self::transform_rate(q_l, v_l);
        let mg = self.global_mass_matrix();
        let q_g = Self::global_position(q_l);
        let v_g = t * v_l;
        let m = t.transpose() * mg * t;
        let h = t.transpose() * self.global_bias(&q_g, &v_g) - t.transpose() * mg * td * v_l;
        let s = t.transpose() * self.global_input_matrix();
        (m, h, s)
    }

    /// Local state from global position and velocity (inverse of (C.17)/(C.18)).
    pub fn local_state<T: Real>(q_g: &Vector4<T>, v_g: &Vector4<T>) -> (Vector4<T>, Vector4<T>) {
        let phi = q_g[3];
        let (s, c) = (phi.sin(), phi.cos());
        let x = c * q_g[0] + s * q_g[1];
        let y = -s * q_g[0] + c * q_g[1];
        let q_l = Vector4::new(x, y, q_g[2] - phi, phi);
        let pd = v_g[3];
        let xd = c * v_g[0] + s * v_g[1] + pd * y;
        let yd = -s * v_g[0] + c * v_g[1] - pd * x;
        (q_l, Vector4::new(xd, yd, v_g[2] - pd, pd))
    }

    /// Global acceleration from local state and local acceleration,
    /// `a_g = T_l a_l + Tdot_l v_l` (C.18).
    pub fn global_acceleration<T: Real>(
        q_l: &Vector4<T>,
        v_l: &Vector4<T>,
        a_l: &Vector4<T>,
    ) -> Vector4<T> {
        Self::transform(q_l) * a_l + Self::transform_rate(q_l, v_l) * v_l
    }

    /// Local acceleration from local state and global acceleration.
    pub fn local_acceleration(
        q_l: &Vector4<f64>,
        v_l: &Vector4<f64>,
        a_g: &Vector4<f64>,
    ) -> Vector4<f64> {
        let t = Self::transform(q_l);
        let rhs = a_g - Self::transform_rate(q_l, v_l) * v_l;
        t.lu()
            .solve(&rhs)
            .expect("T_l is always invertible (det = 1)")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn local_and_global_states_round_trip() {
        let q_l = Vector4::new(1.3, 0.4, 0.2, -0.25);
        let v_l = Vector4::new(0.5, -2.0, 1.0, 0.7);
        let q_g = GlobalPlankBlock::global_position(&q_l);
        let v_g = GlobalPlankBlock::transform(&q_l) * v_l;
        let (q2, v2) = GlobalPlankBlock::local_state(&q_g, &v_g);
        assert!((q2 - q_l).amax() < 1e-14 && (v2 - v_l).amax() < 1e-14);
        let a_l = Vector4::new(0.1, 0.2, -0.3, 0.4);
        let a_g = GlobalPlankBlock::global_acceleration(&q_l, &v_l, &a_l);
        assert!((GlobalPlankBlock::local_acceleration(&q_l, &v_l, &a_g) - a_l).amax() < 1e-13);
    }

    #[test]
    fn transform_rate_matches_finite_differences() {
        let q = Vector4::new(1.3, 0.4, 0.2, -0.25);
        let v = Vector4::new(0.5, -2.0, 1.0, 0.7);
        let d = 1e-6;
        let fd = (GlobalPlankBlock::transform(&(q + v * d))
            - GlobalPlankBlock::transform(&(q - v * d)))
            / (2.0 * d);
        assert!((fd - GlobalPlankBlock::transform_rate(&q, &v)).amax() < 1e-9);
    }
}
