#!/usr/bin/env python3
"""Mitsuba 3 reference for the Cornell box (ceiling-hole variant).

Outputs (into --out, default bench/out/mitsuba):
  objects.json      per-object mean irradiance H (irradiancemeter on each object's shape, path
                    tracer, max_depth -1) and mean radiosity B = pi*Ke + Kd*H per channel, with a
                    standard error estimated from independent passes.
  cornell_128.exr   128x128 image from the Cornell camera (box filter), linear radiance.
  cornell_128.npy   same, float32 HxWx3, row 0 = top.
  cornell_128_stderr.npy   per-pixel standard error of the mean (from the passes).
  cornell_128.json  spp, seconds, noise estimate of the image.
  cornell_128_preview.png  sRGB 8-bit preview (for eyeballing only).
  selftest.json     (--selftest) furnace checks of the irradiance-meter units.

Example:
  python3 bench/mitsuba/reference.py --scene ../shared/scenes/cornell-box/cornell_box_pcg_mm_ceiling_hole.obj
  python3 bench/mitsuba/reference.py --selftest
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


def pick_variant(mi, want):
    for v in ([want] if want != "auto" else ["llvm_ad_rgb", "scalar_rgb"]):
        try:
            mi.set_variant(v)
            if v.startswith("llvm"):
                import drjit as dr
                _ = np.array(dr.llvm.Float(1.0, 2.0) * 2.0)  # the LLVM backend really works
            return v
        except Exception as e:  # noqa: BLE001
            print("variant %s unusable: %s" % (v, e), file=sys.stderr)
    raise SystemExit("no usable Mitsuba variant")


def meter_sensors(scene):
    """{shape id: sensor index} for the irradiance meters; camera index (or None)."""
    meters, cam = {}, None
    for i, s in enumerate(scene.sensors()):
        sh = s.get_shape()
        if sh is None:
            cam = i
        else:
            meters[sh.id()] = i
    return meters, cam


def _rows(v, n):
    v = np.array(v, dtype=np.float64)
    return v if v.shape[0] == n else v.T


def _meter_rays(mi, sensor, sampler, robust=True):
    """Rays of the irradiancemeter: point uniform over the shape's area, cosine-weighted
    direction about its normal, weight pi. robust=False takes Mitsuba's own
    IrradianceMeter::sample_ray_differential, whose origin offset p + d*RayEpsilon (~5e-6 scene
    units) is below float32 resolution at mm coordinates of a few hundred: up to ~6% of its rays
    re-hit their own surface (left_wall_red) and the meter reads low. robust=True offsets the
    origin like Mitsuba's Interaction::spawn_ray, (1 + max|p|) * RayEpsilon along the normal.
    Returns (ray, weight, position sample)."""
    import drjit as dr
    if not robust:
        ray, w = sensor.sample_ray_differential(
            time=0.0, sample1=sampler.next_1d(), sample2=sampler.next_2d(),
            sample3=sampler.next_2d())
        return ray, w, None
    ps = sensor.get_shape().sample_position(0.0, sampler.next_2d())
    local = mi.warp.square_to_cosine_hemisphere(sampler.next_2d())
    it = dr.zeros(mi.SurfaceInteraction3f)
    it.p, it.n, it.sh_frame = ps.p, ps.n, mi.Frame3f(ps.n)
    ray = mi.RayDifferential3f(it.spawn_ray(it.sh_frame.to_world(local)))
    return ray, mi.Color3f(math.pi), ps


def _meter_pass_plain(mi, scene, sensor, n, seed, robust=True):
    """One pass of n meter samples through the scene's path integrator, without the film:
    per-sample values are averaged in float64 by numpy. (Mitsuba's 1x1 film sums in float32,
    which biases the mean by ~3e-4 relative already at 2^16 samples: see selftest.)"""
    sampler = mi.load_dict({"type": "independent"})
    sampler.seed(seed, n)
    ray, w, _ = _meter_rays(mi, sensor, sampler, robust)
    L, _, _ = scene.integrator().sample(scene, sampler, ray)
    return _rows(L * w, n).mean(axis=0)


def _meter_pass_split(mi, scene, sensor, n, seed):
    """Same quantity, lower variance: H = H_direct + H_indirect per sample.
    H_direct: emitter sampling from the meter's point (scene.sample_emitter_direction with
    visibility) times max(cos, 0).  H_indirect: the meter's cosine ray through the path tracer
    minus the emission of the first surface hit (the term H_direct already accounts for).
    Both at the same point, uniform over the shape's area like the meter's."""
    import drjit as dr
    sampler = mi.load_dict({"type": "independent"})
    sampler.seed(seed, n)
    ray, w, ps = _meter_rays(mi, sensor, sampler, robust=True)
    si_first = scene.ray_intersect(mi.Ray3f(ray))
    Le_first = dr.select(si_first.is_valid(), si_first.emitter(scene).eval(si_first),
                         mi.Color3f(0.0))
    L, _, _ = scene.integrator().sample(scene, sampler, ray)
    indirect = (L - Le_first) * w
    it = dr.zeros(mi.SurfaceInteraction3f)
    it.p, it.n, it.sh_frame = ps.p, ps.n, mi.Frame3f(ps.n)
    it.wi = mi.Vector3f(0.0, 0.0, 1.0)
    ds, spec = scene.sample_emitter_direction(it, sampler.next_2d(), True)
    direct = spec * dr.maximum(dr.dot(ps.n, ds.d), 0.0)
    d = _rows(direct, n)
    i = _rows(indirect, n)
    return np.concatenate([(d + i).mean(axis=0), d.mean(axis=0), i.mean(axis=0)])


def measure_meter(mi, scene, sensor_index, spp, pass_spp, seed0, method="plain"):
    """Mean irradiance and its standard error from independent passes of pass_spp samples.
    method: meter (Mitsuba's own meter rays + path tracer), plain (same with a robust ray
    offset), split (direct by emitter sampling + indirect), film
    (mi.render into the 1x1 film; the only route for scalar_rgb). For split, returns also the
    direct and indirect parts: mean/se have 9 entries (total, direct, indirect)."""
    n_pass = max(1, spp // pass_spp)
    vals = []
    sensor = scene.sensors()[sensor_index]
    if not mi.variant().startswith("llvm"):
        method = "film"
    for k in range(n_pass):
        if method in ("plain", "meter"):
            vals.append(_meter_pass_plain(mi, scene, sensor, pass_spp, seed0 + k,
                                          robust=(method == "plain")))
        elif method == "split":
            vals.append(_meter_pass_split(mi, scene, sensor, pass_spp, seed0 + k))
        else:  # through the film; keep passes small (float32 accumulation)
            img = mi.render(scene, sensor=sensor_index, spp=pass_spp, seed=seed0 + k)
            vals.append(common.to_numpy_rgb(img).reshape(-1)[:3].astype(np.float64))
    vals = np.array(vals)
    mean = vals.mean(axis=0)
    se = vals.std(axis=0, ddof=1) / math.sqrt(n_pass) if n_pass > 1 else np.full(3, np.nan)
    return mean, se, n_pass * pass_spp


def selfhit_fractions(mi, scene, sensor, n=1 << 18, seed=99):
    """Fraction of meter rays whose first hit is their own shape within 0.01 scene units:
    Mitsuba's meter rays vs the robust ones used here."""
    out = {}
    for robust in (False, True):
        sampler = mi.load_dict({"type": "independent"})
        sampler.seed(seed, n)
        ray, _, _ = _meter_rays(mi, sensor, sampler, robust)
        si = scene.ray_intersect(mi.Ray3f(ray))
        bad = np.array(si.shape == mi.ShapePtr(sensor.get_shape())) & (np.array(si.t) < 1e-2)
        out["robust" if robust else "mitsuba_irradiancemeter"] = float(bad.mean())
    return out


def run_objects(mi, args, objs):
    scene = mi.load_dict(common.scene_dict(mi, objs, meters=True, camera=False,
                                           max_depth=args.max_depth))
    meters, _ = meter_sensors(scene)
    t0, c0 = time.perf_counter(), time.process_time()
    rows = []
    for j, o in enumerate(objs):
        t = time.perf_counter()
        Hx, sex, spp = measure_meter(mi, scene, meters[o["name"]], args.meter_spp,
                                     args.meter_pass, seed0=args.seed + 100000 * (j + 1),
                                     method=args.meter_method)
        H, se = Hx[:3], sex[:3]
        sh = selfhit_fractions(mi, scene, scene.sensors()[meters[o["name"]]])
        Kd, Ke = np.array(o["Kd"]), np.array(o["Ke"])
        B = math.pi * Ke + Kd * H
        B_se = Kd * se
        shape = scene.shapes()[[s.id() for s in scene.shapes()].index(o["name"])]
        mitsuba_area = float(np.array(shape.surface_area()).reshape(-1)[0])
        rows.append({"name": o["name"], "material": o["material"], "area": o["area"],
                     "area_mitsuba": mitsuba_area, "Kd": o["Kd"], "Ke": o["Ke"],
                     "irradiance": H.tolist(), "irradiance_stderr": se.tolist(),
                     "irradiance_rel_stderr": (se / np.maximum(H, 1e-30)).tolist(),
                     "radiosity": B.tolist(), "radiosity_stderr": B_se.tolist(),
                     "radiosity_rel_stderr": (B_se / np.maximum(B, 1e-30)).tolist(),
                     "spp": spp, "seconds": time.perf_counter() - t,
                     "meter_ray_selfhit_fraction": sh})
        if len(Hx) == 9:
            rows[-1]["irradiance_direct"] = Hx[3:6].tolist()
            rows[-1]["irradiance_indirect"] = Hx[6:9].tolist()
        print("%-18s H=(%.5f %.5f %.5f) B=(%.5f %.5f %.5f) max rel se(H)=%.4f%%  %.1fs" % (
            o["name"], *H, *B, 100 * float(np.max(se / np.maximum(H, 1e-30))),
            rows[-1]["seconds"]), flush=True)
    total = time.perf_counter() - t0
    doc = {"objects": rows, "spp": rows[0]["spp"], "seconds": total,
           "cpu_seconds": time.process_time() - c0, "method": args.meter_method,
           "variant": mi.variant(), "threads": args.threads_actual,
           "integrator": {"type": "path", "max_depth": args.max_depth, "rr_depth": 5},
           "scene": os.path.abspath(args.scene),
           "units": "irradiance H = integral of incident radiance * cos over the front "
                    "hemisphere, averaged over the object's area (Mitsuba irradiancemeter); "
                    "radiance units as the MTL Ke (e.g. W m^-2 sr^-1 -> H in W m^-2); "
                    "independent of the scene's length unit (mm). B = pi*Ke + Kd*H per channel.",
           "stderr_method": "std over %d independent passes of %d samples / sqrt(passes)"
                            % (max(1, args.meter_spp // args.meter_pass), args.meter_pass)}
    with open(os.path.join(args.out, "objects.json"), "w") as f:
        json.dump(doc, f, indent=1)
    return doc


def render_image(mi, scene, spp, pass_spp, seed0, max_seconds=None, sensor=0):
    """Average of independent passes; returns mean, stderr, spp actually used, seconds."""
    n_pass = max(1, spp // pass_spp)
    s1 = s2 = None
    t0, c0 = time.perf_counter(), time.process_time()
    done = 0
    for k in range(n_pass):
        a = common.to_numpy_rgb(mi.render(scene, sensor=sensor, spp=pass_spp,
                                          seed=seed0 + k)).astype(np.float64)
        s1 = a if s1 is None else s1 + a
        s2 = a * a if s2 is None else s2 + a * a
        done += 1
        if max_seconds is not None and time.perf_counter() - t0 > max_seconds:
            print("image: time cap reached after %d passes" % done, flush=True)
            break
    mean = s1 / done
    var = np.maximum(s2 / done - mean * mean, 0.0) * done / max(done - 1, 1)
    return mean, np.sqrt(var / done), done * pass_spp, time.perf_counter() - t0, \
        time.process_time() - c0


def write_exr(mi, path, img):
    bmp = mi.Bitmap(np.ascontiguousarray(img, dtype=np.float32), mi.Bitmap.PixelFormat.RGB)
    bmp.write(path)


def write_preview(mi, path, img):
    bmp = mi.Bitmap(np.ascontiguousarray(np.clip(img, 0, 1), dtype=np.float32),
                    mi.Bitmap.PixelFormat.RGB)
    bmp.convert(mi.Bitmap.PixelFormat.RGB, mi.Struct.Type.UInt8, srgb_gamma=True).write(path)


def run_image(mi, args, objs):
    scene = mi.load_dict(common.scene_dict(mi, objs, meters=False, camera=True,
                                           res=args.res, max_depth=args.max_depth))
    mean, se, spp, secs, cpu = render_image(mi, scene, args.image_spp, args.image_pass,
                                       seed0=args.seed, max_seconds=args.image_max_seconds)
    img = mean.astype(np.float32)
    base = os.path.join(args.out, "cornell_%d" % args.res)
    np.save(base + ".npy", img)
    np.save(base + "_stderr.npy", se.astype(np.float32))
    write_exr(mi, base + ".exr", img)
    write_preview(mi, base + "_preview.png", img)
    # Noise of the reference itself under the time-to-error metric (pixels clamped at 1):
    b = np.clip(mean, 0, common.CLAMP)
    inside = mean < common.CLAMP
    ref_rel_rmse = float(np.sqrt(np.mean(np.where(inside, se, 0.0) ** 2)) /
                         np.mean(b))
    # Light pixels (fully inside the light) should equal Ke exactly: radiance units check.
    lum = mean.sum(axis=2)
    light_px = mean[lum > 0.99 * lum.max()]
    doc = {"file": os.path.basename(base) + ".npy", "res": args.res, "spp": spp,
           "pass_spp": args.image_pass, "seconds": secs, "cpu_seconds": cpu, "variant": mi.variant(),
           "threads": args.threads_actual, "filter": "box",
           "integrator": {"type": "path", "max_depth": args.max_depth, "rr_depth": 5},
           "camera": common.CAMERA, "layout": "float32 HxWx3 linear radiance, row 0 = top",
           "mean_rgb": mean.mean(axis=(0, 1)).tolist(),
           "light_pixels_mean_rgb": light_px.mean(axis=0).tolist(),
           "light_pixels_count": int(light_px.shape[0]),
           "ref_rel_rmse_estimate_clamped": ref_rel_rmse,
           "left_quarter_mean_rgb": mean[:, : args.res // 4].mean(axis=(0, 1)).tolist(),
           "right_quarter_mean_rgb": mean[:, -args.res // 4:].mean(axis=(0, 1)).tolist()}
    with open(base + ".json", "w") as f:
        json.dump(doc, f, indent=1)
    print("image: %d spp in %.1fs, est. rel RMSE of reference (clamped) %.4f%%, "
          "light pixels %s" % (spp, secs, 100 * ref_rel_rmse,
                               np.round(doc["light_pixels_mean_rgb"], 4)), flush=True)
    return doc


def parallel_squares_view_factor(X=1.0, Y=1.0):
    """View factor between directly opposed parallel rectangles a x b at distance c, X=a/c,
    Y=b/c (standard closed form). 0.19982 for the opposite faces of a cube."""
    return 2.0 / (math.pi * X * Y) * (
        math.log(math.sqrt((1 + X * X) * (1 + Y * Y) / (1 + X * X + Y * Y)))
        + X * math.sqrt(1 + Y * Y) * math.atan(X / math.sqrt(1 + Y * Y))
        + Y * math.sqrt(1 + X * X) * math.atan(Y / math.sqrt(1 + X * X))
        - X * math.atan(X) - Y * math.atan(Y))


def cube_objects(mesh_dir, side, rho, Le, name, emit_faces=None):
    """Closed cube [0,side]^3 of 6 faces, all normals pointing inward. Face 0 is x=0, face 1
    (x=side) is opposite it. emit_faces: indices of emitting faces (default all)."""
    s = side
    c = (s / 2, s / 2, s / 2)
    faces = []
    for ax in range(3):
        for v in (0.0, s):
            u, w = [a for a in range(3) if a != ax]
            q = []
            for (a, b) in ((0, 0), (s, 0), (s, s), (0, s)):
                p = [0.0, 0.0, 0.0]
                p[ax], p[u], p[w] = v, a, b
                q.append(tuple(p))
            e1 = [q[1][i] - q[0][i] for i in range(3)]
            e2 = [q[2][i] - q[0][i] for i in range(3)]
            n = (e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2],
                 e1[0] * e2[1] - e1[1] * e2[0])
            if sum(n[i] * (c[i] - q[0][i]) for i in range(3)) < 0:
                q = q[::-1]
            faces.append([(q[0], q[1], q[2]), (q[0], q[2], q[3])])
    objs = []
    os.makedirs(mesh_dir, exist_ok=True)
    for i, tris in enumerate(faces):
        ply = os.path.join(mesh_dir, "%s_face%d.ply" % (name, i))
        common.write_ply(ply, tris)
        emits = emit_faces is None or i in emit_faces
        objs.append({"name": "%s_face%d" % (name, i), "material": "furnace", "Kd": [rho] * 3,
                     "Ke": list(Le) if emits else [0.0, 0.0, 0.0], "area": side * side, "ply": ply, "triangles": 2})
    return objs


def run_selftest(mi, args):
    mesh_dir = os.path.join(args.out, "meshes_selftest")
    cases = []
    # (side, rho, Le, expected H = pi * Le / (1 - rho))
    llvm = mi.variant().startswith("llvm")
    F = parallel_squares_view_factor()
    # (side, rho, Le, method, emitting faces, expected H)
    for side, rho, Le, method, emit, expect in (
            (500.0, 0.0, (1.0, 1.0, 1.0), "plain", None, None),
            (1.0, 0.0, (1.0, 1.0, 1.0), "plain", None, None),
            (500.0, 0.5, (1.0, 1.0, 1.0), "plain", None, None),
            (500.0, 0.0, (17.0, 12.0, 4.0), "plain", None, None),
            (500.0, 0.0, (17.0, 12.0, 4.0), "plain", [1], [math.pi * F * l for l in (17, 12, 4)]),
            (500.0, 0.0, (17.0, 12.0, 4.0), "split", [1], [math.pi * F * l for l in (17, 12, 4)]),
            # heavy-tailed for split (emitting faces meet the measured face at its edges)
            (500.0, 0.5, (1.0, 1.0, 1.0), "split", None, None)):
        if not llvm and method == "split":
            continue
        objs = cube_objects(mesh_dir, side, rho, Le, "cube", emit)
        scene = mi.load_dict(common.scene_dict(mi, objs, meters=True, camera=False,
                                               max_depth=args.max_depth))
        meters, _ = meter_sensors(scene)
        H, se, spp = measure_meter(mi, scene, meters["cube_face0"], 1 << 20, 1 << 17, 7,
                                   method=method if llvm else "film")
        H, se = H[:3], se[:3]
        if expect is None:
            expect = [math.pi * l / (1 - rho) for l in Le]
        # The same meter through Mitsuba's own 1x1 film (mi.render), for comparison only.
        film = common.to_numpy_rgb(mi.render(scene, sensor=meters["cube_face0"], spp=1 << 16,
                                              seed=3)).reshape(-1)[:3].astype(float)
        ok = bool(np.all(np.abs(H - expect) <= np.maximum(5 * se, 1e-4 * np.array(expect))))
        cases.append({"side": side, "rho": rho, "Le": Le, "method": method,
                      "emitting_faces": "all" if emit is None else emit, "spp": spp, "irradiance": H.tolist(),
                      "stderr": se.tolist(), "expected": expect,
                      "ok": ok, "film_route_65536spp": film.tolist(),
                      "film_route_rel_error": ((film - expect) / expect).tolist()})
        print("selftest %-5s cube side=%g rho=%g Le=%s emit=%s: H=%s expected %s (se %s) %s; "
              "via 1x1 film: %s" % (method, side, rho, Le, "all" if emit is None else emit, np.round(H, 5), np.round(expect, 5),
                                    np.round(se, 5), "OK" if ok else "MISMATCH",
                                    np.round(film, 5)), flush=True)
    doc = {"cases": cases, "all_ok": all(c["ok"] for c in cases), "variant": mi.variant(),
           "expected": "all faces emitting: pi*Le/(1-rho); only the opposite face emitting, "
                       "rho=0: pi*Le*F with F=%.6f (parallel unit squares at distance 1)" % F,
           "conclusion": "irradiancemeter returns H = integral L cos dw over the shape's front "
                         "hemisphere, area-averaged, in the emitter's radiance units times sr "
                         "(pi for a uniform L=1 enclosure), independent of the length unit. "
                         "The film route (mi.render into the 1x1 film) is biased by float32 "
                         "accumulation; objects.json uses the direct float64 route (llvm)."}
    with open(os.path.join(args.out, "selftest.json"), "w") as f:
        json.dump(doc, f, indent=1)
    return doc


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scene_pos", nargs="?", help="OBJ path (same as --scene)")
    ap.add_argument("--scene", default=common.DEFAULT_SCENE)
    ap.add_argument("--out", default=common.DEFAULT_OUT)
    ap.add_argument("--variant", default="auto", help="auto (llvm_ad_rgb, else scalar_rgb)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--max-depth", type=int, default=-1)
    ap.add_argument("--meter-spp", type=int, default=1 << 22, help="samples per object")
    ap.add_argument("--meter-pass", type=int, default=1 << 19)
    ap.add_argument("--meter-method", default="split", choices=["split", "plain", "meter", "film"],
                    help="split: direct by emitter sampling + indirect by path tracing (default); "
                         "plain: meter rays (robust offset) + path tracer; meter: Mitsuba's own "
                         "meter rays; film: mi.render into the 1x1 film")
    ap.add_argument("--res", type=int, default=128)
    ap.add_argument("--image-spp", type=int, default=1 << 14)
    ap.add_argument("--image-pass", type=int, default=512)
    ap.add_argument("--image-max-seconds", type=float, default=480.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--selftest", action="store_true", help="only the furnace unit checks")
    ap.add_argument("--skip-objects", action="store_true")
    ap.add_argument("--skip-image", action="store_true")
    args = ap.parse_args()
    if args.scene_pos:
        args.scene = args.scene_pos

    import mitsuba as mi
    variant = pick_variant(mi, args.variant)
    mi.set_log_level(mi.LogLevel.Warn)
    args.threads_actual = common.set_threads(args.threads)
    print("mitsuba %s variant %s, drjit threads %d" % (mi.__version__, variant,
                                                      args.threads_actual), flush=True)
    os.makedirs(args.out, exist_ok=True)

    if args.selftest:
        doc = run_selftest(mi, args)
        return 0 if doc["all_ok"] else 1

    if not os.path.exists(args.scene):
        raise SystemExit("scene not found: %s (pass --scene)" % args.scene)
    objs = common.load_cornell(args.scene, os.path.join(args.out, "meshes"))
    t0 = time.perf_counter()
    if not args.skip_objects:
        run_objects(mi, args, objs)
    if not args.skip_image:
        run_image(mi, args, objs)
    print("total %.1fs" % (time.perf_counter() - t0))
    return 0


if __name__ == "__main__":
    sys.exit(main())
