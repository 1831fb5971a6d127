//! Planar polygons with holes: a 2-D frame for a plane, point-in-region tests by the even-odd
//! rule, and triangulation of a polygon with holes by a constrained Delaunay triangulation (the
//! `spade` crate, Delaunay 1934 / Chew 1987, exact orientation predicates).
//!
//! Used by the readers for faces with holes (MGF `fh`, MGF seams) and non-convex n-gons, and by
//! the remesher ([`super::remesh`]) for merged planar regions.
//!
//! Limits: loop edges that cross one another (self-intersecting input) cannot all be
//! constraints; the ones that would cross an earlier one are left out, and the region is still
//! decided by the even-odd rule over every input edge, so the triangles cover exactly the points
//! that the even-odd rule puts inside. Cost: O(n log n) for n loop vertices.

// `!(x > 0.0)` is meant: it rejects NaN as well, which `x <= 0.0` would let through.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use crate::geometry;
use glam::DVec3;
use spade::{ConstrainedDelaunayTriangulation, Point2, Triangulation};

/// An orthonormal frame of a plane: `u`, `v` span it, `n = u x v` is its normal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    /// A point of the plane (2-D origin).
    pub origin: DVec3,
    /// First axis.
    pub u: DVec3,
    /// Second axis.
    pub v: DVec3,
    /// Unit normal.
    pub n: DVec3,
}

impl Frame {
    /// The frame with normal `n` (unit) through `origin`; `u` is `axis` made perpendicular to
    /// `n` when given and not parallel to it, else an arbitrary perpendicular.
    pub fn new(origin: DVec3, n: DVec3, axis: Option<DVec3>) -> Frame {
        let u = axis
            .map(|a| a - n * n.dot(a))
            .filter(|a| a.length_squared() > 1e-24 * (1.0 + n.length_squared()))
            .map(DVec3::normalize)
            .unwrap_or_else(|| geometry::tangent_frame(n).0);
        let v = n.cross(u);
        Frame { origin, u, v, n }
    }

    /// Coordinates of `p` (projected onto the plane).
    #[inline]
    pub fn to2(&self, p: DVec3) -> [f64; 2] {
        let d = p - self.origin;
        [d.dot(self.u), d.dot(self.v)]
    }

    /// The point of the plane at coordinates `q`.
    #[inline]
    pub fn to3(&self, q: [f64; 2]) -> DVec3 {
        self.origin + q[0] * self.u + q[1] * self.v
    }
}

/// Whether `p` is inside the region bounded by the closed loops `loops` (even-odd rule).
pub fn inside(loops: &[Vec<[f64; 2]>], p: [f64; 2]) -> bool {
    let mut odd = false;
    for lp in loops {
        let m = lp.len();
        for k in 0..m {
            let (a, b) = (lp[k], lp[(k + 1) % m]);
            if (a[1] > p[1]) != (b[1] > p[1]) {
                let x = a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
                if p[0] < x {
                    odd = !odd;
                }
            }
        }
    }
    odd
}

/// Signed area of a 2-D loop (positive counter-clockwise).
pub fn signed_area(lp: &[[f64; 2]]) -> f64 {
    let m = lp.len();
    (0..m)
        .map(|k| {
            let (a, b) = (lp[k], lp[(k + 1) % m]);
            a[0] * b[1] - a[1] * b[0]
        })
        .sum::<f64>()
        / 2.0
}

/// Triangulates the polygon bounded by `loops` (the first is the outer boundary, the others
/// holes or islands, all closed; orientation of the holes does not matter). The triangles run
/// counter-clockwise about the normal of the first loop (Newell's normal), their corners are
/// input vertices, and together they cover what the even-odd rule puts inside. Degenerate
/// input (fewer than 3 vertices, zero area, non-finite coordinates) gives no triangles.
pub fn triangulate_loops(loops: &[Vec<DVec3>]) -> Vec<[DVec3; 3]> {
    let Some(outer) = loops.first() else {
        return Vec::new();
    };
    let n = geometry::vector_area(outer);
    if !(n.length_squared() > 0.0) || !n.is_finite() {
        return Vec::new();
    }
    let n = n.normalize();
    let all: Vec<DVec3> = loops.iter().flatten().copied().collect();
    if all.iter().any(|p| !p.is_finite()) {
        return Vec::new();
    }
    let origin = all.iter().copied().sum::<DVec3>() / all.len() as f64;
    let frame = Frame::new(origin, n, None);
    let scale = all
        .iter()
        .map(|p| (*p - origin).length())
        .fold(0.0, f64::max);
    if !(scale > 0.0) {
        return Vec::new();
    }
    let loops2: Vec<Vec<[f64; 2]>> = loops
        .iter()
        .map(|lp| lp.iter().map(|p| norm2(frame.to2(*p), scale)).collect())
        .collect();
    let Some(tris) = cdt_inside(&loops2) else {
        return Vec::new();
    };
    let points: Vec<DVec3> = all;
    tris.into_iter()
        .map(|[a, b, c]| [points[a], points[b], points[c]])
        .collect()
}

/// 2-D coordinates scaled to about unit size, tiny values flushed to 0 (the CDT rejects
/// magnitudes below ~1e-40).
fn norm2(q: [f64; 2], scale: f64) -> [f64; 2] {
    let f = |x: f64| {
        let y = x / scale;
        if y.abs() < 1e-30 {
            0.0
        } else {
            y
        }
    };
    [f(q[0]), f(q[1])]
}

/// Constrained Delaunay triangulation of the loop vertices (indices in loop order, all loops
/// concatenated) with every loop edge a constraint where it can be; returns the triangles
/// (counter-clockwise) whose centroids the even-odd rule puts inside. `None` when the CDT
/// rejects a coordinate.
pub fn cdt_inside(loops: &[Vec<[f64; 2]>]) -> Option<Vec<[usize; 3]>> {
    let mut cdt: ConstrainedDelaunayTriangulation<Point2<f64>> =
        ConstrainedDelaunayTriangulation::new();
    // Vertex handle -> first input index with that position.
    let mut input_of: Vec<usize> = Vec::new();
    let mut handles = Vec::new();
    let mut k = 0usize;
    for lp in loops {
        let mut hl = Vec::with_capacity(lp.len());
        for q in lp {
            let h = cdt.insert(Point2::new(q[0], q[1])).ok()?;
            if h.index() >= input_of.len() {
                input_of.resize(h.index() + 1, usize::MAX);
            }
            if input_of[h.index()] == usize::MAX {
                input_of[h.index()] = k;
            }
            hl.push(h);
            k += 1;
        }
        handles.push(hl);
    }
    for hl in &handles {
        let m = hl.len();
        for j in 0..m {
            let (a, b) = (hl[j], hl[(j + 1) % m]);
            if a != b && !cdt.exists_constraint(a, b) {
                cdt.try_add_constraint(a, b);
            }
        }
    }
    let mut out = Vec::new();
    for face in cdt.inner_faces() {
        let vs = face.vertices();
        let p = vs.map(|v| {
            let q = v.position();
            [q.x, q.y]
        });
        let c = [
            (p[0][0] + p[1][0] + p[2][0]) / 3.0,
            (p[0][1] + p[1][1] + p[2][1]) / 3.0,
        ];
        if !inside(loops, c) {
            continue;
        }
        let ids = vs.map(|v| input_of.get(v.fix().index()).copied().unwrap_or(usize::MAX));
        if ids.contains(&usize::MAX) {
            continue;
        }
        out.push(ids);
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(x0: f64, y0: f64, s: f64, ccw: bool) -> Vec<DVec3> {
        let mut v = vec![
            DVec3::new(x0, y0, 0.0),
            DVec3::new(x0 + s, y0, 0.0),
            DVec3::new(x0 + s, y0 + s, 0.0),
            DVec3::new(x0, y0 + s, 0.0),
        ];
        if !ccw {
            v.reverse();
        }
        v
    }

    #[test]
    fn square_with_hole_keeps_its_area_either_hole_orientation() {
        for ccw in [false, true] {
            let loops = vec![square(0.0, 0.0, 3.0, true), square(1.0, 1.0, 1.0, ccw)];
            let tris = triangulate_loops(&loops);
            let area: f64 = tris.iter().map(|t| geometry::area(t)).sum();
            assert!((area - 8.0).abs() < 1e-12, "{area}");
            assert!(tris.iter().all(|t| geometry::normal(t).z > 0.999));
            // No triangle covers the hole's centre.
            for t in &tris {
                let c = geometry::centroid(t);
                assert!(!(c.x > 1.0 && c.x < 2.0 && c.y > 1.0 && c.y < 2.0));
            }
        }
    }

    #[test]
    fn non_convex_u_shape_is_covered_exactly() {
        let v: Vec<DVec3> = [
            (0.0, 0.0),
            (3.0, 0.0),
            (3.0, 3.0),
            (2.0, 3.0),
            (2.0, 1.0),
            (1.0, 1.0),
            (1.0, 3.0),
            (0.0, 3.0),
        ]
        .iter()
        .map(|&(x, y)| DVec3::new(x, y, 0.0))
        .collect();
        let tris = triangulate_loops(&[v]);
        let area: f64 = tris.iter().map(|t| geometry::area(t)).sum();
        assert!((area - 7.0).abs() < 1e-12, "{area}");
        assert!(tris.iter().all(|t| geometry::normal(t).z > 0.999));
        // Nothing in the notch.
        assert!(tris.iter().all(|t| {
            let c = geometry::centroid(t);
            !(c.x > 1.0 && c.x < 2.0 && c.y > 1.0)
        }));
    }

    #[test]
    fn degenerate_input_gives_nothing() {
        assert!(triangulate_loops(&[]).is_empty());
        let line = vec![DVec3::ZERO, DVec3::X, 2.0 * DVec3::X];
        assert!(triangulate_loops(&[line]).is_empty());
        let nan = vec![DVec3::ZERO, DVec3::X, DVec3::splat(f64::NAN)];
        assert!(triangulate_loops(&[nan]).is_empty());
    }
}
