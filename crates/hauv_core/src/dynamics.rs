//! The 3-DOF plant in the horizontal plane with ocean current
//! (paper Eqs. 5-7 and 28-32; docs/model.md §3).

use crate::error::{HauvError, Result};
use crate::kinematics::Heading;
use crate::lanes::{copy_lanes, gather, mat_vec, Real};
use crate::params::VehicleParams;
use nalgebra::{Matrix3, SymmetricEigen, Vector2, Vector3, Vector6};

/// A vehicle: its parameters plus what is constant about them (M and M^-1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Vehicle {
    pub params: VehicleParams,
    /// The equations on f64, holding M and M^-1.
    plant: Plant<f64>,
}

/// The plant's equations over a lane type T (one vehicle, or one per SIMD lane): the
/// parameters the hot path needs, with M and M^-1 precomputed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plant<T> {
    m: T,
    x_g: T,
    y_g: T,
    x_udot: T,
    y_vdot: T,
    x_u: T,
    y_v: T,
    n_r: T,
    x_uu: T,
    y_vv: T,
    n_rr: T,
    pub mass: Matrix3<T>,
    pub mass_inv: Matrix3<T>,
}

impl<T: Real> Plant<T> {
    /// Lane i from `vehicles[i % vehicles.len()]` (one vehicle is broadcast to every lane).
    pub fn gather(vehicles: &[&Vehicle]) -> Self {
        let n = vehicles.len();
        let f = |get: &dyn Fn(&Plant<f64>) -> f64| {
            if n == 1 {
                T::splat(get(&vehicles[0].plant))
            } else {
                gather::<T>(|i| get(&vehicles[i % n].plant))
            }
        };
        Self {
            m: f(&|p| p.m),
            x_g: f(&|p| p.x_g),
            y_g: f(&|p| p.y_g),
            x_udot: f(&|p| p.x_udot),
            y_vdot: f(&|p| p.y_vdot),
            x_u: f(&|p| p.x_u),
            y_v: f(&|p| p.y_v),
            n_r: f(&|p| p.n_r),
            x_uu: f(&|p| p.x_uu),
            y_vv: f(&|p| p.y_vv),
            n_rr: f(&|p| p.n_rr),
            mass: Matrix3::from_fn(|r, c| f(&|p| p.mass[(r, c)])),
            mass_inv: Matrix3::from_fn(|r, c| f(&|p| p.mass_inv[(r, c)])),
        }
    }

    /// Lane `i` becomes lane `j` of `from`: its vehicle's parameters (a vehicle started
    /// again in place). Every field is named, so a new one cannot be left out.
    pub fn copy_lane(&mut self, i: usize, from: &Self, j: usize) {
        let Self { m, x_g, y_g, x_udot, y_vdot, x_u, y_v, n_r, x_uu, y_vv, n_rr, mass, mass_inv } = self;
        let f = from;
        copy_lanes([m, x_g, y_g, x_udot, y_vdot, x_u, y_v, n_r, x_uu, y_vv, n_rr],
                   [&f.m, &f.x_g, &f.y_g, &f.x_udot, &f.y_vdot, &f.x_u, &f.y_v, &f.n_r, &f.x_uu, &f.y_vv, &f.n_rr], i, j);
        copy_lanes(mass.iter_mut(), f.mass.iter(), i, j);
        copy_lanes(mass_inv.iter_mut(), f.mass_inv.iter(), i, j);
    }

    /// `C_RB(nu) w` (paper Eq. 6, first matrix), written out: the matrix is mostly zeros.
    #[inline(always)]
    pub fn coriolis_rigid_body_times(&self, nu: &Vector3<T>, w: &Vector3<T>) -> Vector3<T> {
        let a = self.m * (self.x_g * nu.z + nu.y);
        let b = self.m * (self.y_g * nu.z - nu.x);
        Vector3::new(-a * w.z, -b * w.z, a * w.x + b * w.y)
    }

    /// `(C_A(nu_r) + D(nu_r)) w` (paper Eqs. 6-7 at the relative velocity; docs/model.md §10 reading 1).
    #[inline(always)]
    pub fn added_mass_and_damping_times(&self, nu_r: &Vector3<T>, w: &Vector3<T>) -> Vector3<T> {
        let a = self.y_vdot * nu_r.y;
        let b = -self.x_udot * nu_r.x;
        let du = -self.x_u - self.x_uu * nu_r.x.simd_abs();
        let dv = -self.y_v - self.y_vv * nu_r.y.simd_abs();
        let dr = -self.n_r - self.n_rr * nu_r.z.simd_abs();
        Vector3::new(a * w.z + du * w.x, b * w.z + dv * w.y, -a * w.x - b * w.y + dr * w.z)
    }

    /// Time derivative of the state `[x, y, psi, u, v, r]` under the delivered body force
    /// `tau` and the earth-fixed current `vc_ef = [vx, vy]` (paper Eq. 32):
    /// `eta_dot = R(psi) nu`, `M nu_dot = tau - C_RB(nu) nu - C_A(nu_r) nu_r - D(nu_r) nu_r`.
    #[inline(always)]
    pub fn derivative(&self, state: &Vector6<T>, tau: &Vector3<T>, vc_ef: &Vector2<T>) -> Vector6<T> {
        let heading = Heading::of(state[2]);
        let nu = Vector3::new(state[3], state[4], state[5]);
        let nu_r = nu - heading.to_body(&Vector3::new(vc_ef.x, vc_ef.y, T::zero()));
        let eta_dot = heading.to_earth(&nu);
        let resisting =
            self.coriolis_rigid_body_times(&nu, &nu) + self.added_mass_and_damping_times(&nu_r, &nu_r);
        let nu_dot = mat_vec(&self.mass_inv, &(tau - resisting));
        Vector6::new(eta_dot.x, eta_dot.y, eta_dot.z, nu_dot.x, nu_dot.y, nu_dot.z)
    }
}

impl Vehicle {
    /// Validates the parameters and requires the symmetric part of M to be positive
    /// definite (paper Assumption 1). M itself is not symmetric when y_rdot != n_vdot.
    pub fn new(params: VehicleParams) -> Result<Self> {
        params.validate()?;
        let mass = mass_matrix(&params);
        let sym = (mass + mass.transpose()) * 0.5;
        let min_eigenvalue = SymmetricEigen::new(sym).eigenvalues.min();
        if min_eigenvalue.is_nan() || min_eigenvalue <= 0.0 {
            return Err(HauvError::MassMatrix { min_eigenvalue });
        }
        let mass_inv = mass.try_inverse().ok_or(HauvError::MassMatrix { min_eigenvalue })?;
        params.check_signs()?;
        let p = &params;
        let plant = Plant {
            m: p.m,
            x_g: p.x_g,
            y_g: p.y_g,
            x_udot: p.x_udot,
            y_vdot: p.y_vdot,
            x_u: p.x_u,
            y_v: p.y_v,
            n_r: p.n_r,
            x_uu: p.x_uu,
            y_vv: p.y_vv,
            n_rr: p.n_rr,
            mass,
            mass_inv,
        };
        Ok(Self { params, plant })
    }

    pub fn paper() -> Self {
        // The paper's values satisfy every check in `new`; this is covered by a test.
        Self::new(VehicleParams::paper()).unwrap_or_else(|_| unreachable!())
    }

    #[inline]
    pub fn mass(&self) -> &Matrix3<f64> {
        &self.plant.mass
    }

    #[inline]
    pub fn mass_inv(&self) -> &Matrix3<f64> {
        &self.plant.mass_inv
    }

    /// `C_RB(nu)` (paper Eq. 6, first matrix).
    #[inline]
    pub fn coriolis_rigid_body(&self, nu: &Vector3<f64>) -> Matrix3<f64> {
        let p = &self.params;
        let a = p.m * (p.x_g * nu.z + nu.y);
        let b = p.m * (p.y_g * nu.z - nu.x);
        Matrix3::new(0.0, 0.0, -a, 0.0, 0.0, -b, a, b, 0.0)
    }

    /// `C_A(nu_r)` (paper Eq. 6, second matrix, evaluated at the relative velocity).
    #[inline]
    pub fn coriolis_added_mass(&self, nu_r: &Vector3<f64>) -> Matrix3<f64> {
        let p = &self.params;
        let a = p.y_vdot * nu_r.y;
        let b = -p.x_udot * nu_r.x;
        Matrix3::new(0.0, 0.0, a, 0.0, 0.0, b, -a, -b, 0.0)
    }

    /// `D(nu_r)`, linear plus quadratic damping (paper Eq. 7 with docs/model.md §10 reading 1).
    #[inline]
    pub fn damping(&self, nu_r: &Vector3<f64>) -> Matrix3<f64> {
        let p = &self.params;
        Matrix3::from_diagonal(&Vector3::new(
            -p.x_u - p.x_uu * nu_r.x.abs(),
            -p.y_v - p.y_vv * nu_r.y.abs(),
            -p.n_r - p.n_rr * nu_r.z.abs(),
        ))
    }

    /// The plant's equations on f64.
    #[inline]
    pub fn plant(&self) -> &Plant<f64> {
        &self.plant
    }

    /// Time derivative of the state (see [`Plant::derivative`]).
    #[inline]
    pub fn derivative(&self, state: &Vector6<f64>, tau: &Vector3<f64>, vc_ef: &Vector2<f64>) -> Vector6<f64> {
        self.plant.derivative(state, tau, vc_ef)
    }

    /// Kinetic energy `1/2 nu^T M nu` (with the symmetric part of M).
    pub fn kinetic_energy(&self, nu: &Vector3<f64>) -> f64 {
        0.5 * nu.dot(&(self.mass() * nu))
    }
}

/// `M = M_RB + M_A` (paper Eq. 5).
pub fn mass_matrix(p: &VehicleParams) -> Matrix3<f64> {
    Matrix3::new(
        p.m - p.x_udot,
        0.0,
        -p.m * p.y_g,
        0.0,
        p.m - p.y_vdot,
        p.m * p.x_g - p.y_rdot,
        -p.m * p.y_g,
        p.m * p.x_g - p.n_vdot,
        p.izz - p.n_rdot,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrator::rk4_step;
    use crate::kinematics::current_in_body;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    fn offset_cg() -> Vehicle {
        let mut p = VehicleParams::paper();
        p.x_g = 0.05;
        p.y_g = -0.03;
        Vehicle::new(p).unwrap()
    }

    fn no_damping() -> Vehicle {
        let mut p = VehicleParams::paper();
        p.x_u = 0.0;
        p.y_v = 0.0;
        p.n_r = 0.0;
        p.x_uu = 0.0;
        p.y_vv = 0.0;
        p.n_rr = 0.0;
        // Offset the centre of gravity so the rigid-body Coriolis terms in x_g, y_g are exercised.
        p.x_g = 0.05;
        p.y_g = -0.03;
        Vehicle::new(p).unwrap()
    }

    #[test]
    fn mass_matrix_by_hand() {
        let m = Vehicle::paper();
        let expect = Matrix3::new(109.0, 0.0, 0.0, 0.0, 110.0, -1.93, 0.0, -1.93, 26.5);
        assert_relative_eq!(*m.mass(), expect, epsilon = 1e-12);
        assert_relative_eq!(m.mass() * m.mass_inv(), Matrix3::identity(), epsilon = 1e-12);
    }

    #[test]
    fn derivative_at_hand_computed_state() {
        // psi = 0, current zero: nu_r = nu = (0.1, -0.2, 0.3).
        let veh = Vehicle::paper();
        let s = Vector6::new(1.0, 2.0, 0.0, 0.1, -0.2, 0.3);
        let tau = Vector3::new(10.0, -5.0, 2.0);
        let d = veh.derivative(&s, &tau, &Vector2::zeros());
        // C_RB nu: a = m v = -16, b = -m u = -8 -> [-a r, -b r, a u + b v] = [4.8, 2.4, -1.6 + 1.6].
        // C_A nu_r: a' = y_vdot v = 6, b' = -x_udot u = 2.9 -> [a' r, b' r, -a' u - b' v] = [1.8, 0.87, -0.6 + 0.58].
        // D nu_r: [(72 + 227.18*0.1)*0.1, (77 + 405.41*0.2)*(-0.2), (30 + 12.937*0.3)*0.3].
        let f = Vector3::new(
            4.8 + 1.8 + (72.0 + 22.718) * 0.1,
            2.4 + 0.87 + (77.0 + 81.082) * -0.2,
            0.0 + -0.02 + (30.0 + 3.8811) * 0.3,
        );
        let nu_dot = veh.mass().try_inverse().unwrap() * (tau - f);
        let expect = Vector6::new(0.1, -0.2, 0.3, nu_dot.x, nu_dot.y, nu_dot.z);
        assert_relative_eq!(d, expect, epsilon = 1e-12);
    }

    #[test]
    fn current_enters_only_through_relative_velocity() {
        // A vehicle drifting with the current feels no hydrodynamic force.
        let veh = Vehicle::paper();
        let psi = 0.4;
        let vc = Vector2::new(0.3, -0.2);
        let nu_c = current_in_body(psi, &vc);
        let s = Vector6::new(0.0, 0.0, psi, nu_c.x, nu_c.y, 0.0);
        let d = veh.derivative(&s, &Vector3::zeros(), &vc);
        // With r = 0, C_RB(nu) nu = 0 too, so nothing accelerates the vehicle.
        assert_relative_eq!(Vector3::new(d[3], d[4], d[5]), Vector3::zeros(), epsilon = 1e-13);
        assert_relative_eq!(Vector2::new(d[0], d[1]), vc, epsilon = 1e-15);
    }

    #[test]
    fn rejects_mass_matrix_not_positive_definite() {
        let mut p = VehicleParams::paper();
        p.x_udot = 200.0; // m - x_udot < 0
        assert!(matches!(Vehicle::new(p), Err(HauvError::MassMatrix { .. })));
    }

    proptest! {
        /// The written-out products equal the matrices of Eqs. 6-7.
        #[test]
        fn component_forms_equal_the_matrices(u in -2.0..2.0f64, v in -2.0..2.0f64, r in -2.0..2.0f64,
                                              a in -2.0..2.0f64, b in -2.0..2.0f64, c in -2.0..2.0f64) {
            let veh = offset_cg();
            let nu = Vector3::new(u, v, r);
            let w = Vector3::new(a, b, c);
            let p = veh.plant();
            prop_assert!((p.coriolis_rigid_body_times(&nu, &w) - veh.coriolis_rigid_body(&nu) * w).norm() < 1e-12);
            let m = veh.coriolis_added_mass(&nu) + veh.damping(&nu);
            prop_assert!((p.added_mass_and_damping_times(&nu, &w) - m * w).norm() < 1e-12);
        }

        /// Coriolis does no work: C_RB(nu) and C_A(nu_r) are skew-symmetric.
        #[test]
        fn coriolis_is_skew(u in -2.0..2.0f64, v in -2.0..2.0f64, r in -2.0..2.0f64) {
            let veh = no_damping();
            let nu = Vector3::new(u, v, r);
            let c = veh.coriolis_rigid_body(&nu) + veh.coriolis_added_mass(&nu);
            prop_assert!((c + c.transpose()).norm() < 1e-12);
            prop_assert!(nu.dot(&(c * nu)).abs() < 1e-12);
        }

        /// With no damping and no current, kinetic energy changes only by the work of tau:
        /// E(T) - E(0) = integral of nu . tau (M's off-diagonal terms are symmetric here
        /// because y_rdot = n_vdot).
        #[test]
        fn energy_balance(u in -1.0..1.0f64, v in -1.0..1.0f64, r in -1.0..1.0f64,
                          tx in -50.0..50.0f64, ty in -50.0..50.0f64, tn in -10.0..10.0f64) {
            let veh = no_damping();
            let tau = Vector3::new(tx, ty, tn);
            let mut s = Vector6::new(0.0, 0.0, 0.3, u, v, r);
            let dt = 1e-3;
            let mut work = 0.0;
            let nu_of = |s: &Vector6<f64>| Vector3::new(s[3], s[4], s[5]);
            let e0 = veh.kinetic_energy(&nu_of(&s));
            for _ in 0..500 {
                let p0 = nu_of(&s).dot(&tau);
                let f = |x: &Vector6<f64>| veh.derivative(x, &tau, &Vector2::zeros());
                let pm = nu_of(&rk4_step(&s, dt / 2.0, &f)).dot(&tau);
                s = rk4_step(&s, dt, &f);
                let p1 = nu_of(&s).dot(&tau);
                work += dt / 6.0 * (p0 + 4.0 * pm + p1); // Simpson's rule
            }
            let e1 = veh.kinetic_energy(&nu_of(&s));
            prop_assert!(((e1 - e0) - work).abs() < 1e-6 * (1.0 + work.abs()),
                "dE = {}, work = {}", e1 - e0, work);
        }
    }
}
