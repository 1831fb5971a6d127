//! PLACEHOLDER (replaced by the analytic kernels): midpoint quadrature of the point kernel.

use glam::DVec3;

/// A_p F_pq, unoccluded.
pub fn polygon_to_polygon(p: &[DVec3], q: &[DVec3]) -> f64 {
    let (cp, cq) = (crate::geometry::centroid(p), crate::geometry::centroid(q));
    let (np, nq) = (crate::geometry::normal(p), crate::geometry::normal(q));
    let d = cq - cp;
    let r2 = d.length_squared();
    let c1 = np.dot(d).max(0.0);
    let c2 = (-nq.dot(d)).max(0.0);
    crate::geometry::area(p) * crate::geometry::area(q) * c1 * c2 / (std::f64::consts::PI * r2 * r2)
}

/// F from a differential area at x with normal n to q, unoccluded.
pub fn point_to_polygon(x: DVec3, n: DVec3, q: &[DVec3]) -> f64 {
    let cq = crate::geometry::centroid(q);
    let nq = crate::geometry::normal(q);
    let d = cq - x;
    let r2 = d.length_squared();
    crate::geometry::area(q) * n.dot(d).max(0.0) * (-nq.dot(d)).max(0.0)
        / (std::f64::consts::PI * r2 * r2)
}
