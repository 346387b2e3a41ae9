//! The run description that `hauv` (Python) builds, as typed structures read straight from
//! its dicts (`#[derive(FromPyObject)]`), and turned into validated core values. Degrees
//! were converted to radians on the Python side; ranges are checked by the core.

use crate::convert::fixed;
use crate::errors::to_py;
use hauv_core::describe::{Described, ModelInfo, Value, Values};
use hauv_core::{
    AllocationMethod, AllocationSpec, ClosedLoop, ControllerSpec, CurrentModel, FaultKind, Faults, HauvError, ResidualDetector,
    MeasuredCurrent, RandomFault, Scenario, Thruster, ThrusterFault, ThrusterLayout, VehicleParams,
};
use hauv_core::faults::MAX_KINDS;
use numpy::PyReadonlyArray1;
use pyo3::prelude::*;

/// A value as Python gives it for a parameter the core declares (`hauv_core::describe`):
/// a flag, a number, three per-axis numbers or a pair. The flag comes first: Python's
/// `True` would also read as the number 1.
#[derive(FromPyObject)]
pub enum ParamValue {
    Flag(bool),
    Real(f64),
    Axes([f64; 3]),
    Range((f64, f64)),
}

/// `_spec()` of a model the core describes (a law, the current, a thruster, the paper's
/// layout): its kind and `(name, value)` for each parameter, `None` for one left out.
#[derive(FromPyObject)]
pub struct ModelSpec(String, Vec<(String, Option<ParamValue>)>);

impl ModelSpec {
    fn value(&self, name: &str) -> Option<Value> {
        self.1.iter().find(|(n, _)| n == name).map(|(_, v)| match v {
            None => Value::None,
            Some(ParamValue::Flag(b)) => Value::Flag(*b),
            Some(ParamValue::Real(x)) => Value::Real(*x),
            Some(ParamValue::Axes(a)) => Value::Axes(*a),
            Some(ParamValue::Range((lo, hi))) => Value::Range(*lo, *hi),
        })
    }

    /// The first name the model `info` does not declare, as an error naming `what`.
    fn unknown(&self, what: &'static str, info: &ModelInfo) -> PyResult<()> {
        match self.1.iter().find(|(name, _)| !info.params.iter().any(|p| p.name == name)) {
            None => Ok(()),
            Some((name, _)) => Err(to_py(HauvError::Parameter {
                name: what,
                value: format!("{} with {name:?}", self.0),
                allowed: "only the model's own parameters",
            })),
        }
    }

    /// The values of the model `info`, each checked against its declaration.
    pub fn values(&self, info: &'static ModelInfo) -> PyResult<Values> {
        if self.0 != info.kind {
            return Err(to_py(HauvError::Choice {
                name: info.name,
                value: self.0.clone(),
                allowed: info.kind,
            }));
        }
        self.unknown(info.name, info)?;
        Values::new(info, |p| self.value(p.name)).map_err(to_py)
    }

    /// The model this spec describes.
    pub fn build<M: Described>(&self) -> PyResult<M> {
        M::from_values(&self.values(M::INFO)?).map_err(to_py)
    }

    /// The model this spec describes with the values `changed` in place of its own, as
    /// `dataclasses.replace` makes it in Python (so a value left `None`, such as bounds that
    /// follow a mean, is derived again).
    pub fn build_with<M: Described>(&self, changed: &[(&str, Value)]) -> hauv_core::Result<M> {
        let values = Values::new(M::INFO, |p| {
            changed.iter().find(|(n, _)| *n == p.name).map(|(_, v)| *v).or_else(|| self.value(p.name))
        })?;
        M::from_values(&values)
    }
}

pub fn layout(thrusters: &[ModelSpec]) -> PyResult<ThrusterLayout> {
    let ts = thrusters.iter().map(ModelSpec::build::<Thruster>).collect::<PyResult<Vec<_>>>()?;
    ThrusterLayout::new(&ts).map_err(to_py)
}

/// A residual detector (`hauv.ResidualDetector._spec()`).
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct DetectorSpec {
    threshold: f64,
    hold: f64,
}

impl DetectorSpec {
    fn to_core(&self) -> ResidualDetector {
        ResidualDetector { threshold: self.threshold, hold: self.hold }
    }
}

/// A thruster failure (`hauv.ThrusterFault._spec()`).
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct FaultSpec {
    thruster: usize,
    at: f64,
    remaining: f64,
    known_after: Option<f64>,
    kind: String,
    value: Option<f64>,
    detector: Option<DetectorSpec>,
}

impl FaultSpec {
    pub fn to_core(&self) -> PyResult<ThrusterFault> {
        let kind = self.kind.parse::<FaultKind>().map_err(to_py)?;
        let (thruster, at, remaining, known_after) =
            (self.thruster, self.at, self.remaining, self.known_after);
        let detector = self.detector.as_ref().map(DetectorSpec::to_core);
        Ok(ThrusterFault { thruster, at, remaining, known_after, kind, value: self.value.unwrap_or(0.0), detector })
    }
}

/// A failure drawn per Monte Carlo run (`hauv.RandomFault._spec()`): `kinds` lists each
/// kind drawn among with its value's range (lo, hi).
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct RandomFaultSpec {
    at: (f64, f64),
    remaining: f64,
    known_after: Option<(f64, f64)>,
    kinds: Vec<(String, f64, f64)>,
    detector: Option<DetectorSpec>,
}

impl RandomFaultSpec {
    pub fn to_core(&self) -> PyResult<RandomFault> {
        if !(1..=MAX_KINDS).contains(&self.kinds.len()) {
            return Err(to_py(HauvError::Parameter {
                name: "kind",
                value: format!("{} kinds", self.kinds.len()),
                allowed: "a random fault draws among 1 to 4 kinds",
            }));
        }
        let mut kinds = [(FaultKind::Loss, (0.0, 0.0)); MAX_KINDS];
        for (slot, (kind, lo, hi)) in kinds.iter_mut().zip(&self.kinds) {
            *slot = (kind.parse::<FaultKind>().map_err(to_py)?, (*lo, *hi));
        }
        Ok(RandomFault {
            at: self.at,
            remaining: self.remaining,
            known_after: self.known_after,
            kinds,
            kinds_len: self.kinds.len(),
            detector: self.detector.as_ref().map(DetectorSpec::to_core),
        })
    }
}

/// `hauv.Scenario._spec()`.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct ScenarioSpec {
    duration: f64,
    dt: f64,
    start: [f64; 3],
    target: [f64; 3],
    pub current: ModelSpec,
    /// Each factor's half-range, in `FACTOR_NAMES` order.
    uncertainty: [f64; hauv_core::N_FACTORS],
    /// The true plant's factors, fixed for every run (`None`: drawn per run).
    #[pyo3(default)]
    factors: Option<[f64; hauv_core::N_FACTORS]>,
    vehicle: Vec<f64>,
    thrusters: Vec<ModelSpec>,
    faults: Vec<FaultSpec>,
    /// A measured current (`hauv.MeasuredCurrent`): times (s), V_x and V_y (m/s) as float64
    /// numpy arrays (read in place: a long record is not turned into Python floats), in
    /// place of `current`'s model.
    #[pyo3(default)]
    current_series: Option<Py<PyAny>>,
    /// Each thruster's curve (`hauv.ThrusterCurve._spec()`: command, thrust N, current A,
    /// volts) or `None`, when any thruster has one (`None`: no curves, no energy).
    #[pyo3(default)]
    curves: Option<Vec<Option<CurveSpec>>>,
    /// `hauv.Sensors._spec()`, `None` for perfect ones.
    #[pyo3(default)]
    sensors: Option<SensorsSpec>,
    /// `hauv.Estimator._spec()`, `None` for none.
    #[pyo3(default)]
    estimator: Option<EstimatorArg>,
}

/// One channel of `hauv.Sensors._spec()` (SI units).
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct ChannelSpec {
    rate_hz: Option<f64>,
    sigma: f64,
    bias_sigma: f64,
    dropout: f64,
    gaps: Vec<[f64; 2]>,
}

/// `hauv.Sensors._spec()`: its channels in `hauv_core::Quantity` order, and whether an
/// unmeasured current is known to the law.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct SensorsSpec {
    channels: [Option<ChannelSpec>; 5],
    current_known: bool,
}

/// `hauv.Estimator._spec()`.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct EstimatorArg {
    kind: String,
    bandwidth: f64,
    velocity_gain: f64,
    initial_sigma: [f64; 4],
    force_noise: [f64; 3],
    bias_noise: [f64; 3],
    bias_sigma: [f64; 3],
}

impl ScenarioSpec {
    /// The sensors and estimator, checked against the step; `None` for perfect sensors
    /// and no estimator.
    pub fn estimation(&self, dt: f64) -> PyResult<Option<hauv_core::Estimation>> {
        if self.sensors.is_none() && self.estimator.is_none() {
            return Ok(None);
        }
        let sensors = match &self.sensors {
            None => hauv_core::Sensors::perfect(),
            Some(s) => hauv_core::Sensors {
                channels: std::array::from_fn(|i| {
                    s.channels[i].as_ref().map(|c| hauv_core::Channel {
                        rate_hz: c.rate_hz,
                        sigma: c.sigma,
                        bias_sigma: c.bias_sigma,
                        dropout: c.dropout,
                        gaps: c.gaps.clone(),
                    })
                }),
                current_known: s.current_known,
            },
        };
        let estimator = match &self.estimator {
            None => None,
            Some(e) => Some(match e.kind.as_str() {
                "passive" => hauv_core::EstimatorSpec::Passive {
                    bandwidth: e.bandwidth,
                    velocity_gain: e.velocity_gain,
                    initial_sigma: e.initial_sigma,
                },
                "ekf" => hauv_core::EstimatorSpec::Ekf {
                    force_noise: e.force_noise,
                    bias_noise: e.bias_noise,
                    initial_sigma: e.initial_sigma,
                    bias_sigma: e.bias_sigma,
                },
                other => {
                    return Err(to_py(HauvError::Choice {
                        name: "estimator",
                        value: other.to_string(),
                        allowed: "passive, ekf",
                    }))
                }
            }),
        };
        hauv_core::Estimation::new(sensors, estimator, dt).map(Some).map_err(to_py)
    }
}

/// `hauv.ThrusterCurve._spec()`: its table and supply voltage.
pub type CurveSpec = (Vec<f64>, Vec<f64>, Vec<f64>, f64);

impl ScenarioSpec {
    /// The thrusters' power curves, checked, when the scenario has any.
    pub fn power_curves(&self) -> PyResult<Option<Vec<Option<hauv_core::PowerCurve>>>> {
        let Some(curves) = &self.curves else { return Ok(None) };
        let built = curves
            .iter()
            .map(|c| c.as_ref().map(|(c, f, i, v)| hauv_core::PowerCurve::new(c, f, i, *v)).transpose())
            .collect::<hauv_core::Result<Vec<_>>>()
            .map_err(to_py)?;
        Ok(Some(built))
    }
}

impl ScenarioSpec {
    /// Whether the current is a measured record rather than the Gauss-Markov model.
    pub fn current_is_measured(&self) -> bool {
        self.current_series.is_some()
    }
}

/// The scenario's measured current, checked (that it lasts the run is checked with the loop).
pub fn measured(s: &ScenarioSpec) -> PyResult<Option<MeasuredCurrent>> {
    let Some(series) = &s.current_series else { return Ok(None) };
    Python::attach(|py| {
        let (t, vx, vy): (PyReadonlyArray1<'_, f64>, PyReadonlyArray1<'_, f64>, PyReadonlyArray1<'_, f64>) =
            series.bind(py).extract()?;
        measured_current(t.as_slice()?, vx.as_slice()?, vy.as_slice()?).map(Some)
    })
}

/// A measured current from its columns, checked (`hauv.MeasuredCurrent`'s one check).
pub fn measured_current(t: &[f64], vx: &[f64], vy: &[f64]) -> PyResult<MeasuredCurrent> {
    if vx.len() != vy.len() {
        return Err(to_py(hauv_core::HauvError::Shape {
            name: "velocities",
            expected: "(k, 2)",
            got: format!("{} x and {} y velocities", vx.len(), vy.len()),
        }));
    }
    let v: Vec<[f64; 2]> = vx.iter().zip(vy).map(|(&x, &y)| [x, y]).collect();
    MeasuredCurrent::new(t.to_vec(), v).map_err(to_py)
}

/// The scenario, validated.
pub fn scenario(s: &ScenarioSpec) -> PyResult<Scenario> {
    let faults: Vec<ThrusterFault> = s.faults.iter().map(FaultSpec::to_core).collect::<PyResult<_>>()?;
    let scenario = Scenario {
        duration: s.duration,
        dt: s.dt,
        start: fixed::<3>("start", &s.start)?.into(),
        target: fixed::<3>("target", &s.target)?.into(),
        current: s.current.build::<CurrentModel>()?,
        uncertainty: s.uncertainty,
        factors: s.factors,
        vehicle: VehicleParams::from_array(&s.vehicle).map_err(to_py)?,
        thrusters: layout(&s.thrusters)?,
        faults: Faults::new(&faults).map_err(to_py)?,
    };
    scenario.validate().map_err(to_py)?;
    Ok(scenario)
}

/// The law a spec names, each value checked against the law's declared parameters.
pub fn controller(c: &ModelSpec) -> PyResult<ControllerSpec> {
    let law = ControllerSpec::build(&c.0, |p| c.value(p.name)).map_err(to_py)?;
    c.unknown("controller", law.info())?;
    Ok(law)
}

/// A run's law: a built-in one's spec, or a user's own (`BatchedLaw`). The pyclass comes
/// first: it never reads as a spec.
#[derive(FromPyObject)]
pub enum ControllerArg {
    Batched(crate::laws::BatchedLaw),
    Builtin(ModelSpec),
}

impl ControllerArg {
    /// The Ctrl-C (or `SystemExit`) a Python law raised during the last run, if any.
    pub fn take_interrupt(&self) -> Option<PyErr> {
        match self {
            Self::Batched(b) => b.take_interrupt(),
            Self::Builtin(_) => None,
        }
    }
}

/// `hauv.simulation.run_spec(...)`: a whole run.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct RunSpec {
    pub scenario: ScenarioSpec,
    controller: ControllerArg,
    allocation: String,
    weights: Option<Vec<f64>>,
    priority: Option<[f64; 3]>,
    #[pyo3(default)]
    random_fault: Option<RandomFaultSpec>,
}

impl RunSpec {
    /// The Ctrl-C (or `SystemExit`) its Python law raised during the last run, if any.
    pub fn take_interrupt(&self) -> Option<PyErr> {
        self.controller.take_interrupt()
    }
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
    let law = match &r.controller {
        ControllerArg::Builtin(spec) => controller(spec)?.into(),
        ControllerArg::Batched(b) => b.law(),
    };
    let mut cl = ClosedLoop::new(scenario, law, allocation).map_err(to_py)?;
    if let Some(m) = measured(&r.scenario)? {
        cl = cl.with_measured_current(&m).map_err(to_py)?;
    }
    if let Some(curves) = r.scenario.power_curves()? {
        cl = cl.with_power_curves(curves).map_err(to_py)?;
    }
    if let Some(e) = r.scenario.estimation(cl.scenario.dt)? {
        cl = cl.with_estimation(e).map_err(to_py)?;
    }
    match &r.random_fault {
        None => Ok(cl),
        Some(f) => cl.with_random_fault(f.to_core()?).map_err(to_py),
    }
}
