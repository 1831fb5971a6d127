//! Rendering and output files: camera convention, furnace, shading, one-sided faces, writers.

use glam::DVec3;
use radiosity::io::{Display, Image, Tonemap};
use radiosity::progress::NoProgress;
use radiosity::render::{render, PinholeCamera, RenderParams, Shading};
use radiosity::scene::builtin::cornell_camera;
use radiosity::{testing, Camera, ElementId, Error, Mesh, MeshParams, Visibility};
use std::f64::consts::PI;
use std::path::Path;

fn vis_of(mesh: &Mesh) -> Visibility {
    let (tris, ids) = mesh.triangles();
    Visibility::build(&tris, &ids)
}

#[test]
fn cornell_camera_sees_red_left_and_back_wall_above_tall_block() {
    let scene = testing::cornell_box();
    let mesh = Mesh::subdivide(&scene, MeshParams::Coarse).unwrap();
    let vis = vis_of(&mesh);
    let cam = PinholeCamera::new(&cornell_camera(), 32, 32).unwrap();
    let object_at = |x: f64, y: f64| {
        let ray = radiosity::visibility::Ray {
            origin: cam.origin.as_vec3(),
            dir: cam.direction(x, y).as_vec3(),
            tmax: f32::MAX,
        };
        let hit = vis.closest_hit(&ray, radiosity::visibility::NO_ID).unwrap();
        mesh.objects[mesh.object(ElementId(hit.id)).index()]
            .name
            .clone()
    };
    // The image centre looks along x = 278, where the tall block (x in 265..472, 330 high)
    // stands in front of the back wall; above the block the back wall is seen.
    assert_eq!(object_at(16.0, 16.0), "tall_block");
    let (x, y) = cam.project(DVec3::new(278.0, 450.0, 559.0)).unwrap();
    assert!((x - 16.0).abs() < 1e-9 && y < 16.0);
    assert_eq!(object_at(x, y), "back_wall");
    // The tall block (x > 278, towards the red wall) is in the left half.
    let (x, y) = cam.project(DVec3::new(368.0, 165.0, 351.0)).unwrap();
    assert!(x < 16.0);
    assert_eq!(object_at(x, y), "tall_block");
    // Render each object in its own colour-coded radiosity: the left image half must be red wall.
    let names: Vec<&str> = mesh.objects.iter().map(|o| o.name.as_str()).collect();
    let b: Vec<DVec3> = (0..mesh.len())
        .map(|e| {
            let n = names[mesh.object(ElementId::from(e)).index()];
            match n {
                "left_wall_red" => DVec3::new(PI, 0.0, 0.0),
                "right_wall_green" => DVec3::new(0.0, PI, 0.0),
                _ => DVec3::ZERO,
            }
        })
        .collect();
    let params = RenderParams {
        width: 32,
        height: 32,
        spp: 1,
        shading: Shading::Flat,
        ..RenderParams::default()
    };
    let img = render(&mesh, &vis, &b, &params, &NoProgress).unwrap();
    let (mut red_left, mut red_right, mut green_left, mut green_right) = (0, 0, 0, 0);
    for y in 0..32 {
        for x in 0..32 {
            let p = img.get(x, y);
            if p[0] == 1.0 {
                if x < 16 {
                    red_left += 1
                } else {
                    red_right += 1
                }
            }
            if p[1] == 1.0 {
                if x < 16 {
                    green_left += 1
                } else {
                    green_right += 1
                }
            }
        }
    }
    assert!(red_left > 20 && red_right == 0, "{red_left} {red_right}");
    assert!(
        green_right > 20 && green_left == 0,
        "{green_left} {green_right}"
    );
}

#[test]
fn furnace_box_renders_b_over_pi_everywhere() {
    let scene = testing::closed_box(DVec3::new(2.0, 1.5, 1.0), 0.5, 1.0);
    let mesh = Mesh::subdivide(&scene, MeshParams::MaxEdge(0.5)).unwrap();
    let vis = vis_of(&mesh);
    // Closed box: B = E / (1 - rho) = pi * 1 / 0.5 = 2 pi, so radiance 2.
    let b_val = PI / (1.0 - 0.5);
    let b = vec![DVec3::splat(b_val); mesh.len()];
    let want = (b_val / PI) as f32;
    let camera = Camera {
        origin: DVec3::new(0.7, 0.6, 0.4),
        target: DVec3::new(1.9, 0.2, 0.9),
        up: DVec3::Y,
        fov_deg: 100.0,
    };
    for shading in [Shading::Smooth, Shading::Flat] {
        for spp in [1, 3, 4] {
            let params = RenderParams {
                width: 24,
                height: 16,
                spp,
                camera,
                shading,
                seed: 5,
                edge_spp: 0,
            };
            let img = render(&mesh, &vis, &b, &params, &NoProgress).unwrap();
            for p in &img.data {
                for c in p {
                    assert!((c - want).abs() <= 1e-6 * want, "{shading:?} {spp}: {p:?}");
                }
            }
        }
    }
}

#[test]
fn back_faces_and_misses_are_black_emitters_show_radiance() {
    // One unit square at z = 0 facing +z, emitting radiance 3 (B = 3 pi); seen from +z it is
    // lit, from -z it is black; rays that miss it are black.
    let up = testing::rect_z(-1.0, 1.0, -1.0, 1.0, 0.0, true);
    let m = radiosity::Material {
        name: "lamp".into(),
        rho: DVec3::ZERO,
        emission: DVec3::splat(3.0),
    };
    let scene = testing::scene_from_polygons(&[("lamp", up, m)]);
    let mesh = Mesh::subdivide(&scene, MeshParams::MaxEdge(0.5)).unwrap();
    let vis = vis_of(&mesh);
    let b = mesh.emission();
    for (z, lit) in [(3.0, true), (-3.0, false)] {
        let params = RenderParams {
            width: 16,
            height: 16,
            spp: 4,
            camera: Camera {
                origin: DVec3::new(0.0, 0.0, z),
                target: DVec3::ZERO,
                up: DVec3::Y,
                fov_deg: 20.0,
            },
            shading: Shading::Smooth,
            seed: 0,
            edge_spp: 0,
        };
        let img = render(&mesh, &vis, &b, &params, &NoProgress).unwrap();
        // tan(10 deg) * 3 = 0.53 < 1: the square fills the view.
        for p in &img.data {
            let want = if lit { 3.0 } else { 0.0 };
            assert!(p.iter().all(|c| (c - want).abs() < 1e-5), "z {z}: {p:?}");
        }
        // Wide view: the corners miss the square and are black.
        let wide = RenderParams {
            camera: Camera {
                fov_deg: 120.0,
                ..params.camera
            },
            ..params
        };
        let img = render(&mesh, &vis, &b, &wide, &NoProgress).unwrap();
        assert_eq!(img.get(0, 0), [0.0; 3]);
        let centre = img.get(8, 8)[0];
        assert_eq!(centre > 0.0, lit);
    }
}

#[test]
fn smooth_render_of_a_linear_field_matches_it() {
    // A plate facing the camera, perpendicular to the view axis: the hit point is affine in the
    // film position, so a pixel's mean over its samples is the field at the mean sample point,
    // within the field's variation over one pixel of the centre.
    let plate = testing::rect_z(0.0, 8.0, 0.0, 8.0, 0.0, true);
    let scene =
        testing::scene_from_polygons(&[("plate", plate, radiosity::Material::default_grey())]);
    let mesh = Mesh::subdivide(&scene, MeshParams::MaxEdge(1.0)).unwrap();
    let vis = vis_of(&mesh);
    let field = |p: DVec3| DVec3::new(2.0 + 0.5 * p.x, 1.0 + 0.25 * p.y, 3.0 + 0.1 * (p.x - p.y));
    let b: Vec<DVec3> = mesh.centroid.iter().map(|c| field(*c)).collect();
    let camera = Camera {
        origin: DVec3::new(4.0, 4.0, 10.0),
        target: DVec3::new(4.0, 4.0, 0.0),
        up: DVec3::Y,
        fov_deg: 30.0,
    };
    let (w, h) = (20, 20);
    let params = RenderParams {
        width: w,
        height: h,
        spp: 9,
        camera,
        shading: Shading::Smooth,
        seed: 3,
        edge_spp: 0,
    };
    let img = render(&mesh, &vis, &b, &params, &NoProgress).unwrap();
    let flat = render(
        &mesh,
        &vis,
        &b,
        &RenderParams {
            shading: Shading::Flat,
            ..params
        },
        &NoProgress,
    )
    .unwrap();
    let cam = PinholeCamera::new(&camera, w, h).unwrap();
    let at = |x: f64, y: f64| {
        let d = cam.direction(x, y);
        cam.origin + d * (-cam.origin.z / d.z)
    };
    let pixel_size = at(1.0, 0.0).x - at(0.0, 0.0).x;
    let grad = 0.5f64.hypot(0.25).max(0.1 * 2f64.sqrt());
    let (mut checked, mut smooth_err, mut flat_err) = (0, 0.0f64, 0.0f64);
    for y in 0..h {
        for x in 0..w {
            let p = at(x as f64 + 0.5, y as f64 + 0.5);
            // Interior of the plate: elements off the border, where vertex means are exact.
            if !(p.x > 1.0 + pixel_size
                && p.x < 7.0 - pixel_size
                && p.y > 1.0 + pixel_size
                && p.y < 7.0 - pixel_size)
            {
                continue;
            }
            checked += 1;
            let want = field(p) / PI;
            let got = img.get(x, y);
            let fl = flat.get(x, y);
            for c in 0..3 {
                let tol = grad * pixel_size / PI;
                let e = (got[c] as f64 - want[c]).abs();
                assert!(
                    e <= tol + 1e-6,
                    "pixel {x},{y} ch {c}: {} vs {}",
                    got[c],
                    want[c]
                );
                smooth_err = smooth_err.max(e);
                flat_err = flat_err.max((fl[c] as f64 - want[c]).abs());
            }
        }
    }
    assert!(checked > 100, "{checked}");
    // Flat shading is off by up to half an element's variation: much worse than smooth.
    assert!(
        flat_err > 4.0 * smooth_err,
        "flat {flat_err} smooth {smooth_err}"
    );
}

#[test]
fn render_rejects_bad_input() {
    let mesh = Mesh::subdivide(&testing::cornell_box(), MeshParams::Coarse).unwrap();
    let vis = vis_of(&mesh);
    let b = vec![DVec3::ONE; mesh.len()];
    let small = RenderParams {
        width: 4,
        height: 4,
        ..RenderParams::default()
    };
    assert!(matches!(
        render(&mesh, &vis, &b[1..], &small, &NoProgress),
        Err(Error::InvalidArgument(_))
    ));
    let zero = RenderParams { spp: 0, ..small };
    assert!(render(&mesh, &vis, &b, &zero, &NoProgress).is_err());
    let empty = RenderParams { width: 0, ..small };
    assert!(render(&mesh, &vis, &b, &empty, &NoProgress).is_err());
}

fn test_image() -> Image {
    let (w, h) = (13, 7);
    let data = (0..w * h)
        .map(|k| {
            let (x, y) = ((k % w) as f32, (k / w) as f32);
            [
                0.01 + x * 0.37,
                1e-3 * (1.0 + y) * (1.0 + y),
                50.0 * (x + 1.0) / (y + 1.0),
            ]
        })
        .collect();
    Image::from_data(w, h, data).unwrap()
}

#[test]
fn float_writers_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let img = test_image();
    for (ext, rel) in [("exr", 0.0f32), ("pfm", 0.0), ("hdr", 1.0 / 128.0)] {
        let p = dir.path().join(format!("img.{ext}"));
        img.write(&p, &Display::default()).unwrap();
        let back = Image::read(&p).unwrap();
        assert_eq!((back.width, back.height), (img.width, img.height), "{ext}");
        for (a, b) in img.data.iter().zip(&back.data) {
            // RGBE shares one exponent: the error is relative to the brightest channel.
            let m = a[0].max(a[1]).max(a[2]);
            for c in 0..3 {
                assert!((a[c] - b[c]).abs() <= rel * m, "{ext}: {a:?} vs {b:?}");
            }
        }
    }
    // A wide image takes the RLE path of the HDR writer.
    let wide = Image::from_data(
        300,
        2,
        (0..600)
            .map(|k| {
                if k % 100 < 50 {
                    [1.0, 2.0, 3.0]
                } else {
                    [k as f32, 0.0, 0.5]
                }
            })
            .collect(),
    )
    .unwrap();
    let p = dir.path().join("wide.hdr");
    wide.write(&p, &Display::default()).unwrap();
    let back = Image::read(&p).unwrap();
    assert!(std::fs::metadata(&p).unwrap().len() < 600 * 4);
    for (a, b) in wide.data.iter().zip(&back.data) {
        let m = a[0].max(a[1]).max(a[2]);
        for c in 0..3 {
            assert!((a[c] - b[c]).abs() <= m / 128.0);
        }
    }
}

#[test]
fn png_round_trips_to_8_bits() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("img.png");
    // Values in [0, 1] at EV 0 with the linear curve come back within one 8-bit sRGB step.
    let img = Image::from_data(
        16,
        16,
        (0..256)
            .map(|k| [k as f32 / 255.0, 1.0 - k as f32 / 255.0, 0.5])
            .collect(),
    )
    .unwrap();
    let display = Display {
        exposure: Some(0.0),
        tonemap: Tonemap::Linear,
    };
    img.write(&p, &display).unwrap();
    let back = Image::read(&p).unwrap();
    use radiosity::io::image::srgb_encode;
    for (a, b) in img.data.iter().zip(&back.data) {
        for c in 0..3 {
            assert!((srgb_encode(a[c]) - srgb_encode(b[c])).abs() <= 0.5 / 255.0 + 1e-6);
        }
    }
    // Automatic exposure + ACES: brighter input never gives a darker output.
    let hdr = test_image();
    let p2 = dir.path().join("hdr.png");
    hdr.write(&p2, &Display::default()).unwrap();
    let back = Image::read(&p2).unwrap();
    let mut pairs: Vec<(f32, f32)> = hdr
        .data
        .iter()
        .zip(&back.data)
        .map(|(a, b)| (a[2], b[2]))
        .collect();
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    assert!(pairs.windows(2).all(|w| w[0].1 <= w[1].1));
    assert!(pairs.first().unwrap().1 < pairs.last().unwrap().1);
}

fn listing(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn writes_are_atomic_and_unknown_extensions_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let img = test_image();
    for ext in ["png", "exr", "hdr", "pfm"] {
        img.write(&dir.path().join(format!("a.{ext}")), &Display::default())
            .unwrap();
    }
    assert_eq!(
        listing(dir.path()),
        vec!["a.exr", "a.hdr", "a.pfm", "a.png"]
    );
    // A failing write (invalid image) leaves the old file intact and no temporary behind.
    let before = std::fs::read(dir.path().join("a.exr")).unwrap();
    let broken = Image {
        width: 5,
        height: 5,
        data: vec![[1.0; 3]; 3],
    };
    let err = broken
        .write(&dir.path().join("a.exr"), &Display::default())
        .unwrap_err();
    assert!(matches!(err, Error::Write { .. }));
    assert_eq!(std::fs::read(dir.path().join("a.exr")).unwrap(), before);
    let err = img
        .write(&dir.path().join("a.tiff"), &Display::default())
        .unwrap_err();
    assert!(err.to_string().contains("png, exr, hdr, pfm"), "{err}");
    assert_eq!(
        listing(dir.path()),
        vec!["a.exr", "a.hdr", "a.pfm", "a.png"]
    );
    // Reading garbage is a parse error, not a panic.
    std::fs::write(dir.path().join("bad.pfm"), b"PF\n3 3\n-1\nshort").unwrap();
    assert!(matches!(
        Image::read(&dir.path().join("bad.pfm")),
        Err(Error::Parse { .. })
    ));
    std::fs::write(dir.path().join("bad.hdr"), b"#?RADIANCE\n\n-Y 2 +X 2\n\x01").unwrap();
    assert!(matches!(
        Image::read(&dir.path().join("bad.hdr")),
        Err(Error::Parse { .. })
    ));
}

#[test]
fn cornell_ply_export_parses_back() {
    let mesh = Mesh::subdivide(&testing::cornell_box(), MeshParams::Elements(400)).unwrap();
    let b = mesh.emission();
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("cornell.ply");
    radiosity::io::write_ply(
        &p,
        &mesh,
        &b,
        radiosity::io::PlyFormat::Binary,
        &Display::default(),
    )
    .unwrap();
    let d = radiosity::io::read_ply(&p).unwrap();
    assert_eq!(d.positions.len(), mesh.positions.len());
    assert_eq!(d.faces.len(), mesh.len());
    // Light vertices carry radiosity pi * (17, 12, 4); vertices elsewhere are 0.
    let lit = d.radiosity.iter().filter(|r| r[0] > 0.0).count();
    assert!(lit > 0 && lit < d.positions.len());
    for r in d.radiosity.iter().filter(|r| r[0] > 0.0) {
        assert!((r[0] as f64 - 17.0 * PI).abs() < 1e-3, "{r:?}");
    }
    assert_eq!(listing(dir.path()), vec!["cornell.ply"]);
}

/// Light borders get `16 x edge_spp` samples whatever `spp` is: at `spp = edge_spp` they used
/// to keep their `spp` (the second pass was skipped), so a bright lamp's border pixels were
/// 16x noisier at 64 spp than at 16 (measured on the Cornell box at 128 x 128: 4.3% image
/// error against Mitsuba at 64 spp, 1.8% at 16).
#[test]
fn light_borders_are_resampled_at_any_spp() {
    let scene = testing::cornell_box();
    let mesh = Mesh::subdivide(&scene, MeshParams::Coarse).unwrap();
    let vis = vis_of(&mesh);
    // A lamp 100x brighter than the walls.
    let b: Vec<DVec3> = (0..mesh.len())
        .map(|e| {
            let o = &mesh.objects[mesh.object(ElementId::from(e)).index()].name;
            DVec3::splat(if o == "light" { 50.0 * PI } else { 0.5 * PI })
        })
        .collect();
    let img = |spp: u32| {
        let params = RenderParams {
            width: 24,
            height: 24,
            spp,
            shading: Shading::Flat,
            camera: cornell_camera(),
            ..RenderParams::default()
        };
        render(&mesh, &vis, &b, &params, &NoProgress).unwrap()
    };
    let reference = img(4096);
    let err = |spp: u32| {
        let a = img(spp);
        let mut sum = 0.0;
        for y in 0..24 {
            for x in 0..24 {
                let (p, q) = (a.get(x, y), reference.get(x, y));
                sum += (0..3).map(|c| (p[c] - q[c]).powi(2) as f64).sum::<f64>();
            }
        }
        sum
    };
    let (e16, e64) = (err(16), err(64));
    assert!(e16 > 0.0, "the lamp's border is in view");
    // The same border samples either way (independent): equal in expectation; 16x before.
    assert!(e64 < 2.0 * e16, "64 spp: {e64}, 16 spp: {e16}");
}
