#!/usr/bin/env python3
"""Where AQS by continuation spends its work: per unit of measured strain, the recorded
steps that needed the model's dynamics (relax_time > 0 in aqs.csv) against the drops and
events the detectors count, and the share of right-hand sides those steps took.

    python3 docs/studies/quasistatic/aqs_work.py [RUNS_DIR]

With RUNS_DIR (the `dir` of aqs-144.toml, after the sweep), writes aqs_work.csv here;
without, prints the table from aqs_work.csv.
"""
import csv
import json
import sys
import tomllib
from pathlib import Path

HERE = Path(__file__).resolve().parent
OUT = HERE / "aqs_work.csv"
COLUMNS = ["group", "seed", "strain", "steps", "dynamics_steps", "drops", "events",
           "rhs", "rhs_in_dynamics_steps"]


def collect(root: Path) -> None:
    rows = []
    for run in sorted(root.glob("*/seed=*")):
        shear = tomllib.loads((run / "config.toml").read_text())["shear"]
        s = json.loads((run / "summary.json").read_text())
        measured = [r for r in csv.DictReader(open(run / "aqs.csv"))
                    if float(r["strain"]) > shear["transient"]]
        dyn = [r for r in measured if float(r["relax_time"]) > 0]
        rows.append({
            "group": run.parent.name, "seed": run.name.split("=")[1],
            "strain": s["strain_measured"], "steps": len(measured), "dynamics_steps": len(dyn),
            "drops": s["drops_counted"], "events": s["events_counted"],
            "rhs": sum(int(r["rhs_evaluations"]) for r in measured),
            "rhs_in_dynamics_steps": sum(int(r["rhs_evaluations"]) for r in dyn),
        })
    with open(OUT, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(rows)


def main() -> None:
    if len(sys.argv) > 1:
        collect(Path(sys.argv[1]))
    rows = list(csv.DictReader(open(OUT)))
    print("| group | recorded steps / strain | steps relaxed by the dynamics / strain |"
          " drops / strain | events / strain | share of RHS in those steps |")
    print("|---|---|---|---|---|---|")
    for g in sorted({r["group"] for r in rows}):
        mine = [r for r in rows if r["group"] == g]
        strain = sum(float(r["strain"]) for r in mine)
        per = lambda k: sum(float(r[k]) for r in mine) / strain
        share = sum(float(r["rhs_in_dynamics_steps"]) for r in mine) / sum(float(r["rhs"]) for r in mine)
        print(f"| {g} | {per('steps'):,.0f} | {per('dynamics_steps'):,.0f} | {per('drops'):.0f} "
              f"| {per('events'):.0f} | {share:.0%} |")


if __name__ == "__main__":
    main()
