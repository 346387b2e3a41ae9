//! A station-keeping scenario: what is fixed before any random draw (docs/model.md §9).

use crate::current::CurrentModel;
use crate::error::{angle, check, finite_slice, positive, show, HauvError, Result};
use crate::faults::Faults;
use crate::params::{VehicleParams, FACTOR_NAMES, N_FACTORS};
use crate::thrusters::ThrusterLayout;
use nalgebra::Vector3;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scenario {
    /// Length of the run, s.
    pub duration: f64,
    /// Integration (and control) step, s.
    pub dt: f64,
    /// Initial `[x, y, psi]` (m, m, rad); the vehicle starts at rest.
    pub start: Vector3<f64>,
    /// Station to hold, `[x_d, y_d, psi_d]` (m, m, rad).
    pub target: Vector3<f64>,
    pub current: CurrentModel,
    /// Half-widths u_j of the uniform model-error factors [1 - u_j, 1 + u_j], one per
    /// uncertain parameter in `FACTOR_NAMES` order (the paper's: 0.35 for all 13).
    pub uncertainty: [f64; N_FACTORS],
    /// The true plant's factors, the same for every run, in place of a draw from
    /// `uncertainty` (a worst case found, a corner of the box); `None`: drawn per run.
    pub factors: Option<[f64; N_FACTORS]>,
    /// The nominal vehicle (the controller's model; the plant is this scaled by the draw).
    pub vehicle: VehicleParams,
    pub thrusters: ThrusterLayout,
    /// Thruster failures during the run.
    pub faults: Faults,
}

impl Scenario {
    /// The paper's simulation (Figs. 5-8): hold (0, 0), heading 0 -> 90 deg, 0.5 m/s at
    /// 60 deg Gauss-Markov current, +-35 % uncertainty. 60 s at dt = 0.01 s.
    pub fn paper_simulation() -> Self {
        Self {
            duration: 60.0,
            dt: 0.01,
            start: Vector3::zeros(),
            target: Vector3::new(0.0, 0.0, 90f64.to_radians()),
            current: CurrentModel::gauss_markov(0.5, 60f64.to_radians()),
            uncertainty: [0.35; N_FACTORS],
            factors: None,
            vehicle: VehicleParams::paper(),
            thrusters: ThrusterLayout::paper(),
            faults: Faults::none(),
        }
    }

    /// The paper's experiment (Fig. 10): heading 0 -> 120 deg for 90 s, 1 knot (0.514 m/s)
    /// at 90 deg. (That the SMC runs without current feed-forward belongs to the controller.)
    pub fn paper_experiment() -> Self {
        Self {
            duration: 90.0,
            target: Vector3::new(0.0, 0.0, 120f64.to_radians()),
            current: CurrentModel::gauss_markov(0.514, 90f64.to_radians()),
            ..Self::paper_simulation()
        }
    }

    pub fn validate(&self) -> Result<()> {
        positive("duration", self.duration)?;
        positive("dt", self.dt)?;
        if self.dt > self.duration {
            return Err(HauvError::Parameter {
                name: "dt",
                value: show(self.dt),
                allowed: "must be <= duration",
            });
        }
        if self.steps() > MAX_STEPS {
            return Err(HauvError::Parameter {
                name: "duration / dt",
                value: format!(
                    "{} / {} = {}",
                    show(self.duration),
                    show(self.dt),
                    show(self.duration / self.dt)
                ),
                allowed: "a run must have at most 1e9 steps",
            });
        }
        finite_slice("start", self.start.as_slice())?;
        finite_slice("target", self.target.as_slice())?;
        angle("start heading", self.start.z)?;
        angle("target heading", self.target.z)?;
        for (name, p) in [("start", &self.start), ("target", &self.target)] {
            check(name, p.x.abs().max(p.y.abs()), |d| d <= MAX_STATION_M, "positions must be within 1e3 m of the origin (the simulator's frame is local; a run beyond 1e4 m counts as diverged)")?;
        }
        for f in self.faults.as_slice() {
            check(
                "fault at",
                f.at,
                |at| at < self.duration,
                "a failure must come before the run ends (at < duration): a later one would never act",
            )?;
        }
        for (name, &u) in FACTOR_NAMES.iter().zip(&self.uncertainty) {
            if !(0.0..1.0).contains(&u) {
                return Err(HauvError::Parameter {
                    name: "uncertainty",
                    value: format!("{} for {name}", show(u)),
                    allowed: "each factor's half-range must be in [0, 1)",
                });
            }
        }
        if let Some(f) = &self.factors {
            for (name, &x) in FACTOR_NAMES.iter().zip(f) {
                if !(x.is_finite() && x > 0.0) {
                    return Err(HauvError::Parameter {
                        name: "factors",
                        value: format!("{} for {name}", show(x)),
                        allowed: "each factor must be finite and > 0 (a multiplier of the nominal parameter)",
                    });
                }
            }
        }
        self.current.validate()?;
        self.vehicle.validate()?;
        self.faults.validate(self.thrusters.len())?;
        for f in self.faults.as_slice() {
            crate::faults::check_period(f.kind, f.value, self.dt)?;
        }
        Ok(())
    }

    /// Number of integration steps (see [`steps`]).
    pub fn steps(&self) -> usize {
        steps(self.duration, self.dt)
    }
}

/// The number of steps of a run: `duration / dt` rounded to the nearest integer, halves
/// away from zero, and at least 1. The one place this rule lives (Python asks for it).
pub fn steps(duration: f64, dt: f64) -> usize {
    (duration / dt).round().max(1.0) as usize
}

/// The simulator's frame is local: the kernel counts a run beyond this as diverged.
pub const MAX_POSITION_M: f64 = 1e4;
/// Start and target lie well inside it, so that no run is cut short by the frame itself.
pub const MAX_STATION_M: f64 = 1e3;

/// A bound that keeps a typo in dt from asking for an endless run.
const MAX_STEPS: usize = 1_000_000_000;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_scenarios_are_valid() {
        Scenario::paper_simulation().validate().unwrap();
        Scenario::paper_experiment().validate().unwrap();
        assert_eq!(Scenario::paper_simulation().steps(), 6000);
        // 0.5 / 0.2 = 2.5 rounds away from zero.
        assert_eq!(steps(0.5, 0.2), 3);
    }

    #[test]
    fn bad_values_are_named() {
        let base = Scenario::paper_simulation();
        let err = |s: Scenario| s.validate().unwrap_err().to_string();
        assert!(err(Scenario { dt: 0.0, ..base }).starts_with("dt"));
        assert!(err(Scenario { dt: 100.0, ..base }).contains("<= duration"));
        assert!(err(Scenario { duration: -1.0, ..base }).starts_with("duration"));
        assert!(err(Scenario { uncertainty: [1.0; N_FACTORS], ..base }).starts_with("uncertainty = 1 for m"));
        let mut u = [0.0; N_FACTORS];
        u[10] = -0.1;
        assert!(err(Scenario { uncertainty: u, ..base }).starts_with("uncertainty = -0.1 for x_uu"));
        let mut f = [1.0; N_FACTORS];
        f[12] = 0.0;
        assert!(err(Scenario { factors: Some(f), ..base }).starts_with("factors = 0 for n_rr"));
        // Too many steps names both factors, and tiny or huge values print in exponent form.
        let e = err(Scenario { duration: 1e300, ..base });
        assert!(e.starts_with("duration / dt = 1e300 / 0.01 = 1e302"), "{e}");
        assert!(err(Scenario { dt: 1e-300, ..base }).contains("1e-300"));
        // An angle must stay where double-precision trigonometry resolves it.
        let far = Vector3::new(0.0, 0.0, 1e20);
        assert!(err(Scenario { target: far, ..base }).starts_with("target heading = 1e20"));
        assert!(err(Scenario { start: far, ..base }).starts_with("start heading"));
        assert!(err(Scenario { target: Vector3::new(2e3, 0.0, 0.0), ..base }).starts_with("target = 2000"));
        let late = crate::faults::ThrusterFault {
            thruster: 0,
            at: 60.0,
            remaining: 0.0,
            known_after: None,
            kind: crate::FaultKind::Loss,
            value: 0.0,
            detector: None,
        };
        assert!(err(Scenario { faults: crate::faults::Faults::new(&[late]).unwrap(), ..base })
            .starts_with("fault at"));
        let ok = Vector3::new(0.0, 0.0, -1e6);
        assert!(Scenario { target: ok, ..base }.validate().is_ok());
    }
}
