"""Shear the default foam from Python and plot what the paper plots: E(t) with its energy
drops marked, and P(dE/E_b) pooled over three seeds (log-binned density).

    pip install ./python matplotlib
    python examples/python/shear.py            # writes shear_energy.png, shear_drops.png
"""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy

import foam

BASE = {"shear": {"rate": 1e-3, "strain": 5.0, "transient": 1.0}}


def main() -> None:
    runs = [foam.run(foam.config(BASE, system={"seed": seed})) for seed in (1, 2, 3)]
    first = runs[0]
    ts, drops = first.timeseries, first.drops
    n = first.summary["n_bubbles"]

    fig, ax = plt.subplots(figsize=(7, 3.2))
    ax.plot(ts["strain"], ts["energy"] / n, lw=0.8, color="k")
    counted = drops[drops["counted"]]
    for _, d in counted.iterrows():
        ax.axvspan(d["start_strain"], d["end_strain"], color="tab:red", alpha=0.25, lw=0)
    ax.axvline(BASE["shear"]["transient"], ls=":", c="grey")
    ax.set_xlabel("strain")
    ax.set_ylabel("E / N_bub  (F0 <R>)")
    ax.set_title(f"seed 1: {len(counted)} counted drops (red), transient left of the dotted line")
    fig.tight_layout()
    fig.savefig("shear_energy.png", dpi=150)

    pooled = numpy.concatenate(
        [r.drops.loc[r.drops["counted"], "delta_e_over_eb"].to_numpy() for r in runs]
    )
    edges = numpy.logspace(numpy.log10(pooled.min()), numpy.log10(pooled.max()), 15)
    hist, _ = numpy.histogram(pooled, bins=edges, density=True)
    centres = numpy.sqrt(edges[1:] * edges[:-1])
    fig, ax = plt.subplots(figsize=(4.5, 3.5))
    keep = hist > 0
    ax.loglog(centres[keep], hist[keep], "o-", ms=4)
    ax.set_xlabel("dE / E_b")
    ax.set_ylabel("P(dE / E_b)")
    ax.set_title(f"{len(pooled)} drops, 3 seeds")
    fig.tight_layout()
    fig.savefig("shear_drops.png", dpi=150)
    for r in runs:
        print(r)


if __name__ == "__main__":
    main()
