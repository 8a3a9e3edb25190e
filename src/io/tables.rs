//! The CSV tables of a run folder (MODEL.md §9) as typed rows, read and written with the `csv`
//! crate: one struct per table, its columns named by its fields.
//!
//! Numbers are written in shortest round-trip form, so a value read back is bit-identical.
//! Readers take columns by name (extra columns are ignored, so files written by later
//! versions still read) and every error names the file and its line.

use super::names;
use crate::measure::events::{Drop, T1};
use crate::measure::rearrangements::Rearrangement;
use anyhow::{anyhow, Context, Result};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::Path;

/// A row type of a table: its header, written even when the table has no rows.
pub trait Table: Serialize {
    /// The columns in file order: the header line, and the order of each row's fields.
    const COLUMNS: &'static [&'static str];
    /// Columns a file must have to be read (columns added later may be missing).
    const REQUIRED: &'static [&'static str] = Self::COLUMNS;
}

/// The unit of every column of the run folder's tables and of every field of
/// `summary.json`, by name: one name, one unit, in every file (MODEL.md §1, §9). "1" is a
/// pure number (strain included), "count" a number of things, "bool" true or false.
pub const UNITS: &[(&str, &str)] = &[
    // time
    ("t", "tau_d"),
    ("step_size", "tau_d"),
    ("duration_tau", "tau_d"),
    ("relax_time", "tau_d"),
    ("time_end", "tau_d"),
    ("wall_seconds", "s"),
    // strain and strain durations
    ("strain", "1"),
    ("start_strain", "1"),
    ("end_strain", "1"),
    ("begin_strain", "1"),
    ("mid_strain", "1"),
    ("duration", "1"),
    ("strain_measured", "1"),
    ("strain_end", "1"),
    ("amplitude", "1"),
    // rates
    ("rate", "1/tau_d"),
    ("rate_measured", "1/tau_d"),
    ("frequency", "1/tau_d"),
    ("rate_drops", "1/(bubble strain)"),
    ("rate_t1", "1/(bubble strain)"),
    ("rate_events", "1/(bubble strain)"),
    // energies
    ("energy", "F0 <R>"),
    ("energy_per_bubble", "F0 <R>"),
    ("wall_energy", "F0 <R>"),
    ("delta_e", "F0 <R>"),
    ("e_b", "F0 <R>"),
    ("e_b_plates", "F0 <R>"),
    ("delta_e_over_eb", "1"),
    // stresses and moduli (force per unit length in 2D)
    ("stress_xy", "F0/<R>"),
    ("stress_xy_mean", "F0/<R>"),
    ("stress_xy_sem", "F0/<R>"),
    ("stress_xy_time_mean", "F0/<R>"),
    ("pressure_mean", "F0/<R>"),
    ("pressure_sem", "F0/<R>"),
    ("stress_applied", "F0/<R>"),
    ("storage_modulus", "F0/<R>"),
    ("loss_modulus", "F0/<R>"),
    ("plate_drag", "b/<R>"),
    ("max_force", "F0"),
    // lengths
    ("x", "<R>"),
    ("y", "<R>"),
    ("lx", "<R>"),
    ("ly", "<R>"),
    ("drag_ramp", "<R>"),
    // pure numbers
    ("phi", "1"),
    ("proximity", "1"),
    ("coordination", "1"),
    ("fraction_in_drops", "1"),
    ("turnover", "[strain lag, bubbles]"),
    ("n_expected", "count"),
    // counts
    ("contacts", "count"),
    ("rattlers", "count"),
    ("n_changed", "count"),
    ("n_bubbles", "count"),
    ("n_interior", "count"),
    ("n_bottom", "count"),
    ("n_top", "count"),
    ("n_t1", "count"),
    ("drops_total", "count"),
    ("drops_counted", "count"),
    ("t1_total", "count"),
    ("t1_counted", "count"),
    ("events_total", "count"),
    ("events_counted", "count"),
    ("cycles_measured", "count"),
    ("steps_accepted", "count"),
    ("steps_rejected", "count"),
    ("rhs_evaluations", "count"),
    ("integration_steps", "count"),
    ("neighbour_list_builds", "count"),
    ("equilibration_iterations", "count"),
    ("peak_memory_bytes", "bytes"),
    // identities and flags
    ("i", "bubble index"),
    ("j", "bubble index"),
    ("k", "bubble index"),
    ("l", "bubble index"),
    ("seed", "-"),
    ("version", "-"),
    ("status", "-"),
    ("error", "-"),
    ("dissipation", "-"),
    ("boundary", "-"),
    ("protocol", "-"),
    ("method", "-"),
    ("counted", "bool"),
    ("measured", "0 or 1"),
];

/// The unit of a column or summary field named `name` ([`UNITS`]).
pub fn unit(name: &str) -> Option<&'static str> {
    UNITS.iter().find(|(n, _)| *n == name).map(|(_, u)| *u)
}

/// The run folder's tables and their columns, for the units table of `summary.json`.
pub const RUN_TABLES: &[(&str, &[&str])] = &[
    (names::TIMESERIES, TimeseriesRow::COLUMNS),
    (names::AQS, AqsRow::COLUMNS),
    (names::DROPS, DropRow::COLUMNS),
    (names::T1S, T1Row::COLUMNS),
    (names::EVENTS, EventRow::COLUMNS),
];

/// A whole table in memory: the header, then one line per row.
pub fn to_csv<T: Table>(rows: &[T]) -> Result<Vec<u8>> {
    let mut w = TableWriter::<T, Vec<u8>>::new(Vec::new())?;
    for r in rows {
        w.write(r)?;
    }
    w.into_inner()
}

/// A table streamed to `out` one row at a time (the time series of a long run).
pub struct TableWriter<T: Table, W: Write> {
    inner: csv::Writer<W>,
    _row: std::marker::PhantomData<T>,
}

impl<T: Table, W: Write> TableWriter<T, W> {
    /// Writes the header first.
    pub fn new(out: W) -> Result<Self> {
        let mut w = Self::append(out);
        w.inner.write_record(T::COLUMNS)?;
        Ok(w)
    }

    /// Continues a table whose header is already in `out`.
    pub fn append(out: W) -> Self {
        TableWriter {
            inner: csv::WriterBuilder::new()
                .has_headers(false)
                .from_writer(out),
            _row: std::marker::PhantomData,
        }
    }

    /// Writes `row` as the next line (buffered until [`TableWriter::flush`]).
    pub fn write(&mut self, row: &T) -> Result<()> {
        self.inner
            .serialize(row)
            .context("cannot write a table row")
    }

    /// Passes the rows written so far on to the underlying writer.
    pub fn flush(&mut self) -> Result<()> {
        self.inner.flush().context("cannot flush a table")
    }

    /// The underlying writer (flushed).
    pub fn flushed(&mut self) -> Result<&W> {
        self.flush()?;
        Ok(self.inner.get_ref())
    }

    /// The underlying writer, after flushing the rows still buffered.
    pub fn into_inner(self) -> Result<W> {
        self.inner
            .into_inner()
            .map_err(|e| anyhow!("cannot flush a table: {}", e.error()))
    }
}

/// A writer that counts the bytes it passed on: the length of a streamed file, for resume.
pub struct Counting<W: Write> {
    inner: W,
    bytes: u64,
}

impl<W: Write> Counting<W> {
    /// Counts from `bytes` (the length already in the file).
    pub fn new(inner: W, bytes: u64) -> Self {
        Counting { inner, bytes }
    }

    /// The file's length so far: the starting length plus the bytes written since.
    pub fn bytes(&self) -> u64 {
        self.bytes
    }
}

impl<W: Write> Write for Counting<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.bytes += n as u64;
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

/// Reads the table at `path`. Lines starting with `#` are comments.
pub fn read_table<T: Table + DeserializeOwned>(path: &Path) -> Result<Vec<T>> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    parse_table(&bytes).map_err(|e| anyhow!("{}:{e}", path.display()))
}

/// Parses a table; errors start with the 1-based line they occurred on (`3: ...`).
pub fn parse_table<T: Table + DeserializeOwned>(bytes: &[u8]) -> Result<Vec<T>> {
    let mut r = csv::ReaderBuilder::new()
        .comment(Some(b'#'))
        .trim(csv::Trim::All)
        .from_reader(bytes);
    let headers = r
        .headers()
        .map_err(|e| anyhow!("1: {}", describe(&e, None)))?
        .clone();
    if headers.is_empty() {
        return Err(anyhow!("1: empty file, expected a header"));
    }
    // the header line is the first line that is not a comment
    let header_line = headers.position().map_or(1, |p| p.line());
    for c in T::REQUIRED {
        if !headers.iter().any(|h| h == *c) {
            return Err(anyhow!("{header_line}: missing column `{c}`"));
        }
    }
    let mut rows = Vec::new();
    for rec in r.records() {
        let rec = rec.map_err(|e| {
            let line = e.position().map_or(0, |p| p.line());
            anyhow!("{line}: {}", describe(&e, None))
        })?;
        let line = rec.position().map_or(0, |p| p.line());
        let row = rec
            .deserialize(Some(&headers))
            .map_err(|e| anyhow!("{line}: {}", describe(&e, Some((&headers, &rec)))))?;
        rows.push(row);
    }
    Ok(rows)
}

/// A csv error without its own position prefix (we add file and line), naming the column.
fn describe(e: &csv::Error, row: Option<(&csv::StringRecord, &csv::StringRecord)>) -> String {
    match e.kind() {
        csv::ErrorKind::Deserialize { err, .. } => match (err.field(), row) {
            (Some(k), Some((headers, rec))) => {
                let k = k as usize;
                let name = headers.get(k).unwrap_or("?");
                let value = rec.get(k).unwrap_or("");
                format!("column `{name}` = `{value}`: {}", err.kind())
            }
            _ => err.kind().to_string(),
        },
        csv::ErrorKind::UnequalLengths {
            expected_len, len, ..
        } => {
            format!("{len} fields, the header has {expected_len}")
        }
        csv::ErrorKind::Utf8 { err, .. } => {
            format!("field {} is not valid UTF-8 text", err.field() + 1)
        }
        csv::ErrorKind::Io(err) => format!("cannot read: {err}"),
        _ => e.to_string(),
    }
}

/// `timeseries.csv`: the state on the output strain grid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TimeseriesRow {
    /// Time since shearing started (units tau_d; under AQS the relaxation times summed).
    pub t: f64,
    /// The run's strain: the imposed `gamma`, or under oscillatory shear the accumulated
    /// `int |d gamma|`.
    pub strain: f64,
    /// Elastic energy `E` of the overlapping bubble pairs, plate walls excluded (units
    /// F0 ⟨R⟩).
    pub energy: f64,
    /// `E / N_bub` (units F0 ⟨R⟩); its average over the measured part is `E_b`.
    pub energy_per_bubble: f64,
    /// Energy of interior bubbles pressed into the plates, kept apart from `E` (units
    /// F0 ⟨R⟩; 0 under Lees–Edwards).
    pub wall_energy: f64,
    /// Shear stress `sigma_xy` (virial, units F0 / ⟨R⟩), positive when the foam resists
    /// the shear.
    pub stress_xy: f64,
    /// Overlapping bubble pairs, plate bubbles' pairs included (a plate is no contact).
    pub contacts: usize,
    /// Mean contacts per bubble, `2 contacts / N_bub` over all bubbles, rattlers included.
    pub coordination: f64,
    /// Interior bubbles with fewer than 3 contacts (one pass, not pruned repeatedly as in
    /// [`crate::model::contacts::rigid_coordination`]).
    pub rattlers: usize,
    /// The accepted time step that led to this state (units tau_d; 0 for the initial state;
    /// under AQS the step's relaxation time).
    pub step_size: f64,
    /// 1 past the transient (`shear.transient`): the row is in the measured part; 0 in
    /// the transient. A number, not `true`/`false`, so that the file stays all-numeric
    /// for `numpy.loadtxt`.
    #[serde(default)]
    pub measured: u8,
}

impl Table for TimeseriesRow {
    /// All but `measured`, which older runs lack.
    const REQUIRED: &'static [&'static str] = Self::COLUMNS.split_at(10).0;
    const COLUMNS: &'static [&'static str] = &[
        "t",
        "strain",
        "energy",
        "energy_per_bubble",
        "wall_energy",
        "stress_xy",
        "contacts",
        "coordination",
        "rattlers",
        "step_size",
        "measured",
    ];
}

/// `aqs.csv`: one row per quasistatic step, at its relaxed state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AqsRow {
    /// Imposed strain of the step.
    pub strain: f64,
    /// Elastic energy `E` of the relaxed state (units F0 ⟨R⟩).
    pub energy: f64,
    /// Shear stress `sigma_xy` of the relaxed state (virial, units F0 / ⟨R⟩).
    pub stress_xy: f64,
    /// Relaxation time of the step (units tau_d).
    pub relax_time: f64,
    /// Integration steps the relaxation took (Newton iterations included under
    /// continuation).
    pub integration_steps: u64,
    /// Force (right-hand-side) evaluations the relaxation took.
    pub rhs_evaluations: u64,
    /// Largest interior force at the relaxed state.
    pub max_force: f64,
}

impl Table for AqsRow {
    const COLUMNS: &'static [&'static str] = &[
        "strain",
        "energy",
        "stress_xy",
        "relax_time",
        "integration_steps",
        "rhs_evaluations",
        "max_force",
    ];
}

/// `drops.csv`: every energy drop of MODEL.md §7.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DropRow {
    /// Strain of the local maximum of `E` where the drop starts.
    pub start_strain: f64,
    /// Strain of the next local minimum, where it ends.
    pub end_strain: f64,
    /// Duration in strain, `end_strain - start_strain`.
    pub duration: f64,
    /// Duration in time (units tau_d).
    #[serde(default)]
    pub duration_tau: f64,
    /// `Delta E = E_start - E_end > 0` (units F0 ⟨R⟩).
    pub delta_e: f64,
    /// `Delta E / E_b`, with the run's own `E_b`; empty when the run measured nothing
    /// (`E_b = 0`: it stopped in its transient).
    pub delta_e_over_eb: Option<f64>,
    /// `N`: bubbles whose set of overlapping neighbours at the end differs from that at
    /// the start.
    pub n_changed: usize,
    /// `N >= 3` ([`crate::measure::events::MIN_COUNTED_N`]): the drop enters the
    /// statistics.
    pub counted: bool,
    /// The `N` that ordinary neighbour turnover gives over the drop's duration
    /// ([`crate::measure::events::Turnover`]); empty for older runs.
    #[serde(default)]
    pub n_expected: Option<f64>,
}

impl Table for DropRow {
    const REQUIRED: &'static [&'static str] = &[
        "start_strain",
        "end_strain",
        "duration",
        "delta_e",
        "delta_e_over_eb",
        "n_changed",
        "counted",
    ];
    const COLUMNS: &'static [&'static str] = &[
        "start_strain",
        "end_strain",
        "duration",
        "duration_tau",
        "delta_e",
        "delta_e_over_eb",
        "n_changed",
        "counted",
        "n_expected",
    ];
}

impl DropRow {
    /// `delta_e_over_eb`, NaN for a run that measured nothing (which `foam analyze`
    /// refuses).
    pub fn ratio(&self) -> f64 {
        self.delta_e_over_eb.unwrap_or(f64::NAN)
    }

    /// The row of drop `d` in a run with mean energy per bubble `e_b`, with the `N` that
    /// turnover alone would give over its duration.
    pub fn new(d: &Drop, e_b: f64, n_expected: Option<f64>) -> DropRow {
        DropRow {
            start_strain: d.start_strain,
            end_strain: d.end_strain,
            duration: d.duration(),
            duration_tau: d.duration_tau(),
            delta_e: d.delta_e,
            delta_e_over_eb: (e_b > 0.0).then(|| d.delta_e_over_eb(e_b)),
            n_changed: d.n_changed,
            counted: d.counted,
            n_expected,
        }
    }
}

/// `t1.csv`: every T1 event of MODEL.md §7.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct T1Row {
    /// First bubble of the neighbour pair that separated (`i < j`).
    pub i: u32,
    /// Second bubble of the pair that separated.
    pub j: u32,
    /// First of the two common neighbours of `i` and `j` that became neighbours (`k < l`).
    pub k: u32,
    /// Second of the common neighbours that became neighbours.
    pub l: u32,
    /// Strain of the first state in which `i`, `j` are no longer neighbours.
    pub begin_strain: f64,
    /// Strain of the first state in which `k`, `l` are neighbours.
    pub end_strain: f64,
    /// The event's strain, the midpoint `(begin_strain + end_strain) / 2`.
    pub mid_strain: f64,
    /// Duration in strain, `end_strain - begin_strain` (below `analysis.t1_max_duration`).
    pub duration: f64,
    /// Began inside the measured part (`begin_strain` past `shear.transient`).
    pub counted: bool,
}

impl Table for T1Row {
    const COLUMNS: &'static [&'static str] = &[
        "i",
        "j",
        "k",
        "l",
        "begin_strain",
        "end_strain",
        "mid_strain",
        "duration",
        "counted",
    ];
}

impl From<&T1> for T1Row {
    fn from(t: &T1) -> T1Row {
        T1Row {
            i: t.i,
            j: t.j,
            k: t.k,
            l: t.l,
            begin_strain: t.begin_strain,
            end_strain: t.end_strain,
            mid_strain: t.mid_strain(),
            duration: t.duration(),
            counted: t.counted,
        }
    }
}

/// `events.csv`: one rearrangement (a cluster of T1s in space and time, MODEL.md §7).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EventRow {
    /// Earliest begin of its T1s (strain).
    pub start_strain: f64,
    /// Latest end of its T1s (strain).
    pub end_strain: f64,
    /// Its span in time, from the earliest T1 begin to the latest end (units tau_d).
    pub duration_tau: f64,
    /// Centre: the mean x of its bubbles when the event closed (units ⟨R⟩, in `[0, L_x)`).
    pub x: f64,
    /// Centre: the mean y of its bubbles when the event closed (units ⟨R⟩).
    pub y: f64,
    /// Distinct bubbles of its T1s (at least 4).
    pub n_bubbles: usize,
    /// T1 events in it.
    pub n_t1: usize,
    /// Elastic energy of its bubbles when they joined minus when it closed (units F0 ⟨R⟩);
    /// either sign (MODEL.md §7).
    pub delta_e: f64,
    /// `delta_e / E_b`, with the run's own `E_b`; empty when the run measured nothing
    /// (`E_b = 0`).
    pub delta_e_over_eb: Option<f64>,
    /// Began inside the measured part.
    pub counted: bool,
}

impl Table for EventRow {
    const COLUMNS: &'static [&'static str] = &[
        "start_strain",
        "end_strain",
        "duration_tau",
        "x",
        "y",
        "n_bubbles",
        "n_t1",
        "delta_e",
        "delta_e_over_eb",
        "counted",
    ];
}

impl EventRow {
    /// `delta_e_over_eb`, NaN for a run that measured nothing (which `foam analyze`
    /// refuses).
    pub fn ratio(&self) -> f64 {
        self.delta_e_over_eb.unwrap_or(f64::NAN)
    }

    /// The row of event `r` in a run with mean energy per bubble `e_b`.
    pub fn new(r: &Rearrangement, e_b: f64) -> EventRow {
        EventRow {
            start_strain: r.start_strain,
            end_strain: r.end_strain,
            duration_tau: r.end_time - r.start_time,
            x: r.x,
            y: r.y,
            n_bubbles: r.n_bubbles,
            n_t1: r.n_t1,
            delta_e: r.delta_e,
            delta_e_over_eb: (e_b > 0.0).then(|| r.delta_e / e_b),
            counted: r.counted,
        }
    }
}

/// `start.csv`, `final.csv`: one bubble of a configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BubbleRow {
    /// Bubble index, `0, 1, ...` in file order.
    pub i: usize,
    /// Centre's x, folded into `[0, L_x)` (units ⟨R⟩).
    pub x: f64,
    /// Centre's y, in `[0, L_y]` (units ⟨R⟩; in `[0, L_y)` under Lees–Edwards).
    pub y: f64,
    /// Radius `R_i` (units ⟨R⟩).
    pub radius: f64,
    /// Interior, or glued to the bottom or the top plate (`interior`, `bottom`, `top`).
    pub kind: crate::model::Kind,
}

impl Table for BubbleRow {
    const COLUMNS: &'static [&'static str] = &["i", "x", "y", "radius", "kind"];
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A run that measured nothing (`E_b = 0`, stopped in its transient) writes its drops
    /// with an empty ratio, not `inf` or `NaN` (a regression: `Delta E / 0`).
    #[test]
    fn ratios_without_an_e_b_are_empty() {
        let d = crate::measure::events::Drop {
            start_strain: 0.1,
            end_strain: 0.2,
            start_time: 100.0,
            end_time: 200.0,
            e_start: 1.0,
            e_end: 0.5,
            delta_e: 0.5,
            n_changed: 4,
            counted: false,
        };
        let rows = [DropRow::new(&d, 0.0, None), DropRow::new(&d, 0.25, None)];
        let text = String::from_utf8(to_csv(&rows).unwrap()).unwrap();
        assert!(!text.contains("inf") && !text.contains("NaN"), "{text}");
        let back: Vec<DropRow> = parse_table(text.as_bytes()).unwrap();
        assert_eq!(back[0].delta_e_over_eb, None);
        assert_eq!(back[1].delta_e_over_eb, Some(2.0));
    }

    /// The header each table writes is the one serde derives from its fields.
    fn header_matches<T: Table + Clone>(row: T) {
        let mut w = csv::Writer::from_writer(Vec::new());
        w.serialize(row.clone()).unwrap();
        let auto = String::from_utf8(w.into_inner().unwrap()).unwrap();
        let ours = String::from_utf8(to_csv(&[row]).unwrap()).unwrap();
        assert_eq!(auto, ours);
        assert_eq!(
            String::from_utf8(to_csv::<T>(&[]).unwrap()).unwrap(),
            T::COLUMNS.join(",") + "\n"
        );
    }

    #[test]
    fn headers_match_the_fields_and_rows_round_trip() {
        let drop = DropRow {
            start_strain: 0.1 + 0.2,
            end_strain: 1.0 / 3.0,
            duration: 1e-300,
            duration_tau: 2.0,
            delta_e: 5e-324,
            delta_e_over_eb: Some(2.5),
            n_changed: 7,
            counted: true,
            n_expected: Some(3.25),
        };
        header_matches(drop.clone());
        // an older drops.csv without the column still reads
        let old = "start_strain,end_strain,duration,delta_e,delta_e_over_eb,n_changed,counted\n0,1,1,0.5,2,4,true\n";
        let rows: Vec<DropRow> = parse_table(old.as_bytes()).unwrap();
        assert_eq!(rows[0].n_expected, None);
        let back: Vec<DropRow> =
            parse_table(&to_csv(std::slice::from_ref(&drop)).unwrap()).unwrap();
        assert_eq!(back, vec![drop]);
        header_matches(T1Row {
            i: 1,
            j: 2,
            k: 3,
            l: 4,
            begin_strain: 0.5,
            end_strain: 0.75,
            mid_strain: 0.625,
            duration: 0.25,
            counted: false,
        });
        header_matches(TimeseriesRow {
            t: 1.0,
            strain: 1e-3,
            energy: 2.0,
            energy_per_bubble: 0.1,
            wall_energy: 0.0,
            stress_xy: -1e-4,
            contacts: 3,
            coordination: 4.5,
            rattlers: 1,
            step_size: 0.5,
            measured: 1,
        });
        header_matches(BubbleRow {
            i: 0,
            x: 1.5,
            y: 2.5,
            radius: 0.75,
            kind: crate::model::Kind::Top,
        });
    }

    #[test]
    fn errors_name_the_line_and_the_column() {
        let text = b"i,x,y,radius,kind\n0,1,2,1,interior\n1,1,x,1,top\n";
        let e = parse_table::<BubbleRow>(text).unwrap_err().to_string();
        assert!(e.starts_with("3: column `y`"), "{e}");
        let e = parse_table::<BubbleRow>(b"i,x,y,kind\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("1: missing column `radius`"), "{e}");
        let e = parse_table::<BubbleRow>(b"i,x,y,radius,kind\n0,1,2\n")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("2: 3 fields, the header has 5"), "{e}");
        let e = parse_table::<BubbleRow>(b"").unwrap_err().to_string();
        assert!(e.contains("empty"), "{e}");
        // issue 27: invalid UTF-8 printed a Rust debug struct
        let e = parse_table::<BubbleRow>(b"i,x,y,radius,kind\n\xff\xfe,1,2,1,top\n")
            .unwrap_err()
            .to_string();
        assert_eq!(e, "2: field 1 is not valid UTF-8 text");
        // comments and extra columns are fine
        let rows: Vec<BubbleRow> =
            parse_table(b"# lx=1 ly=2\ni,x,y,radius,kind,extra\n0,1,2,1,bottom,9\n").unwrap();
        assert_eq!(rows[0].kind, crate::model::Kind::Bottom);
    }
}
