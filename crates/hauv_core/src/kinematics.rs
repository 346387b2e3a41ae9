//! Frames and angles (MODEL.md "State and frames", paper Eqs. 1-3).

use nalgebra::{Matrix3, Vector2, Vector3};
use std::f64::consts::PI;

/// `R(psi)`: body-fixed to earth-fixed rotation in the horizontal plane (paper Eq. 2).
#[inline]
pub fn rotation(psi: f64) -> Matrix3<f64> {
    let (s, c) = psi.sin_cos();
    rotation_sc(s, c)
}

/// `R(psi)` from `(sin psi, cos psi)`: the hot path takes one `sin_cos` per evaluation.
#[inline]
pub fn rotation_sc(s: f64, c: f64) -> Matrix3<f64> {
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// `S(r)`: the skew matrix with `d/dt R(psi) = R(psi) S(r)`.
#[inline]
pub fn skew_yaw(r: f64) -> Matrix3<f64> {
    Matrix3::new(0.0, -r, 0.0, r, 0.0, 0.0, 0.0, 0.0, 0.0)
}

/// An angle wrapped to [-pi, pi) (MODEL.md: heading errors are wrapped).
#[inline]
pub fn wrap_angle(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(2.0 * PI) - PI;
    // rem_euclid can round up to exactly 2 pi for tiny negative inputs.
    if w >= PI {
        w - 2.0 * PI
    } else {
        w
    }
}

/// Earth-fixed current `[vx, vy]` expressed in the body frame as `nu_c = R^T [vx, vy, 0]`
/// (paper Eqs. 26-27).
#[inline]
pub fn current_in_body(psi: f64, vc_ef: &Vector2<f64>) -> Vector3<f64> {
    let (s, c) = psi.sin_cos();
    current_in_body_sc(s, c, vc_ef)
}

/// `current_in_body` from `(sin psi, cos psi)`.
#[inline]
pub fn current_in_body_sc(s: f64, c: f64, vc_ef: &Vector2<f64>) -> Vector3<f64> {
    Vector3::new(c * vc_ef.x + s * vc_ef.y, -s * vc_ef.x + c * vc_ef.y, 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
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
        assert!(wrap_angle(-1e-18) < PI);
    }

    #[test]
    fn current_in_body_is_rotation_transpose() {
        let vc = Vector2::new(0.25, 0.433);
        let psi = 1.1;
        let expect = rotation(psi).transpose() * Vector3::new(vc.x, vc.y, 0.0);
        assert_relative_eq!(current_in_body(psi, &vc), expect, epsilon = 1e-15);
    }
}
