"""Shared helpers for the Mitsuba 3 Cornell-box reference (bench/mitsuba/).

* OBJ/MTL parsing (``o`` / ``usemtl`` / ``v`` / ``f``, ``Kd`` / ``Ke``), one Mitsuba shape per ``o``.
* Polygons are fan-triangulated keeping the winding: (v0 v1 v2)(v0 v2 v3)... (so the non-planar
  red-wall quad becomes exactly the two triangles the brief asks for).
* Each object is written as a binary little-endian PLY with its own vertices; loaded with
  ``face_normals=True`` so Mitsuba does not invent smooth vertex normals (shading normal =
  geometric normal, front = CCW as seen from the front).
* Camera: origin (278,273,-800) -> (278,273,0), up +y, horizontal fov 39.3077 deg.
"""
import os
import struct

REPO_ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
DEFAULT_SHARED = os.path.join(REPO_ROOT, "..", "shared")
DEFAULT_SCENE = os.path.join(DEFAULT_SHARED, "scenes", "cornell-box",
                             "cornell_box_pcg_mm_ceiling_hole.obj")
DEFAULT_OUT = os.path.join(REPO_ROOT, "bench", "out", "mitsuba")

CAMERA = dict(origin=(278.0, 273.0, -800.0), target=(278.0, 273.0, 0.0), up=(0.0, 1.0, 0.0),
              fov=39.3077, fov_axis="x")

# Clamp used by the time-to-error metric (keeps the light from dominating).
CLAMP = 1.0
REL_RMSE_DEFINITION = (
    "a = clip(test, 0, 1), b = clip(ref, 0, 1) elementwise (radiance clamped at 1); "
    "rel_rmse = sqrt(mean((a-b)^2)) / mean(b), means over all H*W*3 pixel-channel values")


def parse_mtl(path):
    mats, cur = {}, None
    with open(path) as f:
        for line in f:
            t = line.split("#", 1)[0].split()
            if not t:
                continue
            if t[0] == "newmtl":
                cur = t[1]
                mats[cur] = {"Kd": [0.0, 0.0, 0.0], "Ke": [0.0, 0.0, 0.0]}
            elif t[0] in ("Kd", "Ke") and cur is not None:
                mats[cur][t[0]] = [float(x) for x in t[1:4]]
    return mats


def parse_obj(path):
    """Returns (objects, mtl_path). objects: list of dicts name, material, tris (list of 3 xyz)."""
    verts, objects, mtllib = [], [], None
    cur = None
    cur_mtl = None
    with open(path) as f:
        for line in f:
            t = line.split("#", 1)[0].split()
            if not t:
                continue
            k = t[0]
            if k == "mtllib":
                mtllib = " ".join(t[1:])
            elif k == "o":
                cur = {"name": t[1], "material": None, "tris": []}
                objects.append(cur)
            elif k == "usemtl":
                cur_mtl = t[1]
                if cur is None:
                    cur = {"name": "default", "material": None, "tris": []}
                    objects.append(cur)
                if cur["material"] not in (None, cur_mtl):
                    raise ValueError("object %s uses several materials; one irradiance meter "
                                     "per object needs one material per object" % cur["name"])
                cur["material"] = cur_mtl
            elif k == "v":
                verts.append(tuple(float(x) for x in t[1:4]))
            elif k == "f":
                idx = []
                for tok in t[1:]:
                    i = int(tok.split("/")[0])
                    idx.append(i - 1 if i > 0 else len(verts) + i)
                if cur is None:
                    cur = {"name": "default", "material": cur_mtl, "tris": []}
                    objects.append(cur)
                if cur["material"] is None:
                    cur["material"] = cur_mtl
                for j in range(1, len(idx) - 1):  # fan: (v0 v1 v2)(v0 v2 v3)...
                    cur["tris"].append((verts[idx[0]], verts[idx[j]], verts[idx[j + 1]]))
    mtl_path = os.path.join(os.path.dirname(path), mtllib) if mtllib else None
    return [o for o in objects if o["tris"]], mtl_path


def tri_area(a, b, c):
    u = [b[i] - a[i] for i in range(3)]
    v = [c[i] - a[i] for i in range(3)]
    n = (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])
    return 0.5 * (n[0] ** 2 + n[1] ** 2 + n[2] ** 2) ** 0.5


def write_ply(path, tris):
    """Binary PLY, 3 vertices per triangle (no sharing), winding kept."""
    nv = 3 * len(tris)
    header = ("ply\nformat binary_little_endian 1.0\n"
              "element vertex %d\nproperty float x\nproperty float y\nproperty float z\n"
              "element face %d\nproperty list uchar int vertex_indices\nend_header\n"
              % (nv, len(tris)))
    with open(path, "wb") as f:
        f.write(header.encode("ascii"))
        for tri in tris:
            for p in tri:
                f.write(struct.pack("<3f", *p))
        for i in range(len(tris)):
            f.write(struct.pack("<B3i", 3, 3 * i, 3 * i + 1, 3 * i + 2))


def load_cornell(obj_path, mesh_dir):
    """Parse the OBJ/MTL and write one PLY per object into mesh_dir.
    Returns list of dicts: name, material, Kd, Ke, area, ply."""
    objects, mtl_path = parse_obj(obj_path)
    mats = parse_mtl(mtl_path) if mtl_path else {}
    os.makedirs(mesh_dir, exist_ok=True)
    out = []
    for o in objects:
        m = mats.get(o["material"], {"Kd": [0.5, 0.5, 0.5], "Ke": [0.0, 0.0, 0.0]})
        ply = os.path.join(mesh_dir, o["name"] + ".ply")
        write_ply(ply, o["tris"])
        out.append({"name": o["name"], "material": o["material"], "Kd": m["Kd"], "Ke": m["Ke"],
                    "area": sum(tri_area(*t) for t in o["tris"]), "ply": ply,
                    "triangles": len(o["tris"])})
    return out


def shape_dict(mi, obj, meter_spp=None):
    d = {"type": "ply", "filename": obj["ply"], "face_normals": True,
         "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": obj["Kd"]}}}
    if any(c > 0 for c in obj["Ke"]):
        d["emitter"] = {"type": "area", "radiance": {"type": "rgb", "value": obj["Ke"]}}
    if meter_spp is not None:
        # The meter is instantiated on its own first: Mitsuba 3.9's dict parser merges identical
        # nested sensor dicts into one object (even with distinct "id"s), which then fails with
        # "An endpoint can be only be attached to a single shape".
        d["sensor"] = mi.load_dict({
            "type": "irradiancemeter", "id": "meter_" + obj["name"],
            "sampler": {"type": "independent", "sample_count": meter_spp},
            "film": {"type": "hdrfilm", "width": 1, "height": 1, "rfilter": {"type": "box"},
                     "pixel_format": "rgb", "component_format": "float32"}})
    return d


def camera_dict(mi, res=128, spp=16):
    T = mi.ScalarTransform4f
    return {"type": "perspective", "fov": CAMERA["fov"], "fov_axis": CAMERA["fov_axis"],
            "near_clip": 1.0, "far_clip": 1.0e5,
            "to_world": T().look_at(origin=CAMERA["origin"], target=CAMERA["target"],
                                    up=CAMERA["up"]),
            "sampler": {"type": "independent", "sample_count": spp},
            "film": {"type": "hdrfilm", "width": res, "height": res,
                     "rfilter": {"type": "box"}, "pixel_format": "rgb",
                     "component_format": "float32"}}


def scene_dict(mi, objects, meters=False, camera=True, res=128, max_depth=-1, rr_depth=5):
    d = {"type": "scene",
         "integrator": {"type": "path", "max_depth": max_depth, "rr_depth": rr_depth,
                        "hide_emitters": False}}
    if camera:
        d["camera"] = camera_dict(mi, res)
    for o in objects:
        d[o["name"]] = shape_dict(mi, o, meter_spp=1 if meters else None)
    return d


def set_threads(n):
    import drjit as dr
    dr.set_thread_count(n)
    return dr.thread_count()


def to_numpy_rgb(img):
    import numpy as np
    a = np.array(img, dtype=np.float32)
    return a[..., :3] if a.ndim == 3 else a


def rel_rmse(test, ref, clamp=CLAMP):
    import numpy as np
    a = np.clip(np.asarray(test, dtype=np.float64), 0.0, clamp)
    b = np.clip(np.asarray(ref, dtype=np.float64), 0.0, clamp)
    # The project's image metric (issue 9): the RMS difference over the mean of the reference.
    return float(np.sqrt(np.mean((a - b) ** 2)) / np.mean(b))
