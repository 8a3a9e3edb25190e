//! Mean-field dissipation (paper eq. 4, SPEC 4): drag against the affine flow.

use super::{Dissipation, DynamicsError, Shear};
use crate::model::contacts::NeighbourList;
use crate::model::forces::Interactions;
use crate::model::Kind;

/// Mean-field drag (paper eq. 4, SPEC 4): `v_i = gamma_dot y_i x_hat + F_i / (b N_i)`, with
/// `N_i` the weighted neighbour count including overlapped plates; a bubble with no contact
/// follows the affine flow.
#[derive(Debug, Clone, Copy, Default)]
pub struct MeanField;

/// The mean-field velocity of one bubble of kind `kind` at height `y` with total force `f`
/// and weighted neighbour count `n`; boundary bubbles move with their plates.
#[inline(always)]
pub fn velocity(kind: Kind, y: f64, f: [f64; 2], n: f64, shear: Shear) -> [f64; 2] {
    match kind {
        Kind::Bottom => [0.0, 0.0],
        Kind::Top => [shear.plate_velocity(true), 0.0],
        Kind::Interior => {
            let a = shear.affine(y);
            if n > 0.0 {
                let inv = 1.0 / n;
                [a + f[0] * inv, f[1] * inv]
            } else {
                [a, 0.0]
            }
        }
    }
}

impl Dissipation for MeanField {
    fn pointwise(&self) -> bool {
        true
    }

    fn velocities(
        &mut self,
        pos: &[[f64; 2]],
        kinds: &[Kind],
        _nlist: &NeighbourList,
        inter: &Interactions,
        shear: Shear,
        vel: &mut [[f64; 2]],
    ) -> Result<(), DynamicsError> {
        for i in 0..pos.len() {
            vel[i] = velocity(kinds[i], pos[i][1], inter.force[i], inter.drag[i], shear);
        }
        super::check_finite(vel)
    }
}
