//! `foam`: sheared two-dimensional wet foams in Durian's bubble model (Durian, PRL 75, 4780
//! (1995)), after Tewari et al., Phys. Rev. E 60, 4385 (1999).
//!
//! The folders are the layers of the design, each using only those above it in this list:
//!
//! | layer | owns |
//! |---|---|
//! | [`model`] | the box, bubbles, candidate pairs, interactions, initial packing |
//! | [`dynamics`] | dissipation forms (the right-hand side) and time integrators |
//! | [`protocol`] | how the foam is driven: constant rate, ... |
//! | [`measure`] | event detectors, averages, statistics (plain data, no simulation types) |
//! | [`io`] | configuration, run-folder tables and summary, GSD, checkpoint file format |
//! | [`simulation`] | one run in memory: state, schedule, outputs; save and restore |
//! | [`pictures`] | figures, renders and movies |
//! | [`app`] | the command line: run folders, analyze, sweep, reproduce, bench |
//!
//! [`app`] and [`pictures`] need the default feature `cli` (clap, plotters, indicatif,
//! signal-hook); without it (`default-features = false`) the crate is the engine alone.
//!
//! Data flow of a run: [`io::config`] -> [`model::packing`] -> [`simulation::Simulation`]
//! (a [`protocol`] advances the state with a [`dynamics::integrate`] method and the
//! [`dynamics::Model`]) -> [`measure`] on every accepted state and
//! [`simulation::outputs`] on their triggers -> [`app::run`] writes the run folder.

// Numerical kernels index several parallel arrays with one bubble index; iterator zips of
// four slices read worse than the index they replace.
#![allow(clippy::needless_range_loop)]
// every public item says what it is, with its units (checked by the build)
#![deny(missing_docs)]

#[cfg(feature = "cli")]
pub mod app;
pub mod dynamics;
pub mod io;
pub mod measure;
pub mod model;
#[cfg(feature = "cli")]
pub mod pictures;
pub mod protocol;
pub mod simulation;
