//! Station-keeping control laws. Each law is a type implementing [`Controller`] and
//! [`BuiltinLaw`] in a file of its own, registered once in `builtin_laws!` below.

pub mod law;
pub mod pd;
pub mod smc;
pub mod super_twisting;

pub use law::{BuiltinLaw, Described, LawInfo, Param, Value, Values};
pub use pd::Pd;
pub use smc::SlidingMode;
pub use super_twisting::SuperTwisting;

use crate::dynamics::{Plant, Vehicle};
use crate::error::{HauvError, Result};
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

    /// The memory after one control step at `state`, held where `hold` (the step's force
    /// was beyond the thrusters: conditional integration, so an integral cannot wind up).
    #[inline(always)]
    fn advance<T: Real>(
        &self,
        memory: &Self::State<T>,
        _state: &Vector6<T>,
        _target: &Vector3<T>,
        _dt: f64,
        _hold: T::SimdBool,
    ) -> Self::State<T> {
        *memory
    }

    /// Called once per control step, after allocation. By default `advance` held on the
    /// steps the allocator could not deliver.
    #[inline(always)]
    fn update<T: Real, const N: usize>(&self, memory: &mut Self::State<T>, step: &ControlStep<'_, T, N>) {
        *memory = self.advance(memory, step.state, step.target, step.dt, step.saturated());
    }

    /// Whether the law keeps memory a caller's loop passes as three numbers (`integral`).
    const MEMORY: bool = false;

    /// A caller's loop keeps a law's memory as three numbers (`integral` in Python): the
    /// memory they stand for. Memoryless laws ignore them.
    fn memory_from(&self, _integral: &Vector3<f64>) -> Self::State<f64> {
        self.init()
    }

    /// The three numbers of `memory_from`.
    fn memory_to(&self, _memory: &Self::State<f64>) -> Vector3<f64> {
        Vector3::zeros()
    }

    /// The law's Lyapunov function on `model`'s M, if it has one a user can follow.
    fn lyapunov(
        &self,
        _model: &Vehicle,
        _memory: &Self::State<f64>,
        _state: &Vector6<f64>,
        _target: &Vector3<f64>,
    ) -> Option<f64> {
        None
    }

    /// Its rate along the true `plant`'s motion under this law's force on `model`.
    fn lyapunov_rate(
        &self,
        _model: &Vehicle,
        _plant: &Vehicle,
        _memory: &Self::State<f64>,
        _state: &Vector6<f64>,
        _target: &Vector3<f64>,
        _vc_ef: &Vector2<f64>,
    ) -> Option<f64> {
        None
    }
}

/// Relative mismatch between the allocated and the commanded force beyond which a step
/// counts as saturated and a law's integral holds (anti-windup).
pub const SATURATED_RTOL: f64 = 1e-6;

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

    /// Whether the thrusters were asked for less than commanded, beyond `SATURATED_RTOL`
    /// relative to the command, on any axis.
    #[inline(always)]
    pub fn saturated(&self) -> T::SimdBool {
        let (cmd, miss) = (self.commanded, self.allocated() - self.commanded);
        let tol = |i: usize| T::splat(SATURATED_RTOL) * (T::one() + cmd[i].simd_abs());
        miss[0].simd_abs().simd_gt(tol(0)) | miss[1].simd_abs().simd_gt(tol(1)) | miss[2].simd_abs().simd_gt(tol(2))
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

/// Registers the laws this crate ships: `ControllerSpec`, the enum that holds one of
/// them, chosen at run time and dispatched once per run so the step loop is
/// monomorphised; `ControllerSpec::LAWS`, their descriptions; and construction by kind.
macro_rules! builtin_laws {
    ($($variant:ident),* $(,)?) => {
        /// One of the laws this crate ships.
        #[derive(Debug, Clone, Copy, PartialEq)]
        pub enum ControllerSpec {
            $($variant($variant)),*
        }

        $(impl From<$variant> for ControllerSpec {
            fn from(law: $variant) -> Self {
                Self::$variant(law)
            }
        })*

        impl ControllerSpec {
            /// Every built-in law's description, in registration order.
            pub const LAWS: &'static [&'static LawInfo] = &[$(<$variant as Described>::INFO),*];

            /// Runs `f` on the law this spec holds.
            #[inline(always)]
            pub fn with<F: WithController>(&self, f: F) -> F::Output {
                match self {
                    $(Self::$variant(c) => f.call(c)),*
                }
            }

            /// The law of kind `kind` (`LawInfo::kind` or `LawInfo::short`) with the values
            /// `given` names, each checked against the law's parameters.
            pub fn build(kind: &str, mut given: impl FnMut(&Param) -> Option<Value>) -> Result<Self> {
                $(
                    let info = <$variant as Described>::INFO;
                    if kind == info.kind || kind == info.short {
                        return Ok(Self::$variant(<$variant as Described>::from_values(&Values::new(info, &mut given)?)?));
                    }
                )*
                Err(HauvError::Choice { name: "controller", value: kind.to_string(), allowed: Self::KINDS })
            }

            /// The description of the law this spec holds.
            pub fn info(&self) -> &'static LawInfo {
                match self {
                    $(Self::$variant(_) => <$variant as Described>::INFO),*
                }
            }
        }
    };
}

builtin_laws!(SlidingMode, Pd, SuperTwisting);

impl ControllerSpec {
    /// What `build` accepts, for its error message (a unit test checks it against `LAWS`).
    const KINDS: &'static str = "\"sliding_mode\" (\"smc\"), \"pd\", \"super_twisting\" (\"sta\")";

    /// The force of a memoryless evaluation (the law's initial state), for a caller's loop.
    pub fn force_once(
        &self,
        model: &Plant<f64>,
        state: &Vector6<f64>,
        target: &Vector3<f64>,
        vc_ef: &Vector2<f64>,
    ) -> Vector3<f64> {
        self.force_with(model, &Vector3::zeros(), state, target, vc_ef)
    }

    /// The force with the law's memory given as the three numbers a caller keeps
    /// (`Controller::memory_from`).
    pub fn force_with(
        &self,
        model: &Plant<f64>,
        integral: &Vector3<f64>,
        state: &Vector6<f64>,
        target: &Vector3<f64>,
        vc_ef: &Vector2<f64>,
    ) -> Vector3<f64> {
        struct Force<'a>(&'a Plant<f64>, &'a Vector3<f64>, &'a Vector6<f64>, &'a Vector3<f64>, &'a Vector2<f64>);
        impl WithController for Force<'_> {
            type Output = Vector3<f64>;
            fn call<C: Controller>(self, law: &C) -> Vector3<f64> {
                law.force(self.0, &law.memory_from(self.1), self.2, self.3, self.4)
            }
        }
        self.with(Force(model, integral, state, target, vc_ef))
    }

    /// The caller's memory after one control step (`Controller::advance`).
    pub fn advance(
        &self,
        integral: &Vector3<f64>,
        state: &Vector6<f64>,
        target: &Vector3<f64>,
        dt: f64,
        hold: bool,
    ) -> Vector3<f64> {
        struct Advance<'a>(&'a Vector3<f64>, &'a Vector6<f64>, &'a Vector3<f64>, f64, bool);
        impl WithController for Advance<'_> {
            type Output = Vector3<f64>;
            fn call<C: Controller>(self, law: &C) -> Vector3<f64> {
                if !C::MEMORY {
                    return *self.0; // nothing to step: the caller's numbers stay as they are
                }
                law.memory_to(&law.advance(&law.memory_from(self.0), self.1, self.2, self.3, self.4))
            }
        }
        self.with(Advance(integral, state, target, dt, hold))
    }

    /// The law's Lyapunov function (`Controller::lyapunov`), `None` if it has none.
    pub fn lyapunov(
        &self,
        model: &Vehicle,
        integral: &Vector3<f64>,
        state: &Vector6<f64>,
        target: &Vector3<f64>,
    ) -> Option<f64> {
        struct Lyapunov<'a>(&'a Vehicle, &'a Vector3<f64>, &'a Vector6<f64>, &'a Vector3<f64>);
        impl WithController for Lyapunov<'_> {
            type Output = Option<f64>;
            fn call<C: Controller>(self, law: &C) -> Option<f64> {
                law.lyapunov(self.0, &law.memory_from(self.1), self.2, self.3)
            }
        }
        self.with(Lyapunov(model, integral, state, target))
    }

    /// Whether the law has a Lyapunov function (`lyapunov` answers `Some`).
    pub fn has_lyapunov(&self) -> bool {
        self.lyapunov(&Vehicle::paper(), &Vector3::zeros(), &Vector6::zeros(), &Vector3::zeros()).is_some()
    }

    /// Its rate on a true plant (`Controller::lyapunov_rate`), `None` if it has none.
    #[allow(clippy::too_many_arguments)]
    pub fn lyapunov_rate(
        &self,
        model: &Vehicle,
        plant: &Vehicle,
        integral: &Vector3<f64>,
        state: &Vector6<f64>,
        target: &Vector3<f64>,
        vc_ef: &Vector2<f64>,
    ) -> Option<f64> {
        struct Rate<'a>(&'a Vehicle, &'a Vehicle, &'a Vector3<f64>, &'a Vector6<f64>, &'a Vector3<f64>, &'a Vector2<f64>);
        impl WithController for Rate<'_> {
            type Output = Option<f64>;
            fn call<C: Controller>(self, law: &C) -> Option<f64> {
                law.lyapunov_rate(self.0, self.1, &law.memory_from(self.2), self.3, self.4, self.5)
            }
        }
        self.with(Rate(model, plant, integral, state, target, vc_ef))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::law::Kind;

    #[test]
    fn every_law_builds_from_its_defaults_under_both_names() {
        for info in ControllerSpec::LAWS {
            for name in [info.kind, info.short] {
                let law = ControllerSpec::build(name, |_| None).unwrap();
                assert_eq!(law.info(), *info);
            }
            assert!(ControllerSpec::KINDS.contains(&format!("{:?}", info.kind)), "{} missing from KINDS", info.kind);
            assert!(ControllerSpec::KINDS.contains(&format!("{:?}", info.short)), "{} missing from KINDS", info.short);
        }
        // A law's kind and short name may coincide ("pd"); no name may belong to two laws.
        let mut owner = std::collections::BTreeMap::new();
        for info in ControllerSpec::LAWS {
            for name in [info.kind, info.short] {
                let first = *owner.entry(name).or_insert(info.kind);
                assert_eq!(first, info.kind, "{name} names both {first} and {}", info.kind);
            }
        }
    }

    #[test]
    fn a_memoryless_law_leaves_the_callers_integral_as_it_is() {
        let z = Vector3::new(1.0, 2.0, 3.0);
        let x = Vector6::new(0.1, -0.2, 0.3, 0.0, 0.0, 0.0);
        let pd = ControllerSpec::build("pd", |_| None).unwrap();
        assert_eq!(pd.advance(&z, &x, &Vector3::zeros(), 0.01, false), z);
        let sta = ControllerSpec::build("sta", |_| None).unwrap();
        assert_ne!(sta.advance(&z, &x, &Vector3::zeros(), 0.01, false), z);
    }

    #[test]
    fn a_value_out_of_its_declared_bounds_is_refused_naming_it() {
        for info in ControllerSpec::LAWS {
            for p in info.params {
                if let Kind::Axes { default, bounds } = p.kind {
                    let mut bad = default;
                    bad[1] = if bounds.lo_open { bounds.lo } else { bounds.lo - 1.0 };
                    let err = ControllerSpec::build(info.kind, |q| (q.name == p.name).then_some(Value::Axes(bad)))
                        .unwrap_err()
                        .to_string();
                    assert!(err.starts_with(p.name), "{}: {err}", info.kind);
                    bad[1] = f64::NAN;
                    assert!(ControllerSpec::build(info.kind, |q| (q.name == p.name).then_some(Value::Axes(bad))).is_err());
                }
            }
        }
        assert!(ControllerSpec::build("lqr", |_| None).unwrap_err().to_string().contains("super_twisting"));
    }
}
