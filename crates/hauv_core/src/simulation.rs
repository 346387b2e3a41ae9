//! The closed loop of one run: current, controller, allocation and plant, with
//! zero-order hold over each fixed RK4 step (MODEL.md "Sliding-mode station keeping").

use crate::allocation::{AllocationMethod, Allocator};
use crate::control::{Controller, ControllerSpec};
use crate::dynamics::Plant;
use crate::dynamics::Vehicle;
use crate::error::Result;
use crate::integrator::{rk4_step, Rhs};
use crate::lanes::{gather, sin_cos, Pack, Real, LANES};
use crate::metrics::{Metrics, MetricsAccumulator};
use crate::params::N_FACTORS;
use crate::scenario::Scenario;
use crate::seeds::run_generators;
use nalgebra::{SVector, Vector2, Vector3, Vector4, Vector6};
use rand::Rng;
use rand_distr::{Distribution, StandardUniform};
use simba::simd::{SimdBool, SimdValue};

/// A state leaving these bounds counts as diverged: no station-keeping run gets near them.
const MAX_POSITION_M: f64 = 1e4;
const MAX_SPEED: f64 = 100.0;

/// Everything one run needs that does not depend on its seed, validated once.
#[derive(Debug, Clone, Copy)]
pub struct ClosedLoop {
    pub scenario: Scenario,
    /// The nominal vehicle (the controller's model).
    pub nominal: Vehicle,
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
    /// Whether `step` wants to be called; an observer that keeps nothing spares the
    /// kernel the per-lane extraction of every step.
    const RECORDS: bool = true;
    fn start(&mut self, _state: &Vector6<f64>) {}
    fn step(&mut self, _rec: &StepRecord<'_>) {}
}

/// An observer that keeps nothing.
impl Observer for () {
    const RECORDS: bool = false;
}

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
        Ok(Self { nominal: Vehicle::new(scenario.vehicle)?, scenario, controller, allocator, method })
    }

    /// The true plant for a draw of uncertainty factors.
    pub fn plant(&self, factors: &[f64; N_FACTORS]) -> Result<Vehicle> {
        Vehicle::new(self.scenario.vehicle.scaled(factors))
    }

    /// Runs the closed loop for the run seed `seed`, feeding every step to `obs`.
    pub fn run<O: Observer>(&self, seed: u64, obs: &mut O) -> RunSummary {
        self.run_lanes(&[seed], std::slice::from_mut(obs))[0]
    }

    /// Runs up to `LANES` seeds side by side in SIMD lanes, `obs[i]` watching seed i.
    /// Each run's numbers are those of `run(seeds[i])`: lanes never interact.
    pub fn run_lanes<O: Observer>(&self, seeds: &[u64], obs: &mut [O]) -> Vec<RunSummary> {
        assert!(!seeds.is_empty() && seeds.len() <= LANES && obs.len() == seeds.len());
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has just been checked to support AVX2.
            #[allow(unsafe_code)]
            return unsafe { self.run_lanes_avx2(seeds, obs) };
        }
        self.run_lanes_dispatched(seeds, obs)
    }

    /// The same kernel compiled with AVX2 allowed (not FMA: fused multiply-adds would
    /// round differently and break bit-identity across machines). Every hot function is
    /// `#[inline(always)]` so that it is compiled into this body.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[allow(unsafe_code)]
    unsafe fn run_lanes_avx2<O: Observer>(&self, seeds: &[u64], obs: &mut [O]) -> Vec<RunSummary> {
        self.run_lanes_dispatched(seeds, obs)
    }

    #[inline(always)]
    fn run_lanes_dispatched<O: Observer>(&self, seeds: &[u64], obs: &mut [O]) -> Vec<RunSummary> {
        match self.controller {
            ControllerSpec::SlidingMode(c) => self.run_with(&c, seeds, obs),
            ControllerSpec::Pd(c) => self.run_with(&c, seeds, obs),
        }
    }

    /// One closed-loop step from state `x` under the held current `vc`: the commanded
    /// force, the thrusters' forces and the state one `dt` later.
    #[inline(always)]
    pub fn step<C: Controller, T: Real>(
        &self,
        ctrl: &C,
        nominal: &Plant<T>,
        plant: &Plant<T>,
        x: &Vector6<T>,
        vc: &Vector2<T>,
    ) -> (Vector3<T>, Vector4<T>, Vector6<T>) {
        let tau = ctrl.force(nominal, x, &self.scenario.target.map(T::splat), vc);
        let thrust = self.allocator.allocate(&tau, self.method);
        let delivered = self.allocator.matrix().map(T::splat) * thrust;
        let held = HeldInputs { plant, tau: &delivered, vc };
        let next = rk4_step(x, self.scenario.dt, &held);
        (tau, thrust, next)
    }

    #[inline(always)]
    fn run_with<C: Controller, O: Observer>(
        &self,
        ctrl: &C,
        seeds: &[u64],
        obs: &mut [O],
    ) -> Vec<RunSummary> {
        let sc = &self.scenario;
        let runs = seeds.len();
        // Spare lanes repeat the first seed: they cost nothing extra and never saturate
        // more than a real lane does.
        let lane_seed = |i: usize| seeds[if i < runs { i } else { 0 }];
        let mut factor_rng: [_; LANES] = std::array::from_fn(|i| run_generators(lane_seed(i)));
        let factors: [[f64; N_FACTORS]; LANES] =
            std::array::from_fn(|i| draw_factors(sc.uncertainty, &mut factor_rng[i].0));
        let plants: [Result<Vehicle>; LANES] = std::array::from_fn(|i| self.plant(&factors[i]));
        let n = sc.steps();
        let dt = sc.dt;
        let mut steps = [n; LANES];
        // A draw whose mass matrix is not positive definite cannot be simulated: it counts
        // as diverged at step 0 and its lane holds the nominal plant, frozen at the target.
        let mut alive: [bool; LANES] = std::array::from_fn(|i| plants[i].is_ok());
        let refs: [&Vehicle; LANES] = std::array::from_fn(|i| plants[i].as_ref().unwrap_or(&self.nominal));
        let plant = Plant::<Pack>::gather(&refs);
        let nominal = Plant::<Pack>::gather(&[&self.nominal]);
        let limit = self.allocator.limit();
        let mut acc = MetricsAccumulator::<Pack>::new(sc.target, 0.5 * n as f64 * dt, limit, dt);
        let mut current = [sc.current.start(dt); LANES];
        let x0 = Vector6::new(sc.start.x, sc.start.y, sc.start.z, 0.0, 0.0, 0.0);
        let rest = Vector6::new(sc.target.x, sc.target.y, sc.target.z, 0.0, 0.0, 0.0);
        let mut x: Vector6<Pack> = x0.map(Pack::splat);
        for (i, _) in alive.iter().enumerate().filter(|(_, a)| !**a) {
            steps[i] = 0;
            set_lane(&mut x, i, &rest);
        }
        acc.sample(0.0, &x);
        for o in obs.iter_mut() {
            o.start(&x0);
        }
        for k in 0..n {
            let speed: Pack = gather(|i| current[i].speed);
            let (s, c) = sin_cos(gather::<Pack>(|i| current[i].direction));
            let vc = Vector2::new(speed * c, speed * s);
            let (tau, thrust, mut next) = self.step(ctrl, &nominal, &plant, &x, &vc);
            let t = (k + 1) as f64 * dt;
            // Lanes that diverge leave NaN or huge values in the accumulator; their metrics
            // are reported as NaN below, whatever the accumulator holds.
            acc.step(&tau, &thrust);
            if O::RECORDS {
                for (i, o) in obs.iter_mut().enumerate().filter(|(i, _)| alive[*i]) {
                    o.step(&StepRecord {
                        t,
                        tau: &lane(&tau, i),
                        thrust: &lane(&thrust, i),
                        current: &lane(&vc, i),
                        next: &lane(&next, i),
                    });
                }
            }
            let bounded = bounded(&next).bitmask();
            for i in 0..LANES {
                if alive[i] && bounded & (1 << i) == 0 {
                    alive[i] = false;
                    steps[i] = k + 1;
                    set_lane(&mut next, i, &rest);
                }
            }
            acc.sample(t, &next);
            for (i, c) in current.iter_mut().enumerate().filter(|(i, _)| alive[*i]) {
                c.advance(&mut factor_rng[i].1);
            }
            x = next;
            if !alive.iter().any(|&a| a) {
                break;
            }
        }
        (0..runs)
            .map(|i| {
                let diverged = steps[i] < n || plants[i].is_err();
                RunSummary {
                    metrics: if diverged { Metrics::nan() } else { acc.finish(i) },
                    factors: factors[i],
                    diverged,
                    steps: steps[i],
                }
            })
            .collect()
    }
}

/// The plant under the force and current held over one step (zero-order hold).
struct HeldInputs<'a, T> {
    plant: &'a Plant<T>,
    tau: &'a Vector3<T>,
    vc: &'a Vector2<T>,
}

impl<T: Real> Rhs<T> for HeldInputs<'_, T> {
    #[inline(always)]
    fn eval(&self, x: &Vector6<T>) -> Vector6<T> {
        self.plant.derivative(x, self.tau, self.vc)
    }
}

/// Lane i of a vector of packs.
#[inline]
fn lane<const D: usize>(v: &SVector<Pack, D>, i: usize) -> SVector<f64, D> {
    v.map(|x| x.extract(i))
}

#[inline]
fn set_lane(v: &mut Vector6<Pack>, i: usize, value: &Vector6<f64>) {
    for r in 0..6 {
        v[r].replace(i, value[r]);
    }
}

/// Lanes whose state is finite and within the bounds (NaN compares false, so it is out).
#[inline(always)]
fn bounded<T: Real>(x: &Vector6<T>) -> T::SimdBool {
    let within = |v: T, bound: f64| v.simd_abs().simd_le(T::splat(bound));
    within(x[0], MAX_POSITION_M)
        & within(x[1], MAX_POSITION_M)
        & within(x[2], f64::MAX)
        & within(x[3], MAX_SPEED)
        & within(x[4], MAX_SPEED)
        & within(x[5], MAX_SPEED)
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
    fn lanes_neighbours_and_cpu_path_do_not_change_a_run() {
        let sc = Scenario { duration: 8.0, ..Scenario::paper_simulation() };
        let cl = closed_loop(sc, ControllerSpec::SlidingMode(SlidingMode::paper()), AllocationMethod::Exact);
        let seeds = [11, 12, 13, 14];
        let packed = cl.run_lanes(&seeds, &mut [(); 4]);
        // The baseline (SSE2) build of the kernel, whatever this CPU would dispatch to.
        let baseline = cl.run_lanes_dispatched(&seeds, &mut [(); 4]);
        assert_eq!(packed, baseline);
        for (i, &s) in seeds.iter().enumerate() {
            assert_eq!(packed[i], cl.run(s, &mut ()));
            assert_eq!(packed[i], cl.run_lanes(&[s, 99, 98], &mut [(); 3])[0]);
        }
        assert!(
            packed.iter().any(|r| r.metrics.saturated_fraction > 0.0),
            "the saturated branch must be exercised"
        );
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
        assert!(
            (r.metrics.final_position_error_m - expect).abs() < 1e-3 * expect,
            "{} vs {expect}",
            r.metrics.final_position_error_m
        );
    }
}
