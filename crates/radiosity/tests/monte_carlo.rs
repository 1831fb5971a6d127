//! Monte Carlo radiosity (`mc-shooting`, `mc-gathering`) against physics and the deterministic
//! solvers: the furnace, agreement with the direct solver within the reported error, energy
//! balance, thread-count invariance, and the coverage of the error estimate; and hemicube,
//! Monte Carlo and hierarchical results of one scene against exact factors.

use glam::DVec3;
use radiosity::mesh::MeshParams;
use radiosity::pipeline::{self, SolveOptions, Solved};
use radiosity::progress::NoProgress;
use radiosity::sampling::Sampler;
use radiosity::scene::{Material, Scene};
use radiosity::solve::monte_carlo::{error_weights, relative_rms_error};
use radiosity::solve::SolverKind;
use radiosity::testing;

const MC: [SolverKind; 2] = [SolverKind::McShooting, SolverKind::McGathering];

fn mc_options(solver: SolverKind, mesh: MeshParams, rays: u64, seed: u64) -> SolveOptions {
    let mut o = SolveOptions::for_quality(pipeline::Quality::Preview);
    o.mesh = mesh;
    o.solver = solver;
    o.monte_carlo.rays = Some(rays);
    o.monte_carlo.seed = seed;
    o
}

fn solve(scene: &Scene, o: &SolveOptions) -> Solved {
    pipeline::solve_scene(scene, o, &NoProgress).unwrap()
}

/// The direct solver with exact form factors on the same mesh.
fn reference(scene: &Scene, mesh: MeshParams) -> Solved {
    let mut o = SolveOptions::for_quality(pipeline::Quality::Preview);
    o.mesh = mesh;
    o.solver = SolverKind::Direct;
    o.settings.exact.rays_per_side = 4;
    solve(scene, &o)
}

/// A closed box (no occluders, so exact form factors are exact) with reflectances that
/// differ per face and one emitting face.
fn coloured_box() -> Scene {
    let mut s = testing::closed_box(DVec3::new(1.0, 0.8, 1.3), 0.5, 0.0);
    let rhos = [
        DVec3::new(0.7, 0.6, 0.5),
        DVec3::new(0.3, 0.3, 0.3),
        DVec3::new(0.8, 0.2, 0.2),
        DVec3::new(0.2, 0.8, 0.2),
        DVec3::new(0.5, 0.5, 0.6),
        DVec3::new(0.6, 0.4, 0.7),
    ];
    for (k, m) in s.materials.iter_mut().enumerate() {
        *m = Material {
            name: format!("m{k}"),
            rho: rhos[k],
            emission: if k == 1 {
                DVec3::new(2.0, 1.5, 1.0)
            } else {
                DVec3::ZERO
            },
        };
    }
    s
}

/// Uniform emission and reflectance in a closed box: B = E / (1 - rho) on every element,
/// within the reported error.
#[test]
fn furnace() {
    let scene = testing::closed_box(DVec3::ONE, 0.5, 1.0);
    let want = std::f64::consts::PI / 0.5;
    for solver in MC {
        let s = solve(
            &scene,
            &mc_options(solver, MeshParams::MaxEdge(0.25), 400_000, 1),
        );
        let mc = s.monte_carlo.unwrap();
        let exact = vec![DVec3::splat(want); s.mesh.len()];
        let err = relative_rms_error(&s.mesh.area, &s.solution.b, &exact);
        assert!(
            err <= 1.5 * mc.estimated_relative_error + 1e-9 && err < 0.03,
            "{solver}: error {err}, estimated {}",
            mc.estimated_relative_error
        );
        for o in s.object_radiosity() {
            assert!(
                (o.radiosity[0] - want).abs() < 0.01 * want,
                "{solver}: {o:?}"
            );
        }
    }
}

/// The mean over seeds agrees with the direct solver within its confidence interval, and each
/// run's error is within its estimate (the box's exact factors are exact).
#[test]
fn mean_over_seeds_agrees_with_the_direct_solver() {
    let scene = coloured_box();
    let mesh = MeshParams::MaxEdge(0.34);
    let r = reference(&scene, mesh);
    let w = error_weights(&r.mesh.area, &r.mesh.emission());
    for solver in MC {
        let seeds = 12;
        let mut mean = vec![DVec3::ZERO; r.mesh.len()];
        let mut est = 0.0;
        let mut covered = 0;
        for seed in 0..seeds {
            let s = solve(&scene, &mc_options(solver, mesh, 300_000, seed));
            assert_eq!(s.mesh.len(), r.mesh.len());
            let e = s.monte_carlo.unwrap().estimated_relative_error;
            let err = relative_rms_error(&w, &s.solution.b, &r.solution.b);
            covered += (err <= e) as usize;
            est += e / seeds as f64;
            for (m, b) in mean.iter_mut().zip(&s.solution.b) {
                *m += *b / seeds as f64;
            }
        }
        let err_mean = relative_rms_error(&w, &mean, &r.solution.b);
        // Independent seeds: the mean's error is about est / sqrt(seeds).
        let bound = 1.5 * est / (seeds as f64).sqrt();
        assert!(
            err_mean < bound,
            "{solver}: mean error {err_mean} vs bound {bound}"
        );
        assert!(
            covered >= 9,
            "{solver}: estimate covered the error in {covered} of {seeds}"
        );
    }
}

/// The estimated error covers the true error in about 90% of seeds (the estimate is a 90%
/// bound), on the Cornell box (occluders, contact lines) against a run with 16x the rays.
#[test]
fn estimate_covers_the_error_in_most_seeds() {
    let scene = testing::cornell_box();
    let mesh = MeshParams::Elements(600);
    for solver in MC {
        let long = solve(&scene, &mc_options(solver, mesh, 16 * 400_000, 999));
        let w = error_weights(&long.mesh.area, &long.mesh.emission());
        let long_err = long.monte_carlo.unwrap().estimated_relative_error;
        let seeds = 20;
        let mut covered = 0;
        for seed in 0..seeds {
            let s = solve(&scene, &mc_options(solver, mesh, 400_000, seed));
            let e = s.monte_carlo.unwrap().estimated_relative_error;
            // The reference's own noise adds in quadrature.
            let err = relative_rms_error(&w, &s.solution.b, &long.solution.b);
            covered += (err <= (e * e + long_err * long_err).sqrt()) as usize;
        }
        assert!(covered >= 16, "{solver}: covered {covered} of {seeds}");
    }
}

/// Energy balance in a closed box: what the elements absorb is what the lamp emits.
#[test]
fn energy_balance() {
    let scene = coloured_box();
    for solver in MC {
        let s = solve(
            &scene,
            &mc_options(solver, MeshParams::MaxEdge(0.3), 500_000, 3),
        );
        let rho = s.mesh.rho();
        let e = s.mesh.emission();
        let (mut emitted, mut absorbed) = (DVec3::ZERO, DVec3::ZERO);
        for i in 0..s.mesh.len() {
            let a = s.areas[i];
            emitted += a * e[i];
            // Irradiance H = (b - e) / rho; the element absorbs (1 - rho) H.
            let h = (s.solution.b[i] - e[i]) / rho[i];
            absorbed += a * (DVec3::ONE - rho[i]) * h;
        }
        let rel = ((absorbed - emitted) / emitted).abs().max_element();
        let est = s.monte_carlo.unwrap().estimated_relative_error;
        assert!(
            rel < 0.01 && rel < 2.0 * est,
            "{solver}: {absorbed} vs {emitted}"
        );
    }
}

/// The answer is a pure function of (scene, settings, seed): 1 and 2 threads agree bit for bit,
/// for both samplers.
#[test]
fn same_answer_for_any_thread_count() {
    let scene = testing::cornell_box();
    for solver in MC {
        for sampler in [Sampler::Random, Sampler::Sobol] {
            let mut o = mc_options(solver, MeshParams::Elements(400), 200_000, 5);
            o.monte_carlo.sampler = sampler;
            let run = |threads| {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap()
                    .install(|| solve(&scene, &o))
            };
            let (a, b) = (run(1), run(2));
            assert_eq!(a.solution.b, b.solution.b, "{solver} {sampler:?}");
            assert_eq!(a.monte_carlo.unwrap().rays, b.monte_carlo.unwrap().rays);
        }
    }
}

/// A tolerance instead of a ray count: runs until the estimate is below it.
#[test]
fn tolerance_is_reached() {
    let scene = testing::cornell_box();
    for solver in MC {
        let mut o = mc_options(solver, MeshParams::Elements(300), 1, 0);
        o.monte_carlo.rays = None;
        o.monte_carlo.tolerance = 0.03;
        let s = solve(&scene, &o);
        let mc = s.monte_carlo.unwrap();
        assert!(s.solution.converged, "{solver}");
        assert!(mc.estimated_relative_error <= 0.03, "{solver}: {mc:?}");
        assert!(mc.batches >= 4);
    }
}

/// Shooting and gathering agree with each other on the Cornell box (occluders, contact
/// lines, an open front), and with the exact solution per object.
#[test]
fn shooting_gathering_and_exact_agree_on_the_cornell_box() {
    let scene = testing::cornell_box();
    let mesh = MeshParams::Elements(1000);
    let r = reference(&scene, mesh);
    let want = r.object_radiosity();
    for solver in MC {
        let s = solve(&scene, &mc_options(solver, mesh, 4_000_000, 11));
        for (o, w) in s.object_radiosity().iter().zip(&want) {
            for c in 0..3 {
                let rel = (o.radiosity[c] - w.radiosity[c]).abs() / w.radiosity[c];
                assert!(
                    rel < 0.02,
                    "{solver} {}: {:?} vs {:?}",
                    o.name,
                    o.radiosity,
                    w.radiosity
                );
            }
        }
    }
}

/// Four ways to the same answer on the coloured box (one emitting face, six reflectances, no
/// occluders, so exact factors are exact): exact factors with LU (the reference), hemicube
/// factors with Gauss-Seidel, Monte Carlo gathering, and the hierarchical solver, per object
/// and channel. Measured worst: hemicube 0.10%, gathering 0.044%, hierarchical 0.021%.
#[test]
fn hemicube_monte_carlo_and_hierarchical_agree_with_exact_factors() {
    let scene = coloured_box();
    let mesh = MeshParams::Elements(800);
    let want = reference(&scene, mesh).object_radiosity();
    let mut hemicube = SolveOptions::for_quality(pipeline::Quality::Default);
    hemicube.mesh = mesh;
    hemicube.method = "hemicube".into();
    hemicube.settings.hemicube.res = 256;
    let mut hierarchical = SolveOptions::for_quality(pipeline::Quality::Default);
    hierarchical.mesh = mesh;
    hierarchical.solver = SolverKind::Hierarchical;
    let runs = [
        ("hemicube", hemicube, 0.01),
        (
            "mc-gathering",
            mc_options(SolverKind::McGathering, mesh, 4_000_000, 3),
            0.01,
        ),
        ("hierarchical", hierarchical, 0.01),
    ];
    for (name, o, tol) in runs {
        let s = solve(&scene, &o);
        let mut worst: f64 = 0.0;
        for (o, w) in s.object_radiosity().iter().zip(&want) {
            for c in 0..3 {
                worst = worst.max((o.radiosity[c] - w.radiosity[c]).abs() / w.radiosity[c]);
            }
        }
        assert!(worst < tol, "{name}: worst object channel off by {worst}");
    }
}
