#!/usr/bin/env python3
"""The AQS-method table of docs/VALIDATION.md and BENCHMARKS.md, from the CSVs beside this file.

    python3 docs/studies/aqs_method/table.py FORM [SWEEP_DIR]

FORM is mean-field or local (the sweep file FORM.toml). With SWEEP_DIR (its `dir`, after
`foam sweep` and `foam sweep collect`), first copies its analysis/sweep.csv here as
sweep-FORM.csv and writes runs-FORM.csv from every run's summary.json.
"""
import csv
import json
import shutil
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
RUN_KEYS = ["wall_seconds", "rhs_evaluations", "drops_total", "t1_total", "e_b",
            "rate_events", "stress_xy_mean", "strain_measured", "status"]


def collect(form: str, sweep_dir: Path) -> None:
    shutil.copy(sweep_dir / "analysis" / "sweep.csv", HERE / f"sweep-{form}.csv")
    rows = []
    for summary in sorted(sweep_dir.glob("aqs_method=*/seed=*/summary.json")):
        s = json.loads(summary.read_text())
        method = summary.parent.parent.name.split("=", 1)[1]
        seed = summary.parent.name.split("=", 1)[1]
        rows.append({"method": method, "seed": seed, **{k: s[k] for k in RUN_KEYS}})
    with open(HERE / f"runs-{form}.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["method", "seed", *RUN_KEYS])
        w.writeheader()
        w.writerows(rows)


def main() -> None:
    form = sys.argv[1]
    if len(sys.argv) > 2:
        collect(form, Path(sys.argv[2]))
    sweep = csv.DictReader(open(HERE / f"sweep-{form}.csv"))
    groups = {r["group"].split("=", 1)[1]: r for r in sweep}
    runs = list(csv.DictReader(open(HERE / f"runs-{form}.csv")))
    print("| aqs_method | drops | ⟨ΔE/E_b⟩ | slope (MLE) | T1s | rate T1 | E_b | stress_xy |"
          " events / bubble / strain | wall s / strain / seed (one core) | RHS / strain / seed |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for method in ["dynamics", "continuation"]:
        g = groups[method]
        every = [r for r in runs if r["method"] == method]
        mine = [r for r in every if r["status"] == "completed"]
        failed = len(every) - len(mine)
        per = lambda key: sum(float(r[key]) / float(r["strain_measured"]) for r in mine) / len(mine)
        events = [float(r["rate_events"]) for r in mine]
        name = f"{method} ({failed} of {len(every)} failed)" if failed else method
        print(f"| {name} | {g['drops_counted']} | {float(g['mean_delta_e_over_eb']):.2f} "
              f"| {float(g['slope']):.2f} ± {float(g['slope_err']):.2f} | {g['t1_counted']} "
              f"| {float(g['rate_t1']):.3f} ± {float(g['rate_t1_std']):.3f} "
              f"| {float(g['e_b']):.5f} ± {float(g['e_b_std']):.5f} "
              f"| {float(g['stress_xy']):.5f} ± {float(g['stress_xy_std']):.5f} "
              f"| {sum(events) / len(events):.3f} | {per('wall_seconds'):.1f} "
              f"| {per('rhs_evaluations'):,.0f} |")


if __name__ == "__main__":
    main()
