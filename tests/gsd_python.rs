//! `trajectory.gsd` read back by the real Python readers: the `gsd` package (positions,
//! diameters, types, box, frame count and log scalars against the run's own CSV files; a
//! run killed with SIGKILL still leaves a readable trajectory) and freud (a periodic
//! neighbour query of a run between plates finds every contact and no pair across the
//! plates).
//!
//! They need python3 with gsd, numpy, freud and ovito, so they are `#[ignore]`d: `cargo test`
//! reports them as ignored where those are missing, and `.ci/run`, which installs them,
//! runs them with `cargo test --release --test gsd_python -- --ignored`.

use foam::io::run_folder;
use std::path::Path;
use std::process::{Command, Stdio};

fn python(args: &[&str]) -> std::process::Output {
    Command::new("python3")
        .args(args)
        .output()
        .expect("python3 on the PATH (pip install gsd numpy freud-analysis)")
}

/// Runs `tests/python/check_gsd.py` on `gsd` against `expected` (written into `scratch`).
fn check_trajectory(
    gsd: &std::path::Path,
    expected: &serde_json::Value,
    scratch: &std::path::Path,
) {
    let exp_path = scratch.join("expected.json");
    std::fs::write(&exp_path, expected.to_string()).unwrap();
    let checker = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/python/check_gsd.py");
    let o = python(&[checker, gsd.to_str().unwrap(), exp_path.to_str().unwrap()]);
    assert!(
        o.status.success(),
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// The expected frame of a configuration: centred positions, diameters, type ids, box.
fn frame_json(foam: &foam::model::Foam, strain: f64) -> serde_json::Value {
    let (lx, ly) = (foam.bx.lx, foam.bx.ly);
    serde_json::json!({
        "position": foam.pos.iter().map(|p| vec![foam.bx.wrap_x(p[0]) - 0.5 * lx, p[1] - 0.5 * ly, 0.0]).collect::<Vec<_>>(),
        "diameter": foam.radii.iter().map(|r| 2.0 * r).collect::<Vec<_>>(),
        "typeid": foam.kinds.iter().map(|k| foam::simulation::outputs::typeid(*k)).collect::<Vec<_>>(),
        "box": [lx, ly + foam::simulation::outputs::plate_padding(&foam.radii), 0.0, 0.0, 0.0, 0.0],
        "log": { "foam/strain": strain, "foam/plate_gap": ly },
        "particle_log_sums": { "foam/energy": "foam/energy" },
    })
}

#[test]
#[ignore = "needs python3 with gsd, numpy and freud (pip install gsd numpy freud-analysis); run with --ignored"]
fn trajectory_round_trips_through_the_python_gsd_reader() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let status = Command::new(env!("CARGO_BIN_EXE_foam"))
        .args(["run", "-q", "--out", out.to_str().unwrap()])
        .args(["--set", "system.n_bubbles=36", "--set", "shear.rate=1e-2"])
        .args(["--set", "shear.strain=0.4", "--set", "shear.transient=0.1"])
        .args(["--set", "output.trajectory_interval=0.05"])
        .status()
        .unwrap();
    assert!(status.success());
    let first = foam::io::files::read_foam_csv(&out.join(run_folder::START)).unwrap();
    let last = foam::io::files::read_foam_csv(&out.join(run_folder::FINAL)).unwrap();
    let expected = serde_json::json!({
        "frames": 11,
        "N": 36,
        "types": ["interior", "bottom", "top"],
        "first": frame_json(&first, 0.0),
        "last": frame_json(&last, 0.5),
    });
    check_trajectory(&out.join(run_folder::TRAJECTORY), &expected, dir.path());
}

/// Lees–Edwards: the box has HOOMD's tilt factor `xy` (the images' offset over `L_y`),
/// and each position is its image inside the tilted box, as HOOMD keeps particles.
#[test]
#[ignore = "needs python3 with gsd, numpy and freud (pip install gsd numpy freud-analysis); run with --ignored"]
fn a_lees_edwards_trajectory_has_the_tilted_box() {
    use foam::simulation::outputs::{hoomd_image, hoomd_tilt};
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let status = Command::new(env!("CARGO_BIN_EXE_foam"))
        .args(["run", "-q", "--out", out.to_str().unwrap()])
        .args(["--set", "system.boundary=lees-edwards"])
        .args(["--set", "system.n_bubbles=36", "--set", "shear.rate=1e-2"])
        .args(["--set", "shear.strain=0.7", "--set", "shear.transient=0.0"])
        .args(["--set", "output.trajectory_interval=0.1"])
        .status()
        .unwrap();
    assert!(status.success());
    let frame = |foam: &foam::model::Foam, strain: f64| {
        let xy = hoomd_tilt(&foam.bx);
        serde_json::json!({
            "position": foam.pos.iter().map(|&p| {
                let (q, _) = hoomd_image(&foam.bx, xy, p);
                vec![q[0], q[1], 0.0]
            }).collect::<Vec<_>>(),
            "diameter": foam.radii.iter().map(|r| 2.0 * r).collect::<Vec<_>>(),
            "typeid": vec![0; foam.len()],
            "box": [foam.bx.lx, foam.bx.ly, 0.0, xy, 0.0, 0.0],
            "log": { "foam/strain": strain },
        })
    };
    let first = foam::io::files::read_foam_csv(&out.join(run_folder::START)).unwrap();
    let last = foam::io::files::read_foam_csv(&out.join(run_folder::FINAL)).unwrap();
    // strain 0.7 of a square box: the offset is past half the width and wraps
    assert!(hoomd_tilt(&last.bx) < 0.0 && last.bx.tilt > 0.0);
    let expected = serde_json::json!({
        "frames": 8,
        "N": 36,
        "types": ["interior", "bottom", "top"],
        "first": frame(&first, 0.0),
        "last": frame(&last, 0.7),
    });
    check_trajectory(&out.join(run_folder::TRAJECTORY), &expected, dir.path());
}

#[test]
#[ignore = "needs python3 with gsd, numpy and freud (pip install gsd numpy freud-analysis); run with --ignored"]
fn a_killed_run_leaves_a_readable_trajectory() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let traj = out.join(run_folder::TRAJECTORY);
    let mut child = Command::new(env!("CARGO_BIN_EXE_foam"))
        .args(["run", "-q", "--out", out.to_str().unwrap()])
        .args([
            "--set",
            "system.n_bubbles=100",
            "--set",
            "shear.strain=1000",
        ])
        .args(["--set", "output.trajectory_interval=0.002"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // wait until a few dozen frames are on disk, then kill without warning
    let t0 = std::time::Instant::now();
    while std::fs::metadata(&traj).map_or(0, |m| m.len()) < 200_000 {
        assert!(t0.elapsed().as_secs() < 120, "trajectory did not grow");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap(); // SIGKILL on Unix
    child.wait().unwrap();
    let script = "import sys, gsd.hoomd, numpy\n\
                  t = gsd.hoomd.open(sys.argv[1], 'r')\n\
                  assert len(t) >= 2, len(t)\n\
                  for f in t:\n\
                  \x20   assert f.particles.N == 100\n\
                  \x20   assert numpy.isfinite(f.particles.position).all()\n\
                  s = [f.log['foam/strain'][0] for f in t]\n\
                  assert all(b > a for a, b in zip(s, s[1:])), s\n\
                  print(len(t))\n";
    let o = python(&["-c", script, traj.to_str().unwrap()]);
    assert!(
        o.status.success(),
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Between plates a periodic reader must see the plates as walls: freud's neighbour query
/// (periodic in both directions, as GSD boxes are) of every frame finds exactly the
/// overlapping pairs the run counted (`foam/contacts`) and none whose minimum image crosses
/// the plates.
#[test]
#[ignore = "needs python3 with gsd, numpy and freud (pip install gsd numpy freud-analysis); run with --ignored"]
fn freud_finds_the_contacts_and_no_pair_across_the_plates() {
    plate_run_passes("check_freud.py");
}

/// OVITO, which users open trajectories with, sees the plates as walls too: its periodic
/// cell is taller than the plate gap, and its cutoff neighbour finder finds the counted
/// contacts and no pair across the plates.
#[test]
#[ignore = "needs python3 with ovito and numpy (pip install ovito); run with --ignored"]
fn ovito_finds_the_contacts_and_no_pair_across_the_plates() {
    plate_run_passes("check_ovito.py");
}

/// A default run between plates (strain 0.2, a frame every 0.05) whose trajectory the
/// checker script `tests/python/<checker>` accepts.
fn plate_run_passes(checker: &str) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let status = Command::new(env!("CARGO_BIN_EXE_foam"))
        .args(["run", "-q", "--out", out.to_str().unwrap()])
        .args(["--set", "shear.strain=0.2", "--set", "shear.transient=0.0"])
        .args(["--set", "output.trajectory_interval=0.05"])
        .status()
        .unwrap();
    assert!(status.success());
    let script = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/python")
        .join(checker);
    let traj = out.join(run_folder::TRAJECTORY);
    let o = python(&[script.to_str().unwrap(), traj.to_str().unwrap()]);
    assert!(
        o.status.success(),
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}
