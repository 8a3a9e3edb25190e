#!/usr/bin/env python3
"""One table per sweep file, from the CSV committed beside it.

    python3 docs/studies/sweep_table.py STUDY.toml [--collect]

After `foam sweep STUDY.toml && foam sweep collect --partial STUDY.toml`, `--collect` reads
every group's analysis.json (in the sweep's `dir`/analysis) and every run's summary.json
and config.toml, and writes STUDY.csv beside the sweep file: one row per group, with the
pooled statistics, their spread across seeds and the cost per seed. Without it, the table
is printed from STUDY.csv alone, so a clone without the runs reprints what the docs quote.

Columns: S(ΔE) and S(T1) are drops and T1s per bubble per unit strain (`rate_drops`,
`rate_t1`), ± the standard deviation across seeds; ⟨ΔE/E_b⟩ and ⟨N/N_bub⟩ are means over
the pooled drops; the slope is the maximum-likelihood power law of P(ΔE/E_b) on [1e-3, 1];
events are rearrangements per bubble per unit strain; the cost is wall seconds and
right-hand-side evaluations per unit of total strain (transient included) per seed, on
one core.
"""
import csv
import json
import sys
import tomllib
from pathlib import Path

COLUMNS = ["group", "runs", "completed", "drops", "s_de", "s_de_std", "s_t1", "s_t1_std",
           "e_b", "e_b_std", "mean_de_over_eb", "mean_n_over_nbub", "slope", "slope_err",
           "events", "events_std", "fraction_in_drops", "stress_xy", "stress_xy_std",
           "wall_per_strain", "rhs_per_strain"]


def collect(study: Path) -> None:
    sweep = tomllib.loads(study.read_text())
    root = Path(sweep["dir"])
    rows = []
    for analysis in sorted((root / "analysis").glob("*/analysis.json")):
        group = analysis.parent.name
        a = json.loads(analysis.read_text())
        costs, completed = [], 0
        for run in sorted((root / group).glob("seed=*")):
            s = json.loads((run / "summary.json").read_text())
            shear = tomllib.loads((run / "config.toml").read_text())["shear"]
            completed += s["status"] == "completed"
            strain = s["strain_measured"] + shear["transient"]
            if s["status"] == "completed":
                costs.append((s["wall_seconds"] / strain, s["rhs_evaluations"] / strain))
        stat = lambda key: (a[key]["mean"], a[key]["std"])
        rows.append({
            "group": group, "runs": len(a["runs"]), "completed": completed,
            "drops": a["drops_counted"],
            **dict(zip(["s_de", "s_de_std"], stat("rate_drops"))),
            **dict(zip(["s_t1", "s_t1_std"], stat("rate_t1"))),
            **dict(zip(["e_b", "e_b_std"], stat("e_b"))),
            "mean_de_over_eb": a["mean_delta_e_over_eb"],
            "mean_n_over_nbub": a["mean_n_over_nbub"],
            "slope": a["slope_mle"]["slope"], "slope_err": a["slope_mle"]["slope_err"],
            **dict(zip(["events", "events_std"], stat("rate_events"))),
            "fraction_in_drops": a["fraction_in_drops"]["mean"],
            **dict(zip(["stress_xy", "stress_xy_std"], stat("stress_xy"))),
            "wall_per_strain": sum(c[0] for c in costs) / max(len(costs), 1),
            "rhs_per_strain": sum(c[1] for c in costs) / max(len(costs), 1),
        })
    with open(study.with_suffix(".csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(rows)


def table(study: Path) -> None:
    rows = list(csv.DictReader(open(study.with_suffix(".csv"))))
    print("| group | runs | drops | S(ΔE) | S(T1) | E_b | ⟨ΔE/E_b⟩ | ⟨N/N_bub⟩ | slope (MLE) |"
          " events / bubble / strain | fraction in drops | σ_xy | s / strain / seed | RHS / strain / seed |")
    print("|" + "---|" * 14)
    for r in rows:
        f = {k: float(v) if v != "" else float("nan") for k, v in r.items() if k != "group"}
        runs = f"{int(f['completed'])}" if f["completed"] == f["runs"] else \
            f"{int(f['completed'])} of {int(f['runs'])}"
        print(f"| {r['group']} | {runs} | {int(f['drops']):,} "
              f"| {f['s_de']:.3f} ± {f['s_de_std']:.3f} | {f['s_t1']:.3f} ± {f['s_t1_std']:.3f} "
              f"| {f['e_b']:.5f} ± {f['e_b_std']:.5f} | {f['mean_de_over_eb']:.2f} "
              f"| {f['mean_n_over_nbub']:.3f} | {f['slope']:.2f} ± {f['slope_err']:.2f} "
              f"| {f['events']:.3f} ± {f['events_std']:.3f} | {f['fraction_in_drops']:.3f} "
              f"| {f['stress_xy']:.5f} ± {f['stress_xy_std']:.5f} "
              f"| {f['wall_per_strain']:.3g} | {f['rhs_per_strain']:,.0f} |")


def main() -> None:
    study = Path(sys.argv[1]).resolve()
    if "--collect" in sys.argv[2:]:
        collect(study)
    table(study)


if __name__ == "__main__":
    main()
