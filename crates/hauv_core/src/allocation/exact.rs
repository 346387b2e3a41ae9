//! The exact lexicographic thrust allocator for 3..=8 thrusters.
//!
//! Given `T` (3 x n, rank 3), `W = diag(weights) > 0`, `Q = diag(priority) > 0`, a force `tau` and a
//! box `lo <= U <= hi`, [`ExactAllocator::solve`] returns
//!
//! 1. `v*` = the achievable force `T U` (U in the box) nearest to `tau` in the Q-norm (unique), and
//! 2. among the U in the box with `T U = v*`, the one with least `U' W U` (unique).
//!
//! # Method, and why it is exact
//!
//! Work in `L`-space, `L = Q^(1/2)`, where stage 1 is a Euclidean projection onto the zonotope
//! `Z = {L T U : U in box} = c + sum_i [-h_i, h_i] l_i` (`l_i = L t_i`, `c` the image of the box
//! centre, `h` the half widths). In 3-D every facet normal of a zonotope is orthogonal to two
//! non-parallel generators, so with the normal classes `m_k` (the directions `l_j x l_k` over
//! all pairs of ALL columns, parallel duplicates merged; a constant of the allocator)
//! `Z = {x : |m_k'(x - c)| <= beta_k}`, `beta_k = sum_i h_i |m_k' l_i|`. Dead columns (h = 0)
//! keep this H-representation complete when the live columns are flat (then some beta_k = 0).
//!
//! Stage 1 does not trust the projected point itself (for `|tau| >> |Z|` it carries an error of
//! `eps |tau|`), only the *face* it identifies. The Goldfarb-Idnani dual active-set QP
//! ([`super::qp`]) projects the target onto the current face; the active facet classes say which
//! thrusters are pinned (sign of `m_k' l_i`, hi or lo; exactly the bound, taken from the
//! caller's arrays) and which stay free (those with `l_i` orthogonal to every active normal,
//! known combinatorially from the class membership computed in `new`). The target is then
//! projected onto the affine hull of that face (a distance-preserving step for the projection)
//! and the QP is run again *on the face* (its affine hull as equalities), at the face's own
//! scale. Each round either confirms the target lies in the face or strictly lowers the face's
//! dimension, so there are at most three QP solves (3 -> 2 -> 1 -> 0). Every round is a finite
//! active-set solve, so stage 1 terminates, and its output is the exact face of `Z` containing
//! `v*` plus `v*`'s coordinates within it, computed from differences of size `|Z|`, not `|tau|`.
//!
//! Stage 2 is then a strictly convex QP in the free thrusters only: minimise `sum w_i U_i^2`
//! subject to `E' L T_F U_F = E'(L v* - L T_fix U_fix)` (E an orthonormal basis of the face's
//! span, so the equalities are independent by construction whatever the rank: 0..3) and the
//! free thrusters' box. It is solved by the same dual active-set method in `V = W^(1/2) U`
//! (identity Hessian): the first iterate after the equalities is the weighted pseudo-inverse on
//! the face, then violated bounds are added / dropped. Finite for the same reason.
//!
//! Why not the alternatives: a projected-gradient or ADMM solver is only approximately optimal;
//! a U-space BVLS on the stage-1 objective must decide numerically whether gradient entries are
//! zero to know which thrusters stage 2 may still move, whereas here that decision is the
//! combinatorial face structure fixed once in `new`. Enumerating the 3^n faces is exact but far
//! too slow for n = 8. (Its facets alone, 2 C(n, 2) of them, are few: for `tau` outside the
//! zonotope of a layout in general position, [`super::facets`] projects onto them for a pack
//! of vehicles at once, and the kernel asks it before this solver.)
//!
//! # Numerics
//!
//! * Inputs are scaled by a power of two (an exact symmetry of the problem) so nothing overflows
//!   for `|tau|` up to `f64::MAX`; every stage-1 round rescales to its own target, and stage 2
//!   works in units of the free thrusters' box.
//! * Tolerances: a violation up to `1e-12` of the round's scale counts as satisfied in stage 1,
//!   `1e-11` of the free box in stage 2; columns whose unit directions are within `1e-10`
//!   (sines) are treated as parallel / coplanar. The result is clamped into the box, so every
//!   entry is within `[lo_i, hi_i]` exactly.
//! * If a QP reaches its step cap ([`MAX_STEPS`], never reached in tests) or reports
//!   infeasibility (only possible through rounding on a degenerate face), its last iterate is
//!   used: stage 1 keeps the face found so far, stage 2 clamps its iterate into the box. The
//!   answer is then still within the box and on the identified face, just not polished.
//! * No heap allocation in `solve`: fixed-size arrays only. Deterministic: fixed scan order.

// Loops index several parallel fixed-size arrays at once (columns, bounds, masks), which reads
// better than zipped iterators here.
#![allow(clippy::needless_range_loop)]

use super::qp::{min_distance, Inequalities, QpProblem, QpStatus};
use nalgebra::SMatrix;

/// Most thrusters an allocator handles: the layout's bound.
pub use crate::thrusters::MAX_THRUSTERS;
/// Facet-normal classes: one per pair of columns at most.
const MAX_CLASSES: usize = MAX_THRUSTERS * (MAX_THRUSTERS - 1) / 2;
/// Sine below which two unit directions count as parallel (or a column as in a plane).
const STRUCTURE_TOL: f64 = 1e-10;
/// Stage-1 violation accepted as satisfied, relative to the round's scale.
const STAGE1_TOL: f64 = 1e-12;
/// Stage-2 violation accepted as satisfied, in units of the free thrusters' box.
const STAGE2_TOL: f64 = 1e-11;
/// Step cap of each QP solve. Tests never saw more than 15 stage-1 steps (all rounds together)
/// or 11 stage-2 steps.
pub const MAX_STEPS: usize = 256;

/// Why [`ExactAllocator::try_new`] refused its inputs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AllocatorError {
    /// Not 3..=8 columns, or `weights.len()` differs from the number of columns.
    Count,
    /// A column, weight or priority is not finite, or a weight or priority is not > 0.
    Value,
    /// The columns do not have rank 3 (smallest singular value below 1e-10 of the largest,
    /// after normalising the columns).
    Rank,
}

/// How a [`ExactAllocator::solve_with_info`] call went.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SolveInfo {
    /// Stage-1 QP solves (0 when every thruster is pinned; at most 3).
    pub rounds: usize,
    /// Add/drop steps over all stage-1 solves, and in the stage-2 solve.
    pub stage1_steps: usize,
    pub stage2_steps: usize,
    /// `Optimal` unless some stage-1 solve stopped otherwise (then its last status).
    pub stage1_status: QpStatus,
    pub stage2_status: QpStatus,
    /// Bit mask of the thrusters left free for stage 2.
    pub free: u8,
}

impl Default for SolveInfo {
    fn default() -> Self {
        Self {
            rounds: 0,
            stage1_steps: 0,
            stage2_steps: 0,
            stage1_status: QpStatus::Optimal,
            stage2_status: QpStatus::Optimal,
            free: 0,
        }
    }
}

/// The face of the zonotope a stage-1 round works on, as seen from its free thrusters.
#[derive(Clone, Copy, Debug)]
struct Face {
    /// Dimension of the span of the free (non-zero) columns in L-space: 0..=3.
    rank: usize,
    /// Orthonormal basis of that span (first `rank` rows used).
    basis: [[f64; 3]; 3],
    /// Orthonormal basis of its complement (first `3 - rank` rows used, for rank 1 or 2).
    complement: [[f64; 3]; 2],
}

/// Everything constant for one `(T, W, Q)`; see the module doc for the method.
#[derive(Clone, Debug)]
pub struct ExactAllocator {
    n: usize,
    /// Columns of T as given.
    columns: [[f64; 3]; MAX_THRUSTERS],
    /// `L = Q^(1/2)` normalised to a largest entry of 1.
    l: [f64; 3],
    /// L-space columns `L t_i` and their unit directions (zero for a zero column).
    lt: [[f64; 3]; MAX_THRUSTERS],
    lt_unit: [[f64; 3]; MAX_THRUSTERS],
    /// Orthonormal pair spanning the plane orthogonal to `lt_unit[i]`.
    perp: [[[f64; 3]; 2]; MAX_THRUSTERS],
    /// Bit i set when column i is non-zero.
    nonzero: u8,
    /// Bit j of `parallel[i]` set when columns i and j are parallel (i itself included).
    parallel: [u8; MAX_THRUSTERS],
    n_classes: usize,
    /// Unit facet normals in L-space, one per class of parallel normals.
    normal: [[f64; 3]; MAX_CLASSES],
    /// Orthonormal basis of the plane orthogonal to each normal.
    plane: [[[f64; 3]; 2]; MAX_CLASSES],
    /// Bit i set when column i is orthogonal to the class normal (zero columns always).
    members: [u8; MAX_CLASSES],
    /// `sqrt(w_i / max w)` and its inverse.
    sqrt_w: [f64; MAX_THRUSTERS],
    inv_sqrt_w: [f64; MAX_THRUSTERS],
    /// `T_W^+` as n rows of 3.
    pinv: [[f64; 3]; MAX_THRUSTERS],
}

#[inline]
pub(super) fn dot3(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline]
pub(super) fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

#[inline]
pub(super) fn norm3(a: &[f64; 3]) -> f64 {
    dot3(a, a).sqrt()
}

fn unit(a: &[f64; 3]) -> [f64; 3] {
    let r = norm3(a);
    if r > 0.0 && r.is_finite() {
        [a[0] / r, a[1] / r, a[2] / r]
    } else {
        [0.0; 3]
    }
}

/// An orthonormal pair orthogonal to the unit vector `u` (from the axis least aligned with it).
fn orthonormal_pair(u: &[f64; 3]) -> [[f64; 3]; 2] {
    let mut axis = [0.0; 3];
    let k = if u[0].abs() <= u[1].abs() && u[0].abs() <= u[2].abs() {
        0
    } else if u[1].abs() <= u[2].abs() {
        1
    } else {
        2
    };
    axis[k] = 1.0;
    let e1 = unit(&cross(u, &axis));
    let e2 = cross(u, &e1);
    [e1, e2]
}

/// The sign of inequality `j` of a pair list: even `+m_k' x <= b`, odd `-m_k' x <= b`.
#[inline]
fn side_of(j: usize) -> f64 {
    if j & 1 == 0 {
        1.0
    } else {
        -1.0
    }
}

/// `e` with `2^(-e) m` in [0.5, 1) for normal `m > 0`, clamped so that `2^(+-e)` are normal.
fn exponent(m: f64) -> i32 {
    if m.is_nan() || m <= 0.0 || m.is_infinite() {
        return 0;
    }
    let biased = ((m.to_bits() >> 52) & 0x7ff) as i32;
    (biased - 1022).clamp(-1022, 1022)
}

/// `2^e` for `e` in -1022..=1023.
fn pow2(e: i32) -> f64 {
    f64::from_bits(((e.clamp(-1022, 1023) + 1023) as u64) << 52)
}

/// `x 2^e` without intermediate overflow or underflow of the factor.
fn ldexp(mut x: f64, mut e: i32) -> f64 {
    while e > 1000 {
        x *= pow2(1000);
        e -= 1000;
    }
    while e < -1000 {
        x *= pow2(-1000);
        e += 1000;
    }
    x * pow2(e)
}

impl ExactAllocator {
    /// Builds the allocator; `columns[i]` is column i of T, `weights` the diagonal of W and
    /// `priority` the diagonal of Q.
    ///
    /// The caller has validated the inputs (3..=8 columns, rank 3, positive finite weights and
    /// priorities: [`Self::try_new`] checks exactly that). So that this never panics, extra
    /// columns beyond 8 are ignored and a missing, non-finite or non-positive weight or
    /// priority is taken as 1.
    pub fn new(columns: &[[f64; 3]], weights: &[f64], priority: [f64; 3]) -> Self {
        let n = columns.len().min(MAX_THRUSTERS);
        let good = |x: f64| if x.is_finite() && x > 0.0 { x } else { 1.0 };
        let mut w = [1.0; MAX_THRUSTERS];
        for (i, wi) in w.iter_mut().enumerate().take(n) {
            *wi = good(weights.get(i).copied().unwrap_or(1.0));
        }
        let q = priority.map(good);
        let mut cols = [[0.0; 3]; MAX_THRUSTERS];
        for (c, src) in cols.iter_mut().zip(columns.iter()) {
            *c = src.map(|x| if x.is_finite() { x } else { 0.0 });
        }
        Self::build(n, &cols, &w, &q)
    }

    /// Like [`Self::new`], but refuses inputs outside its contract instead of repairing them.
    pub fn try_new(
        columns: &[[f64; 3]],
        weights: &[f64],
        priority: [f64; 3],
    ) -> Result<Self, AllocatorError> {
        let n = columns.len();
        if !(3..=MAX_THRUSTERS).contains(&n) || weights.len() != n {
            return Err(AllocatorError::Count);
        }
        let finite_cols = columns.iter().all(|c| c.iter().all(|x| x.is_finite()));
        let pos = |x: &f64| x.is_finite() && *x > 0.0;
        if !finite_cols || !weights.iter().all(pos) || !priority.iter().all(pos) {
            return Err(AllocatorError::Value);
        }
        let a = Self::new(columns, weights, priority);
        let mut m = SMatrix::<f64, 3, MAX_THRUSTERS>::zeros();
        for i in 0..n {
            let u = unit(&columns[i]);
            for r in 0..3 {
                m[(r, i)] = u[r];
            }
        }
        let sv = m.singular_values();
        let (smax, smin) = (sv.max(), sv.min());
        if smin.is_nan() || smin <= 1e-10 * smax {
            return Err(AllocatorError::Rank);
        }
        Ok(a)
    }

    fn build(n: usize, cols: &[[f64; 3]; MAX_THRUSTERS], w: &[f64; MAX_THRUSTERS], q: &[f64; 3]) -> Self {
        let qmax = q[0].max(q[1]).max(q[2]);
        let l = q.map(|x| (x / qmax).sqrt());
        let wmax = w.iter().take(n).fold(0.0f64, |a, &b| a.max(b));
        let mut a = Self {
            n,
            columns: *cols,
            l,
            lt: [[0.0; 3]; MAX_THRUSTERS],
            lt_unit: [[0.0; 3]; MAX_THRUSTERS],
            perp: [[[0.0; 3]; 2]; MAX_THRUSTERS],
            nonzero: 0,
            parallel: [0; MAX_THRUSTERS],
            n_classes: 0,
            normal: [[0.0; 3]; MAX_CLASSES],
            plane: [[[0.0; 3]; 2]; MAX_CLASSES],
            members: [0; MAX_CLASSES],
            sqrt_w: [1.0; MAX_THRUSTERS],
            inv_sqrt_w: [1.0; MAX_THRUSTERS],
            pinv: [[0.0; 3]; MAX_THRUSTERS],
        };
        for i in 0..n {
            a.sqrt_w[i] = if wmax > 0.0 { (w[i] / wmax).sqrt() } else { 1.0 };
            a.inv_sqrt_w[i] = 1.0 / a.sqrt_w[i];
            a.lt[i] = [l[0] * cols[i][0], l[1] * cols[i][1], l[2] * cols[i][2]];
            a.lt_unit[i] = unit(&a.lt[i]);
            if norm3(&a.lt_unit[i]) > 0.5 {
                a.nonzero |= 1 << i;
                a.perp[i] = orthonormal_pair(&a.lt_unit[i]);
            }
        }
        // Parallel classes of columns and facet-normal classes.
        let mut rep_norm = [0.0f64; MAX_CLASSES];
        for j in 0..n {
            a.parallel[j] |= 1 << j;
            for k in j + 1..n {
                if (a.nonzero >> j) & 1 == 0 || (a.nonzero >> k) & 1 == 0 {
                    continue;
                }
                let c = cross(&a.lt_unit[j], &a.lt_unit[k]);
                let s = norm3(&c);
                if s <= STRUCTURE_TOL {
                    a.parallel[j] |= 1 << k;
                    a.parallel[k] |= 1 << j;
                    continue;
                }
                let nrm = [c[0] / s, c[1] / s, c[2] / s];
                let found = (0..a.n_classes).find(|&cl| norm3(&cross(&nrm, &a.normal[cl])) <= STRUCTURE_TOL);
                match found {
                    // Keep the best-conditioned pair as the class representative.
                    Some(cl) if s > rep_norm[cl] => {
                        a.normal[cl] = nrm;
                        rep_norm[cl] = s;
                    }
                    Some(_) => {}
                    None => {
                        a.normal[a.n_classes] = nrm;
                        rep_norm[a.n_classes] = s;
                        a.n_classes += 1;
                    }
                }
            }
        }
        for cl in 0..a.n_classes {
            a.plane[cl] = orthonormal_pair(&a.normal[cl]);
            for i in 0..n {
                if (a.nonzero >> i) & 1 == 0 || dot3(&a.normal[cl], &a.lt_unit[i]).abs() <= STRUCTURE_TOL {
                    a.members[cl] |= 1 << i;
                }
            }
        }
        // T_W^+ = W^-1/2 (T W^-1/2)^+ = W^-1/2 Q R^-T from the QR of W^-1/2 T' (no Gram matrix).
        let mut mt = SMatrix::<f64, MAX_THRUSTERS, 3>::zeros();
        for i in 0..n {
            for r in 0..3 {
                mt[(i, r)] = cols[i][r] / a.sqrt_w[i];
            }
        }
        let qr = mt.qr();
        if let Some(rinv) = qr.r().try_inverse() {
            let p = qr.q() * rinv.transpose();
            for i in 0..n {
                for r in 0..3 {
                    a.pinv[i][r] = p[(i, r)] / a.sqrt_w[i];
                }
            }
        }
        a
    }

    /// n, `L = Q^(1/2)` (largest entry 1) and the L-space columns `L t_i` (zero beyond n),
    /// for [`super::facets::Facets`].
    pub(super) fn l_space(&self) -> (usize, [f64; 3], [[f64; 3]; MAX_THRUSTERS]) {
        (self.n, self.l, self.lt)
    }

    /// Number of thrusters n.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Always false: an allocator has at least the columns it was built with.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// The W-weighted pseudo-inverse `T_W^+ = W^-1 T'(T W^-1 T')^-1` as n rows of 3 (rows beyond n
    /// zero), from a QR factorisation of `W^-1/2 T'`. If `T_W^+ tau` lies in the box it is the
    /// answer of [`Self::solve`], so a caller may test that first.
    pub fn pseudo_inverse(&self) -> &[[f64; 3]; MAX_THRUSTERS] {
        &self.pinv
    }

    /// `T U`.
    pub fn force(&self, u: &[f64; MAX_THRUSTERS]) -> [f64; 3] {
        let mut f = [0.0; 3];
        for i in 0..self.n {
            for (r, fr) in f.iter_mut().enumerate() {
                *fr += self.columns[i][r] * u[i];
            }
        }
        f
    }

    /// The face spanned by the free thrusters `free` (bit mask).
    fn face(&self, free: u8) -> Face {
        let mut f = Face { rank: 0, basis: [[0.0; 3]; 3], complement: [[0.0; 3]; 2] };
        let nz = free & self.nonzero;
        if nz == 0 {
            return f;
        }
        let i0 = nz.trailing_zeros() as usize;
        if nz & !self.parallel[i0] == 0 {
            f.rank = 1;
            f.basis[0] = self.lt_unit[i0];
            f.complement = self.perp[i0];
            return f;
        }
        for cl in 0..self.n_classes {
            if nz & !self.members[cl] == 0 {
                f.rank = 2;
                f.basis[0] = self.plane[cl][0];
                f.basis[1] = self.plane[cl][1];
                f.complement[0] = self.normal[cl];
                return f;
            }
        }
        f.rank = 3;
        f.basis = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        f
    }

    /// The lexicographic optimum (module doc): entries `>= n` are 0, every entry within
    /// `[lo_i, hi_i]` exactly. Preconditions: finite inputs and `lo_i <= hi_i` (otherwise the
    /// result is still clamped to `[lo_i, hi_i]` in that order but means nothing).
    pub fn solve(
        &self,
        tau: &[f64; 3],
        lo: &[f64; MAX_THRUSTERS],
        hi: &[f64; MAX_THRUSTERS],
    ) -> [f64; MAX_THRUSTERS] {
        self.solve_with_info(tau, lo, hi).0
    }

    /// [`Self::solve`], also telling how the solve went (for tests and monitoring).
    pub fn solve_with_info(
        &self,
        tau: &[f64; 3],
        lo: &[f64; MAX_THRUSTERS],
        hi: &[f64; MAX_THRUSTERS],
    ) -> ([f64; MAX_THRUSTERS], SolveInfo) {
        let mut info = SolveInfo::default();
        let n = self.n;
        let mut u = [0.0; MAX_THRUSTERS];
        let clamp = |u: &mut [f64; MAX_THRUSTERS]| {
            for i in 0..n {
                u[i] = u[i].max(lo[i]).min(hi[i]);
            }
        };

        // Joint power-of-two scaling of tau and the box to magnitude <= 1 (exact).
        let mut mag = tau.iter().fold(0.0f64, |m, t| m.max(t.abs()));
        for i in 0..n {
            mag = mag.max(lo[i].abs()).max(hi[i].abs());
        }
        let e0 = exponent(mag);
        let sc = pow2(-e0);
        let mut mid = [0.0; MAX_THRUSTERS];
        let mut half = [0.0; MAX_THRUSTERS];
        let mut live = 0u8;
        for i in 0..n {
            let (l, h) = (lo[i] * sc, hi[i] * sc);
            mid[i] = 0.5 * l + 0.5 * h;
            half[i] = 0.5 * h - 0.5 * l;
            if hi[i] > lo[i] {
                live |= 1 << i;
            }
            u[i] = lo[i];
        }
        if live == 0 {
            clamp(&mut u);
            return (u, info);
        }

        // Stage 1 in L-space, relative to the box centre's image c.
        let mut b = [0.0; 3];
        for r in 0..3 {
            b[r] = self.l[r] * (tau[r] * sc);
        }
        for i in 0..n {
            for r in 0..3 {
                b[r] -= self.lt[i][r] * mid[i];
            }
        }
        let nc = self.n_classes;
        let mut beta = [0.0; MAX_CLASSES];
        let mut beta_max = 0.0f64;
        for k in 0..nc {
            let mut s = 0.0;
            for i in 0..n {
                s += half[i] * dot3(&self.normal[k], &self.lt[i]).abs();
            }
            beta[k] = s;
            beta_max = beta_max.max(s);
        }

        let mut free = live;
        let mut upper = 0u8;
        let mut pc = [0.0; 3];
        let mut target = b;
        for level in 0..4 {
            let face = self.face(free);
            if level > 0 && face.rank == 0 {
                break;
            }
            let nz = free & self.nonzero;
            let s = target.iter().fold(beta_max, |m, t| m.max(t.abs())).max(f64::MIN_POSITIVE);
            let inv = 1.0 / s;
            // Pair k of inequalities: +-m_k' x <= beta_k. At a face (level > 0) its affine hull
            // (through pc, spanned by the free columns) is added as equalities, and classes
            // orthogonal to the whole face are left out: they are constant on it (implied by
            // the equalities) and would be dependent on them.
            let mut rhs = [0.0; 2 * MAX_CLASSES];
            for k in 0..nc {
                rhs[2 * k] = beta[k] * inv;
                rhs[2 * k + 1] = beta[k] * inv;
            }
            let mut eq_rhs = [0.0; 2];
            let mut skip = 0u64;
            let n_eq = if level > 0 { 3 - face.rank } else { 0 };
            if level > 0 {
                for (c, r) in face.complement.iter().zip(eq_rhs.iter_mut()).take(n_eq) {
                    *r = dot3(c, &pc) * inv;
                }
                for k in 0..nc {
                    if nz & !self.members[k] == 0 {
                        skip |= 1 << k;
                    }
                }
            }
            let x0 = target.map(|t| t * inv);
            let prob = QpProblem {
                dim: 3,
                eq_normals: &face.complement[..n_eq],
                eq_rhs: &eq_rhs[..n_eq],
                ineq: Inequalities::Pairs(&self.normal[..nc]),
                rhs: &rhs[..2 * nc],
                inv_scale: &[],
                skip,
            };
            let sol = min_distance(&prob, &x0, STAGE1_TOL, MAX_STEPS);
            info.rounds += 1;
            info.stage1_steps += sol.steps;
            if sol.status != QpStatus::Optimal {
                info.stage1_status = sol.status;
            }
            // The active facets with positive multipliers: their normals combine to the
            // residual direction r, and the face of Z exposed by r contains the projection.
            let na = sol.n_active;
            let usum: f64 =
                (0..na).filter(|&a| sol.active[a] >= n_eq).map(|a| sol.multipliers[a].max(0.0)).sum();
            let mut new_free = free;
            let mut r = [0.0; 3];
            let mut facets = [0usize; 3];
            let mut n_facets = 0;
            for a in 0..na {
                let p = sol.active[a];
                if p < n_eq
                    || sol.multipliers[a].is_nan()
                    || sol.multipliers[a] <= 1e-13 * usum
                    || n_facets == 3
                {
                    continue;
                }
                new_free &= self.members[(p - n_eq) / 2];
                for (rr, nn) in r.iter_mut().zip(self.normal[(p - n_eq) / 2].iter()) {
                    *rr += sol.multipliers[a] * side_of(p - n_eq) * nn;
                }
                facets[n_facets] = p;
                n_facets += 1;
            }
            if n_facets == 0 {
                break;
            }
            let rnorm = norm3(&r);
            for i in 0..n {
                if ((free & !new_free) >> i) & 1 == 0 {
                    continue;
                }
                // Its bound: the sign of l_i' r (structurally non-zero here). Should rounding
                // make it vanish, the side of the active facet most clearly not containing it.
                let mut side = dot3(&self.lt_unit[i], &r);
                if side.is_nan() || side.abs() <= 1e-12 * rnorm {
                    let mut best = 0.0;
                    for &p in &facets[..n_facets] {
                        let c = dot3(&self.normal[(p - n_eq) / 2], &self.lt_unit[i]);
                        if c.abs() > best {
                            best = c.abs();
                            side = side_of(p - n_eq) * c;
                        }
                    }
                }
                let sg = if side > 0.0 { 1.0 } else { -1.0 };
                if side > 0.0 {
                    upper |= 1 << i;
                }
                for r in 0..3 {
                    pc[r] += sg * half[i] * self.lt[i][r];
                }
            }
            free = new_free;
            // Move the target onto the new face's affine hull (distances within it unchanged).
            let nf = self.face(free);
            if nf.rank < 3 {
                let d = [target[0] - pc[0], target[1] - pc[1], target[2] - pc[2]];
                let mut t = pc;
                for e in nf.basis.iter().take(nf.rank) {
                    let c = dot3(e, &d);
                    for r in 0..3 {
                        t[r] += c * e[r];
                    }
                }
                target = t;
            }
        }

        // Pinned thrusters take their bound exactly.
        let mut idx = [0usize; MAX_THRUSTERS];
        let mut nf = 0;
        let mut magf = 0.0f64;
        for i in 0..n {
            if (live >> i) & 1 == 0 {
                continue;
            }
            if (free >> i) & 1 == 0 {
                u[i] = if (upper >> i) & 1 == 1 { hi[i] } else { lo[i] };
            } else {
                idx[nf] = i;
                nf += 1;
                magf = magf.max(lo[i].abs()).max(hi[i].abs());
            }
        }
        if nf == 0 {
            clamp(&mut u);
            return (u, info);
        }

        // Stage 2 in the free thrusters, in units of their box (power-of-two scale 2^eb).
        let eb = exponent(magf);
        let bs = pow2(-eb);
        let face = self.face(free);
        let d = [target[0] - pc[0], target[1] - pc[1], target[2] - pc[2]];
        let mut eq_normals = [[0.0; MAX_THRUSTERS]; 3];
        let mut eq_rhs = [0.0; 3];
        let mut n_eq = 0;
        for e in face.basis.iter().take(face.rank) {
            // e' sum_F l_i (U_i - mid_i) = e' (v* - pc), in box units.
            let mut row = [0.0; MAX_THRUSTERS];
            let mut r = ldexp(dot3(e, &d), e0 - eb);
            let mut nrm2 = 0.0;
            for (c, &i) in idx.iter().enumerate().take(nf) {
                let coef = dot3(e, &self.lt[i]);
                r += coef * (0.5 * (lo[i] * bs) + 0.5 * (hi[i] * bs));
                row[c] = coef * self.inv_sqrt_w[i];
                nrm2 += row[c] * row[c];
            }
            if nrm2.is_nan() || nrm2 <= 0.0 {
                continue;
            }
            let nrm = nrm2.sqrt();
            eq_normals[n_eq] = row.map(|x| x / nrm);
            eq_rhs[n_eq] = r / nrm;
            n_eq += 1;
        }
        // Bounds of V = W^(1/2) U, violations judged in units of U.
        let mut rhs = [0.0; 2 * MAX_THRUSTERS];
        let mut inv_scale = [1.0; MAX_THRUSTERS];
        for (c, &i) in idx.iter().enumerate().take(nf) {
            rhs[2 * c] = self.sqrt_w[i] * (hi[i] * bs);
            rhs[2 * c + 1] = -self.sqrt_w[i] * (lo[i] * bs);
            inv_scale[c] = self.inv_sqrt_w[i];
        }
        let prob = QpProblem {
            dim: nf,
            eq_normals: &eq_normals[..n_eq],
            eq_rhs: &eq_rhs[..n_eq],
            ineq: Inequalities::Bounds,
            rhs: &rhs[..2 * nf],
            inv_scale: &inv_scale[..nf],
            skip: 0,
        };
        let sol = min_distance(&prob, &[0.0; MAX_THRUSTERS], STAGE2_TOL, MAX_STEPS);
        // Whatever the status, the iterate is clamped into the box below (see the module doc).
        info.stage2_steps = sol.steps;
        info.stage2_status = sol.status;
        info.free = free;
        for (c, &i) in idx.iter().enumerate().take(nf) {
            u[i] = ldexp(sol.x[c] * self.inv_sqrt_w[i], eb);
        }
        clamp(&mut u);
        (u, info)
    }
}
