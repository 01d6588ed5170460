//! A portable, named pseudo-random generator: xoshiro256++ seeded through SplitMix64.
//!
//! Both algorithms are fully specified integer recurrences (Blackman & Vigna), so a seed gives
//! the same numbers on every platform and in every language that implements them; the normal
//! deviates use `libm`, which is also platform-independent. `rand::StdRng` is deliberately not
//! used: its algorithm may change between releases.

/// One step of SplitMix64: advances `state` and returns the next output.
pub fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// xoshiro256++ with a Box–Muller normal cache.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Xoshiro256PlusPlus {
    s: [u64; 4],
    cached_normal: Option<f64>,
}

impl Xoshiro256PlusPlus {
    /// A generator for (`seed`, `stream`): distinct streams are independent, so env `i` of a
    /// batch can use stream `i` and its numbers do not depend on the batch size.
    pub fn new(seed: u64, stream: u64) -> Self {
        let mut sm = seed ^ stream.wrapping_mul(0xD1B5_4A32_D192_ED03);
        // Burn one output so that (seed, stream) pairs with equal xor still differ.
        let _ = splitmix64(&mut sm);
        sm = sm.wrapping_add(stream);
        let s = [splitmix64(&mut sm), splitmix64(&mut sm), splitmix64(&mut sm), splitmix64(&mut sm)];
        Self { s, cached_normal: None }
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let result = s[0].wrapping_add(s[3]).rotate_left(23).wrapping_add(s[0]);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// Uniform in [0, 1) with 53 random bits.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in (0, 1]: safe to take the logarithm of.
    fn next_f64_open0(&mut self) -> f64 {
        ((self.next_u64() >> 11) + 1) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }

    /// Standard normal deviate (Box–Muller, both outputs used).
    pub fn standard_normal(&mut self) -> f64 {
        if let Some(z) = self.cached_normal.take() {
            return z;
        }
        let u1 = self.next_f64_open0();
        let u2 = self.next_f64();
        let r = libm::sqrt(-2.0 * libm::log(u1));
        let (s, c) = libm::sincos(core::f64::consts::TAU * u2);
        self.cached_normal = Some(r * s);
        r * c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix_reference_values() {
        // Reference outputs of SplitMix64 from seed 0 (Vigna's splitmix64.c).
        let mut s = 0u64;
        assert_eq!(splitmix64(&mut s), 0xE220_A839_7B1D_CDAF);
        assert_eq!(splitmix64(&mut s), 0x6E78_9E6A_A1B9_65F4);
    }

    #[test]
    fn xoshiro_golden_values() {
        // From an independent big-integer implementation of the same seeding and recurrence;
        // any change to the stream breaks cross-platform and cross-language reproducibility.
        let mut r = Xoshiro256PlusPlus::new(1, 0);
        assert_eq!(
            [r.next_u64(), r.next_u64(), r.next_u64()],
            [0xFC06_D5F2_75A7_3FD8, 0x95FA_BD80_3316_FCB6, 0xED4C_75F0_FF4F_444A]
        );
        let mut r = Xoshiro256PlusPlus::new(42, 7);
        assert_eq!(
            [r.next_u64(), r.next_u64(), r.next_u64()],
            [0xFF18_244E_3320_DF76, 0x36F3_0724_7332_66FC, 0x05D6_196B_98F9_26E1]
        );
    }

    #[test]
    fn streams_differ_and_repeat() {
        let mut a = Xoshiro256PlusPlus::new(1, 0);
        let mut b = Xoshiro256PlusPlus::new(1, 1);
        let mut a2 = Xoshiro256PlusPlus::new(1, 0);
        let x: [u64; 4] = core::array::from_fn(|_| a.next_u64());
        let y: [u64; 4] = core::array::from_fn(|_| b.next_u64());
        let x2: [u64; 4] = core::array::from_fn(|_| a2.next_u64());
        assert_ne!(x, y);
        assert_eq!(x, x2);
    }

    #[test]
    fn normal_moments() {
        let mut r = Xoshiro256PlusPlus::new(7, 3);
        let n = 200_000;
        let (mut s1, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let z = r.standard_normal();
            s1 += z;
            s2 += z * z;
        }
        let mean = s1 / n as f64;
        let var = s2 / n as f64 - mean * mean;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.015, "var {var}");
    }

    #[test]
    fn uniform_in_bounds() {
        let mut r = Xoshiro256PlusPlus::new(0, 0);
        for _ in 0..10_000 {
            let u = r.uniform(-2.0, 3.0);
            assert!((-2.0..3.0).contains(&u));
        }
    }
}
