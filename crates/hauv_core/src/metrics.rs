//! Station-keeping metrics of one run, reduced while the run goes (O(1) memory), so a
//! Monte Carlo never keeps trajectories it does not need.

use crate::kinematics::wrap_angle;
use nalgebra::{Vector3, Vector4, Vector6};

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
    /// Largest |U_i| delivered, N.
    pub max_thrust_n: f64,
    /// Integral of U^T U over the run, N^2 s.
    pub control_effort_n2s: f64,
    /// Fraction of steps in which some thruster was at (or, for pinv, beyond) its limit.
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

/// The running reduction behind [`Metrics`].
#[derive(Debug, Clone, Copy)]
pub struct MetricsAccumulator {
    target: Vector3<f64>,
    settle_time: f64,
    limit: f64,
    dt: f64,
    samples: usize,
    steps: usize,
    saturated_steps: usize,
    max_pos: f64,
    sum_pos2: f64,
    last_pos: f64,
    max_heading: f64,
    max_thrust: f64,
    effort: f64,
    chattering: f64,
    last_tau: Option<Vector3<f64>>,
}

impl MetricsAccumulator {
    /// Heading errors count from `settle_time` on (half the run's duration).
    pub fn new(target: Vector3<f64>, settle_time: f64, limit: f64, dt: f64) -> Self {
        Self {
            target,
            settle_time,
            limit,
            dt,
            samples: 0,
            steps: 0,
            saturated_steps: 0,
            max_pos: 0.0,
            sum_pos2: 0.0,
            last_pos: 0.0,
            max_heading: 0.0,
            max_thrust: 0.0,
            effort: 0.0,
            chattering: 0.0,
            last_tau: None,
        }
    }

    /// One state sample at time t (the initial state and the state after every step).
    #[inline]
    pub fn sample(&mut self, t: f64, state: &Vector6<f64>) {
        let (dx, dy) = (state[0] - self.target.x, state[1] - self.target.y);
        // sqrt of the sum of squares rather than hypot: no overflow is possible here and
        // libm's hypot costs several times more.
        let d = (dx * dx + dy * dy).sqrt();
        self.samples += 1;
        self.max_pos = self.max_pos.max(d);
        self.sum_pos2 += d * d;
        self.last_pos = d;
        // A small tolerance so that the sample at exactly T/2 counts despite rounding in k dt.
        if t >= self.settle_time - 1e-9 * self.dt {
            let e = wrap_angle(self.target.z - state[2]).abs();
            self.max_heading = self.max_heading.max(e);
        }
    }

    /// One step's commanded force and delivered thrust.
    #[inline]
    pub fn step(&mut self, tau_cmd: &Vector3<f64>, thrust: &Vector4<f64>) {
        self.steps += 1;
        let peak = thrust.amax();
        self.max_thrust = self.max_thrust.max(peak);
        // Exact and clip allocation land on the limit up to rounding.
        if peak >= self.limit * (1.0 - 1e-9) {
            self.saturated_steps += 1;
        }
        self.effort += thrust.norm_squared() * self.dt;
        if let Some(prev) = self.last_tau {
            self.chattering += (tau_cmd - prev).abs().sum();
        }
        self.last_tau = Some(*tau_cmd);
    }

    pub fn finish(&self) -> Metrics {
        Metrics {
            max_position_error_m: self.max_pos,
            rms_position_error_m: (self.sum_pos2 / self.samples.max(1) as f64).sqrt(),
            final_position_error_m: self.last_pos,
            max_heading_error_deg: self.max_heading.to_degrees(),
            max_thrust_n: self.max_thrust,
            control_effort_n2s: self.effort,
            saturated_fraction: self.saturated_steps as f64 / self.steps.max(1) as f64,
            chattering: self.chattering,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metrics_of_a_hand_made_trajectory() {
        let mut acc = MetricsAccumulator::new(Vector3::new(1.0, 0.0, 0.0), 1.0, 100.0, 0.5);
        // Distances 3, 4 (a 3-4-5 triangle point), 0 at t = 0, 0.5, 1.0; heading error 0.1 rad at t = 1.
        acc.sample(0.0, &Vector6::new(4.0, 0.0, 1.0, 0.0, 0.0, 0.0));
        acc.step(&Vector3::new(1.0, 0.0, 0.0), &Vector4::new(100.0, 0.0, 0.0, 0.0));
        acc.sample(0.5, &Vector6::new(1.0, 4.0, 1.0, 0.0, 0.0, 0.0));
        acc.step(&Vector3::new(0.0, 2.0, 0.0), &Vector4::new(0.0, -3.0, 4.0, 0.0));
        acc.sample(1.0, &Vector6::new(1.0, 0.0, -0.1, 0.0, 0.0, 0.0));
        let m = acc.finish();
        assert_eq!(m.max_position_error_m, 4.0);
        assert!((m.rms_position_error_m - (25.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert_eq!(m.final_position_error_m, 0.0);
        assert!((m.max_heading_error_deg - 0.1f64.to_degrees()).abs() < 1e-12);
        assert_eq!(m.max_thrust_n, 100.0);
        assert!((m.control_effort_n2s - (10_000.0 + 25.0) * 0.5).abs() < 1e-9);
        assert_eq!(m.saturated_fraction, 0.5);
        assert_eq!(m.chattering, 3.0);
    }
}
