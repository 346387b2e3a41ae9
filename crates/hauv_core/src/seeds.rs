//! Reproducible randomness. Every run's numbers come from one 64-bit run seed; the
//! Monte Carlo derives run seeds from (sweep seed, run index) alone, so results do not
//! depend on threads, chunking or machine.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Stream of a run's generator that draws the 13 uncertainty factors.
const FACTOR_STREAM: u64 = 0;
/// Mixed into a run seed to key the ocean current's counter-based noise (`normals`):
/// the fractional bits of sqrt(2), a constant with no structure shared with the others.
const CURRENT_KEY: u64 = 0x6A09_E667_F3BC_C908;
/// Stream that draws a Monte Carlo run's random thruster failure.
const FAULT_STREAM: u64 = 2;

/// The first of the streams that draw a run's sensors (one per channel, then its estimator's
/// initial error): 3 to 8.
const SENSOR_STREAM: u64 = 3;

/// SplitMix64's finaliser: a bijective mix of 64 bits (Steele, Lea and Flood 2014).
/// Written here because it is four lines and the seed derivation must never change
/// with a dependency's version.
#[inline]
pub fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The seed of run `index` in a sweep seeded with `seed`.
#[inline]
pub fn run_seed(seed: u64, index: u64) -> u64 {
    splitmix64(splitmix64(seed) ^ splitmix64(index.wrapping_add(0xD1B5_4A32_D192_ED03)))
}

/// The generator of a run's uncertainty factors: a ChaCha8 stream of its own, so that the
/// factors do not depend on how many current samples a run draws and vice versa.
pub fn factor_generator(seed: u64) -> ChaCha8Rng {
    let mut factors = ChaCha8Rng::seed_from_u64(seed);
    factors.set_stream(FACTOR_STREAM);
    factors
}

/// The key of a run's current noise (`normals::Normals`, `normals::LaneNormals`).
#[inline]
pub fn current_key(seed: u64) -> u64 {
    splitmix64(seed ^ CURRENT_KEY)
}

/// The generator of a run's random failure: its own stream, so that adding a random
/// failure to a sweep leaves every run's factors and current unchanged.
pub fn fault_generator(seed: u64) -> ChaCha8Rng {
    let mut g = ChaCha8Rng::seed_from_u64(seed);
    g.set_stream(FAULT_STREAM);
    g
}

/// The generator of a run's sensor channel `channel` (0 to 4, `sensors::Quantity` order; 5:
/// its estimator's initial error): a stream each, so that sensors leave every run's factors,
/// current and failure unchanged, and one channel's settings never move another's draws.
pub fn sensor_generator(seed: u64, channel: u64) -> ChaCha8Rng {
    debug_assert!(channel <= 5);
    let mut g = ChaCha8Rng::seed_from_u64(seed);
    g.set_stream(SENSOR_STREAM + channel);
    g
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn run_seeds_are_distinct_and_streams_independent() {
        let mut seen = std::collections::HashSet::new();
        for s in 0..4 {
            for i in 0..10_000 {
                assert!(seen.insert(run_seed(s, i)));
            }
        }
        assert_ne!(factor_generator(5).next_u64(), fault_generator(5).next_u64());
        assert_ne!(sensor_generator(5, 0).next_u64(), fault_generator(5).next_u64());
        assert_ne!(sensor_generator(5, 0).next_u64(), sensor_generator(5, 1).next_u64());
        assert_ne!(current_key(5), current_key(6));
    }
}
