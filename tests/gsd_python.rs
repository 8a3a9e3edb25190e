//! `trajectory.gsd` read back by the `gsd` Python package (installed by `.ci/run`):
//! positions, diameters, types, box, frame count and log scalars against the run's own
//! CSV files, and a run killed with SIGKILL still leaves a readable trajectory.

use std::path::Path;
use std::process::{Command, Stdio};

fn python(args: &[&str]) -> std::process::Output {
    Command::new("python3")
        .args(args)
        .output()
        .expect("python3 on the PATH (pip install gsd numpy)")
}

/// `i,x,y,radius,kind` rows of a configuration CSV, after its `# lx=.. ly=..` line.
fn read_config(path: &Path) -> (f64, f64, Vec<(f64, f64, f64, String)>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let meta = lines.next().unwrap();
    let get = |k: &str| -> f64 {
        meta.split_whitespace()
            .find_map(|kv| kv.strip_prefix(&format!("{k}=")))
            .unwrap()
            .parse()
            .unwrap()
    };
    let (lx, ly) = (get("lx"), get("ly"));
    lines.next();
    let rows = lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (
                f[1].parse().unwrap(),
                f[2].parse().unwrap(),
                f[3].parse().unwrap(),
                f[4].to_string(),
            )
        })
        .collect();
    (lx, ly, rows)
}

fn frame_json(
    lx: f64,
    ly: f64,
    rows: &[(f64, f64, f64, String)],
    strain: f64,
) -> serde_json::Value {
    serde_json::json!({
        "position": rows.iter().map(|r| vec![r.0 - 0.5 * lx, r.1 - 0.5 * ly, 0.0]).collect::<Vec<_>>(),
        "diameter": rows.iter().map(|r| 2.0 * r.2).collect::<Vec<_>>(),
        "typeid": rows.iter().map(|r| match r.3.as_str() { "interior" => 0, "bottom" => 1, _ => 2 }).collect::<Vec<_>>(),
        "box": [lx, ly, 0.0, 0.0, 0.0, 0.0],
        "log": { "foam/strain": strain },
    })
}

#[test]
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
    let (lx, ly, first) = read_config(&out.join("start.csv"));
    let (_, _, last) = read_config(&out.join("final.csv"));
    let expected = serde_json::json!({
        "frames": 11,
        "N": 36,
        "types": ["interior", "bottom", "top"],
        "first": frame_json(lx, ly, &first, 0.0),
        "last": frame_json(lx, ly, &last, 0.5),
    });
    let exp_path = dir.path().join("expected.json");
    std::fs::write(&exp_path, expected.to_string()).unwrap();
    let checker = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/python/check_gsd.py");
    let o = python(&[
        checker,
        out.join("trajectory.gsd").to_str().unwrap(),
        exp_path.to_str().unwrap(),
    ]);
    assert!(
        o.status.success(),
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn a_killed_run_leaves_a_readable_trajectory() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let traj = out.join("trajectory.gsd");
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
