//! Files of a run folder (SPEC 9): atomic writes, configuration CSVs, the summary.

use crate::geometry::{Kind, SimBox};
use crate::packing::Foam;
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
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
    Ok(())
}

/// A configuration as CSV: `# lx=<L_x> ly=<L_y>`, a header, then `i,x,y,radius,kind` with
/// x folded into `[0, L_x)`, every number in shortest round-trip form.
pub fn foam_csv(foam: &Foam) -> String {
    let mut s = format!("# lx={} ly={}\ni,x,y,radius,kind\n", foam.bx.lx, foam.bx.ly);
    for i in 0..foam.len() {
        s.push_str(&format!(
            "{},{},{},{},{}\n",
            i,
            foam.bx.wrap_x(foam.pos[i][0]),
            foam.pos[i][1],
            foam.radii[i],
            foam.kinds[i].name()
        ));
    }
    s
}

/// Reads a configuration written by [`foam_csv`] (or by a user in that format).
pub fn read_foam_csv(path: &Path) -> Result<Foam> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    parse_foam_csv(&text)
        .with_context(|| format!("malformed configuration file {}", path.display()))
}

pub fn parse_foam_csv(text: &str) -> Result<Foam> {
    let mut lines = text.lines().enumerate();
    let (_, first) = lines.next().context("empty file")?;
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
    let (_, header) = lines.next().context("line 2: missing header")?;
    let cols: Vec<&str> = header.split(',').map(str::trim).collect();
    let col = |name: &str| {
        cols.iter()
            .position(|c| *c == name)
            .with_context(|| format!("line 2: header lacks column `{name}`"))
    };
    let (ci, cx, cy, cr, ck) = (
        col("i")?,
        col("x")?,
        col("y")?,
        col("radius")?,
        col("kind")?,
    );
    let mut foam = Foam {
        bx: SimBox { lx, ly },
        pos: Vec::new(),
        radii: Vec::new(),
        kinds: Vec::new(),
    };
    for (n, line) in lines {
        if line.trim().is_empty() || line.starts_with('#') {
            continue;
        }
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        let lineno = n + 1;
        if f.len() != cols.len() {
            bail!(
                "line {lineno}: {} fields, header has {}",
                f.len(),
                cols.len()
            );
        }
        let num = |c: usize, name: &str| -> Result<f64> {
            let v: f64 = f[c]
                .parse()
                .with_context(|| format!("line {lineno}: {name} = `{}` is not a number", f[c]))?;
            if !v.is_finite() {
                bail!("line {lineno}: {name} = {v} is not finite");
            }
            Ok(v)
        };
        let idx: usize = f[ci]
            .parse()
            .with_context(|| format!("line {lineno}: i = `{}` is not an index", f[ci]))?;
        if idx != foam.len() {
            bail!(
                "line {lineno}: i = {idx}, expected {} (rows in order from 0)",
                foam.len()
            );
        }
        let r = num(cr, "radius")?;
        if r <= 0.0 {
            bail!("line {lineno}: radius = {r} must be > 0");
        }
        let kind = Kind::parse(f[ck]).with_context(|| {
            format!(
                "line {lineno}: kind = `{}`: must be interior, bottom or top",
                f[ck]
            )
        })?;
        foam.pos.push([num(cx, "x")?, num(cy, "y")?]);
        foam.radii.push(r);
        foam.kinds.push(kind);
    }
    if foam.len() < 2 {
        bail!("needs at least 2 bubbles, found {}", foam.len());
    }
    let r_max = foam.radii.iter().cloned().fold(0.0, f64::max);
    foam.bx.check_width(r_max).map_err(anyhow::Error::msg)?;
    Ok(foam)
}

/// `summary.json` of a run (SPEC 9).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Version of foam that wrote the run.
    pub version: String,
    /// `completed`, or `failed` with `error`.
    pub status: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    pub n_bubbles: usize,
    pub n_interior: usize,
    pub n_bottom: usize,
    pub n_top: usize,
    pub phi: f64,
    pub rate: f64,
    pub dissipation: String,
    pub drag_ramp: f64,
    pub seed: u64,
    pub lx: f64,
    pub ly: f64,
    /// Strain over which statistics were gathered (after the transient).
    pub strain_measured: f64,
    /// Time average of E over the measured part divided by N_bub.
    pub e_b: f64,
    pub drops_total: usize,
    pub drops_counted: usize,
    pub t1_total: usize,
    pub t1_counted: usize,
    /// S(Delta E) = counted drops / (N_bub strain_measured).
    pub rate_drops: f64,
    /// S(T1) = counted T1s / (N_bub strain_measured).
    pub rate_t1: f64,
    pub proximity: f64,
    pub steps_accepted: u64,
    pub steps_rejected: u64,
    pub rhs_evaluations: u64,
    pub neighbour_list_builds: u64,
    pub equilibration_iterations: u64,
    pub wall_seconds: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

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
        let back = parse_foam_csv(&foam_csv(&foam)).unwrap();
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
                "line 4: y",
            ),
            (
                "# lx=10 ly=10\ni,x,y,radius,kind\n0,1,1,-1,interior\n1,5,5,1,top\n",
                "radius = -1",
            ),
            (
                "# lx=10 ly=10\ni,x,y,radius,kind\n0,1,1,1,inside\n1,5,5,1,top\n",
                "kind",
            ),
            ("# lx=10 ly=10\ni,x,y,kind\n0,1,1,interior\n", "radius"),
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
