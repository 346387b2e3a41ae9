//! Lane types of full register width on x86-64, written with `core::arch` intrinsics:
//! [`Sse2x4`] (two xmm), [`Avx2x4`] (one ymm) and [`Avx512x8`] (one zmm).
//!
//! Written by hand because LLVM does not reliably vectorise array code of this size: it
//! fully unrolls a loop over 4 or 8 lanes before its loop vectoriser runs, and the SLP
//! vectoriser then rebuilt only part of the kernel (measured: simba's `AutoSimd` and plain
//! `[f64; L]` loops both ran slower at AVX2 than `wide`'s SSE2 pairs). `wide` and `pulp`
//! were considered: `wide` fixes its register width when it is compiled, and neither gives
//! one type per instruction set that the kernel's operator-generic code can take.
//!
//! Each operation is the IEEE operation of [`Real`] for `f64`, lane by lane: add, sub,
//! mul, div and sqrt are correctly rounded; `maxpd`/`minpd` are `a > b ? a : b` and
//! `a < b ? a : b`; compares are ordered. No fused multiply-add is emitted (no `fmadd`
//! intrinsic is called, and Rust never contracts `a * b + c`), so every instruction set
//! gives the same bits.
//!
//! Safety: these types execute AVX2 or AVX-512 instructions, so they are created only
//! inside the kernel that [`super::dispatch`] runs after checking the CPU has them; they are
//! crate-private and nothing else constructs them.
#![allow(unsafe_code)]

use super::{Mask, Real, Wide};
use core::arch::x86_64::*;
use std::ops::{Add, AddAssign, BitAnd, BitOr, Div, DivAssign, Mul, MulAssign, Neg, Not, Sub, SubAssign};

/// `Real::extract` and `Real::replace` through the lane array, for every lane type: one lane
/// is touched only on cold paths (failure events, recording a run), where a store and a
/// load serve.
macro_rules! lane_access_via_array {
    () => {
        #[inline(always)]
        fn extract(&self, i: usize) -> f64 {
            self.to_array()[i]
        }
        #[inline(always)]
        fn replace(&mut self, i: usize, v: f64) {
            let mut a = self.to_array();
            a[i] = v;
            *self = Self::from_array(a);
        }
    };
}

/// Implements the operator traits, `Zero`, `One`, `PartialEq` and `Debug` of a lane type
/// from its `Real` and `Wide` primitives, identically for every instruction set.
macro_rules! lane_type_common {
    ($t:ident, $add:ident, $sub:ident, $mul:ident, $div:ident) => {
        impl Add for $t {
            type Output = Self;
            #[inline(always)]
            fn add(self, o: Self) -> Self {
                // SAFETY: see the module's note: a lane type exists only where its CPU does.
                unsafe { $t($add(self.0, o.0)) }
            }
        }
        impl Sub for $t {
            type Output = Self;
            #[inline(always)]
            fn sub(self, o: Self) -> Self {
                // SAFETY: as for `add`.
                unsafe { $t($sub(self.0, o.0)) }
            }
        }
        impl Mul for $t {
            type Output = Self;
            #[inline(always)]
            fn mul(self, o: Self) -> Self {
                // SAFETY: as for `add`.
                unsafe { $t($mul(self.0, o.0)) }
            }
        }
        impl Div for $t {
            type Output = Self;
            #[inline(always)]
            fn div(self, o: Self) -> Self {
                // SAFETY: as for `add`.
                unsafe { $t($div(self.0, o.0)) }
            }
        }
        impl AddAssign for $t {
            #[inline(always)]
            fn add_assign(&mut self, o: Self) {
                *self = *self + o;
            }
        }
        impl SubAssign for $t {
            #[inline(always)]
            fn sub_assign(&mut self, o: Self) {
                *self = *self - o;
            }
        }
        impl MulAssign for $t {
            #[inline(always)]
            fn mul_assign(&mut self, o: Self) {
                *self = *self * o;
            }
        }
        impl DivAssign for $t {
            #[inline(always)]
            fn div_assign(&mut self, o: Self) {
                *self = *self / o;
            }
        }
        impl Neg for $t {
            type Output = Self;
            #[inline(always)]
            fn neg(self) -> Self {
                // Flips the sign bit, as `-x` does for f64 (zeros and NaN included).
                Self::xor_bits(self, 0x8000_0000_0000_0000)
            }
        }
        impl num_traits::Zero for $t {
            #[inline(always)]
            fn zero() -> Self {
                <$t as Real>::splat(0.0)
            }
            #[inline(always)]
            fn is_zero(&self) -> bool {
                self.to_array().iter().all(|v| *v == 0.0)
            }
        }
        impl num_traits::One for $t {
            #[inline(always)]
            fn one() -> Self {
                <$t as Real>::splat(1.0)
            }
        }
        impl PartialEq for $t {
            #[inline]
            fn eq(&self, o: &Self) -> bool {
                self.to_array() == o.to_array()
            }
        }
        impl std::fmt::Debug for $t {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                write!(f, "{}{:?}", stringify!($t), self.to_array())
            }
        }
    };
}

// ---------------------------------------------------------------------------- SSE2, 2 x xmm

/// Four lanes in two SSE2 registers (x86-64's baseline).
#[derive(Clone, Copy)]
pub struct Sse2x4(Pair);

/// Two xmm registers, operated on together.
#[derive(Clone, Copy)]
pub struct Pair(__m128d, __m128d);

/// The four-lane mask of [`Sse2x4`]: all bits set per true lane.
#[derive(Clone, Copy)]
pub struct Sse2Mask(Pair);

macro_rules! pair_op {
    ($name:ident, $op:ident) => {
        #[inline(always)]
        unsafe fn $name(a: Pair, b: Pair) -> Pair {
            Pair($op(a.0, b.0), $op(a.1, b.1))
        }
    };
}
pair_op!(pair_add, _mm_add_pd);
pair_op!(pair_sub, _mm_sub_pd);
pair_op!(pair_mul, _mm_mul_pd);
pair_op!(pair_div, _mm_div_pd);
pair_op!(pair_max, _mm_max_pd);
pair_op!(pair_min, _mm_min_pd);
pair_op!(pair_and, _mm_and_pd);
pair_op!(pair_or, _mm_or_pd);
pair_op!(pair_xor, _mm_xor_pd);
pair_op!(pair_andnot, _mm_andnot_pd);
pair_op!(pair_eq, _mm_cmpeq_pd);
pair_op!(pair_lt, _mm_cmplt_pd);
pair_op!(pair_le, _mm_cmple_pd);

impl Sse2x4 {
    #[inline(always)]
    fn xor_bits(self, bits: u64) -> Self {
        // SAFETY: SSE2 is part of x86-64.
        unsafe { Sse2x4(pair_xor(self.0, Pair(bits_pd(bits), bits_pd(bits)))) }
    }
}

/// `bits` as each f64 of an xmm register.
#[inline(always)]
unsafe fn bits_pd(bits: u64) -> __m128d {
    _mm_castsi128_pd(_mm_set1_epi64x(bits as i64))
}

lane_type_common!(Sse2x4, pair_add, pair_sub, pair_mul, pair_div);

impl BitAnd for Sse2Mask {
    type Output = Self;
    #[inline(always)]
    fn bitand(self, o: Self) -> Self {
        // SAFETY: SSE2 is part of x86-64.
        unsafe { Sse2Mask(pair_and(self.0, o.0)) }
    }
}
impl BitOr for Sse2Mask {
    type Output = Self;
    #[inline(always)]
    fn bitor(self, o: Self) -> Self {
        // SAFETY: SSE2 is part of x86-64.
        unsafe { Sse2Mask(pair_or(self.0, o.0)) }
    }
}
impl Not for Sse2Mask {
    type Output = Self;
    #[inline(always)]
    fn not(self) -> Self {
        // SAFETY: SSE2 is part of x86-64.
        unsafe { Sse2Mask(pair_xor(self.0, Pair(bits_pd(u64::MAX), bits_pd(u64::MAX)))) }
    }
}
impl Mask for Sse2Mask {
    #[inline(always)]
    fn bitmask(self) -> u64 {
        // SAFETY: SSE2 is part of x86-64.
        unsafe { (_mm_movemask_pd(self.0 .0) | (_mm_movemask_pd(self.0 .1) << 2)) as u64 }
    }
    #[inline(always)]
    fn lanes(self) -> usize {
        4
    }
}

impl Wide<4> for Sse2x4 {
    #[inline(always)]
    fn from_array(a: [f64; 4]) -> Self {
        // SAFETY: SSE2 is part of x86-64; unaligned loads of 2 x 2 f64 within `a`.
        unsafe { Sse2x4(Pair(_mm_loadu_pd(a.as_ptr()), _mm_loadu_pd(a.as_ptr().add(2)))) }
    }
    #[inline(always)]
    fn to_array(self) -> [f64; 4] {
        let mut a = [0.0; 4];
        // SAFETY: SSE2 is part of x86-64; unaligned stores of 2 x 2 f64 within `a`.
        unsafe {
            _mm_storeu_pd(a.as_mut_ptr(), self.0 .0);
            _mm_storeu_pd(a.as_mut_ptr().add(2), self.0 .1);
        }
        a
    }
}

impl Real for Sse2x4 {
    type SimdBool = Sse2Mask;
    const LANES: usize = 4;
    #[inline(always)]
    fn splat(v: f64) -> Self {
        // SAFETY: SSE2 is part of x86-64.
        unsafe { Sse2x4(Pair(_mm_set1_pd(v), _mm_set1_pd(v))) }
    }
    lane_access_via_array!();
    #[inline(always)]
    fn simd_abs(self) -> Self {
        let m = !0x8000_0000_0000_0000u64;
        // SAFETY: SSE2 is part of x86-64.
        unsafe { Sse2x4(pair_and(self.0, Pair(bits_pd(m), bits_pd(m)))) }
    }
    #[inline(always)]
    fn simd_sqrt(self) -> Self {
        // SAFETY: SSE2 is part of x86-64.
        unsafe { Sse2x4(Pair(_mm_sqrt_pd(self.0 .0), _mm_sqrt_pd(self.0 .1))) }
    }
    #[inline(always)]
    fn simd_max(self, o: Self) -> Self {
        // SAFETY: SSE2 is part of x86-64.
        unsafe { Sse2x4(pair_max(self.0, o.0)) }
    }
    #[inline(always)]
    fn simd_min(self, o: Self) -> Self {
        // SAFETY: SSE2 is part of x86-64.
        unsafe { Sse2x4(pair_min(self.0, o.0)) }
    }
    #[inline(always)]
    fn simd_eq(self, o: Self) -> Sse2Mask {
        // SAFETY: SSE2 is part of x86-64.
        unsafe { Sse2Mask(pair_eq(self.0, o.0)) }
    }
    #[inline(always)]
    fn simd_lt(self, o: Self) -> Sse2Mask {
        // SAFETY: SSE2 is part of x86-64.
        unsafe { Sse2Mask(pair_lt(self.0, o.0)) }
    }
    #[inline(always)]
    fn simd_le(self, o: Self) -> Sse2Mask {
        // SAFETY: SSE2 is part of x86-64.
        unsafe { Sse2Mask(pair_le(self.0, o.0)) }
    }
    #[inline(always)]
    fn select(self, cond: Sse2Mask, other: Self) -> Self {
        // SSE2 has no blend: (cond & self) | (!cond & other).
        // SAFETY: SSE2 is part of x86-64.
        unsafe { Sse2x4(pair_or(pair_and(cond.0, self.0), pair_andnot(cond.0, other.0))) }
    }
}

// ----------------------------------------------------------------------------- AVX2, 1 x ymm

/// Four lanes in one AVX register (ymm).
#[derive(Clone, Copy)]
pub struct Avx2x4(__m256d);

/// The four-lane mask of [`Avx2x4`]: all bits set per true lane.
#[derive(Clone, Copy)]
pub struct Avx2Mask(__m256d);

#[inline(always)]
unsafe fn bits_256(bits: u64) -> __m256d {
    _mm256_castsi256_pd(_mm256_set1_epi64x(bits as i64))
}

impl Avx2x4 {
    #[inline(always)]
    fn xor_bits(self, bits: u64) -> Self {
        // SAFETY: see the module's note.
        unsafe { Avx2x4(_mm256_xor_pd(self.0, bits_256(bits))) }
    }
}

lane_type_common!(Avx2x4, _mm256_add_pd, _mm256_sub_pd, _mm256_mul_pd, _mm256_div_pd);

impl BitAnd for Avx2Mask {
    type Output = Self;
    #[inline(always)]
    fn bitand(self, o: Self) -> Self {
        // SAFETY: see the module's note.
        unsafe { Avx2Mask(_mm256_and_pd(self.0, o.0)) }
    }
}
impl BitOr for Avx2Mask {
    type Output = Self;
    #[inline(always)]
    fn bitor(self, o: Self) -> Self {
        // SAFETY: see the module's note.
        unsafe { Avx2Mask(_mm256_or_pd(self.0, o.0)) }
    }
}
impl Not for Avx2Mask {
    type Output = Self;
    #[inline(always)]
    fn not(self) -> Self {
        // SAFETY: see the module's note.
        unsafe { Avx2Mask(_mm256_xor_pd(self.0, bits_256(u64::MAX))) }
    }
}
impl Mask for Avx2Mask {
    #[inline(always)]
    fn bitmask(self) -> u64 {
        // SAFETY: see the module's note.
        unsafe { _mm256_movemask_pd(self.0) as u64 }
    }
    #[inline(always)]
    fn lanes(self) -> usize {
        4
    }
}

impl Wide<4> for Avx2x4 {
    #[inline(always)]
    fn from_array(a: [f64; 4]) -> Self {
        // SAFETY: see the module's note; an unaligned load of the 4 f64 of `a`.
        unsafe { Avx2x4(_mm256_loadu_pd(a.as_ptr())) }
    }
    #[inline(always)]
    fn to_array(self) -> [f64; 4] {
        let mut a = [0.0; 4];
        // SAFETY: see the module's note; an unaligned store of 4 f64 into `a`.
        unsafe { _mm256_storeu_pd(a.as_mut_ptr(), self.0) };
        a
    }
}

impl Real for Avx2x4 {
    type SimdBool = Avx2Mask;
    const LANES: usize = 4;
    #[inline(always)]
    fn splat(v: f64) -> Self {
        // SAFETY: see the module's note.
        unsafe { Avx2x4(_mm256_set1_pd(v)) }
    }
    lane_access_via_array!();
    #[inline(always)]
    fn simd_abs(self) -> Self {
        // SAFETY: see the module's note.
        unsafe { Avx2x4(_mm256_and_pd(self.0, bits_256(!0x8000_0000_0000_0000u64))) }
    }
    #[inline(always)]
    fn simd_sqrt(self) -> Self {
        // SAFETY: see the module's note.
        unsafe { Avx2x4(_mm256_sqrt_pd(self.0)) }
    }
    #[inline(always)]
    fn simd_max(self, o: Self) -> Self {
        // SAFETY: see the module's note.
        unsafe { Avx2x4(_mm256_max_pd(self.0, o.0)) }
    }
    #[inline(always)]
    fn simd_min(self, o: Self) -> Self {
        // SAFETY: see the module's note.
        unsafe { Avx2x4(_mm256_min_pd(self.0, o.0)) }
    }
    #[inline(always)]
    fn simd_eq(self, o: Self) -> Avx2Mask {
        // SAFETY: see the module's note.
        unsafe { Avx2Mask(_mm256_cmp_pd::<_CMP_EQ_OQ>(self.0, o.0)) }
    }
    #[inline(always)]
    fn simd_lt(self, o: Self) -> Avx2Mask {
        // SAFETY: see the module's note.
        unsafe { Avx2Mask(_mm256_cmp_pd::<_CMP_LT_OQ>(self.0, o.0)) }
    }
    #[inline(always)]
    fn simd_le(self, o: Self) -> Avx2Mask {
        // SAFETY: see the module's note.
        unsafe { Avx2Mask(_mm256_cmp_pd::<_CMP_LE_OQ>(self.0, o.0)) }
    }
    #[inline(always)]
    fn select(self, cond: Avx2Mask, other: Self) -> Self {
        // blendv takes its second operand where the mask's sign bit is set.
        // SAFETY: see the module's note.
        unsafe { Avx2x4(_mm256_blendv_pd(other.0, self.0, cond.0)) }
    }
}

// -------------------------------------------------------------------------- AVX-512, 1 x zmm

/// Eight lanes in one AVX-512 register (zmm).
#[derive(Clone, Copy)]
pub struct Avx512x8(__m512d);

/// The eight-lane mask of [`Avx512x8`]: an AVX-512 mask register, bit i for lane i.
#[derive(Clone, Copy)]
pub struct Avx512Mask(__mmask8);

impl Avx512x8 {
    #[inline(always)]
    fn xor_bits(self, bits: u64) -> Self {
        // SAFETY: see the module's note (AVX-512F integer xor on the f64 bits).
        unsafe {
            Avx512x8(_mm512_castsi512_pd(_mm512_xor_si512(
                _mm512_castpd_si512(self.0),
                _mm512_set1_epi64(bits as i64),
            )))
        }
    }
}

lane_type_common!(Avx512x8, _mm512_add_pd, _mm512_sub_pd, _mm512_mul_pd, _mm512_div_pd);

impl BitAnd for Avx512Mask {
    type Output = Self;
    #[inline(always)]
    fn bitand(self, o: Self) -> Self {
        Avx512Mask(self.0 & o.0)
    }
}
impl BitOr for Avx512Mask {
    type Output = Self;
    #[inline(always)]
    fn bitor(self, o: Self) -> Self {
        Avx512Mask(self.0 | o.0)
    }
}
impl Not for Avx512Mask {
    type Output = Self;
    #[inline(always)]
    fn not(self) -> Self {
        Avx512Mask(!self.0)
    }
}
impl Mask for Avx512Mask {
    #[inline(always)]
    fn bitmask(self) -> u64 {
        self.0 as u64
    }
    #[inline(always)]
    fn lanes(self) -> usize {
        8
    }
}

impl Wide<8> for Avx512x8 {
    #[inline(always)]
    fn from_array(a: [f64; 8]) -> Self {
        // SAFETY: see the module's note; an unaligned load of the 8 f64 of `a`.
        unsafe { Avx512x8(_mm512_loadu_pd(a.as_ptr())) }
    }
    #[inline(always)]
    fn to_array(self) -> [f64; 8] {
        let mut a = [0.0; 8];
        // SAFETY: see the module's note; an unaligned store of 8 f64 into `a`.
        unsafe { _mm512_storeu_pd(a.as_mut_ptr(), self.0) };
        a
    }
}

impl Real for Avx512x8 {
    type SimdBool = Avx512Mask;
    const LANES: usize = 8;
    #[inline(always)]
    fn splat(v: f64) -> Self {
        // SAFETY: see the module's note.
        unsafe { Avx512x8(_mm512_set1_pd(v)) }
    }
    lane_access_via_array!();
    #[inline(always)]
    fn simd_abs(self) -> Self {
        // SAFETY: see the module's note.
        unsafe { Avx512x8(_mm512_abs_pd(self.0)) }
    }
    #[inline(always)]
    fn simd_sqrt(self) -> Self {
        // SAFETY: see the module's note.
        unsafe { Avx512x8(_mm512_sqrt_pd(self.0)) }
    }
    #[inline(always)]
    fn simd_max(self, o: Self) -> Self {
        // SAFETY: see the module's note.
        unsafe { Avx512x8(_mm512_max_pd(self.0, o.0)) }
    }
    #[inline(always)]
    fn simd_min(self, o: Self) -> Self {
        // SAFETY: see the module's note.
        unsafe { Avx512x8(_mm512_min_pd(self.0, o.0)) }
    }
    #[inline(always)]
    fn simd_eq(self, o: Self) -> Avx512Mask {
        // SAFETY: see the module's note.
        unsafe { Avx512Mask(_mm512_cmp_pd_mask::<_CMP_EQ_OQ>(self.0, o.0)) }
    }
    #[inline(always)]
    fn simd_lt(self, o: Self) -> Avx512Mask {
        // SAFETY: see the module's note.
        unsafe { Avx512Mask(_mm512_cmp_pd_mask::<_CMP_LT_OQ>(self.0, o.0)) }
    }
    #[inline(always)]
    fn simd_le(self, o: Self) -> Avx512Mask {
        // SAFETY: see the module's note.
        unsafe { Avx512Mask(_mm512_cmp_pd_mask::<_CMP_LE_OQ>(self.0, o.0)) }
    }
    #[inline(always)]
    fn select(self, cond: Avx512Mask, other: Self) -> Self {
        // mask_blend takes its second operand where the mask bit is set.
        // SAFETY: see the module's note.
        unsafe { Avx512x8(_mm512_mask_blend_pd(cond.0, other.0, self.0)) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lanes::Simd;

    /// Values where IEEE corner cases live: signed zeros, infinities, NaN, subnormals.
    const SPECIAL: [f64; 14] = [
        0.0,
        -0.0,
        1.0,
        -1.0,
        1.5,
        -2.5,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NAN,
        1e-310,
        -1e-310,
        f64::MAX,
        f64::MIN_POSITIVE,
        0.1,
    ];

    /// Every operation of `T`, lane by lane, against the same operation on `f64`, to the bit.
    fn lanes_equal_scalars<const L: usize, T: Wide<L>>() {
        let n = SPECIAL.len();
        for k in 0..n * n {
            let a: [f64; L] = std::array::from_fn(|i| SPECIAL[(k + i) % n]);
            let b: [f64; L] = std::array::from_fn(|i| SPECIAL[(k / n + 3 * i) % n]);
            let (va, vb) = (T::from_array(a), T::from_array(b));
            let same = |name: &str, got: T, want: &dyn Fn(f64, f64) -> f64| {
                let g = got.to_array();
                for i in 0..L {
                    let w = want(a[i], b[i]);
                    assert_eq!(g[i].to_bits(), w.to_bits(), "{name}({}, {}): {} vs {w}", a[i], b[i], g[i]);
                }
            };
            same("add", va + vb, &|x, y| x + y);
            same("sub", va - vb, &|x, y| x - y);
            same("mul", va * vb, &|x, y| x * y);
            same("div", va / vb, &|x, y| x / y);
            same("neg", -va, &|x, _| -x);
            same("abs", va.simd_abs(), &|x, _| x.simd_abs());
            same("sqrt", va.simd_sqrt(), &|x, _| x.simd_sqrt());
            same("max", va.simd_max(vb), &|x, y| x.simd_max(y));
            same("min", va.simd_min(vb), &|x, y| x.simd_min(y));
            same("clamp", va.simd_clamp(vb, T::splat(1.0)), &|x, y| x.simd_clamp(y, 1.0));
            let masks = [
                ("eq", va.simd_eq(vb), a.iter().zip(&b).map(|(x, y)| x.simd_eq(*y)).collect::<Vec<_>>()),
                ("lt", va.simd_lt(vb), a.iter().zip(&b).map(|(x, y)| x.simd_lt(*y)).collect()),
                ("le", va.simd_le(vb), a.iter().zip(&b).map(|(x, y)| x.simd_le(*y)).collect()),
                ("gt", va.simd_gt(vb), a.iter().zip(&b).map(|(x, y)| x.simd_gt(*y)).collect()),
                ("ge", va.simd_ge(vb), a.iter().zip(&b).map(|(x, y)| x.simd_ge(*y)).collect()),
            ];
            for (name, m, want) in masks {
                let bits: u64 = want.iter().enumerate().map(|(i, &w)| (w as u64) << i).sum();
                assert_eq!(m.bitmask(), bits, "{name} {a:?} {b:?}");
                assert_eq!((!m).bitmask(), !bits & ((1 << L) - 1), "not {name}");
                let lt = va.simd_lt(vb);
                assert_eq!((m & lt).bitmask(), bits & lt.bitmask(), "and {name}");
                assert_eq!((m | lt).bitmask(), bits | lt.bitmask(), "or {name}");
                assert_eq!(m.any(), bits != 0);
                assert_eq!(m.all(), bits == (1 << L) - 1);
                let picked = va.select(m, vb).to_array();
                for i in 0..L {
                    let w = if want[i] { a[i] } else { b[i] };
                    assert_eq!(picked[i].to_bits(), w.to_bits(), "select {name} lane {i}");
                }
            }
            let mut r = va;
            r.replace(L - 1, 7.0);
            assert_eq!(r.extract(L - 1), 7.0);
            assert_eq!(r.extract(0).to_bits(), if L > 1 { a[0].to_bits() } else { 7f64.to_bits() });
        }
        assert_eq!(<T as num_traits::Zero>::zero().to_array(), [0.0; L]);
        assert_eq!(<T as num_traits::One>::one().to_array(), [1.0; L]);
    }

    #[test]
    fn sse2_lanes_equal_scalars() {
        lanes_equal_scalars::<4, Sse2x4>();
    }

    #[test]
    fn avx2_lanes_equal_scalars() {
        if Simd::Avx2.available() {
            lanes_equal_scalars::<4, Avx2x4>();
        }
    }

    #[test]
    fn avx512_lanes_equal_scalars() {
        if Simd::Avx512.available() {
            lanes_equal_scalars::<8, Avx512x8>();
        }
    }

    #[test]
    fn portable_lanes_equal_scalars() {
        lanes_equal_scalars::<4, crate::lanes::Lanes<4>>();
        lanes_equal_scalars::<8, crate::lanes::Lanes<8>>();
    }
}
