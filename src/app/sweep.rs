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

/// The most points (run folders) one sweep file may have: a million runs, far past any
/// cluster allocation, is a typo; refusing it before the product is built keeps `--list`
/// and the Slurm scripts from allocating gigabytes.
pub const MAX_POINTS: usize = 1_000_000;

/// One point of a sweep: its overrides (including the seed) and its folder.
#[derive(Debug, Clone, PartialEq)]
pub struct Point {
    /// `section.key=value` overrides in `[vary]` order, the seed last.
    pub overrides: Vec<String>,
    /// Folder name of the group (all values but the seed).
    pub group: String,
    /// Its run folder, `<dir>/<group>/seed=<s>`.
    pub dir: PathBuf,
}

/// A parsed sweep file.
#[derive(Debug, Clone)]
pub struct Sweep {
    /// The sweep file it was read from.
    pub file: PathBuf,
    /// FNV-1a (64 bit, hex) of the file's bytes: a Slurm script records it, and each of its
    /// tasks refuses a file that changed since (`--sweep-hash`).
    pub hash: String,
    /// The folder of its points (`dir`, default `sweep`).
    pub dir: PathBuf,
    /// `[base]`: the configuration every point starts from.
    pub base: toml::Table,
    /// Every combination of the `[vary]` values times the seeds: the keys in sorted order
    /// (the first outermost), the seeds innermost.
    pub points: Vec<Point>,
}

fn values_of(key: &str, v: &toml::Value) -> Result<Vec<toml::Value>> {
    match v {
        toml::Value::Array(a) if !a.is_empty() => Ok(a.clone()),
        toml::Value::Table(t) => {
            let n = t
                .get("n")
                .and_then(|n| n.as_integer())
                .filter(|n| (1..=MAX_POINTS as i64).contains(n))
                .with_context(|| format!("vary.{key}: a range needs n in [1, {MAX_POINTS}]"))?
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

/// Whether a sweep's `[base]` sets `system.seed` (dotted or as a table), which `seeds`
/// would silently override.
fn base_sets_seed(base: &toml::Table) -> bool {
    base.contains_key("system.seed")
        || base
            .get("system")
            .and_then(|s| s.as_table())
            .is_some_and(|s| s.contains_key("seed"))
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
    /// Reads and checks a sweep file: its keys, ranges and seeds, at most [`MAX_POINTS`]
    /// points, no `system.seed` of its own, and every point a valid configuration.
    pub fn load(file: &Path) -> Result<Sweep> {
        let text = std::fs::read_to_string(file)
            .with_context(|| format!("cannot read {}", file.display()))?;
        let hash = format!("{:016x}", crate::io::checkpoint::fnv1a(text.as_bytes()));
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
        let dir = match doc.get("dir") {
            None => PathBuf::from("sweep"),
            Some(toml::Value::String(d)) if !d.is_empty() => PathBuf::from(d),
            Some(v) => bail!(
                "{}: dir = {v}: expected a folder name in quotes",
                file.display()
            ),
        };
        if doc.is_empty() {
            bail!(
                "{}: an empty sweep file (expected dir, seeds, [base] and [vary]; see `foam::app::sweep`)",
                file.display()
            );
        }
        let seeds: Vec<i64> = match doc.get("seeds") {
            None => vec![1],
            Some(toml::Value::Integer(n)) if (1..=MAX_POINTS as i64).contains(n) => {
                (1..=*n).collect()
            }
            Some(toml::Value::Array(a)) if !a.is_empty() => a
                .iter()
                .map(|s| s.as_integer().filter(|s| *s >= 0))
                .collect::<Option<_>>()
                .with_context(|| {
                    format!("{}: seeds must be non-negative integers", file.display())
                })?,
            Some(v) => bail!(
                "{}: seeds = {v}: a count in [1, {MAX_POINTS}] or a list of seeds",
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
        if vary.contains_key("system.seed") || base_sets_seed(&base) {
            bail!(
                "{}: system.seed is set by `seeds` (each point runs seeds 1..=n or the listed ones); remove it from [base] and [vary]",
                file.display()
            );
        }
        let mut axes: Vec<(String, Vec<toml::Value>)> = Vec::new();
        for (k, v) in &vary {
            axes.push((k.clone(), values_of(k, v)?));
        }
        // bound the product before building it (each point is a run folder)
        let total = axes
            .iter()
            .map(|(_, v)| v.len())
            .chain([seeds.len()])
            .try_fold(1usize, |acc, n| {
                acc.checked_mul(n).filter(|&t| t <= MAX_POINTS)
            });
        if total.is_none() {
            let sizes: Vec<String> = axes
                .iter()
                .map(|(k, v)| format!("{k}: {}", v.len()))
                .chain([format!("seeds: {}", seeds.len())])
                .collect();
            bail!(
                "{}: the sweep has more than {MAX_POINTS} points ({}); split it into several files",
                file.display(),
                sizes.join(" x ")
            );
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
            hash,
            dir,
            base,
            points,
        })
    }

    /// Refuses to go on when the file's hash is not `expected` (the file changed since the
    /// Slurm script that passes `--sweep-hash` was written).
    pub fn check_hash(&self, expected: &str) -> Result<()> {
        if self.hash != expected {
            bail!(
                "{} changed since its Slurm script was written (hash {}, the script expects \
                 {expected}): its points may have moved; write the script again with `foam \
                 sweep {} --slurm` and resubmit",
                self.file.display(),
                self.hash,
                self.file.display()
            );
        }
        Ok(())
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

    /// Refuses a folder whose finished or checkpointed run has another configuration than
    /// the point asks for now (the sweep file changed): reusing it would pool the old
    /// parameters under the new name. Keys present in only one of the two (a key added by a
    /// newer version) do not count; `output.dir` does not (folders may move).
    fn check_folder_config(&self, base: &toml::Table) -> Result<()> {
        let stored = self.dir.join(crate::io::run_folder::CONFIG);
        let has_run = summary::is_completed(&self.dir)
            || self.dir.join(crate::io::checkpoint::FILE).is_file();
        if !has_run || !stored.is_file() {
            return Ok(());
        }
        let old: toml::Table = std::fs::read_to_string(&stored)?
            .parse()
            .with_context(|| format!("{}: not TOML", stored.display()))?;
        let new: toml::Table = self.config(base)?.to_toml().parse()?;
        if let Some((key, was, now)) = first_difference(&old, &new, "") {
            bail!(
                "{}: holds a run with {key} = {was}, but the sweep now asks for {key} = {now}; \
                 restore the sweep file, or move the folder away to run the point again",
                self.dir.display()
            );
        }
        Ok(())
    }

    /// `done`, or runs (fresh, or resumed from a checkpoint; a corrupt checkpoint is set
    /// aside and the point restarted, unless `strict`). Returns what happened.
    pub fn run(&self, base: &toml::Table, strict: bool) -> Result<&'static str> {
        use crate::io::run_folder::{InUse, RunLock};
        // another sweep over the same folder may be running this point: wait for it, and
        // again if it took the lock between our look and our start
        let mut waited = RunLock::wait_until_free(&self.dir)?;
        loop {
            match self.run_once(base, strict, waited) {
                Err(e) if e.downcast_ref::<InUse>().is_some() => {
                    waited = RunLock::wait_until_free(&self.dir)? || waited;
                }
                r => return r,
            }
        }
    }

    fn run_once(&self, base: &toml::Table, strict: bool, waited: bool) -> Result<&'static str> {
        self.check_folder_config(base)?;
        if summary::is_completed(&self.dir) {
            return Ok(if waited {
                "done by another run meanwhile"
            } else {
                "done already"
            });
        }
        if self.dir.join(crate::io::checkpoint::FILE).is_file() {
            let r = resume(&self.dir, strict, Box::new(Silent))?;
            return Ok(match r.set_aside {
                None => "resumed",
                Some(_) => "restarted (corrupt checkpoint set aside)",
            });
        }
        // a pending point's folder is the sweep's own: whatever a killed task left goes
        run(&self.config(base)?, None, &self.dir, true, Box::new(Silent))?;
        Ok("ran")
    }
}

/// The first key (dotted) whose value differs between two TOML tables, among the keys
/// both have, with both values; `output.dir` excluded.
fn first_difference(
    a: &toml::Table,
    b: &toml::Table,
    prefix: &str,
) -> Option<(String, String, String)> {
    for (k, va) in a {
        let key = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        let Some(vb) = b.get(k) else { continue };
        if key == "output.dir" {
            continue;
        }
        match (va, vb) {
            (toml::Value::Table(ta), toml::Value::Table(tb)) => {
                if let Some(d) = first_difference(ta, tb, &key) {
                    return Some(d);
                }
            }
            _ if va != vb => return Some((key, va.to_string(), vb.to_string())),
            _ => {}
        }
    }
    None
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

/// [`run_all`] for the commands built on sweeps (`reproduce`, `rheology`): each finished
/// point is logged; after a signal the command ends with
/// [`crate::app::interrupt::Interrupted`] for `out`; failed points end it with an error.
pub fn run_to_end(
    sweep: &Sweep,
    jobs: usize,
    out: &Path,
    log: &(dyn Fn(&str) + Sync),
) -> Result<()> {
    let report = |p: &Point, r: &Result<&'static str>| match r {
        Ok(what) => log(&format!("{}: {what}", p.dir.display())),
        Err(e) => log(&format!("{}: FAILED: {e:#}", p.dir.display())),
    };
    let failures = run_all(sweep, jobs, false, &report)?;
    if crate::app::interrupt::requested() {
        return Err(crate::app::interrupt::Interrupted {
            dir: out.to_path_buf(),
            at: crate::app::interrupt::Stopped::Sweep,
        }
        .into());
    }
    if failures > 0 {
        bail!("{failures} runs of {} failed", sweep.file.display());
    }
    Ok(())
}

/// What one point of a sweep needs from a cluster, estimated from its size and strain.
///
/// Memory: 100 MiB fixed (binary, buffers) plus twice [`memory::estimate`] (an upper
/// estimate per bubble: about 1 KiB mean-field, 2.5 KiB local). Time: 60 s fixed plus
/// `n_bubbles * (transient + strain)` times the seconds per bubble per unit strain (the
/// law's [`Law::seconds_per_bubble_strain`] as the protocol scales it,
/// `ProtocolSpec::seconds_per_bubble_strain`), three times over, at least 10 minutes.
///
/// [`Law::seconds_per_bubble_strain`]: crate::dynamics::Law::seconds_per_bubble_strain
///
/// [`memory::estimate`]: crate::simulation::memory::estimate
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Resources {
    /// Wall time, in seconds.
    pub seconds: u64,
    /// Memory, in MiB.
    pub mib: u64,
}

impl Resources {
    /// The estimate for one run configuration.
    pub fn estimate(cfg: &Config) -> Resources {
        let n = cfg.system.n_bubbles as f64;
        let strain = cfg.shear.transient + cfg.shear.strain;
        let law = cfg.dynamics.dissipation.law().seconds_per_bubble_strain;
        let per = cfg
            .shear
            .spec
            .get()
            .seconds_per_bubble_strain(law, cfg.shear.rate);
        let seconds = (3.0 * (60.0 + per * n * strain)).max(600.0).ceil() as u64;
        let bytes =
            100 * 1024 * 1024 + 2 * crate::simulation::memory::estimate(cfg.system.n_bubbles, cfg);
        Resources {
            seconds,
            mib: bytes.div_ceil(1024 * 1024),
        }
    }

    /// The larger of two estimates in each resource.
    pub fn max(self, other: Resources) -> Resources {
        Resources {
            seconds: self.seconds.max(other.seconds),
            mib: self.mib.max(other.mib),
        }
    }

    /// The time as Slurm's `D-HH:MM:SS`.
    pub fn slurm_time(&self) -> String {
        let s = self.seconds;
        format!(
            "{}-{:02}:{:02}:{:02}",
            s / 86400,
            s / 3600 % 24,
            s / 60 % 60,
            s % 60
        )
    }
}

/// The options of `foam sweep FILE --slurm`.
#[derive(Debug, Clone)]
pub struct SlurmOptions {
    /// `--time` of every array task (default: the largest estimate of its points).
    pub time: Option<String>,
    /// `--mem` of every array task (default: the largest estimate of its points).
    pub mem: Option<String>,
    /// `#SBATCH --partition`.
    pub partition: Option<String>,
    /// `#SBATCH --account`.
    pub account: Option<String>,
    /// `#SBATCH --qos`.
    pub qos: Option<String>,
    /// Further `#SBATCH` lines (`--constraint=x`, ...).
    pub extra: Vec<String>,
    /// At most this many tasks of an array at once (`%N`).
    pub throttle: Option<usize>,
    /// Points per array script (Slurm's default `MaxArraySize` of 1001 allows 1000).
    pub array_max: usize,
    /// Tasks fail on a corrupt checkpoint instead of restarting the point.
    pub strict_checkpoint: bool,
}

impl Default for SlurmOptions {
    fn default() -> SlurmOptions {
        SlurmOptions {
            time: None,
            mem: None,
            partition: None,
            account: None,
            qos: None,
            extra: Vec::new(),
            throttle: None,
            array_max: 1000,
            strict_checkpoint: false,
        }
    }
}

/// The absolute paths a Slurm script uses.
#[derive(Debug, Clone)]
pub struct SlurmPaths {
    /// The sweep file.
    pub sweep_file: PathBuf,
    /// The folder the sweep's `dir` is relative to (where `--slurm` ran).
    pub cwd: PathBuf,
    /// The sweep's folder.
    pub dir: PathBuf,
    /// The binary the tasks run (the copy in `<dir>/.foam-bin/foam`).
    pub exe: PathBuf,
}

/// A script to write: its file name in the sweep's folder and its text.
#[derive(Debug, Clone)]
pub struct Script {
    /// File name in the sweep's folder.
    pub name: String,
    /// The script.
    pub text: String,
    /// The points it runs (`first..first + count`); none for the collect script.
    pub first: usize,
    /// The number of points it runs, from `first`.
    pub count: usize,
}

/// Single-quotes `s` for bash.
fn shell_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', "'\\''"))
}

/// A log file pattern for an `#SBATCH` line: the folder `dir` (absolute; its `%` doubled,
/// as Slurm's file name patterns want) joined with `pattern`, double-quoted (sbatch strips
/// the quotes); refuses what sbatch cannot take.
fn sbatch_path(dir: &Path, pattern: &str) -> Result<String> {
    let s = dir.display().to_string();
    if !dir.is_absolute() {
        bail!("{s}: a path in an #SBATCH line must be absolute");
    }
    if s.contains(['"', '\\', '\n']) {
        bail!("{s}: sbatch cannot take a path with a double quote, backslash or newline");
    }
    Ok(format!("\"{}/{pattern}\"", s.replace('%', "%%")))
}

/// The job name: `foam-` and the sweep file's stem, in characters every shell and Slurm
/// tool takes.
fn job_name(sweep: &Sweep) -> String {
    let stem = sweep
        .file
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default();
    let clean: String = stem
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "-_.".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    format!("foam-{clean}")
}

/// The `#SBATCH` lines for partition, account, qos and the extra options.
fn common_lines(opts: &SlurmOptions) -> Result<String> {
    let mut out = String::new();
    for (key, v) in [
        ("partition", &opts.partition),
        ("account", &opts.account),
        ("qos", &opts.qos),
    ] {
        if let Some(v) = v {
            if v.is_empty() || v.contains(char::is_whitespace) {
                bail!("--{key} `{v}`: expected one word");
            }
            out += &format!("#SBATCH --{key}={v}\n");
        }
    }
    for e in &opts.extra {
        if e.contains('\n') {
            bail!("--slurm-opt `{e}`: one line each");
        }
        out += &format!("#SBATCH {}\n", e.trim());
    }
    Ok(out)
}

/// The sbatch scripts of a sweep: one array script per `array_max` points (`sweep.sbatch`,
/// or `sweep-0.sbatch`, `sweep-1.sbatch`, ... past that), each task running its point with
/// the sweep file's hash, and `collect.sbatch` for `foam sweep collect` after them.
///
/// Every path is absolute and quoted; logs go to `<dir>/logs/`. Each task asks for
/// SIGUSR1 two minutes before its time limit (`--signal=B:USR1@120`): the script then
/// sends SIGTERM to foam, which checkpoints and exits 3, and requeues the task
/// (`--requeue`), which resumes from the checkpoint. A SIGTERM (`scancel`) is forwarded
/// to foam too, without a requeue.
pub fn slurm_scripts(
    sweep: &Sweep,
    paths: &SlurmPaths,
    opts: &SlurmOptions,
) -> Result<Vec<Script>> {
    if opts.array_max == 0 {
        bail!("--array-max 0: must be >= 1");
    }
    if opts.throttle == Some(0) {
        bail!("--throttle 0: must be >= 1");
    }
    let name = job_name(sweep);
    let logs = paths.dir.join("logs");
    let common = common_lines(opts)?;
    let exe = shell_quote(&paths.exe.display().to_string());
    let file = shell_quote(&paths.sweep_file.display().to_string());
    let cwd = shell_quote(&paths.cwd.display().to_string());
    let strict = if opts.strict_checkpoint {
        " --strict-checkpoint"
    } else {
        ""
    };
    let chunks: Vec<(usize, usize)> = (0..sweep.points.len())
        .step_by(opts.array_max)
        .map(|first| (first, opts.array_max.min(sweep.points.len() - first)))
        .collect();
    let mut out = Vec::new();
    for (k, &(first, count)) in chunks.iter().enumerate() {
        let need = sweep.points[first..first + count]
            .iter()
            .map(|p| p.config(&sweep.base).map(|c| Resources::estimate(&c)))
            .try_fold(Resources { seconds: 0, mib: 0 }, |acc, r| {
                r.map(|r| acc.max(r))
            })?;
        let time = opts.time.clone().unwrap_or_else(|| need.slurm_time());
        let mem = opts.mem.clone().unwrap_or_else(|| format!("{}M", need.mib));
        let throttle = opts.throttle.map(|t| format!("%{t}")).unwrap_or_default();
        let script = if chunks.len() == 1 {
            "sweep.sbatch".to_string()
        } else {
            format!("sweep-{k}.sbatch")
        };
        let text = format!(
            "#!/bin/bash\n\
             #SBATCH --job-name={name}\n\
             #SBATCH --array=0-{last}{throttle}\n\
             #SBATCH --ntasks=1\n\
             #SBATCH --cpus-per-task=1\n\
             #SBATCH --time={time}\n\
             #SBATCH --mem={mem}\n\
             #SBATCH --output={log}\n\
             #SBATCH --open-mode=append\n\
             #SBATCH --signal=B:USR1@120\n\
             #SBATCH --requeue\n\
             {common}\
             # generated by `foam sweep --slurm` from {file}: points {first}..{end} of {total},\n\
             # one array task each, in the same folders as a local sweep; finished points are\n\
             # skipped, interrupted ones resumed. Resources: {estimated}.\n\
             # The sweep file's hash; a task refuses a file that changed since:\n\
             HASH={hash}\n\
             set -uo pipefail\n\
             cd {cwd} || exit 2\n\
             FOAM_COPY={exe}\n\
             FOAM=\"${{FOAM:-$FOAM_COPY}}\"\n\
             POINT=$(({first} + ${{SLURM_ARRAY_TASK_ID:?set by sbatch}}))\n\
             \"$FOAM\" sweep {file} --point \"$POINT\" --sweep-hash \"$HASH\"{strict} &\n\
             pid=$!\n\
             # foam checkpoints and exits 3 on SIGTERM; the time-limit warning (USR1) also\n\
             # requeues the task, which then resumes from the checkpoint\n\
             requeue=0\n\
             trap 'kill -TERM \"$pid\" 2>/dev/null' TERM INT\n\
             trap 'requeue=1; kill -TERM \"$pid\" 2>/dev/null' USR1\n\
             while kill -0 \"$pid\" 2>/dev/null; do wait \"$pid\"; done\n\
             wait \"$pid\"\n\
             rc=$?\n\
             if [ \"$rc\" -eq 3 ] && [ \"$requeue\" -eq 1 ]; then\n\
             \x20   echo \"foam: point $POINT checkpointed before the time limit; requeueing\"\n\
             \x20   scontrol requeue \"${{SLURM_JOB_ID:?}}\" || echo \"foam: requeue refused: submit $0 again to continue\"\n\
             fi\n\
             exit \"$rc\"\n",
            last = count - 1,
            log = sbatch_path(&logs, "%x-%A_%a.log")?,
            end = first + count - 1,
            total = sweep.points.len(),
            estimated = if opts.time.is_none() || opts.mem.is_none() {
                format!(
                    "estimated from the largest point (--time {}, --mem {}M)",
                    need.slurm_time(),
                    need.mib
                )
            } else {
                "as given".to_string()
            },
            hash = sweep.hash,
        );
        out.push(Script {
            name: script,
            text,
            first,
            count,
        });
    }
    let collect = format!(
        "#!/bin/bash\n\
         #SBATCH --job-name={name}-collect\n\
         #SBATCH --ntasks=1\n\
         #SBATCH --cpus-per-task=1\n\
         #SBATCH --time=0-01:00:00\n\
         #SBATCH --mem=4G\n\
         #SBATCH --output={log}\n\
         {common}\
         # generated by `foam sweep --slurm`: `foam sweep collect` after the array jobs\n\
         # (sbatch --dependency=afterany:JOB...); exits non-zero when a point is missing\n\
         set -uo pipefail\n\
         cd {cwd} || exit 2\n\
         FOAM_COPY={exe}\n\
             FOAM=\"${{FOAM:-$FOAM_COPY}}\"\n\
         exec \"$FOAM\" sweep collect {file} --sweep-hash {hash}\n",
        log = sbatch_path(&logs, "%x-%j.log")?,
        hash = sweep.hash,
    );
    out.push(Script {
        name: "collect.sbatch".into(),
        text: collect,
        first: 0,
        count: 0,
    });
    Ok(out)
}

/// Writes the Slurm scripts of `sweep` into its folder, with a copy of `exe` in
/// `<dir>/.foam-bin/foam` (so a rebuild or `cargo clean` does not break pending tasks) and
/// `<dir>/logs/`. Returns the scripts written (the collect script last) and a shell line
/// that submits them, collect depending on the arrays.
pub fn write_slurm(
    sweep: &Sweep,
    exe: &Path,
    opts: &SlurmOptions,
) -> Result<(Vec<PathBuf>, String)> {
    let cwd = std::env::current_dir()?;
    std::fs::create_dir_all(sweep.dir.join("logs"))
        .with_context(|| format!("cannot create {}", sweep.dir.join("logs").display()))?;
    let dir = std::fs::canonicalize(&sweep.dir)?;
    let bin = dir.join(".foam-bin");
    crate::io::files::create_dir(&bin)?;
    let copy = bin.join("foam");
    let tmp = bin.join(format!(".foam.{}", std::process::id()));
    std::fs::copy(exe, &tmp)
        .with_context(|| format!("cannot copy {} to {}", exe.display(), tmp.display()))?;
    std::fs::rename(&tmp, &copy)?;
    let paths = SlurmPaths {
        sweep_file: std::fs::canonicalize(&sweep.file)?,
        cwd,
        dir: dir.clone(),
        exe: copy,
    };
    let scripts = slurm_scripts(sweep, &paths, opts)?;
    let mut written = Vec::new();
    for s in &scripts {
        let path = dir.join(&s.name);
        write_atomic(&path, s.text.as_bytes())?;
        written.push(path);
    }
    let arrays = &written[..written.len() - 1];
    let mut hint = String::new();
    for (k, p) in arrays.iter().enumerate() {
        hint += &format!(
            "j{k}=$(sbatch --parsable {}) && ",
            shell_quote(&p.display().to_string())
        );
    }
    let deps: Vec<String> = (0..arrays.len())
        .map(|k| format!("${{j{k}%%;*}}"))
        .collect();
    hint += &format!(
        "sbatch --dependency=afterany:{} {}",
        deps.join(":"),
        shell_quote(&written[written.len() - 1].display().to_string())
    );
    Ok((written, hint))
}

/// One analysed group of a sweep.
pub struct Group {
    /// The group's folder name (its values but the seed).
    pub name: String,
    /// Where `foam analyze` wrote it: `<dir>/analysis/<name>`.
    pub analysis_dir: PathBuf,
    /// The analysis of its finished runs.
    pub report: crate::io::analysis::AnalysisReport,
}

/// What `foam sweep collect` found.
pub struct Collected {
    /// The groups analysed.
    pub groups: Vec<Group>,
    /// Points of the sweep without a finished run.
    pub missing: Vec<PathBuf>,
    /// Run folders under the sweep's folder that are no point of it (a sweep file edited
    /// since they ran).
    pub extra: Vec<PathBuf>,
}

/// Analyses every group with finished runs into `<dir>/analysis/<group>` and writes
/// `<dir>/analysis/sweep.csv` (one row per group); says which points are missing and which
/// run folders are no point of the sweep.
pub fn collect(sweep: &Sweep) -> Result<Collected> {
    // a finished point of another configuration (the sweep file changed since) would pool
    // the old parameters under the new name, as `foam sweep` refuses to (issue 27)
    let stale: Vec<String> = sweep
        .points
        .iter()
        .filter(|p| summary::is_completed(&p.dir))
        .filter_map(|p| p.check_folder_config(&sweep.base).err())
        .map(|e| format!("{e:#}"))
        .collect();
    if !stale.is_empty() {
        bail!(
            "{} finished point(s) ran another configuration than {} now asks for; move them aside or restore the file:\n{}",
            stale.len(),
            sweep.file.display(),
            stale.join("\n")
        );
    }
    let root = sweep.dir.join("analysis");
    crate::io::files::create_dir(&root)?;
    let mut table = Vec::new();
    let mut groups = Vec::new();
    let mut missing = Vec::new();
    for (group, dirs) in sweep.groups() {
        let (done, pending): (Vec<PathBuf>, Vec<PathBuf>) =
            dirs.into_iter().partition(|d| summary::is_completed(d));
        missing.extend(pending);
        if done.is_empty() {
            continue;
        }
        let out = root.join(&group);
        crate::io::files::create_dir(&out)?;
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
            stress_xy: r.stress_xy.as_ref().and_then(|s| s.mean),
            stress_xy_std: r.stress_xy.as_ref().and_then(|s| s.std),
            pressure: r.pressure.as_ref().and_then(|s| s.mean),
        });
        groups.push(Group {
            name: group,
            analysis_dir: out,
            report: r,
        });
    }
    write_atomic(&root.join("sweep.csv"), &to_csv(&table)?)?;
    Ok(Collected {
        groups,
        missing,
        extra: extra_runs(sweep),
    })
}

/// Run folders (`<dir>/<group>/<seed>/config.toml`) that are no point of the sweep.
fn extra_runs(sweep: &Sweep) -> Vec<PathBuf> {
    let known: std::collections::HashSet<&Path> =
        sweep.points.iter().map(|p| p.dir.as_path()).collect();
    let subdirs = |d: &Path| -> Vec<PathBuf> {
        let mut v: Vec<PathBuf> = std::fs::read_dir(d)
            .map(|r| {
                r.filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|p| p.is_dir())
                    .collect()
            })
            .unwrap_or_default();
        v.sort();
        v
    };
    subdirs(&sweep.dir)
        .iter()
        .flat_map(|g| subdirs(g))
        .filter(|d| d.join(crate::io::run_folder::CONFIG).is_file() && !known.contains(d.as_path()))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sweep_of(seeds: usize) -> (tempfile::TempDir, Sweep) {
        let d = tempfile::tempdir().unwrap();
        let file = d.path().join("my sweep.toml");
        std::fs::write(
            &file,
            format!(
                "dir = \"out\"\nseeds = {seeds}\n[base]\nsystem.n_bubbles = 4000\n\
                 shear.strain = 20.0\n"
            ),
        )
        .unwrap();
        let s = Sweep::load(&file).unwrap();
        (d, s)
    }

    fn paths() -> SlurmPaths {
        SlurmPaths {
            sweep_file: "/home/a b/it's/my sweep.toml".into(),
            cwd: "/home/a b/it's".into(),
            dir: "/home/a b/it's/out 100%".into(),
            exe: "/home/a b/it's/out 100%/.foam-bin/foam".into(),
        }
    }

    #[test]
    fn scripts_quote_absolute_paths_and_check_the_hash() {
        let (_d, s) = sweep_of(3);
        let opts = SlurmOptions {
            partition: Some("short".into()),
            extra: vec!["--constraint=avx2".into()],
            throttle: Some(2),
            ..SlurmOptions::default()
        };
        let scripts = slurm_scripts(&s, &paths(), &opts).unwrap();
        assert_eq!(scripts.len(), 2);
        let t = &scripts[0].text;
        assert_eq!(scripts[0].name, "sweep.sbatch");
        for line in [
            "#SBATCH --job-name=foam-my_sweep\n",
            "#SBATCH --array=0-2%2\n",
            "#SBATCH --output=\"/home/a b/it's/out 100%%/logs/%x-%A_%a.log\"\n",
            "#SBATCH --signal=B:USR1@120\n",
            "#SBATCH --requeue\n",
            "#SBATCH --partition=short\n",
            "#SBATCH --constraint=avx2\n",
            "cd '/home/a b/it'\\''s' || exit 2\n",
            "FOAM_COPY='/home/a b/it'\\''s/out 100%/.foam-bin/foam'\n",
            &format!("HASH={}\n", s.hash),
            "--point \"$POINT\" --sweep-hash \"$HASH\" &\n",
            "scontrol requeue",
        ] {
            assert!(t.contains(line), "`{line}` missing from\n{t}");
        }
        assert_eq!(s.hash.len(), 16);
        // every #SBATCH path is absolute and quoted
        for l in t.lines().filter(|l| l.contains("--output")) {
            assert!(l.contains("=\"/"), "{l}");
        }
        let c = &scripts[1];
        assert_eq!(c.name, "collect.sbatch");
        assert!(
            c.text.contains(&format!("--sweep-hash {}", s.hash)),
            "{}",
            c.text
        );
        assert!(c.text.contains("#SBATCH --partition=short\n"));
        // estimated resources: 4000 bubbles, strain 21, mean-field (above the 10 min floor)
        let r = Resources::estimate(&s.points[0].config(&s.base).unwrap());
        assert_eq!(r.seconds, 2700);
        assert!(
            t.contains(&format!("#SBATCH --time={}\n", r.slurm_time())),
            "{t}"
        );
        assert!(t.contains(&format!("#SBATCH --mem={}M\n", r.mib)), "{t}");
        let given = SlurmOptions {
            time: Some("2:00:00".into()),
            mem: Some("3G".into()),
            strict_checkpoint: true,
            ..SlurmOptions::default()
        };
        let t = &slurm_scripts(&s, &paths(), &given).unwrap()[0].text;
        assert!(
            t.contains("--time=2:00:00\n") && t.contains("--mem=3G\n"),
            "{t}"
        );
        assert!(t.contains("--strict-checkpoint"), "{t}");
        assert!(s.check_hash(&s.hash).is_ok());
        let e = s.check_hash("0123456789abcdef").unwrap_err().to_string();
        assert!(e.contains("changed since") && e.contains("--slurm"), "{e}");
    }

    #[test]
    fn more_points_than_an_array_takes_are_chunked() {
        let (_d, s) = sweep_of(1001);
        let scripts = slurm_scripts(&s, &paths(), &SlurmOptions::default()).unwrap();
        let names: Vec<&str> = scripts.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(
            names,
            ["sweep-0.sbatch", "sweep-1.sbatch", "collect.sbatch"]
        );
        assert!(scripts[0].text.contains("#SBATCH --array=0-999\n"));
        assert!(scripts[0].text.contains("POINT=$((0 + "));
        assert!(scripts[1].text.contains("#SBATCH --array=0-0\n"));
        assert!(scripts[1].text.contains("POINT=$((1000 + "));
        assert_eq!((scripts[1].first, scripts[1].count), (1000, 1));
    }

    #[test]
    fn estimates_have_a_floor_and_a_time_format() {
        let cfg = Config::default();
        let r = Resources::estimate(&cfg);
        assert_eq!(r.seconds, 600);
        assert!(r.mib >= 100);
        let r = Resources {
            seconds: 90061,
            mib: 1,
        };
        assert_eq!(r.slurm_time(), "1-01:01:01");
    }
}
