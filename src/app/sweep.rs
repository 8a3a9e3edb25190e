//! `foam sweep`: a base configuration times lists or ranges of any keys times seeds; every
//! point runs in its own folder (named from its parameters), in parallel on all cores or as
//! a Slurm array; finished points are skipped and killed ones resumed from their checkpoint.
//!
//! ```toml
//! dir = "sweeps/rate"          # where the point folders go
//! seeds = 3                    # seeds 1..=3, or a list [1, 5, 9]
//! [base]                       # any run configuration (defaults fill the rest)
//! shear.strain = 10.0
//! [vary]                       # dotted config keys: a list, or a range
//! "shear.rate" = { log = [1e-4, 1e-2], n = 3 }
//! "system.phi" = [1.0, 0.9]
//! "dynamics.dissipation" = ["mean-field", "local"]
//! ```
//! A range is `{ log = [a, b], n = k }` (k values evenly spaced in log) or
//! `{ lin = [a, b], n = k }`.

use crate::app::analyze::{analyze, AnalyzeOptions};
use crate::app::run::{resume, run, Silent};
use crate::io::analysis::SweepRow;
use crate::io::config::Config;
use crate::io::files::write_atomic;
use crate::io::summary;
use crate::io::tables::to_csv;
use anyhow::{bail, Context, Result};
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// One point of a sweep: its overrides (including the seed) and its folder.
#[derive(Debug, Clone, PartialEq)]
pub struct Point {
    /// `section.key=value` overrides in `[vary]` order, the seed last.
    pub overrides: Vec<String>,
    /// Folder name of the group (all values but the seed).
    pub group: String,
    pub dir: PathBuf,
}

/// A parsed sweep file.
#[derive(Debug, Clone)]
pub struct Sweep {
    pub file: PathBuf,
    pub dir: PathBuf,
    pub base: toml::Table,
    pub points: Vec<Point>,
}

fn values_of(key: &str, v: &toml::Value) -> Result<Vec<toml::Value>> {
    match v {
        toml::Value::Array(a) if !a.is_empty() => Ok(a.clone()),
        toml::Value::Table(t) => {
            let n = t
                .get("n")
                .and_then(|n| n.as_integer())
                .filter(|n| *n >= 1)
                .with_context(|| format!("vary.{key}: a range needs n >= 1"))?
                as usize;
            let (kind, ends) = if let Some(e) = t.get("log") {
                ("log", e)
            } else if let Some(e) = t.get("lin") {
                ("lin", e)
            } else {
                bail!(
                    "vary.{key}: a range is {{ log = [a, b], n = k }} or {{ lin = [a, b], n = k }}"
                )
            };
            let ends: Vec<f64> = ends
                .as_array()
                .filter(|a| a.len() == 2)
                .and_then(|a| {
                    a.iter()
                        .map(|x| x.as_float().or(x.as_integer().map(|i| i as f64)))
                        .collect()
                })
                .with_context(|| format!("vary.{key}.{kind}: expected two numbers"))?;
            let (a, b) = (ends[0], ends[1]);
            if kind == "log" && !(a > 0.0 && b > 0.0) {
                bail!("vary.{key}.log = [{a}, {b}]: both ends must be > 0");
            }
            Ok((0..n)
                .map(|k| {
                    let f = if n == 1 {
                        0.0
                    } else {
                        k as f64 / (n - 1) as f64
                    };
                    let x = if kind == "log" {
                        (a.ln() + f * (b.ln() - a.ln())).exp()
                    } else {
                        a + f * (b - a)
                    };
                    // 12 significant digits keep folder names and values tidy
                    toml::Value::Float(format!("{x:.12e}").parse().expect("float"))
                })
                .collect())
        }
        _ => bail!("vary.{key}: expected a non-empty list or a range table"),
    }
}

/// A value as it appears in a folder name.
fn label(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        toml::Value::Float(f) => format!("{f}"),
        other => other.to_string(),
    }
}

impl Sweep {
    pub fn load(file: &Path) -> Result<Sweep> {
        let text = std::fs::read_to_string(file)
            .with_context(|| format!("cannot read {}", file.display()))?;
        let mut doc: toml::Table = text
            .parse()
            .with_context(|| format!("{}: invalid TOML", file.display()))?;
        for k in doc.keys() {
            if !["dir", "seeds", "base", "vary"].contains(&k.as_str()) {
                bail!(
                    "{}: unknown key `{k}` (expected dir, seeds, base, vary)",
                    file.display()
                );
            }
        }
        let dir = PathBuf::from(doc.get("dir").and_then(|d| d.as_str()).unwrap_or("sweep"));
        let seeds: Vec<i64> = match doc.get("seeds") {
            None => vec![1],
            Some(toml::Value::Integer(n)) if *n >= 1 => (1..=*n).collect(),
            Some(toml::Value::Array(a)) if !a.is_empty() => a
                .iter()
                .map(|s| s.as_integer().filter(|s| *s >= 0))
                .collect::<Option<_>>()
                .with_context(|| {
                    format!("{}: seeds must be non-negative integers", file.display())
                })?,
            Some(v) => bail!(
                "{}: seeds = {v}: a count >= 1 or a list of seeds",
                file.display()
            ),
        };
        let base = match doc.remove("base") {
            Some(toml::Value::Table(t)) => t,
            None => toml::Table::new(),
            Some(_) => bail!("{}: [base] must be a table", file.display()),
        };
        let vary = match doc.remove("vary") {
            Some(toml::Value::Table(t)) => t,
            None => toml::Table::new(),
            Some(_) => bail!("{}: [vary] must be a table", file.display()),
        };
        // the base must be a valid configuration on its own
        Config::from_toml_str(&toml::to_string(&base)?, &[])
            .with_context(|| format!("{}: [base]", file.display()))?;
        let mut axes: Vec<(String, Vec<toml::Value>)> = Vec::new();
        for (k, v) in &vary {
            axes.push((k.clone(), values_of(k, v)?));
        }
        let short = |k: &str| k.rsplit('.').next().unwrap_or(k).to_string();
        let mut combos: Vec<Vec<(String, toml::Value)>> = vec![Vec::new()];
        for (k, vals) in &axes {
            combos = combos
                .into_iter()
                .flat_map(|c| {
                    vals.iter().map(move |v| {
                        let mut c = c.clone();
                        c.push((k.clone(), v.clone()));
                        c
                    })
                })
                .collect();
        }
        let mut points = Vec::new();
        for c in &combos {
            let group = if c.is_empty() {
                "base".to_string()
            } else {
                c.iter()
                    .map(|(k, v)| format!("{}={}", short(k), label(v)))
                    .collect::<Vec<_>>()
                    .join("_")
            };
            for s in &seeds {
                let mut overrides: Vec<String> =
                    c.iter().map(|(k, v)| format!("{k}={v}")).collect();
                overrides.push(format!("system.seed={s}"));
                points.push(Point {
                    overrides,
                    dir: dir.join(&group).join(format!("seed={s}")),
                    group: group.clone(),
                });
            }
        }
        // every point must be a valid configuration before anything runs
        for p in &points {
            p.config(&base)
                .with_context(|| format!("{}: point {}", file.display(), p.dir.display()))?;
        }
        Ok(Sweep {
            file: file.to_path_buf(),
            dir,
            base,
            points,
        })
    }

    /// The groups (points that differ only by seed) with their folders.
    pub fn groups(&self) -> Vec<(String, Vec<PathBuf>)> {
        let mut out: Vec<(String, Vec<PathBuf>)> = Vec::new();
        for p in &self.points {
            match out.iter_mut().find(|(g, _)| *g == p.group) {
                Some((_, dirs)) => dirs.push(p.dir.clone()),
                None => out.push((p.group.clone(), vec![p.dir.clone()])),
            }
        }
        out
    }
}

impl Point {
    /// The point's resolved configuration.
    pub fn config(&self, base: &toml::Table) -> Result<Config> {
        let text = toml::to_string(base)?;
        let mut cfg = Config::from_toml_str(&text, &self.overrides)?;
        cfg.output.dir = self.dir.display().to_string();
        Ok(cfg)
    }

    /// `done`, or runs (fresh, or resumed from a checkpoint; a corrupt checkpoint is set
    /// aside and the point restarted, unless `strict`). Returns what happened.
    pub fn run(&self, base: &toml::Table, strict: bool) -> Result<&'static str> {
        if summary::is_completed(&self.dir) {
            return Ok("done already");
        }
        if self.dir.join(crate::io::checkpoint::FILE).is_file() {
            let r = resume(&self.dir, strict, &mut Silent)?;
            return Ok(match r.set_aside {
                None => "resumed",
                Some(_) => "restarted (corrupt checkpoint set aside)",
            });
        }
        // a pending point's folder is the sweep's own: whatever a killed task left goes
        run(&self.config(base)?, None, &self.dir, true, &mut Silent)?;
        Ok("ran")
    }
}

/// Runs every point not finished yet, `jobs` at a time; `report` sees each finished point.
/// After SIGTERM or SIGINT ([`crate::app::interrupt`]) the running points checkpoint and
/// stop, and no other starts.
pub fn run_all(
    sweep: &Sweep,
    jobs: usize,
    strict: bool,
    report: &(dyn Fn(&Point, &Result<&'static str>) + Sync),
) -> Result<usize> {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(jobs).build()?;
    let failures = pool.install(|| {
        sweep
            .points
            .par_iter()
            .map(|p| {
                // after a signal, the points not started yet stay pending
                if crate::app::interrupt::requested() {
                    return 0;
                }
                let r = p.run(&sweep.base, strict);
                report(p, &r);
                r.is_err() as usize
            })
            .sum::<usize>()
    });
    Ok(failures)
}

/// An sbatch script running point `$SLURM_ARRAY_TASK_ID` of the sweep per array task.
pub fn slurm_script(sweep: &Sweep, foam_exe: &Path) -> Result<String> {
    let file = std::fs::canonicalize(&sweep.file)?;
    let cwd = std::env::current_dir()?;
    Ok(format!(
        "#!/bin/bash\n\
         #SBATCH --job-name=foam-sweep\n\
         #SBATCH --array=0-{last}\n\
         #SBATCH --ntasks=1\n\
         #SBATCH --cpus-per-task=1\n\
         #SBATCH --output={logs}/slurm-%A_%a.log\n\
         # generated by `foam sweep --slurm {sweep_file}`: one array task per point, the same\n\
         # folders as a local sweep; finished points are skipped, killed ones resumed.\n\
         set -euo pipefail\n\
         cd {cwd}\n\
         FOAM=\"${{FOAM:-{exe}}}\"\n\
         exec \"$FOAM\" sweep {sweep_file} --point \"${{SLURM_ARRAY_TASK_ID:?set by sbatch}}\"\n",
        last = sweep.points.len().saturating_sub(1),
        logs = sweep.dir.display(),
        sweep_file = shell_quote(&file.display().to_string()),
        cwd = shell_quote(&cwd.display().to_string()),
        exe = foam_exe.display(),
    ))
}

fn shell_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', "'\\''"))
}

/// One analysed group of a sweep.
pub struct Group {
    pub name: String,
    pub analysis_dir: PathBuf,
    pub report: crate::io::analysis::AnalysisReport,
}

/// Analyses every group with finished runs into `<dir>/analysis/<group>` and writes
/// `<dir>/analysis/sweep.csv` (one row per group).
pub fn collect(sweep: &Sweep) -> Result<Vec<Group>> {
    let root = sweep.dir.join("analysis");
    std::fs::create_dir_all(&root)?;
    let mut table = Vec::new();
    let mut groups = Vec::new();
    for (group, dirs) in sweep.groups() {
        let done: Vec<PathBuf> = dirs
            .into_iter()
            .filter(|d| summary::is_completed(d))
            .collect();
        if done.is_empty() {
            continue;
        }
        let out = root.join(&group);
        std::fs::create_dir_all(&out)?;
        let r = analyze(&done, &out, &AnalyzeOptions::default())?;
        table.push(SweepRow {
            group: group.clone(),
            runs: done.len(),
            drops_counted: r.drops_counted,
            t1_counted: r.t1_counted,
            rate_drops: r.rate_drops.mean,
            rate_drops_std: r.rate_drops.std,
            rate_t1: r.rate_t1.mean,
            rate_t1_std: r.rate_t1.std,
            e_b: r.e_b.mean,
            e_b_std: r.e_b.std,
            mean_delta_e_over_eb: r.mean_delta_e_over_eb,
            slope: r.slope_fit.as_ref().map(|f| f.slope),
            slope_err: r.slope_fit.as_ref().map(|f| f.slope_err),
        });
        groups.push(Group {
            name: group,
            analysis_dir: out,
            report: r,
        });
    }
    write_atomic(&root.join("sweep.csv"), &to_csv(&table)?)?;
    Ok(groups)
}
