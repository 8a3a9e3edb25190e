//! A run folder as a whole: what it holds, and the lock a run holds on it.
//!
//! `foam run --out DIR` must not overwrite a run by accident: [`inspect`] says what a
//! folder holds, and a running run holds an OS file lock on `DIR/.foam.lock` (released by
//! the kernel when the process ends, however it ends), so a second run on the same folder
//! is refused instead of interleaving its writes.

use super::{checkpoint, summary};
use anyhow::{bail, Context, Result};
use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::path::Path;

pub use super::names::{AQS, CONFIG, DROPS, EVENTS, FINAL, START, T1S, TIMESERIES, TRAJECTORY};

/// The files a run writes, each named once ([`super::names`], `summary.json`,
/// `checkpoint.json`) (removed by `--force` before a new run
/// starts).
pub const RUN_FILES: &[&str] = &[
    CONFIG,
    START,
    FINAL,
    TIMESERIES,
    DROPS,
    T1S,
    EVENTS,
    AQS,
    TRAJECTORY,
    summary::FILE,
    checkpoint::FILE,
];

const LOCK: &str = ".foam.lock";

/// What a folder holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Holds {
    /// No run (missing, empty, or only other files).
    Nothing,
    /// A run that ran to its end (`summary.json` status `completed`).
    Completed,
    /// A run stopped by an error (`summary.json` status `failed`).
    Failed,
    /// A run stopped after a checkpoint: `foam run --resume` continues it.
    Interrupted,
    /// A run that stopped before its first checkpoint, or whose summary is unreadable.
    Unfinished,
    /// No run, but files a run would write (the first of them named): a user's own data.
    Foreign(&'static str),
}

/// What `dir` holds, from its files (a running run is found by [`RunLock::acquire`]).
pub fn inspect(dir: &Path) -> Holds {
    if !dir.join("config.toml").is_file() {
        return match RUN_FILES.iter().find(|f| dir.join(f).exists()) {
            Some(f) => Holds::Foreign(f),
            None => Holds::Nothing,
        };
    }
    match summary::read(dir).map(|s| s.status) {
        Ok(summary::Status::Completed) => Holds::Completed,
        Ok(summary::Status::Failed) => Holds::Failed,
        _ if dir.join(checkpoint::FILE).is_file() => Holds::Interrupted,
        _ => Holds::Unfinished,
    }
}

/// Refuses to start a new run in `dir` if it holds one, unless `force`; with `force`,
/// removes the old run's files so nothing stale mixes with the new ones.
pub fn prepare_fresh(dir: &Path, force: bool) -> Result<()> {
    let holds = inspect(dir);
    if holds != Holds::Nothing && !force {
        let foreign;
        let what = match holds {
            Holds::Completed => "a finished run",
            Holds::Failed => "a failed run",
            Holds::Interrupted => "an interrupted run (continue it with `foam run --resume DIR`)",
            Holds::Foreign(f) => {
                foreign = format!("{f} but no run (no config.toml), which a run would overwrite");
                &foreign
            }
            _ => "an unfinished run",
        };
        bail!(
            "{} holds {what}; pass --force to overwrite it",
            dir.display()
        );
    }
    if force {
        for f in RUN_FILES {
            match std::fs::remove_file(dir.join(f)) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                    return Err(e)
                        .with_context(|| format!("cannot remove {}", dir.join(f).display()))
                }
                _ => {}
            }
        }
    }
    Ok(())
}

/// The error of [`RunLock::acquire`] when another process holds the folder, so that a
/// caller (a sweep) can wait for it rather than fail.
#[derive(Debug)]
pub struct InUse(String);

impl std::fmt::Display for InUse {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for InUse {}

/// The lock a run holds on its folder while it runs.
#[derive(Debug)]
pub struct RunLock {
    _file: File,
}

impl RunLock {
    /// Locks `dir` (created if missing) for this process, or says which process has it and
    /// which lock file: `DIR/.foam.lock` holds `PID on HOST` of the run that has it.
    pub fn acquire(dir: &Path) -> Result<RunLock> {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let path = dir.join(LOCK);
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .with_context(|| format!("cannot open {}", path.display()))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                // the holder writes its PID just after locking: give it a moment
                let mut holder = String::new();
                for _ in 0..20 {
                    holder.clear();
                    file.rewind().ok();
                    file.read_to_string(&mut holder).ok();
                    if !holder.trim().is_empty() {
                        break;
                    }
                    std::thread::sleep(std::time::Duration::from_millis(10));
                }
                return Err(InUse(format!(
                    "{} is in use by another foam run ({} holds the lock {}); wait for it \
                     to end",
                    dir.display(),
                    match holder.trim() {
                        "" => "a process".to_string(),
                        h => format!("process {h}"),
                    },
                    path.display()
                ))
                .into());
            }
            Err(std::fs::TryLockError::Error(e)) => {
                return Err(e).with_context(|| format!("cannot lock {}", path.display()))
            }
        }
        file.set_len(0)?;
        file.rewind()?;
        // `pid on host`: on a cluster the holder may be on another node
        let host = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap_or_default();
        match host.trim() {
            "" => write!(file, "{}", std::process::id())?,
            h => write!(file, "{} on {h}", std::process::id())?,
        }
        file.flush()?;
        Ok(RunLock { _file: file })
    }
}

impl RunLock {
    /// Waits while another process holds `dir`'s lock (polling every 50 ms, so that SIGTERM,
    /// through [`crate::model::cancel`], still stops the wait); whether it had to wait. A
    /// second sweep over the same folder then takes the points the first one ran as done,
    /// instead of failing them.
    pub fn wait_until_free(dir: &Path) -> Result<bool> {
        let Ok(file) = OpenOptions::new().read(true).open(dir.join(LOCK)) else {
            return Ok(false);
        };
        let mut waited = false;
        loop {
            match file.try_lock() {
                Ok(()) => {
                    file.unlock()?;
                    return Ok(waited);
                }
                Err(std::fs::TryLockError::WouldBlock) => {
                    if crate::model::cancel::requested() {
                        bail!(
                            "{}: stopped while waiting for another run's lock",
                            dir.display()
                        );
                    }
                    waited = true;
                    std::thread::sleep(std::time::Duration::from_millis(50));
                }
                Err(std::fs::TryLockError::Error(e)) => {
                    return Err(e)
                        .with_context(|| format!("cannot lock {}", dir.join(LOCK).display()))
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_locked_folder_is_refused_and_released_with_the_lock() {
        let d = tempfile::tempdir().unwrap();
        let lock = RunLock::acquire(d.path()).unwrap();
        let e = RunLock::acquire(d.path()).unwrap_err().to_string();
        assert!(
            e.contains("in use")
                && e.contains(&format!("process {}", std::process::id()))
                && e.contains(".foam.lock"),
            "{e}"
        );
        drop(lock);
        RunLock::acquire(d.path()).unwrap();
    }

    /// Issue 27: a run that found the lock between its holder's lock and its holder's PID
    /// write said "a process" without the PID.
    #[test]
    fn the_lock_message_names_a_holder_that_writes_its_pid_late() {
        let d = tempfile::tempdir().unwrap();
        let path = d.path().join(LOCK);
        let holder = OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(true)
            .open(&path)
            .unwrap();
        holder.try_lock().unwrap();
        let writer = std::thread::spawn(move || {
            std::thread::sleep(std::time::Duration::from_millis(60));
            let mut h = &holder;
            write!(h, "4242 on elsewhere").unwrap();
            h.flush().unwrap();
            std::thread::sleep(std::time::Duration::from_millis(300));
            drop(holder);
        });
        let e = RunLock::acquire(d.path()).unwrap_err().to_string();
        assert!(e.contains("process 4242 on elsewhere"), "{e}");
        writer.join().unwrap();
    }

    #[test]
    fn folders_holding_runs_are_refused_unless_forced() {
        let d = tempfile::tempdir().unwrap();
        assert_eq!(inspect(d.path()), Holds::Nothing);
        prepare_fresh(d.path(), false).unwrap();
        std::fs::write(d.path().join("config.toml"), "").unwrap();
        assert_eq!(inspect(d.path()), Holds::Unfinished);
        std::fs::write(d.path().join(checkpoint::FILE), "x").unwrap();
        assert_eq!(inspect(d.path()), Holds::Interrupted);
        let e = prepare_fresh(d.path(), false).unwrap_err().to_string();
        assert!(e.contains("--resume") && e.contains("--force"), "{e}");
        let s = summary::Summary::default();
        summary::write(d.path(), &s).unwrap();
        assert_eq!(inspect(d.path()), Holds::Completed);
        let e = prepare_fresh(d.path(), false).unwrap_err().to_string();
        assert!(e.contains("a finished run"), "{e}");
        std::fs::write(d.path().join("notes.txt"), "mine").unwrap();
        prepare_fresh(d.path(), true).unwrap();
        assert_eq!(inspect(d.path()), Holds::Nothing);
        assert!(d.path().join("notes.txt").is_file(), "other files stay");
    }

    /// Issue 27: a folder holding only a user's timeseries.csv was overwritten without
    /// --force.
    #[test]
    fn a_users_file_with_a_run_files_name_is_not_overwritten_unless_forced() {
        let d = tempfile::tempdir().unwrap();
        std::fs::write(d.path().join("timeseries.csv"), "my data").unwrap();
        assert_eq!(inspect(d.path()), Holds::Foreign("timeseries.csv"));
        let e = prepare_fresh(d.path(), false).unwrap_err().to_string();
        assert!(
            e.contains("timeseries.csv but no run") && e.contains("--force"),
            "{e}"
        );
        prepare_fresh(d.path(), true).unwrap();
        assert_eq!(inspect(d.path()), Holds::Nothing);
    }
}
