//! Athermal quasistatic shear (SPEC 10): affine strain steps, each followed by relaxation
//! at fixed strain with the model's own overdamped dynamics until the largest interior force
//! is below a tolerance. This is the `gamma_dot -> 0` limit of constant-rate shear: the
//! states observed are the relaxed ones, and the relaxation time of a step (units tau_d) is
//! the zero-rate duration of whatever happened in it.

use super::{Advance, Protocol, ProtocolError, ProtocolKind, Relaxation, State};
use crate::dynamics::integrate::{Integrator, Tolerance};
use crate::dynamics::Model;
use crate::model::Kind;

/// Quasistatic shear in steps of `step`.
pub struct Aqs {
    /// Strain of each affine step.
    pub step: f64,
    /// A state is relaxed when the largest interior force is below this (units F0).
    pub force_tol: f64,
    /// Limit on one step's relaxation time (units tau_d).
    pub max_relax: f64,
    /// Error allowed per integration step of the relaxation.
    pub tol: Tolerance,
}

impl Protocol for Aqs {
    fn kind(&self) -> ProtocolKind {
        ProtocolKind::Aqs
    }

    fn advance(
        &mut self,
        state: &mut State,
        model: &mut Model,
        integrator: &mut dyn Integrator,
        limit: f64,
    ) -> Result<Advance, ProtocolError> {
        debug_assert_eq!(model.shear.rate, 0.0, "relaxation at fixed strain");
        let d = self.step.min(limit - state.strain);
        let landed = d == limit - state.strain;
        // the affine step: interior bubbles with the flow, the top plate by d L_y
        let ly = model.bx.ly;
        for (p, k) in state.pos.iter_mut().zip(&model.kinds) {
            match k {
                Kind::Interior => p[0] += d * p[1],
                Kind::Top => p[0] += d * ly,
                Kind::Bottom => {}
            }
        }
        state.strain = if landed { limit } else { state.strain + d };
        let strain = state.strain;
        let fail = |source| ProtocolError::Integration { strain, source };
        let before = integrator.counters();
        integrator.refresh(model, &state.pos).map_err(fail)?;
        let mut time = 0.0;
        let mut steps = 0u64;
        while model.inter.max_interior_force >= self.force_tol {
            if time >= self.max_relax {
                return Err(ProtocolError::NotRelaxed {
                    strain,
                    time,
                    max_force: model.inter.max_interior_force,
                    force_tol: self.force_tol,
                });
            }
            let cap = self.max_relax - time;
            integrator
                .step(model, &mut time, &mut state.pos, cap, self.tol)
                .map_err(fail)?;
            steps += 1;
        }
        state.t += time;
        state.steps += 1;
        let after = integrator.counters();
        Ok(Advance {
            h: time,
            landed,
            relaxation: Some(Relaxation {
                time,
                steps,
                rhs_evaluations: after.rhs_evaluations - before.rhs_evaluations,
                max_force: model.inter.max_interior_force,
            }),
        })
    }
}
