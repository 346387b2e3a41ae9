//! Four inclined horizontal thrusters (paper Eqs. 11-20; MODEL.md "Thrusters").

use crate::error::{check, positive, HauvError, Result};
use nalgebra::{Matrix3x4, Vector4};

/// Geometry and limit of the four horizontal thrusters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThrusterLayout {
    /// Inclination of each thruster from the body x axis, radians.
    pub theta: f64,
    /// Longitudinal offset of the bow and stern thrusters, m.
    pub d_f: f64,
    /// Lateral offset of the port and starboard thrusters, m.
    pub d_s: f64,
    /// Thrust limit |U_i| <= limit, N.
    pub limit: f64,
}

impl ThrusterLayout {
    /// The paper's layout: 30 deg, d_f = 0.2 m, d_s = 0.3 m (MODEL.md reading 4), +-100 N.
    pub fn paper() -> Self {
        Self { theta: 30f64.to_radians(), d_f: 0.2, d_s: 0.3, limit: 100.0 }
    }

    pub fn validate(&self) -> Result<()> {
        check("theta_deg", self.theta, |_| true, "must be finite")?;
        check("d_f", self.d_f, |v| v >= 0.0, "must be finite and >= 0")?;
        check("d_s", self.d_s, |v| v >= 0.0, "must be finite and >= 0")?;
        positive("limit", self.limit)?;
        let rank = self.matrix().rank(1e-9);
        if rank < 3 {
            return Err(HauvError::Layout { rank });
        }
        Ok(())
    }

    /// The configuration matrix T with `tau = T U` (MODEL.md; Eq. 20 as read from Eqs. 11-16).
    pub fn matrix(&self) -> Matrix3x4<f64> {
        let (s, c) = self.theta.sin_cos();
        let a = self.d_s * c + self.d_f * s;
        Matrix3x4::new(c, c, -c, -c, s, -s, s, -s, a, -a, -a, a)
    }

    /// A unit vector spanning the null space of a 3x4 matrix of rank 3: the generalised
    /// cross product of its rows (signed 3x3 minors). For every layout of this family it
    /// is (1, 1, 1, 1) / 2.
    pub fn null_vector(t: &Matrix3x4<f64>) -> Vector4<f64> {
        let minor = |skip: usize| {
            let cols: Vec<usize> = (0..4).filter(|&j| j != skip).collect();
            nalgebra::Matrix3::from_fn(|i, j| t[(i, cols[j])]).determinant()
        };
        let n = Vector4::new(minor(0), -minor(1), minor(2), -minor(3));
        n / n.norm()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn matrix_has_rank_three_and_uniform_null_space() {
        let t = ThrusterLayout::paper().matrix();
        assert_eq!(t.rank(1e-12), 3);
        let ones = Vector4::repeat(1.0);
        assert_relative_eq!(t * ones, nalgebra::Vector3::zeros(), epsilon = 1e-15);
        let n = ThrusterLayout::null_vector(&t);
        assert_relative_eq!(n.abs(), Vector4::repeat(0.5), epsilon = 1e-15);
    }

    #[test]
    fn columns_are_cross_products_of_positions_and_directions() {
        // Eqs. 11-14: thruster i at r_i pushing along f_i gives (f_x, f_y, r_x f_y - r_y f_x).
        let lay = ThrusterLayout::paper();
        let (s, c) = lay.theta.sin_cos();
        let pos = [(lay.d_f, -lay.d_s), (lay.d_f, lay.d_s), (-lay.d_f, -lay.d_s), (-lay.d_f, lay.d_s)];
        let dir = [(c, s), (c, -s), (-c, s), (-c, -s)];
        let t = lay.matrix();
        for i in 0..4 {
            let (rx, ry) = pos[i];
            let (fx, fy) = dir[i];
            assert_relative_eq!(t[(0, i)], fx);
            assert_relative_eq!(t[(1, i)], fy);
            assert_relative_eq!(t[(2, i)], rx * fy - ry * fx, epsilon = 1e-15);
        }
    }

    #[test]
    fn degenerate_layouts_are_rejected() {
        let mut lay = ThrusterLayout::paper();
        lay.theta = 0.0; // no sway force
        assert!(matches!(lay.validate(), Err(HauvError::Layout { rank: 2 })));
        let mut lay = ThrusterLayout::paper();
        lay.d_f = 0.0;
        lay.d_s = 0.0; // no yaw moment
        assert!(matches!(lay.validate(), Err(HauvError::Layout { .. })));
        let mut lay = ThrusterLayout::paper();
        lay.limit = 0.0;
        assert!(lay.validate().unwrap_err().to_string().contains("limit"));
    }
}
