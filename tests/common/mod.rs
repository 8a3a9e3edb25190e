//! Helpers shared by the end-to-end tests: running the binary, and reading run-folder files
//! in the form two runs of the same configuration must agree on.

// each test crate uses its own subset
#![allow(dead_code)]

use foam::io::run_folder;
use std::ffi::OsStr;
use std::path::Path;
use std::process::{Command, Output};

/// Runs `foam` with `args` in `dir` (the current folder when `None`).
pub fn foam_in<S: AsRef<OsStr>>(dir: Option<&Path>, args: &[S]) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_foam"));
    if let Some(d) = dir {
        cmd.current_dir(d);
    }
    cmd.args(args).output().unwrap()
}

pub fn foam<S: AsRef<OsStr>>(args: &[S]) -> Output {
    foam_in(None, args)
}

/// `foam run -q --out OUT --set S ...` for each `section.key=value` in `sets`.
pub fn run_args(out: &Path, sets: &[&str]) -> Vec<String> {
    let mut args: Vec<String> = ["run", "-q", "--out", out.to_str().unwrap()]
        .iter()
        .map(|s| s.to_string())
        .collect();
    for s in sets {
        args.extend(["--set".to_string(), s.to_string()]);
    }
    args
}

/// Panics with the command's stderr unless it succeeded.
pub fn ok(out: &Output) {
    assert!(
        out.status.success(),
        "exit {:?}\nstderr: {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A run-folder file as two runs of one configuration must agree on it: `summary.json`
/// without its wall time, `config.toml` without the run folder, others byte for byte.
pub fn comparable(dir: &Path, name: &str) -> Vec<u8> {
    let bytes = std::fs::read(dir.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
    match name {
        foam::io::summary::FILE => {
            let mut v: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
            v.as_object_mut().unwrap().remove("wall_seconds");
            v.as_object_mut().unwrap().remove("peak_memory_bytes");
            v.to_string().into_bytes()
        }
        run_folder::CONFIG => String::from_utf8(bytes)
            .unwrap()
            .lines()
            .filter(|l| !l.starts_with("dir = "))
            .collect::<Vec<_>>()
            .join("\n")
            .into_bytes(),
        _ => bytes,
    }
}

/// Runs `foam` with `args` (a run into `dir`) aborted by `FOAM_ABORT_AFTER_CHECKPOINT =
/// abort` ("K,N": N accepted steps after checkpoint K), then resumes `dir` to the end.
pub fn crash_and_resume(args: &[String], dir: &Path, abort: &str) {
    let o = Command::new(env!("CARGO_BIN_EXE_foam"))
        .args(args)
        .env("FOAM_ABORT_AFTER_CHECKPOINT", abort)
        .output()
        .unwrap();
    assert!(!o.status.success(), "the run was not aborted");
    ok(&foam(&["run", "-q", "--resume", dir.to_str().unwrap()]));
}

/// Panics unless every file of `files` is the same in run folders `a` and `b`
/// ([`comparable`]).
pub fn same_files(a: &Path, b: &Path, files: &[&str]) {
    for f in files {
        assert!(
            comparable(a, f) == comparable(b, f),
            "{f} differs after resume"
        );
    }
}
