//! What a model the crate ships declares about itself: its name, its documentation, and
//! each parameter's kind, default, allowed range, unit and meaning. One such table is the
//! one definition of a built-in control law's, the current model's and a thruster's
//! parameters: the core validates values against it, and the Python package builds its
//! classes (fields, defaults, docstrings), the scenario files' tables and the command
//! line's options from it.
//!
//! A descriptor table rather than a serde derive: Python's classes, its documentation and
//! the CLI need the defaults, bounds and units as data at run time, which a derive does
//! not expose; the table gives them, and one generic check validates every model.
//! Parameters are declared in the units a user writes (degrees for angles); a model's
//! `from_values` converts to the core's (radians).

use crate::error::{show, HauvError, Result};

/// The range of a number (or of each component of a per-axis parameter): `lo < x <= hi`
/// (or `lo <= x` when `lo_open` is false), finite.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    pub lo: f64,
    pub lo_open: bool,
    pub hi: f64,
}

impl Bounds {
    /// `(lo, hi]`.
    pub const fn open_closed(lo: f64, hi: f64) -> Self {
        Self { lo, lo_open: true, hi }
    }

    /// `[lo, hi]`.
    pub const fn closed(lo: f64, hi: f64) -> Self {
        Self { lo, lo_open: false, hi }
    }

    /// Any finite number.
    pub const FINITE: Self = Self::closed(f64::MIN, f64::MAX);

    pub fn contains(&self, x: f64) -> bool {
        x.is_finite() && (if self.lo_open { x > self.lo } else { x >= self.lo }) && x <= self.hi
    }
}

/// The kind of a parameter and its default.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Kind {
    /// One value per axis (surge, sway, yaw), each within `bounds`.
    Axes { default: [f64; 3], bounds: Bounds },
    /// An option that is on or off.
    Flag { default: bool },
    /// A number within `bounds`; `default: None` makes it required.
    Real { default: Option<f64>, bounds: Bounds },
    /// A number within `bounds`, or none (its absence has a meaning the doc states).
    OptionalReal { bounds: Bounds },
    /// A pair `(lo, hi)` with `lo <= hi`, each within `bounds`, or none (the doc says what
    /// its absence stands for).
    OptionalRange { bounds: Bounds },
}

/// One parameter of a model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Param {
    /// The keyword in Python and in a scenario file's table.
    pub name: &'static str,
    pub kind: Kind,
    /// Its unit (per axis, e.g. "N, N, N m"); empty for a flag or a pure number.
    pub unit: &'static str,
    /// What it is, one sentence (the docstring's and the `--help` text).
    pub doc: &'static str,
    /// The command-line option, without its dashes: for a flag, the option that turns it
    /// away from its default (`no-feedforward` for a flag that defaults on).
    pub option: &'static str,
    /// The error message's "allowed" part for a value out of `bounds`.
    pub allowed: &'static str,
}

impl Param {
    /// A per-axis parameter.
    pub const fn axes(
        name: &'static str,
        default: [f64; 3],
        bounds: Bounds,
        unit: &'static str,
        doc: &'static str,
        allowed: &'static str,
    ) -> Self {
        Self { name, kind: Kind::Axes { default, bounds }, unit, doc, option: name, allowed }
    }

    /// An on/off option, `option` its command-line switch away from `default`.
    pub const fn flag(name: &'static str, default: bool, option: &'static str, doc: &'static str) -> Self {
        Self { name, kind: Kind::Flag { default }, unit: "", doc, option, allowed: "must be true or false" }
    }

    /// A number (`default: None`: one the caller must give).
    pub const fn real(
        name: &'static str,
        default: Option<f64>,
        bounds: Bounds,
        unit: &'static str,
        doc: &'static str,
        allowed: &'static str,
    ) -> Self {
        Self { name, kind: Kind::Real { default, bounds }, unit, doc, option: name, allowed }
    }

    /// A number or none.
    pub const fn optional_real(
        name: &'static str,
        bounds: Bounds,
        unit: &'static str,
        doc: &'static str,
        allowed: &'static str,
    ) -> Self {
        Self { name, kind: Kind::OptionalReal { bounds }, unit, doc, option: name, allowed }
    }

    /// A `(lo, hi)` pair or none.
    pub const fn optional_range(
        name: &'static str,
        bounds: Bounds,
        unit: &'static str,
        doc: &'static str,
        allowed: &'static str,
    ) -> Self {
        Self { name, kind: Kind::OptionalRange { bounds }, unit, doc, option: name, allowed }
    }
}

/// A model's description.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelInfo {
    /// Its name in a scenario file (`[controller] kind = "..."`) and in the core.
    pub kind: &'static str,
    /// Its class name in Python (`hauv.<name>`).
    pub name: &'static str,
    /// The short name the command line and result tables use (`--controller <short>`).
    pub short: &'static str,
    /// What the model computes, its equations and where its conditions are written down.
    pub doc: &'static str,
    pub params: &'static [Param],
}

impl ModelInfo {
    /// The declared default of the number `name`, if it is one and has one.
    pub fn default_real(&self, name: &str) -> Option<f64> {
        self.params.iter().find(|p| p.name == name).and_then(|p| match p.kind {
            Kind::Real { default, .. } => default,
            _ => None,
        })
    }
}

/// A parameter's value (`None`: an optional parameter left out).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    Axes([f64; 3]),
    Flag(bool),
    Real(f64),
    Range(f64, f64),
    None,
}

impl Value {
    fn shown(&self) -> String {
        match self {
            Value::Axes(a) => format!("{a:?}"),
            Value::Flag(b) => b.to_string(),
            Value::Real(x) => show(*x),
            Value::Range(lo, hi) => format!("({}, {})", show(*lo), show(*hi)),
            Value::None => "None".to_string(),
        }
    }
}

/// What a value of each kind must be, when it is of another kind.
fn expected(kind: &Kind) -> &'static str {
    match kind {
        Kind::Axes { .. } => "must be three numbers (surge, sway, yaw)",
        Kind::Flag { .. } => "must be true or false",
        Kind::Real { default: None, .. } => "must be a number (it has no default)",
        Kind::Real { .. } => "must be a number",
        Kind::OptionalReal { .. } => "must be a number or None",
        Kind::OptionalRange { .. } => "must be a pair (lo, hi) or None",
    }
}

/// A model's parameter values, each checked against its [`Param`] (in the order of
/// `info.params`, defaults where not given).
#[derive(Debug, Clone, PartialEq)]
pub struct Values {
    info: &'static ModelInfo,
    values: Vec<Value>,
}

impl Values {
    /// The values `given` names (`None`: the default), each checked against its declared
    /// kind and range. A name `given` does not know is the caller's to refuse.
    pub fn new(info: &'static ModelInfo, mut given: impl FnMut(&Param) -> Option<Value>) -> Result<Self> {
        let mut values = Vec::with_capacity(info.params.len());
        for p in info.params {
            let out = |v: f64| HauvError::Parameter { name: p.name, value: show(v), allowed: p.allowed };
            let v = match (p.kind, given(p)) {
                (Kind::Axes { default, .. }, None) => Value::Axes(default),
                (Kind::Flag { default }, None) => Value::Flag(default),
                (Kind::Real { default: Some(d), .. }, None) => Value::Real(d),
                (Kind::OptionalReal { .. } | Kind::OptionalRange { .. }, None | Some(Value::None)) => {
                    Value::None
                }
                (Kind::Axes { bounds, .. }, Some(Value::Axes(a))) => {
                    if let Some(bad) = a.iter().find(|x| !bounds.contains(**x)) {
                        return Err(out(*bad));
                    }
                    Value::Axes(a)
                }
                (Kind::Flag { .. }, Some(Value::Flag(b))) => Value::Flag(b),
                (Kind::Real { bounds, .. } | Kind::OptionalReal { bounds }, Some(Value::Real(x))) => {
                    if !bounds.contains(x) {
                        return Err(out(x));
                    }
                    Value::Real(x)
                }
                (Kind::OptionalRange { bounds }, Some(Value::Range(lo, hi))) => {
                    if let Some(bad) = [lo, hi].into_iter().find(|x| !bounds.contains(*x)) {
                        return Err(out(bad));
                    }
                    if lo > hi {
                        return Err(HauvError::Parameter {
                            name: p.name,
                            value: Value::Range(lo, hi).shown(),
                            allowed: "must be a pair (lo, hi) with lo <= hi",
                        });
                    }
                    Value::Range(lo, hi)
                }
                (kind, other) => {
                    return Err(HauvError::Parameter {
                        name: p.name,
                        value: other.map_or_else(|| "nothing".to_string(), |v| v.shown()),
                        allowed: expected(&kind),
                    })
                }
            };
            values.push(v);
        }
        Ok(Self { info, values })
    }

    /// Every parameter at its default (an empty set if a default were out of its bounds or
    /// a parameter had none, which a unit test rules out for every law).
    pub fn defaults(info: &'static ModelInfo) -> Self {
        Self::new(info, |_| None).unwrap_or(Self { info, values: Vec::new() })
    }

    pub fn info(&self) -> &'static ModelInfo {
        self.info
    }

    fn get(&self, name: &str) -> Option<Value> {
        let found =
            self.info.params.iter().position(|p| p.name == name).and_then(|i| self.values.get(i).copied());
        debug_assert!(found.is_some(), "{} declares no parameter {name}", self.info.kind);
        found
    }

    /// The per-axis parameter `name`. A model asks only for the names it declares, of the
    /// kinds it declares them; anything else is a programming error (a debug assertion)
    /// and reads as zeros, false or none.
    pub fn axes(&self, name: &str) -> [f64; 3] {
        match self.get(name) {
            Some(Value::Axes(a)) => a,
            _ => [0.0; 3],
        }
    }

    /// The flag `name` (see [`Self::axes`]).
    pub fn flag(&self, name: &str) -> bool {
        matches!(self.get(name), Some(Value::Flag(true)))
    }

    /// The number `name`, or none (see [`Self::axes`]).
    pub fn optional_real(&self, name: &str) -> Option<f64> {
        match self.get(name) {
            Some(Value::Real(x)) => Some(x),
            _ => None,
        }
    }

    /// The number `name` (see [`Self::axes`]).
    pub fn real(&self, name: &str) -> f64 {
        self.optional_real(name).unwrap_or(0.0)
    }

    /// The pair `name`, or none (see [`Self::axes`]).
    pub fn range(&self, name: &str) -> Option<(f64, f64)> {
        match self.get(name) {
            Some(Value::Range(lo, hi)) => Some((lo, hi)),
            _ => None,
        }
    }
}

/// A model the crate ships: its description and its construction from checked values.
pub trait Described: Sized {
    const INFO: &'static ModelInfo;

    /// The model from values already checked against `INFO.params`, with any check that
    /// spans several parameters.
    fn from_values(values: &Values) -> Result<Self>;

    /// The model from `(name, value)` pairs, each checked; a name it does not declare is
    /// refused.
    fn from_pairs(given: &[(&str, Value)]) -> Result<Self> {
        if let Some((name, _)) = given.iter().find(|(n, _)| !Self::INFO.params.iter().any(|p| p.name == *n)) {
            return Err(HauvError::Parameter {
                name: Self::INFO.kind,
                value: format!("{name:?}"),
                allowed: "is not one of its parameters",
            });
        }
        Self::from_values(&Values::new(Self::INFO, |p| {
            given.iter().find(|(n, _)| *n == p.name).map(|(_, v)| *v)
        })?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const INFO: &ModelInfo = &ModelInfo {
        kind: "test",
        name: "Test",
        short: "t",
        doc: "",
        params: &[
            Param::real("x", None, Bounds::closed(0.0, 1.0), "m", "", "must be in [0, 1]"),
            Param::real("y", Some(0.5), Bounds::open_closed(0.0, 1.0), "m", "", "must be in (0, 1]"),
            Param::optional_real("r", Bounds::open_closed(0.0, f64::MAX), "N/s", "", "must be > 0"),
            Param::optional_range("b", Bounds::FINITE, "m", "", "must be finite"),
        ],
    };

    fn values(given: &[(&str, Value)]) -> Result<Values> {
        Values::new(INFO, |p| given.iter().find(|(n, _)| *n == p.name).map(|(_, v)| *v))
    }

    #[test]
    fn defaults_fill_in_and_a_required_number_must_be_given() {
        let v = values(&[("x", Value::Real(0.25))]).unwrap();
        assert_eq!((v.real("x"), v.real("y"), v.optional_real("r"), v.range("b")), (0.25, 0.5, None, None));
        let err = values(&[]).unwrap_err().to_string();
        assert!(err.starts_with("x = nothing is invalid") && err.contains("no default"), "{err}");
    }

    #[test]
    fn each_bound_is_checked_with_its_own_openness() {
        assert!(values(&[("x", Value::Real(0.0))]).is_ok()); // [0, 1]
        assert!(values(&[("x", Value::Real(0.0)), ("y", Value::Real(0.0))]).is_err()); // (0, 1]
        assert!(values(&[("x", Value::Real(1.0 + 1e-15))]).is_err());
        assert!(values(&[("x", Value::Real(f64::NAN))]).is_err());
        let err = values(&[("x", Value::Real(0.1)), ("r", Value::Real(-1.0))]).unwrap_err().to_string();
        assert_eq!(err, "r = -1 is invalid: must be > 0");
    }

    #[test]
    fn a_range_must_be_ordered_and_a_kind_must_match() {
        let ok = values(&[("x", Value::Real(0.1)), ("b", Value::Range(-1.0, 2.0))]).unwrap();
        assert_eq!(ok.range("b"), Some((-1.0, 2.0)));
        assert!(values(&[("x", Value::Real(0.1)), ("b", Value::Range(2.0, -1.0))]).is_err());
        assert!(values(&[("x", Value::Real(0.1)), ("b", Value::Range(0.0, f64::INFINITY))]).is_err());
        assert!(values(&[("x", Value::Flag(true))]).is_err());
        assert!(values(&[("x", Value::None)]).is_err());
    }
}
