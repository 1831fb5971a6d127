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

/// The per-pixel direct pass and the element solution describe the same light: averaged over a
/// wall that no shadow crosses, the rendered radiance with direct light per pixel equals the
/// element solution's (the direct part is exact there, the indirect part is the solution's).
#[test]
fn per_pixel_direct_light_agrees_with_the_solution_on_average() {
    let mut o = SolveOptions::for_quality(pipeline::Quality::Preview);
    o.mesh = MeshParams::Elements(1500);
    o.indirect = true;
    let s = pipeline::solve_scene(&cornell_box(), &o, &NoProgress).unwrap();
    let vis = pipeline::element_visibility(&s.mesh);
    let dl = DirectLight::new(&s.mesh, s.indirect.as_ref().unwrap(), 4).unwrap();
    let params = RenderParams {
        width: 96,
        height: 96,
        spp: 4,
        edge_spp: 0,
        ..RenderParams::default()
    };
    let b = &s.solution.b;
    let plain = render::render(&s.mesh, &vis, b, &params, &NoProgress).unwrap();
    let (direct, rays) =
        render::render_with(&s.mesh, &vis, b, Some(&dl), &params, &NoProgress).unwrap();
    assert!(rays > 0);
    // The back wall's centre band (image rows 20..40, columns 30..66 of 96), well above the
    // blocks and below the ceiling: lit by the light with no shadow.
    let mean = |img: &radiosity::io::Image| {
        let mut m = DVec3::ZERO;
        for y in 20..40 {
            for x in 30..66 {
                m += DVec3::from(img.data[y * 96 + x].map(|v| v as f64));
            }
        }
        m / (20.0 * 36.0)
    };
    let (p, d) = (mean(&plain), mean(&direct));
    let rel = ((d - p) / p).abs().max_element();
    assert!(rel < 0.01, "direct per pixel {d} vs solution {p}");
}
