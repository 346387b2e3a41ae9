//! A user's own control law as a core [`BatchLaw`]: a Python object called once per control
//! step for a whole batch of vehicles, or a compiled function pointer called from the worker
//! threads with the GIL released (as scipy's `LowLevelCallable` takes them). Python checks
//! what it is given (`hauv.Controller`, `hauv.NativeController`); this module only calls it.

use hauv_core::{BatchLaw, BatchLawFactory, Law};
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use std::sync::{Arc, Mutex};

/// A law from outside the core, for the `controller` entry of a run spec: built in Python by
/// `hauv.Controller._spec()` or `hauv.NativeController._spec()`.
#[pyclass(module = "hauv._hauv", frozen, from_py_object)]
#[derive(Clone)]
pub struct BatchedLaw {
    factory: Arc<dyn BatchLawFactory>,
    /// The same factory when it is a Python law, for the interruption it may hold.
    python: Option<Arc<PythonLaw>>,
    /// How to rebuild it elsewhere (a Dask worker): `("python", make)`; a native law's
    /// address means nothing in another process, so it has none.
    reduce: Option<Arc<Py<PyAny>>>,
}

impl BatchedLaw {
    pub fn law(&self) -> Law {
        Law::Batched(self.factory.clone())
    }

    /// The `KeyboardInterrupt` (or other exception that is not an `Exception`, as
    /// `SystemExit`) that the Python law raised during the last run, to be raised again by the
    /// caller once the run is over, as Python would have. It is taken: the next run starts clear.
    pub fn take_interrupt(&self) -> Option<PyErr> {
        self.python.as_ref().and_then(|p| p.interrupt.lock().unwrap_or_else(|e| e.into_inner()).take())
    }
}

#[pymethods]
impl BatchedLaw {
    /// A Python law: `make(n, dt)` returns, for a batch of n runs stepped every dt s, a
    /// callable `force(t, state, target, current) -> tau` with its memory at its start.
    #[staticmethod]
    fn python(make: Bound<'_, PyAny>) -> Self {
        let reduce = Some(Arc::new(make.clone().unbind()));
        let law = Arc::new(PythonLaw { make: make.unbind(), interrupt: Mutex::new(None) });
        Self { factory: law.clone(), python: Some(law), reduce }
    }

    /// A compiled law at `address` with the signature `hauv.NATIVE_CONTROLLER_SIGNATURE`,
    /// `memory` doubles per vehicle and `user` passed as its last argument. The caller
    /// (`hauv.NativeController`) has checked the signature and keeps the function and the
    /// user data alive for as long as this object lives.
    #[staticmethod]
    fn native(address: usize, memory: usize, user: usize) -> PyResult<Self> {
        let f = native::function(address)?;
        Ok(Self { factory: Arc::new(NativeLaw { f, memory, user }), python: None, reduce: None })
    }

    /// One call of the law on a fresh batch of the rows given, its memory at its start:
    /// state (n, 6), target (n, 3), current (n, 2), float64; the forces (n, 3).
    fn evaluate<'py>(
        &self,
        py: Python<'py>,
        t: f64,
        state: PyReadonlyArray2<'py, f64>,
        target: PyReadonlyArray2<'py, f64>,
        current: PyReadonlyArray2<'py, f64>,
        dt: f64,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let n = state.shape()[0];
        const EXPECTED: &str = "(n, 6), (n, 3) and (n, 2) float64 for state, target and current, the same n";
        let rows = |a: &PyReadonlyArray2<'py, f64>, name: &'static str, cols: usize| {
            crate::convert::rows_of(name, a, n, cols, EXPECTED)
        };
        let (s, g, c) = (rows(&state, "state", 6)?, rows(&target, "target", 3)?, rows(&current, "current", 2)?);
        let factory = self.factory.clone();
        let tau = py
            .detach(move || -> Result<Vec<f64>, String> {
                let mut law = factory.make(n, dt)?;
                let mut tau = vec![0.0; 3 * n];
                law.force(t, &s, &g, &c, &mut tau)?;
                Ok(tau)
            })
            .map_err(|message| self.take_interrupt().unwrap_or_else(|| crate::errors::controller_error(message)))?;
        numpy::ndarray::Array2::from_shape_vec((n, 3), tau)
            .map(|a| numpy::IntoPyArray::into_pyarray(a, py))
            .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))
    }

    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        match &self.reduce {
            Some(make) => {
                let ctor = py.get_type::<Self>().getattr("python")?;
                PyTuple::new(py, [ctor, PyTuple::new(py, [make.bind(py)])?.into_any()])
            }
            None => Err(pyo3::exceptions::PyTypeError::new_err(
                "a hauv.NativeController is a function pointer in this process and cannot be sent to another; \
                 run it with threads, or build it on each Dask worker",
            )),
        }
    }
}

/// A Python law's factory.
pub struct PythonLaw {
    make: Py<PyAny>,
    /// A `KeyboardInterrupt` (Ctrl-C reaches a law called on Python's main thread, as in
    /// `simulate`) or `SystemExit` raised inside the law: not a failure of the law but the
    /// user stopping the run, so it is kept to be raised again, and no more runs are tried.
    interrupt: Mutex<Option<PyErr>>,
}

/// A Python law for one batch: its bound `force`.
struct PythonBatch<'a> {
    law: &'a PythonLaw,
    force: Py<PyAny>,
    n: usize,
}

impl PythonLaw {
    /// A Python exception as the message of a failed run (its type and text); one that is not
    /// an `Exception` is kept as the interruption.
    fn failed(&self, py: Python<'_>, e: PyErr) -> String {
        let kind = e.get_type(py).name().map_or_else(|_| "exception".to_string(), |n| n.to_string());
        let text = format!("{kind}: {}", e.value(py));
        if !e.is_instance_of::<pyo3::exceptions::PyException>(py) {
            self.interrupt.lock().unwrap_or_else(|e| e.into_inner()).get_or_insert(e);
        }
        text
    }
}

impl BatchLawFactory for PythonLaw {
    fn make(&self, n: usize, dt: f64) -> Result<Box<dyn BatchLaw + '_>, String> {
        if self.cancelled() {
            return Err("interrupted".into());
        }
        Python::attach(|py| {
            let force = self.make.bind(py).call1((n, dt)).map_err(|e| self.failed(py, e))?;
            Ok(Box::new(PythonBatch { law: self, force: force.unbind(), n }) as Box<dyn BatchLaw>)
        })
    }

    fn cancelled(&self) -> bool {
        self.interrupt.lock().unwrap_or_else(|e| e.into_inner()).is_some()
    }
}

impl BatchLaw for PythonBatch<'_> {
    fn force(&mut self, t: f64, state: &[f64], target: &[f64], current: &[f64], tau: &mut [f64]) -> Result<(), String> {
        // Another batch's law saw Ctrl-C: this one stops too (its runs are not reported).
        if self.law.cancelled() {
            return Err("interrupted".into());
        }
        Python::attach(|py| {
            let n = self.n;
            let rows = |v: &[f64], cols: usize| PyArray1::from_slice(py, v).reshape([n, cols]);
            let call = || -> PyResult<Bound<'_, PyAny>> {
                self.force.bind(py).call1((t, rows(state, 6)?, rows(target, 3)?, rows(current, 2)?))
            };
            let out = call().map_err(|e| self.law.failed(py, e))?;
            let wrong = |what: String| {
                format!("the law's force must return a float64 numpy array of shape ({n}, 3), got {what}")
            };
            let arr = out.cast::<PyArray2<f64>>().map_err(|_| {
                let dtype = out.getattr("dtype").map_or_else(|_| String::new(), |d| format!(" of dtype {d}"));
                let shape = out.getattr("shape").map_or_else(|_| String::new(), |s| format!(" and shape {s}"));
                wrong(format!("{}{dtype}{shape}", out.get_type().name().map_or_else(|_| "?".into(), |s| s.to_string())))
            })?;
            if arr.shape() != [n, 3] {
                return Err(wrong(format!("shape {:?}", arr.shape())));
            }
            let ro = arr.try_readonly().map_err(|e| e.to_string())?;
            for (dst, src) in tau.iter_mut().zip(ro.as_array().iter()) {
                *dst = *src;
            }
            Ok(())
        })
    }
}

/// A compiled law's factory: its entry point, memory per vehicle and user pointer.
struct NativeLaw {
    f: native::Function,
    memory: usize,
    user: usize,
}

/// A compiled law for one batch, with its memory (zeroed: each run of the batch starts now).
struct NativeBatch<'a> {
    law: &'a NativeLaw,
    n: usize,
    memory: Vec<f64>,
}

/// Runs per batch of a compiled law at most: its call costs next to nothing, so a batch need
/// only be large enough to amortise it, and one this small keeps its packs' state (about
/// 15 KB per pack of 8 runs) in the core's cache while every pack takes its step.
const NATIVE_BATCH: usize = 64;

impl BatchLawFactory for NativeLaw {
    fn make(&self, n: usize, _dt: f64) -> Result<Box<dyn BatchLaw + '_>, String> {
        let words = n.checked_mul(self.memory).ok_or("memory per vehicle times vehicles overflows")?;
        Ok(Box::new(NativeBatch { law: self, n, memory: vec![0.0; words] }))
    }

    fn batch_size(&self, runs: usize, threads: usize, lanes: usize) -> usize {
        runs.div_ceil(threads.max(1)).clamp(1, NATIVE_BATCH).div_ceil(lanes) * lanes
    }
}

impl BatchLaw for NativeBatch<'_> {
    fn force(&mut self, t: f64, state: &[f64], target: &[f64], current: &[f64], tau: &mut [f64]) -> Result<(), String> {
        let rc = native::call(self.law, self.n, t, state, target, current, &mut self.memory, tau);
        if rc == 0 {
            Ok(())
        } else {
            Err(format!("the native law returned {rc} (nonzero: failed)"))
        }
    }
}

/// Calling a function pointer is this crate's only `unsafe`.
#[allow(unsafe_code)]
mod native {
    use super::NativeLaw;
    use std::ffi::c_void;

    /// `hauv.NATIVE_CONTROLLER_SIGNATURE`.
    pub type Function = unsafe extern "C" fn(
        n: i64,
        t: f64,
        state: *const f64,
        target: *const f64,
        current: *const f64,
        memory: *mut f64,
        tau: *mut f64,
        user: *mut c_void,
    ) -> i32;

    pub fn function(address: usize) -> pyo3::PyResult<Function> {
        if address == 0 {
            return Err(pyo3::exceptions::PyValueError::new_err("address = 0 is invalid: a null function pointer"));
        }
        // SAFETY: a function pointer and a usize have the same size; that `address` is a
        // function of this signature is what hauv.NativeController checked (its ctypes or
        // cffi type, numba's signature) or what its caller asserted with unsafe_address.
        Ok(unsafe { std::mem::transmute::<usize, Function>(address) })
    }

    #[allow(clippy::too_many_arguments)]
    pub fn call(
        law: &NativeLaw,
        n: usize,
        t: f64,
        state: &[f64],
        target: &[f64],
        current: &[f64],
        memory: &mut [f64],
        tau: &mut [f64],
    ) -> i32 {
        debug_assert!(state.len() == 6 * n && target.len() == 3 * n && current.len() == 2 * n && tau.len() == 3 * n);
        debug_assert_eq!(memory.len(), n * law.memory);
        // SAFETY: every buffer has the length the signature promises for n vehicles, lives
        // for the call and is not aliased (tau and memory are exclusive borrows); the law's
        // user data is kept alive by the NativeController that made this law.
        unsafe {
            (law.f)(
                n as i64,
                t,
                state.as_ptr(),
                target.as_ptr(),
                current.as_ptr(),
                memory.as_mut_ptr(),
                tau.as_mut_ptr(),
                law.user as *mut c_void,
            )
        }
    }
}
