//! Shear at a constant rate between the plates (MODEL.md §5): `gamma = gamma_dot t`.

use super::{
    Advance, Common, KeyError, Protocol, ProtocolError, ProtocolKind, ProtocolSpec, State,
};
use crate::dynamics::integrate::{Integrator, Method, Tolerance};
use crate::dynamics::{Drive, Model};
use crate::model::StateError;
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
        Box::new(Rate::new(run.rate, run.tolerance(run.rate)))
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

/// Constant-rate shear: one accepted integration step per advance, the strain
/// `gamma = strain0 + gamma_dot (t - t0)` from its origin `(t0, strain0)`.
pub struct Rate {
    /// `gamma_dot` (units 1/tau_d).
    rate: f64,
    /// Error allowed per step: `tol + tol_strain gamma_dot h` for a step `h`.
    tol: Tolerance,
    /// Where this rate began: `(0, 0)` for a run at one rate (then `strain0 + rate (t -
    /// t0)` is `rate t` to the bit), the state of a change of rate otherwise.
    origin: (f64, f64),
}

impl Rate {
    /// Shear at `rate` from time and strain 0.
    pub fn new(rate: f64, tol: Tolerance) -> Rate {
        Rate::from(rate, tol, (0.0, 0.0))
    }

    /// Shear at `rate` from `(t0, strain0)` on: a change of rate at that state.
    pub fn from(rate: f64, tol: Tolerance, origin: (f64, f64)) -> Rate {
        Rate { rate, tol, origin }
    }

    /// The strain at time `t`.
    fn strain_at(&self, t: f64) -> f64 {
        let (t0, g0) = self.origin;
        g0 + self.rate * (t - t0)
    }
}

impl Protocol for Rate {
    fn kind(&self) -> super::ProtocolKind {
        ProtocolKind::Rate
    }

    fn prepare(&self, _state: &State, model: &mut Model) {
        let (t0, strain0) = self.origin;
        model.set_drive(Drive {
            rate: self.rate,
            clock: crate::dynamics::Clock { t0, strain0 },
            plate: None,
        });
    }

    fn progress_at(&self, t: f64) -> Option<f64> {
        Some(self.strain_at(t))
    }

    /// The origin of a changed rate (nothing for a run at one rate, as before).
    fn save(&self) -> serde_json::Value {
        if self.origin == (0.0, 0.0) {
            serde_json::Value::Null
        } else {
            serde_json::json!({ "origin": [self.origin.0, self.origin.1] })
        }
    }

    fn restore(&mut self, state: serde_json::Value) -> Result<(), StateError> {
        if state.is_null() {
            self.origin = (0.0, 0.0);
            return Ok(());
        }
        let o = state["origin"]
            .as_array()
            .and_then(|a| Some((a.first()?.as_f64()?, a.get(1)?.as_f64()?)))
            .filter(|(t, g)| t.is_finite() && g.is_finite())
            .ok_or_else(|| StateError(format!("rate state {state} has no finite origin")))?;
        self.origin = o;
        Ok(())
    }

    fn advance(
        &mut self,
        state: &mut State,
        model: &mut Model,
        integrator: &mut dyn Integrator,
        limit: f64,
    ) -> Result<Advance, ProtocolError> {
        let (t0, g0) = self.origin;
        let t_target = t0 + (limit - g0) / self.rate;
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
            state.strain = self.strain_at(state.t);
        }
        state.steps += 1;
        Ok(Advance {
            h,
            landed,
            relaxation: None,
        })
    }
}
