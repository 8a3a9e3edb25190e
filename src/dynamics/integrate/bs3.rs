//! Adaptive explicit Runge–Kutta integration of `dr/dt = v(r)` (MODEL.md §6).
//!
//! Bogacki–Shampine 3(2) (Appl. Math. Lett. 2, 321 (1989)): third-order solution, embedded
//! second-order error estimate, first-same-as-last, so an accepted step costs three
//! right-hand-side evaluations. Low order suits this right-hand side, which is continuous
//! but only piecewise smooth: each contact change is a kink that a high-order method cannot
//! exploit. The controller is the standard one (Hairer, Nørsett & Wanner I, II.4) with the
//! error in the max norm over all coordinates against the [`Tolerance`] of the step; a kink
//! shows up as a rejected step and a shorter next step, nothing more.

use super::{axpy_into, Counters, IntegrationError, Integrator, Settings, Tolerance, V2};
use crate::dynamics::{DynamicsError, Model};
use crate::model::StateError;
use serde::{Deserialize, Serialize};

// Bogacki–Shampine tableau
const A21: f64 = 0.5;
const A32: f64 = 0.75;
const B1: f64 = 2.0 / 9.0;
const B2: f64 = 1.0 / 3.0;
const B3: f64 = 4.0 / 9.0;
// b - b_hat, the error weights
const E1: f64 = -5.0 / 72.0;
const E2: f64 = 1.0 / 12.0;
const E3: f64 = 1.0 / 9.0;
const E4: f64 = -1.0 / 8.0;

/// What a checkpoint needs of the integrator (the stages are recomputed on resume).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct State {
    /// The step proposed next.
    pub h: f64,
    /// Size of the last accepted step.
    pub last_h: f64,
    /// The last attempt was rejected (the next accepted step may not grow).
    pub rejected_last: bool,
    /// The work done so far.
    pub counters: Counters,
}

/// The integrator's state: stage buffers sized once, the proposed step, the counters.
pub struct Bs3 {
    settings: Settings,
    /// Step size proposed for the next step.
    h: f64,
    /// Size of the last accepted step.
    last_h: f64,
    counters: Counters,
    rejected_last: bool,
    k1: Vec<V2>,
    k2: Vec<V2>,
    k3: Vec<V2>,
    k4: Vec<V2>,
    stage: Vec<V2>,
    y_new: Vec<V2>,
}

impl Bs3 {
    /// An integrator for `n` bubbles; [`Integrator::refresh`] evaluates its first stage.
    pub fn new(settings: Settings, n: usize) -> Bs3 {
        Bs3 {
            settings,
            h: settings.h_init.clamp(settings.h_min, settings.h_max),
            last_h: 0.0,
            counters: Counters::default(),
            rejected_last: false,
            k1: vec![[0.0; 2]; n],
            k2: vec![[0.0; 2]; n],
            k3: vec![[0.0; 2]; n],
            k4: vec![[0.0; 2]; n],
            stage: vec![[0.0; 2]; n],
            y_new: vec![[0.0; 2]; n],
        }
    }

    /// Size of the last accepted step.
    pub fn last_h(&self) -> f64 {
        self.last_h
    }
}

impl Integrator for Bs3 {
    fn save(&self) -> serde_json::Value {
        serde_json::to_value(State {
            h: self.h,
            last_h: self.last_h,
            rejected_last: self.rejected_last,
            counters: self.counters,
        })
        .expect("state serialises")
    }

    fn restore(&mut self, v: serde_json::Value) -> Result<(), StateError> {
        let s: State = serde_json::from_value(v).map_err(|e| format!("bs3 state: {e}"))?;
        // a proposed step that is not a positive number would stall or reverse the run
        if !(s.h.is_finite() && s.h > 0.0 && s.last_h.is_finite() && s.last_h >= 0.0) {
            return Err(format!(
                "bs3 state is not finite and positive (h = {}, last_h = {})",
                s.h, s.last_h
            )
            .into());
        }
        self.h = s.h;
        self.last_h = s.last_h;
        self.rejected_last = s.rejected_last;
        self.counters = s.counters;
        Ok(())
    }

    fn counters(&self) -> Counters {
        self.counters
    }

    fn refresh(&mut self, model: &mut Model, t: f64, y: &[V2]) -> Result<(), IntegrationError> {
        self.counters.rhs_evaluations += 1;
        model.at_time(t);
        model
            .eval_observed(y, &mut self.k1)
            .map_err(IntegrationError::Dynamics)
    }

    fn velocity(&self) -> &[V2] {
        &self.k1
    }

    fn shorten(&mut self, h: f64) {
        self.h = self.h.min(h).max(self.settings.h_min);
    }

    fn step(
        &mut self,
        model: &mut Model,
        t: &mut f64,
        y: &mut Vec<V2>,
        h_cap: f64,
        tol: Tolerance,
    ) -> Result<f64, IntegrationError> {
        let s = self.settings;
        loop {
            if self.counters.accepted + self.counters.rejected >= s.max_steps {
                return Err(IntegrationError::TooManySteps(s.max_steps));
            }
            let clipped = h_cap < self.h;
            let h = if clipped { h_cap } else { self.h };
            let attempt = self.attempt(model, *t, y, h, tol.of_step(h));
            let err = match &attempt {
                Ok(e) if e.is_finite() => *e,
                _ => f64::INFINITY,
            };
            if err <= 1.0 {
                self.counters.accepted += 1;
                std::mem::swap(y, &mut self.y_new);
                std::mem::swap(&mut self.k1, &mut self.k4);
                *t += h;
                self.last_h = h;
                // no growth right after a rejection (Hairer & Wanner's safeguard)
                let fac_max = if self.rejected_last { 1.0 } else { 5.0 };
                self.rejected_last = false;
                let fac = if err > 0.0 {
                    (0.9 * err.powf(-1.0 / 3.0)).clamp(0.2, fac_max)
                } else {
                    fac_max
                };
                // a step shortened to land on an output time says nothing against the proposal
                if !(clipped && fac >= 1.0) {
                    self.h = (h * fac).clamp(s.h_min, s.h_max);
                }
                return Ok(h);
            }
            self.counters.rejected += 1;
            self.rejected_last = true;
            // A rejected step has most often crossed a contact change: there the error
            // grows like h times the jump of the velocity, not like h^3, so the shorter
            // step is sized by the first-order model (one retry instead of several).
            let fac = if err.is_finite() {
                (0.9 / err).clamp(0.1, 0.9)
            } else {
                0.1
            };
            self.h = h * fac;
            if self.h < s.h_min {
                return Err(IntegrationError::StepUnderflow {
                    t: *t,
                    h: self.h,
                    cause: attempt.err(),
                });
            }
        }
    }
}

impl Bs3 {
    /// Computes the stages of a step of size `h` from `y` into `y_new`; returns the scaled
    /// error norm `max |err| / tol`.
    fn attempt(
        &mut self,
        model: &mut Model,
        t: f64,
        y: &[V2],
        h: f64,
        tol: f64,
    ) -> Result<f64, DynamicsError> {
        // stages at t + h/2, t + 3h/4 and t + h
        axpy_into(&mut self.stage, y, &[(h * A21, &self.k1)]);
        self.counters.rhs_evaluations += 1;
        model.at_time(t + A21 * h);
        model.eval(&self.stage, &mut self.k2)?;
        axpy_into(&mut self.stage, y, &[(h * A32, &self.k2)]);
        self.counters.rhs_evaluations += 1;
        model.at_time(t + A32 * h);
        model.eval(&self.stage, &mut self.k3)?;
        axpy_into(
            &mut self.y_new,
            y,
            &[(h * B1, &self.k1), (h * B2, &self.k2), (h * B3, &self.k3)],
        );
        // the end point may be accepted: it is the state the run observes
        self.counters.rhs_evaluations += 1;
        model.at_time(t + h);
        model.eval_observed(&self.y_new, &mut self.k4)?;
        let mut err: f64 = 0.0;
        for i in 0..y.len() {
            for c in 0..2 {
                let e = h
                    * (E1 * self.k1[i][c]
                        + E2 * self.k2[i][c]
                        + E3 * self.k3[i][c]
                        + E4 * self.k4[i][c]);
                err = err.max(e.abs());
            }
        }
        Ok(err / tol)
    }
}
