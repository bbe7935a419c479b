//! Numbers printed in the thesis, kept in one place so that tests, the CLI
//! and the reproduction report compare computed values with them, and the
//! reasons for every known difference (ERRATA) next to the numbers.

mod jump_gains;

pub use jump_gains::{Agreement, E5, E6, GainComparison, compare_jump_gains};

/// Perturbed impact times printed for eps = 1 (Sections 5.4, ode45 at 1e-3):
/// case2 right corner then both, case3 left corner then both.
pub const IMPACT_TIMES_CASE2: [f64; 2] = [0.8439, 0.8981];
/// See [`IMPACT_TIMES_CASE2`].
pub const IMPACT_TIMES_CASE3: [f64; 2] = [1.0515, 1.1253];
/// (E.1), printed with the plank's hinge inertia counted twice (ERRATA).
pub const PSI_PRINTED: f64 = 1.9843;
/// (E.3): `d psi / d x` at `alpha(tau-)`, printed (same choice as (E.1)).
pub const PSI_GRADIENT_PRINTED: [f64; 8] = [-0.1596, 0.0, -0.0096, 0.0, 0.0, 0.0, 0.0, 0.0];
/// The frozen free-motion feedback at the first impact of case3, eps = 1,
/// `K_p = K_d = 40` (Section 5.4, Figure 5.26).
pub const FROZEN_FEEDBACK_CASE3: [f64; 3] = [-0.1276, -0.1383, -0.0065];
