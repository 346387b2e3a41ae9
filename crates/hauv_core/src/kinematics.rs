//! Frames and angles (docs/model.md §1, paper Eqs. 1-3).

use crate::lanes::{round, sin_cos, splat, Real};
use nalgebra::{Matrix3, Vector2, Vector3};
use std::f64::consts::PI;

/// `R(psi)`: body-fixed to earth-fixed rotation in the horizontal plane (paper Eq. 2).
#[inline(always)]
pub fn rotation<T: Real>(psi: T) -> Matrix3<T> {
    let (s, c) = sin_cos(psi);
    rotation_sc(s, c)
}

/// `R(psi)` from `(sin psi, cos psi)`: the hot path takes one `sin_cos` per evaluation.
#[inline(always)]
pub fn rotation_sc<T: Real>(s: T, c: T) -> Matrix3<T> {
    let (o, l) = (T::zero(), T::one());
    Matrix3::new(c, -s, o, s, c, o, o, o, l)
}

/// `R(psi)` as its sine and cosine, applied component by component: the matrix has five
/// structural zeros that a 3x3 product would multiply through.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Heading<T> {
    pub s: T,
    pub c: T,
}

impl<T: Real> Heading<T> {
    #[inline(always)]
    pub fn of(psi: T) -> Self {
        let (s, c) = sin_cos(psi);
        Self { s, c }
    }

    /// `R(psi) v`: body frame to earth frame.
    #[inline(always)]
    pub fn to_earth(&self, v: &Vector3<T>) -> Vector3<T> {
        Vector3::new(self.c * v.x - self.s * v.y, self.s * v.x + self.c * v.y, v.z)
    }

    /// `R(psi)^T v`: earth frame to body frame.
    #[inline(always)]
    pub fn to_body(&self, v: &Vector3<T>) -> Vector3<T> {
        Vector3::new(self.c * v.x + self.s * v.y, -self.s * v.x + self.c * v.y, v.z)
    }
}

/// `S(r) v`, with `S(r)` the skew matrix below, written out.
#[inline(always)]
pub fn yaw_cross<T: Real>(r: T, v: &Vector3<T>) -> Vector3<T> {
    Vector3::new(-r * v.y, r * v.x, T::zero())
}

/// `S(r)`: the skew matrix with `d/dt R(psi) = R(psi) S(r)`.
#[inline(always)]
pub fn skew_yaw<T: Real>(r: T) -> Matrix3<T> {
    let o = T::zero();
    Matrix3::new(o, -r, o, r, o, o, o, o, o)
}

/// An angle wrapped to [-pi, pi) (docs/model.md: heading errors are wrapped).
#[inline(always)]
pub fn wrap_angle<T: Real>(a: T) -> T {
    let two_pi = splat::<T>(2.0 * PI);
    let w = a - two_pi * round(a / two_pi);
    // w is in [-pi, pi] up to rounding; fold the upper end (and any hair outside) back.
    let wrapped = w.select(w.simd_lt(splat(PI)), w - two_pi);
    wrapped.select(wrapped.simd_ge(splat(-PI)), wrapped + two_pi)
}

/// Earth-fixed current `[vx, vy]` expressed in the body frame as `nu_c = R^T [vx, vy, 0]`
/// (paper Eqs. 26-27).
#[inline]
pub fn current_in_body<T: Real>(psi: T, vc_ef: &Vector2<T>) -> Vector3<T> {
    Heading::of(psi).to_body(&Vector3::new(vc_ef.x, vc_ef.y, T::zero()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lanes::{gather, Pack};
    use approx::assert_relative_eq;

    #[test]
    fn rotation_is_orthonormal_and_derivative_matches_skew() {
        let psi = 0.7;
        let r = rotation(psi);
        assert_relative_eq!(r.transpose() * r, Matrix3::identity(), epsilon = 1e-15);
        // d/dpsi R = R S(1): central finite difference.
        let h = 1e-6;
        let fd = (rotation(psi + h) - rotation(psi - h)) / (2.0 * h);
        assert_relative_eq!(fd, r * skew_yaw(1.0), epsilon = 1e-9);
    }

    #[test]
    fn wrap_angle_range_and_identity() {
        for k in -20..=20 {
            let a = 0.3 + k as f64 * 2.0 * PI;
            assert_relative_eq!(wrap_angle(a), 0.3, epsilon = 1e-12);
        }
        assert_eq!(wrap_angle(PI), -PI);
        for a in [-1e-18, PI - 1e-16, -PI, 3.0 * PI, -3.0 * PI, 1e6] {
            let w = wrap_angle(a);
            assert!((-PI..PI).contains(&w), "{a} -> {w}");
        }
    }

    #[test]
    fn wrap_angle_lanes_match_scalars() {
        let xs = [0.3, -2.9, 7.5, -1e3];
        let w = wrap_angle(gather::<Pack>(|i| xs[i]));
        for (i, &x) in xs.iter().enumerate() {
            assert_eq!(w.extract(i).to_bits(), wrap_angle(x).to_bits());
        }
    }

    #[test]
    fn current_in_body_is_rotation_transpose() {
        let vc = Vector2::new(0.25, 0.433);
        let psi = 1.1;
        let expect = rotation(psi).transpose() * Vector3::new(vc.x, vc.y, 0.0);
        assert_relative_eq!(current_in_body(psi, &vc), expect, epsilon = 1e-15);
        let h = Heading::of(psi);
        let v = Vector3::new(0.3, -0.7, 0.2);
        assert_relative_eq!(h.to_earth(&v), rotation(psi) * v, epsilon = 1e-15);
        assert_relative_eq!(yaw_cross(0.4, &v), skew_yaw(0.4) * v, epsilon = 1e-15);
    }
}
