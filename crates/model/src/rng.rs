//! Seeded random streams: one per component, derived from the scenario seed
//! and the component's name, so adding a component changes no other's noise.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The RNG used by every model.
pub type Stream = ChaCha8Rng;

/// A stream for `name` under `seed` (FNV-1a of the name, mixed with the seed
/// by SplitMix64).
pub fn stream(seed: u64, name: &str) -> Stream {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in name.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    let mut z = seed ^ h;
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^= z >> 31;
    ChaCha8Rng::seed_from_u64(z)
}
