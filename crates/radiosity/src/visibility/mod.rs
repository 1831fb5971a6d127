//! Ray queries against the scene's triangles: any-hit occlusion and closest hit, one at a time
//! or batched in parallel, and a conservative convex-region query for shaft culling.
//! Independent of the form-factor code so Monte Carlo methods and the renderer can cast rays
//! directly.
//!
//! Method: an 8-wide BVH built by obvhs (PLOC, Meister & Bittner 2018, with reinsertion,
//! collapsed to 8 wide by the CWBVH cost model of Ylitie, Karras & Laine, HPG 2017), stored with
//! exact f32 child boxes and traversed by our own loop with an 8-lane
//! node test (AVX2 when the CPU has it, chosen at run time) and the watertight ray-triangle test
//! of Woop, Benthin & Wald (JCGT 2013): a ray through an edge or vertex shared by two triangles
//! always hits one of them. Details and build parameters are in `bvh/mod.rs`; the brute-force
//! reference with identical answers is [`brute::BruteForce`].
//!
//! - Every triangle carries an id (the element or surface it belongs to); queries can ignore up
//!   to two ids, which is how a ray leaving an element never hits the element it leaves from.
//!   [`NO_ID`] in an ignore slot ignores nothing (even a triangle whose id is `NO_ID`).
//! - Faces are two-sided for visibility: a triangle blocks rays from both sides.
//! - Rays are f32; a hit counts when its parameter is in `(0, tmax)` (both ends excluded).
//! - Cost: build O(n log n), parallel; a query visits O(log n) nodes on typical scenes. Batched
//!   queries split the rays into chunks of 256 over rayon and allocate nothing per ray.
//! - Limits: triangles with a coordinate that is not finite in f32 are never hit nor reported.
//!   If `ids` is shorter than `triangles`, the extra triangles are dropped. The box test is
//!   conservative for ray origins within about 10^4 scene sizes of the scene.

pub mod brute;
mod bvh;
mod tri;
#[doc(hidden)]
pub mod workloads;

use glam::{DVec3, DVec4, Vec3};
use rayon::prelude::*;

/// A ray with a parametric range `(0, tmax)`; `dir` need not be normalised.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    /// Origin.
    pub origin: Vec3,
    /// Direction.
    pub dir: Vec3,
    /// Largest parameter counted as a hit (exclusive).
    pub tmax: f32,
}

impl Ray {
    /// The segment from `a` to `b` (parameter 1 at `b`).
    pub fn segment(a: DVec3, b: DVec3) -> Ray {
        Ray {
            origin: a.as_vec3(),
            dir: (b - a).as_vec3(),
            tmax: 1.0,
        }
    }
}

/// A closest hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// The id of the triangle hit (element or surface).
    pub id: u32,
    /// Index of the triangle in the build input.
    pub triangle: u32,
    /// Ray parameter.
    pub t: f32,
    /// Barycentric coordinate of vertex 1.
    pub u: f32,
    /// Barycentric coordinate of vertex 2.
    pub v: f32,
}

/// An id no triangle has: ignore nothing.
pub const NO_ID: u32 = u32::MAX;

/// Rays per rayon task in the batched queries.
pub const CHUNK: usize = 256;

/// The ray-query structure.
#[derive(Clone, Debug)]
pub struct Visibility {
    bvh: bvh::Bvh,
    n: usize,
}

impl Visibility {
    /// Builds over triangles, each with an id (`ids[k]` for `triangles[k]`).
    pub fn build(triangles: &[[DVec3; 3]], ids: &[u32]) -> Self {
        let n = triangles.len().min(ids.len());
        Visibility {
            bvh: bvh::Bvh::build(&triangles[..n], &ids[..n]),
            n,
        }
    }

    /// Number of triangles.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether there are no triangles.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Whether any triangle whose id is not in `ignore` is hit at a parameter in `(0, tmax)`.
    pub fn occluded(&self, ray: &Ray, ignore: [u32; 2]) -> bool {
        let r = tri::PreparedRay::new(ray.origin, ray.dir, ray.tmax);
        self.bvh.occluded(&r, ignore)
    }

    /// The nearest triangle whose id is not `ignore`, hit at a parameter in `(0, tmax)`.
    #[inline(always)]
    pub fn closest_hit(&self, ray: &Ray, ignore: u32) -> Option<Hit> {
        let r = tri::PreparedRay::new(ray.origin, ray.dir, ray.tmax);
        self.bvh.closest(&r, ignore).map(|h| self.hit(h))
    }

    #[inline]
    fn hit(&self, h: bvh::LeafHit) -> Hit {
        Hit {
            id: self.bvh.id(h.prim),
            triangle: self.bvh.orig(h.prim),
            t: h.t,
            u: h.u,
            v: h.v,
        }
    }

    /// [`Self::occluded`] for a run of rays on this thread (as one task of
    /// [`Self::occluded_batch`], for callers that make their rays chunk by chunk).
    pub fn occluded_chunk(&self, rays: &[Ray], ignore: &[[u32; 2]], out: &mut [bool]) {
        let n = rays.len().min(ignore.len()).min(out.len());
        self.bvh
            .occluded_chunk(&rays[..n], &ignore[..n], &mut out[..n]);
    }

    /// [`Self::occluded`] for many rays in parallel: `out[k]` for `rays[k]` with `ignore[k]`
    /// (up to the shortest of the three slices).
    pub fn occluded_batch(&self, rays: &[Ray], ignore: &[[u32; 2]], out: &mut [bool]) {
        let n = rays.len().min(ignore.len()).min(out.len());
        out[..n]
            .par_chunks_mut(CHUNK)
            .zip(rays[..n].par_chunks(CHUNK))
            .zip(ignore[..n].par_chunks(CHUNK))
            .for_each(|((o, r), ig)| self.bvh.occluded_chunk(r, ig, o));
    }

    /// [`Self::closest_hit`] for a run of rays on this thread (one call into the traversal
    /// for the lot: cheaper than a call per ray), `out[k]` for `rays[k]` with `ignore[k]` (up to
    /// the shortest of the three slices).
    pub fn closest_hit_chunk(&self, rays: &[Ray], ignore: &[u32], out: &mut [Option<Hit>]) {
        // Small runs: the leaf-hit buffer is initialised per run.
        const RUN: usize = 64;
        let n = rays.len().min(ignore.len()).min(out.len());
        for ((o, r), ig) in out[..n]
            .chunks_mut(RUN)
            .zip(rays[..n].chunks(RUN))
            .zip(ignore[..n].chunks(RUN))
        {
            let mut leaf = [None; RUN];
            let leaf = &mut leaf[..o.len()];
            self.bvh.closest_chunk(r, ig, leaf);
            for (dst, src) in o.iter_mut().zip(leaf.iter()) {
                *dst = src.map(|h| self.hit(h));
            }
        }
    }

    /// [`Self::closest_hit`] for many rays in parallel: `out[k]` for `rays[k]` with
    /// `ignore[k]` (up to the shortest of the three slices).
    pub fn closest_hit_batch(&self, rays: &[Ray], ignore: &[u32], out: &mut [Option<Hit>]) {
        let n = rays.len().min(ignore.len()).min(out.len());
        out[..n]
            .par_chunks_mut(CHUNK)
            .zip(rays[..n].par_chunks(CHUNK))
            .zip(ignore[..n].par_chunks(CHUNK))
            .for_each(|((o, r), ig)| self.closest_hit_chunk(r, ig, o));
    }

    /// Conservative convex-region query: whether any triangle whose id is not in `ignore` may
    /// intersect the region `{x : n.x + d >= 0 for every plane (n, d)}`, `planes[k] = (n.x, n.y,
    /// n.z, d)` (`n` need not be unit length; the kept side is where `n.x + d >= 0`).
    ///
    /// A triangle counts unless all three of its vertices are strictly outside one single plane
    /// (`n.v + d < 0`), so the answer may include triangles that miss the region near its edges
    /// and corners, but never leaves out one that touches it. No planes: the whole space.
    /// BVH nodes whose box lies entirely outside one plane are skipped. Exact in f64 on the input
    /// vertices.
    pub fn any_in_convex(&self, planes: &[DVec4], ignore: [u32; 2]) -> bool {
        self.bvh.convex(planes, ignore, |_| true)
    }

    /// Like [`Self::any_in_convex`], appending to `out` the build-input indices of every
    /// reported triangle (in no particular order; `out` is cleared first).
    pub fn collect_in_convex(&self, planes: &[DVec4], ignore: [u32; 2], out: &mut Vec<u32>) {
        out.clear();
        self.bvh.convex(planes, ignore, |k| {
            out.push(k);
            false
        });
    }
}

/// Packs a triangle for [`ray_hits_any`].
pub fn pack_triangle(t: &[DVec3; 3]) -> [f32; 9] {
    tri::pack(t)
}

/// Whether `ray` hits any of `triangles` (packed with [`pack_triangle`]) at a parameter in
/// `(0, tmax)`, with the same watertight test as the BVH. For a handful of triangles already
/// known to be the only candidates (shaft culling) this beats a traversal.
pub fn ray_hits_any(ray: &Ray, triangles: &[[f32; 9]]) -> bool {
    ray_first_hit(ray, triangles).is_some()
}

/// The index of the first of `triangles` (in slice order) that `ray` hits at a parameter in
/// `(0, tmax)`, as [`ray_hits_any`]; the projection axis is dispatched once per ray.
pub fn ray_first_hit(ray: &Ray, triangles: &[[f32; 9]]) -> Option<usize> {
    let r = tri::PreparedRay::new(ray.origin, ray.dir, ray.tmax);
    fn first<const KZ: usize>(r: &tri::PreparedRay, triangles: &[[f32; 9]]) -> Option<usize> {
        triangles.iter().position(|t| {
            tri::intersect_k::<KZ>(r, t, r.tmax).is_some_and(|(tt, _, _)| tt > 0.0 && tt < r.tmax)
        })
    }
    match r.kz {
        0 => first::<0>(&r, triangles),
        1 => first::<1>(&r, triangles),
        _ => first::<2>(&r, triangles),
    }
}

#[cfg(test)]
mod tests {
    use super::brute::BruteForce;
    use super::workloads::{icosphere, Rng};
    use super::*;
    use proptest::prelude::*;

    fn v3(a: [f64; 3]) -> DVec3 {
        DVec3::from_array(a)
    }

    /// Closest hits agree: same triangle, or (a tie) the same parameter; t within 1e-5 relative.
    fn same_hit(a: Option<Hit>, b: Option<Hit>) -> bool {
        match (a, b) {
            (None, None) => true,
            (Some(a), Some(b)) => {
                let close = (a.t - b.t).abs() <= 1e-5 * a.t.abs().max(b.t.abs());
                a.t == b.t || (a.triangle == b.triangle && a.id == b.id && close)
            }
            _ => false,
        }
    }

    fn arb_tri() -> impl Strategy<Value = [DVec3; 3]> {
        let p = || prop::array::uniform3(-2.0f64..2.0);
        (p(), p(), p()).prop_map(|(a, b, c)| [v3(a), v3(b), v3(c)])
    }

    fn arb_ray() -> impl Strategy<Value = Ray> {
        (
            prop::array::uniform3(-3.0f32..3.0),
            prop::array::uniform3(-1.0f32..1.0),
            prop_oneof![Just(f32::INFINITY), 0.1f32..8.0],
        )
            .prop_map(|(o, d, tmax)| Ray {
                origin: Vec3::from_array(o),
                dir: Vec3::from_array(d),
                tmax,
            })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        #[test]
        fn bvh_equals_brute_force(
            tris in prop::collection::vec(arb_tri(), 1..120),
            idseed in any::<u64>(),
            rays in prop::collection::vec(arb_ray(), 1..64),
        ) {
            let mut rng = Rng::new(idseed);
            let ids: Vec<u32> = (0..tris.len()).map(|_| rng.below(6) as u32).collect();
            let vis = Visibility::build(&tris, &ids);
            let bf = BruteForce::build(&tris, &ids);
            let ig1: Vec<u32> = rays.iter().map(|_| if rng.below(2) == 0 { NO_ID } else { rng.below(6) as u32 }).collect();
            let ig2: Vec<[u32; 2]> = ig1.iter().map(|&a| [a, rng.below(8) as u32]).collect();
            let mut occ = vec![false; rays.len()];
            let mut hits = vec![None; rays.len()];
            vis.occluded_batch(&rays, &ig2, &mut occ);
            vis.closest_hit_batch(&rays, &ig1, &mut hits);
            for (k, r) in rays.iter().enumerate() {
                let want_occ = bf.occluded(r, ig2[k]);
                prop_assert_eq!(vis.occluded(r, ig2[k]), want_occ);
                prop_assert_eq!(occ[k], want_occ);
                let want = bf.closest_hit(r, ig1[k]);
                let got = vis.closest_hit(r, ig1[k]);
                prop_assert!(same_hit(got, want), "ray {:?}: bvh {:?} brute {:?}", r, got, want);
                prop_assert_eq!(hits[k], got);
                // The closest hit decides occlusion with the same single id ignored.
                prop_assert_eq!(vis.occluded(r, [ig1[k], ig1[k]]), got.is_some());
            }
        }

        #[test]
        fn convex_query_equals_brute_filter(
            tris in prop::collection::vec(arb_tri(), 1..150),
            planes in prop::collection::vec(
                (prop::array::uniform3(-1.0f64..1.0), -1.5f64..1.5), 0..6),
            ig in prop::array::uniform2(0u32..8),
        ) {
            let ids: Vec<u32> = (0..tris.len() as u32).map(|k| k % 7).collect();
            let planes: Vec<DVec4> = planes.iter().map(|(n, d)| v3(*n).extend(*d)).collect();
            let vis = Visibility::build(&tris, &ids);
            let bf = BruteForce::build(&tris, &ids);
            let mut got = Vec::new();
            vis.collect_in_convex(&planes, ig, &mut got);
            let mut want = Vec::new();
            bf.collect_in_convex(&planes, ig, &mut want);
            got.sort_unstable();
            prop_assert_eq!(&got, &want);
            prop_assert_eq!(vis.any_in_convex(&planes, ig), !want.is_empty());
        }
    }

    /// A grid of `n x n` quads in the plane z = 0.3 over an irregular (non-dyadic) lattice,
    /// each split into two triangles along alternating diagonals.
    fn grid(n: usize) -> (Vec<[DVec3; 3]>, Vec<DVec3>) {
        let p = |i: usize, j: usize| {
            let x = i as f64 / n as f64 * 1.37 + 0.011 * ((i * 7 + j * 3) % 5) as f64;
            let y = j as f64 / n as f64 * 0.93 + 0.013 * ((i * 5 + j * 11) % 7) as f64;
            DVec3::new(x - 0.4, y + 0.17, 0.3)
        };
        let mut tris = Vec::new();
        let mut interior = Vec::new();
        for i in 0..n {
            for j in 0..n {
                let (a, b, c, d) = (p(i, j), p(i + 1, j), p(i + 1, j + 1), p(i, j + 1));
                if (i + j) % 2 == 0 {
                    tris.push([a, b, c]);
                    tris.push([a, c, d]);
                } else {
                    tris.push([a, b, d]);
                    tris.push([b, c, d]);
                }
                if i > 0 && j > 0 {
                    interior.push(a);
                    interior.push((a + b) * 0.5);
                    interior.push((a + d) * 0.5);
                    interior.push((a + c) * 0.5);
                    interior.push((b + d) * 0.5);
                }
            }
        }
        (tris, interior)
    }

    #[test]
    fn rays_through_shared_edges_and_vertices_never_leak() {
        let (mut tris, mut targets) = grid(12);
        // A fan of 17 thin triangles around one vertex, in another plane.
        let c = DVec3::new(0.3, -1.1, 0.71);
        let ring = |k: usize| {
            let a = k as f64 / 17.0 * std::f64::consts::TAU;
            c + DVec3::new(a.cos() * 0.5, a.sin() * 0.5, 0.0)
        };
        for k in 0..17 {
            tris.push([c, ring(k), ring(k + 1)]);
            targets.push(c);
            targets.push((c + ring(k)) * 0.5);
            targets.push(c * 0.25 + ring(k) * 0.75);
        }
        assert_no_leaks(&tris, &targets);
        // A small grid: traced without the tree (the flat path), eight triangles at a time.
        let (tris, targets) = grid(3);
        assert!(tris.len() <= 48);
        assert_no_leaks(&tris, &targets);
    }

    /// Rays aimed at `targets` (vertices and edge points of `tris`) from all sides all hit.
    fn assert_no_leaks(tris: &[[DVec3; 3]], targets: &[DVec3]) {
        let ids: Vec<u32> = (0..tris.len() as u32).collect();
        let vis = Visibility::build(tris, &ids);
        let bf = BruteForce::build(tris, &ids);
        let mut rng = Rng::new(7);
        let mut rays = Vec::new();
        for &t in targets {
            for _ in 0..24 {
                // Origins on both sides, at grazing and steep angles.
                let mut o = t + rng.dir() * (0.05 + 3.0 * rng.f64());
                if (o.z - t.z).abs() < 1e-3 {
                    o.z += 0.01;
                }
                let dir = (t - o).as_vec3();
                rays.push(Ray {
                    origin: o.as_vec3(),
                    dir: dir * 1.5,
                    tmax: f32::INFINITY,
                });
                // Exactly at an f32 vertex/edge point when the origin is f32 too.
                rays.push(Ray {
                    origin: o.as_vec3(),
                    dir: t.as_vec3() - o.as_vec3(),
                    tmax: 2.0,
                });
            }
        }
        let mut occ = vec![false; rays.len()];
        vis.occluded_batch(&rays, &vec![[NO_ID; 2]; rays.len()], &mut occ);
        let leaks = occ.iter().filter(|&&h| !h).count();
        assert_eq!(leaks, 0, "{leaks} of {} rays leaked through", rays.len());
        for r in rays.iter().step_by(7) {
            assert!(vis.closest_hit(r, NO_ID).is_some());
            assert!(bf.closest_hit(r, NO_ID).is_some());
        }
    }

    #[test]
    fn closed_icosphere_is_watertight_and_distances_are_right() {
        // Level 3: 1280 triangles; rays from inside aimed exactly at vertices and edge points.
        let tris = icosphere(3);
        assert_eq!(tris.len(), 1280);
        let ids: Vec<u32> = (0..tris.len() as u32).collect();
        let vis = Visibility::build(&tris, &ids);
        // Inscribed radius: distance from the centre to the nearest face plane.
        let r_in = tris
            .iter()
            .map(|t| (t[1] - t[0]).cross(t[2] - t[0]).normalize().dot(t[0]).abs())
            .fold(1.0f64, f64::min);
        let mut rng = Rng::new(11);
        let mut n = 0;
        for t in &tris {
            for target in [t[0], (t[0] + t[1]) * 0.5, (t[1] + t[2]) * 0.5] {
                let o = rng.dir() * 0.6 * rng.f64();
                let ray = Ray {
                    origin: o.as_vec3(),
                    dir: (target - o).as_vec3(),
                    tmax: f32::INFINITY,
                };
                let h = vis
                    .closest_hit(&ray, NO_ID)
                    .expect("a closed mesh catches every ray");
                let p = o + (target - o) * h.t as f64;
                let r = p.length();
                assert!(r > r_in - 1e-5 && r < 1.0 + 1e-5, "hit radius {r}");
                n += 1;
            }
        }
        assert_eq!(n, 3 * 1280);
        // Uniform rays from the centre: all hit, and t * |d| lies between r_in and 1.
        for _ in 0..2000 {
            let d = rng.dir();
            let ray = Ray {
                origin: Vec3::ZERO,
                dir: d.as_vec3(),
                tmax: f32::INFINITY,
            };
            let h = vis.closest_hit(&ray, NO_ID).expect("hit");
            assert!(h.t as f64 > r_in - 1e-5 && (h.t as f64) < 1.0 + 1e-5);
            // The hit point lies on the reported triangle (barycentrics).
            let tri = tris[h.triangle as usize];
            let bary =
                tri[0] * (1.0 - h.u - h.v) as f64 + tri[1] * h.u as f64 + tri[2] * h.v as f64;
            assert!((bary - d * h.t as f64).length() < 1e-5);
        }
    }

    #[test]
    fn ignore_ids_skip_the_named_triangles_only() {
        // Three parallel unit squares at z = 1, 2, 3 with ids 10, 20, NO_ID.
        let sq = |z: f64| {
            let p = |x: f64, y: f64| DVec3::new(x, y, z);
            [
                [p(0., 0.), p(1., 0.), p(1., 1.)],
                [p(0., 0.), p(1., 1.), p(0., 1.)],
            ]
        };
        let tris: Vec<[DVec3; 3]> = [sq(1.0), sq(2.0), sq(3.0)].concat();
        let ids = [10, 10, 20, 20, NO_ID, NO_ID];
        let vis = Visibility::build(&tris, &ids);
        let ray = Ray {
            origin: Vec3::new(0.3, 0.6, 0.0),
            dir: Vec3::Z,
            tmax: f32::INFINITY,
        };
        let h = |ig| vis.closest_hit(&ray, ig).map(|h| (h.id, h.t));
        assert_eq!(h(NO_ID), Some((10, 1.0)));
        assert_eq!(h(10), Some((20, 2.0)));
        assert_eq!(h(20), Some((10, 1.0)));
        assert!(
            vis.occluded(&ray, [10, 20]),
            "the NO_ID square still blocks"
        );
        let short = Ray { tmax: 2.5, ..ray };
        assert!(!vis.occluded(&short, [10, 20]));
        assert!(vis.occluded(&short, [10, NO_ID]));
        // The segment from square 10 to square 20 is free once both ends are ignored.
        let seg = Ray::segment(DVec3::new(0.5, 0.5, 1.0), DVec3::new(0.25, 0.75, 2.0));
        assert!(!vis.occluded(&seg, [10, 20]));
        assert!(vis.occluded(
            &Ray::segment(DVec3::new(0.5, 0.5, 0.5), DVec3::new(0.5, 0.5, 2.0)),
            [20, NO_ID]
        ));
    }

    #[test]
    fn empty_and_single_triangle_scenes() {
        let empty = Visibility::build(&[], &[]);
        assert!(empty.is_empty());
        let ray = Ray {
            origin: Vec3::new(0.2, 0.2, 1.0),
            dir: -Vec3::Z,
            tmax: f32::INFINITY,
        };
        assert!(!empty.occluded(&ray, [NO_ID; 2]));
        assert!(empty.closest_hit(&ray, NO_ID).is_none());
        assert!(!empty.any_in_convex(&[], [NO_ID; 2]));
        let one = Visibility::build(&[[DVec3::ZERO, DVec3::X, DVec3::Y]], &[3]);
        assert_eq!(one.len(), 1);
        let h = one.closest_hit(&ray, NO_ID).expect("hit");
        assert_eq!((h.id, h.triangle), (3, 0));
        assert!((h.t - 1.0).abs() < 1e-6);
        assert!(one.closest_hit(&ray, 3).is_none());
        let mut out = Vec::new();
        one.collect_in_convex(&[DVec4::new(0.0, 0.0, 1.0, 0.0)], [NO_ID; 2], &mut out);
        assert_eq!(out, vec![0], "touching the plane z >= 0 counts");
        assert!(!one.any_in_convex(&[DVec4::new(0.0, 0.0, 1.0, -1e-9)], [NO_ID; 2]));
    }

    /// The Monte Carlo workload: in a closed box every cosine ray hits another surface (never
    /// its own), leaves the front of its element, and `cos` averages 2/3 (a cosine-distributed
    /// direction has `E[cos] = 2/3`).
    #[test]
    fn cosine_rays_in_a_closed_box_all_hit_other_surfaces() {
        let scene = crate::testing::closed_box(DVec3::new(1.0, 2.0, 1.5), 0.5, 0.0);
        let mesh = crate::Mesh::subdivide(&scene, crate::MeshParams::Elements(200)).expect("mesh");
        let (st, sid) = mesh.surface_triangles();
        let vis = Visibility::build(&st, &sid);
        let (rays, ignore) = super::workloads::cosine_rays(&mesh, 64, 1);
        assert_eq!(rays.len(), 64 * mesh.len());
        let mut cos_sum = 0.0;
        for (k, (r, &ig)) in rays.iter().zip(&ignore).enumerate() {
            let e = k / 64;
            let c = mesh.normal[e].dot(r.dir.as_dvec3());
            assert!(c >= 0.0, "ray {k} leaves the back of element {e}");
            cos_sum += c;
            let h = vis
                .closest_hit(r, ig)
                .expect("a closed box catches every ray");
            assert_ne!(h.id, ig);
        }
        let mean = cos_sum / rays.len() as f64;
        assert!((mean - 2.0 / 3.0).abs() < 0.005, "{mean}");
    }

    #[test]
    fn shadow_rays_in_the_cornell_box_match_brute_force() {
        let mesh = crate::Mesh::subdivide(
            &crate::testing::cornell_box(),
            crate::MeshParams::Elements(300),
        )
        .expect("mesh");
        let (st, sid) = mesh.surface_triangles();
        let (et, eid) = mesh.triangles();
        let (rays, pe, ps) = super::workloads::shadow_rays(&mesh, 3000, 5);
        for (t, i, ig) in [(&st, &sid, &ps), (&et, &eid, &pe)] {
            let vis = Visibility::build(t, i);
            let bf = BruteForce::build(t, i);
            let mut occ = vec![false; rays.len()];
            vis.occluded_batch(&rays, ig, &mut occ);
            let mut blocked = 0;
            for k in 0..rays.len() {
                assert_eq!(occ[k], bf.occluded(&rays[k], ig[k]), "ray {k}");
                blocked += occ[k] as usize;
            }
            // The two blocks hide part of the box from itself, but most pairs see each other.
            assert!(blocked > 0 && blocked < rays.len() / 2, "{blocked}");
        }
    }
}
