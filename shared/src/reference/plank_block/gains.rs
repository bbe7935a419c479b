//! Feedback gains of the RS law for the plank-block, designed in local
//! coordinates and mapped to the global input directions (Appendix F.3).

use crate::control::GainSchedule;
use crate::hybrid::Mode;
use crate::reference::SegmentKey;
use crate::scenario::{ContactMapping, Control};
use nalgebra::{SMatrix, SVector};

/// The thesis's gains for the plank-block: PD in local coordinates,
/// `00K_l` (5.29)/(F.8) on `(x_l, y_l, theta_l)` in free motion mapped to
/// global inputs with the inverse of (F.15) as in (F.16), and `11K_l`
/// (F.25) on `(x_l, phi)` in contact mapped with the inverse of (F.21),
/// `tau_rot = 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlankBlockGains {
    /// `(K_p, K_d)` in free motion, the same for `x_l`, `y_l`, `theta_l`.
    pub free: (f64, f64),
    /// `(K_p, K_d)` in contact, the same for `x_l` and `phi`.
    pub contact: (f64, f64),
    /// Which inverse of (F.21) maps the local contact feedback to `(F_1, F_2)`.
    pub mapping: ContactMapping,
    /// `a = (l_P + l_B)/2`, the block's height above the plank axis in contact.
    pub contact_height: f64,
}

impl PlankBlockGains {
    /// Gains of a scenario's `[control]` table.
    pub fn new(control: &Control, contact_height: f64) -> Self {
        Self {
            free: (control.free.kp, control.free.kd),
            contact: (control.contact.kp, control.contact.kd),
            mapping: control.contact_mapping,
            contact_height,
        }
    }

    /// (F.16): `K = R(phi_ref) 00K_l` with `R = [[c, -s, 0], [s, c, 0], [0, 0, 1]]`,
    /// the inverse of (F.15) (ERRATA: the printed (5.30) has `-cos` in the first entry).
    pub fn free_gain(&self, phi: f64) -> SMatrix<f64, 3, 8> {
        let (kp, kd) = self.free;
        let mut kl = SMatrix::<f64, 3, 8>::zeros();
        for j in 0..3 {
            kl[(j, j)] = kp;
            kl[(j, 4 + j)] = kd;
        }
        let (s, c) = phi.sin_cos();
        let r = SMatrix::<f64, 3, 3>::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
        r * kl
    }

    /// The map from local contact inputs `(force along x_l, torque on phi)` to
    /// `(F_1, F_2)`: the inverse of (F.21) (determinant `x_l`), or with
    /// [`ContactMapping::Printed`] the printed (5.30)/(F.22), whose entry (1,1)
    /// has the opposite sign (ERRATA).
    pub fn contact_map(&self, x: f64, phi: f64) -> SMatrix<f64, 2, 2> {
        let a = self.contact_height;
        let (s, c) = phi.sin_cos();
        let m11 = match self.mapping {
            ContactMapping::Corrected => (x * c - a * s) / x,
            ContactMapping::Printed => (2.0 * a * s - 2.0 * x * c) / (2.0 * x),
        };
        SMatrix::<f64, 2, 2>::new(m11, -s / x, (a * c + x * s) / x, c / x)
    }

    /// (F.22)-(F.25): `K = [map; 0] 11K_l E` with `E` selecting `(x_l, phi, xdot_l, phidot)`.
    pub fn contact_gain(&self, x: f64, phi: f64) -> SMatrix<f64, 3, 8> {
        let (kp, kd) = self.contact;
        let mut kl = SMatrix::<f64, 2, 8>::zeros();
        kl[(0, 0)] = kp; // x_l
        kl[(0, 4)] = kd; // xdot_l
        kl[(1, 3)] = kp; // phi
        kl[(1, 7)] = kd; // phidot
        let k2 = self.contact_map(x, phi) * kl;
        let mut k = SMatrix::<f64, 3, 8>::zeros();
        k.fixed_rows_mut::<2>(0).copy_from(&k2);
        k
    }
}

impl GainSchedule<8, 3> for PlankBlockGains {
    fn gain(
        &self,
        key: SegmentKey,
        _t: f64,
        alpha: &SVector<f64, 8>,
    ) -> Option<SMatrix<f64, 3, 8>> {
        match key.mode {
            Mode::FREE => Some(self.free_gain(alpha[3])),
            m if m == Mode::full(2) => Some(self.contact_gain(alpha[0], alpha[3])),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{MechanicalSystem, PlankBlock};
    use crate::scenario::Scenario;
    use nalgebra::Vector4;

    fn gains(mapping: ContactMapping) -> PlankBlockGains {
        let s = Scenario::builtin("thesis").unwrap();
        let mut g =
            PlankBlockGains::new(&s.control, PlankBlock::from_scenario(&s).contact_height());
        g.mapping = mapping;
        g
    }

    #[test]
    fn corrected_contact_map_inverts_f21() {
        let g = gains(ContactMapping::Corrected);
        let (x, phi) = (1.3, -0.25f64);
        let (s, c) = phi.sin_cos();
        let a = g.contact_height;
        let f21 = SMatrix::<f64, 2, 2>::new(c, s, -a * c - x * s, -a * s + x * c);
        assert!((f21 * g.contact_map(x, phi) - SMatrix::<f64, 2, 2>::identity()).amax() < 1e-14);
        assert!((f21.determinant() - x).abs() < 1e-14);
        // The printed mapping differs only in the sign of entry (1,1).
        let p = gains(ContactMapping::Printed).contact_map(x, phi);
        let q = g.contact_map(x, phi);
        assert!((p[(0, 0)] + q[(0, 0)]).abs() < 1e-14);
        assert_eq!(
            (p[(0, 1)], p[(1, 0)], p[(1, 1)]),
            (q[(0, 1)], q[(1, 0)], q[(1, 1)])
        );
    }

    #[test]
    fn local_contact_feedback_acts_along_x_l_and_phi() {
        // With tau_rot = 0 the generalized force S_l u on (x_l, phi) must equal
        // the local PD law -11K_l z on those coordinates (rows 1 and 4 of S_l).
        let s = Scenario::builtin("thesis").unwrap();
        let pb = PlankBlock::from_scenario(&s);
        let g = gains(ContactMapping::Corrected);
        let (x, phi) = (1.7, -0.3);
        let q = Vector4::new(x, pb.contact_height(), 0.0, phi);
        let sl = pb.input_matrix(&q);
        let z = SVector::<f64, 8>::from([0.01, 0.0, 0.0, 0.02, -0.03, 0.0, 0.0, 0.05]);
        let u = -g.contact_gain(x, phi) * z;
        let generalized = sl * u;
        let (kp, kd) = g.contact;
        assert!((generalized[0] - -(kp * z[0] + kd * z[4])).abs() < 1e-12);
        assert!((generalized[3] - -(kp * z[3] + kd * z[7])).abs() < 1e-12);
    }

    #[test]
    fn free_gain_acts_along_the_local_block_coordinates() {
        let s = Scenario::builtin("thesis").unwrap();
        let pb = PlankBlock::from_scenario(&s);
        let mut g = gains(ContactMapping::Corrected);
        g.free = (40.0, 40.0);
        let phi = -0.2;
        let q = Vector4::new(0.8, 2.0, 0.3, phi);
        let z = SVector::<f64, 8>::from([0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let generalized = pb.input_matrix(&q) * (-g.free_gain(phi) * z);
        // (F.10)-(F.11): a perturbation in x_l gives a force along x_l only.
        assert!(
            (generalized[0] - -4.0).abs() < 1e-12
                && generalized[1].abs() < 1e-12
                && generalized[2].abs() < 1e-12
        );
    }
}
