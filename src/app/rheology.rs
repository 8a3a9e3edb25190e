//! `foam rheology`: measurements of the foam as a material (issue 13, SPEC 10).
//!
//! `flow-curve` shears the same foam at a list of rates (a sweep file in `<out>/`, run with
//! [`crate::app::sweep`], so it resumes, skips finished points and can go to a cluster),
//! collects the mean shear stress of each rate across seeds and fits the Herschel–Bulkley
//! law `sigma = sigma_y + K gamma_dot^n` ([`fit_herschel_bulkley`]).

use crate::app::sweep::{collect, run_all, Sweep};
use crate::io::config::{apply_override, Config};
use crate::io::files::write_atomic;
use crate::io::rheology::{FlowCurve, FlowPoint};
use crate::io::summary;
use crate::io::tables::to_csv;
use crate::measure::rheology::fit_herschel_bulkley;
use crate::pictures::plot::{save, FlowCurvePlot};
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use std::path::{Path, PathBuf};

#[derive(Subcommand)]
pub enum RheologyCommand {
    /// Shear stress against shear rate at one gas fraction, with a Herschel–Bulkley fit:
    /// `<out>/flow_curve.{csv,json,png,svg}`.
    FlowCurve(FlowCurveArgs),
}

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
    /// Any other run key, e.g. `--set dynamics.dissipation=local` (not shear.rate).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Runs at once (default: all cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Output folder: the sweep file, its runs, the table, the fit and the figure.
    #[arg(long)]
    pub out: PathBuf,
}

/// Runs (or resumes) the flow-curve sweep into `args.out`, then writes the table, the fit
/// and the figure. Returns the result, also printed by the CLI.
pub fn flow_curve(args: &FlowCurveArgs, log: &(dyn Fn(&str) + Sync)) -> Result<FlowCurve> {
    let mut rates = args.rates.clone();
    if let Some(r) = rates.iter().find(|r| !(r.is_finite() && **r > 0.0)) {
        bail!("--rates: {r} is not a shear rate (each must be finite and > 0)");
    }
    rates.sort_by(f64::total_cmp);
    rates.dedup();
    if rates.len() < 4 {
        bail!(
            "--rates: {} distinct rates; a Herschel–Bulkley fit (3 parameters) needs at least 4",
            rates.len()
        );
    }
    if args.seeds == 0 {
        bail!("--seeds 0: must be >= 1");
    }
    for s in &args.sets {
        let key = s.split_once('=').map_or(s.as_str(), |(k, _)| k).trim();
        if key == "shear.rate" || key == "shear.protocol" || key == "system.phi" {
            bail!(
                "--set {s}: flow-curve sets {key} itself (use --rates and --phi; the protocol is \"rate\")"
            );
        }
    }
    let mut base = toml::Table::new();
    for item in [
        format!("system.n_bubbles={}", args.n_bubbles),
        format!("system.phi={:?}", args.phi),
        format!("shear.strain={:?}", args.strain),
        "output.trajectory_interval=0.0".into(),
    ]
    .iter()
    .chain(&args.sets)
    {
        apply_override(&mut base, item).map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    // a bad key or value fails here, named, before anything runs
    let cfg =
        Config::from_toml_str(&toml::to_string(&base)?, &[]).map_err(|e| anyhow::anyhow!("{e}"))?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let mut doc = toml::Table::new();
    doc.insert(
        "dir".into(),
        toml::Value::String(args.out.join("runs").display().to_string()),
    );
    doc.insert("seeds".into(), toml::Value::Integer(args.seeds.into()));
    doc.insert("base".into(), toml::Value::Table(base));
    let mut vary = toml::Table::new();
    vary.insert(
        "shear.rate".into(),
        toml::Value::Array(rates.iter().map(|&r| toml::Value::Float(r)).collect()),
    );
    doc.insert("vary".into(), toml::Value::Table(vary));
    let file = args.out.join("flow_curve.toml");
    write_atomic(&file, toml::to_string(&doc)?.as_bytes())?;
    let sweep = Sweep::load(&file)?;
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    let report = |p: &crate::app::sweep::Point, r: &Result<&'static str>| match r {
        Ok(what) => log(&format!("{}: {what}", p.dir.display())),
        Err(e) => log(&format!("{}: FAILED: {e:#}", p.dir.display())),
    };
    let failures = run_all(&sweep, jobs, false, &report)?;
    if crate::app::interrupt::requested() {
        return Err(crate::app::interrupt::Interrupted {
            dir: args.out.clone(),
            strain: None,
        }
        .into());
    }
    if failures > 0 {
        bail!("{failures} runs of {} failed", file.display());
    }
    let mut points = Vec::new();
    for g in collect(&sweep)?.groups {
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
    points.sort_by(|a, b| a.rate.total_cmp(&b.rate));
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
    write_atomic(&args.out.join("flow_curve.csv"), &to_csv(&curve.points)?)?;
    write_atomic(
        &args.out.join("flow_curve.json"),
        (serde_json::to_string_pretty(&curve)? + "\n").as_bytes(),
    )?;
    save(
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
        &args.out.join("flow_curve"),
    )?;
    Ok(curve)
}
