//! The outputs of a run folder: `timeseries.csv` and `trajectory.gsd`, each continued
//! byte-for-byte after a resume from the state it saved.

use super::{Output, StepView, Trigger};
use crate::dynamics::nonaffine_power;
use crate::io::gsd::{GsdWriter, HoomdFrame};
use crate::io::tables::{AqsRow, Counting, Table, TableWriter, TimeseriesRow};
use crate::model::geometry::SimBox;
use crate::model::Kind;
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Seek, SeekFrom};
use std::path::{Path, PathBuf};

/// A table of the run folder streamed row by row: `timeseries.csv` on the strain grid,
/// `aqs.csv` on every quasistatic step. `row` makes a state's row (or none).
pub struct CsvOutput<R: Table> {
    name: &'static str,
    path: PathBuf,
    trigger: Trigger,
    row: fn(&StepView) -> Option<R>,
    out: TableWriter<R, Counting<BufWriter<File>>>,
}

#[derive(Serialize, Deserialize)]
struct CsvState {
    bytes: u64,
}

impl<R: Table> CsvOutput<R> {
    /// A new table at `path` (an existing file is truncated), saved in checkpoints as
    /// `name`, written on `trigger` with the rows `row` makes.
    pub fn create(
        name: &'static str,
        path: &Path,
        trigger: Trigger,
        row: fn(&StepView) -> Option<R>,
    ) -> Result<Self> {
        let f = File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
        Ok(CsvOutput {
            name,
            path: path.to_path_buf(),
            trigger,
            row,
            out: TableWriter::new(Counting::new(BufWriter::new(f), 0))?,
        })
    }

    /// Continues the file a checkpoint saw: rows written after it are cut.
    pub fn resume(
        name: &'static str,
        path: &Path,
        trigger: Trigger,
        row: fn(&StepView) -> Option<R>,
        saved: &serde_json::Value,
    ) -> Result<Self> {
        let s: CsvState = serde_json::from_value(saved.clone())
            .with_context(|| format!("{name} state in checkpoint"))?;
        let mut f = OpenOptions::new()
            .write(true)
            .open(path)
            .with_context(|| format!("cannot open {}", path.display()))?;
        if f.metadata()?.len() < s.bytes {
            bail!("{} is shorter than at the checkpoint", path.display());
        }
        f.set_len(s.bytes)?;
        f.seek(SeekFrom::End(0))?;
        Ok(CsvOutput {
            name,
            path: path.to_path_buf(),
            trigger,
            row,
            out: TableWriter::append(Counting::new(BufWriter::new(f), s.bytes)),
        })
    }
}

impl<R: Table + Send + 'static> Output for CsvOutput<R> {
    fn name(&self) -> &'static str {
        self.name
    }

    fn trigger(&self) -> Trigger {
        self.trigger
    }

    fn write(&mut self, s: &StepView) -> Result<()> {
        match (self.row)(s) {
            Some(r) => self
                .out
                .write(&r)
                .with_context(|| format!("cannot write {}", self.path.display())),
            None => Ok(()),
        }
    }

    fn save(&mut self) -> Result<serde_json::Value> {
        let bytes = self.out.flushed()?.bytes();
        Ok(serde_json::to_value(CsvState { bytes })?)
    }

    fn finish(&mut self, _s: &StepView) -> Result<()> {
        self.out
            .flush()
            .with_context(|| format!("cannot write {}", self.path.display()))
    }
}

/// A row of `timeseries.csv`: the state's energies, stress and contact numbers.
pub fn timeseries_row(s: &StepView) -> Option<TimeseriesRow> {
    let m = s.model;
    let n = m.radii.len();
    let mut contact_count = vec![0u32; n];
    for &(i, j) in &m.inter.overlaps {
        contact_count[i as usize] += 1;
        contact_count[j as usize] += 1;
    }
    // rattlers: interior bubbles with fewer than d + 1 = 3 contacts
    let rattlers = contact_count
        .iter()
        .zip(&m.kinds)
        .filter(|(c, k)| **k == Kind::Interior && **c < 3)
        .count();
    let contacts = m.inter.contacts();
    Some(TimeseriesRow {
        t: s.t,
        strain: s.strain,
        energy: m.inter.energy,
        energy_per_bubble: m.inter.energy / n as f64,
        wall_energy: m.inter.wall_energy,
        stress_xy: m.inter.stress_xy(&m.bx),
        contacts,
        coordination: 2.0 * contacts as f64 / n as f64,
        rattlers,
        step_size: s.h,
        measured: s.measured.into(),
    })
}

/// A row of `aqs.csv`: how a quasistatic step relaxed (none for the initial state).
pub fn aqs_row(s: &StepView) -> Option<AqsRow> {
    let r = s.relaxation?;
    let m = s.model;
    Some(AqsRow {
        strain: s.strain,
        energy: m.inter.energy,
        stress_xy: m.inter.stress_xy(&m.bx),
        relax_time: r.time,
        integration_steps: r.steps,
        rhs_evaluations: r.rhs_evaluations,
        max_force: r.max_force,
    })
}

/// Particle types of the trajectory: interior bubbles and the two plates' bubbles
/// (`typeid` 0, 1, 2).
pub const TYPES: [&str; 3] = ["interior", "bottom", "top"];

/// The trajectory's `typeid` of a bubble of `kind`, an index into [`TYPES`].
pub fn typeid(kind: Kind) -> u32 {
    match kind {
        Kind::Interior => 0,
        Kind::Bottom => 1,
        Kind::Top => 2,
    }
}

/// The kind of a bubble of `typeid` `t`, the inverse of [`typeid`] (an unknown id reads
/// as interior).
pub fn kind_of_typeid(t: u32) -> Kind {
    match t {
        1 => Kind::Bottom,
        2 => Kind::Top,
        _ => Kind::Interior,
    }
}

/// `trajectory.gsd`: frames in HOOMD's schema on the strain grid `interval`, for OVITO,
/// the `gsd` Python package and `foam movie` (MODEL.md §9). Positions are float32 in HOOMD's
/// centred box (`[-L/2, L/2)`), with image flags counting how often a bubble crossed the
/// seam in x; `step` is the number of accepted states before the frame.
///
/// GSD boxes are periodic in every direction. Between plates the box is therefore taller
/// than the plate gap `L_y` by [`plate_padding`] (half above, half below, the bubbles
/// where they are), so that a periodic reader (OVITO, freud) finds no pair across the
/// plates; the gap itself is the log scalar `foam/plate_gap`. Lees–Edwards boxes are the
/// periodic box itself, tilted.
pub struct Trajectory {
    writer: GsdWriter,
    interval: f64,
    positions: Vec<[f32; 3]>,
    images: Vec<[i32; 3]>,
    diameters: Vec<f32>,
    typeids: Vec<u32>,
    /// Per-bubble elastic energy and non-affine power ([`nonaffine_power`]) as
    /// `log/particles/foam/{energy,power}`, unless resuming a file whose frame 0 lacks
    /// them (written by an older version: `gsd.hoomd` needs every frame's names in frame 0).
    particle_logs: bool,
    /// Pad the box and log `foam/plate_gap` (not in a resumed file written without them).
    plate_gap_log: bool,
    padding: f64,
    energy: Vec<f32>,
    power: Vec<f32>,
    scratch: Vec<f64>,
}

#[derive(Serialize, Deserialize)]
struct TrajectoryState {
    frames: u64,
}

impl Trajectory {
    /// Its [`Output::name`], the key of its state in a checkpoint.
    pub const NAME: &'static str = "trajectory";

    /// A new trajectory at `path` (an existing file is truncated) with a frame every
    /// `interval` of strain, for bubbles of `radii` (units ⟨R⟩) and `kinds`.
    pub fn create(path: &Path, interval: f64, radii: &[f64], kinds: &[Kind]) -> Result<Trajectory> {
        let writer = GsdWriter::create(path, concat!("foam ", env!("CARGO_PKG_VERSION")))?;
        Ok(Trajectory::with_writer(writer, interval, radii, kinds))
    }

    /// Continues a trajectory from a checkpoint: frames after the saved count are dropped.
    pub fn resume(
        path: &Path,
        interval: f64,
        radii: &[f64],
        kinds: &[Kind],
        saved: &serde_json::Value,
    ) -> Result<Trajectory> {
        let s: TrajectoryState =
            serde_json::from_value(saved.clone()).context("trajectory state in checkpoint")?;
        let writer = GsdWriter::open_append(path, s.frames)?;
        Ok(Trajectory::with_writer(writer, interval, radii, kinds))
    }

    fn with_writer(writer: GsdWriter, interval: f64, radii: &[f64], kinds: &[Kind]) -> Trajectory {
        Trajectory {
            particle_logs: writer.may_log("particles/foam/energy"),
            plate_gap_log: writer.may_log("foam/plate_gap"),
            padding: plate_padding(radii),
            energy: Vec::with_capacity(radii.len()),
            power: Vec::with_capacity(radii.len()),
            scratch: Vec::with_capacity(radii.len()),
            writer,
            interval,
            positions: Vec::with_capacity(radii.len()),
            images: Vec::with_capacity(radii.len()),
            diameters: radii.iter().map(|r| (2.0 * r) as f32).collect(),
            typeids: kinds.iter().map(|&k| typeid(k)).collect(),
        }
    }
}

/// How much taller than the plate gap the GSD box is: twice the largest interaction range
/// `2 R_max` (units `<R>`), so two bubbles on opposite plates are at least `2 R_max` apart
/// through the periodic seam, even when one has crossed its plate by `R_max`.
pub fn plate_padding(radii: &[f64]) -> f64 {
    4.0 * radii.iter().fold(0.0, |m: f64, &r| m.max(r))
}

/// HOOMD's tilt factor `xy` of the box: the images' offset reduced to `[-L_x/2, L_x/2)`
/// over `L_y` (HOOMD's box vectors `(L_x, 0)`, `(xy L_y, L_y)` span the same lattice of
/// images); 0 between plates.
pub fn hoomd_tilt(bx: &SimBox) -> f64 {
    let t = bx.tilt - bx.lx * (bx.tilt / bx.lx).round();
    let t = if t >= 0.5 * bx.lx { t - bx.lx } else { t };
    t / bx.ly
}

/// A position `p` (unwrapped, units `<R>`) in HOOMD's convention: its image in the box
/// centred on the origin with tilt `xy` (`-L_y/2 <= y < L_y/2`,
/// `-L_x/2 <= x - xy y < L_x/2`; between plates y is only shifted by `-L_y/2`), and the
/// image flags `(i_x, i_y)` with `p - centre = q + i_x (L_x, 0) + i_y (xy L_y, L_y)`.
pub fn hoomd_image(bx: &SimBox, xy: f64, p: [f64; 2]) -> ([f64; 2], [i32; 2]) {
    let (lx, ly) = (bx.lx, bx.ly);
    let (x, y) = (p[0] - 0.5 * lx, p[1] - 0.5 * ly);
    let iy = if bx.periodic_y() {
        (y / ly + 0.5).floor()
    } else {
        0.0
    };
    let y = y - iy * ly;
    let x = x - iy * xy * ly;
    let ix = ((x - xy * y) / lx + 0.5).floor();
    ([x - ix * lx, y], [ix as i32, iy as i32])
}

impl Output for Trajectory {
    fn name(&self) -> &'static str {
        Self::NAME
    }

    fn trigger(&self) -> Trigger {
        Trigger::Every(self.interval)
    }

    fn write(&mut self, s: &StepView) -> Result<()> {
        let bx = &s.model.bx;
        let xy = hoomd_tilt(bx);
        self.positions.clear();
        self.images.clear();
        for &p in s.pos {
            let (q, image) = hoomd_image(bx, xy, p);
            self.positions.push([q[0] as f32, q[1] as f32, 0.0]);
            self.images.push([image[0], image[1], 0]);
        }
        let inter = &s.model.inter;
        self.energy.clear();
        self.power.clear();
        if self.particle_logs {
            self.energy
                .extend(s.bubble_energy.iter().map(|&e| e as f32));
            let m = s.model;
            nonaffine_power(
                s.pos,
                s.vel,
                &inter.force,
                &m.kinds,
                m.shear(),
                &mut self.scratch,
            );
            self.power.extend(self.scratch.iter().map(|&p| p as f32));
        }
        let particle_log: &[(&str, &[f32])] = if self.particle_logs {
            &[("foam/energy", &self.energy), ("foam/power", &self.power)]
        } else {
            &[]
        };
        let plates = !bx.periodic_y() && self.plate_gap_log;
        let box_ly = if plates { bx.ly + self.padding } else { bx.ly };
        let log = [
            ("foam/time", s.t),
            ("foam/strain", s.strain),
            ("foam/energy", inter.energy),
            ("foam/stress_xy", inter.stress_xy(bx)),
            ("foam/contacts", inter.contacts() as f64),
            ("foam/plate_gap", bx.ly),
        ];
        self.writer.write_hoomd_frame(&HoomdFrame {
            step: s.step,
            box_lx: bx.lx as f32,
            box_ly: box_ly as f32,
            box_xy: xy as f32,
            positions: &self.positions,
            diameters: &self.diameters,
            typeid: &self.typeids,
            image: &self.images,
            types: &TYPES,
            log: &log[..if plates { log.len() } else { log.len() - 1 }],
            particle_log,
        })
    }

    fn save(&mut self) -> Result<serde_json::Value> {
        Ok(serde_json::to_value(TrajectoryState {
            frames: self.writer.frames(),
        })?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::geometry::Boundary;

    #[test]
    fn hoomd_images_lie_in_the_tilted_box_and_unwrap_to_the_position() {
        for (boundary, tilt) in [
            (Boundary::LeesEdwards, 0.0),
            (Boundary::LeesEdwards, 3.7),
            (Boundary::LeesEdwards, -51.9),
            (Boundary::Plates, 0.0),
        ] {
            let mut bx = SimBox::new(10.0, 8.0).with_boundary(boundary);
            bx.tilt = tilt;
            let xy = hoomd_tilt(&bx);
            assert!((-0.5 * bx.lx..0.5 * bx.lx).contains(&(xy * bx.ly)), "{xy}");
            let wrapped = bx.periodic_y();
            for p in [[0.1f64, 0.2f64], [-33.0, 7.9], [104.0, -17.5], [5.0, 30.25]] {
                let p = if wrapped {
                    p
                } else {
                    [p[0], p[1].rem_euclid(bx.ly)]
                };
                let (q, [ix, iy]) = hoomd_image(&bx, xy, p);
                if wrapped {
                    assert!((-0.5 * bx.ly..0.5 * bx.ly).contains(&q[1]), "{p:?} {q:?}");
                } else {
                    assert_eq!(iy, 0);
                }
                let s = q[0] - xy * q[1];
                assert!((-0.5 * bx.lx..0.5 * bx.lx).contains(&s), "{p:?} {q:?}");
                let (ix, iy) = (ix as f64, iy as f64);
                let back = [
                    q[0] + ix * bx.lx + iy * xy * bx.ly + 0.5 * bx.lx,
                    q[1] + iy * bx.ly + 0.5 * bx.ly,
                ];
                // an image of p: the same point up to the lattice
                let d = bx.separation(back, p);
                assert!(d[0].abs() < 1e-9 && d[1].abs() < 1e-9, "{p:?} -> {back:?}");
                if tilt == 0.0 {
                    assert!((back[0] - p[0]).abs() < 1e-9 && (back[1] - p[1]).abs() < 1e-9);
                }
            }
        }
    }
}
