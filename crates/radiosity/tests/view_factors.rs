//! Element view factors of the `exact` and `adaptive` methods: closed enclosures, reciprocity,
//! bounds, and an occluded configuration against an independent high-precision integration.

use glam::DVec3;
use radiosity::form_factor::{self, group_matrix_by_object, MethodSettings, Occluders};
use radiosity::progress::NoProgress;
use radiosity::scene::Material;
use radiosity::testing::{self, rect_z};
use radiosity::{ElementId, Mesh, MeshParams};
use std::f64::consts::PI;

const LIMIT: u128 = 1 << 32;

/// The analytic methods (the hemicube has its own tests: its factors are not reciprocal).
const ANALYTIC: [&str; 2] = ["exact", "adaptive"];

fn grey() -> Material {
    Material::default_grey()
}

/// Lambert's contour formula for a differential area at `x` (normal `n`) to a polygon wholly in
/// front of it: independent of the library's kernels.
fn lambert(x: DVec3, n: DVec3, q: &[DVec3]) -> f64 {
    let m = q.len();
    let mut s = 0.0;
    for k in 0..m {
        let a = (q[k] - x).normalize();
        let b = (q[(k + 1) % m] - x).normalize();
        let c = a.cross(b);
        let len = c.length();
        if len > 0.0 {
            let gamma = a.dot(b).clamp(-1.0, 1.0).acos();
            s += gamma * n.dot(c / len);
        }
    }
    // CCW polygon seen from the front faces x: the sum comes out negative.
    (-s / (2.0 * PI)).max(0.0)
}

fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    // Newton iteration on Legendre polynomials: nodes and weights on [0, 1].
    let mut x = vec![0.0; n];
    let mut w = vec![0.0; n];
    for i in 0..n {
        let mut z = (PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        loop {
            let (mut p0, mut p1) = (1.0, z);
            for k in 2..=n {
                let p2 = ((2 * k - 1) as f64 * z * p1 - (k - 1) as f64 * p0) / k as f64;
                p0 = p1;
                p1 = p2;
            }
            let dp = n as f64 * (z * p1 - p0) / (z * z - 1.0);
            let dz = p1 / dp;
            z -= dz;
            if dz.abs() < 1e-15 {
                let (mut q0, mut q1) = (1.0, z);
                for k in 2..=n {
                    let q2 = ((2 * k - 1) as f64 * z * q1 - (k - 1) as f64 * q0) / k as f64;
                    q0 = q1;
                    q1 = q2;
                }
                let dpp = n as f64 * (z * q1 - q0) / (z * z - 1.0);
                x[i] = 0.5 * (1.0 - z);
                w[i] = 1.0 / ((1.0 - z * z) * dpp * dpp);
                break;
            }
        }
    }
    (x, w)
}

#[test]
fn closed_cube_rows_sum_to_one_and_reciprocity_holds() {
    let scene = testing::closed_box(DVec3::ONE, 0.5, 0.0);
    let mesh = Mesh::subdivide(&scene, MeshParams::MaxEdge(0.1)).unwrap();
    assert_eq!(mesh.len(), 600);
    let occ = Occluders::from_mesh(&mesh);
    let settings = MethodSettings::default();
    for name in ANALYTIC {
        let method = form_factor::method_by_name(name, &mesh, &occ, &settings).unwrap();
        let m = method.matrix(LIMIT, &NoProgress).unwrap();
        let mut worst = 0.0f64;
        for i in 0..m.n {
            let sum: f64 = m.row(i).iter().map(|f| *f as f64).sum();
            worst = worst.max((sum - 1.0).abs());
            assert!(m.row(i).iter().all(|f| *f >= 0.0));
        }
        // f32 storage bounds the row sums at about 1e-6.
        assert!(worst < 1e-5, "{name}: worst row-sum error {worst}");
        let mut worst_recip = 0.0f64;
        for i in 0..m.n {
            for j in 0..m.n {
                let a = mesh.area[i] * m.get(i, j) as f64;
                let b = mesh.area[j] * m.get(j, i) as f64;
                if a.max(b) > 0.0 {
                    worst_recip = worst_recip.max((a - b).abs() / a.max(b));
                }
            }
        }
        assert!(
            worst_recip < 1e-6,
            "{name}: reciprocity error {worst_recip}"
        );
    }
}

#[test]
fn rows_and_matrix_agree_and_columns_follow_reciprocity() {
    let scene = testing::cornell_box();
    let mesh = Mesh::subdivide(&scene, MeshParams::Elements(150)).unwrap();
    let occ = Occluders::from_mesh(&mesh);
    let method =
        form_factor::method_by_name("exact", &mesh, &occ, &MethodSettings::default()).unwrap();
    let m = method.matrix(LIMIT, &NoProgress).unwrap();
    let mut row = vec![0.0f32; mesh.len()];
    let mut col = vec![0.0f32; mesh.len()];
    for i in [0usize, 17, 60, mesh.len() - 1] {
        method.row(ElementId::from(i), &mut row);
        for j in 0..mesh.len() {
            let want = m.get(i, j);
            assert!(
                (row[j] - want).abs() <= 1e-6 * want.abs().max(1e-6),
                "{i} {j}"
            );
        }
        method.column(ElementId::from(i), &mut col);
        for j in 0..mesh.len() {
            let want = m.get(j, i);
            assert!(
                (col[j] - want).abs() <= 1e-5 * want.abs().max(1e-6),
                "{j} {i}"
            );
        }
    }
}

#[test]
fn back_facing_and_coplanar_pairs_give_zero() {
    // Two squares side by side in one plane, and a third facing away from both.
    let scene = testing::scene_from_polygons(&[
        ("a", rect_z(0.0, 1.0, 0.0, 1.0, 0.0, true), grey()),
        ("b", rect_z(1.0, 2.0, 0.0, 1.0, 0.0, true), grey()),
        ("c", rect_z(0.0, 1.0, 0.0, 1.0, 1.0, true), grey()),
    ]);
    let mesh = Mesh::subdivide(&scene, MeshParams::Coarse).unwrap();
    let occ = Occluders::from_mesh(&mesh);
    for name in ANALYTIC {
        let method =
            form_factor::method_by_name(name, &mesh, &occ, &MethodSettings::default()).unwrap();
        let m = method.matrix(LIMIT, &NoProgress).unwrap();
        assert_eq!(m.get(0, 1), 0.0, "{name}: coplanar");
        assert_eq!(
            m.get(0, 2),
            0.0,
            "{name}: c faces away from a (its back is towards a)"
        );
        assert_eq!(m.get(2, 0), 0.0, "{name}");
    }
}

/// Two parallel unit squares one unit apart with a centred square blocker of side `s` halfway:
/// the occluded factor by an independent integration: Lambert's formula to the receiver minus
/// Lambert's formula to the part of the blocker's shadow that falls on the receiver, integrated
/// over the emitter by composite Gauss-Legendre.
fn occluded_reference(s: f64) -> f64 {
    let q = rect_z(0.0, 1.0, 0.0, 1.0, 1.0, false);
    let (gx, gw) = gauss_legendre(12);
    let panels = 16;
    let mut total = 0.0;
    for pa in 0..panels {
        for pb in 0..panels {
            for (xa, wa) in gx.iter().zip(&gw) {
                for (xb, wb) in gx.iter().zip(&gw) {
                    let x = DVec3::new(
                        (pa as f64 + xa) / panels as f64,
                        (pb as f64 + xb) / panels as f64,
                        0.0,
                    );
                    let w = wa * wb / (panels * panels) as f64;
                    // Shadow of the blocker [c-s/2, c+s/2]^2 at z = 0.5 on z = 1: scaled by 2
                    // about x.
                    let lo = DVec3::new(0.5 - s / 2.0, 0.5 - s / 2.0, 0.0);
                    let hi = DVec3::new(0.5 + s / 2.0, 0.5 + s / 2.0, 0.0);
                    let sl = x + 2.0 * (lo - x);
                    let sh = x + 2.0 * (hi - x);
                    let (x0, x1) = (sl.x.max(0.0), sh.x.min(1.0));
                    let (y0, y1) = (sl.y.max(0.0), sh.y.min(1.0));
                    let mut f = lambert(x, DVec3::Z, &q);
                    if x1 > x0 && y1 > y0 {
                        f -= lambert(x, DVec3::Z, &rect_z(x0, x1, y0, y1, 1.0, false));
                    }
                    total += w * f;
                }
            }
        }
    }
    total
}

#[test]
fn occluded_plates_match_independent_integration() {
    let side = 0.4;
    let reference = occluded_reference(side);
    // Sanity: the unoccluded C-11 value for unit squares at unit distance is 0.19982.
    let scene = testing::scene_from_polygons(&[
        ("emitter", rect_z(0.0, 1.0, 0.0, 1.0, 0.0, true), grey()),
        ("receiver", rect_z(0.0, 1.0, 0.0, 1.0, 1.0, false), grey()),
        (
            "blocker",
            rect_z(
                0.5 - side / 2.0,
                0.5 + side / 2.0,
                0.5 - side / 2.0,
                0.5 + side / 2.0,
                0.5,
                true,
            ),
            grey(),
        ),
    ]);
    assert!(reference > 0.1 && reference < 0.19982, "{reference}");
    for (params, tol) in [
        (MeshParams::MaxEdge(0.05), 1e-3),
        (MeshParams::MaxEdge(0.1), 1e-3),
    ] {
        let mesh = Mesh::subdivide(&scene, params).unwrap();
        let occ = Occluders::from_mesh(&mesh);
        let mut settings = MethodSettings::default();
        settings.adaptive.tolerance = 1e-4;
        settings.adaptive.max_depth = 5;
        let method = form_factor::method_by_name("adaptive", &mesh, &occ, &settings).unwrap();
        let m = method.matrix(LIMIT, &NoProgress).unwrap();
        let g = group_matrix_by_object(&m, &mesh);
        let got = g.matrix[0][1];
        let rel = (got - reference).abs() / reference;
        assert!(
            rel < tol,
            "{params:?}: got {got}, reference {reference}, rel {rel}"
        );
    }
}

#[test]
fn occlusion_never_raises_a_factor() {
    let scene = testing::cornell_box();
    let mesh = Mesh::subdivide(&scene, MeshParams::Elements(300)).unwrap();
    let occ = Occluders::from_mesh(&mesh);
    let mut settings = MethodSettings::default();
    settings.exact.rays_per_side = 3;
    let occluded = form_factor::method_by_name("exact", &mesh, &occ, &settings)
        .unwrap()
        .matrix(LIMIT, &NoProgress)
        .unwrap();
    settings.exact.occlusion = false;
    let free = form_factor::method_by_name("exact", &mesh, &occ, &settings)
        .unwrap()
        .matrix(LIMIT, &NoProgress)
        .unwrap();
    let mut blocked = 0;
    for (a, b) in occluded.data.iter().zip(&free.data) {
        assert!(*a <= *b * (1.0 + 1e-6) + 1e-12);
        if *a < 0.5 * *b {
            blocked += 1;
        }
    }
    // The blocks hide a good share of pairs from each other.
    assert!(blocked > 1000, "{blocked}");
    // The box is closed but for its front: every row sums to at most 1, up to the error of
    // the sampled visibility of partly hidden pairs. Measured: 5.2e-3 over for element 266 (the
    // short block's back face, beside the tall block, whose row is nearly closed and has many
    // pairs half hidden by the tall block). An independent recomputation of that row with the
    // BVH over all triangles gives 0.9997 (3 x 3 points), 1.0021 (6 x 6) and 1.0001 (12 x 12):
    // the excess is the noise of 3 x 3-point visibility on large elements near a big occluder,
    // which `adaptive` refines. The bound sits just above the measurement.
    for i in 0..occluded.n {
        let s: f64 = occluded.row(i).iter().map(|f| *f as f64).sum();
        assert!(s <= 1.0 + 6e-3, "row {i}: {s}");
    }
}
