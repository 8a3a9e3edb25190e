//! `foam reproduce`: the sweeps behind the paper's Figs. 1-10, their analysis, the figures
//! and a Markdown report with the paper's numbers (MODEL.md §8) beside ours.
//!
//! Every sweep is written as a sweep file (`<out>/<figure>/<name>.toml`) and run with
//! [`crate::app::sweep`], so any part can be re-run, resumed or sent to a cluster on its own.

use crate::app::sweep::{collect, run_to_end, Group, Sweep};
use crate::io::analysis::AnalysisReport;
use crate::io::run_folder;
use crate::pictures::plot::{save, Distributions, Fig1, Rates, Series};
use crate::pictures::render::{render_drop, render_t1, Pick};
use anyhow::{Context, Result};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// `--quick` (a few minutes on 2 cores), `--paper` (the paper's sizes and strains), or
/// `--quasistatic` (the paper's sizes at the quasistatic rate 1e-5, where the literal
/// detector sees single events; Fig. 8 then spans 1e-3 to 1e-6).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Short strains (not the paper's) at rate 1e-3: a few minutes on 2 cores.
    Quick,
    /// The paper's sizes and strains at its rate 1e-3.
    Paper,
    /// The paper's sizes and strains at rate 1e-5 (Fig. 9 to strain 20), Fig. 8 from 1e-3 to
    /// 1e-6.
    Quasistatic,
}

/// The shear rate of `--quasistatic` for every figure but Fig. 8 (docs/VALIDATION.md: the
/// rate plateau of E_b, N/N_bub and S(events) starts between 1e-4 and 1e-5).
const QUASISTATIC_RATE: &str = "1e-5";

impl Mode {
    /// The mode's name, as in the default output folder `reproduce-<name>` and the report.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Quick => "quick",
            Mode::Paper => "paper",
            Mode::Quasistatic => "quasistatic",
        }
    }

    fn what(self) -> &'static str {
        match self {
            Mode::Quick => "short strains (not the paper's), rate 1e-3",
            Mode::Paper => "the paper's sizes, strains and rate (1e-3)",
            Mode::Quasistatic => {
                "the paper's sizes and strains at rate 1e-5 (Fig. 9: strain 20), Fig. 8 from 1e-3 to 1e-6"
            }
        }
    }
}

/// One sweep: a name, fixed keys, varied keys, strain.
struct Spec {
    name: String,
    base: Vec<(&'static str, String)>,
    vary: Vec<(&'static str, String)>,
    seeds: u32,
}

impl Spec {
    fn toml(&self, dir: &Path) -> String {
        let mut t = format!(
            "dir = \"{}\"\nseeds = {}\n[base]\n",
            dir.display(),
            self.seeds
        );
        for (k, v) in &self.base {
            let _ = writeln!(t, "{k} = {v}");
        }
        t.push_str("[vary]\n");
        for (k, v) in &self.vary {
            let _ = writeln!(t, "\"{k}\" = {v}");
        }
        t
    }
}

fn sizes_strains(mode: Mode, quick: &[(usize, f64)], paper: &[(usize, f64)]) -> Vec<(usize, f64)> {
    match mode {
        Mode::Quick => quick.to_vec(),
        Mode::Paper | Mode::Quasistatic => paper.to_vec(),
    }
}

/// The sweeps of one figure.
fn specs(figure: u32, mode: Mode) -> Vec<Spec> {
    let mut specs = figure_specs(figure, mode);
    for s in &mut specs {
        // the paper's T1 proximity for wet foams, a = 1/phi (it is 1 at phi = 1)
        if s.vary.iter().any(|(k, _)| *k == "system.phi")
            || s.base.iter().any(|(k, v)| *k == "system.phi" && v != "1.0")
        {
            s.base.push(("analysis.proximity", "\"auto\"".into()));
        }
        if mode == Mode::Quasistatic && !s.base.iter().any(|(k, _)| *k == "shear.rate") {
            s.base.push(("shear.rate", QUASISTATIC_RATE.into()));
        }
    }
    specs
}

fn figure_specs(figure: u32, mode: Mode) -> Vec<Spec> {
    let q = mode == Mode::Quick;
    let fixed = |n: usize, strain: f64, phi: f64| {
        vec![
            ("system.n_bubbles", n.to_string()),
            ("system.phi", format!("{phi:?}")),
            ("shear.strain", format!("{strain:?}")),
            ("output.trajectory_interval", "0.0".into()),
        ]
    };
    match figure {
        1 => vec![Spec {
            name: "run".into(),
            base: {
                let mut b = fixed(144, if q { 10.0 } else { 80.0 }, 1.0);
                b[3].1 = "0.02".into();
                b
            },
            vary: vec![],
            seeds: 1,
        }],
        7 | 10 => {
            let (phi, list) = if figure == 7 {
                (
                    1.0,
                    sizes_strains(
                        mode,
                        &[(36, 20.0), (144, 20.0), (324, 8.0), (900, 3.0)],
                        &[(36, 80.0), (144, 80.0), (324, 31.0), (900, 10.0)],
                    ),
                )
            } else {
                (
                    0.85,
                    sizes_strains(
                        mode,
                        &[(144, 10.0), (324, 5.0), (900, 2.0)],
                        &[(144, 80.0), (324, 31.0), (900, 10.0)],
                    ),
                )
            };
            list.iter()
                .map(|&(n, strain)| Spec {
                    name: format!("n{n}"),
                    base: fixed(n, strain, phi),
                    vary: vec![],
                    seeds: 3,
                })
                .collect()
        }
        8 => {
            let rates: &[(f64, f64)] = if q {
                &[
                    (1e-5, 2.0),
                    (1e-4, 5.0),
                    (1e-3, 10.0),
                    (1e-2, 10.0),
                    (1e-1, 10.0),
                ]
            } else if mode == Mode::Quasistatic {
                &[(1e-6, 5.0), (1e-5, 20.0), (1e-4, 20.0), (1e-3, 20.0)]
            } else {
                &[
                    (1e-5, 20.0),
                    (1e-4, 80.0),
                    (1e-3, 80.0),
                    (1e-2, 80.0),
                    (1e-1, 80.0),
                ]
            };
            rates
                .iter()
                .map(|&(rate, strain)| {
                    let mut base = fixed(144, strain, 1.0);
                    base.push(("shear.rate", format!("{rate:e}")));
                    Spec {
                        name: format!("rate{rate:e}"),
                        base,
                        vary: vec![],
                        seeds: 3,
                    }
                })
                .collect()
        }
        9 => ["mean-field", "local"]
            .iter()
            .map(|form| {
                let strain = match mode {
                    Mode::Quick => 5.0,
                    Mode::Paper => 80.0,
                    Mode::Quasistatic => 20.0,
                };
                let mut base = fixed(144, strain, 1.0);
                base.retain(|(k, _)| *k != "system.phi");
                base.push(("dynamics.dissipation", format!("\"{form}\"")));
                Spec {
                    name: form.to_string(),
                    base,
                    vary: vec![("system.phi", "[1.0, 0.95, 0.9, 0.85]".into())],
                    seeds: 3,
                }
            })
            .collect(),
        _ => Vec::new(),
    }
}

/// What one figure's sweeps gave.
struct Done {
    figure: u32,
    groups: Vec<(String, Group)>,
}

/// Runs the figures' sweeps into `out`, analyses them, draws the figures into
/// `out/figures` and writes `out/report.md`; returns the report's path.
pub fn reproduce(
    mode: Mode,
    figures: &[u32],
    out: &Path,
    jobs: usize,
    log: &(dyn Fn(&str) + Sync),
) -> Result<PathBuf> {
    let clock = std::time::Instant::now();
    let figs_dir = out.join("figures");
    crate::io::files::create_dir(&figs_dir)?;
    // figures 2-6 come from the runs of 1 and 7
    let mut wanted: Vec<u32> = Vec::new();
    for &f in figures {
        let need: &[u32] = match f {
            1 | 2 | 3 | 5 => &[1],
            4 | 6 | 7 => &[7],
            8 => &[8],
            9 => &[9],
            10 => &[10],
            _ => anyhow::bail!("--figures {f}: the paper has figures 1 to 10"),
        };
        for n in need {
            if !wanted.contains(n) {
                wanted.push(*n);
            }
        }
    }
    wanted.sort();
    let mut done = Vec::new();
    for fig in wanted {
        let mut groups = Vec::new();
        for spec in specs(fig, mode) {
            let dir = out.join(format!("fig{fig}")).join(&spec.name);
            crate::io::files::create_dir(&dir)?;
            let file = out
                .join(format!("fig{fig}"))
                .join(format!("{}.toml", spec.name));
            std::fs::write(&file, spec.toml(&dir))?;
            let sweep = Sweep::load(&file)?;
            run_to_end(&sweep, jobs, out, log)?;
            for g in collect(&sweep)?.groups {
                groups.push((spec.name.clone(), g));
            }
        }
        draw(fig, &groups, out, &figs_dir)?;
        done.push(Done {
            figure: fig,
            groups,
        });
        log(&format!(
            "figure {fig} done ({:.0} s so far)",
            clock.elapsed().as_secs_f64()
        ));
    }
    let report = report(mode, &done, clock.elapsed().as_secs_f64());
    let path = out.join("report.md");
    crate::io::files::write_atomic(&path, report.as_bytes())?;
    Ok(path)
}

fn draw(fig: u32, groups: &[(String, Group)], out: &Path, figs: &Path) -> Result<()> {
    let series = |sel: &dyn Fn(&(String, Group)) -> bool| -> Result<Vec<Series>> {
        groups
            .iter()
            .filter(|g| sel(g))
            .map(|(_, g)| Series::load(&g.analysis_dir))
            .collect()
    };
    let dirs = |sel: &dyn Fn(&(String, Group)) -> bool| -> Vec<PathBuf> {
        groups
            .iter()
            .filter(|g| sel(g))
            .map(|(_, g)| g.analysis_dir.clone())
            .collect()
    };
    match fig {
        1 => {
            let run = out.join("fig1/run/base/seed=1");
            save(&Fig1::load(&run)?, &figs.join("fig1"))?;
            let [png, _] = render_drop(&run, &Pick::Largest, figs)?;
            std::fs::rename(&png, figs.join("fig3_largest_drop.png"))?;
            let [png, _] = render_drop(&run, &Pick::Typical, figs)?;
            std::fs::rename(&png, figs.join("fig2_typical_drop.png"))?;
            if std::fs::read_to_string(run.join(run_folder::T1S))?
                .lines()
                .count()
                > 1
            {
                let [png, _] = render_t1(&run, 0, figs)?;
                std::fs::rename(&png, figs.join("fig5_t1.png"))?;
            }
            // keep one file per figure: the SVGs of the renders stay in the run folder
            for e in std::fs::read_dir(figs)? {
                let p = e?.path();
                let name = p
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default();
                if (name.starts_with("drop_") || name.starts_with("t1_")) && name.ends_with(".svg")
                {
                    std::fs::remove_file(&p)?;
                }
            }
        }
        7 | 10 => {
            let all = |_: &(String, Group)| true;
            save(
                &Distributions(series(&all)?),
                &figs.join(format!("fig{fig}ab_distributions")),
            )?;
            save(
                &Rates::load(&dirs(&all), "n_bubbles")?,
                &figs.join(format!("fig{fig}c_rates")),
            )?;
            if fig == 7 {
                // Figs. 4 and 6 (scatter, durations) are in the distributions of the largest size
                let largest = groups.last().context("no group")?;
                save(
                    &Distributions(vec![Series::load(&largest.1.analysis_dir)?]),
                    &figs.join("fig4_fig6_largest_size"),
                )?;
            }
        }
        8 => {
            let all = |_: &(String, Group)| true;
            save(
                &Distributions(series(&all)?),
                &figs.join("fig8ab_distributions"),
            )?;
            save(
                &Rates::load(&dirs(&all), "rate")?,
                &figs.join("fig8c_rates"),
            )?;
        }
        9 => {
            for form in ["mean-field", "local"] {
                let sel = |g: &(String, Group)| g.0 == form;
                save(
                    &Distributions(series(&sel)?),
                    &figs.join(format!("fig9ab_{form}")),
                )?;
                save(
                    &Rates::load(&dirs(&sel), "phi")?,
                    &figs.join(format!("fig9c_rates_{form}")),
                )?;
            }
        }
        _ => {}
    }
    Ok(())
}

fn f(x: Option<f64>) -> String {
    x.map_or("-".into(), |v| format!("{v:.3}"))
}

fn pm(s: &crate::measure::stats::Spread) -> String {
    match (s.mean, s.std) {
        (Some(m), Some(e)) => format!("{m:.4} ± {e:.4}"),
        (Some(m), None) => format!("{m:.4}"),
        _ => "-".into(),
    }
}

/// The Markdown report: per figure a table of the groups, then paper vs measured.
fn report(mode: Mode, done: &[Done], seconds: f64) -> String {
    let mut r = String::new();
    // the runs' own time, also when this invocation found them finished
    let run_seconds: f64 = done
        .iter()
        .flat_map(|d| d.groups.iter().flat_map(|(_, g)| g.report.runs.iter()))
        .filter_map(|run| std::fs::read_to_string(Path::new(&run.run).join("summary.json")).ok())
        .filter_map(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .filter_map(|v| v["wall_seconds"].as_f64())
        .sum();
    let _ = writeln!(
        r,
        "# Reproduction of Tewari et al., PRE 60, 4385 (1999)\n\n`foam reproduce --{}`: {}.\nThe runs took {:.0} s of single-core time in all ({:.0} s wall for this invocation,\nwhich skips runs already finished). Every number is from `foam analyze` over 3 seeds\n(± = sample standard deviation across seeds). Figures are in `figures/`; every\nsweep's file is in `fig*/`.\n",
        mode.name(),
        mode.what(),
        run_seconds,
        seconds,
    );
    let get = |fig: u32| done.iter().find(|d| d.figure == fig);
    for d in done {
        let _ = writeln!(r, "## Figure {}\n", d.figure);
        let _ = writeln!(r, "| group | N_bub | phi | rate | dissipation | strain / run | drops | S(ΔE) | S(T1) | E_b | E_b w/o plates | ⟨ΔE/E_b⟩ | ⟨N/N_bub⟩ | ⟨N - N_turnover⟩/N_bub | max N/N_bub | slope (LS) | in drops | S(events) | S(events) per interior bubble | ⟨event size⟩ |");
        let _ = writeln!(
            r,
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
        );
        for (name, g) in &d.groups {
            let a = &g.report;
            let strain = a.runs.first().map_or(0.0, |x| x.strain_measured);
            let _ = writeln!(
                r,
                "| {name}/{} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                g.name,
                a.n_bubbles,
                a.phi,
                a.rate,
                a.dissipation,
                strain,
                a.drops_counted,
                pm(&a.rate_drops),
                pm(&a.rate_t1),
                pm(&a.e_b),
                a.e_b_without_plates.as_ref().map_or("-".into(), pm),
                f(a.mean_delta_e_over_eb),
                f(a.mean_n_over_nbub),
                f(a.mean_n_excess_over_nbub),
                f(a.max_n_over_nbub),
                a.slope_fit.as_ref().map_or("-".into(), |s| format!(
                    "{:.2} ± {:.2}",
                    s.slope, s.slope_err
                )),
                f(a.fraction_in_drops.as_ref().and_then(|s| s.mean)),
                a.rate_events.as_ref().map_or("-".into(), pm),
                a.rate_events_interior.as_ref().map_or("-".into(), pm),
                f(a.mean_event_bubbles),
            );
        }
        r.push('\n');
    }
    let _ = writeln!(
        r,
        "## Paper (MODEL.md §8) and measured\n\n\
         Literal: the paper's detector, drops of the total energy (MODEL.md §7). Intensive: \
         rearrangements, clusters of T1s in space and time (MODEL.md §10, `events.csv`), per bubble \
         per unit strain. A verdict `-` means the measure has no counterpart of that claim.\n\n\
         | claim | paper | literal | holds | intensive | holds |\n|---|---|---|---|---|---|"
    );
    let rows_of = |fig: u32| {
        get(fig)
            .map(|d| d.groups.iter().map(|(_, g)| &g.report).collect::<Vec<_>>())
            .unwrap_or_default()
    };
    let yes = |b: Option<bool>| match b {
        Some(true) => "yes",
        Some(false) => "**no**",
        None => "-",
    };
    let events = |a: &AnalysisReport| a.rate_events.as_ref().and_then(|s| s.mean);
    let list = |v: &[Option<f64>]| v.iter().map(|x| f(*x)).collect::<Vec<_>>().join(" → ");
    let mut row = |claim: &str,
                   paper: &str,
                   lit: String,
                   lit_ok: Option<bool>,
                   int: String,
                   int_ok: Option<bool>| {
        let _ = writeln!(
            r,
            "| {claim} | {paper} | {lit} | {} | {int} | {} |",
            yes(lit_ok),
            yes(int_ok)
        );
    };
    let f7 = rows_of(7);
    if let Some(a) = f7.iter().find(|a| a.n_bubbles == 144) {
        let slope = a.slope_fit.as_ref().map(|s| s.slope);
        row(
            "small-event slope of P(ΔE/E_b), N = 144",
            "about -0.7",
            f(slope),
            slope.map(|s| (s + 0.7).abs() < 0.15),
            "-".into(),
            None,
        );
        let in_2_3 = |m: Option<f64>| m.map(|m| (2.0..=3.0).contains(&m));
        // a rearrangement's own release is not a drop of the total energy: shown, not judged
        row(
            "mean ΔE/E_b, N = 144",
            "between 2 and 3",
            f(a.mean_delta_e_over_eb),
            in_2_3(a.mean_delta_e_over_eb),
            format!(
                "{} (a cluster's own release)",
                f(a.mean_event_delta_e_over_eb)
            ),
            None,
        );
        let order_one = |m: Option<f64>| m.map(|t| (0.2..5.0).contains(&t));
        row(
            "S(T1) (intensive: S(events)), N = 144",
            "of order one",
            f(a.rate_t1.mean),
            order_one(a.rate_t1.mean),
            f(events(a)),
            order_one(events(a)),
        );
    }
    if f7.len() >= 2 {
        // "slightly" and "saturates": within a factor 2 overall, the last two within 25%
        let slight = |s: &[Option<f64>]| -> Option<bool> {
            let s: Option<Vec<f64>> = s.iter().copied().collect();
            let s = s?;
            let n = s.len();
            Some(s[0] <= 2.0 * s[n - 1] && (s[n - 2] - s[n - 1]).abs() <= 0.25 * s[n - 2])
        };
        let lit: Vec<Option<f64>> = f7.iter().map(|a| a.rate_drops.mean).collect();
        let int: Vec<Option<f64>> = f7
            .iter()
            .map(|a| a.rate_events_interior.as_ref().and_then(|s| s.mean))
            .collect();
        row(
            "S(ΔE) (intensive: S(events) per interior bubble) vs N, 36 → 900",
            "falls slightly, saturates",
            list(&lit),
            slight(&lit),
            list(&int),
            slight(&int),
        );
        let t: Vec<Option<f64>> = f7.iter().map(|a| a.rate_t1.mean).collect();
        row(
            "S(T1) vs N",
            "rises slightly",
            list(&t),
            Some(t.first() <= t.last()),
            "-".into(),
            None,
        );
    }
    let f8 = rows_of(8);
    if f8.len() >= 2 {
        // Fig. 8's runs are listed from the lowest rate up
        let falls = |get: &dyn Fn(&AnalysisReport) -> Option<f64>| {
            Some(f8.windows(2).all(|w| get(w[0]) >= get(w[1])))
        };
        let by_rate = |get: &dyn Fn(&AnalysisReport) -> Option<f64>| {
            f8.iter()
                .map(|a| format!("{:e}: {}", a.rate, f(get(a))))
                .collect::<Vec<_>>()
                .join(", ")
        };
        row(
            "S(ΔE) (intensive: S(events)) vs shear rate",
            "falls with rate",
            by_rate(&|a| a.rate_drops.mean),
            falls(&|a| a.rate_drops.mean),
            by_rate(&events),
            falls(&events),
        );
        let close = |a: Option<f64>, b: Option<f64>| match (a, b) {
            (Some(a), Some(b)) => Some((a - b).abs() <= 0.25 * b),
            _ => None,
        };
        let at = |rate: f64| f8.iter().find(|a| (a.rate / rate - 1.0).abs() < 1e-6);
        // the literal and intensive cells of "the rates at lo equal those at hi"
        let plateau = |lo: &AnalysisReport, hi: &AnalysisReport| {
            let lit_ok = match (
                close(lo.rate_drops.mean, hi.rate_drops.mean),
                close(lo.rate_t1.mean, hi.rate_t1.mean),
            ) {
                (Some(a), Some(b)) => Some(a && b),
                _ => None,
            };
            (
                format!(
                    "S(ΔE) {} vs {}, S(T1) {} vs {}",
                    f(lo.rate_drops.mean),
                    f(hi.rate_drops.mean),
                    f(lo.rate_t1.mean),
                    f(hi.rate_t1.mean)
                ),
                lit_ok,
                format!("S(events) {} vs {}", f(events(lo)), f(events(hi))),
                close(events(lo), events(hi)),
            )
        };
        if let (Some(lo), Some(hi)) = (at(1e-4), at(1e-3)) {
            let (l, lok, i, iok) = plateau(lo, hi);
            row(
                "quasistatic limit: rates at 1e-4 equal those at 1e-3",
                "yes",
                l,
                lok,
                i,
                iok,
            );
        }
        if let [lo, hi, ..] = f8.as_slice() {
            let (l, lok, i, iok) = plateau(lo, hi);
            row(
                &format!(
                    "rates at the two lowest rates ({:e}, {:e}) equal",
                    lo.rate, hi.rate
                ),
                "(a quasistatic limit)",
                l,
                lok,
                i,
                iok,
            );
        }
    }
    if let Some(d) = get(9) {
        let by = |form: &str, phi: f64| {
            d.groups
                .iter()
                .find(|(n, g)| n == form && g.report.phi == phi)
                .map(|(_, g)| &g.report)
        };
        // agreement within three seed spreads (at least 0.02 per bubble per strain)
        // a measure and its seed spread
        type Measure = (Option<f64>, Option<f64>);
        let same = |get: &dyn Fn(&AnalysisReport) -> Measure| {
            let mut cells = Vec::new();
            let mut agree = None;
            for phi in [1.0, 0.85] {
                if let (Some(m), Some(l)) = (by("mean-field", phi), by("local", phi)) {
                    let ((a, e), (b, _)) = (get(m), get(l));
                    cells.push(format!("φ {phi}: {} vs {}", f(a), f(b)));
                    if let (Some(a), Some(b)) = (a, b) {
                        let ok = (a - b).abs() <= 3.0 * e.unwrap_or(0.0).max(0.02);
                        agree = Some(agree.unwrap_or(true) && ok);
                    }
                }
            }
            (cells.join("; "), agree)
        };
        let (lit, lit_ok) = same(&|a| (a.rate_t1.mean, a.rate_t1.std));
        let (int, int_ok) = same(&|a| {
            let s = a.rate_events.as_ref();
            (s.and_then(|s| s.mean), s.and_then(|s| s.std))
        });
        row(
            "mean-field and local give the same S(T1) (intensive: S(events))",
            "same",
            lit,
            lit_ok,
            int,
            int_ok,
        );
        let cells = |get: &dyn Fn(&AnalysisReport) -> String| {
            [1.0, 0.95, 0.9, 0.85]
                .iter()
                .filter_map(|&p| by("mean-field", p))
                .map(|a| format!("{}: {}", a.phi, get(a)))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let grow = |get: &dyn Fn(&AnalysisReport) -> Option<f64>| match (
            by("mean-field", 0.85).and_then(get),
            by("mean-field", 1.0).and_then(get),
        ) {
            (Some(a), Some(b)) => Some(a > 1.1 * b),
            _ => None,
        };
        row(
            "events grow as φ → 0.84: energy (mean-field; ⟨ΔE/E_b⟩)",
            "grow",
            cells(&|a| f(a.mean_delta_e_over_eb)),
            grow(&|a| a.mean_delta_e_over_eb),
            "-".into(),
            None,
        );
        row(
            "events grow as φ → 0.84: size (mean-field; ⟨N/N_bub⟩, intensive: ⟨event size⟩ in bubbles)",
            "grow",
            cells(&|a| f(a.mean_n_over_nbub)),
            grow(&|a| a.mean_n_over_nbub),
            cells(&|a| f(a.mean_event_bubbles)),
            grow(&|a| a.mean_event_bubbles),
        );
    }
    if let Some(a) = rows_of(10).last() {
        row(
            "largest events at φ = 0.85, largest N",
            "N/N_bub ~ 0.75",
            format!("{} (N = {})", f(a.max_n_over_nbub), a.n_bubbles),
            a.max_n_over_nbub.map(|m| m > 0.5),
            "-".into(),
            None,
        );
    }
    r.push_str(match mode {
        Mode::Quick => "\nWith `--quick` the strains are far shorter than the paper's, so distributions are noisier and\n\
                        the large-event tails less sampled; `--paper` runs the paper's sizes and strains.\n",
        Mode::Paper => "\nAt the paper's rate 1e-3 concurrent events merge in the total energy (see `in drops`, the\n\
                        fraction of the strain inside drops): `--quasistatic` runs the same sizes at rate 1e-5.\n",
        Mode::Quasistatic => "\nAt rate 1e-5 the literal detector sees single events (`in drops` small) and the two\n\
                              measures should agree; `--paper` gives the paper's rate 1e-3 for comparison.\n",
    });
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_figure_has_valid_sweeps_in_both_modes() {
        let d = tempfile::tempdir().unwrap();
        for mode in [Mode::Quick, Mode::Paper, Mode::Quasistatic] {
            let fig8 = if mode == Mode::Quasistatic { 12 } else { 15 };
            for (fig, points) in [(1, 1), (7, 12), (8, fig8), (9, 24), (10, 9)] {
                let specs = specs(fig, mode);
                let mut n = 0;
                for s in &specs {
                    let file = d.path().join(format!("f{fig}_{}.toml", s.name));
                    std::fs::write(&file, s.toml(&d.path().join(&s.name))).unwrap();
                    n += Sweep::load(&file)
                        .unwrap_or_else(|e| panic!("fig {fig}: {e:#}"))
                        .points
                        .len();
                }
                assert_eq!(n, points, "figure {fig} {mode:?}");
            }
        }
        // the paper's strains in paper mode
        let f7 = specs(7, Mode::Paper);
        let strain = |s: &Spec| {
            s.base
                .iter()
                .find(|(k, _)| *k == "shear.strain")
                .unwrap()
                .1
                .clone()
        };
        assert_eq!(
            f7.iter().map(strain).collect::<Vec<_>>(),
            ["80.0", "80.0", "31.0", "10.0"]
        );
        let value = |s: &Spec, key: &str| {
            s.base
                .iter()
                .find(|(k, _)| *k == key)
                .map(|(_, v)| v.clone())
        };
        // the quasistatic variant: the same sizes and strains at rate 1e-5
        let qs = specs(7, Mode::Quasistatic);
        assert_eq!(
            qs.iter().map(strain).collect::<Vec<_>>(),
            f7.iter().map(strain).collect::<Vec<_>>()
        );
        assert!(qs
            .iter()
            .all(|s| value(s, "shear.rate").as_deref() == Some("1e-5")));
        // a = 1/phi where phi < 1 (the paper's wet foams), a = 1 at phi = 1
        for fig in [9, 10] {
            assert!(specs(fig, Mode::Paper)
                .iter()
                .all(|s| value(s, "analysis.proximity").as_deref() == Some("\"auto\"")));
        }
        assert!(f7.iter().all(|s| value(s, "analysis.proximity").is_none()));
    }
}
