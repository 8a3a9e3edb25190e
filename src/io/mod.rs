//! Files: the configuration ([`config`]), the run folder's tables ([`tables`]), summary
//! ([`summary`]) and configuration CSVs ([`files`]), the GSD trajectory format ([`gsd`])
//! the checkpoint file format ([`checkpoint`]) and the names of a run folder's files
//! ([`names`]).
//!
//! Uses the model, dynamics, protocol and measure layers for the types it reads and writes;
//! knows nothing of how a run is driven.

pub mod analysis;
pub mod checkpoint;
pub mod config;
pub mod files;
pub mod gsd;
pub mod names;
pub mod rheology;
pub mod run_folder;
pub mod summary;
pub mod tables;
