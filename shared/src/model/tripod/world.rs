//! The tripod derived from its Lagrangian in world-frame quantities, the
//! analogue of Appendix C.1 for the plank-block: the body's world position
//! `p = R_P p_l` and orientation `R_B = R_P R_l`, the plank's rotation
//! `R_P = R_y(-phi)`, all built from rotation matrices (no Jacobian written
//! by hand), their velocities by differentiating them along `qdot`, and
//!
//! ```text
//! L = m_B |pdot|^2 / 2 + omega_B^T R_B J_B R_B^T omega_B / 2
//!   + m_P |cdot|^2 / 2 + omega_P^T R_P J_P R_P^T omega_P / 2
//!   - m_B g p_z - m_P g c_z - k_P phi^2 / 2
//! ```
//!
//! with `[omega]_x = Rdot R^T` (world angular velocities) and `c = R_P
//! (L_P/2, 0, 0)` the plank's centre. Lagrange's equations
//! `d/dt dL/dqdot - dL/dq = Q` give `M = d2L/dqdot2` and
//! `H = dL/dq - (d2L/dqdot dq) qdot - b_P phidot e_phi`; the input matrix
//! follows from the virtual power `F . pdot + tau . omega_B`, the contact
//! distances from the feet's world positions along the plank's normal
//! `R_P e_z`. Everything is differentiated exactly with num-dual (second
//! order over the 14 state variables, a first-order dual inside for the
//! velocities). This is what [`super::Tripod`]'s closed forms are checked
//! against; it is slow and meant for tests and for deriving new systems.

use super::Tripod;
use nalgebra::{SMatrix, SVector};
use num_dual::{Dual, DualNum};

type V3<X> = [X; 3];
type M3<X> = [[X; 3]; 3];

/// A scalar the Lagrangian is evaluated in: `f64` or a dual number over it.
pub trait Scalar: DualNum<Primitive = f64> + Copy {}
impl<X: DualNum<Primitive = f64> + Copy> Scalar for X {}

fn mat_mul<X: Scalar>(a: &M3<X>, b: &M3<X>) -> M3<X> {
    std::array::from_fn(|i| {
        std::array::from_fn(|j| a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j])
    })
}

fn mat_vec<X: Scalar>(a: &M3<X>, v: &V3<X>) -> V3<X> {
    std::array::from_fn(|i| a[i][0] * v[0] + a[i][1] * v[1] + a[i][2] * v[2])
}

fn transpose<X: Copy>(a: &M3<X>) -> M3<X> {
    std::array::from_fn(|i| std::array::from_fn(|j| a[j][i]))
}

fn dot<X: Scalar>(a: &V3<X>, b: &V3<X>) -> X {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Rotation about axis `k` (0 = x, 1 = y, 2 = z) by `angle`.
fn rotation<X: Scalar>(k: usize, angle: X) -> M3<X> {
    let (s, c) = (angle.sin(), angle.cos());
    let (o, z) = (X::one(), X::zero());
    match k {
        0 => [[o, z, z], [z, c, -s], [z, s, c]],
        1 => [[c, z, s], [z, o, z], [-s, z, c]],
        _ => [[c, -s, z], [s, c, z], [z, z, o]],
    }
}

fn constant<X: Scalar>(v: &[f64; 3]) -> V3<X> {
    v.map(X::from)
}

/// Value and rate of a quantity evaluated on `q + s qdot` at `s = 0`.
fn re<X: Scalar, const N: usize>(v: &[Dual<X>; N]) -> [X; N] {
    v.map(|d| d.re)
}
fn rate<X: Scalar, const N: usize>(v: &[Dual<X>; N]) -> [X; N] {
    v.map(|d| d.eps)
}

/// The world angular velocity of a rotation `R(s)`: `[omega]_x = Rdot R^T`.
fn angular_velocity<X: Scalar>(r: &M3<Dual<X>>) -> V3<X> {
    let value: M3<X> = r.map(|row| re(&row));
    let dot_r: M3<X> = r.map(|row| rate(&row));
    let w = mat_mul(&dot_r, &transpose(&value));
    [w[2][1], w[0][2], w[1][0]]
}

/// The tripod seen from the world frame.
#[derive(Debug, Clone, Copy)]
pub struct WorldTripod(pub Tripod);

/// The terms of (2.4) derived from the Lagrangian.
#[derive(Debug, Clone, Copy)]
pub struct WorldTerms {
    /// `M(q)`.
    pub mass_matrix: SMatrix<f64, 7, 7>,
    /// `H(q, v)`.
    pub bias_forces: SVector<f64, 7>,
    /// `S(q)`.
    pub input_matrix: SMatrix<f64, 7, 6>,
    /// `h(q)`.
    pub contact_distances: SVector<f64, 3>,
    /// `W(q) = dh/dq^T`.
    pub contact_jacobian: SMatrix<f64, 7, 3>,
    /// `d2/dt2 h` at `qddot = 0`: `v^T (d2 h/dq2) v`.
    pub contact_curvature: SVector<f64, 3>,
}

impl WorldTripod {
    /// `(R_P, p, R_B)` at `q`: the plank's rotation, the body's world
    /// position (hinge `O` at the origin) and world orientation.
    fn pose<X: Scalar>(q: &[X; 7]) -> (M3<X>, V3<X>, M3<X>) {
        let rp = rotation(1, -q[6]);
        let rl = mat_mul(
            &mat_mul(&rotation(2, q[3]), &rotation(1, q[4])),
            &rotation(0, q[5]),
        );
        (rp, mat_vec(&rp, &[q[0], q[1], q[2]]), mat_mul(&rp, &rl))
    }

    /// `q + s qdot` as first-order duals in `s`.
    fn moving<X: Scalar>(q: &[X; 7], qd: &[X; 7]) -> [Dual<X>; 7] {
        std::array::from_fn(|k| Dual::new(q[k], qd[k]))
    }

    /// The body's world velocity and angular velocity `(pdot, omega_B)`.
    fn body_twist<X: Scalar>(q: &[X; 7], qd: &[X; 7]) -> (V3<X>, V3<X>) {
        let (_, p, rb) = Self::pose(&Self::moving(q, qd));
        (rate(&p), angular_velocity(&rb))
    }

    /// `L(q, qdot) = T - V`.
    pub fn lagrangian<X: Scalar>(&self, q: &[X; 7], qd: &[X; 7]) -> X {
        let t = &self.0;
        let half = X::from(0.5);
        let g = X::from(t.gravity);
        let (rp, p, rb) = Self::pose(&Self::moving(q, qd));
        // Body.
        let (p_dot, omega_b) = (rate(&p), angular_velocity(&rb));
        let rb_re: M3<X> = rb.map(|row| re(&row));
        let body_axes = mat_vec(&transpose(&rb_re), &omega_b);
        let jb = constant::<X>(&t.body_inertia);
        let rot_b = dot(&body_axes, &std::array::from_fn(|i| jb[i] * body_axes[i]));
        let kinetic_b = half * (X::from(t.body_mass) * dot(&p_dot, &p_dot) + rot_b);
        // Plank: centre R_P (L_P/2, 0, 0); only J_P,yy is known (and only it
        // matters: the plank turns about y), so the other two are set equal.
        let jp = X::from(t.plank_inertia);
        let centre_l = [X::from(0.5 * t.plank_size[0]), X::zero(), X::zero()];
        let rp_dual: M3<Dual<X>> = rp;
        let centre: V3<Dual<X>> = mat_vec(&rp_dual, &centre_l.map(Dual::from_re));
        let c_dot = rate(&centre);
        let omega_p = angular_velocity(&rp_dual);
        let kinetic_p =
            half * (X::from(t.plank_mass) * dot(&c_dot, &c_dot) + jp * dot(&omega_p, &omega_p));
        let potential = g * (X::from(t.body_mass) * p[2].re + X::from(t.plank_mass) * centre[2].re)
            + half * X::from(t.stiffness) * q[6] * q[6];
        kinetic_b + kinetic_p - potential
    }

    /// The height of each foot above the plank's top surface, along its
    /// normal `R_P e_z`, from the feet's world positions `p + R_B f_i`.
    fn feet_heights<X: Scalar>(&self, q: &[X; 7]) -> [X; 3] {
        let (rp, p, rb) = Self::pose(q);
        let normal = [rp[0][2], rp[1][2], rp[2][2]];
        std::array::from_fn(|i| {
            let f = mat_vec(&rb, &constant(&self.0.feet[i]));
            let world: V3<X> = std::array::from_fn(|k| p[k] + f[k]);
            dot(&normal, &world) - X::from(0.5 * self.0.plank_size[2])
        })
    }

    /// Every term of (2.4) at `(q, v)`, by automatic differentiation.
    pub fn terms(&self, q: &SVector<f64, 7>, v: &SVector<f64, 7>) -> WorldTerms {
        // Second derivatives of L over x = (q, qdot).
        let x = SVector::<f64, 14>::from_fn(|i, _| if i < 7 { q[i] } else { v[i - 7] });
        let (_, grad, hess) = num_dual::hessian(
            |x| {
                let q: [_; 7] = std::array::from_fn(|i| x[i]);
                let qd: [_; 7] = std::array::from_fn(|i| x[7 + i]);
                self.lagrangian(&q, &qd)
            },
            &x,
        );
        let mass_matrix: SMatrix<f64, 7, 7> = hess.fixed_view::<7, 7>(7, 7).into_owned();
        let mixed: SMatrix<f64, 7, 7> = hess.fixed_view::<7, 7>(7, 0).into_owned();
        let mut bias_forces = grad.fixed_rows::<7>(0).into_owned() - mixed * v;
        bias_forces[6] -= self.0.damping * v[6];
        // S^T = d(pdot, omega_B)/dqdot (the virtual power is linear in qdot).
        let (_, twist) = num_dual::jacobian(
            |qd| {
                let qd: [_; 7] = std::array::from_fn(|i| qd[i]);
                let q: [_; 7] = std::array::from_fn(|i| q[i].into());
                let (p_dot, omega) = Self::body_twist(&q, &qd);
                SVector::<_, 6>::from_fn(|i, _| if i < 3 { p_dot[i] } else { omega[i - 3] })
            },
            v,
        );
        let (h, w) = num_dual::jacobian(
            |q| {
                let q: [_; 7] = std::array::from_fn(|i| q[i]);
                SVector::from(self.feet_heights(&q))
            },
            q,
        );
        let contact_curvature = SVector::<f64, 3>::from_fn(|i, _| {
            let (_, _, d2) = num_dual::second_derivative(
                |s| {
                    let qs: [_; 7] = std::array::from_fn(|k| s * v[k] + q[k]);
                    self.feet_heights(&qs)[i]
                },
                0.0,
            );
            d2
        });
        WorldTerms {
            mass_matrix,
            bias_forces,
            input_matrix: twist.transpose(),
            contact_distances: h,
            contact_jacobian: w.transpose(),
            contact_curvature,
        }
    }
}
