//! The box of the paper: periodic in x, flat plates at `y = 0` and `y = L_y` (SPEC 2).
//!
//! Positions are kept unwrapped in x (a top-plate bubble's x grows without bound), so
//! trajectories are continuous; every distance goes through [`SimBox::separation`].
//! Lees–Edwards boundaries would replace this type without touching forces or dynamics.

use serde::{Deserialize, Serialize};

/// Box `[0, L_x) x [0, L_y]`, periodic in x, units of `<R>`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SimBox {
    pub lx: f64,
    pub ly: f64,
}

impl SimBox {
    /// Box of area `sum(pi R_i^2) / phi` with `L_x / L_y = aspect` (SPEC 2).
    pub fn from_phi(radii: &[f64], phi: f64, aspect: f64) -> SimBox {
        let area: f64 = radii
            .iter()
            .map(|r| std::f64::consts::PI * r * r)
            .sum::<f64>()
            / phi;
        let ly = (area / aspect).sqrt();
        SimBox {
            lx: aspect * ly,
            ly,
        }
    }

    pub fn area(&self) -> f64 {
        self.lx * self.ly
    }

    /// Gas area fraction `sum(pi R^2) / (L_x L_y)`.
    pub fn phi(&self, radii: &[f64]) -> f64 {
        radii
            .iter()
            .map(|r| std::f64::consts::PI * r * r)
            .sum::<f64>()
            / self.area()
    }

    /// `r_a - r_b` with the minimum image in x.
    #[inline(always)]
    pub fn separation(&self, a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
        let dx = a[0] - b[0];
        [dx - self.lx * round_fast(dx / self.lx), a[1] - b[1]]
    }

    /// x folded into `[0, L_x)`.
    pub fn wrap_x(&self, x: f64) -> f64 {
        let w = x.rem_euclid(self.lx);
        // rem_euclid can return lx itself for tiny negative x
        if w >= self.lx {
            0.0
        } else {
            w
        }
    }

    /// The minimum image is unique only if `L_x > 4 R_max` (SPEC 2).
    pub fn check_width(&self, r_max: f64) -> Result<(), String> {
        if self.lx > 4.0 * r_max {
            Ok(())
        } else {
            Err(format!(
                "box too narrow for the minimum image: L_x = {} <= 4 R_max = {}; use more bubbles or a larger system.aspect",
                self.lx,
                4.0 * r_max
            ))
        }
    }
}

/// Nearest integer (ties to even) for `|x| < 2^51`, by the add-and-subtract trick: on the
/// baseline x86-64 target `f64::round` is a library call and dominated the pair loop.
#[inline(always)]
pub fn round_fast(x: f64) -> f64 {
    const MAGIC: f64 = 6_755_399_441_055_744.0; // 1.5 * 2^52
    (x + MAGIC) - MAGIC
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn separation_uses_minimum_image_for_unwrapped_positions() {
        let b = SimBox { lx: 10.0, ly: 5.0 };
        let d = b.separation([0.5, 1.0], [9.5, 2.0]);
        assert!((d[0] - 1.0).abs() < 1e-12 && (d[1] + 1.0).abs() < 1e-12);
        let d = b.separation([100.5, 1.0], [-0.5, 1.0]);
        assert!((d[0] - 1.0).abs() < 1e-12);
        assert_eq!(b.wrap_x(-1e-20), 0.0);
        for x in [-3.7, -2.5, -0.49, 0.0, 0.51, 1.5, 2.5, 1e6 + 0.3] {
            assert_eq!(round_fast(x), x.round_ties_even(), "{x}");
        }
        assert!((b.wrap_x(23.0) - 3.0).abs() < 1e-12);
    }

    #[test]
    fn box_from_phi_has_requested_fraction_and_aspect() {
        let radii = [0.5, 1.0, 1.5, 1.0];
        let b = SimBox::from_phi(&radii, 0.9, 2.0);
        assert!((b.phi(&radii) - 0.9).abs() < 1e-12);
        assert!((b.lx / b.ly - 2.0).abs() < 1e-12);
    }
}
