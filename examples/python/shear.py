"""Shear the default foam from Python and plot what the paper plots: E(t) with its energy
drops marked, P(dE/E_b) pooled over three seeds (log-binned density), a snapshot of the
largest event (the CLI's renderer, called in-process), and a flow curve.

    pip install ./python matplotlib
    python examples/python/shear.py      # writes example-python/*.png (about a minute)
"""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy

import foam

OUT = Path("example-python")
BASE = {"shear": {"rate": 1e-3, "strain": 5.0, "transient": 1.0}}


def energy_with_drops(result) -> None:
    ts, drops = result.timeseries, result.drops
    n = result.summary["n_bubbles"]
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
    fig.savefig(OUT / "energy.png", dpi=150)


def drop_distribution(runs) -> None:
    pooled = numpy.concatenate(
        [r.drops.loc[r.drops["counted"], "delta_e_over_eb"].to_numpy() for r in runs]
    )
    edges = numpy.logspace(numpy.log10(pooled.min()), numpy.log10(pooled.max()), 15)
    hist, _ = numpy.histogram(pooled, bins=edges, density=True)
    centres = numpy.sqrt(edges[1:] * edges[:-1])
    keep = hist > 0
    fig, ax = plt.subplots(figsize=(4.5, 3.5))
    ax.loglog(centres[keep], hist[keep], "o-", ms=4)
    ax.set_xlabel("dE / E_b")
    ax.set_ylabel("P(dE / E_b)")
    ax.set_title(f"{len(pooled)} counted drops, 3 seeds")
    fig.tight_layout()
    fig.savefig(OUT / "drops.png", dpi=150)


def flow_curve() -> None:
    curve = foam.rheology.flow_curve(
        OUT / "flow-curve", phi=0.9, rates=[1e-3, 3e-3, 1e-2, 3e-2, 1e-1],
        n_bubbles=64, strain=2.0, seeds=2,
    )
    t = curve["table"]
    fig, ax = plt.subplots(figsize=(4.5, 3.5))
    ax.errorbar(t["rate"], t["stress_xy_mean"], yerr=t["stress_xy_sem"], fmt="o")
    rates = numpy.logspace(-3, -1, 50)
    fit = curve["fit"]
    ax.plot(rates, fit["yield_stress"] + fit["consistency"] * rates ** fit["exponent"], "-",
            label=f"Herschel–Bulkley, n = {fit['exponent']:.2f}")
    ax.set_xscale("log")
    ax.set_xlabel("shear rate (1/tau_d)")
    ax.set_ylabel("stress_xy (F0/<R>)")
    ax.set_title("flow curve, phi = 0.9, 64 bubbles, 2 seeds")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(OUT / "flow_curve.png", dpi=150)


def main() -> None:
    OUT.mkdir(exist_ok=True)
    runs = [
        foam.run(foam.config(BASE, system={"seed": seed}), out=OUT / f"seed{seed}", force=True)
        for seed in (1, 2, 3)
    ]
    for r in runs:
        print(r)
    energy_with_drops(runs[0])
    drop_distribution(runs)
    # the largest counted drop of seed 1, drawn by `foam render` (start, end and the
    # bubbles that changed neighbours)
    foam.cli("render", OUT / "seed1", "--drop", "largest", "--out", OUT)
    flow_curve()
    print("figures in", OUT.resolve())


if __name__ == "__main__":
    main()
