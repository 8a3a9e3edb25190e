//! The bubbles of a foam: positions, radii and which body each belongs to.

use super::geometry::SimBox;
use serde::{Deserialize, Serialize};

/// Which body a bubble belongs to (MODEL.md §4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Kind {
    /// Moves by the equations of motion.
    Interior,
    /// Glued to the bottom plate (at rest).
    Bottom,
    /// Glued to the top plate (moving at `gamma_dot L_y` in +x).
    Top,
}

impl Kind {
    /// The name in start and final files (`interior`, `bottom`, `top`).
    pub fn name(self) -> &'static str {
        match self {
            Kind::Interior => "interior",
            Kind::Bottom => "bottom",
            Kind::Top => "top",
        }
    }

    /// The kind named `s` ([`Kind::name`]); `None` for any other text.
    pub fn parse(s: &str) -> Option<Kind> {
        match s {
            "interior" => Some(Kind::Interior),
            "bottom" => Some(Kind::Bottom),
            "top" => Some(Kind::Top),
            _ => None,
        }
    }
}

/// A configuration of bubbles: the state the dynamics evolves.
#[derive(Debug, Clone, PartialEq)]
pub struct Foam {
    /// The box the bubbles live in.
    pub bx: SimBox,
    /// Centres (unwrapped in x), units `<R>`.
    pub pos: Vec<[f64; 2]>,
    /// Radii `R_i` (units ⟨R⟩).
    pub radii: Vec<f64>,
    /// Which body each bubble belongs to.
    pub kinds: Vec<Kind>,
}

impl Foam {
    /// Number of bubbles, `N_bub`.
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    /// Whether the foam has no bubble.
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// Number of bubbles of kind `k`.
    pub fn count(&self, k: Kind) -> usize {
        self.kinds.iter().filter(|&&x| x == k).count()
    }

    /// Bubbles touching a plate (`y_i < R_i` or `y_i > L_y - R_i`) become boundary bubbles
    /// (MODEL.md §5 step 3); the others are interior.
    pub fn assign_boundaries(&mut self) {
        for ((k, p), r) in self.kinds.iter_mut().zip(&self.pos).zip(&self.radii) {
            *k = if p[1] < *r {
                Kind::Bottom
            } else if p[1] > self.bx.ly - r {
                Kind::Top
            } else {
                Kind::Interior
            };
        }
    }
}
