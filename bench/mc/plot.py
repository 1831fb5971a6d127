#!/usr/bin/env python3
"""Tables and plots for bench/mc/run.sh: python plot.py PART OUT_DIR."""
import glob
import json
import math
import os
import sys

import numpy as np

# Mitsuba 3 per-object radiosity of the same Cornell box (bench/mitsuba/README.md, 4.2 M
# samples per object, standard error <= 0.1%).
MITSUBA = {
    "floor": (0.34993, 0.23273, 0.06303), "ceiling": (0.31911, 0.19028, 0.04466),
    "back_wall": (0.53165, 0.34862, 0.09397), "right_wall_green": (0.11061, 0.23998, 0.01444),
    "left_wall_red": (0.44259, 0.02949, 0.00678), "short_block": (0.34876, 0.24970, 0.06438),
    "tall_block": (0.50254, 0.29928, 0.08316), "light": (53.87869, 37.99821, 12.64502),
}


def rel_rms(b, ref, w):
    """The solver's error measure (solve/monte_carlo.rs), sqrt(mean |b - r|^2) / mean(r), with
    the weights w (1 per element here: the .npy files hold no areas, and the mesher's elements
    are of similar size; 0 leaves the lamp out)."""
    num = (w[:, None] * (b - ref) ** 2).sum() / (3 * w.sum())
    return math.sqrt(num) / ((w[:, None] * np.abs(ref)).sum() / (3 * w.sum()))


def lum(c):
    return 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]


def part_error(out):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    ref = np.load(f"{out}/err_ref.npy")
    w = np.where(ref.max(axis=1) > 5, 0.0, 1.0)  # leave the lamp out (b ~ 54)
    rows = []
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for solver in ("mc-shooting", "mc-gathering"):
        for sampler in ("random", "sobol"):
            pts = []
            for f in sorted(glob.glob(f"{out}/err_{solver}_{sampler}_*.npy")):
                st = json.load(open(f[:-4] + ".st.json"))
                e = rel_rms(np.load(f), ref, w)
                pts.append((st["rays"], e, st["estimated_relative_error"]))
            pts.sort()
            x = np.log10([p[0] for p in pts])
            y = np.log10([p[1] for p in pts])
            slope = np.polyfit(x, y, 1)[0]
            rows.append((solver, sampler, slope, pts))
            ax.loglog([p[0] for p in pts], [p[1] for p in pts], "o-",
                      label=f"{solver} {sampler} (slope {slope:.2f})")
    ax.set_xlabel("rays")
    ax.set_ylabel("relative RMS error vs direct solver")
    ax.set_title("Cornell box, 1,000 elements")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(f"{out}/error_vs_rays.png", dpi=110)
    print("| solver | sampler | slope | error at 1e5 / 1e6 / 1e7 rays (estimated) |")
    print("|---|---|---|---|")
    for solver, sampler, slope, pts in rows:
        def at(r):
            p = min(pts, key=lambda p: abs(math.log(p[0] / r)))
            return f"{100 * p[1]:.2f}% ({100 * p[2]:.2f}%)"
        print(f"| {solver} | {sampler} | {slope:.3f} | {at(1e5)} / {at(1e6)} / {at(1e7)} |")


def part_scale(out):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rows = []
    for f in glob.glob(f"{out}/scale_*.st.json"):
        n = int(os.path.basename(f).split("_")[1].split(".")[0])
        st = json.load(open(f))
        t = json.load(open(f"{out}/scale_{n}.time"))
        rows.append((st["elements"], t["wall_s"], t["max_rss_kb"] / 1024, st["rays"],
                     st["rays_per_second"], st["estimated_relative_error"]))
    rows.sort()
    print("| elements | wall s | peak RSS MiB | rays | Mrays/s | est. error | s per (n log2 n) x 1e6 |")
    print("|---|---|---|---|---|---|---|")
    for n, wall, rss, rays, rps, err in rows:
        print(f"| {n} | {wall:.2f} | {rss:.0f} | {rays} | {rps / 1e6:.2f} | {100 * err:.2f}% | "
              f"{1e6 * wall / (n * math.log2(n)):.3f} |")
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.8))
    ns = np.array([r[0] for r in rows], float)
    for k, (col, label) in enumerate(((1, "wall s"), (2, "peak RSS MiB"))):
        v = np.array([r[col] for r in rows])
        ax[k].loglog(ns, v, "o-", label=label)
        ref = v[0] * ns * np.log2(ns) / (ns[0] * math.log2(ns[0]))
        ax[k].loglog(ns, ref, "--", label="n log n")
        ax[k].set_xlabel("elements")
        ax[k].legend()
        ax[k].grid(True, which="both", alpha=0.3)
    fig.suptitle("Generated interior, 10,218 polygons, mc-gathering, 100 rays per element")
    fig.tight_layout()
    fig.savefig(f"{out}/scaling.png", dpi=110)


def part_cornell10k(out):
    ex = np.load(f"{out}/c10k_exact.npy")
    w = np.where(ex.max(axis=1) > 5, 0.0, 1.0)
    est = json.load(open(f"{out}/c10k_exact.st.json"))
    print(f"exact + gauss-seidel: {est['total_s']:.2f} s")
    for solver in ("mc-shooting", "mc-gathering"):
        st = json.load(open(f"{out}/c10k_{solver}.st.json"))
        t = json.load(open(f"{out}/c10k_{solver}.time"))
        e = rel_rms(np.load(f"{out}/c10k_{solver}.npy"), ex, w)
        print(f"{solver} --tolerance 0.02: {t['wall_s']:.2f} s wall, {st['rays']} rays, "
              f"estimated {100 * st['estimated_relative_error']:.2f}%, vs exact {100 * e:.2f}%")


def part_cornell1m(out):
    a, b = np.load(f"{out}/c1m.npy"), np.load(f"{out}/c1m_16x.npy")
    w = np.where(b.max(axis=1) > 5, 0.0, 1.0)
    st = json.load(open(f"{out}/c1m.st.json"))
    for name in ("c1m_render", "c1m"):
        t = json.load(open(f"{out}/{name}.time"))
        s = json.load(open(f"{out}/{name}.st.json"))
        print(f"{name}: {t['wall_s']:.1f} s wall, peak RSS {t['max_rss_kb'] / 1024:.0f} MiB, "
              f"{s['elements']} elements, {s['rays']} rays, {s['rays_per_second'] / 1e6:.2f} Mrays/s, "
              f"estimated error {100 * s['estimated_relative_error']:.2f}%")
    print(f"per-element error vs the 16x run: {100 * rel_rms(a, b, w):.2f}%")
    objs = {o["name"]: o["radiosity"] for o in json.load(open(f"{out}/c1m.json"))["objects"]}
    print("| object | radiosity (r, g, b) | Mitsuba 3 | luminance diff |")
    print("|---|---|---|---|")
    for k, m in MITSUBA.items():
        g = objs[k]
        print(f"| {k} | {g[0]:.5f}, {g[1]:.5f}, {g[2]:.5f} | {m[0]:.5f}, {m[1]:.5f}, {m[2]:.5f} | "
              f"{100 * (lum(g) - lum(m)) / lum(m):+.2f}% |")


if __name__ == "__main__":
    {"error": part_error, "scale": part_scale, "cornell10k": part_cornell10k,
     "cornell1m": part_cornell1m}[sys.argv[1]](sys.argv[2])
