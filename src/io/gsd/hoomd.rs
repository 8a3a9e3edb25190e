//! Frames in the HOOMD schema (`gsd/hoomd.py`) for a 2D system.

use anyhow::{bail, ensure, Context, Result};

use super::format::ChunkData;
use super::writer::GsdWriter;

/// One frame in HOOMD schema for a 2D system.
pub struct HoomdFrame<'a> {
    /// `configuration/step`.
    pub step: u64,
    /// `configuration/box` is `[box_lx, box_ly, 0, box_xy, 0, 0]` (Lz = 0: a 2D box, as
    /// HOOMD v3+ writes it; `xy` the tilt factor of a sheared box, 0 between plates).
    pub box_lx: f32,
    /// See [`Self::box_lx`].
    pub box_ly: f32,
    /// See [`Self::box_lx`].
    pub box_xy: f32,
    /// `particles/position`: z = 0, centred box coordinates in [-L/2, L/2).
    pub positions: &'a [[f32; 3]],
    /// `particles/diameter`.
    pub diameters: &'a [f32],
    /// `particles/typeid`: indices into `types`.
    pub typeid: &'a [u32],
    /// `particles/image`.
    pub image: &'a [[i32; 3]],
    /// `particles/types`, written only in frame 0 (later frames ignore it).
    pub types: &'a [&'a str],
    /// Each as `log/<name>`, a 1x1 float64 chunk.
    pub log: &'a [(&'a str, f64)],
    /// Per-particle quantities, each as `log/particles/<name>`, an Nx1 float32 chunk (how
    /// HOOMD logs per-particle quantities; `gsd.hoomd` gives them as
    /// `frame.log["particles/<name>"]`, OVITO as particle properties).
    pub particle_log: &'a [(&'a str, &'a [f32])],
}

impl GsdWriter {
    /// Writes one frame in the HOOMD schema (`gsd/hoomd.py`) and ends it.
    ///
    /// Every frame gets `configuration/step` (uint64, 1x1),
    /// `configuration/box` (float32, 6x1: `[Lx, Ly, 0, xy, 0, 0]`),
    /// `particles/N` (uint32, 1x1), `particles/position` (float32, Nx3),
    /// `particles/diameter` (float32, Nx1), `particles/typeid` (uint32, Nx1),
    /// `particles/image` (int32, Nx3) and one `log/<name>` (float64, 1x1) per
    /// log entry. Frame 0 also gets `configuration/dimensions` (uint8, 1x1 = 2)
    /// and `particles/types` (uint8, `types.len()` x (longest + 1), NUL-padded
    /// names); `gsd.hoomd` takes both from frame 0 for later frames. Later
    /// frames may only log names that frame 0 logged, because `gsd.hoomd`
    /// fills a name absent from a frame with frame 0's value and fails if
    /// frame 0 lacks it.
    pub fn write_hoomd_frame(&mut self, f: &HoomdFrame) -> Result<()> {
        let n_u32 = self.check_hoomd_frame(f)?;
        let first = self.frames == 0;
        let rows = f.positions.len() as u64;
        if first {
            self.write_chunk("configuration/dimensions", 1, 1, ChunkData::U8(&[2]))?;
        }
        self.write_chunk("configuration/step", 1, 1, ChunkData::U64(&[f.step]))?;
        let box_ = [f.box_lx, f.box_ly, 0.0, f.box_xy, 0.0, 0.0];
        self.write_chunk("configuration/box", 6, 1, ChunkData::F32(&box_))?;
        self.write_chunk("particles/N", 1, 1, ChunkData::U32(&[n_u32]))?;
        if first {
            let (count, width, table) = type_table(f.types);
            self.write_chunk("particles/types", count, width, ChunkData::U8(&table))?;
        }
        let positions = ChunkData::F32(f.positions.as_flattened());
        self.write_chunk("particles/position", rows, 3, positions)?;
        self.write_chunk("particles/diameter", rows, 1, ChunkData::F32(f.diameters))?;
        self.write_chunk("particles/typeid", rows, 1, ChunkData::U32(f.typeid))?;
        let image = ChunkData::I32(f.image.as_flattened());
        self.write_chunk("particles/image", rows, 3, image)?;
        for (name, value) in f.log {
            self.write_chunk(&format!("log/{name}"), 1, 1, ChunkData::F64(&[*value]))?;
        }
        for (name, values) in f.particle_log {
            let data = ChunkData::F32(values);
            self.write_chunk(&format!("log/particles/{name}"), rows, 1, data)?;
        }
        self.end_frame()?;
        if first {
            self.hoomd_log_names = log_names(f);
        }
        Ok(())
    }

    /// Checks `f` before any of it is written, so that a rejected frame leaves
    /// no chunk behind, and returns `particles/N`. The checks are those that
    /// `gsd.hoomd` needs to read the frame back: per-particle arrays of one
    /// length, typeids naming a type, names without NUL, and (after frame 0)
    /// only log names that frame 0 logged.
    fn check_hoomd_frame(&self, f: &HoomdFrame) -> Result<u32> {
        let n = f.positions.len();
        ensure!(
            f.diameters.len() == n && f.typeid.len() == n && f.image.len() == n,
            "HOOMD frame: {n} positions but {} diameters, {} typeids, {} images",
            f.diameters.len(),
            f.typeid.len(),
            f.image.len()
        );
        let n_u32 = u32::try_from(n).context("HOOMD particles/N must fit in uint32")?;
        if let Some(&bad) = f.typeid.iter().find(|&&t| t as usize >= f.types.len()) {
            bail!("HOOMD frame: typeid {bad} but only {} types", f.types.len());
        }
        for name in f
            .log
            .iter()
            .map(|l| l.0)
            .chain(f.particle_log.iter().map(|l| l.0))
        {
            ensure!(
                !name.is_empty() && !name.contains('\0'),
                "HOOMD log name {name:?} must be non-empty and contain no NUL"
            );
        }
        if let Some((name, v)) = f.particle_log.iter().find(|(_, v)| v.len() != n) {
            bail!(
                "HOOMD log/particles/{name}: {} values for {n} particles",
                v.len()
            );
        }
        if self.frames == 0 {
            ensure!(
                f.types.iter().all(|t| !t.contains('\0')),
                "HOOMD type names must not contain NUL"
            );
        } else if let Some(name) = log_names(f)
            .into_iter()
            .find(|name| !self.hoomd_log_names.contains(name))
        {
            bail!("HOOMD log/{name} was not logged in frame 0, so gsd.hoomd could not read it");
        }
        Ok(n_u32)
    }
}

/// The names of a frame's `log/` chunks without the prefix (`particles/<name>` for the
/// per-particle ones), as [`GsdWriter::hoomd_log_names`] keeps them.
fn log_names(f: &HoomdFrame) -> Vec<String> {
    f.log
        .iter()
        .map(|(k, _)| k.to_string())
        .chain(f.particle_log.iter().map(|(k, _)| format!("particles/{k}")))
        .collect()
}

/// The `particles/types` table: one row per type, each the UTF-8 name padded
/// with NULs to the longest name plus one, as `HOOMDTrajectory.append` does.
/// Returns (rows, columns, row-major bytes).
fn type_table(types: &[&str]) -> (u64, u32, Vec<u8>) {
    let width = types.iter().map(|t| t.len()).max().unwrap_or(0) + 1;
    let mut table = Vec::with_capacity(types.len() * width);
    for t in types {
        table.extend_from_slice(t.as_bytes());
        table.resize(table.len() + width - t.len(), 0);
    }
    (types.len() as u64, width as u32, table)
}

#[cfg(test)]
mod tests {
    use super::super::tests::{parse, scratch};
    use super::*;

    #[test]
    fn type_table_pads_names_to_the_longest_plus_nul() {
        assert_eq!(
            type_table(&["small", "B"]),
            (2, 6, b"small\0B\0\0\0\0\0".to_vec())
        );
        assert_eq!(type_table(&[]), (0, 1, Vec::new()));
    }

    #[test]
    fn invalid_hoomd_frames_are_rejected() {
        let path = scratch("invalid-hoomd.gsd");
        let mut w = GsdWriter::create(&path, "foam-test").unwrap();
        w.write_chunk("a", 0, 1, ChunkData::U8(&[])).unwrap();
        w.end_frame().unwrap();
        let frame = |typeid: &'static [u32], log: &'static [(&'static str, f64)]| HoomdFrame {
            step: 0,
            box_lx: 1.0,
            box_ly: 1.0,
            box_xy: 0.0,
            positions: &[[0.0; 3]; 2],
            diameters: &[1.0; 2],
            typeid,
            image: &[[0; 3]; 2],
            types: &["A"],
            log,
            particle_log: &[],
        };
        // Frame 1 of this file; the hoomd checks do not depend on the frame.
        assert!(w.write_hoomd_frame(&frame(&[0, 1], &[])).is_err(), "typeid");
        let short = HoomdFrame {
            particle_log: &[("energy", &[1.0])],
            ..frame(&[0, 0], &[])
        };
        assert!(
            w.write_hoomd_frame(&short).is_err(),
            "one value for two particles"
        );
        assert_eq!(w.frames(), 1);
        drop(w);

        let mut w = GsdWriter::create(&path, "foam-test").unwrap();
        w.write_hoomd_frame(&frame(&[0, 0], &[("e", 1.0)])).unwrap();
        assert!(w.write_hoomd_frame(&frame(&[0, 0], &[("f", 1.0)])).is_err());
        w.write_hoomd_frame(&frame(&[0, 0], &[])).unwrap();
        assert_eq!(w.frames(), 2);
        drop(w);
        let b = std::fs::read(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        assert_eq!(parse(&b).unwrap().frames, 2);
    }
}
