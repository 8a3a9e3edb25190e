//! Averages over the measured part of a run.

use serde::{Deserialize, Serialize};

/// The average of a quantity `q(x)` over `x >= from` (x the protocol's progress: strain, or
/// time), by the trapezoid rule over the observed states. `E_b` is this average of `E`
/// over `N_bub` (SPEC 7); for a constant rate, strain and time averages are the same.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TrapezoidMean {
    pub from: f64,
    integral: f64,
    length: f64,
    last: Option<(f64, f64)>,
}

impl TrapezoidMean {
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

#[cfg(test)]
mod tests {
    use super::*;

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
