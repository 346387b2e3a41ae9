//! The run description that `hauv` (Python) builds, as typed structures read straight from
//! its dicts (`#[derive(FromPyObject)]`), and turned into validated core values. Degrees
//! were converted to radians on the Python side; ranges are checked by the core.

use crate::convert::fixed;
use crate::errors::to_py;
use hauv_core::current::GaussMarkov;
use hauv_core::control::Value;
use hauv_core::{
    AllocationMethod, AllocationSpec, ClosedLoop, ControllerSpec, CurrentModel, Faults, RandomFault, Scenario,
    Thruster, ThrusterFault, ThrusterLayout, VehicleParams,
};
use pyo3::prelude::*;

/// One thruster (`hauv.Thruster._spec()`), angle in radians.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct ThrusterSpec {
    x: f64,
    y: f64,
    angle: f64,
    forward_max: f64,
    reverse_max: f64,
    time_constant: f64,
    rate_limit: Option<f64>,
}

impl From<&ThrusterSpec> for Thruster {
    fn from(t: &ThrusterSpec) -> Self {
        Thruster {
            x: t.x,
            y: t.y,
            angle: t.angle,
            forward_max: t.forward_max,
            reverse_max: t.reverse_max,
            time_constant: t.time_constant,
            rate_limit: t.rate_limit,
        }
    }
}

pub fn layout(thrusters: &[ThrusterSpec]) -> PyResult<ThrusterLayout> {
    let ts: Vec<Thruster> = thrusters.iter().map(Thruster::from).collect();
    ThrusterLayout::new(&ts).map_err(to_py)
}

/// A thruster failure (`hauv.ThrusterFault._spec()`).
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct FaultSpec {
    thruster: usize,
    at: f64,
    remaining: f64,
    known_after: Option<f64>,
}

impl From<&FaultSpec> for ThrusterFault {
    fn from(f: &FaultSpec) -> Self {
        ThrusterFault { thruster: f.thruster, at: f.at, remaining: f.remaining, known_after: f.known_after }
    }
}

/// A failure drawn per Monte Carlo run (`hauv.RandomFault._spec()`).
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct RandomFaultSpec {
    at: (f64, f64),
    remaining: f64,
    known_after: Option<f64>,
}

impl RandomFaultSpec {
    pub fn to_core(&self) -> RandomFault {
        RandomFault { at: self.at, remaining: self.remaining, known_after: self.known_after }
    }
}

/// `(mean, mu, sigma, lo, hi)` of one Gauss-Markov process.
type Process = (f64, f64, f64, f64, f64);

/// `hauv.Current._spec()`.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct CurrentSpec {
    speed: Process,
    direction: Process,
}

fn process(t: Process) -> GaussMarkov {
    GaussMarkov { mean: t.0, mu: t.1, sigma: t.2, lo: t.3, hi: t.4 }
}

pub fn current(c: &CurrentSpec) -> PyResult<CurrentModel> {
    let c = CurrentModel { speed: process(c.speed), direction: process(c.direction) };
    c.validate().map_err(to_py)?;
    Ok(c)
}

/// `hauv.Scenario._spec()`.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct ScenarioSpec {
    duration: f64,
    dt: f64,
    start: [f64; 3],
    target: [f64; 3],
    current: CurrentSpec,
    uncertainty: f64,
    vehicle: Vec<f64>,
    thrusters: Vec<ThrusterSpec>,
    faults: Vec<FaultSpec>,
}

/// The scenario, validated.
pub fn scenario(s: &ScenarioSpec) -> PyResult<Scenario> {
    let faults: Vec<ThrusterFault> = s.faults.iter().map(ThrusterFault::from).collect();
    let scenario = Scenario {
        duration: s.duration,
        dt: s.dt,
        start: fixed::<3>("start", &s.start)?.into(),
        target: fixed::<3>("target", &s.target)?.into(),
        current: current(&s.current)?,
        uncertainty: s.uncertainty,
        vehicle: VehicleParams::from_array(&s.vehicle).map_err(to_py)?,
        thrusters: layout(&s.thrusters)?,
        faults: Faults::new(&faults).map_err(to_py)?,
    };
    scenario.validate().map_err(to_py)?;
    Ok(scenario)
}

/// A parameter's value as Python gives it: a flag or three per-axis numbers.
#[derive(FromPyObject)]
pub enum ParamValue {
    Flag(bool),
    Axes([f64; 3]),
}

/// `law._spec()` of a built-in law: its kind and `(name, value)` for each parameter (the
/// names and kinds Python read from `LAWS`, so every one is known here).
#[derive(FromPyObject)]
pub struct LawSpec(String, Vec<(String, ParamValue)>);

/// The law a spec names, each value checked against the law's declared parameters.
pub fn controller(c: &LawSpec) -> PyResult<ControllerSpec> {
    let LawSpec(kind, values) = c;
    let law = ControllerSpec::build(kind, |p| {
        values.iter().find(|(name, _)| name == p.name).map(|(_, v)| match v {
            ParamValue::Flag(b) => Value::Flag(*b),
            ParamValue::Axes(a) => Value::Axes(*a),
        })
    })
    .map_err(to_py)?;
    if let Some((name, _)) = values.iter().find(|(name, _)| !law.info().params.iter().any(|p| p.name == name)) {
        return Err(to_py(hauv_core::HauvError::Parameter {
            name: "controller",
            value: format!("{kind} with {name:?}"),
            allowed: "only the law's own parameters (hauv.model.control.LAWS)",
        }));
    }
    Ok(law)
}

/// `hauv.simulation.run_spec(...)`: a whole run.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct RunSpec {
    scenario: ScenarioSpec,
    controller: LawSpec,
    allocation: String,
    weights: Option<Vec<f64>>,
    priority: Option<[f64; 3]>,
    #[pyo3(default)]
    random_fault: Option<RandomFaultSpec>,
}

pub fn method(name: &str) -> PyResult<AllocationMethod> {
    name.parse().map_err(to_py)
}

/// The closed loop a run spec describes, validated.
pub fn closed_loop(r: &RunSpec) -> PyResult<ClosedLoop> {
    let scenario = scenario(&r.scenario)?;
    let allocation =
        AllocationSpec::new(&scenario.thrusters, method(&r.allocation)?, r.weights.as_deref(), r.priority)
            .map_err(to_py)?;
    let cl = ClosedLoop::new(scenario, controller(&r.controller)?, allocation).map_err(to_py)?;
    match &r.random_fault {
        None => Ok(cl),
        Some(f) => cl.with_random_fault(f.to_core()).map_err(to_py),
    }
}
