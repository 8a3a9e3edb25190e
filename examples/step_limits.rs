//! What limits the steps of the Rosenbrock-W integrators at low rates: for each accepted
//! step whose error ratio is above 0.3 (the controller's limit), whether the bubble with
//! the largest error estimate changed contacts in it; the quantiles of the step size. With
//! `TRACE=1` every step is printed. Measured (BENCHMARKS.md): at rate 1e-5 most limited
//! steps change no contact; the worst bubble is one in a slow rearrangement, whose
//! non-affine speed is 10-100 times the affine one for hundreds of tau_d.
//!
//! `cargo run --release --example step_limits -- RATE [METHOD] [N] [STRAIN]` (defaults
//! 1e-5, ros34pw2, 144 bubbles, strain 0.2 after 0.2 with the default integrator).

use foam::dynamics::integrate::rosw::Rosw;
use foam::dynamics::integrate::{Method, Tolerance};
use foam::io::config::Config;
use foam::model::packing;
use foam::simulation::{build, Simulation};
use std::collections::BTreeSet;

fn contacts_of(overlaps: &[(u32, u32)], n: usize) -> Vec<BTreeSet<u32>> {
    let mut c = vec![BTreeSet::new(); n];
    for &(i, j) in overlaps {
        c[i as usize].insert(j);
        c[j as usize].insert(i);
    }
    c
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let rate: f64 = args.first().map_or(Ok(1e-5), |a| a.parse())?;
    let method: Method = args.get(1).map_or(Ok(Method::Ros34pw2), |a| {
        a.parse().map_err(anyhow::Error::msg)
    })?;
    let n: usize = args.get(2).map_or(Ok(144), |a| a.parse())?;
    let strain: f64 = args.get(3).map_or(Ok(0.2), |a| a.parse())?;
    let mut cfg = Config::default();
    cfg.system.n_bubbles = n;
    cfg.shear.rate = rate;
    cfg.shear.transient = 0.0;
    let (foam, _) = packing::generate(&cfg.packing_spec(), &mut |_, _, _| {})?;
    let mut sim = Simulation::new(&foam, &cfg)?;
    sim.run_until(0.2)?;
    let mut model = build::model(&foam, &cfg);
    let mut y = sim.state.pos.clone();
    let mut t = 0.0;
    let settings = foam::dynamics::integrate::rosw::Settings {
        h_max: 1e4,
        ..Default::default()
    };
    let mut it = Rosw::new(method.tableau().unwrap(), y.len(), settings);
    it.refresh(&mut model, t, &y)?;
    let tol = Tolerance::absolute(cfg.integrator.tol);
    let t_end = strain / rate;
    let mut before = contacts_of(&model.inter.overlaps, y.len());
    let (mut steps, mut worst_changed, mut any_changed) = (0usize, 0usize, 0usize);
    let mut hs = Vec::new();
    let mut limited = 0usize;
    let mut changes = 0usize;
    while t < t_end {
        let c0 = it.counters();
        let cap = t_end - t;
        let h = it
            .step(&mut model, &mut t, &mut y, cap, tol)
            .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        let c1 = it.counters();
        let a = it.last_attempt();
        let after = contacts_of(&model.inter.overlaps, y.len());
        let changed: Vec<usize> = (0..y.len()).filter(|&i| before[i] != after[i]).collect();
        changes += changed.len();
        steps += 1;
        hs.push(h);
        if a.err > 0.3 {
            limited += 1;
            if changed.contains(&a.worst) {
                worst_changed += 1;
            }
            if !changed.is_empty() {
                any_changed += 1;
            }
        }
        if std::env::var("TRACE").is_ok() {
            println!(
                "t {t:.1} h {h:.2} err {:.2} worst {} ({} contacts) changed {:?} rejected {}",
                a.err,
                a.worst,
                after[a.worst].len(),
                changed,
                c1.rejected - c0.rejected
            );
        }
        before = after;
    }
    hs.sort_by(f64::total_cmp);
    let c = it.counters();
    let q = |p: f64| hs[((hs.len() - 1) as f64 * p) as usize];
    println!("{method} rate {rate:e} N {n}: steps/strain {:.0}, rejected/strain {:.0}, RHS/strain {:.0}, factorisations/strain {:.0}", steps as f64 / strain, c.rejected as f64 / strain, c.rhs_evaluations as f64 / strain, c.factorizations as f64 / strain);
    println!(
        "h quantiles (tau_d) 10% {:.2} 50% {:.2} 90% {:.2}; strain/step median {:.2e}",
        q(0.1),
        q(0.5),
        q(0.9),
        q(0.5) * rate
    );
    println!("steps with err > 0.3: {limited}; of those the worst bubble's contacts changed {worst_changed}, some contact changed {any_changed}; bubble contact-set changes/strain {:.0}", changes as f64 / strain);
    Ok(())
}
