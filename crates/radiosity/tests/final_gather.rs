//! Final gather and light picking through the whole render: furnace, and agreement with the
//! element solution's indirect light.

use glam::DVec3;
use radiosity::mesh::MeshParams;
use radiosity::pipeline::{self, SolveOptions};
use radiosity::progress::NoProgress;
use radiosity::render::{self, DirectLight, RenderParams, Shading};
use radiosity::{testing, Camera, Mesh, Visibility};
use std::f64::consts::PI;

fn vis_of(mesh: &Mesh) -> Visibility {
    let (tris, ids) = mesh.triangles();
    Visibility::build(&tris, &ids)
}

/// A closed box of uniform emission E = pi and reflectance 0.5 has B = 2 pi everywhere. With
/// the final gather every pixel is E + rho (H_direct + H_gathered) = pi + 0.5 (pi + pi): the
/// direct part from the five other (emitting) faces sums their exact factors to 1, and every
/// gather ray reads B - E = pi. So the image is 2 everywhere, whatever the rays hit; the
/// element indirect irradiance is not read at all (zeros are passed).
#[test]
fn furnace_box_with_final_gather_renders_b_over_pi() {
    let scene = testing::closed_box(DVec3::new(2.0, 1.5, 1.0), 0.5, 1.0);
    let mesh = Mesh::subdivide(&scene, MeshParams::MaxEdge(0.5)).unwrap();
    let vis = vis_of(&mesh);
    let b = vec![DVec3::splat(2.0 * PI); mesh.len()];
    let zero = vec![DVec3::ZERO; mesh.len()];
    let camera = Camera {
        origin: DVec3::new(0.7, 0.6, 0.4),
        target: DVec3::new(1.9, 0.2, 0.9),
        up: DVec3::Y,
        fov_deg: 100.0,
    };
    // Light picks (the tree) are left out: the tree has a known bias (ignored tests in
    // render::light_tree) and is off by default.
    for (shading, picks) in [(Shading::Smooth, 0), (Shading::Flat, 0)] {
        let dl = DirectLight::new(&mesh, &zero, 4)
            .unwrap()
            .with_picks(picks)
            .with_final_gather(6);
        let params = RenderParams {
            width: 24,
            height: 16,
            spp: 3,
            camera,
            shading,
            seed: 5,
            edge_spp: 12,
        };
        let (img, _) =
            render::render_with(&mesh, &vis, &b, Some(&dl), &params, &NoProgress).unwrap();
        for p in &img.data {
            for c in p {
                // Every emitter visited: exact.
                assert!((c - 2.0).abs() <= 1e-5, "{shading:?} picks {picks}: {p:?}");
            }
        }
    }
}

/// The Cornell box solved on 1,000 elements, rendered with the element indirect light and with
/// the final gather: the two agree in expectation up to the mesh's discretisation (the gather
/// reads the elements one bounce later), over the whole image and over 4 x 4 tiles.
#[test]
fn final_gather_agrees_with_the_element_indirect_light() {
    let mut o = SolveOptions::for_quality(pipeline::Quality::Preview);
    o.mesh = MeshParams::Elements(1000);
    o.indirect = true;
    let s = pipeline::solve_scene(&testing::cornell_box(), &o, &NoProgress).unwrap();
    let vis = pipeline::element_visibility(&s.mesh);
    let ind = s.indirect.as_ref().unwrap();
    let params = RenderParams {
        width: 32,
        height: 32,
        spp: 4,
        edge_spp: 0,
        ..RenderParams::default()
    };
    let render_with = |gather: usize| {
        let dl = DirectLight::new(&s.mesh, ind, 4)
            .unwrap()
            .with_final_gather(gather);
        render::render_with(
            &s.mesh,
            &vis,
            &s.solution.b,
            Some(&dl),
            &params,
            &NoProgress,
        )
        .unwrap()
        .0
    };
    let elements = render_with(0);
    let gathered = render_with(64);
    let tile_mean = |img: &radiosity::io::Image, tx: usize, ty: usize| {
        let mut m = [0.0f64; 3];
        for y in ty * 8..ty * 8 + 8 {
            for x in tx * 8..tx * 8 + 8 {
                for (mc, pc) in m.iter_mut().zip(img.get(x, y)) {
                    *mc += pc as f64 / 64.0;
                }
            }
        }
        m
    };
    let (mut all_e, mut all_g) = (0.0, 0.0);
    let mut worst = 0.0f64;
    for ty in 0..4 {
        for tx in 0..4 {
            let (e, g) = (tile_mean(&elements, tx, ty), tile_mean(&gathered, tx, ty));
            let (le, lg) = (e.iter().sum::<f64>(), g.iter().sum::<f64>());
            all_e += le;
            all_g += lg;
            println!("tile {tx},{ty}: elements {le:.4} gathered {lg:.4}");
            worst = worst.max(((lg - le) / le).abs());
        }
    }
    let whole = (all_g - all_e) / all_e;
    println!(
        "whole image {:+.3}%, worst tile {:.3}%",
        100.0 * whole,
        100.0 * worst
    );
    assert!(whole.abs() < 0.01, "whole image differs by {whole}");
    assert!(worst < 0.05, "a tile differs by {worst}");
}
