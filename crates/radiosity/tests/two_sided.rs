//! Two-sided surfaces: each side its own unknowns, both block light, and rays leaving one side
//! never hit the other at t ~ 0. Checked against analytic view factors (coaxial parallel
//! squares, Howell C-11) and the furnace.

mod common;

use glam::DVec3;
use radiosity::form_factor::{self, MethodSettings, Occluders};
use radiosity::pipeline::{self, Quality, SolveOptions};
use radiosity::progress::NoProgress;
use radiosity::scene::{Material, Object};
use radiosity::testing;
use radiosity::{ElementId, MaterialId, Mesh, MeshParams, ObjectId, Scene, SurfaceId};

fn mat(name: &str, rho: f64, e: f64) -> Material {
    Material {
        name: name.into(),
        rho: DVec3::splat(rho),
        emission: DVec3::splat(e),
    }
}

/// Unit squares at z = -1 (facing up, `bottom`), z = 0 (the two-sided `plate`) and z = 1
/// (facing down, `top`).
fn sandwich(e_top: f64, e_bottom: f64, rho_plate: f64) -> Scene {
    let mut s = Scene {
        source: "sandwich".into(),
        ..Default::default()
    };
    for (k, (name, poly, m)) in [
        (
            "top",
            testing::rect_z(0., 1., 0., 1., 1.0, false),
            mat("top", 0.0, e_top),
        ),
        (
            "plate",
            testing::rect_z(0., 1., 0., 1., 0.0, true),
            mat("plate", rho_plate, 0.0),
        ),
        (
            "bottom",
            testing::rect_z(0., 1., 0., 1., -1.0, true),
            mat("bottom", 0.0, e_bottom),
        ),
    ]
    .into_iter()
    .enumerate()
    {
        s.objects.push(Object { name: name.into() });
        s.materials.push(m);
        let first = s.surfaces.len();
        s.add_polygon(&poly, ObjectId(k as u32), MaterialId(k as u32), 0);
        if name == "plate" {
            assert_eq!(s.add_back_sides(first..s.surfaces.len()), 1);
        }
    }
    s
}

/// Sum over `from`'s elements of A_i F_ij into `to`'s elements, divided by `from`'s area.
fn surface_factor(mesh: &Mesh, f: &form_factor::FormFactorMatrix, from: u32, to: u32) -> f64 {
    let (a, b) = (
        mesh.surface_elements[from as usize].clone(),
        mesh.surface_elements[to as usize].clone(),
    );
    let mut g = 0.0;
    let mut area = 0.0;
    for i in a {
        area += mesh.area[i as usize];
        for j in b.clone() {
            g += mesh.area[i as usize] * f.row(i as usize)[j as usize] as f64;
        }
    }
    g / area
}

/// Unit squares one apart: F = 0.19982 (C-11).
fn f_unit_squares() -> f64 {
    common::c11(1.0, 1.0, 1.0)
}

#[test]
fn each_side_sees_its_own_half_space_and_the_plate_blocks_both_ways() {
    let scene = sandwich(1.0, 2.0, 0.5);
    // Surfaces: 0 top, 1 plate front (+z), 2 plate back (-z, added right after its front),
    // 3 bottom.
    assert_eq!(scene.twins, vec![(SurfaceId(1), SurfaceId(2))]);
    let mesh = Mesh::subdivide(&scene, MeshParams::MaxEdge(0.25)).unwrap();
    let occ = Occluders::from_mesh(&mesh);
    let want = f_unit_squares();
    for method in ["exact", "adaptive", "hemicube"] {
        let mut settings = MethodSettings::default();
        settings.hemicube.res = 256;
        let m = form_factor::method_by_name(method, &mesh, &occ, &settings).unwrap();
        let f = m.matrix(1 << 30, &NoProgress).unwrap();
        let tol = if method == "hemicube" { 0.01 } else { 1e-3 };
        let front_to_top = surface_factor(&mesh, &f, 1, 0);
        // The other way round (the emitter's hemicubes see both sides of the plate).
        let top_to_front = surface_factor(&mesh, &f, 0, 1);
        assert!(
            (top_to_front - want).abs() < tol * want,
            "{method}: top -> front {top_to_front} vs {want}"
        );
        let back_to_bottom = surface_factor(&mesh, &f, 2, 3);
        assert!(
            (front_to_top - want).abs() < tol * want,
            "{method}: front -> top {front_to_top} vs {want}"
        );
        assert!(
            (back_to_bottom - want).abs() < tol * want,
            "{method}: back -> bottom {back_to_bottom} vs {want}"
        );
        // Each side sees nothing on the other side, nor its twin.
        for (from, to) in [(1, 3), (2, 0), (1, 2), (2, 1), (0, 2), (3, 1)] {
            let x = surface_factor(&mesh, &f, from, to);
            assert!(x == 0.0, "{method}: F {from} -> {to} = {x}");
        }
        // The plate blocks the emitters from each other entirely.
        let through = surface_factor(&mesh, &f, 0, 3);
        assert!(
            through == 0.0,
            "{method}: top -> bottom through the plate {through}"
        );
    }
}

#[test]
fn each_side_has_its_own_radiosity() {
    // Black emitters: B_side = rho E F exactly (no interreflection).
    let scene = sandwich(1.0, 2.0, 0.5);
    let mut opts = SolveOptions::for_quality(Quality::Preview);
    opts.mesh = MeshParams::MaxEdge(0.25);
    opts.solve.tolerance = 1e-9;
    let solved = pipeline::solve_scene(&scene, &opts, &NoProgress).unwrap();
    let mesh = &solved.mesh;
    let mean = |s: usize| -> f64 {
        let r = mesh.surface_elements[s].clone();
        let (mut p, mut a) = (0.0, 0.0);
        for e in r {
            p += mesh.area[e as usize] * solved.solution.b[e as usize].x;
            a += mesh.area[e as usize];
        }
        p / a
    };
    let f = f_unit_squares();
    let pi = std::f64::consts::PI;
    let (front, back) = (mean(1), mean(2));
    assert!((front - 0.5 * pi * f).abs() < 1e-3 * front, "front {front}");
    assert!(
        (back - 0.5 * 2.0 * pi * f).abs() < 1e-3 * back,
        "back {back}"
    );
    // Twin elements cover the same polygon with opposite normals.
    for e in mesh.surface_elements[1].clone() {
        let e = ElementId(e);
        let t = mesh.twin_element(e).unwrap();
        assert_eq!(mesh.twin_element(t), Some(e));
        assert!(mesh.centroid[e.index()].distance(mesh.centroid[t.index()]) < 1e-12);
        assert!((mesh.normal[e.index()] + mesh.normal[t.index()]).length() < 1e-12);
        assert_eq!(mesh.occluder(e), mesh.occluder(t));
    }
}

#[test]
fn furnace_with_a_two_sided_wall_inside() {
    // A closed box, with a two-sided partition across its middle leaving a gap: every element
    // of a uniform enclosure has B = E / (1 - rho) only if every row sums to 1, which fails if a
    // side's rays hit its twin (lost energy) or pass through the partition (none lost, but the
    // box halves would see each other through it: checked above).
    let mut scene = testing::closed_box(DVec3::new(2.0, 1.0, 1.0), 0.5, 1.0);
    let first = scene.surfaces.len();
    // The partition x = 1, y in [0, 0.8], z in [0, 1], front facing +x.
    let p = |y: f64, z: f64| DVec3::new(1.0, y, z);
    scene.add_polygon(
        &[p(0., 0.), p(0.8, 0.), p(0.8, 1.), p(0., 1.)],
        ObjectId(0),
        MaterialId(0),
        0,
    );
    assert_eq!(scene.add_back_sides(first..first + 1), 1);
    let mut opts = SolveOptions::for_quality(Quality::Preview);
    opts.mesh = MeshParams::MaxEdge(0.2);
    opts.solve.tolerance = 1e-9;
    opts.settings.exact.rays_per_side = 4;
    let solved = pipeline::solve_scene(&scene, &opts, &NoProgress).unwrap();
    let want = std::f64::consts::PI / 0.5;
    let mesh = &solved.mesh;
    for s in [first, first + 1] {
        let r = mesh.surface_elements[s].clone();
        let (mut p, mut a) = (0.0, 0.0);
        for e in r {
            p += mesh.area[e as usize] * solved.solution.b[e as usize].x;
            a += mesh.area[e as usize];
        }
        let b = p / a;
        assert!((b - want).abs() < 0.01 * want, "side {s}: {b} vs {want}");
    }
}

#[test]
fn obj_opt_in_makes_every_surface_two_sided() {
    let mut scene = sandwich(1.0, 2.0, 0.5);
    let before = scene.surfaces.len();
    // The plate is already two-sided; the emitters get back sides.
    assert_eq!(scene.make_two_sided(), 2);
    assert_eq!(scene.surfaces.len(), before + 2);
    assert_eq!(scene.twins.len(), 3);
    let mesh = Mesh::subdivide(&scene, MeshParams::MaxEdge(0.5)).unwrap();
    assert_eq!(mesh.surface_twin.len(), mesh.surface_elements.len());
    // The occlusion structure holds each geometry once.
    let (tris, _) = mesh.surface_triangles();
    assert_eq!(tris.len(), 3 * 2);
}
