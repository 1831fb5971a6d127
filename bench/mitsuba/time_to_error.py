#!/usr/bin/env python3
"""Time-to-error of Mitsuba 3 on the Cornell box (128x128, box filter, path tracer).

Renders the Cornell camera at spp = 1, 2, 4, ... with fresh seeds (not the reference's), times
each render (wall clock and process CPU time, render + readback to numpy, scene already loaded,
kernel compiled by a warm-up render), and computes the relative RMSE against the reference
image written by reference.py (cornell_128.npy):

    a = clip(test, 0, 1), b = clip(ref, 0, 1)            (radiance clamped at 1)
    rel_rmse = sqrt(mean((a - b)^2)) / mean(b)   (means over all H*W*3 values)

The reference has noise of its own (its estimate is in cornell_128.json); rel_rmse_corrected =
sqrt(max(rel_rmse^2 - ref_rel_rmse^2, 0)) removes it to first order. The time to reach 2% is
reported from the first measured spp that reaches it, and from log-log interpolation between the
two bracketing spp.  Writes time_to_error.json into --out.
"""
import argparse
import json
import math
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402
from reference import pick_variant  # noqa: E402


def crossing(points, key, target):
    """Log-log interpolation of spp and seconds where points[key] crosses target."""
    for p, q in zip(points, points[1:]):
        if p[key] > target >= q[key]:
            f = (math.log(target) - math.log(p[key])) / (math.log(q[key]) - math.log(p[key]))
            spp = math.exp(math.log(p["spp"]) + f * (math.log(q["spp"]) - math.log(p["spp"])))
            out = {"spp": spp}
            for k in ("seconds", "cpu_seconds"):
                out[k] = math.exp(math.log(p[k]) + f * (math.log(q[k]) - math.log(p[k])))
            return out
    return None


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scene_pos", nargs="?")
    ap.add_argument("--scene", default=common.DEFAULT_SCENE)
    ap.add_argument("--out", default=common.DEFAULT_OUT)
    ap.add_argument("--ref", default=None, help="reference .npy (default OUT/cornell_128.npy)")
    ap.add_argument("--variant", default="auto", help="auto: llvm_ad_rgb, else scalar_rgb")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--max-spp", type=int, default=4096)
    ap.add_argument("--target", type=float, default=0.02)
    ap.add_argument("--repeats", type=int, default=3, help="renders per spp (median time)")
    ap.add_argument("--repeat-max-spp", type=int, default=256,
                    help="above this spp, one render per spp")
    ap.add_argument("--chunk", type=int, default=1024, help="max spp per mi.render call")
    ap.add_argument("--seed", type=int, default=10_000_000)
    args = ap.parse_args()
    if args.scene_pos:
        args.scene = args.scene_pos
    ref_path = args.ref or os.path.join(args.out, "cornell_128.npy")
    ref = np.load(ref_path).astype(np.float64)
    ref_meta_path = os.path.splitext(ref_path)[0] + ".json"
    ref_meta = json.load(open(ref_meta_path)) if os.path.exists(ref_meta_path) else {}
    ref_noise = float(ref_meta.get("ref_rel_rmse_estimate_clamped", 0.0))

    import mitsuba as mi
    variant = pick_variant(mi, args.variant)
    mi.set_log_level(mi.LogLevel.Warn)
    threads = common.set_threads(args.threads)
    print("mitsuba %s variant %s, drjit threads %d" % (mi.__version__, variant, threads),
          flush=True)
    objs = common.load_cornell(args.scene, os.path.join(args.out, "meshes"))
    t = time.perf_counter()
    scene = mi.load_dict(common.scene_dict(mi, objs, meters=False, camera=True,
                                           res=ref.shape[0]))
    load_s = time.perf_counter() - t

    def render(spp, seed):
        t, c = time.perf_counter(), time.process_time()
        acc, left, k = None, spp, 0
        while left > 0:
            n = min(left, args.chunk)
            a = common.to_numpy_rgb(mi.render(scene, spp=n, seed=seed + k)).astype(np.float64)
            acc = a * n if acc is None else acc + a * n
            left -= n
            k += 1
        return acc / spp, time.perf_counter() - t, time.process_time() - c

    # Warm-up: the first render in a process traces and compiles (or loads from the drjit
    # kernel cache) the kernel; its time is reported apart.
    _, warm_s, warm_c = render(1, args.seed - 1)
    print("warm-up render (1 spp): %.2fs wall, %.2fs cpu" % (warm_s, warm_c), flush=True)

    points, seed = [], args.seed
    spp = 1
    while spp <= args.max_spp:
        errs, walls, cpus = [], [], []
        for r in range(args.repeats if spp <= args.repeat_max_spp else 1):
            img, w, c = render(spp, seed)
            seed += 1000
            errs.append(common.rel_rmse(img, ref))
            walls.append(w)
            cpus.append(c)
        e = float(np.mean(errs))
        p = {"spp": spp, "rel_rmse": e, "rel_rmse_runs": errs,
             "rel_rmse_corrected": math.sqrt(max(e * e - ref_noise * ref_noise, 0.0)),
             "seconds": float(np.median(walls)), "seconds_runs": walls,
             "cpu_seconds": float(np.median(cpus)), "cpu_seconds_runs": cpus}
        points.append(p)
        print("spp %5d  rel RMSE %.4f%% (corrected %.4f%%)  %.3fs wall  %.3fs cpu" % (
            spp, 100 * e, 100 * p["rel_rmse_corrected"], p["seconds"], p["cpu_seconds"]),
            flush=True)
        reached = e <= args.target and p["rel_rmse_corrected"] <= args.target
        if reached and len(points) > 1:
            break  # the first point past the target brackets it for the interpolation
        spp *= 2

    def first_reaching(key):
        for p in points:
            if p[key] <= args.target:
                return {"spp": p["spp"], "seconds": p["seconds"], "cpu_seconds": p["cpu_seconds"]}
        return None

    doc = {"variant": variant, "threads": threads, "mitsuba": mi.__version__,
           "res": list(ref.shape[:2]), "filter": "box", "integrator": "path, max_depth -1",
           "sampler": "independent", "reference": os.path.abspath(ref_path),
           "reference_spp": ref_meta.get("spp"),
           "reference_rel_rmse_estimate": ref_noise,
           "metric": common.REL_RMSE_DEFINITION,
           "rel_rmse_corrected": "sqrt(max(rel_rmse^2 - reference_rel_rmse_estimate^2, 0))",
           "timing": "wall clock (time.perf_counter) and process CPU time (time.process_time, "
                     "all threads) of mi.render + readback to numpy; median of %d repeats with "
                     "different seeds (one run above %d spp); scene loaded and kernel compiled before. Machine: 2 cores "
                     "shared with other jobs, so wall times are noisy." % (args.repeats, args.repeat_max_spp),
           "scene_load_seconds": load_s, "warmup_render_seconds": warm_s,
           "target": args.target, "points": points,
           "time_to_target": {
               "first_measured": first_reaching("rel_rmse"),
               "first_measured_corrected": first_reaching("rel_rmse_corrected"),
               "interpolated": crossing(points, "rel_rmse", args.target),
               "interpolated_corrected": crossing(points, "rel_rmse_corrected", args.target)}}
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "time_to_error.json"), "w") as f:
        json.dump(doc, f, indent=1)
    print(json.dumps(doc["time_to_target"], indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
