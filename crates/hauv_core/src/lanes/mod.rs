//! The number type of the closed-loop kernel. Every equation on the hot path is written
//! once, generically over [`Real`], and runs either on `f64` (one vehicle) or on a lane type
//! (several vehicles side by side in one SIMD register).
//!
//! The lane types are registers of full width on x86-64 (module `x86`): `Sse2x4` (two xmm, the
//! baseline), `Avx2x4` (one ymm) and `Avx512x8` (one zmm); [`Lanes<L>`], a plain array, is
//! the portable one (other architectures, and tests with other lane counts). The kernel is
//! instantiated once per instruction set inside a `#[target_feature]` function
//! ([`dispatch`]) and chosen at run time ([`Simd`], `HAUV_SIMD`), so one wheel runs at the
//! width of the CPU it lands on. The lane type is the kernel's one type parameter for its
//! width; [`Wide<L>`] ties it to its lane count.
//!
//! Every closed-loop run, single or in a sweep, goes through a lane instantiation, so a
//! run's numbers never depend on which path, width or neighbours it had: lanes do not
//! interact, each lane does the same IEEE operations in the same order at every width, and
//! the per-lane scalar parts (the uncertainty and failure draws, the saturated-allocation
//! fallback, failures, metrics' finish) are the same code in every case, as is the current's
//! noise (`normals`, a function of the run's seed and the step). No fused multiply-add is used (Rust
//! never contracts `a * b + c`, and no code here asks for `mul_add`), so results are the
//! same on every CPU whatever its SIMD width; `scripts/disasm_hot_loop.sh` checks the built
//! kernels (full-width packed arithmetic, no FMA, no operation left out of line).

use nalgebra::{ArrayStorage, SMatrix, SVector};
use std::ops::{Add, AddAssign, BitAnd, BitOr, Div, DivAssign, Mul, MulAssign, Neg, Not, Sub, SubAssign};

/// A real number type for the kernel: `f64` (one vehicle) or a lane type (L vehicles: the
/// register types of module `x86`, or the portable [`Lanes<L>`]).
///
/// Only what the kernel uses, with one meaning for all: each lane operation is the
/// `f64` operation applied lane by lane, so a lane's bits never depend on the width. The
/// comparisons, `simd_max`/`simd_min` and `select` are written as the IEEE compare and
/// branch-free choice that SSE/AVX `cmppd`, `maxpd` and blends compute, not as `f64::max`
/// (which treats NaN specially and does not map onto one instruction).
pub trait Real:
    nalgebra::Scalar
    + Copy
    + num_traits::Zero
    + num_traits::One
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + DivAssign
{
    /// One truth value per lane.
    type SimdBool: Mask;
    /// Vehicles side by side.
    const LANES: usize;
    fn splat(v: f64) -> Self;
    fn extract(&self, i: usize) -> f64;
    fn replace(&mut self, i: usize, v: f64);
    fn simd_abs(self) -> Self;
    fn simd_sqrt(self) -> Self;
    /// `self > other ? self : other` (x86's `maxpd`).
    fn simd_max(self, other: Self) -> Self;
    /// `self < other ? self : other` (x86's `minpd`).
    fn simd_min(self, other: Self) -> Self;
    #[inline(always)]
    fn simd_clamp(self, lo: Self, hi: Self) -> Self {
        self.simd_max(lo).simd_min(hi)
    }
    fn simd_eq(self, other: Self) -> Self::SimdBool;
    fn simd_lt(self, other: Self) -> Self::SimdBool;
    fn simd_le(self, other: Self) -> Self::SimdBool;
    #[inline(always)]
    fn simd_gt(self, other: Self) -> Self::SimdBool {
        other.simd_lt(self)
    }
    #[inline(always)]
    fn simd_ge(self, other: Self) -> Self::SimdBool {
        other.simd_le(self)
    }
    /// `self` where `cond` holds, else `other`.
    fn select(self, cond: Self::SimdBool, other: Self) -> Self;
}

/// Per-lane truth values.
pub trait Mask: Copy + BitAnd<Output = Self> + BitOr<Output = Self> + Not<Output = Self> {
    /// Bit i set where lane i is true.
    fn bitmask(self) -> u64;
    #[inline(always)]
    fn all(self) -> bool {
        self.bitmask().count_ones() as usize == self.lanes()
    }
    #[inline(always)]
    fn any(self) -> bool {
        self.bitmask() != 0
    }
    fn lanes(self) -> usize;
}

impl Mask for bool {
    #[inline(always)]
    fn bitmask(self) -> u64 {
        self as u64
    }
    #[inline(always)]
    fn lanes(self) -> usize {
        1
    }
}

impl Real for f64 {
    type SimdBool = bool;
    const LANES: usize = 1;
    #[inline(always)]
    fn splat(v: f64) -> Self {
        v
    }
    #[inline(always)]
    fn extract(&self, _: usize) -> f64 {
        *self
    }
    #[inline(always)]
    fn replace(&mut self, _: usize, v: f64) {
        *self = v;
    }
    #[inline(always)]
    fn simd_abs(self) -> Self {
        self.abs()
    }
    #[inline(always)]
    fn simd_sqrt(self) -> Self {
        self.sqrt()
    }
    #[inline(always)]
    fn simd_max(self, other: Self) -> Self {
        if self > other {
            self
        } else {
            other
        }
    }
    #[inline(always)]
    fn simd_min(self, other: Self) -> Self {
        if self < other {
            self
        } else {
            other
        }
    }
    #[inline(always)]
    fn simd_eq(self, other: Self) -> bool {
        self == other
    }
    #[inline(always)]
    fn simd_lt(self, other: Self) -> bool {
        self < other
    }
    #[inline(always)]
    fn simd_le(self, other: Self) -> bool {
        self <= other
    }
    #[inline(always)]
    fn select(self, cond: bool, other: Self) -> Self {
        if cond {
            self
        } else {
            other
        }
    }
}

/// L vehicles side by side, one `f64` each: the portable lane type, for architectures
/// without the register types of module `x86` and for tests with other lane counts. Each
/// operation is a loop over the array. LLVM vectorises such loops only in part (it unrolls
/// them fully, and its SLP vectoriser then rebuilds part of the kernel: measured slower than
/// the register types at every width), so x86-64 does not use it.
#[derive(Clone, Copy, PartialEq, Debug)]
#[repr(transparent)]
pub struct Lanes<const L: usize>(pub [f64; L]);

/// Per-lane truth values of [`Lanes<L>`]: all bits set (true) or none.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
#[repr(transparent)]
pub struct LaneMask<const L: usize>(pub [u64; L]);

/// `f` of each pair of lanes, for the lanes of [`Lanes`] and of [`LaneMask`] alike.
#[inline(always)]
fn zip_lanes<E: Copy, const L: usize>(a: [E; L], b: [E; L], f: impl Fn(E, E) -> E) -> [E; L] {
    let mut out = a;
    for (o, b) in out.iter_mut().zip(b) {
        *o = f(*o, b);
    }
    out
}

impl<const L: usize> Lanes<L> {
    #[inline(always)]
    fn zip(self, other: Self, f: impl Fn(f64, f64) -> f64) -> Self {
        Lanes(zip_lanes(self.0, other.0, f))
    }

    #[inline(always)]
    fn each(self, f: impl Fn(f64) -> f64) -> Self {
        let mut out = self.0;
        for v in out.iter_mut() {
            *v = f(*v);
        }
        Lanes(out)
    }

    #[inline(always)]
    fn compare(self, other: Self, f: impl Fn(f64, f64) -> bool) -> LaneMask<L> {
        let mut out = [0u64; L];
        for (o, (a, b)) in out.iter_mut().zip(self.0.into_iter().zip(other.0)) {
            *o = if f(a, b) { u64::MAX } else { 0 };
        }
        LaneMask(out)
    }
}

impl<const L: usize> LaneMask<L> {
    #[inline(always)]
    fn zip(self, other: Self, f: impl Fn(u64, u64) -> u64) -> Self {
        LaneMask(zip_lanes(self.0, other.0, f))
    }
}

impl<const L: usize> BitAnd for LaneMask<L> {
    type Output = Self;
    #[inline(always)]
    fn bitand(self, other: Self) -> Self {
        self.zip(other, |a, b| a & b)
    }
}

impl<const L: usize> BitOr for LaneMask<L> {
    type Output = Self;
    #[inline(always)]
    fn bitor(self, other: Self) -> Self {
        self.zip(other, |a, b| a | b)
    }
}

impl<const L: usize> Not for LaneMask<L> {
    type Output = Self;
    #[inline(always)]
    fn not(self) -> Self {
        self.zip(self, |a, _| !a)
    }
}

impl<const L: usize> Mask for LaneMask<L> {
    #[inline(always)]
    fn bitmask(self) -> u64 {
        let mut bits = 0u64;
        for (i, &m) in self.0.iter().enumerate() {
            bits |= (m & 1) << i;
        }
        bits
    }
    #[inline(always)]
    fn lanes(self) -> usize {
        L
    }
}

macro_rules! lane_ops {
    ($($op:ident $f:ident $assign:ident $fa:ident)*) => {$(
        impl<const L: usize> $op for Lanes<L> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, other: Self) -> Self {
                self.zip(other, |a, b| $op::$f(a, b))
            }
        }
        impl<const L: usize> $assign for Lanes<L> {
            #[inline(always)]
            fn $fa(&mut self, other: Self) {
                *self = $op::$f(*self, other);
            }
        }
    )*};
}
lane_ops!(Add add AddAssign add_assign Sub sub SubAssign sub_assign Mul mul MulAssign mul_assign Div div DivAssign div_assign);

impl<const L: usize> Neg for Lanes<L> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        self.each(|a| -a)
    }
}

impl<const L: usize> num_traits::Zero for Lanes<L> {
    #[inline(always)]
    fn zero() -> Self {
        Lanes([0.0; L])
    }
    #[inline(always)]
    fn is_zero(&self) -> bool {
        self.0.iter().all(|v| *v == 0.0)
    }
}

impl<const L: usize> num_traits::One for Lanes<L> {
    #[inline(always)]
    fn one() -> Self {
        Lanes([1.0; L])
    }
}

impl<const L: usize> Real for Lanes<L> {
    type SimdBool = LaneMask<L>;
    const LANES: usize = L;
    #[inline(always)]
    fn splat(v: f64) -> Self {
        Lanes([v; L])
    }
    #[inline(always)]
    fn extract(&self, i: usize) -> f64 {
        self.0[i]
    }
    #[inline(always)]
    fn replace(&mut self, i: usize, v: f64) {
        self.0[i] = v;
    }
    #[inline(always)]
    fn simd_abs(self) -> Self {
        self.each(f64::abs)
    }
    #[inline(always)]
    fn simd_sqrt(self) -> Self {
        self.each(f64::sqrt)
    }
    #[inline(always)]
    fn simd_max(self, other: Self) -> Self {
        self.zip(other, Real::simd_max)
    }
    #[inline(always)]
    fn simd_min(self, other: Self) -> Self {
        self.zip(other, Real::simd_min)
    }
    #[inline(always)]
    fn simd_eq(self, other: Self) -> LaneMask<L> {
        self.compare(other, |a, b| a == b)
    }
    #[inline(always)]
    fn simd_lt(self, other: Self) -> LaneMask<L> {
        self.compare(other, |a, b| a < b)
    }
    #[inline(always)]
    fn simd_le(self, other: Self) -> LaneMask<L> {
        self.compare(other, |a, b| a <= b)
    }
    #[inline(always)]
    fn select(self, cond: LaneMask<L>, other: Self) -> Self {
        // Bitwise, so that it is one blend (or and/andnot/or) whatever the width.
        let mut out = self.0;
        for (o, (m, b)) in out.iter_mut().zip(cond.0.into_iter().zip(other.0)) {
            *o = f64::from_bits((o.to_bits() & m) | (b.to_bits() & !m));
        }
        Lanes(out)
    }
}

/// The widest pack any kernel uses: per-lane bookkeeping is sized for it.
pub const MAX_LANES: usize = 8;

/// A four-lane pack, for tests of lane-generic code.
pub type Pack = Lanes<4>;
pub const LANES: usize = 4;

/// Code generic over the lane count, run by [`Simd::run`] inside a function compiled for
/// that instruction set (Rust has no generic closures, so this is a trait). `run` must be
/// `#[inline(always)]`, and so must everything on its hot path, so that it is compiled into
/// the `#[target_feature]` body rather than called out of it at the baseline width.
pub trait LaneKernel {
    type Output;
    fn run<const L: usize, T: Wide<L>>(self) -> Self::Output;
}

/// A lane type of L lanes, to and from an array (one run's value per lane).
pub trait Wide<const L: usize>: Real + Send {
    fn from_array(a: [f64; L]) -> Self;
    fn to_array(self) -> [f64; L];
}

impl<const L: usize> Wide<L> for Lanes<L> {
    #[inline(always)]
    fn from_array(a: [f64; L]) -> Self {
        Lanes(a)
    }
    #[inline(always)]
    fn to_array(self) -> [f64; L] {
        self.0
    }
}

/// The lane type of each instruction set: registers of its full width on x86-64, the
/// portable array type elsewhere. Crate-private: an AVX value made on a CPU without AVX
/// would execute instructions it lacks, so only [`dispatch`] makes them, after checking.
#[cfg(target_arch = "x86_64")]
pub(crate) use x86::{Avx2x4, Avx512x8, Sse2x4};
#[cfg(target_arch = "x86_64")]
mod x86;
#[cfg(not(target_arch = "x86_64"))]
pub(crate) type Sse2x4 = Lanes<4>;

/// An instruction set the kernel is compiled for, with its lane count.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Simd {
    /// The target's baseline (SSE2 on x86-64; the only choice on other architectures), 4 lanes.
    Sse2,
    /// AVX2, 256-bit ymm registers (without FMA).
    Avx2,
    /// AVX-512F (and DQ, whose f64 logic and mask moves LLVM may pick), 512-bit zmm registers.
    Avx512,
}

impl Simd {
    /// Every instruction set, narrowest first.
    pub const ALL: [Simd; 3] = [Simd::Sse2, Simd::Avx2, Simd::Avx512];

    /// Runs side by side in one pack: one register's worth of f64.
    pub const fn lanes(self) -> usize {
        match self {
            // Four, not two: the per-step scalar work (failures, polls, the saturated
            // fallback's checks) is shared by more runs, and two xmm operations per step of
            // the loop give the CPU independent work.
            Simd::Sse2 => 4,
            Simd::Avx2 => 4,
            Simd::Avx512 => 8,
        }
    }

    /// The name `HAUV_SIMD` takes.
    pub const fn name(self) -> &'static str {
        match self {
            Simd::Sse2 => "sse2",
            Simd::Avx2 => "avx2",
            Simd::Avx512 => "avx512",
        }
    }

    /// Whether this CPU can run the kernel compiled for `self`.
    pub fn available(self) -> bool {
        match self {
            Simd::Sse2 => true,
            #[cfg(target_arch = "x86_64")]
            Simd::Avx2 => std::is_x86_feature_detected!("avx2"),
            #[cfg(target_arch = "x86_64")]
            Simd::Avx512 => {
                std::is_x86_feature_detected!("avx512f") && std::is_x86_feature_detected!("avx512dq")
            }
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// The widest instruction set this CPU has.
    pub fn best() -> Simd {
        Self::ALL.into_iter().rev().find(|s| s.available()).unwrap_or(Simd::Sse2)
    }

    /// `self` if this CPU has it, else the widest it has: a width asked for is never run
    /// on a CPU without it.
    pub fn resolved(self) -> Simd {
        if self.available() {
            self
        } else {
            Self::best()
        }
    }

    /// The width every run uses unless told otherwise: `HAUV_SIMD` (sse2, avx2 or avx512;
    /// read once per process) where the CPU has it, else the widest the CPU has. Results do
    /// not depend on it; only the speed does.
    pub fn current() -> Simd {
        static CHOSEN: std::sync::OnceLock<Simd> = std::sync::OnceLock::new();
        *CHOSEN.get_or_init(|| {
            std::env::var("HAUV_SIMD")
                .ok()
                .and_then(|v| v.parse::<Simd>().ok())
                .unwrap_or_else(Self::best)
                .resolved()
        })
    }

    /// Runs `kernel` compiled for `self.resolved()`, at its lane count.
    #[inline]
    pub fn run<K: LaneKernel>(self, kernel: K) -> K::Output {
        dispatch::run(self.resolved(), kernel)
    }

    /// Runs `kernel` at the baseline width alone: for tests that compare kernels compiled
    /// for other parameters, without a copy of each at every width.
    #[cfg(test)]
    pub(crate) fn run_baseline<K: LaneKernel>(kernel: K) -> K::Output {
        kernel.run::<4, Sse2x4>()
    }
}

impl std::str::FromStr for Simd {
    type Err = crate::HauvError;
    fn from_str(s: &str) -> crate::Result<Self> {
        Self::ALL.into_iter().find(|w| w.name() == s).ok_or_else(|| crate::HauvError::Choice {
            name: "HAUV_SIMD",
            value: s.to_string(),
            allowed: "\"sse2\", \"avx2\", \"avx512\"",
        })
    }
}

/// Calling the kernel's `#[target_feature]` copies: with the register lane types' intrinsics
/// (module `x86`), the crate's only `unsafe`.
#[allow(unsafe_code)]
mod dispatch {
    use super::{LaneKernel, Simd};

    /// Runs `kernel` for `simd`, which the caller has checked this CPU has (`resolved`).
    #[inline(always)]
    pub(super) fn run<K: LaneKernel>(simd: Simd, kernel: K) -> K::Output {
        match simd {
            // SAFETY: `simd` is `Simd::resolved()`, which is AVX2 only where
            // `is_x86_feature_detected!("avx2")` said this CPU has it.
            #[cfg(target_arch = "x86_64")]
            Simd::Avx2 if simd.available() => unsafe { on_avx2(kernel) },
            // SAFETY: likewise, AVX-512 only where avx512f and avx512dq were detected.
            #[cfg(target_arch = "x86_64")]
            Simd::Avx512 if simd.available() => unsafe { on_avx512(kernel) },
            _ => kernel.run::<4, super::Sse2x4>(),
        }
    }

    /// The kernel compiled with AVX2 (ymm, 4 lanes). Not FMA: a fused multiply-add rounds
    /// once where `a * b + c` rounds twice, so it would change the bits on some CPUs.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn on_avx2<K: LaneKernel>(kernel: K) -> K::Output {
        kernel.run::<4, super::Avx2x4>()
    }

    /// The kernel compiled with AVX-512 (zmm, 8 lanes). avx512f lets LLVM use FMA
    /// instructions, but it only emits them for `mul_add` or fast-math, neither of which
    /// this crate uses; `scripts/disasm_hot_loop.sh` fails on any vfmadd in the kernels.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn on_avx512<K: LaneKernel>(kernel: K) -> K::Output {
        kernel.run::<8, super::Avx512x8>()
    }
}

/// `m v`, written out and forced inline: nalgebra's product is not always inlined, and an
/// out-of-line copy is compiled for the baseline (SSE2) whatever its caller's width, so the
/// AVX kernels called it for every mass-matrix product. Sums left to right over columns.
#[inline(always)]
pub fn mat_vec<T: Real, const R: usize, const C: usize>(
    m: &SMatrix<T, R, C>,
    v: &SVector<T, C>,
) -> SVector<T, R> {
    let mut out = [T::zero(); R];
    for (r, o) in out.iter_mut().enumerate() {
        let mut acc = m[(r, 0)] * v[0];
        for c in 1..C {
            acc += m[(r, c)] * v[c];
        }
        *o = acc;
    }
    vector_of(out)
}

// The helpers below are loops, not nalgebra's `map`/`from_fn` with a closure: a closure the
// inliner leaves out of line is compiled for the baseline, and with the register lane types
// every operation in it becomes a call to an intrinsic (measured: 5x slower at AVX2).

/// `m` in every lane.
#[inline(always)]
pub fn splat_matrix<T: Real, const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> SMatrix<T, R, C> {
    let mut a = [[T::zero(); R]; C];
    for (c, col) in a.iter_mut().enumerate() {
        for (r, x) in col.iter_mut().enumerate() {
            *x = T::splat(m[(r, c)]);
        }
    }
    SMatrix::from_array_storage(ArrayStorage(a))
}

/// Each component of `u` clamped to `[lo, hi]`.
#[inline(always)]
pub fn clamp_each<T: Real, const N: usize>(
    u: &SVector<T, N>,
    lo: &SVector<T, N>,
    hi: &SVector<T, N>,
) -> SVector<T, N> {
    let mut a = [T::zero(); N];
    for (i, x) in a.iter_mut().enumerate() {
        *x = u[i].simd_max(lo[i]).simd_min(hi[i]);
    }
    vector_of(a)
}

/// The column vector of `a`.
#[inline(always)]
pub fn vector_of<T: Real, const N: usize>(a: [T; N]) -> SVector<T, N> {
    SVector::from_array_storage(ArrayStorage([a]))
}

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

/// Lane `i` of each value of `to` becomes lane `j` of its match in `from` (a vehicle moved
/// from one pack's lane to another's): out of the step loop, at restarts.
#[inline]
pub fn copy_lanes<'a, T: Real + 'a>(to: impl IntoIterator<Item = &'a mut T>, from: impl IntoIterator<Item = &'a T>, i: usize, j: usize) {
    for (t, f) in to.into_iter().zip(from) {
        t.replace(i, f.extract(j));
    }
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

/// `coef[0] x^5 + ... + coef[5]` by Horner's rule.
#[inline(always)]
fn horner<T: Real>(coef: &[f64; 6], x: T) -> T {
    let mut acc = T::splat(coef[0]);
    for &c in &coef[1..] {
        acc = acc * x + T::splat(c);
    }
    acc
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
    let s = r + r * r2 * horner(&S, r2);
    let c = T::one() - T::splat(0.5) * r2 + r2 * r2 * horner(&C, r2);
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
