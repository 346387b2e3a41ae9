//! Thrusters as they are: a thruster's curve of thrust and current against its ESC command,
//! and the electrical energy a run draws through it (docs/model.md §5 "Thrust curves").
//!
//! The kernel's thrusters stay linear force sources within their limits (a curve only sets
//! those limits, on the Python side); what a curve adds here is the inverse: from the force a
//! thruster delivered, the command that gives it and so the current it draws. A loop without
//! curves computes none of this, so its runs are what they were, bit for bit.

use crate::error::{HauvError, Result};
use crate::thrusters::{ThrusterLayout, MAX_THRUSTERS};

/// The ESC's dead band: |command| <= this gives exactly 0 N.
pub const DEAD_BAND: f64 = 0.0625;

/// Names and order of a run's energy metrics (`Energy::to_array`'s first three; each
/// thruster's follow as `thruster_<i>_<name>`).
pub const ENERGY_METRIC_NAMES: [&str; 3] = ["energy_wh", "peak_power_w", "mean_power_w"];

/// One side of a curve, outward from command 0: |thrust| at each point (0 first, never
/// decreasing) and the current there.
#[derive(Debug, Clone, PartialEq)]
struct Branch {
    thrust: Vec<f64>,
    current: Vec<f64>,
}

impl Branch {
    /// The current at the smallest command whose |thrust| is `f` (> 0): on the first
    /// segment that reaches f, where the thrust rises strictly, the current at the same
    /// fraction of it; beyond the last point, the last point's current.
    #[inline]
    fn current_for(&self, f: f64) -> f64 {
        let t = &self.thrust;
        let j = t.partition_point(|&x| x < f);
        if j >= t.len() {
            return self.current[t.len() - 1];
        }
        // t[0] = 0 < f, so j >= 1 and t[j - 1] < f <= t[j].
        let s = (f - t[j - 1]) / (t[j] - t[j - 1]);
        self.current[j - 1] + s * (self.current[j] - self.current[j - 1])
    }
}

/// A thruster's curve as the energy metrics read it: the electrical power it draws to
/// deliver a force, P(f) = volts x current(c(f)), with c(f) the smallest |command| whose
/// thrust (linearly interpolated in the table) is f.
#[derive(Debug, Clone, PartialEq)]
pub struct PowerCurve {
    volts: f64,
    /// Current at command 0 (interpolated): what the thruster draws delivering 0 N.
    idle: f64,
    forward: Branch,
    reverse: Branch,
    forward_max: f64,
    reverse_max: f64,
}

fn invalid(name: &'static str, value: String, allowed: &'static str) -> HauvError {
    HauvError::Parameter { name, value, allowed }
}

impl PowerCurve {
    /// The curve of the table `command` (strictly increasing from -1 to 1), `thrust` (N,
    /// never decreasing, 0 in the dead band) and `current` (A, >= 0) at `volts` (> 0).
    pub fn new(command: &[f64], thrust: &[f64], current: &[f64], volts: f64) -> Result<Self> {
        let n = command.len();
        if thrust.len() != n || current.len() != n || n < 2 {
            return Err(HauvError::Shape {
                name: "curve",
                expected: "command, thrust and current of one length, at least 2",
                got: format!("{n}, {} and {}", thrust.len(), current.len()),
            });
        }
        let finite = |a: &[f64]| a.iter().all(|x| x.is_finite());
        if !(finite(command) && finite(thrust) && finite(current)) {
            return Err(invalid("curve", "a table with a value that is not finite".into(), "finite numbers"));
        }
        if command[0] != -1.0 || command[n - 1] != 1.0 || command.windows(2).any(|w| w[1] <= w[0]) {
            return Err(invalid("command", format!("{command:?}"), "strictly increasing from -1 to 1"));
        }
        if thrust.windows(2).any(|w| w[1] < w[0]) || !(thrust[0] < 0.0 && thrust[n - 1] > 0.0) {
            return Err(invalid("thrust", format!("{thrust:?}"), "never decreasing, < 0 at -1 and > 0 at 1 (N)"));
        }
        let at = |table: &[f64], c: f64| -> f64 {
            let k = command.partition_point(|&x| x <= c).clamp(1, n - 1);
            let s = (c - command[k - 1]) / (command[k] - command[k - 1]);
            table[k - 1] + s * (table[k] - table[k - 1])
        };
        let inside = command.iter().zip(thrust).filter(|(c, _)| c.abs() <= DEAD_BAND).any(|(_, f)| *f != 0.0);
        if inside || at(thrust, -DEAD_BAND) != 0.0 || at(thrust, DEAD_BAND) != 0.0 {
            return Err(invalid("thrust", format!("{thrust:?}"), "exactly 0 N in the dead band |command| <= 0.0625"));
        }
        if current.iter().any(|&i| i < 0.0) {
            return Err(invalid("current", format!("{current:?}"), "every current >= 0 (A)"));
        }
        if !(volts.is_finite() && volts > 0.0) {
            return Err(invalid("volts", format!("{volts}"), "finite and > 0 (V)"));
        }
        let idle = at(current, 0.0);
        let branch = |points: &mut dyn Iterator<Item = usize>, sign: f64| {
            let (mut t, mut i) = (vec![0.0], vec![idle]);
            for k in points {
                t.push(sign * thrust[k]);
                i.push(current[k]);
            }
            Branch { thrust: t, current: i }
        };
        let forward = branch(&mut (0..n).filter(|&k| command[k] > 0.0), 1.0);
        let reverse = branch(&mut (0..n).rev().filter(|&k| command[k] < 0.0), -1.0);
        Ok(Self { volts, idle, forward, reverse, forward_max: thrust[n - 1], reverse_max: -thrust[0] })
    }

    /// The electrical power drawn delivering the force `f` (N along the thruster's
    /// direction), W. A force beyond the curve's limits counts as full command.
    #[inline]
    pub fn power(&self, f: f64) -> f64 {
        let amps = if f > 0.0 {
            self.forward.current_for(f)
        } else if f < 0.0 {
            self.reverse.current_for(-f)
        } else {
            self.idle
        };
        self.volts * amps
    }

    /// The thrust at command +1 and minus the thrust at -1, N.
    pub fn limits(&self) -> (f64, f64) {
        (self.forward_max, self.reverse_max)
    }
}

/// Each thruster's curve (`None`: a thruster without one, which draws nothing counted).
#[derive(Debug, Clone, PartialEq)]
pub struct PowerCurves {
    curves: Vec<Option<PowerCurve>>,
}

impl PowerCurves {
    /// The curves of `layout`'s thrusters, one per thruster, at least one of them given,
    /// each thruster's limits its curve's.
    pub fn new(layout: &ThrusterLayout, curves: Vec<Option<PowerCurve>>) -> Result<Self> {
        if curves.len() != layout.len() || curves.iter().all(Option::is_none) {
            return Err(HauvError::Shape {
                name: "curves",
                expected: "one entry per thruster, at least one a curve",
                got: format!("{} entries, {} curves", curves.len(), curves.iter().flatten().count()),
            });
        }
        for (t, c) in layout.thrusters().iter().zip(&curves) {
            if let Some(c) = c {
                if c.limits() != (t.forward_max, t.reverse_max) {
                    return Err(invalid(
                        "curve",
                        format!("limits {:?} for a thruster of {:?}", c.limits(), (t.forward_max, t.reverse_max)),
                        "a thruster's forward_max and reverse_max are its curve's thrust at command +1 and -1",
                    ));
                }
            }
        }
        Ok(Self { curves })
    }

    pub fn len(&self) -> usize {
        self.curves.len()
    }

    pub fn is_empty(&self) -> bool {
        self.curves.is_empty()
    }
}

/// A run's energy: totals over the thrusters with curves, and each thruster's own (NaN for
/// one without a curve).
#[derive(Debug, Clone, PartialEq)]
pub struct Energy {
    /// Electrical energy drawn over the run, Wh.
    pub energy_wh: f64,
    /// The largest electrical power drawn at a step, W.
    pub peak_power_w: f64,
    /// The mean electrical power over the steps, W.
    pub mean_power_w: f64,
    /// Each thruster's [energy_wh, peak_power_w, mean_power_w].
    pub thrusters: Vec<[f64; 3]>,
}

impl Energy {
    /// NaN throughout, for `thrusters` thrusters (a run that did not finish).
    pub fn nan(thrusters: usize) -> Self {
        Self { energy_wh: f64::NAN, peak_power_w: f64::NAN, mean_power_w: f64::NAN, thrusters: vec![[f64::NAN; 3]; thrusters] }
    }

    /// The totals, then each thruster's three values in turn.
    pub fn to_array(&self) -> Vec<f64> {
        let mut out = vec![self.energy_wh, self.peak_power_w, self.mean_power_w];
        out.extend(self.thrusters.iter().flatten());
        out
    }
}

/// The running sums behind [`Energy`] for the L runs of a pack, lane by lane: each lane's
/// delivered forces are read out and put through the curves in scalar code, the same
/// operations in the same order at every lane width. Rectangle rule over the forces at each
/// step's start (those a run records), as `control_effort_n2s`.
#[derive(Debug, Clone)]
pub struct EnergyAccumulator<'a, const L: usize> {
    curves: &'a PowerCurves,
    steps: usize,
    /// Each lane's sum over steps of each thruster's power, W.
    sum: [[f64; MAX_THRUSTERS]; L],
    peak: [[f64; MAX_THRUSTERS]; L],
    total_sum: [f64; L],
    total_peak: [f64; L],
    /// Each lane's power at the last step, W.
    last: [f64; L],
}

impl<'a, const L: usize> EnergyAccumulator<'a, L> {
    pub fn new(curves: &'a PowerCurves) -> Self {
        Self {
            curves,
            steps: 0,
            sum: [[0.0; MAX_THRUSTERS]; L],
            peak: [[0.0; MAX_THRUSTERS]; L],
            total_sum: [0.0; L],
            total_peak: [0.0; L],
            last: [0.0; L],
        }
    }

    /// One step: the forces the thrusters delivered at its start, lane by lane (slots
    /// beyond the curves' thrusters are not read). Out of line and cold: the kernel's step
    /// loop calls it only when the loop has curves.
    #[inline(never)]
    #[cold]
    pub fn step<const N: usize>(&mut self, delivered: &[[f64; L]; N]) {
        self.steps += 1;
        for lane in 0..L {
            let mut total = 0.0;
            for (i, curve) in self.curves.curves.iter().enumerate() {
                if let Some(c) = curve {
                    let p = c.power(delivered[i][lane]);
                    self.sum[lane][i] += p;
                    if p > self.peak[lane][i] {
                        self.peak[lane][i] = p;
                    }
                    total += p;
                }
            }
            self.total_sum[lane] += total;
            self.last[lane] = total;
            if total > self.total_peak[lane] {
                self.total_peak[lane] = total;
            }
        }
    }

    /// Lane `lane`'s energy so far (Wh, its steps `dt` s long) and its power at the last
    /// step (W): what a plant shows after each step.
    pub fn so_far(&self, lane: usize, dt: f64) -> (f64, f64) {
        (self.total_sum[lane] * dt / 3600.0, self.last[lane])
    }

    /// Lane `lane`'s energy, its steps `dt` s long.
    pub fn finish(&self, lane: usize, dt: f64) -> Energy {
        let steps = self.steps.max(1) as f64;
        let wh = |sum: f64| sum * dt / 3600.0;
        let thrusters = self
            .curves
            .curves
            .iter()
            .enumerate()
            .map(|(i, c)| match c {
                Some(_) => [wh(self.sum[lane][i]), self.peak[lane][i], self.sum[lane][i] / steps],
                None => [f64::NAN; 3],
            })
            .collect();
        Energy {
            energy_wh: wh(self.total_sum[lane]),
            peak_power_w: self.total_peak[lane],
            mean_power_w: self.total_sum[lane] / steps,
            thrusters,
        }
    }

    /// NaN for every lane's energy (a run that did not finish).
    pub fn nan(&self) -> Energy {
        Energy::nan(self.curves.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::thrusters::Thruster;

    /// A small curve: dead band, a plateau, asymmetric limits.
    fn curve() -> PowerCurve {
        let c = [-1.0, -0.5, -0.0625, 0.0625, 0.3, 0.6, 1.0];
        let f = [-30.0, -10.0, 0.0, 0.0, 10.0, 10.0, 40.0];
        let i = [12.0, 4.0, 0.0, 0.0, 3.0, 5.0, 15.0];
        PowerCurve::new(&c, &f, &i, 16.0).unwrap()
    }

    #[test]
    fn power_follows_the_inverse_curve() {
        let p = curve();
        assert_eq!(p.power(0.0), 0.0);
        assert_eq!(p.power(-0.0), 0.0);
        assert_eq!(p.limits(), (40.0, 30.0));
        // Halfway up the first forward segment: command 0.18125, current 1.5 A.
        assert_eq!(p.power(5.0), 16.0 * 1.5);
        // 10 N is first reached at 0.3 (3 A): the plateau to 0.6 costs more for nothing.
        assert_eq!(p.power(10.0), 16.0 * 3.0);
        // Just above the plateau, the segment from 0.6 (5 A) on.
        assert!((p.power(10.0 + 1e-9) - 16.0 * 5.0).abs() < 1e-6);
        assert_eq!(p.power(25.0), 16.0 * 10.0);
        assert_eq!(p.power(40.0), 16.0 * 15.0);
        assert_eq!(p.power(45.0), 16.0 * 15.0);
        // Reverse: 20 N is halfway from 10 N (4 A) to 30 N (12 A).
        assert_eq!(p.power(-20.0), 16.0 * 8.0);
        assert_eq!(p.power(-30.0), 16.0 * 12.0);
    }

    #[test]
    fn bad_curves_are_refused_naming_the_table() {
        let c = [-1.0, -0.0625, 0.0625, 1.0];
        let err = |f: [f64; 4], i: [f64; 4], v: f64| PowerCurve::new(&c, &f, &i, v).unwrap_err().to_string();
        let (f, i) = ([-30.0, 0.0, 0.0, 40.0], [1.0, 0.0, 0.0, 1.0]);
        assert!(err([-30.0, 0.0, 0.0, -1.0], i, 16.0).starts_with("thrust"));
        assert!(err([-30.0, 0.0, 1.0, 40.0], i, 16.0).starts_with("thrust"));
        assert!(err(f, [1.0, -1.0, 0.0, 1.0], 16.0).starts_with("current"));
        assert!(err(f, i, 0.0).starts_with("volts"));
        assert!(PowerCurve::new(&[-1.0, 1.0, 0.5, 1.0], &f, &i, 16.0).unwrap_err().to_string().starts_with("command"));
        assert!(PowerCurve::new(&c[..3], &f, &i, 16.0).is_err());
        // The edge of the dead band interpolates between points outside it: not 0 there.
        let wide = PowerCurve::new(&[-1.0, 0.0, 0.1, 1.0], &[-1.0, 0.0, 1.0, 2.0], &[0.0; 4], 1.0);
        assert!(wide.unwrap_err().to_string().starts_with("thrust"));
    }

    #[test]
    fn curves_must_match_their_thrusters_limits() {
        let t = |fwd: f64, rev: f64, a: f64| Thruster { forward_max: fwd, reverse_max: rev, ..Thruster::new(0.3 * a.cos(), 0.3 * a.sin(), a + 0.5, 1.0) };
        let lay = ThrusterLayout::new(&[t(40.0, 30.0, 0.0), t(40.0, 30.0, 2.0), t(1.0, 1.0, 4.0)]).unwrap();
        assert!(PowerCurves::new(&lay, vec![Some(curve()), None, None]).is_ok());
        assert!(PowerCurves::new(&lay, vec![None, None, Some(curve())]).is_err());
        assert!(PowerCurves::new(&lay, vec![None, None, None]).is_err());
        assert!(PowerCurves::new(&lay, vec![Some(curve())]).is_err());
    }

    #[test]
    fn energy_is_the_rectangle_rule_lane_by_lane() {
        let t = |a: f64| Thruster { forward_max: 40.0, reverse_max: 30.0, ..Thruster::new(0.3 * a.cos(), 0.3 * a.sin(), a + 0.5, 1.0) };
        let lay = ThrusterLayout::new(&[t(0.0), t(2.0), t(4.0)]).unwrap();
        let curves = PowerCurves::new(&lay, vec![Some(curve()), None, Some(curve())]).unwrap();
        let mut acc = EnergyAccumulator::<1>::new(&curves);
        let mut by_hand = 0.0;
        for f in [[5.0, 99.0, -20.0, 0.0], [40.0, 0.0, 0.0, 0.0], [0.0, 1.0, 10.0, 0.0]] {
            acc.step(&f.map(|x| [x]));
            by_hand += curve().power(f[0]) + curve().power(f[2]);
        }
        let e = acc.finish(0, 0.5);
        assert_eq!(e.energy_wh, by_hand * 0.5 / 3600.0);
        assert_eq!(e.mean_power_w, by_hand / 3.0);
        assert_eq!(e.peak_power_w, 16.0 * 15.0);
        assert_eq!(e.thrusters[0][1], 16.0 * 15.0);
        assert!(e.thrusters[1].iter().all(|x| x.is_nan()));
        assert_eq!(e.to_array().len(), 3 + 3 * 3);
    }
}
