//! Thrust allocation for any layout of 3 to 8 thrusters (paper Eqs. 61-70; docs/model.md
//! "Allocation").
//!
//! * `Pinv`: the paper's Lagrange-multiplier solution `U = T_W^+ tau`, limits ignored.
//! * `Clip`: `T_W^+ tau`, then each thruster clamped to its own box (what the paper's
//!   hardware does). Clipping bends the delivered force away from the command.
//! * `Exact`, lexicographic: first the achievable force `v* = T U` (U within every
//!   thruster's box) closest to tau in the norm weighted by `priority`; then, among the U
//!   within the box with `T U = v*`, the least `U^T W U`. When tau is achievable this is
//!   tau exactly with least weighted effort.
//!
//! The box is passed per call: rate limits and failures change it from step to step.

mod exact;
mod facets;
mod qp;

pub use exact::{AllocatorError, ExactAllocator, SolveInfo};
pub use facets::Facets;
pub use qp::QpStatus;

use crate::error::{check, HauvError, Result};
use crate::lanes::Mask;
use crate::lanes::{clamp_each, mat_vec, splat_matrix, Real};
use crate::thrusters::{ThrusterLayout, MAX_THRUSTERS};
use nalgebra::{SMatrix, SVector, Vector3};
use std::str::FromStr;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AllocationMethod {
    Pinv,
    Clip,
    Exact,
}

impl FromStr for AllocationMethod {
    type Err = HauvError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "pinv" => Ok(Self::Pinv),
            "clip" => Ok(Self::Clip),
            "exact" => Ok(Self::Exact),
            _ => Err(HauvError::Choice {
                name: "allocation method",
                value: s.to_string(),
                allowed: "\"pinv\", \"clip\", \"exact\"",
            }),
        }
    }
}

/// The largest ratio between two weights (or two priorities) that the allocator accepts.
/// The exact solver stays within 1e-9 of a brute-force oracle up to 1e16 for weights and
/// 1e15 for priorities (it fails at a priority ratio of 1e16); 1e8 leaves a wide margin.
pub const MAX_WEIGHT_RATIO: f64 = 1e8;

/// How one layout is allocated: the method, W = diag(weights) and Q = diag(priority),
/// validated, with everything constant about them precomputed.
#[derive(Debug, Clone)]
pub struct AllocationSpec {
    pub method: AllocationMethod,
    /// The columns of T of the layout this spec was made for.
    columns: [[f64; 3]; MAX_THRUSTERS],
    weights: [f64; MAX_THRUSTERS],
    priority: [f64; 3],
    exact: ExactAllocator,
    /// The exact allocation of forces beyond reach, lane-parallel (None: the layout is not in
    /// general position, and the scalar solver takes them).
    facets: Option<Facets>,
}

impl AllocationSpec {
    /// `weights` (one per thruster, default ones) and `priority` (surge, sway, yaw,
    /// default ones) must be finite, > 0 and within `MAX_WEIGHT_RATIO` of each other.
    pub fn new(
        layout: &ThrusterLayout,
        method: AllocationMethod,
        weights: Option<&[f64]>,
        priority: Option<[f64; 3]>,
    ) -> Result<Self> {
        let n = layout.len();
        let mut w = [1.0; MAX_THRUSTERS];
        if let Some(given) = weights {
            if given.len() != n {
                return Err(HauvError::Shape {
                    name: "weights",
                    expected: "(N,): one per thruster",
                    got: format!("({},) for {n} thrusters", given.len()),
                });
            }
            w[..n].copy_from_slice(given);
        }
        let q = priority.unwrap_or([1.0; 3]);
        positive_ratio("weights", &w[..n])?;
        positive_ratio("priority", &q)?;
        let mut columns = [[0.0; 3]; MAX_THRUSTERS];
        for (slot, c) in columns.iter_mut().zip(layout.columns()) {
            *slot = [c.x, c.y, c.z];
        }
        let exact = ExactAllocator::new(&columns[..n], &w[..n], q);
        let facets = Facets::new(&exact);
        Ok(Self { method, columns, weights: w, priority: q, exact, facets })
    }

    pub fn len(&self) -> usize {
        self.exact.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn weights(&self) -> &[f64] {
        &self.weights[..self.len()]
    }

    pub fn priority(&self) -> [f64; 3] {
        self.priority
    }

    /// Whether this spec was made for `layout` (the same columns of T).
    pub fn is_for(&self, layout: &ThrusterLayout) -> bool {
        layout.len() == self.len() && layout.columns().zip(&self.columns).all(|(c, s)| [c.x, c.y, c.z] == *s)
    }

    /// The allocator for a kernel compiled for N thruster slots (N >= `len()`: the slots
    /// beyond the layout have zero columns and are always allocated 0).
    ///
    /// # Panics
    /// If N < `len()` or N > `MAX_THRUSTERS` (the kernel picks N with `thruster_slots`).
    pub fn for_n<const N: usize>(&self) -> Allocator<'_, N> {
        Allocator::new(self)
    }
}

fn positive_ratio(name: &'static str, v: &[f64]) -> Result<()> {
    for &x in v {
        check(name, x, |x| x > 0.0, "every component must be finite and > 0")?;
    }
    let (lo, hi) = v.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &x| (lo.min(x), hi.max(x)));
    if hi > MAX_WEIGHT_RATIO * lo {
        return Err(HauvError::Parameter {
            name,
            value: format!("{v:?}"),
            allowed: "the largest component may be at most 1e8 times the smallest",
        });
    }
    Ok(())
}

/// An allocation spec viewed for N thruster slots (N >= its thrusters; the slots beyond them
/// have zero columns of T and zero rows of T_W^+): T and T_W^+ as fixed-size matrices, so the
/// common case (T_W^+ tau within the box) is one SIMD mat-vec for a pack of vehicles.
#[derive(Debug, Clone)]
pub struct Allocator<'a, const N: usize> {
    spec: &'a AllocationSpec,
    t: SMatrix<f64, 3, N>,
    t_pinv: SMatrix<f64, N, 3>,
    /// With four thrusters in four slots the null space of T is one line: a unit vector along
    /// it and its componentwise inverse (infinite where it is 0), for the SIMD shift along it.
    null_line: Option<(SVector<f64, N>, SVector<f64, N>)>,
}

impl<'a, const N: usize> Allocator<'a, N> {
    fn new(spec: &'a AllocationSpec) -> Self {
        assert!(spec.len() <= N && N <= MAX_THRUSTERS, "{} thrusters in {N} slots", spec.len());
        // Both are zero beyond the layout's columns (rows of T_W^+), so a padded slot adds
        // exact zeros at the end of every sum.
        let t = SMatrix::<f64, 3, N>::from_fn(|r, c| spec.columns[c][r]);
        let p = spec.exact.pseudo_inverse();
        let t_pinv = SMatrix::from_fn(|r, c| p[r][c]);
        // Three thrusters in four slots have no null line to shift along (T is invertible).
        let null_line = (N == 4 && spec.len() == 4).then(|| {
            let n = null_vector(&t);
            (n, n.map(|x| 1.0 / x))
        });
        Self { spec, t, t_pinv, null_line }
    }

    #[inline]
    pub fn matrix(&self) -> &SMatrix<f64, 3, N> {
        &self.t
    }

    #[inline]
    pub fn pseudo_inverse(&self) -> &SMatrix<f64, N, 3> {
        &self.t_pinv
    }

    /// Thruster forces for the commanded body force `tau` within the box `[lo, hi]`
    /// (one vehicle, or one per lane).
    #[inline(always)]
    pub fn allocate<T: Real>(
        &self,
        tau: &Vector3<T>,
        lo: &SVector<T, N>,
        hi: &SVector<T, N>,
        method: AllocationMethod,
    ) -> SVector<T, N> {
        let u = mat_vec(&splat_matrix(&self.t_pinv), tau);
        match method {
            AllocationMethod::Pinv => u,
            AllocationMethod::Clip => clamp_each(&u, lo, hi),
            AllocationMethod::Exact => {
                let inside = within(&u, lo, hi);
                if inside.all() {
                    return u;
                }
                let (mut u, served) = match &self.null_line {
                    Some(line) => on_null_line(&u, lo, hi, line),
                    None => (u, inside),
                };
                let mut mask = served.bitmask();
                if let (Some(facets), true) = (&self.spec.facets, mask != (1 << T::LANES) - 1) {
                    // Forces beyond reach, every lane at once (the null line serves only
                    // forces within reach, so the two never both claim a lane).
                    let (on_facet, outside) = facets.project(tau, lo, hi);
                    let outside = outside & !served;
                    for k in 0..N {
                        u[k] = on_facet[k].select(outside, u[k]);
                    }
                    mask |= outside.bitmask();
                }
                // Lanes left, one by one: forces within reach that T_W^+ tau and the null line
                // do not serve, and the cases the closed form leaves (see `facets`). Rare and
                // branchy, so scalar.
                for lane in (0..T::LANES).filter(|l| mask & (1 << l) == 0) {
                    let u_i = self.solve_lane(
                        [tau.x.extract(lane), tau.y.extract(lane), tau.z.extract(lane)],
                        |i| lo[i].extract(lane),
                        |i| hi[i].extract(lane),
                    );
                    for k in 0..N {
                        u[k].replace(lane, u_i[k]);
                    }
                }
                u
            }
        }
    }

    fn solve_lane(&self, tau: [f64; 3], lo: impl Fn(usize) -> f64, hi: impl Fn(usize) -> f64) -> [f64; N] {
        if tau.iter().any(|x| x.is_nan()) {
            // A controller that returns NaN has failed; let the plant show it (the run is
            // then reported as diverged) rather than hide it behind some thrust.
            return [f64::NAN; N];
        }
        // Infinite commands ask for the most the thrusters can give in that direction.
        let tau = tau.map(|x| x.clamp(-f64::MAX, f64::MAX));
        let mut l = [0.0; MAX_THRUSTERS];
        let mut h = [0.0; MAX_THRUSTERS];
        for i in 0..N {
            (l[i], h[i]) = (lo(i), hi(i));
        }
        let u = self.spec.exact.solve(&tau, &l, &h);
        std::array::from_fn(|i| u[i])
    }
}

/// Lanes whose `u` lies within `[lo, hi]` (NaN is outside).
#[inline(always)]
fn within<T: Real, const N: usize>(u: &SVector<T, N>, lo: &SVector<T, N>, hi: &SVector<T, N>) -> T::SimdBool {
    let mut ok = u[0].simd_ge(lo[0]) & u[0].simd_le(hi[0]);
    for i in 1..N {
        ok = ok & u[i].simd_ge(lo[i]) & u[i].simd_le(hi[i]);
    }
    ok
}

/// With a one-dimensional null space every U with `T U = T u0` is `u0 + t n`. `U^T W U`
/// along that line is least at t = 0 (u0 = T_W^+ tau is W-orthogonal to the null space), so
/// the cheapest U within the box is at the t of the feasible interval closest to 0: the
/// exact answer whenever that interval is not empty. Returns it and where it was not.
#[inline(always)]
fn on_null_line<T: Real, const N: usize>(
    u0: &SVector<T, N>,
    lo: &SVector<T, N>,
    hi: &SVector<T, N>,
    (null, null_inv): &(SVector<f64, N>, SVector<f64, N>),
) -> (SVector<T, N>, T::SimdBool) {
    let (mut t_lo, mut t_hi) = (T::splat(f64::NEG_INFINITY), T::splat(f64::INFINITY));
    let mut feasible = T::zero().simd_le(T::zero()); // true in every lane
    for i in 0..N {
        let inv = null_inv[i];
        if !inv.is_finite() {
            // This thruster does not move along the null line.
            feasible = feasible & u0[i].simd_ge(lo[i]) & u0[i].simd_le(hi[i]);
            continue;
        }
        let inv = T::splat(inv);
        let (a, b) = ((lo[i] - u0[i]) * inv, (hi[i] - u0[i]) * inv);
        t_lo = t_lo.simd_max(a.simd_min(b));
        t_hi = t_hi.simd_min(a.simd_max(b));
    }
    feasible = feasible & t_lo.simd_le(t_hi);
    let t = T::zero().simd_max(t_lo).simd_min(t_hi);
    // The clamp only removes rounding at an active limit; it never moves U further.
    let u = clamp_each(&(u0 + splat_matrix::<T, N, 1>(null) * t), lo, hi);
    (u, feasible)
}

/// A unit vector spanning the null space of a 3x4 matrix of rank 3: the generalised cross
/// product of its rows (signed 3x3 minors). For the paper's layout it is (1, 1, 1, 1) / 2.
fn null_vector<const N: usize>(t: &SMatrix<f64, 3, N>) -> SVector<f64, N> {
    let mut n = SVector::<f64, N>::zeros();
    for skip in 0..N {
        let mut m = nalgebra::Matrix3::zeros();
        for (j, col) in (0..N).filter(|&j| j != skip).enumerate().take(3) {
            m.set_column(j, &t.column(col));
        }
        n[skip] = if skip % 2 == 0 { 1.0 } else { -1.0 } * m.determinant();
    }
    n / n.norm()
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::Vector4;

    fn paper(weights: Option<&[f64]>) -> AllocationSpec {
        AllocationSpec::new(&ThrusterLayout::paper(), AllocationMethod::Exact, weights, None).unwrap()
    }

    fn box4(l: f64) -> (Vector4<f64>, Vector4<f64>) {
        (Vector4::repeat(-l), Vector4::repeat(l))
    }

    #[test]
    fn pseudo_inverse_is_a_right_inverse_and_least_cost() {
        for w in [None, Some(&[1.0, 2.0, 0.5, 3.0][..])] {
            let spec = paper(w);
            let a = spec.for_n::<4>();
            assert_relative_eq!(
                a.matrix() * a.pseudo_inverse(),
                nalgebra::Matrix3::identity(),
                epsilon = 1e-12
            );
            // Eq. 66: W U = T^T lambda, so W U is orthogonal to the null vector (1, 1, 1, 1).
            let u = a.pseudo_inverse() * Vector3::new(30.0, -20.0, 5.0);
            let wu: f64 = (0..4).map(|i| spec.weights()[i] * u[i]).sum();
            assert!(wu.abs() < 1e-10);
        }
    }

    #[test]
    fn null_vector_spans_the_null_space() {
        let t = ThrusterLayout::paper().matrix::<4>();
        let n = null_vector(&t);
        assert_relative_eq!(t * n, Vector3::zeros(), epsilon = 1e-15);
        assert_relative_eq!(n.abs(), Vector4::repeat(0.5), epsilon = 1e-15);
    }

    #[test]
    fn exact_keeps_force_where_clip_bends_it() {
        // pinv gives zero-sum thrusts. (120, -40, -40, -40) exceeds the limit on thruster 1,
        // yet the same force comes from (100, -60, -60, -60), one step along the null space.
        let spec = paper(None);
        let a = spec.for_n::<4>();
        let (lo, hi) = box4(100.0);
        let tau = a.matrix() * Vector4::new(120.0, -40.0, -40.0, -40.0);
        let u_clip = a.allocate(&tau, &lo, &hi, AllocationMethod::Clip);
        let u_exact = a.allocate(&tau, &lo, &hi, AllocationMethod::Exact);
        let u_pinv = a.allocate(&tau, &lo, &hi, AllocationMethod::Pinv);
        assert!(u_pinv.amax() > 100.0, "the case must saturate pinv: {u_pinv}");
        assert_relative_eq!(u_exact, Vector4::new(100.0, -60.0, -60.0, -60.0), epsilon = 1e-9);
        assert!((a.matrix() * u_clip - tau).norm() > 1.0);
    }

    #[test]
    fn bad_weights_and_priorities_name_themselves() {
        let lay = ThrusterLayout::paper();
        let err = |w: Option<&[f64]>, q: Option<[f64; 3]>| {
            AllocationSpec::new(&lay, AllocationMethod::Exact, w, q).unwrap_err().to_string()
        };
        assert!(err(Some(&[1.0, 1.0, 1.0]), None).starts_with("weights must have shape"));
        assert!(err(Some(&[1.0, 0.0, 1.0, 1.0]), None).starts_with("weights"));
        assert!(err(Some(&[1.0, 1e9, 1.0, 1.0]), None).contains("1e8"));
        assert!(err(None, Some([1.0, -1.0, 1.0])).starts_with("priority"));
        assert!(err(None, Some([1.0, f64::NAN, 1.0])).starts_with("priority"));
    }
}
