//! Gauss product cubature of the point-to-point kernel `cos_p cos_q / (pi r^2)` over two
//! polygons, for well-separated pairs. Each polygon is cut into convex quads (bilinear map of
//! the unit square) and at most one triangle (collapsed square), each carrying `order^2`
//! Gauss-Legendre points.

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

    /// Points of a convex planar quad (bilinear map) or triangle (collapsed square).
    fn fill(&mut self, patch: &[DVec3], nrm: DVec3, order: usize) {
        self.n = 0;
        let r = gauss::rule(order);
        if patch.len() == 4 {
            let (p0, p1, p2, p3) = (patch[0], patch[1], patch[2], patch[3]);
            for (u, wu) in r.x.iter().zip(&r.w) {
                for (v, wv) in r.x.iter().zip(&r.w) {
                    let (u, v) = (*u, *v);
                    let xu = (1.0 - v) * (p1 - p0) + v * (p2 - p3);
                    let xv = (1.0 - u) * (p3 - p0) + u * (p2 - p1);
                    let jac = nrm.dot(xu.cross(xv)).abs();
                    let x = (1.0 - u) * ((1.0 - v) * p0 + v * p3) + u * ((1.0 - v) * p1 + v * p2);
                    self.push(x, wu * wv * jac);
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
pub fn kernel_cubature(p: &[DVec3], np: DVec3, q: &[DVec3], nq: DVec3, order: usize) -> f64 {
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
    debug_assert!(order * order <= N && N % 4 == 0);
    let mut pp = Points::<N>::new();
    let mut qq = Points::<N>::new();
    // Per-q-point: n_p . y and n_q . y.
    let mut ay = [0.0; N];
    let mut cy = [0.0; N];
    let mut total = 0.0;
    patches(p, |pa| {
        pp.fill(pa, np, order);
        patches(q, |qa| {
            qq.fill(qa, nq, order);
            // Pad q's points to a multiple of 4 with zero-weight points far away, so the
            // inner loop runs on fixed chunks with independent accumulators (vectorised).
            let m = qq.n.div_ceil(4) * 4;
            for j in qq.n..m {
                qq.x[j] = 1e150;
                qq.y[j] = 0.0;
                qq.z[j] = 0.0;
                qq.w[j] = 0.0;
            }
            for j in 0..m {
                ay[j] = np.x * qq.x[j] + np.y * qq.y[j] + np.z * qq.z[j];
                cy[j] = nq.x * qq.x[j] + nq.y * qq.y[j] + nq.z * qq.z[j];
            }
            let (qx, qy, qz, qw) = (&qq.x[..m], &qq.y[..m], &qq.z[..m], &qq.w[..m]);
            let (ay, cy) = (&ay[..m], &cy[..m]);
            let mut s = 0.0;
            for i in 0..pp.n {
                let (xx, xy, xz) = (pp.x[i], pp.y[i], pp.z[i]);
                let bx = np.x * xx + np.y * xy + np.z * xz;
                let ex = nq.x * xx + nq.y * xy + nq.z * xz;
                let mut acc = [0.0f64; 4];
                for c in 0..m / 4 {
                    for l in 0..4 {
                        let j = 4 * c + l;
                        let dx = qx[j] - xx;
                        let dy = qy[j] - xy;
                        let dz = qz[j] - xz;
                        let r2 = dx * dx + dy * dy + dz * dz;
                        let num = (ay[j] - bx) * (ex - cy[j]);
                        acc[l] += qw[j] * num / (r2 * r2);
                    }
                }
                s += pp.w[i] * ((acc[0] + acc[1]) + (acc[2] + acc[3]));
            }
            total += s;
        });
    });
    total / std::f64::consts::PI
}
