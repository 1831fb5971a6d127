//! Gauss product cubature of the point-to-point kernel `cos_p cos_q / (pi r^2)` over two
//! polygons, for well-separated pairs. Each polygon is cut into convex quads (bilinear map of
//! the unit square) and at most one triangle (collapsed square), each carrying `order^2`
//! Gauss-Legendre points.
//!
//! Division bounds the speed of the kernel loop, so two terms share one: the pair is first
//! translated and scaled to unit centroid distance (no overflow of `r^8` whatever the units),
//! and p's points go in twos. With the affine Jacobian of the bilinear map and buffers sized
//! per order (no zeroing of 5 KB per pair), the cubature took 12.3 G instructions instead of
//! 20.8 G on the 2,000-element Cornell matrix (same calibration printout to the digit).

use super::gauss;
use glam::DVec3;

/// Highest cubature order (points per direction).
pub const MAX_ORDER: usize = 8;

/// Cubature points of one patch, as structure of arrays, room for `N` points (`order^2`
/// rounded up to a multiple of 4: the buffers are sized per order so that the zeroing of a
/// fresh buffer stays small next to the kernel evaluations).
struct Points<const N: usize> {
    x: [f64; N],
    y: [f64; N],
    z: [f64; N],
    w: [f64; N],
    n: usize,
}

impl<const N: usize> Points<N> {
    fn new() -> Self {
        Points {
            x: [0.0; N],
            y: [0.0; N],
            z: [0.0; N],
            w: [0.0; N],
            n: 0,
        }
    }

    fn push(&mut self, p: DVec3, w: f64) {
        let i = self.n;
        self.x[i] = p.x;
        self.y[i] = p.y;
        self.z[i] = p.z;
        self.w[i] = w;
        self.n += 1;
    }

    /// Points of a convex planar quad (bilinear map) or triangle (collapsed square). The
    /// quad's map is `p0 + u e1 + v e3 + u v h` (`h = p0 - p1 + p2 - p3`), whose Jacobian
    /// `n . (e1 + v h) x (e3 + u h)` is affine in `(u, v)`: three dot products per patch.
    fn fill(&mut self, patch: &[DVec3], nrm: DVec3, order: usize) {
        self.n = 0;
        let r = gauss::rule(order);
        if patch.len() == 4 {
            let (p0, p1, p2, p3) = (patch[0], patch[1], patch[2], patch[3]);
            let (e1, e3, h) = (p1 - p0, p3 - p0, p0 - p1 + p2 - p3);
            let j0 = nrm.dot(e1.cross(e3));
            let ju = nrm.dot(e1.cross(h));
            let jv = nrm.dot(h.cross(e3));
            for (&u, &wu) in r.x.iter().zip(&r.w) {
                let a = p0 + u * e1;
                let b = e3 + u * h;
                for (&v, &wv) in r.x.iter().zip(&r.w) {
                    let jac = (j0 + u * ju + v * jv).abs();
                    self.push(a + v * b, wu * wv * jac);
                }
            }
        } else {
            let (p0, p1, p2) = (patch[0], patch[1], patch[2]);
            let e1 = p1 - p0;
            let e2 = p2 - p1;
            let j0 = nrm.dot(e1.cross(e2)).abs();
            for (u, wu) in r.x.iter().zip(&r.w) {
                for (v, wv) in r.x.iter().zip(&r.w) {
                    let x = p0 + *u * e1 + (*u * *v) * e2;
                    self.push(x, wu * wv * j0 * *u);
                }
            }
        }
    }

    /// Pads to a multiple of `k` points with zero-weight copies of the first point (finite,
    /// so that the kernel of a padded point is an exact 0).
    fn pad(&mut self, k: usize) -> usize {
        let m = self.n.div_ceil(k) * k;
        for j in self.n..m {
            self.x[j] = self.x[0];
            self.y[j] = self.y[0];
            self.z[j] = self.z[0];
            self.w[j] = 0.0;
        }
        m
    }
}

/// Splits a convex polygon into quads `(0, i, i+1, i+2)` and at most one final triangle.
fn patches(poly: &[DVec3], mut f: impl FnMut(&[DVec3])) {
    let n = poly.len();
    let mut i = 1;
    while i + 1 < n {
        if i + 2 < n {
            f(&[poly[0], poly[i], poly[i + 1], poly[i + 2]]);
            i += 2;
        } else {
            f(&[poly[0], poly[i], poly[i + 1]]);
            i += 1;
        }
    }
}

/// `int_p int_q cos_p cos_q / (pi r^2)` by `order x order` Gauss points per patch, with the
/// front normals `np`, `nq`. Both polygons must lie in front of each other.
///
/// The polygons are first moved and scaled so that their vertex centroids are a unit apart
/// (the integral scales with the square of lengths), so that the inner loop may put two kernel
/// terms over one division, `(w1 / d1 + w2 / d2) = (w1 d2 + w2 d1) / (d1 d2)` with
/// `d = r^4 ~ 1`, without overflow whatever the scene's units: division is what bounds the
/// loop's speed.
pub fn kernel_cubature(p: &[DVec3], np: DVec3, q: &[DVec3], nq: DVec3, order: usize) -> f64 {
    let mean = |v: &[DVec3]| v.iter().copied().sum::<DVec3>() / v.len() as f64;
    let (cp, cq) = (mean(p), mean(q));
    let dist = cp.distance(cq);
    if p.len() > 16 || q.len() > 16 || !(dist > 0.0 && dist.is_finite()) {
        return kernel_cubature_scaled(p, np, q, nq, order);
    }
    let (o, k) = (0.5 * (cp + cq), 1.0 / dist);
    let mut ps = [DVec3::ZERO; 16];
    let mut qs = [DVec3::ZERO; 16];
    for (d, v) in ps.iter_mut().zip(p) {
        *d = (*v - o) * k;
    }
    for (d, v) in qs.iter_mut().zip(q) {
        *d = (*v - o) * k;
    }
    kernel_cubature_scaled(&ps[..p.len()], np, &qs[..q.len()], nq, order) * (dist * dist)
}

/// [`kernel_cubature`] on polygons already scaled (any scale works; near unit distance, the
/// paired division can neither overflow nor underflow).
fn kernel_cubature_scaled(p: &[DVec3], np: DVec3, q: &[DVec3], nq: DVec3, order: usize) -> f64 {
    match order.clamp(1, MAX_ORDER) {
        o @ 1..=2 => kernel_cubature_n::<4>(p, np, q, nq, o),
        o @ 3..=4 => kernel_cubature_n::<16>(p, np, q, nq, o),
        o @ 5..=6 => kernel_cubature_n::<36>(p, np, q, nq, o),
        o => kernel_cubature_n::<64>(p, np, q, nq, o),
    }
}

/// [`kernel_cubature`] with buffers for `N >= order^2` points per patch (`N` a multiple of 4).
fn kernel_cubature_n<const N: usize>(
    p: &[DVec3],
    np: DVec3,
    q: &[DVec3],
    nq: DVec3,
    order: usize,
) -> f64 {
    debug_assert!(order * order <= N && N.is_multiple_of(4));
    let mut pp = Points::<N>::new();
    let mut qq = Points::<N>::new();
    // Per-q-point: n_p . y and n_q . y.
    let mut ay = [0.0; N];
    let mut cy = [0.0; N];
    let mut total = 0.0;
    patches(p, |pa| {
        pp.fill(pa, np, order);
        // p's points go in twos (one division for both), q's in fours (independent
        // accumulators: vectorised).
        let mp = pp.pad(2);
        patches(q, |qa| {
            qq.fill(qa, nq, order);
            let m = qq.pad(4);
            for j in 0..m {
                ay[j] = np.x * qq.x[j] + np.y * qq.y[j] + np.z * qq.z[j];
                cy[j] = nq.x * qq.x[j] + nq.y * qq.y[j] + nq.z * qq.z[j];
            }
            let (qx, qy, qz, qw) = (&qq.x[..m], &qq.y[..m], &qq.z[..m], &qq.w[..m]);
            let (ay, cy) = (&ay[..m], &cy[..m]);
            let mut s = 0.0;
            for i in (0..mp).step_by(2) {
                let (x1, y1, z1, w1) = (pp.x[i], pp.y[i], pp.z[i], pp.w[i]);
                let (x2, y2, z2, w2) = (pp.x[i + 1], pp.y[i + 1], pp.z[i + 1], pp.w[i + 1]);
                let b1 = np.x * x1 + np.y * y1 + np.z * z1;
                let e1 = nq.x * x1 + nq.y * y1 + nq.z * z1;
                let b2 = np.x * x2 + np.y * y2 + np.z * z2;
                let e2 = nq.x * x2 + nq.y * y2 + nq.z * z2;
                let mut acc = [0.0f64; 4];
                for c in 0..m / 4 {
                    for l in 0..4 {
                        let j = 4 * c + l;
                        let (dx, dy, dz) = (qx[j] - x1, qy[j] - y1, qz[j] - z1);
                        let r1 = dx * dx + dy * dy + dz * dz;
                        let (dx, dy, dz) = (qx[j] - x2, qy[j] - y2, qz[j] - z2);
                        let r2 = dx * dx + dy * dy + dz * dz;
                        let (d1, d2) = (r1 * r1, r2 * r2);
                        let n1 = w1 * ((ay[j] - b1) * (e1 - cy[j]));
                        let n2 = w2 * ((ay[j] - b2) * (e2 - cy[j]));
                        acc[l] += qw[j] * (n1 * d2 + n2 * d1) / (d1 * d2);
                    }
                }
                s += (acc[0] + acc[1]) + (acc[2] + acc[3]);
            }
            total += s;
        });
    });
    total / std::f64::consts::PI
}
