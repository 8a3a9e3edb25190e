#!/usr/bin/env python3
"""The quasistatic-limit table of docs/VALIDATION.md, from the CSVs beside this file.

    python3 docs/studies/quasistatic/table.py [SIZE]

SIZE is 144 (default) or 900: rates-SIZE.csv and aqs-SIZE.csv (written by
`docs/studies/sweep_table.py ... --collect`, see each sweep file). Each form's rows run
from the fastest rate down to AQS (rate 0), so each statistic reads as a column
approaching its zero-rate value.
"""
import csv
import re
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def groups(path: Path):
    """{group fields as a dict: row} of one sweep CSV."""
    out = []
    for r in csv.DictReader(open(path)):
        fields = dict(re.findall(r"([a-z_]+)=([^_]+)(?:_|$)", r["group"]))
        out.append((fields, r))
    return out


def main() -> None:
    size = sys.argv[1] if len(sys.argv) > 1 else "144"
    rows = []
    for fields, r in groups(HERE / f"rates-{size}.csv"):
        rows.append((fields["dissipation"], float(fields["rate"]), f"rate {float(fields['rate']):g}", r))
    aqs = HERE / f"aqs-{size}.csv"
    if aqs.exists():
        for fields, r in groups(aqs):
            step = fields.get("aqs_step", "0.0001")
            rows.append((fields["dissipation"], 0.0, f"AQS, step {float(step):g}", r))
    rows.sort(key=lambda x: (x[0], -x[1], x[2]))
    print("| form | rate | drops | S(ΔE) | S(T1) | E_b | ⟨ΔE/E_b⟩ | ⟨N/N_bub⟩ | slope (MLE) |"
          " events / bubble / strain | fraction in drops | σ_xy | RHS / strain / seed |")
    print("|" + "---|" * 13)
    for form, _, label, r in rows:
        f = {k: float(v) for k, v in r.items() if k != "group"}
        print(f"| {form} | {label} | {int(f['drops']):,} "
              f"| {f['s_de']:.3f} ± {f['s_de_std']:.3f} | {f['s_t1']:.3f} ± {f['s_t1_std']:.3f} "
              f"| {f['e_b']:.5f} ± {f['e_b_std']:.5f} | {f['mean_de_over_eb']:.2f} "
              f"| {f['mean_n_over_nbub']:.3f} | {f['slope']:.2f} ± {f['slope_err']:.2f} "
              f"| {f['events']:.3f} ± {f['events_std']:.3f} | {f['fraction_in_drops']:.3f} "
              f"| {f['stress_xy']:.5f} ± {f['stress_xy_std']:.5f} | {f['rhs_per_strain']:,.0f} |")


if __name__ == "__main__":
    main()
