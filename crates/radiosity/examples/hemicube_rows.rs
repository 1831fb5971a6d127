//! Hemicube rows on the Cornell box, one thread, for profiling (callgrind) and for checking
//! that a rasteriser change leaves the rows as they were.
//!
//! `cargo run --release -p radiosity --example hemicube_rows -- ELEMENTS RES STRIDE [none|bvh]
//! [surfaces|elements] [--save FILE | --compare FILE]`
//!
//! Computes the rows of every `STRIDE`-th element and prints the culling counters, the time
//! per row and a checksum. `--save` writes the rows (little-endian f32) to FILE; `--compare`
//! reads such a file and prints how far the rows are from it (L1 over each row, and how many
//! entries differ).

use radiosity::form_factor::hemicube::{Culling, Hemicube, HemicubeParams, Raster, RowStats};
use radiosity::testing::cornell_box;
use radiosity::{ElementId, Mesh, MeshParams};
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let num = |k: usize, d: usize| args.get(k).and_then(|s| s.parse().ok()).unwrap_or(d);
    let (elements, res, stride) = (num(1, 2000), num(2, 128), num(3, 10));
    let culling = match args.get(4).map(String::as_str) {
        Some("none") => Culling::None,
        _ => Culling::Bvh,
    };
    let raster = match args.get(5).map(String::as_str) {
        Some("elements") => Raster::Elements,
        _ => Raster::Surfaces,
    };
    let flag = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|k| args.get(k + 1).cloned())
    };
    let mesh = Mesh::subdivide(&cornell_box(), MeshParams::Elements(elements)).unwrap();
    let n = mesh.len();
    let hc = Hemicube::new(
        &mesh,
        HemicubeParams {
            res,
            jitter: None,
            culling,
            raster,
        },
    )
    .unwrap();
    let mut row = vec![0.0f32; n];
    let mut all = Vec::new();
    let mut st = RowStats::default();
    let rows: Vec<usize> = (0..n).step_by(stride.max(1)).collect();
    let t = Instant::now();
    let mut checksum = 0.0f64;
    for &i in &rows {
        st += hc.row_stats(ElementId::from(i), &mut row);
        checksum += row
            .iter()
            .enumerate()
            .map(|(j, &f)| f as f64 * (1 + j % 7) as f64)
            .sum::<f64>();
        all.extend_from_slice(&row);
    }
    let dt = t.elapsed().as_secs_f64();
    let c = rows.len() as f64;
    println!(
        "n={n} res={res} {culling:?} {raster:?} rows={}: {:.3} ms/row; per row {:.0} elements tested, \
         {:.0} polygons, {:.0} pixels; checksum {checksum:.9}",
        rows.len(),
        1e3 * dt / c,
        st.elements_tested as f64 / c,
        st.polygons_rasterised as f64 / c,
        st.pixels_tested as f64 / c,
    );
    if let Some(path) = flag("--save") {
        let bytes: Vec<u8> = all.iter().flat_map(|f| f.to_le_bytes()).collect();
        std::fs::write(path, bytes).unwrap();
    }
    if let Some(path) = flag("--compare") {
        let bytes = std::fs::read(path).unwrap();
        let old: Vec<f32> = bytes
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        assert_eq!(old.len(), all.len(), "different row set");
        let (mut worst, mut mean, mut differ, mut bigger) = (0.0f64, 0.0f64, 0usize, 0usize);
        for (a, b) in all.chunks(n).zip(old.chunks(n)) {
            let mut l1 = 0.0f64;
            for (x, y) in a.iter().zip(b) {
                let d = (*x as f64 - *y as f64).abs();
                l1 += d;
                if d > 0.0 {
                    differ += 1;
                }
                if d > 1e-6 * (*y as f64).abs().max(1e-9) {
                    bigger += 1;
                }
            }
            worst = worst.max(l1);
            mean += l1 / c;
        }
        println!(
            "vs {}: row L1 difference mean {mean:.3e}, worst {worst:.3e}; {differ} entries \
             differ, {bigger} by more than 1e-6 relative",
            flag("--compare").unwrap()
        );
    }
}
