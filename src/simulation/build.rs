//! The parts of a simulation as a configuration describes them.

use crate::dynamics::integrate::{Settings, Tolerance};
use crate::dynamics::{DragSettings, Model};
use crate::io::config::Config;
use crate::model::Foam;
use crate::protocol::aqs::Aqs;
use crate::protocol::continuation::Branch;
use crate::protocol::oscillatory::Oscillatory;
use crate::protocol::rate::Rate;
use crate::protocol::stress::Stress;
use crate::protocol::{Protocol, ProtocolKind, State};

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

pub fn integrator_settings(cfg: &Config) -> Settings {
    let i = &cfg.integrator;
    Settings {
        h_init: i.h_init,
        h_min: i.h_min,
        h_max: i.h_max,
        max_steps: i.max_steps,
    }
}

/// The error allowed per integration step: `tol + tol_strain * (strain of the step)`
/// (under oscillation, at the peak rate `gamma_0 omega`).
pub fn tolerance(cfg: &Config) -> Tolerance {
    Tolerance {
        abs: cfg.integrator.tol,
        per_time: cfg.integrator.tol_strain * cfg.shear.imposed_rate(),
    }
}

/// The protocol of `cfg` for a foam whose box is `foam_lx` wide.
pub fn protocol(cfg: &Config, foam_lx: f64) -> Box<dyn Protocol> {
    let sh = &cfg.shear;
    match sh.protocol {
        ProtocolKind::Rate => Box::new(Rate {
            rate: sh.rate,
            tol: tolerance(cfg),
        }),
        ProtocolKind::Aqs => Box::new(Aqs {
            step: sh.aqs_step(),
            force_tol: sh.aqs_force_tol(),
            max_relax: sh.aqs_max_relax(),
            // a strain step of aqs_step may err by tol + tol_strain aqs_step in all
            tol: Tolerance::absolute(
                cfg.integrator.tol + cfg.integrator.tol_strain * sh.aqs_step(),
            ),
            method: sh.aqs_method(),
            branch: Branch::new(sh.aqs_resolution(), sh.aqs_force_tol()),
            pending: None,
            before: Vec::new(),
            before_last: Vec::new(),
            origin: Vec::new(),
        }),
        ProtocolKind::Oscillatory => Box::new(Oscillatory {
            amplitude: sh.amplitude(),
            omega: sh.frequency(),
            tol: tolerance(cfg),
        }),
        ProtocolKind::Stress => Box::new(Stress {
            drive: crate::dynamics::PlateDrive {
                force: sh.stress() * foam_lx,
                drag: sh.plate_drag() * foam_lx,
            },
            duration: sh.duration(),
            tol: tolerance(cfg),
            before: Vec::new(),
        }),
    }
}
