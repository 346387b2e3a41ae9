//! Python bindings of `hauv_core` (module `hauv._hauv`). Thin on purpose: convert Python
//! values into owned core values, run the work with the GIL released, map core errors to
//! exceptions that subclass `ValueError`. The public API is the Python package `hauv`.

mod convert;
mod errors;
mod laws;
mod plant;
mod spec;

use convert::{finite_array, finite_array_or, finite_vec, finite_row, fixed, rows_of, vector3};
use errors::to_py;
use hauv_core::describe::ModelInfo;
use hauv_core::error::MAX_ANGLE;
use hauv_core::nalgebra::{SVector, Vector3};
use hauv_core::{AllocationSpec, ClosedLoop, ControllerSpec, Described, Trajectory, Vehicle, METRIC_NAMES};
use numpy::ndarray::{Array1, Array2};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray2, PyUntypedArrayMethods};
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
    fn new(controller: spec::ModelSpec, params: Vec<f64>) -> PyResult<Self> {
        Ok(Self { law: spec::controller(&controller)?, model: convert::vehicle(&params)? })
    }

    /// The law's force; `integral` is the sliding mode's z (its state; zeros if None).
    #[pyo3(signature = (state, target, current, integral=None))]
    fn force<'py>(
        &self,
        py: Python<'py>,
        state: Vec<f64>,
        target: Vec<f64>,
        current: Vec<f64>,
        integral: Option<Vec<f64>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let s = fixed::<6>("state", &state)?;
        let target = vector3("target", &target)?;
        let c = fixed::<2>("current", &current)?;
        let z = integral.map(|z| vector3("integral", &z)).transpose()?;
        Ok(PyArray1::from_slice(py, self.tau(s, target, c, z).as_slice()))
    }

    /// `force` for a caller's loop, on numpy float64 arrays read in place: state (6,),
    /// target (x, y, heading in DEGREES) (3,), current (2,), integral (3,); target and
    /// current default to zeros. `None` unless every argument is such an array and every
    /// check of the checked path (`hauv.SlidingMode.force`) passes: finite values, both
    /// headings within MAX_ANGLE rad, a finite force. The Python caller then takes its
    /// checked path, which answers or raises exactly as before.
    #[pyo3(signature = (state, target=None, current=None, integral=None))]
    fn force_fast<'py>(
        &self,
        py: Python<'py>,
        state: &Bound<'py, PyAny>,
        target: Option<&Bound<'py, PyAny>>,
        current: Option<&Bound<'py, PyAny>>,
        integral: Option<&Bound<'py, PyAny>>,
    ) -> Option<Bound<'py, PyArray1<f64>>> {
        let s = finite_array::<6>(state)?;
        let mut t = finite_array_or::<3>(target, [0.0; 3])?;
        let c = finite_array_or::<2>(current, [0.0; 2])?;
        let z = match integral {
            None => None,
            Some(z) => Some(finite_array::<3>(z)?.into()),
        };
        // As Python's math.radians, so both paths see the same heading to the bit.
        t[2] *= std::f64::consts::PI / 180.0;
        if !(s[2].abs() <= MAX_ANGLE && t[2].abs() <= MAX_ANGLE) {
            return None;
        }
        let tau = self.tau(s, t.into(), c, z);
        tau.iter().all(|x| x.is_finite()).then(|| PyArray1::from_slice(py, tau.as_slice()))
    }

    /// `force` for a batch, one row per vehicle: `states` (n, 6), `targets` (n, 3) with the
    /// heading in DEGREES, `currents` (n, 2); the (n, 3) forces, with the GIL released.
    /// Memoryless (the integral starts at zero), as the kernel's first step of a run.
    fn force_rows<'py>(
        &self,
        py: Python<'py>,
        states: PyReadonlyArray2<'py, f64>,
        targets: PyReadonlyArray2<'py, f64>,
        currents: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let n = states.shape()[0];
        let (s, mut t, c) = (
            rows_of("state", &states, n, 6, "(n, 6)")?,
            rows_of("target", &targets, n, 3, "(n, 3) or (3,)")?,
            rows_of("current", &currents, n, 2, "(n, 2) or (2,)")?,
        );
        for i in 0..n {
            // As Python's math.radians, so the batch sees the kernel's heading to the bit.
            t[3 * i + 2] *= std::f64::consts::PI / 180.0;
            let bad = |name: &'static str, row: &[f64]| {
                (!row.iter().all(|x| x.is_finite())).then(|| format!("{name} row {i} is not finite: {row:?}"))
            };
            let msg = bad("state", &s[6 * i..6 * i + 6]).or_else(|| bad("target", &t[3 * i..3 * i + 3])).or_else(|| bad("current", &c[2 * i..2 * i + 2]));
            let msg = msg.or_else(|| {
                (!(s[6 * i + 2].abs() <= MAX_ANGLE && t[3 * i + 2].abs() <= MAX_ANGLE))
                    .then(|| format!("row {i}: a heading beyond +-{MAX_ANGLE:e} rad"))
            });
            if let Some(m) = msg {
                return Err(to_py(hauv_core::HauvError::Parameter { name: "state", value: m, allowed: "finite rows, headings within double precision's reach" }));
            }
        }
        let out = py.detach(|| {
            let mut out = vec![0.0; 3 * n];
            for i in 0..n {
                let x: [f64; 6] = std::array::from_fn(|j| s[6 * i + j]);
                let tau = self.tau(x, Vector3::new(t[3 * i], t[3 * i + 1], t[3 * i + 2]), [c[2 * i], c[2 * i + 1]], None);
                out[3 * i..3 * i + 3].copy_from_slice(tau.as_slice());
            }
            out
        });
        Ok(Array2::from_shape_vec((n, 3), out).expect("3 per row").into_pyarray(py))
    }

    /// `V = 1/2 sigma^T M^ sigma` of the SMC proof (Eq. 48); `None` for other laws.
    #[pyo3(signature = (state, target, integral=None))]
    fn lyapunov(
        &self,
        state: Vec<f64>,
        target: Vec<f64>,
        integral: Option<Vec<f64>>,
    ) -> PyResult<Option<f64>> {
        let s = fixed::<6>("state", &state)?;
        let target = vector3("target", &target)?;
        let z = match integral {
            Some(z) => vector3("integral", &z)?,
            None => hauv_core::nalgebra::Vector3::zeros(),
        };
        Ok(self.law.lyapunov(&self.model, &z, &s.into(), &target))
    }

    /// `V_dot` of the SMC proof on true plants, one per row (the gain design's search):
    /// `plants` (n, 15) parameters in PARAM_NAMES order, `states` (n, 6), `targets` (n, 3),
    /// `currents` (n, 2), `integrals` (n, 3). Rows are evaluated in the core with the GIL
    /// released; `None` for laws without a Lyapunov function.
    fn lyapunov_rate<'py>(
        &self,
        py: Python<'py>,
        plants: PyReadonlyArray2<'py, f64>,
        states: PyReadonlyArray2<'py, f64>,
        targets: PyReadonlyArray2<'py, f64>,
        currents: PyReadonlyArray2<'py, f64>,
        integrals: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<Option<Bound<'py, PyArray1<f64>>>> {
        if !self.law.has_lyapunov() {
            return Ok(None);
        }
        let n = states.shape()[0];
        let rows = |name: &'static str, a: &PyReadonlyArray2<'py, f64>, width: usize, expected: &'static str| {
            rows_of(name, a, n, width, expected)?
                .chunks(width)
                .map(|row| finite_row(name, row.to_vec()))
                .collect::<PyResult<Vec<Vec<f64>>>>()
        };
        let plants: Vec<Vehicle> = rows("plants", &plants, 15, "(n, 15)")?
            .iter()
            .map(|p| convert::vehicle(p))
            .collect::<PyResult<_>>()?;
        let (states, targets) =
            (rows("states", &states, 6, "(n, 6)")?, rows("targets", &targets, 3, "(n, 3)")?);
        let currents = rows("currents", &currents, 2, "(n, 2)")?;
        let integrals = rows("integrals", &integrals, 3, "(n, 3)")?;
        let model = self.model;
        let law = self.law;
        let out = py.detach(|| {
            (0..n)
                .map(|i| {
                    law.lyapunov_rate(
                        &model,
                        &plants[i],
                        &SVector::<f64, 3>::from_column_slice(&integrals[i]),
                        &SVector::<f64, 6>::from_column_slice(&states[i]),
                        &SVector::<f64, 3>::from_column_slice(&targets[i]),
                        &SVector::<f64, 2>::from_column_slice(&currents[i]),
                    )
                    .unwrap_or(f64::NAN)
                })
                .collect::<Vec<f64>>()
        });
        Ok(Some(Array1::from_vec(out).into_pyarray(py)))
    }

    /// The law's integral after one step of `dt` (held where `saturated`); the integral
    /// unchanged for laws without one.
    fn integrate(
        &self,
        integral: Vec<f64>,
        state: Vec<f64>,
        target: Vec<f64>,
        dt: f64,
        saturated: bool,
    ) -> PyResult<Vec<f64>> {
        let z = vector3("integral", &integral)?;
        let s = fixed::<6>("state", &state)?;
        let target = vector3("target", &target)?;
        Ok(self.law.advance(&z, &s.into(), &target, dt, saturated).iter().copied().collect())
    }
}

impl ControlLaw {
    fn tau(&self, s: [f64; 6], target: Vector3<f64>, c: [f64; 2], z: Option<Vector3<f64>>) -> Vector3<f64> {
        match z {
            Some(z) => self.law.force_with(self.model.plant(), &z, &s.into(), &target, &c.into()),
            None => self.law.force_once(self.model.plant(), &s.into(), &target, &c.into()),
        }
    }
}

/// T (3, N) of a layout, validated (3 to 8 valid thrusters, rank 3).
#[pyfunction]
fn thruster_matrix<'py>(
    py: Python<'py>,
    thrusters: Vec<spec::ModelSpec>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let lay = spec::layout(&thrusters)?;
    let cols: Vec<_> = lay.columns().collect();
    Ok(Array2::from_shape_fn((3, cols.len()), |(i, j)| cols[j][i]).into_pyarray(py))
}

/// Validates one thruster on its own (as a layout would).
#[pyfunction]
fn check_thruster(spec: spec::ModelSpec) -> PyResult<()> {
    spec.build::<hauv_core::Thruster>().map(|_| ())
}

/// Validates a fault on its own (its index against the most thrusters any layout has; a
/// scenario checks it against its own layout).
#[pyfunction]
fn check_fault(spec: spec::FaultSpec) -> PyResult<()> {
    spec.to_core()?.validate(hauv_core::MAX_THRUSTERS).map_err(to_py)
}

/// Validates a random fault on its own (its interval against an unbounded run).
#[pyfunction]
fn check_random_fault(spec: spec::RandomFaultSpec) -> PyResult<()> {
    spec.to_core()?.validate(hauv_core::MAX_THRUSTERS, f64::MAX).map_err(to_py)
}

/// The paper's symmetric family of four as `(x, y, angle_deg, limit)` per thruster,
/// validated (`hauv_core::SymmetricLayout`; errors name theta_deg, d_f, d_s, limit).
#[pyfunction]
fn symmetric_layout(spec: spec::ModelSpec) -> PyResult<Vec<(f64, f64, f64, f64)>> {
    let v = spec.values(<hauv_core::SymmetricLayout as Described>::INFO)?;
    hauv_core::SymmetricLayout::from_values(&v).map_err(to_py)?;
    let (th, d_f, d_s, limit) = (v.real("theta_deg"), v.real("d_f"), v.real("d_s"), v.real("limit"));
    // The same angles in degrees that SymmetricLayout converts.
    Ok(vec![
        (d_f, -d_s, th, limit),
        (d_f, d_s, -th, limit),
        (-d_f, -d_s, 180.0 - th, limit),
        (-d_f, d_s, 180.0 + th, limit),
    ])
}

/// Thruster forces (N,) for `tau` within each thruster's limits, or within `[lo, hi]`
/// when given (paper Eqs. 61-70 and the exact lexicographic allocator).
#[pyfunction]
#[pyo3(signature = (tau, thrusters, method, weights=None, priority=None, lo=None, hi=None))]
#[allow(clippy::too_many_arguments)]
fn allocate<'py>(
    py: Python<'py>,
    tau: Vec<f64>,
    thrusters: Vec<spec::ModelSpec>,
    method: &str,
    weights: Option<Vec<f64>>,
    priority: Option<Vec<f64>>,
    lo: Option<Vec<f64>>,
    hi: Option<Vec<f64>>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let tau = vector3("tau", &tau)?;
    let lay = spec::layout(&thrusters)?;
    let priority = priority.map(|q| fixed::<3>("priority", &q)).transpose()?;
    let alloc =
        AllocationSpec::new(&lay, spec::method(method)?, weights.as_deref(), priority).map_err(to_py)?;
    let n = lay.len();
    let bound = |given: Option<Vec<f64>>, default: &dyn Fn(usize) -> f64| -> PyResult<Vec<f64>> {
        match given {
            None => Ok((0..n).map(default).collect()),
            Some(v) if v.len() == n && v.iter().all(|x| x.is_finite()) => Ok(v),
            Some(v) => Err(to_py(hauv_core::HauvError::Shape {
                name: "bounds",
                expected: "(N,) finite values, one per thruster",
                got: format!("{} values", v.len()),
            })),
        }
    };
    let th = lay.thrusters();
    let lo = bound(lo, &|i| -th[i].reverse_max)?;
    let hi = bound(hi, &|i| th[i].forward_max)?;
    if let Some(i) = (0..n).find(|&i| lo[i] > hi[i]) {
        return Err(to_py(hauv_core::HauvError::Parameter {
            name: "bounds",
            value: format!("lo = {} > hi = {} for thruster {i}", lo[i], hi[i]),
            allowed: "lo <= hi for every thruster",
        }));
    }
    Ok(PyArray1::from_slice(py, &allocate_in(&alloc, &tau, &lo, &hi)))
}

/// U for `tau` within `[lo, hi]` (each of the spec's length, lo <= hi), by the spec's method.
fn allocate_in(alloc: &AllocationSpec, tau: &Vector3<f64>, lo: &[f64], hi: &[f64]) -> Vec<f64> {
    let n = alloc.len();
    hauv_core::with_thruster_slots!(n, N => {
        let a = alloc.for_n::<N>();
        // The slots beyond the layout are boxed at 0, as in the kernel.
        let slot = |v: &[f64]| SVector::<f64, N>::from_fn(|i, _| v.get(i).copied().unwrap_or(0.0));
        a.allocate(tau, &slot(lo), &slot(hi), alloc.method).iter().take(n).copied().collect()
    })
}

/// One layout's allocation by one method with unit weights and priorities, built once (T,
/// T^+, the exact allocator's structure, the limits) for `hauv.allocate`'s fast path.
#[pyclass(module = "hauv._hauv", frozen)]
struct Allocator {
    spec: AllocationSpec,
    lo: Vec<f64>,
    hi: Vec<f64>,
}

#[pymethods]
impl Allocator {
    #[new]
    fn new(thrusters: Vec<spec::ModelSpec>, method: &str) -> PyResult<Self> {
        let lay = spec::layout(&thrusters)?;
        let spec = AllocationSpec::new(&lay, spec::method(method)?, None, None).map_err(to_py)?;
        let th = lay.thrusters();
        Ok(Self {
            spec,
            lo: th.iter().map(|t| -t.reverse_max).collect(),
            hi: th.iter().map(|t| t.forward_max).collect(),
        })
    }

    /// U for `tau` (3,) within the thrusters' limits, or within `[lo, hi]` (N,) each, all
    /// numpy float64 arrays read in place. `None` unless every argument is such an array
    /// and passes the checks of the checked path (`hauv.allocate`): finite values, the
    /// right lengths, lo <= hi. The Python caller then takes its checked path, which
    /// answers or raises exactly as before.
    #[pyo3(signature = (tau, lo=None, hi=None))]
    fn allocate_fast<'py>(
        &self,
        py: Python<'py>,
        tau: &Bound<'py, PyAny>,
        lo: Option<&Bound<'py, PyAny>>,
        hi: Option<&Bound<'py, PyAny>>,
    ) -> Option<Bound<'py, PyArray1<f64>>> {
        let tau: Vector3<f64> = finite_array::<3>(tau)?.into();
        let u = match (lo, hi) {
            (None, None) => allocate_in(&self.spec, &tau, &self.lo, &self.hi),
            (Some(lo), Some(hi)) => {
                let (l, h) = (finite_vec(lo, self.spec.len())?, finite_vec(hi, self.spec.len())?);
                if l.iter().zip(&h).any(|(l, h)| l > h) {
                    return None;
                }
                allocate_in(&self.spec, &tau, &l, &h)
            }
            _ => return None,
        };
        Some(PyArray1::from_slice(py, &u))
    }
}

/// Refuses a kept trajectory beyond this: the interpreter would abort on the allocation.
const MAX_TRAJECTORY_BYTES: usize = 4 << 30;

/// A trajectory that also stops the run when a Python signal handler raises (Ctrl-C).
struct Interruptible {
    traj: Trajectory,
    error: Option<PyErr>,
}

impl hauv_core::simulation::Observer for Interruptible {
    fn start(&mut self, state: &hauv_core::nalgebra::Vector6<f64>) {
        self.traj.start(state);
    }
    fn step(&mut self, rec: &hauv_core::simulation::StepRecord<'_>) {
        self.traj.step(rec);
    }
    fn keep_going(&mut self) -> bool {
        self.error = Python::attach(|py| py.check_signals().err());
        self.error.is_none()
    }
}

/// One closed-loop run of `spec` (a dict built by `hauv.simulate`) with run seed `seed`.
/// Returns a dict of numpy arrays, the metrics, the factors and the divergence flag.
#[pyfunction]
fn simulate<'py>(py: Python<'py>, spec: spec::RunSpec, seed: u64) -> PyResult<Bound<'py, PyDict>> {
    let cl: ClosedLoop = spec::closed_loop(&spec)?;
    let (steps, n_thr) = (cl.scenario.steps(), cl.scenario.thrusters.len());
    match Trajectory::bytes_for(steps, n_thr, cl.estimation.is_some()) {
        Some(b) if b <= MAX_TRAJECTORY_BYTES => {}
        _ => {
            return Err(to_py(hauv_core::HauvError::Parameter {
                name: "duration",
                value: format!("{} s at dt = {} s ({steps} steps)", cl.scenario.duration, cl.scenario.dt),
                allowed: "a simulated run keeps its whole trajectory: at most 4 GiB, about 25 million steps \
                          (use hauv.monte_carlo, which keeps only metrics, for longer runs)",
            }))
        }
    }
    // The run releases the GIL and, at each of the kernel's polls, takes it back for a
    // moment to let Python handle Ctrl-C (this is the main thread, where signals are run).
    let (summary, watched) = py.detach(|| {
        let mut watched = Interruptible { traj: Trajectory::with_capacity(steps, n_thr), error: None };
        let summary = cl.run(seed, &mut watched);
        (summary, watched)
    });
    if let Some(e) = watched.error.or_else(|| spec.take_interrupt()) {
        return Err(e);
    }
    let traj = watched.traj;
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
    out.set_item("thrust", rows(traj.thrust, n_thr)?)?;
    out.set_item("thrust_actual", rows(traj.thrust_actual, n_thr)?)?;
    out.set_item("current", rows(traj.current, 2)?)?;
    if cl.estimation.is_some() {
        out.set_item("estimate", rows(traj.seen, 6)?)?;
        out.set_item("measurement", rows(traj.measured, hauv_core::sensors::MEASURED)?)?;
        out.set_item("nees", Array1::from_vec(traj.nees).into_pyarray(py))?;
    }
    out.set_item("factors", Array1::from_vec(summary.factors.to_vec()).into_pyarray(py))?;
    out.set_item("diverged", summary.diverged)?;
    out.set_item("law_failure", summary.law_failure.map(|f| (f.step, f.message.to_string())))?;
    out.set_item("samples", n)?;
    let metrics = PyDict::new(py);
    for (name, v) in METRIC_NAMES.iter().zip(summary.metrics.to_array()) {
        metrics.set_item(*name, v)?;
    }
    out.set_item("metrics", metrics)?;
    // Only a loop with curves has energy: (3 + 3 per thruster,) in Energy::to_array's order.
    if let Some(e) = &summary.energy {
        out.set_item("energy", Array1::from_vec(e.to_array()).into_pyarray(py))?;
    }
    if let Some(e) = &summary.estimation {
        out.set_item("estimation", Array1::from_vec(e.to_array().to_vec()).into_pyarray(py))?;
    }
    // Only a loop with failures has the unallocated wrench: (3,), WRENCH_METRIC_NAMES' order.
    if let Some(u) = &summary.unallocated {
        out.set_item("unallocated", Array1::from_vec(u.to_array().to_vec()).into_pyarray(py))?;
    }
    // And when each failure became known (NaN: never), in the scenario's order.
    if let Some(k) = &summary.known_at {
        let known: Vec<f64> = k.iter().map(|t| t.unwrap_or(f64::NAN)).collect();
        out.set_item("known_at", Array1::from_vec(known).into_pyarray(py))?;
    }
    Ok(out)
}

/// A sweep's per-run results, one column each, filled as its chunks finish.
struct SweepColumns {
    /// Index of the first run (for the failures' run numbers).
    start: u64,
    metrics: Vec<f64>,
    factors: Vec<f64>,
    diverged: Vec<bool>,
    failed: Vec<bool>,
    /// (run index, control step, message) of each run whose law failed.
    failures: Vec<(u64, usize, String)>,
    fault_thruster: Vec<i64>,
    fault_at: Vec<f64>,
    /// The rest of each run's drawn failure, when the loop has a random fault (else empty
    /// and left out): its kind (index in `FaultKind`'s order), value, delay (NaN: none) and
    /// the time from which the allocator knew it (NaN: never).
    fault_kind: Vec<i64>,
    fault_value: Vec<f64>,
    fault_known_after: Vec<f64>,
    fault_known_at: Vec<f64>,
    /// Each run's `Energy::to_array`, when the loop has curves (empty otherwise, and then
    /// left out of the dict: a plain sweep's columns are what they were).
    energy: Vec<f64>,
    /// Each run's `EstimationMetrics::to_array`, when the loop has sensors (as `energy`).
    estimation: Vec<f64>,
    /// Each run's `Unallocated::to_array`, when the loop has failures (else empty and left
    /// out, as `energy`).
    unallocated: Vec<f64>,
}

impl SweepColumns {
    fn with_capacity(count: usize, start: u64) -> Self {
        Self {
            start,
            metrics: Vec::with_capacity(count * METRIC_NAMES.len()),
            factors: Vec::with_capacity(count * hauv_core::N_FACTORS),
            diverged: Vec::with_capacity(count),
            failed: Vec::with_capacity(count),
            failures: Vec::new(),
            fault_thruster: Vec::with_capacity(count),
            fault_at: Vec::with_capacity(count),
            fault_kind: Vec::new(),
            fault_value: Vec::new(),
            fault_known_after: Vec::new(),
            fault_known_at: Vec::new(),
            energy: Vec::new(),
            estimation: Vec::new(),
            unallocated: Vec::new(),
        }
    }

    fn push(&mut self, s: &hauv_core::simulation::RunSummary) {
        let index = self.start + self.diverged.len() as u64;
        self.metrics.extend_from_slice(&s.metrics.to_array());
        self.factors.extend_from_slice(&s.factors);
        self.diverged.push(s.diverged);
        self.failed.push(s.law_failure.is_some());
        if let Some(f) = &s.law_failure {
            self.failures.push((index, f.step, f.message.to_string()));
        }
        self.fault_thruster.push(s.random_fault.map_or(-1, |f| f.thruster as i64));
        self.fault_at.push(s.random_fault.map_or(f64::NAN, |f| f.at));
        if let Some(f) = s.random_fault {
            self.fault_kind.push(f.kind as i64);
            self.fault_value.push(f.value);
            self.fault_known_after.push(f.known_after.filter(|_| f.detector.is_none()).unwrap_or(f64::NAN));
            // The drawn failure comes after the scenario's.
            let known = s.known_at.as_ref().and_then(|k| k.last().copied().flatten());
            self.fault_known_at.push(known.unwrap_or(f64::NAN));
        }
        if let Some(e) = &s.energy {
            self.energy.extend(e.to_array());
        }
        if let Some(e) = &s.estimation {
            self.estimation.extend(e.to_array());
        }
        if let Some(u) = &s.unallocated {
            self.unallocated.extend(u.to_array());
        }
    }

    /// The columns as numpy arrays (moved, not copied) in a dict.
    fn into_dict(self, py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
        let runs = self.diverged.len();
        let shape_error = |e: numpy::ndarray::ShapeError| pyo3::exceptions::PyRuntimeError::new_err(e.to_string());
        let out = PyDict::new(py);
        let metrics = Array2::from_shape_vec((runs, METRIC_NAMES.len()), self.metrics).map_err(shape_error)?;
        let factors = Array2::from_shape_vec((runs, hauv_core::N_FACTORS), self.factors).map_err(shape_error)?;
        out.set_item("metrics", metrics.into_pyarray(py))?;
        out.set_item("factors", factors.into_pyarray(py))?;
        out.set_item("diverged", Array1::from_vec(self.diverged).into_pyarray(py))?;
        out.set_item("failed", Array1::from_vec(self.failed).into_pyarray(py))?;
        out.set_item("failures", self.failures)?;
        out.set_item("fault_thruster", Array1::from_vec(self.fault_thruster).into_pyarray(py))?;
        out.set_item("fault_at", Array1::from_vec(self.fault_at).into_pyarray(py))?;
        if !self.fault_kind.is_empty() {
            out.set_item("fault_kind", Array1::from_vec(self.fault_kind).into_pyarray(py))?;
            out.set_item("fault_value", Array1::from_vec(self.fault_value).into_pyarray(py))?;
            out.set_item("fault_known_after", Array1::from_vec(self.fault_known_after).into_pyarray(py))?;
            out.set_item("fault_known_at", Array1::from_vec(self.fault_known_at).into_pyarray(py))?;
        }
        if !self.energy.is_empty() {
            let width = self.energy.len() / runs.max(1);
            let energy = Array2::from_shape_vec((runs, width), self.energy).map_err(shape_error)?;
            out.set_item("energy", energy.into_pyarray(py))?;
        }
        if !self.estimation.is_empty() {
            let width = hauv_core::ESTIMATION_METRIC_NAMES.len();
            let estimation = Array2::from_shape_vec((runs, width), self.estimation).map_err(shape_error)?;
            out.set_item("estimation", estimation.into_pyarray(py))?;
        }
        if !self.unallocated.is_empty() {
            let width = hauv_core::WRENCH_METRIC_NAMES.len();
            let unallocated = Array2::from_shape_vec((runs, width), self.unallocated).map_err(shape_error)?;
            out.set_item("unallocated", unallocated.into_pyarray(py))?;
        }
        Ok(out)
    }
}

/// A design's rows for `count` runs: the factors (count, 13), each finite and > 0, and the
/// current's models, each the scenario's current about a row of `current` (count, 2: mean
/// speed m/s, direction deg), as `dataclasses.replace(current, speed=..., direction_deg=...)`
/// makes it.
fn design_rows<'a>(
    spec: &spec::RunSpec,
    count: usize,
    factors: Option<&'a PyReadonlyArray2<'_, f64>>,
    current: Option<&PyReadonlyArray2<'_, f64>>,
) -> PyResult<(Option<&'a [[f64; hauv_core::N_FACTORS]]>, Option<Vec<hauv_core::CurrentModel>>)> {
    use hauv_core::describe::Value;
    let shaped = |name: &'static str, a: &PyReadonlyArray2<'_, f64>, cols: usize| {
        if a.shape() != [count, cols] {
            return Err(to_py(hauv_core::HauvError::Shape {
                name,
                expected: if cols == 2 { "(runs, 2)" } else { "(runs, 13)" },
                got: format!("{:?}", a.shape()),
            }));
        }
        Ok(())
    };
    let rows = match factors {
        None => None,
        Some(a) => {
            shaped("factors", a, hauv_core::N_FACTORS)?;
            let (rows, _) = a.as_slice()?.as_chunks::<{ hauv_core::N_FACTORS }>();
            if let Some((i, x)) = rows.iter().enumerate().find_map(|(i, r)| r.iter().find(|x| !(x.is_finite() && **x > 0.0)).map(|x| (i, *x))) {
                return Err(to_py(hauv_core::HauvError::Parameter {
                    name: "factors",
                    value: format!("{x} in row {i}"),
                    allowed: "every factor must be finite and > 0 (a multiplier of the nominal parameter)",
                }));
            }
            Some(rows)
        }
    };
    let models = match current {
        None => None,
        Some(a) => {
            shaped("current_factors", a, 2)?;
            if spec.scenario.current_is_measured() {
                return Err(to_py(hauv_core::HauvError::Parameter {
                    name: "current_factors",
                    value: "given with a measured current".into(),
                    allowed: "a mean speed and direction per run need the scenario's current to be a hauv.Current (Gauss-Markov)",
                }));
            }
            let (pairs, _) = a.as_slice()?.as_chunks::<2>();
            let models = pairs
                .iter()
                .enumerate()
                .map(|(i, &[v, d])| {
                    spec.scenario.current.build_with(&[("speed", Value::Real(v)), ("direction_deg", Value::Real(d))]).map_err(|e| {
                        errors::to_py_in(&format!("current_factors row {i} (speed {v} m/s, direction {d} deg): "), e)
                    })
                })
                .collect::<PyResult<Vec<_>>>()?;
            Some(models)
        }
    };
    Ok((rows, models))
}

/// Runs `start .. start + count` of a Monte Carlo sweep of `spec` seeded with `seed` on
/// `threads` threads (0: every core), in chunks between which Ctrl-C is checked and
/// `progress(runs_done)` is called. `keep_every > 0` also returns every keep_every-th state
/// of each run as a (count, samples, 6) array. `factors` (count, 13) and `current` (count,
/// 2: mean speed m/s, direction deg) give the runs' draws of a design instead, and
/// `run_seeds` (count,) the runs' own seeds in place of those derived from (seed, index).
#[pyfunction]
#[pyo3(signature = (spec, seed, start, count, threads=0, keep_every=0, progress=None, factors=None, current=None, run_seeds=None))]
#[allow(clippy::too_many_arguments)]
fn monte_carlo<'py>(
    py: Python<'py>,
    spec: spec::RunSpec,
    seed: u64,
    start: u64,
    count: usize,
    threads: usize,
    keep_every: usize,
    progress: Option<Bound<'py, PyAny>>,
    factors: Option<PyReadonlyArray2<'py, f64>>,
    current: Option<PyReadonlyArray2<'py, f64>>,
    run_seeds: Option<numpy::PyReadonlyArray1<'py, u64>>,
) -> PyResult<Bound<'py, PyDict>> {
    use hauv_core::montecarlo::{sweep_decimated, sweep_designed};
    use hauv_core::simulation::{Design, Runs};
    let cl: ClosedLoop = spec::closed_loop(&spec)?;
    let (factor_rows, models) = design_rows(&spec, count, factors.as_ref(), current.as_ref())?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
    let seeds = match &run_seeds {
        None => hauv_core::montecarlo::run_seeds(seed, start, count),
        Some(given) if given.len() == count => given.as_array().to_vec(),
        Some(given) => {
            return Err(to_py(hauv_core::HauvError::Shape {
                name: "run_seeds",
                expected: "one seed per run",
                got: format!("{} seeds for {count} runs", given.len()),
            }))
        }
    };
    let steps = cl.scenario.steps();
    // About two million vehicle-steps per thread per chunk: a fraction of a second, so
    // Ctrl-C and the progress bar answer quickly, yet long enough to amortise the hand-off.
    let per_chunk = (pool.current_num_threads() * (2_000_000 / steps).max(1)).min(4096);
    let samples = steps.checked_div(keep_every).map_or(0, |s| s + 1);
    let mut columns = SweepColumns::with_capacity(count, start);
    let mut kept: Vec<f64> = Vec::with_capacity(count * samples * 6);
    let runs = Runs::designed(&seeds, Design { factors: factor_rows, current: models.as_deref() }).map_err(to_py)?;
    for chunk in runs.chunks(per_chunk) {
        if keep_every > 0 {
            let out = py.detach(|| pool.install(|| sweep_decimated(&cl, chunk, keep_every)));
            for (s, states) in out {
                columns.push(&s);
                kept.extend_from_slice(&states);
            }
        } else {
            // Each chunk's summaries go into the columns and are dropped: a sweep holds its
            // results once, about 200 bytes a run, never a second copy as summaries.
            for s in py.detach(|| pool.install(|| sweep_designed(&cl, chunk))) {
                columns.push(&s);
            }
        }
        if let Some(e) = spec.take_interrupt() {
            return Err(e);
        }
        py.check_signals()?;
        if let Some(cb) = &progress {
            cb.call1((columns.diverged.len(),))?;
        }
    }
    let out = columns.into_dict(py)?;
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

/// Validates a scenario spec (raises the error a run would raise).
#[pyfunction]
fn check_scenario(spec: spec::ScenarioSpec) -> PyResult<()> {
    let scenario = spec::scenario(&spec)?;
    if let Some(m) = spec::measured(&spec)? {
        m.check_lasts(scenario.dt, scenario.steps()).map_err(to_py)?;
    }
    spec.estimation(scenario.dt)?;
    Ok(())
}

/// Validates a measured current's samples (float64 arrays: times s, V_x and V_y m/s),
/// naming what is wrong.
#[pyfunction]
fn check_measured_current(
    times: numpy::PyReadonlyArray1<'_, f64>,
    vx: numpy::PyReadonlyArray1<'_, f64>,
    vy: numpy::PyReadonlyArray1<'_, f64>,
) -> PyResult<()> {
    spec::measured_current(times.as_slice()?, vx.as_slice()?, vy.as_slice()?).map(|_| ())
}

/// Validates a current; its speed bounds (m/s) and direction bounds (deg), given or
/// following the mean.
#[pyfunction]
#[allow(clippy::type_complexity)]
fn check_current(spec: spec::ModelSpec) -> PyResult<((f64, f64), (f64, f64))> {
    let v = spec.values(<hauv_core::CurrentModel as Described>::INFO)?;
    hauv_core::CurrentModel::from_values(&v).map_err(to_py)?;
    Ok(hauv_core::CurrentModel::ranges(&v))
}

/// The number of steps of a run of `duration` at `dt` (the core's one rule).
#[pyfunction]
fn steps(duration: f64, dt: f64) -> usize {
    hauv_core::scenario::steps(duration, dt)
}

/// A model's description (`hauv_core::describe::ModelInfo`) as plain data: the one
/// definition Python builds its classes, scenario files' tables and options from.
fn describe<'py>(py: Python<'py>, info: &ModelInfo) -> PyResult<Bound<'py, PyDict>> {
    use hauv_core::describe::Kind;
    let d = PyDict::new(py);
    d.set_item("kind", info.kind)?;
    d.set_item("name", info.name)?;
    d.set_item("short", info.short)?;
    d.set_item("doc", info.doc)?;
    let params = info
        .params
        .iter()
        .map(|p| {
            let q = PyDict::new(py);
            q.set_item("name", p.name)?;
            q.set_item("unit", p.unit)?;
            q.set_item("doc", p.doc)?;
            q.set_item("option", p.option)?;
            q.set_item("allowed", p.allowed)?;
            let (kind, bounds) = match p.kind {
                Kind::Axes { default, bounds } => {
                    q.set_item("default", default.to_vec())?;
                    ("axes", Some(bounds))
                }
                Kind::Flag { default } => {
                    q.set_item("default", default)?;
                    ("flag", None)
                }
                // A required number has no "default" key.
                Kind::Real { default, bounds } => {
                    if let Some(x) = default {
                        q.set_item("default", x)?;
                    }
                    ("real", Some(bounds))
                }
                Kind::OptionalReal { bounds } => {
                    q.set_item("default", py.None())?;
                    ("optional_real", Some(bounds))
                }
                Kind::OptionalRange { bounds } => {
                    q.set_item("default", py.None())?;
                    ("optional_range", Some(bounds))
                }
            };
            q.set_item("kind", kind)?;
            if let Some(b) = bounds {
                q.set_item("bounds", (b.lo, b.lo_open, b.hi))?;
            }
            Ok(q)
        })
        .collect::<PyResult<Vec<_>>>()?;
    d.set_item("params", params)?;
    Ok(d)
}

/// Every built-in law's description, and whether it has a Lyapunov function.
fn laws(py: Python<'_>) -> PyResult<Vec<Bound<'_, PyDict>>> {
    ControllerSpec::LAWS
        .iter()
        .map(|info| {
            let d = describe(py, info)?;
            d.set_item(
                "lyapunov",
                ControllerSpec::build(info.kind, |_| None).map_err(to_py)?.has_lyapunov(),
            )?;
            Ok(d)
        })
        .collect()
}

#[pymodule]
fn _hauv(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Plant>()?;
    m.add_class::<plant::PlantCore>()?;
    m.add_class::<ControlLaw>()?;
    m.add_class::<Allocator>()?;
    m.add_class::<laws::BatchedLaw>()?;
    m.add_function(wrap_pyfunction!(thruster_matrix, m)?)?;
    m.add_function(wrap_pyfunction!(allocate, m)?)?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(check_scenario, m)?)?;
    m.add_function(wrap_pyfunction!(monte_carlo, m)?)?;
    m.add_function(wrap_pyfunction!(run_seed, m)?)?;
    m.add_function(wrap_pyfunction!(check_current, m)?)?;
    m.add_function(wrap_pyfunction!(check_measured_current, m)?)?;
    m.add_function(wrap_pyfunction!(steps, m)?)?;
    m.add_function(wrap_pyfunction!(symmetric_layout, m)?)?;
    m.add_function(wrap_pyfunction!(check_fault, m)?)?;
    m.add_function(wrap_pyfunction!(check_thruster, m)?)?;
    m.add_function(wrap_pyfunction!(check_random_fault, m)?)?;
    m.add("FACTOR_NAMES", hauv_core::FACTOR_NAMES.to_vec())?;
    m.add("METRIC_NAMES", METRIC_NAMES.to_vec())?;
    m.add("ENERGY_METRIC_NAMES", hauv_core::ENERGY_METRIC_NAMES.to_vec())?;
    m.add("ESTIMATION_METRIC_NAMES", hauv_core::ESTIMATION_METRIC_NAMES.to_vec())?;
    m.add("WRENCH_METRIC_NAMES", hauv_core::WRENCH_METRIC_NAMES.to_vec())?;
    m.add("PARAM_NAMES", hauv_core::params::PARAM_NAMES.to_vec())?;
    m.add("SATURATED_RTOL", hauv_core::control::SATURATED_RTOL)?;
    m.add("LAWS", laws(m.py())?)?;
    m.add("CURRENT", describe(m.py(), <hauv_core::CurrentModel as Described>::INFO)?)?;
    m.add("THRUSTER", describe(m.py(), <hauv_core::Thruster as Described>::INFO)?)?;
    m.add("VEHICLE", describe(m.py(), <hauv_core::VehicleParams as Described>::INFO)?)?;
    m.add("SYMMETRIC_LAYOUT", describe(m.py(), <hauv_core::SymmetricLayout as Described>::INFO)?)?;
    errors::register(m)?;
    Ok(())
}
