//! One run (SPEC 5): packing, shear at constant rate, observers on every accepted step,
//! checkpoints, and the files of the run folder (SPEC 9).

use crate::checkpoint::{self, Checkpoint};
use crate::config::Config;
use crate::dynamics::Model;
use crate::events::{drops_csv, t1_csv};
use crate::geometry::Kind;
use crate::integrator::{Integrator, Settings};
use crate::observers::{EnergyAverage, Events, Observer, StepView, TimeSeries};
use crate::output::{foam_csv, read_foam_csv, write_atomic, Summary};
use crate::packing::{self, Foam};
use crate::stats::event_rate;
use crate::trajectory::Trajectory;
use anyhow::{anyhow, bail, Context, Result};
use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Where a run reports how far it got (a progress bar in the CLI).
pub trait Progress {
    fn packing(&mut self, _iteration: u64, _energy: f64, _max_force: f64) {}
    fn shear(&mut self, _strain: f64, _total: f64) {}
}

/// Reports nothing.
pub struct Silent;
impl Progress for Silent {}

/// An observer that does nothing.
pub struct NoObserver;
impl Observer for NoObserver {
    fn observe(&mut self, _: &StepView) -> Result<()> {
        Ok(())
    }
}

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
    // a fresh run leaves no stale checkpoint for a later --resume to pick up
    std::fs::remove_file(out_dir.join(checkpoint::FILE)).ok();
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
    let ts =
        File::create(out_dir.join("timeseries.csv")).context("cannot create timeseries.csv")?;
    let trajectory = if cfg.output.trajectory_interval > 0.0 {
        Some(Trajectory::create(
            &out_dir.join("trajectory.gsd"),
            cfg.output.trajectory_interval,
            &foam.radii,
            &foam.kinds,
        )?)
    } else {
        None
    };
    let mut model = Model::from_config(&foam, cfg);
    let y = foam.pos.clone();
    let integ = Integrator::new(settings(cfg), &mut model, &y);
    let s = Shearing {
        cfg: cfg.clone(),
        out_dir: out_dir.to_path_buf(),
        // a given configuration has the fraction of its box; a new packing the configured one
        phi: if given {
            foam.bx.phi(&foam.radii)
        } else {
            cfg.system.phi
        },
        events: Events::new(
            foam.len(),
            cfg.shear.transient,
            cfg.proximity(),
            cfg.analysis.t1_max_duration,
        ),
        foam,
        model,
        y,
        t: 0.0,
        strain: 0.0,
        next_out: 1,
        next_checkpoint: cfg.output.checkpoint_interval,
        series: TimeSeries::new(BufWriter::new(ts))?,
        trajectory,
        energy: EnergyAverage::new(cfg.shear.transient),
        eq_iterations,
        wall_before: 0.0,
        clock,
    };
    match integ {
        Ok(it) => s.shear(it, true, progress, extra),
        Err(e) => s.finish(None, Err(anyhow!("cannot start the integration: {e}"))),
    }
}

/// Continues the run in `out_dir` from its `checkpoint.json`: same config, same start,
/// outputs bit-identical to a run that was never interrupted.
pub fn resume(out_dir: &Path, progress: &mut dyn Progress) -> Result<Summary> {
    let clock = Instant::now();
    let cfg = Config::load(Some(&out_dir.join("config.toml")), &[])?;
    let foam = read_foam_csv(&out_dir.join("start.csv"))?;
    let c = checkpoint::read(&out_dir.join(checkpoint::FILE))?;
    if c.config != cfg.to_toml() {
        bail!(
            "{}: the checkpoint belongs to another configuration than {}",
            out_dir.join(checkpoint::FILE).display(),
            out_dir.join("config.toml").display()
        );
    }
    if c.n_bubbles != foam.len() || c.positions.len() != foam.len() {
        bail!(
            "checkpoint has {} bubbles, start.csv {}",
            c.n_bubbles,
            foam.len()
        );
    }
    let ts_path = out_dir.join("timeseries.csv");
    let mut ts = OpenOptions::new()
        .write(true)
        .open(&ts_path)
        .with_context(|| format!("cannot open {}", ts_path.display()))?;
    if ts.metadata()?.len() < c.timeseries_bytes {
        bail!("{} is shorter than at the checkpoint", ts_path.display());
    }
    ts.set_len(c.timeseries_bytes)?;
    ts.seek(SeekFrom::End(0))?;
    let trajectory = match c.trajectory {
        Some(state) => Some(Trajectory::resume(
            &out_dir.join("trajectory.gsd"),
            cfg.output.trajectory_interval,
            &foam.radii,
            &foam.kinds,
            state,
        )?),
        None => None,
    };
    let mut model = Model::from_config(&foam, &cfg);
    model
        .nlist
        .restore(&c.nlist_reference, &foam.radii, &foam.bx, c.nlist_builds);
    model
        .dissipation_mut()
        .restore_carried_state(c.dissipation_state);
    let mut integ = Integrator::new(settings(&cfg), &mut model, &c.positions)?;
    integ.restore(c.integrator);
    let s = Shearing {
        phi: c.phi,
        events: Events::restore(c.drops, c.t1, cfg.proximity()),
        cfg,
        out_dir: out_dir.to_path_buf(),
        foam,
        model,
        y: c.positions,
        t: c.t,
        strain: c.strain,
        next_out: c.next_out,
        next_checkpoint: c.next_checkpoint,
        series: TimeSeries::append(BufWriter::new(ts)),
        trajectory,
        energy: c.energy,
        eq_iterations: c.equilibration_iterations,
        wall_before: c.wall_seconds,
        clock,
    };
    s.shear(integ, false, progress, &mut NoObserver)
}

fn settings(cfg: &Config) -> Settings {
    Settings {
        tol: cfg.integrator.tol,
        h_init: cfg.integrator.h_init,
        h_min: cfg.integrator.h_min,
        h_max: cfg.integrator.h_max,
        max_steps: cfg.integrator.max_steps,
    }
}

/// A run between its start (or checkpoint) and its end: the state and the observers.
struct Shearing {
    cfg: Config,
    out_dir: PathBuf,
    phi: f64,
    foam: Foam,
    model: Model,
    y: Vec<[f64; 2]>,
    t: f64,
    strain: f64,
    next_out: u64,
    next_checkpoint: f64,
    series: TimeSeries<BufWriter<File>>,
    trajectory: Option<Trajectory>,
    energy: EnergyAverage,
    events: Events,
    eq_iterations: u64,
    wall_before: f64,
    clock: Instant,
}

impl Shearing {
    fn notify(&mut self, h: f64, on_output: bool, extra: &mut dyn Observer) -> Result<()> {
        let view = StepView {
            t: self.t,
            strain: self.strain,
            h,
            on_output,
            pos: &self.y,
            model: &self.model,
        };
        self.series.observe(&view)?;
        self.energy.observe(&view)?;
        if let Some(tr) = self.trajectory.as_mut() {
            tr.observe(&view)?;
        }
        extra.observe(&view)?;
        self.events.observe(&view)
    }

    /// Shears to the end; `fresh` observes the initial state first.
    fn shear(
        mut self,
        mut it: Integrator,
        fresh: bool,
        progress: &mut dyn Progress,
        extra: &mut dyn Observer,
    ) -> Result<Summary> {
        let result = self.advance(&mut it, fresh, progress, extra);
        self.finish(Some(&it), result)
    }

    fn advance(
        &mut self,
        it: &mut Integrator,
        fresh: bool,
        progress: &mut dyn Progress,
        extra: &mut dyn Observer,
    ) -> Result<()> {
        let rate = self.cfg.shear.rate;
        let transient = self.cfg.shear.transient;
        let total = transient + self.cfg.shear.strain;
        let interval = self.cfg.output.interval;
        if fresh {
            self.notify(0.0, true, extra)?;
        }
        while self.strain < total {
            // steps land exactly on the output grid, the transient and the end
            let s_out = (self.next_out as f64 * interval).min(total);
            let s_target = if self.strain < transient {
                s_out.min(transient)
            } else {
                s_out
            };
            let t_target = s_target / rate;
            let cap = t_target - self.t;
            let strain = self.strain;
            let h = it
                .step(&mut self.model, &mut self.t, &mut self.y, cap)
                .map_err(|e| anyhow!("integration failed at strain {strain:.6}: {e}"))?;
            let landed = h == cap;
            let on_output = landed && s_target == s_out;
            if landed {
                self.t = t_target;
                self.strain = s_target;
            } else {
                self.strain = rate * self.t;
            }
            if on_output {
                self.next_out += 1;
                progress.shear(self.strain, total);
            }
            self.notify(h, on_output, extra)?;
            let every = self.cfg.output.checkpoint_interval;
            if on_output
                && every > 0.0
                && self.strain >= self.next_checkpoint
                && self.strain < total
            {
                while self.next_checkpoint <= self.strain {
                    self.next_checkpoint += every;
                }
                self.checkpoint(it)?;
            }
        }
        Ok(())
    }

    fn checkpoint(&mut self, it: &Integrator) -> Result<()> {
        self.series.flush()?;
        let c = Checkpoint {
            config: self.cfg.to_toml(),
            n_bubbles: self.foam.len(),
            phi: self.phi,
            t: self.t,
            strain: self.strain,
            next_out: self.next_out,
            next_checkpoint: self.next_checkpoint,
            positions: self.y.clone(),
            integrator: it.state(),
            nlist_reference: self.model.nlist.reference().to_vec(),
            nlist_builds: self.model.nlist.builds(),
            dissipation_state: self.model.dissipation().carried_state(),
            energy: self.energy.clone(),
            drops: self.events.drops.clone(),
            t1: self.events.t1.clone(),
            timeseries_bytes: std::fs::metadata(self.out_dir.join("timeseries.csv"))?.len(),
            trajectory: self.trajectory.as_ref().map(Trajectory::state),
            equilibration_iterations: self.eq_iterations,
            wall_seconds: self.wall_before + self.clock.elapsed().as_secs_f64(),
        };
        checkpoint::write(&self.out_dir.join(checkpoint::FILE), &c)
    }

    /// Writes the remaining files; returns the summary, or the run's error after writing.
    fn finish(mut self, it: Option<&Integrator>, result: Result<()>) -> Result<Summary> {
        self.series.flush()?;
        let cfg = &self.cfg;
        let foam = &self.foam;
        let n = foam.len();
        let mut summary = Summary {
            version: env!("CARGO_PKG_VERSION").into(),
            n_bubbles: n,
            n_interior: foam.kinds.iter().filter(|k| **k == Kind::Interior).count(),
            n_bottom: foam.kinds.iter().filter(|k| **k == Kind::Bottom).count(),
            n_top: foam.kinds.iter().filter(|k| **k == Kind::Top).count(),
            phi: self.phi,
            rate: cfg.shear.rate,
            dissipation: cfg.dynamics.dissipation.to_string(),
            drag_ramp: cfg.dynamics.drag_ramp,
            seed: cfg.system.seed,
            lx: foam.bx.lx,
            ly: foam.bx.ly,
            proximity: cfg.proximity(),
            equilibration_iterations: self.eq_iterations,
            neighbour_list_builds: self.model.nlist.builds(),
            strain_measured: (self.strain - cfg.shear.transient).max(0.0),
            e_b: self.energy.mean().map_or(0.0, |e| e / n as f64),
            ..Summary::default()
        };
        if let Some(it) = it {
            summary.steps_accepted = it.counters.accepted;
            summary.steps_rejected = it.counters.rejected;
            summary.rhs_evaluations = it.counters.rhs_evaluations;
        }
        let drops = self.events.drops.finish();
        let t1s = self.events.t1.finish();
        summary.drops_total = drops.len();
        summary.drops_counted = drops.iter().filter(|d| d.counted).count();
        summary.t1_total = t1s.len();
        summary.t1_counted = t1s.iter().filter(|e| e.counted).count();
        if summary.strain_measured > 0.0 {
            summary.rate_drops = event_rate(summary.drops_counted, n, summary.strain_measured);
            summary.rate_t1 = event_rate(summary.t1_counted, n, summary.strain_measured);
        }
        let dir = &self.out_dir;
        write_atomic(
            &dir.join("drops.csv"),
            drops_csv(&drops, summary.e_b).as_bytes(),
        )?;
        write_atomic(&dir.join("t1.csv"), t1_csv(&t1s).as_bytes())?;
        let final_foam = Foam {
            pos: self.y,
            ..self.foam
        };
        write_atomic(&dir.join("final.csv"), foam_csv(&final_foam).as_bytes())?;
        summary.wall_seconds = self.wall_before + self.clock.elapsed().as_secs_f64();
        match &result {
            Ok(()) => {
                summary.status = "completed".into();
                // a finished run has nothing to resume
                std::fs::remove_file(dir.join(checkpoint::FILE)).ok();
            }
            Err(e) => {
                summary.status = "failed".into();
                summary.error = Some(format!("{e:#}"));
            }
        }
        write_atomic(
            &dir.join("summary.json"),
            serde_json::to_string_pretty(&summary)?.as_bytes(),
        )?;
        result.map(|_| summary)
    }
}
