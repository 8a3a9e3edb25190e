//! The box: the paper's, periodic in x with flat plates at `y = 0` and `y = L_y` (MODEL.md §2),
//! or Lees–Edwards, periodic in both with sheared images (MODEL.md §10).
//!
//! Positions are kept unwrapped (a top-plate bubble's x grows without bound; under
//! Lees–Edwards a bubble crossing `y = L_y` keeps going), so trajectories are continuous;
//! every distance goes through [`SimBox::separation`]. Under Lees–Edwards the images of a
//! bubble at `r` are `r + m (L_x, 0) + n (tilt, L_y)`, `tilt = gamma L_y` the offset of the
//! row of images above: with unwrapped positions that lattice is all the geometry needs,
//! and a bubble's image one row up moves `gamma_dot L_y` faster than it, as the affine flow
//! `gamma_dot y x_hat` says.

use crate::model::StateError;
use serde::{Deserialize, Serialize};
use std::fmt;

/// `system.boundary` (MODEL.md §10).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Boundary {
    /// Periodic in x, between two plates (the paper's geometry).
    #[default]
    Plates,
    /// Periodic in x and y, images in y shifted by `gamma L_y` in x; no plates.
    LeesEdwards,
}

impl std::str::FromStr for Boundary {
    type Err = String;
    fn from_str(s: &str) -> Result<Boundary, String> {
        match s {
            "plates" => Ok(Boundary::Plates),
            "lees-edwards" => Ok(Boundary::LeesEdwards),
            _ => Err(format!("unknown boundary `{s}` (plates or lees-edwards)")),
        }
    }
}

impl fmt::Display for Boundary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Boundary::Plates => "plates",
            Boundary::LeesEdwards => "lees-edwards",
        })
    }
}

/// Box `[0, L_x) x [0, L_y]`, units of `<R>`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SimBox {
    /// Width `L_x`, the period in x (units ⟨R⟩).
    pub lx: f64,
    /// Height `L_y`: the plates' distance, or the period in y under Lees–Edwards (units ⟨R⟩).
    pub ly: f64,
    /// Plates, or Lees–Edwards images.
    #[serde(default)]
    pub boundary: Boundary,
    /// Lees–Edwards: x offset of the images one period up, `gamma L_y` (not reduced
    /// modulo `L_x`, so its changes are the imposed shear); 0 between plates.
    #[serde(default)]
    pub tilt: f64,
}

impl SimBox {
    /// The paper's box: between plates.
    pub fn new(lx: f64, ly: f64) -> SimBox {
        SimBox {
            lx,
            ly,
            boundary: Boundary::Plates,
            tilt: 0.0,
        }
    }

    /// This box with boundary `boundary` (at strain 0).
    pub fn with_boundary(self, boundary: Boundary) -> SimBox {
        SimBox {
            boundary,
            tilt: 0.0,
            ..self
        }
    }

    /// Whether it is periodic in y (Lees–Edwards).
    #[inline(always)]
    pub fn periodic_y(&self) -> bool {
        self.boundary == Boundary::LeesEdwards
    }

    /// Whether it has plates (their walls and boundary bubbles).
    #[inline(always)]
    pub fn has_plates(&self) -> bool {
        self.boundary == Boundary::Plates
    }

    /// Sets the images' offset for the imposed strain `gamma` (Lees–Edwards; plates have
    /// none).
    #[inline]
    pub fn set_strain(&mut self, gamma: f64) {
        if self.periodic_y() {
            self.tilt = gamma * self.ly;
        }
    }

    /// The row of images of `b` nearest to `a` in y: `round((y_a - y_b) / L_y)`, 0 between
    /// plates. The image of `b` in that row moves `n gamma_dot L_y` faster than `b` in x.
    #[inline(always)]
    pub fn image_row(&self, ya: f64, yb: f64) -> f64 {
        if self.periodic_y() {
            nearest_row(ya - yb, self.ly)
        } else {
            0.0
        }
    }
    /// Box of area `sum(pi R_i^2) / phi` with `L_x / L_y = aspect` (MODEL.md §2).
    pub fn from_phi(radii: &[f64], phi: f64, aspect: f64) -> SimBox {
        let area: f64 = radii
            .iter()
            .map(|r| std::f64::consts::PI * r * r)
            .sum::<f64>()
            / phi;
        let ly = (area / aspect).sqrt();
        SimBox::new(aspect * ly, ly)
    }

    /// Area `A = L_x L_y` (units ⟨R⟩^2), the normalisation of stress and pressure.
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

    /// `r_a - r_b` with the minimum image: in x between plates; under Lees–Edwards the row
    /// of images first (its x offset `n tilt`), then x. Exact for pairs closer than half
    /// the box in each direction.
    #[inline(always)]
    pub fn separation(&self, a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
        let (mut dx, mut dy) = (a[0] - b[0], a[1] - b[1]);
        if self.periodic_y() {
            let n = nearest_row(dy, self.ly);
            dy -= n * self.ly;
            dx -= n * self.tilt;
        }
        [dx - self.lx * round_fast(dx / self.lx), dy]
    }

    /// The image of `p` in the primary cell: x in `[0, L_x)`, and under Lees–Edwards y in
    /// `[0, L_y)` (x shifted with the row of images it came from).
    pub fn wrap(&self, p: [f64; 2]) -> [f64; 2] {
        let (mut x, mut y) = (p[0], p[1]);
        if self.periodic_y() {
            let n = (y / self.ly).floor();
            y -= n * self.ly;
            x -= n * self.tilt;
            if y >= self.ly {
                y = 0.0;
            }
        }
        [self.wrap_x(x), y]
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

    /// The minimum image is unique only if `L_x > 4 R_max` (MODEL.md §2), and under Lees–Edwards
    /// also `L_y > 4 R_max`.
    pub fn check_width(&self, r_max: f64) -> Result<(), StateError> {
        if self.lx <= 4.0 * r_max {
            Err(format!(
                "box too narrow for the minimum image: L_x = {} <= 4 R_max = {}; use more bubbles or a larger system.aspect",
                self.lx,
                4.0 * r_max
            ).into())
        } else if self.periodic_y() && self.ly <= 4.0 * r_max {
            Err(format!(
                "box too low for the Lees–Edwards minimum image: L_y = {} <= 4 R_max = {}; use more bubbles or a smaller system.aspect",
                self.ly,
                4.0 * r_max
            ).into())
        } else {
            Ok(())
        }
    }
}

/// The row of images (periods of height `ly`) nearest to a height difference `dy`.
#[inline(always)]
pub fn nearest_row(dy: f64, ly: f64) -> f64 {
    round_fast(dy / ly)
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
        let b = SimBox::new(10.0, 5.0);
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

    fn sheared() -> SimBox {
        let mut b = SimBox::new(10.0, 8.0).with_boundary(Boundary::LeesEdwards);
        b.set_strain(0.37);
        b
    }

    #[test]
    fn lees_edwards_separation_is_the_same_for_every_image() {
        let b = sheared();
        let (a, c) = ([1.3, 7.6], [2.1, 0.3]);
        let d = b.separation(a, c);
        // across the top: c's image one row up sits at (x + tilt, y + L_y)
        let direct = [a[0] - (c[0] + b.tilt), a[1] - (c[1] + b.ly)];
        let direct = [direct[0] - b.lx * (direct[0] / b.lx).round(), direct[1]];
        assert!((d[0] - direct[0]).abs() < 1e-12 && (d[1] - direct[1]).abs() < 1e-12);
        for (m, n) in [(1.0, 0.0), (-2.0, 1.0), (3.0, -2.0), (0.0, 5.0)] {
            let img = [c[0] + m * b.lx + n * b.tilt, c[1] + n * b.ly];
            let e = b.separation(a, img);
            assert!(
                (e[0] - d[0]).abs() < 1e-9 && (e[1] - d[1]).abs() < 1e-12,
                "{m} {n}"
            );
            assert_eq!(b.image_row(a[1], img[1]), 1.0 - n);
        }
        // between plates y is not periodic and there is no row of images
        let p = SimBox::new(10.0, 8.0);
        assert_eq!(p.separation(a, c)[1], a[1] - c[1]);
        assert_eq!(p.image_row(a[1], c[1]), 0.0);
    }

    #[test]
    fn lees_edwards_wrap_lands_in_the_primary_cell_on_an_image() {
        let b = sheared();
        for p in [[3.0, 9.5], [-4.0, -0.5], [25.0, 17.0], [1.0, 2.0]] {
            let w = b.wrap(p);
            assert!(
                (0.0..b.lx).contains(&w[0]) && (0.0..b.ly).contains(&w[1]),
                "{p:?}"
            );
            let d = b.separation(p, w);
            assert!(d[0].abs() < 1e-9 && d[1].abs() < 1e-12, "{p:?} -> {w:?}");
        }
        assert!(b.check_width(1.8).is_ok());
        let low = SimBox::new(10.0, 6.0).with_boundary(Boundary::LeesEdwards);
        assert!(low.check_width(1.8).unwrap_err().0.contains("L_y"));
        assert!(SimBox::new(10.0, 6.0).check_width(1.8).is_ok());
    }
}
