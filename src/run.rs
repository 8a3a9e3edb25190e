//! One run (SPEC 5): packing, shear at constant rate, observers on every accepted step,
//! and the files of the run folder (SPEC 9).

use crate::config::Config;
use crate::dynamics::Model;
use crate::events::{drops_csv, t1_csv};
use crate::geometry::Kind;
use crate::integrator::{Integrator, Settings};
use crate::observers::{EnergyAverage, Events, Observer, StepView, TimeSeries};
use crate::output::{foam_csv, write_atomic, Summary};
use crate::packing::{self, Foam};
use crate::stats::event_rate;
use crate::trajectory::Trajectory;
use anyhow::{anyhow, Context, Result};
use std::io::BufWriter;
use std::path::Path;
use std::time::Instant;

/// Where a run reports how far it got (a progress bar in the CLI).
pub trait Progress {
    fn packing(&mut self, _iteration: u64, _energy: f64, _max_force: f64) {}
    fn shear(&mut self, _strain: f64, _total: f64) {}
}

/// Reports nothing.
pub struct Silent;
impl Progress for Silent {}

/// Runs `cfg` into `out_dir`: from `start` if given (no equilibration, kinds as given),
/// else from a new packing. On a failure mid-run the files written so far stay, with
/// `summary.json` saying `failed` and why, and `final.csv` the last accepted state.
pub fn run(
    cfg: &Config,
    start: Option<Foam>,
    out_dir: &Path,
    progress: &mut dyn Progress,
) -> Result<Summary> {
    run_observed(cfg, start, out_dir, progress, &mut NoObserver)
}

/// An observer that does nothing.
pub struct NoObserver;
impl Observer for NoObserver {
    fn observe(&mut self, _: &StepView) -> Result<()> {
        Ok(())
    }
}

/// [`run`] with one more observer on every accepted step (e.g. `foam render` capturing
/// the configurations of an event while it re-runs a simulation).
pub fn run_observed(
    cfg: &Config,
    start: Option<Foam>,
    out_dir: &Path,
    progress: &mut dyn Progress,
    extra: &mut dyn Observer,
) -> Result<Summary> {
    let clock = Instant::now();
    std::fs::create_dir_all(out_dir)
        .with_context(|| format!("cannot create {}", out_dir.display()))?;
    write_atomic(&out_dir.join("config.toml"), cfg.to_toml().as_bytes())?;
    let given = start.is_some();
    let (foam, eq_iterations) = match start {
        Some(f) => (f, 0),
        None => {
            let (f, eq) = packing::generate(cfg, &mut |it, e, fm| progress.packing(it, e, fm))
                .map_err(|e| anyhow!(e))?;
            (f, eq.iterations)
        }
    };
    write_atomic(&out_dir.join("start.csv"), foam_csv(&foam).as_bytes())?;

    let mut model = Model::from_config(&foam, cfg);
    let settings = Settings {
        tol: cfg.integrator.tol,
        h_init: cfg.integrator.h_init,
        h_min: cfg.integrator.h_min,
        h_max: cfg.integrator.h_max,
        max_steps: cfg.integrator.max_steps,
    };
    let mut y = foam.pos.clone();
    let mut summary = Summary {
        version: env!("CARGO_PKG_VERSION").into(),
        status: "running".into(),
        n_bubbles: foam.len(),
        n_interior: foam.kinds.iter().filter(|k| **k == Kind::Interior).count(),
        n_bottom: foam.kinds.iter().filter(|k| **k == Kind::Bottom).count(),
        n_top: foam.kinds.iter().filter(|k| **k == Kind::Top).count(),
        // a given configuration has the fraction of its box; a new packing the configured one
        phi: if given {
            foam.bx.phi(&foam.radii)
        } else {
            cfg.system.phi
        },
        rate: cfg.shear.rate,
        dissipation: cfg.dynamics.dissipation.to_string(),
        drag_ramp: cfg.dynamics.drag_ramp,
        seed: cfg.system.seed,
        lx: foam.bx.lx,
        ly: foam.bx.ly,
        proximity: cfg.proximity(),
        equilibration_iterations: eq_iterations,
        ..Summary::default()
    };

    let ts_file = std::fs::File::create(out_dir.join("timeseries.csv"))
        .context("cannot create timeseries.csv")?;
    let mut series = TimeSeries::new(BufWriter::new(ts_file))?;
    let mut trajectory = if cfg.output.trajectory_interval > 0.0 {
        Some(Trajectory::create(
            &out_dir.join("trajectory.gsd"),
            cfg.output.trajectory_interval,
            &foam.radii,
            &foam.kinds,
        )?)
    } else {
        None
    };
    let mut energy = EnergyAverage::new(cfg.shear.transient);
    let mut events = Events::new(
        foam.len(),
        cfg.shear.transient,
        cfg.proximity(),
        cfg.analysis.t1_max_duration,
    );
    let mut integ = None;
    let (mut t, mut strain) = (0.0, 0.0);
    let mut shear = || -> Result<()> {
        let it = integ.insert(Integrator::new(settings, &mut model, &y)?);
        let rate = cfg.shear.rate;
        let transient = cfg.shear.transient;
        let total = transient + cfg.shear.strain;
        let mut next_out = 1u64;
        let mut notify = |view: &StepView| -> Result<()> {
            series.observe(view)?;
            energy.observe(view)?;
            if let Some(tr) = trajectory.as_mut() {
                tr.observe(view)?;
            }
            extra.observe(view)?;
            events.observe(view)
        };
        notify(&StepView {
            t,
            strain,
            h: 0.0,
            on_output: true,
            pos: &y,
            model: &model,
        })?;
        while strain < total {
            // steps land exactly on the output grid, the transient and the end
            let s_out = (next_out as f64 * cfg.output.interval).min(total);
            let s_target = if strain < transient {
                s_out.min(transient)
            } else {
                s_out
            };
            let t_target = s_target / rate;
            let cap = t_target - t;
            let h = it
                .step(&mut model, &mut t, &mut y, cap)
                .map_err(|e| anyhow!("integration failed at strain {strain:.6}: {e}"))?;
            let landed = h == cap;
            let on_output = landed && s_target == s_out;
            if landed {
                t = t_target;
                strain = s_target;
            } else {
                strain = rate * t;
            }
            if on_output {
                next_out += 1;
                progress.shear(strain, total);
            }
            notify(&StepView {
                t,
                strain,
                h,
                on_output,
                pos: &y,
                model: &model,
            })?;
        }
        Ok(())
    };
    let result = shear();
    series.flush()?;
    if let Some(it) = &integ {
        summary.steps_accepted = it.counters.accepted;
        summary.steps_rejected = it.counters.rejected;
        summary.rhs_evaluations = it.counters.rhs_evaluations;
    }
    summary.neighbour_list_builds = model.nlist.builds();
    summary.strain_measured = (strain - cfg.shear.transient).max(0.0);
    let n = foam.len();
    summary.e_b = energy.mean().map_or(0.0, |e| e / n as f64);
    let drops = events.drops.finish();
    let t1s = events.t1.finish();
    summary.drops_total = drops.len();
    summary.drops_counted = drops.iter().filter(|d| d.counted).count();
    summary.t1_total = t1s.len();
    summary.t1_counted = t1s.iter().filter(|e| e.counted).count();
    if summary.strain_measured > 0.0 {
        summary.rate_drops = event_rate(summary.drops_counted, n, summary.strain_measured);
        summary.rate_t1 = event_rate(summary.t1_counted, n, summary.strain_measured);
    }
    write_atomic(
        &out_dir.join("drops.csv"),
        drops_csv(&drops, summary.e_b).as_bytes(),
    )?;
    write_atomic(&out_dir.join("t1.csv"), t1_csv(&t1s).as_bytes())?;
    let final_foam = Foam { pos: y, ..foam };
    write_atomic(&out_dir.join("final.csv"), foam_csv(&final_foam).as_bytes())?;
    summary.wall_seconds = clock.elapsed().as_secs_f64();
    match &result {
        Ok(()) => summary.status = "completed".into(),
        Err(e) => {
            summary.status = "failed".into();
            summary.error = Some(format!("{e:#}"));
        }
    }
    write_atomic(
        &out_dir.join("summary.json"),
        serde_json::to_string_pretty(&summary)?.as_bytes(),
    )?;
    result.map(|_| summary)
}
