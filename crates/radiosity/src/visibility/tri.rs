//! Watertight ray-triangle intersection (Woop, Benthin & Wald, "Watertight Ray/Triangle
//! Intersection", JCGT 2(1), 2013).
//!
//! The ray is prepared once: the axis `kz` of the largest direction component becomes the
//! projection axis and a shear maps the direction onto +z. Every triangle vertex is translated to
//! the ray origin and sheared the same way, so the 2D edge functions of an edge shared by two
//! triangles are computed from bit-identical inputs and differ only in sign: a ray through a shared
//! edge or vertex hits at least one of the triangles. Edge functions that are exactly zero are
//! recomputed in f64 (the paper's fallback) so the sign is exact.
//!
//! The test is two-sided (every face blocks light from both sides), so the paper's axis swap that
//! preserves winding is not needed: swapping x and y only negates U, V, W and det together.
//!
//! Cost: about 30 flops and one division per candidate; no branches on the vertex data except the
//! edge-sign test.

use glam::Vec3;

/// A ray prepared for the triangle test and the node test.
#[derive(Clone, Copy, Debug)]
pub(crate) struct PreparedRay {
    /// Origin.
    pub o: [f32; 3],
    /// Reciprocal direction, components of magnitude below 1e-20 clamped to +-1e-20 first.
    pub inv: [f32; 3],
    /// Shear constants `[sx, sy, sz]`: `d[kx]/d[kz]`, `d[ky]/d[kz]`, `1/d[kz]`.
    pub s: [f32; 3],
    /// The largest-magnitude axis of the direction.
    pub kz: usize,
    /// Largest parameter counted as a hit (exclusive).
    pub tmax: f32,
}

impl PreparedRay {
    #[inline(always)]
    pub fn new(origin: Vec3, dir: Vec3, tmax: f32) -> Self {
        let d = dir.to_array();
        let a = dir.abs();
        let kz = if a.x >= a.y && a.x >= a.z {
            0
        } else if a.y >= a.z {
            1
        } else {
            2
        };
        let kx = (kz + 1) % 3;
        let ky = (kz + 2) % 3;
        let inv = d.map(|c| {
            let c = if c.abs() < 1e-20 {
                1e-20f32.copysign(c)
            } else {
                c
            };
            1.0 / c
        });
        PreparedRay {
            o: origin.to_array(),
            inv,
            s: [d[kx] / d[kz], d[ky] / d[kz], 1.0 / d[kz]],
            kz,
            tmax,
        }
    }
}

/// Result of a successful test: `(t, u, v)` with `u`, `v` the barycentrics of vertices 1 and 2.
pub(crate) type TriHit = (f32, f32, f32);

/// The watertight test against triangle `v` (9 floats: v0, v1, v2), specialised on the
/// projection axis `KZ` so that all component indices are constants. Returns the hit when its
/// parameter lies in `(0, tmax)`.
#[inline(always)]
pub(crate) fn intersect_k<const KZ: usize>(
    r: &PreparedRay,
    v: &[f32; 9],
    tmax: f32,
) -> Option<TriHit> {
    let kx = (KZ + 1) % 3;
    let ky = (KZ + 2) % 3;
    let [sx, sy, sz] = r.s;
    let o = r.o;
    // Translate to the origin.
    let ax = v[kx] - o[kx];
    let ay = v[ky] - o[ky];
    let az = v[KZ] - o[KZ];
    let bx = v[3 + kx] - o[kx];
    let by = v[3 + ky] - o[ky];
    let bz = v[3 + KZ] - o[KZ];
    let cx = v[6 + kx] - o[kx];
    let cy = v[6 + ky] - o[ky];
    let cz = v[6 + KZ] - o[KZ];
    // Shear.
    let ax = ax - sx * az;
    let ay = ay - sy * az;
    let bx = bx - sx * bz;
    let by = by - sy * bz;
    let cx = cx - sx * cz;
    let cy = cy - sy * cz;
    // Scaled barycentrics (2D edge functions).
    let mut u = cx * by - cy * bx;
    let mut w_v = ax * cy - ay * cx;
    let mut w = bx * ay - by * ax;
    if u == 0.0 || w_v == 0.0 || w == 0.0 {
        let (ax, ay, bx, by, cx, cy) = (
            ax as f64, ay as f64, bx as f64, by as f64, cx as f64, cy as f64,
        );
        u = (cx * by - cy * bx) as f32;
        w_v = (ax * cy - ay * cx) as f32;
        w = (bx * ay - by * ax) as f32;
    }
    let neg = u < 0.0 || w_v < 0.0 || w < 0.0;
    let pos = u > 0.0 || w_v > 0.0 || w > 0.0;
    if neg && pos {
        return None;
    }
    let det = u + w_v + w;
    if det == 0.0 {
        return None;
    }
    let t_scaled = (u * az + w_v * bz + w * cz) * sz;
    let inv_det = 1.0 / det;
    let t = t_scaled * inv_det;
    // Written so that NaN fails.
    if t > 0.0 && t < tmax {
        Some((t, w_v * inv_det, w * inv_det))
    } else {
        None
    }
}

/// [`intersect_k`] dispatching on the ray's projection axis (for the brute-force reference and
/// one-off tests).
#[inline]
pub(crate) fn intersect(r: &PreparedRay, v: &[f32; 9], tmax: f32) -> Option<TriHit> {
    match r.kz {
        0 => intersect_k::<0>(r, v, tmax),
        1 => intersect_k::<1>(r, v, tmax),
        _ => intersect_k::<2>(r, v, tmax),
    }
}

/// Packs a triangle into 9 floats.
#[inline]
pub(crate) fn pack(t: &[glam::DVec3; 3]) -> [f32; 9] {
    let a = t[0].as_vec3();
    let b = t[1].as_vec3();
    let c = t[2].as_vec3();
    [a.x, a.y, a.z, b.x, b.y, b.z, c.x, c.y, c.z]
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    fn tri() -> [f32; 9] {
        pack(&[
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(1.0, 0.0, 0.0),
            DVec3::new(0.0, 1.0, 0.0),
        ])
    }

    #[test]
    fn hit_parameter_and_barycentrics_are_exact_for_a_simple_case() {
        let r = PreparedRay::new(Vec3::new(0.25, 0.5, 2.0), Vec3::new(0.0, 0.0, -1.0), 10.0);
        let (t, u, v) = intersect(&r, &tri(), r.tmax).unwrap();
        assert!((t - 2.0).abs() < 1e-6);
        // Point = (1-u-v) v0 + u v1 + v v2 = (u, v, 0).
        assert!((u - 0.25).abs() < 1e-6);
        assert!((v - 0.5).abs() < 1e-6);
    }

    #[test]
    fn two_sided_and_range_exclusive() {
        let up = PreparedRay::new(Vec3::new(0.25, 0.25, -1.0), Vec3::new(0.0, 0.0, 1.0), 10.0);
        assert!(
            intersect(&up, &tri(), up.tmax).is_some(),
            "back side blocks too"
        );
        // tmax exactly at the hit is excluded; behind the origin is excluded.
        assert!(intersect(&up, &tri(), 1.0).is_none());
        let away = PreparedRay::new(Vec3::new(0.25, 0.25, 1.0), Vec3::new(0.0, 0.0, 1.0), 10.0);
        assert!(intersect(&away, &tri(), away.tmax).is_none());
    }

    #[test]
    fn misses_outside_and_parallel() {
        let r = PreparedRay::new(Vec3::new(0.75, 0.75, 1.0), Vec3::new(0.0, 0.0, -1.0), 10.0);
        assert!(intersect(&r, &tri(), r.tmax).is_none());
        let p = PreparedRay::new(Vec3::new(-1.0, 0.2, 0.0), Vec3::new(1.0, 0.0, 0.0), 10.0);
        assert!(
            intersect(&p, &tri(), p.tmax).is_none(),
            "in-plane ray: det = 0"
        );
        let z = PreparedRay::new(Vec3::new(0.2, 0.2, 1.0), Vec3::ZERO, 10.0);
        assert!(
            intersect(&z, &tri(), z.tmax).is_none(),
            "zero direction never hits"
        );
    }
}
