//! The drag floor (MODEL.md §4) in whole sheared runs: at `drag_ramp = 0` it changes nothing, bit
//! for bit, in both dissipation forms; with a ramp it does change the motion.

use foam::dynamics::DissipationForm;
use foam::io::config::Config;
use foam::model::packing;
use foam::simulation::Simulation;

/// Positions and energy after a short sheared run of 64 bubbles, as bits.
fn run(form: DissipationForm, ramp: f64, floor: bool) -> Vec<u64> {
    let mut cfg = Config::default();
    cfg.system.n_bubbles = 64;
    // wet, so that some bubbles are held by shallow contacts only
    cfg.system.phi = 0.85;
    cfg.shear.rate = 1e-2;
    cfg.shear.transient = 0.0;
    cfg.dynamics.dissipation = form;
    cfg.dynamics.drag_ramp = ramp;
    cfg.dynamics.drag_floor = floor;
    let (foam, _) = packing::generate(&cfg.packing_spec(), &mut |_, _, _| {}).unwrap();
    let mut sim = Simulation::new(&foam, &cfg).unwrap();
    sim.run_until(0.3).unwrap();
    let mut bits: Vec<u64> = sim
        .state
        .pos
        .iter()
        .flat_map(|p| [p[0].to_bits(), p[1].to_bits()])
        .collect();
    bits.push(sim.model.inter.energy.to_bits());
    bits.push(sim.counters().rhs_evaluations);
    bits
}

#[test]
fn at_a_zero_ramp_the_floor_changes_nothing() {
    for form in [DissipationForm::MeanField, DissipationForm::Local] {
        assert_eq!(
            run(form, 0.0, true),
            run(form, 0.0, false),
            "{form}: the floor moved a bit at drag_ramp = 0"
        );
        assert_ne!(
            run(form, 0.1, true),
            run(form, 0.1, false),
            "{form}: with a ramp the floor should change the motion"
        );
    }
}
