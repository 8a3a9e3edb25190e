//! `foam movie`: an animated GIF of a run from its `trajectory.gsd`, with the strain and
//! energy in each frame; and an MP4 when an `ffmpeg` binary is on the PATH.

use crate::io::gsd::GsdReader;
use crate::io::run_folder;
use crate::model::geometry::{Boundary, SimBox};
use crate::model::Kind;
use crate::pictures::plot::{pe, Figure};
use crate::pictures::render::{kind_color, Panel, Sheet};
use crate::simulation::outputs::kind_of_typeid;
use anyhow::{bail, Context, Result};
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// Frame `k` of a trajectory as a [`Panel`] (positions back in the box frame).
fn panel(r: &GsdReader, k: u64) -> Result<Panel> {
    let b = r.read_f64(k, "configuration/box")?;
    let p = r.read_f64(k, "particles/position")?;
    let radii: Vec<f64> = r
        .read_f64(k, "particles/diameter")?
        .iter()
        .map(|d| 0.5 * d)
        .collect();
    let kinds: Vec<Kind> = r
        .read_u32(k, "particles/typeid")?
        .iter()
        .map(|&t| kind_of_typeid(t))
        .collect();
    // a run between plates always has plate bubbles, a Lees–Edwards run none; the tilt
    // factor places the images of a sheared box; between plates the GSD box is padded
    // beyond the plates, whose gap is logged (older files: the box itself)
    let gap = r.read_f64(k, "log/foam/plate_gap").map_or(b[1], |v| v[0]);
    let mut bx = SimBox::new(b[0], gap);
    if !kinds.iter().any(|&k| k != Kind::Interior) {
        bx = bx.with_boundary(Boundary::LeesEdwards);
        bx.tilt = b.get(3).copied().unwrap_or(0.0) * b[1];
    }
    let strain = r
        .read_f64(k, "log/foam/strain")
        .map(|v| v[0])
        .unwrap_or(f64::NAN);
    let energy = r
        .read_f64(k, "log/foam/energy")
        .map(|v| v[0])
        .unwrap_or(f64::NAN);
    Ok(Panel {
        label: format!("strain {strain:.3}   E = {energy:.4}"),
        bx,
        pos: p
            .chunks_exact(3)
            .map(|c| [c[0] + 0.5 * bx.lx, c[1] + 0.5 * bx.ly])
            .collect(),
        fill: kinds.iter().map(|k| kind_color(*k)).collect(),
        radii,
        ghost: None,
        tracks: Vec::new(),
    })
}

/// Writes `movie.gif` (and `movie.mp4` with ffmpeg) into `out`, every `stride`-th frame.
pub fn movie(run: &Path, out: &Path, stride: u64, delay_ms: u32) -> Result<Vec<PathBuf>> {
    crate::pictures::plot::register_fonts()?;
    let traj = run.join(run_folder::TRAJECTORY);
    let r = GsdReader::open(&traj)?;
    if r.frames() == 0 {
        bail!("{}: no complete frame", traj.display());
    }
    let frames: Vec<u64> = (0..r.frames()).step_by(stride.max(1) as usize).collect();
    let first = Sheet(vec![panel(&r, 0)?]);
    let size = first.size();
    let gif = out.join("movie.gif");
    {
        let root = BitMapBackend::gif(&gif, size, delay_ms)
            .map_err(pe)?
            .into_drawing_area();
        for &k in &frames {
            draw_frame(&root, &r, k)?;
        }
    }
    let mut written = vec![gif];
    if which_ffmpeg() {
        let dir = out.join("movie_frames.tmp");
        crate::io::files::create_dir(&dir)?;
        for (n, &k) in frames.iter().enumerate() {
            let png = dir.join(format!("f{n:06}.png"));
            draw_frame(&BitMapBackend::new(&png, size).into_drawing_area(), &r, k)?;
        }
        let mp4 = out.join("movie.mp4");
        let fps = (1000.0 / delay_ms.max(1) as f64).max(1.0);
        let status = std::process::Command::new("ffmpeg")
            .args([
                "-y",
                "-loglevel",
                "error",
                "-framerate",
                &format!("{fps}"),
                "-i",
            ])
            .arg(dir.join("f%06d.png"))
            .args([
                "-vf",
                "pad=ceil(iw/2)*2:ceil(ih/2)*2",
                "-pix_fmt",
                "yuv420p",
            ])
            .arg(&mp4)
            .status()
            .context("cannot run ffmpeg")?;
        std::fs::remove_dir_all(&dir).ok();
        if !status.success() {
            bail!("ffmpeg failed ({status}); movie.gif was written");
        }
        written.push(mp4);
    } else {
        eprintln!("no ffmpeg on the PATH: wrote movie.gif only (install ffmpeg for movie.mp4)");
    }
    Ok(written)
}

fn draw_frame<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    r: &GsdReader,
    k: u64,
) -> Result<()> {
    root.fill(&WHITE).map_err(pe)?;
    Sheet(vec![panel(r, k)?]).draw(root)?;
    root.present().map_err(pe)
}

fn which_ffmpeg() -> bool {
    std::process::Command::new("ffmpeg")
        .arg("-version")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}
