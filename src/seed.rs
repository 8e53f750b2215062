//! Seeds for independent, reproducible random streams, so that a run's output depends only on
//! its seed and options, never on thread count or scheduling.
//!
//! Both derivations end in SplitMix64's output function (Steele, Lea and Flood, *Fast
//! splittable pseudorandom number generators*, OOPSLA 2014), whose avalanche makes nearby
//! inputs (seed 7 and seed 8, batch 3 and batch 4) give unrelated streams.

/// SplitMix64's increment: 2⁶⁴ divided by the golden ratio, odd.
const GOLDEN_GAMMA: u64 = 0x9e37_79b9_7f4a_7c15;

/// SplitMix64's output function: a bijective 64-bit mix.
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The seed of item `index` of a run seeded with `seed` (e.g. a batch of latent samples):
/// the first SplitMix64 output of the state `seed + index · C`.
///
/// # Example
///
/// ```
/// use dexgrasp::seed::indexed_seed;
/// assert_eq!(indexed_seed(7, 3), indexed_seed(7, 3));
/// assert_ne!(indexed_seed(7, 3), indexed_seed(7, 4));
/// assert_eq!(indexed_seed(0, 0), 0xe220_a839_7b1d_cdaf);
/// ```
pub fn indexed_seed(seed: u64, index: u64) -> u64 {
    mix64(
        seed.wrapping_add(GOLDEN_GAMMA)
            .wrapping_add(index.wrapping_mul(0xbf58_476d_1ce4_e5b9)),
    )
}

/// The seed of the stream named (`tag`, `name`, `index`) of a run seeded with `seed`: the
/// strings are hashed by FNV-1a, mixed into the seed, and the result stepped twice through
/// SplitMix64.
pub fn named_seed(seed: u64, tag: &str, name: &str, index: usize) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in tag.bytes().chain([0]).chain(name.bytes()) {
        h = (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3);
    }
    let mut z = seed ^ h.rotate_left(17) ^ (index as u64).wrapping_mul(GOLDEN_GAMMA);
    for _ in 0..2 {
        z = mix64(z.wrapping_add(GOLDEN_GAMMA));
    }
    z
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Datasets written by earlier versions stay reproducible only while these values hold; the
    /// expected value was computed by an independent Python transcription of the definition.
    #[test]
    fn named_seed_is_pinned_and_separates_streams() {
        assert_eq!(
            named_seed(7, "cloud", "005_tomato_soup_can", 1),
            0x971e_79b2_216b_858c
        );
        let base = named_seed(7, "cloud", "005_tomato_soup_can", 1);
        assert_ne!(base, named_seed(7, "order", "005_tomato_soup_can", 1));
        assert_ne!(base, named_seed(7, "cloud", "004_sugar_box", 1));
        assert_ne!(base, named_seed(7, "cloud", "005_tomato_soup_can", 2));
        assert_ne!(base, named_seed(8, "cloud", "005_tomato_soup_can", 1));
        // The separator keeps ("ab", "c") and ("a", "bc") apart.
        assert_ne!(named_seed(0, "ab", "c", 0), named_seed(0, "a", "bc", 0));
    }
}
