//! Fixed-step fourth-order Runge-Kutta (docs/model.md: "the plant is integrated with fixed-step RK4").
//!
//! Written here rather than taken from a crate: the controller, allocation and current are
//! held over the step and the thrusters' forces are known at the three points RK4 samples,
//! so the step is four evaluations on stack-allocated vectors, with no allocation and no
//! adaptive machinery to bypass.

use crate::lanes::Real;
use nalgebra::SVector;

/// Where in a step the right-hand side is evaluated: RK4 samples the start, the middle
/// (twice) and the end. Inputs that change within a step (a lagging thruster's force) use it;
/// inputs held over the step ignore it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    Start = 0,
    Mid = 1,
    End = 2,
}

/// The right-hand side `f` of `x_dot = f(x)`. Closures are one (held inputs); the closed
/// loop uses a named type so that its evaluation can be forced inline into the SIMD kernel.
/// `D` is the state's dimension: the plant's 6, an estimator's 9.
pub trait Rhs<T, const D: usize = 6> {
    fn eval(&self, x: &SVector<T, D>, stage: Stage) -> SVector<T, D>;
}

impl<T, const D: usize, F: Fn(&SVector<T, D>) -> SVector<T, D>> Rhs<T, D> for F {
    #[inline(always)]
    fn eval(&self, x: &SVector<T, D>, _stage: Stage) -> SVector<T, D> {
        self(x)
    }
}

/// One RK4 step of `x_dot = f(x)` of length `dt` (one vehicle, or one per lane).
#[inline(always)]
pub fn rk4_step<T: Real, F: Rhs<T, D>, const D: usize>(x: &SVector<T, D>, dt: f64, f: &F) -> SVector<T, D> {
    let (h, dt6, dtt, two) = (T::splat(0.5 * dt), T::splat(dt / 6.0), T::splat(dt), T::splat(2.0));
    let k1 = f.eval(x, Stage::Start);
    let k2 = f.eval(&(x + k1 * h), Stage::Mid);
    let k3 = f.eval(&(x + k2 * h), Stage::Mid);
    let k4 = f.eval(&(x + k3 * dtt), Stage::End);
    x + (k1 + (k2 + k3) * two + k4) * dt6
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fourth_order_on_linear_system() {
        // x_dot = -x: the RK4 error after a fixed time shrinks 16-fold when dt halves.
        let f = |x: &SVector<f64, 6>| -x;
        let err = |dt: f64| {
            let n = (1.0 / dt).round() as usize;
            let mut x = SVector::<f64, 6>::repeat(1.0);
            for _ in 0..n {
                x = rk4_step(&x, dt, &f);
            }
            (x[0] - (-1.0f64).exp()).abs()
        };
        let ratio = err(0.1) / err(0.05);
        assert!((ratio - 16.0).abs() < 1.0, "ratio {ratio}");
    }
}
