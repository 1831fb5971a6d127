//! Visibility between two elements: shaft culling, then stratified shadow rays.
//!
//! The shaft is the convex hull of the two polygons (Haines & Wallace 1994 bound it with planes
//! of the two boxes; we use the exact hull planes: every plane through an edge of one polygon
//! and a vertex of the other, or through either polygon, that has all vertices on one side).
//! Occluder triangles come from a [`Visibility`] built over the scene's surfaces (ids = surface
//! ids); the two surfaces the elements lie on are ignored (a planar surface cannot occlude
//! itself). A candidate survives if it is not entirely outside one hull plane (BVH traversal)
//! and the shaft's vertices are not all on one side of its own plane (touching allowed). No candidate:
//! the pair is fully visible, exactly, with no ray cast.
//!
//! Otherwise visibility is estimated in the spirit of Wallace, Elmquist & Haines (1989):
//! `n x n` jittered stratified points on each element, a shadow ray for every pair of points,
//! and each ray weighted by the point-to-point kernel cos cos / r^2, so the fraction is
//! `V = sum K v / sum K` in [0, 1]. The form factor is then the exact unoccluded one times V:
//! never larger than the unoccluded factor, and symmetric (one value per unordered pair).
//! Samples are a pure function of the pair and the seed: runs are reproducible in parallel.
//!
//! ## Cost (what is computed once, what per pair)
//!
//! - [`PairCuller`] (built once per mesh, used by `exact`): for every element and occluder
//!   triangle, whether the element has a vertex below or above the triangle's plane, as bit
//!   masks. The plane test (step 2 of [`may_be_occluded`]) is then a few word operations per
//!   pair and the box test (step 1) runs on the few triangles left, instead of a BVH query and
//!   a plane test per candidate: the same candidates, checked pair by pair by the test
//!   `culler_matches_the_bvh_path`. [`may_be_occluded`] (BVH) remains for arbitrary polygons
//!   (`adaptive`'s sub-pairs) and scenes with more than [`PairCuller::MAX_TRIANGLES`].
//! - The hull planes ([`for_each_hull_plane`]) come from 2D projections per edge, and each one
//!   culls the candidates as soon as it is found; the construction stops when none is left.
//! - Shadow rays test the survivors directly ([`crate::visibility::ray_first_hit`]), the
//!   triangle that stopped the last ray first.
//!
//! Measured (callgrind, `view-factors --elements 2000 --group-by element`, built-in Cornell box,
//! 2,003 elements, 38 occluder triangles, one thread): 1.39 M facing pairs, 0.86 M with
//! candidates after steps 1-2 (7.7 per pair), 0.56 M after the hull (4.3 per pair), 9 M rays.
//! Shaft culling went from 19.7 G instructions (BVH query, plane tests, hull planes) to 7.2 G.
//! Tried and dropped (more instructions, same answers): 16-ray packets against each blocker in
//! structure-of-arrays lanes (the lanes vectorise, but lose the any-hit early exit); skipping
//! the triangle test when both ends of a ray lie on one side of the blocker's plane (most
//! survivors' planes are crossed by the rays).

use crate::geometry;
use crate::sampling::{self, Rng};
use crate::visibility::{Ray, Visibility};
use glam::{DVec3, DVec4};

/// Scene geometry for occlusion tests: a [`Visibility`] over the surfaces' triangles (ids =
/// surface ids) and those triangles, for exact plane tests.
pub struct Occluders {
    /// The ray-query structure (ids = surface ids).
    pub vis: Visibility,
    /// Its triangles, in build order.
    pub triangles: Vec<[DVec3; 3]>,
    /// Size of the scene (bounding-box diagonal), for tolerances.
    pub scale: f64,
    /// Shadow rays cast so far through this structure (for statistics).
    pub rays_cast: std::sync::atomic::AtomicU64,
    /// The triangles packed for direct ray tests.
    packed: Vec<[f32; 9]>,
    /// The surface id of each triangle.
    ids: Vec<u32>,
}

impl Occluders {
    /// Builds the occluders of a mesh from its unmeshed surfaces.
    pub fn from_mesh(mesh: &crate::mesh::Mesh) -> Self {
        let (triangles, ids) = mesh.surface_triangles();
        let vis = Visibility::build(&triangles, &ids);
        let (lo, hi) = triangles.iter().flatten().fold(
            (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        );
        let scale = if lo.x.is_finite() {
            (hi - lo).length()
        } else {
            1.0
        };
        let packed = triangles
            .iter()
            .map(crate::visibility::pack_triangle)
            .collect();
        Occluders {
            vis,
            triangles,
            scale,
            rays_cast: Default::default(),
            packed,
            ids,
        }
    }
}

/// Planes (n, d), inside where `n . x + d >= -eps`, of the convex hull of two convex polygons.
/// `out` is cleared first.
///
/// The candidates are the planes of the two polygons and every plane through an edge of one
/// and a vertex of the other, kept when all vertices lie on one side (within `eps`). Per edge
/// `(a, b)` of a polygon with unit normal `n`, the vertices are projected once onto the plane
/// perpendicular to the edge (2D coordinates along `(b - a) x n` and `n`), where the plane
/// through the edge and a vertex `c` is the line through the origin and `c`: each candidate
/// costs 2D cross products instead of a 3D normal and 3D distances (a quarter of the work of
/// [`hull_planes_direct`], which gives the same planes to rounding and serves polygons with
/// more than 16 vertices or a degenerate one).
pub fn hull_planes(p: &[DVec3], q: &[DVec3], eps: f64, out: &mut Vec<DVec4>) {
    out.clear();
    for_each_hull_plane(p, q, eps, |plane| {
        push_plane(out, plane, eps);
        false
    });
}

/// Calls `f` on every plane of [`hull_planes`] (the polygons' own planes first; duplicates
/// not removed) until it returns `true` (stop); returns whether it stopped.
pub fn for_each_hull_plane(
    p: &[DVec3],
    q: &[DVec3],
    eps: f64,
    mut f: impl FnMut(DVec4) -> bool,
) -> bool {
    let np = geometry::normal(p);
    let nq = geometry::normal(q);
    if p.len().max(q.len()) > 16
        || p.len() < 3
        || q.len() < 3
        || np == DVec3::ZERO
        || nq == DVec3::ZERO
    {
        let mut planes = Vec::new();
        hull_planes_direct(p, q, eps, &mut planes);
        return planes.into_iter().any(f);
    }
    for (s, ns) in [(p, np), (q, nq)] {
        let d = -ns.dot(s[0]);
        let (mut neg, mut pos) = (false, false);
        for v in p.iter().chain(q) {
            let sd = ns.dot(*v) + d;
            neg |= sd < -eps;
            pos |= sd > eps;
        }
        let plane = if !neg {
            DVec4::new(ns.x, ns.y, ns.z, d + eps)
        } else if !pos {
            DVec4::new(-ns.x, -ns.y, -ns.z, -d + eps)
        } else {
            continue;
        };
        if f(plane) {
            return true;
        }
    }
    let (mut tx, mut ty) = ([0.0f64; 16], [0.0f64; 16]);
    for (s, t, ns) in [(p, q, np), (q, p, nq)] {
        let m = s.len();
        for k in 0..m {
            let (a, b) = (s[k], s[(k + 1) % m]);
            let u = b - a;
            let e1 = u.cross(ns);
            let l1 = e1.length();
            if l1 == 0.0 {
                continue;
            }
            let e1 = e1 / l1;
            let e2 = e1.cross(u).normalize_or_zero();
            // `s` is convex and planar: its vertices lie on one side of every plane through
            // the edge, so the one farthest from the edge stands for all of them.
            let (mut sx, mut sy) = (0.0f64, 0.0f64);
            for v in s {
                let d = *v - a;
                let x = e1.dot(d);
                if x.abs() > sx.abs() {
                    (sx, sy) = (x, e2.dot(d));
                }
            }
            for (j, v) in t.iter().enumerate() {
                let d = *v - a;
                tx[j] = e1.dot(d);
                ty[j] = e2.dot(d);
            }
            for c in 0..t.len() {
                let (cx, cy) = (tx[c], ty[c]);
                // A vertex on the edge's line (within eps: a shared edge) spans no plane.
                let len = (cx * cx + cy * cy).sqrt();
                if len <= eps {
                    continue;
                }
                // Signed distance of v to the plane, times len: cx vy - cy vx.
                let tol = eps * len;
                let sd = cx * sy - cy * sx;
                let (mut neg, mut pos) = (sd < -tol, sd > tol);
                for j in 0..t.len() {
                    let sd = cx * ty[j] - cy * tx[j];
                    neg |= sd < -tol;
                    pos |= sd > tol;
                }
                if neg && pos {
                    continue;
                }
                let n = (cx * e2 - cy * e1) / len;
                let d = -n.dot(a);
                let plane = if !neg {
                    DVec4::new(n.x, n.y, n.z, d + eps)
                } else {
                    DVec4::new(-n.x, -n.y, -n.z, -d + eps)
                };
                if f(plane) {
                    return true;
                }
            }
        }
    }
    false
}

/// Appends a plane unless one within rounding of it is there already.
fn push_plane(out: &mut Vec<DVec4>, plane: DVec4, eps: f64) {
    if !out.iter().any(|o| {
        (o.truncate() - plane.truncate()).length_squared() < 1e-18
            && (o.w - plane.w).abs() <= eps + 1e-9 * (1.0 + plane.w.abs())
    }) {
        out.push(plane);
    }
}

/// [`hull_planes`] by a 3D normal and 3D distances per candidate plane (any convex polygons).
pub fn hull_planes_direct(p: &[DVec3], q: &[DVec3], eps: f64, out: &mut Vec<DVec4>) {
    out.clear();
    let all: Vec<DVec3> = p.iter().chain(q.iter()).copied().collect();
    let mut try_plane = |a: DVec3, b: DVec3, c: DVec3| {
        let n = (b - a).cross(c - a);
        let len = n.length();
        // As in `hull_planes`: no plane from a point within eps of the line (a, b).
        if len <= eps * (b - a).length() || len <= 0.0 {
            return;
        }
        let n = n / len;
        let d = -n.dot(a);
        let (mut lo, mut hi) = (0.0f64, 0.0f64);
        for v in &all {
            let s = n.dot(*v) + d;
            lo = lo.min(s);
            hi = hi.max(s);
        }
        let plane = if lo >= -eps {
            DVec4::new(n.x, n.y, n.z, d + eps)
        } else if hi <= eps {
            DVec4::new(-n.x, -n.y, -n.z, -d + eps)
        } else {
            return;
        };
        push_plane(out, plane, eps);
    };
    for (s, t) in [(p, q), (q, p)] {
        let m = s.len();
        for k in 0..m {
            let (a, b) = (s[k], s[(k + 1) % m]);
            for &c in t {
                try_plane(a, b, c);
            }
        }
    }
    if p.len() >= 3 {
        try_plane(p[0], p[1], p[2]);
    }
    if q.len() >= 3 {
        try_plane(q[0], q[1], q[2]);
    }
}

/// Per-element data for the shaft test of element pairs of one mesh, built once per mesh: for
/// every element and occluder triangle, whether a vertex of the element lies strictly below
/// (`< -eps`) or above (`> eps`) the triangle's plane, as bit masks, and the elements' bounding
/// boxes. Step 2 of [`may_be_occluded`] (the shaft lies on one side of the triangle's plane)
/// then costs a few word operations per pair, and step 1 (the pair's bounding box) a box test
/// on the few triangles left, instead of a BVH traversal and a plane test per candidate; the
/// candidates are exactly those of [`may_be_occluded`] (same arithmetic; the test
/// `culler_matches_the_bvh_path` checks every pair of a Cornell mesh).
pub struct PairCuller {
    words: usize,
    /// `neg[e * words + w]`: bit `t % 64` of word `t / 64` set when a vertex of element `e`
    /// lies below triangle `t`'s plane by more than `eps`.
    neg: Vec<u64>,
    /// The same for above.
    pos: Vec<u64>,
    /// Per surface id, the bits of its own triangles (which never occlude its elements).
    own: Vec<u64>,
    /// Element bounding boxes.
    lo: Vec<DVec3>,
    hi: Vec<DVec3>,
}

impl PairCuller {
    /// Most occluder triangles for which masks are built (64 words per element); above it,
    /// [`may_be_occluded`] (BVH) is the better test.
    pub const MAX_TRIANGLES: usize = 4096;

    /// Builds the masks for every element of `mesh`, whose surfaces `occ` was built from.
    /// `None` when there are more than [`Self::MAX_TRIANGLES`] triangles.
    pub fn new(occ: &Occluders, mesh: &crate::mesh::Mesh) -> Option<Self> {
        use rayon::prelude::*;
        let nt = occ.triangles.len();
        if nt > Self::MAX_TRIANGLES {
            return None;
        }
        let words = nt.div_ceil(64).max(1);
        let eps = 1e-9 * occ.scale;
        // Unit normals exactly as `may_be_occluded` computes them (zero for degenerate ones,
        // which never survive).
        let normals: Vec<Option<DVec3>> = occ
            .triangles
            .iter()
            .map(|tri| {
                let n = (tri[1] - tri[0]).cross(tri[2] - tri[0]);
                let len = n.length();
                (len != 0.0).then(|| n / len)
            })
            .collect();
        let n = mesh.len();
        let mut neg = vec![0u64; n * words];
        let mut pos = vec![0u64; n * words];
        neg.par_chunks_mut(words)
            .zip(pos.par_chunks_mut(words))
            .enumerate()
            .for_each(|(e, (ng, ps))| {
                let poly = mesh.polygon(crate::ids::ElementId::from(e));
                for (t, (tri, nrm)) in occ.triangles.iter().zip(&normals).enumerate() {
                    let Some(nrm) = nrm else { continue };
                    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
                    for v in poly.vertices() {
                        let sd = nrm.dot(*v - tri[0]);
                        lo = lo.min(sd);
                        hi = hi.max(sd);
                    }
                    if lo < -eps {
                        ng[t / 64] |= 1 << (t % 64);
                    }
                    if hi > eps {
                        ps[t / 64] |= 1 << (t % 64);
                    }
                }
            });
        let nsurf = occ.ids.iter().map(|&id| id as usize + 1).max().unwrap_or(0);
        let mut own = vec![0u64; nsurf * words];
        for (t, &id) in occ.ids.iter().enumerate() {
            own[id as usize * words + t / 64] |= 1 << (t % 64);
        }
        let (lo, hi) = (0..n)
            .map(|e| {
                let poly = mesh.polygon(crate::ids::ElementId::from(e));
                poly.vertices().iter().fold(
                    (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
                    |(lo, hi), v| (lo.min(*v), hi.max(*v)),
                )
            })
            .unzip();
        Some(PairCuller {
            words,
            neg,
            pos,
            own,
            lo,
            hi,
        })
    }

    /// [`may_be_occluded`] for elements `a` and `b` (polygons `p`, `q`, on surfaces `sa`, `sb`)
    /// of the mesh the culler was built for: the same answer and the same surviving
    /// triangles left in `s` for [`visible_fraction`].
    #[allow(clippy::too_many_arguments)]
    pub fn may_be_occluded(
        &self,
        occ: &Occluders,
        a: usize,
        b: usize,
        surfaces: [u32; 2],
        p: &[DVec3],
        q: &[DVec3],
        s: &mut Scratch,
    ) -> bool {
        if !self.candidates(occ, a, b, surfaces, s) {
            return false;
        }
        hull_stage(occ, p, q, 1e-9 * occ.scale, s)
    }

    /// Steps 1 and 2 of [`may_be_occluded`] (the shaft straddles the triangle's plane, and the
    /// triangle meets the pair's bounding box, by the same six planes and test as there):
    /// leaves the candidates in `s.candidates`, in index order; whether there are any.
    fn candidates(
        &self,
        occ: &Occluders,
        a: usize,
        b: usize,
        surfaces: [u32; 2],
        s: &mut Scratch,
    ) -> bool {
        let eps = 1e-9 * occ.scale;
        let w = self.words;
        let (na, nb) = (&self.neg[a * w..(a + 1) * w], &self.neg[b * w..(b + 1) * w]);
        let (pa, pb) = (&self.pos[a * w..(a + 1) * w], &self.pos[b * w..(b + 1) * w]);
        let own = |sf: u32, k: usize| self.own.get(sf as usize * w + k).copied().unwrap_or(0);
        let lo = self.lo[a].min(self.lo[b]);
        let hi = self.hi[a].max(self.hi[b]);
        let bx = [
            (DVec3::X, -lo.x + eps),
            (-DVec3::X, hi.x + eps),
            (DVec3::Y, -lo.y + eps),
            (-DVec3::Y, hi.y + eps),
            (DVec3::Z, -lo.z + eps),
            (-DVec3::Z, hi.z + eps),
        ];
        s.candidates.clear();
        for k in 0..w {
            let mut m =
                (na[k] | nb[k]) & (pa[k] | pb[k]) & !(own(surfaces[0], k) | own(surfaces[1], k));
            while m != 0 {
                let t = k * 64 + m.trailing_zeros() as usize;
                m &= m - 1;
                let tri = &occ.triangles[t];
                let outside = bx
                    .iter()
                    .any(|(n, d)| tri.iter().all(|v| n.dot(*v) + d < 0.0));
                if !outside {
                    s.candidates.push(t as u32);
                }
            }
        }
        !s.candidates.is_empty()
    }
}

/// Reusable buffers for one thread.
#[derive(Default)]
pub struct Scratch {
    planes: Vec<DVec4>,
    candidates: Vec<u32>,
    blockers: Vec<[f32; 9]>,
    pts_p: Vec<DVec3>,
    pts_q: Vec<DVec3>,
}

/// Whether any occluder may block some line between the polygons (conservative: `false` means
/// fully visible).
pub fn may_be_occluded(
    occ: &Occluders,
    p: &[DVec3],
    q: &[DVec3],
    ignore: [u32; 2],
    s: &mut Scratch,
) -> bool {
    let eps = 1e-9 * occ.scale;
    // 1. Candidates whose triangles meet the pair's bounding box (six planes: a cheap BVH
    //    traversal).
    let (lo, hi) = p.iter().chain(q.iter()).fold(
        (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
        |(lo, hi), v| (lo.min(*v), hi.max(*v)),
    );
    s.planes.clear();
    for (axis, (l, h)) in [
        (DVec3::X, (lo.x, hi.x)),
        (DVec3::Y, (lo.y, hi.y)),
        (DVec3::Z, (lo.z, hi.z)),
    ] {
        s.planes.push(DVec4::new(axis.x, axis.y, axis.z, -l + eps));
        s.planes
            .push(DVec4::new(-axis.x, -axis.y, -axis.z, h + eps));
    }
    occ.vis
        .collect_in_convex(&s.planes, ignore, &mut s.candidates);
    // 2. Drop candidates whose plane has the whole shaft on one side (touching allowed: a
    //    segment between two points of a closed half-space meets the plane only at an
    //    endpoint, so nothing is blocked).
    s.candidates.retain(|&t| {
        let tri = &occ.triangles[t as usize];
        let n = (tri[1] - tri[0]).cross(tri[2] - tri[0]);
        let len = n.length();
        if len == 0.0 {
            return false;
        }
        let n = n / len;
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for v in p.iter().chain(q.iter()) {
            let sd = n.dot(*v - tri[0]);
            lo = lo.min(sd);
            hi = hi.max(sd);
        }
        !(lo >= -eps || hi <= eps)
    });
    if s.candidates.is_empty() {
        return false;
    }
    hull_stage(occ, p, q, eps, s)
}

/// Step 3 of [`may_be_occluded`] on the candidates in `s`: the exact hull planes, only for
/// pairs that still have candidates (a triangle entirely outside one of them cannot block);
/// leaves the survivors, packed, in `s.blockers`.
fn hull_stage(occ: &Occluders, p: &[DVec3], q: &[DVec3], eps: f64, s: &mut Scratch) -> bool {
    // Each plane culls as soon as it is found, and the construction stops when nothing is left
    // (the survivors are the same as with all planes first).
    let cand = &mut s.candidates;
    for_each_hull_plane(p, q, eps, |pl| {
        let n = pl.truncate();
        cand.retain(|&t| {
            let tri = &occ.triangles[t as usize];
            !tri.iter().all(|v| n.dot(*v) + pl.w < 0.0)
        });
        cand.is_empty()
    });
    // Keep the survivors for `visible_fraction`: no segment of the shaft can meet any other
    // triangle, so shadow rays test these few directly instead of traversing the BVH.
    s.blockers.clear();
    s.blockers
        .extend(s.candidates.iter().map(|&t| occ.packed[t as usize]));
    !s.candidates.is_empty()
}

/// Kernel-weighted visible fraction of the lines between two polygons, from `n x n` stratified
/// points on each (see the module header). `key` seeds the samples. Must follow a call of
/// [`may_be_occluded`] for the same pair with the same scratch (which leaves the only triangles
/// that can block the pair in it).
pub fn visible_fraction(
    occ: &Occluders,
    p: &[DVec3],
    q: &[DVec3],
    n: usize,
    key: u64,
    s: &mut Scratch,
) -> f64 {
    let np = geometry::normal(p);
    let nq = geometry::normal(q);
    let mut rng = Rng::new(key);
    s.pts_p.clear();
    s.pts_q.clear();
    sampling::stratified_points(p, n, &mut rng, &mut s.pts_p);
    sampling::stratified_points(q, n, &mut rng, &mut s.pts_q);
    let (mut seen, mut total) = (0.0, 0.0);
    let mut any_blocked = false;
    let mut rays = 0u64;
    for &x in &s.pts_p {
        for &y in &s.pts_q {
            let d = y - x;
            let r2 = d.length_squared();
            if r2 == 0.0 {
                continue;
            }
            let k = (np.dot(d).max(0.0) * (-nq.dot(d)).max(0.0)) / (r2 * r2);
            if k <= 0.0 {
                continue;
            }
            total += k;
            rays += 1;
            if let Some(k) = crate::visibility::ray_first_hit(&Ray::segment(x, y), &s.blockers) {
                any_blocked = true;
                // Neighbouring rays tend to be stopped by the same triangle: test it first
                // next time (the answer of an any-hit test does not depend on the order).
                s.blockers.swap(0, k);
            } else {
                seen += k;
            }
        }
    }
    occ.rays_cast
        .fetch_add(rays, std::sync::atomic::Ordering::Relaxed);
    if !any_blocked {
        1.0
    } else if total > 0.0 {
        seen / total
    } else {
        // No pair of sample points faces each other (grazing): fall back to the plain fraction.
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::rect_z;

    #[test]
    fn hull_of_two_facing_squares_is_a_box() {
        let p = rect_z(0.0, 1.0, 0.0, 1.0, 0.0, true);
        let q = rect_z(0.0, 1.0, 0.0, 1.0, 1.0, false);
        let mut planes = Vec::new();
        hull_planes(&p, &q, 0.0, &mut planes);
        assert_eq!(planes.len(), 6);
        let inside = DVec3::splat(0.5);
        assert!(planes
            .iter()
            .all(|pl| pl.truncate().dot(inside) + pl.w > 0.0));
        let outside = DVec3::new(0.5, 0.5, 1.5);
        assert!(planes
            .iter()
            .any(|pl| pl.truncate().dot(outside) + pl.w < 0.0));
    }
}

#[cfg(test)]
mod count_tests {
    use super::*;

    #[test]
    fn convex_query_reports_each_triangle_once() {
        let scene = crate::testing::cornell_box();
        let mesh = crate::mesh::Mesh::subdivide(&scene, crate::mesh::MeshParams::Coarse).unwrap();
        let occ = Occluders::from_mesh(&mesh);
        let big = [DVec4::new(1.0, 0.0, 0.0, 1e9)];
        let mut out = Vec::new();
        occ.vis
            .collect_in_convex(&big, [u32::MAX, u32::MAX], &mut out);
        // A second query replaces the first one's answer.
        occ.vis
            .collect_in_convex(&big, [u32::MAX, u32::MAX], &mut out);
        let mut sorted = out.clone();
        sorted.sort();
        sorted.dedup();
        assert_eq!(sorted.len(), out.len(), "duplicates");
        assert_eq!(out.len(), occ.triangles.len());
    }
}

#[cfg(test)]
mod index_tests {
    use super::*;

    #[test]
    fn convex_query_indices_are_build_indices() {
        let scene = crate::testing::cornell_box();
        let mesh = crate::mesh::Mesh::subdivide(&scene, crate::mesh::MeshParams::Coarse).unwrap();
        let occ = Occluders::from_mesh(&mesh);
        let mut out = Vec::new();
        for (k, t) in occ.triangles.iter().enumerate() {
            let c = (t[0] + t[1] + t[2]) / 3.0;
            let planes: Vec<DVec4> = [DVec3::X, DVec3::Y, DVec3::Z]
                .iter()
                .flat_map(|a| {
                    [
                        DVec4::new(a.x, a.y, a.z, -a.dot(c) + 0.01),
                        DVec4::new(-a.x, -a.y, -a.z, a.dot(c) + 0.01),
                    ]
                })
                .collect();
            occ.vis
                .collect_in_convex(&planes, [u32::MAX, u32::MAX], &mut out);
            assert!(out.contains(&(k as u32)), "triangle {k}: got {out:?}");
        }
    }
}

#[cfg(test)]
mod ray_tests {
    use super::*;
    use crate::sampling::Rng;

    #[test]
    fn direct_ray_tests_agree_with_the_bvh() {
        let scene = crate::testing::cornell_box();
        let mesh =
            crate::mesh::Mesh::subdivide(&scene, crate::mesh::MeshParams::Elements(200)).unwrap();
        let occ = Occluders::from_mesh(&mesh);
        let (_, ids) = mesh.surface_triangles();
        let mut rng = Rng::new(3);
        let mut disagree = 0;
        for _ in 0..20000 {
            let a = (rng.next_u64() % mesh.len() as u64) as usize;
            let b = (rng.next_u64() % mesh.len() as u64) as usize;
            let (sa, sb) = (mesh.surface[a].0, mesh.surface[b].0);
            if sa == sb {
                continue;
            }
            let x = mesh.centroid[a];
            let y = mesh.centroid[b];
            let ray = Ray::segment(x, y);
            let others: Vec<[f32; 9]> = occ
                .packed
                .iter()
                .zip(&ids)
                .filter(|(_, id)| **id != sa && **id != sb)
                .map(|(t, _)| *t)
                .collect();
            if crate::visibility::ray_hits_any(&ray, &others) != occ.vis.occluded(&ray, [sa, sb]) {
                disagree += 1;
            }
        }
        assert_eq!(disagree, 0);
    }
}

#[cfg(test)]
mod culler_tests {
    use super::*;
    use crate::ids::ElementId;
    use crate::mesh::{Mesh, MeshParams};

    /// Every pair of a Cornell mesh: the masks give the BVH path's answer, candidates and
    /// survivors (as sets), so `exact` gives the same factors either way.
    #[test]
    fn culler_matches_the_bvh_path() {
        let scene = crate::testing::cornell_box();
        let mesh = Mesh::subdivide(&scene, MeshParams::Elements(400)).unwrap();
        let occ = Occluders::from_mesh(&mesh);
        let culler = PairCuller::new(&occ, &mesh).unwrap();
        let (mut s1, mut s2) = (Scratch::default(), Scratch::default());
        let (mut maybe, mut straddle) = (0, 0);
        for a in 0..mesh.len() {
            for b in a + 1..mesh.len() {
                let (sa, sb) = (mesh.surface[a].0, mesh.surface[b].0);
                if sa == sb {
                    continue;
                }
                let p = mesh.polygon(ElementId::from(a));
                let q = mesh.polygon(ElementId::from(b));
                let (p, q) = (p.vertices(), q.vertices());
                let want = may_be_occluded(&occ, p, q, [sa, sb], &mut s1);
                let got = culler.may_be_occluded(&occ, a, b, [sa, sb], p, q, &mut s2);
                assert_eq!(want, got, "pair {a} {b}");
                let mut c1 = s1.candidates.clone();
                c1.sort();
                assert_eq!(c1, s2.candidates, "pair {a} {b}");
                let mut b1 = s1.blockers.clone();
                let mut b2 = s2.blockers.clone();
                b1.sort_by(|x, y| x.partial_cmp(y).unwrap());
                b2.sort_by(|x, y| x.partial_cmp(y).unwrap());
                assert_eq!(b1, b2);
                maybe += got as usize;
                straddle += culler.candidates(&occ, a, b, [sa, sb], &mut s2) as usize;
            }
        }
        // The test means something: the blocks put many pairs in both classes.
        assert!(maybe > 5000 && straddle > maybe, "{maybe} {straddle}");
    }
}

#[cfg(test)]
mod hull_tests {
    use super::*;
    use crate::ids::ElementId;
    use crate::mesh::{Mesh, MeshParams};

    /// The projected construction gives the planes of the direct one, to rounding, on the
    /// element pairs of a Cornell mesh (walls, floor, skew block faces; quads and triangles).
    #[test]
    fn projected_hull_planes_match_the_direct_ones() {
        let scene = crate::testing::cornell_box();
        let mesh = Mesh::subdivide(&scene, MeshParams::Elements(150)).unwrap();
        let occ = Occluders::from_mesh(&mesh);
        let eps = 1e-9 * occ.scale;
        let (mut a, mut b) = (Vec::new(), Vec::new());
        let mut compared = 0;
        for i in 0..mesh.len() {
            for j in i + 1..mesh.len() {
                let p = mesh.polygon(ElementId::from(i));
                let q = mesh.polygon(ElementId::from(j));
                hull_planes(p.vertices(), q.vertices(), eps, &mut a);
                hull_planes_direct(p.vertices(), q.vertices(), eps, &mut b);
                let near = |x: &DVec4, set: &[DVec4]| {
                    set.iter().any(|y| {
                        (x.truncate() - y.truncate()).length() < 1e-9
                            && (x.w - y.w).abs() < 1e-9 * occ.scale
                    })
                };
                assert!(
                    a.iter().all(|x| near(x, &b)) && b.iter().all(|x| near(x, &a)),
                    "pair {i} {j}: {a:?} vs {b:?}"
                );
                compared += a.len();
            }
        }
        assert!(compared > 50_000, "{compared}");
    }
}
