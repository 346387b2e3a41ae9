//! The super-twisting algorithm (Levant 1993; Moreno & Osorio 2012): second-order sliding
//! mode on the paper's sliding surface, with a continuous control and no boundary layer.
//!
//! On `s = e_dot + Lambda e` (the paper's surface, earth frame) the law keeps the sliding
//! mode's model-based part of Eq. 46 and replaces its switching term `R^T beta sat(s / phi)`
//! by the super-twisting term, per axis:
//!
//! ```text
//! tau = M^ nu_ref_dot + C_RB^(nu) nu_ref + C_A^(nu_r^) nu_ref_r + D^(nu_r^) nu_ref_r + R^T v,
//! v   = k1 |s|^(1/2) sign(s) + w,     w_dot = k2 sign(s).
//! ```
//!
//! Why it works: with the exact model, `sigma = R^T s` obeys `M sigma_dot = -(C + D) sigma -
//! R^T v + rho`, rho the force the model misses (uncertainty, an unmeasured current). Per axis,
//! with `m` that axis's entry of M and the coupling terms counted into rho (so its rate bound
//! holds over an envelope of states), `s_dot = -(k1/m) |s|^(1/2) sign(s) - (w - rho)/m`: the
//! super-twisting form, whose integral term w learns rho. Levant's sufficient condition for
//! `s = s_dot = 0` in finite time, for `|rho_dot| <= L` (N/s; N m/s for yaw), reads in force
//! units `k2 > L` and `k1^2 >= 4 m L (k2 + L) / (k2 - L)`. The control is continuous (only
//! its derivative switches), so no boundary layer is needed; sampled at dt, s chatters within
//! O(dt^2). Unlike the first-order law, a constant or slowly varying force the model misses
//! leaves no steady offset: w converges to it.
//!
//! w is held on steps whose force the allocator could not deliver (conditional integration,
//! as the offset-free sliding mode does), so it cannot wind up at the limits the allocator
//! knows; `pinv`, which ignores them, never holds it.

use super::law::{Bounds, Described, LawInfo, Param, Values};
use super::smc::{model_force, SlidingMode, FEEDFORWARD, LAMBDA};
use super::{Controller, MAX_GAIN};
use crate::dynamics::Plant;
use crate::error::Result;
use crate::lanes::{splat_matrix, Real};
use nalgebra::{Vector2, Vector3, Vector6};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SuperTwisting {
    /// Lambda, the sliding surface's slope per axis.
    pub lam: Vector3<f64>,
    /// k1, the gain on |s|^(1/2) sign(s) per axis.
    pub k1: Vector3<f64>,
    /// k2, the integral term's rate per axis.
    pub k2: Vector3<f64>,
    /// Use the measured current (the sliding mode's feed-forward).
    pub current_feedforward: bool,
}

impl Described for SuperTwisting {
    const INFO: &'static LawInfo = &LawInfo {
        kind: "super_twisting",
        name: "SuperTwisting",
        short: "sta",
        doc: "Super-twisting (second-order) sliding mode on the paper's surface s = e_dot + Lambda e:\n\n\
              tau = M^ nu_ref_dot + C_RB^(nu) nu_ref + C_A^(nu_r^) nu_ref_r + D^(nu_r^) nu_ref_r + R^T v,\n\
              v = k1 |s|^(1/2) sign(s) + w, w_dot = k2 sign(s) (w held while the thrusters saturate).\n\n\
              The control is continuous, so no boundary layer is needed, and w removes the steady offset \
              a force the model misses would leave. Levant's sufficient condition, per axis with m its \
              entry of M and |rho_dot| <= L the rate of that force: k2 > L and \
              k1^2 >= 4 m L (k2 + L) / (k2 - L).",
        params: &[
            LAMBDA,
            Param::axes(
                "k1",
                [30.0, 30.0, 8.0],
                Bounds::closed(0.0, MAX_GAIN),
                "N/(m/s)^0.5, N/(m/s)^0.5, N m/(rad/s)^0.5",
                "k1, the gain on |s|^(1/2) sign(s) per axis",
                "every component of k1 must be in [0, 1e9]",
            ),
            Param::axes(
                "k2",
                [50.0, 50.0, 10.0],
                Bounds::closed(0.0, MAX_GAIN),
                "N/s, N/s, N m/s",
                "k2, the rate of the integral term w_dot = k2 sign(s) per axis",
                "every component of k2 must be in [0, 1e9]",
            ),
            FEEDFORWARD,
        ],
    };

    fn from_values(v: &Values) -> Result<Self> {
        Ok(Self {
            lam: v.axes("lam").into(),
            k1: v.axes("k1").into(),
            k2: v.axes("k2").into(),
            current_feedforward: v.flag("current_feedforward"),
        })
    }
}

/// `sign(x)`, 0 at 0, per lane.
#[inline(always)]
fn sign<T: Real>(x: T) -> T {
    let (zero, one) = (T::zero(), T::one());
    one.select(x.simd_gt(zero), zero) - one.select(x.simd_lt(zero), zero)
}

impl SuperTwisting {
    /// The sliding surface it shares with the paper's law.
    #[inline(always)]
    fn surface(&self) -> SlidingMode {
        SlidingMode { lam: self.lam, ..SlidingMode::paper() }
    }

    /// `s` at `state` (earth frame), as the law computes it.
    #[inline(always)]
    pub fn sliding_variable<T: Real>(&self, state: &Vector6<T>, target: &Vector3<T>) -> Vector3<T> {
        self.surface().sliding_state(state, target, &Vector3::zeros()).s
    }
}

impl Controller for SuperTwisting {
    /// w, the integral term (earth frame), from zero.
    type State<T: Real> = Vector3<T>;

    #[inline(always)]
    fn init<T: Real>(&self) -> Vector3<T> {
        Vector3::zeros()
    }

    #[inline(always)]
    fn force<T: Real>(
        &self,
        m: &Plant<T>,
        w: &Vector3<T>,
        state: &Vector6<T>,
        target: &Vector3<T>,
        vc_ef: &Vector2<T>,
    ) -> Vector3<T> {
        let ss = self.surface().sliding_state(state, target, &Vector3::zeros());
        let k1: Vector3<T> = splat_matrix(&self.k1);
        // Written out per axis, with no closure: the kernel copies compiled a closure here
        // out of line, and every lane operation in it ran as a call (disasm_hot_loop.sh).
        let s = ss.s;
        let v = Vector3::new(
            k1[0] * s[0].simd_abs().simd_sqrt() * sign(s[0]) + w[0],
            k1[1] * s[1].simd_abs().simd_sqrt() * sign(s[1]) + w[1],
            k1[2] * s[2].simd_abs().simd_sqrt() * sign(s[2]) + w[2],
        );
        model_force(m, &ss, state, vc_ef, self.current_feedforward) + ss.heading.to_body(&v)
    }

    /// `w + k2 sign(s) dt` (forward Euler over the control step), or w where `hold`.
    #[inline(always)]
    fn advance<T: Real>(
        &self,
        w: &Vector3<T>,
        state: &Vector6<T>,
        target: &Vector3<T>,
        dt: f64,
        hold: T::SimdBool,
    ) -> Vector3<T> {
        let s = self.sliding_variable(state, target);
        let (k2, dt): (Vector3<T>, T) = (splat_matrix(&self.k2), T::splat(dt));
        // Per axis with no closure, as in `force`.
        Vector3::new(
            w[0].select(hold, w[0] + k2[0] * sign(s[0]) * dt),
            w[1].select(hold, w[1] + k2[1] * sign(s[1]) * dt),
            w[2].select(hold, w[2] + k2[2] * sign(s[2]) * dt),
        )
    }

    const MEMORY: bool = true;

    fn memory_from(&self, integral: &Vector3<f64>) -> Vector3<f64> {
        *integral
    }

    fn memory_to(&self, w: &Vector3<f64>) -> Vector3<f64> {
        *w
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::BuiltinLaw;
    use crate::Vehicle;

    fn law() -> SuperTwisting {
        SuperTwisting::default_law().unwrap()
    }

    #[test]
    fn at_rest_on_the_surface_it_commands_the_model_force_plus_w() {
        // s = 0 (at the target, at rest): v = w, so tau = the current's drag compensation
        // plus R^T w; at heading 90 deg an earth-frame w along x is along body -y.
        let sta = law();
        let vc = Vector2::new(0.3, 0.0);
        let state = Vector6::new(0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0);
        let target = Vector3::new(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        let w = Vector3::new(5.0, 0.0, 0.0);
        let tau = sta.force(Vehicle::paper().plant(), &w, &state, &target, &vc);
        // The current along earth x is along body -y at this heading: sway drag (77 + 405.41 * 0.3) * 0.3.
        let drag = (77.0 + 405.41 * 0.3) * 0.3;
        approx::assert_relative_eq!(tau, Vector3::new(0.0, drag - 5.0, 0.0), epsilon = 1e-9);
    }

    #[test]
    fn the_switching_term_is_k1_sqrt_s_sign_s() {
        // Off the surface, at rest in still water at heading 0 (so R = I): s = Lambda e, and
        // the term beyond the model force is k1 |s|^(1/2) sign(s) per axis.
        let sta = law();
        let e = Vector3::new(0.04, -0.09, 0.01);
        let state = Vector6::new(-e.x, -e.y, 0.0, 0.0, 0.0, 0.0);
        let (zero, target) = (Vector3::zeros(), Vector3::new(0.0, 0.0, e.z));
        let tau = sta.force(Vehicle::paper().plant(), &zero, &state, &target, &Vector2::zeros());
        let no_switching = SuperTwisting { k1: Vector3::zeros(), ..sta };
        let model = no_switching.force(Vehicle::paper().plant(), &zero, &state, &target, &Vector2::zeros());
        for i in 0..3 {
            let s = sta.lam[i] * e[i];
            approx::assert_relative_eq!(tau[i] - model[i], sta.k1[i] * s.abs().sqrt() * s.signum(), epsilon = 1e-9);
        }
    }

    #[test]
    fn w_steps_by_k2_sign_s_dt_and_holds_when_saturated() {
        let sta = law();
        let state = Vector6::new(-0.1, 0.2, 0.0, 0.0, 0.0, 0.0); // e = (0.1, -0.2, 0): s = Lambda e
        let target = Vector3::zeros();
        let w = Vector3::new(1.0, 2.0, 3.0);
        let stepped = sta.advance(&w, &state, &target, 0.01, false);
        approx::assert_relative_eq!(stepped, w + Vector3::new(sta.k2.x, -sta.k2.y, 0.0) * 0.01, epsilon = 1e-12);
        assert_eq!(sta.advance(&w, &state, &target, 0.01, true), w);
    }
}
