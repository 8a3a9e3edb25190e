//! Athermal quasistatic shear (MODEL.md §10): the `gamma_dot -> 0` limit of constant-rate shear,
//! observed on a sequence of minima of `E + E_wall`, with the relaxation time of each event
//! (units tau_d) as its zero-rate duration. Two methods reach the same minima
//! (`shear.aqs_method`):
//!
//! * `dynamics`: affine strain steps of `aqs_step`, each followed by relaxation at fixed
//!   strain with the model's own overdamped dynamics until the largest interior force is
//!   below `aqs_force_tol`.
//! * `continuation` (the default): the stable branch of minima is followed by Newton's
//!   method on the energy in steps of at most `aqs_step` ([`super::continuation`]); where it
//!   ends (a saddle-node or another loss of stability) the instability is located in strain
//!   to `aqs_resolution`, the last stable state is recorded, and the state just past it is
//!   relaxed with the model's own dynamics, as the first method relaxes every step, until
//!   Newton can finish in the new basin. Only there does the dissipation form matter.

use super::continuation::{energy, shear_affine, Branch, BranchState, Followed};
use super::{
    check_key, positive_key, Advance, Common, KeyError, Protocol, ProtocolError, ProtocolKind,
    ProtocolSpec, Relaxation, State,
};
use crate::dynamics::integrate::{IntegrationError, Integrator, Tolerance};
use crate::dynamics::{Clock, Drive, Model};
use crate::model::cancel;
use crate::model::StateError;
use serde::{Deserialize, Serialize};
use std::fmt;

/// `shear.aqs_method`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum AqsMethod {
    /// Newton along stable branches, the dynamics only through instabilities.
    #[default]
    Continuation,
    /// Affine steps, each relaxed with the dynamics.
    Dynamics,
}

impl fmt::Display for AqsMethod {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            AqsMethod::Continuation => "continuation",
            AqsMethod::Dynamics => "dynamics",
        })
    }
}

/// The keys of `protocol = "aqs"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AqsSpec {
    /// `shear.aqs_step`: the strain of each affine step, the longest step along a branch.
    pub aqs_step: f64,
    /// `shear.aqs_force_tol`: a state is relaxed below this largest force (units F0).
    pub aqs_force_tol: f64,
    /// `shear.aqs_max_relax`: the limit on one relaxation's time (units tau_d).
    pub aqs_max_relax: f64,
    /// `shear.aqs_resolution`: the strain within which an instability is located.
    pub aqs_resolution: f64,
    /// `shear.aqs_method`.
    pub aqs_method: AqsMethod,
}

impl Default for AqsSpec {
    fn default() -> AqsSpec {
        AqsSpec {
            aqs_step: 1e-4,
            aqs_force_tol: 1e-6,
            aqs_max_relax: 1e7,
            aqs_resolution: 1e-6,
            aqs_method: AqsMethod::default(),
        }
    }
}

/// The smallest `shear.aqs_force_tol`: measured on 64 bubbles, both AQS methods relax to
/// 1e-12, and the dynamics does not reach 1e-13 in minutes.
pub const MIN_AQS_FORCE_TOL: f64 = 1e-12;

/// `dynamics.background_drag` under AQS when not given. Without it a bubble whose
/// contacts all lie inside the drag ramp has a mobility `~ delta_w / overlap`, the
/// relaxation is stiff and RKC crawls: measured on 144 bubbles, aqs_step 4e-4, seed 2, one
/// step at strain 0.3556 took 1.5 million integration steps (27.6 million evaluations,
/// 1e5 tau_d); with 1e-3 the whole strain 1 took 8.4 s, no step more than 324 integration
/// steps. The drag changes relaxation paths, not the minima.
pub const AQS_BACKGROUND_DRAG: f64 = 1e-3;

impl ProtocolSpec for AqsSpec {
    fn keys(&self) -> &'static [(&'static str, &'static str)] {
        &[
            (
                "aqs_step",
                "strain of each affine step, > 0; default from the convergence study in docs/VALIDATION.md",
            ),
            (
                "aqs_force_tol",
                "a step is relaxed when the largest interior force is below this (units F0), >= 1e-12",
            ),
            (
                "aqs_max_relax",
                "limit on the relaxation time of one step (units tau_d), > 0",
            ),
            (
                "aqs_resolution",
                "aqs_method = continuation: strain within which an instability is located, in (0, aqs_step]",
            ),
            (
                "aqs_method",
                "continuation (Newton along stable branches of minima, each instability located to aqs_resolution and relaxed with the model's dynamics) | dynamics (affine steps of aqs_step, each relaxed with the model's dynamics)",
            ),
        ]
    }

    fn check(&self) -> Result<(), KeyError> {
        positive_key("aqs_step", self.aqs_step)?;
        positive_key("aqs_force_tol", self.aqs_force_tol)?;
        positive_key("aqs_max_relax", self.aqs_max_relax)?;
        positive_key("aqs_resolution", self.aqs_resolution)?;
        let step = self.aqs_step;
        check_key(
            self.aqs_resolution <= step,
            "aqs_resolution",
            self.aqs_resolution,
            &format!("must be <= shear.aqs_step = {step}"),
        )?;
        check_key(
            self.aqs_force_tol >= MIN_AQS_FORCE_TOL,
            "aqs_force_tol",
            self.aqs_force_tol,
            &format!(
                "must be >= {MIN_AQS_FORCE_TOL:e}: below it the round-off of the forces \
                 (~1e-16 of each contact force, summed over the contacts and bubbles) \
                 and of the energy keeps a relaxation from ever ending"
            ),
        )
    }

    /// A strain step of `aqs_step` may err by `tol + tol_strain aqs_step` in all.
    fn build(&self, run: &Common, _lx: f64) -> Box<dyn Protocol> {
        Box::new(Aqs {
            step: self.aqs_step,
            force_tol: self.aqs_force_tol,
            max_relax: self.aqs_max_relax,
            tol: Tolerance::absolute(run.tol + run.tol_strain * self.aqs_step),
            method: self.aqs_method,
            branch: Branch::new(self.aqs_resolution, self.aqs_force_tol),
            pending: None,
            before: Vec::new(),
            before_last: Vec::new(),
            origin: Vec::new(),
        })
    }

    /// Relaxation at fixed strain: none.
    fn imposed_rate(&self, _rate: f64) -> f64 {
        0.0
    }

    fn background_drag(&self) -> Option<f64> {
        Some(AQS_BACKGROUND_DRAG)
    }

    fn relaxes(&self) -> bool {
        true
    }

    fn min_states(&self, strain: f64, _rate: f64, _h_max: f64) -> f64 {
        strain / self.aqs_step
    }

    /// [`AQS_SECONDS_PER_BUBBLE_STRAIN`] at `aqs_step = 1e-4`, as `1e-4 / aqs_step`.
    fn seconds_per_bubble_strain(&self, _law: f64, _rate: f64) -> f64 {
        AQS_SECONDS_PER_BUBBLE_STRAIN * 1e-4 / self.aqs_step
    }
}

/// Seconds per bubble per unit of strain under AQS at `aqs_step = 1e-4`, measured with
/// `foam run` (5 s), rounded up.
pub const AQS_SECONDS_PER_BUBBLE_STRAIN: f64 = 6.0;

/// Quasistatic shear in steps of `step`.
pub struct Aqs {
    /// Strain of each affine step (dynamics), the longest step along a branch
    /// (continuation).
    pub step: f64,
    /// A state is relaxed when the largest interior force is below this (units F0).
    pub force_tol: f64,
    /// Limit on one relaxation's time (units tau_d).
    pub max_relax: f64,
    /// Error allowed per integration step of the relaxation.
    pub tol: Tolerance,
    /// How each step reaches its minimum (`shear.aqs_method`).
    pub method: AqsMethod,
    /// The branch follower (continuation).
    pub branch: Branch,
    /// An instability located just before this strain: the next advance relaxes there.
    pub pending: Option<f64>,
    /// Positions before the last integration step of a relaxation, also those before a
    /// Newton attempt that may be undone (units ⟨R⟩; scratch, sized on first use).
    pub before: Vec<[f64; 2]>,
    /// Positions before the integration step before the last, to detect a relaxation
    /// hopping back and forth (units ⟨R⟩; scratch).
    pub before_last: Vec<[f64; 2]>,
    /// The minimum a step of the continuation that Newton could not follow started from,
    /// restored when the dynamics leaves the branch (units ⟨R⟩; scratch).
    pub origin: Vec<[f64; 2]>,
}

/// What a checkpoint keeps of the continuation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
struct Saved {
    pending: Option<f64>,
    branch: BranchState,
    certified: Option<f64>,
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

/// During the continuation's relaxation of an event, Newton is tried in the new basin
/// once the largest force is below this (units F0) and then every [`NEWTON_EVERY`]
/// integration steps: the dynamics decides where the event goes, not how the last
/// exponential tail of its relaxation ends.
const NEWTON_BELOW: f64 = 1e-3;
const NEWTON_EVERY: u64 = 8;

impl Aqs {
    /// Relaxes `state` at its strain with the model's dynamics until the largest interior
    /// force is below the tolerance (or, with `newton`, until Newton's method certifies a
    /// minimum from where the dynamics got to).
    fn relax(
        &mut self,
        state: &mut State,
        model: &mut Model,
        integrator: &mut dyn Integrator,
        newton: bool,
    ) -> Result<Relaxation, ProtocolError> {
        let strain = state.strain;
        let fail = |source| ProtocolError::Integration { strain, source };
        let before = integrator.counters();
        integrator.refresh(model, 0.0, &state.pos).map_err(fail)?;
        let mut time = 0.0;
        let mut steps = 0u64;
        let mut extra_evaluations = 0u64;
        while model.inter.max_interior_force >= self.force_tol {
            if cancel::requested() {
                return Err(ProtocolError::Interrupted { strain });
            }
            if time >= self.max_relax {
                return Err(ProtocolError::NotRelaxed {
                    strain,
                    time,
                    max_force: model.inter.max_interior_force,
                    force_tol: self.force_tol,
                });
            }
            if newton
                && model.inter.max_interior_force < NEWTON_BELOW
                && steps.is_multiple_of(NEWTON_EVERY)
            {
                self.before.clone_from(&state.pos);
                let w = self.branch.work;
                let certified = self
                    .branch
                    .newton(model, &mut state.pos, false)
                    .map_err(|e| fail(IntegrationError::Dynamics(e)))?;
                extra_evaluations += self.branch.work.force_evaluations - w.force_evaluations;
                if certified {
                    break;
                }
                state.pos.clone_from(&self.before);
                integrator.refresh(model, time, &state.pos).map_err(fail)?;
            }
            let cap = self.max_relax - time;
            let (e0, t0) = (energy(model), time);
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
            if energy(model) > e0 + ENERGY_ROUNDOFF * e0.abs() {
                state.pos.clone_from(&self.before);
                time = t0;
                integrator.refresh(model, time, &state.pos).map_err(fail)?;
                integrator.shorten(0.5 * h);
            } else if stalled(&state.pos, &self.before, &self.before_last, steps) {
                integrator.shorten(0.5 * h);
            }
        }
        state.t += time;
        let after = integrator.counters();
        Ok(Relaxation {
            time,
            steps,
            rhs_evaluations: after.rhs_evaluations - before.rhs_evaluations + extra_evaluations,
            max_force: model.inter.max_interior_force,
        })
    }

    /// An affine step to `target` and its relaxation (the dynamics method).
    fn affine_step(
        &mut self,
        state: &mut State,
        model: &mut Model,
        integrator: &mut dyn Integrator,
        target: f64,
    ) -> Result<Relaxation, ProtocolError> {
        shear_affine(&mut state.pos, model, target - state.strain);
        state.strain = target;
        self.prepare(state, model);
        self.relax(state, model, integrator, false)
    }

    /// The continuation: follows the branch to `target`; or records the last stable state
    /// before an instability it located, whose relaxation from just past it the next
    /// advance makes (or this one, when there is no state between).
    fn continue_branch(
        &mut self,
        state: &mut State,
        model: &mut Model,
        integrator: &mut dyn Integrator,
        target: f64,
    ) -> Result<Relaxation, ProtocolError> {
        let fail = |strain, e| ProtocolError::Integration {
            strain,
            source: IntegrationError::Dynamics(e),
        };
        let (start, work) = (state.strain, self.branch.work);
        let mut time = (0.0, 0u64, 0u64);
        let mut unrelaxed = false;
        let past = match self.pending.take() {
            Some(past) => past,
            None => loop {
                let followed = self
                    .branch
                    .follow(model, &mut state.pos, state.strain, target)
                    .map_err(|e| fail(state.strain, e))?;
                match followed {
                    Followed::Reached => {
                        state.strain = target;
                        return self.certified(state, model, integrator, work, time);
                    }
                    Followed::Unrelaxed if unrelaxed => {
                        // the dynamics relaxed a state that Newton does not certify (a
                        // floppy mode, a contact at zero overlap): this step as the
                        // dynamics method takes it (measured, seed 2, strain 0.035: the
                        // two otherwise handed the state back and forth for ever)
                        self.branch.forget();
                        let mut r = self.affine_step(state, model, integrator, target)?;
                        let w = self.branch.work;
                        r.time += time.0;
                        r.steps += time.1 + w.newton_iterations - work.newton_iterations;
                        r.rhs_evaluations += time.2 + w.force_evaluations - work.force_evaluations;
                        return Ok(r);
                    }
                    Followed::Unrelaxed => {
                        unrelaxed = true;
                        let r = self.relax(state, model, integrator, true)?;
                        time = (
                            time.0 + r.time,
                            time.1 + r.steps,
                            time.2 + r.rhs_evaluations,
                        );
                    }
                    Followed::Stuck { strain, tried } => {
                        // what the dynamics makes of the step: if the foam stays on the
                        // branch, Newton met a kink; if not, the instability is located
                        self.origin.clone_from(&state.pos);
                        let drive = model.drive();
                        shear_affine(&mut state.pos, model, tried - strain);
                        state.strain = tried;
                        self.prepare(state, model);
                        let r = self.relax(state, model, integrator, true)?;
                        time = (
                            time.0 + r.time,
                            time.1 + r.steps,
                            time.2 + r.rhs_evaluations,
                        );
                        if self
                            .branch
                            .continues(&self.origin, &state.pos, tried - strain)
                        {
                            self.branch.forget();
                            if tried >= target {
                                return self.certified(state, model, integrator, work, time);
                            }
                            continue;
                        }
                        state.t -= r.time;
                        time.0 -= r.time;
                        state.pos.clone_from(&self.origin);
                        model.set_drive(drive);
                        let (lo, hi) = self
                            .branch
                            .locate(model, &mut state.pos, strain, tried)
                            .map_err(|e| fail(strain, e))?;
                        state.strain = lo;
                        self.prepare(state, model);
                        if lo > start {
                            self.pending = Some(hi);
                            return self.certified(state, model, integrator, work, time);
                        }
                        break hi;
                    }
                }
            },
        };
        // just past an instability: the dynamics relaxes the event, Newton finishes it
        let at = past.min(target).max(state.strain);
        shear_affine(&mut state.pos, model, at - state.strain);
        state.strain = at;
        self.prepare(state, model);
        self.branch.forget();
        let mut relaxed = self.relax(state, model, integrator, true)?;
        integrator
            .refresh(model, 0.0, &state.pos)
            .map_err(|source| ProtocolError::Integration { strain: at, source })?;
        relaxed.time += time.0;
        relaxed.steps += time.1;
        relaxed.rhs_evaluations += time.2;
        Ok(relaxed)
    }

    /// The record of a certified minimum (or one the dynamics relaxed to on the branch):
    /// its velocities (zero, to the force tolerance) and observed interactions, and the
    /// work since `work` besides the relaxation `time` (time, steps, evaluations).
    fn certified(
        &mut self,
        state: &mut State,
        model: &mut Model,
        integrator: &mut dyn Integrator,
        work: super::continuation::Work,
        time: (f64, u64, u64),
    ) -> Result<Relaxation, ProtocolError> {
        let strain = state.strain;
        integrator
            .refresh(model, 0.0, &state.pos)
            .map_err(|source| ProtocolError::Integration { strain, source })?;
        let w = self.branch.work;
        Ok(Relaxation {
            time: time.0,
            steps: w.newton_iterations - work.newton_iterations + time.1,
            rhs_evaluations: w.force_evaluations - work.force_evaluations + time.2 + 1,
            max_force: model.inter.max_interior_force,
        })
    }
}

impl Protocol for Aqs {
    fn kind(&self) -> ProtocolKind {
        ProtocolKind::Aqs
    }

    /// Relaxation runs at the state's strain: the Lees–Edwards images stay where it puts them.
    fn prepare(&self, state: &State, model: &mut Model) {
        model.set_drive(Drive {
            rate: 0.0,
            clock: Clock {
                t0: 0.0,
                strain0: state.strain,
            },
            plate: None,
        });
    }

    fn advance(
        &mut self,
        state: &mut State,
        model: &mut Model,
        integrator: &mut dyn Integrator,
        limit: f64,
    ) -> Result<Advance, ProtocolError> {
        debug_assert_eq!(model.drive().rate, 0.0, "relaxation at fixed strain");
        self.prepare(state, model);
        let target = (state.strain + self.step).min(limit);
        let relaxation = match self.method {
            AqsMethod::Dynamics => self.affine_step(state, model, integrator, target)?,
            AqsMethod::Continuation => self.continue_branch(state, model, integrator, target)?,
        };
        state.steps += 1;
        Ok(Advance {
            h: relaxation.time,
            landed: state.strain == limit,
            relaxation: Some(relaxation),
        })
    }

    fn save(&self) -> serde_json::Value {
        match self.method {
            AqsMethod::Dynamics => serde_json::Value::Null,
            AqsMethod::Continuation => serde_json::to_value(Saved {
                pending: self.pending,
                branch: self.branch.state.clone(),
                certified: self.branch.certified(),
            })
            .expect("the continuation state serialises"),
        }
    }

    fn restore(&mut self, state: serde_json::Value) -> Result<(), StateError> {
        if self.method == AqsMethod::Dynamics || state.is_null() {
            return Ok(());
        }
        let s: Saved =
            serde_json::from_value(state).map_err(|e| format!("continuation state: {e}"))?;
        self.pending = s.pending;
        self.branch.resume(s.branch, s.certified);
        Ok(())
    }
}
