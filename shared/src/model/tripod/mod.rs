//! The tripod on a plank (TRIPOD.md): the plank-block lifted to 3-D. The
//! plank keeps its single hinge (angle `phi`, spring `k_P`, damper `b_P`);
//! the block becomes a rigid box with three massless feet, actuated by a
//! force at its centre of mass and a torque, both in world axes (a grounded
//! actuator: nothing reacts on the plank).
//!
//! `q = (x_l, y_l, z_l, alpha, beta, gamma, phi)`: the body's centre of mass
//! in the plank frame and its orientation relative to the plank,
//! `R_l = R_z(alpha) R_y(beta) R_x(gamma)`; the state is `(q, qdot)`, 14
//! numbers; the input `u = (F_x, F_y, F_z, tau_x, tau_y, tau_z)`; guard `i`
//! is foot `i`, `h_i = (p_l + R_l f_i)_z - l_P/2`.
//!
//! The terms of (2.4) come from projecting Newton's and Euler's equations of
//! the body and the plank's hinge equation (D.3) onto the velocity maps of
//! [`kinematics`] (virtual power):
//!
//! ```text
//! M = m_B J_p^T J_p + J_Omega^T J_B J_Omega + J_h e_phi e_phi^T
//! H = -m_B J_p^T (c_p + g (sin phi, 0, cos phi)) - J_Omega^T (J_B c_Omega + Omega x J_B Omega)
//!     + e_phi (-b_P phidot - m_P g L_P cos(phi)/2 - k_P phi)
//! S = [J_p^T R_P^T, J_Omega^T R_B^T]
//! ```
//!
//! with `J_h = m_P L_P^2/4 + J_P,yy` the plank's inertia about the hinge
//! (C.9). [`WorldTripod`] derives the same terms from the Lagrangian written
//! with world-frame velocities; the tests check that they agree.

mod kinematics;
mod world;

#[cfg(test)]
mod tests;

pub use world::WorldTripod;

use super::{ContactTerms, DomainViolation, EquationTerms, MechanicalSystem};
use crate::hybrid::Mode;
use crate::math::Real;
use crate::scenario::TripodScenario;
use kinematics::{Kinematics, PHI, transpose_times};
use nalgebra::{SMatrix, SVector, Vector3};

/// Physical parameters of the tripod on a plank (TRIPOD.md).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tripod {
    /// `L_B, W_B, l_B`: the body's length (x), width (y), height (z) [m].
    pub body_size: [f64; 3],
    /// `m_B` [kg].
    pub body_mass: f64,
    /// Principal inertia about the centre of mass, body axes [kg m^2].
    pub body_inertia: [f64; 3],
    /// The three feet `f_i`, body frame, from the centre of mass [m].
    pub feet: [[f64; 3]; 3],
    /// `L_P, W_P, l_P`: the plank's length (x), width (y), height (z) [m].
    pub plank_size: [f64; 3],
    /// `m_P` [kg].
    pub plank_mass: f64,
    /// `J_P,yy`, the plank's inertia about the axis through its centre of
    /// mass parallel to the hinge [kg m^2].
    pub plank_inertia: f64,
    /// `b_P` [N m s/rad].
    pub damping: f64,
    /// `k_P` [N m/rad].
    pub stiffness: f64,
    /// `g` [m/s^2].
    pub gravity: f64,
}

/// The tripod's state: `(q, qdot)` with `q = (x_l, y_l, z_l, alpha, beta, gamma, phi)`.
pub type TripodState = SVector<f64, 14>;

impl Tripod {
    /// The tripod of a scenario.
    pub fn from_scenario(s: &TripodScenario) -> Self {
        let (b, p) = (&s.body, &s.plank);
        Self {
            body_size: [b.length, b.width, b.height],
            body_mass: b.mass,
            body_inertia: b.inertia,
            feet: b.feet,
            plank_size: [p.length, p.width, p.height],
            plank_mass: p.mass,
            plank_inertia: p.inertia[1],
            damping: p.damping,
            stiffness: p.stiffness,
            gravity: s.gravity,
        }
    }

    /// `J_h = m_P L_P^2 / 4 + J_P,yy`: the plank's inertia about its hinge (C.9).
    pub fn plank_hinge_inertia(&self) -> f64 {
        let l = self.plank_size[0];
        self.plank_mass * l * l / 4.0 + self.plank_inertia
    }

    /// `(l_P + l_B)/2`: the centre of mass above the plank's axis plane when
    /// the body rests flat on its feet.
    pub fn contact_height(&self) -> f64 {
        0.5 * (self.plank_size[2] + self.body_size[2])
    }

    /// Foot `i` in the plank frame, `p_l + R_l f_i`.
    pub fn foot_position(&self, q: &SVector<f64, 7>, i: usize) -> Vector3<f64> {
        let k = Kinematics::new(q);
        k.p + k.local_rotation() * Vector3::from(self.feet[i])
    }

    /// The inverse dynamics on the six body rows: the input `u` (world-axis
    /// force and torque) whose generalized forces `S(q) u` equal `M(q) a -
    /// H(q, v)` in the rows of `x_l, ..., gamma` (the reference's ante-event
    /// feedforward, TRIPOD.md step 2). Those rows of `S` are block diagonal,
    /// `R_P^T` for the force and `A^T R_P^T` for the torque (`A` the first
    /// three columns of `R_l J_Omega`), and are inverted in closed form, with
    /// `M a` by the sparse product; not finite at `cos beta = 0`.
    pub fn body_feedforward<T: Real>(
        &self,
        q: &SVector<T, 7>,
        v: &SVector<T, 7>,
        a: &SVector<T, 7>,
    ) -> SVector<T, 6> {
        let k = Kinematics::new(q);
        let r = self.mass_matrix_times_at(&k, a) - self.bias_forces_at(&k, q, v);
        let force = k.plank_to_world(&Vector3::new(r[0], r[1], r[2]));
        let torque =
            k.plank_to_world(&k.relative_axes_transpose_solve(&Vector3::new(r[3], r[4], r[5])));
        SVector::<T, 6>::from_fn(|i, _| if i < 3 { force[i] } else { torque[i - 3] })
    }

    /// Why foot `i` at plank-frame `(x, y)` is off the plank's top surface
    /// `[0, L_P] x [-W_P/2, W_P/2]`, if it is.
    pub fn off_plank(&self, i: usize, x: f64, y: f64) -> Option<String> {
        let (l, w) = (self.plank_size[0], 0.5 * self.plank_size[1]);
        let inside = (0.0..=l).contains(&x) && (-w..=w).contains(&y);
        (!inside).then(|| {
            format!(
                "foot {} is off the plank: plank-frame (x, y) = ({x:.4}, {y:.4}) m outside [0, {l}] x [{}, {w}]",
                i + 1,
                -w
            )
        })
    }

    /// Total inertia about the hinge with the body resting flat at `x_l`
    /// (the analogue of (F.3)), about the body's own y axis.
    pub fn total_inertia(&self, x_l: f64) -> f64 {
        let a = self.contact_height();
        self.plank_hinge_inertia() + self.body_inertia[1] + self.body_mass * (x_l * x_l + a * a)
    }
}

/// The terms of (2.4) from one [`Kinematics`] (its sines and cosines are
/// computed once per state; [`MechanicalSystem::equation_terms`] shares them).
impl Tripod {
    fn mass_matrix_at<T: Real>(&self, k: &Kinematics<T>) -> SMatrix<T, 7, 7> {
        let mb = self.body_mass;
        let mut m = SMatrix::<T, 7, 7>::zeros();
        // m_B J_p^T J_p: the identity on p_l and the lever on phi.
        for i in 0..3 {
            m[(i, i)] = T::from(mb);
            m[(i, PHI)] = k.lever[i] * mb;
            m[(PHI, i)] = k.lever[i] * mb;
        }
        m[(PHI, PHI)] = k.lever.norm_squared() * mb + self.plank_hinge_inertia();
        // J_Omega^T J_B J_Omega on (alpha, beta, gamma, phi).
        let a = &k.angular;
        let ja = SMatrix::<T, 3, 4>::from_fn(|i, c| a[(i, c)] * self.body_inertia[i]);
        for r in 0..4 {
            for c in r..4 {
                let e = ja[(0, r)] * a[(0, c)] + ja[(1, r)] * a[(1, c)] + ja[(2, r)] * a[(2, c)];
                m[(3 + r, 3 + c)] += e;
                if c != r {
                    m[(3 + c, 3 + r)] += e;
                }
            }
        }
        m
    }

    /// `m_B J_p^T (J_p a) + J_Omega^T J_B (J_Omega a) + J_h a_phi e_phi`.
    fn mass_matrix_times_at<T: Real>(&self, k: &Kinematics<T>, a: &SVector<T, 7>) -> SVector<T, 7> {
        let linear = (Vector3::new(a[0], a[1], a[2]) + k.lever * a[PHI]) * T::from(self.body_mass);
        let spin = k
            .angular_velocity(a)
            .component_mul(&Vector3::from(self.body_inertia).map(T::from));
        let rot = transpose_times(&k.angular, &spin);
        let mut out = SVector::<T, 7>::zeros();
        for i in 0..3 {
            out[i] = linear[i];
            out[3 + i] = rot[i];
        }
        out[PHI] = k.lever.dot(&linear) + rot[3] + a[PHI] * self.plank_hinge_inertia();
        out
    }

    fn bias_forces_at<T: Real>(
        &self,
        k: &Kinematics<T>,
        q: &SVector<T, 7>,
        v: &SVector<T, 7>,
    ) -> SVector<T, 7> {
        let g = self.gravity;
        let inertia = Vector3::from(self.body_inertia).map(T::from);
        let omega = k.angular_velocity(v);
        let euler =
            k.angular_bias(v).component_mul(&inertia) + omega.cross(&omega.component_mul(&inertia));
        let newton = (k.position_bias(v) + Vector3::new(k.sp * g, T::zero(), k.cp * g))
            * T::from(self.body_mass);
        let rot = transpose_times(&k.angular, &euler);
        let (phi, phid) = (q[PHI], v[PHI]);
        let l = self.plank_size[0];
        let mut h = SVector::<T, 7>::zeros();
        for i in 0..3 {
            h[i] = -newton[i];
            h[3 + i] = -rot[i];
        }
        h[PHI] = -(k.lever.dot(&newton) + rot[3])
            - phid * self.damping
            - k.cp * (0.5 * self.plank_mass * g * l)
            - phi * self.stiffness;
        h
    }

    /// `[J_p^T R_P^T, J_Omega^T R_B^T]`; `R_B J_Omega = R_P R_l J_Omega`
    /// is [`Kinematics::relative_axes`] turned into world axes.
    fn input_matrix_at<T: Real>(&self, k: &Kinematics<T>) -> SMatrix<T, 7, 6> {
        let mut s = SMatrix::<T, 7, 6>::zeros();
        let rel = k.relative_axes();
        for j in 0..3 {
            let e = Vector3::from_fn(|i, _| if i == j { T::one() } else { T::zero() });
            // Column j (F along world axis j): J_p^T R_P^T e_j.
            let f = k.to_plank(&e);
            for i in 0..3 {
                s[(i, j)] = f[i];
            }
            s[(PHI, j)] = k.lever.dot(&f);
            // Column 3 + j (tau along world axis j): (R_l J_Omega)^T R_P^T e_j.
            let t = transpose_times(&rel, &f);
            for (r, &v) in t.iter().enumerate() {
                s[(3 + r, 3 + j)] = v;
            }
        }
        s
    }

    fn contact_distances_at<T: Real>(&self, k: &Kinematics<T>) -> SVector<T, 3> {
        let surface = 0.5 * self.plank_size[2];
        SVector::<T, 3>::from_fn(|i, _| k.point_height(&self.feet[i]) - surface)
    }

    fn contact_jacobian_at<T: Real>(&self, k: &Kinematics<T>) -> SMatrix<T, 7, 3> {
        let mut w = SMatrix::<T, 7, 3>::zeros();
        for (i, f) in self.feet.iter().enumerate() {
            let (hb, hg) = k.point_height_gradient(f);
            w[(2, i)] = T::one();
            w[(4, i)] = hb;
            w[(5, i)] = hg;
        }
        w
    }

    fn contact_curvature_at<T: Real>(&self, k: &Kinematics<T>, v: &SVector<T, 7>) -> SVector<T, 3> {
        let (bd, gd) = (v[4], v[5]);
        SVector::<T, 3>::from_fn(|i, _| {
            let (hbb, hbg, hgg) = k.point_height_hessian(&self.feet[i]);
            hbb * bd * bd + hbg * bd * gd * 2.0 + hgg * gd * gd
        })
    }
}

impl MechanicalSystem<7, 3, 6> for Tripod {
    fn mass_matrix<T: Real>(&self, q: &SVector<T, 7>) -> SMatrix<T, 7, 7> {
        self.mass_matrix_at(&Kinematics::new(q))
    }

    fn mass_matrix_times<T: Real>(&self, q: &SVector<T, 7>, a: &SVector<T, 7>) -> SVector<T, 7> {
        self.mass_matrix_times_at(&Kinematics::new(q), a)
    }

    fn bias_forces<T: Real>(&self, q: &SVector<T, 7>, v: &SVector<T, 7>) -> SVector<T, 7> {
        self.bias_forces_at(&Kinematics::new(q), q, v)
    }

    fn input_matrix<T: Real>(&self, q: &SVector<T, 7>) -> SMatrix<T, 7, 6> {
        self.input_matrix_at(&Kinematics::new(q))
    }

    /// One [`Kinematics`] for every term.
    fn equation_terms<T: Real>(
        &self,
        q: &SVector<T, 7>,
        v: &SVector<T, 7>,
        contacts: bool,
    ) -> EquationTerms<T, 7, 3, 6> {
        let k = Kinematics::new(q);
        EquationTerms {
            mass: self.mass_matrix_at(&k),
            bias: self.bias_forces_at(&k, q, v),
            input: self.input_matrix_at(&k),
            contacts: contacts.then(|| ContactTerms {
                jacobian: self.contact_jacobian_at(&k),
                curvature: self.contact_curvature_at(&k, v),
                distances: self.contact_distances_at(&k),
            }),
        }
    }

    fn input_times<T: Real>(&self, q: &SVector<T, 7>, u: &SVector<T, 6>) -> SVector<T, 7> {
        let k = Kinematics::new(q);
        let f = k.to_plank(&Vector3::new(u[0], u[1], u[2]));
        let t = transpose_times(
            &k.relative_axes(),
            &k.to_plank(&Vector3::new(u[3], u[4], u[5])),
        );
        let mut out = SVector::<T, 7>::zeros();
        for i in 0..3 {
            out[i] = f[i];
            out[3 + i] = t[i];
        }
        out[PHI] = k.lever.dot(&f) + t[3];
        out
    }

    fn contact_products<T: Real>(
        &self,
        q: &SVector<T, 7>,
        lambda: &SVector<T, 3>,
        a: &SVector<T, 7>,
        v: &SVector<T, 7>,
    ) -> (SVector<T, 7>, SVector<T, 3>, SVector<T, 3>) {
        // W has three nonzero rows: z_l (all ones), beta and gamma.
        let k = Kinematics::new(q);
        let mut w_lambda = SVector::<T, 7>::zeros();
        let (mut w_a, mut w_v) = (SVector::<T, 3>::zeros(), SVector::<T, 3>::zeros());
        for (i, f) in self.feet.iter().enumerate() {
            let (hb, hg) = k.point_height_gradient(f);
            w_lambda[2] += lambda[i];
            w_lambda[4] += hb * lambda[i];
            w_lambda[5] += hg * lambda[i];
            w_a[i] = a[2] + hb * a[4] + hg * a[5];
            w_v[i] = v[2] + hb * v[4] + hg * v[5];
        }
        (w_lambda, w_a, w_v)
    }

    fn contact_distances<T: Real>(&self, q: &SVector<T, 7>) -> SVector<T, 3> {
        self.contact_distances_at(&Kinematics::new(q))
    }

    fn contact_jacobian<T: Real>(&self, q: &SVector<T, 7>) -> SMatrix<T, 7, 3> {
        self.contact_jacobian_at(&Kinematics::new(q))
    }

    fn contact_curvature<T: Real>(&self, q: &SVector<T, 7>, v: &SVector<T, 7>) -> SVector<T, 3> {
        self.contact_curvature_at(&Kinematics::new(q), v)
    }

    /// Kinetic energy plus gravity (body at world height `p_z = sin(phi) x_l
    /// + cos(phi) z_l`, plank centre at `sin(phi) L_P/2`) plus the spring.
    fn energy(&self, q: &SVector<f64, 7>, v: &SVector<f64, 7>) -> f64 {
        let kinetic = 0.5 * v.dot(&(self.mass_matrix(q) * v));
        let (s, c) = q[PHI].sin_cos();
        let g = self.gravity;
        kinetic
            + self.body_mass * g * (s * q[0] + c * q[2])
            + self.plank_mass * g * 0.5 * self.plank_size[0] * s
            + 0.5 * self.stiffness * q[PHI] * q[PHI]
    }

    /// (F.4): `eta = sqrt(k_P / J_total)` with the body resting at the far
    /// end of the plank, `x_l = L_P - L_B/2` (the lowest frequency, ERRATA).
    fn baumgarte_eta(&self) -> f64 {
        let far = self.plank_size[0] - 0.5 * self.body_size[0];
        (self.stiffness / self.total_inertia(far)).sqrt()
    }

    /// Finite; the plank and the body not turned over (`|phi|`, `|gamma|` <
    /// pi/2) and away from the Euler angles' singularity (`|beta|` < pi/2);
    /// every closed foot on the plank's top surface.
    fn validity(
        &self,
        q: &SVector<f64, 7>,
        v: &SVector<f64, 7>,
        mode: Mode,
    ) -> Result<(), DomainViolation> {
        if !(q.iter().chain(v.iter()).all(|e| e.is_finite())) {
            return Err(DomainViolation("the state is not finite".into()));
        }
        let half_pi = std::f64::consts::FRAC_PI_2;
        if q[PHI].abs() >= half_pi || q[4].abs() >= half_pi || q[5].abs() >= half_pi {
            return Err(DomainViolation(format!(
                "the body or plank turned over: beta = {:.3} rad, gamma = {:.3} rad, phi = {:.3} rad",
                q[4], q[5], q[PHI]
            )));
        }
        // One rotation for every closed foot (`foot_position`, shared).
        let rotation = (mode != Mode::FREE).then(|| {
            let k = Kinematics::new(q);
            (k.p, k.local_rotation())
        });
        for i in (0..3).filter(|&i| mode.is_closed(i)) {
            let (p, r) = rotation.expect("a closed foot");
            let f = p + r * Vector3::from(self.feet[i]);
            if let Some(why) = self.off_plank(i, f[0], f[1]) {
                return Err(DomainViolation(format!(
                    "{why}, where the contact model holds"
                )));
            }
        }
        Ok(())
    }

    fn coordinate_names(&self) -> [&'static str; 7] {
        ["x_l", "y_l", "z_l", "alpha", "beta", "gamma", "phi"]
    }

    fn contact_names(&self) -> [&'static str; 3] {
        ["foot 1", "foot 2", "foot 3"]
    }
}
