//! Thrust allocation (paper Eqs. 61-70; MODEL.md "Allocation").
//!
//! * `Pinv`: the paper's Lagrange-multiplier solution `U = T_W^+ tau`, limits ignored.
//! * `Clip`: `T_W^+ tau`, then each thruster clipped to its limit (what the paper's hardware
//!   does). Clipping bends the delivered force away from the command.
//! * `Exact`: within the limits. `T U = tau` whenever some U within the limits achieves it,
//!   choosing the least `U^T W U` among those; otherwise the least `|T U - tau|` within the
//!   limits, ties broken by least `U^T W U`.

use crate::error::{check, finite_slice, HauvError, Result};
use crate::lanes::Real;
use crate::thrusters::ThrusterLayout;
use nalgebra::{Matrix2, Matrix3x4, Matrix4, Matrix4x3, Vector3, Vector4};
use simba::simd::SimdBool;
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

/// What is constant about allocation for one layout and weighting: T, T_W^+, the null
/// vector of T, the weights and the limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Allocator {
    t: Matrix3x4<f64>,
    t_pinv: Matrix4x3<f64>,
    null: Vector4<f64>,
    /// Componentwise 1 / null (infinite where null is 0): multiplications on the hot path.
    null_inv: Vector4<f64>,
    /// The candidate faces of the least-squares fallback, factorised once.
    faces: [Face; N_FACES],
    weights: Vector4<f64>,
    limit: f64,
}

impl Allocator {
    /// `weights` is the diagonal of W (default identity); every weight must be > 0.
    pub fn new(layout: &ThrusterLayout, weights: Option<[f64; 4]>) -> Result<Self> {
        layout.validate()?;
        let w = weights.unwrap_or([1.0; 4]);
        finite_slice("weights", &w)?;
        for v in w {
            check("weights", v, |x| x > 0.0, "every weight must be finite and > 0")?;
        }
        let weights = Vector4::from(w);
        let t = layout.matrix();
        let w_inv = Matrix4::from_diagonal(&weights.map(|x| 1.0 / x));
        // Eq. 69: T_W^+ = W^-1 T^T (T W^-1 T^T)^-1; rank 3 was checked by validate().
        let gram = (t * w_inv * t.transpose()).try_inverse().ok_or(HauvError::Layout { rank: 2 })?;
        let t_pinv = w_inv * t.transpose() * gram;
        let null = ThrusterLayout::null_vector(&t);
        Ok(Self {
            t,
            t_pinv,
            null,
            null_inv: null.map(|n| 1.0 / n),
            faces: faces(&t, layout.limit),
            weights,
            limit: layout.limit,
        })
    }

    #[inline]
    pub fn matrix(&self) -> &Matrix3x4<f64> {
        &self.t
    }

    #[inline]
    pub fn pseudo_inverse(&self) -> &Matrix4x3<f64> {
        &self.t_pinv
    }

    #[inline]
    pub fn limit(&self) -> f64 {
        self.limit
    }

    /// Thruster forces for the commanded body force `tau` (one vehicle, or one per lane).
    #[inline(always)]
    pub fn allocate<T: Real>(&self, tau: &Vector3<T>, method: AllocationMethod) -> Vector4<T> {
        let u = self.t_pinv.map(T::splat) * tau;
        let l = T::splat(self.limit);
        match method {
            AllocationMethod::Pinv => u,
            AllocationMethod::Clip => u.map(|x| x.simd_clamp(-l, l)),
            AllocationMethod::Exact => {
                let (mut u, feasible) = self.on_null_line(&u);
                let mask = feasible.bitmask();
                if !feasible.all() {
                    // Lanes that no U within the limits can serve, one by one: rare (saturated
                    // steps only) and branchy, so scalar.
                    for lane in 0..T::LANES {
                        if mask & (1 << lane) == 0 {
                            let tau_i = tau.map(|x| x.extract(lane));
                            let u_i = self.closest_cheapest(&tau_i);
                            for k in 0..4 {
                                u[k].replace(lane, u_i[k]);
                            }
                        }
                    }
                }
                u
            }
        }
    }

    /// `U^T W U`, the allocation cost of Eq. 62.
    pub fn cost(&self, u: &Vector4<f64>) -> f64 {
        u.component_mul(u).dot(&self.weights)
    }

    /// No U within the limits achieves tau. The achievable set T [-L, L]^4 is convex, so
    /// the closest achievable force p is unique; among the U that give p, take the cheapest
    /// exactly as in the feasible case.
    fn closest_cheapest(&self, tau: &Vector3<f64>) -> Vector4<f64> {
        let p = self.t * self.closest_within_limits(tau);
        self.on_null_line(&(self.t_pinv * p)).0
    }

    /// Every U with `T U = T u0` is `u0 + t n`. `U^T W U` along that line is least at t = 0
    /// (u0 = T_W^+ tau is W-orthogonal to the null space), so the cheapest U within the
    /// limits is at the t of the feasible interval closest to 0. Returns that U and whether
    /// the interval was non-empty; where it was empty (by rounding only, when u0 comes from
    /// an achievable force) the interval's midpoint stands in.
    #[inline(always)]
    fn on_null_line<T: Real>(&self, u0: &Vector4<T>) -> (Vector4<T>, T::SimdBool) {
        let l = T::splat(self.limit);
        let (mut lo, mut hi) = (T::splat(f64::NEG_INFINITY), T::splat(f64::INFINITY));
        let mut feasible = T::zero().simd_le(T::zero()); // true in every lane
        for i in 0..4 {
            let inv = self.null_inv[i];
            if !inv.is_finite() {
                // This thruster does not move along the null line.
                feasible = feasible & u0[i].simd_abs().simd_le(l);
                continue;
            }
            let inv = T::splat(inv);
            let (a, b) = ((-l - u0[i]) * inv, (l - u0[i]) * inv);
            lo = lo.simd_max(a.simd_min(b));
            hi = hi.simd_min(a.simd_max(b));
        }
        feasible = feasible & lo.simd_le(hi);
        let t = T::zero().simd_max(lo).simd_min(hi).select(feasible, (lo + hi) * T::splat(0.5));
        // The clamp only removes rounding at an active limit; it never moves U further.
        let null = self.null.map(T::splat);
        ((u0 + null * t).map(|x| x.simd_clamp(-l, l)), feasible)
    }

    /// A minimiser of `|T U - tau|` over the box |U_i| <= L when no U in the box gives tau.
    /// The minimiser then lies on the boundary of the zonotope T [-L, L]^4, whose faces are
    /// parallelograms spanned by two columns: at most two thrusters are strictly inside
    /// the limits, the others at +-L. So the patterns are enumerated: for each choice of at
    /// most two free thrusters and signs for the rest, the free ones solve an
    /// unconstrained least-squares problem (1x1 or 2x2 normal equations); the best
    /// in-box candidate wins (KKT). Written by hand because with four thrusters this is
    /// exact, allocation-free and cheap (72 tiny solves, only on saturated steps), where a
    /// general QP crate would allocate and iterate.
    fn closest_within_limits(&self, tau: &Vector3<f64>) -> Vector4<f64> {
        let l = self.limit;
        let t_tau = self.t.transpose() * tau;
        let inside = |x: f64| x.abs() <= l * (1.0 + 1e-12);
        let mut best = Vector4::zeros();
        let mut best_r = f64::INFINITY;
        for face in self.faces.iter().filter(|f| f.spans) {
            let mut u = face.u_fixed;
            // Normal equations of the free thrusters: G_FF x = (T^T tau - G u_fixed)_F.
            let ok = match face.free {
                Free::None => true,
                Free::One(j) => {
                    u[j] = (t_tau[j] - face.g_u[j]) * face.inv[(0, 0)];
                    inside(u[j])
                }
                Free::Two(i, j) => {
                    let (ri, rj) = (t_tau[i] - face.g_u[i], t_tau[j] - face.g_u[j]);
                    u[i] = face.inv[(0, 0)] * ri + face.inv[(0, 1)] * rj;
                    u[j] = face.inv[(1, 0)] * ri + face.inv[(1, 1)] * rj;
                    inside(u[i]) && inside(u[j])
                }
            };
            if !ok {
                continue;
            }
            let r = (self.t * u - tau).norm_squared();
            if r < best_r {
                best_r = r;
                best = u;
            }
        }
        best.map(|x| x.clamp(-l, l))
    }
}

/// Which thrusters are strictly inside their limits on a face.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Free {
    None,
    One(usize),
    Two(usize, usize),
}

/// One pattern of the fallback: the free thrusters, the others' forces at +-L, and what
/// every call would otherwise recompute: `G u_fixed` and the inverse of `G_FF` (G = T^T T).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Face {
    free: Free,
    u_fixed: Vector4<f64>,
    g_u: Vector4<f64>,
    inv: Matrix2<f64>,
    /// False where the free columns are parallel and span no face.
    spans: bool,
}

/// 16 corners, 4 x 8 edges and 6 x 4 faces.
const N_FACES: usize = 72;

fn faces(t: &Matrix3x4<f64>, l: f64) -> [Face; N_FACES] {
    let g = t.transpose() * t;
    let mut out = [Face {
        free: Free::None,
        u_fixed: Vector4::zeros(),
        g_u: Vector4::zeros(),
        inv: Matrix2::zeros(),
        spans: false,
    }; N_FACES];
    let mut n = 0;
    for free in 0u8..16 {
        let k = free.count_ones();
        if k > 2 {
            continue;
        }
        for signs in 0u8..(1 << (4 - k)) {
            // Thrusters outside `free` sit at +L or -L by the successive bits of `signs`.
            let mut u = Vector4::zeros();
            for (bit, i) in (0..4).filter(|i| free & (1 << i) == 0).enumerate() {
                u[i] = if signs & (1 << bit) == 0 { l } else { -l };
            }
            let lo = free.trailing_zeros() as usize;
            let hi = 7 - free.leading_zeros() as usize;
            let (free_set, inv) = match k {
                0 => (Free::None, Some(Matrix2::zeros())),
                1 => (Free::One(lo), Some(Matrix2::new(1.0 / g[(lo, lo)], 0.0, 0.0, 0.0))),
                _ => {
                    let gff = Matrix2::new(g[(lo, lo)], g[(lo, hi)], g[(hi, lo)], g[(hi, hi)]);
                    let parallel = gff.determinant().abs() <= 1e-12 * g[(lo, lo)] * g[(hi, hi)];
                    (Free::Two(lo, hi), if parallel { None } else { gff.try_inverse() })
                }
            };
            out[n] = Face {
                free: free_set,
                u_fixed: u,
                g_u: g * u,
                inv: inv.unwrap_or_else(Matrix2::zeros),
                spans: inv.is_some(),
            };
            n += 1;
        }
    }
    debug_assert_eq!(n, N_FACES);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    fn paper() -> Allocator {
        Allocator::new(&ThrusterLayout::paper(), None).unwrap()
    }

    #[test]
    fn pseudo_inverse_is_a_right_inverse() {
        for w in [None, Some([1.0, 2.0, 0.5, 3.0])] {
            let a = Allocator::new(&ThrusterLayout::paper(), w).unwrap();
            assert_relative_eq!(
                a.matrix() * a.pseudo_inverse(),
                nalgebra::Matrix3::identity(),
                epsilon = 1e-12
            );
        }
    }

    #[test]
    fn weighted_pinv_is_least_cost_by_lagrange_condition() {
        // Eq. 66: W U = T^T lambda, i.e. W U lies in the row space of T, so it is orthogonal
        // to the null vector.
        let w = [1.0, 2.0, 0.5, 3.0];
        let a = Allocator::new(&ThrusterLayout::paper(), Some(w)).unwrap();
        let u = a.allocate(&Vector3::new(30.0, -20.0, 5.0), AllocationMethod::Pinv);
        let wu = u.component_mul(&Vector4::from(w));
        assert!(wu.sum().abs() < 1e-10);
    }

    #[test]
    fn exact_keeps_force_where_clip_bends_it() {
        // pinv gives zero-sum thrusts. (120, -40, -40, -40) exceeds the limit on thruster 1,
        // yet the same force comes from (100, -60, -60, -60), one step along the null space.
        let a = paper();
        let tau = a.matrix() * Vector4::new(120.0, -40.0, -40.0, -40.0);
        let u_clip = a.allocate(&tau, AllocationMethod::Clip);
        let u_exact = a.allocate(&tau, AllocationMethod::Exact);
        let u_pinv = a.allocate(&tau, AllocationMethod::Pinv);
        assert!(u_pinv.amax() > 100.0, "the case must saturate pinv: {u_pinv}");
        assert!(u_exact.amax() <= 100.0);
        assert_relative_eq!(a.matrix() * u_exact, tau, epsilon = 1e-9);
        assert_relative_eq!(u_exact, Vector4::new(100.0, -60.0, -60.0, -60.0), epsilon = 1e-9);
        assert!((a.matrix() * u_clip - tau).norm() > 1.0);
    }

    #[test]
    fn unreachable_force_is_projected() {
        // Beyond the achievable set in pure surge: the best is every thruster at its limit
        // pushing forward, 4 L cos(theta) of surge.
        let a = paper();
        let u = a.allocate(&Vector3::new(1000.0, 0.0, 0.0), AllocationMethod::Exact);
        assert_relative_eq!(u, Vector4::new(100.0, 100.0, -100.0, -100.0), epsilon = 1e-9);
    }

    proptest! {
        #[test]
        fn exact_equals_pinv_inside_the_limits(x in -150.0..150.0f64, y in -100.0..100.0f64, n in -40.0..40.0f64) {
            let a = paper();
            let tau = Vector3::new(x, y, n);
            let u = a.allocate(&tau, AllocationMethod::Pinv);
            prop_assume!(u.amax() <= 100.0);
            prop_assert_eq!(a.allocate(&tau, AllocationMethod::Exact), u);
        }

        #[test]
        fn exact_never_exceeds_limits_and_is_optimal(x in -600.0..600.0f64, y in -400.0..400.0f64, n in -200.0..200.0f64,
                                                      probe in proptest::array::uniform4(-100.0..100.0f64)) {
            let a = paper();
            let tau = Vector3::new(x, y, n);
            let u = a.allocate(&tau, AllocationMethod::Exact);
            prop_assert!(u.amax() <= 100.0);
            // No U within the limits comes closer to tau (a random probe and the clip answer).
            let r = (a.matrix() * u - tau).norm();
            let probe = Vector4::from(probe);
            prop_assert!(r <= (a.matrix() * probe - tau).norm() + 1e-9);
            let clip = a.allocate(&tau, AllocationMethod::Clip);
            prop_assert!(r <= (a.matrix() * clip - tau).norm() + 1e-9);
            // Among the U giving the same force, none along the null line is cheaper.
            for t in [-1.0, -0.01, 0.01, 1.0] {
                let v = u + Vector4::repeat(t);
                if v.amax() <= 100.0 {
                    prop_assert!(a.cost(&u) <= a.cost(&v) + 1e-9);
                }
            }
        }
    }
}
