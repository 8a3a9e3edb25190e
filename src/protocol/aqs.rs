//! Athermal quasistatic shear (SPEC 10): affine strain steps, each followed by relaxation
//! at fixed strain with the model's own overdamped dynamics until the largest interior force
//! is below a tolerance. This is the `gamma_dot -> 0` limit of constant-rate shear: the
//! states observed are the relaxed ones, and the relaxation time of a step (units tau_d) is
//! the zero-rate duration of whatever happened in it.

use super::{Advance, Protocol, ProtocolError, ProtocolKind, Relaxation, State};
use crate::dynamics::integrate::{Integrator, Tolerance};
use crate::dynamics::{Clock, Model};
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
    /// Positions before the last integration step and before the one before it (scratch,
    /// sized on first use).
    pub before: Vec<[f64; 2]>,
    pub before_last: Vec<[f64; 2]>,
}

/// The largest coordinate difference between two configurations.
fn max_gap(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p[0] - q[0]).abs().max((p[1] - q[1]).abs()))
        .fold(0.0, f64::max)
}

/// Whether the last relaxation step went nowhere (it moved no coordinate by more than
/// [`STILL`]) or back to where the step before started: explicit steps across the kinks of
/// the right-hand side (a contact at zero overlap, a drag weight at the end of its ramp)
/// can settle on such orbits and fixed points that are no force balance, and the energy
/// check above cannot see them. Measured, seed 2: at `aqs_step = 4e-4` the step to strain
/// 0.332 hopped for 1.9 million steps at |F| = 6e-6 with E constant to 16 digits (a bubble
/// held by a contact inside the drag ramp); at `5e-5` the step to 0.5796 took steps of
/// 71 tau_d that moved nothing, at |F| = 2.8e-5, until `aqs_max_relax`. Relaxing
/// monotonically, a step moves on from the one before; a shorter step breaks both.
fn stalled(pos: &[[f64; 2]], before: &[[f64; 2]], before_last: &[[f64; 2]], steps: u64) -> bool {
    let moved = max_gap(pos, before);
    moved < STILL || (steps >= 2 && max_gap(pos, before_last) < 0.5 * moved)
}

/// A relaxation step that moves no coordinate farther than this (units `<R>`, some
/// thousand times the round-off of unwrapped positions) went nowhere.
const STILL: f64 = 1e-10;

/// A step may raise `E` by this much relative to `|E|` (round-off of the sums) before it
/// is undone.
const ENERGY_ROUNDOFF: f64 = 1e-12;

fn total_energy(model: &Model) -> f64 {
    model.inter.energy + model.inter.wall_energy
}

impl Protocol for Aqs {
    fn kind(&self) -> ProtocolKind {
        ProtocolKind::Aqs
    }

    /// Relaxation runs at the state's strain: the Lees–Edwards images stay where it puts them.
    fn prepare(&self, state: &State, model: &mut Model) {
        model.clock = Clock {
            t0: 0.0,
            strain0: state.strain,
        };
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
        // the affine step: interior bubbles with the flow, the top plate by d L_y (or the
        // Lees–Edwards images)
        let ly = model.bx.ly;
        for (p, k) in state.pos.iter_mut().zip(&model.kinds) {
            match k {
                Kind::Interior => p[0] += d * p[1],
                Kind::Top => p[0] += d * ly,
                Kind::Bottom => {}
            }
        }
        state.strain = if landed { limit } else { state.strain + d };
        self.prepare(state, model);
        let strain = state.strain;
        let fail = |source| ProtocolError::Integration { strain, source };
        let before = integrator.counters();
        integrator.refresh(model, 0.0, &state.pos).map_err(fail)?;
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
            let (e0, t0) = (total_energy(model), time);
            std::mem::swap(&mut self.before_last, &mut self.before);
            self.before.clone_from(&state.pos);
            let h = integrator
                .step(model, &mut time, &mut state.pos, cap, self.tol)
                .map_err(fail)?;
            steps += 1;
            // At fixed strain the exact flow lowers E + E_wall monotonically
            // (dE/dt = -sum_i |F_i|^2 / (b N_i) in the mean-field form), but an explicit
            // method at its stability limit can settle on a period-2 orbit that its error
            // estimate does not see (measured: bubbles hopping between two points for
            // 10^5 tau_d with |F| = 6e-5). A step that raises the energy is undone and the
            // next one halved, which breaks the orbit.
            if total_energy(model) > e0 + ENERGY_ROUNDOFF * e0.abs() {
                state.pos.clone_from(&self.before);
                time = t0;
                integrator.refresh(model, time, &state.pos).map_err(fail)?;
                integrator.shorten(0.5 * h);
            } else if stalled(&state.pos, &self.before, &self.before_last, steps) {
                integrator.shorten(0.5 * h);
            }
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
