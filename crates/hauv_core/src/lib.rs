//! # hauv_core
//!
//! Station keeping of a hovering over-actuated AUV in the horizontal plane: the 3-DOF
//! plant with ocean current, four inclined thrusters and their allocation, sliding-mode
//! and PD control, and the closed-loop runner. Pure Rust; the Python bindings live in
//! `hauv_py`. Equations follow `MODEL.md`, which fixes one reading of the paper.

#![cfg_attr(test, allow(clippy::unwrap_used, clippy::expect_used))]

pub mod allocation;
pub mod control;
pub mod current;
pub mod dynamics;
pub mod error;
pub mod integrator;
pub mod kinematics;
pub mod lanes;
pub mod metrics;
pub mod montecarlo;
pub mod params;
pub mod scenario;
pub mod seeds;
pub mod simulation;
pub mod thrusters;

pub use allocation::{AllocationMethod, Allocator};
pub use control::{Controller, ControllerSpec, Pd, SlidingMode};
pub use current::{CurrentModel, GaussMarkov};
pub use dynamics::Vehicle;
pub use error::{HauvError, Result};
pub use metrics::{Metrics, METRIC_NAMES};
pub use nalgebra;
pub use params::{VehicleParams, FACTOR_NAMES, N_FACTORS};
pub use scenario::Scenario;
pub use simulation::{ClosedLoop, Observer, RunSummary, Trajectory};
pub use thrusters::ThrusterLayout;
