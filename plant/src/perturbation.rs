//! Seeded perturbations of the initial state (`--perturb-seed`, soak
//! episodes, timing-study episodes): reproducible from (seed, episode).

/// One episode's seeded perturbation (`--perturb-seed`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Perturbation {
    /// Episode (1-based).
    pub episode: u32,
    /// Weight of the (5.27) direction; (5.32) has `1 - a`.
    pub a: f64,
    /// Size.
    pub eps: f64,
    /// Direction, state order of (5.19).
    pub direction: [f64; 8],
}

impl Perturbation {
    /// The perturbation of `episode` under `seed` (splitmix64 of both: reproducible).
    pub fn draw(seed: u64, episode: u32) -> Perturbation {
        let mut z = seed ^ (u64::from(episode)).wrapping_mul(0x9e37_79b9_7f4a_7c15);
        let mut next = || {
            z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut x = z;
            x = (x ^ (x >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            x = (x ^ (x >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            ((x ^ (x >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        };
        let a = next();
        let eps = 0.05 + 0.95 * next();
        let (c1, c3) = (
            refspread::scenario::Case::Case1.direction(),
            refspread::scenario::Case::Case3.direction(),
        );
        let direction = std::array::from_fn(|i| a * c1[i] + (1.0 - a) * c3[i]);
        Perturbation {
            episode,
            a,
            eps,
            direction,
        }
    }
}
