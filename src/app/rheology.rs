//! `foam rheology`: measurements of the foam as a material (issue 13, MODEL.md §10).
//!
//! `flow-curve` shears the same foam at a list of rates (a sweep file in `<out>/`, run with
//! [`crate::app::sweep`], so it resumes, skips finished points and can go to a cluster),
//! collects the mean shear stress of each rate across seeds and fits the Herschel–Bulkley
//! law `sigma = sigma_y + K gamma_dot^n` ([`fit_herschel_bulkley`]).

use crate::app::sweep::{collect, run_to_end, Sweep};
use crate::io::config::{apply_override, Config};
use crate::io::files::write_atomic;
use crate::io::rheology::{
    CollapsePoint, CollapseResult, Creep, CreepPoint, FlowCurve, FlowPoint, Jamming, JammingPoint,
    Oscillation, OscillationPoint,
};
use crate::io::run_folder;
use crate::io::summary;
use crate::io::tables::{to_csv, Table};
use crate::measure::rheology::{
    fit_collapse, fit_critical_power_law, fit_herschel_bulkley, scaled,
};
use crate::measure::stats::Spread;
use crate::model::contacts::{pairs_within, rigid_coordination, NeighbourList};
use crate::pictures::plot::{
    save, CollapsePlot, CreepPlot, Figure, FlowCurvePlot, JammingPlot, ModuliPlot,
};
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use std::path::{Path, PathBuf};

/// The subcommands of `foam rheology`.
#[derive(Subcommand)]
pub enum RheologyCommand {
    /// Shear stress against shear rate at one gas fraction, with a Herschel–Bulkley fit:
    /// `<out>/flow_curve.{csv,json,png,svg}`.
    FlowCurve(FlowCurveArgs),
    /// Storage and loss moduli against strain amplitude at one frequency, and the
    /// amplitude where G' = G'' (yielding): `<out>/oscillation.{csv,json,png,svg}`.
    Oscillation(OscillationArgs),
    /// Shear modulus, yield stress, pressure and contact number against gas fraction, and
    /// the jamming point phi_c with the exponent of G ~ (phi - phi_c)^beta:
    /// `<out>/jamming.{csv,json,png,svg}`.
    Jamming(JammingArgs),
    /// Stress-controlled shear at a list of applied stresses: strain against time (creep
    /// that stops below the yield stress, flow above it), the mean rate of each, and the
    /// stresses that bracket the yield stress: `<out>/creep.{csv,json,png,svg}`.
    Creep(CreepArgs),
    /// Flow curves at gas fractions around the jamming point (Lees–Edwards by default) and
    /// their critical-scaling collapse in the style of Olsson & Teitel (PRL 99, 178001
    /// (2007)): phi_c and the exponents beta and Delta, `<out>/collapse.{csv,json,png,svg}`.
    Collapse(CollapseArgs),
}

/// What every `foam rheology` command takes besides its own parameters.
#[derive(Args, Clone, Debug)]
pub struct RunsArgs {
    /// Any other run key, e.g. `--set dynamics.dissipation=local` (not those the command
    /// sets itself).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Runs at once (default: all cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Output folder: the sweep files, their runs, the table, the fit and the figure.
    #[arg(long)]
    pub out: PathBuf,
}

/// The options of `foam rheology jamming`: per gas fraction a small slow oscillation for
/// `G`, a slow constant-rate run for the yield stress.
#[derive(Args, Clone, Debug)]
pub struct JammingArgs {
    /// Gas area fractions.
    #[arg(long, value_delimiter = ',', default_values_t = vec![0.82, 0.83, 0.835, 0.84, 0.85, 0.86, 0.88, 0.9, 0.95, 1.0])]
    pub phis: Vec<f64>,
    /// Bubbles per foam.
    #[arg(long, default_value_t = 144)]
    pub n_bubbles: usize,
    /// Seeds per gas fraction.
    #[arg(long, default_value_t = 2)]
    pub seeds: u32,
    /// Strain amplitude of the oscillation that measures G (small: linear response).
    #[arg(long, default_value_t = 1e-3)]
    pub amplitude: f64,
    /// Its angular frequency (units rad / tau_d; low: G' is the static modulus).
    #[arg(long, default_value_t = 1e-3)]
    pub frequency: f64,
    /// Shear rate of the run that measures the yield stress (its mean stress: the
    /// flow curve's low-rate end).
    #[arg(long, default_value_t = 1e-5)]
    pub slow_rate: f64,
    /// Strain of that run, after a transient of 0.5.
    #[arg(long, default_value_t = 2.0)]
    pub slow_strain: f64,
    /// The options every `foam rheology` command takes.
    #[command(flatten)]
    pub runs: RunsArgs,
}

/// The options of `foam rheology oscillation`: one oscillatory run per amplitude and seed.
#[derive(Args, Clone, Debug)]
pub struct OscillationArgs {
    /// Strain amplitudes gamma_0, at least 2.
    #[arg(long, value_delimiter = ',', default_values_t = vec![1e-3, 3e-3, 0.01, 0.03, 0.1, 0.3])]
    pub amplitudes: Vec<f64>,
    /// Angular frequency omega (units rad / tau_d).
    #[arg(long, default_value_t = 1e-3)]
    pub frequency: f64,
    /// Gas area fraction.
    #[arg(long, default_value_t = 1.0)]
    pub phi: f64,
    /// Bubbles per foam.
    #[arg(long, default_value_t = 144)]
    pub n_bubbles: usize,
    /// Cycles measured per run, after `--transient-cycles`.
    #[arg(long, default_value_t = 3)]
    pub cycles: u32,
    /// Cycles discarded first.
    #[arg(long, default_value_t = 1)]
    pub transient_cycles: u32,
    /// Seeds per amplitude.
    #[arg(long, default_value_t = 2)]
    pub seeds: u32,
    /// The options every `foam rheology` command takes.
    #[command(flatten)]
    pub runs: RunsArgs,
}

/// The options of `foam rheology creep`: one stress-controlled run per stress and seed.
#[derive(Args, Clone, Debug)]
pub struct CreepArgs {
    /// Applied shear stresses (units F0 / ⟨R⟩), each > 0.
    #[arg(long, value_delimiter = ',', default_values_t = vec![2e-3, 4e-3, 6e-3, 8e-3, 1.2e-2, 2e-2])]
    pub stresses: Vec<f64>,
    /// Gas area fraction.
    #[arg(long, default_value_t = 1.0)]
    pub phi: f64,
    /// Bubbles per foam.
    #[arg(long, default_value_t = 144)]
    pub n_bubbles: usize,
    /// Longest run (units tau_d): a foam that has stopped creeping ends here.
    #[arg(long, default_value_t = 1e5)]
    pub duration: f64,
    /// Strain at which a flowing run ends (accumulated; the rate is measured after the
    /// first quarter of it).
    #[arg(long, default_value_t = 2.0)]
    pub strain: f64,
    /// Seeds per stress.
    #[arg(long, default_value_t = 2)]
    pub seeds: u32,
    /// The options every `foam rheology` command takes.
    #[command(flatten)]
    pub runs: RunsArgs,
}

/// The options of `foam rheology flow-curve`: one constant-rate run per rate and seed.
#[derive(Args, Clone, Debug)]
pub struct FlowCurveArgs {
    /// Gas area fraction.
    #[arg(long, default_value_t = 1.0)]
    pub phi: f64,
    /// Shear rates (units 1/tau_d), at least 4.
    #[arg(long, value_delimiter = ',', default_values_t = vec![1e-5, 3e-5, 1e-4, 3e-4, 1e-3, 3e-3, 1e-2, 3e-2, 1e-1])]
    pub rates: Vec<f64>,
    /// Bubbles per foam.
    #[arg(long, default_value_t = 144)]
    pub n_bubbles: usize,
    /// Strain measured per run (after `shear.transient`).
    #[arg(long, default_value_t = 10.0)]
    pub strain: f64,
    /// Seeds per rate.
    #[arg(long, default_value_t = 3)]
    pub seeds: u32,
    /// The options every `foam rheology` command takes.
    #[command(flatten)]
    pub runs: RunsArgs,
}

/// Runs (or resumes) the flow-curve sweep into `args.runs.out`, then writes the table, the fit
/// and the figure. Returns the result, also printed by the CLI.
pub fn flow_curve(args: &FlowCurveArgs, log: &(dyn Fn(&str) + Sync)) -> Result<FlowCurve> {
    let rates = positive_sorted(&args.rates, "--rates", "a shear rate")?;
    if rates.len() < 4 {
        bail!(
            "--rates: {} distinct rates; a Herschel–Bulkley fit (3 parameters) needs at least 4",
            rates.len()
        );
    }
    refuse_own_keys(
        &args.runs.sets,
        "flow-curve",
        &["shear.rate", "shear.protocol", "system.phi"],
    )?;
    let (base, cfg) = base_config(
        [
            format!("system.n_bubbles={}", args.n_bubbles),
            format!("system.phi={:?}", args.phi),
            format!("shear.strain={:?}", args.strain),
        ],
        &args.runs.sets,
    )?;
    let file = args.runs.out.join("flow_curve.toml");
    let vary = [(
        "shear.rate",
        toml::Value::Array(rates.iter().map(|&r| toml::Value::Float(r)).collect()),
    )];
    let sweep = run_sweeps(
        &args.runs.out,
        &[(file, base, &vary[..])],
        args.seeds,
        args.runs.jobs,
        log,
    )?
    .pop()
    .context("one sweep")?;
    let points = flow_points(&sweep)?;
    let fit = fit_herschel_bulkley(
        &points
            .iter()
            .map(|p| (p.rate, p.stress_xy_mean, p.stress_xy_sem))
            .collect::<Vec<_>>(),
    );
    let curve = FlowCurve {
        phi: args.phi,
        n_bubbles: args.n_bubbles,
        dissipation: cfg.dynamics.dissipation.to_string(),
        strain_per_run: args.strain,
        seeds: args.seeds,
        yield_stress: fit.map(|f| f.yield_stress),
        consistency: fit.map(|f| f.consistency),
        exponent: fit.map(|f| f.exponent),
        fit,
        points,
    };
    write_result(
        &args.runs.out,
        "flow_curve",
        &curve.points,
        &curve,
        &FlowCurvePlot {
            title: format!(
                "flow curve: φ = {}, {} bubbles, {} dissipation",
                curve.phi, curve.n_bubbles, curve.dissipation
            ),
            points: curve
                .points
                .iter()
                .map(|p| (p.rate, p.stress_xy_mean, p.stress_xy_sem))
                .collect(),
            fit: curve.fit,
        },
    )?;
    Ok(curve)
}

/// The mean stress of each group of a sweep of `(phi, rate)` across its seeds, sorted by
/// `phi`, then rate.
fn flow_points(sweep: &Sweep) -> Result<Vec<FlowPoint>> {
    let mut points = Vec::new();
    for g in collect(sweep)?.groups {
        let a = &g.report;
        let (Some(sxy), Some(p)) = (&a.stress_xy, &a.pressure) else {
            bail!("{}: runs without stress statistics", g.name);
        };
        let sem = match (sxy.std_error, a.runs.as_slice()) {
            (Some(e), _) => e,
            (None, [one]) => summary::read(Path::new(&one.run))?
                .stress_xy_sem
                .unwrap_or(0.0),
            _ => 0.0,
        };
        points.push(FlowPoint {
            phi: a.phi,
            rate: a.rate,
            stress_xy_mean: sxy.mean.unwrap_or(f64::NAN),
            stress_xy_sem: sem,
            pressure_mean: p.mean.unwrap_or(f64::NAN),
            runs: a.runs.len(),
        });
    }
    points.sort_by(|a, b| a.phi.total_cmp(&b.phi).then(a.rate.total_cmp(&b.rate)));
    Ok(points)
}

/// The options of `foam rheology collapse`: one constant-rate run per gas fraction, rate and
/// seed.
#[derive(Args, Clone, Debug)]
pub struct CollapseArgs {
    /// Gas area fractions, on both sides of the jamming point.
    #[arg(long, value_delimiter = ',', default_values_t = vec![0.8, 0.82, 0.83, 0.84, 0.85, 0.86, 0.88])]
    pub phis: Vec<f64>,
    /// Shear rates (units 1/tau_d).
    #[arg(long, value_delimiter = ',', default_values_t = vec![1e-5, 3e-5, 1e-4, 3e-4, 1e-3, 3e-3])]
    pub rates: Vec<f64>,
    /// Bubbles per foam.
    #[arg(long, default_value_t = 256)]
    pub n_bubbles: usize,
    /// Strain measured per run (after a transient of 0.5).
    #[arg(long, default_value_t = 2.0)]
    pub strain: f64,
    /// Seeds per point.
    #[arg(long, default_value_t = 2)]
    pub seeds: u32,
    /// The options every `foam rheology` command takes.
    #[command(flatten)]
    pub runs: RunsArgs,
}

/// Runs (or resumes) flow curves at every `phi` into `args.runs.out` (Lees–Edwards
/// boundaries unless `--set system.boundary=plates`: the bulk foam), then fits the
/// Olsson–Teitel collapse ([`fit_collapse`]) and writes `collapse.{csv,json,png,svg}`.
pub fn collapse(args: &CollapseArgs, log: &(dyn Fn(&str) + Sync)) -> Result<CollapseResult> {
    let phis = positive_sorted(&args.phis, "--phis", "a gas fraction")?;
    let rates = positive_sorted(&args.rates, "--rates", "a shear rate")?;
    if phis.len() < 3 || rates.len() < 2 {
        bail!(
            "--phis: {} and --rates: {} distinct values; a collapse needs at least 3 gas fractions and 2 rates",
            phis.len(),
            rates.len()
        );
    }
    refuse_own_keys(
        &args.runs.sets,
        "collapse",
        &[
            "shear.rate",
            "shear.protocol",
            "system.phi",
            "shear.strain",
            "shear.transient",
        ],
    )?;
    let (base, cfg) = base_config(
        [
            format!("system.n_bubbles={}", args.n_bubbles),
            "system.boundary=\"lees-edwards\"".to_string(),
            format!("shear.strain={:?}", args.strain),
            "shear.transient=0.5".to_string(),
        ],
        &args.runs.sets,
    )?;
    let floats = |v: &[f64]| toml::Value::Array(v.iter().map(|&x| toml::Value::Float(x)).collect());
    let vary = [
        ("system.phi", floats(&phis)),
        ("shear.rate", floats(&rates)),
    ];
    let sweep = run_sweeps(
        &args.runs.out,
        &[(args.runs.out.join("collapse.toml"), base, &vary[..])],
        args.seeds,
        args.runs.jobs,
        log,
    )?
    .pop()
    .context("one sweep")?;
    let flow = flow_points(&sweep)?;
    let curves: Vec<(f64, Vec<(f64, f64)>)> = phis
        .iter()
        .map(|&phi| {
            let pts = flow.iter().filter(|p| p.phi == phi);
            (phi, pts.map(|p| (p.rate, p.stress_xy_mean)).collect())
        })
        .collect();
    let fit = fit_collapse(&curves);
    let points = flow
        .iter()
        .map(|p| {
            let at = fit.filter(|_| p.stress_xy_mean > 0.0).map(|f| {
                (
                    f,
                    scaled((p.phi, p.rate, p.stress_xy_mean), f.phi_c, f.beta, f.delta),
                )
            });
            CollapsePoint {
                phi: p.phi,
                rate: p.rate,
                stress_xy_mean: p.stress_xy_mean,
                stress_xy_sem: p.stress_xy_sem,
                scaled_stress: at.map(|(_, s)| s.0.exp()),
                scaled_fluidity: at.map(|(_, s)| s.1.exp()),
                above: at.map(|(f, _)| p.phi > f.phi_c),
                runs: p.runs,
            }
        })
        .collect();
    let result = CollapseResult {
        n_bubbles: args.n_bubbles,
        boundary: cfg.system.boundary.to_string(),
        dissipation: cfg.dynamics.dissipation.to_string(),
        strain_per_run: args.strain,
        seeds: args.seeds,
        fit,
        olsson_teitel: [0.8415, 1.65, 1.2],
        points,
    };
    write_result(
        &args.runs.out,
        "collapse",
        &result.points,
        &result,
        &CollapsePlot {
            title: format!(
                "critical scaling: {} bubbles, {} boundaries, {} dissipation",
                result.n_bubbles, result.boundary, result.dissipation
            ),
            points: result.points.clone(),
            fit,
        },
    )?;
    Ok(result)
}

/// Runs (or resumes) one oscillatory run per amplitude and seed into `args.runs.out`, then
/// writes the moduli against amplitude, the crossing `G' = G''` and the figure.
pub fn oscillation(args: &OscillationArgs, log: &(dyn Fn(&str) + Sync)) -> Result<Oscillation> {
    let amps = positive_sorted(&args.amplitudes, "--amplitudes", "a strain amplitude")?;
    if args.cycles == 0 {
        bail!("--cycles 0: must be >= 1");
    }
    refuse_own_keys(
        &args.runs.sets,
        "oscillation",
        &[
            "shear.protocol",
            "shear.amplitude",
            "shear.frequency",
            "shear.strain",
            "shear.transient",
            "system.phi",
        ],
    )?;
    // the strains count accumulated strain: 4 gamma_0 per cycle
    let mut sweeps = Vec::new();
    let mut cfg = None;
    for &a in &amps {
        let (base, c) = base_config(
            [
                format!("system.n_bubbles={}", args.n_bubbles),
                format!("system.phi={:?}", args.phi),
                "shear.protocol=\"oscillatory\"".to_string(),
                format!("shear.amplitude={a:?}"),
                format!("shear.frequency={:?}", args.frequency),
                format!("shear.strain={:?}", 4.0 * a * args.cycles as f64),
                format!(
                    "shear.transient={:?}",
                    4.0 * a * args.transient_cycles as f64
                ),
            ],
            &args.runs.sets,
        )?;
        cfg = Some(c);
        sweeps.push((
            args.runs.out.join(format!("amplitude={a:e}.toml")),
            base,
            &[][..],
        ));
    }
    let cfg = cfg.context("--amplitudes: none given")?;
    let done = run_sweeps(&args.runs.out, &sweeps, args.seeds, args.runs.jobs, log)?;
    let mut points = Vec::new();
    for (sweep, &a) in done.iter().zip(&amps) {
        let mut g1 = Vec::new();
        let mut g2 = Vec::new();
        for p in &sweep.points {
            let s = summary::read(&p.dir)?;
            let (Some(x), Some(y)) = (s.storage_modulus, s.loss_modulus) else {
                bail!(
                    "{}: no moduli (no complete cycle measured)",
                    p.dir.display()
                );
            };
            g1.push(x);
            g2.push(y);
        }
        let (s1, s2) = (Spread::of(&g1), Spread::of(&g2));
        points.push(OscillationPoint {
            amplitude: a,
            frequency: args.frequency,
            storage_modulus: s1.mean.unwrap_or(f64::NAN),
            storage_sem: s1.std_error.unwrap_or(0.0),
            loss_modulus: s2.mean.unwrap_or(f64::NAN),
            loss_sem: s2.std_error.unwrap_or(0.0),
            runs: g1.len(),
        });
    }
    let result = Oscillation {
        phi: args.phi,
        n_bubbles: args.n_bubbles,
        dissipation: cfg.dynamics.dissipation.to_string(),
        frequency: args.frequency,
        cycles: args.cycles,
        seeds: args.seeds,
        crossing_amplitude: crossing(&points),
        points,
    };
    write_result(
        &args.runs.out,
        "oscillation",
        &result.points,
        &result,
        &ModuliPlot {
            title: format!(
                "oscillation: φ = {}, {} bubbles, ω = {:e}, {} dissipation",
                result.phi, result.n_bubbles, result.frequency, result.dissipation
            ),
            points: result
                .points
                .iter()
                .map(|p| {
                    (
                        p.amplitude,
                        [
                            (p.storage_modulus, p.storage_sem),
                            (p.loss_modulus, p.loss_sem),
                        ],
                    )
                })
                .collect(),
            crossing: result.crossing_amplitude,
        },
    )?;
    Ok(result)
}

/// Runs (or resumes) the creep sweep into `args.runs.out`: one stress-controlled run per
/// stress and seed, then the table, the bracket of the yield stress and the figure.
pub fn creep(args: &CreepArgs, log: &(dyn Fn(&str) + Sync)) -> Result<Creep> {
    let stresses = positive_sorted(&args.stresses, "--stresses", "an applied stress")?;
    for (name, v) in [("--duration", args.duration), ("--strain", args.strain)] {
        if !(v.is_finite() && v > 0.0) {
            bail!("{name} {v}: must be finite and > 0");
        }
    }
    refuse_own_keys(
        &args.runs.sets,
        "creep",
        &[
            "shear.protocol",
            "shear.stress",
            "shear.duration",
            "shear.strain",
            "shear.transient",
            "system.phi",
            "system.n_bubbles",
        ],
    )?;
    let mut sweeps = Vec::new();
    let mut cfg = None;
    for &stress in &stresses {
        let (base, c) = base_config(
            [
                format!("system.n_bubbles={}", args.n_bubbles),
                format!("system.phi={:?}", args.phi),
                "shear.protocol=\"stress\"".to_string(),
                format!("shear.stress={stress:?}"),
                format!("shear.duration={:?}", args.duration),
                format!("shear.strain={:?}", 0.75 * args.strain),
                format!("shear.transient={:?}", 0.25 * args.strain),
            ],
            &args.runs.sets,
        )?;
        cfg = Some(c);
        sweeps.push((
            args.runs.out.join(format!("stress={stress:e}.toml")),
            base,
            &[][..],
        ));
    }
    let cfg = cfg.context("--stresses: none given")?;
    let done = run_sweeps(&args.runs.out, &sweeps, args.seeds, args.runs.jobs, log)?;
    let mut points = Vec::new();
    let mut curves = Vec::new();
    for (sweep, &stress) in done.iter().zip(&stresses) {
        let (mut rates, mut strains, mut times, mut flowing) = (vec![], vec![], vec![], 0);
        let mut stresses_in_time = Vec::new();
        for p in &sweep.points {
            let s = summary::read(&p.dir)?;
            let (Some(rate), Some(time), Some(strain)) =
                (s.rate_measured, s.time_end, s.strain_end)
            else {
                bail!("{}: not a stress-controlled run", p.dir.display());
            };
            rates.push(rate);
            stresses_in_time.extend(s.stress_xy_time_mean);
            times.push(time);
            flowing += usize::from(time < args.duration);
            strains.push(strain);
        }
        let first = sweep.points.first().context("a sweep without runs")?;
        // the output grid is in strain: the end of a run that stopped is off it
        let mut curve = strain_history(&first.dir)?;
        curve.push((times[0], strains[0]));
        curves.push((stress, curve));
        let (r, g, t) = (Spread::of(&rates), Spread::of(&strains), Spread::of(&times));
        points.push(CreepPoint {
            stress,
            rate_measured: r.mean.unwrap_or(f64::NAN),
            rate_sem: r.std_error.unwrap_or(0.0),
            stress_xy_time_mean: Spread::of(&stresses_in_time).mean.unwrap_or(f64::NAN),
            strain_final: g.mean.unwrap_or(f64::NAN),
            time_end: t.mean.unwrap_or(f64::NAN),
            flowing,
            runs: rates.len(),
        });
    }
    let result = Creep {
        phi: args.phi,
        n_bubbles: args.n_bubbles,
        plate_drag: match &cfg.shear.spec {
            crate::protocol::Spec::Stress(s) => s.plate_drag,
            _ => f64::NAN,
        },
        duration: args.duration,
        strain: args.strain,
        seeds: args.seeds,
        stopped_below: points
            .iter()
            .rev()
            .find(|p| p.flowing == 0)
            .map(|p| p.stress),
        flowing_above: points
            .iter()
            .find(|p| p.flowing == p.runs)
            .map(|p| p.stress),
        points,
    };
    write_result(
        &args.runs.out,
        "creep",
        &result.points,
        &result,
        &CreepPlot {
            title: format!(
                "creep: φ = {}, {} bubbles, plate drag {}",
                result.phi, result.n_bubbles, result.plate_drag
            ),
            curves,
        },
    )?;
    Ok(result)
}

/// `(t, strain)` from a run's `timeseries.csv`.
fn strain_history(dir: &Path) -> Result<Vec<(f64, f64)>> {
    let path = dir.join(run_folder::TIMESERIES);
    let mut reader =
        csv::Reader::from_path(&path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut out = Vec::new();
    for row in reader.records() {
        let row = row.with_context(|| format!("{}", path.display()))?;
        let num = |k: usize| -> Result<f64> {
            row.get(k)
                .and_then(|x| x.parse().ok())
                .with_context(|| format!("{}: column {k} of a row is not a number", path.display()))
        };
        out.push((num(0)?, num(1)?));
    }
    Ok(out)
}

/// The first amplitude where `G''` overtakes `G'`, interpolated linearly in
/// `ln gamma_0` on `ln (G'/G'')` between the two amplitudes that bracket it.
fn crossing(points: &[OscillationPoint]) -> Option<f64> {
    let r = |p: &OscillationPoint| (p.storage_modulus / p.loss_modulus).ln();
    points.windows(2).find_map(|w| {
        let (a, b) = (r(&w[0]), r(&w[1]));
        (a.is_finite() && b.is_finite() && a > 0.0 && b <= 0.0).then(|| {
            let (x0, x1) = (w[0].amplitude.ln(), w[1].amplitude.ln());
            (x0 + (x1 - x0) * a / (a - b)).exp()
        })
    })
}

/// Runs (or resumes), per gas fraction, a small slow oscillation (the shear modulus
/// `G = G'`, the pressure, the packing's contact number) and a slow constant-rate run (the
/// yield stress as its mean stress), then fits the jamming point.
pub fn jamming(args: &JammingArgs, log: &(dyn Fn(&str) + Sync)) -> Result<Jamming> {
    let mut phis = args.phis.clone();
    phis.sort_by(f64::total_cmp);
    phis.dedup();
    if phis.is_empty() {
        bail!("--phis: none given");
    }
    refuse_own_keys(
        &args.runs.sets,
        "jamming",
        &[
            "shear.protocol",
            "shear.amplitude",
            "shear.frequency",
            "shear.rate",
            "shear.strain",
            "shear.transient",
            "system.phi",
        ],
    )?;
    let (a, w) = (args.amplitude, args.frequency);
    let mut specs = Vec::new();
    let mut cfg = None;
    for &phi in &phis {
        let common = [
            format!("system.n_bubbles={}", args.n_bubbles),
            format!("system.phi={phi:?}"),
        ];
        let (modulus, c) = base_config(
            common.iter().cloned().chain([
                "shear.protocol=\"oscillatory\"".to_string(),
                format!("shear.amplitude={a:?}"),
                format!("shear.frequency={w:?}"),
                format!("shear.transient={:?}", 4.0 * a),
                format!("shear.strain={:?}", 8.0 * a),
            ]),
            &args.runs.sets,
        )?;
        let (slow, _) = base_config(
            common.iter().cloned().chain([
                format!("shear.rate={:?}", args.slow_rate),
                format!("shear.strain={:?}", args.slow_strain),
                "shear.transient=0.5".to_string(),
            ]),
            &args.runs.sets,
        )?;
        cfg = Some(c);
        specs.push((
            args.runs.out.join(format!("phi={phi}_modulus.toml")),
            modulus,
            &[][..],
        ));
        specs.push((
            args.runs.out.join(format!("phi={phi}_yield.toml")),
            slow,
            &[][..],
        ));
    }
    let cfg = cfg.context("--phis: none given")?;
    let done = run_sweeps(&args.runs.out, &specs, args.seeds, args.runs.jobs, log)?;
    let mut points = Vec::new();
    for (pair, &phi) in done.chunks(2).zip(&phis) {
        let (mut g, mut p, mut z, mut rattlers, mut sy) = (vec![], vec![], vec![], vec![], vec![]);
        for pt in &pair[0].points {
            let s = summary::read(&pt.dir)?;
            g.push(s.storage_modulus.unwrap_or(0.0).max(0.0));
            p.push(s.pressure_mean.unwrap_or(0.0));
            let f = crate::io::files::read_foam_csv(&pt.dir.join(run_folder::START))?;
            let mut list = NeighbourList::new(0.3, 1.0);
            list.build(&f.pos, &f.radii, &f.bx);
            let mut overlaps = Vec::new();
            pairs_within(&f.pos, &f.bx, &list, 1.0, &mut overlaps);
            let (zi, r) = rigid_coordination(&f.kinds, &overlaps);
            z.push(zi);
            rattlers.push(r as f64 / f.len() as f64);
        }
        for pt in &pair[1].points {
            sy.push(summary::read(&pt.dir)?.stress_xy_mean.unwrap_or(0.0));
        }
        let m = |v: &[f64]| Spread::of(v);
        let (gs, ss) = (m(&g), m(&sy));
        points.push(JammingPoint {
            phi,
            shear_modulus: gs.mean.unwrap_or(0.0),
            shear_modulus_sem: gs.std_error.unwrap_or(0.0),
            yield_stress: ss.mean.unwrap_or(0.0),
            yield_stress_sem: ss.std_error.unwrap_or(0.0),
            pressure: m(&p).mean.unwrap_or(0.0),
            contact_number: m(&z).mean.unwrap_or(0.0),
            rattler_fraction: m(&rattlers).mean.unwrap_or(0.0),
            runs: g.len(),
        });
    }
    // the jammed points: a pressure above 1e-3 of the densest one's (below phi_c the
    // flow's transient contacts give G and p of round-off size, which would dominate a
    // fit in logarithms)
    let p_max = points.iter().map(|p| p.pressure).fold(0.0, f64::max);
    let jammed: Vec<(f64, f64)> = points
        .iter()
        .filter(|p| p.pressure > 1e-3 * p_max && p.shear_modulus > 0.0)
        .map(|p| (p.phi, p.shear_modulus))
        .collect();
    let g_fit = fit_critical_power_law(&jammed, None);
    let z_fit = g_fit.and_then(|g| {
        let excess: Vec<(f64, f64)> = points
            .iter()
            .filter(|p| p.phi > g.phi_c && p.contact_number > 4.0)
            .map(|p| (p.phi, p.contact_number - 4.0))
            .collect();
        fit_critical_power_law(&excess, Some(g.phi_c))
    });
    let result = Jamming {
        n_bubbles: args.n_bubbles,
        dissipation: cfg.dynamics.dissipation.to_string(),
        seeds: args.seeds,
        amplitude: a,
        frequency: w,
        slow_rate: args.slow_rate,
        phi_c: g_fit.map(|f| f.phi_c),
        beta: g_fit.map(|f| f.exponent),
        beta_err: g_fit.map(|f| f.exponent_err),
        z_exponent: z_fit.map(|f| f.exponent),
        z_exponent_err: z_fit.map(|f| f.exponent_err),
        g_fit,
        points,
    };
    write_result(
        &args.runs.out,
        "jamming",
        &result.points,
        &result,
        &JammingPlot {
            title: format!(
                "jamming: {} bubbles, {} dissipation, G at γ_0 = {a:e}, ω = {w:e}",
                result.n_bubbles, result.dissipation
            ),
            points: result.points.clone(),
            fit: result.g_fit,
        },
    )?;
    Ok(result)
}

/// A command's results in `out`: the table `<stem>.csv`, the whole result `<stem>.json` and
/// the figure `<stem>.{png,svg}`.
fn write_result<R: Table>(
    out: &Path,
    stem: &str,
    rows: &[R],
    result: &impl serde::Serialize,
    figure: &impl Figure,
) -> Result<()> {
    write_atomic(&out.join(format!("{stem}.csv")), &to_csv(rows)?)?;
    write_atomic(
        &out.join(format!("{stem}.json")),
        (serde_json::to_string_pretty(result)? + "\n").as_bytes(),
    )?;
    save(figure, &out.join(stem))?;
    Ok(())
}

/// The values of option `option`, sorted and without repeats, each `what` (finite, > 0).
fn positive_sorted(values: &[f64], option: &str, what: &str) -> Result<Vec<f64>> {
    if let Some(v) = values.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
        bail!("{option}: {v} is not {what} (each must be finite and > 0)");
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    v.dedup();
    Ok(v)
}

/// Refuses `--set` keys that `command` sets itself.
fn refuse_own_keys(sets: &[String], command: &str, own: &[&str]) -> Result<()> {
    for s in sets {
        let key = s.split_once('=').map_or(s.as_str(), |(k, _)| k).trim();
        if own.contains(&key) {
            bail!("--set {s}: {command} sets {key} itself (see its options in --help)");
        }
    }
    Ok(())
}

/// The base of a command's sweeps: its own keys, no trajectory, then the user's `--set`
/// keys; validated as a run configuration, so a bad key or value fails here, named,
/// before anything runs.
fn base_config(
    own: impl IntoIterator<Item = String>,
    sets: &[String],
) -> Result<(toml::Table, Config)> {
    let mut base = toml::Table::new();
    let own: Vec<String> = own.into_iter().collect();
    for item in own
        .iter()
        .map(String::as_str)
        .chain(["output.trajectory_interval=0.0"])
        .chain(sets.iter().map(String::as_str))
    {
        apply_override(&mut base, item).map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    let cfg =
        Config::from_toml_str(&toml::to_string(&base)?, &[]).map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok((base, cfg))
}

/// One sweep file of a command: its path, base configuration and varied keys.
type SweepSpec<'a> = (PathBuf, toml::Table, &'a [(&'a str, toml::Value)]);

/// Writes each `(file, base, vary)` as a sweep file with its runs in `<file stem>/`
/// beside it, and runs them all (finished points are skipped, killed ones resumed).
fn run_sweeps(
    out: &Path,
    sweeps: &[SweepSpec],
    seeds: u32,
    jobs: Option<usize>,
    log: &(dyn Fn(&str) + Sync),
) -> Result<Vec<Sweep>> {
    if seeds == 0 {
        bail!("--seeds 0: must be >= 1");
    }
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let jobs = jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    let mut done = Vec::new();
    for (file, base, vary) in sweeps {
        let mut doc = toml::Table::new();
        let dir = file.with_extension("");
        doc.insert("dir".into(), toml::Value::String(dir.display().to_string()));
        doc.insert("seeds".into(), toml::Value::Integer(seeds.into()));
        doc.insert("base".into(), toml::Value::Table(base.clone()));
        let vary: toml::Table = vary
            .iter()
            .map(|(k, v)| (k.to_string(), v.clone()))
            .collect();
        doc.insert("vary".into(), toml::Value::Table(vary));
        write_atomic(file, toml::to_string(&doc)?.as_bytes())?;
        let sweep = Sweep::load(file)?;
        run_to_end(&sweep, jobs, out, log)?;
        done.push(sweep);
    }
    Ok(done)
}
