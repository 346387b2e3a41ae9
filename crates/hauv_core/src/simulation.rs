//! The closed loop of one run: current, controller, allocation, thrusters and plant. Control,
//! allocation and current are held over each fixed RK4 step; the thrusters' forces follow
//! their lag within it (docs/model.md §6, §8).

use crate::allocation::{AllocationMethod, AllocationSpec, Allocator};
use crate::control::{ControlStep, Controller, ControllerSpec, WithController};
use crate::current::{CurrentModel, CurrentState};
use crate::dynamics::{Plant, Vehicle};
use crate::energy::{Energy, EnergyAccumulator, PowerCurves};
use crate::error::Result;
use crate::estimation::{Estimation, EstimationBank, EstimationMetrics};
use crate::faults::{RandomFault, ThrusterFault, MAX_FAULTS};
use crate::integrator::{rk4_step, Rhs, Stage};
use crate::lanes::Mask;
use crate::measured::MeasuredCurrent;
use crate::lanes::{clamp_each, mat_vec, sin_cos, splat_matrix, vector_of, LaneKernel, Real, Simd, Wide};
use crate::metrics::{Metrics, MetricsAccumulator, Unallocated, WrenchAccumulator};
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
pub(crate) const MAX_SPEED: f64 = 100.0;

/// The thruster slots a kernel is compiled for when the layout has `count` thrusters: 4 for
/// 3 or 4, 8 for 5 to 8. A slot beyond the layout is a thruster that cannot push (limits 0,
/// a zero column of T, no lag), so it adds exact zeros at the end of every sum and the run
/// is the unpadded one to the bit (but for the sign of a sum whose every term is -0.0,
/// which the padded +0.0 makes +0.0: a zero force either way). Two kernels instead of six
/// per law and lane width cut the copies of the step loop from 90 to 30; the common layouts
/// (4 and 8 thrusters) lose nothing.
pub const fn thruster_slots(count: usize) -> usize {
    debug_assert!(count >= crate::thrusters::MIN_THRUSTERS && count <= crate::thrusters::MAX_THRUSTERS, "a layout has 3 to 8 thrusters");
    if count <= 4 {
        4
    } else {
        8
    }
}

/// Runs `$body` with `$n` bound, as a constant, to [`thruster_slots`] of the layout's
/// thruster count, so that no step loops over a runtime count.
#[macro_export]
macro_rules! with_thruster_slots {
    ($count:expr, $n:ident => $body:expr) => {
        if $crate::simulation::thruster_slots($count) == 4 {
            const $n: usize = 4;
            $body
        } else {
            const $n: usize = 8;
            $body
        }
    };
}

/// Everything one run needs that does not depend on its seed, validated once.
#[derive(Debug, Clone)]
pub struct ClosedLoop {
    pub scenario: Scenario,
    /// The nominal vehicle (the controller's model).
    pub nominal: Vehicle,
    pub controller: Law,
    pub allocation: AllocationSpec,
    /// A failure drawn per run from its seed (Monte Carlo over failures), besides the
    /// scenario's own.
    pub random_fault: Option<RandomFault>,
    /// A measured current in place of the scenario's Gauss-Markov one, the same for every run.
    pub measured_current: Option<std::sync::Arc<MeasuredCurrent>>,
    /// The thrusters' curves, when the layout has any: each run then reports its energy.
    pub power_curves: Option<std::sync::Arc<PowerCurves>>,
    /// What the vehicle measures and how it estimates, unless its law is given the truth.
    pub estimation: Option<std::sync::Arc<Estimation>>,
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
    /// With sensors: the state the law was given this step (`[x, y, psi, u, v, r]`), the
    /// step's measurements (`[x, y, psi, u, v, r, V_x, V_y]`, NaN where a channel gave
    /// none) and the estimator's NEES (NaN but for the EKF).
    pub sensed: Option<(&'a [f64; 6], &'a [f64; crate::sensors::MEASURED], f64)>,
}

/// Receives every step of a run (e.g. to keep the trajectory).
pub trait Observer {
    /// Whether `step` wants to be called; an observer that keeps nothing spares the
    /// kernel the per-lane extraction of every step.
    const RECORDS: bool = true;
    /// A run starts at `state`. It may start again (a batch whose law raised is run again in
    /// halves, see [`ClosedLoop::run_lanes_on`]): an observer then drops what it kept of it.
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
/// thruster slots and lane width, not once more per kind of observer (which tripled the
/// copies). Its calls are made per step only for observers that record (one run of
/// `simulate`, a sweep's kept paths); a sweep that keeps nothing asks `records` once.
pub trait Observers {
    fn records(&self) -> bool;
    /// The start of lane `lane`'s run.
    fn start(&mut self, lane: usize, state: &Vector6<f64>);
    /// Step `rec` of lane `lane`.
    fn step(&mut self, lane: usize, rec: &StepRecord<'_>);
    fn keep_going(&mut self) -> bool;
}

/// What a caller's step gives a pack: a body force to allocate, or each thruster's command.
pub(crate) enum StepInput<T, const N: usize> {
    Force(Vector3<T>),
    Thrust(SVector<T, N>),
}

/// Observers that keep nothing (a plant stepped by its caller, who reads its state).
pub(crate) struct Silent;

impl Observers for Silent {
    fn records(&self) -> bool {
        false
    }
    fn start(&mut self, _: usize, _: &Vector6<f64>) {}
    fn step(&mut self, _: usize, _: &StepRecord<'_>) {}
    fn keep_going(&mut self) -> bool {
        true
    }
}

/// One pack's observers, one per lane.
struct Pack<'a, O>(&'a mut [O]);

impl<O: Observer> Observers for Pack<'_, O> {
    fn records(&self) -> bool {
        O::RECORDS
    }
    fn start(&mut self, lane: usize, state: &Vector6<f64>) {
        if let Some(o) = self.0.get_mut(lane) {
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
#[derive(Debug, Clone, PartialEq)]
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
    /// The law failed this run (a [`BatchLaw`] raised or answered a non-finite force); the
    /// metrics are NaN.
    pub law_failure: Option<LawFailure>,
    /// The run's electrical energy, when the loop has thruster curves (NaN where the
    /// metrics are).
    pub energy: Option<Box<Energy>>,
    /// The run's estimation errors, when the loop has sensors (NaN where the metrics are).
    pub estimation: Option<Box<EstimationMetrics>>,
    /// The wrench the thrusters did not give, when the loop has failures (NaN where the
    /// metrics are).
    pub unallocated: Option<Unallocated>,
    /// When the loop has failures: per failure (the scenario's, then the drawn one), the
    /// time in s from which the allocator knew it (None: it never did within the run).
    pub known_at: Option<Vec<Option<f64>>>,
}

/// Draws the 13 uncertainty factors, factor j uniform on [1 - u_j, 1 + u_j] (paper Sec.
/// IV-A, where every u_j is 0.35). All 13 are drawn whatever the half-ranges, so a factor's
/// draw does not depend on the others' ranges.
pub fn draw_factors<R: Rng + ?Sized>(uncertainty: &[f64; N_FACTORS], rng: &mut R) -> [f64; N_FACTORS] {
    let mut f = [1.0; N_FACTORS];
    for (x, u) in f.iter_mut().zip(uncertainty) {
        let r: f64 = StandardUniform.sample(rng);
        // Exactly 1 when the half-range is 0, whatever r is.
        *x = 1.0 + u * (2.0 * r - 1.0);
    }
    f
}

/// What a design gives its runs instead of drawing it, row i for run i: the uncertainty
/// factors (`FACTOR_NAMES` order) and the current's model (a Gauss-Markov current about the
/// run's own mean speed and direction). What it leaves out is drawn from the run's seed, as
/// is the current's noise and a random failure.
#[derive(Debug, Clone, Copy, Default)]
pub struct Design<'a> {
    pub factors: Option<&'a [[f64; N_FACTORS]]>,
    pub current: Option<&'a [CurrentModel]>,
}

/// The runs to make: one per seed, each drawn from its seed but for what its row of the
/// design gives it. Cheap to copy and to cut into chunks (it borrows the rows).
#[derive(Debug, Clone, Copy)]
pub struct Runs<'a> {
    seeds: &'a [u64],
    design: Design<'a>,
}

impl<'a> Runs<'a> {
    /// Every run drawn from its seed alone.
    pub fn drawn(seeds: &'a [u64]) -> Self {
        Self { seeds, design: Design::default() }
    }

    /// Runs whose rows of `design` say what is not drawn; an error unless every column of
    /// the design has one row per seed.
    pub fn designed(seeds: &'a [u64], design: Design<'a>) -> Result<Self> {
        let rows = [design.factors.map(<[_]>::len), design.current.map(<[_]>::len)];
        match rows.iter().flatten().find(|&&n| n != seeds.len()) {
            Some(&n) => Err(crate::HauvError::Shape {
                name: "design",
                expected: "one row per run",
                got: format!("{n} rows for {} runs", seeds.len()),
            }),
            None => Ok(Self { seeds, design }),
        }
    }

    pub fn len(&self) -> usize {
        self.seeds.len()
    }

    pub fn is_empty(&self) -> bool {
        self.seeds.is_empty()
    }

    pub fn seeds(&self) -> &'a [u64] {
        self.seeds
    }

    /// Runs `range` of these.
    pub fn slice(&self, range: std::ops::Range<usize>) -> Self {
        let d = &self.design;
        Self {
            seeds: &self.seeds[range.clone()],
            design: Design {
                factors: d.factors.map(|f| &f[range.clone()]),
                current: d.current.map(|c| &c[range]),
            },
        }
    }

    /// Consecutive runs, `size` at a time (the last chunk may be shorter).
    pub fn chunks(self, size: usize) -> impl Iterator<Item = Runs<'a>> {
        let n = self.len();
        (0..n.div_ceil(size)).map(move |c| self.slice(c * size..n.min((c + 1) * size)))
    }

    /// The first `at` runs and the rest.
    fn split_at(&self, at: usize) -> (Self, Self) {
        (self.slice(0..at), self.slice(at..self.len()))
    }

    fn seed(&self, i: usize) -> u64 {
        self.seeds[i]
    }

    fn factors(&self, i: usize) -> Option<&'a [f64; N_FACTORS]> {
        self.design.factors.map(|f| &f[i])
    }

    fn current(&self, i: usize) -> Option<&'a CurrentModel> {
        self.design.current.map(|c| &c[i])
    }
}

/// A lane's failures: the scenario's, then the one drawn for its run.
#[derive(Debug, Clone, Copy)]
struct LaneFaults {
    faults: [ThrusterFault; MAX_FAULTS + 1],
    len: usize,
}

impl ClosedLoop {
    pub fn new(scenario: Scenario, controller: impl Into<Law>, allocation: AllocationSpec) -> Result<Self> {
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
            controller: controller.into(),
            allocation,
            random_fault: None,
            measured_current: None,
            power_curves: None,
            estimation: None,
        })
    }

    /// The same loop with sensors and an estimator between the plant and the law
    /// (`estimation`'s sensors perfect and no estimator: the loop as it was, bit for bit).
    pub fn with_estimation(mut self, estimation: Estimation) -> Result<Self> {
        let estimation = Estimation::new(estimation.sensors, estimation.estimator, self.scenario.dt)?;
        self.estimation = (!estimation.is_trivial()).then(|| std::sync::Arc::new(estimation));
        Ok(self)
    }

    /// The same loop with the thrusters' curves: every run also reports its energy
    /// ([`Energy`]); an error unless there is one entry per thruster and each curve's limits
    /// are its thruster's.
    pub fn with_power_curves(mut self, curves: Vec<Option<crate::energy::PowerCurve>>) -> Result<Self> {
        self.power_curves = Some(std::sync::Arc::new(PowerCurves::new(&self.scenario.thrusters, curves)?));
        Ok(self)
    }

    /// The same loop under a measured current instead of the scenario's model; an error if
    /// the record does not last the run.
    pub fn with_measured_current(mut self, current: &MeasuredCurrent) -> Result<Self> {
        current.check_lasts(self.scenario.dt, self.scenario.steps())?;
        self.measured_current = Some(std::sync::Arc::new(current.clone()));
        Ok(self)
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
        for &(kind, (lo, hi)) in fault.kinds() {
            for value in [lo, hi] {
                crate::faults::check_period(kind, value, self.scenario.dt)?;
            }
        }
        self.random_fault = Some(fault);
        Ok(self)
    }

    /// Whether the loop's runs have failures (the scenario lists some, or one is drawn per
    /// run): each run then reports the wrench its thrusters did not give ([`Unallocated`]).
    pub fn has_failures(&self) -> bool {
        !self.scenario.faults.as_slice().is_empty() || self.random_fault.is_some()
    }

    /// Whether a plant's vehicle may be started again in its pack's lane
    /// ([`PackRun::adopt`]): whether nothing in this loop depends on the pack's step count
    /// but the time a caller reads, which the plant keeps per lane. Failures (their events),
    /// a measured current (read at the pack's time), sensors (their sample times) and
    /// thruster curves (their sums) all do.
    pub fn restarts_in_place(&self) -> bool {
        !self.has_failures() && self.measured_current.is_none() && self.estimation.is_none() && self.power_curves.is_none()
    }

    /// The true plant for a draw of uncertainty factors.
    pub fn plant(&self, factors: &[f64; N_FACTORS]) -> Result<Vehicle> {
        Vehicle::new(self.scenario.vehicle.scaled(factors))
    }

    /// The uncertainty factors of the run seeded `seed`: those `given` by a design, else the
    /// scenario's fixed ones, else a draw from the run's own stream.
    pub fn run_factors(&self, seed: u64, given: Option<&[f64; N_FACTORS]>) -> [f64; N_FACTORS] {
        match given.or(self.scenario.factors.as_ref()) {
            Some(f) => *f,
            None => draw_factors(&self.scenario.uncertainty, &mut factor_generator(seed)),
        }
    }

    /// Runs the closed loop for the run seed `seed`, feeding every step to `obs`.
    pub fn run<O: Observer>(&self, seed: u64, obs: &mut O) -> RunSummary {
        self.run_lanes(&[seed], std::slice::from_mut(obs)).swap_remove(0)
    }

    /// Runs `seeds` side by side in SIMD lanes, at the width [`Simd::current`] picks,
    /// `obs[i]` watching seed i. Each run's numbers are those of `run(seeds[i])`: lanes never
    /// interact, and the width changes only the speed.
    pub fn run_lanes<O: Observer>(&self, seeds: &[u64], obs: &mut [O]) -> Vec<RunSummary> {
        self.run_lanes_on(Simd::current(), seeds, obs)
    }

    /// [`Self::run_lanes`] on the kernel compiled for `simd` (or the widest this CPU has, if
    /// it lacks `simd`), `simd.lanes()` runs per pack; a batched law gets all of `seeds` in
    /// one batch.
    pub fn run_lanes_on<O: Observer>(&self, simd: Simd, seeds: &[u64], obs: &mut [O]) -> Vec<RunSummary> {
        self.run_designed_on(simd, Runs::drawn(seeds), obs)
    }

    /// [`Self::run_lanes_on`] for runs of a design (what it gives each run is not drawn).
    pub fn run_designed_on<O: Observer>(&self, simd: Simd, runs: Runs<'_>, obs: &mut [O]) -> Vec<RunSummary> {
        assert_eq!(obs.len(), runs.len());
        let simd = simd.resolved();
        match &self.controller {
            Law::Builtin(_) => {
                let size = simd.lanes();
                runs.chunks(size).zip(obs.chunks_mut(size)).flat_map(|(r, o)| self.run_pack(simd, r, &mut Pack(o))).collect()
            }
            Law::Batched(factory) => self.run_batched(simd, factory.as_ref(), runs, obs),
        }
    }

    /// One batch under a batched law. A law that raises fails every run of its batch still
    /// going, though one run's state may be all it could not handle; so such a batch runs
    /// again in two halves, and so on down to single runs, until only the runs whose law
    /// raises on their own are reported failed. Rows are independent, so a run's numbers do
    /// not depend on its batch: a run retried is the run it would have been. One bad run
    /// costs about three times the batch's law calls; a law that raises for every run at a
    /// later step, about twice as many calls as runs (each ends up alone). A raise at the
    /// first step is not retried: there every row is the same (the start, the target, the
    /// current at time 0), so the law raises for every run alike.
    fn run_batched<O: Observer>(
        &self,
        simd: Simd,
        factory: &dyn BatchLawFactory,
        seeds: Runs<'_>,
        obs: &mut [O],
    ) -> Vec<RunSummary> {
        if seeds.is_empty() {
            return Vec::new();
        }
        let out = self.run_pack(simd, seeds, &mut Pack(obs));
        let raised = out.iter().any(|r| r.law_failure.as_ref().is_some_and(|f| f.whole_batch && f.step > 0));
        // Not after an interruption, or once the law asked to stop (Ctrl-C inside it).
        if seeds.len() == 1 || !raised || out.iter().any(|r| r.interrupted) || factory.cancelled() {
            return out;
        }
        let half = seeds.len() / 2;
        let ((s1, s2), (o1, o2)) = (seeds.split_at(half), obs.split_at_mut(half));
        let mut out = self.run_batched(simd, factory, s1, o1);
        out.extend(self.run_batched(simd, factory, s2, o2));
        out
    }

    /// How many of `runs` runs a sweep on `threads` threads hands one task: a pack for a
    /// built-in law, a batch (many packs, one law call per step) for a batched law.
    pub fn task_size(&self, simd: Simd, runs: usize, threads: usize) -> usize {
        let lanes = simd.resolved().lanes();
        match &self.controller {
            Law::Builtin(_) => lanes,
            Law::Batched(f) => f.batch_size(runs, threads, lanes),
        }
    }

    /// One pack of lanes (or one batch of packs). Not generic, so its kernels are compiled once, in this crate:
    /// a generic caller (each observer type, each crate that runs a loop) would otherwise
    /// instantiate every kernel again.
    #[inline(never)]
    fn run_pack(&self, simd: Simd, seeds: Runs<'_>, obs: &mut dyn Observers) -> Vec<RunSummary> {
        // Two kernels, so that each width's copy of the built-in laws' loops is the function
        // it was before batched laws existed: in one function with the batch driver's copies
        // as well, the built-ins ran about 10 % slower.
        match &self.controller {
            // With sensors a built-in law runs row by row in the batched loop, which alone
            // holds the sensors and estimators: the built-ins' own loop stays the kernel it
            // was (with them in it, even unused, it lost 5 % in callgrind's count), and no
            // law is compiled into a second copy of it.
            Law::Builtin(law) if self.estimation.is_some() => {
                let rows = BuiltinRows { spec: law, nominal: &self.nominal };
                simd.run(BatchKernel { cl: self, factory: &rows, seeds, obs })
            }
            Law::Builtin(law) => simd.run(Kernel { cl: self, law, seeds, obs }),
            Law::Batched(factory) => simd.run(BatchKernel { cl: self, factory: factory.as_ref(), seeds, obs }),
        }
    }

    /// This run's failures: the scenario's, and the one drawn from its seed.
    fn lane_faults(&self, seed: u64) -> (LaneFaults, Option<ThrusterFault>) {
        let listed = self.scenario.faults.as_slice();
        let none = ThrusterFault { thruster: 0, at: 0.0, remaining: 1.0, known_after: None, kind: crate::FaultKind::Loss, value: 0.0, detector: None };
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

    /// Up to L runs, one per lane (spare lanes repeat the first seed), under a built-in law
    /// whose force is computed in the lanes themselves.
    #[inline(always)]
    fn run_with<C: Controller, const N: usize, const L: usize, T: Wide<L>>(
        &self,
        law: &C,
        seeds: Runs<'_>,
        obs: &mut dyn Observers,
    ) -> Vec<RunSummary> {
        let (mut pack, mut x) = PackRun::<N, L, T>::new(self, seeds, obs, 0);
        let mut memory = law.init::<T>();
        for k in 0..pack.steps_total {
            if k % POLL_STEPS == POLL_STEPS - 1 && !obs.keep_going() {
                pack.interrupt();
                break;
            }
            let vc = pack.begin();
            let tau = law.force(&pack.nominal, &memory, &x, &pack.target, &vc);
            pack.step(&mut x, &vc, &tau, obs, |step| law.update(&mut memory, step));
            if pack.done() {
                break;
            }
        }
        pack.finish()
    }

    /// All of `seeds` side by side, packs of L lanes stepped in lockstep, under a law evaluated
    /// once per control step for every run of the batch (`BatchLaw`).
    #[inline(always)]
    fn run_batch<const N: usize, const L: usize, T: Wide<L>>(
        &self,
        law: &mut dyn BatchLaw,
        seeds: Runs<'_>,
        obs: &mut dyn Observers,
    ) -> Vec<RunSummary> {
        // A loop, not a closure: everything the kernel runs must be inlined into the width's
        // `#[target_feature]` copy (a closure is compiled apart, and its lane intrinsics with
        // it: scripts/disasm_hot_loop.sh refuses that).
        let count = seeds.len().div_ceil(L);
        let (mut packs, mut xs): (Vec<PackRun<'_, N, L, T>>, Vec<Vector6<T>>) =
            (Vec::with_capacity(count), Vec::with_capacity(count));
        for (p, s) in seeds.chunks(L).enumerate() {
            let (pack, x) = PackRun::new(self, s, obs, p * L);
            packs.push(pack);
            xs.push(x);
        }
        let mut vcs: Vec<Vector2<T>> = vec![Vector2::zeros(); packs.len()];
        let mut seen: Vec<Option<Vector6<T>>> = vec![None; packs.len()];
        let mut io = BatchBuffers::new(seeds.len(), &self.scenario.target);
        let remembers = law.remembers();
        // Kept here, not in the packs: a pack holds only plain numbers, which the compiler
        // keeps in registers across the built-ins' step loop.
        let mut failures: Vec<Option<LawFailure>> = vec![None; seeds.len()];
        for k in 0..self.scenario.steps() {
            if k % POLL_STEPS == POLL_STEPS - 1 && !obs.keep_going() {
                for pack in packs.iter_mut() {
                    pack.interrupt();
                }
                break;
            }
            for (p, pack) in packs.iter_mut().enumerate() {
                vcs[p] = pack.begin();
                let sensed = pack.sense(&xs[p], &vcs[p]);
                let (state, current) = sensed.as_ref().map_or((&xs[p], &vcs[p]), |(s, c)| (s, c));
                io.gather::<L, T>(p * L, pack.runs, state, current);
                seen[p] = sensed.map(|s| s.0);
            }
            let answer = law.force(k as f64 * self.scenario.dt, &io.state, &io.target, &io.current, &mut io.tau);
            for (p, pack) in packs.iter_mut().enumerate() {
                let x = &mut xs[p];
                match &answer {
                    Err(message) => {
                        let failure = LawFailure { step: k, message: message.as_str().into(), whole_batch: true };
                        for i in (0..pack.runs).filter(|&i| pack.fail(x, i)) {
                            failures[p * L + i] = Some(failure.clone());
                        }
                    }
                    Ok(()) => {
                        for i in (0..pack.runs).filter(|&i| !io.row_is_finite(p * L + i)) {
                            let row = &io.tau[3 * (p * L + i)..3 * (p * L + i) + 3];
                            let message = format!("the law's force for this run is not finite: {row:?}");
                            if pack.fail(x, i) {
                                failures[p * L + i] = Some(LawFailure { step: k, message: message.into(), whole_batch: false });
                            }
                        }
                    }
                }
                // Runs that are over (and spare lanes) get no force: only live rows are read.
                let tau = io.scatter::<L, T>(p * L, pack.runs, &pack.alive);
                let thrust = pack.step(x, &vcs[p], &tau, obs, |_| {});
                pack.predict(&thrust);
                if remembers {
                    io.allocated::<N, L, T>(p * L, pack.runs, &pack.t_mat, &thrust);
                }
            }
            if remembers {
                law.stepped(&io.state, &io.target, &io.tau, &io.allocated, self.scenario.dt);
            }
            if packs.iter().all(|pack| pack.done()) {
                break;
            }
        }
        let mut out: Vec<RunSummary> = Vec::with_capacity(seeds.len());
        for pack in &packs {
            out.extend(pack.finish());
        }
        for (summary, failure) in out.iter_mut().zip(failures) {
            if failure.is_some() {
                summary.metrics = Metrics::nan();
                if let Some(e) = summary.energy.as_mut() {
                    **e = Energy::nan(e.thrusters.len());
                }
                if let Some(e) = summary.estimation.as_mut() {
                    **e = EstimationMetrics::nan();
                }
                if let Some(u) = summary.unallocated.as_mut() {
                    *u = Unallocated::nan();
                }
                summary.law_failure = failure;
            }
        }
        out
    }
}

/// Why a run's law failed, and at which control step (a `BatchLaw` raised or answered a
/// non-finite force).
#[derive(Debug, Clone, PartialEq)]
pub struct LawFailure {
    pub step: usize,
    pub message: std::sync::Arc<str>,
    /// The law raised for its whole batch (rather than answering this run's row with a
    /// non-finite force).
    pub whole_batch: bool,
}

/// A control law evaluated for a whole batch of vehicles at once, once per control step:
/// a law written outside this crate (in Python, or compiled elsewhere) whose call costs too
/// much to be made per vehicle. Arrays are row-major, one row per vehicle: `state` (n x 6,
/// `[x, y, psi, u, v, r]`), `target` (n x 3), `current` (n x 2, earth frame); the law writes
/// `tau` (n x 3, body frame). Rows are independent runs: a law must not mix them, so that a
/// run's numbers do not depend on its batch.
pub trait BatchLaw {
    /// The forces at time `t`; an `Err` fails every run of the batch still going.
    fn force(
        &mut self,
        t: f64,
        state: &[f64],
        target: &[f64],
        current: &[f64],
        tau: &mut [f64],
    ) -> std::result::Result<(), String>;

    /// Whether the law wants [`Self::stepped`] after every step (a law with memory).
    fn remembers(&self) -> bool {
        false
    }

    /// After every step of the batch (when [`Self::remembers`]): the rows' states the law was
    /// given, targets, commanded forces and the forces `T u` allocated for them (n x 3).
    fn stepped(&mut self, _state: &[f64], _target: &[f64], _tau: &[f64], _allocated: &[f64], _dt: f64) {}
}

/// Makes a fresh [`BatchLaw`] for each batch: each batch evaluated concurrently has its own
/// copy of the law and its memory, so results do not depend on threads or chunking.
pub trait BatchLawFactory: Send + Sync {
    /// A law for `n` runs stepped every `dt` seconds, its memory at its start.
    fn make(&self, n: usize, dt: f64) -> std::result::Result<Box<dyn BatchLaw + '_>, String>;

    /// Runs per batch a sweep hands one law call: as many as fit `runs` over `threads`,
    /// whole packs of `lanes` (large batches amortise the call).
    fn batch_size(&self, runs: usize, threads: usize, lanes: usize) -> usize {
        runs.div_ceil(threads.max(1)).div_ceil(lanes).max(1) * lanes
    }

    /// The law asked that no more runs be tried (it saw Ctrl-C): a batch it failed is not
    /// run again in halves.
    fn cancelled(&self) -> bool {
        false
    }
}

/// A built-in law evaluated row by row on f64, as a [`BatchLaw`]: the same operations as in
/// lanes (so the same bits), its memory the three numbers per row a caller's loop keeps,
/// stepped as the lanes step it.
struct BuiltinRows<'a> {
    spec: &'a ControllerSpec,
    nominal: &'a Vehicle,
}

impl BatchLawFactory for BuiltinRows<'_> {
    fn make(&self, n: usize, _dt: f64) -> std::result::Result<Box<dyn BatchLaw + '_>, String> {
        Ok(Box::new(RowsLaw { spec: self.spec, nominal: self.nominal.plant(), memory: vec![Vector3::zeros(); n] }))
    }
}

struct RowsLaw<'a> {
    spec: &'a ControllerSpec,
    nominal: &'a Plant<f64>,
    memory: Vec<Vector3<f64>>,
}

impl BatchLaw for RowsLaw<'_> {
    fn force(&mut self, _t: f64, state: &[f64], target: &[f64], current: &[f64], tau: &mut [f64]) -> std::result::Result<(), String> {
        for (r, m) in self.memory.iter().enumerate() {
            let x = Vector6::from_column_slice(&state[6 * r..6 * r + 6]);
            let goal = Vector3::from_column_slice(&target[3 * r..3 * r + 3]);
            let vc = Vector2::new(current[2 * r], current[2 * r + 1]);
            tau[3 * r..3 * r + 3].copy_from_slice(self.spec.force_with(self.nominal, m, &x, &goal, &vc).as_slice());
        }
        Ok(())
    }

    fn remembers(&self) -> bool {
        true
    }

    fn stepped(&mut self, state: &[f64], target: &[f64], tau: &[f64], allocated: &[f64], dt: f64) {
        for (r, m) in self.memory.iter_mut().enumerate() {
            // ControlStep::saturated, on this row.
            let hold = (0..3).any(|i| {
                let (cmd, got) = (tau[3 * r + i], allocated[3 * r + i]);
                (got - cmd).abs() > crate::control::SATURATED_RTOL * (1.0 + cmd.abs())
            });
            let x = Vector6::from_column_slice(&state[6 * r..6 * r + 6]);
            let goal = Vector3::from_column_slice(&target[3 * r..3 * r + 3]);
            *m = self.spec.advance(m, &x, &goal, dt, hold);
        }
    }
}

/// The law a loop runs.
#[derive(Clone)]
pub enum Law {
    /// A law of this crate, dispatched once per run so the step loop is monomorphised.
    Builtin(ControllerSpec),
    /// A law evaluated once per control step for a whole batch of runs.
    Batched(std::sync::Arc<dyn BatchLawFactory>),
}

impl std::fmt::Debug for Law {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Builtin(spec) => f.debug_tuple("Builtin").field(spec).finish(),
            Self::Batched(_) => f.write_str("Batched(..)"),
        }
    }
}

impl From<ControllerSpec> for Law {
    fn from(spec: ControllerSpec) -> Self {
        Self::Builtin(spec)
    }
}

/// The flat row-major arrays a [`BatchLaw`] reads and writes, and their lanes.
struct BatchBuffers {
    state: Vec<f64>,
    target: Vec<f64>,
    current: Vec<f64>,
    tau: Vec<f64>,
    /// `T u` per row, for a law that remembers (`BatchLaw::stepped`).
    allocated: Vec<f64>,
}

impl BatchBuffers {
    fn new(n: usize, target: &Vector3<f64>) -> Self {
        Self {
            state: vec![0.0; 6 * n],
            target: target.as_slice().repeat(n),
            current: vec![0.0; 2 * n],
            tau: vec![0.0; 3 * n],
            allocated: vec![0.0; 3 * n],
        }
    }

    /// `T u` of a pack's commands into rows `first .. first + runs`.
    #[inline(always)]
    fn allocated<const N: usize, const L: usize, T: Wide<L>>(
        &mut self,
        first: usize,
        runs: usize,
        t: &SMatrix<T, 3, N>,
        u: &SVector<T, N>,
    ) {
        let force = mat_vec(t, u);
        let mut f = [[0.0; L]; 3];
        for j in 0..3 {
            f[j] = force[j].to_array();
        }
        for i in 0..runs {
            for j in 0..3 {
                self.allocated[3 * (first + i) + j] = f[j][i];
            }
        }
    }

    /// Rows `first .. first + runs` from a pack's lanes (each register stored once, not
    /// extracted lane by lane).
    #[inline(always)]
    fn gather<const L: usize, T: Wide<L>>(&mut self, first: usize, runs: usize, x: &Vector6<T>, vc: &Vector2<T>) {
        let (x, vc): ([[f64; L]; 6], [[f64; L]; 2]) =
            (std::array::from_fn(|j| x[j].to_array()), std::array::from_fn(|j| vc[j].to_array()));
        for i in 0..runs {
            let r = first + i;
            for j in 0..6 {
                self.state[6 * r + j] = x[j][i];
            }
            self.current[2 * r] = vc[0][i];
            self.current[2 * r + 1] = vc[1][i];
        }
    }

    fn row_is_finite(&self, r: usize) -> bool {
        self.tau[3 * r..3 * r + 3].iter().all(|v| v.is_finite())
    }

    /// A pack's force from rows `first .. first + runs`, zero in lanes not `alive`.
    #[inline(always)]
    fn scatter<const L: usize, T: Wide<L>>(&self, first: usize, runs: usize, alive: &[bool; L]) -> Vector3<T> {
        Vector3::new(
            self.axis::<L, T>(0, first, runs, alive),
            self.axis::<L, T>(1, first, runs, alive),
            self.axis::<L, T>(2, first, runs, alive),
        )
    }

    /// Component `a` of rows `first .. first + runs` as one lane value, zero where not `alive`.
    #[inline(always)]
    fn axis<const L: usize, T: Wide<L>>(&self, a: usize, first: usize, runs: usize, alive: &[bool; L]) -> T {
        let mut v = [0.0; L];
        for (i, x) in v.iter_mut().enumerate().take(runs) {
            if alive[i] {
                *x = self.tau[3 * (first + i) + a];
            }
        }
        T::from_array(v)
    }
}

/// One pack of up to L runs in flight: everything a run keeps from one control step to the
/// next, so that the step loop can be driven by a built-in law computed in the lanes
/// (`run_with`) or by one law call for a whole batch of packs (`run_batch`) through the same
/// code. Spare lanes repeat the first seed.
pub(crate) struct PackRun<'a, const N: usize, const L: usize, T: Wide<L>> {
    pub(crate) cl: &'a ClosedLoop,
    /// Real runs in this pack (the lanes after them are spare).
    pub(crate) runs: usize,
    /// Index of lane 0 among the observers.
    offset: usize,
    records: bool,
    /// The layout's thrusters (the first of the N slots; the rest push nothing).
    pub(crate) thrusters: usize,
    pub(crate) factors: [[f64; N_FACTORS]; L],
    noise: LaneNormals<L>,
    drawn_fault: [Option<ThrusterFault>; L],
    /// Each lane's failures, listed and drawn.
    fault_count: [usize; L],
    pub(crate) plant_ok: [bool; L],
    plant: Plant<T>,
    /// The controller's model, gathered once.
    pub(crate) nominal: Plant<T>,
    pub(crate) alloc: Allocator<'a, N>,
    pub(crate) t_mat: SMatrix<T, 3, N>,
    bank: ThrusterBank<T, N>,
    acc: MetricsAccumulator<T>,
    /// Whether the step feeds `acc` and `wrench` (a plant's packs report no metrics).
    metrics: bool,
    /// The energy's sums, when the loop has curves (boxed: a pack without stays as small).
    energy: Option<Box<EnergyAccumulator<'a, L>>>,
    /// The sensors and estimators, when the loop has them (boxed, as the energy's sums).
    sensing: Option<Box<EstimationBank<'a>>>,
    /// The unallocated wrench's reduction, when the loop has failures.
    wrench: Option<WrenchAccumulator<T>>,
    current: CurrentState<T>,
    /// The measured current, when the loop has one.
    measured: Option<&'a MeasuredCurrent>,
    draws: bool,
    rest: Vector6<f64>,
    pub(crate) target: Vector3<T>,
    pub(crate) k: usize,
    steps_total: usize,
    pub(crate) steps: [usize; L],
    pub(crate) alive: [bool; L],
    /// Which lanes left their bounds (at any step, the last one included).
    pub(crate) blew_up: [bool; L],
    failed: [bool; L],
    interrupted: bool,
}

impl<'a, const N: usize, const L: usize, T: Wide<L>> PackRun<'a, N, L, T> {
    #[inline(always)]
    /// The pack and its state at the start; the driver keeps the state itself, as a local
    /// the compiler holds in registers across the step loop.
    pub(crate) fn new(cl: &'a ClosedLoop, seeds: Runs<'_>, obs: &mut dyn Observers, offset: usize) -> (Self, Vector6<T>) {
        assert!(!seeds.is_empty() && seeds.len() <= L);
        let sc = &cl.scenario;
        let runs = seeds.len();
        // Spare lanes repeat the first run: they cost nothing extra and never saturate
        // more than a real lane does.
        let lane = |i: usize| if i < runs { i } else { 0 };
        let lane_seed = |i: usize| seeds.seed(lane(i));
        let factors: [[f64; N_FACTORS]; L] =
            std::array::from_fn(|i| cl.run_factors(lane_seed(i), seeds.factors(lane(i))));
        let noise = LaneNormals::<L>::new(std::array::from_fn(|i| current_key(lane_seed(i))));
        let faults: [(LaneFaults, Option<ThrusterFault>); L] = std::array::from_fn(|i| cl.lane_faults(lane_seed(i)));
        let plants: [Result<Vehicle>; L] = std::array::from_fn(|i| cl.plant(&factors[i]));
        let n = sc.steps();
        let dt = sc.dt;
        let mut steps = [n; L];
        // A draw whose mass matrix is not positive definite cannot be simulated: it counts
        // as diverged at step 0 and its lane holds the nominal plant, frozen at the target.
        let alive: [bool; L] = std::array::from_fn(|i| plants[i].is_ok());
        let refs: [&Vehicle; L] = std::array::from_fn(|i| plants[i].as_ref().unwrap_or(&cl.nominal));
        let plant = Plant::<T>::gather(&refs);
        let alloc: Allocator<'_, N> = cl.allocation.for_n::<N>();
        let t_mat: SMatrix<T, 3, N> = splat_matrix(alloc.matrix());
        let bank = ThrusterBank::<T, N>::new(&sc.thrusters, dt, |i| {
            let f = &faults[i].0;
            &f.faults[..f.len]
        });
        let mut acc = MetricsAccumulator::<T>::new(sc.target, 0.5 * n as f64 * dt, dt);
        let models: [CurrentModel; L] = std::array::from_fn(|i| *seeds.current(lane(i)).unwrap_or(&sc.current));
        let current = CurrentModel::start_lanes::<T>(&models, dt);
        // A measured current is not drawn: no normals to make.
        let measured = cl.measured_current.as_deref();
        let draws = current.draws() && measured.is_none();
        let x0 = Vector6::new(sc.start.x, sc.start.y, sc.start.z, 0.0, 0.0, 0.0);
        let rest = Vector6::new(sc.target.x, sc.target.y, sc.target.z, 0.0, 0.0, 0.0);
        let mut x: Vector6<T> = splat_matrix(&x0);
        for (i, _) in alive.iter().enumerate().filter(|(_, a)| !**a) {
            steps[i] = 0;
            set_lane(&mut x, i, &rest);
        }
        acc.sample(0.0, &x);
        for i in 0..runs {
            obs.start(offset + i, &x0);
        }
        let pack = Self {
            cl,
            runs,
            offset,
            records: obs.records(),
            metrics: true,
            thrusters: sc.thrusters.len(),
            factors,
            noise,
            drawn_fault: std::array::from_fn(|i| faults[i].1),
            fault_count: std::array::from_fn(|i| faults[i].0.len),
            plant_ok: alive,
            plant,
            nominal: Plant::<T>::gather(&[&cl.nominal]),
            alloc,
            t_mat,
            bank,
            acc,
            energy: cl.power_curves.as_deref().map(|c| Box::new(EnergyAccumulator::new(c))),
            sensing: cl.estimation.as_deref().map(|e| {
                let seeds: Vec<u64> = (0..runs).map(lane_seed).collect();
                Box::new(EstimationBank::new(e, &cl.nominal, dt, &seeds, &x0))
            }),
            wrench: cl.has_failures().then(|| WrenchAccumulator::new(dt)),
            current,
            measured,
            draws,
            rest,
            target: splat_matrix(&sc.target),
            k: 0,
            steps_total: n,
            steps,
            alive,
            blew_up: [false; L],
            failed: [false; L],
            interrupted: false,
        };
        (pack, x)
    }

    /// Starts the next control step: the failures due now, and the current the law is given.
    #[inline(always)]
    pub(crate) fn begin(&mut self) -> Vector2<T> {
        self.bank.begin_step(self.k);
        if let Some(record) = self.measured {
            // At the step's start, as the model's current (its time as every step's, k dt).
            let [vx, vy] = record.at(self.k as f64 * self.cl.scenario.dt);
            return Vector2::new(T::splat(vx), T::splat(vy));
        }
        let (s, c) = sin_cos(self.current.direction);
        Vector2::new(self.current.speed * c, self.current.speed * s)
    }

    /// The state and current the law is given at this step, when the loop has sensors:
    /// what they measure and the estimator makes of the truth `x` and the true current `vc`
    /// (`None`: the law is given the truth). Spare lanes get the first run's.
    #[inline(always)]
    pub(crate) fn sense(&mut self, x: &Vector6<T>, vc: &Vector2<T>) -> Option<(Vector6<T>, Vector2<T>)> {
        let bank = self.sensing.as_deref_mut()?;
        // Out of the registers and back here, inside the width's copy; the sensors and
        // estimators are scalar code kept out of line (as the energy's), so that the loop
        // without them is the loop it was.
        // Plain loops: nalgebra's map and from_fn, and closures, may be compiled out of line
        // with the lane intrinsics in them (scripts/disasm_hot_loop.sh refuses that).
        let (mut truth, mut current) = ([[0.0; L]; 6], [[0.0; L]; 2]);
        for j in 0..6 {
            truth[j] = x[j].to_array();
        }
        for j in 0..2 {
            current[j] = vc[j].to_array();
        }
        let (mut seen, mut handed) = ([[0.0; L]; 6], [[0.0; L]; 2]);
        bank.observe_lanes(self.k, &truth, &current, &mut seen, &mut handed);
        // A run whose estimator blew up has diverged (its law is handed the truth meanwhile,
        // and is given no force from here on).
        for i in 0..self.runs {
            if self.alive[i] && bank.broken(i) {
                self.alive[i] = false;
                self.blew_up[i] = true;
                self.steps[i] = self.k;
            }
        }
        let (mut state, mut water) = (*x, *vc);
        for r in 0..6 {
            state[r] = T::from_array(seen[r]);
        }
        for r in 0..2 {
            water[r] = T::from_array(handed[r]);
        }
        Some((state, water))
    }

    /// Lane i's electrical energy so far (Wh) and power at the last step (W), when the loop
    /// has curves.
    pub(crate) fn energy_so_far(&self, i: usize) -> Option<(f64, f64)> {
        self.energy.as_deref().map(|e| e.so_far(i, self.cl.scenario.dt))
    }

    /// Lane i's estimate, measurement (NaN where no sample) and NEES at this step, when the
    /// loop has sensors (after [`Self::sense`]).
    pub(crate) fn sensed(&self, i: usize) -> Option<([f64; 6], [f64; crate::sensors::MEASURED], f64)> {
        self.sensing.as_deref().map(|b| b.record(i))
    }

    /// After [`Self::step`] with the thrusters' commands `thrust`: the estimators move on to
    /// the next step (when the loop has sensors).
    #[inline(always)]
    pub(crate) fn predict(&mut self, thrust: &SVector<T, N>) {
        if let Some(bank) = self.sensing.as_deref_mut() {
            let (lo, hi) = self.bank.command_box();
            let (mut u, mut l, mut h) = ([[0.0; L]; N], [[0.0; L]; N], [[0.0; L]; N]);
            for j in 0..N {
                u[j] = thrust[j].to_array();
                l[j] = lo[j].to_array();
                h[j] = hi[j].to_array();
            }
            bank.predict_lanes(self.k - 1, self.alloc.matrix(), &u, &l, &h);
        }
    }

    /// Ends the step `begin` started (current `vc`) under the law's force `tau`, moving the
    /// state `x` on: allocation, the thrusters, one RK4 step, the metrics and the current's
    /// next value. `after` sees what the step commanded and allocated before the state moves
    /// on (a law's memory is stepped there).
    #[inline(always)]
    pub(crate) fn step(
        &mut self,
        x: &mut Vector6<T>,
        vc: &Vector2<T>,
        tau: &Vector3<T>,
        obs: &mut dyn Observers,
        after: impl FnOnce(&ControlStep<'_, T, N>),
    ) -> SVector<T, N> {
        let method = self.cl.allocation.method;
        let (lo, hi) = self.bank.command_box();
        let thrust = self.alloc.allocate(tau, lo, hi, method);
        self.apply(x, vc, tau, thrust, method != AllocationMethod::Pinv, obs, after);
        thrust
    }

    /// [`Self::step`] under a force, or with each thruster's command `u` given instead of a
    /// body force (a caller's own allocation, `hauv.Plant.step(thrust=...)`): `u` is clamped
    /// into this step's command box (the known limits, narrowed by the rate limits) and then
    /// goes through the thrusters as an allocated command does; the force it stands for,
    /// `T u`, is what the step records as commanded. Returns the commands the thrusters got.
    /// One function for both, so a plant's kernel holds one copy of the step.
    #[inline(always)]
    pub(crate) fn step_input(&mut self, x: &mut Vector6<T>, vc: &Vector2<T>, input: &StepInput<T, N>) -> SVector<T, N> {
        let method = self.cl.allocation.method;
        let (lo, hi) = self.bank.command_box();
        let (tau, thrust, within_box) = match input {
            StepInput::Force(tau) => (*tau, self.alloc.allocate(tau, lo, hi, method), method != AllocationMethod::Pinv),
            StepInput::Thrust(u) => {
                let thrust = clamp_each(u, lo, hi);
                (mat_vec(&self.t_mat, &thrust), thrust, true)
            }
        };
        self.apply(x, vc, &tau, thrust, within_box, &mut Silent, |_| {});
        thrust
    }

    /// The rest of a step once the thrusters' commands are known (`within_box`: they lie
    /// in this step's command box).
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn apply(
        &mut self,
        x: &mut Vector6<T>,
        vc: &Vector2<T>,
        tau: &Vector3<T>,
        thrust: SVector<T, N>,
        within_box: bool,
        obs: &mut dyn Observers,
        after: impl FnOnce(&ControlStep<'_, T, N>),
    ) {
        let (dt, k, offset) = (self.cl.scenario.dt, self.k, self.offset);
        let vc = *vc;
        let set = self.bank.deliver(&thrust, within_box);
        // The thrusters' forces at the step's start (what the run records) and the body
        // force over the step: held, or three RK4 samples of the lag.
        let (plant, t_mat) = (&self.plant, &self.t_mat);
        let (actual, end, mut next) = if self.bank.lags() {
            let (at_start, [start, mid, end]) = self.bank.lag(&set);
            let (a, b, c) = (mat_vec(t_mat, &start), mat_vec(t_mat, &mid), mat_vec(t_mat, &end));
            (at_start, end, rk4_step(x, dt, &HeldInputs { plant, forces: [&a, &b, &c], vc: &vc }))
        } else {
            let a = mat_vec(t_mat, &set);
            (set, set, rk4_step(x, dt, &HeldInputs { plant, forces: [&a, &a, &a], vc: &vc }))
        };
        if self.bank.watching() {
            // Out of the registers here, inside the width's copy (plain loops, as `sense`).
            let (mut u, mut f) = ([[0.0; L]; N], [[0.0; L]; N]);
            for j in 0..N {
                u[j] = thrust[j].to_array();
                f[j] = end[j].to_array();
            }
            self.bank.check_residuals(k, &u, &f);
        }
        after(&ControlStep { state: x, target: &self.target, commanded: tau, thrust: &thrust, t: t_mat, dt });
        let t = (k + 1) as f64 * dt;
        // Lanes that diverge leave NaN or huge values in the accumulator; their metrics
        // are reported as NaN below, whatever the accumulator holds.
        if self.metrics {
            self.acc.step(tau, &thrust, &actual, &self.bank.saturated_at_lo, &self.bank.saturated_at_hi);
        }
        if let Some(e) = self.energy.as_deref_mut() {
            // Each lane's forces out of the registers here, inside the width's copy; the
            // curves are scalar code, kept out of line so that a loop without them is the
            // loop it was.
            let forces: [[f64; L]; N] = std::array::from_fn(|i| actual[i].to_array());
            e.step(&forces);
        }
        if let Some(w) = self.wrench.as_mut().filter(|_| self.metrics) {
            w.step(tau, &mat_vec(t_mat, &actual));
        }
        if self.records {
            for i in (0..self.runs).filter(|&i| self.alive[i]) {
                let (u, f) = (lane(&thrust, i), lane(&actual, i));
                let sensed = self.sensing.as_deref().map(|b| b.record(i));
                obs.step(offset + i, &StepRecord {
                    t,
                    tau: &lane(tau, i),
                    thrust: &u.as_slice()[..self.thrusters],
                    thrust_actual: &f.as_slice()[..self.thrusters],
                    current: &lane(&vc, i),
                    next: &lane(&next, i),
                    sensed: sensed.as_ref().map(|(s, m, e)| (s, m, *e)),
                });
            }
        }
        let bounded = bounded(&next).bitmask();
        for i in 0..L {
            if self.alive[i] && bounded & (1 << i) == 0 {
                self.alive[i] = false;
                self.blew_up[i] = true;
                self.steps[i] = k + 1;
                set_lane(&mut next, i, &self.rest);
            }
        }
        if self.metrics {
            self.acc.sample(t, &next);
        }
        // Every lane's current moves on, a dead lane's too (its numbers are not reported):
        // a lane's noise is a function of its seed and the step alone.
        if self.draws {
            let (a, b) = self.noise.next_pair();
            self.current.advance((T::from_array(a), T::from_array(b)));
        }
        *x = next;
        self.k += 1;
    }

    /// Lane `i` becomes lane `j` of `fresh`, a pack of the same loop made at its start (and
    /// begun): from this pack's next step on it is `fresh`'s vehicle, step for step, its
    /// state and current (which the plant keeps beside the pack) moved by the caller. The
    /// other lanes go on. A plant's packs only: the metrics are not moved (they report
    /// none), and only where [`ClosedLoop::restarts_in_place`].
    pub(crate) fn adopt(&mut self, i: usize, fresh: &Self, j: usize) {
        debug_assert!(self.cl.restarts_in_place() && i < self.runs && j < fresh.runs && !self.metrics);
        debug_assert_eq!(self.draws, fresh.draws, "one loop's packs draw alike");
        self.factors[i] = fresh.factors[j];
        self.noise.restart_lane(i, fresh.noise.key(j));
        self.drawn_fault[i] = fresh.drawn_fault[j];
        self.fault_count[i] = fresh.fault_count[j];
        self.plant_ok[i] = fresh.plant_ok[j];
        self.plant.copy_lane(i, &fresh.plant, j);
        self.bank.copy_lane(i, &fresh.bank, j);
        self.current.copy_lane(i, &fresh.current, j);
        // In this pack's steps, as the kernel counts them (the plant subtracts the lane's start).
        self.steps[i] = self.k + fresh.steps[j];
        self.alive[i] = fresh.alive[j];
        self.blew_up[i] = fresh.blew_up[j];
        self.failed[i] = fresh.failed[j];
    }

    /// The pack's steps no longer feed its metrics (a plant's packs, which never report
    /// them): a step the less to do, and its accumulators' bytes no longer read.
    pub(crate) fn without_metrics(&mut self) {
        self.metrics = false;
    }

    /// Whether every real run is over (spare lanes repeat the first, so they are too).
    #[inline(always)]
    pub(crate) fn done(&self) -> bool {
        !self.alive[..self.runs].iter().any(|&a| a)
    }

    /// An observer stopped the runs before step `k`.
    #[inline(always)]
    fn interrupt(&mut self) {
        self.interrupted = true;
        for i in (0..L).filter(|&i| self.alive[i]) {
            self.steps[i] = self.k;
        }
    }

    /// Lane `i`'s law failed at this step: the run ends here, held at rest. Whether it was
    /// still going (the caller keeps why it failed).
    #[inline(always)]
    pub(crate) fn fail(&mut self, x: &mut Vector6<T>, i: usize) -> bool {
        let going = self.alive[i];
        if going {
            self.alive[i] = false;
            self.failed[i] = true;
            self.steps[i] = self.k;
            set_lane(x, i, &self.rest);
        }
        going
    }

    /// The runs' summaries (a failed run's `law_failure` is its caller's to fill in).
    #[inline(always)]
    pub(crate) fn finish(&self) -> Vec<RunSummary> {
        // Out of the lanes here, inside the width's copy: the collect below may be compiled
        // out of line, and then must not touch a lane.
        let wrench: Option<[Unallocated; L]> = self.wrench.as_ref().map(|w| w.lanes());
        (0..self.runs)
            .map(|i| {
                let diverged = self.blew_up[i] || !self.plant_ok[i];
                let over = diverged || self.interrupted || self.failed[i];
                RunSummary {
                    metrics: if over { Metrics::nan() } else { self.acc.finish(i) },
                    factors: self.factors[i],
                    diverged,
                    steps: self.steps[i],
                    random_fault: self.drawn_fault[i],
                    interrupted: self.interrupted,
                    law_failure: None,
                    energy: self.energy.as_deref().map(|e| {
                        Box::new(if over { e.nan() } else { e.finish(i, self.cl.scenario.dt) })
                    }),
                    estimation: self.sensing.as_deref().map(|b| {
                        Box::new(if over { EstimationMetrics::nan() } else { b.finish(i) })
                    }),
                    unallocated: wrench.map(|w| if over { Unallocated::nan() } else { w[i] }),
                    known_at: self.wrench.is_some().then(|| {
                        let dt = self.cl.scenario.dt;
                        let known = self.bank.known_steps(i, self.fault_count[i]);
                        known.iter().map(|&s| (s < self.steps[i]).then(|| s as f64 * dt)).collect()
                    }),
                }
            })
            .collect()
    }
}

/// Up to L runs of one loop, for [`Simd::run`]: the law and the thruster slots are
/// dispatched here, inside the width's `#[target_feature]` copy, so that the whole step loop
/// is compiled for them. (One loop for every built-in law, the law matched at each step, was
/// tried on 2026-12-21: it built in a fifth less time but ran the paper's SMC about 5 % slower, and
/// with the laws' memories as three numbers per lane the super-twisting law ran 5x slower.)
struct Kernel<'a> {
    cl: &'a ClosedLoop,
    law: &'a ControllerSpec,
    seeds: Runs<'a>,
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
                let Kernel { cl, seeds, obs, .. } = self.0;
                with_thruster_slots!(cl.scenario.thrusters.len(), N => cl.run_with::<C, N, L, T>(law, seeds, obs))
            }
        }
        self.law.with(ForLaw::<L, T>(self, std::marker::PhantomData))
    }
}

/// All of a batch's runs under a batched law, for [`Simd::run`]: the thruster slots are
/// dispatched inside the width's copy, as for the built-ins.
struct BatchKernel<'a> {
    cl: &'a ClosedLoop,
    factory: &'a dyn BatchLawFactory,
    seeds: Runs<'a>,
    obs: &'a mut dyn Observers,
}

impl LaneKernel for BatchKernel<'_> {
    type Output = Vec<RunSummary>;
    #[inline(always)]
    fn run<const L: usize, T: Wide<L>>(self) -> Vec<RunSummary> {
        let BatchKernel { cl, factory, seeds, obs } = self;
        // A law that cannot even be set up fails every run before its first step.
        let mut law: Box<dyn BatchLaw + '_> =
            factory.make(seeds.len(), cl.scenario.dt).unwrap_or_else(|message| Box::new(Refused(message)));
        with_thruster_slots!(cl.scenario.thrusters.len(), N => cl.run_batch::<N, L, T>(law.as_mut(), seeds, obs))
    }
}

/// The law of a batch whose factory failed: it fails every run at its first step.
struct Refused(String);

impl BatchLaw for Refused {
    fn force(&mut self, _: f64, _: &[f64], _: &[f64], _: &[f64], _: &mut [f64]) -> std::result::Result<(), String> {
        Err(self.0.clone())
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
    /// With sensors, per step: the state the law was given (6), the measurements (8, NaN
    /// where none came) and the EKF's NEES.
    pub seen: Vec<f64>,
    pub measured: Vec<f64>,
    pub nees: Vec<f64>,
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
            seen: Vec::new(),
            measured: Vec::new(),
            nees: Vec::new(),
        }
    }

    /// Bytes that `with_capacity` asks for (and, with sensors, what they add), so a caller
    /// can refuse a run too long to keep.
    pub fn bytes_for(steps: usize, thrusters: usize, sensed: bool) -> Option<usize> {
        let per_step = 1 + 6 + 3 + 2 * thrusters + 2 + if sensed { 6 + crate::sensors::MEASURED + 1 } else { 0 };
        steps.checked_add(1)?.checked_mul(per_step)?.checked_mul(8)
    }
}

impl Observer for Trajectory {
    fn start(&mut self, state: &Vector6<f64>) {
        for v in [
            &mut self.t,
            &mut self.state,
            &mut self.tau,
            &mut self.thrust,
            &mut self.thrust_actual,
            &mut self.current,
            &mut self.seen,
            &mut self.measured,
            &mut self.nees,
        ] {
            v.clear();
        }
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
        if let Some((seen, measured, nees)) = rec.sensed {
            self.seen.extend_from_slice(seen);
            self.measured.extend_from_slice(measured);
            self.nees.push(nees);
        }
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
            uncertainty: [0.0; crate::params::N_FACTORS],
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
    fn energy_is_the_same_at_every_width_and_the_recorded_thrusts_through_the_curves() {
        use crate::energy::PowerCurve;
        let curve = || {
            let c = [-1.0, -0.5, -0.0625, 0.0625, 0.3, 0.6, 1.0];
            PowerCurve::new(&c, &[-30.0, -10.0, 0.0, 0.0, 10.0, 10.0, 40.0], &[12.0, 4.0, 0.0, 0.0, 3.0, 5.0, 15.0], 16.0)
                .unwrap()
        };
        let mut ts = crate::ThrusterLayout::paper().thrusters().to_vec();
        for (i, t) in ts.iter_mut().enumerate() {
            (t.forward_max, t.reverse_max, t.time_constant) = (40.0, 30.0, 0.05 * i as f64);
        }
        let sc = Scenario { duration: 4.0, thrusters: crate::ThrusterLayout::new(&ts).unwrap(), ..Scenario::paper_simulation() };
        let plain = closed_loop(sc, ControllerSpec::SlidingMode(SlidingMode::paper()), AllocationMethod::Exact);
        let cl = plain.clone().with_power_curves(vec![Some(curve()), Some(curve()), None, Some(curve())]).unwrap();
        let seeds = [3, 4, 5, 6, 7, 8, 9, 10, 11];
        // Compared as text: the thruster without a curve has NaN energy (Debug prints every
        // other value to the bit).
        let text = |r: &[RunSummary]| format!("{r:?}");
        let base = cl.run_lanes_on(Simd::Sse2, &seeds, &mut [(); 9]);
        for simd in Simd::ALL {
            assert_eq!(text(&cl.run_lanes_on(simd, &seeds, &mut [(); 9])), text(&base), "{simd:?}");
        }
        for (i, &s) in seeds.iter().enumerate().take(3) {
            let mut traj = Trajectory::with_capacity(400, 4);
            let one = cl.run(s, &mut traj);
            assert_eq!(text(std::slice::from_ref(&one)), text(&base[i..i + 1]));
            // The same run without curves: the same numbers, no energy.
            let without = plain.run(s, &mut ());
            assert_eq!((without.metrics, &without.factors), (one.metrics, &one.factors));
            assert!(without.energy.is_none());
            // Rectangle rule over the recorded forces (each step's start) through the curve.
            let e = one.energy.as_deref().unwrap();
            let p: Vec<[f64; 4]> = traj
                .thrust_actual
                .chunks(4)
                .map(|f| [curve().power(f[0]), curve().power(f[1]), 0.0, curve().power(f[3])])
                .collect();
            let total: f64 = p.iter().map(|r| r[0] + r[1] + r[3]).sum();
            assert!((e.energy_wh - total * 0.01 / 3600.0).abs() <= 1e-12 * e.energy_wh, "{e:?}");
            assert!((e.thrusters[3][0] - p.iter().map(|r| r[3]).sum::<f64>() * 0.01 / 3600.0).abs() < 1e-12);
            assert!(e.thrusters[2][0].is_nan() && e.peak_power_w > 0.0 && e.peak_power_w <= 3.0 * 16.0 * 15.0);
        }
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
            kind: crate::FaultKind::Loss,
            value: 0.0,
            detector: None,
        }])
        .unwrap();
        let sc = Scenario {
            duration: 6.0,
            thrusters: crate::ThrusterLayout::new(&ts).unwrap(),
            faults,
            ..Scenario::paper_simulation()
        };
        let cl = closed_loop(sc, ControllerSpec::SlidingMode(SlidingMode::paper()), AllocationMethod::Exact)
            .with_random_fault(RandomFault::single((1.0, 5.0), 0.0, Some(0.3), crate::FaultKind::Loss, 0.0))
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

    /// A layout's runs under law `C` in N thruster slots (any N from its count up), at the
    /// baseline width: every bit of their summaries and trajectories.
    struct InSlots<'a, C, const N: usize>(&'a ClosedLoop, &'a C, &'a [u64]);

    type Bits = (Vec<Vec<u64>>, Vec<[Vec<u64>; 5]>);

    impl<C: Controller, const N: usize> LaneKernel for InSlots<'_, C, N> {
        type Output = Bits;
        fn run<const L: usize, T: Wide<L>>(self) -> Bits {
            let InSlots(cl, law, seeds) = self;
            let mut paths = vec![Trajectory::default(); seeds.len()];
            let runs = cl.run_with::<C, N, L, T>(law, Runs::drawn(seeds), &mut Pack(&mut paths));
            (runs.iter().map(bits).collect(), paths.iter().map(path_bits).collect())
        }
    }

    /// What the kernel runs for `cl` at the baseline width, its layout in its thruster slots.
    fn as_run(cl: &ClosedLoop, seeds: &[u64]) -> Bits {
        let mut paths = vec![Trajectory::default(); seeds.len()];
        let runs = cl.run_lanes_on(Simd::Sse2, seeds, &mut paths);
        (runs.iter().map(bits).collect(), paths.iter().map(path_bits).collect())
    }

    fn path_bits(p: &Trajectory) -> [Vec<u64>; 5] {
        [&p.state, &p.tau, &p.thrust, &p.thrust_actual, &p.current].map(|v| v.iter().map(|x| x.to_bits()).collect())
    }

    /// Weak, lagging and rate-limited thrusters, a listed failure and a random one, so that
    /// the exact solver, the failure events and the lag all run.
    fn demanding(n: usize, law: ControllerSpec, method: AllocationMethod) -> ClosedLoop {
        let mut ts = crate::ThrusterLayout::ring(n, 0.35, 1.0, 25.0).unwrap().thrusters().to_vec();
        ts[1].time_constant = 0.15;
        ts[2].rate_limit = Some(300.0);
        ts[0].reverse_max = 15.0;
        let faults = crate::Faults::new(&[crate::ThrusterFault {
            thruster: n - 1,
            at: 1.0,
            remaining: 0.3,
            known_after: Some(0.4),
            kind: crate::FaultKind::Loss,
            value: 0.0,
            detector: None,
        }])
        .unwrap();
        let sc = Scenario {
            duration: 3.0,
            thrusters: crate::ThrusterLayout::new(&ts).unwrap(),
            faults,
            ..Scenario::paper_simulation()
        };
        closed_loop(sc, law, method)
            .with_random_fault(RandomFault::single((0.5, 2.5), 0.0, Some(0.3), crate::FaultKind::Loss, 0.0))
            .unwrap()
    }

    // Three runs in a pack of four: a spare lane too.
    const SEEDS: [u64; 3] = [3, 4, 5];

    #[test]
    fn a_layout_in_padded_thruster_slots_runs_to_its_unpadded_bits() {
        let smc = SlidingMode::paper();
        for n in [3, 5, 6, 7] {
            for method in [AllocationMethod::Exact, AllocationMethod::Clip, AllocationMethod::Pinv] {
                let cl = demanding(n, smc.into(), method);
                let fit = match n {
                    3 => Simd::run_baseline(InSlots::<_, 3>(&cl, &smc, &SEEDS)),
                    5 => Simd::run_baseline(InSlots::<_, 5>(&cl, &smc, &SEEDS)),
                    6 => Simd::run_baseline(InSlots::<_, 6>(&cl, &smc, &SEEDS)),
                    _ => Simd::run_baseline(InSlots::<_, 7>(&cl, &smc, &SEEDS)),
                };
                assert!(thruster_slots(n) > n);
                assert_eq!(fit.1[0][2].len(), n * cl.scenario.steps(), "a step records the layout's thrusters only");
                assert!(fit == as_run(&cl, &SEEDS), "{n} thrusters, {method:?}: the padded kernel differs");
            }
            // The exact solver ran (saturated steps), so the padded slots went through it.
            let cl = demanding(n, smc.into(), AllocationMethod::Exact);
            assert!(cl.run(3, &mut ()).metrics.saturated_fraction > 0.0, "{n} thrusters never saturate");
        }
    }

    /// Every bit of a summary (`==` on floats hides NaN payloads and the sign of zero).
    pub(crate) fn bits(r: &RunSummary) -> Vec<u64> {
        let mut b: Vec<u64> = r.metrics.to_array().iter().chain(&r.factors).map(|x| x.to_bits()).collect();
        b.extend([r.diverged as u64, r.steps as u64, r.interrupted as u64]);
        if let Some(f) = r.random_fault {
            b.extend([f.thruster as u64, f.at.to_bits(), f.remaining.to_bits()]);
            b.push(f.known_after.map_or(u64::MAX, f64::to_bits));
        }
        b.push(r.law_failure.as_ref().map_or(u64::MAX, |f| f.step as u64));
        // A loop with failures: the unallocated wrench too.
        if let Some(u) = r.unallocated {
            b.extend(u.to_array().map(f64::to_bits));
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
            kind: crate::FaultKind::Loss,
            value: 0.0,
            detector: None,
        }])
        .unwrap();
        let sc = Scenario {
            duration: 4.0,
            thrusters: crate::ThrusterLayout::new(&ts).unwrap(),
            faults,
            ..Scenario::paper_simulation()
        };
        let cl = closed_loop(sc, ControllerSpec::SlidingMode(SlidingMode::paper()), AllocationMethod::Exact)
            .with_random_fault(RandomFault::single((0.5, 3.5), 0.0, Some(0.3), crate::FaultKind::Loss, 0.0))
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
        // Failures: every run reports what its thrusters did not give (in `bits`, so compared
        // at every width below); the same loop without them reports nothing of it.
        assert!(reference_runs.iter().all(|r| r.unallocated.is_some_and(|u| u.max_force_n > 0.0 && u.impulse_ns > 0.0)));
        let plain = ClosedLoop { random_fault: None, scenario: Scenario { faults: crate::Faults::none(), ..cl.scenario }, ..cl.clone() };
        assert!(!plain.has_failures() && plain.run(seeds[0], &mut ()).unallocated.is_none());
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
    fn failure_kinds_give_the_same_bits_on_every_width_and_thread_count() {
        // A stuck thruster known after 0.3 s, a drive-off never known, an intermittent one
        // (period 0.7 s) and a random stuck failure per run, with lag and a rate limit.
        use crate::FaultKind::{DriveOff, Intermittent, Stuck};
        let mut ts = crate::ThrusterLayout::ring(6, 0.35, 1.0, 60.0).unwrap().thrusters().to_vec();
        ts[1].time_constant = 0.15;
        ts[2].rate_limit = Some(300.0);
        let f = |thruster, at, known_after, kind, value| crate::ThrusterFault {
            kind,
            value,
            ..crate::ThrusterFault::loss(thruster, at, 0.0, known_after)
        };
        let faults = crate::Faults::new(&[
            f(5, 1.0, Some(0.3), Stuck, 0.4),
            f(1, 1.5, None, DriveOff, -0.8),
            f(3, 0.5, Some(2.0), Intermittent, 0.7),
        ])
        .unwrap();
        let sc = Scenario {
            duration: 4.0,
            thrusters: crate::ThrusterLayout::new(&ts).unwrap(),
            faults,
            ..Scenario::paper_simulation()
        };
        let rf =
            RandomFault::single((0.5, 3.5), 0.0, Some(0.3), Stuck, 1.0);
        let cl = closed_loop(sc, ControllerSpec::SlidingMode(SlidingMode::paper()), AllocationMethod::Exact)
            .with_random_fault(rf)
            .unwrap();
        let seeds = crate::montecarlo::run_seeds(9, 0, 11);
        let all = |out: Vec<RunSummary>| out.iter().map(bits).collect::<Vec<_>>();
        let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let reference = all(one.install(|| crate::montecarlo::sweep_on(Simd::Sse2, &cl, &seeds)));
        for simd in Simd::ALL.into_iter().filter(|s| s.available()) {
            for threads in [1, 2] {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                let out = pool.install(|| crate::montecarlo::sweep_on(simd, &cl, &seeds));
                assert_eq!(all(out), reference, "{simd:?} on {threads} threads");
            }
        }
        for (i, &s) in seeds.iter().enumerate() {
            assert_eq!(bits(&cl.run(s, &mut ())), reference[i]);
        }
    }

    /// How [`RowPd`] fails, at control step `.0`.
    #[derive(Clone, Copy)]
    enum Fail {
        /// It raises, whatever its batch.
        Raise(usize),
        /// It answers NaN for row `.1` of its batch.
        NanRow(usize, usize),
        /// It raises when a row of its batch is the state `.1` (one run's, to the bit).
        RaiseOn(usize, [f64; 6]),
    }

    /// PD written as a batch law over flat rows, as a law from outside the crate would be;
    /// `fail` makes it fail at a step.
    struct RowPd {
        pd: Pd,
        model: Plant<f64>,
        fail: Option<Fail>,
        dt: f64,
    }

    impl BatchLaw for RowPd {
        fn force(&mut self, t: f64, x: &[f64], g: &[f64], c: &[f64], tau: &mut [f64]) -> std::result::Result<(), String> {
            let step = (t / self.dt).round() as usize;
            for r in 0..x.len() / 6 {
                let f = self.pd.force(
                    &self.model,
                    &(),
                    &Vector6::from_column_slice(&x[6 * r..6 * r + 6]),
                    &Vector3::from_column_slice(&g[3 * r..3 * r + 3]),
                    &Vector2::from_column_slice(&c[2 * r..2 * r + 2]),
                );
                tau[3 * r..3 * r + 3].copy_from_slice(f.as_slice());
            }
            match self.fail {
                Some(Fail::Raise(at)) if at == step => Err("boom".into()),
                Some(Fail::NanRow(at, row)) if at == step && row < x.len() / 6 => {
                    tau[3 * row + 1] = f64::NAN;
                    Ok(())
                }
                Some(Fail::RaiseOn(at, bad)) if at == step && x.chunks(6).any(|row| row == bad) => {
                    Err("that state".into())
                }
                _ => Ok(()),
            }
        }
    }

    struct RowPdLaw(Option<Fail>);

    impl BatchLawFactory for RowPdLaw {
        fn make(&self, _n: usize, dt: f64) -> std::result::Result<Box<dyn BatchLaw + '_>, String> {
            let model = Plant::gather(&[&Vehicle::paper()]);
            Ok(Box::new(RowPd { pd: Pd::default(), model, fail: self.0, dt }))
        }
    }

    fn hard_scenario() -> (Scenario, RandomFault) {
        let mut ts = crate::ThrusterLayout::ring(6, 0.35, 1.0, 60.0).unwrap().thrusters().to_vec();
        ts[1].time_constant = 0.15;
        ts[2].rate_limit = Some(300.0);
        let faults =
            crate::Faults::new(&[crate::ThrusterFault { thruster: 5, at: 1.0, remaining: 0.5, known_after: None, kind: crate::FaultKind::Loss, value: 0.0, detector: None }])
                .unwrap();
        let sc = Scenario {
            duration: 4.0,
            thrusters: crate::ThrusterLayout::new(&ts).unwrap(),
            faults,
            start: Vector3::new(1.5, -1.0, 0.4),
            ..Scenario::paper_simulation()
        };
        (sc, RandomFault::single((0.5, 3.5), 0.0, Some(0.3), crate::FaultKind::Loss, 0.0))
    }

    #[test]
    fn a_batched_law_gives_the_builtins_bits_on_every_width_and_thread_count() {
        let (sc, rf) = hard_scenario();
        let builtin = closed_loop(sc, ControllerSpec::Pd(Pd::default()), AllocationMethod::Exact)
            .with_random_fault(rf)
            .unwrap();
        let mut batched = builtin.clone();
        batched.controller = Law::Batched(std::sync::Arc::new(RowPdLaw(None)));
        let seeds = crate::montecarlo::run_seeds(3, 0, 19);
        let all = |out: Vec<RunSummary>| out.iter().map(bits).collect::<Vec<_>>();
        let reference = all(crate::montecarlo::sweep_on(Simd::Sse2, &builtin, &seeds));
        assert!(builtin.run(seeds[0], &mut ()).metrics.saturated_fraction > 0.0);
        for simd in Simd::ALL.into_iter().filter(|s| s.available()) {
            for threads in [1, 2] {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                let out = pool.install(|| crate::montecarlo::sweep_on(simd, &batched, &seeds));
                assert_eq!(all(out), reference, "{simd:?} on {threads} threads");
            }
        }
        // A single run is a batch of one, and its trajectory the built-in's.
        let (mut a, mut b) = (Trajectory::default(), Trajectory::default());
        assert_eq!(bits(&batched.run(seeds[4], &mut a)), reference[4]);
        builtin.run(seeds[4], &mut b);
        assert_eq!((a.state, a.thrust), (b.state, b.thrust));
    }

    #[test]
    fn a_law_that_fails_ends_its_runs_only_and_says_where() {
        let (sc, _) = hard_scenario();
        let builtin = closed_loop(sc, ControllerSpec::Pd(Pd::default()), AllocationMethod::Exact);
        let seeds = crate::montecarlo::run_seeds(5, 0, 11);
        let reference = crate::montecarlo::sweep(&builtin, &seeds);
        let with = |fail| {
            let mut cl = builtin.clone();
            cl.controller = Law::Batched(std::sync::Arc::new(RowPdLaw(Some(fail))));
            // One batch: row r is run r.
            cl.run_lanes(&seeds, &mut vec![(); seeds.len()])
        };
        // NaN for run 9 at step 7: that run fails there; every other run is unchanged.
        let out = with(Fail::NanRow(7, 9));
        for (i, r) in out.iter().enumerate() {
            if i == 9 {
                let f = r.law_failure.as_ref().unwrap();
                assert_eq!((f.step, r.steps), (7, 7));
                assert!(f.message.contains("not finite") && r.metrics.max_position_error_m.is_nan() && !r.diverged);
            } else {
                assert_eq!(bits(r), bits(&reference[i]), "run {i}");
                assert!(r.law_failure.is_none());
            }
        }
        // Raising at step 12 for every batch fails every run there (each was tried alone).
        for r in with(Fail::Raise(12)) {
            let f = r.law_failure.unwrap();
            assert_eq!((f.step, r.steps, &*f.message, f.whole_batch), (12, 12, "boom", true));
        }
        // Raising at step 12 only for a batch that holds run 4's state: the batch is run
        // again in halves, so run 4 alone fails and every other run is its own run, bits and
        // trajectory (the observers kept only the last try).
        let mut traj = Trajectory::default();
        builtin.run(seeds[4], &mut traj);
        let bad: [f64; 6] = traj.state[6 * 12..6 * 13].try_into().unwrap();
        let mut cl = builtin.clone();
        cl.controller = Law::Batched(std::sync::Arc::new(RowPdLaw(Some(Fail::RaiseOn(12, bad)))));
        let mut trajs: Vec<Trajectory> = seeds.iter().map(|_| Trajectory::default()).collect();
        let out = cl.run_lanes(&seeds, &mut trajs);
        for (i, r) in out.iter().enumerate() {
            if i == 4 {
                let f = r.law_failure.as_ref().unwrap();
                assert_eq!((f.step, r.steps, &*f.message), (12, 12, "that state"));
            } else {
                assert_eq!(bits(r), bits(&reference[i]), "run {i}");
                let mut alone = Trajectory::default();
                builtin.run(seeds[i], &mut alone);
                assert_eq!((&trajs[i].t, &trajs[i].state), (&alone.t, &alone.state), "run {i}");
            }
        }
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
    fn a_measured_record_of_the_constant_currents_samples_is_that_run_to_the_bit() {
        let sc = Scenario { current: CurrentModel::constant(0.5, 1.0), duration: 3.0, ..Scenario::paper_simulation() };
        let cl = closed_loop(sc, ControllerSpec::SlidingMode(crate::SlidingMode::paper()), AllocationMethod::Exact);
        let mut reference = Trajectory::default();
        let r = cl.run(4, &mut reference);
        // The record: the current each step was given, at the step's start.
        let times: Vec<f64> = (0..sc.steps()).map(|k| k as f64 * sc.dt).collect();
        let v: Vec<[f64; 2]> = reference.current.chunks(2).map(|c| [c[0], c[1]]).collect();
        let measured = cl.clone().with_measured_current(&MeasuredCurrent::new(times, v).unwrap()).unwrap();
        let mut again = Trajectory::default();
        assert_eq!(measured.run(4, &mut again), r);
        assert_eq!((again.state, again.current), (reference.state, reference.current));
        // A record one step too short is refused.
        let short: Vec<f64> = (0..sc.steps() - 1).map(|k| k as f64 * sc.dt).collect();
        let m = MeasuredCurrent::new(short.clone(), vec![[0.1, 0.2]; short.len()]).unwrap();
        assert!(cl.clone().with_measured_current(&m).is_err());
    }

    #[test]
    fn a_measured_current_is_interpolated_and_the_same_for_every_run_and_width() {
        let sc = Scenario { duration: 4.0, ..Scenario::paper_simulation() };
        let cl = closed_loop(sc, ControllerSpec::Pd(Pd::default()), AllocationMethod::Exact);
        // A slow rotation sampled every 0.37 s, from t = 100 s (an absolute clock).
        let times: Vec<f64> = (0..12).map(|i| 100.0 + 0.37 * i as f64).collect();
        let v: Vec<[f64; 2]> = times.iter().map(|t| [0.4 * (0.3 * t).cos(), 0.4 * (0.3 * t).sin()]).collect();
        let record = MeasuredCurrent::new(times.clone(), v.clone()).unwrap();
        let cl = cl.with_measured_current(&record).unwrap();
        let seeds = [3, 9, 11];
        let mut trajs: Vec<Trajectory> = seeds.iter().map(|_| Trajectory::default()).collect();
        let out = cl.run_lanes_on(Simd::Sse2, &seeds, &mut trajs);
        for k in 0..sc.steps() {
            // Linear interpolation written out: between samples j and j + 1.
            let t = 100.0 + k as f64 * sc.dt;
            let j = times.iter().rposition(|&s| s <= t).unwrap();
            let w = (t - times[j]) / (times[j + 1] - times[j]);
            for c in 0..2 {
                let expect = v[j][c] + w * (v[j + 1][c] - v[j][c]);
                for tr in &trajs {
                    assert!((tr.current[2 * k + c] - expect).abs() <= 1e-15, "step {k}");
                }
            }
        }
        // Every width gives the same bits.
        for simd in Simd::ALL.into_iter().filter(|s| s.available()) {
            assert_eq!(cl.run_lanes_on(simd, &seeds, &mut [(), (), ()]), out, "{simd:?}");
        }
    }

    /// Every bit of each run's summary and path, the runs of `runs` side by side at `simd`.
    fn designed_bits(cl: &ClosedLoop, simd: Simd, runs: Runs<'_>) -> Bits {
        let mut paths = vec![Trajectory::default(); runs.len()];
        let out = cl.run_designed_on(simd, runs, &mut paths);
        (out.iter().map(bits).collect(), paths.iter().map(path_bits).collect())
    }

    #[test]
    fn a_design_of_a_sweeps_own_factors_is_that_sweep_to_the_bit() {
        let cl = demanding(4, ControllerSpec::SlidingMode(SlidingMode::paper()), AllocationMethod::Exact);
        let seeds: Vec<u64> = (0..11).map(|i| crate::seeds::run_seed(3, i)).collect();
        let drawn = as_run(&cl, &seeds);
        let factors: Vec<[f64; N_FACTORS]> = cl.run_lanes(&seeds, &mut vec![(); 11]).iter().map(|r| r.factors).collect();
        let design = Design { factors: Some(&factors), current: None };
        for simd in Simd::ALL.into_iter().filter(|s| s.available()) {
            assert_eq!(designed_bits(&cl, simd, Runs::designed(&seeds, design).unwrap()), drawn, "{simd:?}");
        }
        // Given factors replace the draw: other factors, another run; the same as a
        // scenario whose plant has those factors fixed.
        let mut other = factors.clone();
        other[5] = [1.2; N_FACTORS];
        let changed = designed_bits(&cl, Simd::Sse2, Runs::designed(&seeds, Design { factors: Some(&other), current: None }).unwrap());
        assert_ne!(changed.0[5], drawn.0[5]);
        assert_eq!(changed.0[4], drawn.0[4]);
        let fixed = ClosedLoop { scenario: Scenario { factors: Some([1.2; N_FACTORS]), ..cl.scenario }, ..cl.clone() };
        assert_eq!(as_run(&fixed, &seeds[5..6]).0[0], changed.0[5]);
        assert!(Runs::designed(&seeds, Design { factors: Some(&factors[..3]), current: None }).is_err());
    }

    #[test]
    fn a_designs_current_is_the_run_of_a_scenario_with_that_current_to_the_bit() {
        let cl = demanding(4, ControllerSpec::SlidingMode(SlidingMode::paper()), AllocationMethod::Clip);
        let seeds: Vec<u64> = (0..9).map(|i| crate::seeds::run_seed(8, i)).collect();
        // Each run about its own mean speed and direction (one sigma 0: a lane of gain 0
        // among lanes that draw), side by side in packs.
        let models: Vec<CurrentModel> = (0..9)
            .map(|i| {
                let mut c = CurrentModel::gauss_markov(0.1 + 0.1 * i as f64, (20.0 * i as f64).to_radians());
                if i == 4 {
                    c.speed.sigma = 0.0;
                    c.direction.sigma = 0.0;
                }
                c
            })
            .collect();
        let design = Design { factors: None, current: Some(&models) };
        for simd in Simd::ALL.into_iter().filter(|s| s.available()) {
            let out = designed_bits(&cl, simd, Runs::designed(&seeds, design).unwrap());
            for (i, m) in models.iter().enumerate() {
                let alone = ClosedLoop { scenario: Scenario { current: *m, ..cl.scenario }, ..cl.clone() };
                let one = as_run(&alone, &seeds[i..i + 1]);
                assert_eq!((&out.0[i], &out.1[i]), (&one.0[0], &one.1[0]), "run {i} at {simd:?}");
            }
        }
        // The scenario's own current as a design is the drawn sweep.
        let own = vec![cl.scenario.current; 9];
        let same = designed_bits(&cl, Simd::Sse2, Runs::designed(&seeds, Design { factors: None, current: Some(&own) }).unwrap());
        assert_eq!(same, as_run(&cl, &seeds));
    }

    #[test]
    fn a_factor_of_zero_range_is_exactly_one_and_the_others_keep_their_draws() {
        let base = Scenario { duration: 0.1, ..Scenario::paper_simulation() };
        let mut u = [0.35; N_FACTORS];
        u[0] = 0.0;
        u[10] = 0.5;
        let f = draw_factors(&u, &mut factor_generator(42));
        let g = draw_factors(&base.uncertainty, &mut factor_generator(42));
        assert_eq!(f[0], 1.0);
        // The same uniform draw r, scaled by each factor's own half-range.
        assert!(((f[10] - 1.0) / 0.5 - (g[10] - 1.0) / 0.35).abs() < 1e-12);
        for j in (1..N_FACTORS).filter(|&j| j != 10) {
            assert_eq!(f[j], g[j], "factor {j}");
        }
    }

    #[test]
    fn zero_uncertainty_constant_current_is_deterministic() {
        let sc = Scenario {
            uncertainty: [0.0; crate::params::N_FACTORS],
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
            uncertainty: [0.0; crate::params::N_FACTORS],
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
