//! Shear at a constant rate between the plates (MODEL.md §5): `gamma = gamma_dot t`.

use super::{Advance, Protocol, ProtocolError, ProtocolKind, State};
use crate::dynamics::integrate::{Integrator, Tolerance};
use crate::dynamics::{Drive, Model};

/// Constant-rate shear: one accepted integration step per advance.
pub struct Rate {
    /// `gamma_dot` (units 1/tau_d).
    pub rate: f64,
    pub tol: Tolerance,
}

impl Protocol for Rate {
    fn kind(&self) -> super::ProtocolKind {
        ProtocolKind::Rate
    }

    fn prepare(&self, _state: &State, model: &mut Model) {
        model.set_drive(Drive::rate(self.rate));
    }

    fn progress_at(&self, t: f64) -> Option<f64> {
        Some(self.rate * t)
    }

    fn advance(
        &mut self,
        state: &mut State,
        model: &mut Model,
        integrator: &mut dyn Integrator,
        limit: f64,
    ) -> Result<Advance, ProtocolError> {
        let t_target = limit / self.rate;
        let cap = t_target - state.t;
        let strain = state.strain;
        let h = integrator
            .step(model, &mut state.t, &mut state.pos, cap, self.tol)
            .map_err(|source| ProtocolError::Integration { strain, source })?;
        let landed = h == cap;
        if landed {
            // exactly on the grid, whatever the rounding of t + h
            state.t = t_target;
            state.strain = limit;
        } else {
            state.strain = self.rate * state.t;
        }
        state.steps += 1;
        Ok(Advance {
            h,
            landed,
            relaxation: None,
        })
    }
}
