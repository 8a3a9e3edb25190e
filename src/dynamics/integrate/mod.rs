//! Time integration of `dr/dt = v(r)` (SPEC 6, 10): the [`Integrator`] trait and its methods.
//!
//! Every method is adaptive, with local error control in the max norm over all coordinates
//! against a [`Tolerance`] that may grow with the step (error per unit step), and counts its
//! work in [`Counters`]. After an accepted step the model's last evaluation was at the new
//! point, so its by-products (energy, contacts) describe the accepted state.

pub mod bs3;

use super::{DynamicsError, Model};
use serde::{Deserialize, Serialize};
use std::fmt;

/// A position or velocity of one bubble.
pub type V2 = [f64; 2];

/// The right-hand side of an autonomous system `dy/dt = f(y)` as the integrators see it.
pub trait System {
    type Error: fmt::Debug + Clone;
    fn eval(&mut self, y: &[V2], dydt: &mut [V2]) -> Result<(), Self::Error>;
}

impl System for Model {
    type Error = DynamicsError;
    fn eval(&mut self, y: &[V2], dydt: &mut [V2]) -> Result<(), DynamicsError> {
        Model::eval(self, y, dydt)
    }
}

/// Allowed local error of a step of size `h`: `abs + per_time * h` (units `<R>`, max norm).
/// `per_time > 0` is error-per-unit-step control: with `per_time = tol * rate` the error
/// allowed per unit of strain is `tol` whatever the shear rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerance {
    pub abs: f64,
    pub per_time: f64,
}

impl Tolerance {
    pub fn absolute(abs: f64) -> Tolerance {
        Tolerance { abs, per_time: 0.0 }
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
    pub h_init: f64,
    pub h_min: f64,
    pub h_max: f64,
    /// Limit on accepted plus rejected steps.
    pub max_steps: u64,
}

/// Work done so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Counters {
    pub accepted: u64,
    pub rejected: u64,
    pub rhs_evaluations: u64,
}

#[derive(Debug, Clone, PartialEq)]
pub enum IntegrationError {
    /// The step size fell below `h_min`; carries the last right-hand-side failure, if any.
    StepUnderflow {
        t: f64,
        h: f64,
        cause: Option<DynamicsError>,
    },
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

/// Integration method (`integrator.method`, SPEC 10).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Bogacki–Shampine 3(2), explicit.
    #[default]
    Bs3,
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Method::Bs3 => "bs3",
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

    /// Re-evaluates the right-hand side at `y` after `y` or the model changed from outside
    /// (an affine strain step, a new shear rate).
    fn refresh(&mut self, model: &mut Model, y: &[V2]) -> Result<(), IntegrationError>;

    /// `dy/dt` at the current point.
    fn velocity(&self) -> &[V2];

    fn counters(&self) -> Counters;

    /// What a checkpoint needs to continue bit-identically (stages are recomputed).
    fn save(&self) -> serde_json::Value;

    fn restore(&mut self, state: serde_json::Value) -> Result<(), String>;
}

/// A new integrator of `method` for `n` bubbles; [`Integrator::refresh`] evaluates its first
/// stage.
pub fn new(method: Method, settings: Settings, n: usize) -> Box<dyn Integrator> {
    match method {
        Method::Bs3 => Box::new(bs3::Bs3::new(settings, n)),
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
            it.refresh(model, y).unwrap();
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
}
