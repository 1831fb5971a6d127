//! Rendering memory and time of a large element solution, without solving it: the Cornell box
//! meshed into about `ELEMENTS` elements, a synthetic radiosity (emission plus a smooth field),
//! then the element BVH, the per-pixel direct light (light tree, indirect irradiance per
//! vertex) and a `WIDTH x WIDTH` render at `SPP` samples with `GATHER` final-gather rays.
//!
//! `cargo run --release -p radiosity --example render_million -- [ELEMENTS] [WIDTH] [SPP] [GATHER]`
//! (defaults 1000000 512 4 0); run under `/usr/bin/time -v` for the peak RSS of the whole
//! process. Prints the element count and the time of each phase.

use glam::DVec3;
use radiosity::progress::NoProgress;
use radiosity::render::{self, DirectLight, RenderParams};
use radiosity::testing::cornell_box;
use radiosity::{Mesh, MeshParams};
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arg = |k: usize, d: usize| args.get(k).and_then(|s| s.parse().ok()).unwrap_or(d);
    let (elements, width, spp, gather) = (arg(1, 1_000_000), arg(2, 512), arg(3, 4), arg(4, 0));
    let t = Instant::now();
    let mesh = Mesh::subdivide(&cornell_box(), MeshParams::Elements(elements)).unwrap();
    let mesh_s = t.elapsed().as_secs_f64();
    // A smooth synthetic solution: B = E + rho * H with H falling off from the light.
    let rho = mesh.rho();
    let e = mesh.emission();
    let light = DVec3::new(278.0, 548.0, 279.0);
    let h: Vec<DVec3> = mesh
        .centroid
        .iter()
        .map(|c| DVec3::splat(0.5 + 0.5 * (-(c.distance(light) / 400.0)).exp()))
        .collect();
    let b: Vec<DVec3> = (0..mesh.len()).map(|i| e[i] + rho[i] * h[i]).collect();
    let indirect: Vec<DVec3> = h.iter().map(|x| *x * 0.4).collect();
    drop((rho, e, h));
    let t = Instant::now();
    let vis = radiosity::pipeline::element_visibility(&mesh);
    let bvh_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let dl = DirectLight::new(&mesh, &indirect, 4)
        .unwrap()
        .with_final_gather(gather);
    drop(indirect);
    let direct_s = t.elapsed().as_secs_f64();
    let params = RenderParams {
        width,
        height: width,
        spp: spp as u32,
        ..RenderParams::default()
    };
    let t = Instant::now();
    let (img, rays) =
        render::render_with(&mesh, &vis, &b, Some(&dl), &params, &NoProgress).unwrap();
    let render_s = t.elapsed().as_secs_f64();
    let mean: f64 = img.data.iter().map(|p| p[1] as f64).sum::<f64>() / img.data.len() as f64;
    println!(
        "elements {} mesh {mesh_s:.2} s, element bvh {bvh_s:.2} s, direct setup {direct_s:.2} s, \
         render {width}x{width} at {spp} spp, gather {gather}: {render_s:.2} s ({rays} shadow rays, \
         mean green {mean:.4})",
        mesh.len()
    );
}
