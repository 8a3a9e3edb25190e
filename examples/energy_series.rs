//! Shear a foam from the library's parts, without a configuration file or a run folder,
//! and read its energy in time from memory: 100 bubbles between plates, mean-field drag,
//! rate 1e-2 to strain 1 after a transient of 0.2.
//!
//! `cargo run --release --example energy_series`

use foam::dynamics::integrate::{self, Method, Settings, Tolerance};
use foam::dynamics::{MeanField, Model};
use foam::model::contacts::DEFAULT_SKIN;
use foam::model::packing::{self, PackingSpec};
use foam::protocol::rate::Rate;
use foam::simulation::recorder::Recorder;
use foam::simulation::{Plan, Simulation, Trigger};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let spec = PackingSpec {
        n_bubbles: 100,
        ..PackingSpec::default()
    };
    let (foam, _) = packing::generate(&spec, &mut |_, _, _| {})?;
    // drag ramp delta_w = 1e-4 (MODEL.md §4), contacts at R_i + R_j (reach 1)
    let law = Box::new(MeanField::default());
    let model = Model::new(&foam, 0.0, 1e-4, DEFAULT_SKIN, 1.0, law);
    let protocol = Box::new(Rate::new(1e-2, Tolerance::absolute(1e-3)));
    let integrator = integrate::new(Method::Rkc, Settings::default(), foam.len());
    let plan = Plan {
        transient: 0.2,
        strain: 1.0,
        ..Plan::default()
    };
    let mut sim = Simulation::from_parts(&foam, model, protocol, integrator, plan)?;
    sim.add_output(Box::new(Recorder::timeseries(Trigger::Every(0.05))));
    sim.run_until(1.2)?;
    sim.finish()?;

    println!("t (tau_d)  strain  E (F0 <R>)  stress_xy  measured");
    for r in &sim.output::<Recorder>().expect("added above").rows {
        println!(
            "{:9.2}  {:6.3}  {:10.5}  {:+.3e}  {}",
            r.t, r.strain, r.energy, r.stress_xy, r.measured
        );
    }
    let e_b = sim.e_b();
    let drops = sim.measurements.drops.drops();
    let counted = drops.iter().filter(|d| d.counted).count();
    println!("E_b = <E>/N_bub = {e_b:.4e}; {counted} energy drops in the measured part");
    Ok(())
}
