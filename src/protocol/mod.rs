//! Protocols: how the foam is driven (MODEL.md §5, 10). A [`Protocol`] advances the dynamic
//! [`State`] from one accepted state to the next, using the model and an integrator.
//!
//! Every protocol has a monotone progress variable, on which the run schedules its outputs:
//! the imposed strain (the accumulated strain `int |d gamma|` for an oscillation). The
//! protocol never passes the `limit` it is given and lands exactly on it when it would.
//! Uses the dynamics and model layers.

pub mod aqs;
pub mod continuation;
pub mod oscillatory;
pub mod rate;
pub mod stress;

use crate::dynamics::integrate::{IntegrationError, Integrator, V2};
use crate::dynamics::Model;
use crate::model::StateError;
use serde::{Deserialize, Serialize};
use std::fmt;

/// `shear.protocol`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ProtocolKind {
    /// Constant shear rate between the plates (MODEL.md §5).
    #[default]
    Rate,
    /// Athermal quasistatic shear: affine strain steps, each relaxed (MODEL.md §10).
    Aqs,
    /// Strain `gamma_0 sin(omega t)` between the plates (MODEL.md §10).
    Oscillatory,
    /// A constant shear stress on the top plate (MODEL.md §10).
    Stress,
}

impl fmt::Display for ProtocolKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            ProtocolKind::Rate => "rate",
            ProtocolKind::Aqs => "aqs",
            ProtocolKind::Oscillatory => "oscillatory",
            ProtocolKind::Stress => "stress",
        })
    }
}

/// The dynamic state of a run that a protocol advances.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct State {
    /// Time since shearing started (units tau_d).
    pub t: f64,
    /// Imposed strain gamma.
    pub strain: f64,
    /// Bubble centres, unwrapped in x (units `<R>`).
    pub pos: Vec<V2>,
    /// Accepted states so far (the initial state is number 0).
    pub steps: u64,
}

impl State {
    /// The state a run starts from: `foam`'s positions at time and strain 0.
    pub fn start(foam: &crate::model::Foam) -> State {
        State {
            t: 0.0,
            strain: 0.0,
            pos: foam.pos.clone(),
            steps: 0,
        }
    }
}

/// What one advance did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Advance {
    /// Time that led to the new state (units tau_d): the integration step, or a
    /// quasistatic step's relaxation time.
    pub h: f64,
    /// The new state lies exactly on the limit.
    pub landed: bool,
    /// The relaxation of a quasistatic step.
    pub relaxation: Option<Relaxation>,
}

/// How a quasistatic step relaxed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Relaxation {
    /// Relaxation time (units tau_d): the zero-rate duration of the step's events.
    pub time: f64,
    /// Integration steps and right-hand-side evaluations it took.
    pub steps: u64,
    pub rhs_evaluations: u64,
    /// Largest interior force at the end (below the tolerance).
    pub max_force: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub enum ProtocolError {
    Integration {
        strain: f64,
        source: IntegrationError,
    },
    /// A quasistatic step did not relax within its time limit.
    NotRelaxed {
        strain: f64,
        time: f64,
        max_force: f64,
        force_tol: f64,
    },
    /// A stop was asked for ([`crate::model::cancel`]) inside the step to this strain.
    Interrupted { strain: f64 },
}

impl fmt::Display for ProtocolError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ProtocolError::Integration { strain, source } => {
                write!(f, "integration failed at strain {strain:.6}: {source}")
            }
            ProtocolError::NotRelaxed {
                strain,
                time,
                max_force,
                force_tol,
            } => write!(
                f,
                "the quasistatic step to strain {strain:.6} did not relax: after {time:.4e} tau_d \
                 (shear.aqs_max_relax) the largest force is {max_force:.3e} > shear.aqs_force_tol \
                 = {force_tol:e}"
            ),
            ProtocolError::Interrupted { strain } => {
                write!(f, "the step to strain {strain:.6} was interrupted")
            }
        }
    }
}

impl std::error::Error for ProtocolError {}

/// A way of driving the foam.
pub trait Protocol: Send {
    fn kind(&self) -> ProtocolKind;

    /// Advances `state` to the next accepted state, at a strain of at most `limit`, landing
    /// exactly on `limit` if the next state would pass it.
    fn advance(
        &mut self,
        state: &mut State,
        model: &mut Model,
        integrator: &mut dyn Integrator,
        limit: f64,
    ) -> Result<Advance, ProtocolError>;

    /// Sets the model's drive for `state` (the plates' current rate) before the first
    /// evaluation, fresh or after a restore; most protocols fix it once when the model is
    /// built.
    fn prepare(&self, _state: &State, _model: &mut Model) {}

    /// `(gamma_0, omega)` of an oscillatory drive, whose moduli the run measures.
    fn oscillation(&self) -> Option<(f64, f64)> {
        None
    }

    /// The progress variable a state at time `t` must have, for protocols on a clock
    /// (checks a checkpoint); `None` when it does not follow from the time (AQS).
    fn progress_at(&self, _t: f64) -> Option<f64> {
        None
    }

    /// Whether the run ends at `state` before its strain: a stress-controlled run also ends
    /// at its duration (a foam below the yield stress stops creeping).
    fn ended(&self, _state: &State) -> bool {
        false
    }

    /// What a checkpoint needs to continue (most protocols have no state of their own).
    fn save(&self) -> serde_json::Value {
        serde_json::Value::Null
    }

    fn restore(&mut self, _state: serde_json::Value) -> Result<(), StateError> {
        Ok(())
    }
}
