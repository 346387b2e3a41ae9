//! Station-keeping control laws. Each law is a type implementing [`Controller`]; a new law
//! is a new file here.

pub mod pd;
pub mod smc;

pub use pd::Pd;
pub use smc::SlidingMode;

use crate::dynamics::Plant;
use crate::kinematics::{wrap_angle, Heading};
use crate::lanes::Real;
use nalgebra::{Vector2, Vector3, Vector6};

/// A control law: the commanded body-frame force `tau` for a state, a constant target
/// `eta_d = [x_d, y_d, psi_d]` and the measured earth-frame current, evaluated on the
/// controller's nominal model `model` (the plant the law believes in, not the true one).
pub trait Controller {
    /// Generic over the lane type so one law serves one vehicle or a pack of them.
    fn force<T: Real>(
        &self,
        model: &Plant<T>,
        state: &Vector6<T>,
        target: &Vector3<T>,
        vc_ef: &Vector2<T>,
    ) -> Vector3<T>;
}

/// Tracking error for a constant target (paper Eqs. 37-38): `e = eta_d - eta` with the
/// heading wrapped, and `e_dot = -R(psi) nu` since `eta_d_dot = 0`. Also returns
/// the heading's rotation, which every law needs again.
#[inline(always)]
pub fn tracking_error<T: Real>(
    state: &Vector6<T>,
    target: &Vector3<T>,
) -> (Vector3<T>, Vector3<T>, Heading<T>) {
    let e = Vector3::new(target.x - state[0], target.y - state[1], wrap_angle(target.z - state[2]));
    let nu = Vector3::new(state[3], state[4], state[5]);
    let heading = Heading::of(state[2]);
    (e, -heading.to_earth(&nu), heading)
}

/// One of the laws this crate ships, chosen at run time and dispatched once per run so the
/// step loop is monomorphised.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ControllerSpec {
    SlidingMode(SlidingMode),
    Pd(Pd),
}

impl Controller for ControllerSpec {
    #[inline(always)]
    fn force<T: Real>(
        &self,
        model: &Plant<T>,
        state: &Vector6<T>,
        target: &Vector3<T>,
        vc_ef: &Vector2<T>,
    ) -> Vector3<T> {
        match self {
            Self::SlidingMode(c) => c.force(model, state, target, vc_ef),
            Self::Pd(c) => c.force(model, state, target, vc_ef),
        }
    }
}
