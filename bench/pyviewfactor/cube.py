#!/usr/bin/env python3
"""Side by side: the exact unoccluded view-factor matrix of a closed unit cube meshed n x n per
face (inward normals), pyviewfactor 1.1 vs `radiosity view-factors`.

Both get the same 6 n^2 quads in the same order (written as one OBJ face each, so radiosity's
element i is pyviewfactor's cell i). Prints wall time, worst row-sum error and the largest
difference between the two matrices. Usage: python3 bench/pyviewfactor/cube.py [n] [radiosity-bin]
"""
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
import pyvista as pv
import pyviewfactor as pvf


def cube_quads(n):
    """6 n^2 quads of the unit cube, counter-clockwise seen from inside."""
    quads = []
    g = np.linspace(0.0, 1.0, n + 1)
    # (origin, u axis, v axis) with u x v pointing inwards.
    faces = [
        ((0, 0, 0), (0, 0, 1), (1, 0, 0)),  # y = 0, normal +y
        ((0, 1, 0), (1, 0, 0), (0, 0, 1)),  # y = 1, normal -y
        ((0, 0, 0), (0, 1, 0), (0, 0, 1)),  # x = 0, normal +x
        ((1, 0, 0), (0, 0, 1), (0, 1, 0)),  # x = 1, normal -x
        ((0, 0, 0), (1, 0, 0), (0, 1, 0)),  # z = 0, normal +z
        ((0, 0, 1), (0, 1, 0), (1, 0, 0)),  # z = 1, normal -z
    ]
    for o, u, v in faces:
        o, u, v = map(np.array, (o, u, v))
        for j in range(n):
            for i in range(n):
                p = lambda a, b: o + g[a] * u + g[b] * v
                quads.append([p(i, j), p(i + 1, j), p(i + 1, j + 1), p(i, j + 1)])
    return np.array(quads, dtype=float)


def main():
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 20
    exe = sys.argv[2] if len(sys.argv) > 2 else "target/release/radiosity"
    quads = cube_quads(n)
    m = len(quads)
    threads = os.environ.get("NUMBA_NUM_THREADS", "default")
    print(f"closed unit cube, {n}x{n} per face: {m} elements, {m * m} pairs")

    with tempfile.TemporaryDirectory() as tmp:
        obj = os.path.join(tmp, "cube.obj")
        with open(obj, "w") as f:
            f.write("o cube\n")
            for q in quads:
                for v in q:
                    f.write(f"v {v[0]:.17g} {v[1]:.17g} {v[2]:.17g}\n")
            for k in range(m):
                f.write(f"f {4*k+1} {4*k+2} {4*k+3} {4*k+4}\n")
        out = os.path.join(tmp, "f.npy")
        t0 = time.perf_counter()
        subprocess.run([exe, "view-factors", obj, "--group-by", "element", "--no-occlusion",
                        "--quiet", "-o", out], check=True)
        t_rad = time.perf_counter() - t0
        f_rad = np.load(out)

    points = quads.reshape(-1, 3)
    cells = np.hstack([np.full((m, 1), 4), np.arange(4 * m).reshape(m, 4)]).ravel()
    mesh = pv.PolyData(points, cells)
    # Warm up numba's JIT on a tiny mesh so compilation is not timed.
    small = cube_quads(2)
    sc = np.hstack([np.full((24, 1), 4), np.arange(96).reshape(24, 4)]).ravel()
    pvf.compute_viewfactor_matrix(pv.PolyData(small.reshape(-1, 3), sc), skip_obstruction=True)
    t0 = time.perf_counter()
    f_pvf = pvf.compute_viewfactor_matrix(mesh, skip_obstruction=True)
    t_pvf = time.perf_counter() - t0
    f_pvf = np.asarray(f_pvf).T  # pyviewfactor stores F[i, j] = F(j -> i)

    rows_rad = np.abs(f_rad.sum(axis=1) - 1.0)
    rows_pvf = np.abs(f_pvf.sum(axis=1) - 1.0)
    diff = np.abs(f_rad - f_pvf)
    result = {
        "elements": m,
        "numba_threads": threads,
        "radiosity_seconds": t_rad,
        "pyviewfactor_seconds": t_pvf,
        "speedup": t_pvf / t_rad,
        "radiosity_worst_row_sum_error": float(rows_rad.max()),
        "pyviewfactor_worst_row_sum_error": float(rows_pvf.max()),
        "max_abs_difference": float(diff.max()),
    }
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
