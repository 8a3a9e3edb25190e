//! `foam plot`, `foam render` and `foam movie` on small runs made here.

use foam::io::run_folder;
use foam::model::geometry::SimBox;
use foam::model::Foam;
use foam::model::Kind;
use foam::pictures::render::{Panel, BOTTOM, INTERIOR, TOP};
mod common;

use std::path::Path;

fn foam(args: &[&str]) {
    common::ok(&common::foam(args));
}

fn small_run(dir: &Path, seed: u32, rate: &str) {
    foam(&[
        "run",
        "-q",
        "--out",
        dir.to_str().unwrap(),
        "--set",
        "system.n_bubbles=36",
        "--set",
        &format!("system.seed={seed}"),
        "--set",
        &format!("shear.rate={rate}"),
        "--set",
        "shear.strain=1.5",
        "--set",
        "shear.transient=0.2",
    ]);
}

/// Width, height and RGB rows of a PNG.
fn decode(path: &Path) -> (u32, u32, Vec<u8>, usize) {
    let decoder = png::Decoder::new(std::fs::File::open(path).unwrap());
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let channels = info.color_type.samples();
    (info.width, info.height, buf, channels)
}

fn check_pair(stem: &Path, size: (u32, u32)) {
    let (w, h, _, _) = decode(&stem.with_extension("png"));
    assert_eq!((w, h), size, "{}", stem.display());
    let svg = std::fs::read_to_string(stem.with_extension("svg")).unwrap();
    assert!(
        svg.contains("<svg") && svg.len() > 1000,
        "{}",
        stem.display()
    );
}

#[test]
fn plot_commands_draw_png_and_svg_of_the_expected_size() {
    let d = tempfile::tempdir().unwrap();
    let mut analyses = Vec::new();
    for rate in ["1e-2", "3e-2"] {
        let runs: Vec<_> = (1..=2)
            .map(|s| d.path().join(format!("r{rate}_s{s}")))
            .collect();
        for (s, r) in runs.iter().enumerate() {
            small_run(r, s as u32 + 1, rate);
        }
        let an = d.path().join(format!("an{rate}"));
        let mut args = vec!["analyze", "--out", an.to_str().unwrap()];
        args.extend(runs.iter().map(|r| r.to_str().unwrap()));
        foam(&args);
        analyses.push(an);
    }
    let run = d.path().join("r1e-2_s1");
    foam(&["plot", "fig1", run.to_str().unwrap()]);
    check_pair(&run.join("fig1"), (900, 1000));
    foam(&["plot", "dist", analyses[0].to_str().unwrap()]);
    check_pair(&analyses[0].join("distributions"), (1200, 800));
    let out = d.path().join("figs");
    foam(&[
        "plot",
        "rates",
        "--by",
        "rate",
        "--out",
        out.to_str().unwrap(),
        analyses[0].to_str().unwrap(),
        analyses[1].to_str().unwrap(),
    ]);
    check_pair(&out.join("rates_rate"), (800, 600));
    // the event renders (checked pixel by pixel below) and the movie
    drop_render_shows_the_changed_bubbles(&run);
    foam(&["render", run.to_str().unwrap(), "--t1", "0"]);
    check_pair(&run.join("t1_0"), (1800, decode(&run.join("t1_0.png")).1));
    foam(&["movie", run.to_str().unwrap(), "--stride", "5"]);
    let gif = std::fs::read(run.join("movie.gif")).unwrap();
    assert!(gif.starts_with(b"GIF89a") && gif.len() > 10_000);
}

/// `render --drop largest`: the end panel shows in gray exactly the bubbles whose
/// overlapping neighbours changed since the drop's start (found here by re-running the
/// simulation through the library), every other bubble in its kind's colour.
fn drop_render_shows_the_changed_bubbles(run: &Path) {
    use foam::io::tables::{read_table, DropRow};
    use foam::pictures::render::{changed_bubbles, kind_color, CHANGED, PANEL_WIDTH};
    let out = common::foam(&["render", run.to_str().unwrap(), "--drop", "largest"]);
    common::ok(&out);
    let png = String::from_utf8_lossy(&out.stdout)
        .lines()
        .find(|l| l.ends_with(".png"))
        .unwrap()
        .to_string();
    let k: usize = png
        .rsplit("drop_")
        .next()
        .unwrap()
        .trim_end_matches(".png")
        .parse()
        .unwrap();
    let rows = read_table::<DropRow>(&run.join(run_folder::DROPS)).unwrap();
    let drop = &rows[k];
    assert!(drop.counted);
    let largest = rows
        .iter()
        .filter(|d| d.counted)
        .map(|d| d.ratio())
        .fold(0.0, f64::max);
    assert_eq!(drop.ratio(), largest, "not the largest drop");
    // the states at the drop's start and end, from the library
    let cfg = foam::io::config::Config::load(Some(&run.join(run_folder::CONFIG)), &[]).unwrap();
    let start = foam::io::files::read_foam_csv(&run.join(run_folder::START)).unwrap();
    let mut sim = foam::simulation::Simulation::new(&start, &cfg).unwrap();
    sim.start().unwrap();
    let end = cfg.shear.transient + cfg.shear.strain;
    let mut at = |s: f64| {
        while sim.state.strain < s {
            sim.step(end).unwrap();
        }
        (sim.state.pos.clone(), sim.model.inter.overlaps.clone())
    };
    let (_, ov0) = at(drop.start_strain);
    let (pos1, ov1) = at(drop.end_strain);
    let changed = changed_bubbles(start.len(), &ov0, &ov1);
    assert_eq!(changed.iter().filter(|c| **c).count(), drop.n_changed);
    let (w, h, px, ch) = decode(Path::new(&png));
    let end_foam = Foam {
        pos: pos1.clone(),
        ..start.clone()
    };
    let panel = Panel::of(&end_foam, String::new());
    let rgb = |c: plotters::style::RGBColor| [c.0, c.1, c.2];
    let (mut checked, mut plates_changed) = (0, 0);
    for i in 0..start.len() {
        // skip a centre that another disk covers
        let covered = (0..start.len()).any(|j| {
            let d = start.bx.separation(pos1[i], pos1[j]);
            j != i && (d[0] * d[0] + d[1] * d[1]).sqrt() < start.radii[j] + 0.05
        });
        if covered {
            continue;
        }
        let (x, y) = panel.pixel(pos1[i], h);
        let x = x as usize + 2 * PANEL_WIDTH as usize;
        let at = (y as usize * w as usize + x) * ch;
        // plate bubbles keep their colours even when they changed neighbours
        let interior = start.kinds[i] == foam::model::Kind::Interior;
        plates_changed += usize::from(changed[i] && !interior);
        let expect = if changed[i] && interior {
            rgb(CHANGED)
        } else {
            rgb(kind_color(start.kinds[i]))
        };
        assert_eq!(
            [px[at], px[at + 1], px[at + 2]],
            expect,
            "bubble {i} (changed: {})",
            changed[i]
        );
        checked += 1;
    }
    assert!(checked > start.len() / 2, "only {checked} bubbles checked");
    // this drop changes plate bubbles' neighbours too, so the plates' colours are tested
    assert!(plates_changed > 0, "no plate bubble changed neighbours");
}

#[test]
fn rendered_disks_sit_where_the_bubbles_are() {
    let foam_cfg = Foam {
        bx: SimBox::new(20.0, 16.0),
        pos: vec![[3.0, 0.8], [10.0, 8.0], [15.0, 15.0], [19.5, 6.0]],
        radii: vec![0.8, 1.5, 1.0, 1.2],
        kinds: vec![Kind::Bottom, Kind::Interior, Kind::Top, Kind::Interior],
    };
    let d = tempfile::tempdir().unwrap();
    std::fs::write(
        d.path().join(run_folder::START),
        foam::io::files::foam_csv(&foam_cfg).unwrap(),
    )
    .unwrap();
    foam(&["render", d.path().to_str().unwrap(), "--frame", "start"]);
    let (w, h, px, ch) = decode(&d.path().join("config_start.png"));
    let panel = Panel::of(&foam_cfg, String::new());
    assert_eq!(
        (w, h),
        (foam::pictures::render::PANEL_WIDTH, panel.height())
    );
    let color = |(x, y): (i32, i32)| {
        let i = (y as usize * w as usize + x as usize) * ch;
        [px[i], px[i + 1], px[i + 2]]
    };
    let rgb = |c: plotters::style::RGBColor| [c.0, c.1, c.2];
    for (k, expect) in [(0, rgb(BOTTOM)), (1, rgb(INTERIOR)), (2, rgb(TOP))] {
        assert_eq!(color(panel.pixel(foam_cfg.pos[k], h)), expect, "bubble {k}");
    }
    // a disk's outline is dark: one radius right of bubble 1's centre
    let dark_near = |(x, y): (i32, i32)| (x - 2..=x + 2).any(|x| color((x, y))[0] < 100);
    assert!(
        dark_near(panel.pixel([11.5, 8.0], h)),
        "no rim at the edge of bubble 1"
    );
    assert!(
        !dark_near(panel.pixel([5.5, 8.0], h)),
        "a rim where there is no bubble"
    );
    // bubble 3 crosses the seam (x = 19.5, R = 1.2): its image's rim is at x = 0.7
    assert!(
        dark_near(panel.pixel([0.7, 6.0], h)),
        "no periodic image of bubble 3"
    );
}
