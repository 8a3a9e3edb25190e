//! The third drag law (`dynamics.dissipation = "constant-drag"`, Olsson & Teitel's RD0) in
//! whole runs: its integrators agree, and under quasistatic shear it follows the same
//! branch of minima as the other laws up to the first instability (the law shapes the
//! relaxation, not the minima).

use foam::dynamics::integrate::Method;
use foam::dynamics::DissipationForm;
use foam::io::config::Config;
use foam::model::packing;
use foam::protocol::{ProtocolKind, Spec};
use foam::simulation::Simulation;

fn config(form: DissipationForm) -> Config {
    let mut cfg = Config::default();
    cfg.system.n_bubbles = 64;
    cfg.shear.rate = 1e-2;
    cfg.shear.transient = 0.0;
    cfg.dynamics.dissipation = form;
    cfg
}

/// The energy after strain 0.2 at rate 1e-2 by RKC, ROS34PW2 and BS3 (tight tolerance):
/// the explicit, the linearly implicit (with the law's `W = I + c H`) and the reference.
#[test]
fn its_integrators_agree() {
    let energies: Vec<f64> = [Method::Rkc, Method::Ros34pw2, Method::Bs3]
        .into_iter()
        .map(|method| {
            let mut cfg = config(DissipationForm::ConstantDrag);
            cfg.integrator.method = method;
            cfg.integrator.tol = 1e-6;
            let (foam, _) = packing::generate(&cfg.packing_spec(), &mut |_, _, _| {}).unwrap();
            let mut sim = Simulation::new(&foam, &cfg).unwrap();
            sim.run_until(0.2).unwrap();
            sim.model.inter.energy
        })
        .collect();
    for e in &energies[..2] {
        assert!((e - energies[2]).abs() < 1e-4 * energies[2], "{energies:?}");
    }
}

/// Under AQS by continuation each state before the first instability is a minimum on the
/// branch the start lies on, whatever the law: the energies of constant drag and
/// mean-field agree there to round-off, and both locate the instability at the same strain
/// (off the grid of `aqs_step`) and state. The law shapes the relaxation that follows, so
/// the minima after it differ.
#[test]
fn quasistatically_it_follows_the_branch_of_the_other_laws() {
    let series = |form| {
        let mut cfg = config(form);
        cfg.shear.spec = Spec::default_of(ProtocolKind::Aqs);
        cfg.shear.strain = 0.05;
        let cfg = Config::from_toml_str(&toml::to_string(&cfg).unwrap(), &[]).unwrap();
        let (foam, _) = packing::generate(&cfg.packing_spec(), &mut |_, _, _| {}).unwrap();
        let mut sim = Simulation::new(&foam, &cfg).unwrap();
        let mut out = Vec::new();
        while !sim.done(0.05) {
            sim.step(0.05).unwrap();
            out.push((sim.state.strain, sim.model.inter.energy));
        }
        out
    };
    let (a, b) = (
        series(DissipationForm::ConstantDrag),
        series(DissipationForm::MeanField),
    );
    let on_grid = |g: f64| ((g / 1e-4).round() * 1e-4 - g).abs() < 1e-12;
    let first = a
        .iter()
        .position(|x| !on_grid(x.0))
        .expect("an instability");
    assert!(first >= 10, "states on the first branch: {first}");
    // up to the instability, located at the same strain, the same minima
    for (x, y) in a[..=first].iter().zip(&b) {
        assert_eq!(x.0, y.0);
        assert!((x.1 - y.1).abs() < 1e-12 * x.1, "{x:?} vs {y:?}");
    }
    let (x, y) = (a[first + 1], b[first + 1]);
    assert!(
        (x.1 - y.1).abs() > 1e-6,
        "relaxed by different laws to different minima: {x:?} vs {y:?}"
    );
}
