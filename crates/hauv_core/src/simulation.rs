//! The closed loop of one run: current, controller, allocation, thrusters and plant. Control,
//! allocation and current are held over each fixed RK4 step; the thrusters' forces follow
//! their lag within it (docs/model.md §6, §8).

use crate::allocation::{AllocationMethod, AllocationSpec, Allocator};
use crate::control::{ControlStep, Controller, ControllerSpec, WithController};
use crate::dynamics::{Plant, Vehicle};
use crate::error::Result;
use crate::faults::{RandomFault, ThrusterFault, MAX_FAULTS};
use crate::integrator::{rk4_step, Rhs, Stage};
use crate::lanes::Mask;
use crate::lanes::{mat_vec, sin_cos, splat_matrix, vector_of, LaneKernel, Real, Simd, Wide};
use crate::metrics::{Metrics, MetricsAccumulator};
use crate::normals::LaneNormals;
use crate::params::N_FACTORS;
use crate::scenario::Scenario;
use crate::seeds::{current_key, factor_generator, fault_generator};
use crate::thruster_dynamics::ThrusterBank;
use nalgebra::{SMatrix, SVector, Vector2, Vector3, Vector6};
use rand::Rng;
use rand_distr::{Distribution, StandardUniform};

/// A state leaving these bounds counts as diverged: no station-keeping run gets near them.
use crate::scenario::MAX_POSITION_M;
const MAX_SPEED: f64 = 100.0;

/// Runs `$body` with `$n` bound to the thruster count as a constant, so the kernel is
/// compiled for each count it may meet (3 to 8) and no step loops over unused thrusters.
#[macro_export]
macro_rules! with_thruster_count {
    ($count:expr, $n:ident => $body:expr) => {
        match $count {
            3 => {
                const $n: usize = 3;
                $body
            }
            4 => {
                const $n: usize = 4;
                $body
            }
            5 => {
                const $n: usize = 5;
                $body
            }
            6 => {
                const $n: usize = 6;
                $body
            }
            7 => {
                const $n: usize = 7;
                $body
            }
            8 => {
                const $n: usize = 8;
                $body
            }
            n => unreachable!("a ThrusterLayout has 3 to 8 thrusters, not {n}"),
        }
    };
}

/// Everything one run needs that does not depend on its seed, validated once.
#[derive(Debug, Clone)]
pub struct ClosedLoop {
    pub scenario: Scenario,
    /// The nominal vehicle (the controller's model).
    pub nominal: Vehicle,
    pub controller: ControllerSpec,
    pub allocation: AllocationSpec,
    /// A failure drawn per run from its seed (Monte Carlo over failures), besides the
    /// scenario's own.
    pub random_fault: Option<RandomFault>,
}

/// What one step hands to an observer.
pub struct StepRecord<'a> {
    pub t: f64,
    pub tau: &'a Vector3<f64>,
    /// The allocator's command to each thruster.
    pub thrust: &'a [f64],
    /// Each thruster's force at the start of the step (after its lag and failures).
    pub thrust_actual: &'a [f64],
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
    /// Asked every [`POLL_STEPS`] steps; `false` ends the runs there, marked `interrupted`
    /// (the Python bindings answer Ctrl-C this way). The poll costs one branch per step.
    fn keep_going(&mut self) -> bool {
        true
    }
}

/// How often, in steps, the kernel asks its observers whether to go on: about 10 ms of a
/// single run.
pub const POLL_STEPS: usize = 1 << 16;

/// An observer that keeps nothing.
impl Observer for () {
    const RECORDS: bool = false;
}

/// The observers of one pack of lanes, type-erased: the kernel is compiled once per law,
/// thruster count and lane width, not once more per kind of observer (which tripled the
/// copies). Its calls are made per step only for observers that record (one run of
/// `simulate`, a sweep's kept paths); a sweep that keeps nothing asks `records` once.
pub trait Observers {
    fn records(&self) -> bool;
    fn start(&mut self, state: &Vector6<f64>);
    /// Step `rec` of lane `lane`.
    fn step(&mut self, lane: usize, rec: &StepRecord<'_>);
    fn keep_going(&mut self) -> bool;
}

/// One pack's observers, one per lane.
struct Pack<'a, O>(&'a mut [O]);

impl<O: Observer> Observers for Pack<'_, O> {
    fn records(&self) -> bool {
        O::RECORDS
    }
    fn start(&mut self, state: &Vector6<f64>) {
        for o in self.0.iter_mut() {
            o.start(state);
        }
    }
    fn step(&mut self, lane: usize, rec: &StepRecord<'_>) {
        if let Some(o) = self.0.get_mut(lane) {
            o.step(rec);
        }
    }
    fn keep_going(&mut self) -> bool {
        self.0.iter_mut().all(|o| o.keep_going())
    }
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
    /// The failure drawn for this run, when the loop has a random fault.
    pub random_fault: Option<ThrusterFault>,
    /// An observer stopped the run early (`Observer::keep_going`); the metrics are NaN.
    pub interrupted: bool,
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

/// A lane's failures: the scenario's, then the one drawn for its run.
#[derive(Debug, Clone, Copy)]
struct LaneFaults {
    faults: [ThrusterFault; MAX_FAULTS + 1],
    len: usize,
}

impl ClosedLoop {
    pub fn new(scenario: Scenario, controller: ControllerSpec, allocation: AllocationSpec) -> Result<Self> {
        scenario.validate()?;
        if !allocation.is_for(&scenario.thrusters) {
            return Err(crate::HauvError::Parameter {
                name: "allocation",
                value: format!("a spec for {} thrusters", allocation.len()),
                allowed: "an AllocationSpec made for the scenario's own thruster layout",
            });
        }
        Ok(Self {
            nominal: Vehicle::new(scenario.vehicle)?,
            scenario,
            controller,
            allocation,
            random_fault: None,
        })
    }

    /// A loop allocating by `method` with unit weights and priorities.
    pub fn with_method(
        scenario: Scenario,
        controller: ControllerSpec,
        method: AllocationMethod,
    ) -> Result<Self> {
        let allocation = AllocationSpec::new(&scenario.thrusters, method, None, None)?;
        Self::new(scenario, controller, allocation)
    }

    /// The same loop with a failure drawn for every run.
    pub fn with_random_fault(mut self, fault: RandomFault) -> Result<Self> {
        fault.validate(self.scenario.thrusters.len(), self.scenario.duration)?;
        self.random_fault = Some(fault);
        Ok(self)
    }

    /// The true plant for a draw of uncertainty factors.
    pub fn plant(&self, factors: &[f64; N_FACTORS]) -> Result<Vehicle> {
        Vehicle::new(self.scenario.vehicle.scaled(factors))
    }

    /// Runs the closed loop for the run seed `seed`, feeding every step to `obs`.
    pub fn run<O: Observer>(&self, seed: u64, obs: &mut O) -> RunSummary {
        self.run_lanes(&[seed], std::slice::from_mut(obs))[0]
    }

    /// Runs `seeds` side by side in SIMD lanes, at the width [`Simd::current`] picks,
    /// `obs[i]` watching seed i. Each run's numbers are those of `run(seeds[i])`: lanes never
    /// interact, and the width changes only the speed.
    pub fn run_lanes<O: Observer>(&self, seeds: &[u64], obs: &mut [O]) -> Vec<RunSummary> {
        self.run_lanes_on(Simd::current(), seeds, obs)
    }

    /// [`Self::run_lanes`] on the kernel compiled for `simd` (or the widest this CPU has, if
    /// it lacks `simd`), `simd.lanes()` runs per pack.
    pub fn run_lanes_on<O: Observer>(&self, simd: Simd, seeds: &[u64], obs: &mut [O]) -> Vec<RunSummary> {
        assert_eq!(obs.len(), seeds.len());
        let simd = simd.resolved();
        let lanes = simd.lanes();
        seeds
            .chunks(lanes)
            .zip(obs.chunks_mut(lanes))
            .flat_map(|(s, o)| self.run_pack(simd, s, &mut Pack(o)))
            .collect()
    }

    /// One pack of lanes. Not generic, so its kernels are compiled once, in this crate:
    /// a generic caller (each observer type, each crate that runs a loop) would otherwise
    /// instantiate every kernel again.
    #[inline(never)]
    fn run_pack(&self, simd: Simd, seeds: &[u64], obs: &mut dyn Observers) -> Vec<RunSummary> {
        simd.run(Kernel { cl: self, seeds, obs })
    }

    /// This run's failures: the scenario's, and the one drawn from its seed.
    fn lane_faults(&self, seed: u64) -> (LaneFaults, Option<ThrusterFault>) {
        let listed = self.scenario.faults.as_slice();
        let none = ThrusterFault { thruster: 0, at: 0.0, remaining: 1.0, known_after: None };
        let mut out = LaneFaults { faults: [none; MAX_FAULTS + 1], len: listed.len() };
        out.faults[..listed.len()].copy_from_slice(listed);
        let drawn =
            self.random_fault.map(|rf| rf.draw(self.scenario.thrusters.len(), &mut fault_generator(seed)));
        if let Some(f) = drawn {
            out.faults[out.len] = f;
            out.len += 1;
        }
        (out, drawn)
    }

    /// Up to L runs, one per lane (spare lanes repeat the first seed).
    #[inline(always)]
    fn run_with<C: Controller, const N: usize, const L: usize, T: Wide<L>>(
        &self,
        law: &C,
        seeds: &[u64],
        obs: &mut dyn Observers,
    ) -> Vec<RunSummary> {
        assert!(!seeds.is_empty() && seeds.len() <= L);
        let records = obs.records();
        let sc = &self.scenario;
        let runs = seeds.len();
        // Spare lanes repeat the first seed: they cost nothing extra and never saturate
        // more than a real lane does.
        let lane_seed = |i: usize| seeds[if i < runs { i } else { 0 }];
        let factors: [[f64; N_FACTORS]; L] =
            std::array::from_fn(|i| draw_factors(sc.uncertainty, &mut factor_generator(lane_seed(i))));
        let mut noise = LaneNormals::<L>::new(std::array::from_fn(|i| current_key(lane_seed(i))));
        let faults: [(LaneFaults, Option<ThrusterFault>); L] =
            std::array::from_fn(|i| self.lane_faults(lane_seed(i)));
        let plants: [Result<Vehicle>; L] = std::array::from_fn(|i| self.plant(&factors[i]));
        let n = sc.steps();
        let dt = sc.dt;
        let mut steps = [n; L];
        // A draw whose mass matrix is not positive definite cannot be simulated: it counts
        // as diverged at step 0 and its lane holds the nominal plant, frozen at the target.
        let mut alive: [bool; L] = std::array::from_fn(|i| plants[i].is_ok());
        let refs: [&Vehicle; L] = std::array::from_fn(|i| plants[i].as_ref().unwrap_or(&self.nominal));
        let plant = Plant::<T>::gather(&refs);
        let nominal = Plant::<T>::gather(&[&self.nominal]);
        let alloc: Allocator<'_, N> = self.allocation.for_n::<N>();
        let t_mat: SMatrix<T, 3, N> = splat_matrix(alloc.matrix());
        let mut bank = ThrusterBank::<T, N>::new(&sc.thrusters, dt, |i| {
            let f = &faults[i].0;
            &f.faults[..f.len]
        });
        let mut memory = law.init::<T>();
        let target: Vector3<T> = splat_matrix(&sc.target);
        let mut acc = MetricsAccumulator::<T>::new(sc.target, 0.5 * n as f64 * dt, dt);
        let mut current = sc.current.start::<T>(dt);
        let draws = current.draws();
        let x0 = Vector6::new(sc.start.x, sc.start.y, sc.start.z, 0.0, 0.0, 0.0);
        let rest = Vector6::new(sc.target.x, sc.target.y, sc.target.z, 0.0, 0.0, 0.0);
        let mut x: Vector6<T> = splat_matrix(&x0);
        for (i, _) in alive.iter().enumerate().filter(|(_, a)| !**a) {
            steps[i] = 0;
            set_lane(&mut x, i, &rest);
        }
        acc.sample(0.0, &x);
        obs.start(&x0);
        let mut interrupted = false;
        // Which lanes left their bounds (at any step, the last one included).
        let mut blew_up = [false; L];
        for k in 0..n {
            if k % POLL_STEPS == POLL_STEPS - 1 && !obs.keep_going() {
                interrupted = true;
                for i in (0..L).filter(|&i| alive[i]) {
                    steps[i] = k;
                }
                break;
            }
            bank.begin_step(k);
            let (s, c) = sin_cos(current.direction);
            let vc = Vector2::new(current.speed * c, current.speed * s);
            let tau = law.force(&nominal, &memory, &x, &target, &vc);
            let (lo, hi) = bank.command_box();
            let thrust = alloc.allocate(&tau, lo, hi, self.allocation.method);
            let set = bank.deliver(&thrust, self.allocation.method != AllocationMethod::Pinv);
            // The thrusters' forces at the step's start (what the run records) and the body
            // force over the step: held, or three RK4 samples of the lag.
            let (actual, mut next) = if bank.lags() {
                let (at_start, [start, mid, end]) = bank.lag(&set);
                let (a, b, c) = (mat_vec(&t_mat, &start), mat_vec(&t_mat, &mid), mat_vec(&t_mat, &end));
                (at_start, rk4_step(&x, dt, &HeldInputs { plant: &plant, forces: [&a, &b, &c], vc: &vc }))
            } else {
                let a = mat_vec(&t_mat, &set);
                (set, rk4_step(&x, dt, &HeldInputs { plant: &plant, forces: [&a, &a, &a], vc: &vc }))
            };
            law.update(
                &mut memory,
                &ControlStep { state: &x, target: &target, commanded: &tau, thrust: &thrust, t: &t_mat, dt },
            );
            let t = (k + 1) as f64 * dt;
            // Lanes that diverge leave NaN or huge values in the accumulator; their metrics
            // are reported as NaN below, whatever the accumulator holds.
            acc.step(&tau, &thrust, &actual, &bank.saturated_at_lo, &bank.saturated_at_hi);
            if records {
                for i in (0..runs).filter(|&i| alive[i]) {
                    let (u, f) = (lane(&thrust, i), lane(&actual, i));
                    obs.step(i, &StepRecord {
                        t,
                        tau: &lane(&tau, i),
                        thrust: u.as_slice(),
                        thrust_actual: f.as_slice(),
                        current: &lane(&vc, i),
                        next: &lane(&next, i),
                    });
                }
            }
            let bounded = bounded(&next).bitmask();
            for i in 0..L {
                if alive[i] && bounded & (1 << i) == 0 {
                    alive[i] = false;
                    blew_up[i] = true;
                    steps[i] = k + 1;
                    set_lane(&mut next, i, &rest);
                }
            }
            acc.sample(t, &next);
            // Every lane's current moves on, a dead lane's too (its numbers are not reported):
            // a lane's noise is a function of its seed and the step alone.
            if draws {
                let (a, b) = noise.next_pair();
                current.advance((T::from_array(a), T::from_array(b)));
            }
            x = next;
            if !alive.iter().any(|&a| a) {
                break;
            }
        }
        (0..runs)
            .map(|i| {
                let diverged = blew_up[i] || plants[i].is_err();
                RunSummary {
                    metrics: if diverged || interrupted { Metrics::nan() } else { acc.finish(i) },
                    factors: factors[i],
                    diverged,
                    steps: steps[i],
                    random_fault: faults[i].1,
                    interrupted,
                }
            })
            .collect()
    }
}

/// Up to L runs of one loop, for [`Simd::run`]: the law and the thruster count are
/// dispatched here, inside the width's `#[target_feature]` copy, so that the whole step loop
/// is compiled for it.
struct Kernel<'a> {
    cl: &'a ClosedLoop,
    seeds: &'a [u64],
    obs: &'a mut dyn Observers,
}

impl LaneKernel for Kernel<'_> {
    type Output = Vec<RunSummary>;
    #[inline(always)]
    fn run<const L: usize, T: Wide<L>>(self) -> Vec<RunSummary> {
        struct ForLaw<'a, const L: usize, T>(Kernel<'a>, std::marker::PhantomData<T>);
        impl<const L: usize, T: Wide<L>> WithController for ForLaw<'_, L, T> {
            type Output = Vec<RunSummary>;
            #[inline(always)]
            fn call<C: Controller>(self, law: &C) -> Vec<RunSummary> {
                let Kernel { cl, seeds, obs } = self.0;
                with_thruster_count!(cl.scenario.thrusters.len(), N => cl.run_with::<C, N, L, T>(law, seeds, obs))
            }
        }
        self.cl.controller.with(ForLaw::<L, T>(self, std::marker::PhantomData))
    }
}

/// The plant under the thrusters' body force at the start, middle and end of one step (the
/// same three for instantaneous thrusters) and the current held over it.
struct HeldInputs<'a, T> {
    plant: &'a Plant<T>,
    forces: [&'a Vector3<T>; 3],
    vc: &'a Vector2<T>,
}

impl<T: Real> Rhs<T> for HeldInputs<'_, T> {
    #[inline(always)]
    fn eval(&self, x: &Vector6<T>, stage: Stage) -> Vector6<T> {
        self.plant.derivative(x, self.forces[stage as usize], self.vc)
    }
}

/// Lane i of a vector of packs.
#[inline(always)]
fn lane<T: Real, const D: usize>(v: &SVector<T, D>, i: usize) -> SVector<f64, D> {
    let mut a = [0.0; D];
    for (r, x) in a.iter_mut().enumerate() {
        *x = v[r].extract(i);
    }
    vector_of(a)
}

#[inline]
fn set_lane<T: Real>(v: &mut Vector6<T>, i: usize, value: &Vector6<f64>) {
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
    /// `thrusters` columns per step.
    pub thrust: Vec<f64>,
    pub thrust_actual: Vec<f64>,
    pub current: Vec<f64>,
}

impl Trajectory {
    pub fn with_capacity(steps: usize, thrusters: usize) -> Self {
        Self {
            t: Vec::with_capacity(steps + 1),
            state: Vec::with_capacity(6 * (steps + 1)),
            tau: Vec::with_capacity(3 * steps),
            thrust: Vec::with_capacity(thrusters * steps),
            thrust_actual: Vec::with_capacity(thrusters * steps),
            current: Vec::with_capacity(2 * steps),
        }
    }

    /// Bytes that `with_capacity` asks for, so a caller can refuse a run too long to keep.
    pub fn bytes_for(steps: usize, thrusters: usize) -> Option<usize> {
        let per_step = 1 + 6 + 3 + 2 * thrusters + 2;
        steps.checked_add(1)?.checked_mul(per_step)?.checked_mul(8)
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
        self.thrust.extend_from_slice(rec.thrust);
        self.thrust_actual.extend_from_slice(rec.thrust_actual);
        self.current.extend_from_slice(rec.current.as_slice());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::{Pd, SlidingMode};
    use crate::current::CurrentModel;
    use crate::params::VehicleParams;

    fn closed_loop(sc: Scenario, ctrl: ControllerSpec, method: AllocationMethod) -> ClosedLoop {
        ClosedLoop::with_method(sc, ctrl, method).unwrap()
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
    fn a_run_that_blows_up_in_its_last_step_is_diverged() {
        // The light BlueROV2 at dt = 0.3 s: explicit RK4 cannot follow it, and the state
        // leaves its bounds in the first step, which is also the last of a 1-step run.
        let sc = Scenario {
            duration: 0.3,
            dt: 0.3,
            // hauv.VehicleParams.bluerov2_heavy()
            vehicle: VehicleParams::from_array(&[
                13.5, 0.37, 0.0, 0.0, -6.3567, -7.1206, 0.0, 0.0, -0.2215, -13.7, 0.0, 0.0, -141.0, -217.0,
                -1.5,
            ])
            .unwrap(),
            start: Vector3::new(1.0, 0.0, 0.0),
            target: Vector3::zeros(),
            uncertainty: 0.0,
            ..Scenario::paper_simulation()
        };
        for steps in 1..=3 {
            let cl = closed_loop(
                Scenario { duration: 0.3 * steps as f64, ..sc },
                ControllerSpec::SlidingMode(SlidingMode::paper()),
                AllocationMethod::Exact,
            );
            let r = cl.run(0, &mut ());
            assert!(r.diverged && r.metrics.max_position_error_m.is_nan(), "{steps} steps: {r:?}");
        }
    }

    #[test]
    fn an_observer_stops_a_run_at_a_poll() {
        /// Says stop at its second poll.
        struct StopAtSecondPoll(usize);
        impl Observer for StopAtSecondPoll {
            const RECORDS: bool = false;
            fn keep_going(&mut self) -> bool {
                self.0 += 1;
                self.0 < 2
            }
        }
        let sc = Scenario { duration: 3.0 * POLL_STEPS as f64 * 0.01, ..Scenario::paper_simulation() };
        let cl = closed_loop(sc, ControllerSpec::Pd(Pd::default()), AllocationMethod::Clip);
        let r = cl.run(1, &mut StopAtSecondPoll(0));
        assert!(r.interrupted && !r.diverged, "{r:?}");
        assert_eq!(r.steps, 2 * POLL_STEPS - 1);
        assert!(r.metrics.max_position_error_m.is_nan());
        let full = cl.run(1, &mut ());
        assert!(
            !full.interrupted
                && full.steps == 3 * POLL_STEPS
                && full.metrics.max_position_error_m.is_finite()
        );
    }

    #[test]
    fn a_runs_current_is_the_gauss_markov_recursion_on_its_seeds_normals() {
        // The kernel's lane-wise noise against the scalar recursion of current.rs fed by the
        // scalar `Normals` of the run's key, step by step, in a pack of 8 whose other lanes
        // are other runs; to the bit, since both do the same IEEE operations.
        let sc = Scenario { duration: 3.0, ..Scenario::paper_simulation() };
        let cl = closed_loop(sc, ControllerSpec::SlidingMode(SlidingMode::paper()), AllocationMethod::Clip);
        let seeds = [5, 6, 7, 8, 9, 10, 11, 12];
        let mut trajs: Vec<Trajectory> = (0..8).map(|_| Trajectory::with_capacity(sc.steps(), 4)).collect();
        cl.run_lanes(&seeds, &mut trajs);
        for (i, traj) in trajs.iter().enumerate() {
            let mut state = sc.current.start::<f64>(sc.dt);
            let mut normals = crate::normals::Normals::new(crate::seeds::current_key(seeds[i]));
            for k in 0..sc.steps() {
                let (s, c) = sin_cos(state.direction);
                let want = [state.speed * c, state.speed * s];
                assert_eq!(&traj.current[2 * k..2 * k + 2], &want, "run {i}, step {k}");
                state.advance(normals.next_pair());
            }
        }
        assert_ne!(trajs[0].current, trajs[1].current);
    }

    #[test]
    fn lanes_neighbours_and_cpu_path_do_not_change_a_run() {
        let sc = Scenario { duration: 8.0, ..Scenario::paper_simulation() };
        let cl = closed_loop(sc, ControllerSpec::SlidingMode(SlidingMode::paper()), AllocationMethod::Exact);
        let seeds = [11, 12, 13, 14];
        let packed = cl.run_lanes(&seeds, &mut [(); 4]);
        // The baseline (SSE2) build of the kernel, whatever this CPU would dispatch to.
        let baseline = cl.run_lanes_on(Simd::Sse2, &seeds, &mut [(); 4]);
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
    fn lanes_stay_independent_with_lag_rate_limits_and_failures() {
        // Six thrusters, some lagging and rate-limited, a listed failure and a random one per
        // run: every lane's numbers are its own run's, on either CPU path, whoever its
        // neighbours are.
        let mut ts = crate::ThrusterLayout::ring(6, 0.35, 1.0, 80.0).unwrap().thrusters().to_vec();
        ts[1].time_constant = 0.15;
        ts[2].rate_limit = Some(300.0);
        ts[4].reverse_max = 40.0;
        let faults = crate::Faults::new(&[crate::ThrusterFault {
            thruster: 5,
            at: 2.0,
            remaining: 0.5,
            known_after: None,
        }])
        .unwrap();
        let sc = Scenario {
            duration: 6.0,
            thrusters: crate::ThrusterLayout::new(&ts).unwrap(),
            faults,
            ..Scenario::paper_simulation()
        };
        let cl = closed_loop(sc, ControllerSpec::SlidingMode(SlidingMode::paper()), AllocationMethod::Exact)
            .with_random_fault(RandomFault { at: (1.0, 5.0), remaining: 0.0, known_after: Some(0.3) })
            .unwrap();
        let seeds = [21, 22, 23, 24];
        let packed = cl.run_lanes(&seeds, &mut [(); 4]);
        assert_eq!(packed, cl.run_lanes_on(Simd::Sse2, &seeds, &mut [(); 4]));
        for (i, &s) in seeds.iter().enumerate() {
            assert_eq!(packed[i], cl.run(s, &mut ()));
            assert_eq!(packed[i], cl.run_lanes(&[s, 7], &mut [(); 2])[0]);
        }
        let drawn: Vec<usize> = packed.iter().map(|r| r.random_fault.unwrap().thruster).collect();
        assert!(drawn.windows(2).any(|w| w[0] != w[1]), "lanes must fail differently: {drawn:?}");
    }

    /// Every bit of a summary (`==` on floats hides NaN payloads and the sign of zero).
    pub(crate) fn bits(r: &RunSummary) -> Vec<u64> {
        let mut b: Vec<u64> = r.metrics.to_array().iter().chain(&r.factors).map(|x| x.to_bits()).collect();
        b.extend([r.diverged as u64, r.steps as u64, r.interrupted as u64]);
        if let Some(f) = r.random_fault {
            b.extend([f.thruster as u64, f.at.to_bits(), f.remaining.to_bits()]);
            b.push(f.known_after.map_or(u64::MAX, f64::to_bits));
        }
        b
    }

    #[test]
    fn every_width_instruction_set_and_thread_count_gives_the_same_bits() {
        // Lagging, rate-limited thrusters, a listed and a random failure, and saturation, so
        // that every per-lane path (failure events, the scalar exact solver) runs; 11 seeds,
        // so every width has a part-filled pack.
        let mut ts = crate::ThrusterLayout::ring(6, 0.35, 1.0, 60.0).unwrap().thrusters().to_vec();
        ts[1].time_constant = 0.15;
        ts[2].rate_limit = Some(300.0);
        let faults = crate::Faults::new(&[crate::ThrusterFault {
            thruster: 5,
            at: 1.0,
            remaining: 0.5,
            known_after: None,
        }])
        .unwrap();
        let sc = Scenario {
            duration: 4.0,
            thrusters: crate::ThrusterLayout::new(&ts).unwrap(),
            faults,
            ..Scenario::paper_simulation()
        };
        let cl = closed_loop(sc, ControllerSpec::SlidingMode(SlidingMode::paper()), AllocationMethod::Exact)
            .with_random_fault(RandomFault { at: (0.5, 3.5), remaining: 0.0, known_after: Some(0.3) })
            .unwrap();
        let seeds = crate::montecarlo::run_seeds(9, 0, 11);
        let all = |out: Vec<RunSummary>| out.iter().map(bits).collect::<Vec<_>>();
        // The reference is the baseline (SSE2, 4 lanes) on one thread; below, AVX2 (4 lanes
        // in one register) and AVX-512 (8 lanes) where this CPU has them, on 1 and 2 threads.
        // The portable array type is not instantiated here: it costs minutes of compile
        // time per kernel and x86-64 never runs it; its operations are checked in lanes::x86.
        let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let reference_runs = one.install(|| crate::montecarlo::sweep_on(Simd::Sse2, &cl, &seeds));
        assert!(reference_runs.iter().any(|r| r.metrics.saturated_fraction > 0.0));
        let reference = all(reference_runs);
        let mut ran = vec![];
        for simd in Simd::ALL.into_iter().filter(|s| s.available()) {
            for threads in [1, 2] {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                let out = pool.install(|| crate::montecarlo::sweep_on(simd, &cl, &seeds));
                assert_eq!(all(out), reference, "{simd:?} on {threads} threads");
            }
            ran.push(simd);
        }
        for (i, &s) in seeds.iter().enumerate() {
            assert_eq!(bits(&cl.run(s, &mut ())), reference[i]);
        }
        // Says which kernels this CPU could check (`cargo test -- --nocapture`).
        println!("bit-identical on {ran:?}; this CPU's best is {:?}", Simd::best());
    }

    #[test]
    fn simd_names_parse_and_an_absent_width_falls_back() {
        for s in Simd::ALL {
            assert_eq!(s.name().parse::<Simd>().unwrap(), s);
            assert!(s.resolved().available());
        }
        assert!("avx".parse::<Simd>().is_err());
        assert_eq!(Simd::Sse2.resolved(), Simd::Sse2);
        assert!(Simd::current().available());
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
