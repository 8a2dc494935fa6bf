//! Counter-based random numbers: the `n`-th output of SplitMix64 (Steele, Lea & Flood,
//! "Fast splittable pseudorandom number generators", OOPSLA 2014) is a pure function of
//! the seed and `n`, so a sample never depends on which samples were drawn before it.

/// The golden-ratio increment of SplitMix64.
const GAMMA: u64 = 0x9E37_79B9_7F4A_7C15;

/// The SplitMix64 output finalizer (a bijection of 64-bit words).
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The `n`-th output (0-based) of the SplitMix64 generator seeded with `seed`: the same
/// number a sequential SplitMix64 returns on its `n+1`-th call.
pub fn splitmix64(seed: u64, n: u64) -> u64 {
    mix(seed.wrapping_add(n.wrapping_add(1).wrapping_mul(GAMMA)))
}

/// A uniform number in [0, 1) from the top 53 bits of a 64-bit word.
fn unit(w: u64) -> f64 {
    (w >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Sample `i` of the uniform sequence of `seed`, in [-1, 1).
pub fn uniform(seed: u64, i: u64) -> f64 {
    2.0 * unit(splitmix64(seed, i)) - 1.0
}

/// Sample `i` of the standard normal sequence of `seed` (mean 0, variance 1), by the
/// Box-Muller transform of generator outputs 2i and 2i+1.
pub fn gaussian(seed: u64, i: u64) -> f64 {
    let u1 = unit(splitmix64(seed, i.wrapping_mul(2)));
    let u2 = unit(splitmix64(seed, i.wrapping_mul(2).wrapping_add(1)));
    // 1 - u1 is in (0, 1], so the logarithm is finite.
    (-2.0 * (1.0 - u1).ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix64_matches_the_reference_sequence() {
        // Source: Rosetta Code, "Pseudo-random numbers/Splitmix64": the first five
        // outputs of the sequential generator seeded with 1234567. Exact (integers).
        let expected: [u64; 5] = [
            6457827717110365317,
            3203168211198807973,
            9817491932198370423,
            4593380528125082431,
            16408922859458223821,
        ];
        for (n, &e) in expected.iter().enumerate() {
            assert_eq!(splitmix64(1234567, n as u64), e, "output {n}");
        }
    }
}
