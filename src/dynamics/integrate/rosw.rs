//! Rosenbrock-W methods (MODEL.md §6): linearly implicit one-step methods whose order does not
//! depend on the matrix `T` that stands in for the Jacobian (Hairer & Wanner, *Solving
//! Ordinary Differential Equations II*, IV.7). A step of `s` stages, in the transformed
//! variables that need no product with `T` (their eq. 7.25):
//!
//! ```text
//! (1/(h γ) I - T) U_i = f(t_n + α_i h, y_n + Σ_{j<i} a_ij U_j) + Σ_{j<i} (c_ij / h) U_j,
//! y_{n+1} = y_n + Σ m_j U_j,          error estimate  Σ (m_j - m̂_j) U_j,
//! ```
//!
//! with `a = α Γ^-1`, `C = diag(1/γ) - Γ^-1`, `m = b Γ^-1`, `m̂ = b̂ Γ^-1`, `α_i = Σ_j α_ij`,
//! from a method's published coefficients `α` (strictly lower), `Γ` (lower, diagonal `γ`),
//! `b` and the embedded `b̂` ([`Tableau`]; the transformation is made once in
//! [`Coefficients::of`]). Each stage is one evaluation of `f` and one solve with
//! `W = I - γ h T` ([`LinearlyImplicit`]); the first stage's `f(y_n)` is the last step's
//! final evaluation. `T` is free: here the system's `-M^-1 K` (the drag matrix and the
//! normal contact stiffness, symmetric positive definite, `dynamics::implicit`), taken at
//! the step's start, or at an earlier one whose factorisation is reused. The time enters
//! only through the stages' times (the column `∂f/∂t` of `T` is 0, which a W-method allows).
//!
//! Methods ([`Tableau`]):
//! * ROS2 (Verwer, Spee, Blom & Hundsdorfer, SIAM J. Sci. Comput. 20, 1456 (1999)): two
//!   stages, order 2, `γ = 1 + 1/√2`, L-stable with the exact Jacobian; the embedded
//!   solution `y_n + h W^-1 f(y_n)` is first order, so the estimate is one order below the
//!   local error: global errors come out roughly proportional to `abs` (`h ~ abs^(1/2)`),
//!   and error-per-unit-step control (`per_time`) bounds the *estimated* first-order error,
//!   which lets long steps through where `|y''|` is small.
//! * ROS34PW2 (Rang & Angermann, BIT 45, 761 (2005)): four stages, order 3 for any `T`,
//!   embedded order 2, stiffly accurate, L-stable (`R(∞) = 0`) with `T = J`; designed for
//!   semi-discretised parabolic problems with an inexact Jacobian, which is what the
//!   overdamped foam is between events.
//!
//! When to factorise (call `prepare`): when the step differs from the one `W` was made for,
//! after `refresh`, after a rejection (`T` then taken fresh at `y_n`, a stale `T` being one
//! likely cause), after a failed `prepare`/`solve`, and when the system's
//! `jacobian_version` changed (the foam's never does: contacts made since the factorisation
//! leave `T` stale, which a W-method allows; measured at 900 bubbles, rate 1e-3:
//! factorisations per strain 1,033 -> 367 with this and the band below, steps 900 -> 1,033).
//! To reuse factorisations, an accepted step whose controller proposal is within
//! `reuse_band` (as a factor of the factorised step, default `[1, 2]`) keeps the step
//! unchanged: at 900 bubbles a factorisation costs about 40 evaluations of the right-hand
//! side, a step four. (Not after a step clipped by `h_cap`, whose size should not stick.)
//!
//! For a driven problem written autonomously (a clock or strain coordinate `τ`), `T` should
//! include the column `∂f/∂τ`: without it the first stage lags the quasi-static stiff
//! components by `O(1/λ)` and the embedded estimate of those components loses an order
//! (measured: 20x more ROS2 steps on a forced test problem). Between plates the plate
//! bubbles are that coordinate, and their coupling `K_IB` is in `T`.

use super::control::Control;
use super::{Counters, LinearlyImplicit, StepError, Tolerance, V2};
use crate::model::StateError;
use serde::{Deserialize, Serialize};
use std::fmt;

/// Most stages of a [`Tableau`].
pub const MAX_STAGES: usize = 4;

/// A Rosenbrock-W method as published: `α` strictly lower triangular, `Γ` lower triangular
/// with the constant diagonal `γ`, the weights `b` (order `order`) and `b̂` (order
/// `order - 1`), rows beyond `stages` unused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tableau {
    /// `integrator.method`'s value for it.
    pub name: &'static str,
    /// The number of stages `s <= MAX_STAGES`.
    pub stages: usize,
    /// Order of the solution `b`; the embedded `b̂` is one lower.
    pub order: u32,
    /// `α_ij`, strictly lower triangular: the stages' points.
    pub alpha: [[f64; MAX_STAGES]; MAX_STAGES],
    /// `Γ_ij`, lower triangular with diagonal `γ`: the stages' Jacobian terms.
    pub gamma: [[f64; MAX_STAGES]; MAX_STAGES],
    /// Weights of the solution.
    pub b: [f64; MAX_STAGES],
    /// Weights of the embedded solution of the error estimate.
    pub b_hat: [f64; MAX_STAGES],
}

const G2: f64 = 1.0 + std::f64::consts::FRAC_1_SQRT_2;

/// ROS2 (Verwer et al. 1999): `W k1 = f(y_n)`, `W k2 = f(y_n + h k1) - 2 k1`, `y_{n+1} = y_n
/// + (3/2) h k1 + (1/2) h k2`, `W = I - γ h T`.
pub const ROS2: Tableau = Tableau {
    name: "ros2",
    stages: 2,
    order: 2,
    alpha: [
        [0.0, 0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0, 0.0],
        [0.0; 4],
        [0.0; 4],
    ],
    gamma: [
        [G2, 0.0, 0.0, 0.0],
        [-2.0 * G2, G2, 0.0, 0.0],
        [0.0; 4],
        [0.0; 4],
    ],
    b: [0.5, 0.5, 0.0, 0.0],
    b_hat: [1.0, 0.0, 0.0, 0.0],
};

/// ROS34PW2 (Rang & Angermann 2005, Table 4; the digits as in their paper).
#[allow(clippy::excessive_precision)]
pub const ROS34PW2: Tableau = Tableau {
    name: "ros34pw2",
    stages: 4,
    order: 3,
    alpha: [
        [0.0, 0.0, 0.0, 0.0],
        [8.717_330_430_169_180_1e-1, 0.0, 0.0, 0.0],
        [
            8.445_706_001_536_942_3e-1,
            -1.129_906_423_648_418_5e-1,
            0.0,
            0.0,
        ],
        [0.0, 0.0, 1.0, 0.0],
    ],
    gamma: [
        [4.358_665_215_084_590_0e-1, 0.0, 0.0, 0.0],
        [
            -8.717_330_430_169_180_1e-1,
            4.358_665_215_084_590_0e-1,
            0.0,
            0.0,
        ],
        [
            -9.033_805_701_304_408_2e-1,
            5.418_067_238_809_532_6e-2,
            4.358_665_215_084_590_0e-1,
            0.0,
        ],
        [
            2.421_238_070_609_534_6e-1,
            -1.223_250_583_904_514_7,
            5.452_602_553_351_021_4e-1,
            4.358_665_215_084_590_0e-1,
        ],
    ],
    b: [
        2.421_238_070_609_534_6e-1,
        -1.223_250_583_904_514_7,
        1.545_260_255_335_102_0,
        4.358_665_215_084_590_0e-1,
    ],
    b_hat: [
        3.781_090_314_581_936_9e-1,
        -9.604_229_221_242_317_8e-2,
        5.0e-1,
        2.179_332_607_542_295_0e-1,
    ],
};

/// The transformed coefficients of a [`Tableau`] (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Coefficients {
    /// The number of stages.
    pub stages: usize,
    /// Order of the error estimate, `order` of the method (`h^order`).
    pub estimate_order: f64,
    /// `γ`, the diagonal of `Γ`: each stage solves with `W = I - γ h T`.
    pub gamma: f64,
    /// `a = α Γ^-1`: the stage points' weights on the earlier `U_j`.
    pub a: [[f64; MAX_STAGES]; MAX_STAGES],
    /// `C = diag(1/γ) - Γ^-1` (strictly lower): the right-hand sides' terms `(c_ij / h) U_j`.
    pub c: [[f64; MAX_STAGES]; MAX_STAGES],
    /// `m = b Γ^-1`: `y_{n+1} = y_n + Σ m_j U_j`.
    pub m: [f64; MAX_STAGES],
    /// `m - m̂`.
    pub e: [f64; MAX_STAGES],
    /// The stages' times `α_i` (fractions of the step).
    pub time: [f64; MAX_STAGES],
}

impl Coefficients {
    /// `a = α Γ^-1`, `C = diag(1/γ) - Γ^-1`, `m = b Γ^-1`, `m̂ = b̂ Γ^-1`.
    pub fn of(t: &Tableau) -> Coefficients {
        let s = t.stages;
        assert!((1..=MAX_STAGES).contains(&s), "{}: {s} stages", t.name);
        let gamma = t.gamma[0][0];
        // Γ^-1 by forward substitution, column by column
        let mut inv = [[0.0; MAX_STAGES]; MAX_STAGES];
        for col in 0..s {
            for row in col..s {
                let mut v = if row == col { 1.0 } else { 0.0 };
                for k in col..row {
                    v -= t.gamma[row][k] * inv[k][col];
                }
                inv[row][col] = v / t.gamma[row][row];
            }
        }
        let times = |w: &[f64; MAX_STAGES]| -> [f64; MAX_STAGES] {
            let mut out = [0.0; MAX_STAGES];
            for (j, o) in out.iter_mut().enumerate().take(s) {
                *o = (0..s).map(|k| w[k] * inv[k][j]).sum();
            }
            out
        };
        let mut a = [[0.0; MAX_STAGES]; MAX_STAGES];
        let mut c = [[0.0; MAX_STAGES]; MAX_STAGES];
        let mut time = [0.0; MAX_STAGES];
        for i in 0..s {
            a[i] = times(&t.alpha[i]);
            for j in 0..i {
                c[i][j] = -inv[i][j];
            }
            time[i] = t.alpha[i].iter().sum();
        }
        let (m, m_hat) = (times(&t.b), times(&t.b_hat));
        let mut e = [0.0; MAX_STAGES];
        for j in 0..s {
            e[j] = m[j] - m_hat[j];
        }
        Coefficients {
            stages: s,
            estimate_order: t.order as f64,
            gamma,
            a,
            c,
            m,
            e,
            time,
        }
    }
}

/// A Rosenbrock-W integrator's limits and factorisation reuse.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settings {
    /// First proposed step.
    pub h_init: f64,
    /// A rejection proposing less than this ends `step` with `StepSizeUnderflow`; steps
    /// clipped by `h_cap` may be shorter.
    pub h_min: f64,
    /// Largest step.
    pub h_max: f64,
    /// Limit on accepted plus rejected steps over the integrator's life.
    pub max_steps: u64,
    /// Proposals within `[reuse_band.0, reuse_band.1]` times the factorised step keep it.
    pub reuse_band: (f64, f64),
}

impl Default for Settings {
    fn default() -> Settings {
        Settings {
            h_init: 1e-4,
            h_min: 1e-12,
            h_max: f64::INFINITY,
            max_steps: u64::MAX,
            reuse_band: (1.0, 2.0),
        }
    }
}

/// Everything needed to continue bit-identically from the same `(t, y)` and system state.
/// The factorisation lives in the system, so the point, time and step it was made for are
/// kept: after `restore` the next step that would reuse it calls `prepare(t_factorized,
/// y_factorized, γ h_factorized)` first (and counts that as a factorisation).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct State {
    /// The method's name: a checkpoint of one method does not restore another.
    #[serde(default)]
    pub method: String,
    /// The step-size controller's memory.
    pub control: Control,
    /// The work done so far.
    pub counters: Counters,
    /// The step `h` the last factorisation was made for.
    pub h_factorized: f64,
    /// The time of the point the last factorisation was made at.
    #[serde(default)]
    pub t_factorized: f64,
    /// The last factorisation (`h_factorized`, `t_factorized`, `y_factorized`) may be reused.
    pub factorization_valid: bool,
    /// The next step factorises afresh at its own point (after a refresh, a rejection or a
    /// failure).
    pub need_prepare: bool,
    /// `jacobian_version()` at the last factorisation.
    pub structure_version: u64,
    /// `velocity` holds `f` at the current point.
    pub have_velocity: bool,
    /// `f(t_n, y_n)`, the next step's first stage.
    pub velocity: Vec<V2>,
    /// The point the last factorisation was made at.
    pub y_factorized: Vec<V2>,
    /// The displacement the factorisation expected of its step (`ahead` of
    /// [`LinearlyImplicit::prepare`]).
    #[serde(default)]
    pub ahead_factorized: Vec<V2>,
    /// The displacement of the last rejected attempt from the current point, if any.
    #[serde(default)]
    pub trial: Option<Vec<V2>>,
}

/// A Rosenbrock-W integrator for `n` bubbles; all work arrays are allocated here.
#[derive(Clone, Debug)]
pub struct Rosw {
    tableau: Tableau,
    k: Coefficients,
    settings: Settings,
    n: usize,
    control: Control,
    counters: Counters,
    h_fact: f64,
    t_fact: f64,
    fact_valid: bool,
    /// Whether the system currently holds our factorisation (false after `restore`).
    fact_loaded: bool,
    need_prepare: bool,
    structure_version: u64,
    have_velocity: bool,
    /// `f(y_n)`.
    f: Vec<V2>,
    /// `f` at a stage, then at `y_{n+1}`.
    g: Vec<V2>,
    /// The stages `U_i`.
    u: [Vec<V2>; MAX_STAGES],
    /// A stage's point, then `y_{n+1}`.
    y_new: Vec<V2>,
    y_fact: Vec<V2>,
    /// The displacement the factorisation expected of its step.
    ahead: Vec<V2>,
    /// The displacement of the last rejected attempt from the current point (valid if
    /// `have_trial`): where the next factorisation looks for contacts to come.
    trial: Vec<V2>,
    have_trial: bool,
    last: Attempt,
}

/// The last attempted step, for diagnostics.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Attempt {
    /// Its step size.
    pub h: f64,
    /// Its error ratio (`<= 1`: accepted).
    pub err: f64,
    /// The bubble whose estimated error was largest.
    pub worst: usize,
}

impl fmt::Display for Rosw {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.tableau.name)
    }
}

impl Rosw {
    /// An integrator of `tableau` for `n > 0` bubbles (panics unless `settings.reuse_band`
    /// contains 1); the first step evaluates `f` unless [`Rosw::refresh`] did.
    pub fn new(tableau: Tableau, n: usize, settings: Settings) -> Rosw {
        assert!(n > 0, "need at least one bubble");
        let (lo, hi) = settings.reuse_band;
        assert!(
            lo > 0.0 && lo <= 1.0 && hi >= 1.0,
            "reuse_band must contain 1"
        );
        let zero = vec![[0.0; 2]; n];
        let k = Coefficients::of(&tableau);
        Rosw {
            tableau,
            k,
            settings,
            n,
            control: Control::new(settings.h_init, settings.h_min, settings.h_max),
            counters: Counters::default(),
            h_fact: 0.0,
            t_fact: 0.0,
            fact_valid: false,
            fact_loaded: false,
            need_prepare: true,
            structure_version: 0,
            have_velocity: false,
            f: zero.clone(),
            g: zero.clone(),
            u: std::array::from_fn(|i| {
                if i < k.stages {
                    zero.clone()
                } else {
                    Vec::new()
                }
            }),
            y_new: zero.clone(),
            y_fact: zero.clone(),
            ahead: zero.clone(),
            trial: zero,
            have_trial: false,
            last: Attempt::default(),
        }
    }

    /// The last attempted step.
    pub fn last_attempt(&self) -> Attempt {
        self.last
    }

    /// The method it integrates with.
    pub fn tableau(&self) -> &Tableau {
        &self.tableau
    }

    /// Its limits and factorisation reuse.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// Re-evaluates `f` at `y` after `y` or the system changed from outside; the next step
    /// refactorises and the controller's history is dropped.
    pub fn refresh<S: LinearlyImplicit>(
        &mut self,
        sys: &mut S,
        t: f64,
        y: &[V2],
    ) -> Result<(), S::Error> {
        assert_eq!(y.len(), self.n, "state has the wrong number of bubbles");
        self.have_velocity = false;
        self.need_prepare = true;
        self.have_trial = false;
        self.control.forget();
        self.counters.rhs_evaluations += 1;
        sys.eval_final(t, y, &mut self.f)?;
        self.have_velocity = true;
        Ok(())
    }

    /// `f` at the current point.
    pub fn velocity(&self) -> &[V2] {
        &self.f
    }

    /// The work done so far.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// The step the controller proposes next.
    pub fn proposed_step(&self) -> f64 {
        self.control.h_next
    }

    /// Overrides the next proposal (e.g. `h_cap` or more, for fixed steps).
    pub fn set_proposed_step(&mut self, h: f64) {
        assert!(h > 0.0);
        self.control.h_next = h.clamp(self.settings.h_min, self.settings.h_max);
    }

    /// The step the current factorisation was made for, if there is one.
    pub fn factorized_step(&self) -> Option<f64> {
        self.fact_valid.then_some(self.h_fact)
    }

    /// What a checkpoint needs ([`State`]), for [`Rosw::restore`] at the same `(t, y)`.
    pub fn state(&self) -> State {
        State {
            method: self.tableau.name.to_string(),
            control: self.control,
            counters: self.counters,
            h_factorized: self.h_fact,
            t_factorized: self.t_fact,
            factorization_valid: self.fact_valid,
            need_prepare: self.need_prepare,
            structure_version: self.structure_version,
            have_velocity: self.have_velocity,
            velocity: self.f.clone(),
            y_factorized: self.y_fact.clone(),
            ahead_factorized: self.ahead.clone(),
            trial: self.have_trial.then(|| self.trial.clone()),
        }
    }

    /// Whether `state` fits this integrator (a checkpoint read back may not).
    pub fn check_restorable(&self, state: &State) -> Result<(), StateError> {
        let name = self.tableau.name;
        // checkpoints written before the methods shared this code name none: ros2's
        if state.method != name && !(state.method.is_empty() && name == ROS2.name) {
            return Err(format!("a {} state, this integrator is {name}", state.method).into());
        }
        let finite = |v: &[V2]| v.iter().all(|p| p[0].is_finite() && p[1].is_finite());
        let sized = |v: &[V2]| v.is_empty() || v.len() == self.n;
        let trial = state.trial.as_deref().unwrap_or(&[]);
        if state.velocity.len() != self.n
            || state.y_factorized.len() != self.n
            || !sized(&state.ahead_factorized)
            || !sized(trial)
        {
            return Err(format!("{name} state for another size than {} bubbles", self.n).into());
        }
        let c = &state.control;
        if !(finite(&state.velocity)
            && finite(&state.y_factorized)
            && finite(&state.ahead_factorized)
            && finite(trial)
            && state.h_factorized.is_finite()
            && state.t_factorized.is_finite()
            && c.h_next.is_finite()
            && c.h_next > 0.0)
        {
            return Err(format!("{name} state is not finite").into());
        }
        Ok(())
    }

    /// Continues from a `state()` taken at the same `(t, y)`; copies into the existing
    /// buffers.
    pub fn restore(&mut self, state: &State) {
        assert_eq!(state.velocity.len(), self.n, "state is for another size");
        assert_eq!(
            state.y_factorized.len(),
            self.n,
            "state is for another size"
        );
        self.control = state.control;
        self.counters = state.counters;
        self.h_fact = state.h_factorized;
        self.t_fact = state.t_factorized;
        self.fact_valid = state.factorization_valid;
        self.fact_loaded = false;
        self.need_prepare = state.need_prepare;
        self.structure_version = state.structure_version;
        self.have_velocity = state.have_velocity;
        self.f.copy_from_slice(&state.velocity);
        self.y_fact.copy_from_slice(&state.y_factorized);
        if state.ahead_factorized.is_empty() {
            self.ahead.iter_mut().for_each(|a| *a = [0.0; 2]);
        } else {
            self.ahead.copy_from_slice(&state.ahead_factorized);
        }
        self.have_trial = state.trial.is_some();
        if let Some(trial) = &state.trial {
            self.trial.copy_from_slice(trial);
        }
    }

    /// Takes one accepted step of at most `h_cap` from `(t, y)`, retrying after rejections,
    /// and returns its size. A step clipped to `h_cap` is exactly `h_cap` long. On error `t`
    /// and `y` are unchanged. A failure of the system in `prepare`, `solve` or an evaluation
    /// (including `f(y_{n+1})`) rejects the step and retries with half of it.
    pub fn step<S: LinearlyImplicit>(
        &mut self,
        sys: &mut S,
        t: &mut f64,
        y: &mut Vec<V2>,
        h_cap: f64,
        tol: Tolerance,
    ) -> Result<f64, StepError<S::Error>> {
        assert_eq!(y.len(), self.n, "state has the wrong number of bubbles");
        assert!(h_cap > 0.0, "h_cap must be positive, got {h_cap}");
        if !self.have_velocity {
            self.refresh(sys, *t, y)
                .map_err(|error| StepError::System { t: *t, error })?;
        }
        let mut last_error = None;
        let mut rejected_here = false;
        loop {
            let attempts = self.counters.accepted + self.counters.rejected;
            if attempts >= self.settings.max_steps {
                return Err(StepError::TooManySteps {
                    t: *t,
                    steps: attempts,
                });
            }
            if sys.jacobian_version() != self.structure_version {
                self.need_prepare = true;
            }
            let clipped = h_cap < self.control.h_next;
            let h = if clipped { h_cap } else { self.control.h_next };
            let exponent = Control::exponent(self.k.estimate_order, &tol, h);
            let err = match self.attempt(sys, *t, y, h, &tol) {
                Ok(err) => Some(err),
                Err(e) => {
                    last_error = Some(e);
                    self.need_prepare = true;
                    None
                }
            };
            match err {
                Some(err) if err <= 1.0 => {
                    self.have_trial = false;
                    std::mem::swap(y, &mut self.y_new);
                    std::mem::swap(&mut self.f, &mut self.g);
                    *t += h;
                    self.counters.accepted += 1;
                    self.control.accept(
                        h,
                        err,
                        exponent,
                        clipped,
                        rejected_here,
                        self.settings.h_min,
                        self.settings.h_max,
                    );
                    let (lo, hi) = self.settings.reuse_band;
                    let ratio = self.control.h_next / self.h_fact;
                    if !clipped && self.fact_valid && (lo..=hi).contains(&ratio) {
                        self.control.h_next = self.h_fact;
                    }
                    return Ok(h);
                }
                _ => {
                    self.counters.rejected += 1;
                    rejected_here = true;
                    self.need_prepare = true;
                    self.control.reject(h, err, exponent);
                    if self.control.h_next.is_nan() || self.control.h_next < self.settings.h_min {
                        return Err(StepError::StepSizeUnderflow {
                            t: *t,
                            h: self.control.h_next,
                            last_error,
                        });
                    }
                }
            }
        }
    }

    /// Makes sure the system holds `W = I - γ h T` for this step: factorised at `(t, y)`
    /// unless the last factorisation may be reused.
    fn factorise<S: LinearlyImplicit>(
        &mut self,
        sys: &mut S,
        t: f64,
        y: &[V2],
        h: f64,
    ) -> Result<(), S::Error> {
        let gamma = self.k.gamma;
        if self.need_prepare || !self.fact_valid || h != self.h_fact {
            self.fact_valid = false;
            self.counters.factorizations += 1;
            // the step is expected to go where the last rejected attempt went, or where
            // f(y_n) points
            if self.have_trial {
                self.ahead.copy_from_slice(&self.trial);
            } else {
                for (a, v) in self.ahead.iter_mut().zip(&self.f) {
                    *a = [h * v[0], h * v[1]];
                }
            }
            sys.prepare(t, y, &self.ahead, gamma * h)?;
            self.y_fact.copy_from_slice(y);
            self.h_fact = h;
            self.t_fact = t;
            self.fact_valid = true;
            self.fact_loaded = true;
            self.need_prepare = false;
            // covers version bumps made by prepare itself
            self.structure_version = sys.jacobian_version();
        } else if !self.fact_loaded {
            self.counters.factorizations += 1;
            sys.prepare(self.t_fact, &self.y_fact, &self.ahead, gamma * self.h_fact)?;
            self.fact_loaded = true;
        }
        Ok(())
    }

    /// One attempt of size `h` from `y`: `y_{n+1}` into `y_new`, `f(y_{n+1})` into `g`
    /// (only if the error is acceptable); returns the error ratio.
    fn attempt<S: LinearlyImplicit>(
        &mut self,
        sys: &mut S,
        t: f64,
        y: &[V2],
        h: f64,
        tol: &Tolerance,
    ) -> Result<f64, S::Error> {
        self.factorise(sys, t, y, h)?;
        let k = self.k;
        let ch = k.gamma * h;
        for i in 0..k.stages {
            // the stage's f into g (f(y_n) for the first)
            if i > 0 {
                let (done, _) = self.u.split_at(i);
                for (q, (o, &yn)) in self.y_new.iter_mut().zip(y.iter()).enumerate() {
                    let mut v = yn;
                    for (j, uj) in done.iter().enumerate() {
                        v[0] += k.a[i][j] * uj[q][0];
                        v[1] += k.a[i][j] * uj[q][1];
                    }
                    *o = v;
                }
                self.counters.rhs_evaluations += 1;
                sys.eval(t + k.time[i] * h, &self.y_new, &mut self.g)?;
            } else {
                self.g.copy_from_slice(&self.f);
            }
            // U_i = γ h W^-1 (f_i + Σ_j (c_ij / h) U_j)
            let (done, rest) = self.u.split_at_mut(i);
            let ui = &mut rest[0];
            for (q, (o, g)) in ui.iter_mut().zip(self.g.iter()).enumerate() {
                let mut v = *g;
                for (j, uj) in done.iter().enumerate() {
                    v[0] += k.c[i][j] / h * uj[q][0];
                    v[1] += k.c[i][j] / h * uj[q][1];
                }
                *o = v;
            }
            sys.solve(ui)?;
            for v in ui.iter_mut() {
                v[0] *= ch;
                v[1] *= ch;
            }
        }
        let stages = &self.u[..k.stages];
        for (q, (o, &yn)) in self.y_new.iter_mut().zip(y.iter()).enumerate() {
            let mut v = yn;
            for (j, uj) in stages.iter().enumerate() {
                v[0] += k.m[j] * uj[q][0];
                v[1] += k.m[j] * uj[q][1];
            }
            *o = v;
        }
        // the largest estimated error and its bubble; NaN if any is NaN (a blown-up step
        // is rejected)
        let (mut est, mut worst) = (0.0f64, 0usize);
        for q in 0..self.n {
            for c in 0..2 {
                let e: f64 = stages
                    .iter()
                    .enumerate()
                    .map(|(j, uj)| k.e[j] * uj[q][c])
                    .sum();
                if e.is_nan() {
                    est = f64::NAN;
                } else if e.abs() > est {
                    (est, worst) = (e.abs(), q);
                }
            }
        }
        let err = est / tol.of_step(h);
        self.last = Attempt { h, err, worst };
        if err > 1.0 && err.is_finite() {
            self.have_trial = true;
            for ((d, a), b) in self.trial.iter_mut().zip(&self.y_new).zip(y) {
                *d = [a[0] - b[0], a[1] - b[1]];
            }
        }
        if err <= 1.0 {
            // the state the run observes if this step is accepted
            self.counters.rhs_evaluations += 1;
            sys.eval_final(t + h, &self.y_new, &mut self.g)?;
        }
        Ok(err)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The transformed ROS2 is the familiar one: `a_21 = 1/γ`, `c_21 = -2/γ`, `m = (3/2,
    /// 1/2)/γ`, and the estimate `(h/2)(k1 + k2)`, i.e. `m - m̂ = (1/2, 1/2)/γ`.
    #[test]
    fn ros2_in_transformed_form() {
        let k = Coefficients::of(&ROS2);
        let close = |a: f64, b: f64| (a - b).abs() < 1e-15;
        assert!(close(k.a[1][0], 1.0 / G2) && close(k.c[1][0], -2.0 / G2));
        assert!(close(k.m[0], 1.5 / G2) && close(k.m[1], 0.5 / G2));
        assert!(close(k.e[0], 0.5 / G2) && close(k.e[1], 0.5 / G2));
        assert_eq!(k.time[..2], [0.0, 1.0]);
    }

    /// The classical order conditions up to order 3 for the published ROS34PW2 digits
    /// (`β = α + Γ`, `β_i = Σ_j β_ij`): `Σ b = 1`, `Σ b β = 1/2 - γ`, `Σ b α^2 = 1/3`,
    /// `Σ b_i β_ij β_j = 1/6 - γ + γ^2`; the embedded weights of order 2.
    #[test]
    fn ros34pw2_satisfies_the_order_conditions() {
        let t = ROS34PW2;
        let s = t.stages;
        let g = t.gamma[0][0];
        let alpha: Vec<f64> = (0..s).map(|i| t.alpha[i].iter().sum()).collect();
        let beta_ij = |i: usize, j: usize| t.alpha[i][j] + if j < i { t.gamma[i][j] } else { 0.0 };
        let beta: Vec<f64> = (0..s)
            .map(|i| (0..i).map(|j| beta_ij(i, j)).sum())
            .collect();
        let dot = |w: &[f64; MAX_STAGES], v: &dyn Fn(usize) -> f64| -> f64 {
            (0..s).map(|i| w[i] * v(i)).sum()
        };
        for (w, order) in [(&t.b, 3), (&t.b_hat, 2)] {
            assert!((dot(w, &|_| 1.0) - 1.0).abs() < 1e-14);
            assert!((dot(w, &|i| beta[i]) - (0.5 - g)).abs() < 1e-14);
            if order == 3 {
                assert!((dot(w, &|i| alpha[i] * alpha[i]) - 1.0 / 3.0).abs() < 1e-14);
                let bb = dot(w, &|i| (0..i).map(|j| beta_ij(i, j) * beta[j]).sum());
                assert!((bb - (1.0 / 6.0 - g + g * g)).abs() < 1e-14, "{bb}");
            }
        }
    }
}
