#!/usr/bin/env python3
"""Lees–Edwards against the plates (docs/VALIDATION.md): per geometry and size, the mean
and seed spread of the stress, E_b, the rate of T1s and of events per bubble per strain,
and, between plates, the event rate in the middle half of the box (L_y/4 < y < 3 L_y/4),
away from the plates. Usage: compare.py SWEEP_DIR"""

import glob
import json
import os
import sys

import numpy as np
import pandas as pd

rows = []
for run in sorted(glob.glob(os.path.join(sys.argv[1], "*", "seed=*"))):
    s = json.load(open(os.path.join(run, "summary.json")))
    ev = pd.read_csv(os.path.join(run, "events.csv"))
    ev = ev[ev["counted"]]
    ly, n, strain = s["ly"], s["n_bubbles"], s["strain_measured"]
    # the middle half holds half of the bubbles of a homogeneous foam
    mid = ev[(ev["y"] > ly / 4) & (ev["y"] < 3 * ly / 4)]
    rows.append(
        dict(
            boundary=s["boundary"],
            n=n,
            stress=s["stress_xy_mean"],
            pressure=s["pressure_mean"],
            e_b=s["e_b"],
            rate_t1=s["rate_t1"],
            rate_events=s["rate_events"],
            rate_events_middle=len(mid) / (0.5 * n * strain),
            mean_event_size=ev["n_bubbles"].mean(),
        )
    )
df = pd.DataFrame(rows)
cols = [c for c in df.columns if c not in ("boundary", "n")]
g = df.groupby(["n", "boundary"])[cols]
mean, std = g.mean(), g.std()
out = mean.copy().astype(object)
for c in cols:
    out[c] = [f"{m:.4g} ± {e:.2g}" for m, e in zip(mean[c], std[c])]
print(out.to_markdown())
