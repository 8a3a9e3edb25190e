//! SIGTERM and SIGINT: a run stops at its next accepted step with a checkpoint, instead of
//! losing everything since the last one.
//!
//! [`install`] (called by `foam run` and `foam sweep`) turns the first SIGTERM or SIGINT
//! into the flag of [`crate::model::cancel`], which the run loop reads after every accepted
//! step ([`requested`]); the run then writes its checkpoint, flushes its outputs, writes
//! `summary.json` with status `interrupted` and ends with [`Interrupted`], which the binary
//! turns into exit code [`EXIT_CODE`]. The packing and AQS relaxations poll the flag too:
//! a step stopped inside is dropped, and the run resumes from its last checkpoint. A
//! second SIGINT ends the process at once, as without a handler.

use crate::model::cancel;
use anyhow::Result;
use std::path::PathBuf;

/// The exit code of a command stopped by SIGTERM or SIGINT after checkpointing: the run is
/// resumable (`foam run --resume DIR`, or the same `foam sweep` again).
pub const EXIT_CODE: u8 = 3;

/// Catches SIGTERM and SIGINT for the rest of the process. A second SIGINT (Ctrl-C twice)
/// kills it; further SIGTERMs do not, since Slurm's `scancel` may signal both the batch
/// script (which forwards it) and the run (Slurm's SIGKILL after `KillWait` still ends it).
pub fn install() -> Result<()> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    // the default action runs only once the flag is set: on a second SIGINT
    signal_hook::flag::register_conditional_default(SIGINT, cancel::flag())?;
    for sig in [SIGTERM, SIGINT] {
        signal_hook::flag::register(sig, cancel::flag())?;
    }
    // past `ulimit -f` the kernel's default for SIGXFSZ kills the process without a word;
    // with a handler the write fails with EFBIG instead, and the run stops with that error
    // in its summary (issue 27)
    let ignored = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    signal_hook::flag::register(signal_hook::consts::SIGXFSZ, ignored)?;
    Ok(())
}

/// Whether a signal asked the process to stop.
pub fn requested() -> bool {
    cancel::requested()
}

/// A run (or a sweep) stopped by a signal.
#[derive(Debug, Clone, PartialEq)]
pub struct Interrupted {
    /// The run folder, or the sweep's folder.
    pub dir: PathBuf,
    /// Where it stopped and, for a run, the strain it resumes from.
    pub at: Stopped,
}

/// Where a run stopped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Stopped {
    /// Between steps, after writing a checkpoint at this strain.
    Checkpointed(f64),
    /// Inside a step (the packing, an AQS relaxation), which is dropped: the run resumes
    /// from its last checkpoint, at this strain, if it wrote one.
    InsideStep(Option<f64>),
    /// A sweep: its running points wrote checkpoints.
    Sweep,
}

impl std::fmt::Display for Interrupted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let dir = self.dir.display();
        match self.at {
            Stopped::Checkpointed(strain) => write!(
                f,
                "{dir}: interrupted by a signal at strain {strain}; checkpoint written, \
                 continue with `foam run --resume {dir}`"
            ),
            Stopped::InsideStep(Some(strain)) => write!(
                f,
                "{dir}: interrupted by a signal inside a step; the run continues from its \
                 checkpoint at strain {strain} with `foam run --resume {dir}`"
            ),
            Stopped::InsideStep(None) => write!(
                f,
                "{dir}: interrupted by a signal before the run's first checkpoint; start it \
                 again with --force"
            ),
            Stopped::Sweep => write!(
                f,
                "{dir}: sweep interrupted by a signal; the running points wrote checkpoints, \
                 the same sweep again continues them"
            ),
        }
    }
}

impl std::error::Error for Interrupted {}
