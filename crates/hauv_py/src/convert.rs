//! Fixed-size vectors from Python sequences, with errors that name the argument.

use crate::errors::to_py;
use hauv_core::nalgebra::Vector3;
use hauv_core::{HauvError, Vehicle, VehicleParams};
use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyFloat, PyInt, PyList, PyTuple};

/// Exactly N finite values.
pub fn fixed<const N: usize>(name: &'static str, v: &[f64]) -> PyResult<[f64; N]> {
    let arr: [f64; N] = v.try_into().map_err(|_| {
        to_py(HauvError::Shape { name, expected: shape_of(N), got: format!("({},)", v.len()) })
    })?;
    finite(name, &arr)?;
    Ok(arr)
}

/// The rows of an (n, width) float64 array, row-major in one vector, or the `ShapeError` that
/// names `name` and what was `expected` (the batched entry points' one shape check).
pub fn rows_of(
    name: &'static str,
    a: &numpy::PyReadonlyArray2<'_, f64>,
    n: usize,
    width: usize,
    expected: &'static str,
) -> PyResult<Vec<f64>> {
    let a = a.as_array();
    if a.shape() != [n, width] {
        return Err(to_py(HauvError::Shape { name, expected, got: format!("{:?}", a.shape()) }));
    }
    Ok(a.iter().copied().collect())
}

/// One row of finite values (its length is checked by the caller).
pub fn finite_row(name: &'static str, row: Vec<f64>) -> PyResult<Vec<f64>> {
    finite(name, &row)?;
    Ok(row)
}

fn finite(name: &'static str, v: &[f64]) -> PyResult<()> {
    match v.iter().find(|x| !x.is_finite()) {
        Some(bad) => Err(to_py(HauvError::Parameter {
            name,
            value: bad.to_string(),
            allowed: "every component must be finite",
        })),
        None => Ok(()),
    }
}

fn shape_of(n: usize) -> &'static str {
    match n {
        2 => "(2,)",
        3 => "(3,)",
        4 => "(4,)",
        6 => "(6,)",
        _ => "(n,)",
    }
}

pub fn vector3(name: &'static str, v: &[f64]) -> PyResult<Vector3<f64>> {
    Ok(fixed::<3>(name, v)?.into())
}

/// A validated vehicle from its 15 parameters in `PARAM_NAMES` order.
pub fn vehicle(params: &[f64]) -> PyResult<Vehicle> {
    Vehicle::new(VehicleParams::from_array(params).map_err(to_py)?).map_err(to_py)
}

/// `obj`'s N values, in one pass, when it is a 1-d contiguous float64 numpy array of length
/// N (read in place) or a tuple or list of N Python floats or ints (not bools), every value
/// finite; `None` for anything else. The fast paths of per-step calls take this; on `None`
/// they hand the arguments to the checked path, so that every other kind of argument
/// (another dtype, a wrong length, a bool, a NaN) gets exactly the answer or error it
/// always got.
pub fn finite_array<const N: usize>(obj: &Bound<'_, PyAny>) -> Option<[f64; N]> {
    let mut out = [0.0; N];
    finite_into(obj, &mut out)?;
    Some(out)
}

/// [`finite_array`] for a length known at run time (a layout's thruster count).
pub fn finite_vec(obj: &Bound<'_, PyAny>, len: usize) -> Option<Vec<f64>> {
    let mut out = vec![0.0; len];
    finite_into(obj, &mut out)?;
    Some(out)
}

/// `out.len()` values of `obj` into `out`, as [`finite_array`] reads them.
fn finite_into(obj: &Bound<'_, PyAny>, out: &mut [f64]) -> Option<()> {
    if let Ok(arr) = obj.cast::<PyArray1<f64>>() {
        let view = arr.try_readonly().ok()?;
        let v = view.as_slice().ok()?;
        if v.len() != out.len() {
            return None;
        }
        out.copy_from_slice(v);
    } else if let Ok(t) = obj.cast_exact::<PyTuple>() {
        numbers(t.len(), out, |i| t.get_borrowed_item(i).ok().and_then(|x| number(&x)))?;
    } else if let Ok(l) = obj.cast_exact::<PyList>() {
        numbers(l.len(), out, |i| l.get_item(i).ok().and_then(|x| number(&x)))?;
    } else {
        return None;
    }
    out.iter().all(|x| x.is_finite()).then_some(())
}

/// `out.len()` values from a sequence of `len` items, `None` unless every item is a number.
fn numbers(len: usize, out: &mut [f64], item: impl Fn(usize) -> Option<f64>) -> Option<()> {
    if len != out.len() {
        return None;
    }
    for (i, x) in out.iter_mut().enumerate() {
        *x = item(i)?;
    }
    Some(())
}

/// A Python float (exactly: a subclass may answer `__float__` otherwise than its value, as
/// numpy asks it to) or an int that is no bool and fits int64 (numpy reads larger ones as
/// objects, which the checked path refuses), as f64: what the checked path's `vector` takes
/// as a number without a question.
fn number(x: &Bound<'_, PyAny>) -> Option<f64> {
    if let Ok(f) = x.cast_exact::<PyFloat>() {
        return Some(f.value());
    }
    if x.is_exact_instance_of::<PyInt>() {
        return x.extract::<i64>().ok().map(|v| v as f64);
    }
    None
}

/// `finite_array` for an optional argument: `default` when it is absent.
pub fn finite_array_or<const N: usize>(
    obj: Option<&Bound<'_, PyAny>>,
    default: [f64; N],
) -> Option<[f64; N]> {
    match obj {
        None => Some(default),
        Some(o) => finite_array(o),
    }
}
