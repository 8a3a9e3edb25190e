//! Stress-controlled shear (`shear.protocol = "stress"`): the plate's force balance on
//! constructed foams, creep below the yield stress and flow above it, exact resume.

mod common;

use foam::io::config::Config;
use foam::io::run_folder;
use foam::model::geometry::SimBox;
use foam::model::{Foam, Kind};
use foam::simulation::Simulation;

/// `foam run` into `out` under a constant applied `stress`, with the keys `sets`; its
/// summary.json.
fn run_under_stress(out: &std::path::Path, stress: f64, sets: &[&str]) -> serde_json::Value {
    let stress = format!("shear.stress={stress}");
    let mut all = vec!["shear.protocol=stress", stress.as_str()];
    all.extend_from_slice(sets);
    common::ok(&common::foam(&common::run_args(out, &all)));
    serde_json::from_str(&std::fs::read_to_string(out.join(foam::io::summary::FILE)).unwrap())
        .unwrap()
}

fn stress_config(stress: f64, drag: f64, duration: f64, strain: f64) -> Config {
    let text = format!(
        "version = 1\n[shear]\nprotocol = \"stress\"\nstress = {stress:e}\nplate_drag = {drag:e}\n\
         duration = {duration:e}\ntransient = 0.0\nstrain = {strain:e}\n[output]\ninterval = 1e-2\n"
    );
    Config::from_toml_str(&text, &[]).unwrap()
}

/// Plate bubbles that touch nothing: the foam holds nothing back, the plate moves at
/// `V = sigma / zeta`, the strain grows as `sigma t / (zeta L_y)` and an isolated interior
/// bubble follows the plate's affine flow.
#[test]
fn with_the_plates_alone_the_plate_moves_as_the_force_balance_says() {
    let bx = SimBox::new(20.0, 10.0);
    let foam = Foam {
        bx,
        pos: vec![[3.0, 0.5], [9.0, 9.5], [15.0, 9.5], [6.0, 4.0]],
        radii: vec![1.0; 4],
        kinds: vec![Kind::Bottom, Kind::Top, Kind::Top, Kind::Interior],
    };
    let (sigma, zeta) = (2e-3, 0.1);
    let v = sigma / zeta;
    // to a strain: the run lands on it
    let cfg = stress_config(sigma, zeta, 1e9, 0.3);
    let mut sim = Simulation::new(&foam, &cfg).unwrap();
    sim.run_until(0.3).unwrap();
    assert_eq!(sim.state.strain, 0.3);
    let t_expected = 0.3 * bx.ly / v;
    assert!(
        (sim.state.t - t_expected).abs() < 1e-9 * t_expected,
        "t {} vs {t_expected}",
        sim.state.t
    );
    let pos = &sim.state.pos;
    assert!((pos[1][0] - 9.0 - v * sim.state.t).abs() < 1e-9);
    assert!((pos[2][0] - 15.0 - v * sim.state.t).abs() < 1e-9);
    assert_eq!(pos[0], [3.0, 0.5]);
    // affine: x grows by gamma y
    assert!((pos[3][0] - 6.0 - 0.3 * 4.0).abs() < 1e-9, "{:?}", pos[3]);
    assert!((sim.model.shear().rate - v / bx.ly).abs() < 1e-15);
    // to a duration: the run ends there, short of its strain
    let cfg = stress_config(sigma, zeta, 100.0, 10.0);
    let mut sim = Simulation::new(&foam, &cfg).unwrap();
    sim.run_until(10.0).unwrap();
    assert_eq!(sim.state.t, 100.0);
    let expected = v * 100.0 / bx.ly;
    assert!(
        (sim.state.strain - expected).abs() < 1e-9 * expected,
        "{} vs {expected}",
        sim.state.strain
    );
}

/// A foam below its yield stress deforms, creeps and stops (the run ends at its duration,
/// short of its strain); well above it the foam flows at a steady rate, with the applied
/// stress shared between the plate's drag `zeta V` and the foam.
#[test]
fn a_foam_creeps_and_stops_below_the_yield_stress_and_flows_above_it() {
    let d = tempfile::tempdir().unwrap();
    let run = |name: &str, stress: f64| {
        let out = d.path().join(name);
        let sets = [
            "system.n_bubbles=64",
            "shear.duration=2e4",
            "shear.transient=0.3",
            "shear.strain=1.0",
        ];
        (run_under_stress(&out, stress, &sets), out)
    };
    let (creep, out) = run("creep", 1e-3);
    assert_eq!(creep["protocol"], "stress");
    assert_eq!(creep["time_end"].as_f64(), Some(2e4));
    let ts = std::fs::read_to_string(out.join(run_folder::TIMESERIES)).unwrap();
    let rows: Vec<Vec<f64>> = ts
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    let last = rows.last().unwrap();
    // it moved (the foam is elastic, G ~ 0.1), then stopped well short of the transient
    assert!(
        last[1] > 1e-3 && last[1] < 0.1,
        "final strain {} of the creeping run",
        last[1]
    );
    let rate = creep["rate_measured"].as_f64().unwrap();
    assert!((0.0..0.1 / 2e4).contains(&rate), "creep rate {rate}");

    // above it: flowing, faster under a larger stress
    let (slow, _) = run("slow", 0.016);
    let (fast, _) = run("fast", 0.03);
    let rate = |s: &serde_json::Value| s["rate_measured"].as_f64().unwrap();
    assert!(slow["time_end"].as_f64().unwrap() < 2e4);
    assert!(
        rate(&slow) > 1e-4 && rate(&fast) > 1.5 * rate(&slow) && rate(&fast) < 0.1,
        "rates {} and {}",
        rate(&slow),
        rate(&fast)
    );
    // the foam carries part of the applied stress (the plate's drag and, at these rates,
    // the mean-field drag against the plate's flow carry the rest)
    for (s, applied) in [(&slow, 0.016), (&fast, 0.03)] {
        let foam_stress = s["stress_xy_mean"].as_f64().unwrap();
        assert!(
            foam_stress > 0.1 * applied && foam_stress < applied,
            "{foam_stress} under {applied}"
        );
    }
}

#[test]
fn a_stress_controlled_run_resumes_exactly() {
    let d = tempfile::tempdir().unwrap();
    let sets = [
        "system.n_bubbles=36",
        "shear.protocol=stress",
        "shear.stress=0.02",
        "shear.transient=0.1",
        "shear.strain=0.4",
        "output.checkpoint_interval=0.1",
    ];
    let a = d.path().join("a");
    common::ok(&common::foam(&common::run_args(&a, &sets)));
    let b = d.path().join("b");
    common::crash_and_resume(&common::run_args(&b, &sets), &b, "2,3");
    common::same_files(
        &a,
        &b,
        &[
            run_folder::FINAL,
            run_folder::TIMESERIES,
            run_folder::DROPS,
            foam::io::summary::FILE,
        ],
    );
}

/// Under local drag too: a small stress stops, a large one flows (the plate's contacts
/// add their drag to its balance).
#[test]
fn local_drag_creeps_and_flows_under_stress_control() {
    let d = tempfile::tempdir().unwrap();
    let run = |name: &str, stress: f64| {
        let sets = [
            "system.n_bubbles=36",
            "dynamics.dissipation=local",
            "shear.duration=1e4",
            "shear.transient=0.2",
            "shear.strain=0.5",
        ];
        let s = run_under_stress(&d.path().join(name), stress, &sets);
        (
            s["time_end"].as_f64().unwrap(),
            s["strain_end"].as_f64().unwrap(),
        )
    };
    let (t, strain) = run("creep", 1e-3);
    assert!(t == 1e4 && strain > 1e-3 && strain < 0.1, "{t} {strain}");
    let (t, strain) = run("flow", 0.03);
    assert!(t < 1e4 && strain == 0.7, "{t} {strain}");
}
