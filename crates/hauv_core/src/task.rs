//! What a station-keeping environment (`hauv.gym`) makes of a plant's vehicles after each
//! step: the observation, the default reward and the episode's end, per row, computed by
//! the plant's own threads right after the step while the rows are in their caches (in
//! numpy they were a dozen passes over the rows, more than the step itself).
//!
//! Each number is the one `hauv.gym`'s numpy reference computes, operation for operation
//! (the same sums in the same order), so the two agree to the bit; the Python tests check it.

use crate::error::{HauvError, Result};

/// A part of an observation, in the order a task lists them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    /// The target's position minus the vehicle's, earth frame (2 columns, m).
    PositionError,
    /// The target's heading minus the vehicle's, wrapped to [-pi, pi] (1 column, rad).
    HeadingError,
    /// Body `[u, v, r]` (3 columns).
    Velocity,
    /// The true earth-frame current (2 columns, m/s).
    Current,
}

impl Part {
    /// Its columns in an observation.
    pub fn width(self) -> usize {
        match self {
            Part::PositionError | Part::Current => 2,
            Part::HeadingError => 1,
            Part::Velocity => 3,
        }
    }
}

impl std::str::FromStr for Part {
    type Err = HauvError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "position_error" => Ok(Part::PositionError),
            "heading_error" => Ok(Part::HeadingError),
            "velocity" => Ok(Part::Velocity),
            "current" => Ok(Part::Current),
            _ => Err(HauvError::Choice {
                name: "observation part",
                value: s.to_string(),
                allowed: "\"position_error\", \"heading_error\", \"velocity\", \"current\"",
            }),
        }
    }
}

/// An environment's observation, reward and episode end.
#[derive(Debug, Clone, PartialEq)]
pub struct Task {
    /// The target `[x, y, psi]` (m, m, rad).
    pub target: [f64; 3],
    /// The observation's parts, in order.
    pub parts: Vec<Part>,
    /// The watch circle's radius squared, m^2: beyond it an episode terminates.
    pub watch_radius_sq: f64,
    /// From this time on (s) an episode is truncated.
    pub end_time: f64,
    /// The default reward's weight of thrust effort; `None`: the caller computes rewards.
    pub effort: Option<f64>,
    /// Per thruster, 1 over its forward limit and 1 over its reverse limit (both > 0).
    pub inv_hi: Vec<f64>,
    pub inv_lo: Vec<f64>,
}

impl Task {
    /// The observation's columns.
    pub fn width(&self) -> usize {
        self.parts.iter().map(|p| p.width()).sum()
    }

    /// Checks the task against a layout of `thrusters` thrusters.
    pub fn validate(&self, thrusters: usize) -> Result<()> {
        let bad = |name: &'static str, value: String, allowed: &'static str| Err(HauvError::Parameter { name, value, allowed });
        if self.parts.is_empty() {
            return bad("observation", "no parts".into(), "at least one part");
        }
        if self.inv_hi.len() != thrusters || self.inv_lo.len() != thrusters {
            return bad("task", format!("{} and {} thruster limits", self.inv_hi.len(), self.inv_lo.len()), "one per thruster of the layout");
        }
        if !self.target.iter().all(|v| v.is_finite()) {
            return bad("target", format!("{:?}", self.target), "finite numbers");
        }
        if !(self.watch_radius_sq > 0.0 && self.watch_radius_sq.is_finite()) {
            return bad("watch_radius", format!("{} squared", self.watch_radius_sq), "finite and > 0");
        }
        if !(self.end_time > 0.0 && self.end_time.is_finite()) {
            return bad("max_time", self.end_time.to_string(), "finite and > 0");
        }
        if self.effort.is_some_and(|e| !e.is_finite()) {
            return bad("effort", format!("{:?}", self.effort), "a finite weight");
        }
        if !self.inv_hi.iter().chain(&self.inv_lo).all(|v| *v > 0.0) {
            return bad("task", "a thruster limit of 0".into(), "thruster limits > 0 (their inverses weigh the effort)");
        }
        Ok(())
    }
}

/// One row's state, current, thrusters' commands, time and whether it diverged: what the
/// task reads.
pub struct Row<'a> {
    pub state: &'a [f64],
    pub current: &'a [f64],
    pub thrust: &'a [f64],
    pub time: f64,
    pub diverged: bool,
}

/// One row's outcome, written in place: its observation, and (unless `fresh`, an episode's
/// first) its reward and flags; a fresh row gets reward 0 and neither flag (gymnasium's
/// next-step autoreset).
pub struct Outcome<'a> {
    pub observation: &'a mut [f64],
    pub reward: &'a mut f64,
    pub terminated: &'a mut bool,
    pub truncated: &'a mut bool,
}

impl Task {
    /// Row `row`'s outcome (see [`Outcome`]). Inlined into the plant's command, so that it
    /// is compiled inside the lane width's copy of the kernel: in the AVX2 and AVX-512
    /// copies `round_ties_even` is one instruction (SSE4.1's `roundsd`), where the SSE2
    /// baseline calls libm's `rint` (the same bits).
    #[inline(always)]
    pub fn evaluate(&self, row: &Row<'_>, out: Outcome<'_>, fresh: bool) {
        let x = row.state;
        let ex = self.target[0] - x[0];
        let ey = self.target[1] - x[1];
        let d = self.target[2] - x[2];
        // numpy's `d - (2 pi) rint(d / (2 pi))`, rint rounding half to even.
        let e_psi = d - (2.0 * std::f64::consts::PI) * (d * (0.5 / std::f64::consts::PI)).round_ties_even();
        let obs = out.observation;
        let mut j = 0;
        for part in &self.parts {
            // Each part's columns one by one: a slice of the part's width copied at once
            // was a memcpy call per part and row (a tenth of a step, perf).
            match part {
                Part::PositionError => (obs[j], obs[j + 1]) = (ex, ey),
                Part::HeadingError => obs[j] = e_psi,
                Part::Velocity => (obs[j], obs[j + 1], obs[j + 2]) = (x[3], x[4], x[5]),
                Part::Current => (obs[j], obs[j + 1]) = (row.current[0], row.current[1]),
            }
            j += part.width();
        }
        if fresh {
            (*out.reward, *out.terminated, *out.truncated) = (0.0, false, false);
            return;
        }
        if let Some(effort) = self.effort {
            // Each command over its limit in its direction, within [-1, 1], squared and
            // summed over the thrusters in order. The limit is chosen from both loaded, which
            // compiles to a select: a branch on the sign of random commands mispredicts half
            // the time.
            let mut effort_sq = 0.0;
            for ((&u, &hi), &lo) in row.thrust.iter().zip(&self.inv_hi).zip(&self.inv_lo) {
                let f = (u * if u >= 0.0 { hi } else { lo }).clamp(-1.0, 1.0);
                effort_sq += f * f;
            }
            *out.reward = -(ex * ex + ey * ey + e_psi * e_psi + effort * effort_sq);
        }
        let terminated = ex * ex + ey * ey > self.watch_radius_sq || row.diverged;
        *out.terminated = terminated;
        *out.truncated = row.time >= self.end_time && !terminated;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn task() -> Task {
        Task {
            target: [1.0, -2.0, PI / 2.0],
            parts: vec![Part::Current, Part::HeadingError, Part::PositionError, Part::Velocity],
            watch_radius_sq: 4.0,
            end_time: 1.0,
            effort: Some(0.5),
            inv_hi: vec![1.0 / 100.0, 1.0 / 50.0],
            inv_lo: vec![1.0 / 80.0, 1.0 / 50.0],
        }
    }

    /// (observation, reward, terminated, truncated) of one row.
    fn outcome(t: &Task, state: [f64; 6], thrust: [f64; 2], time: f64, diverged: bool, fresh: bool) -> (Vec<f64>, f64, bool, bool) {
        let mut obs = vec![f64::NAN; t.width()];
        let (mut reward, mut term, mut trunc) = (f64::NAN, true, true);
        let row = Row { state: &state, current: &[0.25, -0.5], thrust: &thrust, time, diverged };
        t.evaluate(&row, Outcome { observation: &mut obs, reward: &mut reward, terminated: &mut term, truncated: &mut trunc }, fresh);
        (obs, reward, term, trunc)
    }

    #[test]
    fn the_observation_holds_its_parts_in_order_and_the_heading_error_is_wrapped() {
        let t = task();
        assert_eq!(t.width(), 8);
        // Heading 0 from a target of pi/2 ... and from -pi: the error pi/2, then wrapped
        // from 3 pi / 2 to -pi / 2.
        let (obs, ..) = outcome(&t, [0.0, 0.0, 0.0, 0.1, 0.2, 0.3], [0.0, 0.0], 0.0, false, false);
        assert_eq!(obs, vec![0.25, -0.5, PI / 2.0, 1.0, -2.0, 0.1, 0.2, 0.3]);
        let (obs, ..) = outcome(&t, [1.0, -2.0, -PI, 0.0, 0.0, 0.0], [0.0, 0.0], 0.0, false, false);
        assert!((obs[2] + PI / 2.0).abs() < 1e-15, "{}", obs[2]);
        // Half a turn off exactly: rint rounds the half turn to even (0), so the error is pi,
        // as numpy gives it.
        let (obs, ..) = outcome(&t, [1.0, -2.0, -PI / 2.0, 0.0, 0.0, 0.0], [0.0, 0.0], 0.0, false, false);
        assert_eq!(obs[2], PI);
    }

    #[test]
    fn the_reward_is_minus_the_squared_errors_and_effort() {
        let t = task();
        // On station at no thrust: 0 (no minus zero mistaken for a difference).
        let (_, r, term, trunc) = outcome(&t, [1.0, -2.0, PI / 2.0, 0.0, 0.0, 0.0], [0.0, 0.0], 0.5, false, false);
        assert_eq!((r, term, trunc), (0.0, false, false));
        // 1 m off in x, the thrusters at half their forward and their reverse limit, then
        // one beyond its limit (its fraction held at 1): effort sums 0.25 + 0.25, then 1 + 0.
        let (_, r, ..) = outcome(&t, [0.0, -2.0, PI / 2.0, 0.0, 0.0, 0.0], [50.0, -25.0], 0.5, false, false);
        assert_eq!(r, -(1.0 + 0.5 * (0.25 + 0.25)));
        let (_, r, ..) = outcome(&t, [0.0, -2.0, PI / 2.0, 0.0, 0.0, 0.0], [500.0, 0.0], 0.5, false, false);
        assert_eq!(r, -(1.0 + 0.5 * 1.0));
        // Without a default reward the caller's stays.
        let (_, r, ..) = outcome(&Task { effort: None, ..t }, [0.0; 6], [0.0, 0.0], 0.5, false, false);
        assert!(r.is_nan());
    }

    #[test]
    fn an_episode_ends_outside_the_circle_on_divergence_or_on_time_and_starts_fresh() {
        let t = task();
        let at = |x: f64, time: f64, diverged: bool| {
            let (_, _, term, trunc) = outcome(&t, [x, -2.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0], time, diverged, false);
            (term, trunc)
        };
        assert_eq!(at(1.0 + 2.0, 0.5, false), (false, false), "on the circle is within it");
        assert_eq!(at(1.0 + 2.001, 0.5, false), (true, false));
        assert_eq!(at(1.0, 0.5, true), (true, false));
        assert_eq!(at(1.0, 1.0, false), (false, true));
        assert_eq!(at(1.0 + 3.0, 1.0, false), (true, false), "terminated, not also truncated");
        let (_, r, term, trunc) = outcome(&t, [9.0, 9.0, 0.0, 0.0, 0.0, 0.0], [100.0, 50.0], 2.0, true, true);
        assert_eq!((r, term, trunc), (0.0, false, false));
    }

    #[test]
    fn parts_are_named_as_in_python_and_a_task_is_checked() {
        assert_eq!("heading_error".parse::<Part>().unwrap(), Part::HeadingError);
        assert!("torque".parse::<Part>().is_err());
        assert!(task().validate(2).is_ok());
        assert!(task().validate(3).is_err());
        assert!(Task { parts: vec![], ..task() }.validate(2).is_err());
        assert!(Task { target: [f64::NAN, 0.0, 0.0], ..task() }.validate(2).is_err());
        assert!(Task { watch_radius_sq: 0.0, ..task() }.validate(2).is_err());
        assert!(Task { end_time: f64::INFINITY, ..task() }.validate(2).is_err());
        assert!(Task { effort: Some(f64::NAN), ..task() }.validate(2).is_err());
        assert!(Task { inv_lo: vec![0.1, f64::INFINITY], ..task() }.validate(2).is_ok());
        assert!(Task { inv_hi: vec![0.1, 0.0], ..task() }.validate(2).is_err());
    }
}
