//! Hemicube benches: the Cornell box full matrix, and culling on the Cornell box and on a grid
//! of boxes on a floor (many occluders). Prints the culling counters once per scene.
//!
//! `cargo bench -p radiosity --bench hemicube`

use criterion::{criterion_group, criterion_main, Criterion};
use glam::DVec3;
use radiosity::form_factor::hemicube::{Culling, Hemicube, HemicubeParams, Raster, RowStats};
use radiosity::form_factor::FormFactorMethod;
use radiosity::ids::{MaterialId, ObjectId};
use radiosity::progress::NoProgress;
use radiosity::scene::{Material, Object, Scene};
use radiosity::{testing, ElementId, Mesh, MeshParams};
use std::time::Instant;

/// A floor of side `8 k` with a `k x k` grid of unit-ish boxes (5 faces each) on it.
fn box_grid(k: usize) -> Scene {
    let mut s = Scene {
        source: "grid".into(),
        ..Default::default()
    };
    s.materials.push(Material::default_grey());
    s.objects.push(Object {
        name: "floor".into(),
    });
    let side = 4.0 * k as f64;
    s.add_polygon(
        &testing::rect_z(0.0, side, 0.0, side, 0.0, true),
        ObjectId(0),
        MaterialId(0),
        0,
    );
    let p = DVec3::new;
    for a in 0..k {
        for b in 0..k {
            let o = s.objects.len() as u32;
            s.objects.push(Object {
                name: format!("box{a}_{b}"),
            });
            let (x0, y0) = (4.0 * a as f64 + 1.0, 4.0 * b as f64 + 1.0);
            let (x1, y1, h) = (x0 + 2.0, y0 + 2.0, 3.0);
            let faces = [
                testing::rect_z(x0, x1, y0, y1, h, true),
                vec![p(x0, y0, 0.), p(x1, y0, 0.), p(x1, y0, h), p(x0, y0, h)],
                vec![p(x1, y1, 0.), p(x0, y1, 0.), p(x0, y1, h), p(x1, y1, h)],
                vec![p(x0, y1, 0.), p(x0, y0, 0.), p(x0, y0, h), p(x0, y1, h)],
                vec![p(x1, y0, 0.), p(x1, y1, 0.), p(x1, y1, h), p(x1, y0, h)],
            ];
            for f in faces {
                s.add_polygon(&f, ObjectId(o), MaterialId(0), 0);
            }
        }
    }
    s
}

fn stats_and_time(name: &str, mesh: &Mesh, res: usize) {
    let modes = [
        (Raster::Surfaces, Culling::None),
        (Raster::Elements, Culling::None),
        (Raster::Elements, Culling::Bvh),
    ];
    for (raster, culling) in modes {
        let hc = Hemicube::new(
            mesh,
            HemicubeParams {
                res,
                jitter: None,
                culling,
                raster,
            },
        )
        .unwrap();
        let mut row = vec![0.0; mesh.len()];
        let mut st = RowStats::default();
        let rows = (0..mesh.len()).step_by(10);
        let count = rows.len() as u64;
        let t = Instant::now();
        for i in rows {
            st += hc.row_stats(ElementId::from(i), &mut row);
        }
        let dt = t.elapsed().as_secs_f64() / count as f64;
        println!(
            "{name} n={} res={res} {raster:?} {culling:?}: per row: {:.0} nodes visited, {:.0} culled, \
             {:.0} elements tested, {:.0} behind/coplanar, {:.0} outside frusta, \
             {:.0} polygons rasterised, {:.0} pixels; {:.3} ms/row (1 thread)",
            mesh.len(),
            st.nodes_visited as f64 / count as f64,
            st.nodes_culled as f64 / count as f64,
            st.elements_tested as f64 / count as f64,
            st.culled_behind as f64 / count as f64,
            st.culled_frustum as f64 / count as f64,
            st.polygons_rasterised as f64 / count as f64,
            st.pixels_tested as f64 / count as f64,
            dt * 1e3,
        );
    }
}

fn benches(c: &mut Criterion) {
    let cornell = testing::cornell_box();
    let grid = box_grid(8);
    let m_cornell = Mesh::subdivide(&cornell, MeshParams::Elements(10_000)).unwrap();
    let m_grid = Mesh::subdivide(&grid, MeshParams::Elements(10_000)).unwrap();
    stats_and_time("cornell", &m_cornell, 128);
    stats_and_time("box-grid 8x8", &m_grid, 128);

    let hc = Hemicube::new(&m_cornell, HemicubeParams::default()).unwrap();
    let t = Instant::now();
    let m = hc.matrix(u128::MAX, &NoProgress).unwrap();
    println!(
        "cornell n={} res=128 full matrix: {:.2} s ({} threads)",
        m.n,
        t.elapsed().as_secs_f64(),
        rayon::current_num_threads()
    );

    let mut g = c.benchmark_group("hemicube");
    g.sample_size(10);
    let small = Mesh::subdivide(&cornell, MeshParams::Elements(1000)).unwrap();
    let hs = Hemicube::new(&small, HemicubeParams::default()).unwrap();
    g.bench_function("cornell_1000_res128_matrix", |b| {
        b.iter(|| hs.matrix(u128::MAX, &NoProgress).unwrap())
    });
    let mut row = vec![0.0; m_cornell.len()];
    g.bench_function("cornell_10000_res128_row", |b| {
        let mut i = 0usize;
        b.iter(|| {
            hc.row(ElementId::from(i % m_cornell.len()), &mut row);
            i += 97;
        })
    });
    g.finish();
}

criterion_group!(hemi, benches);
criterion_main!(hemi);
