//! The number type of the closed-loop kernel. Every equation on the hot path is written
//! once, generically over [`Real`], and runs either on `f64` (one vehicle) or on
//! [`Pack`] (several vehicles side by side in SIMD lanes, simba's wrapper of `wide`).
//!
//! Every closed-loop run, single or in a sweep, goes through the `Pack` instantiation, so
//! a run's numbers never depend on which path or which neighbours it had: lanes do not
//! interact, and the per-lane scalar parts (random draws, the saturated-allocation
//! fallback, metrics) are the same code in every case. No fused multiply-add is used, so
//! results are the same on every x86-64 machine whatever its SIMD width.

use simba::simd::SimdRealField;

/// A real number type for the kernel: `f64` or a SIMD pack of `f64`.
pub trait Real: SimdRealField<Element = f64> + Copy {}
impl<T: SimdRealField<Element = f64> + Copy> Real for T {}

/// Four vehicles per pack (AVX2 width; two SSE2 registers on older CPUs).
pub type Pack = simba::simd::WideF64x4;
pub const LANES: usize = 4;

/// A constant in every lane.
#[inline(always)]
pub fn splat<T: Real>(v: f64) -> T {
    T::splat(v)
}

/// Lane i from `f(i)`.
#[inline]
pub fn gather<T: Real>(f: impl Fn(usize) -> f64) -> T {
    let mut v = T::splat(f(0));
    for i in 1..T::LANES {
        v.replace(i, f(i));
    }
    v
}

/// 1.5 * 2^52: adding and subtracting it rounds a double of magnitude below 2^51 to the
/// nearest integer (ties to even) with two plain additions, in every lane.
const ROUNDER: f64 = 6_755_399_441_055_744.0;

/// `x` rounded to the nearest integer, for |x| < 2^51. Written with additions because
/// `floor`/`round` on packs have no SSE2 instruction and fall back to a libm call per lane.
#[inline(always)]
pub fn round<T: Real>(x: T) -> T {
    let r = T::splat(ROUNDER);
    (x + r) - r
}

/// `(sin x, cos x)` for |x| < 1e8, to about one ulp: Cody-Waite reduction by pi/2 and
/// Cephes' minimax polynomials on [-pi/4, pi/4]. Written here, in plain arithmetic and
/// selects, so that it vectorises on every x86-64 CPU and gives each lane exactly what
/// `f64` gives; the libm and `wide` versions differ from each other in the last bits and
/// `wide`'s leans on per-lane libm calls without SSE4.1.
#[inline(always)]
// The coefficients are quoted as Cephes publishes them; the compiler rounds them to f64.
#[allow(clippy::excessive_precision)]
pub fn sin_cos<T: Real>(x: T) -> (T, T) {
    const DP1: f64 = 2.0 * 7.853_981_554_508_209_228_515_625e-1;
    const DP2: f64 = 2.0 * 7.946_627_356_147_928_367_14e-9;
    const DP3: f64 = 2.0 * 3.061_616_997_868_382_943_07e-17;
    const S: [f64; 6] = [
        1.589_623_015_765_465_680_60e-10,
        -2.505_074_776_285_780_728_66e-8,
        2.755_731_362_138_572_452_13e-6,
        -1.984_126_982_958_953_859_96e-4,
        8.333_333_333_322_118_588_78e-3,
        -1.666_666_666_666_663_072_95e-1,
    ];
    const C: [f64; 6] = [
        -1.135_853_652_138_768_173_00e-11,
        2.087_570_084_197_473_167_78e-9,
        -2.755_731_417_929_673_881_12e-7,
        2.480_158_728_885_170_453_48e-5,
        -1.388_888_888_887_305_641_16e-3,
        4.166_666_666_666_659_292_18e-2,
    ];
    let q = round(x * T::splat(std::f64::consts::FRAC_2_PI));
    let r = ((x - q * T::splat(DP1)) - q * T::splat(DP2)) - q * T::splat(DP3);
    let r2 = r * r;
    let horner = |coef: &[f64; 6]| coef[1..].iter().fold(T::splat(coef[0]), |acc, &c| acc * r2 + T::splat(c));
    let s = r + r * r2 * horner(&S);
    let c = T::one() - T::splat(0.5) * r2 + r2 * r2 * horner(&C);
    // Quadrant j = q mod 4 in {0, 1, 2, 3}: floor(q / 4) = round(q / 4 - 3/8) for integer q.
    let j = q - T::splat(4.0) * round(q * T::splat(0.25) - T::splat(0.375));
    let (one, two, three) = (T::one(), T::splat(2.0), T::splat(3.0));
    let odd = j.simd_eq(one) | j.simd_eq(three);
    let sin = c.select(odd, s);
    let cos = s.select(odd, c);
    let sin = (-sin).select(j.simd_ge(two), sin);
    let cos = (-cos).select(j.simd_eq(one) | j.simd_eq(two), cos);
    (sin, cos)
}

#[cfg(test)]
mod tests {
    use super::*;
    use simba::simd::SimdValue;

    #[test]
    fn sin_cos_matches_libm_and_lanes_match_scalars() {
        let xs: Vec<f64> = (-4000..=4000).map(|k| k as f64 * 0.012_345_678 + 1e-3).collect();
        for chunk in xs.chunks(LANES) {
            let p: Pack = gather(|i| chunk[i % chunk.len()]);
            let (sp, cp) = sin_cos(p);
            for (i, &x) in chunk.iter().enumerate() {
                let (s, c) = sin_cos(x);
                assert!((s - x.sin()).abs() <= 2e-16 * (1.0 + x.abs()), "sin {x}: {s} vs {}", x.sin());
                assert!((c - x.cos()).abs() <= 2e-16 * (1.0 + x.abs()), "cos {x}: {c} vs {}", x.cos());
                assert_eq!(sp.extract(i).to_bits(), s.to_bits());
                assert_eq!(cp.extract(i).to_bits(), c.to_bits());
            }
        }
        // Exact at the quadrant boundaries' neighbourhoods and at zero.
        assert_eq!(sin_cos(0.0f64), (0.0, 1.0));
        assert!((sin_cos(std::f64::consts::FRAC_PI_2).0 - 1.0).abs() < 1e-16);
    }

    #[test]
    fn round_is_nearest_integer() {
        for (x, r) in [(0.4, 0.0), (0.6, 1.0), (-0.6, -1.0), (2.5, 2.0), (3.5, 4.0), (-1e15 - 0.3, -1e15)] {
            assert_eq!(round(x), r, "{x}");
        }
    }
}
