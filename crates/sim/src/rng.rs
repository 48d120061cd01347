//! A small deterministic random number generator (SplitMix64 seeding a PCG-XSH-RR 64/32 stream).
//!
//! zson writes its own so that the generated houses and episodes stay bit-for-bit the same across
//! versions of third-party crates: a change here is a change of generator version.

/// Mixes a 64-bit value (SplitMix64's finaliser); used to derive independent seeds.
pub fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Derives a seed from a base seed and a string key (FNV-1a of the key, mixed with the seed), so
/// that a random choice depends on what it is for, never on the order things run in.
pub fn seed_for(base: u64, key: &str) -> u64 {
    let mut h: u64 = 0xCBF2_9CE4_8422_2325;
    for b in key.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01B3);
    }
    mix64(base ^ mix64(h))
}

/// PCG-XSH-RR generator with 64-bit state and 32-bit output.
#[derive(Debug, Clone)]
pub struct Rng {
    state: u64,
    inc: u64,
}

impl Rng {
    /// A generator for `seed`.
    pub fn new(seed: u64) -> Self {
        let mut r = Self {
            state: 0,
            inc: (mix64(seed ^ 0xDA3E_39CB_94B9_5BDB) << 1) | 1,
        };
        r.next_u32();
        r.state = r.state.wrapping_add(mix64(seed));
        r.next_u32();
        r
    }

    /// The next 32 random bits.
    pub fn next_u32(&mut self) -> u32 {
        let old = self.state;
        self.state = old
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(self.inc);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        let rot = (old >> 59) as u32;
        xorshifted.rotate_right(rot)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        (u64::from(self.next_u32()) << 32) | u64::from(self.next_u32())
    }

    /// Uniform in [0, 1).
    pub fn f32(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.f32()
    }

    /// Uniform integer in [0, n); `n` must be positive.
    pub fn below(&mut self, n: usize) -> usize {
        debug_assert!(n > 0);
        // Lemire's multiply-shift; the tiny bias is irrelevant here and keeps it branch-free.
        ((u64::from(self.next_u32()) * n as u64) >> 32) as usize
    }

    /// True with probability `p`.
    pub fn chance(&mut self, p: f32) -> bool {
        self.f32() < p
    }

    /// A uniformly chosen element; `None` for an empty slice.
    pub fn pick<'a, T>(&mut self, items: &'a [T]) -> Option<&'a T> {
        if items.is_empty() {
            None
        } else {
            Some(&items[self.below(items.len())])
        }
    }

    /// Fisher–Yates shuffle.
    pub fn shuffle<T>(&mut self, items: &mut [T]) {
        for i in (1..items.len()).rev() {
            let j = self.below(i + 1);
            items.swap(i, j);
        }
    }

    /// An index drawn with probability proportional to `weights` (all non-negative, not all 0).
    pub fn weighted(&mut self, weights: &[f32]) -> usize {
        let total: f32 = weights.iter().sum();
        let mut x = self.f32() * total;
        for (i, &w) in weights.iter().enumerate() {
            if x < w {
                return i;
            }
            x -= w;
        }
        weights.len().saturating_sub(1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_stream_and_pinned_values() {
        let mut a = Rng::new(42);
        let mut b = Rng::new(42);
        let xs: Vec<u32> = (0..8).map(|_| a.next_u32()).collect();
        let ys: Vec<u32> = (0..8).map(|_| b.next_u32()).collect();
        assert_eq!(xs, ys);
        // Pinned (values from an independent Python implementation of the seeding and of
        // PCG32): a change here changes every generated house (bump the generator version).
        let mut c = Rng::new(0);
        let first: Vec<u32> = (0..4).map(|_| c.next_u32()).collect();
        assert_eq!(
            first,
            [3_253_978_517, 481_878_817, 3_518_207_337, 403_016_826]
        );
        assert_ne!(Rng::new(1).next_u32(), first[0]);
    }

    #[test]
    fn the_stream_is_pcg32_as_its_reference_demo_prints_it() {
        // pcg32_srandom_r(42, 54) and its first six outputs in pcg-c's pcg32-demo.
        let mut r = Rng {
            state: 0,
            inc: (54 << 1) | 1,
        };
        r.next_u32();
        r.state = r.state.wrapping_add(42);
        r.next_u32();
        let xs: Vec<u32> = (0..6).map(|_| r.next_u32()).collect();
        assert_eq!(
            xs,
            [
                0xa15c_02b7,
                0x7b47_f409,
                0xba1d_3330,
                0x83d2_f293,
                0xbfa4_784b,
                0xcbed_606e
            ]
        );
    }

    #[test]
    fn ranges_stay_in_bounds_and_cover() {
        let mut r = Rng::new(3);
        let mut seen = [false; 7];
        for _ in 0..1000 {
            let x = r.f32();
            assert!((0.0..1.0).contains(&x));
            let k = r.below(7);
            seen[k] = true;
            let y = r.range(-2.0, 5.0);
            assert!((-2.0..5.0).contains(&y));
        }
        assert!(seen.iter().all(|&s| s));
    }

    #[test]
    fn seed_for_depends_on_key_and_base() {
        assert_ne!(seed_for(1, "a"), seed_for(1, "b"));
        assert_ne!(seed_for(1, "a"), seed_for(2, "a"));
        // Pinned, from the same Python implementation: houses are seeded by their ids this way.
        assert_eq!(seed_for(9, "synth/val/3"), 17_268_362_005_237_015_382);
    }

    #[test]
    fn weighted_respects_zero_weights() {
        let mut r = Rng::new(5);
        for _ in 0..200 {
            let i = r.weighted(&[0.0, 1.0, 0.0, 2.0]);
            assert!(i == 1 || i == 3);
        }
    }
}
