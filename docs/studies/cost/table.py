#!/usr/bin/env python3
"""The cost-against-rate tables of BENCHMARKS.md, from the files beside this file
(written by run.sh): CPU seconds and right-hand sides per unit strain for each size, form,
method and rate, the default method's cost over its cost at rate 1e-3, and AQS.

    python3 docs/studies/cost/table.py
"""
import csv
from pathlib import Path

HERE = Path(__file__).resolve().parent
DEFAULT = {"mean-field": "rkc", "local": "ros34pw2"}


def bench_rows():
    rows = []
    for f in sorted(HERE.glob("bench-*.md")):
        lines = [l for l in f.read_text().splitlines() if l.startswith("|")]
        header = None
        for l in lines:
            cells = [c.strip() for c in l.strip("|").split("|")]
            if cells[0] == "N" and "rate" in cells:
                header = cells
            elif header and not cells[0].startswith("---") and len(cells) == len(header):
                rows.append(dict(zip(header, cells)))
    return rows


def main() -> None:
    rows = bench_rows()
    aqs = list(csv.DictReader(open(HERE / "aqs.csv"))) if (HERE / "aqs.csv").exists() else []
    for n in sorted({int(r["N"]) for r in rows}):
        print(f"\n{n:,} bubbles (CPU s / strain, RHS / strain in brackets; x: the default "
              f"over its own cost at 1e-3):\n")
        print("| rate | mean-field rkc | mean-field ros34pw2 | x | local rkc | local ros34pw2 | x |")
        print("|---|---|---|---|---|---|---|")
        mine = [r for r in rows if int(r["N"]) == n]
        base = {}
        for rate in sorted({r["rate"] for r in mine}, key=lambda x: -float(x)):
            cells = [rate]
            for form in ["mean-field", "local"]:
                for method in ["rkc", "ros34pw2"]:
                    r = next((r for r in mine if r["rate"] == rate and r["dissipation"] == form
                              and r["method"] == method), None)
                    cells.append("—" if r is None else
                                 f"{float(r['CPU s/strain']):.3g} ({float(r['RHS/strain']):,.0f})")
                d = next((r for r in mine if r["rate"] == rate and r["dissipation"] == form
                          and r["method"] == DEFAULT[form]), None)
                if d is None:
                    cells.append("—")
                else:
                    cpu = float(d["CPU s/strain"])
                    base.setdefault(form, cpu)
                    cells.append(f"{cpu / base[form]:.1f}")
            print("| " + " | ".join(cells) + " |")
        cell = {a["dissipation"]: a for a in aqs if int(a["n_bubbles"]) == n}
        if cell:
            def show(form):
                a = cell.get(form)
                if a is None:
                    return "—", "—"
                cpu = float(a["wall_per_strain"])
                ratio = f"{cpu / base[form]:.0f}" if form in base else "—"
                return f"{cpu:.3g} ({float(a['rhs_per_strain']):,.0f}), strain {a['strain']}", ratio
            (mf, mf_x), (lo, lo_x) = show("mean-field"), show("local")
            print(f"| AQS by continuation (wall, packing included) | {mf} | | {mf_x} | | {lo} | {lo_x} |")


if __name__ == "__main__":
    main()
