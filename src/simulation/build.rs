//! The parts of a simulation as a configuration describes them.

use crate::dynamics::integrate::{Settings, Tolerance};
use crate::dynamics::{Dissipation, DissipationForm, LocalDrag, MeanField, Model};
use crate::io::config::Config;
use crate::model::Foam;
use crate::protocol::rate::Rate;
use crate::protocol::{Protocol, ProtocolKind};

/// The right-hand side for `foam`: its dissipation form, drag ramp, and a neighbour list
/// that reaches the T1 proximity `a` (T1 neighbours must lie inside the candidate list).
pub fn model(foam: &Foam, cfg: &Config) -> Model {
    let dissipation: Box<dyn Dissipation + Send> = match cfg.dynamics.dissipation {
        DissipationForm::MeanField => Box::new(MeanField),
        DissipationForm::Local => Box::new(LocalDrag::new(
            cfg.dynamics.local_solver,
            cfg.dynamics.solver_tol,
        )),
    };
    Model::new(
        foam,
        cfg.shear.rate,
        cfg.dynamics.drag_ramp,
        cfg.integrator.skin,
        cfg.proximity(),
        dissipation,
    )
}

pub fn integrator_settings(cfg: &Config) -> Settings {
    let i = &cfg.integrator;
    Settings {
        h_init: i.h_init,
        h_min: i.h_min,
        h_max: i.h_max,
        max_steps: i.max_steps,
    }
}

/// The error allowed per integration step.
pub fn tolerance(cfg: &Config) -> Tolerance {
    Tolerance::absolute(cfg.integrator.tol)
}

pub fn protocol(cfg: &Config) -> Box<dyn Protocol> {
    match cfg.shear.protocol {
        ProtocolKind::Rate => Box::new(Rate {
            rate: cfg.shear.rate,
            tol: tolerance(cfg),
        }),
    }
}
