//! `foam bench`: throughput of the right-hand side and of whole sheared runs.
//! Figures go to stdout as Markdown tables, for `BENCHMARKS.md`.

use crate::dynamics::integrate::Method;
use crate::dynamics::{DissipationForm, DynamicsError, LocalSolver};
use crate::io::config::{Boundary, Config};
use crate::model::{packing, Foam};
use crate::simulation::{build, Simulation};
use anyhow::{anyhow, Result};
use clap::Args;
use std::time::Instant;

/// The options of `foam bench`: a right-hand-side benchmark over sizes, gas fractions,
/// dissipation forms, boundaries and threads, then an optional packing benchmark and a
/// sheared-run benchmark over every combination of the run options.
#[derive(Args, Clone)]
pub struct BenchArgs {
    /// Bubble counts for the right-hand-side benchmark.
    #[arg(long, value_delimiter = ',', default_values_t = vec![900usize, 10000])]
    pub sizes: Vec<usize>,
    /// Gas fractions for the right-hand-side benchmark.
    #[arg(long, value_delimiter = ',', default_values_t = vec![1.0f64, 0.85])]
    pub phis: Vec<f64>,
    /// Dissipation forms to benchmark: mean-field, local (= local-cholesky), local-cg,
    /// constant-drag.
    #[arg(long, value_delimiter = ',', default_values = ["mean-field"])]
    pub dissipation: Vec<String>,
    /// Boundaries of the right-hand-side and sheared-run benchmarks: plates, lees-edwards.
    #[arg(long, value_delimiter = ',', default_values = ["plates"])]
    pub boundaries: Vec<Boundary>,
    /// Strain of the sheared-run benchmark (at each of --run-sizes and --rates); 0 skips it.
    #[arg(long, default_value_t = 2.0)]
    pub strain: f64,
    /// Bubble counts of the sheared-run benchmark.
    #[arg(long, value_delimiter = ',', default_values_t = vec![144usize])]
    pub run_sizes: Vec<usize>,
    /// Drag ramps of the sheared-run benchmark.
    #[arg(long, value_delimiter = ',', default_values_t = vec![1e-4f64])]
    pub ramps: Vec<f64>,
    /// Shear rates of the sheared-run benchmark.
    #[arg(long, value_delimiter = ',', default_values_t = vec![1e-3f64])]
    pub rates: Vec<f64>,
    /// Integrators of the sheared-run benchmark: bs3, rkc, ros2, ros34pw2.
    #[arg(long, value_delimiter = ',', default_values = ["rkc"])]
    pub methods: Vec<String>,
    /// Absolute tolerances (`integrator.tol`) of the sheared-run benchmark [default: each
    /// method's default tolerance].
    #[arg(long, value_delimiter = ',')]
    pub tols: Vec<f64>,
    /// Tolerances per unit strain (`integrator.tol_strain`) of the sheared-run benchmark.
    #[arg(long, value_delimiter = ',', default_values_t = vec![0.0f64])]
    pub tol_strains: Vec<f64>,
    /// Background drags (`dynamics.background_drag`) of the sheared-run benchmark.
    #[arg(long, value_delimiter = ',', default_values_t = vec![0.0f64])]
    pub eps: Vec<f64>,
    /// Largest step (`integrator.h_max`, units tau_d) of the sheared-run benchmark.
    #[arg(long, default_value_t = 2.0)]
    pub h_max: f64,
    /// Strain sheared before the clock starts (from the packing into steady shear).
    #[arg(long, default_value_t = 0.2)]
    pub warmup: f64,
    /// Seconds to spend per right-hand-side measurement.
    #[arg(long, default_value_t = 2.0)]
    pub seconds: f64,
    /// Threads of the right-hand-side and packing benchmarks (large foams split their
    /// force pass and neighbour-list builds between them).
    #[arg(long, value_delimiter = ',', default_values_t = vec![1usize])]
    pub threads: Vec<usize>,
    /// Bubble counts of the packing benchmark (FIRE to `packing.force_tol` = 1e-7, at each
    /// of `--phis`); none by default.
    #[arg(long, value_delimiter = ',')]
    pub pack_sizes: Vec<usize>,
}

/// Sets the dissipation form (and local solver) named `name` in `cfg`.
fn set_form(cfg: &mut Config, name: &str) -> Result<()> {
    let (form, solver) = match name {
        "mean-field" => (DissipationForm::MeanField, cfg.dynamics.local_solver),
        "constant-drag" => (DissipationForm::ConstantDrag, cfg.dynamics.local_solver),
        "local" | "local-cholesky" => (DissipationForm::Local, LocalSolver::Cholesky),
        "local-cg" => (DissipationForm::Local, LocalSolver::Cg),
        _ => {
            return Err(anyhow!(
                "--dissipation {name}: must be mean-field, local, local-cholesky, local-cg or constant-drag"
            ))
        }
    };
    cfg.dynamics.dissipation = form;
    cfg.dynamics.local_solver = solver;
    Ok(())
}

/// Nanoseconds per bubble of one right-hand-side evaluation (contacts, forces, velocities)
/// on an equilibrated, boundary-assigned packing.
pub fn rhs_ns_per_bubble(cfg: &Config, seconds: f64) -> Result<RhsBench> {
    let (foam, _) = packing::generate(&cfg.packing_spec(), &mut |_, _, _| {})?;
    rhs_ns_per_bubble_on(&foam, cfg, seconds)
}

/// [`rhs_ns_per_bubble`] on a given packing, on the threads of the current rayon pool.
pub fn rhs_ns_per_bubble_on(foam: &Foam, cfg: &Config, seconds: f64) -> Result<RhsBench> {
    let mut model = build::model(foam, cfg);
    let mut vel = vec![[0.0; 2]; foam.len()];
    let mut pos = foam.pos.clone();
    // an observed evaluation lists the contacts
    model.eval_observed(&pos, &mut vel)?;
    let contacts = model.inter.contacts();
    let mut rhs = || {
        // a tiny move keeps the work honest without rebuilding the list
        pos[0][0] += 1e-9;
        model.eval(&pos, &mut vel)
    };
    let seconds_per_rhs = fastest(seconds, &mut rhs)?;
    let bound = model.spectral_bound(&pos, true).is_some();
    let seconds_per_bound = if bound {
        Some(fastest(seconds, &mut || {
            model.spectral_bound(&pos, true);
            Ok::<(), DynamicsError>(())
        })?)
    } else {
        None
    };
    let n = foam.len() as f64;
    Ok(RhsBench {
        ns_per_bubble: seconds_per_rhs * 1e9 / n,
        bound_ns_per_bubble: seconds_per_bound.map(|s| s * 1e9 / n),
        candidates_per_bubble: model.nlist.len() as f64 / n,
        contacts_per_bubble: contacts as f64 / n,
    })
}

/// Seconds per call of `f`: the fastest of 25 trials of `seconds / 25` each, since the
/// machine's noise only ever adds time.
fn fastest<E>(seconds: f64, f: &mut impl FnMut() -> Result<(), E>) -> Result<f64, E> {
    let mut best = f64::INFINITY;
    for _ in 0..25 {
        let mut calls = 0u64;
        let clock = Instant::now();
        while clock.elapsed().as_secs_f64() < seconds / 25.0 {
            for _ in 0..20 {
                f()?;
            }
            calls += 20;
        }
        best = best.min(clock.elapsed().as_secs_f64() / calls as f64);
    }
    Ok(best)
}

/// Cost of one right-hand-side evaluation and the work behind it.
pub struct RhsBench {
    /// Nanoseconds per bubble of one evaluation (the fastest of 25 trials).
    pub ns_per_bubble: f64,
    /// One spectral-radius bound from the interactions of the last evaluation (mean-field).
    pub bound_ns_per_bubble: Option<f64>,
    /// Candidate pairs of the neighbour list per bubble.
    pub candidates_per_bubble: f64,
    /// Overlapping pairs per bubble.
    pub contacts_per_bubble: f64,
}

/// Runs the benchmarks `args` asks for and prints each as a Markdown table to stdout.
pub fn run(args: &BenchArgs) -> Result<()> {
    println!("| N | phi | boundary | dissipation | threads | ns / bubble / RHS | bubble-RHS / s | ns / bubble / spectral bound | candidate pairs / bubble | contacts / bubble |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for d in &args.dissipation {
        for (&n, &boundary) in args
            .sizes
            .iter()
            .flat_map(|n| args.boundaries.iter().map(move |b| (n, b)))
        {
            for &phi in &args.phis {
                let mut cfg = Config::default();
                cfg.system.n_bubbles = n;
                cfg.system.phi = phi;
                cfg.system.boundary = boundary;
                cfg.packing.force_tol = 1e-4;
                set_form(&mut cfg, d)?;
                let (foam, _) = packing::generate(&cfg.packing_spec(), &mut |_, _, _| {})?;
                for &t in &args.threads {
                    let pool = rayon::ThreadPoolBuilder::new().num_threads(t).build()?;
                    let b = pool.install(|| rhs_ns_per_bubble_on(&foam, &cfg, args.seconds))?;
                    println!(
                        "| {n} | {phi} | {boundary} | {d} | {t} | {:.1} | {:.3e} | {} | {:.2} | {:.2} |",
                        b.ns_per_bubble,
                        1e9 / b.ns_per_bubble,
                        b.bound_ns_per_bubble
                            .map_or("—".to_string(), |x| format!("{x:.1}")),
                        b.candidates_per_bubble,
                        b.contacts_per_bubble
                    );
                }
            }
        }
    }
    if !args.pack_sizes.is_empty() {
        packings(args)?;
    }
    if args.strain > 0.0 {
        runs(args)?;
    }
    Ok(())
}

/// The packing benchmark: a fresh packing of each size, phi and thread count, timed.
fn packings(args: &BenchArgs) -> Result<()> {
    println!();
    println!("| N | phi | threads | packing s | FIRE iterations | ns / bubble / iteration |");
    println!("|---|---|---|---|---|---|");
    for &n in &args.pack_sizes {
        for &phi in &args.phis {
            let mut cfg = Config::default();
            cfg.system.n_bubbles = n;
            cfg.system.phi = phi;
            cfg.validate()?;
            for &t in &args.threads {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(t).build()?;
                let clock = Instant::now();
                let (_, eq) =
                    pool.install(|| packing::generate(&cfg.packing_spec(), &mut |_, _, _| {}))?;
                let wall = clock.elapsed().as_secs_f64();
                println!(
                    "| {n} | {phi} | {t} | {wall:.2} | {} | {:.1} |",
                    eq.iterations,
                    wall * 1e9 / (eq.iterations as f64 * n as f64)
                );
            }
        }
    }
    Ok(())
}

/// The sheared-run benchmark: every combination of the run options, each from its own
/// packing, timed over `strain` after `warmup`.
fn runs(args: &BenchArgs) -> Result<()> {
    println!();
    println!("| N | phi | boundary | rate | dissipation | method | tol | tol_strain | drag_ramp | eps | strain | steps/strain | rejected/strain | RHS/strain | s/strain | bubble-RHS/s | CPU s/strain | CPU µs/RHS | factorisations/RHS | reuses/RHS | updates/RHS | rank/update | new columns/update |");
    println!(
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for d in &args.dissipation {
        for (&n, &boundary) in args
            .run_sizes
            .iter()
            .flat_map(|n| args.boundaries.iter().map(move |b| (n, b)))
        {
            for &rate in &args.rates {
                for method in &args.methods {
                    let method_kind: Method = method
                        .parse()
                        .map_err(|e: String| anyhow!("--methods: {e}"))?;
                    let tols = if args.tols.is_empty() {
                        vec![method_kind.default_tol()]
                    } else {
                        args.tols.clone()
                    };
                    for &ramp in &args.ramps {
                        for &tol in &tols {
                            for (&tol_strain, &eps) in args
                                .tol_strains
                                .iter()
                                .flat_map(|t| args.eps.iter().map(move |e| (t, e)))
                            {
                                let mut cfg = Config::default();
                                cfg.system.n_bubbles = n;
                                cfg.system.boundary = boundary;
                                cfg.shear.transient = 0.0;
                                cfg.shear.rate = rate;
                                cfg.dynamics.drag_ramp = ramp;
                                cfg.integrator.tol = tol;
                                cfg.integrator.tol_strain = tol_strain;
                                cfg.integrator.h_max = args.h_max;
                                cfg.dynamics.background_drag = eps;
                                cfg.integrator.method = method_kind;
                                set_form(&mut cfg, d)?;
                                cfg.validate()?;
                                let r = one_run(&cfg, args.warmup, args.strain)?;
                                println!(
                                    "| {n} | {} | {boundary} | {rate:e} | {d} | {method} | {tol:e} | {tol_strain:e} | {ramp:e} | {eps:e} | {} | {:.0} | {:.0} | {:.0} | {:.3e} | {:.3e} | {:.3e} | {:.1} | {:.3} | {:.3} | {:.3} | {:.1} | {:.1} |",
                                    cfg.system.phi,
                                    args.strain,
                                    r.accepted / args.strain,
                                    r.rejected / args.strain,
                                    r.rhs / args.strain,
                                    r.wall / args.strain,
                                    r.rhs * n as f64 / r.wall,
                                    r.cpu / args.strain,
                                    1e6 * r.cpu / r.rhs,
                                    r.factorisations / r.rhs,
                                    r.reuses / r.rhs,
                                    r.updates / r.rhs,
                                    r.rank / r.updates,
                                    r.columns / r.updates,
                                );
                            }
                        }
                    }
                }
            }
        }
    }
    Ok(())
}

/// Work and time of one timed stretch of a run.
struct RunCost {
    accepted: f64,
    rejected: f64,
    rhs: f64,
    wall: f64,
    /// CPU time of the running thread (NaN where unknown): on a shared machine, far less
    /// noisy than the wall time.
    cpu: f64,
    /// Numeric factorisations and low-rank solves of the local Cholesky path.
    factorisations: f64,
    reuses: f64,
    updates: f64,
    /// Ranks and new `Z` columns summed over the low-rank solves.
    rank: f64,
    columns: f64,
}

fn one_run(cfg: &Config, warmup: f64, strain: f64) -> Result<RunCost> {
    let (foam, _) = packing::generate(&cfg.packing_spec(), &mut |_, _, _| {})?;
    let mut sim = Simulation::new(&foam, cfg)?;
    sim.run_until(warmup)?;
    let before = sim.counters();
    let factors_before = sim.model.factor_counts();
    let cpu_before = thread_cpu_seconds();
    let clock = Instant::now();
    sim.run_until(warmup + strain)?;
    let wall = clock.elapsed().as_secs_f64();
    let cpu = thread_cpu_seconds() - cpu_before;
    let c = sim.counters();
    let factors = sim.model.factor_counts();
    Ok(RunCost {
        accepted: (c.accepted - before.accepted) as f64,
        rejected: (c.rejected - before.rejected) as f64,
        rhs: (c.rhs_evaluations - before.rhs_evaluations) as f64,
        wall,
        cpu,
        factorisations: (factors.factorisations - factors_before.factorisations) as f64,
        reuses: (factors.reuses - factors_before.reuses) as f64,
        updates: (factors.updates - factors_before.updates) as f64,
        rank: (factors.rank_sum - factors_before.rank_sum) as f64,
        columns: (factors.columns - factors_before.columns) as f64,
    })
}

/// Seconds the calling thread has run on a CPU (Linux `/proc/thread-self/schedstat`; NaN
/// elsewhere). Runs below `PARALLEL_MIN` bubbles are single-threaded, so this is their cost.
fn thread_cpu_seconds() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .map_or(f64::NAN, |ns| ns * 1e-9)
}
