//! The quasistatic regime: the default integrator leaves no spurious micro-drops at a low
//! rate (where a loose BS3 does), and athermal quasistatic shear follows the slow-rate
//! elastic branch, relaxes every step and resumes exactly.

mod common;

use common::{comparable as read, foam, run_args};
use foam::dynamics::integrate::Method;
use foam::io::config::Config;
use foam::io::run_folder;
use foam::model::packing;
use foam::model::Foam;
use foam::protocol::aqs::AqsSpec;
use foam::protocol::Spec;
use foam::simulation::Simulation;
use std::path::Path;
use std::process::Command;

fn packed(n: usize) -> (Config, Foam) {
    let mut cfg = Config::default();
    cfg.system.n_bubbles = n;
    cfg.shear.transient = 0.0;
    cfg.output.trajectory_interval = 0.0;
    let (f, _) = packing::generate(&cfg.packing_spec(), &mut |_, _, _| {}).unwrap();
    (cfg, f)
}

/// Drops shorter than 2 tau_d releasing less than 1e-3 E_b: at rate 1e-5 a real event
/// lasts tens of tau_d and releases about E_b, so these are zig-zags of the integrator.
fn micro_drops(cfg: &Config, foam: &Foam) -> usize {
    let mut sim = Simulation::new(foam, cfg).unwrap();
    sim.run_until(cfg.shear.strain).unwrap();
    let e_b = sim.e_b();
    sim.measurements
        .drops
        .drops()
        .iter()
        .filter(|d| d.duration_tau() < 2.0 && d.delta_e_over_eb(e_b) < 1e-3)
        .count()
}

#[test]
fn default_integrator_leaves_no_micro_drops_at_rate_1e_5() {
    let (mut cfg, f) = packed(144);
    cfg.shear.rate = 1e-5;
    cfg.shear.strain = 0.4;
    assert_eq!(cfg.integrator.method, Method::Rkc);
    let default = micro_drops(&cfg, &f);
    cfg.integrator.method = Method::Bs3;
    cfg.integrator.tol = 1e-3;
    let loose = micro_drops(&cfg, &f);
    assert!(
        loose >= 3,
        "BS3 at tol 1e-3 should zig-zag here ({loose} micro-drops): the test lost its power"
    );
    assert!(
        default <= 1,
        "{default} micro-drops with the default integrator"
    );
}

/// Energy on a strain grid under `cfg`.
fn energies(cfg: &Config, foam: &Foam, grid: &[f64]) -> Vec<f64> {
    let mut sim = Simulation::new(foam, cfg).unwrap();
    grid.iter()
        .map(|&g| {
            sim.run_until(g).unwrap();
            sim.model.inter.energy
        })
        .collect()
}

#[test]
fn aqs_follows_the_slow_rate_elastic_branch() {
    let (mut cfg, f) = packed(64);
    let grid = [0.0, 5e-4, 1e-3, 1.5e-3, 2e-3];
    cfg.shear.strain = 2e-3;
    cfg.shear.rate = 1e-6;
    let slow = energies(&cfg, &f, &grid);
    cfg.shear.spec = Spec::Aqs(AqsSpec {
        aqs_step: 1e-4,
        aqs_force_tol: 1e-8,
        ..AqsSpec::default()
    });
    cfg.dynamics.background_drag = foam::io::config::AQS_BACKGROUND_DRAG;
    let aqs = energies(&cfg, &f, &grid);
    let change = (aqs[4] - aqs[0]).abs();
    assert!(change > 0.0);
    for (k, (a, s)) in aqs.iter().zip(&slow).enumerate() {
        assert!(
            (a - s).abs() < 0.02 * change,
            "strain {}: AQS E = {a}, rate 1e-6 E = {s} (change over the branch {change})",
            grid[k]
        );
    }
    // elastic: smooth in strain, the second differences of E of one sign and size
    let d2: Vec<f64> = (1..4)
        .map(|k| aqs[k + 1] - 2.0 * aqs[k] + aqs[k - 1])
        .collect();
    assert!(
        d2.iter().all(|&x| x > 0.0) || d2.iter().all(|&x| x < 0.0),
        "{d2:?}"
    );
}

fn aqs_args(out: &Path, method: &str) -> Vec<String> {
    run_args(
        out,
        &[
            "system.n_bubbles=64",
            "shear.protocol=aqs",
            &format!("shear.aqs_method={method}"),
            "shear.aqs_step=1e-3",
            "shear.strain=0.3",
            "shear.transient=0.05",
            "output.checkpoint_interval=0.05",
            "output.trajectory_interval=0.01",
        ],
    )
}

/// A column of a CSV file as numbers.
fn column(path: &Path, name: &str) -> Vec<f64> {
    let mut rows = csv::Reader::from_path(path).unwrap();
    let k = rows
        .headers()
        .unwrap()
        .iter()
        .position(|h| h == name)
        .unwrap();
    rows.records()
        .map(|r| r.unwrap()[k].parse().unwrap())
        .collect()
}

#[test]
fn aqs_relaxes_every_step_and_resumes_exactly() {
    for method in ["dynamics", "continuation"] {
        let d = tempfile::tempdir().unwrap();
        let (a, b) = (d.path().join("a"), d.path().join("b"));
        let o = foam(&aqs_args(&a, method));
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let forces = column(&a.join(run_folder::AQS), "max_force");
        // the continuation lets a rattler (outside the rigid network) keep up to ten
        // times the tolerance
        let limit = if method == "dynamics" { 1e-6 } else { 1e-5 };
        assert!(forces.iter().all(|&f| f < limit), "{method}: {forces:?}");
        assert!(column(&a.join(run_folder::AQS), "relax_time")
            .iter()
            .all(|&t| t >= 0.0));
        // one row per strain step (transient 0.05 + strain 0.3); the continuation adds
        // the last stable state before each instability it located
        if method == "dynamics" {
            assert_eq!(forces.len(), 350);
        } else {
            assert!(forces.len() > 350, "{}", forces.len());
        }

        let o = Command::new(env!("CARGO_BIN_EXE_foam"))
            .args(aqs_args(&b, method))
            .env("FOAM_ABORT_AFTER_CHECKPOINT", "2,20")
            .output()
            .unwrap();
        assert!(!o.status.success(), "the run was not aborted");
        let o = foam(&["run", "-q", "--resume", b.to_str().unwrap()]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        for file in [
            run_folder::FINAL,
            run_folder::TIMESERIES,
            run_folder::DROPS,
            run_folder::T1S,
            run_folder::AQS,
            run_folder::EVENTS,
            run_folder::TRAJECTORY,
            foam::io::summary::FILE,
        ] {
            assert!(
                read(&a, file) == read(&b, file),
                "{method}: {file} differs after resume"
            );
        }
    }
}

/// MODEL.md §10: the continuation sees the minima and events of dynamics-only AQS. 64 bubbles,
/// seed 1, strain 0 to 0.03 in steps of 1e-5, one event near 0.02498: the dynamics
/// records the last state before it within a step, the continuation within its resolution
/// (1e-6); the minima before and after it are the same.
#[test]
fn continuation_finds_the_minima_and_events_of_dynamics_aqs() {
    let d = tempfile::tempdir().unwrap();
    let run = |method: &str| {
        let out = d.path().join(method);
        let o = foam(&run_args(
            &out,
            &[
                "system.n_bubbles=64",
                "shear.protocol=aqs",
                &format!("shear.aqs_method={method}"),
                "shear.aqs_step=1e-5",
                "shear.strain=0.03",
                "shear.transient=0",
                "output.trajectory_interval=0",
            ],
        ));
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        out
    };
    let (dynamics, continuation) = (run("dynamics"), run("continuation"));
    let drops = |dir: &Path| {
        let start = column(&dir.join(run_folder::DROPS), "start_strain");
        let de = column(&dir.join(run_folder::DROPS), "delta_e");
        start.into_iter().zip(de).collect::<Vec<_>>()
    };
    let (a, b) = (drops(&dynamics), drops(&continuation));
    assert_eq!(a.len(), 1, "{a:?}");
    assert_eq!(b.len(), 1, "{b:?}");
    let ((sa, ea), (sb, eb)) = (a[0], b[0]);
    assert!(sb >= sa - 1e-6 && sb <= sa + 1e-5 + 1e-6, "{sa} {sb}");
    // the dynamics' drop starts up to a step earlier and ends up to a step later, on
    // branches of slope dE/dgamma ~ 0.4
    assert!((ea - eb).abs() < 2.0 * 0.4 * 1e-5 + 1e-6 * ea, "{ea} {eb}");
    // the same minima: on the common strains, before the event and at the end
    let series = |dir: &Path| {
        let s = column(&dir.join(run_folder::AQS), "strain");
        let e = column(&dir.join(run_folder::AQS), "energy");
        s.into_iter().zip(e).collect::<Vec<_>>()
    };
    let (sa_rows, sb_rows) = (series(&dynamics), series(&continuation));
    let mut common = 0;
    for &(s, e) in &sa_rows {
        if let Some(&(_, f)) = sb_rows.iter().find(|(t, _)| (t - s).abs() < 1e-12) {
            assert!((e - f).abs() < 1e-8 * e.abs(), "strain {s}: E {e} and {f}");
            common += 1;
        }
    }
    assert!(common > 2000, "{common} common strains");
    assert!((sa_rows.last().unwrap().0 - 0.03).abs() < 1e-12);
    assert!((sb_rows.last().unwrap().0 - 0.03).abs() < 1e-12);
}

/// Regression (2026-12-17): with seed 2 and `aqs_step = 4e-4` the relaxation of the step
/// to strain 0.332 settled on an orbit that hopped for 1.9 million integration steps at a
/// largest force of 6e-6 (the tolerance is 1e-6) with the energy constant to 16 digits, so
/// the energy check that undoes uphill steps never fired. A relaxation step that goes
/// nowhere or back to where the one before started is now shortened, and a step undone by
/// the energy check makes RKC estimate its stiffness afresh; this run finishes, every step
/// relaxed well within `aqs_max_relax`.
#[test]
fn an_aqs_relaxation_does_not_settle_on_an_orbit() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("orbit");
    let o = foam(&run_args(
        &out,
        &[
            "system.seed=2",
            "shear.protocol=aqs",
            "shear.aqs_step=4e-4",
            "shear.aqs_max_relax=2e5",
            "shear.transient=0.5",
            "shear.strain=0.0004",
            "output.trajectory_interval=0",
            "output.checkpoint_interval=0.1",
        ],
    ));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut rows = csv::Reader::from_path(out.join(run_folder::AQS)).unwrap();
    let headers = rows.headers().unwrap().clone();
    let relax = headers.iter().position(|h| h == "relax_time").unwrap();
    let longest = rows
        .records()
        .map(|r| r.unwrap()[relax].parse::<f64>().unwrap())
        .fold(0.0, f64::max);
    assert!(longest < 2e5, "{longest}");
}
