//! Hemicube form factors against closed forms (Howell's catalogue C-11, C-14, coaxial discs),
//! an occluded pair against a fine numeric integration, and closed-box row sums.

use glam::DVec3;
use radiosity::form_factor::hemicube::{Hemicube, HemicubeParams};
use radiosity::form_factor::FormFactorMethod;
use radiosity::ids::{MaterialId, ObjectId};
use radiosity::scene::{Material, Object, Scene};
use radiosity::{testing, ElementId, Mesh, MeshParams};
mod common;

use std::f64::consts::PI;

fn grey() -> Material {
    Material::default_grey()
}

/// A disc of radius `r` (an `n`-gon of the same area, as `n` fan triangles; the factor of
/// equal-area 24-gons differs from the discs' by a second-order amount, not separated from
/// the hemicube error in the convergence table) in the plane
/// z = `z`, facing +z or -z.
fn disc(r: f64, z: f64, up: bool, n: usize) -> Vec<Vec<DVec3>> {
    let rn = r * (2.0 * PI / (n as f64 * (2.0 * PI / n as f64).sin())).sqrt();
    let c = DVec3::new(0.0, 0.0, z);
    (0..n)
        .map(|k| {
            let p = |k: usize| {
                let t = 2.0 * PI * k as f64 / n as f64;
                DVec3::new(rn * t.cos(), rn * t.sin(), z)
            };
            if up {
                vec![c, p(k), p(k + 1)]
            } else {
                vec![c, p(k + 1), p(k)]
            }
        })
        .collect()
}

/// A scene of objects, each a list of polygons.
fn scene_of(objects: &[(&str, Vec<Vec<DVec3>>)]) -> Scene {
    let mut scene = Scene {
        source: "test".into(),
        ..Default::default()
    };
    scene.materials.push(grey());
    for (k, (name, polys)) in objects.iter().enumerate() {
        scene.objects.push(Object {
            name: name.to_string(),
        });
        for p in polys {
            scene.add_polygon(p, ObjectId(k as u32), MaterialId(0), 0);
        }
    }
    scene
}

/// Object-to-object factor `F_ab = sum_{i in a} A_i sum_{j in b} F_ij / A_a` with hemicubes
/// on the elements of object `a` only.
fn object_factor(mesh: &Mesh, hc: &Hemicube, a: u32, b: u32) -> f64 {
    let mut row = vec![0.0f32; mesh.len()];
    let (mut num, mut area) = (0.0, 0.0);
    for i in 0..mesh.len() {
        if mesh.object(ElementId::from(i)) != ObjectId(a) {
            continue;
        }
        hc.row(ElementId::from(i), &mut row);
        let s: f64 = (0..mesh.len())
            .filter(|&j| mesh.object(ElementId::from(j)) == ObjectId(b))
            .map(|j| row[j] as f64)
            .sum();
        num += mesh.area[i] * s;
        area += mesh.area[i];
    }
    num / area
}

/// Sender meshed `sender_edge`, receivers one element per surface (the hemicube's object sums
/// do not depend on the receiver mesh).
fn mesh_sender_fine(scene: &Scene, sender_edge: f64) -> Mesh {
    Mesh::subdivide(scene, MeshParams::MaxEdge(sender_edge)).unwrap()
}

fn hemicube(mesh: &Mesh, res: usize, jitter: Option<u64>) -> Hemicube {
    Hemicube::new(
        mesh,
        HemicubeParams {
            res,
            jitter,
            ..Default::default()
        },
    )
    .unwrap()
}

fn parallel_scene() -> Scene {
    scene_of(&[
        ("a", vec![testing::rect_z(0.0, 1.0, 0.0, 1.0, 0.0, true)]),
        ("b", vec![testing::rect_z(0.0, 1.0, 0.0, 1.0, 1.0, false)]),
    ])
}

fn perpendicular_scene() -> Scene {
    // a: the unit square in z = 0 facing +z; b: the square x = 0, facing +x, sharing y-edge.
    let b = vec![
        DVec3::new(0.0, 0.0, 0.0),
        DVec3::new(0.0, 1.0, 0.0),
        DVec3::new(0.0, 1.0, 1.0),
        DVec3::new(0.0, 0.0, 1.0),
    ];
    scene_of(&[
        ("a", vec![testing::rect_z(0.0, 1.0, 0.0, 1.0, 0.0, true)]),
        ("b", vec![b]),
    ])
}

fn disc_scene() -> Scene {
    scene_of(&[
        ("a", disc(1.0, 0.0, true, 48)),
        ("b", disc(0.7, 0.8, false, 48)),
    ])
}

fn occluded_scene() -> Scene {
    scene_of(&[
        ("a", vec![testing::rect_z(0.0, 1.0, 0.0, 1.0, 0.0, true)]),
        ("b", vec![testing::rect_z(0.0, 1.0, 0.0, 1.0, 1.0, false)]),
        (
            "blocker",
            vec![testing::rect_z(0.25, 0.75, 0.2, 0.7, 0.5, true)],
        ),
    ])
}

/// Point-to-rectangle factor for a point at the origin facing +z and the rectangle
/// `[x0, x1] x [y0, y1]` in the plane z = c (corner formula with inclusion-exclusion).
fn point_to_rect(x0: f64, x1: f64, y0: f64, y1: f64, c: f64) -> f64 {
    let g = |x: f64, y: f64| {
        let (a, b) = (x / c, y / c);
        let (sa, sb) = ((1.0 + a * a).sqrt(), (1.0 + b * b).sqrt());
        (a / sa * (b / sa).atan() + b / sb * (a / sb).atan()) / (2.0 * PI)
    };
    g(x1, y1) - g(x0, y1) - g(x1, y0) + g(x0, y0)
}

/// Reference for the occluded pair: F from the unit plate z = 0 to the unit plate z = 1 with
/// the blocker `[0.25, 0.75] x [0.2, 0.7]` at z = 0.5, by the midpoint rule over the sender
/// (`m x m` points) of the exact point factor of the unshadowed part of the receiver.
fn occluded_reference(m: usize) -> f64 {
    let mut sum = 0.0;
    for i in 0..m {
        for j in 0..m {
            let (px, py) = ((i as f64 + 0.5) / m as f64, (j as f64 + 0.5) / m as f64);
            let full = point_to_rect(-px, 1.0 - px, -py, 1.0 - py, 1.0);
            // Shadow of the blocker on z = 1 from the point: scale by 2 about the point.
            let (sx0, sx1) = (2.0 * (0.25 - px), 2.0 * (0.75 - px));
            let (sy0, sy1) = (2.0 * (0.2 - py), 2.0 * (0.7 - py));
            let (ix0, ix1) = (sx0.max(-px), sx1.min(1.0 - px));
            let (iy0, iy1) = (sy0.max(-py), sy1.min(1.0 - py));
            let shadow = if ix0 < ix1 && iy0 < iy1 {
                point_to_rect(ix0, ix1, iy0, iy1, 1.0)
            } else {
                0.0
            };
            sum += full - shadow;
        }
    }
    sum / (m * m) as f64
}

#[test]
fn analytic_formulas_are_right() {
    // Known catalogue values: unit squares 1 apart 0.1998; perpendicular unit squares 0.2000.
    assert!((common::c11(1.0, 1.0, 1.0) - 0.19982).abs() < 1e-4);
    assert!((common::c14(1.0, 1.0, 1.0) - 0.20004).abs() < 1e-4);
    // Discs: equal radii 1 at distance 1: (3 - sqrt 5) / 2.
    assert!((common::c41(1.0, 1.0, 1.0) - (3.0 - 5f64.sqrt()) / 2.0).abs() < 1e-12);
    // Numeric reference without the blocker is C-11.
    let m = 200;
    let mut s = 0.0;
    for i in 0..m {
        for j in 0..m {
            let (px, py) = ((i as f64 + 0.5) / m as f64, (j as f64 + 0.5) / m as f64);
            s += point_to_rect(-px, 1.0 - px, -py, 1.0 - py, 1.0);
        }
    }
    assert!((s / (m * m) as f64 - common::c11(1.0, 1.0, 1.0)).abs() < 2e-5);
}

/// Relative error of the hemicube object factor for one case.
fn case_error(case: &str, res: usize, sender_edge: f64, jitter: Option<u64>) -> f64 {
    let (scene, want) = match case {
        "parallel" => (parallel_scene(), common::c11(1.0, 1.0, 1.0)),
        "perpendicular" => (perpendicular_scene(), common::c14(1.0, 1.0, 1.0)),
        "discs" => (disc_scene(), common::c41(1.0, 0.7, 0.8)),
        _ => (occluded_scene(), occluded_reference(400)),
    };
    // The fan triangles of the discs are long and thin: mesh them coarser (about as many
    // sender elements as the plates get).
    let edge = if case == "discs" {
        3.4 * sender_edge
    } else {
        sender_edge
    };
    let mesh = mesh_sender_fine(&scene, edge);
    let hc = hemicube(&mesh, res, jitter);
    let got = object_factor(&mesh, &hc, 0, 1);
    (got - want) / want
}

#[test]
fn object_factors_at_res_512_within_2_percent() {
    for case in ["parallel", "perpendicular", "discs", "occluded"] {
        let err = case_error(case, 512, 0.1, None);
        assert!(err.abs() < 0.02, "{case}: relative error {err}");
    }
}

#[test]
fn error_shrinks_with_resolution() {
    // Parallel plates, coarse sender grid; measured bound at res 512 (see the module header).
    let e32 = case_error("parallel", 32, 0.2, None).abs();
    let e512 = case_error("parallel", 512, 0.2, None).abs();
    assert!(e512 < e32, "{e32} -> {e512}");
    // Measured 0.74% (mostly the 5 x 5 midpoint rule over the sender, not the pixels).
    assert!(e512 < 0.01, "res 512: {e512}");
}

#[test]
fn closed_box_rows_sum_to_one_with_jitter() {
    let scene = testing::closed_box(DVec3::new(2.0, 1.0, 1.0), 0.5, 0.0);
    let mesh = Mesh::subdivide(&scene, MeshParams::MaxEdge(0.25)).unwrap();
    let hc = hemicube(&mesh, 32, Some(11));
    let m = hc
        .matrix(u128::MAX, &radiosity::progress::NoProgress)
        .unwrap();
    for i in 0..mesh.len() {
        let s: f64 = m.row(i).iter().map(|&f| f as f64).sum();
        assert!((s - 1.0).abs() < 1e-5, "row {i}: {s}");
    }
    // Reciprocity at the face level (floor 2 x 1 against the x0 end wall 1 x 1).
    let face = |e: usize| mesh.surface[e].index();
    let mut ff = [[0.0f64; 6]; 6];
    for i in 0..mesh.len() {
        for j in 0..mesh.len() {
            ff[face(i)][face(j)] += mesh.area[i] * m.get(i, j) as f64;
        }
    }
    for a in 0..6 {
        for b in 0..a {
            let rel = (ff[a][b] - ff[b][a]).abs() / ff[a][b].max(ff[b][a]);
            assert!(rel < 0.03, "faces {a}, {b}: {} vs {}", ff[a][b], ff[b][a]);
        }
    }
}

#[test]
fn column_is_reciprocal_row() {
    let mesh = Mesh::subdivide(&occluded_scene(), MeshParams::MaxEdge(0.25)).unwrap();
    let hc = hemicube(&mesh, 64, None);
    let j = ElementId(3);
    let mut col = vec![0.0; mesh.len()];
    let mut row = vec![0.0; mesh.len()];
    hc.column(j, &mut col);
    hc.row(j, &mut row);
    for i in 0..mesh.len() {
        let want = mesh.area[j.index()] * row[i] as f64 / mesh.area[i];
        assert!((col[i] as f64 - want).abs() <= 1e-6 * want.max(1e-6));
    }
}

/// Prints the convergence table of the module header:
/// `cargo test --release -p radiosity --test hemicube -- --ignored convergence_table --nocapture`
#[test]
#[ignore]
fn convergence_table() {
    println!(
        "| res | parallel | perpendicular | discs | occluded | parallel jitter | perp. jitter |"
    );
    println!(
        "|-----|----------|---------------|-------|----------|-----------------|--------------|"
    );
    for res in [8, 16, 32, 64, 128, 256, 512, 1024] {
        let e = |c, j| 100.0 * case_error(c, res, 0.05, j);
        println!(
            "| {res} | {:+.3}% | {:+.3}% | {:+.3}% | {:+.3}% | {:+.3}% | {:+.3}% |",
            e("parallel", None),
            e("perpendicular", None),
            e("discs", None),
            e("occluded", None),
            e("parallel", Some(1)),
            e("perpendicular", Some(1)),
        );
    }
}

/// The hemicube against the `exact` method on the Cornell matrix: per-row relative error
/// |sum_j |F_h - F_e|| / sum_j F_e, mean and worst over rows, as the resolution grows.
#[test]
#[ignore = "measurement printout: cargo test --release --test hemicube -- --ignored cornell_rows --nocapture"]
fn cornell_rows_against_exact() {
    use radiosity::form_factor::{self, MethodSettings, Occluders};
    use radiosity::progress::NoProgress;
    let scene = radiosity::testing::cornell_box();
    let mesh = radiosity::Mesh::subdivide(&scene, radiosity::MeshParams::Elements(1000)).unwrap();
    let occ = Occluders::from_mesh(&mesh);
    let mut settings = MethodSettings::default();
    settings.exact.rays_per_side = 4;
    let exact = form_factor::method_by_name("exact", &mesh, &occ, &settings)
        .unwrap()
        .matrix(1 << 32, &NoProgress)
        .unwrap();
    for res in [32, 64, 128, 256, 512] {
        settings.hemicube.res = res;
        let h = form_factor::method_by_name("hemicube", &mesh, &occ, &settings)
            .unwrap()
            .matrix(1 << 32, &NoProgress)
            .unwrap();
        let (mut mean, mut worst, mut rows) = (0.0f64, 0.0f64, 0usize);
        let mut errs = Vec::new();
        for i in 0..exact.n {
            let (mut d, mut s) = (0.0f64, 0.0f64);
            for j in 0..exact.n {
                d += (h.get(i, j) as f64 - exact.get(i, j) as f64).abs();
                s += exact.get(i, j) as f64;
            }
            if s < 1e-6 {
                continue; // an element that sees nothing (the floor under a block)
            }
            let e = d / s;
            rows += 1;
            mean += e;
            worst = worst.max(e);
            errs.push(e);
        }
        errs.sort_by(|a, b| a.partial_cmp(b).unwrap());
        eprintln!(
            "res {res:4}: row L1 error mean {:.2}%, median {:.2}%, worst {:.2}% ({rows} rows)",
            100.0 * mean / rows as f64,
            100.0 * errs[errs.len() / 2],
            100.0 * worst
        );
    }
}
