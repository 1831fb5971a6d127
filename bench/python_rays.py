"""1M-ray occlusion batch from numpy, against the Rust bench on the same rays.

Reads the `ico` workload that `examples/ray_dump.rs` writes (icosphere level 6, 81,920
triangles, 1M random rays, float32), builds the scene from the triangles with
`Scene.from_arrays`, checks that `scene.occluded` gives the Rust answers ray for ray, and prints
the best of 7 timed batches (the BVH is built before timing, as in the Rust bench).

Run through bench/python_rays.sh (BENCHMARKS.md, "Python").
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

import radiosity as rs


def main() -> None:
    d = Path(sys.argv[1] if len(sys.argv) > 1 else "target/rays-py")
    tris = np.fromfile(d / "ico_tris.f32", dtype=np.float32).reshape(-1, 3)
    org = np.fromfile(d / "ico_org.f32", dtype=np.float32).reshape(-1, 3)
    dirs = np.fromfile(d / "ico_dir.f32", dtype=np.float32).reshape(-1, 3)
    tmax = np.fromfile(d / "ico_tmax.f32", dtype=np.float32)
    want = np.fromfile(d / "ico_occ.u8", dtype=np.uint8).astype(bool)
    faces = np.arange(len(tris)).reshape(-1, 3)
    scene = rs.Scene.from_arrays(tris, faces)
    got = scene.occluded(org, dirs, tmax)  # builds the BVH
    mismatches = int(np.count_nonzero(got != want))
    best = float("inf")
    for _ in range(7):
        t = time.perf_counter()
        scene.occluded(org, dirs, tmax)
        best = min(best, time.perf_counter() - t)
    n = len(org)
    print(
        f"python ico: {len(faces)} tris, {n} rays, occluded {n / best / 1e6:.2f} Mrays/s "
        f"({best * 1e3:.1f} ms), mismatches vs Rust {mismatches}"
    )
    f64 = (org.astype(np.float64), dirs.astype(np.float64), tmax.astype(np.float64))
    best64 = float("inf")
    for _ in range(7):
        t = time.perf_counter()
        scene.occluded(*f64)
        best64 = min(best64, time.perf_counter() - t)
    print(f"python ico (float64 input): occluded {n / best64 / 1e6:.2f} Mrays/s ({best64 * 1e3:.1f} ms)")


if __name__ == "__main__":
    main()
