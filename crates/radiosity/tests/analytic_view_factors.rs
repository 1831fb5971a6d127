//! Analytic view factors against the closed forms of Howell's catalogue, the closed unit cube
//! (row sums), and independent brute-force integration.

use glam::DVec3;
use radiosity::form_factor::analytic::{
    form_factor, point_to_polygon, polygon_to_polygon, polygon_to_polygon_contour,
};
use radiosity::geometry;
use radiosity::testing::rect_z;
mod common;

use common::{c11, c14, c41};
use std::f64::consts::PI;

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// Howell B-3: differential element to a parallel rectangle `a x b` at distance `c`, the
/// element on the normal through one corner.
fn b3(a: f64, b: f64, c: f64) -> f64 {
    let (x, y) = (a / c, b / c);
    let (sx, sy) = ((1.0 + x * x).sqrt(), (1.0 + y * y).sqrt());
    (x / sx * (y / sx).atan() + y / sy * (x / sy).atan()) / (2.0 * PI)
}

/// Differential element at the origin facing +z to the rectangle `x in [0, a], z in [0, b]` in
/// the plane `y = c` (perpendicular, facing -y), derived from Lambert's formula:
/// `F = (1/2pi) [atan X - atan(X / sqrt(1 + Y^2)) / sqrt(1 + Y^2)]`, `X = a/c`, `Y = b/c`.
fn perpendicular_element(a: f64, b: f64, c: f64) -> f64 {
    let (x, y) = (a / c, b / c);
    let s = (1.0 + y * y).sqrt();
    (x.atan() - (x / s).atan() / s) / (2.0 * PI)
}

/// Regular n-gon of radius `r` in the plane z = `z`, facing +z or -z.
fn ngon(n: usize, r: f64, z: f64, up: bool) -> Vec<DVec3> {
    let mut v: Vec<DVec3> = (0..n)
        .map(|k| {
            let a = 2.0 * PI * k as f64 / n as f64;
            DVec3::new(r * a.cos(), r * a.sin(), z)
        })
        .collect();
    if !up {
        v.reverse();
    }
    v
}

#[test]
fn c11_parallel_opposed_rectangles() {
    for &(a, b, c) in &[
        (1.0, 1.0, 1.0),
        (2.0, 0.5, 0.3),
        (0.1, 3.0, 2.0),
        (5.0, 5.0, 0.01),
    ] {
        let p = rect_z(0.0, a, 0.0, b, 0.0, true);
        let q = rect_z(0.0, a, 0.0, b, c, false);
        let f = form_factor(&p, &q);
        let exact = c11(a, b, c);
        assert!(rel(f, exact) < 1e-12, "C-11 {a} {b} {c}: {f} vs {exact}");
    }
}

#[test]
fn c14_perpendicular_rectangles_sharing_an_edge() {
    for &(l, w, h) in &[(1.0, 1.0, 1.0), (2.0, 0.5, 3.0), (0.2, 1.0, 0.05)] {
        // Rectangle 1: floor z = 0, x in [0, l], y in [0, w], facing +z. Rectangle 2: wall
        // y = 0, x in [0, l], z in [0, h], facing +y. Common edge: y = z = 0.
        let floor = rect_z(0.0, l, 0.0, w, 0.0, true);
        let wall = vec![
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(0.0, 0.0, h),
            DVec3::new(l, 0.0, h),
            DVec3::new(l, 0.0, 0.0),
        ];
        assert!(geometry::normal(&wall).dot(DVec3::Y) > 0.999);
        let f = form_factor(&floor, &wall);
        let exact = c14(l, w, h);
        assert!(rel(f, exact) < 1e-9, "C-14 {l} {w} {h}: {f} vs {exact}");
    }
}

#[test]
fn c41_coaxial_discs_by_converging_polygons() {
    // Equal-area regular n-gons: the first-order shape error vanishes by symmetry, so the
    // error falls as 1/n^4; the n-gons' G is also bracketed by the inscribed and circumscribed
    // discs (the kernel is positive).
    let (r1, r2, h) = (1.0, 0.7, 0.8);
    let exact = c41(r1, r2, h);
    let mut errs = Vec::new();
    for &n in &[32usize, 64, 128] {
        let scale = (2.0 * PI / (n as f64 * (2.0 * PI / n as f64).sin())).sqrt();
        let p = ngon(n, r1 * scale, 0.0, true);
        let q = ngon(n, r2 * scale, h, false);
        let f = form_factor(&p, &q);
        errs.push((f - exact).abs() / exact);
        // Bracket for the plain (non-scaled) inscribed polygons: between inscribed discs
        // (radius r cos(pi/n)) and the circumscribed ones (r).
        let pi_ = ngon(n, r1, 0.0, true);
        let qi = ngon(n, r2, h, false);
        let g = polygon_to_polygon(&pi_, &qi);
        let c = (PI / n as f64).cos();
        let lo = PI * (r1 * c).powi(2) * c41(r1 * c, r2 * c, h);
        let hi = PI * r1 * r1 * c41(r1, r2, h);
        assert!(lo < g && g < hi, "n={n}: {lo} < {g} < {hi}");
    }
    // Fourth-order convergence to the disc result.
    assert!(errs[2] < 1e-7, "{errs:?}");
    for k in 0..2 {
        let order = (errs[k] / errs[k + 1]).log2();
        assert!(order > 3.8 && order < 4.2, "{errs:?}");
    }
}

#[test]
fn b3_element_to_parallel_rectangle_on_corner_normal() {
    for &(a, b, c) in &[(1.0, 1.0, 1.0), (2.0, 0.3, 0.5), (10.0, 10.0, 0.1)] {
        let q = rect_z(0.0, a, 0.0, b, c, false);
        let f = point_to_polygon(DVec3::ZERO, DVec3::Z, &q);
        let exact = b3(a, b, c);
        assert!(rel(f, exact) < 1e-12, "B-3 {a} {b} {c}: {f} vs {exact}");
    }
}

#[test]
fn element_to_perpendicular_rectangle() {
    for &(a, b, c) in &[(1.0, 1.0, 1.0), (3.0, 0.2, 0.5), (0.5, 4.0, 2.0)] {
        let q = vec![
            DVec3::new(0.0, c, 0.0),
            DVec3::new(a, c, 0.0),
            DVec3::new(a, c, b),
            DVec3::new(0.0, c, b),
        ];
        assert!(geometry::normal(&q).dot(-DVec3::Y) > 0.999);
        let f = point_to_polygon(DVec3::ZERO, DVec3::Z, &q);
        let exact = perpendicular_element(a, b, c);
        assert!(
            rel(f, exact) < 1e-12,
            "perpendicular {a} {b} {c}: {f} vs {exact}"
        );
    }
}

#[test]
fn adjacent_elements_sharing_an_edge_or_a_vertex() {
    let s = 0.05;
    let floor = rect_z(0.0, s, 0.0, s, 0.0, true);
    // Coplanar neighbour: exactly 0.
    let next = rect_z(s, 2.0 * s, 0.0, s, 0.0, true);
    assert_eq!(polygon_to_polygon(&floor, &next), 0.0);
    // Neighbour at 90 degrees across the shared edge y = 0: C-14.
    let wall = |x0: f64, x1: f64, z0: f64, z1: f64| {
        vec![
            DVec3::new(x0, 0.0, z0),
            DVec3::new(x0, 0.0, z1),
            DVec3::new(x1, 0.0, z1),
            DVec3::new(x1, 0.0, z0),
        ]
    };
    let w = wall(0.0, s, 0.0, s);
    assert!(rel(form_factor(&floor, &w), c14(s, s, s)) < 1e-9);
    // Sharing only the vertex (s, 0, 0): the wall element x in [s, 2s], z in [0, s]. By
    // superposition of C-14 strips: A F(floor -> wall[0,2s]) = A F(floor -> wall[0,s]) + G.
    let w2 = wall(s, 2.0 * s, 0.0, s);
    let g_vertex = polygon_to_polygon(&floor, &w2);
    // G(floor[0,2s] x [0,s], wall[0,2s]) = 2 G_edge + 2 G_vertex (by symmetry).
    let big_floor = rect_z(0.0, 2.0 * s, 0.0, s, 0.0, true);
    let big_wall = wall(0.0, 2.0 * s, 0.0, s);
    let g_big = 2.0 * s * s * c14(2.0 * s, s, s);
    let g_edge = s * s * c14(s, s, s);
    assert!(g_vertex > 0.0);
    assert!(rel(2.0 * g_edge + 2.0 * g_vertex, g_big) < 1e-9);
    assert!(rel(polygon_to_polygon(&big_floor, &big_wall), g_big) < 1e-9);
}

#[test]
fn reciprocity_to_rounding() {
    let p = vec![
        DVec3::new(0.0, 0.0, 0.0),
        DVec3::new(1.0, 0.1, 0.0),
        DVec3::new(0.7, 0.9, 0.05),
    ];
    let qs = [
        rect_z(-0.5, 0.5, 0.2, 1.3, 0.8, false),
        vec![
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(0.3, -0.8, 0.6),
            DVec3::new(1.0, 0.1, 0.0),
        ],
        rect_z(5.0, 5.3, 5.0, 5.4, 4.0, false),
    ];
    for q in &qs {
        let a = polygon_to_polygon(&p, q);
        let b = polygon_to_polygon(q, &p);
        assert!(a > 0.0);
        assert!(rel(a, b) < 1e-12, "{a} vs {b}");
        // F_pq A_p == F_qp A_q.
        let fa = form_factor(&p, q) * geometry::area(&p);
        let fb = form_factor(q, &p) * geometry::area(q);
        assert!(rel(fa, fb) < 1e-12);
    }
}

/// Brute-force `F_dx,q` for `q` in the plane `z = zq` facing -z, over its part in front of `x`:
/// composite 2-point Gauss on a fine grid of the bounding rectangle (cells cut by the horizon
/// handled by the max(0, .) in the kernel).
fn brute_point_to_rect(x: DVec3, n: DVec3, q: [f64; 4], zq: f64, cells: usize) -> f64 {
    let [x0, x1, y0, y1] = q;
    let g = [0.5 - 0.5 / 3f64.sqrt(), 0.5 + 0.5 / 3f64.sqrt()];
    let (hx, hy) = ((x1 - x0) / cells as f64, (y1 - y0) / cells as f64);
    let mut s = 0.0;
    for i in 0..cells {
        for j in 0..cells {
            for gx in g {
                for gy in g {
                    let y = DVec3::new(x0 + (i as f64 + gx) * hx, y0 + (j as f64 + gy) * hy, zq);
                    let d = y - x;
                    let r2 = d.length_squared();
                    let cx = n.dot(d).max(0.0);
                    let cy = (-DVec3::Z).dot(-d).max(0.0);
                    s += cx * cy / (PI * r2 * r2);
                }
            }
        }
    }
    s * hx * hy / 4.0
}

#[test]
fn partial_horizon_against_brute_force() {
    // A tilted element whose tangent plane cuts the rectangle.
    let x = DVec3::new(0.2, 0.1, 0.0);
    let n = DVec3::new(0.6, 0.0, 0.8).normalize();
    let q = rect_z(-1.0, 1.0, -1.0, 1.0, 0.5, false);
    let exact = point_to_polygon(x, n, &q);
    let brute = brute_point_to_rect(x, n, [-1.0, 1.0, -1.0, 1.0], 0.5, 400);
    assert!(exact > 0.0);
    assert!(rel(exact, brute) < 1e-6, "{exact} vs {brute}");

    // Polygon to polygon with q straddling p's plane: contour integral (after clipping)
    // against Gauss cubature of the exact point-to-polygon form factor over p.
    let p = vec![
        DVec3::new(0.0, 0.0, 0.0),
        DVec3::new(0.4, 0.0, 0.3),
        DVec3::new(0.4, 0.4, 0.3),
        DVec3::new(0.0, 0.4, 0.0),
    ];
    let np = geometry::normal(&p);
    let g = polygon_to_polygon(&p, &q);
    let gl = gauss(20);
    let mut s = 0.0;
    for (u, wu) in &gl {
        for (v, wv) in &gl {
            let xp = p[0] + *u * (p[1] - p[0]) + *v * (p[3] - p[0]);
            s += wu * wv * point_to_polygon(xp, np, &q);
        }
    }
    s *= geometry::area(&p);
    assert!(rel(g, s) < 1e-6, "{g} vs {s}");
}

/// Gauss-Legendre rule on [0, 1] (test copy, by Newton on the recurrence).
fn gauss(n: usize) -> Vec<(f64, f64)> {
    (0..n)
        .map(|i| {
            let mut z = (PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
            let mut dp = 1.0;
            for _ in 0..100 {
                let (mut p0, mut p1) = (1.0, z);
                for k in 2..=n {
                    let p2 = ((2 * k - 1) as f64 * z * p1 - (k - 1) as f64 * p0) / k as f64;
                    p0 = p1;
                    p1 = p2;
                }
                dp = n as f64 * (z * p1 - p0) / (z * z - 1.0);
                let dz = p1 / dp;
                z -= dz;
                if dz.abs() < 1e-16 {
                    break;
                }
            }
            (0.5 * (1.0 - z), 1.0 / ((1.0 - z * z) * dp * dp))
        })
        .collect()
}

#[test]
fn closed_unit_cube_rows_sum_to_one() {
    let scene = radiosity::testing::closed_box(DVec3::ONE, 0.5, 0.0);
    let mesh =
        radiosity::Mesh::subdivide(&scene, radiosity::MeshParams::MaxEdge(0.05)).expect("mesh");
    assert_eq!(mesh.len(), 2400);
    let polys: Vec<Vec<DVec3>> = (0..mesh.len())
        .map(|i| {
            mesh.polygon(radiosity::ElementId::from(i))
                .vertices()
                .to_vec()
        })
        .collect();
    // Elements near corners, edges and face centres.
    let mut picks = Vec::new();
    for (i, p) in polys.iter().enumerate() {
        let c = geometry::centroid(p);
        let edge_dist = |t: f64| t.min(1.0 - t);
        let mut near: Vec<f64> = [c.x, c.y, c.z].iter().map(|&t| edge_dist(t)).collect();
        near.sort_by(f64::total_cmp);
        // near[0] = 0 (on a face); near[1], near[2]: distances to the face's edges.
        let kind = if near[2] < 0.05 {
            0 // corner
        } else if near[1] < 0.05 {
            1 // edge
        } else if near[1] > 0.45 && near[2] > 0.45 {
            2 // centre
        } else {
            3
        };
        if kind < 3 && picks.iter().filter(|(_, k)| *k == kind).count() < 7 && i % 3 == 0 {
            picks.push((i, kind));
        }
    }
    assert!(picks.len() >= 15, "{picks:?}");
    let mut worst: f64 = 0.0;
    for &(i, _) in &picks {
        let ai = geometry::area(&polys[i]);
        let sum: f64 = polys
            .iter()
            .map(|q| polygon_to_polygon(&polys[i], q))
            .sum::<f64>()
            / ai;
        worst = worst.max((sum - 1.0).abs());
    }
    println!(
        "cube 20x20: worst |row sum - 1| over {} rows = {worst:.2e}",
        picks.len()
    );
    assert!(worst < 1e-9, "{worst}");
}

#[test]
fn contour_and_default_agree_on_separated_pair() {
    let p = rect_z(0.0, 0.1, 0.0, 0.1, 0.0, true);
    let q = vec![
        DVec3::new(0.5, 0.5, 1.0),
        DVec3::new(0.5, 0.6, 1.05),
        DVec3::new(0.6, 0.6, 1.0),
    ];
    let a = polygon_to_polygon(&p, &q);
    let b = polygon_to_polygon_contour(&p, &q);
    assert!(a > 0.0 && rel(a, b) < 1e-10, "{a} vs {b}");
}

/// Timing printout (no assertion on time): ns per pair over the closed unit cube meshed 20 x 20
/// per face, all unordered pairs, split by method. Run with
/// `cargo test --release -p radiosity --test analytic_view_factors -- --ignored --nocapture`.
/// This thread's CPU time in seconds (user + system, from /proc; the machine is shared, so
/// wall time is not a fair measure). Falls back to 0 where /proc is missing.
fn thread_cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/thread-self/stat") else {
        return 0.0;
    };
    let after = stat.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = after.split_whitespace().collect();
    let ticks: f64 = f.get(11).and_then(|u| u.parse().ok()).unwrap_or(0.0)
        + f.get(12).and_then(|s| s.parse().ok()).unwrap_or(0.0);
    ticks / 100.0
}

#[test]
#[ignore = "timing printout"]
fn time_cube_pairs() {
    let scene = radiosity::testing::closed_box(DVec3::ONE, 0.5, 0.0);
    let mesh =
        radiosity::Mesh::subdivide(&scene, radiosity::MeshParams::MaxEdge(0.05)).expect("mesh");
    let polys: Vec<Vec<DVec3>> = (0..mesh.len())
        .map(|i| {
            mesh.polygon(radiosity::ElementId::from(i))
                .vertices()
                .to_vec()
        })
        .collect();
    let n = polys.len();
    let t = std::time::Instant::now();
    let c0 = thread_cpu_seconds();
    let mut sum = 0.0;
    let mut pairs = 0usize;
    for i in 0..n {
        for j in i + 1..n {
            sum += polygon_to_polygon(&polys[i], &polys[j]);
            pairs += 1;
        }
    }
    let dt = t.elapsed().as_secs_f64();
    let cpu = thread_cpu_seconds() - c0;
    println!(
        "cube 20x20: {pairs} unordered pairs (coplanar ones included), wall {dt:.3} s, \
         thread CPU {cpu:.2} s, {:.0} ns/pair CPU (sum G = {sum:.12}, exact 3)",
        cpu * 1e9 / pairs as f64
    );
    // By method class: near (contour) and far (cubature) pairs separately.
    let mut near = Vec::new();
    let mut far = Vec::new();
    for i in (0..n).step_by(7) {
        for j in i + 1..n {
            let (ci, cj) = (geometry::centroid(&polys[i]), geometry::centroid(&polys[j]));
            let r = 2.0 * 0.05f64.hypot(0.05) / 2.0 / ci.distance(cj);
            if polygon_to_polygon(&polys[i], &polys[j]) == 0.0 {
                continue;
            }
            if r >= 0.5 {
                near.push((i, j));
            } else {
                far.push((i, j));
            }
        }
    }
    for (name, set) in [("near (contour)", &near), ("far (cubature)", &far)] {
        let c0 = thread_cpu_seconds();
        let mut s = 0.0;
        for _ in 0..3 {
            for &(i, j) in set.iter() {
                s += polygon_to_polygon(&polys[i], &polys[j]);
            }
        }
        let dt = thread_cpu_seconds() - c0;
        println!(
            "  {name}: {} pairs, {:.0} ns/pair CPU ({s:.3e})",
            set.len(),
            dt * 1e9 / (3 * set.len()) as f64
        );
    }
}

#[test]
fn skew_touching_edges_by_superposition() {
    // The C-14 floor cut along its diagonal into two triangles: the diagonal is skew to the
    // wall's edges and touches them at the shared corners; one triangle shares the whole
    // common edge, the other only the vertex at the origin. Their sum is the C-14 result.
    for &(l, w, h) in &[(1.0, 1.0, 1.0), (0.3, 1.2, 0.7)] {
        let t1 = vec![
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(l, 0.0, 0.0),
            DVec3::new(l, w, 0.0),
        ];
        let t2 = vec![
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(l, w, 0.0),
            DVec3::new(0.0, w, 0.0),
        ];
        let wall = vec![
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(0.0, 0.0, h),
            DVec3::new(l, 0.0, h),
            DVec3::new(l, 0.0, 0.0),
        ];
        let g = polygon_to_polygon(&t1, &wall) + polygon_to_polygon(&t2, &wall);
        let exact = l * w * c14(l, w, h);
        assert!(polygon_to_polygon(&t2, &wall) > 0.0);
        assert!(
            rel(g, exact) < 1e-10,
            "{l} {w} {h}: {g} vs {exact}, rel {}",
            rel(g, exact)
        );
    }
}
