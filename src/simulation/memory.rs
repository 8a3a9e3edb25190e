//! How much memory a run needs, estimated before anything is allocated, so a size that
//! cannot fit is refused with the estimate instead of aborting on a failed allocation.

use crate::dynamics::DissipationForm;
use crate::io::config::Config;
use anyhow::{bail, Result};

/// Bytes per bubble of a run (positions, integrator stages, interactions, neighbour list,
/// detectors; the sparse factor of local dissipation), an upper estimate.
pub fn bytes_per_bubble(cfg: &Config) -> u64 {
    let base = 1024;
    match cfg.dynamics.dissipation {
        DissipationForm::MeanField => base,
        DissipationForm::Local => base + 1536,
    }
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
