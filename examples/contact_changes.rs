//! Contacts made and broken per unit strain against the shear rate, beside the integrator's
//! work: why the quasistatic regime costs more per strain (BENCHMARKS.md). Every contact
//! made or broken is a kink in the right-hand side, where the local error of a step does
//! not shrink as fast as the step, so each costs short steps; and slower shear makes more
//! of them per strain.
//!
//! Many of the changes at low rates are the same pairs opening and closing again: the share
//! of changes made by pairs that changed at least 10 times in the window is printed too, and
//! the share where one of the two bubbles touches nothing else (a floating bubble, whose
//! velocity jumps by `k delta_w` at touching when `dynamics.background_drag = 0`, MODEL.md §4).
//!
//! `cargo run --release --example contact_changes -- 1e-3 1e-4 1e-5` (144 bubbles, phi = 1,
//! the default integrator, strain 0.5 after 0.2); `tol=1e-4` among the arguments sets
//! `integrator.tol`.

use foam::io::config::Config;
use foam::model::packing;
use foam::simulation::Simulation;
use std::collections::HashMap;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let tol = match args.iter().find_map(|a| a.strip_prefix("tol=")) {
        Some(t) => Some(t.parse::<f64>()?),
        None => None,
    };
    let rates: Vec<f64> = args
        .iter()
        .filter(|a| !a.starts_with("tol="))
        .map(|a| a.parse::<f64>())
        .collect::<Result<_, _>>()?;
    let (warmup, strain) = (0.2, 0.5);
    println!("| rate | contacts made / strain | broken / strain | pairs that changed | changes by pairs changing >= 10 times | changes of a floating bubble | steps / strain | rejected / strain | RHS / strain | RHS per contact change |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for rate in rates {
        let mut cfg = Config::default();
        cfg.shear.rate = rate;
        cfg.shear.transient = 0.0;
        if let Some(t) = tol {
            cfg.integrator.tol = t;
        }
        let (foam, _) = packing::generate(&cfg.packing_spec(), &mut |_, _, _| {})?;
        let mut sim = Simulation::new(&foam, &cfg)?;
        sim.run_until(warmup)?;
        let before = sim.counters();
        let mut last = sim.model.inter.overlaps.clone();
        let (mut made, mut broken) = (0usize, 0usize);
        let mut changes_of: HashMap<(u32, u32), usize> = HashMap::new();
        let mut floating = 0usize;
        let n = sim.model.radii.len();
        let contacts = |list: &[(u32, u32)]| {
            let mut c = vec![0usize; n];
            for &(i, j) in list {
                c[i as usize] += 1;
                c[j as usize] += 1;
            }
            c
        };
        while sim.state.strain < warmup + strain {
            sim.step(warmup + strain)?;
            // both lists are sorted pairs (i < j)
            let now = &sim.model.inter.overlaps;
            let new = now.iter().filter(|p| last.binary_search(p).is_err());
            let gone = last.iter().filter(|p| now.binary_search(p).is_err());
            let (c_now, c_last) = (contacts(now), contacts(&last));
            for &p in new.clone().chain(gone.clone()) {
                *changes_of.entry(p).or_default() += 1;
                // the pair is the only contact of one of its bubbles, before or after
                let alone = |b: u32| c_now[b as usize].max(c_last[b as usize]) == 1;
                floating += usize::from(alone(p.0) || alone(p.1));
            }
            made += new.count();
            broken += gone.count();
            last.clone_from(now);
        }
        let c = sim.counters();
        let per = |x: f64| x / strain;
        let rhs = (c.rhs_evaluations - before.rhs_evaluations) as f64;
        let repeated: usize = changes_of.values().filter(|&&k| k >= 10).sum();
        println!(
            "| {rate:e} | {:.0} | {:.0} | {} | {:.0}% | {:.0}% | {:.0} | {:.0} | {:.0} | {:.1} |",
            per(made as f64),
            per(broken as f64),
            changes_of.len(),
            100.0 * repeated as f64 / (made + broken) as f64,
            100.0 * floating as f64 / (made + broken) as f64,
            per((c.accepted - before.accepted) as f64),
            per((c.rejected - before.rejected) as f64),
            per(rhs),
            rhs / (made + broken) as f64
        );
    }
    Ok(())
}
