//! Station-keeping control laws. Each law is a type implementing [`Controller`]; a new law
//! is a new file here.

pub mod pd;
pub mod smc;

pub use pd::Pd;
pub use smc::SlidingMode;

use crate::dynamics::Plant;
use crate::kinematics::{wrap_angle, Heading};
use crate::lanes::{mat_vec, Real};
use nalgebra::{SMatrix, SVector, Vector2, Vector3, Vector6};

/// Bounds on gains that keep every commanded force finite for every state the kernel lets
/// a run reach (positions within 1e4 m, speeds within 100 m/s): a larger gain answers with
/// an infinite force, which no thruster can follow and no metric can report.
pub const MAX_GAIN: f64 = 1e9;
/// The same for Lambda (1/s), which enters squared.
pub const MAX_BANDWIDTH: f64 = 1e6;
/// The narrowest boundary layer: s / phi stays finite.
pub const MIN_LAYER: f64 = 1e-9;

/// A control law: the commanded body-frame force `tau` for a state, a constant target
/// `eta_d = [x_d, y_d, psi_d]` and the measured earth-frame current, evaluated on the
/// controller's nominal model `model` (the plant the law believes in, not the true one).
///
/// A law may carry state from step to step (an integral, an observer): `State` lives per
/// run (per SIMD lane in a pack), starts from `init` and is stepped by `update` once per
/// control step, after allocation, with what the step commanded and what the allocator could
/// give. Memoryless laws use `()` and the defaults.
pub trait Controller {
    /// Generic over the lane type so one law serves one vehicle or a pack of them.
    type State<T: Real>: Copy;

    fn init<T: Real>(&self) -> Self::State<T>;

    fn force<T: Real>(
        &self,
        model: &Plant<T>,
        memory: &Self::State<T>,
        state: &Vector6<T>,
        target: &Vector3<T>,
        vc_ef: &Vector2<T>,
    ) -> Vector3<T>;

    #[inline(always)]
    fn update<T: Real, const N: usize>(&self, _memory: &mut Self::State<T>, _step: &ControlStep<'_, T, N>) {}
}

/// What one control step did, for laws that keep state.
#[derive(Debug, Clone, Copy)]
pub struct ControlStep<'a, T, const N: usize> {
    pub state: &'a Vector6<T>,
    pub target: &'a Vector3<T>,
    /// The force the law commanded.
    pub commanded: &'a Vector3<T>,
    /// The allocator's command to each thruster, and the layout's T.
    pub thrust: &'a SVector<T, N>,
    pub t: &'a SMatrix<T, 3, N>,
    pub dt: f64,
}

impl<T: Real, const N: usize> ControlStep<'_, T, N> {
    /// `T U`: the force the thrusters were asked for (it differs from `commanded` when the
    /// command was beyond their limits). Computed on demand: most laws never ask.
    #[inline(always)]
    pub fn allocated(&self) -> Vector3<T> {
        mat_vec(self.t, self.thrust)
    }
}

/// Code generic over the law, run on the law a [`ControllerSpec`] holds (Rust has no
/// generic closures, so this is a trait).
pub trait WithController {
    type Output;
    fn call<C: Controller>(self, law: &C) -> Self::Output;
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

impl ControllerSpec {
    /// Runs `f` on the law this spec holds: the one place a new law is registered.
    #[inline(always)]
    pub fn with<F: WithController>(&self, f: F) -> F::Output {
        match self {
            Self::SlidingMode(c) => f.call(c),
            Self::Pd(c) => f.call(c),
        }
    }

    /// The force of a memoryless evaluation (the law's initial state), for a caller's loop.
    pub fn force_once(
        &self,
        model: &Plant<f64>,
        state: &Vector6<f64>,
        target: &Vector3<f64>,
        vc_ef: &Vector2<f64>,
    ) -> Vector3<f64> {
        struct Once<'a>(&'a Plant<f64>, &'a Vector6<f64>, &'a Vector3<f64>, &'a Vector2<f64>);
        impl WithController for Once<'_> {
            type Output = Vector3<f64>;
            fn call<C: Controller>(self, law: &C) -> Vector3<f64> {
                law.force(self.0, &law.init(), self.1, self.2, self.3)
            }
        }
        self.with(Once(model, state, target, vc_ef))
    }
}
