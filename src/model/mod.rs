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
