#!/usr/bin/env python3
"""A trajectory between plates, as freud sees it (tests/gsd_python.rs).

    python3 check_freud.py TRAJECTORY.gsd

For every frame: freud's periodic neighbour query finds the overlapping pairs
(d < R_i + R_j), as many as the run's `foam/contacts` (float32 positions may move a
contact that is within round-off of touching: at most 2 of them), and no pair whose
minimum image crosses the plates (a y-separation through the periodic seam). The box is
taller than the plate gap `foam/plate_gap`. Exit status 0 when all hold.
"""
import sys

import freud
import gsd.hoomd
import numpy


def main() -> None:
    with gsd.hoomd.open(sys.argv[1], "r") as traj:
        assert len(traj) >= 2, len(traj)
        for k, f in enumerate(traj):
            box = freud.box.Box.from_box(f.configuration.box, dimensions=2)
            gap = f.log["foam/plate_gap"][0]
            assert box.Ly > gap, (k, box.Ly, gap)
            pos = f.particles.position.astype(numpy.float64)
            radii = 0.5 * f.particles.diameter.astype(numpy.float64)
            query = freud.locality.AABBQuery(box, pos)
            pairs = query.query(pos, {"r_max": 2.0 * radii.max(), "exclude_ii": True})
            nlist = pairs.toNeighborList()
            i, j = nlist.query_point_indices, nlist.point_indices
            keep = i < j
            i, j, d = i[keep], j[keep], nlist.distances[keep]
            raw_dy = numpy.abs(pos[i, 1] - pos[j, 1])
            assert (raw_dy < 0.5 * box.Ly).all(), f"frame {k}: a pair across the plates"
            contacts = int((d < radii[i] + radii[j]).sum())
            expected = int(f.log["foam/contacts"][0])
            assert abs(contacts - expected) <= 2, (k, contacts, expected)
        print("ok", len(traj), "frames")


if __name__ == "__main__":
    main()
