//! Progressive refinement with hemicubes on the Cornell box: shots and time to a tolerance, for
//! a list of overrelaxation factors.
//!
//! `cargo run --release -p radiosity --example southwell_shots -- ELEMENTS TOLERANCE W [W ...]`
//!
//! Hemicube res 128, columns on demand (no stored matrix), shots in batches of one per rayon
//! thread, as `radiosity solve --solver southwell --form-factors hemicube` runs them.

use radiosity::form_factor::hemicube::{Hemicube, HemicubeParams};
use radiosity::solve::southwell::Southwell;
use radiosity::solve::{SolveParams, Solver, System};
use radiosity::testing::cornell_box;
use radiosity::transport::OnDemand;
use radiosity::{Mesh, MeshParams};
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let elements: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(2000);
    let tolerance: f64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(0.01);
    let ws: Vec<f64> = if args.len() > 3 {
        args[3..].iter().map(|s| s.parse().unwrap()).collect()
    } else {
        vec![1.0]
    };
    let mesh = Mesh::subdivide(&cornell_box(), MeshParams::Elements(elements)).unwrap();
    let hc = Hemicube::new(&mesh, HemicubeParams::default()).unwrap();
    let transport = OnDemand::new(&hc);
    let rho = mesh.rho();
    let emission = mesh.emission();
    let system = System::new(&mesh.area, &rho, &emission);
    for w in ws {
        let params = SolveParams {
            tolerance,
            overrelaxation: w,
            max_iterations: 1_000_000,
            shots_per_step: Some(rayon::current_num_threads()),
            ..SolveParams::default()
        };
        let mut s = Southwell::new(system, &transport, &params).unwrap();
        let t = Instant::now();
        let mut marks = Vec::new();
        let mut next_mark = 0.1;
        while !s.converged() && s.shots() < 20 * mesh.len() {
            s.step().unwrap();
            while s.residual() <= next_mark && next_mark >= tolerance {
                marks.push(format!("{next_mark}: {}", s.shots()));
                next_mark /= 10f64.sqrt();
            }
        }
        println!(
            "n={} tol={tolerance} w={w}: {} shots ({:.2} n) in {:.2} s, residual {:.3e}; \
             shots at unshot fraction {}",
            mesh.len(),
            s.shots(),
            s.shots() as f64 / mesh.len() as f64,
            t.elapsed().as_secs_f64(),
            s.residual(),
            marks.join(", ")
        );
    }
}
