//! Contact lines (blocks standing on the floor) and the per-pixel direct light of the renderer.

use glam::DVec3;
use radiosity::mesh::MeshParams;
use radiosity::pipeline::{self, SolveOptions};
use radiosity::progress::NoProgress;
use radiosity::render::{self, DirectLight, RenderParams};
use radiosity::testing::cornell_box;

fn luminance(c: [f64; 3]) -> f64 {
    0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]
}

fn object_means(elements: usize, exposure: bool) -> Vec<(String, f64)> {
    let mut o = SolveOptions::for_quality(pipeline::Quality::Preview);
    o.mesh = MeshParams::Elements(elements);
    o.exposure = exposure;
    o.solve.tolerance = 1e-7;
    let s = pipeline::solve_scene(&cornell_box(), &o, &NoProgress).unwrap();
    s.object_radiosity()
        .into_iter()
        .map(|r| (r.name, luminance(r.radiosity)))
        .collect()
}

/// A coarse mesh whose floor elements straddle the block footprints leaks the light their
/// hidden parts would reflect (into the blocks' interiors). With exposed areas
/// (`radiosity::exposure`) the coarse object means agree with a fine mesh; without, they read
/// low. Both directions are asserted, so the test fails if the remedy stops doing anything.
#[test]
fn exposed_areas_remove_the_contact_leak_of_coarse_meshes() {
    let fine = object_means(2500, true);
    let coarse = object_means(1000, true);
    let leaky = object_means(1000, false);
    let mut worst = (0.0f64, String::new());
    let mut worst_leak = 0.0f64;
    for ((name, f), ((_, c), (_, l))) in fine.iter().zip(coarse.iter().zip(&leaky)) {
        if name == "light" {
            continue;
        }
        let e = (c - f) / f;
        if e.abs() > worst.0.abs() {
            worst = (e, name.clone());
        }
        worst_leak = worst_leak.min((l - f) / f);
        println!(
            "{name:<18} fine {f:.5} coarse {c:.5} ({:+.3}%) without exposure {l:.5} ({:+.3}%)",
            100.0 * e,
            100.0 * (l - f) / f
        );
    }
    assert!(
        worst.0.abs() < 0.004,
        "coarse mesh with exposure: {} off by {:.3}%",
        worst.1,
        100.0 * worst.0
    );
    assert!(
        worst_leak < -0.015,
        "without exposure the coarse mesh should read low (worst {:.3}%)",
        100.0 * worst_leak
    );
}

/// The per-pixel direct pass and the element solution describe the same light: on every back
/// wall element that no shadow crosses, the area mean of the per-point direct irradiance (6 x 6
/// midpoints) plus the element's indirect irradiance gives back the element's radiosity.
#[test]
fn per_pixel_direct_light_agrees_with_the_solution_per_element() {
    let mut o = SolveOptions::for_quality(pipeline::Quality::Preview);
    o.mesh = MeshParams::Elements(1500);
    o.indirect = true;
    let s = pipeline::solve_scene(&cornell_box(), &o, &NoProgress).unwrap();
    let m = &s.mesh;
    let ind = s.indirect.as_ref().unwrap();
    let dl = DirectLight::new(m, ind, 16).unwrap();
    let (rho, e) = (m.rho(), m.emission());
    let mut checked = 0;
    for el in 0..m.len() {
        let id = radiosity::ElementId::from(el);
        // Upper back wall: above both blocks, so the light is fully visible.
        if m.objects[m.object(id).index()].name != "back_wall" || m.centroid[el].y < 360.0 {
            continue;
        }
        let poly = m.polygon(id);
        let k = 6;
        let mut hd = DVec3::ZERO;
        for a in 0..k {
            for b in 0..k {
                let (u, v) = ((a as f64 + 0.5) / k as f64, (b as f64 + 0.5) / k as f64);
                let p = radiosity::sampling::point_on_polygon(poly.vertices(), u, v);
                let (h, _) = dl.direct_irradiance(p, m.normal[el], m.surface[el].0, 0);
                hd += h / (k * k) as f64;
            }
        }
        let b = e[el] + rho[el] * (hd + ind[el]);
        let want = s.solution.b[el];
        let rel = ((b - want) / want).abs().max_element();
        assert!(
            rel < 1e-3,
            "element {el} at {}: {b} vs {want}",
            m.centroid[el]
        );
        checked += 1;
    }
    assert!(checked >= 20, "{checked} elements checked");
}

/// The renderer with direct light per pixel casts shadow rays and reports them.
#[test]
fn per_pixel_render_counts_its_shadow_rays() {
    let mut o = SolveOptions::for_quality(pipeline::Quality::Preview);
    o.mesh = MeshParams::Elements(300);
    o.indirect = true;
    let s = pipeline::solve_scene(&cornell_box(), &o, &NoProgress).unwrap();
    let vis = pipeline::element_visibility(&s.mesh);
    let dl = DirectLight::new(&s.mesh, s.indirect.as_ref().unwrap(), 4).unwrap();
    let params = RenderParams {
        width: 32,
        height: 32,
        spp: 1,
        edge_spp: 0,
        ..RenderParams::default()
    };
    let (_, rays) = render::render_with(
        &s.mesh,
        &vis,
        &s.solution.b,
        Some(&dl),
        &params,
        &NoProgress,
    )
    .unwrap();
    // At least 4 rays for each of the pixels that see a lit, reflecting surface.
    assert!(rays >= 4 * 32 * 16, "{rays}");
}
