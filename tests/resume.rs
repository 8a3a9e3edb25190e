//! Checkpoint and exact resume: a run that crashes (aborts, at a point the test chooses)
//! after a checkpoint and is resumed ends with every output file byte-identical to an
//! uninterrupted run; so does a run stopped by SIGTERM (exit code 3, a checkpoint at the
//! next accepted step, whatever the checkpoint grid). A corrupt checkpoint is refused with
//! `--strict-checkpoint`, else set aside while the run restarts from its start.

use foam::io::run_folder;
use std::path::Path;
mod common;

use common::{comparable as read, foam, run_args};
use std::process::Command;

const FILES: [&str; 8] = [
    run_folder::CONFIG,
    run_folder::START,
    run_folder::FINAL,
    run_folder::TIMESERIES,
    run_folder::DROPS,
    run_folder::T1S,
    run_folder::TRAJECTORY,
    foam::io::summary::FILE,
];

fn args(out: &Path) -> Vec<String> {
    run_args(
        out,
        &[
            "system.n_bubbles=100",
            "dynamics.dissipation=local",
            "shear.strain=1.5",
            "shear.transient=0.25",
            "output.checkpoint_interval=0.25",
            "output.trajectory_interval=0.01",
        ],
    )
}

#[test]
fn killed_and_resumed_run_equals_an_uninterrupted_one() {
    let d = tempfile::tempdir().unwrap();
    let (a, b) = (d.path().join("a"), d.path().join("b"));
    let o = foam(&args(&a));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        !a.join(foam::io::checkpoint::FILE).exists(),
        "a finished run keeps no checkpoint"
    );

    // crash 50 accepted steps after the second checkpoint: the trajectory holds frames
    // past the checkpoint that the resume must cut
    let o = Command::new(env!("CARGO_BIN_EXE_foam"))
        .args(args(&b))
        .env("FOAM_ABORT_AFTER_CHECKPOINT", "2,50")
        .output()
        .unwrap();
    assert!(!o.status.success(), "the run was not aborted");
    assert!(
        !b.join(foam::io::summary::FILE).exists(),
        "an aborted run wrote its summary"
    );
    let text = std::fs::read_to_string(b.join(foam::io::checkpoint::FILE)).unwrap();
    let state: serde_json::Value = serde_json::from_str(text.split_once('\n').unwrap().1).unwrap();
    let saved_frames = state["simulation"]["outputs"]["trajectory"][1]["frames"]
        .as_u64()
        .unwrap();
    let on_disk = foam::io::gsd::GsdReader::open(&b.join(run_folder::TRAJECTORY))
        .unwrap()
        .frames();
    assert!(
        on_disk > saved_frames,
        "no frame past the checkpoint ({on_disk} on disk, {saved_frames} saved)"
    );
    let saved = std::fs::read(b.join(foam::io::checkpoint::FILE)).unwrap();

    let o = foam(&[
        "run".into(),
        "-q".into(),
        "--resume".into(),
        b.display().to_string(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in FILES {
        assert!(read(&a, f) == read(&b, f), "{f} differs after resume");
    }
    interrupted_by_sigterm_and_resumed(&a, &d.path().join("c"));

    // refusals: truncated, corrupted, foreign, mismatched
    let cases: [(&str, Vec<u8>, &str); 3] = [
        (
            "truncated",
            saved[..saved.len() / 2].to_vec(),
            "corrupt or truncated",
        ),
        (
            "corrupt",
            {
                let mut c = saved.clone();
                let k = c.len() - 10;
                c[k] ^= 0x04;
                c
            },
            "corrupt or truncated",
        ),
        (
            "foreign",
            b"{\"hello\": 1}".to_vec(),
            "not a foam checkpoint",
        ),
    ];
    for (what, bytes, needle) in cases {
        std::fs::write(b.join(foam::io::checkpoint::FILE), &bytes).unwrap();
        let o = foam(&[
            "run".into(),
            "--resume".into(),
            b.display().to_string(),
            "--strict-checkpoint".into(),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{what}: {err}");
        assert!(err.contains(needle), "{what}: `{err}` lacks `{needle}`");
        assert!(err.contains("--strict-checkpoint"), "{what}: {err}");
        assert!(!b.join("corrupt").exists(), "{what}: strict, yet set aside");
    }
    // without --strict-checkpoint a corrupt checkpoint is set aside with its reason and the
    // run restarts from its start, to the files of the uninterrupted run
    let truncated = &saved[..saved.len() / 2];
    std::fs::write(b.join(foam::io::checkpoint::FILE), truncated).unwrap();
    let o = foam(&["run", "-q", "--resume", b.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("warning") && err.contains("corrupt or truncated") && err.contains("restarts"),
        "{err}"
    );
    let aside = b.join("corrupt/1");
    assert_eq!(
        std::fs::read(aside.join(foam::io::checkpoint::FILE)).unwrap(),
        truncated
    );
    let reason = std::fs::read_to_string(aside.join("reason.txt")).unwrap();
    assert!(reason.contains("corrupt or truncated"), "{reason}");
    for f in FILES {
        assert!(read(&a, f) == read(&b, f), "{f} differs after the restart");
    }
    std::fs::write(b.join(foam::io::checkpoint::FILE), &saved).unwrap();
    let cfg = std::fs::read_to_string(b.join(run_folder::CONFIG)).unwrap();
    std::fs::write(
        b.join(run_folder::CONFIG),
        cfg.replace("seed = 1", "seed = 2"),
    )
    .unwrap();
    let o = foam(&["run".into(), "--resume".into(), b.display().to_string()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("another configuration"), "{err}");
    let o = foam(&[
        "run".into(),
        "--resume".into(),
        d.path().join("none").display().to_string(),
    ]);
    assert_eq!(o.status.code(), Some(2));
}

/// Sends SIGTERM to a run once it has written its first checkpoint: it must checkpoint at
/// its next accepted step (between grid points), exit 3 and say `interrupted`, and its
/// resume must end with the files of the uninterrupted run in `a`.
fn interrupted_by_sigterm_and_resumed(a: &Path, c: &Path) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_foam"))
        .args(args(c))
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let started = std::time::Instant::now();
    while !c.join(foam::io::checkpoint::FILE).is_file() {
        assert!(
            started.elapsed().as_secs() < 120,
            "no checkpoint after 2 minutes"
        );
        assert!(child.try_wait().unwrap().is_none(), "the run ended early");
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    // SAFETY: kill(2) on the child's pid, which is still ours (not waited for yet)
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGTERM) }, 0);
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(3), "{err}");
    assert!(
        err.contains("interrupted") && err.contains("--resume"),
        "{err}"
    );
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(c.join(foam::io::summary::FILE)).unwrap()).unwrap();
    assert_eq!(summary["status"], "interrupted");
    let text = std::fs::read_to_string(c.join(foam::io::checkpoint::FILE)).unwrap();
    let state: serde_json::Value = serde_json::from_str(text.split_once('\n').unwrap().1).unwrap();
    let strain = state["simulation"]["state"]["strain"].as_f64().unwrap();
    assert!(
        strain > 0.25 && strain < 1.75,
        "checkpoint at strain {strain}"
    );

    let o = foam(&["run", "-q", "--resume", c.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in FILES {
        assert!(
            read(a, f) == read(c, f),
            "{f} differs after SIGTERM and resume"
        );
    }
    assert!(!c.join(foam::io::checkpoint::FILE).exists());
}

/// A wet foam with the paper's T1 proximity a = 1/phi keeps its T1 neighbours in a list
/// of their own: a killed and resumed run lists them (and so finds its T1s) as an
/// uninterrupted one does.
#[test]
fn a_wet_foam_with_its_own_t1_list_resumes_exactly() {
    let d = tempfile::tempdir().unwrap();
    let (a, b) = (d.path().join("a"), d.path().join("b"));
    let wet = |out: &Path| {
        run_args(
            out,
            &[
                "system.n_bubbles=100",
                "system.phi=0.85",
                "analysis.proximity=auto",
                "shear.rate=1e-2",
                "shear.strain=1.0",
                "shear.transient=0.2",
                "output.checkpoint_interval=0.2",
            ],
        )
    };
    let o = foam(&wet(&a));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join(foam::io::summary::FILE)).unwrap())
            .unwrap();
    assert!(s["t1_total"].as_u64().unwrap() > 10, "{s}");
    let o = Command::new(env!("CARGO_BIN_EXE_foam"))
        .args(wet(&b))
        .env("FOAM_ABORT_AFTER_CHECKPOINT", "2,50")
        .output()
        .unwrap();
    assert!(!o.status.success(), "the run was not aborted");
    let o = foam(&["run", "-q", "--resume", b.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        run_folder::T1S,
        run_folder::EVENTS,
        run_folder::DROPS,
        run_folder::FINAL,
        foam::io::summary::FILE,
    ] {
        assert!(read(&a, f) == read(&b, f), "{f} differs after resume");
    }
}

/// SIGTERM to `foam run` with `sets` once `ready` exists in the run folder (or at once):
/// the exit code, stderr and the folder.
fn terminated_when(sets: &[&str], ready: Option<&str>) -> (Option<i32>, String, tempfile::TempDir) {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("run");
    let mut child = Command::new(env!("CARGO_BIN_EXE_foam"))
        .args(run_args(&out, sets))
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let started = std::time::Instant::now();
    if let Some(file) = ready {
        while !out.join(file).is_file() {
            assert!(
                started.elapsed().as_secs() < 120,
                "no {file} after 2 minutes"
            );
            assert!(child.try_wait().unwrap().is_none(), "the run ended early");
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
    }
    // past the handler's installation, and into the computation
    std::thread::sleep(std::time::Duration::from_millis(500));
    assert!(
        child.try_wait().unwrap().is_none(),
        "the run ended before the signal"
    );
    // SAFETY: kill(2) on the child's pid, which is still ours (not waited for yet)
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGTERM) }, 0);
    let o = child.wait_with_output().unwrap();
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
        d,
    )
}

/// Issue 23: SIGTERM is honoured inside an AQS relaxation (one step of strain 0.3 at force
/// tolerance 1e-12, some seconds long) and inside the packing (40,000 bubbles, tens of
/// seconds): the run stops with exit code 3 before the step (the packing) ends.
#[test]
fn sigterm_stops_a_relaxation_and_the_packing() {
    let (code, err, d) = terminated_when(
        &[
            "system.n_bubbles=400",
            "shear.protocol=aqs",
            "shear.aqs_method=dynamics",
            "shear.aqs_step=0.3",
            "shear.aqs_force_tol=1e-12",
            "shear.strain=0.3",
            "shear.transient=0",
            "output.trajectory_interval=0",
        ],
        Some(run_folder::START),
    );
    assert_eq!(code, Some(3), "{err}");
    // between steps it would have written a checkpoint and said so
    assert!(err.contains("before the run's first checkpoint"), "{err}");
    let run = d.path().join("run");
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join(foam::io::summary::FILE)).unwrap()).unwrap();
    assert_eq!(summary["status"], "interrupted");

    let (code, err, d) = terminated_when(&["system.n_bubbles=40000"], None);
    assert_eq!(code, Some(3), "{err}");
    assert!(err.contains("before the run's first checkpoint"), "{err}");
    assert!(
        !d.path().join("run/start.csv").exists(),
        "the packing ended"
    );
}
