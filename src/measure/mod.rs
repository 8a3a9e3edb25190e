//! Measurement: what is measured on the sequence of accepted states, as plain data.
//!
//! The event detectors of MODEL.md §7 and the neighbour turnover behind them ([`events`]), averages ([`energy`]), the statistics of
//! `foam analyze` ([`stats`]) and fits of flow laws ([`rheology`]). Detectors see a [`events::Frame`] (strain, energy, pair
//! lists), never the simulation itself, so they are tested on constructed trajectories.
//! Uses the model layer only for the box geometry (minimum image, primary cell).

pub mod energy;
pub mod events;
pub mod rearrangements;
pub mod rheology;
pub mod stats;

use crate::model::StateError;
use energy::{BlockMean, TrapezoidMean};
use events::{DropDetector, Frame, T1Detector, Turnover};
use rearrangements::{RearrangementDetector, Snapshot};
use serde::{Deserialize, Serialize};

/// The measurements every run makes on every accepted state (MODEL.md §7): `E_b` and the drop
/// and T1 detectors. Saved whole in checkpoints.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Measurements {
    /// Average of `E` over the measured part (`E_b N_bub`).
    pub energy: TrapezoidMean,
    /// The energy drops of the measured part.
    pub drops: DropDetector,
    /// The T1 events (counted when they begin in the measured part).
    pub t1: T1Detector,
    /// The T1s clustered into rearrangements (events.csv).
    pub rearrangements: RearrangementDetector,
    /// Shear stress `sigma_xy` (virial, units F0 / ⟨R⟩) over the measured part.
    #[serde(default)]
    pub stress_xy: BlockMean,
    /// Pressure of the bubble-bubble repulsion (virial, units F0 / ⟨R⟩).
    #[serde(default)]
    pub pressure: BlockMean,
    /// Storage and loss moduli, under oscillatory shear.
    #[serde(default)]
    pub moduli: Option<rheology::Moduli>,
    /// Neighbour turnover, the background of a drop's N (`None` in older checkpoints).
    #[serde(default)]
    pub turnover: Option<Turnover>,
    /// Time and strain of the first measured state (`None` before it, and in older
    /// checkpoints): with the last state, the mean rate of a stress-controlled run.
    #[serde(default)]
    pub measured_since: Option<[f64; 2]>,
    /// The shear stress averaged over time, from the first measured state, under stress
    /// control (where the rate varies, so the strain-weighted mean overweights fast moments).
    #[serde(default)]
    pub stress_xy_in_time: Option<TrapezoidMean>,
}

/// Grid of the turnover sampler (strain): below the drops' durations at every rate.
pub const TURNOVER_GRID: f64 = 1e-3;

/// What the averages of one accepted state take besides the detectors' frame.
pub struct Mechanics {
    /// Shear stress `sigma_xy` of the state (virial, units F0 / ⟨R⟩).
    pub stress_xy: f64,
    /// Pressure of the bubble-bubble repulsion, `p = (1/2A) sum_pairs d_ij |F_ij|` (units
    /// F0 / ⟨R⟩).
    pub pressure: f64,
}

impl Measurements {
    /// Measurements on `n_bubbles` bubbles over strains `measure_from..measure_to`;
    /// rearrangements link T1s within `link = (distance, strain)`.
    pub fn new(
        n_bubbles: usize,
        (measure_from, measure_to): (f64, f64),
        t1_max_duration: f64,
        link: (f64, f64),
    ) -> Self {
        Measurements {
            stress_xy: BlockMean::new(measure_from, measure_to),
            pressure: BlockMean::new(measure_from, measure_to),
            energy: TrapezoidMean::new(measure_from),
            drops: DropDetector::new(n_bubbles, measure_from),
            t1: T1Detector::new(t1_max_duration, measure_from),
            rearrangements: RearrangementDetector::new(link.0, link.1, measure_from),
            moduli: None,
            turnover: Some(Turnover::new(n_bubbles, measure_from, TURNOVER_GRID)),
            measured_since: None,
            stress_xy_in_time: None,
        }
    }

    /// Feeds one accepted state; `x` is the protocol's progress (the energy average's axis).
    pub fn observe(&mut self, x: f64, frame: &Frame, snapshot: &Snapshot, mech: Mechanics) {
        self.energy.observe(x, frame.energy);
        self.stress_xy.observe(x, mech.stress_xy);
        self.pressure.observe(x, mech.pressure);
        if let Some(m) = &mut self.moduli {
            m.observe(frame.time, mech.stress_xy);
        }
        self.drops.observe(frame);
        if let Some(t) = &mut self.turnover {
            t.observe(frame.strain, frame.overlaps);
        }
        self.t1.observe(frame);
        self.rearrangements.observe(self.t1.events(), snapshot);
    }

    /// Checks measurements read back from a checkpoint against `n_bubbles`.
    pub fn validate(&self, n_bubbles: usize) -> Result<(), StateError> {
        self.drops.validate(n_bubbles)?;
        if let Some(t) = &self.turnover {
            t.validate(n_bubbles)?;
        }
        self.t1.validate(n_bubbles)?;
        self.rearrangements.validate(n_bubbles)
    }

    /// `E_b = <E> / N_bub`, 0 before any measured interval.
    pub fn e_b(&self, n_bubbles: usize) -> f64 {
        self.energy.mean().map_or(0.0, |e| e / n_bubbles as f64)
    }
}
