//! `foam run`: one simulation written to a run folder (MODEL.md §9), with checkpoints and exact
//! resume. On a failure mid-run the files written so far stay, with `summary.json` saying
//! `failed` and why, and `final.csv` the last accepted state.

//!
//! This module assembles: the simulation from the configuration, and its outputs, each
//! in its own file: the streamed tables and trajectory ([`crate::simulation::outputs`]),
//! the progress report (`progress.rs`), the checkpoints and the stop on a signal
//! (`checkpoints.rs`), and the end-of-run tables (`tables.rs`); then `summary.json`.

mod checkpoints;
mod progress;
mod tables;

pub use progress::{Progress, Silent};

use crate::app::interrupt::{self, Interrupted, Stopped};
use crate::io::checkpoint;
use crate::io::config::Config;
use crate::io::files::{foam_csv, read_foam_csv, write_atomic};
use crate::io::run_folder::{self, Holds, RunLock};
use crate::io::summary::{self, Status, Summary};
use crate::io::tables::Table;
use crate::measure::stats::event_rate;
use crate::model::{packing, Foam, Kind};
use crate::protocol::{ProtocolError, Spec};
use crate::simulation::outputs::{aqs_row, timeseries_row, CsvOutput, Trajectory};
use crate::simulation::{Error, Output, Saved, Simulation, StepView, Trigger};
use anyhow::{anyhow, bail, Context, Result};
use checkpoints::Checkpoints;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;
use std::path::PathBuf;
use std::time::Instant;

/// What a run folder's checkpoint holds besides the simulation.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct Checkpoint {
    /// The run's resolved configuration (must equal its `config.toml`).
    config: String,
    info: RunInfo,
    simulation: Saved,
}

/// Facts about the run that are not part of the simulation state.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub(crate) struct RunInfo {
    /// Gas fraction reported in the summary.
    phi: f64,
    equilibration_iterations: u64,
    /// Wall time spent before the checkpoint.
    wall_seconds: f64,
}

/// Runs `cfg` into `out_dir`: from `start` if given (no equilibration, kinds as given),
/// else from a new packing. A folder that holds a run is refused unless `force`.
pub fn run(
    cfg: &Config,
    start: Option<Foam>,
    out_dir: &Path,
    force: bool,
    progress: Box<dyn Progress>,
) -> Result<Summary> {
    let clock = Instant::now();
    let n = start.as_ref().map_or(cfg.system.n_bubbles, Foam::len);
    crate::simulation::memory::check_fits(n, cfg)?;
    crate::simulation::memory::check_output_and_time(n, cfg, force)?;
    let _lock = RunLock::acquire(out_dir)?;
    run_folder::prepare_fresh(out_dir, force)?;
    let begin = start.map_or(Begin::Pack, Begin::Given);
    fresh(cfg, begin, out_dir, &clock, progress)
}

/// Where a fresh run's foam comes from.
enum Begin {
    /// A new packing of the configuration.
    Pack,
    /// The configuration's packing, made already, with its equilibration iterations.
    Packed(Foam, u64),
    /// A given configuration (no equilibration; the gas fraction of its box).
    Given(Foam),
}

/// A new run in `out_dir` (locked, and emptied of any old run's files).
fn fresh(
    cfg: &Config,
    begin: Begin,
    out_dir: &Path,
    clock: &Instant,
    mut progress: Box<dyn Progress>,
) -> Result<Summary> {
    write_atomic(&out_dir.join(run_folder::CONFIG), cfg.to_toml().as_bytes())?;
    let given = matches!(begin, Begin::Given(_));
    let (foam, eq_iterations) = match begin {
        Begin::Given(f) => (f, 0),
        Begin::Packed(f, iterations) => (f, iterations),
        Begin::Pack => {
            let (f, eq) = packing::generate(&cfg.packing_spec(), &mut |it, e, fm| {
                progress.packing(it, e, fm)
            })
            .map_err(|e| {
                if interrupt::requested() {
                    anyhow!(Interrupted {
                        dir: out_dir.to_path_buf(),
                        at: Stopped::InsideStep(None),
                    })
                } else {
                    anyhow!(e)
                }
            })?;
            (f, eq.iterations)
        }
    };
    write_atomic(&out_dir.join(run_folder::START), &foam_csv(&foam)?)?;
    let info = RunInfo {
        // a given configuration has the fraction of its box; a new packing the configured one
        phi: if given {
            foam.bx.phi(&foam.radii)
        } else {
            cfg.system.phi
        },
        equilibration_iterations: eq_iterations,
        wall_seconds: 0.0,
    };
    let mut sim = Simulation::new(&foam, cfg)?;
    add_outputs(&mut sim, cfg, out_dir, &foam, None)?;
    let result = shear(&mut sim, cfg, out_dir, info, clock, progress);
    finish(sim, cfg, out_dir, foam, info, clock, result)
}

/// What [`resume`] did.
#[derive(Debug, Clone)]
pub struct Resumed {
    /// The finished run's summary.
    pub summary: Summary,
    /// Where a corrupt checkpoint was set aside (the run then restarted from its start).
    pub set_aside: Option<PathBuf>,
}

/// Continues the run in `out_dir` from its `checkpoint.json`: same config, same start,
/// outputs bit-identical to a run that was never interrupted.
///
/// A checkpoint that does not read or does not fit the run (truncated, corrupted, foreign,
/// or outputs shorter than it saw) is moved to `corrupt/K/checkpoint.json` with the reason
/// in `corrupt/K/reason.txt`, a warning is given, and the run restarts from its start (to
/// the same files as a run never interrupted); with `strict` it is an error instead. A
/// checkpoint of another configuration than `config.toml` is always an error.
pub fn resume(out_dir: &Path, strict: bool, mut progress: Box<dyn Progress>) -> Result<Resumed> {
    let clock = Instant::now();
    if !out_dir.join(checkpoint::FILE).is_file() {
        bail!(
            "{}: no {} to resume from ({})",
            out_dir.display(),
            checkpoint::FILE,
            match run_folder::inspect(out_dir) {
                Holds::Completed => "the run has finished",
                Holds::Nothing | Holds::Foreign(_) => "no run here",
                _ => "the run stopped before its first checkpoint; start it again with --force",
            }
        );
    }
    let _lock = RunLock::acquire(out_dir)?;
    let cfg = Config::load(Some(&out_dir.join(run_folder::CONFIG)), &[])?;
    let foam = read_foam_csv(&out_dir.join(run_folder::START))?;
    let path = out_dir.join(checkpoint::FILE);
    let restored = match checkpoint::read::<Checkpoint>(&path) {
        Ok(c) if c.config != cfg.to_toml() => bail!(
            "{}: the checkpoint belongs to another configuration than {}",
            path.display(),
            out_dir.join(run_folder::CONFIG).display()
        ),
        Ok(c) => restore(c, &cfg, out_dir, &foam).with_context(|| format!("{}", path.display())),
        Err(e) => Err(e),
    };
    match restored {
        Ok((mut sim, info)) => {
            let result = shear(&mut sim, &cfg, out_dir, info, &clock, progress);
            let summary = finish(sim, &cfg, out_dir, foam, info, &clock, result)?;
            Ok(Resumed {
                summary,
                set_aside: None,
            })
        }
        Err(e) if strict => Err(e.context("--strict-checkpoint: not restarting the run")),
        Err(e) => {
            let aside = set_aside(out_dir, &e)?;
            progress.warn(&format!(
                "{e:#}; the checkpoint is moved to {} and the run restarts from its start",
                aside.display()
            ));
            // the start is the configuration's packing if that makes start.csv again
            let begin = if foam.len() == cfg.system.n_bubbles {
                let (packed, eq) = packing::generate(&cfg.packing_spec(), &mut |it, e, fm| {
                    progress.packing(it, e, fm)
                })?;
                if foam_csv(&packed)? == std::fs::read(out_dir.join(run_folder::START))? {
                    Begin::Packed(packed, eq.iterations)
                } else {
                    Begin::Given(foam)
                }
            } else {
                Begin::Given(foam)
            };
            run_folder::prepare_fresh(out_dir, true)?;
            let summary = fresh(&cfg, begin, out_dir, &clock, progress)?;
            Ok(Resumed {
                summary,
                set_aside: Some(aside),
            })
        }
    }
}

/// The simulation and outputs a checkpoint saved, continued from it.
fn restore(
    c: Checkpoint,
    cfg: &Config,
    out_dir: &Path,
    foam: &Foam,
) -> Result<(Simulation, RunInfo)> {
    let mut sim = Simulation::restore(foam, cfg, c.simulation)?;
    let saved = sim.saved_outputs()?;
    add_outputs(&mut sim, cfg, out_dir, foam, Some(&saved))?;
    Ok((sim, c.info))
}

/// Moves the checkpoint of `dir` to `dir/corrupt/K/` (the first free `K`) beside a
/// `reason.txt`; returns that folder.
fn set_aside(dir: &Path, reason: &anyhow::Error) -> Result<PathBuf> {
    let root = dir.join("corrupt");
    let aside = (1..)
        .map(|k| root.join(k.to_string()))
        .find(|p| !p.exists())
        .expect("a free name");
    std::fs::create_dir_all(&aside)
        .with_context(|| format!("cannot create {}", aside.display()))?;
    write_atomic(
        &aside.join("reason.txt"),
        format!("{reason:#}\n").as_bytes(),
    )?;
    std::fs::rename(dir.join(checkpoint::FILE), aside.join(checkpoint::FILE))
        .with_context(|| format!("cannot move the checkpoint to {}", aside.display()))?;
    Ok(aside)
}

/// The run folder's outputs: `timeseries.csv`, `trajectory.gsd` (if wanted), `aqs.csv`
/// (quasistatic runs), continued from their `saved` states after a resume; and the
/// end-of-run tables.
fn add_outputs(
    sim: &mut Simulation,
    cfg: &Config,
    dir: &Path,
    foam: &Foam,
    saved: Option<&BTreeMap<String, serde_json::Value>>,
) -> Result<()> {
    let state = |name: &str| -> Result<Option<&serde_json::Value>> {
        match saved {
            None => Ok(None),
            Some(m) => m
                .get(name)
                .map(Some)
                .with_context(|| format!("the checkpoint has no state for {name}")),
        }
    };
    fn table<R: Table + Send + 'static>(
        name: &'static str,
        path: PathBuf,
        trigger: Trigger,
        row: fn(&StepView) -> Option<R>,
        saved: Option<&serde_json::Value>,
    ) -> Result<Box<dyn Output>> {
        Ok(Box::new(match saved {
            None => CsvOutput::create(name, &path, trigger, row)?,
            Some(s) => CsvOutput::resume(name, &path, trigger, row, s)?,
        }))
    }
    sim.add_output(table(
        "timeseries",
        dir.join(run_folder::TIMESERIES),
        Trigger::Every(cfg.output.interval),
        timeseries_row,
        state("timeseries")?,
    )?);
    if cfg.shear.spec.get().relaxes() {
        sim.add_output(table(
            "aqs",
            dir.join(run_folder::AQS),
            Trigger::EveryStep,
            aqs_row,
            state("aqs")?,
        )?);
    }
    if cfg.output.trajectory_interval > 0.0 {
        let path = dir.join(run_folder::TRAJECTORY);
        let interval = cfg.output.trajectory_interval;
        let t = match state(Trajectory::NAME)? {
            None => Trajectory::create(&path, interval, &foam.radii, &foam.kinds)?,
            Some(s) => Trajectory::resume(&path, interval, &foam.radii, &foam.kinds, s)?,
        };
        sim.add_output(Box::new(t));
    }
    sim.add_output(Box::new(tables::EndTables::new(dir.to_path_buf())));
    Ok(())
}

/// Shears to the end, reporting progress and writing a checkpoint every
/// `output.checkpoint_interval` of strain, and one at the first accepted step after a
/// signal (then stops with [`Interrupted`]).
fn shear(
    sim: &mut Simulation,
    cfg: &Config,
    out_dir: &Path,
    info: RunInfo,
    clock: &Instant,
    progress: Box<dyn Progress>,
) -> Result<()> {
    let total = cfg.shear.transient + cfg.shear.strain;
    sim.add_output(Box::new(progress::Reports::new(progress, total)));
    let every = cfg.output.checkpoint_interval;
    // a stress-controlled foam may stop straining: it also ends at its duration, and
    // checkpoints every hundredth of it
    let duration = match &cfg.shear.spec {
        Spec::Stress(s) => Some(s.duration),
        _ => None,
    };
    let trigger = match (every > 0.0, duration) {
        (true, Some(d)) => Trigger::StrainOrTime {
            strain: every,
            time: d / 100.0,
        },
        (true, None) => Trigger::Every(every),
        // no grid: only a signal makes one
        (false, _) => Trigger::AtEnd,
    };
    let end_time = duration.unwrap_or(f64::INFINITY);
    // a fresh run has no checkpoint until its first; a resumed one starts at its own
    let last = out_dir
        .join(checkpoint::FILE)
        .is_file()
        .then_some(sim.state.strain);
    let (checkpoints, hook) = Checkpoints::new(
        out_dir.to_path_buf(),
        trigger,
        cfg.to_toml(),
        (info, *clock),
        (total, end_time),
        last,
    );
    sim.add_output(Box::new(hook));
    sim.add_output(Box::new(checkpoints));
    sim.run_until(total).map_err(|e| match e {
        Error::Protocol(ProtocolError::Interrupted { .. }) => Interrupted {
            dir: out_dir.to_path_buf(),
            at: Stopped::InsideStep(sim.output::<Checkpoints>().and_then(|c| c.last)),
        }
        .into(),
        Error::Output(e) => e,
        e => e.into(),
    })
}

/// Ends the run (its outputs write the end-of-run tables) and writes `summary.json`;
/// returns the summary, or the run's error after writing.
fn finish(
    mut sim: Simulation,
    cfg: &Config,
    dir: &Path,
    start: Foam,
    info: RunInfo,
    clock: &Instant,
    result: Result<()>,
) -> Result<Summary> {
    let finished = sim.finish();
    let result = result.and(finished.map_err(anyhow::Error::from));
    let n = start.len();
    let counters = sim.counters();
    let e_b = sim.e_b();
    let strain_measured = (sim.state.strain - cfg.shear.transient).max(0.0);
    let drops = sim.measurements.drops.drops();
    let t1s = sim.measurements.t1.events();
    let drops_counted = drops.iter().filter(|d| d.counted).count();
    let t1_counted = t1s.iter().filter(|e| e.counted).count();
    let rate = |count: usize| {
        if strain_measured > 0.0 {
            event_rate(count, n, strain_measured)
        } else {
            0.0
        }
    };
    let mut summary = Summary {
        version: env!("CARGO_PKG_VERSION").into(),
        n_bubbles: n,
        n_interior: start.count(Kind::Interior),
        n_bottom: start.count(Kind::Bottom),
        n_top: start.count(Kind::Top),
        phi: info.phi,
        rate: cfg.shear.imposed_rate(),
        dissipation: cfg.dynamics.dissipation,
        drag_ramp: cfg.dynamics.drag_ramp,
        seed: cfg.system.seed,
        lx: start.bx.lx,
        ly: start.bx.ly,
        protocol: cfg.shear.protocol(),
        boundary: cfg.system.boundary,
        method: cfg.integrator.method,
        proximity: cfg.proximity(),
        equilibration_iterations: info.equilibration_iterations,
        neighbour_list_builds: sim.model.nlist.builds(),
        strain_measured,
        e_b,
        steps_accepted: counters.accepted,
        steps_rejected: counters.rejected,
        rhs_evaluations: counters.rhs_evaluations,
        drops_total: drops.len(),
        drops_counted,
        t1_total: t1s.len(),
        t1_counted,
        rate_drops: rate(drops_counted),
        rate_t1: rate(t1_counted),
        ..Summary::default()
    };
    let fin = sim.foam();
    summary.e_b_plates = Some(
        crate::model::forces::same_plate_energy(&fin.pos, &fin.radii, &fin.kinds, &fin.bx)
            / n as f64,
    );
    let m = &sim.measurements;
    summary.stress_xy_mean = m.stress_xy.mean();
    summary.stress_xy_sem = m.stress_xy.sem();
    summary.pressure_mean = m.pressure.mean();
    summary.pressure_sem = m.pressure.sem();
    if let Spec::Oscillatory(o) = &cfg.shear.spec {
        summary.amplitude = Some(o.amplitude);
        summary.frequency = Some(o.frequency);
        if let Some((g1, g2, n)) = m.moduli.as_ref().and_then(|m| m.moduli()) {
            summary.storage_modulus = Some(g1);
            summary.loss_modulus = Some(g2);
            summary.cycles_measured = Some(n);
        }
    }
    if let Spec::Stress(s) = &cfg.shear.spec {
        summary.stress_applied = Some(s.stress);
        summary.plate_drag = Some(s.plate_drag);
        summary.time_end = Some(sim.state.t);
        summary.strain_end = Some(sim.state.strain);
        summary.stress_xy_time_mean = m.stress_xy_in_time.as_ref().and_then(|s| s.mean());
        // over the measured part, or the whole run when that is empty
        let [t0, g0] = m
            .measured_since
            .filter(|s| s[0] < sim.state.t)
            .unwrap_or([0.0, 0.0]);
        if sim.state.t > t0 {
            summary.rate_measured = Some((sim.state.strain - g0) / (sim.state.t - t0));
        }
    }
    let events = sim.measurements.rearrangements.events();
    summary.events_total = events.len();
    summary.events_counted = events.iter().filter(|e| e.counted).count();
    summary.rate_events = rate(summary.events_counted);
    if strain_measured > 0.0 {
        let inside: f64 = drops.iter().map(|d| d.duration()).sum();
        summary.fraction_in_drops = (inside / strain_measured).min(1.0);
    }
    summary.turnover = sim
        .measurements
        .turnover
        .as_ref()
        .map(|t| t.table())
        .unwrap_or_default();
    summary.wall_seconds = info.wall_seconds + clock.elapsed().as_secs_f64();
    summary.peak_memory_bytes = crate::simulation::memory::peak_resident().unwrap_or(0);
    match &result {
        Ok(()) => {
            summary.status = Status::Completed;
            // a finished run has nothing to resume
            std::fs::remove_file(dir.join(checkpoint::FILE)).ok();
        }
        Err(e) if e.is::<Interrupted>() => {
            // the checkpoint stays: `--resume` continues from it
            summary.status = Status::Interrupted;
            summary.error = Some(format!("{e:#}"));
        }
        Err(e) => {
            summary.status = Status::Failed;
            summary.error = Some(format!("{e:#}"));
        }
    }
    summary::write(dir, &summary)?;
    result.map(|_| summary)
}
