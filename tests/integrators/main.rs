//! Integration tests of RKC and ROS2. Run with `cargo test --release -- --nocapture` to see
//! the measured numbers.
#![allow(clippy::needless_range_loop)]

mod common;

mod accuracy;
mod checkpoint;
mod cost;
mod errors;
mod order;
mod per_time;
mod spectral;
