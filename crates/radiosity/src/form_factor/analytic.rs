//! Analytic form-factor kernels between convex planar polygons, in `f64`, unoccluded.
//!
//! - [`polygon_to_polygon`]`(p, q)` = `G = A_p F_pq = A_q F_qp` (the symmetric "geometric
//!   coupling"; divide by an area for a form factor, see [`form_factor`]).
//! - [`point_to_polygon`]`(x, n, q)` = `F_dx,q` from a differential area at `x` with unit normal
//!   `n` to polygon `q`.
//!
//! Polygons are `&[DVec3]` slices, convex and planar, counter-clockwise seen from the front.
//! Only fronts exchange light: a pair where either lies behind (or in the plane of) the other,
//! and every coplanar pair, gives exactly 0. A polygon that straddles the other's plane is first
//! clipped to the other's front half-space (`geometry::clip_to_halfspace`), after which the
//! integrals below are exact for the clipped pair. Occlusion is not considered.
//!
//! ## Methods
//!
//! - Near pairs: the double contour integral (Stokes; Sparrow 1963, Mitalas & Stephenson 1966),
//!   `A_p F_pq = (1/2pi) sum_k sum_l (u_k . v_l) int_k int_l ln r ds dt` over the edges of both
//!   contours. Parallel and collinear edge pairs (every non-orthogonal edge pair of an
//!   axis-aligned mesh) use the elementary closed form of the double integral; other pairs the
//!   closed-form inner integral and Gauss-Legendre on the outer edge, split at the near points
//!   and graded geometrically towards them (Schwab 1994 style hp-grading), which handles shared
//!   edges, shared vertices, T-junctions and nearly touching edges (cf. Schröder & Hanrahan 1993
//!   for the closed form of the general case, not used here). See `analytic/contour.rs`.
//! - Well-separated pairs (`(R_p + R_q) / D <` [`CUBATURE_MAX_RATIO`], `R` the centroid-to-vertex
//!   radii, `D` the centroid distance): Gauss product cubature of the point kernel
//!   `cos_p cos_q / (pi r^2)` with an order (3..6 points per direction) chosen from that ratio by
//!   a table calibrated against the contour integral for <= 1e-9 relative error (the test
//!   `cubature_order_table_meets_its_bound` re-checks it). See `analytic/cubature.rs`.
//! - Point to polygon: Lambert's contour formula
//!   `F = (1/2pi) sum_k gamma_k n . (R_k x R_k+1) / |R_k x R_k+1|` (signed so that a polygon in
//!   front of the point gives a positive value), on `q` clipped to the half-space in front of `x`.
//!
//! ## Accuracy and cost
//!
//! Relative error <= 1e-9 for well-separated pairs (by the cubature table) and ~1e-13 for the
//! contour integral (analytic Howell catalogue cases C-11, C-14, C-41, B-3; touching and nearly
//! touching pairs against refined quadrature).
//! Cost: tens of nanoseconds to ~1 microsecond per well-separated pair depending on the ratio,
//! a few microseconds per adjacent pair (all edges parallel or orthogonal), tens of
//! microseconds for adjacent pairs with skew edges.
//!
//! ## Limits
//!
//! Polygons must be convex (for the clipping) and planar; degenerate ones (zero area) give 0.
//! Relative accuracy degrades (gracefully) for extreme aspect ratios (slivers whose width is
//! below ~1e-6 of their length next to another polygon).

mod contour;
mod cubature;
mod gauss;

use crate::geometry;
use glam::DVec3;
use std::f64::consts::PI;

/// Above this size/distance ratio `(R_p + R_q) / D` the contour integral is used.
pub const CUBATURE_MAX_RATIO: f64 = 0.5;

/// Cubature order (points per direction) for a size/distance ratio, or `None` for the contour
/// integral. Calibrated for a relative error below 1e-11 (see the tests).
pub fn cubature_order(ratio: f64) -> Option<usize> {
    // Largest ratio for each order: measured worst relative errors over 300 random
    // triangle/quad pairs per ratio (test `calibrate_cubature_orders`, release build) stay
    // about 1e-9 there (order 3 at 0.045: 6e-10; 4 at 0.15: 3e-10 to 4e-10; 5 at 0.35: 7e-10
    // to 1.2e-9 depending on the random set; 6 at 0.5: 4e-10). 1e-9 keeps closed-enclosure row
    // sums within 1e-8 of 1 at a quarter of the cost of a 1e-10 table (the order-6 rule costs
    // 1,296 kernel evaluations, order 4 costs 256, order 3 costs 81). Order 3 reached 0.03
    // until the measurement showed 6e-10 at 0.045 (with the ~14 mm elements of a 10,000-element
    // Cornell box, pairs about 430 to 650 mm apart are order 3 now).
    const TABLE: [(f64, usize); 4] = [(0.045, 3), (0.15, 4), (0.35, 5), (0.5, 6)];
    TABLE
        .iter()
        .find(|(r, _)| ratio <= *r)
        .map(|(_, n)| *n)
        .filter(|_| ratio < CUBATURE_MAX_RATIO)
}

/// A polygon after the front/coplanarity tests and clipping: vertices (at most 16 kept inline),
/// unit normal, vertex centroid, centroid radius.
struct Prepared<'a> {
    v: std::borrow::Cow<'a, [DVec3]>,
    n: DVec3,
    c: DVec3,
    r: f64,
}

fn mean(v: &[DVec3]) -> DVec3 {
    v.iter().copied().sum::<DVec3>() / v.len() as f64
}

fn radius(v: &[DVec3], c: DVec3) -> f64 {
    v.iter()
        .map(|x| x.distance_squared(c))
        .fold(0.0, f64::max)
        .sqrt()
}

/// Front-face tests and mutual clipping. `None` when the pair exchanges nothing.
fn prepare<'a>(p: &'a [DVec3], q: &'a [DVec3]) -> Option<(Prepared<'a>, Prepared<'a>)> {
    if p.len() < 3 || q.len() < 3 {
        return None;
    }
    let np = geometry::normal(p);
    let nq = geometry::normal(q);
    if np == DVec3::ZERO || nq == DVec3::ZERO {
        return None;
    }
    let cp = mean(p);
    let cq = mean(q);
    let rp = radius(p, cp);
    let rq = radius(q, cq);
    // Plane tolerance: relative to the polygons' sizes and to the coordinates' magnitude.
    let mag = cp.abs().max_element().max(cq.abs().max_element());
    let tol = 1e-10 * rp.max(rq) + 1e-14 * mag;
    let (mut qmin, mut qmax) = (f64::INFINITY, f64::NEG_INFINITY);
    for y in q {
        let d = np.dot(*y - cp);
        qmin = qmin.min(d);
        qmax = qmax.max(d);
    }
    let (mut pmin, mut pmax) = (f64::INFINITY, f64::NEG_INFINITY);
    for x in p {
        let d = nq.dot(*x - cq);
        pmin = pmin.min(d);
        pmax = pmax.max(d);
    }
    if qmax <= tol || pmax <= tol {
        return None;
    }
    let clip = |poly: &'a [DVec3], min: f64, n: DVec3, c: DVec3| {
        if min < -tol {
            let mut out = Vec::with_capacity(poly.len() + 1);
            geometry::clip_to_halfspace(poly, n, n.dot(c), &mut out);
            std::borrow::Cow::Owned(out)
        } else {
            std::borrow::Cow::Borrowed(poly)
        }
    };
    let pv = clip(p, pmin, nq, cq);
    let qv = clip(q, qmin, np, cp);
    if pv.len() < 3 || qv.len() < 3 {
        return None;
    }
    // Centroids and radii again only for a clipped polygon (the same values otherwise).
    let (cp, rp) = match pv {
        std::borrow::Cow::Owned(ref v) => (mean(v), radius(v, mean(v))),
        std::borrow::Cow::Borrowed(_) => (cp, rp),
    };
    let (cq, rq) = match qv {
        std::borrow::Cow::Owned(ref v) => (mean(v), radius(v, mean(v))),
        std::borrow::Cow::Borrowed(_) => (cq, rq),
    };
    Some((
        Prepared {
            v: pv,
            n: np,
            c: cp,
            r: rp,
        },
        Prepared {
            v: qv,
            n: nq,
            c: cq,
            r: rq,
        },
    ))
}

/// Whether `a` comes before `b` in a fixed order (so that `G(p, q)` and `G(q, p)` run the
/// same arithmetic and agree to the last bit).
fn canonical_first(a: &[DVec3], b: &[DVec3]) -> bool {
    for (x, y) in a.iter().zip(b) {
        for k in 0..3 {
            if x[k] != y[k] {
                return x[k] < y[k];
            }
        }
    }
    a.len() <= b.len()
}

/// `G = A_p F_pq = A_q F_qp` between two convex planar polygons (counter-clockwise from the
/// front), unoccluded. Exactly 0 for coplanar, back-facing or mutually hidden pairs.
pub fn polygon_to_polygon(p: &[DVec3], q: &[DVec3]) -> f64 {
    let (p, q) = if canonical_first(p, q) {
        (p, q)
    } else {
        (q, p)
    };
    let Some((pp, qq)) = prepare(p, q) else {
        return 0.0;
    };
    let dist = pp.c.distance(qq.c);
    let ratio = if dist > 0.0 {
        (pp.r + qq.r) / dist
    } else {
        f64::INFINITY
    };
    match cubature_order(ratio) {
        Some(order) => cubature::kernel_cubature(&pp.v, pp.n, &qq.v, qq.n, order),
        None => contour_g(&pp, &qq, dist),
    }
}

fn contour_g(pp: &Prepared, qq: &Prepared, dist: f64) -> f64 {
    let c = (pp.r + qq.r + dist).max(f64::MIN_POSITIVE);
    let s = contour::contour_sum(&pp.v, &qq.v, c);
    (s / (2.0 * PI)).max(0.0)
}

/// [`polygon_to_polygon`] always by the contour integral (the reference for the cubature).
pub fn polygon_to_polygon_contour(p: &[DVec3], q: &[DVec3]) -> f64 {
    let (p, q) = if canonical_first(p, q) {
        (p, q)
    } else {
        (q, p)
    };
    let Some((pp, qq)) = prepare(p, q) else {
        return 0.0;
    };
    let dist = pp.c.distance(qq.c);
    contour_g(&pp, &qq, dist)
}

/// [`polygon_to_polygon`] always by Gauss product cubature of the given order (1..=8 points
/// per direction), accurate only for well-separated pairs.
pub fn polygon_to_polygon_cubature(p: &[DVec3], q: &[DVec3], order: usize) -> f64 {
    let (p, q) = if canonical_first(p, q) {
        (p, q)
    } else {
        (q, p)
    };
    let Some((pp, qq)) = prepare(p, q) else {
        return 0.0;
    };
    cubature::kernel_cubature(&pp.v, pp.n, &qq.v, qq.n, order)
}

/// The form factor `F_pq = G / A_p` (0 for a degenerate `p`).
pub fn form_factor(p: &[DVec3], q: &[DVec3]) -> f64 {
    let a = geometry::area(p);
    if a > 0.0 {
        polygon_to_polygon(p, q) / a
    } else {
        0.0
    }
}

/// `atan2(y, x)` for `y >= 0` (an angle in `[0, pi]`) within `3e-14` of libm's: one division,
/// the octant reduction and `tan(pi / 8)` split, then a degree-8 polynomial in `w^2` for
/// `atan(w) / w` on `|w| <= tan(pi / 8)` (least squares on Chebyshev nodes). Measured: libm's
/// `atan2` was 3.4% of an `mc-shooting` run at 10,000 elements (three calls per direct-light
/// sample). NaN in, NaN out.
#[inline]
pub fn atan2_nonneg(y: f64, x: f64) -> f64 {
    const TAN_PI_8: f64 = 0.414_213_562_373_095_03;
    const C: [f64; 9] = [
        1.0,
        -0.333_333_333_308_717_1,
        0.199_999_996_131_903_25,
        -0.142_856_908_084_927_38,
        0.111_103_938_105_231_36,
        -0.090_785_005_953_411_92,
        0.075_644_483_820_097_57,
        -0.058_771_687_049_676_88,
        0.030_701_135_875_130_788,
    ];
    let ax = x.abs();
    // atan(num / den) with num <= den, in [0, pi / 4].
    let steep = y > ax;
    let (mut num, mut den) = if steep { (ax, y) } else { (y, ax) };
    if den > 1e300 {
        // num + den below must not overflow.
        num *= 0.25;
        den *= 0.25;
    }
    let split = num > TAN_PI_8 * den;
    let (w, base) = if split {
        ((num - den) / (num + den), PI / 4.0)
    } else {
        (num / den, 0.0)
    };
    if num == 0.0 && den == 0.0 {
        // y = x = 0 (atan2 gives 0 or pi by the sign of x).
        return if x.is_sign_negative() { PI } else { 0.0 };
    }
    let z = w * w;
    let mut p = C[8];
    for &c in C[..8].iter().rev() {
        p = p * z + c;
    }
    let a = base + w * p;
    let a = if steep { PI / 2.0 - a } else { a };
    if x < 0.0 {
        PI - a
    } else {
        a
    }
}

/// The parts of [`point_to_polygon`] that depend on the polygon only, computed once for many
/// points (the direct-light estimators call it once per sample).
#[derive(Clone, Copy, Debug)]
pub struct PolygonFrame {
    /// Unit normal.
    nq: DVec3,
    /// Vertex mean.
    cq: DVec3,
    /// Largest distance of a vertex from `cq`.
    rq: f64,
    /// `cq.abs().max_element()`.
    cmax: f64,
}

impl PolygonFrame {
    /// `None` for fewer than 3 vertices or no normal (the factor is then 0).
    pub fn new(q: &[DVec3]) -> Option<PolygonFrame> {
        let nq = geometry::normal(q);
        if q.len() < 3 || nq == DVec3::ZERO {
            return None;
        }
        let cq = mean(q);
        Some(PolygonFrame {
            nq,
            cq,
            rq: radius(q, cq),
            cmax: cq.abs().max_element(),
        })
    }
}

/// Form factor from a differential area at `x` with normal `n` (any length) to the convex
/// polygon `q`, unoccluded: 0 when `x` is not in front of `q`; `q` is clipped to the half-space
/// in front of `x`.
#[inline]
pub fn point_to_polygon(x: DVec3, n: DVec3, q: &[DVec3]) -> f64 {
    match PolygonFrame::new(q) {
        Some(f) => point_to_framed_polygon(x, n, q, &f),
        None => 0.0,
    }
}

/// [`point_to_polygon`] with `frame = PolygonFrame::new(q)` computed beforehand (the same bits).
#[inline]
pub fn point_to_framed_polygon(x: DVec3, n: DVec3, q: &[DVec3], frame: &PolygonFrame) -> f64 {
    let n = n.normalize_or_zero();
    if n == DVec3::ZERO {
        return 0.0;
    }
    let PolygonFrame { nq, cq, rq, cmax } = *frame;
    let tol = 1e-12 * rq + 1e-15 * cmax.max(x.abs().max_element());
    if nq.dot(x - cq) <= tol {
        return 0.0;
    }
    let (mut dmin, mut dmax) = (f64::INFINITY, f64::NEG_INFINITY);
    for y in q {
        let d = n.dot(*y - x);
        dmin = dmin.min(d);
        dmax = dmax.max(d);
    }
    if dmax <= 0.0 {
        return 0.0;
    }
    // Clipped on the stack when small (this runs once per direct-light sample).
    let mut clipped = Vec::new();
    let mut small = [DVec3::ZERO; 16];
    let poly: &[DVec3] = if dmin >= 0.0 {
        q
    } else if 2 * q.len() <= small.len() {
        // Each edge gives at most two vertices.
        let mut m = 0;
        geometry::clip_to_halfspace_each(q, n, n.dot(x), |v| {
            small[m] = v;
            m += 1;
        });
        &small[..m]
    } else {
        geometry::clip_to_halfspace(q, n, n.dot(x), &mut clipped);
        &clipped
    };
    let m = poly.len();
    if m < 3 {
        return 0.0;
    }
    let mut s = 0.0;
    for k in 0..m {
        let r0 = poly[k] - x;
        let r1 = poly[(k + 1) % m] - x;
        let c = r0.cross(r1);
        let cl = c.length();
        if cl > 0.0 {
            s += atan2_nonneg(cl, r0.dot(r1)) * n.dot(c) / cl;
        }
    }
    (-s / (2.0 * PI)).max(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atan2_nonneg_matches_libm() {
        let mut rng = crate::sampling::Rng::new(11);
        for k in 0..200_000 {
            // Both signs of x, magnitudes over many decades, exact octant borders.
            let (y, x) = match k % 4 {
                0 => (rng.next_f64(), 2.0 * rng.next_f64() - 1.0),
                1 => {
                    let s = 10f64.powf(12.0 * rng.next_f64() - 6.0);
                    (rng.next_f64() * s, (2.0 * rng.next_f64() - 1.0) / s)
                }
                2 => {
                    let v = rng.next_f64();
                    (v, if k % 8 == 2 { v } else { -v })
                }
                _ => (0.0, 2.0 * rng.next_f64() - 1.0),
            };
            let (a, b) = (atan2_nonneg(y, x), y.atan2(x));
            assert!((a - b).abs() <= 3e-14, "atan2({y}, {x}): {a} vs {b}");
        }
        assert_eq!(atan2_nonneg(0.0, 0.0), 0.0);
        assert_eq!(atan2_nonneg(0.0, -0.0), PI);
        assert!(atan2_nonneg(f64::NAN, 1.0).is_nan());
        assert!(atan2_nonneg(f64::NAN, 0.0).is_nan());
        for (y, x) in [
            (1.7e308, 1e308),
            (1e308, -1.7e308),
            (f64::MAX, f64::MAX),
            (5e-324, 1.0),
        ] {
            assert!(
                (atan2_nonneg(y, x) - y.atan2(x)).abs() <= 3e-14,
                "atan2({y}, {x})"
            );
        }
    }
    use crate::testing::rect_z;

    /// Small deterministic generator (xorshift64*).
    pub(super) struct Rng(u64);
    impl Rng {
        pub(super) fn new(seed: u64) -> Self {
            Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
        }
        pub(super) fn f(&mut self) -> f64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
        }
        pub(super) fn unit(&mut self) -> DVec3 {
            loop {
                let v = DVec3::new(
                    2.0 * self.f() - 1.0,
                    2.0 * self.f() - 1.0,
                    2.0 * self.f() - 1.0,
                );
                let l = v.length();
                if l > 0.1 && l < 1.0 {
                    return v / l;
                }
            }
        }
    }

    /// A random convex polygon (triangle or quad) of radius about `size` around `c`, facing `n`.
    pub(super) fn random_poly(rng: &mut Rng, c: DVec3, n: DVec3, size: f64) -> Vec<DVec3> {
        let t = n.any_orthonormal_vector();
        let b = n.cross(t);
        let m = if rng.f() < 0.5 { 3 } else { 4 };
        let mut angles: Vec<f64> = (0..m)
            .map(|k| (k as f64 + 0.3 + 0.4 * rng.f()) * 2.0 * PI / m as f64)
            .collect();
        angles.sort_by(f64::total_cmp);
        angles
            .iter()
            .map(|a| {
                let r = size * (0.6 + 0.4 * rng.f());
                c + r * (a.cos() * t + a.sin() * b)
            })
            .collect()
    }

    /// Random pairs at a given size/distance ratio, both in front of each other.
    fn random_pair(rng: &mut Rng, ratio: f64) -> (Vec<DVec3>, Vec<DVec3>) {
        loop {
            let dir = rng.unit();
            let d = 1.0;
            let np = rng.unit();
            let nq = rng.unit();
            if np.dot(dir) < 0.05 || nq.dot(-dir) < 0.05 {
                continue;
            }
            let size = 0.5 * ratio * d;
            let p = random_poly(rng, DVec3::ZERO, np, size);
            let q = random_poly(rng, d * dir, nq, size);
            if polygon_to_polygon_contour(&p, &q) > 0.0 {
                return (p, q);
            }
        }
    }

    fn ratio_of(p: &[DVec3], q: &[DVec3]) -> f64 {
        let (cp, cq) = (mean(p), mean(q));
        (radius(p, cp) + radius(q, cq)) / cp.distance(cq)
    }

    /// The most accurate evaluation available: converged order-8 cubature for separated pairs
    /// (the contour integral loses ~(D/L)^2 ulps to cancellation there), else the contour.
    fn reference(p: &[DVec3], q: &[DVec3]) -> f64 {
        if ratio_of(p, q) < 0.4 {
            polygon_to_polygon_cubature(p, q, 8)
        } else {
            polygon_to_polygon_contour(p, q)
        }
    }

    #[test]
    #[ignore = "calibration printout; run with --ignored --nocapture"]
    fn calibrate_cubature_orders() {
        let mut rng = Rng::new(7);
        for &ratio in &[
            0.005, 0.01, 0.02, 0.03, 0.045, 0.05, 0.08, 0.1, 0.15, 0.16, 0.2, 0.25, 0.3, 0.35,
            0.36, 0.4, 0.5, 0.6,
        ] {
            let mut worst = [0.0f64; 9];
            for _ in 0..300 {
                let (p, q) = random_pair(&mut rng, ratio);
                let g = reference(&p, &q);
                for (n, w) in worst.iter_mut().enumerate().skip(1) {
                    let e = (polygon_to_polygon_cubature(&p, &q, n) - g).abs() / g;
                    *w = w.max(e);
                }
            }
            println!(
                "ratio {ratio:5.2}: {:?}",
                &worst[1..]
                    .iter()
                    .map(|e| format!("{e:.1e}"))
                    .collect::<Vec<_>>()
            );
        }
    }

    #[test]
    fn cubature_order_table_meets_its_bound() {
        // At each table threshold, the default path against the most accurate reference.
        let mut rng = Rng::new(11);
        for &ratio in &[0.045, 0.15, 0.35, 0.49] {
            for _ in 0..40 {
                let (p, q) = random_pair(&mut rng, ratio);
                let g = reference(&p, &q);
                let e = (polygon_to_polygon(&p, &q) - g).abs() / g;
                assert!(e < 1e-9, "ratio {ratio}: rel error {e:e}");
            }
        }
    }

    #[test]
    fn coplanar_and_back_facing_pairs_give_zero() {
        let p = rect_z(0.0, 1.0, 0.0, 1.0, 0.0, true);
        // Coplanar, either facing.
        assert_eq!(
            polygon_to_polygon(&p, &rect_z(2.0, 3.0, 0.0, 1.0, 0.0, true)),
            0.0
        );
        assert_eq!(
            polygon_to_polygon(&p, &rect_z(2.0, 3.0, 0.0, 1.0, 0.0, false)),
            0.0
        );
        // Above p but facing away (up): p is behind q.
        assert_eq!(
            polygon_to_polygon(&p, &rect_z(0.0, 1.0, 0.0, 1.0, 1.0, true)),
            0.0
        );
        // Below p: behind p.
        assert_eq!(
            polygon_to_polygon(&p, &rect_z(0.0, 1.0, 0.0, 1.0, -1.0, true)),
            0.0
        );
        assert_eq!(
            point_to_polygon(DVec3::new(0.5, 0.5, -1.0), DVec3::Z, &p),
            0.0
        );
        // Opposed: positive, and the same by both paths.
        let q = rect_z(0.0, 1.0, 0.0, 1.0, 1.0, false);
        assert!(polygon_to_polygon(&p, &q) > 0.0);
    }

    #[test]
    fn c11_sign_check() {
        let p = rect_z(0.0, 1.0, 0.0, 1.0, 0.0, true);
        let q = rect_z(0.0, 1.0, 0.0, 1.0, 1.0, false);
        let g = polygon_to_polygon_contour(&p, &q);
        println!("C-11 unit squares at distance 1: {g}");
        assert!((g - 0.19982489569838732).abs() < 1e-12);
    }
}
