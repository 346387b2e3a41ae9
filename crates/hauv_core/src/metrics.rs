//! Station-keeping metrics of one run, reduced while the run goes (O(1) memory), so a
//! Monte Carlo never keeps trajectories it does not need.

use crate::kinematics::wrap_angle;
use crate::lanes::{splat_matrix, Real};
use nalgebra::{SVector, Vector3, Vector6};

/// Names and order of the metrics, as they appear in `Run.metrics` and Monte Carlo output.
pub const METRIC_NAMES: [&str; 8] = [
    "max_position_error_m",
    "rms_position_error_m",
    "final_position_error_m",
    "max_heading_error_deg",
    "max_thrust_n",
    "control_effort_n2s",
    "saturated_fraction",
    "chattering",
];

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Metrics {
    /// Largest horizontal distance from the target over the run, m.
    pub max_position_error_m: f64,
    /// Root mean square of that distance over the state samples, m.
    pub rms_position_error_m: f64,
    /// Distance at the end of the run, m.
    pub final_position_error_m: f64,
    /// Largest |heading error| over the second half of the run (after the turn), deg.
    pub max_heading_error_deg: f64,
    /// Largest |force| a thruster delivered (at the start of a step), N.
    pub max_thrust_n: f64,
    /// Integral of the delivered forces' sum of squares over the run, N^2 s.
    pub control_effort_n2s: f64,
    /// Fraction of steps in which some thruster was commanded at (or, for pinv, beyond)
    /// what it could deliver: its own limit, as failures leave it.
    pub saturated_fraction: f64,
    /// Total variation of the commanded force, sum over steps of |tau_k - tau_{k-1}|_1.
    pub chattering: f64,
}

impl Metrics {
    pub fn nan() -> Self {
        Self::from_array([f64::NAN; 8])
    }

    pub fn to_array(&self) -> [f64; 8] {
        [
            self.max_position_error_m,
            self.rms_position_error_m,
            self.final_position_error_m,
            self.max_heading_error_deg,
            self.max_thrust_n,
            self.control_effort_n2s,
            self.saturated_fraction,
            self.chattering,
        ]
    }

    pub fn from_array(a: [f64; 8]) -> Self {
        Self {
            max_position_error_m: a[0],
            rms_position_error_m: a[1],
            final_position_error_m: a[2],
            max_heading_error_deg: a[3],
            max_thrust_n: a[4],
            control_effort_n2s: a[5],
            saturated_fraction: a[6],
            chattering: a[7],
        }
    }
}

/// The running reduction behind [`Metrics`], over a lane type: one run, or one run per
/// SIMD lane (every lane steps in lockstep, so the counters are shared).
#[derive(Debug, Clone, Copy)]
pub struct MetricsAccumulator<T> {
    target: Vector3<T>,
    settle_time: f64,
    dt: T,
    samples: usize,
    steps: usize,
    saturated_steps: T,
    max_pos: T,
    sum_pos2: T,
    last_pos: T,
    max_heading: T,
    max_thrust: T,
    effort: T,
    chattering: T,
    last_tau: Option<Vector3<T>>,
}

impl<T: Real> MetricsAccumulator<T> {
    /// Heading errors count from `settle_time` on (half the run's duration).
    pub fn new(target: Vector3<f64>, settle_time: f64, dt: f64) -> Self {
        let zero = T::zero();
        Self {
            target: splat_matrix(&target),
            settle_time,
            dt: T::splat(dt),
            samples: 0,
            steps: 0,
            saturated_steps: zero,
            max_pos: zero,
            sum_pos2: zero,
            last_pos: zero,
            max_heading: zero,
            max_thrust: zero,
            effort: zero,
            chattering: zero,
            last_tau: None,
        }
    }

    /// One state sample at time t (the initial state and the state after every step).
    #[inline(always)]
    pub fn sample(&mut self, t: f64, state: &Vector6<T>) {
        let (dx, dy) = (state[0] - self.target.x, state[1] - self.target.y);
        // sqrt of the sum of squares rather than hypot: no overflow is possible here and
        // libm's hypot costs several times more.
        let d = (dx * dx + dy * dy).simd_sqrt();
        self.samples += 1;
        self.max_pos = self.max_pos.simd_max(d);
        self.sum_pos2 += d * d;
        self.last_pos = d;
        // A small tolerance so that the sample at exactly T/2 counts despite rounding in k dt.
        if t >= self.settle_time - 1e-9 * self.dt.extract(0) {
            let e = wrap_angle(self.target.z - state[2]).simd_abs();
            self.max_heading = self.max_heading.simd_max(e);
        }
    }

    /// One step: the commanded body force, the thrusters' commands, the forces they
    /// delivered at the step's start, and where a command counts as saturated (a thruster's
    /// limit as failures leave it, less 1e-9 of it: exact and clip land on the limit up to
    /// rounding; for a dead thruster, anything but 0).
    #[inline(always)]
    pub fn step<const N: usize>(
        &mut self,
        tau_cmd: &Vector3<T>,
        command: &SVector<T, N>,
        delivered: &SVector<T, N>,
        saturated_at_lo: &SVector<T, N>,
        saturated_at_hi: &SVector<T, N>,
    ) {
        self.steps += 1;
        let zero = T::zero();
        let peak = delivered.iter().fold(zero, |m, u| m.simd_max(u.simd_abs()));
        self.max_thrust = self.max_thrust.simd_max(peak);
        let mut at_limit = command[0].simd_ge(saturated_at_hi[0]) | command[0].simd_le(saturated_at_lo[0]);
        for i in 1..N {
            at_limit =
                at_limit | command[i].simd_ge(saturated_at_hi[i]) | command[i].simd_le(saturated_at_lo[i]);
        }
        self.saturated_steps += T::one().select(at_limit, zero);
        self.effort += delivered.iter().fold(zero, |s, u| s + *u * *u) * self.dt;
        if let Some(prev) = self.last_tau {
            let d = tau_cmd - prev;
            self.chattering += d.x.simd_abs() + d.y.simd_abs() + d.z.simd_abs();
        }
        self.last_tau = Some(*tau_cmd);
    }

    /// The metrics of lane `lane` (0 for `f64`).
    pub fn finish(&self, lane: usize) -> Metrics {
        let at = |v: T| v.extract(lane);
        Metrics {
            max_position_error_m: at(self.max_pos),
            rms_position_error_m: (at(self.sum_pos2) / self.samples.max(1) as f64).sqrt(),
            final_position_error_m: at(self.last_pos),
            max_heading_error_deg: at(self.max_heading).to_degrees(),
            max_thrust_n: at(self.max_thrust),
            control_effort_n2s: at(self.effort),
            saturated_fraction: at(self.saturated_steps) / self.steps.max(1) as f64,
            chattering: at(self.chattering),
        }
    }
}

/// Names and order of a run's unallocated-wrench metrics ([`Unallocated::to_array`]), which
/// only a loop with failures reports (a listed `ThrusterFault` or a `RandomFault`).
pub const WRENCH_METRIC_NAMES: [&str; 3] =
    ["max_unallocated_force_n", "max_unallocated_moment_nm", "unallocated_impulse_ns"];

/// The wrench the thrusters did not give (docs/model.md §8): per step, the commanded body
/// force tau less the body force `T f` of the forces the thrusters delivered at the step's
/// start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Unallocated {
    /// Largest horizontal norm `|(tau - T f)_xy|` over the steps, N.
    pub max_force_n: f64,
    /// Largest `|(tau - T f)_yaw|` over the steps, N m.
    pub max_moment_nm: f64,
    /// Integral of that horizontal norm over the run (rectangle rule, as
    /// `control_effort_n2s`), N s.
    pub impulse_ns: f64,
}

impl Unallocated {
    pub fn nan() -> Self {
        Self::from_array([f64::NAN; 3])
    }

    pub fn to_array(&self) -> [f64; 3] {
        [self.max_force_n, self.max_moment_nm, self.impulse_ns]
    }

    pub fn from_array(a: [f64; 3]) -> Self {
        Self { max_force_n: a[0], max_moment_nm: a[1], impulse_ns: a[2] }
    }
}

/// The running reduction behind [`Unallocated`], lane by lane in the lanes' own arithmetic
/// (the same operations in the same order at every width). The kernel keeps one only when
/// the loop has failures, so a loop without them steps as it did.
#[derive(Debug, Clone, Copy)]
pub struct WrenchAccumulator<T> {
    dt: T,
    max_force: T,
    max_moment: T,
    impulse: T,
}

impl<T: Real> WrenchAccumulator<T> {
    pub fn new(dt: f64) -> Self {
        let zero = T::zero();
        Self { dt: T::splat(dt), max_force: zero, max_moment: zero, impulse: zero }
    }

    /// One step: the commanded body force and the body force the thrusters delivered at the
    /// step's start.
    #[inline(always)]
    pub fn step(&mut self, commanded: &Vector3<T>, delivered: &Vector3<T>) {
        let (dx, dy) = (commanded.x - delivered.x, commanded.y - delivered.y);
        let force = (dx * dx + dy * dy).simd_sqrt();
        self.max_force = self.max_force.simd_max(force);
        self.max_moment = self.max_moment.simd_max((commanded.z - delivered.z).simd_abs());
        self.impulse += force * self.dt;
    }

    /// Every lane's unallocated wrench, each register stored once: the kernel's summaries
    /// (collected out of line) then read plain numbers, not lanes.
    #[inline(always)]
    pub fn lanes<const L: usize>(&self) -> [Unallocated; L]
    where
        T: crate::lanes::Wide<L>,
    {
        let (f, m, i) = (self.max_force.to_array(), self.max_moment.to_array(), self.impulse.to_array());
        std::array::from_fn(|lane| Unallocated { max_force_n: f[lane], max_moment_nm: m[lane], impulse_ns: i[lane] })
    }

    /// The unallocated wrench of lane `lane` (0 for `f64`).
    pub fn finish(&self, lane: usize) -> Unallocated {
        Unallocated {
            max_force_n: self.max_force.extract(lane),
            max_moment_nm: self.max_moment.extract(lane),
            impulse_ns: self.impulse.extract(lane),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metrics_of_a_hand_made_trajectory() {
        let mut acc = MetricsAccumulator::<f64>::new(Vector3::new(1.0, 0.0, 0.0), 1.0, 0.5);
        // Thresholds as ThrusterBank sets them: limits less 1e-9, a dead thruster's +-tiny.
        let near = 1.0 - 1e-9;
        let lo = SVector::<f64, 4>::new(-100.0 * near, -100.0 * near, -100.0 * near, -f64::MIN_POSITIVE);
        let hi = SVector::<f64, 4>::new(100.0 * near, 100.0 * near, 100.0 * near, f64::MIN_POSITIVE);
        // Distances 3, 4 (a 3-4-5 triangle point), 0 at t = 0, 0.5, 1.0; heading error 0.1 rad at t = 1.
        acc.sample(0.0, &Vector6::new(4.0, 0.0, 1.0, 0.0, 0.0, 0.0));
        let u = SVector::<f64, 4>::new(100.0, 0.0, 0.0, 0.0);
        acc.step(&Vector3::new(1.0, 0.0, 0.0), &u, &u, &lo, &hi);
        acc.sample(0.5, &Vector6::new(1.0, 4.0, 1.0, 0.0, 0.0, 0.0));
        // Thruster 3 (dead: hi = 0) commanded 0 is not saturated.
        let u = SVector::<f64, 4>::new(0.0, -3.0, 4.0, 0.0);
        acc.step(&Vector3::new(0.0, 2.0, 0.0), &u, &u, &lo, &hi);
        acc.sample(1.0, &Vector6::new(1.0, 0.0, -0.1, 0.0, 0.0, 0.0));
        let m = acc.finish(0);
        assert_eq!(m.max_position_error_m, 4.0);
        assert!((m.rms_position_error_m - (25.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert_eq!(m.final_position_error_m, 0.0);
        assert!((m.max_heading_error_deg - 0.1f64.to_degrees()).abs() < 1e-12);
        assert_eq!(m.max_thrust_n, 100.0);
        assert!((m.control_effort_n2s - (10_000.0 + 25.0) * 0.5).abs() < 1e-9);
        assert_eq!(m.saturated_fraction, 0.5);
        assert_eq!(m.chattering, 3.0);
    }

    #[test]
    fn the_unallocated_wrench_of_hand_made_steps() {
        let mut acc = WrenchAccumulator::<f64>::new(0.5);
        // Short by (3, 4) N and 2 N m, then by (0, -1) N and -5 N m, then nothing.
        acc.step(&Vector3::new(10.0, 4.0, 1.0), &Vector3::new(7.0, 0.0, -1.0));
        acc.step(&Vector3::new(0.0, -1.0, -5.0), &Vector3::zeros());
        acc.step(&Vector3::new(2.0, 2.0, 2.0), &Vector3::new(2.0, 2.0, 2.0));
        let u = acc.finish(0);
        assert_eq!(u.max_force_n, 5.0);
        assert_eq!(u.max_moment_nm, 5.0);
        assert_eq!(u.impulse_ns, (5.0 + 1.0) * 0.5);
        assert_eq!(Unallocated::from_array(u.to_array()), u);
    }
}
