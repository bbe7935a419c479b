//! The two lower corners of a rectangular block above a flat surface, in
//! the surface's frame (5.7), (C.22)-(C.26): the contact distances of the
//! plank-block and of the block on a floor are the same functions of the
//! block's height `y` and angle `theta`.

use crate::math::Real;
use nalgebra::Vector2;

/// Corner geometry: half the block's length and height, and the surface height.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct BlockCorners {
    /// `L_B / 2`.
    pub half_length: f64,
    /// `l_B / 2`.
    pub half_height: f64,
    /// Height of the surface in the frame of `y` (`l_P / 2` for the plank).
    pub surface: f64,
}

impl BlockCorners {
    /// `(h_1, h_2)`: left corner `C_L`, right corner `C_R` (5.7).
    pub fn distances<T: Real>(&self, y: T, theta: T) -> Vector2<T> {
        let base = y - self.surface - theta.cos() * self.half_height;
        let lever = theta.sin() * self.half_length;
        Vector2::new(base - lever, base + lever)
    }

    /// `d h_i / d theta` (`d h_i / d y = 1`).
    pub fn d_theta<T: Real>(&self, theta: T) -> Vector2<T> {
        let (s, c) = (theta.sin(), theta.cos());
        Vector2::new(
            s * self.half_height - c * self.half_length,
            s * self.half_height + c * self.half_length,
        )
    }

    /// `d^2 h_i / d theta^2 * thetadot^2`: the curvature term of the normal acceleration.
    pub fn curvature<T: Real>(&self, theta: T, thetadot: T) -> Vector2<T> {
        let (s, c) = (theta.sin(), theta.cos());
        let w = thetadot * thetadot;
        Vector2::new(
            w * (c * self.half_height + s * self.half_length),
            w * (c * self.half_height - s * self.half_length),
        )
    }
}
