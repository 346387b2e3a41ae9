//! The dict that the Python layer builds for a run (see `hauv._spec`) turned into core
//! values. Degrees were converted to radians on the Python side.

use crate::convert::{fixed, vector3};
use crate::errors::{to_py, ChoiceError};
use hauv_core::current::GaussMarkov;
use hauv_core::{
    AllocationMethod, ClosedLoop, ControllerSpec, CurrentModel, Pd, Scenario, SlidingMode, ThrusterLayout,
    VehicleParams,
};
use pyo3::exceptions::PyKeyError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

fn item<'py, T: for<'a> FromPyObject<'a, 'py, Error = PyErr>>(
    d: &Bound<'py, PyDict>,
    key: &str,
) -> PyResult<T> {
    match d.get_item(key)? {
        Some(v) => v.extract::<T>(),
        None => Err(PyKeyError::new_err(format!("run spec is missing {key:?}"))),
    }
}

fn dict_item<'py>(d: &Bound<'py, PyDict>, key: &str) -> PyResult<Bound<'py, PyDict>> {
    match d.get_item(key)? {
        Some(v) => v.extract::<Bound<'py, PyDict>>().map_err(Into::into),
        None => Err(PyKeyError::new_err(format!("run spec is missing {key:?}"))),
    }
}

pub fn layout((theta, d_f, d_s, limit): (f64, f64, f64, f64)) -> PyResult<ThrusterLayout> {
    let lay = ThrusterLayout { theta, d_f, d_s, limit };
    lay.validate().map_err(to_py)?;
    Ok(lay)
}

fn process(t: (f64, f64, f64, f64, f64)) -> GaussMarkov {
    GaussMarkov { mean: t.0, mu: t.1, sigma: t.2, lo: t.3, hi: t.4 }
}

pub fn controller(d: &Bound<'_, PyDict>) -> PyResult<ControllerSpec> {
    let kind: String = item(d, "kind")?;
    let v3 = |key: &'static str| -> PyResult<[f64; 3]> { fixed::<3>(key, &item::<Vec<f64>>(d, key)?) };
    match kind.as_str() {
        "smc" => Ok(ControllerSpec::SlidingMode(
            SlidingMode::new(v3("lam")?, v3("beta")?, v3("phi")?, item(d, "current_feedforward")?)
                .map_err(to_py)?,
        )),
        "pd" => Ok(ControllerSpec::Pd(Pd::new(v3("kp")?, v3("kd")?).map_err(to_py)?)),
        other => Err(ChoiceError::new_err(format!("unknown controller {other:?}; allowed: \"smc\", \"pd\""))),
    }
}

pub fn current(d: &Bound<'_, PyDict>) -> PyResult<CurrentModel> {
    let c = CurrentModel { speed: process(item(d, "speed")?), direction: process(item(d, "direction")?) };
    c.validate().map_err(to_py)?;
    Ok(c)
}

/// The scenario part of a run spec, validated.
pub fn scenario(d: &Bound<'_, PyDict>) -> PyResult<Scenario> {
    let params: Vec<f64> = item(d, "vehicle")?;
    let scenario = Scenario {
        duration: item(d, "duration")?,
        dt: item(d, "dt")?,
        start: vector3("start", &item::<Vec<f64>>(d, "start")?)?,
        target: vector3("target", &item::<Vec<f64>>(d, "target")?)?,
        current: current(&dict_item(d, "current")?)?,
        uncertainty: item(d, "uncertainty")?,
        vehicle: VehicleParams::from_array(&params).map_err(to_py)?,
        thrusters: layout(item(d, "thrusters")?)?,
    };
    scenario.validate().map_err(to_py)?;
    Ok(scenario)
}

/// A whole run spec: scenario, controller (built on the nominal vehicle), allocation.
pub fn closed_loop(d: &Bound<'_, PyDict>) -> PyResult<ClosedLoop> {
    let scenario = scenario(d)?;
    let weights = item::<Option<Vec<f64>>>(d, "weights")?.map(|w| fixed::<4>("weights", &w)).transpose()?;
    let method: AllocationMethod = item::<String>(d, "allocation")?.parse().map_err(to_py)?;
    let controller = controller(&dict_item(d, "controller")?)?;
    ClosedLoop::new(scenario, controller, weights, method).map_err(to_py)
}
