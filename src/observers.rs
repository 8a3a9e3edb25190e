//! Operations run on every accepted integration step (HOOMD's "analyzers"): the step is
//! shown to each [`Observer`] through a [`StepView`].

use crate::contacts::pairs_within;
use crate::dynamics::Model;
use crate::events::{DropDetector, Frame, T1Detector};
use anyhow::{Context, Result};
use std::io::Write;

/// An accepted step as observers see it. `model.inter` holds the interactions at `pos`.
pub struct StepView<'a> {
    /// Time since shearing started (units tau_d).
    pub t: f64,
    /// `gamma = gamma_dot t`.
    pub strain: f64,
    /// Size of the step that led here (0 for the initial state).
    pub h: f64,
    /// Whether this state lies on the output strain grid.
    pub on_output: bool,
    pub pos: &'a [[f64; 2]],
    pub model: &'a Model,
}

pub trait Observer {
    fn observe(&mut self, step: &StepView) -> Result<()>;
}

/// `E_b`: the time average of E over the measured part (strain >= `from_strain`), by the
/// trapezoid rule over accepted steps, divided by `N_bub`.
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub struct EnergyAverage {
    pub from_strain: f64,
    integral: f64,
    duration: f64,
    last: Option<(f64, f64)>,
}

impl EnergyAverage {
    pub fn new(from_strain: f64) -> Self {
        EnergyAverage {
            from_strain,
            ..Self::default()
        }
    }

    /// Time-averaged energy; `None` before any measured interval.
    pub fn mean(&self) -> Option<f64> {
        (self.duration > 0.0).then(|| self.integral / self.duration)
    }
}

impl Observer for EnergyAverage {
    fn observe(&mut self, s: &StepView) -> Result<()> {
        // steps land exactly on the transient, so a step never straddles it
        if s.strain < self.from_strain {
            return Ok(());
        }
        let e = s.model.inter.energy;
        if let Some((t0, e0)) = self.last {
            self.integral += 0.5 * (e + e0) * (s.t - t0);
            self.duration += s.t - t0;
        }
        self.last = Some((s.t, e));
        Ok(())
    }
}

/// `timeseries.csv` rows on the output strain grid, streamed (flushed at the end or on error).
pub struct TimeSeries<W: Write> {
    out: W,
    contact_count: Vec<u32>,
}

pub const TIMESERIES_HEADER: &str = "t,strain,energy,energy_per_bubble,wall_energy,stress_xy,contacts,coordination,rattlers,step_size";

impl<W: Write> TimeSeries<W> {
    pub fn new(mut out: W) -> Result<Self> {
        writeln!(out, "{TIMESERIES_HEADER}")?;
        Ok(TimeSeries {
            out,
            contact_count: Vec::new(),
        })
    }

    /// Continues an existing file (its header already written).
    pub fn append(out: W) -> Self {
        TimeSeries {
            out,
            contact_count: Vec::new(),
        }
    }

    pub fn flush(&mut self) -> Result<()> {
        self.out.flush().context("cannot write timeseries.csv")
    }
}

impl<W: Write> Observer for TimeSeries<W> {
    fn observe(&mut self, s: &StepView) -> Result<()> {
        if !s.on_output {
            return Ok(());
        }
        let m = s.model;
        let n = m.radii.len();
        self.contact_count.clear();
        self.contact_count.resize(n, 0);
        for &(i, j) in &m.inter.overlaps {
            self.contact_count[i as usize] += 1;
            self.contact_count[j as usize] += 1;
        }
        // rattlers: interior bubbles with fewer than d + 1 = 3 contacts
        let rattlers = self
            .contact_count
            .iter()
            .zip(&m.kinds)
            .filter(|(c, k)| **k == crate::geometry::Kind::Interior && **c < 3)
            .count();
        let contacts = m.inter.contacts();
        writeln!(
            self.out,
            "{},{},{},{},{},{},{},{},{},{}",
            s.t,
            s.strain,
            m.inter.energy,
            m.inter.energy / n as f64,
            m.inter.wall_energy,
            m.inter.stress_xy(&m.bx),
            contacts,
            2.0 * contacts as f64 / n as f64,
            rattlers,
            s.h
        )
        .context("cannot write timeseries.csv")
    }
}

/// Feeds every accepted step to the drop and T1 detectors (SPEC 7).
pub struct Events {
    pub drops: DropDetector,
    pub t1: T1Detector,
    /// T1 proximity coefficient `a`.
    proximity: f64,
    neighbours: Vec<(u32, u32)>,
}

impl Events {
    pub fn new(n_bubbles: usize, measure_from: f64, proximity: f64, t1_max_duration: f64) -> Self {
        Events {
            drops: DropDetector::new(n_bubbles, measure_from),
            t1: T1Detector::new(t1_max_duration, measure_from),
            proximity,
            neighbours: Vec::new(),
        }
    }
}

impl Events {
    /// Events continuing from checkpointed detectors.
    pub fn restore(drops: DropDetector, t1: T1Detector, proximity: f64) -> Self {
        Events {
            drops,
            t1,
            proximity,
            neighbours: Vec::new(),
        }
    }
}

impl Observer for Events {
    fn observe(&mut self, s: &StepView) -> Result<()> {
        let m = s.model;
        let overlaps = &m.inter.overlaps;
        let neighbours = if self.proximity == 1.0 {
            overlaps.as_slice()
        } else {
            pairs_within(
                s.pos,
                &m.bx,
                m.nlist.pairs(),
                self.proximity,
                &mut self.neighbours,
            );
            self.neighbours.as_slice()
        };
        let frame = Frame {
            strain: s.strain,
            energy: m.inter.energy,
            overlaps,
            neighbours,
        };
        self.drops.observe(&frame);
        self.t1.observe(&frame);
        Ok(())
    }
}
