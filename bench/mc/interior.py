#!/usr/bin/env python3
"""Writes a generated interior as OBJ + MTL: a closed room with rows of tables (a top and four
legs, each a box) and ceiling lights: >= 10,000 input polygons for the Monte Carlo scaling bench.

Usage: python3 bench/mc/interior.py OUT.obj [--tables-x 20] [--tables-z 17] [--lights 12]
Units: metres. Faces are one-sided, counter-clockwise from the front (the room faces inwards).
"""
import argparse
import os


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--tables-x", type=int, default=20)
    ap.add_argument("--tables-z", type=int, default=17)
    ap.add_argument("--lights", type=int, default=12)
    a = ap.parse_args()
    w, d, h = 0.9 * a.tables_x + 1.0, 0.9 * a.tables_z + 1.0, 3.0
    verts, lines = [], []

    def quad(p, mat, obj):
        base = len(verts) + 1
        verts.extend(p)
        lines.append(f"g {obj}\nusemtl {mat}\nf {base} {base + 1} {base + 2} {base + 3}")

    def box(x0, y0, z0, x1, y1, z1, mat, obj):
        # Outward-facing faces.
        P = lambda x, y, z: (x, y, z)
        quad([P(x0, y0, z0), P(x1, y0, z0), P(x1, y0, z1), P(x0, y0, z1)], mat, obj)  # bottom
        quad([P(x0, y1, z0), P(x0, y1, z1), P(x1, y1, z1), P(x1, y1, z0)], mat, obj)  # top
        quad([P(x0, y0, z0), P(x0, y1, z0), P(x1, y1, z0), P(x1, y0, z0)], mat, obj)  # z0
        quad([P(x0, y0, z1), P(x1, y0, z1), P(x1, y1, z1), P(x0, y1, z1)], mat, obj)  # z1
        quad([P(x0, y0, z0), P(x0, y0, z1), P(x0, y1, z1), P(x0, y1, z0)], mat, obj)  # x0
        quad([P(x1, y0, z0), P(x1, y1, z0), P(x1, y1, z1), P(x1, y0, z1)], mat, obj)  # x1

    # The room, facing inwards.
    quad([(0, 0, 0), (0, 0, d), (w, 0, d), (w, 0, 0)], "floor", "floor")
    quad([(0, h, 0), (w, h, 0), (w, h, d), (0, h, d)], "white", "ceiling")
    quad([(0, 0, 0), (w, 0, 0), (w, h, 0), (0, h, 0)], "white", "wall_z0")
    quad([(0, 0, d), (0, h, d), (w, h, d), (w, 0, d)], "white", "wall_z1")
    quad([(0, 0, 0), (0, h, 0), (0, h, d), (0, 0, d)], "red", "wall_x0")
    quad([(w, 0, 0), (w, 0, d), (w, h, d), (w, h, 0)], "green", "wall_x1")
    for i in range(a.tables_x):
        for j in range(a.tables_z):
            x, z = 0.5 + 0.9 * i + 0.1, 0.5 + 0.9 * j + 0.1
            name = f"table_{i}_{j}"
            box(x, 0.70, z, x + 0.7, 0.74, z + 0.7, "wood", name)
            for lx, lz in ((0, 0), (0.65, 0), (0, 0.65), (0.65, 0.65)):
                box(x + lx, 0.0, z + lz, x + lx + 0.05, 0.70, z + lz + 0.05, "metal", name)
    # Lights: small squares just below the ceiling, facing down.
    n = a.lights
    cols = max(1, int(round((n * w / d) ** 0.5)))
    rows = (n + cols - 1) // cols
    k = 0
    for r in range(rows):
        for c in range(cols):
            if k == n:
                break
            cx, cz = w * (c + 0.5) / cols, d * (r + 0.5) / rows
            y = h - 0.01
            quad([(cx - 0.3, y, cz - 0.3), (cx + 0.3, y, cz - 0.3), (cx + 0.3, y, cz + 0.3),
                  (cx - 0.3, y, cz + 0.3)], "lamp", f"light_{k}")
            k += 1
    mtl = os.path.splitext(a.out)[0] + ".mtl"
    with open(mtl, "w") as f:
        for name, kd, ke in (("floor", "0.5 0.45 0.4", None), ("white", "0.75 0.75 0.75", None),
                             ("red", "0.6 0.1 0.1", None), ("green", "0.1 0.5 0.15", None),
                             ("wood", "0.55 0.35 0.2", None), ("metal", "0.4 0.4 0.42", None),
                             ("lamp", "0.8 0.8 0.8", "20 19 17")):
            f.write(f"newmtl {name}\nKd {kd}\n" + (f"Ke {ke}\n" if ke else "") + "\n")
    with open(a.out, "w") as f:
        f.write(f"mtllib {os.path.basename(mtl)}\n")
        f.writelines(f"v {x:.6f} {y:.6f} {z:.6f}\n" for x, y, z in verts)
        f.write("\n".join(lines) + "\n")
    print(f"{a.out}: {len(lines)} polygons, {a.tables_x * a.tables_z} tables, {n} lights, "
          f"room {w:.1f} x {d:.1f} x {h:.1f} m")


if __name__ == "__main__":
    main()
