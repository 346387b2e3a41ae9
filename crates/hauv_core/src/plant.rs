//! A plant its caller steps: n vehicles of a closed loop without its law, advanced one
//! control step at a time by a force (or per-thruster commands) the caller gives, in the
//! same packs and with the same code (`PackRun`) as every run of `ClosedLoop`. Vehicle i of
//! a plant made from run seeds `seeds` is, step for step and to the bit, the run of
//! `ClosedLoop::run(seeds[i])` fed the same forces.
//!
//! The rows are split into shares of whole packs. The calling thread serves the first share
//! itself and a worker thread, living as long as the plant, each other one: a plant of one
//! thread has no hand-off at all, and with more the workers' wake-up overlaps the caller's
//! own share. A share's packs are typed by the lane width and thruster slots, and every
//! command runs inside the width's `#[target_feature]` copy of the kernel (`Simd::run`, a
//! match per command), so the packs are kept between commands erased (`Any`) and taken
//! back at their type there; one function serves every command, so the kernel holds one
//! copy of a pack's construction and step whoever serves it.
//!
//! The hand-off is a pair of counters per worker: the caller posts a command and the
//! worker answers it. Each side spins a short while before it parks (thread wake-ups on a
//! virtual machine cost tens of microseconds, a whole step of a few hundred vehicles).
//!
//! The caller's arrays (state, current, time, the force in, ...) are shared buffers the
//! shares write in place, each its own rows, only while a command is served: the caller
//! touches them only between commands (`PlantRunner` methods take `&mut self` and return
//! when every worker has answered). That protocol is what makes the `unsafe` here sound.

use crate::control::{ControlStep, ControllerSpec};
use crate::error::{HauvError, Result};
use crate::lanes::{copy_lanes, LaneKernel, Simd, Wide};
use crate::simulation::{BatchLaw, ClosedLoop, Law, LawFailure, PackRun, Silent, StepInput};
use crate::sensors::MEASURED;
use crate::task::{Outcome, Row, Task};
use nalgebra::{SMatrix, SVector, Vector2, Vector3, Vector6};
use std::any::Any;
use std::cell::UnsafeCell;
use std::ops::Range;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::Thread;
use std::time::{Duration, Instant};

/// A buffer the plant's workers and its caller share, never at the same time (see the
/// module's documentation). `UnsafeCell` because its elements are written through a
/// shared reference.
pub struct SharedBuf<E> {
    cells: Box<[UnsafeCell<E>]>,
}

// SAFETY: the workers and the caller access a buffer in turns, each worker only its own
// rows, ordered by the channel hand-offs (which synchronise memory); see the module docs.
#[allow(unsafe_code)]
unsafe impl<E: Send> Sync for SharedBuf<E> {}

impl<E: Copy> SharedBuf<E> {
    fn new(len: usize, value: E) -> Self {
        Self { cells: (0..len).map(|_| UnsafeCell::new(value)).collect() }
    }

    /// The buffer's first element, for a view that lives as long as the buffer (the
    /// bindings' numpy arrays).
    pub fn as_ptr(&self) -> *mut E {
        UnsafeCell::raw_get(self.cells.as_ptr())
    }

    pub fn len(&self) -> usize {
        self.cells.len()
    }

    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }

    /// Elements `range`, to read or write.
    ///
    /// # Safety
    /// No one else may access `range` while the slice lives: the caller between commands,
    /// a worker (its own rows) while it serves one.
    #[allow(unsafe_code)]
    unsafe fn slice(&self, range: Range<usize>) -> &mut [E] {
        assert!(range.start <= range.end && range.end <= self.cells.len());
        // SAFETY: in bounds (checked above); exclusive by the caller's promise; UnsafeCell<E>
        // has E's layout.
        unsafe { std::slice::from_raw_parts_mut(self.as_ptr().add(range.start), range.len()) }
    }
}

/// Everything a plant shares with its caller, row-major, one row per vehicle.
pub struct PlantBuffers {
    pub vehicles: usize,
    pub thrusters: usize,
    /// `[x, y, psi, u, v, r]` (n x 6).
    pub state: SharedBuf<f64>,
    /// The true earth-frame current the next step is held at (n x 2).
    pub current: SharedBuf<f64>,
    /// Each vehicle's time, s (n).
    pub time: SharedBuf<f64>,
    /// The body force the next `step` applies (n x 3), the caller's to fill.
    pub tau: SharedBuf<f64>,
    /// Per-thruster commands the next `step_thrust` applies (rows x the layout's thrusters),
    /// the caller's to fill.
    pub thrust_command: SharedBuf<f64>,
    /// The command each thruster got in the last step, after allocation and limits (rows x
    /// the layout's thrusters).
    pub thrust: SharedBuf<f64>,
    /// Whether a vehicle's state left its bounds (or its drawn model could not be
    /// simulated, or a rollout's law failed it): it is frozen where it was last within them.
    pub diverged: SharedBuf<bool>,
    /// The step it diverged at; -1 while it has not.
    pub diverged_at: SharedBuf<i64>,
    /// Whether the scenario has sensors or an estimator (else the three below are empty).
    pub sensing: bool,
    /// What the estimator makes of the sensors at this step: the state a law is given (n x 6).
    pub estimate: SharedBuf<f64>,
    /// What the sensors gave at this step, `[x, y, psi, u, v, r, V_x, V_y]`, NaN where a
    /// channel gave nothing (n x 8).
    pub measurement: SharedBuf<f64>,
    /// The current a law is given at this step: measured, or the true one where the
    /// scenario says it is known, else zeros (n x 2).
    pub current_given: SharedBuf<f64>,
    /// Whether the layout has thruster curves (else the two below are empty).
    pub curves: bool,
    /// Each vehicle's electrical energy since its start, Wh (n), as `energy_wh` sums it.
    pub energy_wh: SharedBuf<f64>,
    /// Each vehicle's electrical power in the last step, W (n).
    pub power_w: SharedBuf<f64>,
    /// An environment's task (`hauv.gym`), evaluated after every command; else the four
    /// below are empty.
    pub task: Option<Task>,
    /// Its observations (n x `Task::width`), rewards (n; with the default reward), and
    /// whether each episode terminated or was truncated in the last step (n).
    pub observation: SharedBuf<f64>,
    pub reward: SharedBuf<f64>,
    pub terminated: SharedBuf<bool>,
    pub truncated: SharedBuf<bool>,
}

impl PlantBuffers {
    fn new(n: usize, thrusters: usize, sensing: bool, curves: bool, task: Option<Task>) -> Self {
        let sensed = if sensing { n } else { 0 };
        let powered = if curves { n } else { 0 };
        let tasked = if task.is_some() { n } else { 0 };
        let width = task.as_ref().map_or(0, Task::width);
        Self {
            vehicles: n,
            thrusters,
            state: SharedBuf::new(6 * n, 0.0),
            current: SharedBuf::new(2 * n, 0.0),
            time: SharedBuf::new(n, 0.0),
            tau: SharedBuf::new(3 * n, 0.0),
            thrust_command: SharedBuf::new(thrusters * n, 0.0),
            thrust: SharedBuf::new(thrusters * n, 0.0),
            diverged: SharedBuf::new(n, false),
            diverged_at: SharedBuf::new(n, -1),
            sensing,
            estimate: SharedBuf::new(6 * sensed, 0.0),
            measurement: SharedBuf::new(MEASURED * sensed, f64::NAN),
            current_given: SharedBuf::new(2 * sensed, 0.0),
            curves,
            energy_wh: SharedBuf::new(powered, 0.0),
            power_w: SharedBuf::new(powered, 0.0),
            task,
            observation: SharedBuf::new(width * tasked, 0.0),
            reward: SharedBuf::new(tasked, 0.0),
            terminated: SharedBuf::new(tasked, false),
            truncated: SharedBuf::new(tasked, false),
        }
    }

    /// Rows `rows` of a buffer of `width` columns.
    ///
    /// # Safety
    /// As [`SharedBuf::slice`].
    #[allow(unsafe_code)]
    unsafe fn rows<'b, E: Copy>(buf: &'b SharedBuf<E>, rows: &Range<usize>, width: usize) -> &'b mut [E] {
        // SAFETY: passed on to the caller.
        unsafe { buf.slice(rows.start * width..rows.end * width) }
    }
}

/// The trajectories of a rollout, one worker's rows (or, assembled, all of them): time
/// step major, then vehicle, then component.
#[derive(Debug, Clone, Default)]
pub struct Rollout {
    pub rows: Range<usize>,
    /// The control step the rollout started from (every vehicle's, since they are in step).
    pub start_step: usize,
    /// (steps + 1) x rows x 6, the first the state the rollout started from.
    pub state: Vec<f64>,
    /// steps x rows x 3: the law's force.
    pub tau: Vec<f64>,
    /// steps x rows x the layout's thrusters: their commands.
    pub thrust: Vec<f64>,
    /// steps x rows x 2: the current each step was held at.
    pub current: Vec<f64>,
    /// The rollout's law failed these rows (their vehicles are frozen from that step on).
    pub failures: Vec<(usize, LawFailure)>,
}

enum Command {
    /// Every row anew from these run seeds (one per row of the worker).
    Reset(Vec<u64>),
    /// These rows anew from these run seeds, the others going on.
    Restart(Vec<(usize, u64)>),
    /// One step under the shared force (`thrust`: the shared per-thruster commands).
    Step { thrust: bool },
    /// `steps` steps under a law evaluated in the worker.
    Rollout { steps: usize, law: Law },
}

enum Reply {
    Done,
    Rollout(Rollout),
}

/// One share of the plant's rows and the packs its lanes are, served by the caller (the
/// first share) or by a worker.
struct Share {
    rows: Range<usize>,
    simd: Simd,
    /// `Vec<Slot<'static, N, L, T>>` at the plant's width and thruster slots, from the
    /// share's first command on. Erased so that the runner can hold the caller's share
    /// whatever its type. Its packs borrow `cl`: this field is declared first so that it is
    /// dropped first.
    slots: Option<Box<dyn Any + Send>>,
    cl: Arc<ClosedLoop>,
    buffers: Arc<PlantBuffers>,
    /// How many packs the share steps, after its last command ([`PlantRunner::packs`]).
    packs: Arc<AtomicUsize>,
}

impl Share {
    /// `command` on this share's rows, inside the width's copy of the kernel.
    fn serve(&mut self, command: Command) -> Reply {
        let simd = self.simd;
        simd.run(Serve { share: self, command })
    }
}

/// A share and a command, for [`Simd::run`].
struct Serve<'s> {
    share: &'s mut Share,
    command: Command,
}

impl LaneKernel for Serve<'_> {
    type Output = Reply;
    #[inline(always)]
    fn run<const L: usize, T: Wide<L>>(self) -> Reply {
        crate::with_thruster_slots!(self.share.cl.scenario.thrusters.len(), N => serve::<N, L, T>(self.share, self.command))
    }
}

/// A worker's side of the hand-off: the caller posts a command, the worker answers it.
struct Mailbox {
    command: Mutex<Option<Command>>,
    reply: Mutex<Option<Reply>>,
    /// Commands posted, and answered, so far.
    posted: AtomicU64,
    answered: AtomicU64,
    /// The thread waiting for the answer (the plant's caller), to wake.
    waiter: Mutex<Option<Thread>>,
    /// The plant is gone: the worker's loop ends.
    closed: AtomicBool,
}

struct Worker {
    rows: Range<usize>,
    packs: Arc<AtomicUsize>,
    mailbox: Arc<Mailbox>,
    handle: Option<std::thread::JoinHandle<()>>,
}

impl Drop for Worker {
    /// Ends the worker's loop and joins it: also the workers started before one that could
    /// not be, when a plant is never made.
    fn drop(&mut self) {
        self.mailbox.closed.store(true, Ordering::Release);
        if let Some(h) = self.handle.take() {
            h.thread().unpark();
            let _ = h.join();
        }
    }
}

/// How long a side of the hand-off spins for the other before it parks: about a step of a
/// few hundred vehicles, so that a caller stepping in a loop does not wait for a wake-up.
const SPIN: Duration = Duration::from_micros(50);

/// Waits until `ready()`: spinning, then yielding, for [`SPIN`], then parked until the
/// other side unparks this thread (with `gone`: parked a millisecond at a time, asking
/// whether the other side is gone, and then answering whether it was ready).
fn wait_for(ready: impl Fn() -> bool, gone: Option<&dyn Fn() -> bool>) -> bool {
    let start = Instant::now();
    let mut spins = 0u32;
    while !ready() {
        spins = spins.saturating_add(1);
        if spins < 64 {
            std::hint::spin_loop();
        } else if start.elapsed() < SPIN {
            std::thread::yield_now();
        } else if let Some(gone) = gone {
            if gone() {
                return ready();
            }
            std::thread::park_timeout(Duration::from_millis(1));
        } else {
            std::thread::park();
        }
    }
    true
}

/// A mutex's value, also after a panic while it was held (each value here is whole
/// between the statements that set it).
fn lock<E>(m: &Mutex<E>) -> std::sync::MutexGuard<'_, E> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// A worker's loop: each command posted, served on its share and answered, until the plant
/// is dropped.
fn work(mut share: Share, mailbox: &Mailbox) {
    let mut seen = 0;
    loop {
        wait_for(|| mailbox.posted.load(Ordering::Acquire) > seen || mailbox.closed.load(Ordering::Acquire), None);
        if mailbox.posted.load(Ordering::Acquire) <= seen {
            return; // closed
        }
        seen += 1;
        let Some(command) = lock(&mailbox.command).take() else { return };
        let reply = share.serve(command);
        *lock(&mailbox.reply) = Some(reply);
        mailbox.answered.store(seen, Ordering::Release);
        if let Some(caller) = lock(&mailbox.waiter).as_ref() {
            caller.unpark();
        }
    }
}

/// n vehicles of a closed loop, stepped by their caller (see the module's documentation).
pub struct PlantRunner {
    cl: Arc<ClosedLoop>,
    buffers: Arc<PlantBuffers>,
    /// The first rows, served by the calling thread.
    own: Share,
    workers: Vec<Worker>,
    /// A share failed (a worker stopped, or a panic): every later call says so.
    lost: bool,
    /// Every row has been at the same time since the last reset (no restart since).
    in_step: bool,
}

impl PlantRunner {
    /// A plant of one vehicle per run seed, split over at most `threads` threads (whole
    /// packs of the width `simd` each), at its start.
    pub fn new(cl: ClosedLoop, seeds: &[u64], threads: usize, simd: Simd) -> Result<Self> {
        Self::with_task(cl, seeds, threads, simd, None)
    }

    /// As [`Self::new`], with an environment's `task` evaluated after every command (see
    /// `PlantBuffers::task`).
    pub fn with_task(cl: ClosedLoop, seeds: &[u64], threads: usize, simd: Simd, task: Option<Task>) -> Result<Self> {
        let n = seeds.len();
        if n == 0 {
            return Err(HauvError::Parameter { name: "vehicles", value: "0".into(), allowed: "at least 1" });
        }
        if let Some(t) = &task {
            t.validate(cl.scenario.thrusters.len())?;
        }
        let simd = simd.resolved();
        let lanes = simd.lanes();
        let per = n.div_ceil(threads.max(1)).div_ceil(lanes) * lanes;
        let cl = Arc::new(cl);
        let buffers = Arc::new(PlantBuffers::new(
            n,
            cl.scenario.thrusters.len(),
            cl.estimation.is_some(),
            cl.power_curves.is_some(),
            task,
        ));
        let share = |start: usize| Share {
            rows: start..(start + per).min(n),
            simd,
            slots: None,
            cl: cl.clone(),
            buffers: buffers.clone(),
            packs: Arc::new(AtomicUsize::new(0)),
        };
        let mut workers = Vec::new();
        for start in (per..n).step_by(per) {
            let share = share(start);
            let (rows, packs) = (share.rows.clone(), share.packs.clone());
            let mailbox = Arc::new(Mailbox {
                command: Mutex::new(None),
                reply: Mutex::new(None),
                posted: AtomicU64::new(0),
                answered: AtomicU64::new(0),
                waiter: Mutex::new(None),
                closed: AtomicBool::new(false),
            });
            let theirs = mailbox.clone();
            let handle = std::thread::Builder::new()
                .name(format!("hauv-plant-{}", workers.len() + 1))
                .spawn(move || work(share, &theirs))
                .map_err(|e| HauvError::Parameter {
                    name: "threads",
                    value: format!("{threads} ({e})"),
                    allowed: "as many as this system can start",
                })?;
            workers.push(Worker { rows, packs, mailbox, handle: Some(handle) });
        }
        let own = share(0);
        let mut plant = Self { cl, buffers, own, workers, lost: false, in_step: true };
        plant.reset(seeds)?;
        Ok(plant)
    }

    /// Each share's rows: the caller's, then each worker's.
    fn shares(&self) -> impl Iterator<Item = &Range<usize>> {
        std::iter::once(&self.own.rows).chain(self.workers.iter().map(|w| &w.rows))
    }

    /// The shared buffers, for views that outlive a borrow (the bindings' numpy arrays);
    /// a Rust caller reads and writes them through the methods below.
    pub fn buffers(&self) -> &Arc<PlantBuffers> {
        &self.buffers
    }

    /// All of a buffer, between commands: no worker touches it until the next `&mut self`
    /// call, which the borrow of `self` rules out while the slice lives.
    #[allow(unsafe_code)]
    fn whole<'s, E: Copy>(&'s self, buf: &'s SharedBuf<E>) -> &'s [E] {
        // SAFETY: see above; workers write only while serving a command.
        unsafe { buf.slice(0..buf.len()) }
    }

    pub fn state(&self) -> &[f64] {
        self.whole(&self.buffers.state)
    }

    pub fn current(&self) -> &[f64] {
        self.whole(&self.buffers.current)
    }

    pub fn time(&self) -> &[f64] {
        self.whole(&self.buffers.time)
    }

    pub fn thrust(&self) -> &[f64] {
        self.whole(&self.buffers.thrust)
    }

    pub fn diverged_at(&self) -> &[i64] {
        self.whole(&self.buffers.diverged_at)
    }

    /// The force the next [`Self::step`] applies, to fill.
    #[allow(unsafe_code)]
    pub fn tau_mut(&mut self) -> &mut [f64] {
        // SAFETY: `&mut self`: no command is being served.
        unsafe { self.buffers.tau.slice(0..self.buffers.tau.len()) }
    }

    /// The per-thruster commands the next `step(true)` applies, to fill.
    #[allow(unsafe_code)]
    pub fn thrust_command_mut(&mut self) -> &mut [f64] {
        // SAFETY: as `tau_mut`.
        unsafe { self.buffers.thrust_command.slice(0..self.buffers.thrust_command.len()) }
    }

    pub fn closed_loop(&self) -> &ClosedLoop {
        &self.cl
    }

    /// How many SIMD packs the plant steps: the vehicles over the lane count, rounded up
    /// per thread, unless restarts left packs part empty (a loop whose restarts cannot be
    /// in place, [`ClosedLoop::restarts_in_place`]).
    pub fn packs(&self) -> usize {
        // Relaxed: each share stored its count before answering its last command, and the
        // hand-off's acquire ordered that store before this read.
        self.own.packs.load(Ordering::Relaxed) + self.workers.iter().map(|w| w.packs.load(Ordering::Relaxed)).sum::<usize>()
    }

    /// Whether every vehicle has been at the same time since the last reset.
    pub fn in_step(&self) -> bool {
        self.in_step
    }

    /// Every vehicle at its start again, vehicle i the run of `seeds[i]`.
    pub fn reset(&mut self, seeds: &[u64]) -> Result<()> {
        if seeds.len() != self.buffers.vehicles {
            return Err(HauvError::Parameter { name: "seeds", value: format!("{} seeds", seeds.len()), allowed: "one run seed per vehicle" });
        }
        let commands: Vec<Command> = self.shares().map(|r| Command::Reset(seeds[r.clone()].to_vec())).collect();
        self.in_step = true;
        self.serve(commands).map(drop)
    }

    /// The vehicles `rows` at their start again as the runs of `seeds`, the others going on.
    pub fn restart(&mut self, rows: &[usize], seeds: &[u64]) -> Result<()> {
        if rows.len() != seeds.len() {
            return Err(HauvError::Parameter { name: "run_seeds", value: format!("{} seeds for {} vehicles", seeds.len(), rows.len()), allowed: "one run seed per vehicle restarted" });
        }
        let n = self.buffers.vehicles;
        if let Some(&r) = rows.iter().find(|&&r| r >= n) {
            return Err(HauvError::Parameter { name: "vehicles", value: r.to_string(), allowed: "indices below the plant's vehicle count" });
        }
        let commands: Vec<Command> = self
            .shares()
            .map(|share| {
                Command::Restart(rows.iter().zip(seeds).filter(|(r, _)| share.contains(r)).map(|(&r, &s)| (r, s)).collect())
            })
            .collect();
        self.in_step = false;
        self.serve(commands).map(drop)
    }

    /// One control step under the force in `buffers().tau` (or, with `thrust`, the commands
    /// in `buffers().thrust_command`), which the caller fills between steps.
    pub fn step(&mut self, thrust: bool) -> Result<()> {
        let commands = self.shares().map(|_| Command::Step { thrust }).collect();
        self.serve(commands).map(drop)
    }

    /// `steps` steps under `law`, evaluated by each share's thread (a batched law: once per
    /// step per share, all its rows at once), returning the trajectories. A law's memory starts
    /// afresh at each rollout.
    pub fn rollout(&mut self, steps: usize, law: &Law) -> Result<Rollout> {
        if !self.in_step {
            return Err(HauvError::Parameter {
                name: "rollout",
                value: "vehicles at different times (some were restarted)".into(),
                allowed: "a plant whose vehicles are all at the same time: reset it first",
            });
        }
        let commands = self.shares().map(|_| Command::Rollout { steps, law: law.clone() }).collect();
        let parts = self.serve(commands)?;
        let n = self.buffers.vehicles;
        let w = self.buffers.thrusters;
        let start_step = parts.iter().flatten().map(|p| p.start_step).next().unwrap_or(0);
        let mut out = Rollout {
            rows: 0..n,
            start_step,
            state: vec![0.0; (steps + 1) * n * 6],
            tau: vec![0.0; steps * n * 3],
            thrust: vec![0.0; steps * n * w],
            current: vec![0.0; steps * n * 2],
            failures: Vec::new(),
        };
        for part in parts.into_iter().flatten() {
            let m = part.rows.len();
            let place = |to: &mut Vec<f64>, from: &[f64], width: usize, count: usize| {
                for k in 0..count {
                    to[(k * n + part.rows.start) * width..(k * n + part.rows.end) * width]
                        .copy_from_slice(&from[k * m * width..(k + 1) * m * width]);
                }
            };
            place(&mut out.state, &part.state, 6, steps + 1);
            place(&mut out.tau, &part.tau, 3, steps);
            place(&mut out.thrust, &part.thrust, w, steps);
            place(&mut out.current, &part.current, 2, steps);
            out.failures.extend(part.failures);
        }
        out.failures.sort_by_key(|(r, _)| *r);
        Ok(out)
    }

    /// Hands each worker its command, serves the caller's share, and waits for every
    /// answer. `commands`: one per share, the caller's first.
    fn serve(&mut self, commands: Vec<Command>) -> Result<Vec<Option<Rollout>>> {
        let lost = || HauvError::Parameter {
            name: "plant",
            value: "a share of its vehicles that stopped (a panic in the core or in a law: a bug)".into(),
            allowed: "a plant whose shares are all running (make a new one)",
        };
        if self.lost {
            return Err(lost());
        }
        let mut commands = commands.into_iter();
        let own = commands.next();
        let me = std::thread::current();
        for (w, c) in self.workers.iter().zip(commands) {
            *lock(&w.mailbox.waiter) = Some(me.clone());
            *lock(&w.mailbox.command) = Some(c);
            w.mailbox.posted.fetch_add(1, Ordering::Release);
            if let Some(h) = &w.handle {
                h.thread().unpark();
            }
        }
        // The caller's share, meanwhile. A panic in it (a bug) is the plant's end, as a
        // worker's is, not the caller's.
        let share = &mut self.own;
        let mine = own.map(|c| std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| share.serve(c))));
        let mut ok = matches!(mine, Some(Ok(_)));
        let mut out = Vec::with_capacity(self.workers.len() + 1);
        out.push(match mine {
            Some(Ok(Reply::Rollout(r))) => Some(r),
            _ => None,
        });
        // Every worker is waited for, even after a share failed: until it answers it may be
        // writing the shared buffers.
        for w in &mut self.workers {
            let posted = w.mailbox.posted.load(Ordering::Relaxed);
            let gone = || w.handle.as_ref().is_none_or(|h| h.is_finished());
            let answered = wait_for(|| w.mailbox.answered.load(Ordering::Acquire) >= posted, Some(&gone));
            if !answered {
                // Joined, which orders whatever it wrote before the caller reads the buffers.
                if let Some(h) = w.handle.take() {
                    let _ = h.join();
                }
            }
            match lock(&w.mailbox.reply).take() {
                Some(Reply::Done) if answered => out.push(None),
                Some(Reply::Rollout(r)) if answered => out.push(Some(r)),
                _ => ok = false,
            }
        }
        if !ok {
            self.lost = true;
            return Err(lost());
        }
        Ok(out)
    }
}

/// A pack in a plant: its run, its state and current, and the plant rows its lanes are.
struct Slot<'a, const N: usize, const L: usize, T: Wide<L>> {
    run: PackRun<'a, N, L, T>,
    x: Vector6<T>,
    vc: Vector2<T>,
    /// The plant row of each real lane.
    rows: [usize; L],
    /// Whether the lane is still its row's vehicle (a restart in a loop that cannot restart
    /// in place moves a row to a new pack).
    owned: [bool; L],
    /// The pack's step at which each lane's vehicle started: 0, or when it was restarted in
    /// place. Its own step is the pack's less this.
    origin: [usize; L],
}

/// A worker's rows of the shared buffers, for the length of one command.
struct RowViews<'b> {
    first: usize,
    state: &'b mut [f64],
    current: &'b mut [f64],
    time: &'b mut [f64],
    tau: &'b mut [f64],
    thrust_command: &'b mut [f64],
    thrust: &'b mut [f64],
    diverged: &'b mut [bool],
    diverged_at: &'b mut [i64],
    /// Empty without sensors.
    estimate: &'b mut [f64],
    measurement: &'b mut [f64],
    current_given: &'b mut [f64],
    /// Empty without curves.
    energy_wh: &'b mut [f64],
    power_w: &'b mut [f64],
    /// Empty without a task.
    observation: &'b mut [f64],
    reward: &'b mut [f64],
    terminated: &'b mut [bool],
    truncated: &'b mut [bool],
}

impl<'b> RowViews<'b> {
    /// # Safety
    /// Only while serving a command (the caller waits), and `rows` are this worker's own.
    #[allow(unsafe_code)]
    unsafe fn new(b: &'b PlantBuffers, rows: &Range<usize>) -> Self {
        let n = b.thrusters;
        // SAFETY: passed on to the caller.
        unsafe {
            Self {
                first: rows.start,
                state: PlantBuffers::rows(&b.state, rows, 6),
                current: PlantBuffers::rows(&b.current, rows, 2),
                time: PlantBuffers::rows(&b.time, rows, 1),
                tau: PlantBuffers::rows(&b.tau, rows, 3),
                thrust_command: PlantBuffers::rows(&b.thrust_command, rows, n),
                thrust: PlantBuffers::rows(&b.thrust, rows, n),
                diverged: PlantBuffers::rows(&b.diverged, rows, 1),
                diverged_at: PlantBuffers::rows(&b.diverged_at, rows, 1),
                estimate: PlantBuffers::rows(&b.estimate, &rows_if(rows, b.sensing), 6),
                measurement: PlantBuffers::rows(&b.measurement, &rows_if(rows, b.sensing), MEASURED),
                current_given: PlantBuffers::rows(&b.current_given, &rows_if(rows, b.sensing), 2),
                energy_wh: PlantBuffers::rows(&b.energy_wh, &rows_if(rows, b.curves), 1),
                power_w: PlantBuffers::rows(&b.power_w, &rows_if(rows, b.curves), 1),
                observation: PlantBuffers::rows(&b.observation, &rows_if(rows, b.task.is_some()), b.task.as_ref().map_or(0, Task::width)),
                reward: PlantBuffers::rows(&b.reward, &rows_if(rows, b.task.is_some()), 1),
                terminated: PlantBuffers::rows(&b.terminated, &rows_if(rows, b.task.is_some()), 1),
                truncated: PlantBuffers::rows(&b.truncated, &rows_if(rows, b.task.is_some()), 1),
            }
        }
    }
}

/// The rows of an optional buffer (sensed, or powered): `rows`, or none where the loop has
/// no such thing (the buffer is empty).
fn rows_if(rows: &Range<usize>, present: bool) -> Range<usize> {
    if present {
        rows.clone()
    } else {
        0..0
    }
}

/// `command` on a share's rows, at its type.
#[inline(always)]
fn serve<const N: usize, const L: usize, T: Wide<L>>(share: &mut Share, command: Command) -> Reply {
    // SAFETY: the share holds this Arc for as long as its packs live (its `slots` are
    // dropped before its `cl`, and never leave it), and nothing mutates a ClosedLoop behind
    // an Arc; so the borrow the packs keep is valid for all their life.
    #[allow(unsafe_code)]
    let cl: &'static ClosedLoop = unsafe { &*Arc::as_ptr(&share.cl) };
    if !share.slots.as_ref().is_some_and(|s| s.is::<Vec<Slot<'static, N, L, T>>>()) {
        share.slots = Some(Box::new(Vec::<Slot<'static, N, L, T>>::new()));
    }
    let Some(slots) = share.slots.as_mut().and_then(|s| s.downcast_mut::<Vec<Slot<'static, N, L, T>>>()) else {
        return Reply::Done; // unreachable: set just above
    };
    // SAFETY: the caller waits for this command's reply; these rows are this share's.
    #[allow(unsafe_code)]
    let mut v = unsafe { RowViews::new(&share.buffers, &share.rows) };
    // Each command comes down to new packs for some rows, then some steps: one call site
    // each, so the kernel holds one copy of a pack's construction and of its step (each is
    // inlined whole, and a copy per command would multiply the build's code). A restart
    // where the loop allows it draws its vehicles in new packs too, then moves each into the
    // lane its row had.
    let mut in_place = false;
    let stepped = matches!(command, Command::Step { .. } | Command::Rollout { .. });
    let (fresh, steps, thrust, law): (Vec<(usize, u64)>, usize, bool, Option<Law>) = match command {
        Command::Reset(seeds) => {
            slots.clear();
            (share.rows.clone().zip(seeds).collect(), 0, false, None)
        }
        Command::Restart(list) => {
            in_place = cl.restarts_in_place();
            if !in_place {
                stop_rows(slots, list.iter().map(|&(row, _)| row), &share.rows);
            }
            (list, 0, false, None)
        }
        Command::Step { thrust } => (Vec::new(), 1, thrust, None),
        Command::Rollout { steps, law } => (Vec::new(), steps, false, Some(law)),
    };
    let (rows, seeds): (Vec<usize>, Vec<u64>) = fresh.into_iter().unzip();
    let old = slots.len();
    add_slots(cl, slots, &rows, &seeds, &mut v);
    if in_place {
        move_into_lanes(slots, old, &share.rows);
    }
    // Packs no longer any row's: those a restart or a law failure emptied, new ones whose
    // vehicles all moved into their rows' lanes.
    slots.retain(|s| s.owned[..s.run.runs].iter().any(|&o| o));
    share.packs.store(slots.len(), Ordering::Relaxed);
    let out = run_steps(cl, slots, steps, thrust, law.as_ref(), &share.rows, &mut v);
    // After all the packs, not pack by pack as each is published: inlined into the pack
    // loop, the evaluation slowed the step itself (profile_plant, one thread, 4096
    // vehicles: a step with the task took 1.44x one without, against 1.2-1.3x here).
    if let Some(task) = &share.buffers.task {
        let first = share.rows.start;
        if stepped {
            evaluate(task, &mut v, 0..share.rows.len(), false);
        } else {
            evaluate(task, &mut v, rows.iter().map(|r| r - first), true);
        }
    }
    if law.is_some() {
        Reply::Rollout(out)
    } else {
        Reply::Done
    }
}

/// The task's outcome of share rows `rows` (counted from the share's first): after a step,
/// or (`fresh`) at their episode's start. Inlined into the command, inside the lane width's
/// copy (see `Task::evaluate`).
#[inline(always)]
fn evaluate(task: &Task, v: &mut RowViews<'_>, rows: impl Iterator<Item = usize>, fresh: bool) {
    let w = task.width();
    let n = task.inv_hi.len();
    for r in rows {
        let row = Row {
            state: &v.state[6 * r..6 * r + 6],
            current: &v.current[2 * r..2 * r + 2],
            thrust: &v.thrust[n * r..n * (r + 1)],
            time: v.time[r],
            diverged: v.diverged[r],
        };
        let out = Outcome {
            observation: &mut v.observation[w * r..w * (r + 1)],
            reward: &mut v.reward[r],
            terminated: &mut v.terminated[r],
            truncated: &mut v.truncated[r],
        };
        task.evaluate(&row, out, fresh);
    }
}

/// New packs for `rows` (run seeds `seeds`), L at a time, published at their start.
#[inline(always)]
fn add_slots<'a, const N: usize, const L: usize, T: Wide<L>>(
    cl: &'a ClosedLoop,
    slots: &mut Vec<Slot<'a, N, L, T>>,
    rows: &[usize],
    seeds: &[u64],
    v: &mut RowViews<'_>,
) {
    for (r, s) in rows.chunks(L).zip(seeds.chunks(L)) {
        let (mut run, x) = PackRun::<N, L, T>::new(cl, crate::simulation::Runs::drawn(s), &mut Silent, 0);
        run.without_metrics();
        let vc = run.begin();
        let given = sensed_current(&mut run, &x, &vc);
        let mut lanes = [0; L];
        lanes[..r.len()].copy_from_slice(r);
        let slot = Slot { run, x, vc, rows: lanes, owned: std::array::from_fn(|i| i < r.len()), origin: [0; L] };
        for i in 0..r.len() {
            let row = r[i] - v.first;
            let dead = !slot.run.plant_ok[i] || slot.run.blew_up[i];
            v.diverged[row] = dead;
            v.diverged_at[row] = if dead { 0 } else { -1 };
            v.thrust[row * slot.run.thrusters..(row + 1) * slot.run.thrusters].fill(0.0);
            if !v.energy_wh.is_empty() {
                (v.energy_wh[row], v.power_w[row]) = (0.0, 0.0);
            }
        }
        publish(&slot, v, true);
        if given.is_some() || !v.energy_wh.is_empty() {
            publish_extras(&slot, given.as_ref(), v);
        }
        slots.push(slot);
    }
}

/// The lanes of a pack from the worker's rows of a buffer of `width` columns (zero where a
/// lane is not its row's vehicle, or is over, and in the D - width padded thruster slots).
#[inline(always)]
fn rows_to_lanes<const N: usize, const L: usize, T: Wide<L>, const D: usize>(
    buf: &[f64],
    width: usize,
    first: usize,
    s: &Slot<'_, N, L, T>,
) -> SVector<T, D> {
    let mut cols = [[0.0; L]; D];
    for i in 0..s.run.runs {
        if s.owned[i] && s.run.alive[i] {
            let row = s.rows[i] - first;
            for (j, c) in cols.iter_mut().enumerate().take(width) {
                c[i] = buf[row * width + j];
            }
        }
    }
    SVector::from_fn(|j, _| T::from_array(cols[j]))
}

/// After a step: the estimators move on (with sensors), the next step's current (`begin`)
/// and what the sensors give then, the commands the thrusters got, newly diverged
/// vehicles, and the rows published.
#[inline(always)]
fn after_step<const N: usize, const L: usize, T: Wide<L>>(s: &mut Slot<'_, N, L, T>, applied: &SVector<T, N>, v: &mut RowViews<'_>) {
    s.run.predict(applied);
    s.vc = s.run.begin();
    let given = sensed_current(&mut s.run, &s.x, &s.vc);
    let u: [[f64; L]; N] = std::array::from_fn(|j| applied[j].to_array());
    let first = v.first;
    for i in 0..s.run.runs {
        if !s.owned[i] {
            continue;
        }
        let row = s.rows[i] - first;
        if v.diverged[row] {
            continue; // frozen
        }
        let n = s.run.thrusters;
        for j in 0..n {
            v.thrust[row * n + j] = u[j][i];
        }
        if s.run.blew_up[i] {
            v.diverged[row] = true;
            v.diverged_at[row] = (s.run.steps[i] - s.origin[i]) as i64;
        }
    }
    publish(s, v, false);
    if given.is_some() || !v.energy_wh.is_empty() {
        publish_extras(s, given.as_ref(), v);
    }
}

/// The sensors and estimators at this step (with sensors): the current a law is given,
/// lane by lane (plain loops: a closure may be compiled out of the width's copy).
#[inline(always)]
fn sensed_current<const N: usize, const L: usize, T: Wide<L>>(
    run: &mut PackRun<'_, N, L, T>,
    x: &Vector6<T>,
    vc: &Vector2<T>,
) -> Option<[[f64; L]; 2]> {
    let (_, g) = run.sense(x, vc)?;
    let mut out = [[0.0; L]; 2];
    for j in 0..2 {
        out[j] = g[j].to_array();
    }
    Some(out)
}

/// What a pack's sensors and estimators give at this step (`given`: the current a law is
/// given, with sensors), and its energy so far and power in the last step (with curves),
/// into its rows (not those of vehicles that diverged). Out of line: a plain loop has
/// neither.
#[inline(never)]
#[cold]
fn publish_extras<const N: usize, const L: usize, T: Wide<L>>(
    s: &Slot<'_, N, L, T>,
    given: Option<&[[f64; L]; 2]>,
    v: &mut RowViews<'_>,
) {
    for i in 0..s.run.runs {
        let row = s.rows[i] - v.first;
        if !s.owned[i] || v.diverged[row] {
            continue;
        }
        if let (Some(given), Some((estimate, measured, _))) = (given, s.run.sensed(i)) {
            v.estimate[6 * row..6 * row + 6].copy_from_slice(&estimate);
            v.measurement[MEASURED * row..MEASURED * (row + 1)].copy_from_slice(&measured);
            v.current_given[2 * row] = given[0][i];
            v.current_given[2 * row + 1] = given[1][i];
        }
        if let Some((wh, w)) = s.run.energy_so_far(i) {
            (v.energy_wh[row], v.power_w[row]) = (wh, w);
        }
    }
}

/// A pack's state, current and time into its rows (not those of vehicles that diverged:
/// they stay where they last were within bounds, unless `all`).
#[inline(always)]
fn publish<const N: usize, const L: usize, T: Wide<L>>(s: &Slot<'_, N, L, T>, v: &mut RowViews<'_>, all: bool) {
    let x: [[f64; L]; 6] = std::array::from_fn(|j| s.x[j].to_array());
    let c: [[f64; L]; 2] = std::array::from_fn(|j| s.vc[j].to_array());
    let dt = s.run.cl.scenario.dt;
    for i in 0..s.run.runs {
        let row = s.rows[i] - v.first;
        if !s.owned[i] || (!all && v.diverged[row]) {
            continue;
        }
        for j in 0..6 {
            v.state[6 * row + j] = x[j][i];
        }
        v.current[2 * row] = c[0][i];
        v.current[2 * row + 1] = c[1][i];
        // The lane's own step, as its run counts it (the same product as the kernel's k dt).
        v.time[row] = (s.run.k - s.origin[i]) as f64 * dt;
    }
}

/// The law of a rollout, for one worker's rows.
enum RolloutLaw<'f> {
    /// No law: the caller gave the force (or commands) in the shared buffers.
    Caller,
    /// A built-in law evaluated row by row on f64, with its memory (the three numbers a
    /// caller's loop keeps) stepped as the kernel steps it: the same operations as in lanes,
    /// so the same bits.
    /// `states` holds each row's state at the step's start, for the memory's update after it.
    Rows { spec: ControllerSpec, memory: Vec<Vector3<f64>>, states: Vec<Vector6<f64>> },
    Batched(Box<dyn BatchLaw + 'f>),
    /// The batched law could not be made: every row fails at the first step.
    Refused(String),
}

/// `steps` steps of every pack: under the caller's force (or, with `thrust`, commands) in
/// the shared buffers, or under `law` evaluated here each step (a rollout, whose
/// trajectories it returns; empty without a law).
#[inline(always)]
fn run_steps<const N: usize, const L: usize, T: Wide<L>>(
    cl: &ClosedLoop,
    slots: &mut [Slot<'_, N, L, T>],
    steps: usize,
    thrust: bool,
    law: Option<&Law>,
    rows: &Range<usize>,
    v: &mut RowViews<'_>,
) -> Rollout {
    let m = rows.len();
    let dt = cl.scenario.dt;
    // The layout's thrusters: the plant's buffers have this many columns, the kernel N slots.
    let n = cl.scenario.thrusters.len();
    let records = law.is_some();
    let sensing = cl.estimation.is_some();
    let mut out = Rollout { rows: rows.clone(), ..Rollout::default() };
    if records {
        out.state.reserve((steps + 1) * m * 6);
        out.tau.reserve(steps * m * 3);
        out.thrust.reserve(steps * m * n);
        out.current.reserve(steps * m * 2);
        out.state.extend_from_slice(v.state);
    }
    let factory = match law {
        Some(Law::Batched(f)) => Some(f.as_ref()),
        _ => None,
    };
    let mut law = match law {
        None => RolloutLaw::Caller,
        Some(Law::Builtin(spec)) => {
            RolloutLaw::Rows { spec: *spec, memory: vec![Vector3::zeros(); m], states: vec![Vector6::zeros(); m] }
        }
        Some(Law::Batched(f)) => match f.make(m, dt) {
            Ok(l) => RolloutLaw::Batched(l),
            Err(message) => RolloutLaw::Refused(message),
        },
    };
    // A caller's step (no law) allocates nothing here: these are empty without records.
    let target: Vec<f64> = if records { cl.scenario.target.as_slice().repeat(m) } else { Vec::new() };
    let mut failed: Vec<Option<LawFailure>> = vec![None; if records { m } else { 0 }];
    // Every pack is at the same step (a rollout needs the vehicles in step).
    let k0 = slots.first().map_or(0, |s| s.run.k);
    out.start_step = k0;
    for k in 0..steps {
        let t = (k0 + k) as f64 * dt;
        let mut answer: std::result::Result<(), String> = Ok(());
        match &mut law {
            RolloutLaw::Caller => {}
            RolloutLaw::Rows { spec, memory, states } => {
                let nominal = cl.nominal.plant();
                // With sensors the law sees the estimate and the current it is given.
                let (seen, water) = if sensing { (&*v.estimate, &*v.current_given) } else { (&*v.state, &*v.current) };
                for r in 0..m {
                    states[r] = Vector6::from_column_slice(&seen[6 * r..6 * r + 6]);
                    let vc = Vector2::new(water[2 * r], water[2 * r + 1]);
                    let tau = spec.force_with(nominal, &memory[r], &states[r], &cl.scenario.target, &vc);
                    v.tau[3 * r..3 * r + 3].copy_from_slice(tau.as_slice());
                }
            }
            RolloutLaw::Batched(l) => {
                // No more calls once every row has failed, or once the law saw Ctrl-C (the
                // rows still going fail here and stay frozen; the caller raises it again).
                if factory.is_some_and(|f| f.cancelled()) {
                    answer = Err("interrupted".into());
                } else if !failed.iter().all(|f| f.is_some()) {
                    let (seen, water) = if sensing { (&*v.estimate, &*v.current_given) } else { (&*v.state, &*v.current) };
                    answer = l.force(t, seen, &target, water, v.tau);
                }
            }
            RolloutLaw::Refused(message) => answer = Err(message.clone()),
        }
        if records {
            // Which rows the law failed this step: all still going on an error, else those
            // whose force is not finite. Their vehicles stop here, held where they are.
            for r in 0..m {
                if failed[r].is_some() || v.diverged[r] {
                    continue;
                }
                let message = match &answer {
                    Err(message) => Some(message.as_str().into()),
                    Ok(()) => {
                        let row = &v.tau[3 * r..3 * r + 3];
                        (!row.iter().all(|x| x.is_finite()))
                            .then(|| format!("the law's force for this run is not finite: {row:?}").into())
                    }
                };
                if let Some(message) = message {
                    failed[r] = Some(LawFailure { step: k, message, whole_batch: answer.is_err() });
                    stop_rows(slots, [rows.start + r], rows);
                    // Frozen from here on, as a diverged vehicle is (reported with it).
                    v.diverged[r] = true;
                    v.diverged_at[r] = (k0 + k) as i64;
                }
            }
            out.current.extend_from_slice(v.current);
        }
        for s in slots.iter_mut() {
            let input = if thrust {
                StepInput::Thrust(rows_to_lanes(v.thrust_command, n, v.first, s))
            } else {
                StepInput::Force(rows_to_lanes(v.tau, 3, v.first, s))
            };
            let applied = s.run.step_input(&mut s.x, &s.vc, &input);
            after_step(s, &applied, v);
        }
        if let RolloutLaw::Rows { spec, memory, states } = &mut law {
            let t_mat: SMatrix<f64, 3, N> = *cl.allocation.for_n::<N>().matrix();
            for r in 0..m {
                let tau = Vector3::from_column_slice(&v.tau[3 * r..3 * r + 3]);
                let u = SVector::<f64, N>::from_fn(|j, _| if j < n { v.thrust[n * r + j] } else { 0.0 });
                let step = ControlStep { state: &states[r], target: &cl.scenario.target, commanded: &tau, thrust: &u, t: &t_mat, dt };
                memory[r] = spec.advance(&memory[r], &states[r], &cl.scenario.target, dt, step.saturated());
            }
        }
        if records {
            out.state.extend_from_slice(v.state);
            out.tau.extend_from_slice(v.tau);
            out.thrust.extend_from_slice(v.thrust);
        }
    }
    out.failures = failed.into_iter().enumerate().filter_map(|(r, f)| f.map(|f| (rows.start + r, f))).collect();
    out
}

/// The vehicles of the new packs `slots[old..]` move into the lanes their rows have in the
/// packs before them, where they have one (a row whose law failed in a rollout has none and
/// stays in its new pack): restarted in place ([`ClosedLoop::restarts_in_place`]), the old
/// packs go on with every lane full, where new packs would leave them part empty for the
/// rest of their life (an environment's episodes end at scattered steps). The new packs'
/// lanes moved are no longer theirs. The rows stay as `add_slots` published them.
#[inline(always)]
fn move_into_lanes<const N: usize, const L: usize, T: Wide<L>>(slots: &mut [Slot<'_, N, L, T>], old: usize, share: &Range<usize>) {
    let (before, new) = slots.split_at_mut(old);
    // Where each of the share's rows is: one pass over the packs, whatever the restarts.
    let mut lane_of: Vec<Option<(usize, usize)>> = vec![None; share.len()];
    for (at, s) in before.iter().enumerate() {
        for i in 0..s.run.runs {
            if s.owned[i] {
                lane_of[s.rows[i] - share.start] = Some((at, i));
            }
        }
    }
    for fresh in new.iter_mut() {
        for j in 0..fresh.run.runs {
            let Some((at, i)) = lane_of[fresh.rows[j] - share.start] else { continue };
            let s = &mut before[at];
            s.run.adopt(i, &fresh.run, j);
            copy_lanes(s.x.iter_mut(), fresh.x.iter(), i, j);
            copy_lanes(s.vc.iter_mut(), fresh.vc.iter(), i, j);
            s.origin[i] = s.run.k;
            fresh.owned[j] = false;
        }
    }
}

/// The vehicles of plant rows `stop` (rows of the share `share`) stop where they are: their
/// law failed, or they start again in a new pack. One pass over the packs, whatever the
/// number of rows (an environment restarts thousands at once when its episodes end).
#[inline(always)]
fn stop_rows<const N: usize, const L: usize, T: Wide<L>>(
    slots: &mut [Slot<'_, N, L, T>],
    stop: impl IntoIterator<Item = usize>,
    share: &Range<usize>,
) {
    let mut stopping = vec![false; share.len()];
    for row in stop {
        if share.contains(&row) {
            stopping[row - share.start] = true;
        }
    }
    for s in slots.iter_mut() {
        for i in 0..s.run.runs {
            if s.owned[i] && stopping[s.rows[i] - share.start] {
                s.owned[i] = false;
                s.run.fail(&mut s.x, i);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::allocation::AllocationMethod;
    use crate::control::SlidingMode;
    use crate::faults::{RandomFault, ThrusterFault};
    use crate::scenario::Scenario;
    use crate::seeds::run_seed;
    use crate::simulation::{BatchLaw, Trajectory};

    fn widths() -> Vec<Simd> {
        [Simd::Sse2, Simd::Avx2, Simd::Avx512].into_iter().filter(|s| s.available()).collect()
    }

    /// The paper's loop for 1.5 s with a lagging and a rate-limited thruster, a listed
    /// failure and one drawn per run.
    fn closed_loop(method: AllocationMethod) -> ClosedLoop {
        let sc = Scenario::paper_simulation();
        let mut ts = sc.thrusters.thrusters().to_vec();
        ts[1].time_constant = 0.15;
        ts[2].rate_limit = Some(300.0);
        let faults = crate::Faults::new(&[ThrusterFault { thruster: 3, at: 0.4, remaining: 0.3, known_after: Some(0.2), kind: crate::FaultKind::Loss, value: 0.0, detector: None }]).unwrap();
        let sc = Scenario { duration: 1.5, thrusters: crate::ThrusterLayout::new(&ts).unwrap(), faults, ..sc };
        ClosedLoop::with_method(sc, ControllerSpec::SlidingMode(SlidingMode::paper()), method)
            .unwrap()
            .with_random_fault(RandomFault::single((0.2, 1.2), 0.0, Some(0.1), crate::FaultKind::Loss, 0.0))
            .unwrap()
    }

    fn runs(cl: &ClosedLoop, simd: Simd, seeds: &[u64]) -> Vec<Trajectory> {
        let mut trajs: Vec<Trajectory> = seeds.iter().map(|_| Trajectory::default()).collect();
        cl.run_lanes_on(simd, seeds, &mut trajs);
        trajs
    }

    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    #[test]
    fn a_rollout_and_steps_under_the_recorded_force_are_the_loops_runs() {
        let cl = closed_loop(AllocationMethod::Exact);
        let seeds: Vec<u64> = (0..11).map(|i| run_seed(7, i)).collect();
        let n = seeds.len();
        let steps = cl.scenario.steps();
        for simd in widths() {
            let want = runs(&cl, simd, &seeds);
            // 3 threads: at 4 lanes the caller and two workers, at 8 the caller and one.
            for threads in [1, 2, 3] {
                let mut plant = PlantRunner::new(cl.clone(), &seeds, threads, simd).unwrap();
                let r = plant.rollout(steps, &cl.controller).unwrap();
                assert!(r.failures.is_empty());
                for (i, w) in want.iter().enumerate() {
                    for k in 0..=steps {
                        let got = &r.state[(k * n + i) * 6..(k * n + i) * 6 + 6];
                        assert_eq!(bits(got), bits(&w.state[6 * k..6 * k + 6]), "{simd:?} {threads} threads run {i} step {k}");
                    }
                    for k in 0..steps {
                        assert_eq!(bits(&r.tau[(k * n + i) * 3..(k * n + i) * 3 + 3]), bits(&w.tau[3 * k..3 * k + 3]));
                        assert_eq!(bits(&r.current[(k * n + i) * 2..(k * n + i) * 2 + 2]), bits(&w.current[2 * k..2 * k + 2]));
                        assert_eq!(bits(&r.thrust[(k * n + i) * 4..(k * n + i) * 4 + 4]), bits(&w.thrust[4 * k..4 * k + 4]));
                    }
                }
                // The same runs stepped by the caller with the recorded forces.
                plant.reset(&seeds).unwrap();
                for k in 0..steps {
                    for (i, w) in want.iter().enumerate() {
                        assert_eq!(bits(&plant.current()[2 * i..2 * i + 2]), bits(&w.current[2 * k..2 * k + 2]));
                        plant.tau_mut()[3 * i..3 * i + 3].copy_from_slice(&w.tau[3 * k..3 * k + 3]);
                    }
                    plant.step(false).unwrap();
                    for (i, w) in want.iter().enumerate() {
                        assert_eq!(bits(&plant.state()[6 * i..6 * i + 6]), bits(&w.state[6 * (k + 1)..6 * (k + 2)]), "step {k} run {i}");
                        assert_eq!(plant.time()[i], (k + 1) as f64 * cl.scenario.dt);
                    }
                }
            }
        }
    }

    #[test]
    fn stepping_with_the_allocated_commands_is_the_run() {
        // Clip allocation: every recorded command lies in its step's box, so the caller's
        // commands pass through unchanged and the vehicles move as in the loop.
        let cl = closed_loop(AllocationMethod::Clip);
        let seeds: Vec<u64> = (0..5).map(|i| run_seed(3, i)).collect();
        let want = runs(&cl, Simd::current(), &seeds);
        let mut plant = PlantRunner::new(cl.clone(), &seeds, 2, Simd::current()).unwrap();
        for k in 0..cl.scenario.steps() {
            for (i, w) in want.iter().enumerate() {
                plant.thrust_command_mut()[4 * i..4 * i + 4].copy_from_slice(&w.thrust[4 * k..4 * k + 4]);
            }
            plant.step(true).unwrap();
            for (i, w) in want.iter().enumerate() {
                assert_eq!(bits(&plant.state()[6 * i..6 * i + 6]), bits(&w.state[6 * (k + 1)..6 * (k + 2)]), "step {k} run {i}");
                assert_eq!(bits(&plant.thrust()[4 * i..4 * i + 4]), bits(&w.thrust[4 * k..4 * k + 4]));
            }
        }
        // Commands beyond the limits are clamped to them.
        plant.thrust_command_mut().fill(1e9);
        plant.step(true).unwrap();
        let limit = cl.scenario.thrusters.thrusters()[0].forward_max;
        assert!(plant.thrust().iter().all(|&u| u <= limit), "{:?}", plant.thrust());
    }

    #[test]
    fn a_restarted_vehicle_is_its_new_seeds_run_and_the_others_go_on() {
        let cl = closed_loop(AllocationMethod::Exact);
        let seeds: Vec<u64> = (0..6).map(|i| run_seed(1, i)).collect();
        let fresh = run_seed(99, 0);
        let want = runs(&cl, Simd::current(), &seeds);
        let again = runs(&cl, Simd::current(), &[fresh]).remove(0);
        let mut plant = PlantRunner::new(cl.clone(), &seeds, 2, Simd::current()).unwrap();
        let (first, then) = (40, 30);
        for k in 0..first + then {
            for (i, w) in want.iter().enumerate() {
                let tau = if i == 4 && k >= first { &again.tau[3 * (k - first)..3 * (k - first) + 3] } else { &w.tau[3 * k..3 * k + 3] };
                plant.tau_mut()[3 * i..3 * i + 3].copy_from_slice(tau);
            }
            plant.step(false).unwrap();
            if k + 1 == first {
                let packs = plant.packs();
                plant.restart(&[4], &[fresh]).unwrap();
                assert_eq!(plant.packs(), packs + 1, "a loop with failures restarts in a new pack");
                assert_eq!(bits(&plant.state()[24..30]), bits(&again.state[0..6]));
                assert_eq!(plant.time()[4], 0.0);
                assert!(!plant.in_step());
            }
        }
        for (i, w) in want.iter().enumerate() {
            let (got, expect) = if i == 4 {
                (&plant.state()[24..30], &again.state[6 * then..6 * then + 6])
            } else {
                (&plant.state()[6 * i..6 * i + 6], &w.state[6 * (first + then)..6 * (first + then) + 6])
            };
            assert_eq!(bits(got), bits(expect), "vehicle {i}");
        }
        assert!(plant.rollout(1, &cl.controller).is_err(), "a rollout needs the vehicles in step");
    }

    #[test]
    fn a_vehicle_that_diverges_is_reported_and_frozen() {
        // The light BlueROV2 at dt = 0.3 s: explicit RK4 cannot follow it and its state
        // leaves the bounds in the first step.
        let sc = Scenario {
            duration: 3.0,
            dt: 0.3,
            vehicle: crate::params::VehicleParams::from_array(&[
                13.5, 0.37, 0.0, 0.0, -6.3567, -7.1206, 0.0, 0.0, -0.2215, -13.7, 0.0, 0.0, -141.0, -217.0, -1.5,
            ])
            .unwrap(),
            start: Vector3::new(1.0, 0.0, 0.0),
            target: Vector3::zeros(),
            uncertainty: [0.0; crate::params::N_FACTORS],
            ..Scenario::paper_simulation()
        };
        let cl = ClosedLoop::with_method(sc, ControllerSpec::SlidingMode(SlidingMode::paper()), AllocationMethod::Exact).unwrap();
        let mut plant = PlantRunner::new(cl.clone(), &[1, 2], 1, Simd::current()).unwrap();
        let r = plant.rollout(3, &cl.controller).unwrap();
        assert_eq!(plant.diverged_at(), &[1, 1]);
        // Frozen where it last was within the bounds: its start.
        assert_eq!(&plant.state()[..6], &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        assert!(r.state.iter().all(|x| x.is_finite()));
        assert_eq!(plant.time()[0], 0.0);
        // Restarted in place after three steps of its pack, it diverges again at its own
        // first step: reported at step 1, as its run counts, not the pack's 4.
        assert!(cl.restarts_in_place());
        plant.restart(&[1], &[3]).unwrap();
        assert_eq!(plant.diverged_at(), &[1, -1]);
        // The force both vehicles got at their first step (the draws differ in the current only).
        let first: Vec<f64> = r.tau[..6].to_vec();
        plant.tau_mut().copy_from_slice(&first);
        plant.step(false).unwrap();
        assert_eq!(plant.diverged_at(), &[1, 1]);
    }

    #[test]
    fn vehicles_restarted_in_place_are_their_new_seeds_runs_and_the_others_go_on() {
        // A loop without failures, so a restarted vehicle stays in its lane, with a lagging
        // and a rate-limited thruster (their states move with the lane). Restarts of one row,
        // of more rows at once than a pack has lanes, before, inside and at the edge of a
        // noise block, and of a row twice; at every width and 1 to 3 threads, every row is
        // its current run's, step for step, to the bit, its time its own.
        let mut ts = Scenario::paper_simulation().thrusters.thrusters().to_vec();
        ts[1].time_constant = 0.15;
        ts[2].rate_limit = Some(300.0);
        let sc = Scenario { duration: 2.0, thrusters: crate::ThrusterLayout::new(&ts).unwrap(), ..Scenario::paper_simulation() };
        let cl = ClosedLoop::with_method(sc, ControllerSpec::SlidingMode(SlidingMode::paper()), AllocationMethod::Exact).unwrap();
        assert!(cl.restarts_in_place());
        let n = 11;
        let seeds: Vec<u64> = (0..n).map(|i| run_seed(5, i)).collect();
        let restarts: [(usize, &[usize]); 5] =
            [(3, &[2]), (37, &[4]), (50, &[0, 1, 2, 3, 5, 6, 7, 8, 9]), (64, &[10]), (90, &[4, 1])];
        let dt = cl.scenario.dt;
        for simd in widths() {
            let first = runs(&cl, simd, &seeds);
            for threads in [1, 2, 3] {
                // Each row's run now and the step it started at.
                let mut now: Vec<(Trajectory, usize)> = first.iter().map(|t| (t.clone(), 0)).collect();
                let mut plant = PlantRunner::new(cl.clone(), &seeds, threads, simd).unwrap();
                let packs = plant.packs();
                // 11 rows: 3 packs of 4 lanes, 2 of 8, however the threads share them.
                assert_eq!(packs, seeds.len().div_ceil(simd.lanes()));
                for k in 0..150 {
                    if let Some((_, rows)) = restarts.iter().find(|(at, _)| *at == k) {
                        let fresh: Vec<u64> = rows.iter().map(|&r| run_seed(1000 + k as u64, r as u64)).collect();
                        plant.restart(rows, &fresh).unwrap();
                        assert_eq!(plant.packs(), packs, "restarted in their lanes, no new packs");
                        for (&r, run) in rows.iter().zip(runs(&cl, simd, &fresh)) {
                            now[r] = (run, k);
                        }
                    }
                    for (i, (run, from)) in now.iter().enumerate() {
                        let own = k - from;
                        assert_eq!(bits(&plant.state()[6 * i..6 * i + 6]), bits(&run.state[6 * own..6 * own + 6]),
                                   "{simd:?} {threads} threads row {i} step {k}");
                        assert_eq!(plant.time()[i].to_bits(), (own as f64 * dt).to_bits(), "row {i} step {k}");
                        plant.tau_mut()[3 * i..3 * i + 3].copy_from_slice(&run.tau[3 * own..3 * own + 3]);
                    }
                    plant.step(false).unwrap();
                }
                assert!(plant.diverged_at().iter().all(|&d| d == -1));
            }
        }
    }

    /// A batched law whose force is 1 N (and 0.1 N m) for every row of its batch but row
    /// `.0`'s, which is NaN: that row's law fails.
    struct NanOn(usize);

    struct NanLaw(usize);

    impl BatchLaw for NanLaw {
        fn force(&mut self, _t: f64, _x: &[f64], _g: &[f64], _c: &[f64], tau: &mut [f64]) -> std::result::Result<(), String> {
            for (r, row) in tau.chunks_mut(3).enumerate() {
                row.copy_from_slice(&if r == self.0 { [f64::NAN; 3] } else { [1.0, 1.0, 0.1] });
            }
            Ok(())
        }
    }

    impl crate::simulation::BatchLawFactory for NanOn {
        fn make(&self, _n: usize, _dt: f64) -> std::result::Result<Box<dyn BatchLaw + '_>, String> {
            Ok(Box::new(NanLaw(self.0)))
        }
    }

    #[test]
    fn after_each_step_every_rows_outcome_is_the_tasks_of_what_it_published() {
        // Every row's outcome is its own row's: those restarted in place or in new packs
        // (the second loop has failures), and one whose law failed in a rollout (frozen,
        // in no lane).
        let no_failures = ClosedLoop::with_method(Scenario { duration: 1.5, ..Scenario::paper_simulation() },
                                                  ControllerSpec::SlidingMode(SlidingMode::paper()), AllocationMethod::Exact).unwrap();
        let seeds: Vec<u64> = (0..11).map(|i| run_seed(4, i)).collect();
        for cl in [no_failures, closed_loop(AllocationMethod::Exact)] {
            let ts = cl.scenario.thrusters.thrusters();
            let task = Task {
                target: [cl.scenario.target.x, cl.scenario.target.y, cl.scenario.target.z],
                parts: vec![crate::task::Part::Velocity, crate::task::Part::PositionError, crate::task::Part::HeadingError, crate::task::Part::Current],
                watch_radius_sq: 0.04,
                end_time: 0.3,
                effort: Some(0.1),
                inv_hi: ts.iter().map(|t| 1.0 / t.forward_max).collect(),
                inv_lo: ts.iter().map(|t| 1.0 / t.reverse_max).collect(),
            };
            let (w, m) = (task.width(), ts.len());
            for threads in [1, 2] {
                let mut plant = PlantRunner::with_task(cl.clone(), &seeds, threads, Simd::current(), Some(task.clone())).unwrap();
                let r = plant.rollout(5, &Law::Batched(Arc::new(NanOn(3)))).unwrap();
                assert_eq!(r.failures.iter().map(|f| f.0).collect::<Vec<_>>(), [3]);
                let packs = plant.packs();
                plant.restart(&[5, 6], &[run_seed(9, 0), run_seed(9, 1)]).unwrap();
                // In place, or one new pack (both rows are the caller's share's).
                let grew = usize::from(!cl.restarts_in_place());
                assert_eq!(plant.packs(), packs + grew);
                for k in 0..40 {
                    if k == 20 {
                        // The row whose law failed has no lane: a new pack, in either loop.
                        plant.restart(&[3], &[run_seed(9, 2)]).unwrap();
                        assert_eq!(plant.packs(), packs + grew + 1);
                    }
                    for (i, t) in plant.tau_mut().iter_mut().enumerate() {
                        *t = [30.0, -20.0, 4.0][i % 3] * if k % 7 < 3 { 1.0 } else { -1.0 };
                    }
                    plant.step(false).unwrap();
                    let b = &plant.buffers;
                    let (obs, reward) = (plant.whole(&b.observation), plant.whole(&b.reward));
                    let (term, trunc, diverged) = (plant.whole(&b.terminated), plant.whole(&b.truncated), plant.whole(&b.diverged));
                    for i in 0..seeds.len() {
                        let mut want = (vec![f64::NAN; w], f64::NAN, false, false);
                        let row = Row {
                            state: &plant.state()[6 * i..6 * i + 6],
                            current: &plant.current()[2 * i..2 * i + 2],
                            thrust: &plant.thrust()[m * i..m * (i + 1)],
                            time: plant.time()[i],
                            diverged: diverged[i],
                        };
                        task.evaluate(&row, Outcome { observation: &mut want.0, reward: &mut want.1, terminated: &mut want.2, truncated: &mut want.3 }, false);
                        assert_eq!(bits(&obs[w * i..w * (i + 1)]), bits(&want.0), "{threads} threads row {i} step {k}");
                        assert_eq!((reward[i].to_bits(), term[i], trunc[i]), (want.1.to_bits(), want.2, want.3), "row {i} step {k}");
                    }
                    assert!(k >= 20 || term[3], "the row whose law failed is frozen, and terminated");
                }
            }
        }
    }

    /// A batched law that panics (a bug) for a batch of `rows` rows: one share's.
    struct PanicsOn(usize);

    struct PanicLaw(bool);

    impl BatchLaw for PanicLaw {
        fn force(&mut self, _t: f64, _x: &[f64], _g: &[f64], _c: &[f64], tau: &mut [f64]) -> std::result::Result<(), String> {
            assert!(!self.0, "a bug in a share's law");
            tau.fill(0.0);
            Ok(())
        }
    }

    impl crate::simulation::BatchLawFactory for PanicsOn {
        fn make(&self, n: usize, _dt: f64) -> std::result::Result<Box<dyn BatchLaw + '_>, String> {
            Ok(Box::new(PanicLaw(n == self.0)))
        }
    }

    #[test]
    fn a_share_that_panics_ends_the_plant_with_an_error_not_a_hang() {
        let cl = closed_loop(AllocationMethod::Clip);
        let seeds: Vec<u64> = (0..11).map(|i| run_seed(3, i)).collect();
        for simd in widths() {
            // On 2 threads the caller serves rows 0..8 and a worker rows 8..11 (8: whole packs
            // at 4 and at 8 lanes). Panics in either end the plant, reported, and it drops.
            for rows in [8, 3] {
                let mut plant = PlantRunner::new(cl.clone(), &seeds, 2, simd).unwrap();
                plant.step(false).unwrap();
                let law = Law::Batched(Arc::new(PanicsOn(rows)));
                let err = plant.rollout(3, &law).unwrap_err().to_string();
                assert!(err.contains("a share of its vehicles that stopped"), "{simd:?} {rows}: {err}");
                assert!(plant.step(false).is_err(), "every later call fails");
                assert!(plant.reset(&seeds).is_err());
            }
        }
    }
}
