"""Geodesic methods: accuracy against great circles on unit icospheres, and cost per source set on SMPL-X.

Accuracy: for every vertex, the distance from vertex 0 by ``"edges"`` (mesh-edge Dijkstra) and
``"exact"`` (pygeodesic MMP) divided by the great-circle distance (the polyhedral surface is slightly
inside the sphere, so exact reads just under 1). Cost: ``nearest_source_distance`` for random source
sets of 20 / 200 / 2000 vertices on the SMPL-X mannequin, exact over edges, interleaved, median of
``--repeat`` (uncached: a fresh solver per source set's cache key).

    python bench/geodesics.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    from trumans_vision.contact.geodesic import ExactGeodesic, mesh_graph, nearest_source_distance
    from trumans_vision.contact.sdf import sphere_mesh

    print("accuracy on unit icospheres (distance from vertex 0 / great circle)")
    print(f"{'vertices':>8}  {'edges mean':>10}  {'edges max':>9}  {'exact min':>9}  {'exact max':>9}")
    for sub in (2, 3, 4):
        verts, faces = sphere_mesh(subdivisions=sub)
        gc = np.arccos(np.clip(verts @ verts[0], -1, 1))
        far = gc > 1e-9
        e = nearest_source_distance(mesh_graph(faces, verts), np.array([0]))[far] / gc[far]
        x = ExactGeodesic(faces, verts).nearest_source_distance(np.array([0]))[far] / gc[far]
        print(f"{len(verts):>8}  {e.mean():>10.4f}  {e.max():>9.4f}  {x.min():>9.4f}  {x.max():>9.4f}")

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from trumans_vision.body import BodyModel

        bm = BodyModel("smplx")
    faces = bm.faces.numpy()
    verts = bm.smplx.v_template.numpy().astype(np.float64)
    graph = mesh_graph(faces, verts)
    rng = np.random.default_rng(0)
    print("\ncost per source set on the SMPL-X mannequin (10475 vertices), exact / edges, same run")
    for k in (20, 200, 2000):
        te, tx = [], []
        for _ in range(args.repeat):
            src = rng.choice(10460, k, replace=False)
            t0 = time.perf_counter()
            nearest_source_distance(graph, src)
            te.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            ExactGeodesic(faces, verts).nearest_source_distance(src)
            tx.append(time.perf_counter() - t0)
        me, mx = statistics.median(te), statistics.median(tx)
        print(f"  {k:>5} sources: edges {me * 1e3:8.1f} ms, exact {mx * 1e3:8.1f} ms, ratio {mx / me:6.1f}x")


if __name__ == "__main__":
    main()
