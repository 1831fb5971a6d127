"""Embree 4 (embreex) on the rays dumped by `ray_dump`: occluded + intersect, 1 and N threads.

Usage: python embree_side.py DUMP_DIR [THREADS]
Rays are split into THREADS contiguous parts traced by Python threads (embreex's run() loops
over rtcIntersect1/rtcOccluded1). Prints Mrays/s (best of 3) and agreement with our answers.
"""
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from embreex import rtcore_scene, mesh_construction

d = sys.argv[1]
threads = int(sys.argv[2]) if len(sys.argv) > 2 else 2


def load(case, name, dtype, width):
    a = np.fromfile(f"{d}/{case}_{name}", dtype=dtype)
    return a.reshape(-1, width) if width > 1 else a


def best_of(reps, f):
    best = float("inf")
    out = None
    for _ in range(reps):
        t = time.perf_counter()
        out = f()
        best = min(best, time.perf_counter() - t)
    return best, out


for case in ["ico", "cornell"]:
    tris = load(case, "tris.f32", np.float32, 9).reshape(-1, 3, 3)
    org = load(case, "org.f32", np.float32, 3)
    dirs = load(case, "dir.f32", np.float32, 3)
    tmax = load(case, "tmax.f32", np.float32, 1).copy()
    ours_occ = load(case, "occ.u8", np.uint8, 1).astype(bool)
    ours_hit = load(case, "hit.u32", np.uint32, 1)
    t0 = time.perf_counter()
    scene = rtcore_scene.EmbreeScene()
    mesh_construction.TriangleMesh(scene, tris)
    if case == "cornell":
        # No id filter in embreex: trim the segment ends off the endpoints' surfaces instead.
        eps = np.float32(1e-4)
        org = org + dirs * eps
        tmax = tmax - 2 * eps
    n = len(org)
    parts = np.array_split(np.arange(n), threads)

    def run(query):
        def one(idx):
            return scene.run(org[idx], dirs[idx], dists=tmax[idx], query=query)

        if threads == 1:
            return np.asarray(one(parts[0]))
        with ThreadPoolExecutor(threads) as ex:
            return np.concatenate([np.asarray(r) for r in ex.map(one, parts)])

    run("OCCLUDED")  # commit / warm up
    build = time.perf_counter() - t0
    t_occ, occ = best_of(3, lambda: run("OCCLUDED"))
    t_hit, hit = best_of(3, lambda: run("INTERSECT"))
    occ = occ != -1 if occ.dtype != bool else occ
    hit = np.where(hit < 0, np.uint32(0xFFFFFFFF), hit.astype(np.int64)).astype(np.uint32)
    occ_agree = np.mean(occ == ours_occ)
    hit_agree = np.mean(hit == ours_hit) if case == "ico" else float("nan")
    print(
        f"embree {case}: {len(tris)} tris, {n} rays, {threads} threads, build+commit {build*1e3:.1f} ms, "
        f"occluded {n/t_occ/1e6:.2f} Mrays/s, closest {n/t_hit/1e6:.2f} Mrays/s, "
        f"occluded fraction {occ.mean():.4f}, agreement occluded {occ_agree:.5f} closest {hit_agree:.5f}"
    )
