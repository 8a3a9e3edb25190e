//! The parts of a simulation as a configuration describes them.

use crate::dynamics::integrate::Settings;
use crate::dynamics::{DragSettings, Model};
use crate::io::config::Config;
use crate::model::Foam;
use crate::protocol::{Protocol, State};

/// The right-hand side for `foam`: its dissipation law, drag ramp, and a neighbour list of
/// the pairs that may touch (T1 neighbours beyond contact have their own list, kept by
/// the simulation), driven as `cfg`'s protocol drives it at the start ([`driven`]).
pub fn model(foam: &Foam, cfg: &Config) -> Model {
    driven(foam, cfg).0
}

/// The model and the protocol of `cfg`, the model's drive set by the protocol for the
/// state at time 0.
pub fn driven(foam: &Foam, cfg: &Config) -> (Model, Box<dyn Protocol>) {
    let d = &cfg.dynamics;
    let dissipation = d.dissipation.build(&DragSettings {
        background_drag: d.background_drag,
        floor: d.drag_floor,
        local_solver: d.local_solver,
        solver_tol: d.solver_tol,
    });
    let mut model = Model::new(
        foam,
        0.0,
        d.drag_ramp,
        cfg.integrator.skin,
        1.0,
        dissipation,
    );
    let protocol = protocol(cfg, foam.bx.lx);
    protocol.prepare(&State::start(foam), &mut model);
    (model, protocol)
}

/// The step-size limits of `cfg`'s `[integrator]`: `h_init`, `h_min`, `h_max` (units
/// tau_d) and `max_steps`.
pub fn integrator_settings(cfg: &Config) -> Settings {
    let i = &cfg.integrator;
    Settings {
        h_init: i.h_init,
        h_min: i.h_min,
        h_max: i.h_max,
        max_steps: i.max_steps,
    }
}

/// The protocol of `cfg` for a foam whose box is `foam_lx` wide.
pub fn protocol(cfg: &Config, foam_lx: f64) -> Box<dyn Protocol> {
    let common = cfg.shear.common(&cfg.integrator);
    cfg.shear.spec.get().build(&common, foam_lx)
}
