//! The tables a run writes when it ends, as an output: `events.csv`, `drops.csv`,
//! `t1.csv` and `final.csv`, from the measurements at the last state (also after a
//! failure, so that what was measured is kept).

use crate::io::files::{foam_csv, write_atomic};
use crate::io::run_folder;
use crate::io::tables::{to_csv, DropRow, EventRow, T1Row};
use crate::model::Foam;
use crate::simulation::{Output, StepView, Trigger};
use std::path::PathBuf;

/// Writes the end-of-run tables into its run folder.
pub struct EndTables {
    dir: PathBuf,
}

impl EndTables {
    /// The tables of the run folder `dir`.
    pub fn new(dir: PathBuf) -> EndTables {
        EndTables { dir }
    }
}

impl Output for EndTables {
    fn name(&self) -> &'static str {
        "end-tables"
    }

    fn trigger(&self) -> Trigger {
        Trigger::AtEnd
    }

    fn write(&mut self, _s: &StepView) -> anyhow::Result<()> {
        Ok(())
    }

    fn finish(&mut self, s: &StepView) -> anyhow::Result<()> {
        let m = s.measurements;
        let e_b = m.e_b(s.pos.len());
        let events: Vec<EventRow> = m
            .rearrangements
            .events()
            .iter()
            .map(|e| EventRow::new(e, e_b))
            .collect();
        write_atomic(&self.dir.join(run_folder::EVENTS), &to_csv(&events)?)?;
        let turnover = m.turnover.as_ref();
        let drops: Vec<DropRow> = m
            .drops
            .drops()
            .iter()
            .map(|d| DropRow::new(d, e_b, turnover.and_then(|t| t.expected(d.duration()))))
            .collect();
        write_atomic(&self.dir.join(run_folder::DROPS), &to_csv(&drops)?)?;
        let t1s: Vec<T1Row> = m.t1.events().iter().map(T1Row::from).collect();
        write_atomic(&self.dir.join(run_folder::T1S), &to_csv(&t1s)?)?;
        let last = Foam {
            bx: s.model.bx,
            pos: s.pos.to_vec(),
            radii: s.model.radii.clone(),
            kinds: s.model.kinds.clone(),
        };
        write_atomic(&self.dir.join(run_folder::FINAL), &foam_csv(&last)?)?;
        Ok(())
    }
}
