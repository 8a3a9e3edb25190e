//! Mean-field dissipation (paper eq. 4, SPEC 4): drag against the affine flow.

use super::{Dissipation, DynamicsError, Shear};
use crate::model::contacts::NeighbourList;
use crate::model::forces::Interactions;
use crate::model::Kind;

/// Mean-field drag (paper eq. 4, SPEC 4, 10): `v_i = gamma_dot y_i x_hat + F_i / (b (N_i +
/// eps))`, with `N_i` the weighted neighbour count including overlapped plates and `eps`
/// the background drag against the affine flow; a bubble with no contact follows the affine
/// flow.
///
/// With `eps = 0` (SPEC 4's model) the velocity of a bubble whose only contact is forming
/// jumps by `k delta_w` at touching (`F / N = k delta / (delta / delta_w)`), whatever the
/// ramp; with `eps > 0` it is continuous there, `(k delta) / (eps + delta / delta_w) -> 0`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MeanField {
    /// `eps` (`dynamics.background_drag`), in units of the drag of one full contact.
    pub background_drag: f64,
}

impl MeanField {
    /// The mean-field velocity of one bubble of kind `kind` at height `y` with total force
    /// `f` and weighted neighbour count `n`; boundary bubbles move with their plates.
    #[inline(always)]
    pub fn velocity(&self, kind: Kind, y: f64, f: [f64; 2], n: f64, shear: Shear) -> [f64; 2] {
        match kind {
            Kind::Bottom => [0.0, 0.0],
            Kind::Top => [shear.plate_velocity(true), 0.0],
            Kind::Interior => {
                let a = shear.affine(y);
                let n = n + self.background_drag;
                if n > 0.0 {
                    let inv = 1.0 / n;
                    [a + f[0] * inv, f[1] * inv]
                } else {
                    [a, 0.0]
                }
            }
        }
    }
}

impl Dissipation for MeanField {
    fn as_mean_field(&self) -> Option<MeanField> {
        Some(*self)
    }

    fn velocities(
        &mut self,
        pos: &[[f64; 2]],
        kinds: &[Kind],
        _nlist: &NeighbourList,
        inter: &Interactions,
        shear: Shear,
        vel: &mut [[f64; 2]],
        _observed: bool,
    ) -> Result<(), DynamicsError> {
        for i in 0..pos.len() {
            vel[i] = self.velocity(kinds[i], pos[i][1], inter.force[i], inter.drag[i], shear);
        }
        super::check_finite(vel)
    }
}
