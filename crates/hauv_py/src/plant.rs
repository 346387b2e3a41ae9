//! `hauv.Plant`'s core: n vehicles stepped by the caller (`hauv_core::plant`), its arrays
//! numpy views of the core's own buffers, made once (no copy per step).

use crate::errors::to_py;
use crate::spec;
use hauv_core::lanes::Simd;
use hauv_core::plant::{PlantRunner, SharedBuf};
use hauv_core::task::{Part, Task};
use hauv_core::{ClosedLoop, Law};
use numpy::ndarray::{Array2, Array3, ArrayView1, ArrayView2, Ix1, Ix2};
use numpy::{Element, IntoPyArray, PyArray};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::sync::Mutex;

/// The runner behind a mutex: a pyclass must be shareable between threads. (The Python
/// `Plant` holds its own lock over filling the force buffer and the step, so that two
/// threads stepping one plant take turns.)
#[pyclass(module = "hauv._hauv", frozen)]
pub struct PlantCore {
    runner: Mutex<PlantRunner>,
}

impl PlantCore {
    /// `f` on the runner with the GIL released (a share's thread may need it for a Python law).
    fn with<T: Send>(&self, py: Python<'_>, f: impl FnOnce(&mut PlantRunner) -> hauv_core::Result<T> + Send) -> PyResult<T> {
        py.detach(|| match self.runner.lock() {
            Ok(mut r) => f(&mut r).map_err(to_py),
            Err(_) => Err(pyo3::exceptions::PyRuntimeError::new_err("the plant failed in an earlier call; make a new one")),
        })
    }
}

/// An environment's task (`hauv.gym`), as `hauv_core::task::Task` reads it.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct TaskSpec {
    target: [f64; 3],
    parts: Vec<String>,
    watch_radius_sq: f64,
    end_time: f64,
    effort: Option<f64>,
    inv_hi: Vec<f64>,
    inv_lo: Vec<f64>,
}

impl TaskSpec {
    fn task(self) -> PyResult<Task> {
        let parts = self.parts.iter().map(|p| p.parse::<Part>()).collect::<hauv_core::Result<Vec<_>>>().map_err(to_py)?;
        Ok(Task {
            target: self.target,
            parts,
            watch_radius_sq: self.watch_radius_sq,
            end_time: self.end_time,
            effort: self.effort,
            inv_hi: self.inv_hi,
            inv_lo: self.inv_lo,
        })
    }
}

#[pymethods]
impl PlantCore {
    /// One vehicle per run seed of `spec`'s loop (its law is not used), on at most
    /// `threads` threads, with an environment's `task` evaluated after every command.
    #[new]
    #[pyo3(signature = (spec, seeds, threads, task=None))]
    fn new(py: Python<'_>, spec: spec::RunSpec, seeds: Vec<u64>, threads: usize, task: Option<TaskSpec>) -> PyResult<Self> {
        let cl: ClosedLoop = spec::closed_loop(&spec)?;
        let task = task.map(TaskSpec::task).transpose()?;
        let runner =
            py.detach(|| PlantRunner::with_task(cl, &seeds, threads, Simd::current(), task)).map_err(to_py)?;
        Ok(Self { runner: Mutex::new(runner) })
    }

    /// The numpy views of the plant's buffers, by name: made once by the caller; each stays
    /// valid as long as this object (its base).
    fn views<'py>(slf: Bound<'py, Self>) -> PyResult<Bound<'py, PyDict>> {
        let py = slf.py();
        let b = slf.get().with(py, |r| Ok(r.buffers().clone()))?;
        let (n, k) = (b.vehicles, b.thrusters);
        let out = PyDict::new(py);
        let owner = slf.into_any();
        out.set_item("state", view2(&b.state, n, 6, &owner))?;
        out.set_item("current", view2(&b.current, n, 2, &owner))?;
        out.set_item("time", view1(&b.time, &owner))?;
        out.set_item("tau", view2(&b.tau, n, 3, &owner))?;
        out.set_item("thrust_command", view2(&b.thrust_command, n, k, &owner))?;
        out.set_item("thrust", view2(&b.thrust, n, k, &owner))?;
        out.set_item("diverged", view1(&b.diverged, &owner))?;
        out.set_item("diverged_at", view1(&b.diverged_at, &owner))?;
        if b.sensing {
            out.set_item("estimate", view2(&b.estimate, n, 6, &owner))?;
            out.set_item("measurement", view2(&b.measurement, n, hauv_core::sensors::MEASURED, &owner))?;
            out.set_item("current_given", view2(&b.current_given, n, 2, &owner))?;
        }
        if b.curves {
            out.set_item("energy_wh", view1(&b.energy_wh, &owner))?;
            out.set_item("power_w", view1(&b.power_w, &owner))?;
        }
        if let Some(task) = &b.task {
            out.set_item("observation", view2(&b.observation, n, task.width(), &owner))?;
            out.set_item("reward", view1(&b.reward, &owner))?;
            out.set_item("terminated", view1(&b.terminated, &owner))?;
            out.set_item("truncated", view1(&b.truncated, &owner))?;
        }
        Ok(out)
    }

    fn reset(&self, py: Python<'_>, seeds: Vec<u64>) -> PyResult<()> {
        self.with(py, |r| r.reset(&seeds))
    }

    fn restart(&self, py: Python<'_>, rows: Vec<usize>, seeds: Vec<u64>) -> PyResult<()> {
        self.with(py, |r| r.restart(&rows, &seeds))
    }

    /// One step under the `tau` view's force (`thrust`: the `thrust_command` view's commands).
    fn step(&self, py: Python<'_>, thrust: bool) -> PyResult<()> {
        self.with(py, |r| r.step(thrust))
    }

    fn in_step(&self, py: Python<'_>) -> PyResult<bool> {
        self.with(py, |r| Ok(r.in_step()))
    }

    /// `steps` steps under `controller` (a built-in law's spec or a `BatchedLaw`), its
    /// trajectories as (steps + 1, n, 6) states and (steps, n, .) forces, commands and
    /// currents, and the rows its law failed as (row, step, message).
    fn rollout<'py>(&self, py: Python<'py>, steps: usize, controller: spec::ControllerArg) -> PyResult<Bound<'py, PyDict>> {
        let law: Law = match &controller {
            spec::ControllerArg::Builtin(s) => spec::controller(s)?.into(),
            spec::ControllerArg::Batched(b) => b.law(),
        };
        let (r, n, k) = self.with(py, |r| {
            let (n, k) = (r.buffers().vehicles, r.buffers().thrusters);
            r.rollout(steps, &law).map(|out| (out, n, k))
        })?;
        if let Some(e) = controller.take_interrupt() {
            return Err(e);
        }
        let out = PyDict::new(py);
        let shaped = |v: Vec<f64>, t: usize, w: usize| {
            Array3::from_shape_vec((t, n, w), v).map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))
        };
        out.set_item("state", shaped(r.state, steps + 1, 6)?.into_pyarray(py))?;
        out.set_item("tau", shaped(r.tau, steps, 3)?.into_pyarray(py))?;
        out.set_item("thrust", shaped(r.thrust, steps, k)?.into_pyarray(py))?;
        out.set_item("current", shaped(r.current, steps, 2)?.into_pyarray(py))?;
        let failures: Vec<(usize, usize, String)> =
            r.failures.into_iter().map(|(row, f)| (row, f.step, f.message.to_string())).collect();
        out.set_item("failures", failures)?;
        out.set_item("start_step", r.start_step)?;
        Ok(out)
    }

    /// The drawn model parameters of each vehicle, (n, 15) in PARAM_NAMES order (a copy:
    /// they do not change between resets with the same seeds).
    fn params<'py>(&self, py: Python<'py>, seeds: Vec<u64>) -> PyResult<Bound<'py, PyArray<f64, Ix2>>> {
        let rows: Vec<f64> = self.with(py, |r| {
            let cl = r.closed_loop();
            Ok(seeds.iter().flat_map(|&s| cl.scenario.vehicle.scaled(&cl.run_factors(s, None)).to_array()).collect())
        })?;
        Array2::from_shape_vec((seeds.len(), 15), rows)
            .map(|a| a.into_pyarray(py))
            .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))
    }
}

/// A numpy view of a whole buffer as (rows, cols), based on `owner`.
fn view2<'py, E: Element + Copy>(buf: &SharedBuf<E>, rows: usize, cols: usize, owner: &Bound<'py, PyAny>) -> Bound<'py, PyArray<E, Ix2>> {
    assert_eq!(buf.len(), rows * cols);
    // SAFETY: the buffer lives in an Arc the plant (`owner`, the view's base) keeps as long as
    // it lives, and is never reallocated; the core's threads (the caller's and the workers) write it only while the plant
    // serves a command, during which Python does not run this plant's methods (each holds
    // `&mut self`), and a user reading the view then sees a step in progress, not freed memory.
    #[allow(unsafe_code)]
    unsafe {
        let a = ArrayView2::from_shape_ptr((rows, cols), buf.as_ptr() as *const E);
        PyArray::borrow_from_array(&a, owner.clone())
    }
}

fn view1<'py, E: Element + Copy>(buf: &SharedBuf<E>, owner: &Bound<'py, PyAny>) -> Bound<'py, PyArray<E, Ix1>> {
    // SAFETY: as `view2`.
    #[allow(unsafe_code)]
    unsafe {
        let a = ArrayView1::from_shape_ptr(buf.len(), buf.as_ptr() as *const E);
        PyArray::borrow_from_array(&a, owner.clone())
    }
}
