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
//! edge-sign test. `intersect8_avx2` runs the same operations on eight triangles of a
//! [`TriBlock`] at once; lanes with an exactly zero f32 edge function are handed back to the
//! scalar test (its f64 fallback), so every answer is the scalar one to the bit.

use glam::{Vec3, Vec3A};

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
        let (kx, ky) = ([1, 2, 0][kz], [2, 0, 1][kz]);
        // Two 4-lane divisions instead of six scalar ones, the same bits (each lane is one
        // correctly rounded division); icosphere closest hit +1.6%, within noise.
        let dv = Vec3A::from(dir);
        let tiny = dv.abs().cmplt(Vec3A::splat(1e-20));
        let inv = Vec3A::ONE / Vec3A::select(tiny, Vec3A::splat(1e-20).copysign(dv), dv);
        let s = Vec3A::new(d[kx], d[ky], 1.0) / Vec3A::splat(d[kz]);
        PreparedRay {
            o: origin.to_array(),
            inv: inv.to_array(),
            s: s.to_array(),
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

/// `KZ` for [`intersect8_avx2`] (and [`intersect_axis`]): the projection axis read from the
/// ray at run time.
pub(crate) const AXIS_FROM_RAY: usize = 3;

/// [`intersect_k`] on axis `KZ`, or dispatching on the ray's axis for [`AXIS_FROM_RAY`].
#[inline(always)]
pub(crate) fn intersect_axis<const KZ: usize>(
    r: &PreparedRay,
    v: &[f32; 9],
    tmax: f32,
) -> Option<TriHit> {
    match KZ {
        0 => intersect_k::<0>(r, v, tmax),
        1 => intersect_k::<1>(r, v, tmax),
        2 => intersect_k::<2>(r, v, tmax),
        _ => intersect(r, v, tmax),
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

/// Eight triangles in structure-of-arrays form, `c[k][j]` = float `k` (as in [`pack`]) of
/// triangle `j`, so that [`intersect8_avx2`] loads each component of all eight with one aligned
/// load. The BVH stores each node's leaf triangles in whole blocks.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(32))]
pub(crate) struct TriBlock {
    pub c: [[f32; 8]; 9],
}

impl TriBlock {
    /// A block of unused lanes (NaN: such a lane never hits, though every caller masks it out).
    pub const EMPTY: TriBlock = TriBlock {
        c: [[f32::NAN; 8]; 9],
    };

    /// Triangle `j` in [`pack`] form.
    #[inline(always)]
    pub fn get(&self, j: usize) -> [f32; 9] {
        std::array::from_fn(|k| self.c[k][j])
    }

    /// Stores `t` as triangle `j`.
    pub fn set(&mut self, j: usize, t: &[f32; 9]) {
        for (k, &x) in t.iter().enumerate() {
            self.c[k][j] = x;
        }
    }
}

/// Per-lane outcome of [`intersect8_avx2`]: `hit` has bit `j` set when lane `j` hits in
/// `(0, tmax)` with parameter `t[j]` and barycentrics `u[j]`, `v[j]`; `exact` has bit `j` set
/// for lanes whose f32 edge functions had a zero and must be decided by the scalar test (its
/// f64 fallback). Only lanes in the `active` mask given are ever set.
#[cfg(target_arch = "x86_64")]
pub(crate) struct Hits8 {
    pub hit: u32,
    pub exact: u32,
    pub t: [f32; 8],
    pub u: [f32; 8],
    pub v: [f32; 8],
}

/// [`intersect_k`] on the eight triangles of `b` at once (the lanes in `active`), in AVX2 with
/// the same operations in the same order, so every lane that [`Hits8::hit`] reports carries the
/// scalar test's bits. FMA is never used here: the scalar test rounds each product.
///
/// `KZ` is the projection axis, or [`AXIS_FROM_RAY`]: then the axis is read from the ray and
/// picks the rows loaded (addresses, not code), so no dispatch on the axis precedes the call.
/// The tree's per-node calls take that (the branch predictor cannot learn the axis of
/// scattered rays; icosphere, paired medians of 8 runs: any hit +7-12%, closest hit +1-5%
/// against a test compiled per axis); the flat path, one dispatch a ray, compiles per axis.
#[cfg(target_arch = "x86_64")]
#[inline]
#[target_feature(enable = "avx2,fma")]
pub(crate) fn intersect8_avx2<const KZ: usize>(
    r: &PreparedRay,
    b: &TriBlock,
    active: u32,
    tmax: f32,
) -> Hits8 {
    use std::arch::x86_64::*;
    let kz = if KZ < 3 { KZ } else { r.kz.min(2) };
    let kx = if kz == 2 { 0 } else { kz + 1 };
    let ky = if kx == 2 { 0 } else { kx + 1 };
    // SAFETY: `TriBlock` is 32-byte aligned and each row is 8 f32s (32 bytes).
    #[allow(unsafe_code)]
    let ld = |k: usize| unsafe { _mm256_load_ps(b.c[k].as_ptr()) };
    let (ox, oy, oz) = (
        _mm256_set1_ps(r.o[kx]),
        _mm256_set1_ps(r.o[ky]),
        _mm256_set1_ps(r.o[kz]),
    );
    let (sx, sy, sz) = (
        _mm256_set1_ps(r.s[0]),
        _mm256_set1_ps(r.s[1]),
        _mm256_set1_ps(r.s[2]),
    );
    let az = _mm256_sub_ps(ld(kz), oz);
    let bz = _mm256_sub_ps(ld(3 + kz), oz);
    let cz = _mm256_sub_ps(ld(6 + kz), oz);
    let ax = _mm256_sub_ps(_mm256_sub_ps(ld(kx), ox), _mm256_mul_ps(sx, az));
    let ay = _mm256_sub_ps(_mm256_sub_ps(ld(ky), oy), _mm256_mul_ps(sy, az));
    let bx = _mm256_sub_ps(_mm256_sub_ps(ld(3 + kx), ox), _mm256_mul_ps(sx, bz));
    let by = _mm256_sub_ps(_mm256_sub_ps(ld(3 + ky), oy), _mm256_mul_ps(sy, bz));
    let cx = _mm256_sub_ps(_mm256_sub_ps(ld(6 + kx), ox), _mm256_mul_ps(sx, cz));
    let cy = _mm256_sub_ps(_mm256_sub_ps(ld(6 + ky), oy), _mm256_mul_ps(sy, cz));
    let u = _mm256_sub_ps(_mm256_mul_ps(cx, by), _mm256_mul_ps(cy, bx));
    let wv = _mm256_sub_ps(_mm256_mul_ps(ax, cy), _mm256_mul_ps(ay, cx));
    let w = _mm256_sub_ps(_mm256_mul_ps(bx, ay), _mm256_mul_ps(by, ax));
    let zero = _mm256_setzero_ps();
    let eq0 = _mm256_or_ps(
        _mm256_or_ps(
            _mm256_cmp_ps::<_CMP_EQ_OQ>(u, zero),
            _mm256_cmp_ps::<_CMP_EQ_OQ>(wv, zero),
        ),
        _mm256_cmp_ps::<_CMP_EQ_OQ>(w, zero),
    );
    let neg = _mm256_or_ps(
        _mm256_or_ps(
            _mm256_cmp_ps::<_CMP_LT_OQ>(u, zero),
            _mm256_cmp_ps::<_CMP_LT_OQ>(wv, zero),
        ),
        _mm256_cmp_ps::<_CMP_LT_OQ>(w, zero),
    );
    let pos = _mm256_or_ps(
        _mm256_or_ps(
            _mm256_cmp_ps::<_CMP_GT_OQ>(u, zero),
            _mm256_cmp_ps::<_CMP_GT_OQ>(wv, zero),
        ),
        _mm256_cmp_ps::<_CMP_GT_OQ>(w, zero),
    );
    let exact = _mm256_movemask_ps(eq0) as u32 & active;
    let inside = active & !exact & !(_mm256_movemask_ps(_mm256_and_ps(neg, pos)) as u32);
    if inside == 0 {
        return Hits8 {
            hit: 0,
            exact,
            t: [0.0; 8],
            u: [0.0; 8],
            v: [0.0; 8],
        };
    }
    let det = _mm256_add_ps(_mm256_add_ps(u, wv), w);
    let t_scaled = _mm256_mul_ps(
        _mm256_add_ps(
            _mm256_add_ps(_mm256_mul_ps(u, az), _mm256_mul_ps(wv, bz)),
            _mm256_mul_ps(w, cz),
        ),
        sz,
    );
    let inv_det = _mm256_div_ps(_mm256_set1_ps(1.0), det);
    let t = _mm256_mul_ps(t_scaled, inv_det);
    let ok = _mm256_and_ps(
        _mm256_and_ps(
            _mm256_cmp_ps::<_CMP_NEQ_OQ>(det, zero),
            _mm256_cmp_ps::<_CMP_GT_OQ>(t, zero),
        ),
        _mm256_cmp_ps::<_CMP_LT_OQ>(t, _mm256_set1_ps(tmax)),
    );
    let hit = inside & _mm256_movemask_ps(ok) as u32;
    let mut out = Hits8 {
        hit,
        exact,
        t: [0.0; 8],
        u: [0.0; 8],
        v: [0.0; 8],
    };
    if hit != 0 {
        // SAFETY: each destination holds 8 f32s; unaligned stores.
        #[allow(unsafe_code)]
        unsafe {
            _mm256_storeu_ps(out.t.as_mut_ptr(), t);
            _mm256_storeu_ps(out.u.as_mut_ptr(), _mm256_mul_ps(wv, inv_det));
            _mm256_storeu_ps(out.v.as_mut_ptr(), _mm256_mul_ps(w, inv_det));
        }
    }
    out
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

    /// The eight-wide test against the scalar one, lane by lane, to the bit: on small-integer
    /// triangles hit by rays from integer points (so edge functions are often exactly zero and
    /// the lanes go to the scalar fallback), random triangles and rays, axis-parallel rays,
    /// inactive lanes and a `tmax` that cuts hits off.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn eight_wide_test_matches_scalar_to_the_bit() {
        if !(std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")) {
            return;
        }
        let mut rng = crate::sampling::Rng::new(17);
        let small = |rng: &mut crate::sampling::Rng| (rng.next_u64() % 5) as f32 - 2.0;
        let (mut hits, mut exact) = (0usize, 0usize);
        for round in 0..4000 {
            let int = round % 2 == 0;
            let mut b = TriBlock::EMPTY;
            for j in 0..8 {
                let t: [f32; 9] = std::array::from_fn(|_| {
                    if int {
                        small(&mut rng)
                    } else {
                        rng.next_f64() as f32 * 2.0 - 1.0
                    }
                });
                b.set(j, &t);
            }
            let o = Vec3::from_array(std::array::from_fn(|_| {
                if int {
                    small(&mut rng) * 0.5
                } else {
                    rng.next_f64() as f32 * 4.0 - 2.0
                }
            }));
            let d = match round % 5 {
                0 => Vec3::Z,
                1 => -Vec3::X,
                _ => Vec3::from_array(std::array::from_fn(|_| rng.next_f64() as f32 - 0.5)),
            };
            let tmax = if round % 3 == 0 { 1.5 } else { f32::INFINITY };
            let r = PreparedRay::new(o, d, tmax);
            let active = (rng.next_u64() & 0xff) as u32 | 1;
            // SAFETY: AVX2 and FMA were detected above.
            #[allow(unsafe_code)]
            let h = unsafe { intersect8_avx2::<AXIS_FROM_RAY>(&r, &b, active, tmax) };
            // The per-axis instantiations (the flat path's) give the same lanes and bits.
            // SAFETY: AVX2 and FMA were detected above.
            #[allow(unsafe_code)]
            let per_axis = match r.kz {
                0 => unsafe { intersect8_avx2::<0>(&r, &b, active, tmax) },
                1 => unsafe { intersect8_avx2::<1>(&r, &b, active, tmax) },
                _ => unsafe { intersect8_avx2::<2>(&r, &b, active, tmax) },
            };
            assert_eq!((h.hit, h.exact), (per_axis.hit, per_axis.exact));
            for j in (0..8).filter(|&j| h.hit >> j & 1 == 1) {
                let bits = |x: &Hits8| (x.t[j].to_bits(), x.u[j].to_bits(), x.v[j].to_bits());
                assert_eq!(bits(&h), bits(&per_axis), "round {round} lane {j}");
            }
            assert_eq!(h.hit & h.exact, 0);
            assert_eq!((h.hit | h.exact) & !active, 0);
            for j in 0..8 {
                if active >> j & 1 == 0 || h.exact >> j & 1 == 1 {
                    exact += (h.exact >> j & 1) as usize;
                    continue;
                }
                let s = intersect(&r, &b.get(j), tmax)
                    .map(|(t, u, v)| (t.to_bits(), u.to_bits(), v.to_bits()));
                let w = (h.hit >> j & 1 == 1)
                    .then(|| (h.t[j].to_bits(), h.u[j].to_bits(), h.v[j].to_bits()));
                assert_eq!(s, w, "round {round} lane {j}");
                hits += s.is_some() as usize;
            }
        }
        assert!(
            hits > 400 && exact > 400,
            "{hits} hits, {exact} exact lanes"
        );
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
