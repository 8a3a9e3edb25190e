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

use crate::dynamics::integrate::{IntegrationError, Integrator, Method, Tolerance, V2};
use crate::dynamics::Model;
use crate::model::StateError;
use serde::{Deserialize, Serialize};
use std::fmt;

/// A protocol's own keys of `[shear]` (beyond `protocol`, `rate`, `strain` and
/// `transient`, which every run has), with their defaults, comments and checks, and what
/// the run takes from them. Each protocol defines its spec beside itself; [`Spec`] names
/// them.
pub trait ProtocolSpec: fmt::Debug {
    /// `(key, comment)` of each of its keys, in file order (`foam config`).
    fn keys(&self) -> &'static [(&'static str, &'static str)];

    /// Checks each value against its allowed range.
    fn check(&self) -> Result<(), KeyError>;

    /// The protocol, for a foam of width `lx` (units ⟨R⟩) under the run's common settings.
    fn build(&self, run: &Common, lx: f64) -> Box<dyn Protocol>;

    /// The shear rate it imposes (units 1/tau_d), for the error per unit strain and the
    /// summary: `shear.rate` at a constant rate, 0 where none is imposed.
    fn imposed_rate(&self, rate: f64) -> f64;

    /// `integrator.method` by default, given the drag law's at a constant rate: RKC
    /// unless the protocol is one at a constant rate.
    fn default_method(&self, _at_rate: Method) -> Method {
        Method::Rkc
    }

    /// `dynamics.background_drag` by default, if the protocol needs one.
    fn background_drag(&self) -> Option<f64> {
        None
    }

    /// Whether it drives the top plate by a force (it needs a top plate, and the linearly
    /// implicit integrators have no Jacobian for a moving plate).
    fn drives_plate(&self) -> bool {
        false
    }

    /// Whether each state is a relaxation at fixed strain (the run writes `aqs.csv`).
    fn relaxes(&self) -> bool {
        false
    }

    /// A lower bound on the accepted states of a run of `strain` (the run's cost
    /// estimate): at least one per `h_max` of time, or per quasistatic step.
    fn min_states(&self, _strain: f64, _rate: f64, _h_max: f64) -> f64 {
        0.0
    }

    /// Seconds per bubble per unit strain of a run, for cluster time estimates, given the
    /// drag law's at rate 1e-3 ([`crate::dynamics::Law::seconds_per_bubble_strain`]):
    /// about the law's by default (an oscillation's steps per accumulated strain are
    /// those of its peak rate or fewer, a stress-controlled run's about those at its rate).
    fn seconds_per_bubble_strain(&self, law: f64, _rate: f64) -> f64 {
        law
    }
}

/// What every protocol's run has, from `[shear]` and `[integrator]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Common {
    /// `shear.rate` (units 1/tau_d).
    pub rate: f64,
    /// `integrator.tol`: the error allowed per step.
    pub tol: f64,
    /// `integrator.tol_strain`: and per unit of imposed strain.
    pub tol_strain: f64,
}

impl Common {
    /// `tol + tol_strain gamma_dot h` for a step of `h` at the imposed rate `rate`.
    pub fn tolerance(&self, rate: f64) -> Tolerance {
        Tolerance {
            abs: self.tol,
            per_time: self.tol_strain * rate,
        }
    }
}

/// A protocol's keys that do not read, with the path of the key.
pub type SpecError = serde_path_to_error::Error<toml::de::Error>;

/// A value of a protocol's key out of its range: the key, the value, the rule.
#[derive(Debug, Clone, PartialEq)]
pub struct KeyError {
    /// The key of `[shear]`.
    pub key: &'static str,
    /// Its value.
    pub value: f64,
    /// What it must be.
    pub range: String,
}

/// Refuses `value` of `key` unless `ok`.
pub fn check_key(ok: bool, key: &'static str, value: f64, range: &str) -> Result<(), KeyError> {
    if ok {
        Ok(())
    } else {
        Err(KeyError {
            key,
            value,
            range: range.to_string(),
        })
    }
}

/// Refuses a value of `key` that is not a finite number > 0.
pub fn positive_key(key: &'static str, value: f64) -> Result<(), KeyError> {
    check_key(
        value.is_finite() && value > 0.0,
        key,
        value,
        "must be a finite number > 0",
    )
}

/// The chosen protocol's own keys, one variant per protocol: adding a protocol is its
/// module (the protocol and its spec), a [`ProtocolKind`] and a variant here with its arms.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Spec {
    /// `protocol = "rate"`.
    Rate(rate::RateSpec),
    /// `protocol = "aqs"`.
    Aqs(aqs::AqsSpec),
    /// `protocol = "oscillatory"`.
    Oscillatory(oscillatory::OscillatorySpec),
    /// `protocol = "stress"`.
    Stress(stress::StressSpec),
}

impl Default for Spec {
    fn default() -> Spec {
        Spec::Rate(rate::RateSpec {})
    }
}

impl Spec {
    /// Every protocol, in the order of [`ProtocolKind`].
    pub const KINDS: [ProtocolKind; 4] = [
        ProtocolKind::Rate,
        ProtocolKind::Aqs,
        ProtocolKind::Oscillatory,
        ProtocolKind::Stress,
    ];

    /// The protocol's keys with their defaults.
    pub fn default_of(kind: ProtocolKind) -> Spec {
        match kind {
            ProtocolKind::Rate => Spec::Rate(Default::default()),
            ProtocolKind::Aqs => Spec::Aqs(Default::default()),
            ProtocolKind::Oscillatory => Spec::Oscillatory(Default::default()),
            ProtocolKind::Stress => Spec::Stress(Default::default()),
        }
    }

    /// The keys of protocol `kind` read from `table` (keys absent take their defaults,
    /// keys it does not know are refused by name); the error with the key's path.
    pub fn parse(kind: ProtocolKind, table: toml::Table) -> Result<Spec, SpecError> {
        fn read<T: serde::de::DeserializeOwned>(table: toml::Table) -> Result<T, SpecError> {
            serde_path_to_error::deserialize(table)
        }
        Ok(match kind {
            ProtocolKind::Rate => Spec::Rate(read(table)?),
            ProtocolKind::Aqs => Spec::Aqs(read(table)?),
            ProtocolKind::Oscillatory => Spec::Oscillatory(read(table)?),
            ProtocolKind::Stress => Spec::Stress(read(table)?),
        })
    }

    /// The protocol these keys belong to.
    pub fn kind(&self) -> ProtocolKind {
        match self {
            Spec::Rate(_) => ProtocolKind::Rate,
            Spec::Aqs(_) => ProtocolKind::Aqs,
            Spec::Oscillatory(_) => ProtocolKind::Oscillatory,
            Spec::Stress(_) => ProtocolKind::Stress,
        }
    }

    /// The spec behind the protocols' common trait.
    pub fn get(&self) -> &dyn ProtocolSpec {
        match self {
            Spec::Rate(s) => s,
            Spec::Aqs(s) => s,
            Spec::Oscillatory(s) => s,
            Spec::Stress(s) => s,
        }
    }

    /// The protocol that owns `key`, if any does.
    pub fn owner_of(key: &str) -> Option<ProtocolKind> {
        Spec::KINDS.into_iter().find(|&k| {
            Spec::default_of(k)
                .get()
                .keys()
                .iter()
                .any(|(n, _)| *n == key)
        })
    }

    /// The keys and their values as messages show them: `shear.amplitude = 0.01, ...`.
    pub fn describe(&self) -> String {
        let table = toml::Table::try_from(self).unwrap_or_default();
        self.get()
            .keys()
            .iter()
            .filter_map(|(k, _)| table.get(*k).map(|v| format!("shear.{k} = {v}")))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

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
    /// Integration steps it took (under continuation, Newton iterations included).
    pub steps: u64,
    /// Right-hand-side evaluations it took (under continuation, Newton's force
    /// evaluations included).
    pub rhs_evaluations: u64,
    /// Largest interior force at the end (below the tolerance).
    pub max_force: f64,
}

/// Why a protocol could not advance the state.
#[derive(Debug, Clone, PartialEq)]
pub enum ProtocolError {
    /// The integrator (or, under AQS continuation, Newton's method) failed.
    Integration {
        /// Progress variable (strain, or accumulated strain) of the state the failed step
        /// or relaxation started from.
        strain: f64,
        /// The integrator's error.
        source: IntegrationError,
    },
    /// A quasistatic step did not relax within its time limit.
    NotRelaxed {
        /// Strain of the step.
        strain: f64,
        /// Relaxation time spent when it gave up, at least `shear.aqs_max_relax` (units
        /// tau_d).
        time: f64,
        /// Largest interior force then (units F0).
        max_force: f64,
        /// The force it had to fall below, `shear.aqs_force_tol` (units F0).
        force_tol: f64,
    },
    /// A stop was asked for ([`crate::model::cancel`]) inside the step to this strain.
    Interrupted {
        /// Strain of the interrupted step.
        strain: f64,
    },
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
    /// Which protocol it is (`shear.protocol`).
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

    /// Whether the strain is a result, not imposed (a force-driven plate): then the run
    /// also averages the stress in time, and the foam needs a top plate.
    fn strain_is_a_result(&self) -> bool {
        false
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

    /// Continues from what [`Protocol::save`] returned; an error when the value does not
    /// read as this protocol's state.
    fn restore(&mut self, _state: serde_json::Value) -> Result<(), StateError> {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each protocol's spec names its keys in the order it writes them, has defaults
    /// within its own checks, reads an empty table as its defaults and refuses a key of
    /// another protocol by name; every key has one owner.
    #[test]
    fn every_spec_owns_its_keys() {
        for kind in Spec::KINDS {
            let spec = Spec::default_of(kind);
            assert_eq!(spec.kind(), kind);
            spec.get().check().unwrap();
            let written: Vec<String> = toml::Table::try_from(&spec)
                .unwrap()
                .keys()
                .cloned()
                .collect();
            let mut named: Vec<String> = spec
                .get()
                .keys()
                .iter()
                .map(|(k, _)| k.to_string())
                .collect();
            named.sort();
            assert_eq!(written, named, "{kind}");
            for (k, doc) in spec.get().keys() {
                assert_eq!(Spec::owner_of(k), Some(kind), "{k}");
                assert!(!doc.is_empty());
            }
            assert_eq!(Spec::parse(kind, toml::Table::new()).unwrap(), spec);
            let other = if kind == ProtocolKind::Aqs {
                "amplitude"
            } else {
                "aqs_step"
            };
            let mut t = toml::Table::new();
            t.insert(other.into(), toml::Value::Float(1.0));
            let e = Spec::parse(kind, t).unwrap_err().to_string();
            assert!(e.contains(other), "{kind}: {e}");
        }
    }

    /// A value out of range is refused with its key; the AQS resolution is bounded by
    /// its step.
    #[test]
    fn checks_name_the_key() {
        let mut aqs = aqs::AqsSpec::default();
        aqs.aqs_resolution = 2.0 * aqs.aqs_step;
        let e = Spec::Aqs(aqs).get().check().unwrap_err();
        assert_eq!(e.key, "aqs_resolution");
        let stress = stress::StressSpec {
            duration: -1.0,
            ..Default::default()
        };
        assert_eq!(
            Spec::Stress(stress).get().check().unwrap_err().key,
            "duration"
        );
        assert_eq!(
            Spec::Oscillatory(Default::default()).describe(),
            "shear.amplitude = 0.01, shear.frequency = 0.01"
        );
    }
}
