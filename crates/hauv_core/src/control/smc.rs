//! Sliding-mode station keeping with a boundary layer (paper Eqs. 37-47), in the body-frame
//! form of docs/model.md §7.

use super::law::{Bounds, Described, LawInfo, Param, Value, Values};
use super::{tracking_error, ControlStep, Controller, MAX_BANDWIDTH, MAX_GAIN, MIN_LAYER};
use crate::dynamics::{Plant, Vehicle};
use crate::error::Result;
use crate::kinematics::{yaw_cross, Heading};
use crate::lanes::{clamp_each, mat_vec, splat_matrix, Real};
use nalgebra::{Vector2, Vector3, Vector6};

pub use super::SATURATED_RTOL;

/// Lambda, the sliding surface's slope per axis, as every sliding-mode law here declares it.
pub(crate) const LAMBDA: Param = Param::axes(
    "lam",
    [7.0, 7.0, 10.0],
    Bounds::open_closed(0.0, MAX_BANDWIDTH),
    "1/s, 1/s, 1/s",
    "Lambda, the slope of the sliding surface s = e_dot + Lambda e per axis (paper Table 1: 7, 7, 10)",
    "every component of Lambda must be in (0, 1e6] 1/s",
);

/// Whether a sliding-mode law uses the measured current.
pub(crate) const FEEDFORWARD: Param = Param::flag(
    "current_feedforward",
    true,
    "no-feedforward",
    "use the measured current as the disturbance estimate; off, the law assumes still water (the paper's experiment)",
);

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
    /// The integral sliding surface `s = e_dot + 2 Lambda e + Lambda^2 z`, `z = int e dt`,
    /// which removes the steady offset an unmeasured, slowly varying current leaves
    /// (docs/model.md §7). Off: the paper's `s = e_dot + Lambda e`.
    pub offset_free: bool,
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

impl Described for SlidingMode {
    const INFO: &'static LawInfo = &LawInfo {
        kind: "sliding_mode",
        name: "SlidingMode",
        short: "smc",
        doc: "Sliding-mode station keeping with a boundary layer (paper Eq. 46, body-frame form):\n\n\
              tau = M^ nu_ref_dot + C_RB^(nu) nu_ref + C_A^(nu_r^) nu_ref_r + D^(nu_r^) nu_ref_r + R^T beta sat(s / phi),\n\
              s = e_dot + Lambda e. With `current_feedforward=False` the controller assumes still water.",
        params: &[
            LAMBDA,
            Param::axes(
                "beta",
                [0.5, 0.5, 0.5],
                Bounds::closed(0.0, MAX_GAIN),
                "N, N, N m",
                "beta, the robust (switching) gain per axis (paper Table 1 'K': 0.5)",
                "every component of beta must be in [0, 1e9]",
            ),
            Param::axes(
                "phi",
                [0.1, 0.1, 0.1],
                Bounds::closed(MIN_LAYER, f64::MAX),
                "m/s, m/s, rad/s",
                "phi, the boundary-layer width on the sliding variable s per axis",
                "every boundary-layer width must be finite and >= 1e-9",
            ),
            FEEDFORWARD,
            Param::flag(
                "offset_free",
                false,
                "offset-free",
                "the integral sliding surface s = e_dot + 2 Lambda e + Lambda^2 z, z = int e dt, which removes \
                 the steady offset an unmeasured current leaves",
            ),
        ],
    };

    fn from_values(v: &Values) -> Result<Self> {
        Ok(Self {
            lam: v.axes("lam").into(),
            beta: v.axes("beta").into(),
            phi: v.axes("phi").into(),
            current_feedforward: v.flag("current_feedforward"),
            offset_free: v.flag("offset_free"),
        })
    }
}

impl SlidingMode {
    /// The paper's law with these gains, each checked against its declared range.
    pub fn new(lam: [f64; 3], beta: [f64; 3], phi: [f64; 3], current_feedforward: bool) -> Result<Self> {
        let given = |p: &Param| match p.name {
            "lam" => Some(Value::Axes(lam)),
            "beta" => Some(Value::Axes(beta)),
            "phi" => Some(Value::Axes(phi)),
            "current_feedforward" => Some(Value::Flag(current_feedforward)),
            _ => None,
        };
        Self::from_values(&Values::new(Self::INFO, given)?)
    }

    /// The same law with the integral sliding surface on or off.
    pub fn with_offset_free(self, offset_free: bool) -> Self {
        Self { offset_free, ..self }
    }

    /// The paper's gains on the paper's vehicle, with current feed-forward.
    pub fn paper() -> Self {
        Self {
            lam: Vector3::new(7.0, 7.0, 10.0),
            beta: Vector3::repeat(0.5),
            phi: Vector3::repeat(0.1),
            current_feedforward: true,
            offset_free: false,
        }
    }

    /// `s`, `nu_ref = R^T eta_r_dot` and `nu_ref_dot = R^T eta_r_ddot - S(r) nu_ref` for a
    /// constant target, with `eta_r_dot = Lambda e`, `eta_r_ddot = Lambda e_dot`, or with the
    /// offset-free surface `eta_r_dot = 2 Lambda e + Lambda^2 z`, `eta_r_ddot = 2 Lambda e_dot
    /// + Lambda^2 e` (z, the integral of e, is ignored by the paper's surface).
    #[inline(always)]
    pub fn sliding_state<T: Real>(
        &self,
        state: &Vector6<T>,
        target: &Vector3<T>,
        z: &Vector3<T>,
    ) -> SlidingState<T> {
        let (e, e_dot, heading) = tracking_error(state, target);
        let lam: Vector3<T> = splat_matrix(&self.lam);
        let (eta_r_dot, eta_r_ddot) = if self.offset_free {
            // On s = 0 each axis obeys z'' + 2 Lambda z' + Lambda^2 z = 0 (z' = e): both
            // poles at -Lambda, and at rest e = 0 whatever constant force z balances.
            let lam2 = lam.component_mul(&lam);
            let (le, le_dot) = (lam.component_mul(&e), lam.component_mul(&e_dot));
            ((le + le) + lam2.component_mul(z), (le_dot + le_dot) + lam2.component_mul(&e))
        } else {
            (lam.component_mul(&e), lam.component_mul(&e_dot))
        };
        let nu_ref = heading.to_body(&eta_r_dot);
        let nu_ref_dot = heading.to_body(&eta_r_ddot) - yaw_cross(state[5], &nu_ref);
        SlidingState { s: e_dot + eta_r_dot, heading, nu_ref, nu_ref_dot }
    }

    /// The Lyapunov function of the proof, `V = 1/2 s^T M_E s = 1/2 sigma^T M sigma` with
    /// `sigma = R^T s = nu_ref - nu` (Eq. 48), using `model`'s M; `z` is the offset-free
    /// law's integral (ignored otherwise).
    pub fn lyapunov(
        &self,
        model: &Vehicle,
        state: &Vector6<f64>,
        target: &Vector3<f64>,
        z: &Vector3<f64>,
    ) -> f64 {
        let ss = self.sliding_state(state, target, z);
        let nu = Vector3::new(state[3], state[4], state[5]);
        model.kinetic_energy(&(ss.nu_ref - nu))
    }

    /// `V_dot` of [`Self::lyapunov`] on the true plant: `V = 1/2 sigma^T M sigma` with the
    /// plant's M, differentiated along the plant's motion under this law's force on `model`
    /// (the controller's nominal vehicle). With the current `vc_ef` (seen by the law only with
    /// feed-forward) and z stepped as `z_dot = e`. Exact, not a finite difference:
    /// `sigma_dot = nu_ref_dot - nu_dot`, and `V_dot = sigma^T M_sym sigma_dot`, which holds
    /// for a non-symmetric M too (only M's symmetric part is seen by a quadratic form).
    /// The switching-gain design (Python `hauv.design`) searches this for counterexamples.
    pub fn lyapunov_rate(
        &self,
        model: &Vehicle,
        plant: &Vehicle,
        state: &Vector6<f64>,
        target: &Vector3<f64>,
        vc_ef: &Vector2<f64>,
        z: &Vector3<f64>,
    ) -> f64 {
        let tau = self.force(model.plant(), z, state, target, vc_ef);
        let x_dot = plant.derivative(state, &tau, vc_ef);
        let ss = self.sliding_state(state, target, z);
        let sigma = ss.nu_ref - Vector3::new(state[3], state[4], state[5]);
        let sigma_dot = ss.nu_ref_dot - Vector3::new(x_dot[3], x_dot[4], x_dot[5]);
        let m = plant.mass();
        0.5 * (sigma.dot(&(m * sigma_dot)) + sigma_dot.dot(&(m * sigma)))
    }

    /// One step of the offset-free law's integral: `z + e dt` where `hold` is false, `z`
    /// where it is true (a step whose force the thrusters could not deliver: conditional
    /// integration, so z cannot wind up against the limits). The paper's law keeps z = 0.
    #[inline(always)]
    pub fn integrate<T: Real>(
        &self,
        z: &Vector3<T>,
        state: &Vector6<T>,
        target: &Vector3<T>,
        dt: f64,
        hold: T::SimdBool,
    ) -> Vector3<T> {
        if !self.offset_free {
            return *z;
        }
        let (e, _, _) = tracking_error(state, target);
        let dt = T::splat(dt);
        let step = |i: usize| z[i].select(hold, z[i] + e[i] * dt);
        Vector3::new(step(0), step(1), step(2))
    }
}

/// Everything of Eq. 46 but its switching term: the nominal model's force along the
/// reference motion that `ss` defines, `M^ nu_ref_dot + C_RB^(nu) nu_ref + C_A^(nu_r^)
/// nu_ref_r + D^(nu_r^) nu_ref_r`, with the current estimate (`feedforward`) or still water.
/// Every sliding-mode law here adds its own switching term to it.
#[inline(always)]
pub fn model_force<T: Real>(
    m: &Plant<T>,
    ss: &SlidingState<T>,
    state: &Vector6<T>,
    vc_ef: &Vector2<T>,
    feedforward: bool,
) -> Vector3<T> {
    let nu = Vector3::new(state[3], state[4], state[5]);
    let nu_c = if feedforward {
        ss.heading.to_body(&Vector3::new(vc_ef.x, vc_ef.y, T::zero()))
    } else {
        Vector3::zeros()
    };
    let nu_r = nu - nu_c;
    let nu_ref_r = ss.nu_ref - nu_c;
    mat_vec(&m.mass, &ss.nu_ref_dot)
        + m.coriolis_rigid_body_times(&nu, &ss.nu_ref)
        + m.added_mass_and_damping_times(&nu_r, &nu_ref_r)
}

impl Controller for SlidingMode {
    /// The integral z of the tracking error (zero, and never stepped, for the paper's law).
    type State<T: Real> = Vector3<T>;

    #[inline(always)]
    fn init<T: Real>(&self) -> Vector3<T> {
        Vector3::zeros()
    }

    #[inline(always)]
    fn update<T: Real, const N: usize>(&self, z: &mut Vector3<T>, step: &ControlStep<'_, T, N>) {
        // The paper's law never steps z: skip the saturation test its step would need.
        if self.offset_free {
            *z = self.integrate(z, step.state, step.target, step.dt, step.saturated());
        }
    }

    /// `tau = M^ nu_ref_dot + C_RB^(nu) nu_ref + C_A^(nu_r^) nu_ref_r + D^(nu_r^) nu_ref_r
    ///        + R^T beta sat(s / phi)` (Eq. 46 in the body frame; docs/model.md §10 readings 6 and 7).
    #[inline(always)]
    fn force<T: Real>(
        &self,
        m: &Plant<T>,
        z: &Vector3<T>,
        state: &Vector6<T>,
        target: &Vector3<T>,
        vc_ef: &Vector2<T>,
    ) -> Vector3<T> {
        let ss = self.sliding_state(state, target, z);
        let (one, phi, beta): (T, Vector3<T>, Vector3<T>) =
            (T::one(), splat_matrix(&self.phi), splat_matrix(&self.beta));
        let sat = clamp_each(&ss.s.component_div(&phi), &Vector3::repeat(-one), &Vector3::repeat(one));
        model_force(m, &ss, state, vc_ef, self.current_feedforward) + ss.heading.to_body(&beta.component_mul(&sat))
    }

    #[inline(always)]
    fn advance<T: Real>(
        &self,
        z: &Vector3<T>,
        state: &Vector6<T>,
        target: &Vector3<T>,
        dt: f64,
        hold: T::SimdBool,
    ) -> Vector3<T> {
        self.integrate(z, state, target, dt, hold)
    }

    const MEMORY: bool = true;

    fn memory_from(&self, integral: &Vector3<f64>) -> Vector3<f64> {
        *integral
    }

    fn memory_to(&self, z: &Vector3<f64>) -> Vector3<f64> {
        *z
    }

    fn lyapunov(&self, model: &Vehicle, z: &Vector3<f64>, state: &Vector6<f64>, target: &Vector3<f64>) -> Option<f64> {
        Some(SlidingMode::lyapunov(self, model, state, target, z))
    }

    fn lyapunov_rate(
        &self,
        model: &Vehicle,
        plant: &Vehicle,
        z: &Vector3<f64>,
        state: &Vector6<f64>,
        target: &Vector3<f64>,
        vc_ef: &Vector2<f64>,
    ) -> Option<f64> {
        Some(SlidingMode::lyapunov_rate(self, model, plant, state, target, vc_ef, z))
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
            ff in proptest::bool::ANY, offset_free in proptest::bool::ANY,
            zx in -0.5..0.5f64, zy in -0.5..0.5f64, zpsi in -0.5..0.5f64,
        ) {
            let veh = offset_cg_vehicle();
            // The offset-free law's integral z moves with the state: z_dot = e.
            let z = Vector3::new(zx, zy, zpsi);
            let mut smc = SlidingMode::paper().with_offset_free(offset_free);
            let speed = if ff { speed } else { 0.0 }; // without feed-forward the model is exact only in still water
            smc.current_feedforward = ff;
            let vc = Vector2::new(speed * dir.cos(), speed * dir.sin());
            let target = Vector3::new(0.0, 0.0, psi_d);
            let state = Vector6::new(x, y, psi, u, v, r);
            // Stay away from the heading-error wrap, where e jumps by 2 pi.
            let e_psi = crate::kinematics::wrap_angle(psi_d - psi);
            prop_assume!(e_psi.abs() < 3.0);
            let tau = smc.force(veh.plant(), &z, &state, &target, &vc);
            let xdot = veh.derivative(&state, &tau, &vc);
            let h = 1e-6;
            let zdot = if offset_free { crate::control::tracking_error(&state, &target).0 } else { Vector3::zeros() };
            let vdot_fd = (smc.lyapunov(&veh, &(state + xdot * h), &target, &(z + zdot * h))
                         - smc.lyapunov(&veh, &(state - xdot * h), &target, &(z - zdot * h))) / (2.0 * h);
            let ss = smc.sliding_state(&state, &target, &z);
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

    proptest! {
        /// `lyapunov_rate` against a central finite difference of `lyapunov` on the true
        /// plant along its own motion, for a perturbed plant whose M is not symmetric
        /// (y_rdot and n_vdot scaled apart) under the nominal law: the case the gain design
        /// needs, where the closed form of `lyapunov_decreases` no longer applies.
        #[test]
        fn lyapunov_rate_is_the_derivative_of_v(
            psi in -3.1..3.1f64, u in -1.0..1.0f64, v in -1.0..1.0f64, r in -1.0..1.0f64,
            ex in -0.5..0.5f64, ey in -0.5..0.5f64, epsi in -0.5..0.5f64,
            speed in 0.0..1.0f64, dir in -3.1..3.1f64, ff in proptest::bool::ANY,
            offset_free in proptest::bool::ANY,
            factors in proptest::collection::vec(0.65..1.35f64, crate::params::N_FACTORS),
        ) {
            let model = offset_cg_vehicle();
            let f: [f64; crate::params::N_FACTORS] = factors.try_into().unwrap();
            let plant = Vehicle::new(model.params.scaled(&f)).unwrap();
            let mut smc = SlidingMode::paper().with_offset_free(offset_free);
            smc.current_feedforward = ff;
            let vc = Vector2::new(speed * dir.cos(), speed * dir.sin());
            let state = Vector6::new(0.1, -0.2, psi, u, v, r);
            let target = Vector3::new(0.1 + ex, -0.2 + ey, psi + epsi);
            let z = Vector3::new(0.05, -0.1, 0.02);
            let tau = smc.force(model.plant(), &z, &state, &target, &vc);
            let x_dot = plant.derivative(&state, &tau, &vc);
            let z_dot = if offset_free { crate::control::tracking_error(&state, &target).0 } else { Vector3::zeros() };
            let h = 1e-6;
            let fd = (smc.lyapunov(&plant, &(state + x_dot * h), &target, &(z + z_dot * h))
                    - smc.lyapunov(&plant, &(state - x_dot * h), &target, &(z - z_dot * h))) / (2.0 * h);
            let exact = smc.lyapunov_rate(&model, &plant, &state, &target, &vc, &z);
            prop_assert!((fd - exact).abs() < 1e-5 * (1.0 + exact.abs()), "fd {} vs exact {}", fd, exact);
        }
    }

    #[test]
    fn at_the_target_at_rest_only_the_current_drag_is_commanded() {
        let smc = SlidingMode::paper();
        let vc = Vector2::new(0.3, 0.0);
        let state = Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        let tau = smc.force(Vehicle::paper().plant(), &Vector3::zeros(), &state, &Vector3::zeros(), &vc);
        // nu_r = nu_ref_r = -nu_c = (-0.3, 0, 0): the current drags the vehicle along +x with
        // (72 + 227.18 * 0.3) * 0.3 N, and D^ nu_ref_r commands exactly that against it.
        let drag = (72.0 + 227.18 * 0.3) * 0.3;
        approx::assert_relative_eq!(tau, Vector3::new(-drag, 0.0, 0.0), epsilon = 1e-9);
    }
}
