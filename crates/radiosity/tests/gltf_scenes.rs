//! glTF in, glb out: a scene exported as glb (built with `testing::gltf::scene_to_glb`, the way
//! a modelling tool writes one: metres, a transformed root node, triangles, emissive strength)
//! solves to the same per-object radiosity as the same scene as OBJ; the baked glb export holds
//! the solution (`_RADIOSITY` = B, COLOR_0 = B / pi x the stored scale, clamped to 1), and the
//! Khronos validator reports no error on any glb
//! written here (skipped with a message when node or `tools/gltf-validator/node_modules` is
//! missing: `npm ci --prefix tools/gltf-validator`).

use glam::{DMat4, DQuat, DVec3};
use radiosity::io::write_glb;
use radiosity::pipeline::{self, Quality, SolveOptions};
use radiosity::progress::NoProgress;
use radiosity::scene::Scene;
use radiosity::{testing, MeshParams};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The scene as OBJ + MTL text: every surface as triangles (0, k, k + 1), as
/// `scene_to_glb` writes them.
fn obj_text(scene: &Scene) -> (String, String) {
    let mut obj = String::from("mtllib scene.mtl\n");
    let mut mtl = String::new();
    for m in &scene.materials {
        let (r, e) = (m.rho, m.emission);
        writeln!(
            mtl,
            "newmtl {}\nKd {} {} {}\nKe {} {} {}",
            m.name, r.x, r.y, r.z, e.x, e.y, e.z
        )
        .unwrap();
    }
    let mut n = 0;
    for (o, obj_) in scene.objects.iter().enumerate() {
        writeln!(obj, "o {}", obj_.name).unwrap();
        for s in scene.surfaces.iter().filter(|s| s.object.index() == o) {
            writeln!(obj, "usemtl {}", scene.materials[s.material.index()].name).unwrap();
            let v = &s.vertices;
            for t in 1..v.len() - 1 {
                for p in [v[0], v[t], v[t + 1]] {
                    writeln!(obj, "v {} {} {}", p.x, p.y, p.z).unwrap();
                }
                writeln!(obj, "f {} {} {}", n + 1, n + 2, n + 3).unwrap();
                n += 3;
            }
        }
    }
    (obj, mtl)
}

fn solve(scene: &Scene, max_edge: f64) -> Vec<(String, [f64; 3])> {
    let mut opts = SolveOptions::for_quality(Quality::Preview);
    opts.mesh = MeshParams::MaxEdge(max_edge);
    opts.solve.tolerance = 1e-8;
    let solved = pipeline::solve_scene(scene, &opts, &NoProgress).unwrap();
    solved
        .object_radiosity()
        .into_iter()
        .map(|o| (o.name, o.radiosity))
        .collect()
}

#[test]
fn glb_scene_solves_like_the_same_scene_as_obj() {
    let cornell = testing::cornell_box();
    let dir = tempfile::tempdir().unwrap();
    let (obj, mtl) = obj_text(&cornell);
    std::fs::write(dir.path().join("scene.obj"), obj).unwrap();
    std::fs::write(dir.path().join("scene.mtl"), mtl).unwrap();
    // The same box in metres (the OBJ is in millimetres), turned and moved by the root node:
    // the glb's world positions are root * local = the OBJ's / 1000.
    let to_m = DMat4::from_scale(DVec3::splat(1e-3));
    let root = DMat4::from_rotation_translation(
        DQuat::from_axis_angle(DVec3::new(1.0, 2.0, 3.0).normalize(), 0.7),
        DVec3::new(0.3, -1.0, 2.0),
    );
    let metres = {
        let mut s = cornell.clone();
        for surf in &mut s.surfaces {
            for v in &mut surf.vertices {
                *v = to_m.transform_point3(*v);
            }
        }
        s
    };
    // Vertices in the file are root^-1 * (metres); the reader applies root again.
    let glb = testing::gltf::scene_to_glb(&metres, root, &[]);
    let glb_path = dir.path().join("scene.glb");
    std::fs::write(&glb_path, &glb).unwrap();
    let a = Scene::load(dir.path().join("scene.obj").to_str().unwrap()).unwrap();
    let b = Scene::load(glb_path.to_str().unwrap()).unwrap();
    assert_eq!(a.objects.len(), b.objects.len());
    assert!(b.warnings.is_empty(), "{:?}", b.warnings);
    // The glb's scene is the OBJ's scaled to metres and moved by `root`: compare in place.
    let ra = solve(&a, 60.0);
    let rb = solve(&b, 0.060);
    for ((na, ba), (nb, bb)) in ra.iter().zip(&rb) {
        assert_eq!(na, nb);
        for k in 0..3 {
            let rel = (ba[k] - bb[k]).abs() / ba[k].max(1e-12);
            assert!(
                rel < 0.005,
                "{na} channel {k}: OBJ {} vs glb {}",
                ba[k],
                bb[k]
            );
        }
    }
    validate(&[glb_path]);
}

/// `node tools/gltf-validator/validate.mjs FILES`: asserts 0 errors, or says why it skipped.
fn validate(files: &[PathBuf]) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tools/gltf-validator");
    // CI sets RADIOSITY_REQUIRE_GLTF_VALIDATOR=1 (.ci/run), where skipping is a failure.
    let required = std::env::var_os("RADIOSITY_REQUIRE_GLTF_VALIDATOR").is_some();
    if !root.join("node_modules/gltf-validator").is_dir() {
        assert!(
            !required,
            "the glTF validator is required but not installed"
        );
        eprintln!(
            "SKIPPED glTF validation: {} has no node_modules (run `npm ci --prefix tools/gltf-validator`)",
            root.display()
        );
        return;
    }
    let out = match std::process::Command::new("node")
        .arg(root.join("validate.mjs"))
        .args(files)
        .output()
    {
        Ok(o) => o,
        Err(e) => {
            assert!(
                !required,
                "the glTF validator is required: cannot run node: {e}"
            );
            eprintln!("SKIPPED glTF validation: cannot run node: {e}");
            return;
        }
    };
    let stdout = String::from_utf8_lossy(&out.stdout);
    let mut checked = 0;
    for line in stdout.lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        assert_eq!(v["errors"], 0, "validator: {line}");
        checked += 1;
    }
    assert_eq!(
        checked,
        files.len(),
        "validator: {stdout} {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "validator: {stdout}");
}

#[test]
fn baked_glb_holds_the_solution_and_validates() {
    let scene = testing::cornell_box();
    let mut opts = SolveOptions::for_quality(Quality::Preview);
    opts.mesh = MeshParams::Elements(300);
    let solved = pipeline::solve_scene(&scene, &opts, &NoProgress).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("lit.glb");
    write_glb(&path, &solved.mesh, &solved.solution.b, None).unwrap();
    // Read it back with the gltf crate: per object, the area-weighted mean of _RADIOSITY over
    // the triangles (vertex values averaged per triangle) against the solution's vertex
    // radiosity means; COLOR_0 = min(1, B / pi x scale); names, counts, the unlit extension.
    let (doc, buffers, _) = gltf::import(&path).unwrap();
    assert!(doc.extensions_used().any(|e| e == "KHR_materials_unlit"));
    let bytes = std::fs::read(&path).unwrap();
    let glb = gltf::binary::Glb::from_slice(&bytes).unwrap();
    let json: serde_json::Value = serde_json::from_slice(&glb.json).unwrap();
    let scale = json["asset"]["extras"]["radiance_scale"].as_f64().unwrap();
    assert!(scale > 0.0);
    let vb = radiosity::render::vertex_radiosity(&solved.mesh, &solved.solution.b).unwrap();
    let mut triangles = 0;
    for node in doc.nodes() {
        let name = node.name().unwrap();
        let o = solved
            .mesh
            .objects
            .iter()
            .position(|x| x.name == name)
            .unwrap();
        let (mut sum, mut area) = (DVec3::ZERO, 0.0);
        for prim in node.mesh().unwrap().primitives() {
            assert!(prim.material().unlit());
            let r = prim.reader(|b| Some(&buffers[b.index()]));
            let pos: Vec<DVec3> = r
                .read_positions()
                .unwrap()
                .map(|p| DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64))
                .collect();
            let col: Vec<DVec3> = r
                .read_colors(0)
                .unwrap()
                .into_rgb_f32()
                .map(|c| DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64))
                .collect();
            let acc = prim
                .get(&gltf::Semantic::Extras("RADIOSITY".into()))
                .unwrap();
            let rad: Vec<DVec3> =
                gltf::accessor::Iter::<[f32; 3]>::new(acc, |b| Some(&buffers[b.index()][..]))
                    .unwrap()
                    .map(|c| DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64))
                    .collect();
            for (c, r) in col.iter().zip(&rad) {
                let want = (*r / std::f64::consts::PI * scale).min(DVec3::ONE);
                assert!((*c - want).length() < 1e-5, "COLOR_0 {c} vs {want}");
            }
            let idx: Vec<u32> = r.read_indices().unwrap().into_u32().collect();
            for t in idx.chunks(3) {
                let (a, b, c) = (pos[t[0] as usize], pos[t[1] as usize], pos[t[2] as usize]);
                let ar = 0.5 * (b - a).cross(c - a).length();
                let mean = (rad[t[0] as usize] + rad[t[1] as usize] + rad[t[2] as usize]) / 3.0;
                sum += ar * mean;
                area += ar;
                triangles += 1;
            }
        }
        // The same average from the mesh's own vertex radiosity.
        let mesh = &solved.mesh;
        let (mut want, mut wa) = (DVec3::ZERO, 0.0);
        for e in 0..mesh.len() {
            if mesh.object(radiosity::ElementId::from(e)).index() != o {
                continue;
            }
            let el = mesh.elements[e];
            let tris: &[[usize; 3]] = if el[3] == radiosity::mesh::NO_VERTEX {
                &[[0, 1, 2]]
            } else {
                &[[0, 1, 2], [0, 2, 3]]
            };
            for t in tris {
                let p = |k: usize| mesh.positions[el[t[k]] as usize];
                let ar = 0.5 * (p(1) - p(0)).cross(p(2) - p(0)).length();
                want += ar
                    * (vb[el[t[0]] as usize] + vb[el[t[1]] as usize] + vb[el[t[2]] as usize])
                    / 3.0;
                wa += ar;
            }
        }
        assert!((area - wa).abs() < 1e-4 * wa, "{name}: area {area} vs {wa}");
        let (got, want) = (sum / area, want / wa);
        assert!(
            (got - want).length() < 1e-5 * want.length().max(1e-9),
            "{name}: {got} vs {want}"
        );
    }
    let quads = solved
        .mesh
        .elements
        .iter()
        .filter(|e| e[3] != radiosity::mesh::NO_VERTEX)
        .count();
    assert_eq!(triangles, solved.mesh.len() + quads);
    // A two-sided scene exports both sides.
    let mut two = testing::closed_box(DVec3::ONE, 0.5, 1.0);
    two.make_two_sided();
    let mut opts = SolveOptions::for_quality(Quality::Preview);
    opts.mesh = MeshParams::MaxEdge(0.5);
    let solved2 = pipeline::solve_scene(&two, &opts, &NoProgress).unwrap();
    let path2 = dir.path().join("two.glb");
    write_glb(&path2, &solved2.mesh, &solved2.solution.b, Some(-2.0)).unwrap();
    validate(&[path, path2]);
}
