//! Small geometric helpers on planar polygons, in `f64`.
//!
//! Polygons are slices of vertices in counter-clockwise order seen from the front; the normal
//! follows the right-hand rule.

use glam::DVec3;

/// Vector area of a polygon (Newell's method): its length is the area, its direction the normal.
pub fn vector_area(poly: &[DVec3]) -> DVec3 {
    let n = poly.len();
    let mut s = DVec3::ZERO;
    if n < 3 {
        return s;
    }
    let o = poly[0];
    for k in 1..n - 1 {
        s += (poly[k] - o).cross(poly[k + 1] - o);
    }
    0.5 * s
}

/// Area of a planar polygon.
pub fn area(poly: &[DVec3]) -> f64 {
    vector_area(poly).length()
}

/// Unit normal of a planar polygon (zero for a degenerate one).
pub fn normal(poly: &[DVec3]) -> DVec3 {
    vector_area(poly).normalize_or_zero()
}

/// Two unit tangents `(u, v)` completing the unit normal `n` to a right-handed frame
/// (`u x v = n`), from the coordinate axis least aligned with `n`.
pub fn tangent_frame(n: DVec3) -> (DVec3, DVec3) {
    let helper = if n.x.abs() < 0.9 { DVec3::X } else { DVec3::Y };
    let u = helper.cross(n).normalize();
    (u, n.cross(u))
}

/// Area centroid of a planar polygon.
pub fn centroid(poly: &[DVec3]) -> DVec3 {
    let n = poly.len();
    if n == 0 {
        return DVec3::ZERO;
    }
    let o = poly[0];
    let nrm = vector_area(poly);
    let mut acc = DVec3::ZERO;
    let mut wsum = 0.0;
    for k in 1..n.saturating_sub(1) {
        let w = (poly[k] - o).cross(poly[k + 1] - o).dot(nrm);
        acc += w * (o + poly[k] + poly[k + 1]) / 3.0;
        wsum += w;
    }
    if wsum.abs() > 0.0 {
        acc / wsum
    } else {
        poly.iter().copied().sum::<DVec3>() / n as f64
    }
}

/// Longest edge length of a closed polygon.
pub fn longest_edge(poly: &[DVec3]) -> f64 {
    let n = poly.len();
    (0..n)
        .map(|k| poly[k].distance(poly[(k + 1) % n]))
        .fold(0.0, f64::max)
}

/// Largest distance of a vertex from the plane through `poly[0]` with the polygon's normal.
pub fn planarity_error(poly: &[DVec3]) -> f64 {
    let nrm = normal(poly);
    poly.iter()
        .map(|p| (*p - poly[0]).dot(nrm).abs())
        .fold(0.0, f64::max)
}

/// Whether a planar polygon is strictly convex (all turns the same way as its normal).
pub fn is_convex(poly: &[DVec3]) -> bool {
    let n = poly.len();
    if n < 3 {
        return false;
    }
    let nrm = vector_area(poly);
    (0..n).all(|k| {
        let a = poly[k];
        let b = poly[(k + 1) % n];
        let c = poly[(k + 2) % n];
        (b - a).cross(c - b).dot(nrm) > 0.0
    })
}

/// Clips a convex polygon to the half-space `dot(n, x) >= d`, appending the result to `out`
/// (Sutherland-Hodgman). `out` is cleared first.
pub fn clip_to_halfspace(poly: &[DVec3], n: DVec3, d: f64, out: &mut Vec<DVec3>) {
    out.clear();
    clip_to_halfspace_each(poly, n, d, |v| out.push(v));
}

/// [`clip_to_halfspace`] handing the clipped vertices, in order, to `emit` (for callers that
/// keep them in a fixed buffer).
#[inline]
pub fn clip_to_halfspace_each(poly: &[DVec3], n: DVec3, d: f64, mut emit: impl FnMut(DVec3)) {
    let m = poly.len();
    for k in 0..m {
        let a = poly[k];
        let b = poly[(k + 1) % m];
        let da = n.dot(a) - d;
        let db = n.dot(b) - d;
        if da >= 0.0 {
            emit(a);
        }
        if (da >= 0.0) != (db >= 0.0) {
            let t = da / (da - db);
            emit(a + t * (b - a));
        }
    }
}

/// Splits a simple polygon (planar or nearly so, counter-clockwise from the front) into
/// triangles by ear clipping. A convex polygon gives the fan from its first vertex.
pub fn triangulate(poly: &[DVec3]) -> Vec<[DVec3; 3]> {
    let nrm = vector_area(poly);
    let mut idx: Vec<usize> = (0..poly.len()).collect();
    let mut out = Vec::with_capacity(poly.len().saturating_sub(2));
    let turn = |a: DVec3, b: DVec3, c: DVec3| (b - a).cross(c - b).dot(nrm);
    while idx.len() > 3 {
        let m = idx.len();
        let mut clipped = false;
        for k in 0..m {
            let (ia, ib, ic) = (idx[(k + m - 1) % m], idx[k], idx[(k + 1) % m]);
            let (a, b, c) = (poly[ia], poly[ib], poly[ic]);
            if turn(a, b, c) <= 0.0 {
                continue;
            }
            let inside = idx.iter().any(|&j| {
                if j == ia || j == ib || j == ic {
                    return false;
                }
                let p = poly[j];
                turn(a, b, p) >= 0.0 && turn(b, c, p) >= 0.0 && turn(c, a, p) >= 0.0
            });
            if !inside {
                out.push([a, b, c]);
                idx.remove(k);
                clipped = true;
                break;
            }
        }
        if !clipped {
            // Degenerate or self-intersecting: fall back to a fan over what is left.
            for k in 1..idx.len() - 1 {
                out.push([poly[idx[0]], poly[idx[k]], poly[idx[k + 1]]]);
            }
            return out;
        }
    }
    if idx.len() == 3 {
        out.push([poly[idx[0]], poly[idx[1]], poly[idx[2]]]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_square() -> Vec<DVec3> {
        vec![
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(1.0, 0.0, 0.0),
            DVec3::new(1.0, 1.0, 0.0),
            DVec3::new(0.0, 1.0, 0.0),
        ]
    }

    #[test]
    fn square_area_normal_centroid() {
        let s = unit_square();
        assert!((area(&s) - 1.0).abs() < 1e-15);
        assert_eq!(normal(&s), DVec3::Z);
        assert!((centroid(&s) - DVec3::new(0.5, 0.5, 0.0)).length() < 1e-15);
        assert!(is_convex(&s));
        assert_eq!(planarity_error(&s), 0.0);
    }

    #[test]
    fn triangulate_keeps_area_of_concave_polygon() {
        // An L shape: area 3.
        let l = [
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(2.0, 0.0, 0.0),
            DVec3::new(2.0, 1.0, 0.0),
            DVec3::new(1.0, 1.0, 0.0),
            DVec3::new(1.0, 2.0, 0.0),
            DVec3::new(0.0, 2.0, 0.0),
        ];
        let tris = triangulate(&l);
        assert_eq!(tris.len(), 4);
        let total: f64 = tris.iter().map(|t| area(t)).sum();
        assert!((total - 3.0).abs() < 1e-12);
        assert!(tris.iter().all(|t| normal(t).dot(DVec3::Z) > 0.99));
    }

    #[test]
    fn clip_halves_square() {
        let s = unit_square();
        let mut out = Vec::new();
        clip_to_halfspace(&s, DVec3::X, 0.5, &mut out);
        assert!((area(&out) - 0.5).abs() < 1e-15);
        clip_to_halfspace(&s, DVec3::X, 2.0, &mut out);
        assert!(out.is_empty());
    }
}
