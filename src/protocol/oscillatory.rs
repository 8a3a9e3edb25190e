//! Oscillatory shear between the plates (MODEL.md §10): imposed strain `gamma_0 sin(omega t)`.
//!
//! The right-hand side of the model is autonomous (a shear rate, no clock), so the drive
//! is a polygon: the period is cut into [`PIECES_PER_CYCLE`] pieces, and on each the plates
//! move at the secant rate between the sinusoid's values at its ends. The imposed strain
//! is then exactly `gamma_0 sin(omega t)` at every piece boundary (integration steps land
//! on them) and within `gamma_0 (pi / P)^2 / 2 ~ 7.5e-5 gamma_0` of it between. The
//! extremes of the sinusoid are piece boundaries (P is a multiple of 4), so the polygon's
//! path length over a cycle is exactly `4 gamma_0`.
//!
//! The progress variable (the run's "strain", on which transient, measured strain, outputs
//! and event durations are scheduled) is the accumulated strain `int |d gamma|`, which is
//! monotone; one cycle is `4 gamma_0` of it.

use super::{
    positive_key, Advance, Common, KeyError, Protocol, ProtocolError, ProtocolKind, ProtocolSpec,
    State,
};
use crate::dynamics::integrate::{Integrator, Tolerance};
use crate::dynamics::{Clock, Drive, Model};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// The keys of `protocol = "oscillatory"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OscillatorySpec {
    /// `shear.amplitude`: the strain amplitude `gamma_0`.
    pub amplitude: f64,
    /// `shear.frequency`: the angular frequency `omega` (units rad/tau_d).
    pub frequency: f64,
}

impl Default for OscillatorySpec {
    fn default() -> OscillatorySpec {
        OscillatorySpec {
            amplitude: 0.01,
            frequency: 1e-2,
        }
    }
}

impl ProtocolSpec for OscillatorySpec {
    fn keys(&self) -> &'static [(&'static str, &'static str)] {
        &[
            (
                "amplitude",
                "strain amplitude gamma_0 of gamma_0 sin(omega t), > 0; shear.strain and shear.transient count accumulated strain, 4 gamma_0 per cycle",
            ),
            ("frequency", "angular frequency omega (units rad/tau_d), > 0"),
        ]
    }

    fn check(&self) -> Result<(), KeyError> {
        positive_key("amplitude", self.amplitude)?;
        positive_key("frequency", self.frequency)
    }

    /// The error per unit strain at the peak rate `gamma_0 omega`.
    fn build(&self, run: &Common, _lx: f64) -> Box<dyn Protocol> {
        Box::new(Oscillatory {
            amplitude: self.amplitude,
            omega: self.frequency,
            tol: run.tolerance(self.imposed_rate(run.rate)),
        })
    }

    /// The peak rate `gamma_0 omega`.
    fn imposed_rate(&self, _rate: f64) -> f64 {
        self.amplitude * self.frequency
    }
}

/// Pieces of the drive polygon per period (a multiple of 4).
pub const PIECES_PER_CYCLE: u64 = 256;

/// Oscillatory shear of amplitude `amplitude` and angular frequency `omega`.
pub struct Oscillatory {
    /// `gamma_0`.
    pub amplitude: f64,
    /// `omega` (units rad / tau_d).
    pub omega: f64,
    /// Error allowed per step: `tol + tol_strain gamma_0 omega h`, at the peak rate.
    pub tol: Tolerance,
}

impl Oscillatory {
    /// Duration of one piece of the polygon (units tau_d).
    pub fn piece(&self) -> f64 {
        2.0 * PI / self.omega / PIECES_PER_CYCLE as f64
    }

    /// Start time of piece `k`, computed the same way wherever it is needed, so that a
    /// state landed on a boundary compares equal to it.
    fn start(&self, k: u64) -> f64 {
        k as f64 * self.piece()
    }

    /// The piece containing `t` (the later one on a boundary).
    fn piece_of(&self, t: f64) -> u64 {
        let mut k = (t / self.piece()).floor().max(0.0) as u64;
        // floor of a rounded quotient may be one off either way
        while self.start(k + 1) <= t {
            k += 1;
        }
        while k > 0 && self.start(k) > t {
            k -= 1;
        }
        k
    }

    /// The sinusoid at piece boundary `k`, exactly 0 or `+-gamma_0` at the quarter points.
    fn at(&self, k: u64) -> f64 {
        let q = PIECES_PER_CYCLE / 4;
        match k % PIECES_PER_CYCLE {
            0 => 0.0,
            r if r == q => self.amplitude,
            r if r == 2 * q => 0.0,
            r if r == 3 * q => -self.amplitude,
            r => self.amplitude * (2.0 * PI * r as f64 / PIECES_PER_CYCLE as f64).sin(),
        }
    }

    /// The plates' shear rate on piece `k` (the secant of the sinusoid).
    pub fn rate_on(&self, k: u64) -> f64 {
        (self.at(k + 1) - self.at(k)) / self.piece()
    }

    /// The imposed strain at `t` (on the polygon).
    pub fn strain_at(&self, t: f64) -> f64 {
        let k = self.piece_of(t);
        self.at(k) + self.rate_on(k) * (t - self.start(k))
    }

    /// Accumulated strain `int_0^t |d gamma|` at the start of piece `k`: whole cycles of
    /// `4 gamma_0`, whole quarters of `gamma_0`, and the part of the current quarter, on
    /// which the polygon is monotone.
    fn path_at(&self, k: u64) -> f64 {
        let q = PIECES_PER_CYCLE / 4;
        let quarters = k / q;
        let in_quarter = (self.at(k) - self.at(quarters * q)).abs();
        quarters as f64 * self.amplitude + in_quarter
    }

    /// Drives the model on piece `k`: its rate, and the strain in time that places
    /// Lees–Edwards images.
    fn drive(&self, k: u64, model: &mut Model) {
        model.set_drive(Drive {
            rate: self.rate_on(k),
            clock: Clock {
                t0: self.start(k),
                strain0: self.at(k),
            },
            plate: None,
        });
    }

    /// The progress variable at `t`: the accumulated strain.
    pub fn progress_at(&self, t: f64) -> f64 {
        let k = self.piece_of(t);
        self.path_at(k) + self.rate_on(k).abs() * (t - self.start(k))
    }
}

impl Protocol for Oscillatory {
    fn kind(&self) -> ProtocolKind {
        ProtocolKind::Oscillatory
    }

    fn prepare(&self, state: &State, model: &mut Model) {
        self.drive(self.piece_of(state.t), model);
    }

    fn oscillation(&self) -> Option<(f64, f64)> {
        Some((self.amplitude, self.omega))
    }

    fn progress_at(&self, t: f64) -> Option<f64> {
        Some(Oscillatory::progress_at(self, t))
    }

    fn advance(
        &mut self,
        state: &mut State,
        model: &mut Model,
        integrator: &mut dyn Integrator,
        limit: f64,
    ) -> Result<Advance, ProtocolError> {
        let strain = state.strain;
        let fail = |source| ProtocolError::Integration { strain, source };
        let k = self.piece_of(state.t);
        let rate = self.rate_on(k);
        if state.t == self.start(k) {
            // a new piece: the plates change speed, the derivative jumps
            self.drive(k, model);
            integrator
                .refresh(model, state.t, &state.pos)
                .map_err(fail)?;
        }
        let end = self.start(k + 1);
        let path_end = self.path_at(k + 1);
        // the time at which the progress reaches the limit, if on this piece
        let (t_target, on_limit) = if limit < path_end {
            (self.start(k) + (limit - self.path_at(k)) / rate.abs(), true)
        } else {
            (end, false)
        };
        let t_target = t_target.min(end);
        let cap = t_target - state.t;
        if cap <= 1e-9 * self.piece() {
            // already at the target but for round-off of the progress: land without a step
            // (the state is observed again, unchanged)
            state.t = state.t.max(t_target);
            state.strain = if on_limit { limit } else { path_end.min(limit) };
            return Ok(Advance {
                h: 0.0,
                landed: state.strain == limit,
                relaxation: None,
            });
        }
        let h = integrator
            .step(model, &mut state.t, &mut state.pos, cap, self.tol)
            .map_err(fail)?;
        let landed_here = h == cap;
        if landed_here {
            state.t = t_target;
        }
        state.strain = if landed_here && on_limit {
            limit
        } else if landed_here {
            path_end.min(limit)
        } else {
            self.progress_at(state.t).min(limit)
        };
        state.steps += 1;
        Ok(Advance {
            h,
            landed: landed_here && state.strain == limit,
            relaxation: None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn osc() -> Oscillatory {
        Oscillatory {
            amplitude: 0.02,
            omega: 0.01,
            tol: Tolerance::absolute(1e-3),
        }
    }

    #[test]
    fn the_polygon_follows_the_sinusoid_and_its_path_grows_by_four_amplitudes_a_cycle() {
        let o = osc();
        let period = 2.0 * PI / o.omega;
        for k in 0..=2 * PIECES_PER_CYCLE {
            let t = o.start(k);
            let exact = o.amplitude * (o.omega * t).sin();
            assert!((o.strain_at(t) - exact).abs() < 1e-12, "{k}");
            assert_eq!(o.piece_of(t), k, "a boundary belongs to the later piece");
        }
        // between boundaries within 7.5e-5 gamma_0 (the chord's sag)
        let worst = (0..10_000)
            .map(|i| {
                let t = period * i as f64 / 10_000.0;
                (o.strain_at(t) - o.amplitude * (o.omega * t).sin()).abs()
            })
            .fold(0.0, f64::max);
        assert!(
            worst < 7.6e-5 * o.amplitude && worst > 1e-6 * o.amplitude,
            "{worst}"
        );
        // accumulated strain: monotone, 4 gamma_0 per cycle, gamma_0 at a quarter
        let mut last = 0.0;
        for i in 0..=3_000 {
            let p = o.progress_at(2.0 * period * i as f64 / 3_000.0);
            assert!(p >= last - 1e-15, "{i}");
            last = p;
        }
        assert!((o.progress_at(period) - 4.0 * o.amplitude).abs() < 1e-12);
        assert!((o.progress_at(2.25 * period) - 9.0 * o.amplitude).abs() < 1e-12);
        // the rate is the derivative of the strain
        let t = 0.37 * period;
        let d = 1e-3;
        let slope = (o.strain_at(t + d) - o.strain_at(t - d)) / (2.0 * d);
        assert!((slope - o.rate_on(o.piece_of(t))).abs() < 1e-9);
    }
}
