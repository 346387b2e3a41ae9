//! The PD baseline (paper Sec. IV-B; docs/model.md §7).

use super::law::{Bounds, Described, LawInfo, Param, Value, Values};
use super::{tracking_error, Controller, MAX_GAIN};
use crate::dynamics::Plant;
use crate::error::Result;
use crate::lanes::{splat_matrix, Real};
use nalgebra::{Vector2, Vector3, Vector6};

/// `tau = R^T (Kp e + Kd e_dot)` with diagonal gains.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pd {
    pub kp: Vector3<f64>,
    pub kd: Vector3<f64>,
}

impl Described for Pd {
    const INFO: &'static LawInfo = &LawInfo {
        kind: "pd",
        name: "PD",
        short: "pd",
        doc: "The PD baseline (paper Sec. IV-B): tau = R^T (Kp e + Kd e_dot).",
        params: &[
            Param::axes(
                "kp",
                [100.0, 100.0, 50.0],
                Bounds::open_closed(0.0, MAX_GAIN),
                "N/m, N/m, N m/rad",
                "the proportional gains Kp per axis",
                "every gain must be in (0, 1e9]",
            ),
            Param::axes(
                "kd",
                [200.0, 200.0, 50.0],
                Bounds::closed(0.0, MAX_GAIN),
                "N s/m, N s/m, N m s/rad",
                "the derivative gains Kd per axis",
                "every gain must be in [0, 1e9]",
            ),
        ],
    };

    fn from_values(v: &Values) -> Result<Self> {
        Ok(Self { kp: v.axes("kp").into(), kd: v.axes("kd").into() })
    }
}

impl Default for Pd {
    /// The defaults its parameters declare: Kp = diag(100, 100, 50), Kd = diag(200, 200, 50).
    fn default() -> Self {
        Self::from_values(&Values::defaults(Self::INFO)).unwrap_or(Self { kp: Vector3::zeros(), kd: Vector3::zeros() })
    }
}

impl Pd {
    /// The PD law with these gains, each checked against its declared range.
    pub fn new(kp: [f64; 3], kd: [f64; 3]) -> Result<Self> {
        let given = |p: &Param| match p.name {
            "kp" => Some(Value::Axes(kp)),
            "kd" => Some(Value::Axes(kd)),
            _ => None,
        };
        Self::from_values(&Values::new(Self::INFO, given)?)
    }
}

impl Controller for Pd {
    type State<T: Real> = ();

    #[inline(always)]
    fn init<T: Real>(&self) {}

    #[inline(always)]
    fn force<T: Real>(
        &self,
        _model: &Plant<T>,
        _memory: &(),
        state: &Vector6<T>,
        target: &Vector3<T>,
        _vc: &Vector2<T>,
    ) -> Vector3<T> {
        let (e, e_dot, heading) = tracking_error(state, target);
        let (kp, kd): (Vector3<T>, Vector3<T>) = (splat_matrix(&self.kp), splat_matrix(&self.kd));
        heading.to_body(&(kp.component_mul(&e) + kd.component_mul(&e_dot)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn pd_at_rest_is_a_spring_in_the_body_frame() {
        // At heading 90 deg, an earth-frame error of +1 m in x is -1 m along body y.
        let pd = Pd::default();
        let s = Vector6::new(-1.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0);
        let tau = pd.force(
            crate::Vehicle::paper().plant(),
            &(),
            &s,
            &Vector3::new(0.0, 0.0, std::f64::consts::FRAC_PI_2),
            &Vector2::zeros(),
        );
        assert_relative_eq!(tau, Vector3::new(0.0, -100.0, 0.0), epsilon = 1e-12);
    }

    #[test]
    fn default_is_the_declared_defaults() {
        assert_eq!(Pd::default(), Pd { kp: Vector3::new(100.0, 100.0, 50.0), kd: Vector3::new(200.0, 200.0, 50.0) });
    }

    #[test]
    fn rejects_non_positive_kp() {
        assert!(Pd::new([0.0, 1.0, 1.0], [1.0; 3]).unwrap_err().to_string().starts_with("kp"));
    }
}
