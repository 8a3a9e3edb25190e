//! Files of a run folder (SPEC 9): atomic writes and the configuration CSVs.

use super::tables::{parse_table, to_csv, BubbleRow};
use crate::model::geometry::SimBox;
use crate::model::Foam;
use anyhow::{anyhow, bail, Context, Result};
use std::io::Write;
use std::path::Path;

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

/// A configuration as CSV: `# lx=<L_x> ly=<L_y>`, a header, then `i,x,y,radius,kind` with
/// x folded into `[0, L_x)`, every number in shortest round-trip form.
pub fn foam_csv(foam: &Foam) -> Result<Vec<u8>> {
    let rows: Vec<BubbleRow> = (0..foam.len())
        .map(|i| BubbleRow {
            i,
            x: foam.bx.wrap_x(foam.pos[i][0]),
            y: foam.pos[i][1],
            radius: foam.radii[i],
            kind: foam.kinds[i],
        })
        .collect();
    let mut out = format!("# lx={} ly={}\n", foam.bx.lx, foam.bx.ly).into_bytes();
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

/// Parses a configuration: the box line, then rows in order `i = 0, 1, ...` with finite
/// coordinates, `0 <= y <= L_y` and positive radii, at least two bubbles, and a box wide
/// enough for the minimum image.
pub fn parse_foam_csv(text: &str) -> Result<Foam> {
    let first = text.lines().next().context("empty file")?;
    let meta = first
        .strip_prefix('#')
        .context("line 1: expected `# lx=<L_x> ly=<L_y>`")?;
    let (mut lx, mut ly) = (None, None);
    for kv in meta.split_whitespace() {
        match kv.split_once('=') {
            Some(("lx", v)) => lx = v.parse::<f64>().ok(),
            Some(("ly", v)) => ly = v.parse::<f64>().ok(),
            _ => {}
        }
    }
    let (lx, ly) = match (lx, ly) {
        (Some(a), Some(b)) if a.is_finite() && b.is_finite() && a > 0.0 && b > 0.0 => (a, b),
        _ => bail!("line 1: expected `# lx=<L_x> ly=<L_y>` with positive numbers, found `{first}`"),
    };
    let rows: Vec<BubbleRow> = parse_table(text.as_bytes()).map_err(|e| anyhow!("line {e}"))?;
    let mut foam = Foam {
        bx: SimBox { lx, ly },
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
            bail!("bubble {n}: y = {} lies outside the plates [0, {ly}]", r.y);
        }
        foam.pos.push([r.x, r.y]);
        foam.radii.push(r.radius);
        foam.kinds.push(r.kind);
    }
    if foam.len() < 2 {
        bail!("needs at least 2 bubbles, found {}", foam.len());
    }
    let r_max = foam.radii.iter().cloned().fold(0.0, f64::max);
    foam.bx.check_width(r_max).map_err(anyhow::Error::msg)?;
    Ok(foam)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Kind;

    #[test]
    fn foam_csv_round_trips_bit_for_bit() {
        let foam = Foam {
            bx: SimBox {
                lx: 12.345678901234567,
                ly: 9.87,
            },
            pos: vec![[0.1 + 0.2, 1.0 / 3.0], [12.0, 9.0], [5.0, 0.25]],
            radii: vec![0.2, std::f64::consts::PI / 2.0, 1.0],
            kinds: vec![Kind::Bottom, Kind::Top, Kind::Interior],
        };
        let text = String::from_utf8(foam_csv(&foam).unwrap()).unwrap();
        let back = parse_foam_csv(&text).unwrap();
        assert_eq!(back, foam);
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
                "outside the plates",
            ),
            (
                "# lx=10 ly=10\ni,x,y,radius,kind\n0,1,1,1,interior\n",
                "at least 2",
            ),
            (
                "# lx=10 ly=10\ni,x,y,radius,kind\n0,1,1,1,interior\n1,5,5,1\n",
                "fields",
            ),
        ] {
            let e = format!("{:#}", parse_foam_csv(bad).unwrap_err());
            assert!(e.contains(needle), "`{bad}` -> {e}");
        }
    }
}
