//! `foam sweep`: a 2 x 2 x 2-seed sweep runs, a second invocation does nothing, deleting one
//! point's outputs makes only that point run again, a killed point resumes, and the Slurm
//! script is valid bash that runs one point from anywhere, refuses a changed sweep file,
//! and `collect` fails on a missing point and reports extra ones.

use foam::io::run_folder;
use std::path::Path;
mod common;

use std::process::{Command, Output};

fn foam(dir: &Path, args: &[&str]) -> Output {
    let o = common::foam_in(Some(dir), args);
    common::ok(&o);
    o
}

fn lines_with(o: &Output, word: &str) -> usize {
    let text = String::from_utf8_lossy(&o.stdout).to_string() + &String::from_utf8_lossy(&o.stderr);
    text.lines().filter(|l| l.ends_with(word)).count()
}

const SWEEP: &str = r#"
dir = "out"
seeds = 2
[base]
system.n_bubbles = 36
shear.strain = 0.3
shear.transient = 0.1
[vary]
"shear.rate" = { log = [1e-2, 3e-2], n = 2 }
"system.phi" = [1.0, 0.9]
"#;

#[test]
fn sweep_runs_skips_reruns_and_writes_a_slurm_array() {
    let d = tempfile::tempdir().unwrap();
    std::fs::write(d.path().join("s.toml"), SWEEP).unwrap();
    let o = foam(d.path(), &["sweep", "s.toml", "--jobs", "2"]);
    assert_eq!(lines_with(&o, ": ran"), 8);
    let point = d.path().join("out/rate=0.01_phi=0.9/seed=2");
    let summary = std::fs::read_to_string(point.join(foam::io::summary::FILE)).unwrap();
    assert!(summary.contains("\"seed\": 2") && summary.contains("\"phi\": 0.9"));

    let o = foam(d.path(), &["sweep", "s.toml"]);
    assert_eq!(lines_with(&o, ": done already"), 8);
    assert_eq!(
        std::fs::read_to_string(point.join(foam::io::summary::FILE)).unwrap(),
        summary
    );

    std::fs::remove_dir_all(&point).unwrap();
    let o = foam(d.path(), &["sweep", "s.toml"]);
    assert_eq!(
        (lines_with(&o, ": ran"), lines_with(&o, ": done already")),
        (1, 7)
    );
    // the same seed and parameters give the same numbers again
    let again = std::fs::read_to_string(point.join(foam::io::summary::FILE)).unwrap();
    let strip = |s: &str| {
        s.lines()
            .filter(|l| !l.contains("wall_seconds") && !l.contains("peak_memory_bytes"))
            .collect::<String>()
    };
    assert_eq!(strip(&again), strip(&summary));

    let o = foam(d.path(), &["sweep", "collect", "s.toml"]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("4 groups"));
    let table = std::fs::read_to_string(d.path().join("out/analysis/sweep.csv")).unwrap();
    assert_eq!(table.lines().count(), 5, "{table}");

    foam(d.path(), &["sweep", "s.toml", "--slurm"]);
    let script = d.path().join("out/sweep.sbatch");
    let text = std::fs::read_to_string(&script).unwrap();
    assert!(text.contains("#SBATCH --array=0-7"), "{text}");
    let check = Command::new("bash")
        .arg("-n")
        .arg(&script)
        .status()
        .unwrap();
    assert!(check.success(), "bash -n failed");
    let first = d.path().join("out/rate=0.01_phi=1/seed=1");
    std::fs::remove_dir_all(&first).unwrap();
    // run from elsewhere, with the copy of the binary in out/.foam-bin
    assert!(d.path().join("out/.foam-bin/foam").is_file());
    let task = |id: &str| {
        Command::new("bash")
            .arg(&script)
            .current_dir("/")
            .env("SLURM_ARRAY_TASK_ID", id)
            .env_remove("FOAM")
            .output()
            .unwrap()
    };
    let o = task("0");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("ran"));
    assert!(first.join(foam::io::summary::FILE).is_file());
    let collect = d.path().join("out/collect.sbatch");
    let o = Command::new("bash")
        .arg(&collect)
        .current_dir("/")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    // a missing point fails collect (unless --partial), naming it
    std::fs::remove_dir_all(&first).unwrap();
    let o = common::foam_in(Some(d.path()), &["sweep", "collect", "s.toml"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("missing: out/rate=0.01_phi=1/seed=1") && err.contains("1 of 8"),
        "{err}"
    );
    foam(d.path(), &["sweep", "collect", "s.toml", "--partial"]);

    // a sweep file changed since the script was written is refused by every task; points
    // of the old file are reported as extra by collect
    let shrunk = SWEEP.replace("[1.0, 0.9]", "[1.0]");
    std::fs::write(d.path().join("s.toml"), shrunk).unwrap();
    let o = task("1");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("changed since its Slurm script"), "{err}");
    let o = common::foam_in(Some(d.path()), &["sweep", "collect", "s.toml", "--partial"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("out/rate=0.01_phi=0.9/seed=1 is no point"),
        "{err}"
    );
}

/// Regression: a finished point was reported "done already" after its sweep file changed,
/// so the old parameters were pooled under the new ones.
#[test]
fn a_changed_sweep_file_does_not_reuse_finished_points() {
    let d = tempfile::tempdir().unwrap();
    let sweep = |transient: f64| {
        format!("dir = \"out\"\nseeds = 1\n[base]\nsystem.n_bubbles = 36\nshear.strain = 0.1\nshear.transient = {transient:?}\n")
    };
    std::fs::write(d.path().join("s.toml"), sweep(0.1)).unwrap();
    foam(d.path(), &["sweep", "s.toml", "--jobs", "1"]);
    std::fs::write(d.path().join("s.toml"), sweep(0.2)).unwrap();
    let o = common::foam_in(Some(d.path()), &["sweep", "s.toml", "--jobs", "1"]);
    let text = String::from_utf8_lossy(&o.stderr).to_string() + &String::from_utf8_lossy(&o.stdout);
    assert_ne!(o.status.code(), Some(0), "{text}");
    assert!(
        text.contains("shear.transient = 0.1") && text.contains("shear.transient = 0.2"),
        "{text}"
    );
    // issue 27: `sweep collect` analysed the stale point where `sweep` refused it
    let o = common::foam_in(Some(d.path()), &["sweep", "collect", "--partial", "s.toml"]);
    let text = String::from_utf8_lossy(&o.stderr).to_string();
    assert_eq!(o.status.code(), Some(2), "{text}");
    assert!(text.contains("ran another configuration"), "{text}");
    // restored, the point is done again
    std::fs::write(d.path().join("s.toml"), sweep(0.1)).unwrap();
    let o = foam(d.path(), &["sweep", "s.toml", "--jobs", "1"]);
    assert_eq!(lines_with(&o, ": done already"), 1);
}

#[test]
fn bad_sweep_files_are_refused_with_the_reason() {
    let d = tempfile::tempdir().unwrap();
    for (text, needle) in [
        ("seeds = 0\n", "seeds = 0"),
        ("[vary]\n\"shear.rate\" = []\n", "vary.shear.rate"),
        (
            "[vary]\n\"shear.rate\" = { log = [0.0, 1.0], n = 2 }\n",
            "must be > 0",
        ),
        ("[vary]\n\"shear.rat\" = [1e-3]\n", "unknown field `rat`"),
        ("[vary]\n\"system.phi\" = [0.0]\n", "system.phi = 0"),
        ("speed = 1\n", "unknown key `speed`"),
        // issue 27: ignored, or silently overridden
        ("dir = 5\n", "dir = 5: expected a folder name in quotes"),
        ("", "an empty sweep file"),
        (
            "[vary]\n\"system.seed\" = [1, 2]\n",
            "system.seed is set by `seeds`",
        ),
        ("[base]\nsystem.seed = 4\n", "system.seed is set by `seeds`"),
        // issue 27: these panicked, aborted or allocated gigabytes, even with --list
        ("seeds = 9223372036854775807\n", "a count in [1, 1000000]"),
        ("seeds = 100000000000\n", "a count in [1, 1000000]"),
        (
            "seeds = 1000\n[vary]\n\"shear.rate\" = { log = [1e-4, 1e-2], n = 100000000 }\n",
            "n in [1, 1000000]",
        ),
        (
            "seeds = 1000\n[vary]\n\"shear.rate\" = { log = [1e-4, 1e-2], n = 10000 }\n",
            "more than 1000000 points (shear.rate: 10000 x seeds: 1000)",
        ),
    ] {
        std::fs::write(d.path().join("bad.toml"), text).unwrap();
        let o = Command::new(env!("CARGO_BIN_EXE_foam"))
            .current_dir(d.path())
            .args(["sweep", "--list", "bad.toml"])
            .output()
            .unwrap();
        let err = format!("{:#}", String::from_utf8_lossy(&o.stderr));
        assert_eq!(o.status.code(), Some(2), "{text}: {err}");
        assert!(err.contains(needle), "{text}: `{err}` lacks `{needle}`");
    }
}

#[test]
fn a_killed_point_resumes_to_the_same_files_as_an_uninterrupted_one() {
    let d = tempfile::tempdir().unwrap();
    let sweep = |dir: &str| {
        format!(
            "dir = \"{dir}\"\nseeds = 1\n[base]\nsystem.n_bubbles = 36\nshear.rate = 1e-2\n\
             shear.strain = 0.6\nshear.transient = 0.1\noutput.checkpoint_interval = 0.2\n\
             [vary]\n\"system.phi\" = [1.0, 0.9]\n"
        )
    };
    std::fs::write(d.path().join("a.toml"), sweep("a")).unwrap();
    std::fs::write(d.path().join("b.toml"), sweep("b")).unwrap();
    foam(d.path(), &["sweep", "a.toml", "--jobs", "1"]);
    // both points of b crash 20 steps after their first checkpoint; point 1's checkpoint
    // is then truncated
    for k in ["0", "1"] {
        let o = Command::new(env!("CARGO_BIN_EXE_foam"))
            .current_dir(d.path())
            .args(["sweep", "b.toml", "--point", k])
            .env("FOAM_ABORT_AFTER_CHECKPOINT", "1,20")
            .output()
            .unwrap();
        assert!(!o.status.success(), "point {k} was not killed");
    }
    let point = d.path().join("b/phi=1/seed=1");
    assert!(point.join(foam::io::checkpoint::FILE).is_file());
    let broken = d.path().join("b/phi=0.9/seed=1/checkpoint.json");
    let bytes = std::fs::read(&broken).unwrap();
    std::fs::write(&broken, &bytes[..bytes.len() - 100]).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_foam"))
        .current_dir(d.path())
        .args(["sweep", "b.toml", "--jobs", "1", "--strict-checkpoint"])
        .output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(2),
        "strict: the corrupt point must fail"
    );
    assert!(lines_with(&o, ": resumed") == 1);
    let o = foam(d.path(), &["sweep", "b.toml", "--jobs", "1"]);
    assert_eq!(
        lines_with(&o, ": restarted (corrupt checkpoint set aside)"),
        1
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("warning"));
    assert!(d
        .path()
        .join("b/phi=0.9/seed=1/corrupt/1/reason.txt")
        .is_file());
    let point1 = d.path().join("b/phi=0.9/seed=1");
    assert!(
        common::comparable(&point1, run_folder::TIMESERIES)
            == common::comparable(&d.path().join("a/phi=0.9/seed=1"), run_folder::TIMESERIES),
        "the restarted point differs"
    );
    for f in [
        run_folder::CONFIG,
        run_folder::START,
        run_folder::FINAL,
        run_folder::TIMESERIES,
        run_folder::DROPS,
        run_folder::T1S,
        run_folder::TRAJECTORY,
        foam::io::summary::FILE,
    ] {
        assert!(
            common::comparable(&point, f)
                == common::comparable(&d.path().join("a/phi=1/seed=1"), f),
            "{f} differs after the resume"
        );
    }
}

/// The array script without Slurm: the time-limit warning (SIGUSR1 to the script) makes
/// foam checkpoint and exit 3 and the script call `scontrol requeue` (a stand-in here);
/// the requeued task resumes to the files of an uninterrupted run.
#[test]
fn the_time_limit_warning_checkpoints_and_requeues() {
    let d = tempfile::tempdir().unwrap();
    let sweep = |dir: &str| {
        format!(
            "dir = \"{dir}\"\n[base]\nsystem.n_bubbles = 100\ndynamics.dissipation = \"local\"\n\
             shear.strain = 1.5\nshear.transient = 0.25\noutput.checkpoint_interval = 0.25\n"
        )
    };
    std::fs::write(d.path().join("a.toml"), sweep("a")).unwrap();
    std::fs::write(d.path().join("b.toml"), sweep("b b")).unwrap();
    foam(d.path(), &["sweep", "a.toml", "--jobs", "1"]);
    foam(d.path(), &["sweep", "b.toml", "--slurm"]);
    let bin = d.path().join("fake-bin");
    std::fs::create_dir_all(&bin).unwrap();
    let calls = d.path().join("scontrol.calls");
    std::fs::write(
        bin.join("scontrol"),
        format!("#!/bin/sh\necho \"$@\" >> '{}'\n", calls.display()),
    )
    .unwrap();
    Command::new("chmod")
        .arg("+x")
        .arg(bin.join("scontrol"))
        .status()
        .unwrap();
    let path = format!("{}:{}", bin.display(), std::env::var("PATH").unwrap());
    let script = d.path().join("b b/sweep.sbatch");
    let task = || {
        let mut c = Command::new("bash");
        c.arg(&script)
            .current_dir("/")
            .env("SLURM_ARRAY_TASK_ID", "0")
            .env("SLURM_JOB_ID", "77")
            .env("PATH", &path)
            .env_remove("FOAM");
        c
    };
    let point = d.path().join("b b/base/seed=1");
    let mut child = task()
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let started = std::time::Instant::now();
    while !point.join(foam::io::checkpoint::FILE).is_file() {
        assert!(started.elapsed().as_secs() < 120, "no checkpoint");
        assert!(child.try_wait().unwrap().is_none(), "the task ended early");
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    // SAFETY: kill(2) on our child's pid, not waited for yet
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGUSR1) }, 0);
    let o = child.wait_with_output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout).to_string() + &String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(3), "{out}");
    assert!(out.contains("requeueing"), "{out}");
    assert_eq!(std::fs::read_to_string(&calls).unwrap(), "requeue 77\n");
    let summary = std::fs::read_to_string(point.join(foam::io::summary::FILE)).unwrap();
    assert!(summary.contains("\"interrupted\""), "{summary}");

    let o = task().output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.contains("resumed"), "{out}");
    for f in [
        run_folder::CONFIG,
        run_folder::START,
        run_folder::FINAL,
        run_folder::TIMESERIES,
        run_folder::DROPS,
        run_folder::T1S,
        run_folder::EVENTS,
        foam::io::summary::FILE,
    ] {
        assert!(
            common::comparable(&point, f) == common::comparable(&d.path().join("a/base/seed=1"), f),
            "{f} differs after the requeue"
        );
    }
    assert_eq!(
        std::fs::read_to_string(&calls).unwrap(),
        "requeue 77\n",
        "a finished task requeued"
    );
}

/// Ctrl-C (SIGINT) on a local sweep: the running points checkpoint, no other starts, the
/// sweep exits 3, and the same sweep again resumes them.
#[test]
fn an_interrupted_local_sweep_exits_3_and_resumes() {
    let d = tempfile::tempdir().unwrap();
    std::fs::write(
        d.path().join("s.toml"),
        "dir = \"out\"\nseeds = 3\n[base]\nsystem.n_bubbles = 100\n\
         dynamics.dissipation = \"local\"\nshear.strain = 1.5\n\
         output.checkpoint_interval = 0.25\n",
    )
    .unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_foam"))
        .current_dir(d.path())
        .args(["sweep", "s.toml", "--jobs", "1"])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let first = d.path().join("out/base/seed=1/checkpoint.json");
    let started = std::time::Instant::now();
    while !first.is_file() {
        assert!(started.elapsed().as_secs() < 120, "no checkpoint");
        assert!(child.try_wait().unwrap().is_none(), "the sweep ended early");
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    // SAFETY: kill(2) on our child's pid, not waited for yet
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGINT) }, 0);
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(3), "{err}");
    assert!(err.contains("sweep interrupted"), "{err}");
    assert!(
        !d.path().join("out/base/seed=3").exists(),
        "a point started after the signal"
    );
    let o = foam(d.path(), &["sweep", "s.toml", "--jobs", "1"]);
    assert_eq!(
        (lines_with(&o, ": resumed"), lines_with(&o, ": ran")),
        (1, 2)
    );
}

/// Issue 27: two sweeps over one folder both exited 2 although every point finished (each
/// failed the points the other held). A point another run holds is now waited for.
#[test]
fn two_concurrent_sweeps_on_one_folder_both_succeed() {
    let d = tempfile::tempdir().unwrap();
    let text = "dir = \"out\"\nseeds = 4\n[base]\nsystem.n_bubbles = 36\nshear.strain = 3.0\n\
                shear.transient = 0.1\noutput.trajectory_interval = 0.0\n";
    std::fs::write(d.path().join("s.toml"), text).unwrap();
    let spawn = || {
        Command::new(env!("CARGO_BIN_EXE_foam"))
            .current_dir(d.path())
            .args(["sweep", "s.toml", "--jobs", "1"])
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap()
    };
    let (a, b) = (spawn(), spawn());
    for child in [a, b] {
        let o = child.wait_with_output().unwrap();
        let text =
            String::from_utf8_lossy(&o.stderr).to_string() + &String::from_utf8_lossy(&o.stdout);
        assert_eq!(o.status.code(), Some(0), "{text}");
    }
    for seed in 1..=4 {
        let dir = d.path().join(format!("out/base/seed={seed}"));
        assert!(foam::io::summary::is_completed(&dir), "{}", dir.display());
    }
}
