//! Lees–Edwards boundaries (`system.boundary = "lees-edwards"`) from `foam run`: every
//! protocol that has no plate to drive runs, with no plate bubbles and a positive stress;
//! a killed and resumed run equals an uninterrupted one; what cannot run is refused.

mod common;

use common::{foam, ok, run_args};
use foam::io::run_folder;
use std::path::Path;

const LE: &str = "system.boundary=lees-edwards";

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join(foam::io::summary::FILE)).unwrap())
        .unwrap()
}

#[test]
fn rate_aqs_and_oscillation_run_without_plates() {
    let d = tempfile::tempdir().unwrap();
    let cases: [(&str, &[&str]); 3] = [
        ("rate", &["shear.strain=0.3", "shear.transient=0.1"]),
        (
            "aqs",
            &[
                "shear.protocol=aqs",
                "shear.aqs_step=1e-3",
                "shear.strain=0.05",
                "shear.transient=0.0",
            ],
        ),
        (
            "oscillatory",
            &[
                "shear.protocol=oscillatory",
                "shear.amplitude=0.02",
                "shear.frequency=0.05",
                "shear.strain=0.16",
                "shear.transient=0.0",
            ],
        ),
    ];
    for (name, sets) in cases {
        let out = d.path().join(name);
        let mut all = vec![LE, "system.n_bubbles=64"];
        all.extend_from_slice(sets);
        ok(&foam(&run_args(&out, &all)));
        let s = summary(&out);
        assert_eq!(s["boundary"], "lees-edwards", "{name}");
        assert_eq!(s["n_top"], 0, "{name}");
        assert_eq!(s["n_bottom"], 0, "{name}");
        assert_eq!(s["e_b_plates"], 0.0, "{name}");
        // steady shear holds a positive stress (an oscillation averages to about 0)
        let stress = s["stress_xy_mean"].as_f64().unwrap();
        assert!(stress.is_finite(), "{name}: {stress}");
        assert!(name == "oscillatory" || stress > 0.0, "{name}: {stress}");
        // the final state is in the primary cell, with the images' offset
        let fin = foam::io::files::read_foam_csv(&out.join(run_folder::FINAL)).unwrap();
        assert!(fin.bx.periodic_y(), "{name}");
        assert!(fin.pos.iter().all(|p| p[1] >= 0.0 && p[1] < fin.bx.ly));
        if name != "oscillatory" {
            let strain = s["strain_measured"].as_f64().unwrap();
            let total = strain + if name == "rate" { 0.1 } else { 0.0 };
            assert!(
                (fin.bx.tilt - total * fin.bx.ly).abs() < 1e-9,
                "{name}: {}",
                fin.bx.tilt
            );
        }
    }
    // the oscillation's moduli: the jammed foam stores energy
    let osc = summary(&d.path().join("oscillatory"));
    assert!(osc["storage_modulus"].as_f64().unwrap() > 0.0, "{osc}");
}

#[test]
fn a_killed_and_resumed_lees_edwards_run_equals_an_uninterrupted_one() {
    let d = tempfile::tempdir().unwrap();
    let (a, b) = (d.path().join("a"), d.path().join("b"));
    let args = |out: &Path| {
        run_args(
            out,
            &[
                LE,
                "system.n_bubbles=100",
                "dynamics.dissipation=local",
                "shear.rate=1e-2",
                "shear.strain=1.0",
                "shear.transient=0.2",
                "output.checkpoint_interval=0.2",
                "output.trajectory_interval=0.02",
            ],
        )
    };
    ok(&foam(&args(&a)));
    common::crash_and_resume(&args(&b), &b, "2,50");
    common::same_files(
        &a,
        &b,
        &[
            run_folder::START,
            run_folder::FINAL,
            run_folder::TIMESERIES,
            run_folder::DROPS,
            run_folder::T1S,
            run_folder::EVENTS,
            run_folder::TRAJECTORY,
            foam::io::summary::FILE,
        ],
    );
}

#[test]
fn what_lees_edwards_cannot_run_is_refused() {
    let d = tempfile::tempdir().unwrap();
    // no plate to drive
    let o = foam(&run_args(
        &d.path().join("s"),
        &[LE, "shear.protocol=stress"],
    ));
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("system.boundary") && e.contains("stress"), "{e}");
    // a box too low for the minimum image across y
    let o = foam(&run_args(
        &d.path().join("low"),
        &[LE, "system.n_bubbles=20", "system.aspect=6"],
    ));
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("L_y"), "{e}");
}
