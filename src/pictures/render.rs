//! `foam render`: configurations drawn as disks to scale in the periodic box, plates shown
//! (paper Figs. 2, 3, 5). An event is rendered by re-running the simulation from the run's
//! `start.csv` with its `config.toml` — bit-identical to the original run — and capturing
//! the exact configurations at the event's start, middle and end, and the tracks between.

use crate::io::config::Config;
use crate::io::files::read_foam_csv;
use crate::io::run_folder;
use crate::io::tables::{read_table, DropRow, T1Row};
use crate::measure::events::MIN_COUNTED_N;
use crate::model::geometry::SimBox;
use crate::model::{Foam, Kind};
use crate::pictures::plot::{pe, save, Figure};
use crate::simulation::Simulation;
use anyhow::{bail, Context, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// Width in pixels of one rendered configuration; the height follows the box.
pub const PANEL_WIDTH: u32 = 600;

/// Fill of an interior bubble: white.
pub const INTERIOR: RGBColor = RGBColor(255, 255, 255);
/// Fill of a bubble of the bottom plate: blue.
pub const BOTTOM: RGBColor = RGBColor(70, 110, 220);
/// Fill of a bubble of the top plate: red.
pub const TOP: RGBColor = RGBColor(220, 70, 70);
/// Fill of an interior bubble whose overlapping neighbours changed during a drop: grey.
pub const CHANGED: RGBColor = RGBColor(150, 150, 150);
/// Fill of a T1's separating pair `i, j`: orange.
pub const PAIR_IJ: RGBColor = RGBColor(255, 160, 0);
/// Fill of a T1's joining pair `k, l`: green.
pub const PAIR_KL: RGBColor = RGBColor(40, 170, 60);

/// One configuration as drawn, with a fill colour per bubble.
#[derive(Clone)]
pub struct Panel {
    /// The caption drawn at its top left.
    pub label: String,
    /// The box (its tilt places the Lees–Edwards images).
    pub bx: SimBox,
    /// Bubble centres (units ⟨R⟩), folded into the box when drawn.
    pub pos: Vec<[f64; 2]>,
    /// Bubble radii (units ⟨R⟩).
    pub radii: Vec<f64>,
    /// Fill colour of each bubble.
    pub fill: Vec<RGBColor>,
    /// Drawn as outlines only, under the disks (the "before" of an overlay).
    pub ghost: Option<Vec<[f64; 2]>>,
    /// Centre tracks, drawn over the disks.
    pub tracks: Vec<Vec<[f64; 2]>>,
}

impl Panel {
    /// Kind colours: interior white, bottom-plate bubbles blue, top-plate bubbles red.
    pub fn of(foam: &Foam, label: String) -> Panel {
        Panel {
            label,
            bx: foam.bx,
            pos: foam.pos.clone(),
            radii: foam.radii.clone(),
            fill: foam.kinds.iter().map(|k| kind_color(*k)).collect(),
            ghost: None,
            tracks: Vec::new(),
        }
    }

    /// Blank border around the box in pixels, wide enough for the largest disk's image
    /// across the seam (masked after drawing so panels do not spill into each other).
    pub fn margin(&self) -> u32 {
        let r_max = self.radii.iter().cloned().fold(0.0, f64::max);
        (r_max * PANEL_WIDTH as f64 / self.bx.lx).ceil().max(20.0) as u32 + 4
    }

    /// Pixels per unit length.
    fn scale(&self) -> f64 {
        (PANEL_WIDTH - 2 * self.margin()) as f64 / self.bx.lx
    }

    /// Height in pixels of the panel for the box's aspect, margins included.
    pub fn height(&self) -> u32 {
        (self.scale() * self.bx.ly).round() as u32 + 2 * self.margin()
    }

    /// Pixel of a point: folded into the primary cell (x, and under Lees–Edwards y), y up.
    pub fn pixel(&self, p: [f64; 2], height: u32) -> (i32, i32) {
        self.pixel_of_wrapped(self.bx.wrap(p), height)
    }

    fn pixel_of_wrapped(&self, p: [f64; 2], height: u32) -> (i32, i32) {
        let m = self.margin() as f64;
        let x = m + p[0] * self.scale();
        let y = height as f64 - m - p[1] * self.scale();
        (x.round() as i32, y.round() as i32)
    }

    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<()> {
        let h = area.dim_in_pixel().1;
        let s = self.scale();
        let m = self.margin() as i32;
        let shift = (self.bx.lx * s).round() as i32;
        let bx = &self.bx;
        // a disk crossing a seam is drawn at both ends; under Lees–Edwards a disk across
        // the top or bottom also as its image in the row below or above (shifted by tilt)
        let images = |p: [f64; 2], r: f64| {
            let w = bx.wrap(p);
            let mut rows = vec![w];
            if bx.periodic_y() {
                if w[1] + r > bx.ly {
                    rows.push([bx.wrap_x(w[0] - bx.tilt), w[1] - bx.ly]);
                }
                if w[1] < r {
                    rows.push([bx.wrap_x(w[0] + bx.tilt), w[1] + bx.ly]);
                }
            }
            let rp = r * s;
            let mut v = Vec::with_capacity(3 * rows.len());
            for q in rows {
                let (x, y) = self.pixel_of_wrapped(q, h);
                v.push((x, y));
                if (x - m) as f64 <= rp {
                    v.push((x + shift, y));
                }
                if ((m + shift) - x) as f64 <= rp {
                    v.push((x - shift, y));
                }
            }
            v
        };
        let jump_y = (bx.ly * s / 2.0) as i32;
        if let Some(ghost) = &self.ghost {
            for (p, r) in ghost.iter().zip(&self.radii) {
                for c in images(*p, *r) {
                    area.draw(&Circle::new(
                        c,
                        (r * s).round() as i32,
                        BLACK.mix(0.6).stroke_width(1),
                    ))
                    .map_err(pe)?;
                }
            }
        }
        for ((p, r), fill) in self.pos.iter().zip(&self.radii).zip(&self.fill) {
            let rp = (r * s).round() as i32;
            for c in images(*p, *r) {
                if self.ghost.is_none() {
                    area.draw(&Circle::new(c, rp, fill.filled())).map_err(pe)?;
                    area.draw(&Circle::new(c, rp, BLACK.stroke_width(1)))
                        .map_err(pe)?;
                } else {
                    area.draw(&Circle::new(c, rp, fill.mix(0.5).filled()))
                        .map_err(pe)?;
                }
            }
        }
        for track in &self.tracks {
            let pts: Vec<(i32, i32)> = track.iter().map(|p| self.pixel(*p, h)).collect();
            // break the line where it wraps through the seam
            for seg in pts.windows(2) {
                if (seg[0].0 - seg[1].0).abs() < shift / 2 && (seg[0].1 - seg[1].1).abs() < jump_y {
                    area.draw(&PathElement::new(
                        vec![seg[0], seg[1]],
                        BLACK.stroke_width(2),
                    ))
                    .map_err(pe)?;
                }
            }
        }
        // the plates (under Lees–Edwards seams too), and the periodic seams as thin lines
        let (l, r) = (m, m + shift);
        let (top, bottom) = (m, h as i32 - m);
        for y in [top, bottom] {
            let style = if bx.has_plates() {
                BLACK.stroke_width(3)
            } else {
                BLACK.mix(0.3).stroke_width(1)
            };
            area.draw(&PathElement::new(vec![(l, y), (r, y)], style))
                .map_err(pe)?;
        }
        for x in [l, r] {
            area.draw(&PathElement::new(
                vec![(x, top), (x, bottom)],
                BLACK.mix(0.3),
            ))
            .map_err(pe)?;
        }
        Ok(())
    }

    /// Whites out the side margins (the seam images drawn outside the box; under
    /// Lees–Edwards the top and bottom margins too), then labels.
    fn finish<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<()> {
        let (w, h) = area.dim_in_pixel();
        let m = self.margin() as i32;
        let box_w = (self.bx.lx * self.scale()).round() as i32;
        for (x0, x1) in [(0, m - 1), (m + box_w + 1, w as i32)] {
            area.draw(&Rectangle::new([(x0, 0), (x1, h as i32)], WHITE.filled()))
                .map_err(pe)?;
        }
        if self.bx.periodic_y() {
            let box_h = (self.bx.ly * self.scale()).round() as i32;
            let bottom = self.height() as i32 - m;
            for (y0, y1) in [(0, bottom - box_h - 1), (bottom + 1, h as i32)] {
                area.draw(&Rectangle::new([(0, y0), (w as i32, y1)], WHITE.filled()))
                    .map_err(pe)?;
            }
        }
        area.draw(&Text::new(self.label.clone(), (m, 4), ("sans-serif", 16)))
            .map_err(pe)?;
        // scale bar in the bottom margin: one mean bubble diameter, 2⟨R⟩
        let (y, x0) = (h as i32 - m / 2, m);
        let x1 = x0 + (2.0 * self.scale()).round() as i32;
        area.draw(&PathElement::new(
            vec![(x0, y), (x1, y)],
            BLACK.stroke_width(3),
        ))
        .map_err(pe)?;
        area.draw(&Text::new("2⟨R⟩", (x1 + 6, y - 7), ("sans-serif", 13)))
            .map_err(pe)?;
        Ok(())
    }
}

/// The fill of a bubble of kind `k`: [`INTERIOR`], [`BOTTOM`] or [`TOP`].
pub fn kind_color(k: Kind) -> RGBColor {
    match k {
        Kind::Interior => INTERIOR,
        Kind::Bottom => BOTTOM,
        Kind::Top => TOP,
    }
}

/// Panels side by side.
pub struct Sheet(pub Vec<Panel>);

impl Figure for Sheet {
    fn size(&self) -> (u32, u32) {
        let h = self
            .0
            .iter()
            .map(Panel::height)
            .max()
            .unwrap_or(PANEL_WIDTH);
        (PANEL_WIDTH * self.0.len() as u32, h)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        let areas = root.split_evenly((1, self.0.len()));
        for (panel, area) in self.0.iter().zip(&areas) {
            panel.draw(area)?;
        }
        for (panel, area) in self.0.iter().zip(&areas) {
            panel.finish(area)?;
        }
        Ok(())
    }
}

/// Which event to render.
#[derive(Debug, Clone, PartialEq)]
pub enum Pick {
    /// The counted drop with the largest ΔE/E_b.
    Largest,
    /// The counted drop whose ΔE/E_b is closest to the mean.
    Typical,
    /// The drop in row `k` of drops.csv (from 0), counted or not.
    Index(usize),
}

impl std::str::FromStr for Pick {
    type Err = String;
    fn from_str(s: &str) -> Result<Pick, String> {
        match s {
            "largest" => Ok(Pick::Largest),
            "typical" => Ok(Pick::Typical),
            _ => s
                .parse()
                .map(Pick::Index)
                .map_err(|_| format!("`{s}`: expected largest, typical or a row index")),
        }
    }
}

/// A configuration captured during a re-run.
struct Shot {
    strain: f64,
    pos: Vec<[f64; 2]>,
    overlaps: Vec<(u32, u32)>,
}

/// The configurations at given strains, and centre tracks between two strains.
struct Capture {
    at: Vec<f64>,
    shots: Vec<Shot>,
    track: (f64, f64),
    tracks: Vec<Vec<[f64; 2]>>,
}

impl Capture {
    fn observe(&mut self, sim: &Simulation) {
        let strain = sim.state.strain;
        let pos = &sim.state.pos;
        if let Some(&next) = self.at.get(self.shots.len()) {
            if strain >= next {
                self.shots.push(Shot {
                    strain,
                    pos: pos.clone(),
                    overlaps: sim.model.inter.overlaps.clone(),
                });
            }
        }
        if strain >= self.track.0 && strain <= self.track.1 {
            if self.tracks.is_empty() {
                self.tracks = vec![Vec::new(); pos.len()];
            }
            for (t, p) in self.tracks.iter_mut().zip(pos) {
                t.push(*p);
            }
        }
    }
}

/// Re-runs `run_dir` from its start to strain `until`, capturing at `at` (increasing). The
/// simulation takes the same steps as the run (the same configuration and start), so the
/// captured states are the run's own.
fn replay(run_dir: &Path, at: Vec<f64>, track: (f64, f64)) -> Result<(Foam, Capture)> {
    let cfg = Config::load(Some(&run_dir.join(run_folder::CONFIG)), &[])?;
    let start = read_foam_csv(&run_dir.join(run_folder::START))?;
    let until = at.last().copied().unwrap_or(0.0).max(track.1);
    let mut cap = Capture {
        at,
        shots: Vec::new(),
        track,
        tracks: Vec::new(),
    };
    let mut sim = Simulation::new(&start, &cfg)?;
    sim.start()?;
    cap.observe(&sim);
    // never past the run's own end, where its steps stopped
    let end = cfg.shear.transient + cfg.shear.strain;
    while !sim.done(until.min(end)) {
        sim.step(end)?;
        cap.observe(&sim);
    }
    if cap.shots.len() != cap.at.len() {
        bail!("the re-run did not reach strain {until}");
    }
    Ok((start, cap))
}

/// Bubbles whose overlapping neighbours differ between two sorted overlap lists.
pub fn changed_bubbles(n: usize, a: &[(u32, u32)], b: &[(u32, u32)]) -> Vec<bool> {
    let mut changed = vec![false; n];
    let (mut i, mut j) = (0, 0);
    while i < a.len() || j < b.len() {
        let pick = match (a.get(i), b.get(j)) {
            (Some(x), Some(y)) if x == y => {
                i += 1;
                j += 1;
                continue;
            }
            (Some(x), Some(y)) if x < y => {
                i += 1;
                *x
            }
            (Some(x), None) => {
                i += 1;
                *x
            }
            (_, Some(y)) => {
                j += 1;
                *y
            }
            (None, None) => unreachable!(),
        };
        changed[pick.0 as usize] = true;
        changed[pick.1 as usize] = true;
    }
    changed
}

/// Paper Figs. 2-3: a drop's start, middle and end with the bubbles that changed
/// overlapping neighbours since its start in gray, and the end over the start with tracks.
pub fn render_drop(run: &Path, pick: &Pick, out: &Path) -> Result<[PathBuf; 2]> {
    let rows = read_table::<DropRow>(&run.join(run_folder::DROPS))?;
    let counted: Vec<usize> = (0..rows.len()).filter(|&k| rows[k].counted).collect();
    let k = match pick {
        Pick::Index(k) if *k < rows.len() => *k,
        Pick::Index(k) => bail!("drop {k}: drops.csv has {} rows", rows.len()),
        Pick::Largest => *counted
            .iter()
            .max_by(|&&a, &&b| rows[a].ratio().total_cmp(&rows[b].ratio()))
            .context("no counted drop to render")?,
        Pick::Typical => {
            let mean =
                counted.iter().map(|&k| rows[k].ratio()).sum::<f64>() / counted.len().max(1) as f64;
            *counted
                .iter()
                .min_by(|&&a, &&b| {
                    (rows[a].ratio() - mean)
                        .abs()
                        .total_cmp(&(rows[b].ratio() - mean).abs())
                })
                .context("no counted drop to render")?
        }
    };
    let de = rows[k].ratio();
    let DropRow {
        start_strain: s0,
        end_strain: s1,
        n_changed: n,
        ..
    } = rows[k].clone();
    let mid = 0.5 * (s0 + s1);
    let (start, cap) = replay(run, vec![s0, mid, s1], (s0, s1))?;
    let base = &cap.shots[0].overlaps;
    let mut panels = Vec::new();
    for (
        label,
        Shot {
            strain,
            pos,
            overlaps,
        },
    ) in ["start", "middle", "end"].iter().zip(&cap.shots)
    {
        let mut p = Panel::of(
            &Foam {
                pos: pos.clone(),
                ..start.clone()
            },
            format!("drop {k} {label}: strain {strain:.4}"),
        );
        // plate bubbles keep their colours, so that the plates stay told apart
        for ((f, c), kind) in p
            .fill
            .iter_mut()
            .zip(changed_bubbles(start.len(), base, overlaps))
            .zip(&start.kinds)
        {
            if c && *kind == Kind::Interior {
                *f = CHANGED;
            }
        }
        panels.push(p);
    }
    let mut overlay = panels[2].clone();
    overlay.label = format!("end over start, tracks (ΔE/E_b = {de:.2}, N = {n})");
    overlay.ghost = Some(cap.shots[0].pos.clone());
    overlay.tracks = cap.tracks;
    panels.push(overlay);
    if n < MIN_COUNTED_N {
        eprintln!("note: drop {k} has N = {n} < {MIN_COUNTED_N} and is not counted");
    }
    save(&Sheet(panels), &out.join(format!("drop_{k}")))
}

/// Paper Fig. 5: a T1 event at its begin, middle and end, i, j orange and k, l green.
pub fn render_t1(run: &Path, index: usize, out: &Path) -> Result<[PathBuf; 2]> {
    let rows = read_table::<T1Row>(&run.join(run_folder::T1S))?;
    let t = rows
        .get(index)
        .with_context(|| format!("T1 {index}: t1.csv has {} rows", rows.len()))?;
    let quad = [t.i, t.j, t.k, t.l].map(|b| b as usize);
    let (b, e) = (t.begin_strain, t.end_strain);
    // from just before the separation to the new contact
    let before = (b - 0.02).max(0.0);
    let (start, cap) = replay(run, vec![before, 0.5 * (b + e), e], (before, e))?;
    let panels = ["before", "middle", "end"]
        .iter()
        .zip(&cap.shots)
        .map(|(label, Shot { strain, pos, .. })| {
            let mut p = Panel::of(
                &Foam {
                    pos: pos.clone(),
                    ..start.clone()
                },
                format!("T1 {index} {label}: strain {strain:.4}"),
            );
            for (q, &i) in quad.iter().enumerate() {
                p.fill[i] = if q < 2 { PAIR_IJ } else { PAIR_KL };
            }
            p
        })
        .collect();
    save(&Sheet(panels), &out.join(format!("t1_{index}")))
}

/// A run's start or final configuration; `overlay` draws the final one over the start.
pub fn render_frame(run: &Path, which: &str, out: &Path) -> Result<[PathBuf; 2]> {
    let start = read_foam_csv(&run.join(run_folder::START))?;
    let panel = match which {
        "start" => Panel::of(&start, "start".into()),
        "final" => Panel::of(
            &read_foam_csv(&run.join(run_folder::FINAL))?,
            "final".into(),
        ),
        "overlay" => {
            let fin = read_foam_csv(&run.join(run_folder::FINAL))?;
            let mut p = Panel::of(&fin, "final (filled) over start (outlines)".into());
            p.ghost = Some(start.pos.clone());
            p
        }
        _ => bail!("--frame {which}: must be start, final or overlay"),
    };
    save(&Sheet(vec![panel]), &out.join(format!("config_{which}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn changed_bubbles_marks_both_ends_of_every_difference() {
        let a = [(0, 1), (1, 2), (3, 4)];
        let b = [(0, 1), (2, 3), (3, 4)];
        assert_eq!(
            changed_bubbles(5, &a, &b),
            vec![false, true, true, true, false]
        );
        assert_eq!(changed_bubbles(5, &a, &a), vec![false; 5]);
    }

    #[test]
    fn picks_parse() {
        assert_eq!("largest".parse::<Pick>().unwrap(), Pick::Largest);
        assert_eq!("7".parse::<Pick>().unwrap(), Pick::Index(7));
        assert!("big".parse::<Pick>().is_err());
    }
}
