//! SIGTERM and SIGINT: a run stops at its next accepted step with a checkpoint, instead of
//! losing everything since the last one.
//!
//! [`install`] (called by `foam run` and `foam sweep`) turns the first SIGTERM or SIGINT
//! into a flag that the run loop reads after every accepted step ([`requested`]); the run
//! then writes its checkpoint, flushes its outputs, writes `summary.json` with status
//! `interrupted` and ends with [`Interrupted`], which the binary turns into exit code
//! [`EXIT_CODE`]. A second SIGINT ends the process at once, as without a handler.

use anyhow::Result;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};

/// The exit code of a command stopped by SIGTERM or SIGINT after checkpointing: the run is
/// resumable (`foam run --resume DIR`, or the same `foam sweep` again).
pub const EXIT_CODE: u8 = 3;

static REQUESTED: AtomicBool = AtomicBool::new(false);

/// Catches SIGTERM and SIGINT for the rest of the process. A second SIGINT (Ctrl-C twice)
/// kills it; further SIGTERMs do not, since Slurm's `scancel` may signal both the batch
/// script (which forwards it) and the run (Slurm's SIGKILL after `KillWait` still ends it).
pub fn install() -> Result<()> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    // the default action runs only once the flag is set: on a second SIGINT
    signal_hook::flag::register_conditional_default(SIGINT, &REQUESTED)?;
    for sig in [SIGTERM, SIGINT] {
        signal_hook::flag::register(sig, &REQUESTED)?;
    }
    Ok(())
}

/// Whether a signal asked the process to stop.
pub fn requested() -> bool {
    REQUESTED.load(Ordering::SeqCst)
}

/// A run (or a sweep) stopped by a signal after writing its checkpoint(s).
#[derive(Debug, Clone, PartialEq)]
pub struct Interrupted {
    /// The run folder, or the sweep's folder.
    pub dir: PathBuf,
    /// The strain of the run's checkpoint (`None` for a sweep).
    pub strain: Option<f64>,
}

impl std::fmt::Display for Interrupted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let dir = self.dir.display();
        match self.strain {
            Some(strain) => write!(
                f,
                "{dir}: interrupted by a signal at strain {strain}; checkpoint written, \
                 continue with `foam run --resume {dir}`"
            ),
            None => write!(
                f,
                "{dir}: sweep interrupted by a signal; the running points wrote checkpoints, \
                 the same sweep again continues them"
            ),
        }
    }
}

impl std::error::Error for Interrupted {}
