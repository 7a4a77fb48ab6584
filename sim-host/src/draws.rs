//! Paired randomness: the ignition draw of node j at step t is a fixed
//! function u(seed, t, j) of the episode's seed, so every policy run on one
//! seed faces the same draws wherever the states allow (a node that is
//! normal under two policies ignites under both or under neither).
//!
//! The draws are ChaCha8 keyed by the seed: step t reads stream t + 1 from
//! its start, one 64-bit word per node in node order, drawn for every node
//! whether or not it can ignite (stream 0 is the episode's other stream:
//! the initial incidents).

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{Rng, SeedableRng};

/// The counter-based ignition draws of one episode.
#[derive(Clone, Debug)]
pub struct IgnitionDraws {
    rng: ChaCha8Rng,
}

impl IgnitionDraws {
    /// The draws of the episode with this seed.
    pub fn new(seed: u64) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// `out[j] = u(seed, t, j)` for every node j of `out`, each uniform in
    /// `[0, 1)`.
    ///
    /// ```
    /// use sim_host::draws::IgnitionDraws;
    /// let mut a = [0.0f32; 4];
    /// let mut b = [0.0f32; 2];
    /// IgnitionDraws::new(7).fill(3, &mut a);
    /// IgnitionDraws::new(7).fill(3, &mut b);
    /// assert_eq!(a[..2], b); // node j's draw does not depend on the others
    /// assert!(a.iter().all(|u| (0.0..1.0).contains(u)));
    /// ```
    pub fn fill(&mut self, t: u16, out: &mut [f32]) {
        self.rng.set_stream(u64::from(t) + 1);
        self.rng.set_word_pos(0);
        for u in out {
            *u = uniform_unit(&mut self.rng);
        }
    }
}

/// A uniform `f32` in `[0, 1)` from the top 24 bits of one draw: the one
/// uniform draw of the simulator and the trainer.
///
/// ```
/// use rand_chacha::ChaCha8Rng;
/// use rand_chacha::rand_core::SeedableRng;
/// let u = sim_host::draws::uniform_unit(&mut ChaCha8Rng::seed_from_u64(1));
/// assert!((0.0..1.0).contains(&u));
/// ```
pub fn uniform_unit(rng: &mut impl Rng) -> f32 {
    (rng.next_u64() >> 40) as f32 / (1u64 << 24) as f32
}
