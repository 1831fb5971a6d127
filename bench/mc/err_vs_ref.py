#!/usr/bin/env python3
"""Per-element error of Monte Carlo runs against a reference run of the same Cornell mesh.

    target/python-venv/bin/python bench/mc/err_vs_ref.py ELEMENTS REF.npy RUN.npy...

Needs the `radiosity` Python package (scripts/test_python.sh installs it in target/python-venv)
for the element areas of `radiosity.load("cornell").mesh(elements=ELEMENTS)`, the mesh the CLI
builds from `--elements ELEMENTS`. Prints the solver's error measure, sqrt(mean |b - r|^2) /
mean(r) over the elements that do not emit, weighted by area and with equal weights.
"""
import sys
import warnings

import numpy as np
import radiosity as rs

warnings.simplefilter("ignore")


def rel(b, r, w):
    num = (w[:, None] * (b - r) ** 2).sum() / (3 * w.sum())
    return np.sqrt(num) / ((w[:, None] * np.abs(r)).sum() / (3 * w.sum()))


def main():
    n, ref_path, runs = int(sys.argv[1]), sys.argv[2], sys.argv[3:]
    areas = np.asarray(rs.load("cornell").mesh(elements=n).areas)
    ref = np.load(ref_path)
    w = np.where(ref.max(axis=1) > 5, 0.0, areas)  # leave the lamp out (b ~ 54)
    for f in runs:
        b = np.load(f)
        print(f"{f}: area-weighted {100 * rel(b, ref, w):.3f}%, "
              f"equal weights {100 * rel(b, ref, (w > 0).astype(float)):.3f}%")


if __name__ == "__main__":
    main()
