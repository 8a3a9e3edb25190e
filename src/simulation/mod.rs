//! The simulation: one state, one schedule.
//!
//! A [`Simulation`] holds the dynamic [`State`] of a run, the [`Model`] (right-hand side),
//! an [`Integrator`], a [`Protocol`] that drives the foam, the [`Measurements`] made on every
//! accepted state, and [`Output`]s (writers, progress reports, user observers) that run on
//! a [`Trigger`], in the spirit of HOOMD-blue's operations and lumol's outputs. It knows no
//! file names: `foam run` (the `app` layer) builds a run folder from it, `render` and `bench` use it
//! directly. Each part saves and restores itself, so a checkpoint is the [`Saved`] value
//! of [`Simulation::save`].
//!
//! ```no_run
//! use foam::io::config::Config;
//! use foam::simulation::Simulation;
//! let mut cfg = Config::default();
//! cfg.system.n_bubbles = 64;
//! let (foam, _) = foam::model::packing::generate(&cfg.packing_spec(), &mut |_, _, _| {}).unwrap();
//! let mut sim = Simulation::new(&foam, &cfg).unwrap();
//! sim.run_until(0.5).unwrap();
//! println!("E_b = {}, drops so far: {}", sim.e_b(), sim.measurements.drops.drops().len());
//! ```

pub mod build;
mod error;
pub mod memory;
pub mod outputs;
pub mod recorder;

pub use error::{Error, Result};

use crate::dynamics::integrate::{Counters, Integrator};
use crate::dynamics::{Model, ModelState};
use crate::io::config::Config;
use crate::measure::energy::TrapezoidMean;
use crate::measure::events::{Frame, Pair};
use crate::measure::rearrangements::Snapshot;
use crate::measure::{Measurements, Mechanics};
use crate::model::contacts::{pairs_within, NeighbourList};
use crate::model::forces::bubble_energies;
use crate::model::{Foam, StateError};
use crate::protocol::{Protocol, Relaxation, State};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// An accepted state as outputs see it. `model.inter` holds the interactions at `pos`.
pub struct StepView<'a> {
    /// Time since shearing started (units tau_d).
    pub t: f64,
    /// Imposed strain.
    pub strain: f64,
    /// Size of the time step that led here (0 for the initial state).
    pub h: f64,
    /// Accepted states before this one.
    pub step: u64,
    /// Bubble centres, unwrapped (units ⟨R⟩).
    pub pos: &'a [[f64; 2]],
    /// `dr/dt` at this state.
    pub vel: &'a [[f64; 2]],
    /// Each bubble's elastic energy (half of each of its pairs').
    pub bubble_energy: &'a [f64],
    /// The right-hand side, its interactions (`model.inter`) evaluated at `pos`.
    pub model: &'a Model,
    /// The measurements so far (detectors, averages), this state included.
    pub measurements: &'a Measurements,
    /// How the step to this state relaxed, for a quasistatic protocol.
    pub relaxation: Option<Relaxation>,
    /// Past the transient: the state belongs to the measured part.
    pub measured: bool,
}

/// The current state of a simulation `$s` as outputs see it, borrowing its fields apart
/// (so that its outputs can be borrowed mutably beside it).
macro_rules! view {
    ($s:ident, $h:expr, $relaxation:expr) => {
        StepView {
            t: $s.state.t,
            strain: $s.state.strain,
            h: $h,
            step: $s.state.steps,
            pos: &$s.state.pos,
            vel: $s.integrator.velocity(),
            bubble_energy: &$s.bubble_energy,
            model: &$s.model,
            measurements: &$s.measurements,
            relaxation: $relaxation,
            measured: $s.measurements.measured_since.is_some(),
        }
    };
}

/// When an output runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Trigger {
    /// On every accepted state.
    EveryStep,
    /// On the first state at or after each of the strains `0, d, 2d, ...`; exactly on them
    /// when `d` is a multiple of the simulation's grid (`output.interval`).
    Every(f64),
    /// On the first state at or after each multiple of `strain` and, whichever comes first,
    /// of `time` (units tau_d) after the start: a run whose strain may stop growing (a
    /// stress below the yield stress) still reaches the next point in time.
    StrainOrTime {
        /// Strain spacing of the grid (progress variable).
        strain: f64,
        /// Time spacing of the grid (units tau_d).
        time: f64,
    },
    /// Never on a state: only [`Output::finish`] runs, at the end.
    AtEnd,
}

/// An operation on accepted states: a writer, a progress report, a user's observer. After
/// a run, [`Simulation::output`] hands an added output back by its type.
pub trait Output: std::any::Any + Send {
    /// The key of its saved state in a checkpoint (unique within a simulation).
    fn name(&self) -> &'static str;

    /// When it runs.
    fn trigger(&self) -> Trigger;

    /// Whether it runs at this state whatever its trigger (a stop was asked for).
    fn due_anyway(&self) -> bool {
        false
    }

    /// Runs on a state that is due (unless it takes the saved state:
    /// [`Output::takes_saved`]).
    fn write(&mut self, s: &StepView) -> anyhow::Result<()>;

    /// Whether it writes the simulation's whole saved state (a checkpoint writer): then
    /// [`Output::write_saved`] runs instead of [`Output::write`], after the other outputs
    /// of the state have written (so that the saved state holds what they wrote).
    fn takes_saved(&self) -> bool {
        false
    }

    /// Writes `saved`, the simulation at `s` ([`Simulation::save`]).
    fn write_saved(&mut self, _s: &StepView, _saved: &Saved) -> anyhow::Result<()> {
        Ok(())
    }

    /// Flushes what it buffered; returns what a checkpoint needs to continue it.
    fn save(&mut self) -> anyhow::Result<serde_json::Value> {
        Ok(serde_json::Value::Null)
    }

    /// Called once at the end of a run, also after a failure, with the last state.
    fn finish(&mut self, _s: &StepView) -> anyhow::Result<()> {
        Ok(())
    }
}

/// Grid points closer than this fraction of their spacing count as reached, so outputs on
/// commensurate grids (0.01 and 0.02) share states.
const GRID_EPS: f64 = 1e-9;

/// The first index of a grid of spacing `d` past `x`.
fn next_index(x: f64, d: f64) -> u64 {
    (x / d + GRID_EPS).floor() as u64 + 1
}

struct Scheduled {
    output: Box<dyn Output>,
    /// Index of the next strain grid point of a [`Trigger::Every`] or
    /// [`Trigger::StrainOrTime`] output (saved in checkpoints).
    next: u64,
    /// Index of the next time grid point; from the state's time when unset (a fresh or
    /// restored simulation).
    next_time: Option<u64>,
}

impl Scheduled {
    fn is_due(&mut self, strain: f64, t: f64) -> bool {
        let reached = |index: u64, x: f64, d: f64| x >= index as f64 * d - GRID_EPS * d;
        self.output.due_anyway()
            || match self.output.trigger() {
                Trigger::EveryStep => true,
                Trigger::AtEnd => false,
                Trigger::Every(d) => reached(self.next, strain, d),
                Trigger::StrainOrTime { strain: d, time } => {
                    let k = *self.next_time.get_or_insert_with(|| next_index(t, time));
                    reached(self.next, strain, d) || reached(k, t, time)
                }
            }
    }

    fn advance_past(&mut self, strain: f64, t: f64) {
        match self.output.trigger() {
            Trigger::EveryStep | Trigger::AtEnd => {}
            Trigger::Every(d) => self.next = next_index(strain, d),
            Trigger::StrainOrTime { strain: d, time } => {
                self.next = next_index(strain, d);
                self.next_time = Some(next_index(t, time));
            }
        }
    }
}

/// Everything a checkpoint holds of a simulation, each part saved by itself.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Saved {
    /// The dynamic state: time, strain, positions, accepted states.
    pub state: State,
    /// The model's carried state (neighbour list, drag law).
    pub model: ModelState,
    /// The integrator's own state ([`Integrator::save`]).
    pub integrator: serde_json::Value,
    /// The protocol's own state ([`Protocol::save`]; null for most).
    pub protocol: serde_json::Value,
    /// The measurements so far, whole.
    pub measurements: Measurements,
    /// Per output, by name: its next strain-grid index and its own state.
    pub outputs: BTreeMap<String, (u64, serde_json::Value)>,
}

/// A run in memory: state, dynamics, protocol, measurements and outputs.
pub struct Simulation {
    /// The current accepted state.
    pub state: State,
    /// The right-hand side (drag law, neighbour list, drive) with its last evaluation.
    pub model: Model,
    integrator: Box<dyn Integrator>,
    protocol: Box<dyn Protocol>,
    /// Every measurement made so far, the current state included.
    pub measurements: Measurements,
    /// T1 proximity coefficient `a`.
    proximity: f64,
    /// Strain where the measured part begins; a state lands on it.
    transient: f64,
    /// States land on every multiple of this strain (`output.interval`), whatever outputs
    /// are attached, so a re-run with other outputs takes the same steps.
    grid: f64,
    outputs: Vec<Scheduled>,
    /// The outputs' saved states after a restore, for outputs added later.
    saved_outputs: Option<BTreeMap<String, (u64, serde_json::Value)>>,
    started: bool,
    neighbours: Vec<Pair>,
    /// Candidates for T1 neighbours when `proximity > 1`, kept apart from the force list
    /// (which then needs to reach contacts only) and updated at observed states. Not in
    /// checkpoints: the pairs it yields are sorted, whatever its build history.
    t1_list: Option<NeighbourList>,
    bubble_energy: Vec<f64>,
}

/// What a run measures and where its states land, apart from the physics: the strain
/// window, the output grid and the settings of the event detectors (MODEL.md §5, 7).
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// Strain sheared before the measured part (`shear.transient`).
    pub transient: f64,
    /// Strain of the measured part (`shear.strain`).
    pub strain: f64,
    /// States land on every multiple of this strain (`output.interval`), whatever outputs
    /// are attached, so a re-run with other outputs takes the same steps.
    pub interval: f64,
    /// T1 proximity coefficient `a` (`analysis.proximity`, resolved).
    pub proximity: f64,
    /// Skin of the T1 neighbour list when `proximity > 1` (units ⟨R⟩).
    pub skin: f64,
    /// `analysis.t1_max_duration`.
    pub t1_max_duration: f64,
    /// `analysis.event_link_distance` and `event_link_strain`.
    pub event_link: (f64, f64),
}

impl Plan {
    /// The plan of a configuration.
    pub fn of(cfg: &Config) -> Plan {
        Plan {
            transient: cfg.shear.transient,
            strain: cfg.shear.strain,
            interval: cfg.output.interval,
            proximity: cfg.proximity(),
            skin: cfg.integrator.skin,
            t1_max_duration: cfg.analysis.t1_max_duration,
            event_link: (
                cfg.analysis.event_link_distance,
                cfg.analysis.event_link_strain,
            ),
        }
    }
}

impl Default for Plan {
    /// The default configuration's.
    fn default() -> Plan {
        Plan::of(&Config::default())
    }
}

impl Simulation {
    /// A simulation of `foam` as `cfg` describes it, at strain 0 (no output yet).
    pub fn new(foam: &Foam, cfg: &Config) -> Result<Simulation> {
        if foam.bx.boundary != cfg.system.boundary {
            return Err(Error::Setup(format!(
                "the starting configuration has {} boundaries, and system.boundary = \"{}\"",
                foam.bx.boundary, cfg.system.boundary
            )));
        }
        let (model, protocol) = build::driven(foam, cfg);
        let integrator = crate::dynamics::integrate::new(
            cfg.integrator.method,
            build::integrator_settings(cfg),
            foam.len(),
        );
        Simulation::from_parts(foam, model, protocol, integrator, Plan::of(cfg))
    }

    /// A simulation of `foam` from its parts, without a configuration: the right-hand side
    /// `model` (built for `foam`), the `protocol` that drives it (it sets the model's drive
    /// here), the `integrator` and the `plan`. At strain 0, no output yet.
    pub fn from_parts(
        foam: &Foam,
        mut model: Model,
        protocol: Box<dyn Protocol>,
        integrator: Box<dyn Integrator>,
        plan: Plan,
    ) -> Result<Simulation> {
        if model.radii.len() != foam.len() {
            return Err(Error::Setup(format!(
                "the model has {} bubbles, the foam {}",
                model.radii.len(),
                foam.len()
            )));
        }
        if protocol.strain_is_a_result() && !foam.kinds.contains(&crate::model::Kind::Top) {
            return Err(Error::Setup(format!(
                "shear.protocol = \"{}\" drives the top plate, and this configuration has no top-plate bubbles",
                protocol.kind()
            )));
        }
        let state = State::start(foam);
        protocol.prepare(&state, &mut model);
        let mut measurements = Measurements::new(
            foam.len(),
            (plan.transient, plan.transient + plan.strain),
            plan.t1_max_duration,
            plan.event_link,
        );
        if let Some((g0, w)) = protocol.oscillation() {
            // whole cycles from the first cycle boundary after the transient
            let first = (plan.transient / (4.0 * g0) - 1e-9).ceil().max(0.0);
            let t_from = first * 2.0 * std::f64::consts::PI / w;
            measurements.moduli = Some(crate::measure::rheology::Moduli::new(g0, w, t_from));
        }
        Ok(Simulation {
            state,
            model,
            integrator,
            protocol,
            measurements,
            proximity: plan.proximity,
            transient: plan.transient,
            grid: plan.interval,
            outputs: Vec::new(),
            saved_outputs: None,
            started: false,
            neighbours: Vec::new(),
            t1_list: (plan.proximity > 1.0).then(|| NeighbourList::new(plan.skin, plan.proximity)),
            bubble_energy: Vec::new(),
        })
    }

    /// The simulation a checkpoint saved, for `foam` (its start) and `cfg`. Outputs are
    /// added afterwards with [`Simulation::add_output`] and continue from their saved state.
    pub fn restore(foam: &Foam, cfg: &Config, saved: Saved) -> Result<Simulation> {
        let n = foam.len();
        let st = &saved.state;
        if st.pos.len() != n {
            return Err(StateError(format!(
                "the checkpoint has {} bubbles, the start configuration {n}",
                st.pos.len()
            ))
            .into());
        }
        if !(st.t.is_finite() && st.strain.is_finite() && st.t >= 0.0 && st.strain >= 0.0)
            || st
                .pos
                .iter()
                .any(|p| !(p[0].is_finite() && p[1].is_finite()))
        {
            return Err(StateError::from("the checkpoint's state is not finite").into());
        }
        // a protocol on a clock fixes the strain by the time (to round-off); no protocol
        // passes the run's total strain
        let total = cfg.shear.transient + cfg.shear.strain;
        let mut sim = Simulation::new(foam, cfg)?;
        let on_clock = sim
            .protocol
            .progress_at(st.t)
            .is_none_or(|p| (p - st.strain).abs() <= 1e-9 * (1.0 + st.strain));
        if !on_clock || st.strain > total * (1.0 + 1e-12) {
            return Err(StateError(format!(
                "the checkpoint's time {} and strain {} do not fit shear.protocol = \"{}\" ({}) and a total strain of {total}",
                st.t,
                st.strain,
                cfg.shear.protocol(),
                match &cfg.shear.spec {
                    crate::protocol::Spec::Rate(_) => format!("shear.rate = {}", cfg.shear.rate),
                    spec => spec.describe(),
                }
            ))
            .into());
        }
        saved.measurements.validate(n)?;
        sim.protocol.prepare(&saved.state, &mut sim.model);
        sim.model.restore(saved.model)?;
        sim.integrator
            .refresh(&mut sim.model, saved.state.t, &saved.state.pos)
            .map_err(Error::Start)?;
        sim.integrator.restore(saved.integrator)?;
        sim.protocol.restore(saved.protocol)?;
        sim.measurements = saved.measurements;
        sim.state = saved.state;
        sim.saved_outputs = Some(saved.outputs);
        sim.started = true;
        Ok(sim)
    }

    /// Adds an output. After [`Simulation::restore`], an output with a saved state must be
    /// built from that state (see [`Simulation::saved_outputs`]) and continues its grid.
    pub fn add_output(&mut self, output: Box<dyn Output>) {
        let next = self
            .saved_outputs
            .as_ref()
            .and_then(|s| s.get(output.name()))
            .map_or(0, |(next, _)| *next);
        self.outputs.push(Scheduled {
            output,
            next,
            next_time: None,
        });
    }

    /// The first added output of type `T`, to read what it kept after a run (a
    /// [`recorder::Recorder`], a user's observer).
    pub fn output<T: Output>(&self) -> Option<&T> {
        self.outputs.iter().find_map(|s| {
            let any: &dyn std::any::Any = s.output.as_ref();
            any.downcast_ref::<T>()
        })
    }

    /// The outputs' states a checkpoint saved, by name, after [`Simulation::restore`].
    pub fn saved_outputs(&self) -> Result<BTreeMap<String, serde_json::Value>> {
        let saved = self
            .saved_outputs
            .as_ref()
            .ok_or_else(|| Error::Setup("not a restored simulation".into()))?;
        Ok(saved
            .iter()
            .map(|(k, (_, v))| (k.clone(), v.clone()))
            .collect())
    }

    /// Saves every part; outputs flush first.
    pub fn save(&mut self) -> Result<Saved> {
        let mut outputs = BTreeMap::new();
        for s in &mut self.outputs {
            outputs.insert(s.output.name().to_string(), (s.next, s.output.save()?));
        }
        Ok(Saved {
            state: self.state.clone(),
            model: self.model.save(),
            integrator: self.integrator.save(),
            protocol: self.protocol.save(),
            measurements: self.measurements.clone(),
            outputs,
        })
    }

    /// Drives the foam by `protocol` from the current state on: a change of rate or of
    /// protocol between stretches of a run (the new protocol's progress must continue
    /// from the state's: [`crate::protocol::rate::Rate::from`] starts a rate there). The
    /// protocol sets the model's drive and the integrator restarts from the state.
    pub fn set_protocol(&mut self, protocol: Box<dyn Protocol>) -> Result<()> {
        self.start()?;
        let strain = self.state.strain;
        if let Some(p) = protocol.progress_at(self.state.t) {
            if (p - strain).abs() > 1e-9 * (1.0 + strain) {
                return Err(Error::Setup(format!(
                    "the new protocol puts time {} at strain {p}, the state is at strain {strain}",
                    self.state.t
                )));
            }
        }
        protocol.prepare(&self.state, &mut self.model);
        self.protocol = protocol;
        self.integrator
            .refresh(&mut self.model, self.state.t, &self.state.pos)
            .map_err(Error::Start)
    }

    /// `dr/dt` at the current state (units ⟨R⟩/tau_d).
    pub fn velocity(&self) -> &[[f64; 2]] {
        self.integrator.velocity()
    }

    /// The integrator's work so far: accepted and rejected steps, evaluations.
    pub fn counters(&self) -> Counters {
        self.integrator.counters()
    }

    /// `E_b` so far (MODEL.md §7).
    pub fn e_b(&self) -> f64 {
        self.measurements.e_b(self.model.radii.len())
    }

    /// The bubbles at the current state.
    pub fn foam(&self) -> Foam {
        Foam {
            bx: self.model.bx,
            pos: self.state.pos.clone(),
            radii: self.model.radii.clone(),
            kinds: self.model.kinds.clone(),
        }
    }

    /// Measures the current state and runs the outputs that are due.
    fn observe(&mut self, h: f64, relaxation: Option<Relaxation>) -> Result<()> {
        let m = &self.model;
        let neighbours = match &mut self.t1_list {
            None => m.inter.overlaps.as_slice(),
            Some(list) => {
                let shift = m.shear_since(&self.state.pos, list.reference());
                list.update_sheared(&self.state.pos, &m.radii, &m.bx, shift);
                pairs_within(
                    &self.state.pos,
                    &m.bx,
                    list,
                    self.proximity,
                    &mut self.neighbours,
                );
                self.neighbours.as_slice()
            }
        };
        let frame = Frame {
            strain: self.state.strain,
            time: self.state.t,
            energy: m.inter.energy,
            overlaps: &m.inter.overlaps,
            neighbours,
        };
        let pressure = bubble_energies(
            &self.state.pos,
            &m.radii,
            &m.bx,
            &m.inter.overlaps,
            &mut self.bubble_energy,
        );
        let mech_stress = m.inter.stress_xy(&m.bx);
        let mech = Mechanics {
            stress_xy: mech_stress,
            pressure,
        };
        let snapshot = Snapshot {
            strain: self.state.strain,
            time: self.state.t,
            pos: &self.state.pos,
            bx: m.bx,
            energy: &self.bubble_energy,
        };
        self.measurements
            .observe(self.state.strain, &frame, &snapshot, mech);
        if self.measurements.measured_since.is_none() && self.state.strain >= self.transient {
            self.measurements.measured_since = Some([self.state.t, self.state.strain]);
            if self.protocol.strain_is_a_result() {
                self.measurements.stress_xy_in_time = Some(TrapezoidMean::new(self.state.t));
            }
        }
        if let Some(m) = &mut self.measurements.stress_xy_in_time {
            m.observe(self.state.t, mech_stress);
        }
        let (strain, t) = (self.state.strain, self.state.t);
        let mut takes_saved = Vec::new();
        let view = view!(self, h, relaxation);
        for (k, s) in self.outputs.iter_mut().enumerate() {
            if s.is_due(strain, t) {
                if s.output.takes_saved() {
                    takes_saved.push(k);
                } else {
                    s.output.write(&view)?;
                }
                s.advance_past(strain, t);
            }
        }
        if !takes_saved.is_empty() {
            let saved = self.save()?;
            let view = view!(self, h, relaxation);
            for k in takes_saved {
                self.outputs[k].output.write_saved(&view, &saved)?;
            }
        }
        Ok(())
    }

    /// The next strain a state must land on: the next point of the grid, the transient,
    /// or `until`, whichever comes first.
    fn next_stop(&self, until: f64) -> f64 {
        let strain = self.state.strain;
        let g = self.grid;
        let next_grid = ((strain / g + GRID_EPS).floor() + 1.0) * g;
        let mut stop = until.min(next_grid);
        if self.transient > strain {
            stop = stop.min(self.transient);
        }
        stop
    }

    /// Evaluates the initial state and observes it (once, for a simulation that has not
    /// started).
    pub fn start(&mut self) -> Result<()> {
        if !self.started {
            self.started = true;
            self.integrator
                .refresh(&mut self.model, self.state.t, &self.state.pos)
                .map_err(Error::Start)?;
            self.observe(0.0, None)?;
        }
        Ok(())
    }

    /// Advances to the next accepted state, landing no later than strain `until`.
    pub fn step(&mut self, until: f64) -> Result<()> {
        self.start()?;
        let limit = self.next_stop(until);
        let adv = self.protocol.advance(
            &mut self.state,
            &mut self.model,
            self.integrator.as_mut(),
            limit,
        )?;
        self.observe(adv.h, adv.relaxation)
    }

    /// Whether the run is over at strain `until`: it reached it, or its protocol ended
    /// before (a stress-controlled run at its duration).
    pub fn done(&self, until: f64) -> bool {
        self.state.strain >= until || self.protocol.ended(&self.state)
    }

    /// Advances until the strain reaches `until` (a state lands on it), or the protocol
    /// ends.
    pub fn run_until(&mut self, until: f64) -> Result<()> {
        self.start()?;
        while !self.done(until) {
            self.step(until)?;
        }
        Ok(())
    }

    /// Advances until time `t_end` (units tau_d): exactly onto it for a protocol on a
    /// clock (its strain at `t_end`: constant rate, oscillation), else to the first
    /// accepted state at or after it (AQS, a force-driven plate).
    pub fn run_until_time(&mut self, t_end: f64) -> Result<()> {
        self.start()?;
        if let Some(strain) = self.protocol.progress_at(t_end) {
            return self.run_until(strain);
        }
        while self.state.t < t_end && !self.protocol.ended(&self.state) {
            self.step(f64::INFINITY)?;
        }
        Ok(())
    }

    /// Ends the run: every output's `finish`, also after a failure; the rearrangements still
    /// open are closed at the last state.
    pub fn finish(&mut self) -> Result<()> {
        let m = &self.model;
        bubble_energies(
            &self.state.pos,
            &m.radii,
            &m.bx,
            &m.inter.overlaps,
            &mut self.bubble_energy,
        );
        self.measurements.rearrangements.finish(&Snapshot {
            strain: self.state.strain,
            time: self.state.t,
            pos: &self.state.pos,
            bx: m.bx,
            energy: &self.bubble_energy,
        });
        let view = view!(self, 0.0, None);
        let mut first_error = None;
        for s in &mut self.outputs {
            if let Err(e) = s.output.finish(&view) {
                first_error.get_or_insert(e);
            }
        }
        first_error.map_or(Ok(()), |e| Err(Error::Output(e)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> (Foam, Config) {
        let mut cfg = Config::default();
        cfg.system.n_bubbles = 36;
        cfg.shear.rate = 1e-2;
        cfg.shear.transient = 0.05;
        let (foam, _) =
            crate::model::packing::generate(&cfg.packing_spec(), &mut |_, _, _| {}).unwrap();
        (foam, cfg)
    }

    #[test]
    fn a_restored_simulation_continues_bit_identically() {
        let (foam, cfg) = small();
        let mut a = Simulation::new(&foam, &cfg).unwrap();
        a.run_until(0.1).unwrap();
        let saved = a.save().unwrap();
        a.run_until(0.2).unwrap();
        let mut b = Simulation::restore(&foam, &cfg, saved).unwrap();
        b.run_until(0.2).unwrap();
        assert_eq!(a.state, b.state);
        assert_eq!(a.counters(), b.counters());
        assert_eq!(a.e_b(), b.e_b());
    }

    /// A change of rate between stretches: the strain continues from the state at the
    /// new rate (time `0.1 / 1e-2 + 0.1 / 2e-2`), the top plate has moved by the strain
    /// times `L_y`, and a protocol whose progress does not continue is refused.
    #[test]
    fn a_rate_changes_between_stretches() {
        use crate::protocol::rate::Rate;
        let (foam, cfg) = small();
        let mut sim = Simulation::new(&foam, &cfg).unwrap();
        sim.run_until(0.1).unwrap();
        let tol = crate::dynamics::integrate::Tolerance::absolute(cfg.integrator.tol);
        let wrong = Rate::new(2e-2, tol);
        assert!(matches!(
            sim.set_protocol(Box::new(wrong)),
            Err(Error::Setup(_))
        ));
        let origin = (sim.state.t, sim.state.strain);
        sim.set_protocol(Box::new(Rate::from(2e-2, tol, origin)))
            .unwrap();
        sim.run_until(0.2).unwrap();
        assert_eq!(sim.state.strain, 0.2);
        assert!((sim.state.t - 15.0).abs() < 1e-9, "{}", sim.state.t);
        let top = foam
            .kinds
            .iter()
            .position(|&k| k == crate::model::Kind::Top)
            .unwrap();
        let moved = sim.state.pos[top][0] - foam.pos[top][0];
        assert!((moved - 0.2 * foam.bx.ly).abs() < 1e-9, "{moved}");
        assert_eq!(sim.model.drive().rate, 2e-2);
    }

    /// Advancing by time lands on it under a constant rate (strain `rate t`).
    #[test]
    fn time_lands_on_its_strain_at_a_constant_rate() {
        let (foam, cfg) = small();
        let mut sim = Simulation::new(&foam, &cfg).unwrap();
        sim.run_until_time(7.5).unwrap();
        assert!((sim.state.t - 7.5).abs() < 1e-9 && (sim.state.strain - 0.075).abs() < 1e-12);
    }

    /// Regressions found by the fuzzer (`tests/fuzz.rs`): each part of a checkpoint is
    /// checked against the system before it is used.
    #[test]
    fn a_tampered_checkpoint_is_refused_with_the_part_named() {
        let (foam, cfg) = small();
        let mut a = Simulation::new(&foam, &cfg).unwrap();
        a.run_until(0.1).unwrap();
        let saved = a.save().unwrap();
        let refused = |s: Saved, needle: &str| {
            let e = Simulation::restore(&foam, &cfg, s).err().expect("restored");
            assert!(format!("{e:#}").contains(needle), "{e:#}");
        };
        let mut s = saved.clone();
        s.model.nlist_reference.push([0.0; 2]);
        refused(s, "neighbour-list reference of 37");
        let mut s = saved.clone();
        s.state.pos.pop();
        refused(s, "has 35 bubbles");
        let mut s = saved.clone();
        s.state.t = f64::NAN;
        refused(s, "not finite");
        // a regression found by the fuzzer: a time far from strain / rate made a negative
        // step cap (an assertion in RKC)
        let mut s = saved.clone();
        s.state.t = 1.8e19;
        refused(s, "shear.rate = 0.01) and a total strain");
        let mut s = saved.clone();
        s.state.strain = 1e3;
        refused(s, "shear.rate = 0.01) and a total strain");
        let mut s = saved.clone();
        s.measurements = Measurements::new(40, (0.05, 1.0), 2.0, (3.0, 0.01));
        refused(s, "drop detector");
        let mut s = saved;
        s.integrator = serde_json::json!({"h": "x"});
        refused(s, "rkc state");
    }
}
