//! The closed loop of one run: current, controller, allocation and plant, with
//! zero-order hold over each fixed RK4 step (MODEL.md "Sliding-mode station keeping").

use crate::allocation::{AllocationMethod, Allocator};
use crate::control::{Controller, ControllerSpec};
use crate::dynamics::Vehicle;
use crate::error::Result;
use crate::integrator::rk4_step;
use crate::metrics::{Metrics, MetricsAccumulator};
use crate::params::N_FACTORS;
use crate::scenario::Scenario;
use crate::seeds::run_generators;
use nalgebra::{Vector2, Vector3, Vector4, Vector6};
use rand::Rng;
use rand_distr::{Distribution, StandardUniform};

/// A state leaving these bounds counts as diverged: no station-keeping run gets near them.
const MAX_POSITION_M: f64 = 1e4;
const MAX_SPEED: f64 = 100.0;

/// Everything one run needs that does not depend on its seed, validated once.
#[derive(Debug, Clone, Copy)]
pub struct ClosedLoop {
    pub scenario: Scenario,
    pub controller: ControllerSpec,
    pub allocator: Allocator,
    pub method: AllocationMethod,
}

/// What one step hands to an observer.
pub struct StepRecord<'a> {
    pub t: f64,
    pub tau: &'a Vector3<f64>,
    pub thrust: &'a Vector4<f64>,
    pub current: &'a Vector2<f64>,
    pub next: &'a Vector6<f64>,
}

/// Receives every step of a run (e.g. to keep the trajectory).
pub trait Observer {
    fn start(&mut self, _state: &Vector6<f64>) {}
    fn step(&mut self, _rec: &StepRecord<'_>) {}
}

/// An observer that keeps nothing.
impl Observer for () {}

/// The outcome of one run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunSummary {
    pub metrics: Metrics,
    pub factors: [f64; N_FACTORS],
    /// The state left its bounds or became non-finite; the metrics are NaN.
    pub diverged: bool,
    /// Steps taken (all of them unless the run diverged).
    pub steps: usize,
}

/// Draws the 13 uncertainty factors, uniform on [1 - u, 1 + u] (paper Sec. IV-A).
pub fn draw_factors<R: Rng + ?Sized>(uncertainty: f64, rng: &mut R) -> [f64; N_FACTORS] {
    let mut f = [1.0; N_FACTORS];
    for x in f.iter_mut() {
        let r: f64 = StandardUniform.sample(rng);
        // Exactly 1 when uncertainty is 0, whatever r is.
        *x = 1.0 + uncertainty * (2.0 * r - 1.0);
    }
    f
}

impl ClosedLoop {
    pub fn new(
        scenario: Scenario,
        controller: ControllerSpec,
        weights: Option<[f64; 4]>,
        method: AllocationMethod,
    ) -> Result<Self> {
        scenario.validate()?;
        let allocator = Allocator::new(&scenario.thrusters, weights)?;
        Ok(Self {
            scenario,
            controller,
            allocator,
            method,
        })
    }

    /// The true plant of the run seeded with `seed`.
    pub fn plant(&self, factors: &[f64; N_FACTORS]) -> Result<Vehicle> {
        Vehicle::new(self.scenario.vehicle.scaled(factors))
    }

    /// Runs the closed loop for the run seed `seed`, feeding every step to `obs`.
    pub fn run<O: Observer>(&self, seed: u64, obs: &mut O) -> RunSummary {
        match self.controller {
            ControllerSpec::SlidingMode(c) => self.run_with(&c, seed, obs),
            ControllerSpec::Pd(c) => self.run_with(&c, seed, obs),
        }
    }

    /// One closed-loop step from state `x` under the held current `vc`: the commanded
    /// force, the thrusters' forces and the state one `dt` later.
    #[inline]
    pub fn step<C: Controller>(
        &self,
        ctrl: &C,
        plant: &Vehicle,
        x: &Vector6<f64>,
        vc: &Vector2<f64>,
    ) -> (Vector3<f64>, Vector4<f64>, Vector6<f64>) {
        let tau = ctrl.force(x, &self.scenario.target, vc);
        let thrust = self.allocator.allocate(&tau, self.method);
        let delivered = self.allocator.matrix() * thrust;
        let next = rk4_step(x, self.scenario.dt, &|s: &Vector6<f64>| plant.derivative(s, &delivered, vc));
        (tau, thrust, next)
    }

    fn run_with<C: Controller, O: Observer>(&self, ctrl: &C, seed: u64, obs: &mut O) -> RunSummary {
        let sc = &self.scenario;
        let (mut factor_rng, mut current_rng) = run_generators(seed);
        let factors = draw_factors(sc.uncertainty, &mut factor_rng);
        let diverged = |steps| RunSummary {
            metrics: Metrics::nan(),
            factors,
            diverged: true,
            steps,
        };
        // A draw whose mass matrix is not positive definite cannot be simulated.
        let Ok(plant) = self.plant(&factors) else {
            return diverged(0);
        };
        let n = sc.steps();
        let dt = sc.dt;
        let limit = self.allocator.limit();
        let mut acc = MetricsAccumulator::new(sc.target, 0.5 * n as f64 * dt, limit, dt);
        let mut current = sc.current.start(dt);
        let mut x = Vector6::new(sc.start.x, sc.start.y, sc.start.z, 0.0, 0.0, 0.0);
        acc.sample(0.0, &x);
        obs.start(&x);
        for k in 0..n {
            let vc = current.velocity_ef();
            let (tau, thrust, next) = self.step(ctrl, &plant, &x, &vc);
            let t = (k + 1) as f64 * dt;
            acc.step(&tau, &thrust);
            obs.step(&StepRecord {
                t,
                tau: &tau,
                thrust: &thrust,
                current: &vc,
                next: &next,
            });
            if !is_bounded(&next) {
                return diverged(k + 1);
            }
            acc.sample(t, &next);
            x = next;
            current.advance(&mut current_rng);
        }
        RunSummary {
            metrics: acc.finish(),
            factors,
            diverged: false,
            steps: n,
        }
    }
}

#[inline]
fn is_bounded(x: &Vector6<f64>) -> bool {
    x.iter().all(|v| v.is_finite())
        && x[0].abs() <= MAX_POSITION_M
        && x[1].abs() <= MAX_POSITION_M
        && x[3].abs() <= MAX_SPEED
        && x[4].abs() <= MAX_SPEED
        && x[5].abs() <= MAX_SPEED
}

/// An observer that keeps the whole trajectory, flat and row-major, for plotting and export.
#[derive(Debug, Clone, Default)]
pub struct Trajectory {
    pub t: Vec<f64>,
    pub state: Vec<f64>,
    pub tau: Vec<f64>,
    pub thrust: Vec<f64>,
    pub current: Vec<f64>,
}

impl Trajectory {
    pub fn with_capacity(steps: usize) -> Self {
        Self {
            t: Vec::with_capacity(steps + 1),
            state: Vec::with_capacity(6 * (steps + 1)),
            tau: Vec::with_capacity(3 * steps),
            thrust: Vec::with_capacity(4 * steps),
            current: Vec::with_capacity(2 * steps),
        }
    }
}

impl Observer for Trajectory {
    fn start(&mut self, state: &Vector6<f64>) {
        self.t.push(0.0);
        self.state.extend_from_slice(state.as_slice());
    }

    fn step(&mut self, rec: &StepRecord<'_>) {
        self.t.push(rec.t);
        self.state.extend_from_slice(rec.next.as_slice());
        self.tau.extend_from_slice(rec.tau.as_slice());
        self.thrust.extend_from_slice(rec.thrust.as_slice());
        self.current.extend_from_slice(rec.current.as_slice());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::{Pd, SlidingMode};
    use crate::current::CurrentModel;

    fn closed_loop(sc: Scenario, ctrl: ControllerSpec, method: AllocationMethod) -> ClosedLoop {
        ClosedLoop::new(sc, ctrl, None, method).unwrap()
    }

    #[test]
    fn paper_simulation_holds_station() {
        let cl = closed_loop(
            Scenario::paper_simulation(),
            ControllerSpec::SlidingMode(SlidingMode::paper()),
            AllocationMethod::Exact,
        );
        for seed in 0..4 {
            let r = cl.run(seed, &mut ());
            assert!(!r.diverged);
            let m = r.metrics;
            assert!(m.max_position_error_m < 0.1, "seed {seed}: {m:?}");
            assert!(m.max_thrust_n <= 100.0);
            assert!(m.max_heading_error_deg < 1.0, "seed {seed}: {m:?}");
        }
    }

    #[test]
    fn zero_uncertainty_constant_current_is_deterministic() {
        let sc = Scenario {
            uncertainty: 0.0,
            current: CurrentModel::constant(0.5, 1.0),
            duration: 5.0,
            ..Scenario::paper_simulation()
        };
        let cl = closed_loop(sc, ControllerSpec::Pd(Pd::default()), AllocationMethod::Clip);
        let a = cl.run(1, &mut ());
        let b = cl.run(2, &mut ());
        assert_eq!(a, b);
        assert_eq!(a.factors, [1.0; N_FACTORS]);
    }

    #[test]
    fn pd_settles_where_spring_balances_drag() {
        // Constant current along x, exact model, heading held at 0: PD's steady offset e
        // satisfies Kp e = drag of the current on the (nearly still) vehicle,
        // (72 + 227.18 V) V at V = 0.3 m/s.
        let sc = Scenario {
            uncertainty: 0.0,
            current: CurrentModel::constant(0.3, 0.0),
            target: Vector3::zeros(),
            duration: 120.0,
            ..Scenario::paper_simulation()
        };
        let cl = closed_loop(sc, ControllerSpec::Pd(Pd::default()), AllocationMethod::Exact);
        let r = cl.run(0, &mut ());
        let expect = (72.0 + 227.18 * 0.3) * 0.3 / 100.0;
        assert!((r.metrics.final_position_error_m - expect).abs() < 1e-3 * expect,
            "{} vs {expect}", r.metrics.final_position_error_m);
    }
}
