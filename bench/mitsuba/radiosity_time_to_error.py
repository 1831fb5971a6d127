#!/usr/bin/env python3
"""Time-to-error of radiosity on the Cornell box, same metric and reference as time_to_error.py.

Runs `radiosity render` (the release binary, a fresh process each time: scene load, meshing,
form factors, solve, 128x128 render and the PFM write are all inside the time) from the
Cornell camera over a ladder of element counts, each `--repeats` times (median wall time), and
computes the relative RMSE against the Mitsuba reference image (cornell_128.npy) exactly as
time_to_error.py does for Mitsuba:

    a = clip(test, 0, 1), b = clip(ref, 0, 1);  rel_rmse = sqrt(mean((a - b)^2)) / mean(b)

plus the reference-noise-corrected value. Reports the first (fastest) ladder point that reaches
the target on both and writes radiosity_time_to_error.json into --out. With --mitsuba it first
runs time_to_error.py in the same process tree, so both tools are measured in one run on the
same machine state, and prints the ratio.

    python3 bench/mitsuba/radiosity_time_to_error.py ../shared/scenes/cornell-box/cornell_box_pcg_mm_ceiling_hole.obj --mitsuba
"""
import argparse
import json
import math
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import common  # noqa: E402
from compare import read_pfm  # noqa: E402

CAMERA = ["--camera-origin", "278,273,-800", "--camera-target", "278,273,0",
          "--camera-up", "0,1,0", "--fov", "39.3077"]


def main():
    root = os.path.dirname(os.path.dirname(HERE))
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scene_pos", nargs="?")
    ap.add_argument("--scene", default=common.DEFAULT_SCENE)
    ap.add_argument("--out", default=common.DEFAULT_OUT)
    ap.add_argument("--exe", default=os.path.join(root, "target", "release", "radiosity"))
    ap.add_argument("--elements", default="250,350,500,700,1000,1400,2000,2800,4000")
    ap.add_argument("--options", default="--quality preview --spp 4",
                    help="radiosity options for every run (besides --elements)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--target", type=float, default=0.02)
    ap.add_argument("--mitsuba", action="store_true", help="run time_to_error.py first")
    ap.add_argument("--mitsuba-json", default=None,
                    help="read Mitsuba's time_to_error.json from this file instead of running it")
    ap.add_argument("--mitsuba-max-spp", type=int, default=16384,
                    help="time_to_error.py --max-spp (it stops once past --target)")
    args = ap.parse_args()
    if args.scene_pos:
        args.scene = args.scene_pos
    ref_path = os.path.join(args.out, "cornell_128.npy")
    ref = np.load(ref_path).astype(np.float64)
    meta_path = os.path.join(args.out, "cornell_128.json")
    ref_noise = float(json.load(open(meta_path)).get("ref_rel_rmse_estimate_clamped", 0.0)) \
        if os.path.exists(meta_path) else 0.0

    mitsuba = None
    if args.mitsuba:
        subprocess.run([sys.executable, os.path.join(HERE, "time_to_error.py"), "--scene",
                        args.scene, "--out", args.out, "--threads", str(args.threads),
                        "--target", str(args.target), "--max-spp", str(args.mitsuba_max_spp)],
                       check=True)
        mitsuba = json.load(open(os.path.join(args.out, "time_to_error.json")))
    elif args.mitsuba_json:
        mitsuba = json.load(open(args.mitsuba_json))

    points = []
    with tempfile.TemporaryDirectory() as tmp:
        img_path = os.path.join(tmp, "img.pfm")
        for n in [int(x) for x in args.elements.split(",")]:
            cmd = [args.exe, "render", args.scene, "--quiet", "-o", img_path, "--width", "128",
                   "--height", "128", "--threads", str(args.threads), "--elements", str(n)] \
                + CAMERA + args.options.split()
            walls, cpus, errs = [], [], []
            for r in range(args.repeats):
                t = time.perf_counter()
                ru = resource.getrusage(resource.RUSAGE_CHILDREN)
                subprocess.run(cmd + ["--seed", str(1000 + r)], check=True)
                walls.append(time.perf_counter() - t)
                ru2 = resource.getrusage(resource.RUSAGE_CHILDREN)
                cpus.append(ru2.ru_utime + ru2.ru_stime - ru.ru_utime - ru.ru_stime)
                errs.append(common.rel_rmse(read_pfm(img_path), ref))
            e = float(np.mean(errs))
            p = {"elements": n, "rel_rmse": e, "rel_rmse_runs": errs,
                 "rel_rmse_corrected": math.sqrt(max(e * e - ref_noise * ref_noise, 0.0)),
                 "seconds": statistics.median(walls), "seconds_runs": walls,
                 "cpu_seconds": statistics.median(cpus), "cpu_seconds_runs": cpus}
            points.append(p)
            print("elements %5d  rel RMSE %.3f%% (corrected %.3f%%)  %.3fs wall  %.3fs cpu" % (
                n, 100 * e, 100 * p["rel_rmse_corrected"], p["seconds"], p["cpu_seconds"]),
                flush=True)

    reached = [p for p in points
               if p["rel_rmse"] <= args.target and p["rel_rmse_corrected"] <= args.target]
    best = min(reached, key=lambda p: p["seconds"]) if reached else None
    doc = {"command": " ".join([os.path.basename(args.exe), "render", "<scene>", "--elements N"]
                               + CAMERA + args.options.split()),
           "threads": args.threads, "metric": common.REL_RMSE_DEFINITION,
           "reference": os.path.abspath(ref_path), "reference_rel_rmse_estimate": ref_noise,
           "timing": "wall clock of the whole process (load, mesh, form factors, solve, "
                     "render, PFM write), median of %d runs with different seeds" % args.repeats,
           "target": args.target, "points": points, "time_to_target": best}
    if best:
        print("radiosity reaches %.1f%% at %d elements in %.3f s" % (
            100 * args.target, best["elements"], best["seconds"]))
    else:
        print("radiosity did not reach %.1f%% on this ladder" % (100 * args.target))
    if mitsuba:
        m = mitsuba.get("time_to_target", {}) or {}
        # Mitsuba's time interpolated (log-log) to exactly the target: the fairer figure for it.
        first = m.get("interpolated") or m.get("first_measured")
        doc["mitsuba_time_to_error"] = mitsuba.get("time_to_target")
        print("mitsuba time_to_target:", json.dumps(mitsuba.get("time_to_target")))
        if best and isinstance(first, dict) and first.get("seconds"):
            doc["ratio_mitsuba_over_radiosity"] = first["seconds"] / best["seconds"]
            print("ratio (Mitsuba time to the target / radiosity's): %.1fx" % (
                first["seconds"] / best["seconds"]))
        if reached and isinstance(first, dict) and first.get("cpu_seconds"):
            # Under a loaded machine wall time is mostly waiting: CPU seconds compare the work.
            best_cpu = min(reached, key=lambda p: p["cpu_seconds"])
            doc["time_to_target_cpu"] = best_cpu
            doc["ratio_cpu_mitsuba_over_radiosity"] = first["cpu_seconds"] / best_cpu["cpu_seconds"]
            print("CPU-seconds ratio (Mitsuba %.2f / radiosity %.3f at %d elements): %.1fx" % (
                first["cpu_seconds"], best_cpu["cpu_seconds"], best_cpu["elements"],
                first["cpu_seconds"] / best_cpu["cpu_seconds"]))
    with open(os.path.join(args.out, "radiosity_time_to_error.json"), "w") as f:
        json.dump(doc, f, indent=2)


if __name__ == "__main__":
    main()
