//! An in-memory record of a run: the rows `timeseries.csv` would hold, kept in a vector for
//! a program that reads them without files.

use super::outputs::timeseries_row;
use super::{Output, StepView, Trigger};
use crate::io::tables::TimeseriesRow;

/// Keeps a row per state on its trigger: by default those of `timeseries.csv` (time,
/// strain, energy, stress, contacts, ...: [`TimeseriesRow`]), or any row a function makes
/// of a state. Read it after the run with [`super::Simulation::output`].
///
/// ```no_run
/// use foam::simulation::{recorder::Recorder, Simulation, Trigger};
/// # fn run(mut sim: Simulation) -> foam::simulation::Result<()> {
/// sim.add_output(Box::new(Recorder::timeseries(Trigger::Every(0.01))));
/// sim.run_until(1.0)?;
/// let rows = &sim.output::<Recorder>().unwrap().rows;
/// let energy: Vec<f64> = rows.iter().map(|r| r.energy).collect();
/// # Ok(()) }
/// ```
pub struct Recorder<R = TimeseriesRow> {
    trigger: Trigger,
    row: fn(&StepView) -> Option<R>,
    /// The rows so far, in the order of the states.
    pub rows: Vec<R>,
}

impl Recorder<TimeseriesRow> {
    /// The rows of `timeseries.csv` on `trigger`.
    pub fn timeseries(trigger: Trigger) -> Recorder<TimeseriesRow> {
        Recorder::new(trigger, timeseries_row)
    }
}

impl<R> Recorder<R> {
    /// The rows `row` makes of the states on `trigger` (a state may give none).
    pub fn new(trigger: Trigger, row: fn(&StepView) -> Option<R>) -> Recorder<R> {
        Recorder {
            trigger,
            row,
            rows: Vec::new(),
        }
    }
}

impl<R: Send + 'static> Output for Recorder<R> {
    fn name(&self) -> &'static str {
        "recorder"
    }

    fn trigger(&self) -> Trigger {
        self.trigger
    }

    /// Its rows are not saved in checkpoints: a restored simulation records from there on.
    fn write(&mut self, s: &StepView) -> anyhow::Result<()> {
        self.rows.extend((self.row)(s));
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::config::Config;
    use crate::simulation::Simulation;

    /// The recorder keeps what `timeseries.csv` writes: a row on every grid point from
    /// strain 0, each of the state it names.
    #[test]
    fn it_keeps_a_row_per_grid_point() {
        let mut cfg = Config::default();
        cfg.system.n_bubbles = 36;
        cfg.shear.rate = 1e-2;
        let (foam, _) =
            crate::model::packing::generate(&cfg.packing_spec(), &mut |_, _, _| {}).unwrap();
        let mut sim = Simulation::new(&foam, &cfg).unwrap();
        sim.add_output(Box::new(Recorder::timeseries(Trigger::Every(0.02))));
        sim.run_until(0.1).unwrap();
        let rows = &sim.output::<Recorder>().unwrap().rows;
        let strains: Vec<f64> = rows.iter().map(|r| r.strain).collect();
        assert_eq!(strains.len(), 6, "{strains:?}");
        for (k, g) in strains.iter().enumerate() {
            assert!((g - 0.02 * k as f64).abs() < 1e-12, "{strains:?}");
        }
        assert_eq!(rows.last().unwrap().energy, sim.model.inter.energy);
        assert!(sim
            .output::<crate::simulation::outputs::Trajectory>()
            .is_none());
    }
}
