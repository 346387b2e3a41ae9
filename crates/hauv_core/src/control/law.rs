//! What a built-in law declares about itself: its name, its documentation, and each
//! parameter's kind, default, allowed range, unit and meaning. This table is the one
//! definition of a law's parameters: the core validates a law's values against it, and the
//! Python package builds its class (fields, defaults, docstring), the scenario files'
//! `[controller]` table and the command line's options from it.
//!
//! A descriptor table rather than a serde derive: Python's classes, its documentation and
//! the CLI need the defaults, bounds and units as data at run time, which a derive does
//! not expose; the table gives them, and one generic check validates every law.

use crate::error::{show, HauvError, Result};

/// The range of each component of a per-axis parameter: `lo < x <= hi` (or `lo <= x` when
/// `lo_open` is false), finite.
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
}

/// One parameter of a built-in law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Param {
    /// The keyword in Python and in a scenario file's `[controller]` table.
    pub name: &'static str,
    pub kind: Kind,
    /// Units of the three axes, e.g. "1/s" or "N, N, N m"; empty for a flag.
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
}

/// A built-in law's description.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LawInfo {
    /// Its name in a scenario file (`[controller] kind = "..."`) and in the core.
    pub kind: &'static str,
    /// Its class name in Python (`hauv.<name>`).
    pub name: &'static str,
    /// The short name the command line and result tables use (`--controller <short>`).
    pub short: &'static str,
    /// What the law computes, its equations and where its conditions are written down.
    pub doc: &'static str,
    pub params: &'static [Param],
}

/// A parameter's value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    Axes([f64; 3]),
    Flag(bool),
}

/// A law's parameter values, each checked against its [`Param`] (in the order of
/// `info.params`, defaults where not given).
#[derive(Debug, Clone, PartialEq)]
pub struct Values {
    info: &'static LawInfo,
    values: Vec<Value>,
}

impl Values {
    /// The values `given` names (`None`: the default), each checked against its declared
    /// kind and range. A name `given` does not know is the caller's to refuse.
    pub fn new(info: &'static LawInfo, mut given: impl FnMut(&Param) -> Option<Value>) -> Result<Self> {
        let mut values = Vec::with_capacity(info.params.len());
        for p in info.params {
            let v = match (p.kind, given(p)) {
                (Kind::Axes { default, .. }, None) => Value::Axes(default),
                (Kind::Flag { default }, None) => Value::Flag(default),
                (Kind::Axes { bounds, .. }, Some(Value::Axes(a))) => {
                    if let Some(bad) = a.iter().find(|x| !bounds.contains(**x)) {
                        return Err(HauvError::Parameter { name: p.name, value: show(*bad), allowed: p.allowed });
                    }
                    Value::Axes(a)
                }
                (Kind::Flag { .. }, Some(Value::Flag(b))) => Value::Flag(b),
                (Kind::Axes { .. }, Some(Value::Flag(b))) => {
                    return Err(HauvError::Parameter {
                        name: p.name,
                        value: b.to_string(),
                        allowed: "must be three numbers (surge, sway, yaw)",
                    })
                }
                (Kind::Flag { .. }, Some(Value::Axes(a))) => {
                    return Err(HauvError::Parameter {
                        name: p.name,
                        value: format!("{a:?}"),
                        allowed: p.allowed,
                    })
                }
            };
            values.push(v);
        }
        Ok(Self { info, values })
    }

    /// Every parameter at its default (an empty set if a default were out of its bounds,
    /// which a unit test rules out for every registered law).
    pub fn defaults(info: &'static LawInfo) -> Self {
        Self::new(info, |_| None).unwrap_or(Self { info, values: Vec::new() })
    }

    fn get(&self, name: &str) -> Option<Value> {
        self.info.params.iter().position(|p| p.name == name).and_then(|i| self.values.get(i).copied())
    }

    /// The per-axis parameter `name`. A law asks only for the names it declares; an
    /// undeclared one is a programming error and reads as zeros.
    pub fn axes(&self, name: &str) -> [f64; 3] {
        match self.get(name) {
            Some(Value::Axes(a)) => a,
            _ => {
                debug_assert!(false, "{} declares no per-axis parameter {name}", self.info.kind);
                [0.0; 3]
            }
        }
    }

    /// The flag `name` (see [`Self::axes`]).
    pub fn flag(&self, name: &str) -> bool {
        match self.get(name) {
            Some(Value::Flag(b)) => b,
            _ => {
                debug_assert!(false, "{} declares no flag {name}", self.info.kind);
                false
            }
        }
    }
}

/// A law that the crate ships: its description and its construction from checked values.
/// A new built-in law implements this and [`super::Controller`] in a file of its own and
/// is registered once, in `control/mod.rs`'s `builtin_laws!`.
pub trait BuiltinLaw: Sized {
    const INFO: &'static LawInfo;

    /// The law from values already checked against `INFO.params`, with any check that
    /// spans several parameters.
    fn from_values(values: &Values) -> Result<Self>;

    /// The law with every parameter at its default.
    fn default_law() -> Result<Self> {
        Self::from_values(&Values::new(Self::INFO, |_| None)?)
    }
}
