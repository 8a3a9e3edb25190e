//! The files of `foam rheology` (SPEC 10): `flow_curve.{csv,json}` and
//! `oscillation.{csv,json}`.

use super::tables::Table;
use crate::measure::rheology::HerschelBulkley;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;

/// One rate of the flow curve (`flow_curve.csv`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FlowPoint {
    pub phi: f64,
    pub rate: f64,
    /// Mean over seeds of each run's mean `sigma_xy` (units F0 / <R>).
    pub stress_xy_mean: f64,
    /// Its standard error: across seeds, or the run's block error for one seed.
    pub stress_xy_sem: f64,
    pub pressure_mean: f64,
    pub runs: usize,
}

/// `flow_curve.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FlowCurve {
    pub phi: f64,
    pub n_bubbles: usize,
    pub dissipation: String,
    pub strain_per_run: f64,
    pub seeds: u32,
    /// The Herschel–Bulkley fit; `null` when it failed (fewer than 4 rates with stress).
    pub fit: Option<HerschelBulkley>,
    /// The same numbers at the top level, as SPEC 10 names them.
    pub yield_stress: Option<f64>,
    pub consistency: Option<f64>,
    pub exponent: Option<f64>,
    pub points: Vec<FlowPoint>,
}

impl Table for FlowPoint {
    const COLUMNS: &'static [&'static str] = &[
        "phi",
        "rate",
        "stress_xy_mean",
        "stress_xy_sem",
        "pressure_mean",
        "runs",
    ];
}

impl FlowCurve {
    /// The table and the fit, for the terminal.
    pub fn table(&self) -> String {
        let mut t = format!(
            "flow curve, phi = {}, {} bubbles, {} dissipation, {} seeds x strain {}\n{:>10} {:>14} {:>12} {:>12}\n",
            self.phi, self.n_bubbles, self.dissipation, self.seeds, self.strain_per_run,
            "rate", "stress_xy", "sem", "pressure"
        );
        for p in &self.points {
            let _ = writeln!(
                t,
                "{:>10.3e} {:>14.6} {:>12.2e} {:>12.6}",
                p.rate, p.stress_xy_mean, p.stress_xy_sem, p.pressure_mean
            );
        }
        match &self.fit {
            Some(f) => {
                let _ = writeln!(
                    t,
                    "Herschel–Bulkley: sigma_y = {:.5} ± {:.5}, K = {:.4} ± {:.4}, n = {:.3} ± {:.3} (chi2/dof {:.2})",
                    f.yield_stress,
                    f.yield_stress_err,
                    f.consistency,
                    f.consistency_err,
                    f.exponent,
                    f.exponent_err,
                    f.chi2_per_dof
                );
            }
            None => t.push_str("Herschel–Bulkley: no fit (too few rates with a stress)\n"),
        }
        t
    }
}

/// One amplitude of an oscillation sweep (`oscillation.csv`): moduli averaged over seeds
/// (units F0 / <R>), with standard errors (0 for one seed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OscillationPoint {
    pub amplitude: f64,
    pub frequency: f64,
    pub storage_modulus: f64,
    pub storage_sem: f64,
    pub loss_modulus: f64,
    pub loss_sem: f64,
    pub runs: usize,
}

impl Table for OscillationPoint {
    const COLUMNS: &'static [&'static str] = &[
        "amplitude",
        "frequency",
        "storage_modulus",
        "storage_sem",
        "loss_modulus",
        "loss_sem",
        "runs",
    ];
}

/// `oscillation.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Oscillation {
    pub phi: f64,
    pub n_bubbles: usize,
    pub dissipation: String,
    pub frequency: f64,
    pub cycles: u32,
    pub seeds: u32,
    /// The amplitude where `G' = G''` (yielding), interpolated; `null` if no crossing
    /// lies inside the amplitudes run.
    pub crossing_amplitude: Option<f64>,
    pub points: Vec<OscillationPoint>,
}

impl Oscillation {
    /// The table and the crossing, for the terminal.
    pub fn table(&self) -> String {
        let mut t = format!(
            "oscillation, phi = {}, {} bubbles, {} dissipation, omega = {:e}, {} seeds x {} cycles\n{:>10} {:>12} {:>10} {:>12} {:>10}\n",
            self.phi, self.n_bubbles, self.dissipation, self.frequency, self.seeds, self.cycles,
            "amplitude", "G'", "sem", "G''", "sem"
        );
        for p in &self.points {
            let _ = writeln!(
                t,
                "{:>10.3e} {:>12.5} {:>10.2e} {:>12.5} {:>10.2e}",
                p.amplitude, p.storage_modulus, p.storage_sem, p.loss_modulus, p.loss_sem
            );
        }
        match self.crossing_amplitude {
            Some(a) => {
                let _ = writeln!(t, "G' = G'' at amplitude {a:.4} (yielding)");
            }
            None => t.push_str("G' = G'': no crossing inside the amplitudes run\n"),
        }
        t
    }
}
