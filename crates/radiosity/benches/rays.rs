//! Ray-query throughput (`cargo bench -p radiosity --bench rays`; criterion reports Melem/s =
//! Mrays/s). Run with `RAYON_NUM_THREADS=2` to compare with bench/RAYS.md.
//!
//! (a) 1M random rays (origins in [-1.5, 1.5]^3, uniform directions) into an 81,920-triangle
//!     icosphere (level 6): closest hit and occlusion.
//! (b) 1M shadow rays between random points of random element pairs of the Cornell box meshed
//!     at 100k elements: occluders = the unmeshed surfaces (ignoring the endpoints' surfaces)
//!     and = all element triangles (ignoring the two elements).

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use radiosity::testing::cornell_box;
use radiosity::visibility::workloads::{icosphere, random_rays, shadow_rays};
use radiosity::visibility::{Visibility, NO_ID};
use radiosity::{Mesh, MeshParams};
use std::time::Duration;

const N: usize = 1_000_000;

fn icosphere_rays(c: &mut Criterion) {
    let tris = icosphere(6);
    let ids: Vec<u32> = (0..tris.len() as u32).collect();
    let vis = Visibility::build(&tris, &ids);
    let rays = random_rays(N, 1);
    let mut g = c.benchmark_group("icosphere82k");
    g.sample_size(10).measurement_time(Duration::from_secs(4));
    g.throughput(Throughput::Elements(N as u64));
    let ig1 = vec![NO_ID; N];
    let ig2 = vec![[NO_ID; 2]; N];
    let mut hits = vec![None; N];
    g.bench_function("closest_hit_1M", |b| {
        b.iter(|| vis.closest_hit_batch(&rays, &ig1, &mut hits))
    });
    let mut occ = vec![false; N];
    g.bench_function("occluded_1M", |b| {
        b.iter(|| vis.occluded_batch(&rays, &ig2, &mut occ))
    });
    g.throughput(Throughput::Elements(tris.len() as u64));
    g.bench_function("build", |b| b.iter(|| Visibility::build(&tris, &ids)));
    g.finish();
}

fn cornell_shadow_rays(c: &mut Criterion) {
    let mesh = Mesh::subdivide(&cornell_box(), MeshParams::Elements(100_000)).expect("mesh");
    let (rays, elem_pairs, surf_pairs) = shadow_rays(&mesh, N, 2);
    let (st, sid) = mesh.surface_triangles();
    let (et, eid) = mesh.triangles();
    let surf = Visibility::build(&st, &sid);
    let elem = Visibility::build(&et, &eid);
    let mut g = c.benchmark_group("cornell100k");
    g.sample_size(10).measurement_time(Duration::from_secs(4));
    g.throughput(Throughput::Elements(N as u64));
    let mut occ = vec![false; N];
    g.bench_function("shadow_surfaces_1M", |b| {
        b.iter(|| surf.occluded_batch(&rays, &surf_pairs, &mut occ))
    });
    g.bench_function("shadow_elements_1M", |b| {
        b.iter(|| elem.occluded_batch(&rays, &elem_pairs, &mut occ))
    });
    g.throughput(Throughput::Elements(et.len() as u64));
    g.bench_function("build_elements", |b| {
        b.iter(|| Visibility::build(&et, &eid))
    });
    g.finish();
}

criterion_group!(benches, icosphere_rays, cornell_shadow_rays);
criterion_main!(benches);
