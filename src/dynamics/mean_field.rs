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

impl Dissipation for MeanField {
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
            if kinds[i] != Kind::Interior {
                continue;
            }
            let n = inter.drag[i];
            let f = inter.force[i];
            vel[i] = if n > 0.0 {
                [shear.affine(pos[i][1]) + f[0] / n, f[1] / n]
            } else {
                [shear.affine(pos[i][1]), 0.0]
            };
        }
        Ok(())
    }
}
