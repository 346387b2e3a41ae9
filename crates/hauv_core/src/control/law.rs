//! What a built-in law declares about itself ([`crate::describe`]'s table, the one
//! definition of its parameters) and how it is built from checked values.

pub use crate::describe::{Bounds, Described, Kind, ModelInfo as LawInfo, Param, Value, Values};
use crate::error::Result;

/// A law that the crate ships: its description and its construction from checked values.
/// A new built-in law implements this (through [`Described`]) and [`super::Controller`] in
/// a file of its own and is registered once, in `control/mod.rs`'s `builtin_laws!`.
pub trait BuiltinLaw: Described {
    /// The law with every parameter at its default.
    fn default_law() -> Result<Self> {
        Self::from_values(&Values::new(Self::INFO, |_| None)?)
    }
}

impl<L: Described + super::Controller> BuiltinLaw for L {}
