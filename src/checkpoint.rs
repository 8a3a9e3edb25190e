//! Checkpoints: the full state of a run in f64, so `foam run --resume DIR` continues a
//! killed run to outputs bit-identical to an uninterrupted one.
//!
//! File `checkpoint.json`: a first line `foam-checkpoint <version> fnv1a64=<hex>` (the
//! FNV-1a hash of the rest), then the state as JSON with exact float round trips. Written
//! atomically (temporary file, fsync, rename); a truncated, corrupted or foreign file is
//! refused with the reason.

use crate::events::{DropDetector, T1Detector};
use crate::integrator;
use crate::observers::EnergyAverage;
use crate::output::write_atomic;
use crate::trajectory::TrajectoryState;
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

pub const FILE: &str = "checkpoint.json";
const MAGIC: &str = "foam-checkpoint";
const VERSION: u32 = 1;

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Checkpoint {
    /// The run's resolved configuration (must equal its `config.toml`).
    pub config: String,
    pub n_bubbles: usize,
    /// Gas fraction reported in the summary.
    pub phi: f64,
    pub t: f64,
    pub strain: f64,
    pub next_out: u64,
    pub next_checkpoint: f64,
    pub positions: Vec<[f64; 2]>,
    pub integrator: integrator::State,
    pub nlist_reference: Vec<[f64; 2]>,
    pub nlist_builds: u64,
    pub dissipation_state: Vec<[f64; 2]>,
    pub energy: EnergyAverage,
    pub drops: DropDetector,
    pub t1: T1Detector,
    pub timeseries_bytes: u64,
    pub trajectory: Option<TrajectoryState>,
    pub equilibration_iterations: u64,
    pub wall_seconds: f64,
}

/// FNV-1a, 64 bit: detects truncation and bit flips (not an adversary).
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ *b as u64).wrapping_mul(0x100_0000_01b3)
    })
}

pub fn write(path: &Path, c: &Checkpoint) -> Result<()> {
    let body = serde_json::to_string(c)?;
    let text = format!(
        "{MAGIC} {VERSION} fnv1a64={:016x}\n{body}",
        fnv1a(body.as_bytes())
    );
    write_atomic(path, text.as_bytes())
}

pub fn read(path: &Path) -> Result<Checkpoint> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read checkpoint {}", path.display()))?;
    let (head, body) = text.split_once('\n').unwrap_or((&text, ""));
    let mut words = head.split_whitespace();
    if words.next() != Some(MAGIC) {
        bail!(
            "{}: not a foam checkpoint (first line `{}`)",
            path.display(),
            head.chars().take(60).collect::<String>()
        );
    }
    let version = words.next().unwrap_or("");
    if version != VERSION.to_string() {
        bail!(
            "{}: checkpoint version {version}, this build reads {VERSION}",
            path.display()
        );
    }
    let hash = words
        .next()
        .and_then(|w| w.strip_prefix("fnv1a64="))
        .unwrap_or("");
    if hash != format!("{:016x}", fnv1a(body.as_bytes())) {
        bail!(
            "{}: checkpoint is corrupt or truncated (checksum mismatch)",
            path.display()
        );
    }
    serde_json::from_str(body)
        .with_context(|| format!("{}: checkpoint does not parse", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checksum_catches_truncation_and_bit_flips() {
        let body = b"{\"a\":1.0000000000000002}";
        assert_ne!(fnv1a(body), fnv1a(&body[..body.len() - 1]));
        let mut flipped = body.to_vec();
        flipped[5] ^= 1;
        assert_ne!(fnv1a(body), fnv1a(&flipped));
    }
}
