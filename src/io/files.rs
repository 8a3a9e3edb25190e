//! Files of a run folder (MODEL.md §9): atomic writes and the configuration CSVs.

use super::tables::{parse_table, to_csv, BubbleRow};
use crate::model::geometry::{Boundary, SimBox};
use crate::model::{Foam, Kind};
use anyhow::{anyhow, bail, Context, Result};
use std::io::Write;
use std::path::Path;

/// Creates the folder `dir` and its parents; the error names it (a read-only or missing
/// parent otherwise says only "Permission denied").
pub fn create_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))
}

/// Writes `contents` to `path` via a temporary file, fsync and rename, so a reader never
/// sees a half-written file.
pub fn write_atomic(path: &Path, contents: &[u8]) -> Result<()> {
    let tmp = path.with_extension(format!(
        "{}.tmp",
        path.extension().and_then(|e| e.to_str()).unwrap_or("")
    ));
    let mut f =
        std::fs::File::create(&tmp).with_context(|| format!("cannot create {}", tmp.display()))?;
    f.write_all(contents)
        .and_then(|_| f.sync_all())
        .with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("cannot rename to {}", path.display()))?;
    sync_dir(path)
}

/// Makes a rename or creation in `path`'s folder durable (the entry lives in the folder).
pub fn sync_dir(path: &Path) -> Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    std::fs::File::open(dir)
        .and_then(|d| d.sync_all())
        .with_context(|| format!("cannot sync folder {}", dir.display()))
}

/// A configuration as CSV: `# lx=<L_x> ly=<L_y>` (under Lees–Edwards followed by
/// `boundary=lees-edwards tilt=<gamma L_y>`), a header, then `i,x,y,radius,kind` with each
/// bubble in the primary cell (x in `[0, L_x)`; under Lees–Edwards y in `[0, L_y)` too),
/// every number in shortest round-trip form.
pub fn foam_csv(foam: &Foam) -> Result<Vec<u8>> {
    let rows: Vec<BubbleRow> = (0..foam.len())
        .map(|i| {
            let [x, y] = foam.bx.wrap(foam.pos[i]);
            BubbleRow {
                i,
                x,
                y,
                radius: foam.radii[i],
                kind: foam.kinds[i],
            }
        })
        .collect();
    let mut head = format!("# lx={} ly={}", foam.bx.lx, foam.bx.ly);
    if foam.bx.periodic_y() {
        head += &format!(" boundary={} tilt={}", foam.bx.boundary, foam.bx.tilt);
    }
    let mut out = format!("{head}\n").into_bytes();
    out.extend(to_csv(&rows)?);
    Ok(out)
}

/// Reads a configuration written by [`foam_csv`] (or by a user in that format).
pub fn read_foam_csv(path: &Path) -> Result<Foam> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    parse_foam_csv(&text)
        .with_context(|| format!("malformed configuration file {}", path.display()))
}

/// How far outside `[0, L_x)` (in box widths) a start file's x may lie and still be
/// folded into the box.
const MAX_X_BOXES: f64 = 1e3;

/// Parses a configuration: the box line, then rows in order `i = 0, 1, ...` with finite
/// coordinates, `0 <= y <= L_y` and positive radii, at least two bubbles, and a box wide
/// enough for the minimum image.
pub fn parse_foam_csv(text: &str) -> Result<Foam> {
    let first = text.lines().next().context("empty file")?;
    let meta = first
        .strip_prefix('#')
        .context("line 1: expected `# lx=<L_x> ly=<L_y>`")?;
    let (mut lx, mut ly, mut tilt) = (None, None, Some(0.0));
    let mut boundary = Boundary::Plates;
    for kv in meta.split_whitespace() {
        match kv.split_once('=') {
            Some(("lx", v)) => lx = v.parse::<f64>().ok(),
            Some(("ly", v)) => ly = v.parse::<f64>().ok(),
            Some(("tilt", v)) => tilt = v.parse::<f64>().ok().filter(|t| t.is_finite()),
            Some(("boundary", "lees-edwards")) => boundary = Boundary::LeesEdwards,
            Some(("boundary", "plates")) => boundary = Boundary::Plates,
            Some(("boundary", b)) => {
                bail!("line 1: boundary={b}: expected plates or lees-edwards")
            }
            _ => {}
        }
    }
    let (lx, ly) = match (lx, ly) {
        (Some(a), Some(b)) if a.is_finite() && b.is_finite() && a > 0.0 && b > 0.0 => (a, b),
        _ => bail!("line 1: expected `# lx=<L_x> ly=<L_y>` with positive numbers, found `{first}`"),
    };
    let Some(tilt) = tilt else {
        bail!("line 1: tilt must be a finite number, found `{first}`");
    };
    let rows: Vec<BubbleRow> = parse_table(text.as_bytes()).map_err(|e| anyhow!("line {e}"))?;
    let mut bx = SimBox::new(lx, ly).with_boundary(boundary);
    bx.tilt = if bx.periodic_y() { tilt } else { 0.0 };
    let mut foam = Foam {
        bx,
        pos: Vec::with_capacity(rows.len()),
        radii: Vec::with_capacity(rows.len()),
        kinds: Vec::with_capacity(rows.len()),
    };
    for (n, r) in rows.iter().enumerate() {
        if r.i != n {
            bail!(
                "bubble {n}: i = {}, expected {n} (rows in order from 0)",
                r.i
            );
        }
        for (name, v) in [("x", r.x), ("y", r.y), ("radius", r.radius)] {
            if !v.is_finite() {
                bail!("bubble {n}: {name} = {v} is not finite");
            }
        }
        if r.radius <= 0.0 {
            bail!("bubble {n}: radius = {} must be > 0", r.radius);
        }
        if !(0.0..=ly).contains(&r.y) {
            bail!("bubble {n}: y = {} lies outside the box [0, {ly}]", r.y);
        }
        // x is periodic: a position a few boxes out is folded in; one far out has lost its
        // digits inside the box, so it is refused rather than silently rounded
        if !(-MAX_X_BOXES * lx..MAX_X_BOXES * lx).contains(&r.x) {
            bail!(
                "bubble {n}: x = {:e} lies more than {MAX_X_BOXES} box widths ({lx}) outside the box [0, {lx}): write positions in the box's own frame",
                r.x
            );
        }
        if foam.bx.periodic_y() && r.kind != Kind::Interior {
            bail!(
                "bubble {n}: kind = {} under Lees–Edwards boundaries, which have no plates",
                r.kind.name()
            );
        }
        foam.pos.push([foam.bx.wrap_x(r.x), r.y]);
        foam.radii.push(r.radius);
        foam.kinds.push(r.kind);
    }
    if foam.len() < 2 {
        bail!("needs at least 2 bubbles, found {}", foam.len());
    }
    let phi = foam
        .radii
        .iter()
        .map(|r| std::f64::consts::PI * r * r)
        .sum::<f64>()
        / (lx * ly);
    if phi > 2.0 {
        bail!(
            "the area fraction of {} bubbles in the {lx} x {ly} box is {phi:.4}, above 2 (system.phi's range (0, 2]): the box line or the radii are wrong",
            foam.len()
        );
    }
    let r_max = foam.radii.iter().cloned().fold(0.0, f64::max);
    foam.bx.check_width(r_max)?;
    Ok(foam)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn foam_csv_round_trips_bit_for_bit() {
        let foam = Foam {
            bx: SimBox::new(12.345678901234567, 9.87),
            pos: vec![[0.1 + 0.2, 1.0 / 3.0], [12.0, 9.0], [5.0, 0.25]],
            radii: vec![0.2, std::f64::consts::PI / 2.0, 1.0],
            kinds: vec![Kind::Bottom, Kind::Top, Kind::Interior],
        };
        let text = String::from_utf8(foam_csv(&foam).unwrap()).unwrap();
        let back = parse_foam_csv(&text).unwrap();
        assert_eq!(back, foam);
    }

    #[test]
    fn a_lees_edwards_foam_round_trips_with_its_images_offset() {
        let mut bx = SimBox::new(12.0, 9.5).with_boundary(Boundary::LeesEdwards);
        bx.set_strain(0.3);
        // already in the primary cell, so the file holds the same numbers
        let foam = Foam {
            bx,
            pos: vec![[0.5, 0.25], [11.0, 9.0], [5.0, 4.75]],
            radii: vec![1.0, 0.5, 1.5],
            kinds: vec![Kind::Interior; 3],
        };
        let text = String::from_utf8(foam_csv(&foam).unwrap()).unwrap();
        assert!(
            text.starts_with("# lx=12 ly=9.5 boundary=lees-edwards tilt="),
            "{text}"
        );
        assert_eq!(parse_foam_csv(&text).unwrap(), foam);
        let plate = text.replace("interior", "top");
        let e = parse_foam_csv(&plate).unwrap_err().to_string();
        assert!(e.contains("no plates"), "{e}");
    }

    #[test]
    fn malformed_files_name_the_line() {
        let ok = "# lx=10 ly=10\ni,x,y,radius,kind\n0,1,1,1,interior\n1,5,5,1,top\n";
        assert!(parse_foam_csv(ok).is_ok());
        for (bad, needle) in [
            ("i,x\n", "line 1"),
            (
                "# lx=10 ly=10\ni,x,y,radius,kind\n0,1,1,1,interior\n1,5,x,1,top\n",
                "line 4: column `y`",
            ),
            (
                "# lx=10 ly=10\ni,x,y,radius,kind\n0,1,1,-1,interior\n1,5,5,1,top\n",
                "radius = -1",
            ),
            (
                "# lx=10 ly=10\ni,x,y,radius,kind\n0,1,1,1,inside\n1,5,5,1,top\n",
                "line 3: unknown variant `inside`",
            ),
            ("# lx=10 ly=10\ni,x,y,kind\n0,1,1,interior\n", "radius"),
            (
                "# lx=10 ly=10\ni,x,y,radius,kind\n0,1,1,1,interior\n1,5,11,1,top\n",
                "outside the box",
            ),
            (
                "# lx=10 ly=10\ni,x,y,radius,kind\n0,1,1,1,interior\n",
                "at least 2",
            ),
            (
                "# lx=10 ly=10\ni,x,y,radius,kind\n0,1,1,1,interior\n1,5,5,1\n",
                "fields",
            ),
            // issue 27: x = 1e300 crawled through 97,342 list builds, x = 1e15 lost its digits
            (
                "# lx=10 ly=10\ni,x,y,radius,kind\n0,1e300,1,1,interior\n1,5,5,1,top\n",
                "x = 1e300 lies more than",
            ),
            (
                "# lx=10 ly=10\ni,x,y,radius,kind\n0,1e15,1,1,interior\n1,5,5,1,top\n",
                "box widths",
            ),
            // issue 27: 10^6 bubbles in a 24 x 24 box grew memory without limit
            (
                "# lx=3 ly=3\ni,x,y,radius,kind\n0,1,1,2,interior\n1,2,2,2,top\n",
                "area fraction",
            ),
        ] {
            let e = format!("{:#}", parse_foam_csv(bad).unwrap_err());
            assert!(e.contains(needle), "`{bad}` -> {e}");
        }
    }

    #[test]
    fn x_a_few_boxes_out_is_folded_into_the_box() {
        let text = "# lx=10 ly=10\ni,x,y,radius,kind\n0,-3,1,1,interior\n1,25,5,1,top\n";
        let foam = parse_foam_csv(text).unwrap();
        assert_eq!(foam.pos, vec![[7.0, 1.0], [5.0, 5.0]]);
    }
}
