//! The second-order Runge–Kutta–Chebyshev method (RKC), explicit and stabilised for
//! Jacobians with a real non-positive (or nearly so) spectrum.
//!
//! B. P. Sommeijer, L. F. Shampine, J. G. Verwer, "RKC: an explicit solver for parabolic
//! PDEs", J. Comput. Appl. Math. 88, 315–326 (1997); J. G. Verwer, W. H. Hundsdorfer,
//! B. P. Sommeijer, "Convergence properties of the Runge–Kutta–Chebyshev method",
//! Numer. Math. 57, 157–178 (1990).
//!
//! With `s` stages, damping `ε = 2/13`, Chebyshev polynomials `T_j` and
//!
//! ```text
//! w0 = 1 + ε/s²,   w1 = T_s'(w0) / T_s''(w0),
//! b_j = T_j''(w0) / T_j'(w0)²  (j >= 2),   b0 = b1 = b2,   a_j = 1 - b_j T_j(w0),
//! μ~1 = b1 w1,   μ_j = 2 w0 b_j / b_{j-1},   ν_j = -b_j / b_{j-2},
//! μ~_j = 2 w1 b_j / b_{j-1},   γ~_j = -a_{j-1} μ~_j,
//! ```
//!
//! a step is
//!
//! ```text
//! Y0 = y_n,   Y1 = Y0 + μ~1 h F0,
//! Yj = (1 - μ_j - ν_j) Y0 + μ_j Y_{j-1} + ν_j Y_{j-2} + μ~_j h F(Y_{j-1}) + γ~_j h F0,
//! y_{n+1} = Ys,
//! ```
//!
//! second order for every `s >= 2`, with stability polynomial `a_s + b_s T_s(w0 + w1 z)`,
//! bounded by 1 on `[-β(s), 0]`, `β(s) = (1 + w0) / w1 ≈ 0.653 s²`. All coefficients come
//! from the three-term recurrences of `T_j, T_j', T_j''`, stage by stage.
//!
//! The number of stages is the RKC code's `s = 1 + floor(sqrt(1 + 1.54 h ρ))`, which keeps
//! `h ρ <= (s² - 1)/1.54 <= β(s)`; if that exceeds `max_stages` the step is shortened to
//! `h = (max_stages² - 1) / (1.54 ρ)`. The error estimate (of order `h³`) is
//!
//! ```text
//! Est = (1/15) [12 (y_n - y_{n+1}) + 6 h (F_n + F_{n+1})],
//! ```
//!
//! with `F_{n+1}` reused as the next step's `F_n` (first same as last). So a step costs `s`
//! evaluations. Step-size control: see `control` (RKC's predictive controller, `q = 3`).
//! Since estimate and local error are both `O(h³)`, `per_time` control gives global errors
//! about proportional to `per_time`, while `abs` control gives `~ abs^(2/3)`.
//!
//! The spectral radius `ρ` of `∂f/∂y` is the system's `spectral_bound` when it has one (the
//! mean-field foam: a Gershgorin bound of its Jacobian, one pass over the contacts, no
//! evaluation of `f`). Otherwise it comes from the nonlinear power iteration of RKC's
//! `rkcrho`: perturbations `v` of Euclidean norm `sqrt(ε_mach) |y_n|`, iterated as
//! `v <- (f(y_n + v) - f(y_n))` rescaled, warm-started with the last eigenvector (first time
//! `F_n`), stopped when `σ = |f(y_n + v) - f(y_n)| / |v|` changes by at most 1% (or after
//! `rho_max_iterations`); the radius used is then `rho_safety * σ` (2.5, measured), since
//! the iteration approaches the radius from below. Either is renewed after `refresh`, every
//! `rho_interval` accepted steps, when the system's `structure_version` changes, and after
//! a rejection unless it was made at the point the step starts from (as in the RKC code,
//! which re-estimates after a rejection only if "the Jacobian was not attempted" there: a
//! bound is a function of `y_n`, and the power iteration would restart from the direction it
//! found there). Measured on local dissipation (900 bubbles, rate 1e-3), renewing after
//! every rejection spent 58% of all evaluations on power iterations. When only the
//! structure changed (a contact made or broken), a valid power-iteration radius is updated
//! rather than redone: one iteration from the last direction, which may raise it but not
//! lower it, the full estimate staying due on its schedule and after a rejection there
//! (900 bubbles, local: 23% fewer evaluations, 9-14% less time).

use super::control::Control;
use super::{max_abs, Counters, StepError, System, Tolerance, V2};
use crate::model::StateError;

/// The damping `ε` of the RKC code: shrinks `β(s)` by about 2% but bounds the stability
/// polynomial away from 1 in magnitude, so stiff components are damped and the internal
/// stages stay stable.
pub const DAMPING: f64 = 2.0 / 13.0;

/// The number of stages RKC takes for a step `h` when the spectral radius is `rho`
/// (before the `max_stages` cap).
pub fn stages_for(h: f64, rho: f64) -> usize {
    let x = (1.0 + 1.54 * h * rho).sqrt();
    // `as` saturates, so an absurd h*rho gives usize::MAX and then the cap.
    1 + x.floor() as usize
}

/// `β(s)`: the stability polynomial of `s` stages is bounded by 1 on `[-β(s), 0]`.
pub fn stability_boundary(s: usize) -> f64 {
    let c = Coefficients::new(s);
    (1.0 + c.w0) / c.w1
}

/// Coefficients of one stage `j >= 2` (see the module doc).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StageCoefficients {
    /// `μ_j = 2 w0 b_j / b_{j-1}`, the weight of `Y_{j-1}`.
    pub mu: f64,
    /// `ν_j = -b_j / b_{j-2}`, the weight of `Y_{j-2}`.
    pub nu: f64,
    /// `μ~_j = 2 w1 b_j / b_{j-1}`, the weight of `h F(Y_{j-1})`.
    pub mu_tilde: f64,
    /// `γ~_j = -a_{j-1} μ~_j`, the weight of `h F0 = h f(y_n)`.
    pub gamma_tilde: f64,
}

/// The RKC coefficients for `s` stages, produced stage by stage from the Chebyshev
/// recurrences (no tables, no allocation).
#[derive(Clone, Debug)]
pub struct Coefficients {
    /// The number of stages `s >= 2`.
    pub s: usize,
    /// `w0 = 1 + ε/s²`.
    pub w0: f64,
    /// `w1 = T_s'(w0) / T_s''(w0)`.
    pub w1: f64,
    /// `μ~1 = b1 w1`.
    pub mu_tilde_1: f64,
    j: usize,
    // T_{j-1}, T_{j-2} and their first and second derivatives at w0, b_{j-1}, b_{j-2}.
    t1: f64,
    t2: f64,
    dt1: f64,
    dt2: f64,
    ddt1: f64,
    ddt2: f64,
    b1: f64,
    b2: f64,
}

impl Coefficients {
    /// The coefficients of an `s`-stage step (`s >= 2`, else a panic), ready for
    /// [`Coefficients::next_stage`] at `j = 2`.
    pub fn new(s: usize) -> Coefficients {
        assert!(s >= 2, "RKC needs at least 2 stages, got {s}");
        let w0 = 1.0 + DAMPING / (s as f64 * s as f64);
        // A first pass of the recurrence to the end gives w1 = T_s'(w0)/T_s''(w0), which
        // every stage needs.
        let (mut t1, mut t2, mut dt1, mut dt2, mut ddt1, mut ddt2) = (w0, 1.0, 1.0, 0.0, 0.0, 0.0);
        for _ in 2..=s {
            let t = 2.0 * w0 * t1 - t2;
            let dt = 2.0 * w0 * dt1 - dt2 + 2.0 * t1;
            let ddt = 2.0 * w0 * ddt1 - ddt2 + 4.0 * dt1;
            (t2, t1, dt2, dt1, ddt2, ddt1) = (t1, t, dt1, dt, ddt1, ddt);
        }
        let w1 = dt1 / ddt1;
        // b2 = T2''/T2'^2 = 1/(4 w0^2); b0 and b1 are free and set equal to it.
        let b = 1.0 / (4.0 * w0 * w0);
        Coefficients {
            s,
            w0,
            w1,
            mu_tilde_1: b * w1,
            j: 1,
            t1: w0,
            t2: 1.0,
            dt1: 1.0,
            dt2: 0.0,
            ddt1: 0.0,
            ddt2: 0.0,
            b1: b,
            b2: b,
        }
    }

    /// The coefficients of the next stage, `j = 2, ..., s` in turn.
    pub fn next_stage(&mut self) -> StageCoefficients {
        debug_assert!(self.j < self.s);
        self.j += 1;
        let w0 = self.w0;
        let t = 2.0 * w0 * self.t1 - self.t2;
        let dt = 2.0 * w0 * self.dt1 - self.dt2 + 2.0 * self.t1;
        let ddt = 2.0 * w0 * self.ddt1 - self.ddt2 + 4.0 * self.dt1;
        let b = ddt / (dt * dt);
        let a_prev = 1.0 - self.b1 * self.t1;
        let mu = 2.0 * w0 * b / self.b1;
        let nu = -b / self.b2;
        let mu_tilde = mu * self.w1 / w0;
        let c = StageCoefficients {
            mu,
            nu,
            mu_tilde,
            gamma_tilde: -a_prev * mu_tilde,
        };
        (self.t2, self.t1) = (self.t1, t);
        (self.dt2, self.dt1) = (self.dt1, dt);
        (self.ddt2, self.ddt1) = (self.ddt1, ddt);
        (self.b2, self.b1) = (self.b1, b);
        c
    }
}

/// RKC's limits and spectral-radius policy.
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
    /// Cap on the number of stages (steps are shortened to respect it).
    pub max_stages: usize,
    /// Re-estimate the spectral radius after this many accepted steps.
    pub rho_interval: u64,
    /// Factor on the power-iteration value, which approaches the radius from below (and
    /// the radius moves between estimates). Measured on 144 bubbles at rate 1e-6 (seed 2,
    /// strain 4): with 1.2 or 1.5 the steps leave the stability interval unseen by the error
    /// estimate and E zig-zags (357 and 1,932 drops shorter than 2 tau_d); with 2.0, 2.5
    /// and 3.0 there are none, and fewer evaluations (1.86, 1.96, 2.13 million against 2.96
    /// million at 1.2), since the unstable steps were being rejected.
    pub rho_safety: f64,
    /// Most iterations of one power iteration (`rkcrho`), which otherwise stops when `σ`
    /// changes by at most 1%.
    pub rho_max_iterations: usize,
}

impl Default for Settings {
    fn default() -> Settings {
        Settings {
            h_init: 1e-4,
            h_min: 1e-12,
            h_max: f64::INFINITY,
            max_steps: u64::MAX,
            max_stages: 500,
            rho_interval: 25,
            rho_safety: 2.5,
            rho_max_iterations: 20,
        }
    }
}

/// Everything needed to continue bit-identically from the same `(t, y)` and system state.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct State {
    /// The step-size controller's memory.
    pub control: Control,
    /// The work done so far.
    pub counters: Counters,
    /// Spectral radius in use (safety factor and bound applied) and the raw iterate.
    pub rho: f64,
    /// The raw value behind `rho`: the power iteration's `σ`, or the bound itself.
    pub rho_raw: f64,
    /// `rho` may still be used (else the next step estimates it).
    pub rho_valid: bool,
    /// The last power iteration converged (true for a bound).
    pub rho_converged: bool,
    /// `rho` was estimated at the current point (checkpoints written before this field:
    /// false).
    #[serde(default)]
    pub rho_here: bool,
    /// Accepted steps since the last full estimate (one is due at `rho_interval`).
    pub steps_since_rho: u64,
    /// Evaluations spent on power iterations so far.
    pub rho_evaluations: u64,
    /// `structure_version()` of the system when `rho` was estimated. A system restored
    /// from disk whose counter restarted should be reconciled by editing this field.
    pub structure_version: u64,
    /// `velocity` holds `f` at the current point.
    pub have_velocity: bool,
    /// `eigenvector` holds the direction of a power iteration.
    pub have_eigenvector: bool,
    /// Stages of the last attempted step.
    pub last_stages: u64,
    /// `F_n = f(t_n, y_n)`, reused as the next step's first stage.
    pub velocity: Vec<V2>,
    /// Direction of the last power iteration, `v - y_n`: the next one starts from it.
    pub eigenvector: Vec<V2>,
}

/// The RKC integrator for `n` bubbles; all work arrays are allocated here.
#[derive(Clone, Debug)]
pub struct Rkc {
    settings: Settings,
    n: usize,
    control: Control,
    counters: Counters,
    rho: f64,
    rho_raw: f64,
    rho_valid: bool,
    rho_converged: bool,
    steps_since_rho: u64,
    rho_evaluations: u64,
    structure_version: u64,
    have_velocity: bool,
    have_eigenvector: bool,
    last_stages: usize,
    /// The system's last evaluation was `eval_final` at the current point (not saved: a
    /// system restored from disk has evaluated nothing yet).
    evaluated_here: bool,
    /// `rho` was estimated at the current point `y_n`.
    rho_here: bool,
    /// `F_n = f(y_n)`.
    f: Vec<V2>,
    /// `F_{n+1}`, swapped into `f` on acceptance.
    f_new: Vec<V2>,
    /// Direction of the last power iteration, `v - y_n`.
    eigenvector: Vec<V2>,
    // Stages Y_{j-1}, Y_{j-2}, Y_j, rotated by swapping; Y_s ends in y_jm1. The power
    // iteration borrows y_jm1 (perturbed point) and y_jm2 (its f).
    y_jm1: Vec<V2>,
    y_jm2: Vec<V2>,
    y_j: Vec<V2>,
}

const SQRT_EPS: f64 = 1.490_116_119_384_765_6e-8;

impl Rkc {
    /// An integrator for `n > 0` bubbles with `settings` (panics on `max_stages < 2`,
    /// `rho_interval < 1` or `rho_max_iterations < 2`); the first step evaluates `f` unless
    /// [`Rkc::refresh`] did.
    pub fn new(n: usize, settings: Settings) -> Rkc {
        assert!(n > 0, "need at least one bubble");
        assert!(settings.max_stages >= 2, "max_stages must be at least 2");
        assert!(settings.rho_interval >= 1 && settings.rho_max_iterations >= 2);
        let zero = vec![[0.0; 2]; n];
        Rkc {
            settings,
            n,
            control: Control::new(settings.h_init, settings.h_min, settings.h_max),
            counters: Counters::default(),
            rho: 0.0,
            rho_raw: 0.0,
            rho_valid: false,
            rho_converged: false,
            steps_since_rho: 0,
            rho_evaluations: 0,
            structure_version: 0,
            have_velocity: false,
            have_eigenvector: false,
            last_stages: 0,
            evaluated_here: false,
            rho_here: false,
            f: zero.clone(),
            f_new: zero.clone(),
            eigenvector: zero.clone(),
            y_jm1: zero.clone(),
            y_jm2: zero.clone(),
            y_j: zero,
        }
    }

    /// Its limits and spectral-radius policy.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// Re-evaluates `f` at `y` after `y` or the system changed from outside; the spectral
    /// radius is re-estimated and the controller's history dropped before the next step.
    pub fn refresh<S: System>(&mut self, sys: &mut S, t: f64, y: &[V2]) -> Result<(), S::Error> {
        assert_eq!(y.len(), self.n, "state has the wrong number of bubbles");
        self.have_velocity = false;
        self.rho_valid = false;
        self.control.forget();
        self.counters.rhs_evaluations += 1;
        sys.eval_final(t, y, &mut self.f)?;
        self.have_velocity = true;
        self.evaluated_here = true;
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

    /// The spectral radius the next step will use, if it is still valid.
    pub fn spectral_radius(&self) -> Option<f64> {
        self.rho_valid.then_some(self.rho)
    }

    /// The last power-iteration value `σ` (no safety factor or bound) and whether the
    /// iteration converged.
    pub fn raw_spectral_radius(&self) -> (f64, bool) {
        (self.rho_raw, self.rho_converged)
    }

    /// Evaluations spent on spectral-radius estimates (included in `rhs_evaluations`).
    pub fn rho_evaluations(&self) -> u64 {
        self.rho_evaluations
    }

    /// Stages of the last attempted step.
    pub fn last_stages(&self) -> usize {
        self.last_stages
    }

    /// The step the controller proposes next.
    pub fn proposed_step(&self) -> f64 {
        self.control.h_next
    }

    /// Drops the spectral radius and the direction of the last power iteration, so the
    /// next step estimates both afresh from `f`: after a step that was undone from outside
    /// (it raised the energy), the estimate that sized it is not to be trusted, and a
    /// power iteration restarted from the same direction can find the same low value
    /// again.
    pub fn forget_stiffness(&mut self) {
        self.rho_valid = false;
        self.have_eigenvector = false;
    }

    /// Overrides the next proposal (e.g. `h_cap` or more, for fixed steps), clamped to
    /// `[h_min, h_max]`.
    pub fn set_proposed_step(&mut self, h: f64) {
        assert!(h > 0.0);
        self.control.h_next = h.clamp(self.settings.h_min, self.settings.h_max);
    }

    /// What a checkpoint needs ([`State`]), for [`Rkc::restore`] at the same `(t, y)`.
    pub fn state(&self) -> State {
        State {
            control: self.control,
            counters: self.counters,
            rho: self.rho,
            rho_raw: self.rho_raw,
            rho_valid: self.rho_valid,
            rho_converged: self.rho_converged,
            rho_here: self.rho_here,
            steps_since_rho: self.steps_since_rho,
            rho_evaluations: self.rho_evaluations,
            structure_version: self.structure_version,
            have_velocity: self.have_velocity,
            have_eigenvector: self.have_eigenvector,
            last_stages: self.last_stages as u64,
            velocity: self.f.clone(),
            eigenvector: self.eigenvector.clone(),
        }
    }

    /// Whether `state` fits this integrator (a checkpoint read back may not).
    pub fn check_restorable(&self, state: &State) -> Result<(), StateError> {
        let finite = |v: &[V2]| v.iter().all(|p| p[0].is_finite() && p[1].is_finite());
        if state.velocity.len() != self.n || state.eigenvector.len() != self.n {
            return Err(format!("rkc state for another size than {} bubbles", self.n).into());
        }
        let c = &state.control;
        if !(finite(&state.velocity)
            && finite(&state.eigenvector)
            && state.rho.is_finite()
            && state.rho >= 0.0
            && c.h_next.is_finite()
            && c.h_next > 0.0)
        {
            return Err("rkc state is not finite".into());
        }
        Ok(())
    }

    /// Continues from a `state()` taken at the same `(t, y)`; copies into the existing
    /// buffers.
    pub fn restore(&mut self, state: &State) {
        assert_eq!(state.velocity.len(), self.n, "state is for another size");
        assert_eq!(state.eigenvector.len(), self.n, "state is for another size");
        self.control = state.control;
        self.counters = state.counters;
        self.rho = state.rho;
        self.rho_raw = state.rho_raw;
        self.rho_valid = state.rho_valid;
        self.rho_converged = state.rho_converged;
        self.rho_here = state.rho_here;
        self.steps_since_rho = state.steps_since_rho;
        self.rho_evaluations = state.rho_evaluations;
        self.structure_version = state.structure_version;
        self.have_velocity = state.have_velocity;
        self.have_eigenvector = state.have_eigenvector;
        self.last_stages = state.last_stages as usize;
        self.evaluated_here = false;
        self.f.copy_from_slice(&state.velocity);
        self.eigenvector.copy_from_slice(&state.eigenvector);
    }

    /// Takes one accepted step of at most `h_cap` from `(t, y)`, retrying after rejections,
    /// and returns its size. A step clipped to `h_cap` is exactly `h_cap` long. On error `t`
    /// and `y` are unchanged.
    pub fn step<S: System>(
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
            // An estimate made at y_n, which a rejection leaves as it was, would come out the
            // same: what the rejected attempt saw is checked once a step has been accepted.
            let same_point = rejected_here && self.rho_here;
            // a valid radius that only the structure made stale is updated, not redone
            let mut update = false;
            if !same_point && sys.structure_version() != self.structure_version {
                update = self.rho_valid;
                self.rho_valid = false;
            }
            if !self.rho_valid {
                self.estimate_rho(sys, *t, y, update)
                    .map_err(|error| StepError::System { t: *t, error })?;
            }
            let mut clipped = h_cap < self.control.h_next;
            let mut h = if clipped { h_cap } else { self.control.h_next };
            let mut s = stages_for(h, self.rho).max(2);
            if s > self.settings.max_stages {
                s = self.settings.max_stages;
                h = (s as f64 * s as f64 - 1.0) / (1.54 * self.rho);
                // Now limited by stability, which the controller should see.
                clipped = false;
            }
            self.last_stages = s;
            self.evaluated_here = false;
            let err = match self.attempt(sys, *t, y, h, s) {
                Ok(()) => Some(self.error_ratio(y, h, &tol)),
                Err(e) => {
                    last_error = Some(e);
                    None
                }
            };
            let exponent = Control::exponent(3.0, &tol, h);
            match err {
                Some(err) if err <= 1.0 => {
                    std::mem::swap(y, &mut self.y_jm1);
                    std::mem::swap(&mut self.f, &mut self.f_new);
                    self.evaluated_here = true;
                    self.rho_here = false;
                    *t += h;
                    self.counters.accepted += 1;
                    self.steps_since_rho += 1;
                    if self.steps_since_rho >= self.settings.rho_interval {
                        self.rho_valid = false;
                    }
                    self.control.accept(
                        h,
                        err,
                        exponent,
                        clipped,
                        rejected_here,
                        self.settings.h_min,
                        self.settings.h_max,
                    );
                    return Ok(h);
                }
                _ => {
                    self.counters.rejected += 1;
                    rejected_here = true;
                    // A rejection may mean the radius has grown since it was estimated (an
                    // unstable step); one estimated at this very point would come out the
                    // same (a bound is a function of y_n, the power iteration restarts from
                    // the direction it found here).
                    if !self.rho_here {
                        self.rho_valid = false;
                    }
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

    /// Runs the `s` stages from `(t, y)` into `y_jm1`, and `F(Y_s)` into `f_new`.
    fn attempt<S: System>(
        &mut self,
        sys: &mut S,
        t: f64,
        y: &[V2],
        h: f64,
        s: usize,
    ) -> Result<(), S::Error> {
        let mut coef = Coefficients::new(s);
        // stage times t + c_j h: the stage recurrence applied to the clock (dt/dt = 1),
        // c_0 = 0, c_1 = mu~_1, c_j = mu_j c_{j-1} + nu_j c_{j-2} + mu~_j + gamma~_j; c_s = 1
        let (mut c_jm2, mut c_jm1) = (0.0, coef.mu_tilde_1);
        let y0 = y.as_flattened();
        let f0 = self.f.as_flattened();
        self.y_jm2.copy_from_slice(y);
        let m1 = h * coef.mu_tilde_1;
        for ((a, &yn), &fn0) in self.y_jm1.as_flattened_mut().iter_mut().zip(y0).zip(f0) {
            *a = yn + m1 * fn0;
        }
        for _ in 2..=s {
            let c = coef.next_stage();
            self.counters.rhs_evaluations += 1;
            sys.eval(t + c_jm1 * h, &self.y_jm1, &mut self.y_j)?;
            (c_jm2, c_jm1) = (
                c_jm1,
                c.mu * c_jm1 + c.nu * c_jm2 + c.mu_tilde + c.gamma_tilde,
            );
            let c0 = 1.0 - c.mu - c.nu;
            let (hm, hg) = (h * c.mu_tilde, h * c.gamma_tilde);
            for ((((yj, &a1), &a2), &yn), &fn0) in self
                .y_j
                .as_flattened_mut()
                .iter_mut()
                .zip(self.y_jm1.as_flattened())
                .zip(self.y_jm2.as_flattened())
                .zip(y0)
                .zip(f0)
            {
                // yj holds F(Y_{j-1}) on entry.
                *yj = c0 * yn + c.mu * a1 + c.nu * a2 + hm * *yj + hg * fn0;
            }
            std::mem::swap(&mut self.y_jm2, &mut self.y_jm1);
            std::mem::swap(&mut self.y_jm1, &mut self.y_j);
        }
        // the end point may be accepted: the state the run observes
        self.counters.rhs_evaluations += 1;
        sys.eval_final(t + h, &self.y_jm1, &mut self.f_new)
    }

    /// `|Est|_max / tol.of_step(h)` for the step from `y` to `y_jm1`.
    fn error_ratio(&self, y: &[V2], h: f64, tol: &Tolerance) -> f64 {
        let (p8, p4h) = (12.0 / 15.0, 6.0 / 15.0 * h);
        let est = max_abs(
            y.as_flattened()
                .iter()
                .zip(self.y_jm1.as_flattened())
                .zip(self.f.as_flattened())
                .zip(self.f_new.as_flattened())
                .map(|(((&yn, &y1), &f0), &f1)| p8 * (yn - y1) + p4h * (f0 + f1)),
        );
        est / tol.of_step(h)
    }

    /// The system's bound at `y`, or RKC's `rkcrho`: nonlinear power iteration around `y`
    /// (where `f` holds `f(y)`). `update`: the radius was valid until the structure changed;
    /// without a bound, one iteration from the last direction may then only raise it, and
    /// the full estimate stays due on its schedule (and after a rejection here).
    fn estimate_rho<S: System>(
        &mut self,
        sys: &mut S,
        t: f64,
        y: &[V2],
        update: bool,
    ) -> Result<(), S::Error> {
        let bound = sys.spectral_bound(t, y, self.evaluated_here);
        let update = update && bound.is_none() && self.have_eigenvector;
        let (rho, sigma, converged) = match bound {
            Some(bound) => (bound, bound, true),
            None => {
                self.evaluated_here = false;
                let iterations = if update {
                    1
                } else {
                    self.settings.rho_max_iterations
                };
                let (sigma, converged) = self.power_iteration(sys, t, y, iterations)?;
                let estimate = self.settings.rho_safety * sigma;
                if update {
                    (
                        self.rho.max(estimate),
                        self.rho_raw.max(sigma),
                        self.rho_converged,
                    )
                } else {
                    (estimate, sigma, converged)
                }
            }
        };
        self.rho = rho;
        self.rho_raw = sigma;
        self.rho_converged = converged;
        self.rho_valid = true;
        self.rho_here = !update;
        if !update {
            self.steps_since_rho = 0;
        }
        self.counters.spectral_estimates += 1;
        // The estimate's own evaluations may have bumped the version; they are covered.
        self.structure_version = sys.structure_version();
        Ok(())
    }

    /// `σ` of the power iteration and whether it converged; leaves the direction found in
    /// `eigenvector`.
    fn power_iteration<S: System>(
        &mut self,
        sys: &mut S,
        t: f64,
        y: &[V2],
        iterations: usize,
    ) -> Result<(f64, bool), S::Error> {
        let yf = y.as_flattened();
        let dir = if self.have_eigenvector {
            self.eigenvector.as_flattened()
        } else {
            self.f.as_flattened()
        };
        let ynrm = norm2(yf);
        let vnrm = norm2(dir);
        let v = self.y_jm1.as_flattened_mut();
        // The perturbation is relative to |y| so that f(y+v) - f(y) is well above roundoff
        // yet v is small enough for the linearisation.
        let dynrm;
        if ynrm > 0.0 && vnrm > 0.0 {
            dynrm = ynrm * SQRT_EPS;
            let scale = dynrm / vnrm;
            for ((vi, &yi), &di) in v.iter_mut().zip(yf).zip(dir) {
                *vi = yi + scale * di;
            }
        } else if ynrm > 0.0 {
            dynrm = ynrm * SQRT_EPS;
            for (vi, &yi) in v.iter_mut().zip(yf) {
                *vi = yi * (1.0 + SQRT_EPS);
            }
        } else if vnrm > 0.0 {
            dynrm = f64::EPSILON;
            let scale = dynrm / vnrm;
            for (vi, &di) in v.iter_mut().zip(dir) {
                *vi = scale * di;
            }
        } else {
            dynrm = f64::EPSILON;
            let each = dynrm / (v.len() as f64).sqrt();
            v.fill(each);
        }
        // Radii below 1/h_max never limit the step, so need not be resolved to 1%.
        let small = 1.0 / self.settings.h_max;
        let mut sigma = 0.0f64;
        let mut converged = false;
        for iter in 1..=iterations {
            self.counters.rhs_evaluations += 1;
            self.rho_evaluations += 1;
            sys.eval(t, &self.y_jm1, &mut self.y_jm2)?;
            let fv = self.y_jm2.as_flattened();
            let f0 = self.f.as_flattened();
            let dfnrm = fv
                .iter()
                .zip(f0)
                .map(|(&a, &b)| (a - b) * (a - b))
                .sum::<f64>()
                .sqrt();
            let sigma_prev = sigma;
            sigma = dfnrm / dynrm;
            if iter >= 2 && (sigma - sigma_prev).abs() <= 0.01 * sigma.max(small) {
                converged = true;
                break;
            }
            let v = self.y_jm1.as_flattened_mut();
            if dfnrm > 0.0 {
                let scale = dynrm / dfnrm;
                for (((vi, &yi), &a), &b) in v.iter_mut().zip(yf).zip(fv).zip(f0) {
                    *vi = yi + scale * (a - b);
                }
            } else {
                // v - y fell into the null space: flip one component to get out of it.
                let k = iter % v.len();
                v[k] = yf[k] - (v[k] - yf[k]);
            }
        }
        for ((e, &vi), &yi) in self
            .eigenvector
            .as_flattened_mut()
            .iter_mut()
            .zip(self.y_jm1.as_flattened())
            .zip(yf)
        {
            *e = vi - yi;
        }
        self.have_eigenvector = true;
        Ok((sigma, converged))
    }
}

fn norm2(x: &[f64]) -> f64 {
    x.iter().map(|a| a * a).sum::<f64>().sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The stability polynomial, by running the stage recurrence on `y' = z y`, `h = 1`.
    fn r_stages(s: usize, z: f64) -> f64 {
        let mut c = Coefficients::new(s);
        let (mut y2, mut y1) = (1.0, 1.0 + c.mu_tilde_1 * z);
        for _ in 2..=s {
            let k = c.next_stage();
            let y = (1.0 - k.mu - k.nu)
                + k.mu * y1
                + k.nu * y2
                + k.mu_tilde * z * y1
                + k.gamma_tilde * z;
            (y2, y1) = (y1, y);
        }
        y1
    }

    fn chebyshev(s: usize, x: f64) -> f64 {
        let (mut t2, mut t1) = (1.0, x);
        for _ in 2..=s {
            (t2, t1) = (t1, 2.0 * x * t1 - t2);
        }
        t1
    }

    /// `a_s + b_s T_s(w0 + w1 z)` from the closed form.
    fn r_closed(s: usize, z: f64) -> f64 {
        let c = Coefficients::new(s);
        let (mut t1, mut t2, mut dt1, mut dt2, mut ddt1, mut ddt2) =
            (c.w0, 1.0, 1.0, 0.0, 0.0, 0.0);
        for _ in 2..=s {
            let t = 2.0 * c.w0 * t1 - t2;
            let dt = 2.0 * c.w0 * dt1 - dt2 + 2.0 * t1;
            let ddt = 2.0 * c.w0 * ddt1 - ddt2 + 4.0 * dt1;
            (t2, t1, dt2, dt1, ddt2, ddt1) = (t1, t, dt1, dt, ddt1, ddt);
        }
        let b = ddt1 / (dt1 * dt1);
        let a = 1.0 - b * t1;
        a + b * chebyshev(s, c.w0 + c.w1 * z)
    }

    #[test]
    fn stages_implement_the_chebyshev_stability_polynomial() {
        for s in [2, 3, 4, 7, 16, 60, 250] {
            let beta = stability_boundary(s);
            for k in 0..=40 {
                let z = -beta * k as f64 / 40.0;
                let (a, b) = (r_stages(s, z), r_closed(s, z));
                assert!((a - b).abs() < 1e-9, "s={s} z={z}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn second_order_for_every_stage_count() {
        let d = 1e-4;
        for s in 2..=200 {
            let (p, m) = (r_stages(s, d), r_stages(s, -d));
            let d1 = (p - m) / (2.0 * d);
            let d2 = (p - 2.0 + m) / (d * d);
            assert!((d1 - 1.0).abs() < 1e-6, "s={s}: R'(0) = {d1}");
            assert!((d2 - 1.0).abs() < 1e-4, "s={s}: R''(0) = {d2}");
        }
    }

    #[test]
    fn damped_stability_on_the_whole_interval() {
        for s in [2, 3, 5, 10, 50, 200, 500] {
            let beta = stability_boundary(s);
            let mut worst = 0.0f64;
            for k in 1..=4000 {
                let z = -beta * k as f64 / 4000.0;
                worst = worst.max(r_stages(s, z).abs());
            }
            // Damping keeps the end of the interval at about 1 - ε/3 (0.964 for s = 2).
            assert!(worst <= 1.0, "s={s}: max |R| = {worst}");
            assert!(r_stages(s, -beta).abs() < 0.97, "s={s}: R(-β) not damped");
        }
    }

    /// `u' = -50 u` (stiff: it sets the number of stages) beside `w' = cos t` (a
    /// quadrature that sees only the stage times).
    struct Driven;

    impl System for Driven {
        type Error = ();
        fn eval(&mut self, t: f64, y: &[V2], dydt: &mut [V2]) -> Result<(), ()> {
            dydt[0] = [-50.0 * y[0][0], t.cos()];
            Ok(())
        }
    }

    #[test]
    fn stages_see_their_own_times_second_order_for_a_driven_system() {
        let error = |h: f64| {
            let settings = Settings {
                h_init: h,
                ..Settings::default()
            };
            let mut it = Rkc::new(1, settings);
            let (mut t, mut y) = (0.0, vec![[1.0, 0.0]]);
            let steps = (2.0 / h).round() as usize;
            for _ in 0..steps {
                it.step(&mut Driven, &mut t, &mut y, h, Tolerance::FIXED)
                    .unwrap();
            }
            (it.last_stages(), (y[0][1] - t.sin()).abs())
        };
        let ((s, coarse), (_, fine)) = (error(0.2), error(0.1));
        assert!(s >= 4, "{s} stages");
        // stages evaluated at the step's start would give first order (a ratio near 2)
        assert!(coarse / fine > 3.3, "{coarse:e} / {fine:e}");
    }

    #[test]
    fn stage_rule_stays_inside_the_stability_interval() {
        for s in 2..=1000usize {
            let h_rho_max = (s as f64 * s as f64 - 1.0) / 1.54;
            let beta = stability_boundary(s);
            assert!(h_rho_max <= beta, "s={s}: {h_rho_max} > β = {beta}");
            // The rule picks exactly s for h ρ just below that limit.
            assert_eq!(stages_for(0.999 * h_rho_max, 1.0), s);
        }
        let s = 500;
        let ratio = stability_boundary(s) / (s * s) as f64;
        assert!((ratio - 0.653).abs() < 0.002, "β(s)/s² = {ratio}");
    }
}
