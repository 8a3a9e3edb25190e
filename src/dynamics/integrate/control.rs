//! Step-size control shared by RKC and ROS2.
//!
//! After an accepted step with error ratio `err = |est| / tol.of_step(h)` the next step is
//! `h_new = h * clamp(0.8 * err^(-1/k), 0.1, 10)`, and after a rejection
//! `h_new = h * max(0.8 * err^(-1/k), 0.1)`. The RKC code of Sommeijer, Shampine & Verwer
//! (1997) multiplies the first by the predictive (Gustafsson) factor
//! `(h / h_prev) (err_prev / err)^(1/k)`; here that factor was measured to hurt: contact
//! changes make the error jump from one step to the next (1e-5 then 0.5), the factor then
//! cuts the step tenfold, and the controller cycles (144 bubbles, rate 1e-5, tol 1e-4:
//! 364,000 right-hand sides per unit strain with it, 302,000 without). RKC's estimate is
//! `O(h^3)`, so `k = 3`; in general `k = q - w`, `q` the order of the estimate and
//! `w = per_time*h / (abs + per_time*h)`: the allowed error itself grows like `h^w`, so the
//! ratio `err` grows like `h^(q-w)`, and the exponent has to match that for the controller to
//! aim at `err ≈ 1` rather than over- or undershoot.
//!
//! Two additions to the RKC code, both usual: the first accepted step after a rejection may
//! not grow (it would likely be rejected again), and a step clipped by `h_cap` neither enters
//! the history nor shrinks the proposal (it was short for a reason the error knows nothing
//! about), though its error may still raise the proposal.

use super::Tolerance;

const SAFETY: f64 = 0.8;
const FAC_MAX: f64 = 10.0;
const FAC_MIN: f64 = 0.1;
/// Shrink factor after the system failed in a stage: nothing is known about the error, and
/// a failure (an unphysical configuration) is usually cured by a moderately shorter step.
const FAC_FAILURE: f64 = 0.5;
/// Keeps `err^(-1/k)` finite when a step was exact.
const ERR_FLOOR: f64 = 1e-10;

/// The controller's memory; part of the integrators' checkpoint `State`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Control {
    /// The step proposed for the next attempt.
    pub h_next: f64,
    /// Size and error ratio of the last accepted unclipped step, if `has_prev`.
    pub h_prev: f64,
    pub err_prev: f64,
    pub has_prev: bool,
}

impl Control {
    pub(crate) fn new(h_init: f64, h_min: f64, h_max: f64) -> Control {
        assert!(
            h_min > 0.0 && h_min <= h_max,
            "need 0 < h_min <= h_max, got {h_min}, {h_max}"
        );
        assert!(h_init > 0.0, "h_init must be positive, got {h_init}");
        Control {
            h_next: h_init.clamp(h_min, h_max),
            h_prev: 0.0,
            err_prev: 0.0,
            has_prev: false,
        }
    }

    /// Drops the history, after the system changed from outside: errors before and after are
    /// not comparable.
    pub(crate) fn forget(&mut self) {
        self.has_prev = false;
    }

    /// The exponent `1/k` for an estimate of order `q` (see the module doc).
    pub(crate) fn exponent(q: f64, tol: &Tolerance, h: f64) -> f64 {
        let w = tol.per_time * h / tol.of_step(h);
        let w = if w.is_finite() {
            w.clamp(0.0, 1.0)
        } else {
            0.0
        };
        1.0 / (q - w)
    }

    /// Proposes the next step after accepting a step `h` with error ratio `err <= 1`.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn accept(
        &mut self,
        h: f64,
        err: f64,
        exponent: f64,
        clipped: bool,
        after_rejection: bool,
        h_min: f64,
        h_max: f64,
    ) {
        let e = err.max(ERR_FLOOR);
        let mut fac = (SAFETY * e.powf(-exponent)).clamp(FAC_MIN, FAC_MAX);
        if after_rejection {
            fac = fac.min(1.0);
        }
        let proposal = h * fac;
        if clipped {
            self.h_next = self.h_next.max(proposal);
        } else {
            self.h_next = proposal;
            self.h_prev = h;
            self.err_prev = e;
            self.has_prev = true;
        }
        self.h_next = self.h_next.clamp(h_min, h_max);
    }

    /// Proposes a shorter step after rejecting `h`; `err` is `None` if the system failed.
    /// The caller checks the result against `h_min`.
    pub(crate) fn reject(&mut self, h: f64, err: Option<f64>, exponent: f64) {
        let fac = match err {
            Some(e) if e.is_finite() => (SAFETY * e.powf(-exponent)).max(FAC_MIN),
            // NaN or inf: the step blew up, most likely unstable.
            Some(_) => FAC_MIN,
            None => FAC_FAILURE,
        };
        self.h_next = h * fac;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exponent_follows_the_tolerance_kind() {
        let h = 0.1;
        assert_eq!(
            Control::exponent(3.0, &Tolerance::absolute(1e-6), h),
            1.0 / 3.0
        );
        assert_eq!(
            Control::exponent(3.0, &Tolerance::per_unit_time(1e-6), h),
            0.5
        );
        assert_eq!(
            Control::exponent(2.0, &Tolerance::per_unit_time(1e-6), h),
            1.0
        );
        assert_eq!(Control::exponent(3.0, &Tolerance::FIXED, h), 1.0 / 3.0);
        let mixed = Tolerance {
            abs: 1e-6,
            per_time: 1e-5,
        };
        assert!((Control::exponent(3.0, &mixed, h) - 1.0 / 2.5).abs() < 1e-12);
    }

    #[test]
    fn clipped_steps_do_not_shrink_the_proposal() {
        let mut c = Control::new(1.0, 1e-12, 10.0);
        c.accept(1.0, 0.5, 1.0 / 3.0, false, false, 1e-12, 10.0);
        let before = c;
        // A tiny clipped step with an error near the limit would otherwise shrink h.
        c.accept(1e-3, 0.99, 1.0 / 3.0, true, false, 1e-12, 10.0);
        assert_eq!(c, before);
        // One with a tiny error may still raise it.
        c.accept(
            0.9 * before.h_next,
            1e-9,
            1.0 / 3.0,
            true,
            false,
            1e-12,
            10.0,
        );
        assert!(c.h_next > before.h_next);
        assert_eq!((c.h_prev, c.err_prev), (before.h_prev, before.err_prev));
    }

    #[test]
    fn no_growth_right_after_a_rejection() {
        let mut c = Control::new(1.0, 1e-12, 10.0);
        c.reject(1.0, Some(8.0), 1.0 / 3.0);
        assert!((c.h_next - 0.4).abs() < 1e-12);
        c.accept(0.4, 1e-6, 1.0 / 3.0, false, true, 1e-12, 10.0);
        assert!(c.h_next <= 0.4);
        c.reject(1.0, Some(f64::NAN), 1.0 / 3.0);
        assert_eq!(c.h_next, 0.1);
        c.reject(1.0, None, 1.0 / 3.0);
        assert_eq!(c.h_next, 0.5);
    }
}
