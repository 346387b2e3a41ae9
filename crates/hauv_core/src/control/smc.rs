//! Sliding-mode station keeping with a boundary layer (paper Eqs. 37-47), in the body-frame
//! form of docs/model.md §7.

use super::{tracking_error, Controller, MAX_BANDWIDTH, MAX_GAIN, MIN_LAYER};
use crate::dynamics::{Plant, Vehicle};
use crate::error::{check, Result};
use crate::kinematics::{yaw_cross, Heading};
use crate::lanes::Real;
use nalgebra::{Vector2, Vector3, Vector6};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlidingMode {
    /// Lambda, the sliding-surface slope per axis (paper Table 1: 7, 7, 10).
    pub lam: Vector3<f64>,
    /// beta, the robust gain per axis (paper Table 1 "K": 0.5; docs/model.md §10 reading 8).
    pub beta: Vector3<f64>,
    /// phi, the boundary-layer width per axis (docs/model.md default 0.1).
    pub phi: Vector3<f64>,
    /// Use the measured current as the disturbance estimate F^_dis; without it the
    /// controller assumes still water (the paper's experiment).
    pub current_feedforward: bool,
}

/// The sliding variables at one state: `s = e_dot + Lambda e` (Eq. 39) and the body-frame
/// reference velocity and acceleration it defines.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlidingState<T> {
    pub s: Vector3<T>,
    /// `R(psi)`.
    pub heading: Heading<T>,
    pub nu_ref: Vector3<T>,
    pub nu_ref_dot: Vector3<T>,
}

impl SlidingMode {
    pub fn new(lam: [f64; 3], beta: [f64; 3], phi: [f64; 3], current_feedforward: bool) -> Result<Self> {
        for v in lam {
            check(
                "lam",
                v,
                |x| x > 0.0 && x <= MAX_BANDWIDTH,
                "every component of Lambda must be in (0, 1e6] 1/s",
            )?;
        }
        for v in beta {
            check(
                "beta",
                v,
                |x| (0.0..=MAX_GAIN).contains(&x),
                "every component of beta must be in [0, 1e9]",
            )?;
        }
        for v in phi {
            check("phi", v, |x| x >= MIN_LAYER, "every boundary-layer width must be finite and >= 1e-9")?;
        }
        Ok(Self { lam: lam.into(), beta: beta.into(), phi: phi.into(), current_feedforward })
    }

    /// The paper's gains on the paper's vehicle, with current feed-forward.
    pub fn paper() -> Self {
        Self {
            lam: Vector3::new(7.0, 7.0, 10.0),
            beta: Vector3::repeat(0.5),
            phi: Vector3::repeat(0.1),
            current_feedforward: true,
        }
    }

    /// `s`, `nu_ref = R^T eta_r_dot` and `nu_ref_dot = R^T eta_r_ddot - S(r) nu_ref` with
    /// `eta_r_dot = Lambda e`, `eta_r_ddot = Lambda e_dot` for a constant target.
    #[inline(always)]
    pub fn sliding_state<T: Real>(&self, state: &Vector6<T>, target: &Vector3<T>) -> SlidingState<T> {
        let (e, e_dot, heading) = tracking_error(state, target);
        let lam = self.lam.map(T::splat);
        let eta_r_dot = lam.component_mul(&e);
        let nu_ref = heading.to_body(&eta_r_dot);
        let nu_ref_dot = heading.to_body(&lam.component_mul(&e_dot)) - yaw_cross(state[5], &nu_ref);
        SlidingState { s: e_dot + eta_r_dot, heading, nu_ref, nu_ref_dot }
    }

    /// The Lyapunov function of the proof, `V = 1/2 s^T M_E s = 1/2 sigma^T M sigma` with
    /// `sigma = R^T s = nu_ref - nu` (Eq. 48), using the controller's model M^.
    pub fn lyapunov(&self, model: &Vehicle, state: &Vector6<f64>, target: &Vector3<f64>) -> f64 {
        let ss = self.sliding_state(state, target);
        let nu = Vector3::new(state[3], state[4], state[5]);
        model.kinetic_energy(&(ss.nu_ref - nu))
    }
}

impl Controller for SlidingMode {
    type State<T: Real> = ();

    #[inline(always)]
    fn init<T: Real>(&self) {}

    /// `tau = M^ nu_ref_dot + C_RB^(nu) nu_ref + C_A^(nu_r^) nu_ref_r + D^(nu_r^) nu_ref_r
    ///        + R^T beta sat(s / phi)` (Eq. 46 in the body frame; docs/model.md §10 readings 6 and 7).
    #[inline(always)]
    fn force<T: Real>(
        &self,
        m: &Plant<T>,
        _memory: &(),
        state: &Vector6<T>,
        target: &Vector3<T>,
        vc_ef: &Vector2<T>,
    ) -> Vector3<T> {
        let ss = self.sliding_state(state, target);
        let nu = Vector3::new(state[3], state[4], state[5]);
        let nu_c = if self.current_feedforward {
            ss.heading.to_body(&Vector3::new(vc_ef.x, vc_ef.y, T::zero()))
        } else {
            Vector3::zeros()
        };
        let nu_r = nu - nu_c;
        let nu_ref_r = ss.nu_ref - nu_c;
        let (one, phi, beta) = (T::one(), self.phi.map(T::splat), self.beta.map(T::splat));
        let sat = ss.s.component_div(&phi).map(|x| x.simd_clamp(-one, one));
        m.mass * ss.nu_ref_dot
            + m.coriolis_rigid_body_times(&nu, &ss.nu_ref)
            + m.added_mass_and_damping_times(&nu_r, &nu_ref_r)
            + ss.heading.to_body(&beta.component_mul(&sat))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::current_in_body;
    use crate::params::VehicleParams;
    use proptest::prelude::*;

    fn offset_cg_vehicle() -> Vehicle {
        let mut p = VehicleParams::paper();
        p.x_g = 0.04;
        p.y_g = -0.02;
        Vehicle::new(p).unwrap()
    }

    proptest! {
        /// The proof's claim (docs/model.md): with the exact model and current, along the closed
        /// loop `V_dot = -sigma^T D(nu_r) sigma - s^T beta sat(s / phi) <= 0`. V_dot is taken
        /// by a central finite difference of V along the true state derivative, and checked
        /// against that closed form and its sign.
        #[test]
        fn lyapunov_decreases(
            x in -2.0..2.0f64, y in -2.0..2.0f64, psi in -3.1..3.1f64,
            u in -1.0..1.0f64, v in -1.0..1.0f64, r in -1.0..1.0f64,
            psi_d in -3.1..3.1f64, speed in 0.0..1.0f64, dir in -3.1..3.1f64,
            ff in proptest::bool::ANY,
        ) {
            let veh = offset_cg_vehicle();
            let mut smc = SlidingMode::paper();
            let speed = if ff { speed } else { 0.0 }; // without feed-forward the model is exact only in still water
            smc.current_feedforward = ff;
            let vc = Vector2::new(speed * dir.cos(), speed * dir.sin());
            let target = Vector3::new(0.0, 0.0, psi_d);
            let state = Vector6::new(x, y, psi, u, v, r);
            // Stay away from the heading-error wrap, where e jumps by 2 pi.
            let e_psi = crate::kinematics::wrap_angle(psi_d - psi);
            prop_assume!(e_psi.abs() < 3.0);
            let tau = smc.force(veh.plant(), &(), &state, &target, &vc);
            let xdot = veh.derivative(&state, &tau, &vc);
            let h = 1e-6;
            let vdot_fd = (smc.lyapunov(&veh, &(state + xdot * h), &target)
                         - smc.lyapunov(&veh, &(state - xdot * h), &target)) / (2.0 * h);
            let ss = smc.sliding_state(&state, &target);
            let nu = Vector3::new(u, v, r);
            let sigma = ss.nu_ref - nu;
            let nu_r = nu - current_in_body(psi, &vc);
            let sat = ss.s.component_div(&smc.phi).map(|q| q.clamp(-1.0, 1.0));
            let vdot = -sigma.dot(&(veh.damping(&nu_r) * sigma)) - ss.s.dot(&smc.beta.component_mul(&sat));
            let scale = 1.0 + vdot.abs();
            prop_assert!((vdot_fd - vdot).abs() < 1e-4 * scale, "fd {} vs closed form {}", vdot_fd, vdot);
            prop_assert!(vdot <= 0.0);
            prop_assert!(vdot_fd <= 1e-6 * scale);
        }
    }

    #[test]
    fn at_the_target_at_rest_only_the_current_drag_is_commanded() {
        let smc = SlidingMode::paper();
        let vc = Vector2::new(0.3, 0.0);
        let state = Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        let tau = smc.force(Vehicle::paper().plant(), &(), &state, &Vector3::zeros(), &vc);
        // nu_r = nu_ref_r = -nu_c = (-0.3, 0, 0): the current drags the vehicle along +x with
        // (72 + 227.18 * 0.3) * 0.3 N, and D^ nu_ref_r commands exactly that against it.
        let drag = (72.0 + 227.18 * 0.3) * 0.3;
        approx::assert_relative_eq!(tau, Vector3::new(-drag, 0.0, 0.0), epsilon = 1e-9);
    }
}
