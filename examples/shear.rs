//! Shear a small foam through the library API, without a run folder: pack 100 bubbles,
//! shear them to strain 1 at rate 1e-2 under mean-field drag, and print the energy on a
//! strain grid and every counted energy drop.
//!
//! `cargo run --release --example shear`

use foam::io::config::Config;
use foam::model::packing;
use foam::simulation::Simulation;

fn main() -> anyhow::Result<()> {
    let mut cfg = Config::default();
    cfg.system.n_bubbles = 100;
    cfg.shear.rate = 1e-2;
    cfg.shear.transient = 0.2;
    let (foam, eq) = packing::generate(&cfg.packing_spec(), &mut |_, _, _| {})?;
    println!(
        "packed {} bubbles in a {:.2} x {:.2} box ({} FIRE iterations)",
        foam.len(),
        foam.bx.lx,
        foam.bx.ly,
        eq.iterations
    );
    let mut sim = Simulation::new(&foam, &cfg)?;
    println!("strain  energy  stress_xy  contacts");
    for k in 0..=10 {
        sim.run_until(0.1 * k as f64)?;
        let inter = &sim.model.inter;
        println!(
            "{:.1}  {:.5}  {:+.3e}  {}",
            sim.state.strain,
            inter.energy,
            inter.stress_xy(&sim.model.bx),
            inter.contacts()
        );
    }
    let e_b = sim.e_b();
    println!("E_b = {e_b:.4e}");
    for d in sim.measurements.drops.drops().iter().filter(|d| d.counted) {
        println!(
            "drop at strain {:.4}-{:.4}: dE/E_b = {:.2}, N = {}",
            d.start_strain,
            d.end_strain,
            d.delta_e_over_eb(e_b),
            d.n_changed
        );
    }
    let c = sim.counters();
    println!(
        "{} steps ({} rejected), {} right-hand-side evaluations",
        c.accepted, c.rejected, c.rhs_evaluations
    );
    Ok(())
}
