#!/usr/bin/env python3
"""Generates the urban-block benchmark of issue 12: a 96 m x 96 m street canyon grid with a
6 x 6 array of 9 m x 9 m x 10 m buildings (7 m streets), meshed with 1 m facets:
6,300 ground + 36 x (81 roof + 4 x 90 wall) = 22,176 facets, the size of the uDALES case
that took 1,280 s on 8 threads with View3D.

    python3 bench/thermal/urban_block.py OUT_DIR [--facets]

Writes OUT_DIR/urban_block.obj and OUT_DIR/bc.json. By default the OBJ holds the 229 large
planar faces (49 ground rectangles, 36 x 5 building faces) and `radiosity thermal --max-edge 1`
cuts them into the 22,176 1 m facets; with --facets every facet is its own OBJ face (a facet
soup as uDALES writes it: 22,176 surfaces, so 44,352 occluder triangles). Standard library only.
"""
import json
import os
import sys

N, SIZE, H, CELL, OFF = 6, 9, 10, 16, 3  # buildings per side, footprint, height, pitch, offset
DOMAIN = 96


def quad_facets(p0, u, v, nu, nv):
    """Corners of the nu x nv facets of the parallelogram p0 + s u + t v, s, t in [0, 1]."""
    out = []
    for j in range(nv):
        for i in range(nu):
            a = [p0[k] + u[k] * i / nu + v[k] * j / nv for k in range(3)]
            b = [p0[k] + u[k] * (i + 1) / nu + v[k] * j / nv for k in range(3)]
            c = [p0[k] + u[k] * (i + 1) / nu + v[k] * (j + 1) / nv for k in range(3)]
            d = [p0[k] + u[k] * i / nu + v[k] * (j + 1) / nv for k in range(3)]
            out.append([a, b, c, d])
    return out


def oriented(poly, outward):
    e1 = [poly[1][k] - poly[0][k] for k in range(3)]
    e2 = [poly[2][k] - poly[0][k] for k in range(3)]
    n = [e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]]
    if sum(n[k] * outward[k] for k in range(3)) < 0:
        poly = poly[::-1]
    return poly


def faces():
    """(object, corners, outward normal) of the large faces."""
    spans = [(OFF + CELL * b, OFF + CELL * b + SIZE) for b in range(N)]
    cuts = sorted({0, DOMAIN} | {x for s in spans for x in s})
    out = []
    for x0, x1 in zip(cuts, cuts[1:]):
        inside = any(a <= x0 and x1 <= b for a, b in spans)
        ys = [(0, DOMAIN)] if not inside else [
            (y0, y1) for y0, y1 in zip(cuts, cuts[1:]) if not any(a <= y0 and y1 <= b for a, b in spans)
        ]
        for y0, y1 in ys:
            out.append(("ground", [[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]], (0, 0, 1)))
    for bx in range(N):
        for by in range(N):
            (x0, x1), (y0, y1) = spans[bx], spans[by]
            out.append(("roofs", [[x0, y0, H], [x1, y0, H], [x1, y1, H], [x0, y1, H]], (0, 0, 1)))
            out.append(("walls", [[x0, y0, 0], [x1, y0, 0], [x1, y0, H], [x0, y0, H]], (0, -1, 0)))
            out.append(("walls", [[x0, y1, 0], [x1, y1, 0], [x1, y1, H], [x0, y1, H]], (0, 1, 0)))
            out.append(("walls", [[x0, y0, 0], [x0, y1, 0], [x0, y1, H], [x0, y0, H]], (-1, 0, 0)))
            out.append(("walls", [[x1, y0, 0], [x1, y1, 0], [x1, y1, H], [x1, y0, H]], (1, 0, 0)))
    return out


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    out_dir, facets = sys.argv[1], "--facets" in sys.argv[2:]
    os.makedirs(out_dir, exist_ok=True)
    by_object = {}
    for name, poly, outward in faces():
        if facets:
            p0 = poly[0]
            u = [poly[1][k] - p0[k] for k in range(3)]
            v = [poly[3][k] - p0[k] for k in range(3)]
            nu = round(sum(x * x for x in u) ** 0.5)
            nv = round(sum(x * x for x in v) ** 0.5)
            polys = quad_facets(p0, u, v, nu, nv)
        else:
            polys = [poly]
        by_object.setdefault(name, []).extend(oriented(p, outward) for p in polys)
    count = sum(len(v) for v in by_object.values())
    lines, nv = [], 0
    for name, polys in by_object.items():
        lines.append(f"o {name}")
        for p in polys:
            for x, y, z in p:
                lines.append(f"v {x:g} {y:g} {z:g}")
            lines.append("f " + " ".join(str(nv + k + 1) for k in range(4)))
            nv += 4
    with open(os.path.join(out_dir, "urban_block.obj"), "w") as f:
        f.write(f"# urban block: {count} faces (bench/thermal/urban_block.py)\n")
        f.write("\n".join(lines) + "\n")
    bc = {
        "objects": {
            "ground": {"emissivity": 0.95, "temperature": 305.0},
            "roofs": {"emissivity": 0.90, "temperature": 320.0},
            "walls": {"emissivity": 0.90, "insulated": True},
        },
        "environment": {"temperature": 260.0},
    }
    with open(os.path.join(out_dir, "bc.json"), "w") as f:
        json.dump(bc, f, indent=1)
    print(f"{out_dir}/urban_block.obj: {count} faces")


if __name__ == "__main__":
    main()
