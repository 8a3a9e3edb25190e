//! Time integration of `dr/dt = v(r)` (MODEL.md §6, 10): the [`Integrator`] trait and its methods,
//! Bogacki–Shampine 3(2) ([`bs3`]), Runge–Kutta–Chebyshev ([`rkc`]) and the Rosenbrock-W
//! methods ROS2 and ROS34PW2 ([`rosw`]).
//!
//! Every method is adaptive, with local error control in the max norm over all coordinates
//! against a [`Tolerance`] that may grow with the step (error per unit step), and counts its
//! work in [`Counters`]. After an accepted step the model's last evaluation was at the new
//! point ([`System::eval_final`]), so its by-products (energy, contacts) describe the
//! accepted state.

pub mod bs3;
mod control;
pub mod rkc;
pub mod rosw;

use super::{DynamicsError, Model};
use crate::model::StateError;
use serde::{Deserialize, Serialize};
use std::fmt;

/// A position or velocity of one bubble.
pub type V2 = [f64; 2];

/// The right-hand side of a system `dy/dt = f(t, y)` as the integrators see it. The model
/// depends on `t` only through the images of Lees–Edwards boundaries (between plates the
/// plate bubbles' positions carry the strain), so every method evaluates its stages at
/// their own times `t + c_j h`.
pub trait System {
    /// What an evaluation fails with (the foam's: [`DynamicsError`]).
    type Error: fmt::Debug + Clone;

    /// `dy/dt` at an intermediate point `(t, y)` of a step.
    fn eval(&mut self, t: f64, y: &[V2], dydt: &mut [V2]) -> Result<(), Self::Error>;

    /// `dy/dt` at a point that becomes the new state if the step is accepted (and at the
    /// state itself after a refresh): there the system may compute what the run observes.
    fn eval_final(&mut self, t: f64, y: &[V2], dydt: &mut [V2]) -> Result<(), Self::Error> {
        self.eval(t, y, dydt)
    }

    /// A number that changes whenever the Jacobian may have changed by more than the smooth
    /// drift of `y` explains (contacts made or broken, a neighbour list rebuilt), as seen by
    /// the evaluations themselves. RKC then re-estimates its spectral radius, ROS2
    /// refactorises. A change made from outside needs the integrator's `refresh` instead.
    fn structure_version(&self) -> u64 {
        0
    }

    /// A cheap upper bound on the spectral radius of `df/dy` at `(t, y)`, if the system
    /// knows one. `evaluated`: the system's last evaluation was `eval_final(t, y)`, so it
    /// may use what it computed there.
    fn spectral_bound(&mut self, _t: f64, _y: &[V2], _evaluated: bool) -> Option<f64> {
        None
    }
}

/// A system that can solve with `W = I - c J`, `J` an approximation of the Jacobian at
/// `(t, y)` (for Rosenbrock-W methods).
pub trait LinearlyImplicit: System {
    /// Prepare `W = I - c J` at `(t, y)` (factorise). Called when `y`'s Jacobian or `c`
    /// changed. `ahead` is the displacement the step is expected to make: a system whose
    /// Jacobian switches on where the state goes (a contact that forms) may take that part
    /// of it in already, where a W-method's `J` is free to differ from the true one.
    fn prepare(&mut self, t: f64, y: &[V2], ahead: &[V2], c: f64) -> Result<(), Self::Error>;

    /// A number that changes when a factorisation made before cannot serve as `W` any
    /// more; by default the structure version (a switch of the Jacobian refactorises).
    fn jacobian_version(&self) -> u64 {
        self.structure_version()
    }
    /// `b <- W^{-1} b`.
    fn solve(&mut self, b: &mut [V2]) -> Result<(), Self::Error>;
}

impl System for Model {
    type Error = DynamicsError;

    fn eval(&mut self, t: f64, y: &[V2], dydt: &mut [V2]) -> Result<(), DynamicsError> {
        self.at_time(t);
        Model::eval(self, y, dydt)
    }

    fn eval_final(&mut self, t: f64, y: &[V2], dydt: &mut [V2]) -> Result<(), DynamicsError> {
        self.at_time(t);
        Model::eval_observed(self, y, dydt)
    }

    fn structure_version(&self) -> u64 {
        Model::structure_version(self)
    }

    fn spectral_bound(&mut self, t: f64, y: &[V2], evaluated: bool) -> Option<f64> {
        self.at_time(t);
        Model::spectral_bound(self, y, evaluated)
    }
}

/// Allowed local error of a step of size `h`: `abs + per_time * h` (units `<R>`, max norm).
/// `per_time > 0` is error-per-unit-step control: with `per_time = tol * rate` the error
/// allowed per unit of strain is `tol` whatever the shear rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerance {
    /// Allowed error per step whatever its size (units ⟨R⟩; `integrator.tol`).
    pub abs: f64,
    /// Allowed error per unit of step size (units ⟨R⟩/tau_d; `integrator.tol_strain` times
    /// the shear rate).
    pub per_time: f64,
}

impl Tolerance {
    /// Accepts every step whose error estimate is finite: with `h_cap` the integrators
    /// take fixed steps.
    pub const FIXED: Tolerance = Tolerance {
        abs: f64::INFINITY,
        per_time: 0.0,
    };

    /// Pure absolute control: `abs` per step (units ⟨R⟩).
    pub fn absolute(abs: f64) -> Tolerance {
        Tolerance { abs, per_time: 0.0 }
    }

    /// Pure error-per-unit-step control: `per_time h` for a step `h` (units ⟨R⟩/tau_d).
    pub fn per_unit_time(per_time: f64) -> Tolerance {
        Tolerance { abs: 0.0, per_time }
    }

    /// The error allowed for a step of size `h`.
    #[inline]
    pub fn of_step(&self, h: f64) -> f64 {
        self.abs + self.per_time * h
    }
}

/// Step-size limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// First proposed step (units tau_d).
    pub h_init: f64,
    /// Smallest step a rejection may propose before the integration fails (units tau_d).
    pub h_min: f64,
    /// Largest step (units tau_d).
    pub h_max: f64,
    /// Limit on accepted plus rejected steps.
    pub max_steps: u64,
}

impl Default for Settings {
    /// `integrator.h_init`, `h_min`, `h_max` and `max_steps` by default (units tau_d):
    /// `h_max` far above any step the foam allows, so the error control alone sets the
    /// steps (1e7 took 23% fewer evaluations than 1e3 at rate 1e-7, VALIDATION.md).
    fn default() -> Settings {
        Settings {
            h_init: 1e-2,
            h_min: 1e-12,
            h_max: 1e7,
            max_steps: 100_000_000,
        }
    }
}

/// Work done so far. Evaluations spent on spectral-radius estimates are included in
/// `rhs_evaluations`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Counters {
    /// Accepted steps.
    pub accepted: u64,
    /// Rejected attempts (a failing stage counts as one).
    pub rejected: u64,
    /// Evaluations of the right-hand side `v(t, r)`.
    pub rhs_evaluations: u64,
    /// Factorisations of `W` (Rosenbrock-W; a reloaded one after a restore counts too).
    #[serde(default)]
    pub factorizations: u64,
    /// Spectral-radius estimates made (RKC: bounds, power iterations and their updates).
    #[serde(default)]
    pub spectral_estimates: u64,
}

/// Why an [`Integrator`] step failed; `t` and `y` are then still the last accepted point.
#[derive(Debug, Clone, PartialEq)]
pub enum IntegrationError {
    /// The step size fell below `h_min`; carries the last right-hand-side failure, if any.
    StepUnderflow {
        /// Time of the last accepted point (units tau_d).
        t: f64,
        /// The step proposed last, below `h_min` or NaN (units tau_d).
        h: f64,
        /// The last right-hand-side failure among the rejected attempts, if any.
        cause: Option<DynamicsError>,
    },
    /// `integrator.max_steps`, the number of accepted plus rejected steps, was reached.
    TooManySteps(u64),
    /// The right-hand side failed at an accepted point.
    Dynamics(DynamicsError),
}

impl fmt::Display for IntegrationError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            IntegrationError::StepUnderflow { t, h, cause } => {
                write!(f, "step size {h:.3e} below integrator.h_min at t = {t}")?;
                if let Some(c) = cause {
                    write!(f, " ({c})")?;
                }
                Ok(())
            }
            IntegrationError::TooManySteps(n) => {
                write!(f, "integrator.max_steps = {n} reached")
            }
            IntegrationError::Dynamics(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for IntegrationError {}

/// Why a step of the generic integrators ([`rkc`], [`rosw`]) gave up. In every case `t`
/// and `y` are still the last accepted point.
#[derive(Clone, Debug, PartialEq)]
pub enum StepError<E> {
    /// Rejections drove the proposed step below `h_min`; `last_error` is the last failure of
    /// the system during this call, if any (a failing stage counts as a rejection).
    StepSizeUnderflow {
        /// Time of the last accepted point.
        t: f64,
        /// The step proposed last, below `h_min` or NaN.
        h: f64,
        /// The system's last failure during this call, if any.
        last_error: Option<E>,
    },
    /// `max_steps` accepted plus rejected steps have been taken.
    TooManySteps {
        /// Time of the last accepted point.
        t: f64,
        /// Accepted plus rejected steps taken.
        steps: u64,
    },
    /// The system failed at the accepted point itself, where a shorter step cannot help.
    System {
        /// Time of the accepted point.
        t: f64,
        /// The system's failure.
        error: E,
    },
}

impl From<StepError<DynamicsError>> for IntegrationError {
    fn from(e: StepError<DynamicsError>) -> IntegrationError {
        match e {
            StepError::StepSizeUnderflow { t, h, last_error } => IntegrationError::StepUnderflow {
                t,
                h,
                cause: last_error,
            },
            StepError::TooManySteps { steps, .. } => IntegrationError::TooManySteps(steps),
            StepError::System { error, .. } => IntegrationError::Dynamics(error),
        }
    }
}

/// Largest absolute value, NaN if any value is NaN (so that a blown-up step is rejected;
/// `f64::max` would silently skip the NaN).
#[inline]
pub(crate) fn max_abs(values: impl Iterator<Item = f64>) -> f64 {
    let mut m = 0.0f64;
    let mut nan = false;
    for v in values {
        let a = v.abs();
        nan |= a.is_nan();
        m = m.max(a);
    }
    if nan {
        f64::NAN
    } else {
        m
    }
}

/// Integration method (`integrator.method`, MODEL.md §6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Bogacki–Shampine 3(2), explicit.
    Bs3,
    /// Runge–Kutta–Chebyshev, second order, explicit with a stability interval ~0.65 s^2.
    #[default]
    Rkc,
    /// Rosenbrock-W, second order (two stages), linearly implicit with `W = M + c H` (the
    /// contact stiffness `K` in place of the Hessian where `M + c H` is not positive
    /// definite, [`crate::dynamics::implicit`]).
    Ros2,
    /// Rosenbrock-W, third order (four stages, Rang & Angermann), linearly implicit with
    /// the same `W`.
    Ros34pw2,
}

impl Method {
    /// `integrator.tol` when the configuration does not give it: the loosest tolerance at
    /// which the event statistics agree with a tight BS3 reference at rates 1e-3 to 1e-5
    /// and no spurious micro-drops appear (the integrator study, docs/VALIDATION.md).
    /// BS3's error estimate is of lower quality at large steps, so it needs a tighter one.
    pub fn default_tol(self) -> f64 {
        match self {
            Method::Bs3 => 1e-5,
            Method::Rkc | Method::Ros2 | Method::Ros34pw2 => 1e-3,
        }
    }

    /// The Rosenbrock-W tableau of a linearly implicit method.
    pub fn tableau(self) -> Option<rosw::Tableau> {
        match self {
            Method::Bs3 | Method::Rkc => None,
            Method::Ros2 => Some(rosw::ROS2),
            Method::Ros34pw2 => Some(rosw::ROS34PW2),
        }
    }
}

impl std::str::FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Method, String> {
        match s {
            "bs3" => Ok(Method::Bs3),
            "rkc" => Ok(Method::Rkc),
            "ros2" => Ok(Method::Ros2),
            "ros34pw2" => Ok(Method::Ros34pw2),
            _ => Err(format!(
                "unknown integrator `{s}` (bs3, rkc, ros2 or ros34pw2)"
            )),
        }
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Method::Bs3 => "bs3",
            Method::Rkc => "rkc",
            Method::Ros2 => "ros2",
            Method::Ros34pw2 => "ros34pw2",
        })
    }
}

/// An adaptive integrator of the model's equations of motion.
pub trait Integrator: Send {
    /// Takes one accepted step of at most `h_cap`, retrying with shorter steps as needed.
    /// Advances `t` and `y`; returns the step size taken. A step shortened to `h_cap` (to
    /// land on an output time) says nothing against the step size proposed next.
    fn step(
        &mut self,
        model: &mut Model,
        t: &mut f64,
        y: &mut Vec<V2>,
        h_cap: f64,
        tol: Tolerance,
    ) -> Result<f64, IntegrationError>;

    /// Re-evaluates the right-hand side at `(t, y)` after `y` or the model changed from
    /// outside (an affine strain step, a new shear rate).
    fn refresh(&mut self, model: &mut Model, t: f64, y: &[V2]) -> Result<(), IntegrationError>;

    /// `dy/dt` at the current point.
    fn velocity(&self) -> &[V2];

    /// Proposes at most `h` for the next step (after a step was undone from outside); RKC
    /// also estimates its spectral radius afresh (measured: restarted from its last
    /// direction, the power iteration found the same low radius, and an AQS relaxation
    /// alternated for 10^6 τ_d between an unstable step that was undone and a step that
    /// went nowhere).
    fn shorten(&mut self, h: f64);

    /// The work done so far.
    fn counters(&self) -> Counters;

    /// What a checkpoint needs to continue bit-identically (stages are recomputed).
    fn save(&self) -> serde_json::Value;

    /// Continues from an [`Integrator::save`] taken at the same `(t, y)` (after a
    /// [`Integrator::refresh`] there), refusing a state that does not parse or (RKC,
    /// Rosenbrock-W) does not fit this integrator.
    fn restore(&mut self, state: serde_json::Value) -> Result<(), StateError>;
}

impl Integrator for rkc::Rkc {
    fn step(
        &mut self,
        model: &mut Model,
        t: &mut f64,
        y: &mut Vec<V2>,
        h_cap: f64,
        tol: Tolerance,
    ) -> Result<f64, IntegrationError> {
        rkc::Rkc::step(self, model, t, y, h_cap, tol).map_err(IntegrationError::from)
    }

    fn refresh(&mut self, model: &mut Model, t: f64, y: &[V2]) -> Result<(), IntegrationError> {
        rkc::Rkc::refresh(self, model, t, y).map_err(IntegrationError::Dynamics)
    }

    fn velocity(&self) -> &[V2] {
        rkc::Rkc::velocity(self)
    }

    fn shorten(&mut self, h: f64) {
        let h = h.min(self.proposed_step());
        self.set_proposed_step(h);
        self.forget_stiffness();
    }

    fn counters(&self) -> Counters {
        rkc::Rkc::counters(self)
    }

    fn save(&self) -> serde_json::Value {
        serde_json::to_value(self.state()).expect("state serialises")
    }

    fn restore(&mut self, state: serde_json::Value) -> Result<(), StateError> {
        let s: rkc::State = serde_json::from_value(state).map_err(|e| format!("rkc state: {e}"))?;
        self.check_restorable(&s)?;
        rkc::Rkc::restore(self, &s);
        Ok(())
    }
}

impl Integrator for rosw::Rosw {
    fn step(
        &mut self,
        model: &mut Model,
        t: &mut f64,
        y: &mut Vec<V2>,
        h_cap: f64,
        tol: Tolerance,
    ) -> Result<f64, IntegrationError> {
        rosw::Rosw::step(self, model, t, y, h_cap, tol).map_err(IntegrationError::from)
    }

    fn refresh(&mut self, model: &mut Model, t: f64, y: &[V2]) -> Result<(), IntegrationError> {
        rosw::Rosw::refresh(self, model, t, y).map_err(IntegrationError::Dynamics)
    }

    fn velocity(&self) -> &[V2] {
        rosw::Rosw::velocity(self)
    }

    fn shorten(&mut self, h: f64) {
        let h = h.min(self.proposed_step());
        self.set_proposed_step(h);
    }

    fn counters(&self) -> Counters {
        rosw::Rosw::counters(self)
    }

    fn save(&self) -> serde_json::Value {
        serde_json::to_value(self.state()).expect("state serialises")
    }

    fn restore(&mut self, state: serde_json::Value) -> Result<(), StateError> {
        let s: rosw::State =
            serde_json::from_value(state).map_err(|e| format!("{self} state: {e}"))?;
        self.check_restorable(&s)?;
        rosw::Rosw::restore(self, &s);
        Ok(())
    }
}

/// A new integrator of `method` for `n` bubbles; [`Integrator::refresh`] evaluates its first
/// stage.
pub fn new(method: Method, settings: Settings, n: usize) -> Box<dyn Integrator> {
    match method {
        Method::Bs3 => Box::new(bs3::Bs3::new(settings, n)),
        Method::Rkc => Box::new(rkc::Rkc::new(
            n,
            rkc::Settings {
                h_init: settings.h_init,
                h_min: settings.h_min,
                h_max: settings.h_max,
                max_steps: settings.max_steps,
                ..rkc::Settings::default()
            },
        )),
        Method::Ros2 | Method::Ros34pw2 => Box::new(rosw::Rosw::new(
            method.tableau().expect("a Rosenbrock-W method"),
            n,
            rosw::Settings {
                h_init: settings.h_init,
                h_min: settings.h_min,
                h_max: settings.h_max,
                max_steps: settings.max_steps,
                ..rosw::Settings::default()
            },
        )),
    }
}

/// `out = y + sum_k c_k d_k`, coordinate-wise.
#[inline(always)]
pub(crate) fn axpy_into(out: &mut [V2], y: &[V2], terms: &[(f64, &[V2])]) {
    for (i, o) in out.iter_mut().enumerate() {
        let mut v = y[i];
        for (c, k) in terms {
            v[0] += c * k[i][0];
            v[1] += c * k[i][1];
        }
        *o = v;
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Step limits for tests: tiny steps allowed, unit steps at most.
    pub(crate) fn settings() -> Settings {
        Settings {
            h_init: 1e-3,
            h_min: 1e-14,
            h_max: 1.0,
            max_steps: 10_000_000,
        }
    }

    /// An integrator with a fixed absolute tolerance, stepped like the run loop does.
    pub(crate) struct Stepper {
        pub it: Box<dyn Integrator>,
        pub tol: Tolerance,
    }

    impl Stepper {
        pub(crate) fn new(
            method: Method,
            settings: Settings,
            tol: f64,
            model: &mut Model,
            y: &[V2],
        ) -> Stepper {
            let mut it = new(method, settings, y.len());
            it.refresh(model, 0.0, y).unwrap();
            Stepper {
                it,
                tol: Tolerance::absolute(tol),
            }
        }

        pub(crate) fn step(
            &mut self,
            model: &mut Model,
            t: &mut f64,
            y: &mut Vec<V2>,
            h_cap: f64,
        ) -> Result<f64, IntegrationError> {
            self.it.step(model, t, y, h_cap, self.tol)
        }
    }

    use crate::dynamics::MeanField;
    use crate::model::geometry::SimBox;
    use crate::model::{Foam, Kind};

    const METHODS: [Method; 4] = [Method::Bs3, Method::Rkc, Method::Ros2, Method::Ros34pw2];

    fn pair(d0: f64, r: [f64; 2]) -> Foam {
        Foam {
            bx: SimBox::new(40.0, 40.0),
            pos: vec![[20.0, 20.0], [20.0 + d0, 20.0]],
            radii: r.to_vec(),
            kinds: vec![Kind::Interior; 2],
        }
    }

    /// Two free bubbles, overlap above the ramp: `delta(t) = delta_0 exp(-2 k t)`, with
    /// every method, to within its tolerance (RKC and ROS2 make global errors of about
    /// `tol^(2/3)` and `tol^(1/2)` under absolute control, BS3 about `tol`).
    #[test]
    fn pair_overlap_decays_exponentially_under_mean_field() {
        let (r1, r2, d0) = (1.0, 0.6, 1.2);
        let foam = pair(d0, [r1, r2]);
        let k = 1.0 / (r1 + r2);
        let delta0 = r1 + r2 - d0;
        for method in METHODS {
            for (ramp, tol, bound) in [(1e-3, 1e-10, 1e-6), (0.0, 1e-12, 1e-7)] {
                let mut m = Model::new(&foam, 0.0, ramp, 0.3, 1.0, Box::new(MeanField::default()));
                let mut y = foam.pos.clone();
                let mut it = Stepper::new(method, settings(), tol, &mut m, &y);
                let mut t = 0.0;
                let mut worst: f64 = 0.0;
                // until the overlap reaches 5x the ramp
                while t < 2.5 {
                    let cap = 2.5 - t;
                    it.step(&mut m, &mut t, &mut y, cap).unwrap();
                    let delta = r1 + r2 - (y[1][0] - y[0][0]);
                    worst = worst.max((delta - delta0 * (-2.0 * k * t).exp()).abs());
                }
                assert!(worst < bound, "{method} ramp {ramp}: deviation {worst}");
                let drift = (y[0][0] + y[1][0] - 2.0 * 20.0 - d0).abs();
                assert!(drift < 1e-11, "{method}: centre moved by {drift}");
            }
        }
    }

    /// For two free bubbles the spectral bound is exact: the relative mode decays at `2 k`,
    /// and the Gershgorin row of x holds `k` twice. RKC takes it as its radius and spends
    /// no evaluation on a power iteration.
    #[test]
    fn rkc_takes_the_mean_field_bound_which_is_exact_for_a_free_pair() {
        let (r1, r2, d0) = (1.0, 0.6, 1.2);
        let foam = pair(d0, [r1, r2]);
        let k = 1.0 / (r1 + r2);
        let mut m = Model::new(&foam, 0.0, 1e-3, 0.3, 1.0, Box::new(MeanField::default()));
        let bound = m.spectral_bound(&foam.pos, false).unwrap();
        assert!(
            (bound - 2.0 * k).abs() < 1e-12,
            "bound {bound}, 2k = {}",
            2.0 * k
        );
        let mut y = foam.pos.clone();
        let mut it = rkc::Rkc::new(2, rkc::Settings::default());
        let mut t = 0.0;
        for _ in 0..5 {
            it.step(&mut m, &mut t, &mut y, 0.1, Tolerance::absolute(1e-8))
                .unwrap();
        }
        assert_eq!(it.rho_evaluations(), 0);
        // along the pair's axis the block is k whatever the overlap
        let used = it.spectral_radius().unwrap();
        assert!((used - 2.0 * k).abs() < 1e-12, "radius used {used}");
    }

    /// Below the ramp, without the drag floor, the pair separates in finite time at relative
    /// speed `2 k delta_w`; with it each bubble has the drag of one full contact, so the
    /// overlap decays as `exp(-2 k t)` and never opens (MODEL.md §4: no relay at touching).
    #[test]
    fn pair_below_the_ramp_separates_in_finite_time_without_the_floor() {
        let ramp = 1e-3;
        let foam = pair(2.0 - 0.8 * ramp, [1.0, 1.0]);
        for method in METHODS {
            for floor in [false, true] {
                let law = MeanField {
                    floor,
                    ..MeanField::default()
                };
                let mut m = Model::new(&foam, 0.0, ramp, 0.3, 1.0, Box::new(law));
                let mut y = foam.pos.clone();
                let mut it = Stepper::new(method, settings(), 1e-10, &mut m, &y);
                let mut t = 0.0;
                // exact separation time without the floor 0.8 delta_w / (2 k delta_w) = 0.8
                while t < 0.85 {
                    let cap = 0.85 - t;
                    it.step(&mut m, &mut t, &mut y, cap).unwrap();
                }
                let overlap = 2.0 - (y[1][0] - y[0][0]);
                if floor {
                    let exact = 0.8 * ramp * (-0.85f64).exp();
                    assert!(
                        (overlap - exact).abs() < 1e-8,
                        "{method}: {overlap} vs {exact}"
                    );
                } else {
                    assert!(overlap < 0.0, "{method}: still overlapping");
                    assert!(m.inter.overlaps.is_empty());
                }
            }
        }
    }

    /// The right-hand side has kinks where contacts change, so a single halving of the
    /// tolerance is noisy (which kinks a step straddles changes). Per decade of tolerance,
    /// the change of E(t) that halving tol makes must shrink at least fourfold, and E
    /// converge, with every method.
    #[test]
    fn halving_the_tolerance_changes_the_energy_less_and_less() {
        let spec = crate::model::packing::test_spec(36);
        let (foam, _) = crate::model::packing::generate(&spec, &mut |_, _, _| {}).unwrap();
        for method in METHODS {
            let energies = |tol: f64| {
                let mut m = Model::new(&foam, 1e-2, 1e-3, 0.3, 1.0, Box::new(MeanField::default()));
                let mut y = foam.pos.clone();
                let mut it = Stepper::new(method, settings(), tol, &mut m, &y);
                let mut t = 0.0;
                let mut e = Vec::new();
                for k in 1..=20 {
                    while t < k as f64 {
                        let cap = k as f64 - t;
                        it.step(&mut m, &mut t, &mut y, cap).unwrap();
                    }
                    t = k as f64;
                    e.push(m.inter.energy);
                }
                e
            };
            let change = |tol: f64| {
                energies(tol)
                    .iter()
                    .zip(&energies(tol / 2.0))
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max)
            };
            let d: Vec<f64> = [1e-6, 1e-7, 1e-8].iter().map(|&t| change(t)).collect();
            assert!(
                d[1] < d[0] && d[2] < d[1] && d[2] < 0.1 * d[0],
                "{method}: {d:?}"
            );
            assert!(d[2] < 1e-7, "{method}: {d:?}");
        }
    }
}
