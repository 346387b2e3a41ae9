//! Station-keeping control laws. Each law is a type implementing [`Controller`]; a new law
//! is a new file here.

pub mod pd;
pub mod smc;

pub use pd::Pd;
pub use smc::SlidingMode;

use crate::kinematics::{rotation, wrap_angle};
use nalgebra::{Matrix3, Vector2, Vector3, Vector6};

/// A control law: the commanded body-frame force `tau` for a state, a constant target
/// `eta_d = [x_d, y_d, psi_d]` and the measured earth-fixed current.
pub trait Controller {
    fn force(&self, state: &Vector6<f64>, target: &Vector3<f64>, vc_ef: &Vector2<f64>)
        -> Vector3<f64>;
}

/// Tracking error for a constant target (paper Eqs. 37-38): `e = eta_d - eta` with the
/// heading wrapped, and `e_dot = -R(psi) nu` since `eta_d_dot = 0`. Also returns
/// `R(psi)`, which every law needs again.
#[inline]
pub fn tracking_error(state: &Vector6<f64>, target: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>, Matrix3<f64>) {
    let e = Vector3::new(
        target.x - state[0],
        target.y - state[1],
        wrap_angle(target.z - state[2]),
    );
    let nu = Vector3::new(state[3], state[4], state[5]);
    let rot = rotation(state[2]);
    (e, -(rot * nu), rot)
}

/// One of the laws this crate ships, chosen at run time and dispatched once per run so the
/// step loop is monomorphised. The SMC variant carries its nominal model and is larger;
/// specs are built once per run, so the size difference costs nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ControllerSpec {
    SlidingMode(SlidingMode),
    Pd(Pd),
}

impl Controller for ControllerSpec {
    #[inline]
    fn force(&self, state: &Vector6<f64>, target: &Vector3<f64>, vc_ef: &Vector2<f64>) -> Vector3<f64> {
        match self {
            Self::SlidingMode(c) => c.force(state, target, vc_ef),
            Self::Pd(c) => c.force(state, target, vc_ef),
        }
    }
}
