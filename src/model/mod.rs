//! The model: what a foam is, independent of how it moves or is driven.
//!
//! Owns the geometry of the box ([`geometry`]), the bubbles ([`Foam`]), the candidate pairs
//! ([`contacts`]), the interactions of MODEL.md §3 ([`forces`]) and the initial packing
//! ([`packing`]). Uses no other layer of the crate: everything here is plain functions over
//! plain data (slices of positions and radii), with no I/O.

pub mod cancel;
pub mod contacts;
pub mod forces;
pub mod geometry;
pub mod hessian;
pub mod packing;

mod foam;
pub use foam::{Foam, Kind};

/// A state that does not fit the system it is given to: a checkpoint's part, a start
/// configuration or a packing that cannot be made. The message names the part and what
/// was expected.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct StateError(pub String);

impl From<String> for StateError {
    fn from(s: String) -> StateError {
        StateError(s)
    }
}

impl From<&str> for StateError {
    fn from(s: &str) -> StateError {
        StateError(s.to_string())
    }
}
