//! How far a run got, reported as an output on every accepted state.

use crate::simulation::{Output, StepView, Trigger};

/// Where a run reports how far it got (a progress bar in the CLI).
pub trait Progress: Send {
    /// An iteration of the packing's relaxation: its energy (units F0 ⟨R⟩) and largest
    /// force (units F0).
    fn packing(&mut self, _iteration: u64, _energy: f64, _max_force: f64) {}
    /// An accepted state at `strain` of the run's `total`.
    fn shear(&mut self, _strain: f64, _total: f64) {}
    /// Something the user should know that does not stop the run (on stderr by default,
    /// also for [`Silent`]).
    fn warn(&mut self, message: &str) {
        eprintln!("warning: {message}");
    }
}

/// Reports no progress (warnings still go to stderr).
pub struct Silent;
impl Progress for Silent {}

/// The strain of every accepted state, to a [`Progress`].
pub struct Reports {
    progress: Box<dyn Progress>,
    /// The run's total strain (transient and measured).
    total: f64,
}

impl Reports {
    /// Reports to `progress` against a run of `total` strain.
    pub fn new(progress: Box<dyn Progress>, total: f64) -> Reports {
        Reports { progress, total }
    }
}

impl Output for Reports {
    fn name(&self) -> &'static str {
        "progress"
    }

    fn trigger(&self) -> Trigger {
        Trigger::EveryStep
    }

    fn write(&mut self, s: &StepView) -> anyhow::Result<()> {
        self.progress.shear(s.strain, self.total);
        Ok(())
    }
}
