//! Feedback gains of the RS law for the tripod (TRIPOD.md "Control"): PD on
//! the controlled coordinates as a generalized force, mapped to `u` through
//! the inverse of the input matrix's rows for those coordinates at the
//! reference configuration. Free motion: the 6x6 body block of `S(q_ref)`
//! on `(x_l, y_l, z_l, alpha, beta, gamma)`, the analogue of (F.16).
//! Contact: the 4x4 map of the contact feedforward on `(x_l, y_l, alpha,
//! phi)`, with the same no-tilting-torque condition, the analogue of the
//! corrected inverse of (F.21).

use super::segments::contact_directions;
use crate::control::GainSchedule;
use crate::hybrid::Mode;
use crate::model::{MechanicalSystem, Tripod};
use crate::reference::SegmentKey;
use crate::scenario::TripodControl;
use nalgebra::{SMatrix, SVector};

/// The reduced coordinates of the contact phase, `(x_l, y_l, alpha, phi)`.
const REDUCED: [usize; 4] = [0, 1, 3, 6];

/// PD gains mapped through the input matrix at the reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TripodGains {
    /// The system (its input matrix maps the generalized forces).
    pub system: Tripod,
    /// `(K_p, K_d)` in free motion, on the six body coordinates.
    pub free: (f64, f64),
    /// `(K_p, K_d)` in contact, on `(x_l, y_l, alpha, phi)`.
    pub contact: (f64, f64),
}

impl TripodGains {
    /// Gains of a scenario's `[control]` table.
    pub fn new(control: &TripodControl, system: Tripod) -> Self {
        Self {
            system,
            free: (control.free.kp, control.free.kd),
            contact: (control.contact.kp, control.contact.kd),
        }
    }

    /// Free motion: `K = S_B(q)^-1 [K_p I_6, 0, K_d I_6, 0]`, so that the
    /// feedback `-K e` is the generalized force `-(K_p e_q + K_d e_v)` on
    /// each body coordinate (`S_B`: the body rows of `S`).
    pub fn free_gain(&self, q: &SVector<f64, 7>) -> SMatrix<f64, 6, 14> {
        let (kp, kd) = self.free;
        let body = self.system.input_matrix(q).fixed_rows::<6>(0).into_owned();
        let inv = body
            .try_inverse()
            .unwrap_or_else(|| SMatrix::from_element(f64::NAN));
        let mut pd = SMatrix::<f64, 6, 14>::zeros();
        for j in 0..6 {
            pd[(j, j)] = kp;
            pd[(j, 7 + j)] = kd;
        }
        inv * pd
    }

    /// The map from generalized forces on `(x_l, y_l, alpha, phi)` to `u`:
    /// `B (S_R B)^-1`, with `B` the contact phase's input directions (force
    /// and a torque along the plank's normal) and `S_R` the rows of `S` of
    /// the reduced coordinates.
    pub fn contact_map(&self, q: &SVector<f64, 7>) -> SMatrix<f64, 6, 4> {
        let b = contact_directions(q[6]);
        let sb = self.system.input_matrix(q) * b;
        let reduced = SMatrix::<f64, 4, 4>::from_fn(|r, c| sb[(REDUCED[r], c)]);
        b * reduced
            .try_inverse()
            .unwrap_or_else(|| SMatrix::from_element(f64::NAN))
    }

    /// Contact: `K = B (S_R B)^-1 [K_p E, K_d E]` with `E` selecting `(x_l, y_l, alpha, phi)`.
    pub fn contact_gain(&self, q: &SVector<f64, 7>) -> SMatrix<f64, 6, 14> {
        let (kp, kd) = self.contact;
        let mut pd = SMatrix::<f64, 4, 14>::zeros();
        for (r, &i) in REDUCED.iter().enumerate() {
            pd[(r, i)] = kp;
            pd[(r, 7 + i)] = kd;
        }
        self.contact_map(q) * pd
    }
}

impl GainSchedule<14, 6> for TripodGains {
    fn gain(
        &self,
        key: SegmentKey,
        _t: f64,
        alpha: &SVector<f64, 14>,
    ) -> Option<SMatrix<f64, 6, 14>> {
        let q = alpha.fixed_rows::<7>(0).into_owned();
        match key.mode {
            Mode::FREE => Some(self.free_gain(&q)),
            m if m == Mode::full(3) => Some(self.contact_gain(&q)),
            _ => None,
        }
    }
}
