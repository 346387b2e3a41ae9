//! The exact allocation of forces beyond the thrusters' reach, for a pack of vehicles at once.
//!
//! [`ExactAllocator`] solves one vehicle at a time with an active-set QP: exact for any layout
//! (parallel or coplanar columns) and any box, and branchy, so scalar. Most of the calls a
//! saturated run makes of it, and nearly all under an agent's random forces, have `tau`
//! outside the zonotope `Z` of the forces the box can give. When the layout is in general
//! position (no two L-space columns `l_i = L t_i` parallel, no third column in the plane of a
//! pair) that case has a short closed form, run here lane by lane with the lane types:
//!
//! * The boundary of `Z` is the union of its facets: for each pair `{j, k}` and side
//!   `s = +-1`, the parallelogram where thrusters j and k range over their boxes and every
//!   other thruster i sits at `hi_i` where `s sign(m_jk' l_i) > 0` and at `lo_i` otherwise
//!   (`m_jk = l_j x l_k`). For `tau` outside `Z`, stage 1's `v*` (the point of `Z` nearest to
//!   `tau` in L-space) is then the nearest point of the nearest facet. In general position one
//!   U in the box reaches a point of a facet (the facet's pinned thrusters, and the
//!   coordinates of j and k along their independent columns), so stage 2 has nothing left to
//!   choose: that U is the lexicographic optimum.
//! * The nearest point of a parallelogram is a box-constrained least squares in two unknowns:
//!   the unconstrained optimum where it lies in the box, else on the edge of a bound it
//!   breaks. So two candidates suffice: a clamped with the best b for it, and b clamped with
//!   the best a for it; the one of least residual is kept, the residual formed as a vector
//!   (`|d - a l_j - b l_k|^2`, not the expanded quadratic, which would cancel at `|d|^2`).
//! * Only facets that `tau` violates can hold the nearest point, so each lane takes only
//!   those, and a facet no lane of the pack violates is skipped: a pack with one saturated
//!   vehicle looks at a few facets.
//!
//! Lanes are left to [`ExactAllocator`] where `tau` is inside `Z` or within `EXTERIOR_MARGIN`
//! of its boundary (relative to `Z`'s extent: its farthest reach from the origin), an input
//! is not finite, `|tau|` exceeds `MAX_REACH_RATIO` times that extent (there the closed form's
//! rounding, `eps |tau|`, would pass the solver's tolerance), or the extent lies outside
//! `MIN_EXTENT..MAX_EXTENT` (the squared residuals would overflow or underflow). A layout
//! not in general position (sines below `GENERAL_POSITION`) is left to it whole.

use super::exact::{cross, dot3, norm3, ExactAllocator};
use crate::lanes::{vector_of, Mask, Real};
use crate::thrusters::MAX_THRUSTERS;
use nalgebra::{SVector, Vector3};

/// Pairs of columns: the facet classes in general position.
const MAX_PAIRS: usize = MAX_THRUSTERS * (MAX_THRUSTERS - 1) / 2;
/// The least sine between two columns, and between a column and a pair's plane, for the
/// closed form: below it the 2x2 solves would lose more digits than the solver's tolerance.
const GENERAL_POSITION: f64 = 1e-3;
/// How far outside `Z` (relative to its extent) `tau` must be for the closed form: nearer
/// the boundary, the facet test's rounding could mistake an inside `tau` for an outside one.
const EXTERIOR_MARGIN: f64 = 1e-9;
/// The largest `|tau|` (L-space, relative to `Z`'s extent) for the closed form.
const MAX_REACH_RATIO: f64 = 1e6;
/// The range of extents (the farthest reach of `Z` from the origin, L-space, in N) for the
/// closed form, which does not scale its inputs: kernels' limits lie well within it.
const MIN_EXTENT: f64 = 1e-100;
const MAX_EXTENT: f64 = 1e100;

/// One facet class: the pair of columns spanning it and what is constant about it.
#[derive(Clone, Copy, Debug, Default)]
struct Pair {
    j: usize,
    k: usize,
    /// The unit normal `m_jk` in L-space.
    normal: [f64; 3],
    /// `m_jk' l_i` of the other columns (0 for j and k): its sign says which bound thruster i
    /// sits at on the side `+m_jk`, its magnitude how far the facet is from the centre.
    reach: [f64; MAX_THRUSTERS],
    /// The Gram matrix of `l_j, l_k`, its determinant's inverse and its diagonal's inverses.
    gjj: f64,
    gjk: f64,
    gkk: f64,
    inv_det: f64,
    inv_gjj: f64,
    inv_gkk: f64,
}

/// The facets of one layout's zonotope, for [`Facets::project`].
#[derive(Clone, Debug)]
pub struct Facets {
    n: usize,
    /// `L = Q^(1/2)` (largest entry 1) and the L-space columns with their lengths.
    l: [f64; 3],
    g: [[f64; 3]; MAX_THRUSTERS],
    g_norm: [f64; MAX_THRUSTERS],
    pairs: [Pair; MAX_PAIRS],
    n_pairs: usize,
}

impl Facets {
    /// The facets of `exact`'s layout, or None when it is not in general position.
    pub fn new(exact: &ExactAllocator) -> Option<Self> {
        let (n, l, g) = exact.l_space();
        let g_norm: [f64; MAX_THRUSTERS] = std::array::from_fn(|i| norm3(&g[i]));
        if g_norm[..n].iter().any(|&r| !(r > 0.0 && r.is_finite())) {
            return None;
        }
        let mut pairs = [Pair::default(); MAX_PAIRS];
        let mut n_pairs = 0;
        for j in 0..n {
            for k in j + 1..n {
                let c = cross(&g[j], &g[k]);
                let s = norm3(&c);
                if !(s > GENERAL_POSITION * g_norm[j] * g_norm[k]) {
                    return None;
                }
                let normal = c.map(|x| x / s);
                let mut reach = [0.0; MAX_THRUSTERS];
                for i in (0..n).filter(|&i| i != j && i != k) {
                    reach[i] = dot3(&normal, &g[i]);
                    if !(reach[i].abs() > GENERAL_POSITION * g_norm[i]) {
                        return None;
                    }
                }
                let (gjj, gjk, gkk) = (dot3(&g[j], &g[j]), dot3(&g[j], &g[k]), dot3(&g[k], &g[k]));
                // gjj gkk - gjk^2 = |l_j x l_k|^2 (Lagrange's identity), without its cancellation.
                let inv_det = 1.0 / (s * s);
                pairs[n_pairs] = Pair { j, k, normal, reach, gjj, gjk, gkk, inv_det, inv_gjj: 1.0 / gjj, inv_gkk: 1.0 / gkk };
                n_pairs += 1;
            }
        }
        Some(Self { n, l, g, g_norm, pairs, n_pairs })
    }

    /// The exact allocation of `tau` in the box `[lo, hi]` in the lanes where `tau` lies
    /// outside the zonotope (see the module doc), and those lanes; the other lanes' entries
    /// mean nothing. Slots from the layout's count on are 0.
    ///
    /// # Panics
    /// If N is below the layout's thruster count (the kernel's slots are never fewer).
    ///
    /// Inlined, though only saturated steps come here: the kernels are compiled per SIMD
    /// width with that width's target features, and a call out of line would lose them (each
    /// lane operation would become a call).
    #[inline(always)]
    pub fn project<T: Real, const N: usize>(
        &self,
        tau: &Vector3<T>,
        lo: &SVector<T, N>,
        hi: &SVector<T, N>,
    ) -> (SVector<T, N>, T::SimdBool) {
        let n = self.n.min(N);
        let x = [tau.x * T::splat(self.l[0]), tau.y * T::splat(self.l[1]), tau.z * T::splat(self.l[2])];
        // The zonotope's centre, half widths and extent (its farthest reach from the origin).
        let half = T::splat(0.5);
        let mut centre = [T::zero(); 3];
        let mut h = [T::zero(); N];
        let mut extent = T::zero();
        for i in 0..n {
            let mid = half * lo[i] + half * hi[i];
            h[i] = half * hi[i] - half * lo[i];
            for r in 0..3 {
                centre[r] += T::splat(self.g[i][r]) * mid;
            }
            extent += lo[i].simd_abs().simd_max(hi[i].simd_abs()) * T::splat(self.g_norm[i]);
        }
        // Outside Z where some facet inequality |m' (x - c)| <= beta fails by the margin.
        let rel = [x[0] - centre[0], x[1] - centre[1], x[2] - centre[2]];
        let mut excess = T::splat(f64::NEG_INFINITY);
        // m' (x - c) and beta of each pair, for the facets below.
        let mut height = [T::zero(); MAX_PAIRS];
        let mut beta = [T::zero(); MAX_PAIRS];
        for (q, p) in self.pairs[..self.n_pairs].iter().enumerate() {
            height[q] = dot(&p.normal, &rel);
            for i in 0..n {
                beta[q] += h[i] * T::splat(p.reach[i].abs());
            }
            excess = excess.simd_max(height[q].simd_abs() - beta[q]);
        }
        let mag = x[0].simd_abs().simd_max(x[1].simd_abs()).simd_max(x[2].simd_abs());
        // Each test is false for NaN, so a non-finite lane is never served. The extent's range
        // keeps the squared residuals below (|x|^2, at most 1e212) from overflowing or
        // underflowing, where every candidate would tie; the scalar solver scales such boxes.
        let served = excess.simd_gt(T::splat(EXTERIOR_MARGIN) * extent)
            & mag.simd_le(T::splat(MAX_REACH_RATIO) * extent)
            & extent.simd_gt(T::splat(MIN_EXTENT))
            & extent.simd_lt(T::splat(MAX_EXTENT));
        let mut best_u = [T::zero(); N];
        if !served.any() {
            return (vector_of(best_u), served);
        }
        let mut best = T::splat(f64::INFINITY);
        for (q, p) in self.pairs[..self.n_pairs].iter().enumerate() {
            let (gj, gk) = (&self.g[p.j], &self.g[p.k]);
            let (lj, hj, lk, hk) = (lo[p.j], hi[p.j], lo[p.k], hi[p.k]);
            for side in [1.0, -1.0] {
                // The nearest point of Z lies on a facet that x violates (the normal cone's
                // argument: x - v* is a positive combination of the normals of the facets
                // through v*, so one of them has m' x > m' v* = beta). So each lane looks at
                // the facets it violates only, and a facet no lane violates is passed over.
                // Per lane, not per pack: another facet through v* may round nearer, and a
                // lane's bits must not depend on what the other lanes of its pack ask.
                let violated = (T::splat(side) * height[q]).simd_gt(beta[q]);
                if !violated.any() {
                    continue;
                }
                let mut u = [T::zero(); N];
                let mut d = x;
                for i in (0..n).filter(|&i| i != p.j && i != p.k) {
                    u[i] = if side * p.reach[i] > 0.0 { hi[i] } else { lo[i] };
                    for r in 0..3 {
                        d[r] -= T::splat(self.g[i][r]) * u[i];
                    }
                }
                let rj = dot(gj, &d);
                let rk = dot(gk, &d);
                // The unconstrained optimum (a0, b0). The optimum in the box lies where a0 is
                // clamped to (then b is the best for that a), or where b0 is (then a is):
                // along the segment from the box's optimum to (a0, b0) the residual falls, so
                // no bound that (a0, b0) keeps can be active at the optimum unless the other
                // coordinate's is too. Both candidates are in the box; the nearer is kept.
                let (gjj, gjk, gkk) = (T::splat(p.gjj), T::splat(p.gjk), T::splat(p.gkk));
                let inv_det = T::splat(p.inv_det);
                let a0 = ((gkk * rj - gjk * rk) * inv_det).simd_clamp(lj, hj);
                let b0 = ((gjj * rk - gjk * rj) * inv_det).simd_clamp(lk, hk);
                let b_at_a0 = ((rk - gjk * a0) * T::splat(p.inv_gkk)).simd_clamp(lk, hk);
                let a_at_b0 = ((rj - gjk * b0) * T::splat(p.inv_gjj)).simd_clamp(lj, hj);
                let res_a = residual(&d, gj, gk, a0, b_at_a0);
                let res_b = residual(&d, gj, gk, a_at_b0, b0);
                let pick_b = res_b.simd_lt(res_a);
                let res = res_b.select(pick_b, res_a);
                (u[p.j], u[p.k]) = (a_at_b0.select(pick_b, a0), b0.select(pick_b, b_at_a0));
                let better = res.simd_lt(best) & violated;
                best = res.select(better, best);
                for i in 0..n {
                    best_u[i] = u[i].select(better, best_u[i]);
                }
            }
        }
        // A lane no candidate reached (its residuals not finite) is left to the scalar solver.
        (vector_of(best_u), served & best.simd_lt(T::splat(f64::INFINITY)))
    }
}

/// `c' v` of a constant vector and a lane one, summed in index order.
#[inline(always)]
fn dot<T: Real>(c: &[f64; 3], v: &[T; 3]) -> T {
    T::splat(c[0]) * v[0] + T::splat(c[1]) * v[1] + T::splat(c[2]) * v[2]
}

/// `|d - a g_j - b g_k|^2`. Functions, not closures: a closure is compiled apart from the
/// kernel's `#[target_feature]` copy, and its lane operations would become calls.
#[inline(always)]
fn residual<T: Real>(d: &[T; 3], gj: &[f64; 3], gk: &[f64; 3], a: T, b: T) -> T {
    let mut sum = T::zero();
    for r in 0..3 {
        let e = d[r] - a * T::splat(gj[r]) - b * T::splat(gk[r]);
        sum += e * e;
    }
    sum
}
