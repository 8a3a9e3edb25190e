#!/usr/bin/env python3
"""A trajectory between plates, as OVITO sees it (tests/gsd_python.rs).

    python3 check_ovito.py TRAJECTORY.gsd

OVITO reads a GSD box as periodic in every direction. For every frame: its cell is taller
than the plate gap `foam/plate_gap` (the box is padded beyond the plates by more than any
interaction range), its cutoff neighbour finder at the largest contact distance
`2 R_max` finds the overlapping pairs (as many as the run's `foam/contacts`, within 2 for
float32 round-off) and no pair whose minimum image crosses the plates. Exit status 0 when
all hold.
"""
import sys

import numpy
from ovito.data import CutoffNeighborFinder
from ovito.io import import_file


def main() -> None:
    pipeline = import_file(sys.argv[1])
    frames = pipeline.source.num_frames
    assert frames >= 2, frames
    for k in range(frames):
        data = pipeline.compute(k)
        cell = data.cell
        ly = float(cell[1, 1])
        gap = float(data.attributes["foam/plate_gap"])
        assert ly > gap, (k, ly, gap)
        pos = numpy.asarray(data.particles.positions, dtype=numpy.float64)
        radii = numpy.asarray(data.particles["Radius"], dtype=numpy.float64)
        finder = CutoffNeighborFinder(2.0 * radii.max(), data)
        pairs = finder.find_all()
        i, j = pairs[0][:, 0], pairs[0][:, 1]
        delta = pairs[1]
        keep = i < j
        i, j, delta = i[keep], j[keep], delta[keep]
        raw_dy = numpy.abs(pos[i, 1] - pos[j, 1])
        assert (raw_dy < 0.5 * ly).all(), f"frame {k}: a pair across the plates"
        d = numpy.hypot(delta[:, 0], delta[:, 1])
        contacts = int((d < radii[i] + radii[j]).sum())
        expected = int(data.attributes["foam/contacts"])
        assert abs(contacts - expected) <= 2, (k, contacts, expected)
    print("ok", frames, "frames")


if __name__ == "__main__":
    main()
