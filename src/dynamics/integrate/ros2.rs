//! ROS2, the two-stage second-order Rosenbrock-W method of J. G. Verwer, E. J. Spee,
//! J. G. Blom, W. Hundsdorfer, "A second-order Rosenbrock method applied to photochemical
//! dispersion problems", SIAM J. Sci. Comput. 20, 1456–1480 (1999):
//!
//! ```text
//! γ = 1 + 1/√2,   W = I - γ h J,
//! W k1 = f(y_n),
//! W k2 = f(y_n + h k1) - 2 k1,
//! y_{n+1} = y_n + (3/2) h k1 + (1/2) h k2.
//! ```
//!
//! The order conditions up to order two do not involve `J`, so the method is second order
//! for *any* matrix `J` (a W-method); with the exact Jacobian it is L-stable (`R(∞) = 0`
//! because `γ² - 2γ + 1/2 = 0`). That is what makes it cheap here: `W` is factorised only
//! when `c = γ h` has to change, and a stale `J` costs accuracy only through the error
//! constant and stability, which the error control sees.
//!
//! Error estimate: the embedded first-order solution `ŷ = y_n + h k1` (the paper's), so
//! `Est = y_{n+1} - ŷ = (h/2)(k1 + k2)`, of order `h²` (controller `q = 2`, see `control`).
//! The solution is advanced with the second-order `y_{n+1}`. Because the estimate is one
//! order below the local error, global errors come out roughly proportional to `abs`
//! (`h ~ abs^(1/2)`, local error `~ abs^(3/2)`, `~ abs^(-1/2)` steps), while error-per-unit-
//! step control (`per_time`) bounds the *estimated* first-order error per unit time, so the
//! second-order solution's global error falls faster than `per_time`, like `per_time²`
//! asymptotically.
//!
//! When to factorise (call `prepare`): when the step differs from the one `W` was made for,
//! after `refresh`, after a rejection (`J` is then taken fresh at `y_n`, a stale `J` being
//! one likely cause), after a failed `prepare`/`solve`, and when the system's
//! `structure_version` changed. To reuse factorisations, an accepted step whose controller
//! proposal is within `reuse_band` (as a factor of the factorised step, default `[1, 1.2]`)
//! keeps the step unchanged: growing by less than 20% saves less than a factorisation costs.
//! (Not after a step clipped by `h_cap`, whose size should not stick.)
//!
//! Cost per attempt: one evaluation (`f(y_n + h k1)`), two solves; per accepted step one
//! more evaluation, `f(y_{n+1})`, which is the next step's `f(y_n)` and `velocity()`.
//!
//! Two properties of the embedded estimate matter in practice (both measured in the tests):
//!
//! * For a driven problem written autonomously (a clock or strain coordinate `τ`), `J`
//!   should include the column `∂f/∂τ`. Without it, `k1 = W⁻¹ f` lags the quasi-static
//!   stiff components by `O(1/λ)`, the estimate of those components becomes `O(h)` instead
//!   of `O(h²)`, and the step is limited far below what accuracy needs (20x more steps in
//!   the forced test problem).
//! * With `per_time` the test `|Est| ≈ h² |y''| / 2 <= per_time h` means
//!   `h <~ 2 per_time / |y''|`: where `|y''|` is small it allows long steps whose true
//!   (third-order) local error is not small. Global errors stay below about `per_time * T`
//!   but do not follow `per_time` smoothly. RKC's estimate is of the order of its local
//!   error and does not have this weakness.

use super::control::Control;
use super::{max_abs, Counters, LinearlyImplicit, StepError, Tolerance, V2};

/// `γ = 1 + 1/√2`.
pub const GAMMA: f64 = 1.0 + std::f64::consts::FRAC_1_SQRT_2;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settings {
    /// First proposed step.
    pub h_init: f64,
    /// A rejection proposing less than this ends `step` with `StepSizeUnderflow`; steps
    /// clipped by `h_cap` may be shorter.
    pub h_min: f64,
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
            reuse_band: (1.0, 1.2),
        }
    }
}

/// Everything needed to continue bit-identically from the same `(t, y)` and system state.
/// The factorisation lives in the system, so the point and step it was made for are kept:
/// after `restore` the next step that would reuse it calls `prepare(y_factorized,
/// γ h_factorized)` first (and counts that as a factorisation).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct State {
    pub control: Control,
    pub counters: Counters,
    pub h_factorized: f64,
    pub factorization_valid: bool,
    pub need_prepare: bool,
    /// `structure_version()` at the last factorisation; see `rkc::State`.
    pub structure_version: u64,
    pub have_velocity: bool,
    pub velocity: Vec<V2>,
    pub y_factorized: Vec<V2>,
}

/// The ROS2 integrator for `n` bubbles; all work arrays are allocated here.
#[derive(Clone, Debug)]
pub struct Ros2 {
    settings: Settings,
    n: usize,
    control: Control,
    counters: Counters,
    h_fact: f64,
    fact_valid: bool,
    /// Whether the system currently holds our factorisation (false after `restore`).
    fact_loaded: bool,
    need_prepare: bool,
    structure_version: u64,
    have_velocity: bool,
    /// `f(y_n)`.
    f: Vec<V2>,
    k1: Vec<V2>,
    k2: Vec<V2>,
    /// `y_n + h k1`, then `y_{n+1}`.
    y_new: Vec<V2>,
    y_fact: Vec<V2>,
}

impl Ros2 {
    pub fn new(n: usize, settings: Settings) -> Ros2 {
        assert!(n > 0, "need at least one bubble");
        let (lo, hi) = settings.reuse_band;
        assert!(
            lo > 0.0 && lo <= 1.0 && hi >= 1.0,
            "reuse_band must contain 1"
        );
        let zero = vec![[0.0; 2]; n];
        Ros2 {
            settings,
            n,
            control: Control::new(settings.h_init, settings.h_min, settings.h_max),
            counters: Counters::default(),
            h_fact: 0.0,
            fact_valid: false,
            fact_loaded: false,
            need_prepare: true,
            structure_version: 0,
            have_velocity: false,
            f: zero.clone(),
            k1: zero.clone(),
            k2: zero.clone(),
            y_new: zero.clone(),
            y_fact: zero,
        }
    }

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

    pub fn counters(&self) -> Counters {
        self.counters
    }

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

    pub fn state(&self) -> State {
        State {
            control: self.control,
            counters: self.counters,
            h_factorized: self.h_fact,
            factorization_valid: self.fact_valid,
            need_prepare: self.need_prepare,
            structure_version: self.structure_version,
            have_velocity: self.have_velocity,
            velocity: self.f.clone(),
            y_factorized: self.y_fact.clone(),
        }
    }

    /// Whether `state` fits this integrator (a checkpoint read back may not).
    pub fn check_restorable(&self, state: &State) -> Result<(), String> {
        let finite = |v: &[V2]| v.iter().all(|p| p[0].is_finite() && p[1].is_finite());
        if state.velocity.len() != self.n || state.y_factorized.len() != self.n {
            return Err(format!(
                "ros2 state for another size than {} bubbles",
                self.n
            ));
        }
        let c = &state.control;
        if !(finite(&state.velocity)
            && finite(&state.y_factorized)
            && state.h_factorized.is_finite()
            && c.h_next.is_finite()
            && c.h_next > 0.0)
        {
            return Err("ros2 state is not finite".into());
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
        self.fact_valid = state.factorization_valid;
        self.fact_loaded = false;
        self.need_prepare = state.need_prepare;
        self.structure_version = state.structure_version;
        self.have_velocity = state.have_velocity;
        self.f.copy_from_slice(&state.velocity);
        self.y_fact.copy_from_slice(&state.y_factorized);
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
            if sys.structure_version() != self.structure_version {
                self.need_prepare = true;
            }
            let clipped = h_cap < self.control.h_next;
            let h = if clipped { h_cap } else { self.control.h_next };
            let exponent = Control::exponent(2.0, &tol, h);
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
                    std::mem::swap(y, &mut self.y_new);
                    std::mem::swap(&mut self.f, &mut self.k1);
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

    /// One attempt of size `h` from `y`: `y_{n+1}` into `y_new`, `f(y_{n+1})` into `k1`
    /// (only if the error is acceptable); returns the error ratio.
    fn attempt<S: LinearlyImplicit>(
        &mut self,
        sys: &mut S,
        t: f64,
        y: &[V2],
        h: f64,
        tol: &Tolerance,
    ) -> Result<f64, S::Error> {
        if self.need_prepare || !self.fact_valid || h != self.h_fact {
            self.fact_valid = false;
            self.counters.factorizations += 1;
            sys.prepare(y, GAMMA * h)?;
            self.y_fact.copy_from_slice(y);
            self.h_fact = h;
            self.fact_valid = true;
            self.fact_loaded = true;
            self.need_prepare = false;
            // Covers version bumps made by prepare itself.
            self.structure_version = sys.structure_version();
        } else if !self.fact_loaded {
            self.counters.factorizations += 1;
            sys.prepare(&self.y_fact, GAMMA * self.h_fact)?;
            self.fact_loaded = true;
        }
        self.k1.copy_from_slice(&self.f);
        sys.solve(&mut self.k1)?;
        for ((a, &yn), &k) in self
            .y_new
            .as_flattened_mut()
            .iter_mut()
            .zip(y.as_flattened())
            .zip(self.k1.as_flattened())
        {
            *a = yn + h * k;
        }
        self.counters.rhs_evaluations += 1;
        // the second stage at t + h (c_2 = 1)
        sys.eval(t + h, &self.y_new, &mut self.k2)?;
        for (b, &a) in self
            .k2
            .as_flattened_mut()
            .iter_mut()
            .zip(self.k1.as_flattened())
        {
            *b -= 2.0 * a;
        }
        sys.solve(&mut self.k2)?;
        let (c1, c2) = (1.5 * h, 0.5 * h);
        for (((a, &yn), &a1), &a2) in self
            .y_new
            .as_flattened_mut()
            .iter_mut()
            .zip(y.as_flattened())
            .zip(self.k1.as_flattened())
            .zip(self.k2.as_flattened())
        {
            *a = yn + c1 * a1 + c2 * a2;
        }
        let est = max_abs(
            self.k1
                .as_flattened()
                .iter()
                .zip(self.k2.as_flattened())
                .map(|(&a1, &a2)| c2 * (a1 + a2)),
        );
        let err = est / tol.of_step(h);
        if err <= 1.0 {
            // the state the run observes if this step is accepted
            self.counters.rhs_evaluations += 1;
            sys.eval_final(t + h, &self.y_new, &mut self.k1)?;
        }
        Ok(err)
    }
}
