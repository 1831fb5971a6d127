#!/usr/bin/env python3
"""radiosity against the Mitsuba 3 reference (run reference.py first).

1. Per-object mean radiosity: `radiosity solve` on the same OBJ (ceiling-hole variant, RGB
   materials) vs Mitsuba's irradiance-meter radiosity B = pi Ke + Kd H, compared in luminance
   (Rec. 709 weights): relative error per object.
2. Image: `radiosity render` at 128x128 from the Cornell camera (PFM, linear radiance) vs the
   high-sample Mitsuba render, both clamped at radiance 1: relative RMSE as in common.py.

Usage: python3 bench/mitsuba/compare.py [--quality default] [--scene PATH] [--ref bench/out/mitsuba]
       [any radiosity option, e.g. --rays 3]
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from common import rel_rmse  # noqa: E402


def luminance(rgb):
    r, g, b = rgb
    return 0.2126 * r + 0.7152 * g + 0.0722 * b


def read_pfm(path):
    with open(path, "rb") as f:
        kind = f.readline().strip()
        assert kind == b"PF", kind
        w, h = map(int, f.readline().split())
        scale = float(f.readline())
        data = np.frombuffer(f.read(), dtype="<f4" if scale < 0 else ">f4")
    return data.reshape(h, w, 3)[::-1].astype(np.float64)  # PFM rows run bottom to top


def main():
    root = os.path.dirname(os.path.dirname(HERE))
    ap = argparse.ArgumentParser()
    ap.add_argument("--quality", default="default")
    ap.add_argument("--scene", default=os.path.join(
        root, "..", "shared", "scenes", "cornell-box", "cornell_box_pcg_mm_ceiling_hole.obj"))
    ap.add_argument("--ref", default=os.path.join(root, "bench", "out", "mitsuba"))
    ap.add_argument("--exe", default=os.path.join(root, "target", "release", "radiosity"))
    a, extra = ap.parse_known_args()  # anything else is passed to radiosity
    a.extra = extra

    ref_objects = {o["name"]: o for o in json.load(open(os.path.join(a.ref, "objects.json")))["objects"]}
    ref_img = np.load(os.path.join(a.ref, "cornell_128.npy")).astype(np.float64)
    with tempfile.TemporaryDirectory() as tmp:
        sol = os.path.join(tmp, "solution.json")
        t0 = time.perf_counter()
        subprocess.run([a.exe, "solve", a.scene, "--quality", a.quality, "--quiet", "-o", sol]
                       + a.extra, check=True)
        t_solve = time.perf_counter() - t0
        ours = {o["name"]: o for o in json.load(open(sol))["objects"]}
        img = os.path.join(tmp, "img.pfm")
        # The OBJ has no camera: give the Cornell camera explicitly.
        t0 = time.perf_counter()
        subprocess.run([a.exe, "render", a.scene, "--quality", a.quality, "--quiet", "-o", img,
                        "--width", "128", "--height", "128", "--camera-origin", "278,273,-800",
                        "--camera-target", "278,273,0", "--camera-up", "0,1,0",
                        "--fov", "39.3077"] + a.extra, check=True)
        t_render = time.perf_counter() - t0
        our_img = read_pfm(img)

    print(f"quality {a.quality}: solve {t_solve:.2f} s, solve + 128x128 render {t_render:.2f} s")
    print(f"{'object':<18} {'radiosity L':>12} {'Mitsuba L':>12} {'rel err':>9}")
    worst = 0.0
    rows = []
    for name, ref in ref_objects.items():
        lo, lr = luminance(ours[name]["radiosity"]), luminance(ref["radiosity"])
        err = (lo - lr) / lr
        worst = max(worst, abs(err))
        rows.append({"name": name, "ours": lo, "mitsuba": lr, "rel_error": err})
        print(f"{name:<18} {lo:12.5f} {lr:12.5f} {100 * err:+8.3f}%")
    e = rel_rmse(our_img, ref_img)
    print(f"worst object luminance error: {100 * worst:.3f}%")
    print(f"128x128 image relative RMSE (clamped at 1): {100 * e:.3f}%")
    json.dump({"quality": a.quality, "objects": rows, "worst_object_error": worst,
               "image_rel_rmse": e, "solve_seconds": t_solve, "render_seconds": t_render},
              open(os.path.join(a.ref, f"compare_{a.quality}.json"), "w"), indent=2)


if __name__ == "__main__":
    main()
