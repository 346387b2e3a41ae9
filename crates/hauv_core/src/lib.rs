//! # hauv_core
//!
//! Station keeping of a hovering over-actuated AUV in the horizontal plane: the 3-DOF
//! plant with ocean current, any layout of 3 to 8 thrusters with their limits, lag and
//! failures, exact constrained allocation, sliding-mode and PD control, and the closed-loop
//! runner. Pure Rust; the Python bindings live in `hauv_py`. The equations are written out
//! in the repository's `docs/model.md`, which fixes one reading of the paper.

#![cfg_attr(test, allow(clippy::unwrap_used, clippy::expect_used))]

pub mod allocation;
pub mod control;
pub mod current;
pub mod describe;
pub mod dynamics;
pub mod energy;
pub mod error;
pub mod estimation;
pub mod faults;
pub mod integrator;
pub mod kinematics;
pub mod lanes;
pub mod measured;
pub mod metrics;
pub mod montecarlo;
pub mod normals;
pub mod params;
pub mod plant;
pub mod scenario;
pub mod seeds;
pub mod sensors;
pub mod simulation;
pub mod task;
pub mod thruster_dynamics;
pub mod thrusters;

pub use allocation::{AllocationMethod, AllocationSpec, Allocator};
pub use control::{BuiltinLaw, Controller, ControllerSpec, Pd, SlidingMode, SuperTwisting};
pub use current::{CurrentModel, GaussMarkov};
pub use describe::{Described, ModelInfo};
pub use dynamics::Vehicle;
pub use energy::{Energy, PowerCurve, PowerCurves, ENERGY_METRIC_NAMES};
pub use error::{HauvError, Result};
pub use estimation::{Estimation, EstimationMetrics, EstimatorSpec, ESTIMATION_METRIC_NAMES};
pub use sensors::{Channel, Quantity, Sensors};
pub use faults::{FaultKind, Faults, RandomFault, ResidualDetector, ThrusterFault};
pub use measured::MeasuredCurrent;
pub use metrics::{Metrics, Unallocated, METRIC_NAMES, WRENCH_METRIC_NAMES};
pub use nalgebra;
pub use params::{VehicleParams, FACTOR_NAMES, N_FACTORS};
pub use plant::PlantRunner;
pub use scenario::Scenario;
pub use simulation::{BatchLaw, BatchLawFactory, ClosedLoop, Design, Law, LawFailure, Observer, RunSummary, Runs, Trajectory};
pub use thrusters::{SymmetricLayout, Thruster, ThrusterLayout, MAX_THRUSTERS};
