//! The sheared 144-bubble foam under local dissipation, through the library API.

use foam::dynamics::DissipationForm;
use foam::io::config::Config;
use foam::model::packing;
use foam::simulation::Simulation;

#[test]
fn local_dissipation_shears_144_bubbles_to_strain_2() {
    let mut cfg = Config::default();
    cfg.dynamics.dissipation = DissipationForm::Local;
    cfg.shear.transient = 0.5;
    let (foam, _) = packing::generate(&cfg.packing_spec(), &mut |_, _, _| {}).unwrap();
    let mut sim = Simulation::new(&foam, &cfg).unwrap();
    let mut e = Vec::new();
    for k in 0..=200 {
        sim.run_until(0.01 * k as f64).unwrap();
        e.push(sim.model.inter.energy);
    }
    assert!(e.iter().all(|x| x.is_finite() && *x > 0.0));
    // saw-tooth: E rises most of the time, and falls in drops of several E_b
    let rises = e.windows(2).filter(|w| w[1] > w[0]).count();
    assert!(rises > e.len() / 2, "{rises} rises");
    let e_b = sim.e_b();
    let drops = sim.measurements.drops.drops();
    let largest = drops
        .iter()
        .filter(|d| d.counted)
        .map(|d| d.delta_e_over_eb(e_b))
        .fold(0.0, f64::max);
    assert!(largest > 2.0, "largest drop {largest} E_b");
}
