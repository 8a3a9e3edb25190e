//! The names of a run folder's files (MODEL.md §9), each defined once: the writers, the
//! readers and the tests take them from here ([`super::run_folder::RUN_FILES`] lists them
//! all with `summary.json` and `checkpoint.json`).

/// `config.toml`: the run's resolved configuration.
pub const CONFIG: &str = "config.toml";
/// `start.csv`: the bubbles at strain 0.
pub const START: &str = "start.csv";
/// `final.csv`: the bubbles at the last accepted state.
pub const FINAL: &str = "final.csv";
/// `timeseries.csv`: one row per state on the strain grid `output.interval`.
pub const TIMESERIES: &str = "timeseries.csv";
/// `drops.csv`: the energy drops.
pub const DROPS: &str = "drops.csv";
/// `t1.csv`: the T1 events.
pub const T1S: &str = "t1.csv";
/// `events.csv`: the rearrangements (T1s linked in space and strain).
pub const EVENTS: &str = "events.csv";
/// `aqs.csv`: how each quasistatic step relaxed (AQS runs).
pub const AQS: &str = "aqs.csv";
/// `trajectory.gsd`: frames on the strain grid `output.trajectory_interval`.
pub const TRAJECTORY: &str = "trajectory.gsd";
