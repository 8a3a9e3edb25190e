//! `foam`: sheared two-dimensional wet foams in Durian's bubble model (Durian, PRL 75, 4780
//! (1995)), after Tewari et al., Phys. Rev. E 60, 4385 (1999).
//!
//! Data flow: [`config`] -> [`packing`] -> [`dynamics`] ([`contacts`], [`forces`], [`local`])
//! advanced by [`integrator`] in [`run`] -> [`observers`] on every accepted step ->
//! [`output`] files.

// Numerical kernels index several parallel arrays with one bubble index; iterator zips of
// four slices read worse than the index they replace.
#![allow(clippy::needless_range_loop)]

pub mod analysis;
pub mod bench;
pub mod checkpoint;
pub mod cli;
pub mod config;
pub mod contacts;
pub mod dynamics;
pub mod events;
pub mod forces;
pub mod geometry;
pub mod gsd;
pub mod integrator;
pub mod local;
pub mod movie;
pub mod observers;
pub mod output;
pub mod packing;
pub mod plot;
pub mod render;
pub mod reproduce;
pub mod run;
pub mod stats;
pub mod sweep;
pub mod trajectory;
