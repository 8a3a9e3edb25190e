//! How much memory a run needs, estimated before anything is allocated, so a size that
//! cannot fit is refused with the estimate instead of aborting on a failed allocation.

use crate::io::config::Config;
use anyhow::{bail, Result};

/// Bytes per bubble of a run (positions, integrator stages, interactions, neighbour list,
/// detectors; the sparse factor of local dissipation), an upper estimate.
pub fn bytes_per_bubble(cfg: &Config) -> u64 {
    cfg.dynamics.dissipation.law().bytes_per_bubble
}

/// Bytes a run of `n` bubbles needs.
pub fn estimate(n: usize, cfg: &Config) -> u64 {
    (n as u64).saturating_mul(bytes_per_bubble(cfg))
}

/// `MemAvailable` of `/proc/meminfo`, if the system says.
pub fn available() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// The process's peak resident memory (`VmHWM` of `/proc/self/status`), if the system says.
pub fn peak_resident() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = text.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// Refuses a run of `n` bubbles that would not fit in the memory available.
pub fn check_fits(n: usize, cfg: &Config) -> Result<()> {
    let need = estimate(n, cfg);
    if let Some(have) = available() {
        if need > have {
            let gib = |b: u64| b as f64 / (1u64 << 30) as f64;
            bail!(
                "system.n_bubbles = {n} needs about {:.1} GiB ({} bytes per bubble), more than the {:.1} GiB available",
                gib(need),
                bytes_per_bubble(cfg),
                gib(have)
            );
        }
    }
    Ok(())
}

/// Past this much estimated output a run is refused unless forced: 10 GB.
pub const MAX_OUTPUT_BYTES: f64 = 1e10;

/// Past this much estimated run time a run is refused unless forced: a year.
pub const MAX_SECONDS: f64 = 365.25 * 86400.0;

/// Bytes per row of `timeseries.csv` (or `aqs.csv`), and per bubble per trajectory frame
/// (float32 position, image, diameter, type, energy and power), rounded up from the files
/// of the default run.
const BYTES_PER_ROW: f64 = 250.0;
const BYTES_PER_BUBBLE_FRAME: f64 = 50.0;

/// A lower bound on the cost of a run of `n` bubbles: the bytes its files will hold and the
/// seconds it will take. The output counts the rows of the strain grids; the time is at
/// least one step per `h_max` of time (`strain / (rate h_max)` steps at a constant rate)
/// and per `aqs_step` of AQS, at `STEP_SECONDS_PER_BUBBLE` each, and at least the seconds
/// per bubble and strain of the Slurm estimate.
pub fn output_and_time(n: usize, cfg: &Config) -> (f64, f64) {
    let strain = cfg.shear.transient + cfg.shear.strain;
    let n = n as f64;
    let mut rows = strain / cfg.output.interval;
    let spec = cfg.shear.spec.get();
    let mut steps = spec.min_states(strain, cfg.shear.rate, cfg.integrator.h_max);
    if spec.relaxes() {
        rows += steps;
    }
    let frames = if cfg.output.trajectory_interval > 0.0 {
        strain / cfg.output.trajectory_interval
    } else {
        0.0
    };
    let bytes = rows * BYTES_PER_ROW + frames * n * BYTES_PER_BUBBLE_FRAME;
    steps = steps.max(rows);
    let seconds = (steps * n * STEP_SECONDS_PER_BUBBLE).max(n * strain * 1e-3);
    (bytes, seconds)
}

/// Seconds per bubble of one integration step, a floor (one right-hand side of about
/// 20 ns per bubble, BENCHMARKS.md).
const STEP_SECONDS_PER_BUBBLE: f64 = 2e-8;

/// Refuses, unless `force`, a run whose output or time ([`output_and_time`]) is past
/// [`MAX_OUTPUT_BYTES`] or [`MAX_SECONDS`]: a typo (`output.interval = 1e-9`, `strain =
/// 1e300`, `rate = 1e-300`) then costs a message, not a full disk or a run that never ends.
pub fn check_output_and_time(n: usize, cfg: &Config, force: bool) -> Result<()> {
    if force {
        return Ok(());
    }
    let (bytes, seconds) = output_and_time(n, cfg);
    let num = crate::io::config::number;
    if bytes > MAX_OUTPUT_BYTES {
        bail!(
            "the run would write at least {:.1e} bytes, more than 10 GB: output.interval = {}, output.trajectory_interval = {}{} over a strain of {} (shear.transient + shear.strain); widen them, or pass --force",
            bytes,
            num(cfg.output.interval),
            num(cfg.output.trajectory_interval),
            match &cfg.shear.spec {
                crate::protocol::Spec::Aqs(a) => {
                    format!(" and a row of aqs.csv per shear.aqs_step = {}", num(a.aqs_step))
                }
                _ => String::new(),
            },
            num(cfg.shear.transient + cfg.shear.strain)
        );
    }
    if seconds > MAX_SECONDS {
        bail!(
            "the run would take at least {:.1e} years (shear.strain = {}, shear.transient = {}, shear.rate = {}, {n} bubbles); pass --force to run it anyway",
            seconds / MAX_SECONDS,
            num(cfg.shear.strain),
            num(cfg.shear.transient),
            num(cfg.shear.rate)
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ordinary_runs_pass_and_absurd_ones_are_stopped_before_they_start() {
        let cfg = Config::default();
        let (bytes, seconds) = output_and_time(cfg.system.n_bubbles, &cfg);
        assert!(bytes < 1e7 && seconds < 60.0, "{bytes} {seconds}");
        check_output_and_time(10_000, &cfg, false).unwrap();
        let mut slow = cfg.clone();
        slow.shear.rate = 1e-7;
        slow.shear.strain = 20.0;
        check_output_and_time(900, &slow, false).unwrap();
        let mut tiny = cfg.clone();
        tiny.output.interval = 1e-9;
        assert!(check_output_and_time(144, &tiny, false).is_err());
        check_output_and_time(144, &tiny, true).unwrap();
    }
}
