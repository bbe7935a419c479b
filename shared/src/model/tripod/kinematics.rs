//! The tripod's kinematics in local coordinates (TRIPOD.md): the body's
//! centre-of-mass velocity in the plank frame and its body-frame angular
//! velocity as linear maps of `qdot`, and the velocity-dependent parts of
//! their time derivatives. The equations of motion are the projection of
//! Newton's and Euler's equations onto these maps (the principle of virtual
//! power, equivalent to Lagrange's equations); `super::world` derives them
//! from the Lagrangian instead, and the tests compare the two.
//!
//! With `q = (x_l, y_l, z_l, alpha, beta, gamma, phi)`, `p_l = (x_l, y_l, z_l)`,
//! `R_P = R_y(-phi)` and `R_l = R_z(alpha) R_y(beta) R_x(gamma)`:
//!
//! ```text
//! p       = R_P p_l                          (world, hinge O at the origin)
//! pdot    = R_P (pdot_l + w x p_l)           w = (0, -phidot, 0), the plank's rate
//! pddot   = R_P (pddot_l + wdot x p_l + 2 w x pdot_l + w x (w x p_l))
//! Omega   = E(beta, gamma) (alphadot, betadot, gammadot) - phidot R_l^T e_y
//! ```
//!
//! where `Omega` is the body-frame angular velocity of `R_B = R_P R_l` and
//! the columns of `E` are `R_x^T R_y^T e_z`, `R_x^T e_y` and `e_x`.

use crate::math::Real;
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

/// Position `q[0..3]`, angles `q[3..6]`, plank angle `q[6]`.
pub(super) const PHI: usize = 6;

/// Sines and cosines of one configuration, and what follows from them.
///
/// The velocity maps are sparse and kept as their blocks:
/// `J_p = [I_3, 0, 0, 0, lever]` (columns `x_l, y_l, z_l, alpha, beta,
/// gamma, phi`) with `lever = (-z_l, 0, x_l)`, and `J_Omega = [0, 0, 0,
/// angular]` with `angular = [E, -R_l^T e_y]` (3x4, columns `alpha, beta,
/// gamma, phi`).
pub(super) struct Kinematics<T: Real> {
    /// `p_l`.
    pub p: Vector3<T>,
    sa: T,
    ca: T,
    sb: T,
    cb: T,
    sg: T,
    cg: T,
    /// `sin phi`, `cos phi`.
    pub sp: T,
    pub cp: T,
    /// The `phi` column of `J_p`: `w x p_l` per unit `phidot`.
    pub lever: Vector3<T>,
    /// The nonzero columns of `J_Omega`.
    pub angular: SMatrix<T, 3, 4>,
}

impl<T: Real> Kinematics<T> {
    pub fn new(q: &SVector<T, 7>) -> Self {
        let (sa, ca, sb, cb, sg, cg) = (
            q[3].sin(),
            q[3].cos(),
            q[4].sin(),
            q[4].cos(),
            q[5].sin(),
            q[5].cos(),
        );
        let (z, o) = (T::zero(), T::one());
        // E: R_x^T R_y^T e_z, R_x^T e_y, e_x; then -R_l^T e_y (row 2 of R_l).
        let angular = SMatrix::<T, 3, 4>::new(
            -sb,
            z,
            o,
            -(sa * cb),
            sg * cb,
            cg,
            z,
            -(sa * sb * sg + ca * cg),
            cg * cb,
            -sg,
            z,
            -(sa * sb * cg - ca * sg),
        );
        Self {
            p: Vector3::new(q[0], q[1], q[2]),
            sa,
            ca,
            sb,
            cb,
            sg,
            cg,
            sp: q[PHI].sin(),
            cp: q[PHI].cos(),
            lever: Vector3::new(-q[2], z, q[0]),
            angular,
        }
    }

    /// `R_l = R_z(alpha) R_y(beta) R_x(gamma)`.
    pub fn local_rotation(&self) -> Matrix3<T> {
        let (sa, ca, sb, cb, sg, cg) = (self.sa, self.ca, self.sb, self.cb, self.sg, self.cg);
        Matrix3::new(
            ca * cb,
            ca * sb * sg - sa * cg,
            ca * sb * cg + sa * sg,
            sa * cb,
            sa * sb * sg + ca * cg,
            sa * sb * cg - ca * sg,
            -sb,
            cb * sg,
            cb * cg,
        )
    }

    /// `Omega = J_Omega qdot`.
    pub fn angular_velocity(&self, v: &SVector<T, 7>) -> Vector3<T> {
        times(&self.angular, &[v[3], v[4], v[5], v[PHI]])
    }

    /// `R_l J_Omega`'s nonzero columns: the angular velocity per rate in
    /// plank axes, `[e_z, R_z e_y, R_z R_y e_x, -e_y]`.
    pub fn relative_axes(&self) -> SMatrix<T, 3, 4> {
        let (sa, ca, sb, cb) = (self.sa, self.ca, self.sb, self.cb);
        let (z, o) = (T::zero(), T::one());
        SMatrix::<T, 3, 4>::new(z, -sa, ca * cb, z, z, ca, sa * cb, -o, o, z, -sb, z)
    }

    /// `w` with `A^T w = r`, where `A` is the first three columns of
    /// [`Self::relative_axes`] (`e_z`, `R_z e_y`, `R_z R_y e_x`): `w_z =
    /// r_0`; then `(-sin alpha, cos alpha) . (w_x, w_y) = r_1` and `(cos
    /// alpha, sin alpha) . (w_x, w_y) = (r_2 + sin beta r_0) / cos beta`, a
    /// rotation by alpha. Singular (not finite) at `cos beta = 0`.
    pub fn relative_axes_transpose_solve(&self, r: &Vector3<T>) -> Vector3<T> {
        let (sa, ca, sb, cb) = (self.sa, self.ca, self.sb, self.cb);
        let (p, c) = (r[1], (r[2] + sb * r[0]) / cb);
        Vector3::new(ca * c - sa * p, sa * c + ca * p, r[0])
    }

    /// `R_P v` (the inverse of [`Self::to_plank`]).
    pub fn plank_to_world(&self, v: &Vector3<T>) -> Vector3<T> {
        Vector3::new(
            self.cp * v[0] - self.sp * v[2],
            v[1],
            self.sp * v[0] + self.cp * v[2],
        )
    }

    /// `R_P^T v`.
    pub fn to_plank(&self, v: &Vector3<T>) -> Vector3<T> {
        Vector3::new(
            self.cp * v[0] + self.sp * v[2],
            v[1],
            self.cp * v[2] - self.sp * v[0],
        )
    }

    /// `R_P^T pddot - J_p qddot`: the centripetal and Coriolis accelerations
    /// `2 w x pdot_l + w x (w x p_l)` in plank axes.
    pub fn position_bias(&self, v: &SVector<T, 7>) -> Vector3<T> {
        let pd = v[PHI];
        let (x, z) = (self.p[0], self.p[2]);
        let two = T::from(2.0);
        Vector3::new(
            -(two * pd * v[2]) - pd * pd * x,
            T::zero(),
            two * pd * v[0] - pd * pd * z,
        )
    }

    /// `Omegadot - J_Omega qddot`: `(d/dt E) rates + phidot Omega_l x (R_l^T e_y)`,
    /// with `Omega_l = E rates` the rate of `R_l` alone.
    pub fn angular_bias(&self, v: &SVector<T, 7>) -> Vector3<T> {
        let (sb, cb, sg, cg) = (self.sb, self.cb, self.sg, self.cg);
        let (ad, bd, gd, pd) = (v[3], v[4], v[5], v[PHI]);
        let e_dot = Vector3::new(
            -(cb * bd) * ad,
            (cg * cb * gd - sg * sb * bd) * ad - sg * gd * bd,
            -((sg * cb * gd + cg * sb * bd) * ad) - cg * gd * bd,
        );
        let omega_l = times(&self.angular, &[ad, bd, gd, T::zero()]);
        // The last column of `angular` is -R_l^T e_y.
        let axis = Vector3::new(
            self.angular[(0, 3)],
            self.angular[(1, 3)],
            self.angular[(2, 3)],
        );
        e_dot - omega_l.cross(&axis) * pd
    }

    /// `(p_l + R_l f)_z`: the height above the plank's axis plane of the
    /// body-frame point `f` (measured from the centre of mass).
    pub fn point_height(&self, f: &[f64; 3]) -> T {
        let (sb, cb, sg, cg) = (self.sb, self.cb, self.sg, self.cg);
        self.p[2] - sb * f[0] + cb * sg * f[1] + cb * cg * f[2]
    }

    /// `d h / d(beta, gamma)` of [`Self::point_height`] (`d h / d z_l = 1`;
    /// the height does not depend on x_l, y_l, alpha or phi).
    pub fn point_height_gradient(&self, f: &[f64; 3]) -> (T, T) {
        let (sb, cb, sg, cg) = (self.sb, self.cb, self.sg, self.cg);
        (
            -(cb * f[0]) - sb * sg * f[1] - sb * cg * f[2],
            cb * cg * f[1] - cb * sg * f[2],
        )
    }

    /// The second derivatives `(h_bb, h_bg, h_gg)` of [`Self::point_height`].
    pub fn point_height_hessian(&self, f: &[f64; 3]) -> (T, T, T) {
        let (sb, cb, sg, cg) = (self.sb, self.cb, self.sg, self.cg);
        (
            sb * f[0] - cb * sg * f[1] - cb * cg * f[2],
            -(sb * cg * f[1]) + sb * sg * f[2],
            -(cb * sg * f[1]) - cb * cg * f[2],
        )
    }
}

/// `a r` for a 3x4 block, written out (nalgebra's generic product costs
/// about three dual operations per entry).
pub(super) fn times<T: Real>(a: &SMatrix<T, 3, 4>, r: &[T; 4]) -> Vector3<T> {
    Vector3::from_fn(|i, _| {
        a[(i, 0)] * r[0] + a[(i, 1)] * r[1] + a[(i, 2)] * r[2] + a[(i, 3)] * r[3]
    })
}

/// `a^T v` for a 3x4 block, written out.
pub(super) fn transpose_times<T: Real>(a: &SMatrix<T, 3, 4>, v: &Vector3<T>) -> [T; 4] {
    std::array::from_fn(|c| a[(0, c)] * v[0] + a[(1, c)] * v[1] + a[(2, c)] * v[2])
}
