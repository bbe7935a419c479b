//! Seeded perturbations of the initial state (`--perturb-seed`, soak
//! episodes, timing-study episodes): reproducible from (seed, episode).

/// One episode's seeded perturbation (`--perturb-seed`) of a system with
/// `NX` states.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Perturbation<const NX: usize> {
    /// Episode (1-based).
    pub episode: u32,
    /// Weight of the first direction (the plank-block's (5.27)); the second
    /// ((5.32)) has `1 - a`.
    pub a: f64,
    /// Size.
    pub eps: f64,
    /// Direction, in the system's state order.
    #[serde(serialize_with = "as_slice")]
    pub direction: [f64; NX],
}

fn as_slice<S: serde::Serializer, const NX: usize>(d: &[f64; NX], s: S) -> Result<S::Ok, S::Error> {
    serde::Serialize::serialize(d.as_slice(), s)
}

impl<const NX: usize> Perturbation<NX> {
    /// The perturbation of `episode` under `seed` (splitmix64 of both:
    /// reproducible): `a d_1 + (1 - a) d_2` of the system's
    /// `System::seeded_directions`, with `a` uniform in [0, 1], and `eps`
    /// uniform in [0.05, 1].
    pub fn draw(seed: u64, episode: u32, directions: &[[f64; NX]; 2]) -> Self {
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
        let [d1, d2] = directions;
        let direction = std::array::from_fn(|i| a * d1[i] + (1.0 - a) * d2[i]);
        Perturbation {
            episode,
            a,
            eps,
            direction,
        }
    }
}
