//! Dumps the `rays` bench workloads as raw little-endian files for the Embree side-by-side
//! (bench/rays/run.sh), then times our BVH on exactly those rays.
//!
//! `cargo run --release -p radiosity --example ray_dump -- OUT_DIR [N_RAYS]`
//!
//! Per case `C` (`ico`: icosphere level 6 with random rays; `cornell`: Cornell box at 100k
//! elements, surface occluders, shadow rays; `mc`: the Cornell box at 10k elements, surface
//! occluders, the cosine rays Monte Carlo radiosity casts, `N / 10,000` from each element in
//! turn, unbounded): `C_tris.f32` (9 floats per triangle),
//! `C_org.f32`, `C_dir.f32` (3 floats per ray), `C_tmax.f32`, and our answers `C_occ.u8`
//! (occluded), `C_hit.u32` (closest triangle index or u32::MAX). For `cornell` the Embree side
//! trims the segment to `[1e-4, 1 - 1e-4]` instead of ignoring the endpoints' surfaces, for `mc`
//! it starts the ray at `t = 1e-3` (a millionth of the box) instead of ignoring the sender's.

use radiosity::testing::cornell_box;
use radiosity::visibility::workloads::{
    cosine_rays, flat_f32, icosphere, random_rays, shadow_rays, split_rays,
};
use radiosity::visibility::{Ray, Visibility, NO_ID};
use radiosity::{Mesh, MeshParams};
use std::io::Write;
use std::path::Path;
use std::time::Instant;

fn write(dir: &Path, name: &str, bytes: &[u8]) -> std::io::Result<()> {
    std::fs::File::create(dir.join(name))?.write_all(bytes)
}

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn best_of<F: FnMut()>(reps: usize, mut f: F) -> f64 {
    (0..reps)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

fn case(
    dir: &Path,
    name: &str,
    tris: &[[glam::DVec3; 3]],
    ids: &[u32],
    rays: &[Ray],
    ignore: &[[u32; 2]],
) -> std::io::Result<()> {
    let t0 = Instant::now();
    let vis = Visibility::build(tris, ids);
    let build = t0.elapsed().as_secs_f64();
    let (o, d, tmax) = split_rays(rays);
    write(
        dir,
        &format!("{name}_tris.f32"),
        &f32_bytes(&flat_f32(tris)),
    )?;
    let flat =
        |v: &[glam::Vec3]| f32_bytes(&v.iter().flat_map(|x| x.to_array()).collect::<Vec<_>>());
    write(dir, &format!("{name}_org.f32"), &flat(&o))?;
    write(dir, &format!("{name}_dir.f32"), &flat(&d))?;
    write(dir, &format!("{name}_tmax.f32"), &f32_bytes(&tmax))?;
    let n = rays.len();
    let mut occ = vec![false; n];
    let mut hits = vec![None; n];
    let ig1: Vec<u32> = ignore.iter().map(|p| p[0]).collect();
    let t_occ = best_of(5, || vis.occluded_batch(rays, ignore, &mut occ));
    let t_hit = best_of(5, || vis.closest_hit_batch(rays, &ig1, &mut hits));
    write(
        dir,
        &format!("{name}_occ.u8"),
        &occ.iter().map(|&b| b as u8).collect::<Vec<_>>(),
    )?;
    let hit_idx: Vec<u8> = hits
        .iter()
        .flat_map(|h| h.map_or(u32::MAX, |h| h.triangle).to_le_bytes())
        .collect();
    write(dir, &format!("{name}_hit.u32"), &hit_idx)?;
    let threads = rayon::current_num_threads();
    println!(
        "ours {name}: {} tris, {n} rays, {threads} threads, build {:.1} ms, occluded {:.2} Mrays/s, \
         closest {:.2} Mrays/s, occluded fraction {:.4}",
        tris.len(),
        build * 1e3,
        n as f64 / t_occ / 1e6,
        n as f64 / t_hit / 1e6,
        occ.iter().filter(|&&b| b).count() as f64 / n as f64
    );
    Ok(())
}

fn main() -> std::io::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let dir = Path::new(args.get(1).map(String::as_str).unwrap_or("target/rays"));
    let n: usize = args
        .get(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1_000_000);
    std::fs::create_dir_all(dir)?;

    let tris = icosphere(6);
    let ids: Vec<u32> = (0..tris.len() as u32).collect();
    let rays = random_rays(n, 1);
    case(dir, "ico", &tris, &ids, &rays, &vec![[NO_ID; 2]; n])?;

    let mesh = Mesh::subdivide(&cornell_box(), MeshParams::Elements(100_000))
        .map_err(|e| std::io::Error::other(e.to_string()))?;
    let (rays, _, surf_pairs) = shadow_rays(&mesh, n, 2);
    let (st, sid) = mesh.surface_triangles();
    case(dir, "cornell", &st, &sid, &rays, &surf_pairs)?;

    let mesh = Mesh::subdivide(&cornell_box(), MeshParams::Elements(10_000))
        .map_err(|e| std::io::Error::other(e.to_string()))?;
    let per = (n / mesh.len()).max(1) as u32;
    let (rays, ignore) = cosine_rays(&mesh, per, 3);
    let pairs: Vec<[u32; 2]> = ignore.iter().map(|&s| [s, NO_ID]).collect();
    let (st, sid) = mesh.surface_triangles();
    case(dir, "mc", &st, &sid, &rays, &pairs)?;
    Ok(())
}
