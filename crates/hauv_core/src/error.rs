//! The one error type of the core. Every value a user can supply enters through a
//! function that returns `Result<_, HauvError>`; the bindings map each variant to a
//! Python exception that subclasses `ValueError`.

use thiserror::Error;

#[derive(Debug, Clone, PartialEq, Error)]
pub enum HauvError {
    /// A scalar or vector parameter outside its allowed range (or not finite).
    #[error("{name} = {value} is invalid: {allowed}")]
    Parameter { name: &'static str, value: String, allowed: &'static str },
    /// An array of the wrong length or shape.
    #[error("{name} must have shape {expected}, got {got}")]
    Shape { name: &'static str, expected: &'static str, got: String },
    /// A mass matrix whose symmetric part is not positive definite.
    #[error("mass matrix M is not positive definite (its symmetric part has eigenvalue {min_eigenvalue:.6}); check m, izz and the added-mass coefficients")]
    MassMatrix { min_eigenvalue: f64 },
    /// A thruster layout that cannot produce every body force (rank < 3).
    #[error("thruster layout has rank {rank} < 3: its thrusters cannot produce every combination of surge, sway and yaw (for the symmetric layout: theta_deg must not be a multiple of 90 and d_f, d_s must give a yaw moment)")]
    Layout { rank: usize },
    /// A name that is not one of the allowed choices.
    #[error("unknown {name} {value:?}; allowed: {allowed}")]
    Choice { name: &'static str, value: String, allowed: &'static str },
}

pub type Result<T> = std::result::Result<T, HauvError>;

/// Checks a finite value against a predicate, naming the parameter in the error.
pub(crate) fn check(
    name: &'static str,
    value: f64,
    ok: impl Fn(f64) -> bool,
    allowed: &'static str,
) -> Result<f64> {
    if value.is_finite() && ok(value) {
        Ok(value)
    } else {
        Err(HauvError::Parameter { name, value: show(value), allowed })
    }
}

/// A value as an error message shows it: plain between 1e-4 and 1e16, otherwise in the
/// shortest exponent form (f64's Display would print 1e-300 as 300 digits).
pub(crate) fn show(value: f64) -> String {
    let a = value.abs();
    if a == 0.0 || !a.is_finite() || (1e-4..1e16).contains(&a) {
        value.to_string()
    } else {
        format!("{value:e}")
    }
}

/// Beyond this (in radians) an angle's floating-point spacing exceeds 1e-10 rad, and the
/// sine and cosine of a larger one mean less and less (at 1e20 rad the spacing is 2e4 rad).
pub const MAX_ANGLE: f64 = 1e6;

/// A finite angle (rad) with |angle| <= MAX_ANGLE.
pub(crate) fn angle(name: &'static str, value: f64) -> Result<f64> {
    check(
        name,
        value,
        |a| a.abs() <= MAX_ANGLE,
        "angles must be finite with |angle| <= 1e6 rad (5.7e7 deg), where double-precision trigonometry still resolves 1e-10 rad",
    )
}

/// A finite value of any sign.
pub(crate) fn finite(name: &'static str, value: f64) -> Result<f64> {
    check(name, value, |_| true, "must be finite")
}

/// A finite value > 0.
pub(crate) fn positive(name: &'static str, value: f64) -> Result<f64> {
    check(name, value, |v| v > 0.0, "must be finite and > 0")
}

/// Every component finite.
pub(crate) fn finite_slice(name: &'static str, values: &[f64]) -> Result<()> {
    match values.iter().find(|v| !v.is_finite()) {
        None => Ok(()),
        Some(v) => {
            Err(HauvError::Parameter { name, value: show(*v), allowed: "every component must be finite" })
        }
    }
}
