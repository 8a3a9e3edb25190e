//! Protocols: how the foam is driven (SPEC 5, 10). A [`Protocol`] advances the dynamic
//! [`State`] from one accepted state to the next, using the model and an integrator.
//!
//! Every protocol has a monotone progress variable, the imposed strain, on which the run
//! schedules its outputs: the protocol never passes the `limit` it is given and lands
//! exactly on it when it would. Uses the dynamics and model layers.

pub mod rate;

use crate::dynamics::integrate::{IntegrationError, Integrator, V2};
use crate::dynamics::Model;
use serde::{Deserialize, Serialize};
use std::fmt;

/// `shear.protocol`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ProtocolKind {
    /// Constant shear rate between the plates (SPEC 5).
    #[default]
    Rate,
}

impl fmt::Display for ProtocolKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            ProtocolKind::Rate => "rate",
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

/// What one advance did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Advance {
    /// Size of the time step that led to the new state (units tau_d).
    pub h: f64,
    /// The new state lies exactly on the limit.
    pub landed: bool,
}

#[derive(Debug, Clone, PartialEq)]
pub enum ProtocolError {
    Integration {
        strain: f64,
        source: IntegrationError,
    },
}

impl fmt::Display for ProtocolError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ProtocolError::Integration { strain, source } => {
                write!(f, "integration failed at strain {strain:.6}: {source}")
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

    /// What a checkpoint needs to continue (most protocols have no state of their own).
    fn save(&self) -> serde_json::Value {
        serde_json::Value::Null
    }

    fn restore(&mut self, _state: serde_json::Value) -> Result<(), String> {
        Ok(())
    }
}
