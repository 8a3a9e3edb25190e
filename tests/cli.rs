//! End-to-end tests of the `foam` binary on small, short runs.

mod common;

use common::{comparable, foam, ok};
use foam::io::run_folder;
use std::path::{Path, PathBuf};
use std::process::Output;

/// A 36-bubble run, strain 0.3 after a 0.1 transient at rate 1e-2.
fn small_run(dir: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "run",
        "-q",
        "--out",
        dir.to_str().unwrap(),
        "--set",
        "system.n_bubbles=36",
        "--set",
        "shear.rate=1e-2",
        "--set",
        "shear.strain=0.3",
        "--set",
        "shear.transient=0.1",
    ];
    args.extend_from_slice(extra);
    foam(&args)
}

const FILES: [&str; 7] = [
    run_folder::CONFIG,
    run_folder::START,
    run_folder::FINAL,
    run_folder::TIMESERIES,
    run_folder::DROPS,
    run_folder::T1S,
    foam::io::summary::FILE,
];

fn read(dir: &Path, name: &str) -> String {
    String::from_utf8(comparable(dir, name)).unwrap()
}

fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().unwrap()
}

#[test]
fn run_folder_has_the_contracted_files_and_columns() {
    let d = tmp();
    let dir = d.path().join("run");
    ok(&small_run(&dir, &[]));
    for f in FILES {
        assert!(dir.join(f).is_file(), "{f} missing");
    }
    let header = |f: &str| {
        read(&dir, f)
            .lines()
            .find(|l| !l.starts_with('#'))
            .unwrap()
            .to_string()
    };
    for col in ["t", "strain", "energy", "stress_xy", "contacts"] {
        assert!(
            header(run_folder::TIMESERIES).split(',').any(|c| c == col),
            "timeseries lacks {col}"
        );
    }
    for col in [
        "start_strain",
        "end_strain",
        "delta_e",
        "delta_e_over_eb",
        "n_changed",
        "counted",
    ] {
        assert!(header(run_folder::DROPS).split(',').any(|c| c == col));
    }
    for col in [
        "i",
        "j",
        "k",
        "l",
        "begin_strain",
        "end_strain",
        "mid_strain",
        "duration",
        "counted",
    ] {
        assert!(header(run_folder::T1S).split(',').any(|c| c == col));
    }
    let s: serde_json::Value = serde_json::from_str(&read(&dir, foam::io::summary::FILE)).unwrap();
    for key in [
        "n_bubbles",
        "phi",
        "rate",
        "dissipation",
        "seed",
        "strain_measured",
        "e_b",
        "drops_counted",
        "t1_counted",
        "rate_drops",
        "rate_t1",
        "steps_accepted",
        "steps_rejected",
        "rhs_evaluations",
        "version",
        "lx",
        "ly",
    ] {
        assert!(s.get(key).is_some(), "summary lacks {key}");
    }
    assert_eq!(s["status"], "completed");
    assert!(s["e_b"].as_f64().unwrap() > 0.0);
    // the same-plate pairs move rigidly: their energy at the end (the summary's) is that
    // of the start, and a part of E_b
    let start = foam::io::files::read_foam_csv(&dir.join(run_folder::START)).unwrap();
    let at_start =
        foam::model::forces::same_plate_energy(&start.pos, &start.radii, &start.kinds, &start.bx)
            / start.len() as f64;
    let plates = s["e_b_plates"].as_f64().unwrap();
    assert!(
        plates > 0.0 && plates < s["e_b"].as_f64().unwrap(),
        "{plates}"
    );
    assert!(
        (plates - at_start).abs() < 1e-12 * at_start,
        "{plates} vs {at_start}"
    );
    // the time series sits on the strain grid 0, 0.01, ..., 0.4
    let rows: Vec<String> = read(&dir, run_folder::TIMESERIES)
        .lines()
        .skip(1)
        .map(String::from)
        .collect();
    assert_eq!(rows.len(), 41);
    let last_strain: f64 = rows[40].split(',').nth(1).unwrap().parse().unwrap();
    assert_eq!(last_strain, 0.4);
    // every column is a number (numpy.loadtxt reads it), `measured` 0 in the transient
    let transient = 0.4 - s["strain_measured"].as_f64().unwrap();
    assert!(transient > 0.0, "{transient}");
    for r in &rows {
        let v: Vec<f64> = r.split(',').map(|x| x.parse().unwrap()).collect();
        let measured = if v[1] >= transient - 1e-12 { 1.0 } else { 0.0 };
        assert_eq!(v[v.len() - 1], measured, "{r}");
    }
    assert_eq!(s["units"][run_folder::TIMESERIES]["t"], "tau_d");
    // the resolved config is complete and loads back
    let cfg = foam::io::config::Config::load(Some(&dir.join(run_folder::CONFIG)), &[]).unwrap();
    assert_eq!(cfg.system.n_bubbles, 36);
}

#[test]
fn same_seed_gives_identical_files_and_another_seed_differs() {
    let d = tmp();
    let (a, b, c) = (d.path().join("a"), d.path().join("b"), d.path().join("c"));
    ok(&small_run(&a, &[]));
    ok(&small_run(&b, &[]));
    ok(&small_run(&c, &["--set", "system.seed=2"]));
    for f in FILES {
        assert_eq!(
            read(&a, f),
            read(&b, f),
            "{f} differs between identical runs"
        );
    }
    for f in [run_folder::START, run_folder::FINAL, run_folder::TIMESERIES] {
        assert_ne!(read(&a, f), read(&c, f), "{f} equal for different seeds");
    }
}

#[test]
fn start_from_a_written_configuration_reproduces_the_run() {
    let d = tmp();
    let (a, b) = (d.path().join("a"), d.path().join("b"));
    ok(&small_run(&a, &[]));
    let start = a.join(run_folder::START);
    ok(&small_run(&b, &["--start", start.to_str().unwrap()]));
    for f in [
        run_folder::START,
        run_folder::FINAL,
        run_folder::TIMESERIES,
        run_folder::DROPS,
        run_folder::T1S,
    ] {
        assert_eq!(read(&a, f), read(&b, f), "{f}");
    }
}

#[test]
fn bad_input_exits_nonzero_with_a_message_and_no_panic() {
    let d = tmp();
    let bad = d.path().join("bad.csv");
    std::fs::write(
        &bad,
        "# lx=30 ly=30\ni,x,y,radius,kind\n0,1,1,1,interior\n1,2,oops,1,top\n",
    )
    .unwrap();
    let dir = d.path().join("run");
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec!["run".into(), "--set".into(), "system.phi=0".into()],
            "system.phi = 0",
        ),
        (
            vec!["run".into(), "--set".into(), "shear.rate=-1".into()],
            "shear.rate = -1",
        ),
        (
            vec!["run".into(), "--set".into(), "shear.speed=1".into()],
            "unknown field `speed`",
        ),
        (
            vec!["run".into(), "--config".into(), "/nonexistent.toml".into()],
            "cannot read config",
        ),
        (
            vec![
                "run".into(),
                "--out".into(),
                dir.display().to_string(),
                "--start".into(),
                bad.display().to_string(),
            ],
            "line 4: column `y` = `oops`",
        ),
        // issue 27: accepted, then filling the disk at 5 MB/s or running for ever
        (
            vec!["run".into(), "--set".into(), "output.interval=1e-9".into()],
            "would write at least 1.5e12 bytes, more than 10 GB: output.interval = 1e-9",
        ),
        (
            vec!["run".into(), "--set".into(), "shear.strain=1e300".into()],
            "more than 10 GB",
        ),
        (
            vec!["run".into(), "--set".into(), "shear.rate=1e-300".into()],
            "would take at least 5.5e280 years",
        ),
    ];
    for (args, needle) in cases {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let out = foam(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: `{err}` lacks `{needle}`");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}

#[test]
fn config_command_prints_the_documented_defaults() {
    let out = foam(&["config"]);
    ok(&out);
    let text = String::from_utf8(out.stdout).unwrap();
    let cfg = foam::io::config::Config::from_toml_str(&text, &[]).unwrap();
    assert_eq!(cfg, foam::io::config::Config::default());
    assert!(text
        .lines()
        .filter(|l| l.contains(" = "))
        .all(|l| l.contains('#')));
    let help = foam(&["--help"]);
    ok(&help);
    assert!(String::from_utf8_lossy(&help.stdout).contains("run"));
}

#[test]
fn analyze_aggregates_runs() {
    let d = tmp();
    let runs: Vec<PathBuf> = (1..=2).map(|s| d.path().join(format!("s{s}"))).collect();
    for (k, r) in runs.iter().enumerate() {
        ok(&small_run(r, &["--set", &format!("system.seed={}", k + 1)]));
    }
    let out = d.path().join("an");
    let mut args = vec!["analyze", "--out", out.to_str().unwrap()];
    args.extend(runs.iter().map(|r| r.to_str().unwrap()));
    let o = foam(&args);
    ok(&o);
    assert!(String::from_utf8_lossy(&o.stdout).contains("S(T1)"));
    for f in [
        "analysis.json",
        "p_delta_e.csv",
        "p_n.csv",
        "rates.csv",
        "scatter.csv",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
}

#[test]
fn a_blow_up_stops_with_a_diagnosis_and_keeps_the_files() {
    let d = tmp();
    // two bubbles almost on top of each other: a runaway overlap at the first evaluation
    let start = d.path().join(run_folder::START);
    std::fs::write(
        &start,
        "# lx=30 ly=30\ni,x,y,radius,kind\n0,10,15,1,interior\n1,10.05,15,1,interior\n2,20,0.5,1,bottom\n3,20,29.5,1,top\n",
    )
    .unwrap();
    let dir = d.path().join("run");
    let out = foam(&[
        "run",
        "-q",
        "--out",
        dir.to_str().unwrap(),
        "--start",
        start.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("runaway overlap"), "{err}");
    let s: serde_json::Value = serde_json::from_str(&read(&dir, foam::io::summary::FILE)).unwrap();
    assert_eq!(s["status"], "failed");
    assert!(s["error"].as_str().unwrap().contains("runaway overlap"));
    for f in [
        run_folder::CONFIG,
        run_folder::START,
        run_folder::FINAL,
        run_folder::TIMESERIES,
        run_folder::DROPS,
        run_folder::T1S,
    ] {
        assert!(dir.join(f).is_file(), "{f} missing after the failure");
    }
    assert!(!read(&dir, run_folder::TIMESERIES).contains("NaN"));
}

#[test]
fn a_folder_holding_a_run_is_not_overwritten_without_force() {
    let d = tmp();
    let dir = d.path().join("run");
    ok(&small_run(&dir, &[]));
    let before = read(&dir, foam::io::summary::FILE);
    let out = small_run(&dir, &["--set", "system.seed=2"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains(dir.to_str().unwrap())
            && err.contains("a finished run")
            && err.contains("--force"),
        "{err}"
    );
    assert_eq!(
        read(&dir, foam::io::summary::FILE),
        before,
        "the old run was touched"
    );
    ok(&small_run(&dir, &["--set", "system.seed=2", "--force"]));
    let s: serde_json::Value = serde_json::from_str(&read(&dir, foam::io::summary::FILE)).unwrap();
    assert_eq!(s["seed"], 2);
    // a finished run has nothing to resume
    let out = foam(&["run", "--resume", dir.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("has finished"));
}

#[test]
fn a_size_that_cannot_fit_is_refused_before_allocating() {
    let d = tmp();
    let out = foam(&[
        "run",
        "--out",
        d.path().join("huge").to_str().unwrap(),
        "--set",
        "system.n_bubbles=99999999999",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("system.n_bubbles = 99999999999 needs about"),
        "{err}"
    );
}

/// A second run on a folder that a run holds (here: this test holds its lock) stops at
/// once with a message naming the folder, the lock file and its holder, and writes nothing.
#[test]
fn a_folder_locked_by_another_run_is_refused_at_once() {
    use std::io::Write;
    let d = tmp();
    let dir = d.path().join("run with space");
    std::fs::create_dir_all(&dir).unwrap();
    let mut lock = std::fs::File::create(dir.join(".foam.lock")).unwrap();
    lock.try_lock().unwrap();
    write!(lock, "4242 on node7").unwrap();
    let started = std::time::Instant::now();
    let out = small_run(&dir, &["--force"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains(dir.to_str().unwrap())
            && err.contains(".foam.lock")
            && err.contains("process 4242 on node7"),
        "{err}"
    );
    assert!(started.elapsed().as_secs() < 10, "the refusal waited");
    assert!(
        !dir.join(run_folder::CONFIG).exists(),
        "the refused run wrote"
    );
    drop(lock);
    ok(&small_run(&dir, &[]));
}

/// Issue 27: `analyze good failed` exited 0 and pooled the failed run, `analyze good good`
/// counted one folder twice, and an interrupted run was analysed as complete.
#[test]
fn analyze_refuses_unfinished_runs_and_repeated_folders() {
    let d = tmp();
    let good = d.path().join("good");
    ok(&small_run(&good, &[]));
    let analyse = |runs: &[&Path]| {
        let mut args = vec!["analyze".to_string()];
        args.extend(runs.iter().map(|p| p.to_str().unwrap().to_string()));
        args.extend(["--out".into(), d.path().join("an").to_str().unwrap().into()]);
        foam(&args)
    };
    for status in ["failed", "interrupted"] {
        let other = d.path().join(status);
        std::fs::create_dir_all(&other).unwrap();
        for f in std::fs::read_dir(&good).unwrap() {
            let f = f.unwrap().path();
            std::fs::copy(&f, other.join(f.file_name().unwrap())).unwrap();
        }
        let text = std::fs::read_to_string(other.join(foam::io::summary::FILE))
            .unwrap()
            .replace("\"completed\"", &format!("\"{status}\""));
        std::fs::write(other.join(foam::io::summary::FILE), text).unwrap();
        let o = analyse(&[&good, &other]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(
            err.contains("did not complete") && err.contains(status),
            "{err}"
        );
    }
    let twice = good.join("..").join("good");
    let o = analyse(&[&good, &twice]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("same run folder"), "{err}");
    ok(&analyse(&[&good]));
    // issue 27: an --out that cannot be created gave the OS error without the path
    let file = d.path().join("a_file");
    std::fs::write(&file, "x").unwrap();
    let bad_out = file.join("analysis");
    let o = foam(&[
        "analyze",
        good.to_str().unwrap(),
        "--out",
        bad_out.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains(&format!("cannot create {}", bad_out.display())),
        "{err}"
    );
}

/// Issue 27: past `ulimit -f` the run was killed by SIGXFSZ without a message; now the
/// write fails, and the run stops with the reason, its summary saying "failed".
#[test]
fn a_file_size_limit_stops_the_run_with_a_message() {
    let d = tmp();
    let dir = d.path().join("run");
    let script = format!(
        "ulimit -f 100; exec {} run -q --out {} --set shear.strain=2",
        env!("CARGO_BIN_EXE_foam"),
        dir.display()
    );
    let o = std::process::Command::new("sh")
        .args(["-c", &script])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("File too large"), "{err}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join(foam::io::summary::FILE)).unwrap())
            .unwrap();
    assert_eq!(s["status"], "failed");
}
