//! Run configuration: one TOML file describes a run (MODEL.md §1-6, 9).
//!
//! Every key has a default ([`Config::default`]); `foam config` prints the whole file with a
//! comment per key ([`commented_default`]). Unknown keys are rejected by serde
//! (`deny_unknown_fields`), out-of-range values by [`Config::validate`], which names the key,
//! the value and the allowed range.

use crate::dynamics::integrate::Method;
use crate::dynamics::{DissipationForm, LocalSolver};
use crate::model::packing::{PackingSpec, RadiusDistribution};
use crate::protocol::{Common, ProtocolKind, Spec};
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;
use std::path::Path;

/// The only configuration format version this build reads.
pub const CONFIG_VERSION: u32 = 1;

/// A configuration error that names the offending key.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigError(pub String);

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ConfigError {}

/// A whole run configuration: the top-level `version` key and one field per section of the
/// TOML file (MODEL.md §9).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// `version`: the configuration format version; must be [`CONFIG_VERSION`] (1).
    pub version: u32,
    /// `[system]`: the bubbles and the box (MODEL.md §2).
    pub system: System,
    /// `[packing]`: the FIRE relaxation of the initial packing (MODEL.md §5).
    pub packing: Packing,
    /// `[shear]`: the protocol and how far it shears (MODEL.md §5, 10).
    pub shear: Shear,
    /// `[dynamics]`: the drag law and its regularisation (MODEL.md §4).
    pub dynamics: Dynamics,
    /// `[integrator]`: the time integrator and its error control (MODEL.md §6).
    pub integrator: Integrator,
    /// `[output]`: the run folder and how often its files are written (MODEL.md §9).
    pub output: Output,
    /// `[analysis]`: the T1 and rearrangement detectors (MODEL.md §7).
    pub analysis: Analysis,
}

/// `[system]`: the bubbles, their radii and the box (MODEL.md §2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct System {
    /// `system.n_bubbles`: `N_bub`, the number of bubbles; `>= 2`.
    pub n_bubbles: usize,
    /// `system.phi`: the gas area fraction `sum pi R_i^2 / (L_x L_y)`, which fixes the box
    /// area; in `(0, 2]`.
    pub phi: f64,
    /// `system.radii`: the radius distribution (flat, triangular, gaussian or mono), of
    /// mean ⟨R⟩ = 1.
    pub radii: RadiusDistribution,
    /// `system.radius_half_width`: `w`, radii lie in `[1 - w, 1 + w]` (units ⟨R⟩; the
    /// paper's 0.8); in `[1e-6, 1)` ([`MIN_RADIUS_HALF_WIDTH`]).
    pub radius_half_width: f64,
    /// `system.radius_sigma`: standard deviation of the gaussian distribution before its
    /// truncation to `[1 - w, 1 + w]` (units ⟨R⟩); finite, `> 0`, and with `radii =
    /// "gaussian"` at most [`MAX_SIGMA_OVER_HALF_WIDTH`] times `w`.
    pub radius_sigma: f64,
    /// `system.aspect`: the box's aspect ratio `L_x / L_y`; finite, `> 0`.
    pub aspect: f64,
    /// `system.seed`: the random seed of the radii and the initial positions.
    pub seed: u64,
    /// `system.boundary`: plates (the paper's) or Lees–Edwards; Lees–Edwards is refused
    /// under `shear.protocol = "stress"`, which needs a top plate.
    pub boundary: Boundary,
}

/// `system.boundary` (MODEL.md §10): plates (the paper's) or lees-edwards.
pub use crate::model::geometry::Boundary;

/// `[packing]`: the FIRE relaxation of the initial packing at zero strain (MODEL.md §5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Packing {
    /// `packing.force_tol`: the packing is relaxed once the largest force `|F_i|` is below
    /// this (units F0); finite, `> 0`.
    pub force_tol: f64,
    /// `packing.max_iterations`: the limit on FIRE iterations of the relaxation; `>= 1`.
    pub max_iterations: u64,
}

/// `[shear]`: the protocol, its rate, strain and transient, and the protocol's own keys
/// ([`Spec`], defined with each protocol).
#[derive(Debug, Clone, PartialEq)]
pub struct Shear {
    /// `shear.rate`: the shear rate `gamma_dot` of `protocol = "rate"`, which is the
    /// capillary number (units 1/tau_d; the other protocols impose their own,
    /// [`Shear::imposed_rate`]); in `(0, 10]`.
    pub rate: f64,
    /// `shear.strain`: the strain sheared after the transient, the measured part
    /// (accumulated strain under oscillatory and stress-controlled shear); finite, `> 0`.
    pub strain: f64,
    /// `shear.transient`: the strain sheared first and discarded from every statistic;
    /// finite, `>= 0`.
    pub transient: f64,
    /// The protocol (`shear.protocol`, [`Shear::protocol`]) with its own keys, read apart
    /// from the others ([`Config::from_toml_str`]).
    pub spec: Spec,
}

/// The keys of `[shear]` every protocol has.
#[derive(Deserialize)]
#[serde(deny_unknown_fields, default)]
struct CommonShear {
    protocol: ProtocolKind,
    rate: f64,
    strain: f64,
    transient: f64,
}

impl Default for CommonShear {
    fn default() -> CommonShear {
        let s = Shear::default();
        CommonShear {
            protocol: s.protocol(),
            rate: s.rate,
            strain: s.strain,
            transient: s.transient,
        }
    }
}

impl<'de> Deserialize<'de> for Shear {
    /// The common keys; the protocol's own are taken out of the table before and read by
    /// [`Spec::parse`], so here it has its defaults.
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Shear, D::Error> {
        let c = CommonShear::deserialize(d)?;
        Ok(Shear {
            rate: c.rate,
            strain: c.strain,
            transient: c.transient,
            spec: Spec::default_of(c.protocol),
        })
    }
}

impl Serialize for Shear {
    /// The common keys, then the protocol's in its order.
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        #[derive(Serialize)]
        struct Out<'a> {
            protocol: ProtocolKind,
            rate: f64,
            strain: f64,
            transient: f64,
            #[serde(flatten)]
            spec: &'a Spec,
        }
        Out {
            protocol: self.protocol(),
            rate: self.rate,
            strain: self.strain,
            transient: self.transient,
            spec: &self.spec,
        }
        .serialize(s)
    }
}

/// `[dynamics]`: the drag law of the overdamped motion and its regularisation (MODEL.md §4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Dynamics {
    /// `dynamics.dissipation`: mean-field (the paper's eq. 4), local (eqs. 3 and 5) or
    /// constant-drag (Olsson & Teitel's RD0, `b (v_i - v_affine) = F_i`).
    pub dissipation: DissipationForm,
    /// `dynamics.drag_ramp`: `delta_w` (units ⟨R⟩), each contact's drag weight is
    /// `min(1, overlap / delta_w)`; 0 gives the paper's literal equations; in `[0, 0.5]`.
    pub drag_ramp: f64,
    /// `dynamics.drag_floor`: whether an interior bubble's total drag weight is kept at or
    /// above that of one full contact (mean-field `N_i -> max(1, N_i)`; local, an extra
    /// drag `max(0, 1 - sum_j w_ij) b (v_i - v_affine)`); no effect at `drag_ramp = 0`.
    pub drag_floor: bool,
    /// `dynamics.background_drag`: `eps`, an extra drag `eps b (v_i - v_affine)` on every
    /// interior bubble (0 is the paper's model); in `[0, 1]`; when not given, 0 at a
    /// constant rate and [`AQS_BACKGROUND_DRAG`] under AQS.
    pub background_drag: f64,
    /// `dynamics.local_solver`: the solver of the local-dissipation system (sparse
    /// Cholesky or conjugate gradients).
    pub local_solver: LocalSolver,
    /// `dynamics.solver_tol`: the relative residual of a conjugate-gradient solve (unused
    /// by Cholesky); in `(0, 1e-3]`.
    pub solver_tol: f64,
}

/// `[integrator]`: the time integrator, its error control and step limits (MODEL.md §6).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Integrator {
    /// `integrator.method`: bs3, rkc, ros2 or ros34pw2; when not given, [`default_method`]
    /// (ROS34PW2 for local dissipation at a constant rate, RKC otherwise).
    pub method: Method,
    /// `integrator.tol`: the absolute part of the local error of the positions allowed per
    /// step (units ⟨R⟩); finite, `>= 0`, `> 0` under the stress protocol; when not given,
    /// the method's default (1e-3, or 1e-5 for bs3).
    pub tol: f64,
    /// `integrator.tol_strain`: the error allowed per unit of imposed strain (units ⟨R⟩):
    /// a step of strain `d` may err by `tol + tol_strain d`; finite, `>= 0`, and `tol +
    /// tol_strain > 0`.
    pub tol_strain: f64,
    /// `integrator.h_init`: the first step size (units tau_d); finite, `> 0`.
    pub h_init: f64,
    /// `integrator.h_min`: the smallest step size before the run stops with an error
    /// (units tau_d); finite, `> 0`.
    pub h_min: f64,
    /// `integrator.h_max`: the largest step size (units tau_d); finite, `>= h_min`.
    pub h_max: f64,
    /// `integrator.max_steps`: the limit on accepted plus rejected steps of the run;
    /// `>= 1`.
    pub max_steps: u64,
    /// `integrator.skin`: the Verlet-list skin (units ⟨R⟩); finite, `> 0`.
    pub skin: f64,
}

/// `[output]`: the run folder and how often its files are written (MODEL.md §9).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Output {
    /// `output.dir`: the run folder (overridden by `--out`); not empty.
    pub dir: String,
    /// `output.interval`: the strain between rows of `timeseries.csv`, also the grid on
    /// which states land; finite, `> 0`.
    pub interval: f64,
    /// `output.trajectory_interval`: the strain between frames of `trajectory.gsd` (0: no
    /// trajectory); finite, `>= 0`.
    pub trajectory_interval: f64,
    /// `output.checkpoint_interval`: the strain between checkpoints for `--resume` (0:
    /// none); finite, `>= 0`.
    pub checkpoint_interval: f64,
}

/// T1 proximity coefficient `a` of MODEL.md §7: a number `>= 1` or `auto` (= 1/phi).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Proximity {
    /// `"auto"`: `a = 1/phi`, from `system.phi`.
    Auto,
    /// A given coefficient `a`; in `[1, 3]`.
    Value(f64),
}

impl Serialize for Proximity {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Proximity::Auto => s.serialize_str("auto"),
            Proximity::Value(v) => s.serialize_f64(*v),
        }
    }
}

impl<'de> Deserialize<'de> for Proximity {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Num(f64),
            Int(i64),
            Text(String),
        }
        match Raw::deserialize(d)
            .map_err(|_| serde::de::Error::custom("must be a number >= 1 or \"auto\""))?
        {
            Raw::Num(v) => Ok(Proximity::Value(v)),
            Raw::Int(v) => Ok(Proximity::Value(v as f64)),
            Raw::Text(t) if t == "auto" => Ok(Proximity::Auto),
            Raw::Text(t) => Err(serde::de::Error::custom(format!(
                "\"{t}\" is not a number >= 1 or \"auto\""
            ))),
        }
    }
}

/// `[analysis]`: the settings of the T1 and rearrangement detectors (MODEL.md §7).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Analysis {
    /// `analysis.proximity`: the T1 proximity coefficient `a`, neighbours being pairs with
    /// `d_ij < a (R_i + R_j)`; a number in `[1, 3]` or `"auto"` for `1/phi`.
    pub proximity: Proximity,
    /// `analysis.t1_max_duration`: only T1 events shorter than this strain are counted;
    /// finite, `> 0`.
    pub t1_max_duration: f64,
    /// `analysis.event_link_distance`: a T1 joins a rearrangement (`events.csv`) when it
    /// shares a bubble with it or its centre lies closer than this to the centre of one of
    /// its T1s (units ⟨R⟩); finite, `> 0`.
    pub event_link_distance: f64,
    /// `analysis.event_link_strain`: a T1 joins a rearrangement only if it ended within
    /// this strain of the rearrangement's last T1, and a rearrangement nothing joined for
    /// this long is closed; finite, `> 0`.
    pub event_link_strain: f64,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            version: CONFIG_VERSION,
            system: System::default(),
            packing: Packing::default(),
            shear: Shear::default(),
            dynamics: Dynamics::default(),
            integrator: Integrator::default(),
            output: Output::default(),
            analysis: Analysis::default(),
        }
    }
}

impl Default for System {
    fn default() -> Self {
        let p = PackingSpec::default();
        System {
            n_bubbles: p.n_bubbles,
            phi: p.phi,
            radii: p.radii,
            radius_half_width: p.radius_half_width,
            radius_sigma: p.radius_sigma,
            aspect: p.aspect,
            seed: p.seed,
            boundary: p.boundary,
        }
    }
}

impl Default for Packing {
    fn default() -> Self {
        let p = PackingSpec::default();
        Packing {
            force_tol: p.force_tol,
            max_iterations: p.max_iterations,
        }
    }
}

impl Default for Shear {
    fn default() -> Self {
        Shear {
            rate: 1e-3,
            strain: 5.0,
            transient: 1.0,
            spec: Spec::default(),
        }
    }
}

impl Default for Dynamics {
    fn default() -> Self {
        Dynamics {
            dissipation: DissipationForm::MeanField,
            drag_ramp: 1e-4,
            drag_floor: true,
            background_drag: 0.0,
            local_solver: LocalSolver::Cholesky,
            solver_tol: 1e-10,
        }
    }
}

impl Default for Integrator {
    fn default() -> Self {
        let s = crate::dynamics::integrate::Settings::default();
        Integrator {
            method: Method::Rkc,
            tol: Method::Rkc.default_tol(),
            tol_strain: 0.0,
            h_init: s.h_init,
            h_min: s.h_min,
            h_max: s.h_max,
            max_steps: s.max_steps,
            skin: crate::model::contacts::DEFAULT_SKIN,
        }
    }
}

impl Default for Output {
    fn default() -> Self {
        Output {
            dir: "runs/default".into(),
            interval: 0.01,
            trajectory_interval: 0.02,
            checkpoint_interval: 1.0,
        }
    }
}

impl Default for Analysis {
    fn default() -> Self {
        Analysis {
            proximity: Proximity::Value(1.0),
            t1_max_duration: 2.0,
            event_link_distance: 3.0,
            event_link_strain: 0.01,
        }
    }
}

/// Comment for every key of the file, in file order: `(section, key, comment)`.
/// `section` is empty for top-level keys. A test checks this covers every key.
const KEY_DOCS: &[(&str, &str, &str)] = &[
    ("", "version", "configuration format version (must be 1)"),
    ("system", "n_bubbles", "N_bub, number of bubbles (>= 2)"),
    (
        "system",
        "phi",
        "gas area fraction sum(pi R^2)/(L_x L_y), in (0, 2]",
    ),
    (
        "system",
        "radii",
        "radius distribution: flat | triangular | gaussian | mono (mean <R> = 1)",
    ),
    (
        "system",
        "radius_half_width",
        "radii lie in [1 - w, 1 + w]; w in [1e-6, 1); paper: 0.8",
    ),
    (
        "system",
        "radius_sigma",
        "standard deviation of the gaussian distribution, > 0",
    ),
    ("system", "aspect", "L_x / L_y, > 0"),
    ("system", "seed", "random seed: radii and initial positions"),
    (
        "system",
        "boundary",
        "plates (between two plates, periodic in x) | lees-edwards (periodic in x and y, images in y shifted by gamma L_y; no plates, so not with shear.protocol = stress)",
    ),
    (
        "packing",
        "force_tol",
        "equilibration ends when the largest force |F_i| < force_tol (units F0), > 0",
    ),
    (
        "packing",
        "max_iterations",
        "limit on FIRE iterations of the equilibration, >= 1",
    ),
    (
        "shear",
        "protocol",
        "rate (constant shear rate between the plates) | aqs (athermal quasistatic: affine strain steps of aqs_step, each relaxed at fixed strain) | oscillatory (strain amplitude sin(frequency t)) | stress (a constant shear stress on the top plate; rate_measured in summary.json)",
    ),
    (
        "shear",
        "rate",
        "gamma_dot, the capillary number (units 1/tau_d), in (0, 10]; imposed under protocol = rate only",
    ),
    (
        "shear",
        "strain",
        "strain sheared after the transient (measured part), > 0",
    ),
    (
        "shear",
        "transient",
        "strain discarded before statistics, >= 0",
    ),
    (
        "dynamics",
        "dissipation",
        "mean-field (paper eq. 4) | local (paper eqs. 3, 5) | constant-drag (Olsson & Teitel's RD0: b (v - v_affine) = F; drag_floor and background_drag do not enter)",
    ),
    (
        "dynamics",
        "drag_ramp",
        "delta_w: contact drag weight min(1, overlap/delta_w); 0 = the paper's literal equations; in [0, 0.5]; default from docs/VALIDATION.md",
    ),
    (
        "dynamics",
        "drag_floor",
        "true: an interior bubble's total drag weight never falls below that of one full contact (mean-field N_i -> max(1, N_i); local: an extra drag max(0, 1 - sum_j w_ij) b (v_i - v_affine)), so its velocity is continuous when it touches; false: the ramp alone (a bubble held only by contacts shallower than drag_ramp moves at k drag_ramp whatever their depth); no effect at drag_ramp = 0",
    ),
    (
        "dynamics",
        "background_drag",
        "eps: an extra drag eps b (v_i - v_affine) on every interior bubble (MODEL.md §4); 0 = the paper's model; in [0, 1]; when not given, 0 under shear.protocol = rate and 1e-3 under aqs (relaxations stall without it)",
    ),
    (
        "dynamics",
        "local_solver",
        "local-dissipation solver: cholesky (sparse direct) | cg (conjugate gradients)",
    ),
    (
        "dynamics",
        "solver_tol",
        "cg only: relative residual of the local-dissipation solve, in (0, 1e-3]",
    ),
    (
        "integrator",
        "method",
        "time integrator: bs3 (Bogacki-Shampine 3(2), explicit) | rkc (Runge-Kutta-Chebyshev, stabilised explicit) | ros2 (Rosenbrock-W of order 2, linearly implicit) | ros34pw2 (Rosenbrock-W of order 3, linearly implicit); when not given, ros34pw2 for dynamics.dissipation = local under shear.protocol = rate, rkc otherwise (the cost study in BENCHMARKS.md)",
    ),
    (
        "integrator",
        "tol",
        "absolute part of the local error allowed per step (units <R>), >= 0; when not given, 1e-3 for rkc, ros2 and ros34pw2, 1e-5 for bs3 (the integrator study in docs/VALIDATION.md)",
    ),
    (
        "integrator",
        "tol_strain",
        "error allowed per unit of strain (units <R>): a step of strain d may err by tol + tol_strain d, the same at every rate; >= 0, tol + tol_strain > 0",
    ),
    ("integrator", "h_init", "first step size (units tau_d), > 0"),
    (
        "integrator",
        "h_min",
        "smallest step size before the run stops with an error, > 0",
    ),
    (
        "integrator",
        "h_max",
        "largest step size (units tau_d), >= h_min; the default lets the steps of slow shear grow with 1/rate (at rate 1e-7 a cap of 1e3 made 10^4 steps per strain)",
    ),
    (
        "integrator",
        "max_steps",
        "limit on accepted plus rejected steps, >= 1",
    ),
    ("integrator", "skin", "Verlet-list skin (units <R>), > 0"),
    ("output", "dir", "run folder (overridden by --out)"),
    (
        "output",
        "interval",
        "strain between rows of timeseries.csv, > 0",
    ),
    (
        "output",
        "trajectory_interval",
        "strain between frames of trajectory.gsd (0 = no trajectory), >= 0",
    ),
    (
        "output",
        "checkpoint_interval",
        "strain between checkpoints for --resume (0 = none), >= 0",
    ),
    (
        "analysis",
        "proximity",
        "T1 proximity coefficient a in [1, 3], or \"auto\" for 1/phi",
    ),
    (
        "analysis",
        "t1_max_duration",
        "only T1 events shorter than this strain are counted, > 0",
    ),
    (
        "analysis",
        "event_link_distance",
        "rearrangements (events.csv): T1s whose centres are closer than this (units <R>) join one event, > 0",
    ),
    (
        "analysis",
        "event_link_strain",
        "rearrangements: ... and which ended within this strain of the event's last T1 (an event nothing joined for this long is closed), > 0",
    ),
];

impl Shear {
    /// `shear.protocol`: the protocol of [`Shear::spec`].
    pub fn protocol(&self) -> ProtocolKind {
        self.spec.kind()
    }

    /// The shear rate the protocol imposes (units 1/tau_d): `rate`, the peak rate
    /// `gamma_0 omega` of an oscillation, 0 for quasistatic steps and a driven plate.
    pub fn imposed_rate(&self) -> f64 {
        self.spec.get().imposed_rate(self.rate)
    }

    /// What every protocol's run takes from the configuration.
    pub fn common(&self, integrator: &Integrator) -> Common {
        Common {
            rate: self.rate,
            tol: integrator.tol,
            tol_strain: integrator.tol_strain,
        }
    }
}

/// Keys whose default depends on other keys (resolved in [`Config::from_toml_str`]): the
/// dump comments them out, so that a dump edited to another protocol, form or method
/// behaves as `--set` does.
const DEPENDENT_DEFAULTS: &[(&str, &str)] = &[
    ("dynamics", "background_drag"),
    ("integrator", "method"),
    ("integrator", "tol"),
];

/// The default configuration as a TOML file with a comment on every key.
pub fn commented_default() -> String {
    let table = toml::Table::try_from(Config::default()).expect("default config serialises");
    let mut out = String::from(
        "# foam run configuration: every key with its default. A commented-out key takes a\n\
         # default that depends on other keys (its comment gives the rule): uncomment it to fix it.\n",
    );
    let mut section = "";
    for (sec, key, doc) in KEY_DOCS {
        let value = if sec.is_empty() {
            &table[*key]
        } else {
            &table[*sec][*key]
        };
        if *sec != section {
            out.push_str(&format!("\n[{sec}]\n"));
            section = sec;
        }
        let hash = if DEPENDENT_DEFAULTS.contains(&(*sec, *key)) {
            "# "
        } else {
            ""
        };
        out.push_str(&format!("{hash}{key} = {value}  # {doc}\n"));
        if *sec == "shear" && *key == "transient" {
            for kind in Spec::KINDS {
                let spec = Spec::default_of(kind);
                let values = toml::Table::try_from(&spec).expect("a spec serialises");
                for (k, doc) in spec.get().keys() {
                    let value = match &values[*k] {
                        toml::Value::Float(v) => format!("{v:e}"),
                        v => v.to_string(),
                    };
                    out.push_str(&format!(
                        "# {k} = {value}  # protocol = \"{kind}\" only: {doc}\n"
                    ));
                }
            }
        }
    }
    out
}

/// A value as an error message shows it: a float far from 1 in scientific notation (1e300,
/// not 301 digits), everything else as written.
trait Shown {
    fn shown(&self) -> String;
}

impl Shown for f64 {
    fn shown(&self) -> String {
        number(*self)
    }
}

/// A number as messages show it: scientific notation far from 1 (1e300, not 301 digits;
/// 1e-9, not 0.000000001), plain otherwise.
pub fn number(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && a.is_finite() && !(1e-4..1e9).contains(&a) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

macro_rules! shown_as_displayed {
    ($($t:ty),*) => {$(
        impl Shown for $t {
            fn shown(&self) -> String {
                self.to_string()
            }
        }
    )*};
}
shown_as_displayed!(u32, u64, usize, String, &str);

fn err(key: &str, value: impl Shown, range: &str) -> ConfigError {
    let value = value.shown();
    ConfigError(format!("{key} = {value} is out of range: {range}"))
}

fn check(ok: bool, key: &str, value: impl Shown, range: &str) -> Result<(), ConfigError> {
    if ok {
        Ok(())
    } else {
        Err(err(key, value, range))
    }
}

fn finite_positive(key: &str, v: f64) -> Result<(), ConfigError> {
    check(
        v.is_finite() && v > 0.0,
        key,
        v,
        "must be a finite number > 0",
    )
}

/// The smallest `system.radius_half_width`: below it `1 - w` and `1 + w` approach the
/// same double (at 1e-17 they are equal and the flat draw has an empty range).
pub const MIN_RADIUS_HALF_WIDTH: f64 = 1e-6;

/// The widest truncated Gaussian, in units of the half width: at 50 about one draw in 60
/// lies in `[1 - w, 1 + w]`; beyond, the rejection loop would run without end in effect.
pub const MAX_SIGMA_OVER_HALF_WIDTH: f64 = 50.0;

pub use crate::protocol::aqs::{AQS_BACKGROUND_DRAG, MIN_AQS_FORCE_TOL};

/// `integrator.method` when not given: the protocol's rule
/// ([`crate::protocol::ProtocolSpec::default_method`])
/// given the law's method at a constant rate ([`crate::dynamics::Law::method_at_rate`]:
/// ROS34PW2 for local drag, whose stages each cost one SPD solve that an explicit
/// evaluation costs anyway, RKC for the pointwise laws, whose evaluations are cheap). The
/// other protocols take RKC: AQS relaxations stall under ROS34PW2 (the prediction of
/// contacts ahead holds a bubble), the stress protocol's moving plate has no W-matrix, and
/// oscillatory shear is non-autonomous, which a W-method without a time derivative
/// handles at reduced order.
pub fn default_method(form: DissipationForm, spec: &Spec) -> Method {
    spec.get().default_method(form.law().method_at_rate)
}

impl Config {
    /// Parses a TOML document, applies `overrides` (`section.key=value`, the value in TOML
    /// syntax, or a bare string), and validates.
    pub fn from_toml_str(text: &str, overrides: &[String]) -> Result<Config, ConfigError> {
        let mut table: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| ConfigError(format!("invalid TOML: {e}")))?;
        for o in overrides {
            apply_override(&mut table, o)?;
        }
        let given = |section: &str, key: &str| {
            table
                .get(section)
                .and_then(|t| t.as_table())
                .is_some_and(|t| t.contains_key(key))
        };
        let (given_method, given_tol, given_drag) = (
            given("integrator", "method"),
            given("integrator", "tol"),
            given("dynamics", "background_drag"),
        );
        // the protocols' own keys are read apart, by the protocol chosen
        let mut own = toml::Table::new();
        if let Some(shear) = table.get_mut("shear").and_then(|t| t.as_table_mut()) {
            let keys: Vec<String> = shear
                .keys()
                .filter(|k| Spec::owner_of(k).is_some())
                .cloned()
                .collect();
            for k in keys {
                own.insert(k.clone(), shear.remove(&k).expect("listed"));
            }
        }
        let mut cfg: Config = serde_path_to_error::deserialize(table).map_err(|e| {
            let path = e.path().to_string();
            let msg = clean_de_error(e.into_inner());
            // name the key, unless the message already does (unknown fields)
            ConfigError(if path == "." {
                msg
            } else {
                format!("{path}: {msg}")
            })
        })?;
        let protocol = cfg.shear.protocol();
        for k in own.keys() {
            let owner = Spec::owner_of(k).expect("an owned key");
            if owner != protocol {
                return Err(ConfigError(format!(
                    "shear.{k} belongs to shear.protocol = \"{owner}\", not \"{protocol}\""
                )));
            }
        }
        cfg.shear.spec = Spec::parse(protocol, own).map_err(|e| {
            let path = e.path().to_string();
            ConfigError(format!("shear.{path}: {}", clean_de_error(e.into_inner())))
        })?;
        if !given_method {
            cfg.integrator.method = default_method(cfg.dynamics.dissipation, &cfg.shear.spec);
        }
        if !given_tol {
            cfg.integrator.tol = cfg.integrator.method.default_tol();
        }
        if let (false, Some(eps)) = (given_drag, cfg.shear.spec.get().background_drag()) {
            cfg.dynamics.background_drag = eps;
        }
        cfg.validate()?;
        Ok(cfg)
    }

    /// Reads a config file (`None`: the defaults) with overrides.
    pub fn load(path: Option<&Path>, overrides: &[String]) -> Result<Config, ConfigError> {
        let text = match path {
            Some(p) => std::fs::read_to_string(p)
                .map_err(|e| ConfigError(format!("cannot read config {}: {e}", p.display())))?,
            None => String::new(),
        };
        Config::from_toml_str(&text, overrides).map_err(|e| match path {
            Some(p) => ConfigError(format!("{}: {e}", p.display())),
            None => e,
        })
    }

    /// The resolved configuration as TOML, every default filled in.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("config serialises")
    }

    /// The packing this configuration asks for (MODEL.md §2, 5).
    pub fn packing_spec(&self) -> PackingSpec {
        let s = &self.system;
        PackingSpec {
            n_bubbles: s.n_bubbles,
            phi: s.phi,
            radii: s.radii,
            radius_half_width: s.radius_half_width,
            radius_sigma: s.radius_sigma,
            aspect: s.aspect,
            boundary: s.boundary,
            seed: s.seed,
            force_tol: self.packing.force_tol,
            max_iterations: self.packing.max_iterations,
            skin: self.integrator.skin,
        }
    }

    /// T1 proximity coefficient `a` with `auto` resolved to `1/phi`.
    pub fn proximity(&self) -> f64 {
        match self.analysis.proximity {
            Proximity::Auto => 1.0 / self.system.phi,
            Proximity::Value(a) => a,
        }
    }

    /// Checks every value against its allowed range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check(
            self.version == CONFIG_VERSION,
            "version",
            self.version,
            "this build reads version 1",
        )?;
        let s = &self.system;
        check(
            s.n_bubbles >= 2,
            "system.n_bubbles",
            s.n_bubbles,
            "must be >= 2",
        )?;
        check(
            s.phi.is_finite() && s.phi > 0.0 && s.phi <= 2.0,
            "system.phi",
            s.phi,
            "must be in (0, 2]",
        )?;
        check(
            s.radius_half_width >= MIN_RADIUS_HALF_WIDTH && s.radius_half_width < 1.0,
            "system.radius_half_width",
            s.radius_half_width,
            "must be in [1e-6, 1) (radii = \"mono\" for equal radii)",
        )?;
        finite_positive("system.radius_sigma", s.radius_sigma)?;
        check(
            s.radii != RadiusDistribution::Gaussian
                || s.radius_sigma <= MAX_SIGMA_OVER_HALF_WIDTH * s.radius_half_width,
            "system.radius_sigma",
            s.radius_sigma,
            "with radii = \"gaussian\", at most 50 x system.radius_half_width (the draw, \
             truncated to [1 - w, 1 + w], would reject nearly every sample)",
        )?;
        finite_positive("system.aspect", s.aspect)?;
        finite_positive("packing.force_tol", self.packing.force_tol)?;
        check(
            self.packing.max_iterations >= 1,
            "packing.max_iterations",
            self.packing.max_iterations,
            "must be >= 1",
        )?;
        let sh = &self.shear;
        check(
            sh.rate.is_finite() && sh.rate > 0.0 && sh.rate <= 10.0,
            "shear.rate",
            sh.rate,
            "must be in (0, 10]",
        )?;
        finite_positive("shear.strain", sh.strain)?;
        sh.spec
            .get()
            .check()
            .map_err(|e| err(&format!("shear.{}", e.key), e.value, &e.range))?;
        check(
            sh.transient.is_finite() && sh.transient >= 0.0,
            "shear.transient",
            sh.transient,
            "must be a finite number >= 0",
        )?;
        let d = &self.dynamics;
        check(
            d.drag_ramp.is_finite() && (0.0..=0.5).contains(&d.drag_ramp),
            "dynamics.drag_ramp",
            d.drag_ramp,
            "must be in [0, 0.5]",
        )?;
        check(
            d.background_drag.is_finite() && (0.0..=1.0).contains(&d.background_drag),
            "dynamics.background_drag",
            d.background_drag,
            "must be in [0, 1]",
        )?;
        check(
            d.solver_tol > 0.0 && d.solver_tol <= 1e-3,
            "dynamics.solver_tol",
            d.solver_tol,
            "must be in (0, 1e-3]",
        )?;
        let i = &self.integrator;
        for (key, v) in [
            ("integrator.tol", i.tol),
            ("integrator.tol_strain", i.tol_strain),
        ] {
            check(
                v.is_finite() && v >= 0.0,
                key,
                v,
                "must be a finite number >= 0",
            )?;
        }
        check(
            i.tol + i.tol_strain > 0.0,
            "integrator.tol",
            i.tol,
            "integrator.tol and integrator.tol_strain cannot both be 0",
        )?;
        if sh.spec.get().drives_plate() {
            check(
                i.tol > 0.0,
                "integrator.tol",
                i.tol,
                "must be > 0 under shear.protocol = \"stress\" (integrator.tol_strain needs an imposed rate and is not used)",
            )?;
            check(
                i.method.tableau().is_none(),
                "integrator.method",
                format!("\"{}\"", i.method),
                "shear.protocol = \"stress\" needs rkc or bs3 (the linearly implicit methods have no Jacobian for a moving plate)",
            )?;
        }
        check(
            !(s.boundary == Boundary::LeesEdwards && sh.spec.get().drives_plate()),
            "system.boundary",
            "\"lees-edwards\"",
            "shear.protocol = \"stress\" drives the top plate, and Lees–Edwards boundaries have no plates: use system.boundary = \"plates\"",
        )?;
        finite_positive("integrator.h_init", i.h_init)?;
        finite_positive("integrator.h_min", i.h_min)?;
        check(
            i.h_max.is_finite() && i.h_max >= i.h_min,
            "integrator.h_max",
            i.h_max,
            &format!("must be finite and >= integrator.h_min = {}", i.h_min),
        )?;
        check(
            i.max_steps >= 1,
            "integrator.max_steps",
            i.max_steps,
            "must be >= 1",
        )?;
        finite_positive("integrator.skin", i.skin)?;
        finite_positive("output.interval", self.output.interval)?;
        check(
            self.output.checkpoint_interval.is_finite() && self.output.checkpoint_interval >= 0.0,
            "output.checkpoint_interval",
            self.output.checkpoint_interval,
            "must be a finite number >= 0",
        )?;
        check(
            self.output.trajectory_interval.is_finite() && self.output.trajectory_interval >= 0.0,
            "output.trajectory_interval",
            self.output.trajectory_interval,
            "must be a finite number >= 0",
        )?;
        check(
            !self.output.dir.is_empty(),
            "output.dir",
            "\"\"",
            "must not be empty",
        )?;
        if let Proximity::Value(a) = self.analysis.proximity {
            check(
                a.is_finite() && (1.0..=3.0).contains(&a),
                "analysis.proximity",
                a,
                "must be in [1, 3] or \"auto\"",
            )?;
        }
        finite_positive("analysis.t1_max_duration", self.analysis.t1_max_duration)?;
        finite_positive(
            "analysis.event_link_distance",
            self.analysis.event_link_distance,
        )?;
        finite_positive(
            "analysis.event_link_strain",
            self.analysis.event_link_strain,
        )?;
        Ok(())
    }
}

/// serde's messages say "unknown field `x`, expected one of ..."; toml adds the position.
fn clean_de_error(e: toml::de::Error) -> String {
    let msg = e.message().trim();
    // serde's words for a number or a table given where a name is expected (issue 27)
    if msg.starts_with("invalid type: unit variant") || msg.contains("expected string only") {
        return "expected one of its names in quotes, not a number or a table \
                (`foam config` lists the choices)"
            .to_string();
    }
    msg.to_string()
}

/// Applies one `--set section.key=value` to a TOML table (a value that is not TOML is taken
/// as a string, so `dynamics.dissipation=local` works unquoted).
pub fn apply_override(table: &mut toml::Table, item: &str) -> Result<(), ConfigError> {
    let (key, raw) = item
        .split_once('=')
        .ok_or_else(|| ConfigError(format!("--set {item}: expected section.key=value")))?;
    let key = key.trim();
    let raw = raw.trim();
    let value = format!("v = {raw}")
        .parse::<toml::Table>()
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(raw.to_string()));
    let parts: Vec<&str> = key.split('.').collect();
    let (last, sections) = parts.split_last().expect("split yields one part");
    let mut cur = table;
    for sec in sections {
        let entry = cur
            .entry(sec.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        cur = entry
            .as_table_mut()
            .ok_or_else(|| ConfigError(format!("--set {item}: `{sec}` is not a section")))?;
    }
    cur.insert(last.to_string(), value);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_valid_and_round_trips() {
        let c = Config::default();
        c.validate().unwrap();
        let back = Config::from_toml_str(&c.to_toml(), &[]).unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn commented_default_parses_to_default_and_documents_every_key() {
        let text = commented_default();
        assert_eq!(
            Config::from_toml_str(&text, &[]).unwrap(),
            Config::default()
        );
        let table = toml::Table::try_from(Config::default()).unwrap();
        let mut n_keys = 0;
        for (k, v) in &table {
            match v.as_table() {
                Some(t) => {
                    for kk in t.keys() {
                        n_keys += 1;
                        assert!(
                            KEY_DOCS.iter().any(|(s, key, _)| s == k && key == kk),
                            "{k}.{kk} has no comment"
                        );
                    }
                }
                None => n_keys += 1,
            }
        }
        assert_eq!(n_keys, KEY_DOCS.len());
    }

    #[test]
    fn overrides_apply_and_unknown_keys_fail() {
        let c = Config::from_toml_str(
            "",
            &[
                "shear.rate=1e-2".into(),
                "dynamics.dissipation=local".into(),
            ],
        )
        .unwrap();
        assert_eq!(c.shear.rate, 1e-2);
        assert_eq!(c.dynamics.dissipation, DissipationForm::Local);
        let e = Config::from_toml_str("", &["shear.rat=1".into()]).unwrap_err();
        assert!(e.0.contains("rat"), "{e}");
        let e = Config::from_toml_str("", &["system.phi=0".into()]).unwrap_err();
        assert!(e.0.contains("system.phi") && e.0.contains("(0, 2]"), "{e}");
    }

    #[test]
    fn an_edited_dump_behaves_as_set() {
        // The newcomer's trap: a dump that froze dependent defaults kept background_drag 0
        // and tol 1e-3 after an edit to protocol = "aqs" and method = "bs3".
        let edited = commented_default()
            .replace("protocol = \"rate\"", "protocol = \"aqs\"")
            .replace("# method = \"rkc\"", "method = \"bs3\"");
        let set = ["shear.protocol=aqs".into(), "integrator.method=bs3".into()];
        assert_eq!(
            Config::from_toml_str(&edited, &[]).unwrap(),
            Config::from_toml_str("", &set).unwrap()
        );
        let local = commented_default().replace("\"mean-field\"", "\"local\"");
        let c = Config::from_toml_str(&local, &[]).unwrap();
        assert_eq!(c.integrator.method, Method::Ros34pw2);
    }

    #[test]
    fn the_method_follows_form_and_protocol_unless_given() {
        let method = |set: &[&str]| {
            let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
            Config::from_toml_str("", &set).unwrap().integrator.method
        };
        assert_eq!(method(&[]), Method::Rkc);
        assert_eq!(method(&["dynamics.dissipation=local"]), Method::Ros34pw2);
        for protocol in ["aqs", "oscillatory", "stress"] {
            let p = format!("shear.protocol={protocol}");
            assert_eq!(method(&["dynamics.dissipation=local", &p]), Method::Rkc);
        }
        let given = ["dynamics.dissipation=local", "integrator.method=rkc"];
        assert_eq!(method(&given), Method::Rkc);
    }

    #[test]
    fn tolerance_defaults_follow_the_method_unless_given() {
        let tol = |text: &str, set: &[&str]| {
            let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
            Config::from_toml_str(text, &set).unwrap().integrator.tol
        };
        assert_eq!(tol("", &[]), 1e-3);
        assert_eq!(tol("", &["integrator.method=bs3"]), 1e-5);
        assert_eq!(tol("[integrator]\nmethod = \"ros2\"\n", &[]), 1e-3);
        assert_eq!(
            tol("", &["integrator.method=bs3", "integrator.tol=1e-4"]),
            1e-4
        );
        assert_eq!(tol("[integrator]\ntol = 2e-3\n", &[]), 2e-3);
    }

    #[test]
    fn aqs_gets_a_background_drag_unless_given() {
        let eps = |set: &[&str]| {
            let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
            Config::from_toml_str("", &set)
                .unwrap()
                .dynamics
                .background_drag
        };
        assert_eq!(eps(&[]), 0.0);
        assert_eq!(eps(&["shear.protocol=aqs"]), AQS_BACKGROUND_DRAG);
        assert_eq!(
            eps(&["shear.protocol=aqs", "dynamics.background_drag=0"]),
            0.0
        );
    }

    #[test]
    fn proximity_auto_is_inverse_phi() {
        let c = Config::from_toml_str(
            "[system]\nphi = 0.8\n[analysis]\nproximity = \"auto\"\n",
            &[],
        )
        .unwrap();
        assert!((c.proximity() - 1.25).abs() < 1e-15);
    }
}
