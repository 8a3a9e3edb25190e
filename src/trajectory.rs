//! `trajectory.gsd`: frames in HOOMD's schema on a strain grid, for OVITO, the `gsd` Python
//! package and `foam movie` (SPEC 9). Positions are float32 in HOOMD's centred box
//! (`[-L/2, L/2)`), with image flags counting how often a bubble crossed the seam in x.

use crate::geometry::Kind;
use crate::gsd::{GsdWriter, HoomdFrame};
use crate::observers::{Observer, StepView};
use anyhow::Result;
use std::path::Path;

/// Particle types: interior bubbles and the two plates' bubbles (`typeid` 0, 1, 2).
pub const TYPES: [&str; 3] = ["interior", "bottom", "top"];

pub fn typeid(kind: Kind) -> u32 {
    match kind {
        Kind::Interior => 0,
        Kind::Bottom => 1,
        Kind::Top => 2,
    }
}

/// Writes a frame whenever the strain reaches the next multiple of `interval`.
pub struct Trajectory {
    writer: GsdWriter,
    interval: f64,
    next: u64,
    positions: Vec<[f32; 3]>,
    images: Vec<[i32; 3]>,
    diameters: Vec<f32>,
    typeids: Vec<u32>,
    steps: u64,
}

impl Trajectory {
    pub fn create(path: &Path, interval: f64, radii: &[f64], kinds: &[Kind]) -> Result<Trajectory> {
        let writer = GsdWriter::create(path, concat!("foam ", env!("CARGO_PKG_VERSION")))?;
        Ok(Trajectory::with_writer(writer, interval, radii, kinds))
    }

    fn with_writer(writer: GsdWriter, interval: f64, radii: &[f64], kinds: &[Kind]) -> Trajectory {
        Trajectory {
            writer,
            interval,
            next: 0,
            positions: Vec::with_capacity(radii.len()),
            images: Vec::with_capacity(radii.len()),
            diameters: radii.iter().map(|r| (2.0 * r) as f32).collect(),
            typeids: kinds.iter().map(|&k| typeid(k)).collect(),
            steps: 0,
        }
    }

    pub fn frames(&self) -> u64 {
        self.writer.frames()
    }

    /// What a checkpoint needs to continue the file.
    pub fn state(&self) -> TrajectoryState {
        TrajectoryState {
            frames: self.writer.frames(),
            next: self.next,
            steps: self.steps,
        }
    }

    /// Continues a trajectory from a checkpoint: frames after `state.frames` are dropped.
    pub fn resume(
        path: &Path,
        interval: f64,
        radii: &[f64],
        kinds: &[Kind],
        state: TrajectoryState,
    ) -> Result<Trajectory> {
        let writer = GsdWriter::open_append(path, state.frames)?;
        Ok(Trajectory {
            next: state.next,
            steps: state.steps,
            ..Trajectory::with_writer(writer, interval, radii, kinds)
        })
    }
}

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrajectoryState {
    pub frames: u64,
    pub next: u64,
    pub steps: u64,
}

impl Observer for Trajectory {
    fn observe(&mut self, s: &StepView) -> Result<()> {
        self.steps += 1;
        // the run lands a step on every output-grid strain; frames use a coarser grid
        let due = self.next as f64 * self.interval;
        if s.strain + 1e-9 * self.interval < due {
            return Ok(());
        }
        self.next = (s.strain / self.interval + 1e-9).floor() as u64 + 1;
        let bx = &s.model.bx;
        self.positions.clear();
        self.images.clear();
        for p in s.pos {
            let image = (p[0] / bx.lx).floor();
            let x = p[0] - image * bx.lx - 0.5 * bx.lx;
            self.positions
                .push([x as f32, (p[1] - 0.5 * bx.ly) as f32, 0.0]);
            self.images.push([image as i32, 0, 0]);
        }
        let inter = &s.model.inter;
        self.writer.write_hoomd_frame(&HoomdFrame {
            step: self.steps - 1,
            box_lx: bx.lx as f32,
            box_ly: bx.ly as f32,
            positions: &self.positions,
            diameters: &self.diameters,
            typeid: &self.typeids,
            image: &self.images,
            types: &TYPES,
            log: &[
                ("foam/time", s.t),
                ("foam/strain", s.strain),
                ("foam/energy", inter.energy),
                ("foam/stress_xy", inter.stress_xy(bx)),
                ("foam/contacts", inter.contacts() as f64),
            ],
        })
    }
}
