//! The ocean current's white noise: standard normals from a counter-based generator, made
//! in blocks of [`BLOCK`] steps with Box-Muller on this module's own `ln` and the kernel's
//! `sin_cos`, in plain loops that LLVM vectorises at whatever width the kernel is compiled
//! for.
//!
//! Normal pair k of a run (step k's speed and direction noise) is a pure function of the
//! run's key and k: uniforms `splitmix64(key + n * GAMMA)` for n = 2k, 2k + 1, which is
//! SplitMix64's n-th output from state `key` (Steele, Lea and Flood 2014; it passes
//! BigCrush), then Box-Muller. So a run's noise depends on its seed only, never on its lane,
//! the lane count, the block it falls in or the thread it runs on, and every CPU computes the
//! same bits (integer hashing is exact, and the floating-point steps are plain IEEE
//! operations, without fused multiply-adds). A run's ChaCha8 streams (factors, failures) are
//! drawn once per run and stay; this replaces the per-step ziggurat draw per lane, which was
//! scalar, branchy and about a sixth of the time at 8 lanes (perf); drawing in lanes saves 95
//! instructions per vehicle-step at AVX2 (callgrind).
//!
//! Written here rather than taken from a crate: rand's generators and distributions are
//! sequential per stream (one state advanced per draw) and their ziggurat branches, so
//! neither vectorises across steps, and the bits must never change with a dependency.

use crate::lanes::sin_cos;
use crate::seeds::splitmix64;

/// Steps of noise made at once per run: enough to fill AVX-512's 8 lanes four times over.
pub const BLOCK: usize = 32;

/// SplitMix64's increment, the golden ratio in 64 bits.
const GAMMA: u64 = 0x9E37_79B9_7F4A_7C15;

/// The 64-bit uniform number `n` of the stream `key`.
#[inline(always)]
fn uniform_bits(key: u64, n: u64) -> u64 {
    splitmix64(key.wrapping_add(n.wrapping_mul(GAMMA)))
}

/// `1 + (top 52 bits) 2^-52`, in [1, 2): made from bits, because a vector u64 -> f64
/// conversion needs AVX-512DQ and would be a scalar loop on the other kernels.
#[inline(always)]
fn one_to_two(bits: u64) -> f64 {
    f64::from_bits(0x3FF0_0000_0000_0000 | (bits >> 12))
}

/// ln 2 split so that `k * LN2_HI` is exact for |k| < 2^11 (fdlibm's e_log.c, quoted as it
/// publishes them; each parses to the f64 fdlibm means).
#[allow(clippy::excessive_precision)]
const LN2_HI: f64 = 6.931_471_803_691_238_164_90e-1;
#[allow(clippy::excessive_precision)]
const LN2_LO: f64 = 1.908_214_929_270_587_700_02e-10;
/// fdlibm's minimax coefficients of `(ln(1 + f) - 2s) / s`-ish in `s = f / (2 + f)`.
#[allow(clippy::excessive_precision)]
const LG: [f64; 7] = [
    6.666_666_666_666_735_130e-1,
    3.999_999_999_940_941_908e-1,
    2.857_142_874_366_239_149e-1,
    2.222_219_843_214_978_396e-1,
    1.818_357_216_161_805_012e-1,
    1.531_383_769_920_937_332e-1,
    1.479_819_860_511_658_591e-1,
];

/// The natural logarithm of a positive, finite, normal `x` (subnormals, zero, infinities
/// and NaN are outside its contract; Box-Muller feeds it (0, 1] at steps of 2^-52), to
/// within 1 ulp: fdlibm's method, branch-free so that a loop of it vectorises. x = 2^k m
/// with m in [sqrt(2)/2, sqrt(2)) from the bits, then ln m from a minimax polynomial in
/// s = f / (2 + f), f = m - 1.
#[inline(always)]
pub fn ln(x: f64) -> f64 {
    const SQRT_HALF_BITS: u64 = 0x3FE6_A09E_667F_3BCD;
    // Shifting the bit pattern by (bits of 1) - (bits of sqrt(1/2)) moves the binade
    // boundaries from the powers of two to sqrt(1/2) times them, so the exponent field of
    // the sum is k with x / 2^k in [sqrt(2)/2, sqrt(2)); shifting the mantissa back gives m.
    let ix = x.to_bits().wrapping_add(0x3FF0_0000_0000_0000 - SQRT_HALF_BITS);
    let biased_k = ix >> 52;
    let m = f64::from_bits((ix & 0x000F_FFFF_FFFF_FFFF) + SQRT_HALF_BITS);
    // k as a double without an integer conversion (a scalar loop before AVX-512DQ):
    // 2^52 + biased_k is exact in the bits, then subtract the offsets.
    let k = f64::from_bits(0x4330_0000_0000_0000 | biased_k) - (4_503_599_627_370_496.0 + 1023.0);
    let f = m - 1.0;
    let hfsq = 0.5 * f * f;
    let s = f / (2.0 + f);
    let z = s * s;
    let w = z * z;
    let t1 = w * (LG[1] + w * (LG[3] + w * LG[5]));
    let t2 = z * (LG[0] + w * (LG[2] + w * (LG[4] + w * LG[6])));
    let r = t2 + t1;
    s * (hfsq + r) + k * LN2_LO - hfsq + f + k * LN2_HI
}

/// Normal pairs `start .. start + BLOCK` of the stream `key`: the first of each pair for
/// the current's speed, the second for its direction.
#[inline(always)]
pub fn block(key: u64, start: u64) -> ([f64; BLOCK], [f64; BLOCK]) {
    let mut radius = [0.0; BLOCK];
    let mut angle = [0.0; BLOCK];
    for j in 0..BLOCK {
        let n = 2 * (start + j as u64);
        // u1 in (0, 1], so that ln is finite: the largest |normal| is sqrt(2 * 52 ln 2) = 8.5.
        let u1 = 2.0 - one_to_two(uniform_bits(key, n));
        radius[j] = (-2.0 * ln(u1)).sqrt();
        // 2 pi u2 with u2 in [-1/2, 1/2): |angle| <= pi, where sin_cos is most accurate.
        angle[j] = std::f64::consts::TAU * (one_to_two(uniform_bits(key, n + 1)) - 1.5);
    }
    let mut first = [0.0; BLOCK];
    let mut second = [0.0; BLOCK];
    for j in 0..BLOCK {
        let (s, c) = sin_cos(angle[j]);
        first[j] = radius[j] * c;
        second[j] = radius[j] * s;
    }
    (first, second)
}

/// One run's normal pairs in step order, for code outside the lane kernel (tests, a
/// caller's own loop): the same numbers the kernel draws for that run.
#[derive(Debug, Clone)]
pub struct Normals(LaneNormals<1>);

impl Normals {
    pub fn new(key: u64) -> Self {
        Self(LaneNormals::new([key]))
    }

    /// Normal pair k, for k = 0, 1, 2, ... in turn.
    pub fn next_pair(&mut self) -> (f64, f64) {
        let ([a], [b]) = self.0.next_pair();
        (a, b)
    }
}

/// The normal pairs of L runs side by side, refilled every [`BLOCK`] steps: pack j of
/// `first` holds step j's first normal of every lane.
#[derive(Debug, Clone, Copy)]
pub struct LaneNormals<const L: usize> {
    keys: [u64; L],
    /// The pack's pair at which each lane's stream began: 0, unless the lane started again
    /// in place ([`Self::restart_lane`]).
    origin: [u64; L],
    next_block: u64,
    first: [[f64; L]; BLOCK],
    second: [[f64; L]; BLOCK],
    at: usize,
}

impl<const L: usize> LaneNormals<L> {
    pub fn new(keys: [u64; L]) -> Self {
        Self { keys, origin: [0; L], next_block: 0, first: [[0.0; L]; BLOCK], second: [[0.0; L]; BLOCK], at: BLOCK }
    }

    /// Lane `lane` draws the stream `key` from its first pair on (a vehicle started again in
    /// place), the other lanes going on: the rest of the block now, later blocks from the
    /// lane's own position in its stream.
    pub fn restart_lane(&mut self, lane: usize, key: u64) {
        // The pairs the pack has drawn: BLOCK before the first block is made, `at` into it.
        let drawn = self.next_block + self.at as u64 - BLOCK as u64;
        self.keys[lane] = key;
        self.origin[lane] = drawn;
        if self.at < BLOCK {
            let (a, b) = block(key, 0);
            for j in self.at..BLOCK {
                self.first[j][lane] = a[j - self.at];
                self.second[j][lane] = b[j - self.at];
            }
        }
    }

    /// Lane `lane`'s key (its run's stream).
    pub fn key(&self, lane: usize) -> u64 {
        self.keys[lane]
    }

    /// This step's pair for every lane. Inlined, refill included, so that the block is made
    /// at the kernel's width.
    #[inline(always)]
    pub fn next_pair(&mut self) -> ([f64; L], [f64; L]) {
        if self.at == BLOCK {
            for lane in 0..L {
                let (a, b) = block(self.keys[lane], self.next_block - self.origin[lane]);
                for j in 0..BLOCK {
                    self.first[j][lane] = a[j];
                    self.second[j][lane] = b[j];
                }
            }
            self.next_block += BLOCK as u64;
            self.at = 0;
        }
        self.at += 1;
        (self.first[self.at - 1], self.second[self.at - 1])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Distance in units in the last place between two finite doubles of one sign.
    fn ulps(a: f64, b: f64) -> u64 {
        (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs()
    }

    #[test]
    fn ln_is_within_one_ulp_of_libm() {
        // 200 000 points of Box-Muller's domain (0, 1] on its grid, every binade it reaches
        // and its edges, then beyond it: the binades around 1, large and tiny normals.
        let mut xs: Vec<f64> = (0..200_000u64).map(|n| 2.0 - one_to_two(uniform_bits(3, n))).collect();
        xs.extend((0..=1074 - 52).map(|e| 2f64.powi(-e)));
        xs.extend([
            1.0,
            2f64.powi(-52),
            1.0 - f64::EPSILON / 2.0,
            0.5,
            0.75,
            std::f64::consts::FRAC_1_SQRT_2,
        ]);
        xs.extend((1..2000).map(|i| i as f64 * 0.001 + 0.5));
        xs.extend([1e300, 3.7e-300, f64::MIN_POSITIVE, f64::MAX, 2.0, 1.5, 10.0]);
        let mut worst = (0, 1.0);
        for &x in &xs {
            let (mine, libm) = (ln(x), x.ln());
            let u = if mine == libm { 0 } else { ulps(mine, libm) };
            if u > worst.0 {
                worst = (u, x);
            }
        }
        assert!(worst.0 <= 1, "ln({}) is {} ulps from libm", worst.1, worst.0);
        assert_eq!(ln(1.0), 0.0);
    }

    #[test]
    fn a_lane_restarted_in_place_draws_its_new_stream_from_the_start() {
        // Restarts before the first block, mid-block, at a block's end and twice in a lane;
        // each lane's pairs from its restart on are its new key's own, in order, and the
        // other lanes' are untouched.
        for (restart_at, lane) in [(0usize, 1usize), (5, 2), (31, 0), (32, 3), (77, 1)] {
            let keys = [11, 12, 13, 14];
            let mut pack = LaneNormals::<4>::new(keys);
            let mut alone: Vec<Normals> = keys.iter().map(|&k| Normals::new(k)).collect();
            for step in 0..200 {
                if step == restart_at || step == restart_at + 40 {
                    let key = 1000 + step as u64;
                    pack.restart_lane(lane, key);
                    alone[lane] = Normals::new(key);
                    assert_eq!(pack.key(lane), key);
                }
                let (a, b) = pack.next_pair();
                for (l, n) in alone.iter_mut().enumerate() {
                    let (x, y) = n.next_pair();
                    assert_eq!((a[l].to_bits(), b[l].to_bits()), (x.to_bits(), y.to_bits()), "lane {l} step {step}");
                }
            }
        }
    }

    /// Standard normal CDF from libm's erfc (closed form, independent of this module).
    fn phi(x: f64) -> f64 {
        0.5 * libm::erfc(-x / std::f64::consts::SQRT_2)
    }

    #[test]
    fn normals_are_standard_normal_and_uncorrelated() {
        // 2 x 100 000 draws from four run keys.
        let mut first = vec![];
        let mut second = vec![];
        for key in [1, 2, 0xDEAD_BEEF, u64::MAX] {
            let mut g = Normals::new(crate::seeds::current_key(key));
            for _ in 0..25_000 {
                let (a, b) = g.next_pair();
                first.push(a);
                second.push(b);
            }
        }
        for xs in [&first, &second] {
            let n = xs.len() as f64;
            let mean = xs.iter().sum::<f64>() / n;
            let var = xs.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n;
            // Standard errors 1/sqrt(n) = 0.0032 and sqrt(2/n) = 0.0045: about 4 of each.
            assert!(mean.abs() < 0.013, "mean {mean}");
            assert!((var - 1.0).abs() < 0.018, "variance {var}");
            let lag1 = xs.windows(2).map(|w| w[0] * w[1]).sum::<f64>() / n;
            assert!(lag1.abs() < 0.013, "lag-1 correlation {lag1}");
            // Kolmogorov-Smirnov against the closed-form CDF; the 0.1 % critical value is
            // 1.95 / sqrt(n) = 0.0062.
            let mut sorted = xs.to_vec();
            sorted.sort_by(f64::total_cmp);
            let d = sorted
                .iter()
                .enumerate()
                .map(|(i, &x)| {
                    let f = phi(x);
                    (f - i as f64 / n).abs().max(((i + 1) as f64 / n - f).abs())
                })
                .fold(0.0, f64::max);
            assert!(d < 1.95 / n.sqrt(), "KS distance {d}");
            // The tails: P(|x| > 3) = 0.0027 (about 270 of 100 000, sd 16).
            let tail = xs.iter().filter(|x| x.abs() > 3.0).count() as f64 / n;
            assert!((tail - 2.0 * phi(-3.0)).abs() < 0.0006, "tail {tail}");
        }
        let cross = first.iter().zip(&second).map(|(a, b)| a * b).sum::<f64>() / first.len() as f64;
        assert!(cross.abs() < 0.013, "a pair's normals correlate: {cross}");
    }

    #[test]
    fn a_runs_normals_do_not_depend_on_its_lane_or_block() {
        let keys = [11, 12, 13, 14, 15, 16, 17, 18].map(crate::seeds::current_key);
        let mut eight = LaneNormals::<8>::new(keys);
        let mut two = LaneNormals::<2>::new([keys[5], keys[2]]);
        let mut alone = Normals::new(keys[2]);
        for step in 0..3 * BLOCK + 5 {
            let (a8, b8) = eight.next_pair();
            let (a2, b2) = two.next_pair();
            let (a, b) = alone.next_pair();
            assert_eq!((a8[2].to_bits(), b8[2].to_bits()), (a.to_bits(), b.to_bits()), "step {step}");
            assert_eq!((a2[1].to_bits(), b2[1].to_bits()), (a.to_bits(), b.to_bits()));
            assert_eq!(a2[0].to_bits(), a8[5].to_bits());
        }
        assert_ne!(Normals::new(keys[0]).next_pair(), Normals::new(keys[1]).next_pair());
    }
}
