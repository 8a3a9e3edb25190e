//! What can go wrong in a simulation, as one type a library user can match on.

use crate::dynamics::integrate::IntegrationError;
use crate::io::config::ConfigError;
use crate::model::StateError;
use crate::protocol::ProtocolError;

/// A simulation's error: its parts did not fit, a saved state did not fit them, the
/// dynamics or the protocol failed, or an output could not write.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The configuration is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The parts of a simulation do not fit each other (a stress protocol without a top
    /// plate, a start configuration of other boundaries than the configuration's).
    #[error("{0}")]
    Setup(String),
    /// A checkpoint or start state does not fit the system.
    #[error(transparent)]
    State(#[from] StateError),
    /// The right-hand side could not be evaluated at the start.
    #[error("cannot start the integration: {0}")]
    Start(IntegrationError),
    /// A step failed (integration, relaxation, interruption).
    #[error(transparent)]
    Protocol(#[from] ProtocolError),
    /// An output (a writer, a user's observer) failed.
    #[error(transparent)]
    Output(#[from] anyhow::Error),
}

/// A simulation's result.
pub type Result<T> = std::result::Result<T, Error>;
