//! The files of `foam rheology` (MODEL.md §10): `flow_curve.{csv,json}`,
//! `oscillation.{csv,json}`, `jamming.{csv,json}`, `creep.{csv,json}` and
//! `collapse.{csv,json}`.

use super::tables::Table;
use crate::measure::rheology::{Collapse, CriticalFit, HerschelBulkley};
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;

/// One rate of the flow curve (`flow_curve.csv`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FlowPoint {
    /// Gas area fraction `phi` of the runs.
    pub phi: f64,
    /// Imposed shear rate `gamma_dot` (units 1/tau_d).
    pub rate: f64,
    /// Mean over seeds of each run's mean `sigma_xy` (units F0 / ⟨R⟩).
    pub stress_xy_mean: f64,
    /// Its standard error: across seeds, or the run's block error for one seed.
    pub stress_xy_sem: f64,
    /// Mean over seeds of each run's mean pressure `p` (units F0 / ⟨R⟩).
    pub pressure_mean: f64,
    /// Runs (seeds) averaged.
    pub runs: usize,
}

/// `flow_curve.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FlowCurve {
    /// Gas area fraction `phi`.
    pub phi: f64,
    /// Bubbles per foam, `N_bub`.
    pub n_bubbles: usize,
    /// `dynamics.dissipation` of the runs.
    pub dissipation: String,
    /// Strain measured per run, after `shear.transient`.
    pub strain_per_run: f64,
    /// Seeds per rate.
    pub seeds: u32,
    /// The Herschel–Bulkley fit; `null` when it failed (fewer than 4 rates with stress).
    pub fit: Option<HerschelBulkley>,
    /// The same numbers at the top level, as MODEL.md §10 names them.
    pub yield_stress: Option<f64>,
    /// The fit's consistency `K` (units F0 ⟨R⟩^-1 tau_d^n).
    pub consistency: Option<f64>,
    /// The fit's flow exponent `n`.
    pub exponent: Option<f64>,
    /// The rates, in increasing order.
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
/// (units F0 / ⟨R⟩), with standard errors (0 for one seed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OscillationPoint {
    /// Strain amplitude `gamma_0`.
    pub amplitude: f64,
    /// Angular frequency `omega` (units rad / tau_d).
    pub frequency: f64,
    /// Storage modulus `G'`, mean over seeds (units F0 / ⟨R⟩).
    pub storage_modulus: f64,
    /// Standard error of `G'` across seeds.
    pub storage_sem: f64,
    /// Loss modulus `G''`, mean over seeds (units F0 / ⟨R⟩).
    pub loss_modulus: f64,
    /// Standard error of `G''` across seeds.
    pub loss_sem: f64,
    /// Runs (seeds) averaged.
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
    /// Gas area fraction `phi`.
    pub phi: f64,
    /// Bubbles per foam, `N_bub`.
    pub n_bubbles: usize,
    /// `dynamics.dissipation` of the runs.
    pub dissipation: String,
    /// Angular frequency `omega` (units rad / tau_d).
    pub frequency: f64,
    /// Cycles measured per run, after the transient cycles.
    pub cycles: u32,
    /// Seeds per amplitude.
    pub seeds: u32,
    /// The amplitude where `G' = G''` (yielding), interpolated; `null` if no crossing
    /// lies inside the amplitudes run.
    pub crossing_amplitude: Option<f64>,
    /// The amplitudes, in increasing order.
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

/// One gas fraction of `foam rheology jamming` (`jamming.csv`), averaged over seeds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JammingPoint {
    /// Gas area fraction `phi`.
    pub phi: f64,
    /// `G'` of a small slow oscillation (units F0 / ⟨R⟩), 0 when unjammed.
    pub shear_modulus: f64,
    /// Standard error of the shear modulus across seeds.
    pub shear_modulus_sem: f64,
    /// Mean shear stress of the slow constant-rate run.
    pub yield_stress: f64,
    /// Standard error of the yield stress across seeds.
    pub yield_stress_sem: f64,
    /// Pressure during the oscillation (close to the packing's).
    pub pressure: f64,
    /// Contacts per interior bubble of the packing's rigid part (rattlers removed).
    pub contact_number: f64,
    /// Rattlers of the packing as a fraction of all its bubbles.
    pub rattler_fraction: f64,
    /// Oscillation runs (seeds) averaged.
    pub runs: usize,
}

impl Table for JammingPoint {
    const COLUMNS: &'static [&'static str] = &[
        "phi",
        "shear_modulus",
        "shear_modulus_sem",
        "yield_stress",
        "yield_stress_sem",
        "pressure",
        "contact_number",
        "rattler_fraction",
        "runs",
    ];
}

/// `jamming.json`: `phi_c` and `beta` from `G ~ (phi - phi_c)^beta`, and the exponent of
/// the excess contact number `Z - 4 ~ (phi - phi_c)^z_exponent` at that `phi_c` (O'Hern
/// et al. 2003: both about 0.5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Jamming {
    /// Bubbles per foam, `N_bub`.
    pub n_bubbles: usize,
    /// `dynamics.dissipation` of the runs.
    pub dissipation: String,
    /// Seeds per gas fraction.
    pub seeds: u32,
    /// Strain amplitude `gamma_0` of the oscillation that measures `G`.
    pub amplitude: f64,
    /// Its angular frequency `omega` (units rad / tau_d).
    pub frequency: f64,
    /// Shear rate of the constant-rate run that measures the yield stress (units 1/tau_d).
    pub slow_rate: f64,
    /// The jamming point `phi_c` of the fit of `G`; `null` without a fit.
    pub phi_c: Option<f64>,
    /// The exponent `beta` of `G ~ (phi - phi_c)^beta`.
    pub beta: Option<f64>,
    /// Standard error of `beta`.
    pub beta_err: Option<f64>,
    /// The exponent of `Z - 4 ~ (phi - phi_c)^z_exponent`, at the `phi_c` of `G`.
    pub z_exponent: Option<f64>,
    /// Standard error of `z_exponent`.
    pub z_exponent_err: Option<f64>,
    /// The whole fit of `G` (prefactor included), over the jammed points.
    pub g_fit: Option<CriticalFit>,
    /// The gas fractions, in increasing order.
    pub points: Vec<JammingPoint>,
}

impl Jamming {
    /// The table and the fits, for the terminal.
    pub fn table(&self) -> String {
        let mut t = format!(
            "jamming, {} bubbles, {} dissipation, {} seeds\n{:>6} {:>10} {:>10} {:>10} {:>8} {:>9}\n",
            self.n_bubbles, self.dissipation, self.seeds, "phi", "G", "sigma_y", "pressure", "Z", "rattlers"
        );
        for p in &self.points {
            let _ = writeln!(
                t,
                "{:>6} {:>10.5} {:>10.5} {:>10.5} {:>8.3} {:>9.3}",
                p.phi,
                p.shear_modulus,
                p.yield_stress,
                p.pressure,
                p.contact_number,
                p.rattler_fraction
            );
        }
        match (self.phi_c, self.beta, self.beta_err) {
            (Some(c), Some(b), Some(e)) => {
                let _ = writeln!(
                    t,
                    "G ~ (phi - phi_c)^beta: phi_c = {c:.4}, beta = {b:.3} ± {e:.3}"
                );
            }
            _ => t.push_str("G ~ (phi - phi_c)^beta: no fit (fewer than 4 jammed points)\n"),
        }
        if let (Some(a), Some(e)) = (self.z_exponent, self.z_exponent_err) {
            let _ = writeln!(t, "Z - 4 ~ (phi - phi_c)^alpha: alpha = {a:.3} ± {e:.3}");
        }
        t
    }
}

/// One applied stress of a creep sweep (`creep.csv`): averages over seeds, with standard
/// errors (0 for one seed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CreepPoint {
    /// Applied shear stress (units F0 / ⟨R⟩).
    pub stress: f64,
    /// Mean rate over the measured part, or the whole run if it stopped before (1/tau_d).
    pub rate_measured: f64,
    /// Standard error of `rate_measured` across seeds (units 1/tau_d).
    pub rate_sem: f64,
    /// The foam's mean shear stress over time in the measured part (virial, units
    /// F0 / ⟨R⟩), over the runs that reached it (NaN if none did).
    pub stress_xy_time_mean: f64,
    /// Strain reached (accumulated) and the time it took (units tau_d).
    pub strain_final: f64,
    /// Mean time at the end of the runs (units tau_d; the duration for a run that stopped).
    pub time_end: f64,
    /// Runs that reached their strain before the duration (flowing), of `runs`.
    pub flowing: usize,
    /// Runs (seeds) averaged.
    pub runs: usize,
}

impl Table for CreepPoint {
    const COLUMNS: &'static [&'static str] = &[
        "stress",
        "rate_measured",
        "rate_sem",
        "stress_xy_time_mean",
        "strain_final",
        "time_end",
        "flowing",
        "runs",
    ];
}

/// `creep.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Creep {
    /// Gas area fraction `phi`.
    pub phi: f64,
    /// Bubbles per foam, `N_bub`.
    pub n_bubbles: usize,
    /// Drag of the top plate per unit length, `shear.plate_drag` (units b / ⟨R⟩).
    pub plate_drag: f64,
    /// Longest run (units tau_d): where a foam that stopped creeping ends.
    pub duration: f64,
    /// Accumulated strain at which a flowing run ends (its first quarter the transient).
    pub strain: f64,
    /// Seeds per applied stress.
    pub seeds: u32,
    /// The largest applied stress under which no run flowed, and the smallest under which
    /// every run did (`null` when none): the static yield stress of these foams lies
    /// between them when the first is below the second (seeds may disagree).
    pub stopped_below: Option<f64>,
    /// The smallest applied stress under which every run flowed (units F0 / ⟨R⟩).
    pub flowing_above: Option<f64>,
    /// The applied stresses, in increasing order.
    pub points: Vec<CreepPoint>,
}

impl Creep {
    /// The table and the bracket of the yield stress, for the terminal.
    pub fn table(&self) -> String {
        let mut t = format!(
            "creep, phi = {}, {} bubbles, plate drag {}, duration {:e}, {} seeds\n{:>10} {:>12} {:>10} {:>10} {:>10} {:>8}\n",
            self.phi, self.n_bubbles, self.plate_drag, self.duration, self.seeds,
            "stress", "rate", "sem", "strain", "time", "flowing"
        );
        for p in &self.points {
            let _ = writeln!(
                t,
                "{:>10.3e} {:>12.3e} {:>10.2e} {:>10.4} {:>10.4e} {:>5}/{}",
                p.stress,
                p.rate_measured,
                p.rate_sem,
                p.strain_final,
                p.time_end,
                p.flowing,
                p.runs
            );
        }
        let _ = writeln!(
            t,
            "stopped at stresses up to {}, flowing from {}",
            self.stopped_below
                .map_or("none".into(), |s| format!("{s:e}")),
            self.flowing_above
                .map_or("none".into(), |s| format!("{s:e}"))
        );
        t
    }
}

/// One `(phi, rate)` of the critical-scaling collapse (`collapse.csv`), with its scaled
/// coordinates at the fitted parameters (empty without a fit).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CollapsePoint {
    /// Gas area fraction `phi`.
    pub phi: f64,
    /// Imposed shear rate `gamma_dot` (units 1/tau_d).
    pub rate: f64,
    /// Mean over seeds of each run's mean `sigma_xy` (units F0 / ⟨R⟩).
    pub stress_xy_mean: f64,
    /// Its standard error: across seeds, or the run's block error for one seed.
    pub stress_xy_sem: f64,
    /// `sigma / |phi - phi_c|^Delta`.
    pub scaled_stress: Option<f64>,
    /// `(gamma_dot / sigma) / |phi - phi_c|^beta`.
    pub scaled_fluidity: Option<f64>,
    /// Above `phi_c` (the jammed branch).
    pub above: Option<bool>,
    /// Runs (seeds) averaged.
    pub runs: usize,
}

impl Table for CollapsePoint {
    const COLUMNS: &'static [&'static str] = &[
        "phi",
        "rate",
        "stress_xy_mean",
        "stress_xy_sem",
        "scaled_stress",
        "scaled_fluidity",
        "above",
        "runs",
    ];
}

/// `collapse.json`: the fit beside Olsson & Teitel's values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CollapseResult {
    /// Bubbles per foam, `N_bub`.
    pub n_bubbles: usize,
    /// `system.boundary` of the runs (Lees–Edwards unless set otherwise).
    pub boundary: String,
    /// `dynamics.dissipation` of the runs.
    pub dissipation: String,
    /// Strain measured per run, after a transient of 0.5.
    pub strain_per_run: f64,
    /// Seeds per `(phi, rate)`.
    pub seeds: u32,
    /// `null` when no collapse was found (no curves on both sides that overlap).
    pub fit: Option<Collapse>,
    /// Olsson & Teitel, PRL 99, 178001 (2007), bidisperse disks: `phi_c`, `beta`, `Delta`.
    pub olsson_teitel: [f64; 3],
    /// Every `(phi, rate)`, sorted by `phi`, then rate.
    pub points: Vec<CollapsePoint>,
}

impl CollapseResult {
    /// The fit, for the terminal.
    pub fn table(&self) -> String {
        let mut t = format!(
            "critical scaling, {} bubbles, {} boundaries, {} dissipation, {} seeds x strain {}\n",
            self.n_bubbles, self.boundary, self.dissipation, self.seeds, self.strain_per_run
        );
        match &self.fit {
            Some(f) => {
                let _ = writeln!(
                    t,
                    "gamma_dot/sigma = |phi - phi_c|^beta f(sigma/|phi - phi_c|^Delta): phi_c = {:.4} [{:.4}, {:.4}], beta = {:.2} [{:.2}, {:.2}], Delta = {:.2} [{:.2}, {:.2}] (quality {:.3e}, {} pairs)",
                    f.phi_c, f.phi_c_range.0, f.phi_c_range.1, f.beta, f.beta_range.0, f.beta_range.1,
                    f.delta, f.delta_range.0, f.delta_range.1, f.quality, f.overlaps
                );
            }
            None => {
                t.push_str("no collapse: the curves do not overlap on both sides of any phi_c\n")
            }
        }
        let [c, b, d] = self.olsson_teitel;
        let _ = writeln!(
            t,
            "Olsson & Teitel (2007): phi_c = {c}, beta = {b}, Delta = {d}"
        );
        t
    }
}
