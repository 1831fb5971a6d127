//! Physics tests of the radiosity solvers on synthetic form factors: agreement with the direct
//! solve, the furnace test, energy balance, convergence behaviour, dense vs on-demand.
//!
//! Every test runs over [`SolverKind::ALL`] where it applies, so a new solver is covered by
//! adding it to that list.

use std::sync::atomic::{AtomicU64, Ordering};

use glam::DVec3;
use radiosity::form_factor::{FormFactorMatrix, FormFactorMethod};
use radiosity::progress::{NoProgress, Progress};
use radiosity::solve::southwell::Southwell;
use radiosity::solve::{new_solver, solve, Solution, SolveParams, Solver, SolverKind, System};
use radiosity::transport::synthetic::{Enclosure, RandomReciprocal};
use radiosity::transport::{DenseTransport, OnDemand, Transport};

/// A scene: a form-factor method, its matrix, and per-element reflectance and emission.
struct Scene {
    method: Box<dyn FormFactorMethod>,
    matrix: FormFactorMatrix,
    rho: Vec<DVec3>,
    emission: Vec<DVec3>,
}

impl Scene {
    fn new(method: Box<dyn FormFactorMethod>, rho: Vec<DVec3>, emission: Vec<DVec3>) -> Self {
        let matrix = method.matrix(u128::MAX, &NoProgress).unwrap();
        Scene {
            method,
            matrix,
            rho,
            emission,
        }
    }

    fn area(&self) -> Vec<f64> {
        (0..self.method.len())
            .map(|i| self.method.area(i.into()))
            .collect()
    }

    fn dense(&self) -> DenseTransport<'_> {
        DenseTransport::borrowed(&self.matrix).unwrap()
    }

    fn solve(&self, kind: SolverKind, transport: &dyn Transport, p: &SolveParams) -> Solution {
        let area = self.area();
        let sys = System::new(&area, &self.rho, &self.emission);
        solve(kind, &sys, transport, p, &NoProgress).unwrap()
    }
}

/// Reflectance varying per element and per channel, all in [0.05, 0.95).
fn varied_rho(n: usize) -> Vec<DVec3> {
    (0..n)
        .map(|i| {
            let t = (i as f64 * 0.618_034).fract();
            DVec3::new(0.05 + 0.9 * t, 0.3 + 0.4 * (1.0 - t), 0.6 + 0.3 * t)
        })
        .collect()
}

/// A few coloured emitters among dark elements.
fn sparse_emission(n: usize) -> Vec<DVec3> {
    (0..n)
        .map(|i| match i % 11 {
            0 => DVec3::new(10.0, 8.0, 6.0),
            5 => DVec3::new(0.0, 0.0, 4.0),
            _ => DVec3::ZERO,
        })
        .collect()
}

fn varied_areas(n: usize) -> Vec<f64> {
    (0..n).map(|i| 0.5 + (i * 7 % 13) as f64).collect()
}

/// The three synthetic scenes with varied reflectance and emission.
fn scenes() -> Vec<(&'static str, Scene)> {
    let n = 48;
    vec![
        (
            "enclosure",
            Scene::new(
                Box::new(Enclosure::new(varied_areas(n)).unwrap()),
                varied_rho(n),
                sparse_emission(n),
            ),
        ),
        (
            "random closed",
            Scene::new(
                Box::new(RandomReciprocal::closed(n, 1)),
                varied_rho(n),
                sparse_emission(n),
            ),
        ),
        (
            "random open",
            Scene::new(
                Box::new(RandomReciprocal::open(n, 2, 0.3)),
                varied_rho(n),
                sparse_emission(n),
            ),
        ),
    ]
}

fn tight() -> SolveParams {
    SolveParams {
        tolerance: 1e-11,
        max_iterations: 100_000,
        ..Default::default()
    }
}

/// `max_i |a_i - b_i| / max_i |b_i|` over all channels.
fn rel_diff(a: &[DVec3], b: &[DVec3]) -> f64 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().map(|v| v.abs().max_element()).fold(0.0, f64::max);
    let diff = a
        .iter()
        .zip(b)
        .map(|(x, y)| (*x - *y).abs().max_element())
        .fold(0.0, f64::max);
    diff / scale
}

#[test]
fn every_solver_agrees_with_direct() {
    for (name, scene) in scenes() {
        let t = scene.dense();
        let reference = scene.solve(SolverKind::Direct, &t, &tight());
        assert!(reference.residual < 1e-13, "{name}: {}", reference.residual);
        for kind in SolverKind::ALL {
            for w in [1.0, 1.2] {
                let p = SolveParams {
                    overrelaxation: w,
                    ..tight()
                };
                let s = scene.solve(kind, &t, &p);
                assert!(s.converged, "{name} {kind} w={w}: {}", s.residual);
                let d = rel_diff(&s.b, &reference.b);
                assert!(d < 1e-5, "{name} {kind} w={w}: differs from direct by {d}");
            }
        }
    }
}

/// Uniform reflectance and emission in a closed scene: b = e / (1 - rho) everywhere.
#[test]
fn furnace() {
    let n = 40;
    for rho in [0.5, 0.9] {
        let methods: Vec<Box<dyn FormFactorMethod>> = vec![
            Box::new(Enclosure::new(varied_areas(n)).unwrap()),
            Box::new(RandomReciprocal::closed(n, 7)),
        ];
        for method in methods {
            let e = DVec3::new(1.0, 0.5, 2.0);
            let scene = Scene::new(method, vec![DVec3::splat(rho); n], vec![e; n]);
            let exact = e / (1.0 - rho);
            let t = scene.dense();
            for kind in SolverKind::ALL {
                let s = scene.solve(kind, &t, &SolveParams::default());
                assert!(s.converged, "{kind} rho={rho}");
                for (i, b) in s.b.iter().enumerate() {
                    let err = ((*b - exact) / exact).abs().max_element();
                    assert!(err < 1e-4, "{kind} rho={rho} element {i}: {b} vs {exact}");
                }
            }
        }
    }
}

/// At convergence, emitted power = absorbed power + power escaping through the open rows:
/// `sum A_i e_i = sum A_i (1 - rho_i) (F b)_i + sum A_i b_i (1 - sum_j f_ij)`.
#[test]
fn energy_balance() {
    for (name, scene) in scenes() {
        let area = scene.area();
        let t = scene.dense();
        let n = area.len();
        let row_sum: Vec<f64> = (0..n)
            .map(|i| scene.matrix.row(i).iter().map(|&f| f as f64).sum())
            .collect();
        let sys = System::new(&area, &scene.rho, &scene.emission);
        let emitted = sys.emitted_power();
        for kind in SolverKind::ALL {
            let s = scene.solve(kind, &t, &tight());
            let mut h = vec![DVec3::ZERO; n];
            t.apply(&s.b, &mut h);
            let mut absorbed = DVec3::ZERO;
            let mut escaped = DVec3::ZERO;
            for i in 0..n {
                absorbed += area[i] * (DVec3::ONE - scene.rho[i]) * h[i];
                escaped += area[i] * s.b[i] * (1.0 - row_sum[i]);
            }
            let err = ((absorbed + escaped - emitted) / emitted)
                .abs()
                .max_element();
            assert!(err < 1e-5, "{name} {kind}: balance off by {err}");
            if name == "random open" {
                // The open scene really loses a good part of its light.
                assert!(
                    escaped.min_element() > 0.1 * emitted.min_element(),
                    "{name}"
                );
            } else {
                assert!((escaped / emitted).abs().max_element() < 1e-5, "{name}");
            }
        }
    }
}

#[test]
fn gauss_seidel_needs_fewer_sweeps_than_jacobi() {
    for (name, scene) in scenes() {
        let t = scene.dense();
        let p = SolveParams {
            tolerance: 1e-8,
            ..tight()
        };
        let jacobi = scene.solve(SolverKind::Jacobi, &t, &p);
        let gs = scene.solve(SolverKind::GaussSeidel, &t, &p);
        assert!(jacobi.converged && gs.converged);
        println!(
            "{name}: jacobi {} sweeps, gauss-seidel {}",
            jacobi.iterations, gs.iterations
        );
        assert!(
            gs.iterations < jacobi.iterations,
            "{name}: gauss-seidel {} sweeps, jacobi {}",
            gs.iterations,
            jacobi.iterations
        );
    }
}

/// Jacobi's residual history decreases every sweep (F is a contraction in the power norm for
/// a reciprocal matrix with row sums <= 1, and b grows).
#[test]
fn jacobi_residual_decreases() {
    for (name, scene) in scenes() {
        let s = scene.solve(SolverKind::Jacobi, &scene.dense(), &tight());
        assert!(s.history.len() > 5);
        for w in s.history.windows(2) {
            assert!(w[1] < w[0], "{name}: {} then {}", w[0], w[1]);
        }
    }
}

/// Without overrelaxation, every shot lowers the unshot power.
#[test]
fn southwell_unshot_power_decreases_monotonically() {
    for (name, scene) in scenes() {
        let area = scene.area();
        let sys = System::new(&area, &scene.rho, &scene.emission);
        let t = scene.dense();
        let p = SolveParams {
            shots_per_step: Some(1),
            ..Default::default()
        };
        let mut s = Southwell::new(sys, &t, &p).unwrap();
        let mut last = s.unshot_power();
        assert!((last - sys.power_norm(&scene.emission)).abs() < 1e-9 * last);
        while !s.converged() {
            s.step().unwrap();
            let now = s.unshot_power();
            assert!(
                now < last,
                "{name}: shot {} raised unshot {last} to {now}",
                s.shots()
            );
            last = now;
        }
        assert_eq!(s.shots(), s.iterations());
    }
}

#[test]
fn on_demand_and_dense_give_the_same_answer() {
    for (name, scene) in scenes() {
        let dense = scene.dense();
        let lazy = OnDemand::new(scene.method.as_ref());
        for kind in SolverKind::ALL {
            let a = scene.solve(kind, &dense, &tight());
            let b = scene.solve(kind, &lazy, &tight());
            let d = rel_diff(&a.b, &b.b);
            // Rows are the same numbers; columns on demand come through reciprocity in f32.
            assert!(d < 1e-6, "{name} {kind}: {d}");
        }
    }
}

/// Stopping early gives a valid lower bound: non-negative, at most the solution, not marked
/// converged, with the residual it stopped at.
#[test]
fn early_stop_is_a_valid_lower_bound() {
    for (name, scene) in scenes() {
        let t = scene.dense();
        let exact = scene.solve(SolverKind::Direct, &t, &tight());
        for kind in [
            SolverKind::Jacobi,
            SolverKind::GaussSeidel,
            SolverKind::Southwell,
        ] {
            let p = SolveParams {
                max_iterations: 2,
                shots_per_step: Some(5),
                ..Default::default()
            };
            let s = scene.solve(kind, &t, &p);
            assert_eq!(s.iterations, 2);
            assert!(!s.converged && s.residual > p.tolerance, "{name} {kind}");
            assert_eq!(s.history.len(), 2);
            for (b, x) in s.b.iter().zip(&exact.b) {
                assert!(b.min_element() >= 0.0, "{name} {kind}");
                assert!(b.cmple(*x * (1.0 + 1e-9)).all(), "{name} {kind}: {b} > {x}");
            }
            assert!(
                rel_diff(&s.b, &exact.b) > 1e-3,
                "{name} {kind}: not partial"
            );
        }
    }
}

struct Counter(AtomicU64, AtomicU64);

impl Progress for Counter {
    fn start(&self, _phase: &str, total: u64) {
        self.0.store(total, Ordering::Relaxed);
    }
    fn inc(&self, n: u64) {
        self.1.fetch_add(n, Ordering::Relaxed);
    }
}

#[test]
fn progress_counts_steps_and_solver_is_steppable() {
    let (_, scene) = scenes().remove(1);
    let area = scene.area();
    let sys = System::new(&area, &scene.rho, &scene.emission);
    let t = scene.dense();
    for kind in SolverKind::ALL {
        let progress = Counter(AtomicU64::new(0), AtomicU64::new(0));
        let p = SolveParams::default();
        let s = solve(kind, &sys, &t, &p, &progress).unwrap();
        assert_eq!(progress.0.load(Ordering::Relaxed), p.max_iterations as u64);
        assert_eq!(progress.1.load(Ordering::Relaxed), s.iterations as u64);
        assert_eq!(s.solver, kind.to_string());
        // Stepping by hand gives the same answer as solve().
        let mut solver = new_solver(kind, sys, &t, &p).unwrap();
        assert_eq!(solver.name(), kind.name());
        while !solver.converged() {
            solver.step().unwrap();
        }
        assert_eq!(solver.radiosity(), s.b.as_slice());
        assert_eq!(solver.iterations(), s.iterations);
    }
}
