//! The double contour integral (Stokes) for the unoccluded `A_p F_pq` of two polygons:
//!
//! `A_p F_pq = (1/2pi) sum_k sum_l (u_k . v_l) J_kl`, `J_kl = int_k int_l ln(r / c) ds dt`,
//!
//! over the edges `k` of `p` and `l` of `q` (both counter-clockwise from the front, `u`, `v`
//! unit edge directions); `c` is any length (the constant cancels over closed contours; it is
//! chosen near the pair's size to keep the terms small).
//!
//! Parallel and collinear edge pairs use the elementary closed form of `J_kl`. Other pairs
//! use the closed-form inner integral (the logarithmic potential of a segment) and
//! Gauss-Legendre on the outer edge, split at the points of the outer edge nearest to the inner
//! segment and to its two ends, and graded geometrically towards each of them (ratio 1/4) down
//! to their distance from the inner segment, so touching, crossing and nearly touching edges
//! are integrated to near rounding.

use super::gauss;
use glam::DVec3;

/// Gauss points per panel.
const PANEL_ORDER: usize = 12;
/// Geometric grading ratio.
const SIGMA: f64 = 0.25;
/// Deepest grading (relative width of the innermost panel at a true singularity: 0.25^10 ~ 1e-6).
const MAX_LEVELS: usize = 10;
/// |u x v| below which two edges count as parallel.
const PARALLEL_SIN: f64 = 1e-12;

/// `sum_k sum_l (u_k . v_l) J_kl` for two closed polygons, and the scale `c` used.
pub fn contour_sum(p: &[DVec3], q: &[DVec3], c: f64) -> f64 {
    let (np, nq) = (p.len(), q.len());
    let mut total = 0.0;
    for k in 0..np {
        let a = p[k];
        let u = p[(k + 1) % np] - a;
        let lk = u.length();
        if lk == 0.0 {
            continue;
        }
        let uh = u / lk;
        for l in 0..nq {
            let b = q[l];
            let v = q[(l + 1) % nq] - b;
            let ll = v.length();
            if ll == 0.0 {
                continue;
            }
            let vh = v / ll;
            let dot = uh.dot(vh);
            if dot.abs() < 1e-15 {
                continue;
            }
            let sin = uh.cross(vh).length();
            let j = if sin < PARALLEL_SIN {
                parallel(a, uh, lk, b, dot.signum(), ll, c)
            } else {
                skew(a, uh, lk, b, vh, ll, c)
            };
            total += dot * j;
        }
    }
    total
}

/// `G(w) = ((w^2 - h^2)/2) ln(r/c) + h w atan(w/h)` without its polynomial part.
#[inline]
fn g_par(w: f64, h: f64, c: f64) -> f64 {
    let r2 = w * w + h * h;
    let mut g = 0.0;
    if r2 > 0.0 {
        g += 0.25 * (w * w - h * h) * (r2 / (c * c)).ln();
    }
    if h > 0.0 {
        g += h * w * (w / h).atan();
    }
    g
}

/// Exact `int_0^lk int_0^ll ln(|a + s u - b - t sigma u| / c) dt ds` for parallel lines.
fn parallel(a: DVec3, uh: DVec3, lk: f64, b: DVec3, sigma: f64, ll: f64, c: f64) -> f64 {
    let d = b - a;
    let beta = d.dot(uh);
    let h = (d - beta * uh).length();
    let (c0, c1) = if sigma > 0.0 {
        (beta, beta + ll)
    } else {
        (beta - ll, beta)
    };
    g_par(lk - c0, h, c) - g_par(-c0, h, c) - g_par(lk - c1, h, c) + g_par(-c1, h, c)
        - 1.5 * lk * ll
}

/// `int_0^ll ln(|x - b - t v| / c) dt + ll` (the logarithmic potential of a segment, without
/// its constant `-ll`).
#[inline]
fn inner(x: DVec3, b: DVec3, e: DVec3, vh: DVec3, ll: f64, inv_c2: f64) -> f64 {
    let xb = x - b;
    let xe = x - e;
    let tau = xb.dot(vh);
    let rb2 = xb.length_squared();
    let re2 = xe.length_squared();
    let mut s = 0.0;
    if tau != 0.0 && rb2 > 0.0 {
        s += 0.5 * tau * (rb2 * inv_c2).ln();
    }
    let w1 = ll - tau;
    if w1 != 0.0 && re2 > 0.0 {
        s += 0.5 * w1 * (re2 * inv_c2).ln();
    }
    let h = (xb - tau * vh).length();
    if h > 0.0 {
        s += h * (ll * h).atan2(xb.dot(xe));
    }
    s
}

/// Closest points of two segments (Ericson 2005, 5.1.9): parameters `s` in `[0, lk]` along
/// `a + s uh` and `t` in `[0, ll]` along `b + t vh`.
fn closest(a: DVec3, uh: DVec3, lk: f64, b: DVec3, vh: DVec3, ll: f64) -> (f64, f64) {
    let d1 = uh * lk;
    let d2 = vh * ll;
    let r = a - b;
    let (aa, ee, ff) = (d1.dot(d1), d2.dot(d2), d2.dot(r));
    let (cc, bb) = (d1.dot(r), d1.dot(d2));
    let den = aa * ee - bb * bb;
    let mut s = if den > 0.0 {
        ((bb * ff - cc * ee) / den).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mut t = (bb * s + ff) / ee;
    if t < 0.0 {
        t = 0.0;
        s = (-cc / aa).clamp(0.0, 1.0);
    } else if t > 1.0 {
        t = 1.0;
        s = ((bb - cc) / aa).clamp(0.0, 1.0);
    }
    (s * lk, t * ll)
}

/// `J` for non-parallel edges: graded Gauss-Legendre over the closed-form inner integral.
fn skew(a: DVec3, uh: DVec3, lk: f64, b: DVec3, vh: DVec3, ll: f64, c: f64) -> f64 {
    let e = b + ll * vh;
    let inv_c2 = 1.0 / (c * c);
    // Candidate singular points on the outer edge, with their distance to the inner segment.
    let (s0, t0) = closest(a, uh, lk, b, vh, ll);
    let d0 = (a + s0 * uh - (b + t0 * vh)).length();
    let sb = (b - a).dot(uh).clamp(0.0, lk);
    let db = (a + sb * uh - b).length();
    let se = (e - a).dot(uh).clamp(0.0, lk);
    let de = (a + se * uh - e).length();
    let mut pts = [(s0, d0), (sb, db), (se, de)];
    pts.sort_by(|x, y| x.0.total_cmp(&y.0));
    // Only points near enough to matter (closer than the outer edge's length) are graded.
    let mut sing: [(f64, f64); 3] = [(0.0, 0.0); 3];
    let mut ns = 0;
    for &(s, d) in &pts {
        if d >= lk {
            continue;
        }
        if ns > 0 && (s - sing[ns - 1].0).abs() <= 1e-12 * lk {
            sing[ns - 1].1 = sing[ns - 1].1.min(d);
            continue;
        }
        sing[ns] = (s, d);
        ns += 1;
    }
    let f = |s: f64| inner(a + s * uh, b, e, vh, ll, inv_c2);
    let mut total = 0.0;
    if ns == 0 {
        total += panel(&f, 0.0, lk);
    } else {
        // Interval boundaries: 0, singular points, lk; each sub-interval is split at its
        // middle between two singular ends and graded towards each singular end.
        let mut prev = (0.0, f64::INFINITY);
        for i in 0..=ns {
            let next = if i < ns { sing[i] } else { (lk, f64::INFINITY) };
            let (x0, x1) = (prev.0, next.0);
            if x1 > x0 {
                let left_sing = prev.1.is_finite();
                let right_sing = next.1.is_finite();
                match (left_sing, right_sing) {
                    (false, false) => total += panel(&f, x0, x1),
                    (true, false) => total += graded(&f, x0, x1, prev.1),
                    (false, true) => total += graded(&f, x1, x0, next.1),
                    (true, true) => {
                        let m = 0.5 * (x0 + x1);
                        total += graded(&f, x0, m, prev.1) + graded(&f, x1, m, next.1);
                    }
                }
            }
            prev = next;
        }
    }
    total - lk * ll
}

/// Gauss-Legendre on one panel `[x0, x1]` (either order; the result is the signed-length
/// integral from min to max).
#[inline]
fn panel(f: &impl Fn(f64) -> f64, x0: f64, x1: f64) -> f64 {
    let (lo, hi) = if x0 <= x1 { (x0, x1) } else { (x1, x0) };
    let w = hi - lo;
    if w <= 0.0 {
        return 0.0;
    }
    let r = gauss::rule(PANEL_ORDER);
    let mut s = 0.0;
    for (x, wt) in r.x.iter().zip(&r.w) {
        s += wt * f(lo + w * x);
    }
    s * w
}

/// Integral over the interval from `s` (a near-singular point at distance `d`) to `o`,
/// panels shrinking geometrically towards `s`.
fn graded(f: &impl Fn(f64) -> f64, s: f64, o: f64, d: f64) -> f64 {
    let len = (o - s).abs();
    if len == 0.0 {
        return 0.0;
    }
    let dir = (o - s).signum();
    let mut total = 0.0;
    let mut outer = len;
    let mut level = 0;
    while level < MAX_LEVELS && outer > d {
        let inner_w = outer * SIGMA;
        total += panel(f, s + dir * inner_w, s + dir * outer);
        outer = inner_w;
        level += 1;
    }
    total + panel(f, s, s + dir * outer)
}
