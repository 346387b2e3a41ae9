//! A measured current: earth-frame velocity samples (an ADCP record, say) linearly
//! interpolated in time, in place of the Gauss-Markov model (docs/model.md §4).
//!
//! The record's first sample is the run's time 0, and it must last the run. The same
//! current for every run of a sweep (it is not drawn), so a run under it draws no current
//! noise; a plant stepped beyond the record's end holds its last sample. Each control step
//! looks its time up (a binary search, per pack of lanes: cheap beside the step itself), so
//! a long record costs no more memory than its samples.

use crate::error::{HauvError, Result};

/// The samples, checked: times finite and strictly increasing, velocities finite.
#[derive(Debug, Clone, PartialEq)]
pub struct MeasuredCurrent {
    times: Vec<f64>,
    velocities: Vec<[f64; 2]>,
}

/// Samples a record holds at most: 100 million (2.4 GB), far beyond any ADCP record, so a
/// wrong argument is an error rather than an allocation that aborts.
pub const MAX_SAMPLES: usize = 100_000_000;

impl MeasuredCurrent {
    /// A record of `velocities[i]` = (V_x, V_y) m/s at `times[i]` s.
    pub fn new(times: Vec<f64>, velocities: Vec<[f64; 2]>) -> Result<Self> {
        let bad = |value: String, allowed: &'static str| HauvError::Parameter { name: "current", value, allowed };
        if times.len() != velocities.len() {
            return Err(HauvError::Shape {
                name: "velocities",
                expected: "one (vx, vy) pair per time",
                got: format!("{} times and {} velocities", times.len(), velocities.len()),
            });
        }
        if times.len() < 2 || times.len() > MAX_SAMPLES {
            return Err(bad(format!("{} samples", times.len()), "a measured current needs 2 to 100 million samples"));
        }
        if let Some(i) = times.iter().position(|t| !t.is_finite()) {
            return Err(bad(format!("times[{i}] = {}", times[i]), "every time must be finite"));
        }
        if let Some(i) = times.windows(2).position(|w| w[1] <= w[0]) {
            return Err(bad(
                format!("times[{}] = {} after times[{i}] = {}", i + 1, times[i + 1], times[i]),
                "times must be strictly increasing",
            ));
        }
        if let Some(i) = velocities.iter().position(|v| !(v[0].is_finite() && v[1].is_finite())) {
            return Err(bad(format!("velocities[{i}] = {:?}", velocities[i]), "every velocity must be finite (m/s)"));
        }
        Ok(Self { times, velocities })
    }

    /// How long the record lasts, s.
    pub fn span(&self) -> f64 {
        self.times[self.times.len() - 1] - self.times[0]
    }

    /// The velocity at run time `t` s (the record's time `times[0] + t`), linearly
    /// interpolated; before the record its first sample, after it its last.
    pub fn at(&self, t: f64) -> [f64; 2] {
        let t = self.times[0] + t;
        let last = self.times.len() - 1;
        // The first sample after t: a binary search (std's), since a record may be long.
        let j = self.times.partition_point(|&s| s <= t);
        if j == 0 {
            return self.velocities[0];
        }
        if j > last {
            return self.velocities[last];
        }
        let (t0, t1) = (self.times[j - 1], self.times[j]);
        let w = (t - t0) / (t1 - t0);
        let (a, b) = (self.velocities[j - 1], self.velocities[j]);
        [a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1])]
    }

    /// Whether the record lasts a run of `steps` control steps of `dt` s: from its first
    /// sample to the start of the run's last step (which holds its current over the step).
    pub fn check_lasts(&self, dt: f64, steps: usize) -> Result<()> {
        let needed = steps.saturating_sub(1) as f64 * dt;
        // On the record's clock, as `at` looks the time up (a record on an absolute clock
        // would otherwise be refused or accepted by an ulp against `at`).
        if self.times[0] + needed > self.times[self.times.len() - 1] {
            return Err(HauvError::Parameter {
                name: "current",
                value: format!("a record of {} s for a run whose last step starts at {} s", self.span(), needed),
                allowed: "a measured current must last the run: from its first sample to the start of its last control step",
            });
        }
        Ok(())
    }

    pub fn times(&self) -> &[f64] {
        &self.times
    }

    pub fn velocities(&self) -> &[[f64; 2]] {
        &self.velocities
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record() -> MeasuredCurrent {
        MeasuredCurrent::new(vec![10.0, 11.0, 13.0], vec![[0.0, 1.0], [1.0, 1.0], [3.0, -1.0]]).unwrap()
    }

    #[test]
    fn it_interpolates_linearly_from_the_first_sample_and_holds_beyond() {
        let r = record();
        assert_eq!(r.at(0.0), [0.0, 1.0]);
        assert_eq!(r.at(0.5), [0.5, 1.0]);
        assert_eq!(r.at(1.0), [1.0, 1.0]);
        assert_eq!(r.at(2.0), [2.0, 0.0]);
        assert_eq!(r.at(3.0), [3.0, -1.0]);
        assert_eq!(r.at(7.0), [3.0, -1.0]);
        assert_eq!(r.at(-1.0), [0.0, 1.0]);
        assert_eq!(r.span(), 3.0);
    }

    #[test]
    fn bad_records_are_refused_with_what_is_wrong() {
        let err = |t: Vec<f64>, v: Vec<[f64; 2]>| MeasuredCurrent::new(t, v).unwrap_err().to_string();
        assert!(err(vec![0.0, 2.0, 1.0], vec![[0.0; 2]; 3]).contains("strictly increasing"));
        assert!(err(vec![0.0, 1.0, 1.0], vec![[0.0; 2]; 3]).contains("strictly increasing"));
        assert!(err(vec![0.0, f64::NAN], vec![[0.0; 2]; 2]).contains("finite"));
        assert!(err(vec![0.0, 1.0], vec![[0.0, f64::INFINITY], [0.0; 2]]).contains("velocit"));
        assert!(err(vec![0.0], vec![[0.0; 2]]).contains("2 to 100 million"));
        assert!(err(vec![0.0, 1.0], vec![[0.0; 2]]).contains("one (vx, vy) pair per time"));
        // Too short: 3 s of record for a run whose last step starts at 3.5 s.
        let short = record().check_lasts(0.5, 8).unwrap_err().to_string();
        assert!(short.contains("must last the run"), "{short}");
        assert!(record().check_lasts(0.5, 7).is_ok());
    }
}
