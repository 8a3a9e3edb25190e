//! `checkpoint.json` as an output: written on its grid of strain (and of time, for a foam
//! that may stop straining) and at the first accepted state after a stop was asked for,
//! which then ends the run with [`Interrupted`]; with the crash hook the resume tests use.

use super::{Checkpoint, RunInfo};
use crate::app::interrupt::{self, Interrupted, Stopped};
use crate::io::checkpoint;
use crate::simulation::{Output, Saved, StepView, Trigger};
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// Writes the run's checkpoint, never at its start (a fresh run has none until its first)
/// or its end (a finished run has nothing to resume).
pub struct Checkpoints {
    dir: PathBuf,
    trigger: Trigger,
    /// The run's resolved configuration, as `config.toml` holds it.
    config: String,
    /// The run's facts, with the wall time before this part of it, and the clock of
    /// this part.
    info: RunInfo,
    clock: Instant,
    /// The run ends at this strain, or at this time (a stress-controlled run).
    end: (f64, f64),
    /// The strain of the last checkpoint written or resumed from.
    pub last: Option<f64>,
    abort: Arc<Mutex<AbortHook>>,
}

impl Checkpoints {
    /// Checkpoints of the run in `dir` on `trigger`; `last` is the strain of the one it
    /// resumes from. The second output counts steps for the crash hook
    /// (`FOAM_ABORT_AFTER_CHECKPOINT`); add it before this one.
    pub fn new(
        dir: PathBuf,
        trigger: Trigger,
        config: String,
        (info, clock): (RunInfo, Instant),
        end: (f64, f64),
        last: Option<f64>,
    ) -> (Checkpoints, AbortAfterCheckpoint) {
        let abort = Arc::new(Mutex::new(AbortHook::from_env()));
        let hook = AbortAfterCheckpoint(abort.clone());
        let c = Checkpoints {
            dir,
            trigger,
            config,
            info,
            clock,
            end,
            last,
            abort,
        };
        (c, hook)
    }
}

impl Output for Checkpoints {
    fn name(&self) -> &'static str {
        "checkpoints"
    }

    fn trigger(&self) -> Trigger {
        self.trigger
    }

    fn due_anyway(&self) -> bool {
        interrupt::requested()
    }

    fn takes_saved(&self) -> bool {
        true
    }

    fn write(&mut self, _s: &StepView) -> anyhow::Result<()> {
        Ok(())
    }

    fn write_saved(&mut self, s: &StepView, saved: &Saved) -> anyhow::Result<()> {
        if s.step == 0 || s.strain >= self.end.0 || s.t >= self.end.1 {
            return Ok(());
        }
        let c = Checkpoint {
            config: self.config.clone(),
            info: RunInfo {
                wall_seconds: self.info.wall_seconds + self.clock.elapsed().as_secs_f64(),
                ..self.info
            },
            simulation: saved.clone(),
        };
        checkpoint::write(&self.dir.join(checkpoint::FILE), &c)?;
        self.last = Some(s.strain);
        if interrupt::requested() {
            return Err(Interrupted {
                dir: self.dir.clone(),
                at: Stopped::Checkpointed(s.strain),
            }
            .into());
        }
        self.abort.lock().expect("not poisoned").checkpoint();
        Ok(())
    }
}

/// Counts accepted states for the crash hook of [`Checkpoints`].
pub struct AbortAfterCheckpoint(Arc<Mutex<AbortHook>>);

impl Output for AbortAfterCheckpoint {
    fn name(&self) -> &'static str {
        "abort-hook"
    }

    fn trigger(&self) -> Trigger {
        Trigger::EveryStep
    }

    fn write(&mut self, s: &StepView) -> anyhow::Result<()> {
        if s.step > 0 {
            self.0.lock().expect("not poisoned").step();
        }
        Ok(())
    }
}

/// A crash at a chosen point, for the tests of resume: `FOAM_ABORT_AFTER_CHECKPOINT=K,S`
/// aborts the process `S` accepted steps after writing its `K`-th checkpoint (`K` alone:
/// right after it), as a kill would, but at a point a test can choose.
struct AbortHook {
    /// `(checkpoints to write, steps after the last of them)`.
    at: Option<(u64, u64)>,
    checkpoints: u64,
    steps_since: u64,
}

impl AbortHook {
    fn from_env() -> AbortHook {
        let at = std::env::var("FOAM_ABORT_AFTER_CHECKPOINT")
            .ok()
            .and_then(|v| {
                let mut it = v.split(',').map(|x| x.trim().parse::<u64>().ok());
                Some((it.next()??, it.next().flatten().unwrap_or(0)))
            });
        AbortHook {
            at,
            checkpoints: 0,
            steps_since: 0,
        }
    }

    fn checkpoint(&mut self) {
        self.checkpoints += 1;
        self.steps_since = 0;
        self.check();
    }

    fn step(&mut self) {
        self.steps_since += 1;
        self.check();
    }

    fn check(&self) {
        if self.at == Some((self.checkpoints, self.steps_since)) {
            std::process::abort();
        }
    }
}
