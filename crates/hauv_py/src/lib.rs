//! Python bindings of `hauv_core` (module `hauv._hauv`). Thin on purpose: convert Python
//! values into owned core values, run the work with the GIL released, map core errors to
//! exceptions that subclass `ValueError`. The public API is the Python package `hauv`.

mod convert;
mod errors;
mod spec;

use convert::{fixed, vector3};
use errors::to_py;
use hauv_core::control::Controller;
use hauv_core::{ClosedLoop, ControllerSpec, Trajectory, Vehicle, METRIC_NAMES};
use numpy::ndarray::{Array1, Array2};
use numpy::{IntoPyArray, PyArray1, PyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// The plant of one vehicle: `M` and the state derivative (paper Eqs. 5-7, 32).
#[pyclass(module = "hauv._hauv", frozen)]
struct Plant {
    vehicle: Vehicle,
}

#[pymethods]
impl Plant {
    #[new]
    fn new(params: Vec<f64>) -> PyResult<Self> {
        Ok(Self { vehicle: convert::vehicle(&params)? })
    }

    fn mass_matrix<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let m = self.vehicle.mass();
        Array2::from_shape_fn((3, 3), |(i, j)| m[(i, j)]).into_pyarray(py)
    }

    fn derivative<'py>(
        &self,
        py: Python<'py>,
        state: Vec<f64>,
        tau: Vec<f64>,
        current: Vec<f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let s = fixed::<6>("state", &state)?;
        let tau = vector3("tau", &tau)?;
        let c = fixed::<2>("current", &current)?;
        let d = self.vehicle.derivative(&s.into(), &tau, &c.into());
        Ok(Array1::from_iter(d.iter().copied()).into_pyarray(py))
    }
}

/// A control law bound to its nominal model, for use in a caller's own loop.
#[pyclass(module = "hauv._hauv", frozen)]
struct ControlLaw {
    law: ControllerSpec,
    model: Vehicle,
}

#[pymethods]
impl ControlLaw {
    #[new]
    fn new(controller: &Bound<'_, PyDict>, params: Vec<f64>) -> PyResult<Self> {
        Ok(Self { law: spec::controller(controller)?, model: convert::vehicle(&params)? })
    }

    fn force<'py>(
        &self,
        py: Python<'py>,
        state: Vec<f64>,
        target: Vec<f64>,
        current: Vec<f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let s = fixed::<6>("state", &state)?;
        let target = vector3("target", &target)?;
        let c = fixed::<2>("current", &current)?;
        let tau = self.law.force(self.model.plant(), &s.into(), &target, &c.into());
        Ok(Array1::from_iter(tau.iter().copied()).into_pyarray(py))
    }

    /// `V = 1/2 sigma^T M^ sigma` of the SMC proof (Eq. 48); `None` for other laws.
    fn lyapunov(&self, state: Vec<f64>, target: Vec<f64>) -> PyResult<Option<f64>> {
        let s = fixed::<6>("state", &state)?;
        let target = vector3("target", &target)?;
        Ok(match &self.law {
            ControllerSpec::SlidingMode(c) => Some(c.lyapunov(&self.model, &s.into(), &target)),
            ControllerSpec::Pd(_) => None,
        })
    }
}

/// T for a layout `(theta_rad, d_f, d_s, limit)`, validated (rank 3).
#[pyfunction]
fn thruster_matrix<'py>(
    py: Python<'py>,
    layout: (f64, f64, f64, f64),
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let lay = spec::layout(layout)?;
    let t = lay.matrix();
    Ok(Array2::from_shape_fn((3, 4), |(i, j)| t[(i, j)]).into_pyarray(py))
}

/// Thruster forces for `tau` (paper Eqs. 61-70 and the saturation-aware allocator).
#[pyfunction]
#[pyo3(signature = (tau, layout, method, weights=None))]
fn allocate<'py>(
    py: Python<'py>,
    tau: Vec<f64>,
    layout: (f64, f64, f64, f64),
    method: &str,
    weights: Option<Vec<f64>>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let tau = vector3("tau", &tau)?;
    let method = method.parse().map_err(to_py)?;
    let weights = weights.map(|w| fixed::<4>("weights", &w)).transpose()?;
    let alloc = hauv_core::Allocator::new(&spec::layout(layout)?, weights).map_err(to_py)?;
    let u = alloc.allocate(&tau, method);
    Ok(Array1::from_iter(u.iter().copied()).into_pyarray(py))
}

/// One closed-loop run of `spec` (a dict built by `hauv.simulate`) with run seed `seed`.
/// Returns a dict of numpy arrays, the metrics, the factors and the divergence flag.
#[pyfunction]
fn simulate<'py>(py: Python<'py>, spec: &Bound<'py, PyDict>, seed: u64) -> PyResult<Bound<'py, PyDict>> {
    let cl: ClosedLoop = spec::closed_loop(spec)?;
    let (summary, traj) = py.detach(|| {
        let mut traj = Trajectory::with_capacity(cl.scenario.steps());
        let summary = cl.run(seed, &mut traj);
        (summary, traj)
    });
    let n = traj.t.len();
    let out = PyDict::new(py);
    let rows = |v: Vec<f64>, cols: usize| -> PyResult<_> {
        let r = v.len() / cols;
        Array2::from_shape_vec((r, cols), v)
            .map(|a| a.into_pyarray(py))
            .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))
    };
    out.set_item("t", Array1::from_vec(traj.t).into_pyarray(py))?;
    out.set_item("state", rows(traj.state, 6)?)?;
    out.set_item("tau", rows(traj.tau, 3)?)?;
    out.set_item("thrust", rows(traj.thrust, 4)?)?;
    out.set_item("current", rows(traj.current, 2)?)?;
    out.set_item("factors", Array1::from_vec(summary.factors.to_vec()).into_pyarray(py))?;
    out.set_item("diverged", summary.diverged)?;
    out.set_item("samples", n)?;
    let metrics = PyDict::new(py);
    for (name, v) in METRIC_NAMES.iter().zip(summary.metrics.to_array()) {
        metrics.set_item(*name, v)?;
    }
    out.set_item("metrics", metrics)?;
    Ok(out)
}

/// Runs `start .. start + count` of a Monte Carlo sweep of `spec` seeded with `seed` on
/// `threads` threads (0: every core), in chunks between which Ctrl-C is checked and
/// `progress(runs_done)` is called. `keep_every > 0` also returns every keep_every-th state
/// of each run as a (count, samples, 6) array.
#[pyfunction]
#[pyo3(signature = (spec, seed, start, count, threads=0, keep_every=0, progress=None))]
#[allow(clippy::too_many_arguments)]
fn monte_carlo<'py>(
    py: Python<'py>,
    spec: &Bound<'py, PyDict>,
    seed: u64,
    start: u64,
    count: usize,
    threads: usize,
    keep_every: usize,
    progress: Option<Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    use hauv_core::montecarlo::{run_seeds, sweep, sweep_decimated};
    let cl: ClosedLoop = spec::closed_loop(spec)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
    let seeds = run_seeds(seed, start, count);
    let steps = cl.scenario.steps();
    // About two million vehicle-steps per thread per chunk: a fraction of a second, so
    // Ctrl-C and the progress bar answer quickly, yet long enough to amortise the hand-off.
    let per_chunk = (pool.current_num_threads() * (2_000_000 / steps).max(1)).min(4096);
    let samples = steps.checked_div(keep_every).map_or(0, |s| s + 1);
    let mut summaries = Vec::with_capacity(count);
    let mut kept: Vec<f64> = Vec::with_capacity(count * samples * 6);
    for chunk in seeds.chunks(per_chunk) {
        if keep_every > 0 {
            let out = py.detach(|| pool.install(|| sweep_decimated(&cl, chunk, keep_every)));
            for (s, states) in out {
                summaries.push(s);
                kept.extend_from_slice(&states);
            }
        } else {
            summaries.extend(py.detach(|| pool.install(|| sweep(&cl, chunk))));
        }
        py.check_signals()?;
        if let Some(cb) = &progress {
            cb.call1((summaries.len(),))?;
        }
    }
    let out = PyDict::new(py);
    let metrics = Array2::from_shape_vec(
        (count, METRIC_NAMES.len()),
        summaries.iter().flat_map(|s| s.metrics.to_array()).collect(),
    )
    .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
    let factors = Array2::from_shape_fn((count, hauv_core::N_FACTORS), |(i, j)| summaries[i].factors[j]);
    out.set_item("metrics", metrics.into_pyarray(py))?;
    out.set_item("factors", factors.into_pyarray(py))?;
    out.set_item("diverged", Array1::from_iter(summaries.iter().map(|s| s.diverged)).into_pyarray(py))?;
    out.set_item("run_seeds", Array1::from_vec(seeds).into_pyarray(py))?;
    if keep_every > 0 {
        let states = numpy::ndarray::Array3::from_shape_vec((count, samples, 6), kept)
            .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
        out.set_item("states", states.into_pyarray(py))?;
    }
    Ok(out)
}

/// The run seed of run `index` of a sweep seeded with `seed`.
#[pyfunction]
fn run_seed(seed: u64, index: u64) -> u64 {
    hauv_core::seeds::run_seed(seed, index)
}

/// Validates the scenario part of a run spec (raises the error a run would raise).
#[pyfunction]
fn check_scenario(spec: &Bound<'_, PyDict>) -> PyResult<()> {
    spec::scenario(spec).map(|_| ())
}

/// Validates a current spec `{"speed": (mean, mu, sigma, lo, hi), "direction": (...)}`.
#[pyfunction]
fn check_current(spec: &Bound<'_, PyDict>) -> PyResult<()> {
    spec::current(spec).map(|_| ())
}

#[pymodule]
fn _hauv(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Plant>()?;
    m.add_class::<ControlLaw>()?;
    m.add_function(wrap_pyfunction!(thruster_matrix, m)?)?;
    m.add_function(wrap_pyfunction!(allocate, m)?)?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(check_scenario, m)?)?;
    m.add_function(wrap_pyfunction!(monte_carlo, m)?)?;
    m.add_function(wrap_pyfunction!(run_seed, m)?)?;
    m.add_function(wrap_pyfunction!(check_current, m)?)?;
    m.add("FACTOR_NAMES", hauv_core::FACTOR_NAMES.to_vec())?;
    m.add("METRIC_NAMES", METRIC_NAMES.to_vec())?;
    m.add("PARAM_NAMES", hauv_core::params::PARAM_NAMES.to_vec())?;
    errors::register(m)?;
    Ok(())
}
