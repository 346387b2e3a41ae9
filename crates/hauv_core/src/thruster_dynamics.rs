//! What the thrusters of a pack of vehicles do with their commands, step by step
//! (docs/model.md §6): rate limits on the command, the
//! physical limits after failures, and a first-order lag of the force behind the command.

use crate::faults::{first_step_at, FaultKind, ThrusterFault, MAX_FAULTS};
use crate::lanes::{clamp_each, copy_lanes, splat_matrix, vector_of, Real, MAX_LANES};
use crate::thrusters::{Thruster, ThrusterLayout};
use nalgebra::SVector;

/// Where a command counts as saturated: within 1e-9 of a limit (exact and clip land on it up
/// to rounding). A dead thruster (limit 0) is saturated by any command other than 0, so its
/// threshold is the least positive number rather than 0.
fn saturation_threshold(limit: f64, sign: f64) -> f64 {
    if limit * sign > 0.0 {
        limit * (1.0 - 1e-9)
    } else {
        sign * f64::MIN_POSITIVE
    }
}

/// A change of a lane's limits at a step: a failure starting to act, or becoming known.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Event {
    step: usize,
    thruster: usize,
    remaining: f64,
    kind: FaultKind,
    value: f64,
    /// The allocator learns of it (else: the thruster starts to fail).
    known: bool,
}

/// An intermittent thruster's next change between dead and working: it has changed `phase`
/// times since it failed at `at` (even: dead), and changes again at step `step`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Toggle {
    step: usize,
    thruster: usize,
    at: f64,
    half_period: f64,
    phase: u64,
}

/// A failure that a residual detector watches for, on one lane: the thruster's expected
/// force, and how many steps in a row its residual has exceeded the threshold.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Watch {
    /// Its index among the lane's faults.
    fault: usize,
    thruster: usize,
    /// The step it acts from: a residual before it is another failure's (of the same
    /// thruster), not this one's to be learnt of.
    acts: usize,
    kind: FaultKind,
    /// The threshold in N: the detector's fraction of the thruster's larger limit.
    threshold: f64,
    hold_steps: usize,
    /// The force the thruster is expected to give: its command, clamped to the limits the
    /// allocator knows, through its nominal lag (N).
    expected: f64,
    over: usize,
    done: bool,
}

/// What one thruster of one lane does, physically or as the allocator knows it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct State {
    /// The fraction of its limits left (losses: the most severe wins).
    remaining: f64,
    /// A stuck or drive-off thruster's force (N); NaN: none.
    pinned: f64,
    /// Dead for now (an intermittent thruster's dead half; as known: from then on).
    off: bool,
}

impl State {
    const FINE: Self = Self { remaining: 1.0, pinned: f64::NAN, off: false };

    /// Its limits: a pinned force is both; a dead one 0; else the fraction left of the full
    /// limits (a loss's limits as they always were: `full * remaining`).
    fn limits(&self, full_lo: f64, full_hi: f64) -> (f64, f64) {
        if !self.pinned.is_nan() {
            (self.pinned, self.pinned)
        } else if self.off {
            (full_lo * 0.0, full_hi * 0.0)
        } else {
            (full_lo * self.remaining, full_hi * self.remaining)
        }
    }

    /// The failure `kind` (with `remaining` or `value`) as it acts on this state, on a
    /// thruster of full limits [lo, hi]; as known, an intermittent thruster is dead from then on.
    fn fail(&mut self, kind: FaultKind, remaining: f64, value: f64, lo: f64, hi: f64) {
        match kind {
            // The most severe loss of a thruster wins: a milder later one restores nothing.
            FaultKind::Loss => self.remaining = self.remaining.min(remaining),
            // A signed fraction of the limit in that direction.
            FaultKind::Stuck | FaultKind::DriveOff => self.pinned = if value >= 0.0 { hi * value } else { lo * -value },
            // Dead for the first half period; as known: dead from then on.
            FaultKind::Intermittent => self.off = true,
        }
    }

    fn same(&self, other: &Self) -> bool {
        self.remaining == other.remaining
            && self.pinned.to_bits() == other.pinned.to_bits()
            && self.off == other.off
    }
}

/// At most two events per fault: the scenario's faults plus one random fault per run.
const MAX_EVENTS: usize = 2 * (MAX_FAULTS + 1);

/// A lane's failures as events sorted by step.
#[derive(Debug, Clone, Copy)]
struct Schedule {
    events: [Event; MAX_EVENTS],
    len: usize,
    next: usize,
    /// The intermittent failures that have begun, at most one per fault.
    toggles: [Toggle; MAX_FAULTS + 1],
    toggles_len: usize,
    /// The failures a residual detector watches for, at most one per fault.
    watches: [Watch; MAX_FAULTS + 1],
    watches_len: usize,
    /// Per fault, the step from which the allocator knows it (`usize::MAX`: not yet).
    known_step: [usize; MAX_FAULTS + 1],
}

impl Schedule {
    fn new(faults: &[ThrusterFault], dt: f64, full_limit: impl Fn(usize) -> f64) -> Self {
        let none = Event {
            step: usize::MAX,
            thruster: 0,
            remaining: 1.0,
            kind: FaultKind::Loss,
            value: 0.0,
            known: false,
        };
        let toggle = Toggle { step: usize::MAX, thruster: 0, at: 0.0, half_period: 0.0, phase: 0 };
        let mut s = Self {
            events: [none; MAX_EVENTS],
            len: 0,
            next: 0,
            toggles: [toggle; MAX_FAULTS + 1],
            toggles_len: 0,
            watches: [Watch {
                fault: 0,
                thruster: 0,
                acts: usize::MAX,
                kind: FaultKind::Loss,
                threshold: 0.0,
                hold_steps: 1,
                expected: 0.0,
                over: 0,
                done: true,
            }; MAX_FAULTS + 1],
            watches_len: 0,
            known_step: [usize::MAX; MAX_FAULTS + 1],
        };
        for (index, f) in faults.iter().take(MAX_FAULTS + 1).enumerate() {
            let (acts, known) = f.steps(dt);
            s.known_step[index] = known;
            if let Some(d) = f.detector {
                // Watched from step 0, not from the failure: the detector does not know
                // when it comes (and before it, the residual is exactly 0).
                s.watches[s.watches_len] = Watch {
                    fault: index,
                    thruster: f.thruster,
                    acts,
                    kind: f.kind,
                    threshold: d.threshold * full_limit(f.thruster),
                    hold_steps: d.hold_steps(dt),
                    expected: 0.0,
                    over: 0,
                    done: false,
                };
                s.watches_len += 1;
            }
            for (step, known) in [(acts, false), (known, true)] {
                if step != usize::MAX {
                    let (thruster, remaining, kind, value) = (f.thruster, f.remaining, f.kind, f.value);
                    s.events[s.len] = Event { step, thruster, remaining, kind, value, known };
                    s.len += 1;
                }
            }
            if f.kind == FaultKind::Intermittent && acts != usize::MAX {
                let half_period = 0.5 * f.value;
                let step = first_step_at(f.at + half_period, dt);
                s.toggles[s.toggles_len] =
                    Toggle { step, thruster: f.thruster, at: f.at, half_period, phase: 0 };
                s.toggles_len += 1;
            }
        }
        // Stable, so that events of one step apply in the order the faults were listed.
        s.events[..s.len].sort_by_key(|e| e.step);
        s
    }

    fn next_step(&self) -> usize {
        let event = if self.next < self.len { self.events[self.next].step } else { usize::MAX };
        self.toggles[..self.toggles_len].iter().map(|t| t.step).fold(event, usize::min)
    }

    fn watching(&self) -> bool {
        self.watches[..self.watches_len].iter().any(|w| !w.done)
    }
}

/// What each lane's failures are and have done so far (see `ThrusterBank::failures`).
#[derive(Debug, Clone)]
struct Failures<const N: usize> {
    state: [[State; N]; MAX_LANES],
    state_known: [[State; N]; MAX_LANES],
    schedules: [Schedule; MAX_LANES],
}

/// The thrusters of every lane of a pack: their limits as failures leave them, what the
/// allocator believes of those limits, the last command and the force now.
#[derive(Debug, Clone)]
pub struct ThrusterBank<T, const N: usize> {
    full_lo: SVector<f64, N>,
    full_hi: SVector<f64, N>,
    /// What each thruster can deliver now.
    pub physical_lo: SVector<T, N>,
    pub physical_hi: SVector<T, N>,
    /// The limits the allocator allocates within (they lag failures by `known_after`).
    known_lo: SVector<T, N>,
    known_hi: SVector<T, N>,
    /// This step's allocation box: the known limits narrowed by the rate limits.
    box_lo: SVector<T, N>,
    box_hi: SVector<T, N>,
    /// Commands at or beyond these count as saturated (see `saturation_thresholds`).
    pub saturated_at_lo: SVector<T, N>,
    pub saturated_at_hi: SVector<T, N>,
    /// Whether every lane's known limits are its physical ones (no failure pending).
    known_is_physical: bool,
    /// `exp(-dt / 2 T_i)` and `exp(-dt / T_i)`; 0 for instantaneous thrusters.
    decay_half: SVector<f64, N>,
    decay_full: SVector<f64, N>,
    /// The weight of last step's force in the force RK4's first stage sees (`lag`).
    start_weight: SVector<f64, N>,
    /// `R_i dt`, infinite without a rate limit.
    rate_step: SVector<f64, N>,
    lag: bool,
    rate_limited: bool,
    last_command: SVector<T, N>,
    force: SVector<T, N>,
    /// Per lane: the failures, and what each thruster does, physically and as known.
    /// Boxed: read only at a failure's events, it is most of the bank's bytes, and a plant
    /// walking thousands of packs a step keeps the rest of each pack closer together.
    failures: Box<Failures<N>>,
    next_event: usize,
    /// Whether a residual detector watches any lane for a failure it has not yet seen.
    watching: bool,
    dt: f64,
}

impl<T: Real, const N: usize> ThrusterBank<T, N> {
    /// Lane i fails as `faults(i)` lists (lanes beyond `T::LANES` are ignored). The N slots
    /// beyond the layout's thrusters cannot push.
    ///
    /// # Panics
    /// If the layout has more than N thrusters.
    #[inline(always)]
    pub fn new<'f>(layout: &ThrusterLayout, dt: f64, faults: impl Fn(usize) -> &'f [ThrusterFault]) -> Self {
        assert!(layout.len() <= N, "{} thrusters in {N} slots", layout.len());
        // A slot beyond the layout is a thruster that cannot push: limits 0, no lag, no rate
        // limit (its command is always 0, so it never counts as saturated).
        let idle = Thruster {
            x: 0.0,
            y: 0.0,
            angle: 0.0,
            forward_max: 0.0,
            reverse_max: 0.0,
            time_constant: 0.0,
            rate_limit: None,
        };
        let th = |i: usize| layout.thrusters().get(i).unwrap_or(&idle);
        let col = |f: &dyn Fn(usize) -> f64| SVector::<f64, N>::from_fn(|i, _| f(i));
        let full_lo = col(&|i| -th(i).reverse_max);
        let full_hi = col(&|i| th(i).forward_max);
        let decay =
            |h: f64| col(&|i| if th(i).time_constant > 0.0 { (-h / th(i).time_constant).exp() } else { 0.0 });
        let lanes = T::LANES.min(MAX_LANES);
        let larger = |i: usize| th(i).forward_max.max(th(i).reverse_max);
        let schedules: [Schedule; MAX_LANES] =
            std::array::from_fn(|l| Schedule::new(if l < lanes { faults(l) } else { &[] }, dt, larger));
        let watching = schedules[..lanes].iter().any(Schedule::watching);
        let next_event = schedules[..lanes].iter().map(Schedule::next_step).min().unwrap_or(usize::MAX);
        Self {
            full_lo,
            full_hi,
            physical_lo: splat_matrix(&full_lo),
            physical_hi: splat_matrix(&full_hi),
            known_lo: splat_matrix(&full_lo),
            known_hi: splat_matrix(&full_hi),
            box_lo: splat_matrix(&full_lo),
            box_hi: splat_matrix(&full_hi),
            saturated_at_lo: splat_matrix(&full_lo.map(|l| saturation_threshold(l, -1.0))),
            saturated_at_hi: splat_matrix(&full_hi.map(|h| saturation_threshold(h, 1.0))),
            known_is_physical: true,
            decay_half: decay(0.5 * dt),
            decay_full: decay(dt),
            start_weight: col(&|i| start_weight(th(i).time_constant / dt)),
            rate_step: col(&|i| th(i).rate_limit.map_or(f64::INFINITY, |r| r * dt)),
            lag: layout.has_lag(),
            rate_limited: layout.has_rate_limit(),
            last_command: SVector::zeros(),
            force: SVector::zeros(),
            failures: Box::new(Failures {
                state: [[State::FINE; N]; MAX_LANES],
                state_known: [[State::FINE; N]; MAX_LANES],
                schedules,
            }),
            next_event,
            watching,
            dt,
        }
    }

    /// Lane `i` becomes lane `j` of `from`, a bank of the same layout without failures (a
    /// vehicle started again in place): its limits, box, last command and force. The
    /// failure tables, whose events count steps from the pack's start, are not moved:
    /// the plant restarts vehicles in place only in loops without failures.
    pub fn copy_lane(&mut self, i: usize, from: &Self, j: usize) {
        debug_assert!(self.next_event == usize::MAX && from.next_event == usize::MAX && !self.watching);
        let Self {
            full_lo: _,
            full_hi: _,
            physical_lo,
            physical_hi,
            known_lo,
            known_hi,
            box_lo,
            box_hi,
            saturated_at_lo,
            saturated_at_hi,
            known_is_physical: _,
            decay_half: _,
            decay_full: _,
            start_weight: _,
            rate_step: _,
            lag: _,
            rate_limited: _,
            last_command,
            force,
            failures: _,
            next_event: _,
            watching: _,
            dt: _,
        } = self;
        let f = from;
        for (to, from) in [
            (physical_lo, &f.physical_lo),
            (physical_hi, &f.physical_hi),
            (known_lo, &f.known_lo),
            (known_hi, &f.known_hi),
            (box_lo, &f.box_lo),
            (box_hi, &f.box_hi),
            (saturated_at_lo, &f.saturated_at_lo),
            (saturated_at_hi, &f.saturated_at_hi),
            (last_command, &f.last_command),
            (force, &f.force),
        ] {
            copy_lanes(to.iter_mut(), from.iter(), i, j);
        }
    }

    /// Whether any thruster's force changes within a step.
    #[inline(always)]
    pub fn lags(&self) -> bool {
        self.lag
    }

    /// Applies the failures that act, or become known, from step k on, and sets this step's
    /// allocation box.
    #[inline(always)]
    pub fn begin_step(&mut self, k: usize) {
        if k >= self.next_event {
            self.apply_events(k);
        }
        if self.rate_limited {
            // [clamp(u_{k-1} - R dt), clamp(u_{k-1} + R dt)] within the known limits.
            for i in 0..N {
                let (step, lo, hi) = (T::splat(self.rate_step[i]), self.known_lo[i], self.known_hi[i]);
                self.box_lo[i] = (self.last_command[i] - step).simd_max(lo).simd_min(hi);
                self.box_hi[i] = (self.last_command[i] + step).simd_max(lo).simd_min(hi);
            }
        }
    }

    #[cold]
    fn apply_events(&mut self, k: usize) {
        let lanes = T::LANES.min(MAX_LANES);
        for lane in 0..lanes {
            let s = &mut self.failures.schedules[lane];
            while s.next < s.len && s.events[s.next].step <= k {
                let e = s.events[s.next];
                s.next += 1;
                let i = e.thruster;
                let st = if e.known { &mut self.failures.state_known[lane][i] } else { &mut self.failures.state[lane][i] };
                st.fail(e.kind, e.remaining, e.value, self.full_lo[i], self.full_hi[i]);
            }
            // An intermittent thruster's phase at step k: the number m of its changes, at
            // the first steps with k dt >= at + m value / 2 (as a failure's own time), since
            // it failed; even: dead, odd: working. (A period is at least 2 dt, so this loop
            // runs at most once or twice a step.)
            for t in s.toggles[..s.toggles_len].iter_mut().filter(|t| t.step <= k) {
                while t.step <= k {
                    t.phase += 1;
                    t.step = first_step_at(t.at + (t.phase + 1) as f64 * t.half_period, self.dt);
                }
                self.failures.state[lane][t.thruster].off = t.phase % 2 == 0;
            }
            for i in 0..N {
                let (lo, hi) = self.failures.state_known[lane][i].limits(self.full_lo[i], self.full_hi[i]);
                self.known_lo[i].replace(lane, lo);
                self.known_hi[i].replace(lane, hi);
                let (lo, hi) = self.failures.state[lane][i].limits(self.full_lo[i], self.full_hi[i]);
                self.physical_lo[i].replace(lane, lo);
                self.physical_hi[i].replace(lane, hi);
                self.saturated_at_lo[i].replace(lane, saturation_threshold(lo, -1.0));
                self.saturated_at_hi[i].replace(lane, saturation_threshold(hi, 1.0));
            }
        }
        self.known_is_physical =
            (0..lanes).all(|l| (0..N).all(|i| self.failures.state[l][i].same(&self.failures.state_known[l][i])));
        if !self.rate_limited {
            (self.box_lo, self.box_hi) = (self.known_lo, self.known_hi);
        }
        self.next_event = self.failures.schedules[..lanes].iter().map(Schedule::next_step).min().unwrap_or(usize::MAX);
    }

    /// Whether a residual detector is still watching (then [`Self::check_residuals`] is due
    /// every step).
    #[inline(always)]
    pub fn watching(&self) -> bool {
        self.watching
    }

    /// The residual detectors' step k: `command` is what the thrusters were commanded and
    /// `delivered` the force they give at the step's end, lane by lane. A failure whose
    /// residual has exceeded its threshold at `hold_steps` steps in a row is known from step
    /// k + 1 on.
    ///
    /// Scalar, and out of line (it runs only in loops with such detectors); the lanes come
    /// as arrays, so that no lane intrinsic is compiled out of the width's copy.
    #[cold]
    #[inline(never)]
    pub fn check_residuals<const L: usize>(&mut self, k: usize, command: &[[f64; L]; N], delivered: &[[f64; L]; N]) {
        let lanes = T::LANES.min(MAX_LANES).min(L);
        let mut learnt = false;
        for lane in 0..lanes {
            let s = &mut self.failures.schedules[lane];
            for w in s.watches[..s.watches_len].iter_mut().filter(|w| !w.done) {
                let i = w.thruster;
                let (lo, hi) = self.failures.state_known[lane][i].limits(self.full_lo[i], self.full_hi[i]);
                // The same arithmetic as the force's lag (`lag`): before a failure acts the
                // residual is exactly 0.
                let set = command[i][lane].max(lo).min(hi);
                w.expected = set + (w.expected - set) * self.decay_full[i];
                let over = k >= w.acts && (w.expected - delivered[i][lane]).abs() > w.threshold;
                w.over = if over { w.over + 1 } else { 0 };
                if w.over >= w.hold_steps {
                    w.done = true;
                    s.known_step[w.fault] = s.known_step[w.fault].min(k + 1);
                    // What it sees is the thruster as it now is, whatever its failures: its
                    // physical state (an intermittent one as dead from then on, and what was
                    // known of it before kept).
                    let (now, before) = (self.failures.state[lane][i], self.failures.state_known[lane][i]);
                    let off = now.off || before.off || w.kind == FaultKind::Intermittent;
                    self.failures.state_known[lane][i] = State { off, ..now };
                    learnt = true;
                }
            }
        }
        if learnt {
            // The known limits change from the next step on.
            self.next_event = self.next_event.min(k + 1);
            self.watching = self.failures.schedules[..lanes].iter().any(Schedule::watching);
        }
    }

    /// Per fault of lane `lane` (as listed to [`Self::new`]), the step from which the
    /// allocator knows it (`usize::MAX`: not known).
    pub fn known_steps(&self, lane: usize, faults: usize) -> &[usize] {
        &self.failures.schedules[lane].known_step[..faults.min(MAX_FAULTS + 1)]
    }

    /// The box the allocator may command within this step.
    #[inline(always)]
    pub fn command_box(&self) -> (&SVector<T, N>, &SVector<T, N>) {
        (&self.box_lo, &self.box_hi)
    }

    /// What the thrusters are set to give for the command `u`: each command clamped to
    /// what its thruster can deliver now. `within_box` says `u` lies in this step's box (the
    /// clip and exact allocators guarantee it), so that with no failure pending the clamp
    /// is skipped: it would change nothing.
    #[inline(always)]
    pub fn deliver(&mut self, u: &SVector<T, N>, within_box: bool) -> SVector<T, N> {
        if self.rate_limited {
            self.last_command = *u;
        }
        if within_box && self.known_is_physical {
            return *u;
        }
        clamp_each(u, &self.physical_lo, &self.physical_hi)
    }

    /// A step in which a lagging thruster's force moves towards its set point g as
    /// `g + (f_k - g) exp(-(t - t_k) / T_i)`: the forces at the step's start (f_k; g for an
    /// instantaneous thruster), and the three RK4 stages see: that force at the step's
    /// middle and end, and at its start the value `g + (f_k - g) w_i` with which RK4's
    /// weights (1, 4, 1) / 6 integrate it exactly over the step (see `start_weight`).
    #[inline(always)]
    pub fn lag(&mut self, g: &SVector<T, N>) -> (SVector<T, N>, [SVector<T, N>; 3]) {
        let (mut at_start, mut start, mut half, mut full) =
            ([T::zero(); N], [T::zero(); N], [T::zero(); N], [T::zero(); N]);
        for i in 0..N {
            let (g, f) = (g[i], self.force[i]);
            at_start[i] = if self.start_weight[i] == 0.0 { g } else { f };
            start[i] = g + (f - g) * T::splat(self.start_weight[i]);
            half[i] = g + (f - g) * T::splat(self.decay_half[i]);
            full[i] = g + (f - g) * T::splat(self.decay_full[i]);
        }
        let out = [vector_of(start), vector_of(half), vector_of(full)];
        self.force = out[2];
        (vector_of(at_start), out)
    }
}

/// The weight of last step's force `f_k` in the force RK4's first stage sees, for a lag
/// of `T / dt = tau` steps: with `x = 1 / tau`, `w = 6 tau (1 - e^-x) - 4 e^-x/2 - e^-x`, so
/// that `(start + 4 middle + end) / 6` is the force's exact mean over the step.
///
/// Why not the force at the step's start (`w = 1`): the limit T -> 0 must be the
/// instantaneous thruster (`w = 0`, the set point from t_k on), and with `w = 1` every
/// T > 0, however small, gave RK4's first stage last step's force, a sixth of the step's
/// impulse from a force long gone, until `exp(-dt / T)` underflowed and the step jumped to
/// the instantaneous case (at T = dt / 745). This `w` falls continuously from 1 (it differs
/// from 1 by O((dt / T)^4): 2e-7 at T = 10 dt) to `6 T / dt` as T -> 0, and is 0 at T = 0.
pub fn start_weight(tau: f64) -> f64 {
    if tau <= 0.0 {
        return 0.0;
    }
    let x = 1.0 / tau;
    // exp_m1 keeps 1 - e^-x exact for long lags (x small), where w is a small difference
    // of numbers near 6, 4 and 1.
    6.0 * tau * -(-x).exp_m1() - 4.0 * (-0.5 * x).exp() - (-x).exp()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::faults::ResidualDetector;

    fn layout(tc: f64, rate: Option<f64>) -> ThrusterLayout {
        let p = ThrusterLayout::paper();
        let mut all: Vec<Thruster> = p.thrusters().to_vec();
        for t in all.iter_mut() {
            t.time_constant = tc;
            t.rate_limit = rate;
            t.reverse_max = 60.0;
        }
        ThrusterLayout::new(&all).unwrap()
    }

    #[test]
    fn lag_follows_the_exponential_and_zero_lag_is_the_hold() {
        let dt = 0.1;
        let mut bank = ThrusterBank::<f64, 4>::new(&layout(0.5, None), dt, |_| &[]);
        let u = SVector::<f64, 4>::new(50.0, -80.0, 0.0, 200.0);
        // The command clamped to [-60, 100], approached from f_0 = 0.
        let g = [50.0, -60.0, 0.0, 100.0];
        let mut f = [0.0; 4];
        for k in 0..20 {
            bank.begin_step(k);
            let (at_start, [start, mid, end]) = bank.lag(&bank.clone().deliver(&u, false));
            for i in 0..4 {
                let t = k as f64 * dt;
                let exact = |s: f64| g[i] * (1.0 - (-(t + s) / 0.5f64).exp());
                assert!((mid[i] - exact(dt / 2.0)).abs() < 1e-12 * 100.0);
                assert!((end[i] - exact(dt)).abs() < 1e-12 * 100.0);
                // RK4's weights integrate the force exactly: its mean over the step is
                // g + (f_k - g) (T / dt) (1 - e^-dt/T).
                let mean = g[i] + (f[i] - g[i]) * (0.5 / dt) * (1.0 - (-dt / 0.5f64).exp());
                assert!(((start[i] + 4.0 * mid[i] + end[i]) / 6.0 - mean).abs() < 1e-12 * 100.0, "step {k}");
                assert_eq!(at_start[i], f[i]);
                f[i] = end[i];
            }
        }
        let mut hold = ThrusterBank::<f64, 4>::new(&layout(0.0, None), dt, |_| &[]);
        assert_eq!(hold.deliver(&u, false), SVector::from(g));
        assert!(!hold.lags());
    }

    #[test]
    fn the_start_weight_falls_continuously_from_one_to_the_instantaneous_zero() {
        assert_eq!(start_weight(0.0), 0.0);
        // Its series, 1 - x^4 / 480 + O(x^5) (x = dt / T), for long lags; 6 T / dt for
        // short ones.
        for tau in [5.0, 10.0, 30.0, 100.0] {
            let x: f64 = 1.0 / tau;
            assert!(
                (start_weight(tau) - (1.0 - x.powi(4) / 480.0)).abs() < 2e-3 * x.powi(5) + 1e-15,
                "{tau}"
            );
        }
        for tau in [1e-3, 1.0 / 745.0, 1.0 / 746.0, 1e-300] {
            assert!((start_weight(tau) - 6.0 * tau).abs() <= 1e-12 * tau, "{tau}");
        }
        let mut last = 0.0;
        for k in -300..40 {
            let w = start_weight(1.2f64.powi(k));
            assert!((last..=1.0).contains(&w), "not monotone in [0, 1] at 1.2^{k}: {w}");
            last = w;
        }
    }

    #[test]
    fn an_instantaneous_thruster_beside_lagging_ones_holds_this_steps_command() {
        let p = ThrusterLayout::paper();
        let mut ts: Vec<Thruster> = p.thrusters().to_vec();
        ts[0].time_constant = 0.2;
        let mut bank = ThrusterBank::<f64, 4>::new(&ThrusterLayout::new(&ts).unwrap(), 0.1, |_| &[]);
        for k in 0..3 {
            let u = SVector::<f64, 4>::repeat(10.0 * (k + 1) as f64);
            let (at_start, [start, mid, end]) = bank.lag(&bank.clone().deliver(&u, true));
            assert_eq!((at_start[1], start[1], mid[1], end[1]), (u[1], u[1], u[1], u[1]), "step {k}");
            assert!(start[0] < u[0] && end[0] < u[0]);
        }
    }

    #[test]
    fn rate_limit_narrows_the_box_around_the_last_command() {
        let dt = 0.01;
        let mut bank = ThrusterBank::<f64, 4>::new(&layout(0.0, Some(1000.0)), dt, |_| &[]);
        bank.begin_step(0);
        let (lo, hi) = bank.command_box();
        assert_eq!((lo[0], hi[0]), (-10.0, 10.0)); // u_{-1} = 0, R dt = 10 N
        bank.deliver(&SVector::from([95.0, -55.0, 0.0, 0.0]), false);
        bank.begin_step(1);
        let (lo, hi) = bank.command_box();
        assert_eq!((lo[0], hi[0]), (85.0, 100.0)); // clamped to forward_max
        assert_eq!((lo[1], hi[1]), (-60.0, -45.0)); // and to reverse_max
    }

    #[test]
    fn faults_act_then_become_known_from_their_first_step() {
        let f = [ThrusterFault::loss(2, 0.3, 0.25, Some(0.2))];
        let dt = 0.1;
        let mut bank = ThrusterBank::<f64, 4>::new(&layout(0.0, None), dt, |_| &f);
        let mut seen = vec![];
        for k in 0..7 {
            bank.begin_step(k);
            let hi = bank.command_box().1[2];
            // An allocator's command lies in the box; the clamp to what the thruster can give
            // is skipped only while no failure is pending.
            let u = SVector::from([0.0, 0.0, 90.0f64.min(hi), 0.0]);
            seen.push((bank.deliver(&u, true)[2], hi));
        }
        // Acts from step 3 (3 dt >= 0.3), known from step 5 (5 dt >= 0.5).
        assert_eq!(
            seen,
            [
                (90.0, 100.0),
                (90.0, 100.0),
                (90.0, 100.0),
                (25.0, 100.0),
                (25.0, 100.0),
                (25.0, 25.0),
                (25.0, 25.0)
            ]
        );
        assert_eq!(bank.saturated_at_hi[2], 25.0 * (1.0 - 1e-9));
    }

    fn kind(
        thruster: usize,
        at: f64,
        known_after: Option<f64>,
        kind: FaultKind,
        value: f64,
    ) -> ThrusterFault {
        ThrusterFault { kind, value, ..ThrusterFault::loss(thruster, at, 0.0, known_after) }
    }

    /// (delivered, known box) of thruster `i` over steps 0..n, the allocator commanding
    /// `ask` (within the box).
    fn trace(f: &[ThrusterFault], i: usize, ask: f64, n: usize) -> Vec<(f64, f64, f64)> {
        let mut bank = ThrusterBank::<f64, 4>::new(&layout(0.0, None), 0.1, |_| f);
        (0..n)
            .map(|k| {
                bank.begin_step(k);
                let (lo, hi) = (bank.command_box().0[i], bank.command_box().1[i]);
                let mut u = SVector::<f64, 4>::zeros();
                u[i] = ask.clamp(lo, hi);
                (bank.deliver(&u, true)[i], lo, hi)
            })
            .collect()
    }

    #[test]
    fn a_stuck_or_drive_off_thruster_gives_its_value_whatever_it_is_asked() {
        // Limits [-60, 100]: +0.5 is 50 N, -0.5 is -30 N; acts from step 3, known from 5.
        for (k, v, pinned) in [(FaultKind::Stuck, 0.5, 50.0), (FaultKind::DriveOff, -0.5, -30.0)] {
            let seen = trace(&[kind(2, 0.3, Some(0.2), k, v)], 2, 90.0, 7);
            let full = (90.0, -60.0, 100.0);
            assert_eq!(seen[..3], [full; 3], "{k:?}");
            assert_eq!(seen[3..5], [(pinned, -60.0, 100.0); 2], "{k:?}: acts, not yet known");
            assert_eq!(seen[5..], [(pinned, pinned, pinned); 2], "{k:?}: known, the box is its force");
            // Another thruster is untouched.
            assert!(trace(&[kind(2, 0.3, Some(0.2), k, v)], 1, 90.0, 7).iter().all(|s| *s == full));
        }
        // Never known: the box stays the full limits.
        let seen = trace(&[kind(0, 0.0, None, FaultKind::Stuck, 1.0)], 0, -20.0, 50);
        assert!(seen.iter().all(|s| *s == (100.0, -60.0, 100.0)), "{seen:?}");
    }

    #[test]
    fn an_intermittent_thruster_is_dead_then_working_each_half_period() {
        // Times exact in binary: dt 0.125 s, from 0.25 s (step 2), period 0.5 s: dead at
        // steps 2, 3, working at 4, 5, dead at 6, 7, ...; known after 0.5 s (step 6): dead to
        // the allocator from then on.
        let f = [kind(1, 0.25, Some(0.5), FaultKind::Intermittent, 0.5)];
        let mut bank = ThrusterBank::<f64, 4>::new(&layout(0.0, None), 0.125, |_| &f);
        let seen: Vec<(f64, f64, f64)> = (0..14)
            .map(|k| {
                bank.begin_step(k);
                let (lo, hi) = (bank.command_box().0[1], bank.command_box().1[1]);
                (bank.deliver(&SVector::from([0.0, 40.0f64.clamp(lo, hi), 0.0, 0.0]), true)[1], lo, hi)
            })
            .collect();
        let got: Vec<f64> = seen.iter().map(|s| s.0).collect();
        assert_eq!(got, [40.0, 40.0, 0.0, 0.0, 40.0, 40.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        assert!(seen[..6].iter().all(|s| (s.1, s.2) == (-60.0, 100.0)));
        assert!(seen[6..].iter().all(|s| (s.1, s.2) == (0.0, 0.0)), "{seen:?}");
        // Never known, commanded 40 N throughout: working again and again.
        let f = [kind(1, 0.25, None, FaultKind::Intermittent, 0.5)];
        let mut bank = ThrusterBank::<f64, 4>::new(&layout(0.0, None), 0.125, |_| &f);
        let on: Vec<bool> = (0..14)
            .map(|k| {
                bank.begin_step(k);
                bank.deliver(&SVector::from([0.0, 40.0, 0.0, 0.0]), true)[1] != 0.0
            })
            .collect();
        let expect =
            [true, true, false, false, true, true, false, false, true, true, false, false, true, true];
        assert_eq!(on, expect);
    }

    /// Steps 0..n of a bank under the command `ask(k)` on every thruster (clamped into the
    /// box), as the closed loop runs it with a residual detector: (known step of each fault,
    /// the boxes' upper limits of thruster `i` per step).
    fn detect(f: &[ThrusterFault], tc: f64, i: usize, ask: impl Fn(usize) -> f64, n: usize) -> (Vec<usize>, Vec<f64>) {
        let mut bank = ThrusterBank::<f64, 4>::new(&layout(tc, None), 0.1, |_| f);
        let mut his = vec![];
        for k in 0..n {
            bank.begin_step(k);
            let (lo, hi) = bank.command_box();
            his.push(hi[i]);
            let u = SVector::<f64, 4>::from_fn(|j, _| ask(k).clamp(lo[j], hi[j]));
            let set = bank.deliver(&u, true);
            let end = if bank.lags() { bank.lag(&set).1[2] } else { set };
            if bank.watching() {
                let (c, d): ([[f64; 1]; 4], [[f64; 1]; 4]) = (std::array::from_fn(|j| [u[j]]), std::array::from_fn(|j| [end[j]]));
                bank.check_residuals(k, &c, &d);
            }
        }
        (bank.known_steps(0, f.len()).to_vec(), his)
    }

    /// `f` known by a residual detector that holds for `hold_steps` steps of 0.1 s.
    fn residual(f: ThrusterFault, threshold: f64, hold_steps: usize) -> ThrusterFault {
        let hold = if hold_steps == 1 { 0.0 } else { hold_steps as f64 * 0.1 };
        ThrusterFault { detector: Some(ResidualDetector { threshold, hold }), known_after: None, ..f }
    }

    #[test]
    fn a_residual_detector_learns_when_the_discrete_lag_says() {
        // Dead from step 3 under a steady 90 N command, lag T = 2 s at dt 0.1 (a = e^-0.05):
        // the residual after m steps is 90 (1 - a^m), above 10 N (0.1 of the larger limit,
        // 100 N) first at m* = 3, so with a hold of 2 steps it is known from step
        // 3 + m* + 2 - 1 = 7, and from then on the box is [0, 0].
        let f = [residual(kind(2, 0.3, None, FaultKind::Loss, 0.0), 0.1, 2)];
        let a = (-0.05f64).exp();
        let m = (1..).find(|&m| 90.0 * (1.0 - a.powi(m)) > 10.0).unwrap();
        assert_eq!(m, 3);
        let (known, his) = detect(&f, 2.0, 2, |_| 90.0, 12);
        assert_eq!(known, [7]);
        assert!(his[..7].iter().all(|&h| h == 100.0) && his[7..].iter().all(|&h| h == 0.0), "{his:?}");
        // Instantaneous thrusters: the residual is the whole 90 N at once (m* = 1).
        assert_eq!(detect(&f, 0.0, 2, |_| 90.0, 12).0, [3 + 1 + 2 - 1]);
        // A stuck thruster known as its force: the box is that force from the step on.
        let stuck = [residual(kind(1, 0.3, None, FaultKind::Stuck, -0.5), 0.1, 1)];
        let (known, his) = detect(&stuck, 0.0, 1, |_| 20.0, 8);
        assert_eq!(known, [4]);
        assert_eq!(his[4..], [-30.0; 4]);
    }

    #[test]
    fn a_residual_detector_raises_no_false_alarm_and_misses_what_it_cannot_see() {
        // A varying command through lag and rate limits, with no failure until 5 s: the
        // residual is exactly 0 before it (the same arithmetic as the force).
        let f = [residual(kind(0, 5.0, None, FaultKind::Loss, 0.0), 1e-9, 1)];
        let ask = |k: usize| 80.0 * (0.37 * k as f64).sin();
        let (known, _) = detect(&f, 0.3, 0, ask, 100);
        assert!(known[0] > 50 && known[0] <= 52, "{known:?}");
        // A thruster stuck at what it is asked, or a loss never asked beyond what is left,
        // gives no residual: never known.
        let same = [residual(kind(3, 0.5, None, FaultKind::Stuck, 0.4), 0.05, 1)];
        assert_eq!(detect(&same, 0.0, 3, |_| 40.0, 30).0, [usize::MAX]);
        let mild = [residual(kind(3, 0.5, None, FaultKind::Loss, 0.0), 0.05, 1)];
        let half = [ThrusterFault { remaining: 0.5, ..mild[0] }];
        assert_eq!(detect(&half, 0.0, 3, |_| 40.0, 30).0, [usize::MAX]);
        // A delay and a detector side by side: each known when its rule says.
        let both = [kind(1, 0.2, Some(0.3), FaultKind::Loss, 0.0), mild[0]];
        assert_eq!(detect(&both, 0.0, 3, |_| 40.0, 30).0, [5, 6]);
    }

    #[test]
    fn two_failures_of_one_thruster_are_each_learnt_of_from_their_own_residual() {
        // Dead at step 2, known after 0.3 s (step 5); stuck at 50 N from step 10, detected:
        // the residual of the first (steps 2-4) is not taken for the second, which is learnt
        // of once it acts, as the thruster then is (pinned at 50 N).
        let f = [kind(1, 0.2, Some(0.3), FaultKind::Loss, 0.0), residual(kind(1, 1.0, None, FaultKind::Stuck, 0.5), 0.1, 1)];
        let (known, his) = detect(&f, 0.0, 1, |_| 40.0, 14);
        assert_eq!(known, [5, 11]);
        assert_eq!(his[5..11], [0.0; 6]);
        assert_eq!(his[11..], [50.0; 3]);
    }
}
