//! The checkpoint file: the full state of a run in f64, so `foam run --resume DIR` continues
//! a killed run to outputs bit-identical to an uninterrupted one. What the state holds is
//! the simulation layer's business; this module is the file format.
//!
//! File `checkpoint.json`: a first line `foam-checkpoint <version> fnv1a64=<hex>` (the
//! FNV-1a hash of the rest), then the state as JSON with exact float round trips. Written
//! atomically (temporary file, fsync, rename); a truncated, corrupted or foreign file is
//! refused with the reason.

use super::files::write_atomic;
use anyhow::{bail, Context, Result};
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::path::Path;

/// The checkpoint's file name in a run folder (removed when the run completes).
pub const FILE: &str = "checkpoint.json";
const MAGIC: &str = "foam-checkpoint";
/// Version 2: the state of every part of a run saved by the part itself.
const VERSION: u32 = 2;

/// FNV-1a, 64 bit: detects truncation and bit flips (not an adversary).
pub fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ *b as u64).wrapping_mul(0x100_0000_01b3)
    })
}

/// Writes `c` to `path` atomically, with its checksum line.
pub fn write<T: Serialize>(path: &Path, c: &T) -> Result<()> {
    let body = serde_json::to_string(c)?;
    let text = format!(
        "{MAGIC} {VERSION} fnv1a64={:016x}\n{body}",
        fnv1a(body.as_bytes())
    );
    write_atomic(path, text.as_bytes())
}

/// Reads a checkpoint, refusing a truncated, corrupted, foreign or other-version file.
pub fn read<T: DeserializeOwned>(path: &Path) -> Result<T> {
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
