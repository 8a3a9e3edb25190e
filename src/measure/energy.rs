//! Averages over the measured part of a run.

use serde::{Deserialize, Serialize};

/// The average of a quantity `q(x)` over `x >= from` (x the protocol's progress: strain, or
/// time), by the trapezoid rule over the observed states. `E_b` is this average of `E`
/// over `N_bub` (MODEL.md §7); for a constant rate, strain and time averages are the same.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TrapezoidMean {
    /// Start of the averaged range (the end of the transient, in units of `x`).
    pub from: f64,
    integral: f64,
    length: f64,
    last: Option<(f64, f64)>,
}

impl TrapezoidMean {
    /// An empty average over `x >= from`.
    pub fn new(from: f64) -> Self {
        TrapezoidMean {
            from,
            ..Self::default()
        }
    }

    /// Adds the state at `x` with value `q`. States come in increasing `x`; the run lands
    /// a state exactly on `from`, so no interval straddles it.
    pub fn observe(&mut self, x: f64, q: f64) {
        if x < self.from {
            return;
        }
        if let Some((x0, q0)) = self.last {
            self.integral += 0.5 * (q + q0) * (x - x0);
            self.length += x - x0;
        }
        self.last = Some((x, q));
    }

    /// The average; `None` before any measured interval.
    pub fn mean(&self) -> Option<f64> {
        (self.length > 0.0).then(|| self.integral / self.length)
    }
}

/// A trapezoid mean (as [`TrapezoidMean`]) with its standard error from block averages:
/// the measured range `[from, to]` is cut into `BLOCKS` blocks of equal length, each
/// interval goes to the block of its midpoint, and `sem = std(block means) / sqrt(blocks)`
/// over the blocks seen (correlations shorter than a block do not bias it; `None` with
/// fewer than 2 blocks). The mean is the sum of the blocks' integrals over their lengths.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct BlockMean {
    from: f64,
    block: f64,
    /// Index, integral and length of each block seen, in order.
    blocks: Vec<(u64, f64, f64)>,
    last: Option<(f64, f64)>,
}

/// Blocks of a [`BlockMean`]: enough for a standard error, long enough to decorrelate
/// (at 16 blocks of a strain-5 run each block spans 0.3 strain, several events).
pub const BLOCKS: f64 = 16.0;

impl BlockMean {
    /// An empty average over `x >= from`, with blocks of length `(to - from) / BLOCKS`.
    pub fn new(from: f64, to: f64) -> Self {
        BlockMean {
            from,
            block: ((to - from) / BLOCKS).max(f64::MIN_POSITIVE),
            ..Self::default()
        }
    }

    /// Adds the state at `x` with value `q` (increasing `x`, as [`TrapezoidMean::observe`]).
    pub fn observe(&mut self, x: f64, q: f64) {
        if x < self.from {
            return;
        }
        // a zero-length interval would open a block of no length
        if let Some((x0, q0)) = self.last.filter(|l| x > l.0) {
            let k = ((0.5 * (x + x0) - self.from) / self.block).floor() as u64;
            if self.blocks.last().is_none_or(|b| b.0 != k) {
                self.blocks.push((k, 0.0, 0.0));
            }
            let b = self.blocks.last_mut().expect("pushed above");
            b.1 += 0.5 * (q + q0) * (x - x0);
            b.2 += x - x0;
        }
        self.last = Some((x, q));
    }

    /// The average over all blocks; `None` before any measured interval.
    pub fn mean(&self) -> Option<f64> {
        let (integral, length) = self
            .blocks
            .iter()
            .fold((0.0, 0.0), |(i, l), b| (i + b.1, l + b.2));
        (length > 0.0).then(|| integral / length)
    }

    /// Standard error of the mean from the block means.
    pub fn sem(&self) -> Option<f64> {
        if self.blocks.len() < 2 {
            return None;
        }
        let n = self.blocks.len() as f64;
        let means = || self.blocks.iter().map(|b| b.1 / b.2);
        let m = means().sum::<f64>() / n;
        let var = means().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0);
        Some((var / n).sqrt())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn block_sem_of_independent_blocks_is_their_spread_over_root_n() {
        // a constant per block, alternating 1 and 3: mean 2, block std sqrt(16/15),
        // sem = sqrt(16/15 / 16)
        let mut m = BlockMean::new(1.0, 17.0);
        assert_eq!(m.sem(), None);
        for k in 0..=1700 {
            let x = 0.01 * k as f64;
            let block = ((x - 1.0) / 1.0).floor() as i64;
            m.observe(x, if block % 2 == 0 { 1.0 } else { 3.0 });
        }
        // boundary intervals mix the two values; the mean stays 2 by symmetry
        assert!((m.mean().unwrap() - 2.0).abs() < 1e-3, "{:?}", m.mean());
        let want = (16.0f64 / 15.0 / 16.0).sqrt();
        let got = m.sem().unwrap();
        assert!((got - want).abs() < 0.01 * want, "{got} vs {want}");
        // a constant has no error
        let mut c = BlockMean::new(0.0, 4.0);
        for k in 0..=400 {
            c.observe(0.01 * k as f64, 5.0);
        }
        assert!(c.sem().unwrap() < 1e-12 && (c.mean().unwrap() - 5.0).abs() < 1e-12);
    }

    #[test]
    fn trapezoid_mean_of_a_line_ignores_the_transient() {
        let mut m = TrapezoidMean::new(1.0);
        assert_eq!(m.mean(), None);
        for k in 0..=20 {
            let x = 0.1 * k as f64;
            m.observe(x, if x < 1.0 { 100.0 } else { 3.0 * x });
        }
        // mean of 3x on [1, 2] = 4.5, exact for the trapezoid rule
        assert!((m.mean().unwrap() - 4.5).abs() < 1e-12);
    }
}
