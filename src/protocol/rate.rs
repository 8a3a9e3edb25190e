//! Shear at a constant rate between the plates (MODEL.md §5): `gamma = gamma_dot t`.

use super::{
    Advance, Common, KeyError, Protocol, ProtocolError, ProtocolKind, ProtocolSpec, State,
};
use crate::dynamics::integrate::{Integrator, Method, Tolerance};
use crate::dynamics::{Drive, Model};
use serde::{Deserialize, Serialize};

/// `protocol = "rate"` has no keys of its own: its rate is `shear.rate`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RateSpec {}

impl ProtocolSpec for RateSpec {
    fn keys(&self) -> &'static [(&'static str, &'static str)] {
        &[]
    }

    fn check(&self) -> Result<(), KeyError> {
        Ok(())
    }

    fn build(&self, run: &Common, _lx: f64) -> Box<dyn Protocol> {
        Box::new(Rate {
            rate: run.rate,
            tol: run.tolerance(run.rate),
        })
    }

    fn imposed_rate(&self, rate: f64) -> f64 {
        rate
    }

    fn default_method(&self, at_rate: Method) -> Method {
        at_rate
    }

    fn min_states(&self, strain: f64, rate: f64, h_max: f64) -> f64 {
        strain / (rate * h_max)
    }

    /// Below 1e-3 the steps per strain grow, as about `rate^-0.5` at 900 bubbles
    /// (BENCHMARKS.md, cost against rate: 95x from 1e-3 to 1e-7 mean-field).
    fn seconds_per_bubble_strain(&self, law: f64, rate: f64) -> f64 {
        law * (1e-3 / rate).max(1.0).sqrt()
    }
}

/// Constant-rate shear: one accepted integration step per advance.
pub struct Rate {
    /// `gamma_dot` (units 1/tau_d).
    pub rate: f64,
    /// Error allowed per step: `tol + tol_strain gamma_dot h` for a step `h`.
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
