//! Core errors as Python exceptions: one base class `HauvError(ValueError)` and one
//! subclass per kind of mistake, so callers can catch either.

use hauv_core::HauvError as CoreError;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

pyo3::create_exception!(_hauv, HauvError, PyValueError, "Invalid input to hauv (a ValueError).");
pyo3::create_exception!(_hauv, ParameterError, HauvError, "A parameter outside its allowed range.");
pyo3::create_exception!(_hauv, ShapeError, HauvError, "An array of the wrong shape.");
pyo3::create_exception!(
    _hauv,
    ModelError,
    HauvError,
    "A vehicle or thruster layout that cannot be simulated."
);
pyo3::create_exception!(_hauv, ChoiceError, HauvError, "A name that is not one of the allowed choices.");

pub fn to_py(e: CoreError) -> PyErr {
    let msg = e.to_string();
    match e {
        CoreError::Parameter { .. } => ParameterError::new_err(msg),
        CoreError::Shape { .. } => ShapeError::new_err(msg),
        CoreError::MassMatrix { .. } | CoreError::Layout { .. } => ModelError::new_err(msg),
        CoreError::Choice { .. } => ChoiceError::new_err(msg),
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("HauvError", py.get_type::<HauvError>())?;
    m.add("ParameterError", py.get_type::<ParameterError>())?;
    m.add("ShapeError", py.get_type::<ShapeError>())?;
    m.add("ModelError", py.get_type::<ModelError>())?;
    m.add("ChoiceError", py.get_type::<ChoiceError>())?;
    Ok(())
}
