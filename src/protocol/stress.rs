//! Stress-controlled shear (MODEL.md §10): the top plate is a rigid body pulled in +x by the
//! applied shear stress `sigma` (force per unit plate length) and held back by the foam and
//! by a drag of its own; overdamped, without inertia, so its velocity follows from the
//! balance of forces at every instant ([`PlateDrive`]):
//!
//! `zeta L_x V = sigma L_x + sum_{i in top} F_i,x`,
//!
//! with `F_i` the forces of the foam on the top plate's bubbles (units F0) and `zeta` the
//! plate's drag per unit length (units b / ⟨R⟩). The mean-field reference flow is the
//! plate's own: `gamma_dot = V / L_y` at every instant. Without the plate drag the balance
//! would be a constraint on positions (an index-2 differential-algebraic system) whose
//! plate velocity diverges when the foam yields; `zeta` regularises it and sets how fast the
//! plate answers (time ~ zeta L_y / G). In steady flow the foam's traction on the plate is
//! `sigma - zeta V` on average: the plate drag takes `zeta gamma_dot L_y` of the applied
//! stress (the foam's virial stress is lower still at high rates, by the stress that the
//! mean-field drag carries against the plate's flow). Under local drag the plate's contacts
//! add their drag to the balance ([`Model`]'s `driven_local`).
//!
//! The progress variable is the accumulated strain `int |d gamma|`, as under oscillation
//! (the plate may recoil), and a run also ends at `shear.duration`: below the yield stress
//! the strain creeps and stops, so a run to a strain would never end.

use super::{
    positive_key, Advance, Common, KeyError, Protocol, ProtocolError, ProtocolKind, ProtocolSpec,
    State,
};
use crate::dynamics::integrate::{Integrator, Tolerance, V2};
use crate::dynamics::{Drive, Model, PlateDrive};
use serde::{Deserialize, Serialize};

/// The keys of `protocol = "stress"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StressSpec {
    /// `shear.stress`: the applied shear stress `sigma` (units F0/⟨R⟩).
    pub stress: f64,
    /// `shear.plate_drag`: the plate's drag per unit length `zeta` (units b/⟨R⟩).
    pub plate_drag: f64,
    /// `shear.duration`: the run also ends at this time (units tau_d).
    pub duration: f64,
}

impl Default for StressSpec {
    fn default() -> StressSpec {
        StressSpec {
            stress: 5e-3,
            plate_drag: 0.05,
            duration: 1e5,
        }
    }
}

impl ProtocolSpec for StressSpec {
    fn keys(&self) -> &'static [(&'static str, &'static str)] {
        &[
            (
                "stress",
                "applied shear stress sigma on the top plate (force per unit plate length, units F0/<R>), > 0; shear.strain and shear.transient count accumulated strain",
            ),
            (
                "plate_drag",
                "drag of the top plate per unit length zeta (units b/<R>), > 0: the plate moves at V = (sigma + F_foam/L_x)/zeta; in steady flow it takes zeta V of the applied stress",
            ),
            (
                "duration",
                "the run also ends at this time (units tau_d), > 0: below the yield stress the strain stops growing",
            ),
        ]
    }

    fn check(&self) -> Result<(), KeyError> {
        positive_key("stress", self.stress)?;
        positive_key("plate_drag", self.plate_drag)?;
        positive_key("duration", self.duration)
    }

    /// No rate is imposed, so no error per unit strain either.
    fn build(&self, run: &Common, lx: f64) -> Box<dyn Protocol> {
        Box::new(Stress {
            drive: PlateDrive {
                force: self.stress * lx,
                drag: self.plate_drag * lx,
            },
            duration: self.duration,
            tol: run.tolerance(0.0),
            before: Vec::new(),
        })
    }

    /// Not imposed: the plate's rate follows from the stress.
    fn imposed_rate(&self, _rate: f64) -> f64 {
        0.0
    }

    fn drives_plate(&self) -> bool {
        true
    }
}

/// Shear under a constant applied stress.
pub struct Stress {
    /// The drive the model evaluates the plate's velocity with.
    pub drive: PlateDrive,
    /// The run ends at this time (units tau_d) if it has not reached its strain.
    pub duration: f64,
    /// Error allowed per step: `integrator.tol` alone (no rate is imposed, so
    /// `tol_strain` does not enter).
    pub tol: Tolerance,
    /// Positions before a step that may be taken again (scratch, sized on first use).
    pub before: Vec<V2>,
}

/// A state this close to the limit (relative to `1 + limit`) lands on it.
const LANDING: f64 = 1e-9;
/// Steps taken again, shorter, when one passed the limit; the last try is kept.
const RETRIES: u32 = 4;

impl Protocol for Stress {
    fn kind(&self) -> ProtocolKind {
        ProtocolKind::Stress
    }

    fn prepare(&self, _state: &State, model: &mut Model) {
        model.set_drive(Drive::plate(self.drive));
    }

    fn strain_is_a_result(&self) -> bool {
        true
    }

    fn ended(&self, state: &State) -> bool {
        state.t >= self.duration
    }

    /// One accepted step, landing on `limit` (accumulated strain) when it would pass it:
    /// the plate's speed is not known in advance, so a step that passes the limit is taken
    /// again from its start, shortened by the secant `h (limit - p0) / (p1 - p0)`.
    fn advance(
        &mut self,
        state: &mut State,
        model: &mut Model,
        integrator: &mut dyn Integrator,
        limit: f64,
    ) -> Result<Advance, ProtocolError> {
        let (t0, p0) = (state.t, state.strain);
        let fail = |source| ProtocolError::Integration { strain: p0, source };
        self.before.clone_from(&state.pos);
        // aim at the limit with the plate's present speed (the integrator's velocity at
        // the state, which a restored run recomputes to the same bits), and never past
        // the duration
        let to_end = self.duration - t0;
        let rate = model
            .top_plate_velocity(integrator.velocity())
            .map_or(0.0, |v| v.abs() / model.bx.ly);
        let mut cap = if rate > 0.0 {
            to_end.min((limit - p0) / rate)
        } else {
            to_end
        };
        let mut tries = 0;
        loop {
            let h = integrator
                .step(model, &mut state.t, &mut state.pos, cap, self.tol)
                .map_err(fail)?;
            let p1 = p0 + model.shear_since(&state.pos, &self.before).abs();
            let past = p1 - limit > LANDING * (1.0 + limit);
            if past && tries < RETRIES && p1 > p0 {
                tries += 1;
                state.pos.clone_from(&self.before);
                state.t = t0;
                integrator
                    .refresh(model, state.t, &state.pos)
                    .map_err(fail)?;
                cap = h * (limit - p0) / (p1 - p0);
                continue;
            }
            // after the retries a step may still pass the limit (never seen: the secant
            // converges in one or two); its strain is then its own
            let landed = !past && (limit - p1).abs() <= LANDING * (1.0 + limit);
            state.strain = if landed { limit } else { p1 };
            if h == to_end {
                // exactly on the end, whatever the rounding of t + h
                state.t = self.duration;
            }
            state.steps += 1;
            return Ok(Advance {
                h: state.t - t0,
                landed,
                relaxation: None,
            });
        }
    }
}
