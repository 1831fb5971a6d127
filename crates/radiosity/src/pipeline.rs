//! The whole job in one call, as the CLI (and later Python) run it: mesh the scene, build the
//! ray-query structures, compute form factors, solve, with a timing for every phase.
//!
//! Quality presets set the mesh size, the visibility sampling, the solver tolerance and the
//! image samples together (obvhs-style presets over knobs); every knob can still be set.

use crate::error::{Error, Result};
use crate::exposure;
use crate::form_factor::{self, MethodSettings, Occluders};
use crate::ids::ElementId;
use crate::mesh::{Mesh, MeshParams};
use crate::progress::Progress;
use crate::scene::Scene;
use crate::solve::hierarchical::{self, HierarchicalParams, HierarchyStats};
use crate::solve::mc_gathering::McGathering;
use crate::solve::mc_shooting::McShooting;
use crate::solve::monte_carlo::MonteCarloParams;
use crate::solve::{self, Solution, SolveParams, Solver, SolverKind, System};
use crate::transport::stochastic::{Emitters, RayTransport};
use crate::transport::{DenseTransport, OnDemand, RowScaled, Transport};
use crate::visibility::Visibility;
use glam::DVec3;
use rayon::prelude::*;
use serde::Serialize;
use std::time::Instant;

/// Named quality presets.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Quality {
    /// About 1,000 elements, 1 sample per pixel: a quick look.
    Preview,
    /// About 4,000 elements, 4 samples per pixel.
    #[default]
    Default,
    /// About 12,000 elements, 16 samples per pixel.
    High,
}

impl Quality {
    /// Valid names.
    pub const NAMES: &'static str = "preview, default, high";

    /// The preset by name.
    pub fn from_name(name: &str) -> Result<Quality> {
        match name {
            "preview" => Ok(Quality::Preview),
            "default" => Ok(Quality::Default),
            "high" => Ok(Quality::High),
            _ => Err(Error::UnknownName {
                kind: "quality",
                name: name.into(),
                valid: Self::NAMES.into(),
            }),
        }
    }

    /// Mesh size of the preset.
    pub fn mesh(self) -> MeshParams {
        MeshParams::Elements(match self {
            Quality::Preview => 1_000,
            Quality::Default => 4_000,
            Quality::High => 12_000,
        })
    }

    /// Image samples per pixel of the preset.
    pub fn spp(self) -> u32 {
        match self {
            Quality::Preview => 1,
            Quality::Default => 4,
            Quality::High => 16,
        }
    }

    /// Solver tolerance of the preset.
    pub fn tolerance(self) -> f64 {
        match self {
            Quality::Preview => 1e-4,
            Quality::Default => 1e-6,
            Quality::High => 1e-7,
        }
    }

    /// Relative RMS error the Monte Carlo solvers aim at.
    pub fn mc_tolerance(self) -> f64 {
        match self {
            Quality::Preview => 0.05,
            Quality::Default => 0.02,
            Quality::High => 0.01,
        }
    }

    /// Area-weighted RMS change between two refinement passes at which the hierarchical solver
    /// stops. A change, not an error: with the threshold shrinking 4x a pass, the change
    /// understates the error left (Cornell box, 10,000 elements, against exact factors with
    /// Gauss-Seidel, the blocks aside, whose reference also counts exposure: a change of 0.45%
    /// left objects up to 2.0% off, 0.19% up to 0.9%, 0.08% up to 0.4%).
    pub fn hierarchical_tolerance(self) -> f64 {
        match self {
            Quality::Preview => 0.01,
            Quality::Default => 0.003,
            Quality::High => 0.001,
        }
    }

    /// Visibility samples per element side of the preset.
    pub fn rays_per_side(self) -> usize {
        match self {
            Quality::Preview => 2,
            Quality::Default => 2,
            Quality::High => 3,
        }
    }
}

/// Everything the solve needs besides the scene.
#[derive(Clone, Debug, PartialEq)]
pub struct SolveOptions {
    /// How to mesh.
    pub mesh: MeshParams,
    /// Form-factor method name (see [`form_factor::METHOD_NAMES`]).
    pub method: String,
    /// Settings of the methods.
    pub settings: MethodSettings,
    /// The solver.
    pub solver: SolverKind,
    /// Its parameters.
    pub solve: SolveParams,
    /// Parameters of the Monte Carlo solvers (`mc-shooting`, `mc-gathering`).
    pub monte_carlo: MonteCarloParams,
    /// Parameters of the hierarchical solver.
    pub hierarchical: HierarchicalParams,
    /// Choose solver and method from the mesh size ([`auto_choice`]) instead of `solver` and
    /// `method`.
    pub auto_solver: bool,
    /// Store the form-factor matrix (`Some(false)`: compute rows and columns on demand, memory
    /// O(n)); `None`: store it unless the solver shoots with a method that gives rows cheaply.
    pub store_matrix: Option<bool>,
    /// Memory limit of a stored matrix, bytes.
    pub matrix_limit_bytes: u128,
    /// Let partly covered elements reflect from their exposed part only ([`crate::exposure`]);
    /// applies to the area-integrated methods (`exact`, `adaptive`), not to `hemicube`.
    pub exposure: bool,
    /// Also compute every element's indirect irradiance ([`indirect_irradiance`]), for
    /// rendering with direct light per pixel ([`crate::render::DirectLight`]).
    pub indirect: bool,
}

impl SolveOptions {
    /// Whether the form-factor matrix is stored ([`SolveOptions::store_matrix`], or by default
    /// unless Southwell shoots with hemicube rows).
    /// The Monte Carlo and hierarchical solvers store no matrix.
    pub fn stores_matrix(&self) -> bool {
        !self.solver.is_monte_carlo()
            && self.solver != SolverKind::Hierarchical
            && self
                .store_matrix
                .unwrap_or(!(self.solver == SolverKind::Southwell && self.method == "hemicube"))
    }

    /// The options of a quality preset.
    pub fn for_quality(q: Quality) -> Self {
        let mut settings = MethodSettings::default();
        settings.exact.rays_per_side = q.rays_per_side();
        SolveOptions {
            mesh: q.mesh(),
            method: "exact".into(),
            settings,
            solver: SolverKind::GaussSeidel,
            solve: SolveParams {
                tolerance: q.tolerance(),
                ..SolveParams::default()
            },
            monte_carlo: MonteCarloParams {
                tolerance: q.mc_tolerance(),
                ..MonteCarloParams::default()
            },
            hierarchical: HierarchicalParams {
                tolerance: q.hierarchical_tolerance(),
                rays: q.rays_per_side() * q.rays_per_side(),
                ..HierarchicalParams::default()
            },
            auto_solver: false,
            store_matrix: None,
            matrix_limit_bytes: form_factor::DEFAULT_MATRIX_LIMIT_BYTES,
            indirect: false,
            exposure: true,
        }
    }
}

/// Seconds spent in each phase.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Timings {
    /// Reading the scene.
    pub load: f64,
    /// Meshing.
    pub mesh: f64,
    /// Building the ray-query structures (and the exposed areas, which probe with them).
    pub bvh: f64,
    /// Form factors (0 when computed on demand inside the solve).
    pub form_factors: f64,
    /// Solving.
    pub solve: f64,
    /// Rendering.
    pub render: f64,
}

/// A solved scene.
pub struct Solved {
    /// The element mesh.
    pub mesh: Mesh,
    /// The solver's result.
    pub solution: Solution,
    /// Phase timings (load and render are the caller's).
    pub timings: Timings,
    /// Shadow rays cast for form factors.
    pub shadow_rays: u64,
    /// Monte Carlo statistics (for `mc-shooting`, `mc-gathering`).
    pub monte_carlo: Option<McStats>,
    /// Hierarchy statistics (for `hierarchical`).
    pub hierarchy: Option<HierarchyStats>,
    /// Whether the matrix was stored.
    pub stored_matrix: bool,
    /// The form-factor method used (`"none"` for Monte Carlo).
    pub method: String,
    /// Whether solver and method were chosen by [`auto_choice`].
    pub auto: bool,
    /// Per element, the indirect irradiance (when [`SolveOptions::indirect`]).
    pub indirect: Option<Vec<DVec3>>,
    /// Per element, the area the system used: the exposed area ([`crate::exposure`]), or the
    /// element's area. `b_i` is the radiosity of that part.
    pub areas: Vec<f64>,
}

impl Solved {
    /// Area-mean radiosity of every object, hidden parts counted as black
    /// (`sum a_i b_i / sum A_i`).
    pub fn object_radiosity(&self) -> Vec<ObjectRadiosity> {
        object_means(&self.mesh, &self.areas, &self.solution.b)
    }
}

/// What a Monte Carlo solve reports besides the radiosity.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct McStats {
    /// Estimated relative RMS error of the element radiosities (90% bound,
    /// [`crate::solve::monte_carlo`]).
    pub estimated_relative_error: f64,
    /// Rays cast by the solver.
    pub rays: u64,
    /// Rays per second of solve time.
    pub rays_per_second: f64,
    /// Independent batches combined.
    pub batches: usize,
    /// The sampler's name.
    pub sampler: &'static str,
}

/// Meshes (with `opts.mesh`), computes form factors and solves. Size guard: a stored matrix
/// larger than `opts.matrix_limit_bytes` (or a mesh larger than
/// [`crate::mesh::MESH_LIMIT_BYTES`]) is refused at once, from the element count
/// ([`crate::mesh::estimate`]), before anything is meshed.
pub fn solve_scene(scene: &Scene, opts: &SolveOptions, progress: &dyn Progress) -> Result<Solved> {
    let est = crate::mesh::estimate(scene, opts.mesh)?;
    let matrix_bytes = form_factor::FormFactorMatrix::bytes_for(est.elements);
    let chosen = opts.auto_solver
        && auto_choice(est.elements, scene.surfaces.len()).0 != SolverKind::GaussSeidel;
    if opts.stores_matrix() && !chosen && matrix_bytes > opts.matrix_limit_bytes {
        return Err(Error::TooLarge {
            what: format!("the form-factor matrix of {} elements", est.elements),
            needed_mib: matrix_bytes as f64 / (1u64 << 20) as f64,
            limit_mib: opts.matrix_limit_bytes as f64 / (1u64 << 20) as f64,
            hint: "ask for fewer elements, or solve with --solver southwell --form-factors \
                   hemicube (rows on demand, no stored matrix)"
                .into(),
        });
    }
    let t = Instant::now();
    let mesh = Mesh::subdivide(scene, opts.mesh)?;
    let mesh_s = t.elapsed().as_secs_f64();
    let mut solved = solve_mesh(mesh, opts, progress)?;
    solved.timings.mesh = mesh_s;
    Ok(solved)
}

/// Largest mesh [`auto_choice`] solves with exact form factors: at 4,000 elements the exact
/// method and Gauss-Seidel take about 3 s here and grow as `n^2`; Monte Carlo grows as `n`.
pub const AUTO_EXACT_MAX_ELEMENTS: usize = 6_000;

/// Fewest input surfaces for which [`auto_choice`] takes the hierarchical solver on a large
/// mesh: Monte Carlo's ray budget follows the element count (every surface at least one
/// element), the hierarchy's links follow the light (RenderPark's classroom, 11,652 surfaces:
/// Monte Carlo gave no image in 600 s, hierarchical converges in about 2 s).
pub const AUTO_HIERARCHICAL_MIN_SURFACES: usize = 1_000;

/// The solver and form-factor method `--solver auto` takes for a mesh of `n` elements over
/// `surfaces` input surfaces: exact form factors with Gauss-Seidel up to
/// [`AUTO_EXACT_MAX_ELEMENTS`]; beyond, hierarchical radiosity for scenes of at least
/// [`AUTO_HIERARCHICAL_MIN_SURFACES`] surfaces, Monte Carlo gathering for the others (a few
/// large surfaces finely meshed, where its per-element estimate is cheap and unbiased).
pub fn auto_choice(n: usize, surfaces: usize) -> (SolverKind, &'static str) {
    if n <= AUTO_EXACT_MAX_ELEMENTS {
        (SolverKind::GaussSeidel, "exact")
    } else if surfaces >= AUTO_HIERARCHICAL_MIN_SURFACES {
        (SolverKind::Hierarchical, "none")
    } else {
        (SolverKind::McGathering, "none")
    }
}

/// Computes form factors and solves on a mesh already made (`opts.mesh` is not used): what
/// [`solve_scene`] does after meshing, for callers that hold a mesh (Python, tests).
pub fn solve_mesh(mesh: Mesh, opts: &SolveOptions, progress: &dyn Progress) -> Result<Solved> {
    let mut chosen = opts.clone();
    if opts.auto_solver {
        let (solver, method) = auto_choice(mesh.len(), mesh.surface_elements.len());
        chosen.solver = solver;
        if method != "none" {
            chosen.method = method.into();
        }
    }
    let opts = &chosen;
    let mut timings = Timings::default();
    let t = Instant::now();
    let occ = Occluders::from_mesh(&mesh);
    timings.bvh = t.elapsed().as_secs_f64();
    if opts.solver == SolverKind::Hierarchical {
        let t = Instant::now();
        let h = hierarchical::solve(&mesh, &occ, &opts.hierarchical, progress)?;
        timings.solve = t.elapsed().as_secs_f64();
        return Ok(Solved {
            shadow_rays: h.shadow_rays,
            monte_carlo: None,
            hierarchy: Some(h.stats),
            solution: h.solution,
            timings,
            stored_matrix: false,
            method: "none".into(),
            auto: opts.auto_solver,
            indirect: opts.indirect.then_some(h.indirect),
            areas: mesh.area.clone(),
            mesh,
        });
    }

    let mc = opts.solver.is_monte_carlo();
    let rho = mesh.rho();
    let emission = mesh.emission();
    let t = Instant::now();
    // Monte Carlo rays carry the blocked rays exposure relies on, as the area integrals do.
    let (areas, scale) = if opts.exposure && (mc || opts.method != "hemicube") {
        // Monte Carlo runs of any seed solve one system: their probes use a fixed seed.
        let seed = if mc { 0 } else { opts.settings.exact.seed };
        let x = exposure::exposed_fractions(&mesh, &occ.vis, seed);
        let a = exposure::exposed_areas(&mesh.area, &x);
        let s: Vec<f64> = mesh
            .area
            .iter()
            .zip(&a)
            .map(|(&full, &e)| full / e)
            .collect();
        (a, s.iter().any(|&v| v != 1.0).then_some(s))
    } else {
        (mesh.area.clone(), None)
    };
    timings.bvh += t.elapsed().as_secs_f64();
    let system = System::new(&areas, &rho, &emission);
    if mc {
        let exposed: Vec<f64> = areas.iter().zip(&mesh.area).map(|(a, f)| a / f).collect();
        let (solution, indirect, stats) =
            solve_monte_carlo(&mesh, &occ, &exposed, system, opts, progress)?;
        timings.solve = solution.1;
        return Ok(Solved {
            shadow_rays: stats.rays,
            monte_carlo: Some(stats),
            hierarchy: None,
            mesh,
            solution: solution.0,
            timings,
            stored_matrix: false,
            method: "none".into(),
            auto: opts.auto_solver,
            indirect: opts.indirect.then_some(indirect),
            areas,
        });
    }
    let method = form_factor::method_by_name(&opts.method, &mesh, &occ, &opts.settings)?;
    let store = opts.stores_matrix();
    let (solution, indirect) = if store {
        let t = Instant::now();
        let mut m = method.matrix(opts.matrix_limit_bytes, progress)?;
        if let Some(s) = &scale {
            let n = m.n;
            m.data
                .par_chunks_mut(n.max(1))
                .zip(s.par_iter())
                .for_each(|(row, &si)| row.iter_mut().for_each(|f| *f = (*f as f64 * si) as f32));
        }
        timings.form_factors = t.elapsed().as_secs_f64();
        let transport = DenseTransport::new(m)?;
        let t = Instant::now();
        let s = solve::solve(opts.solver, &system, &transport, &opts.solve, progress)?;
        let ind = opts
            .indirect
            .then(|| indirect_irradiance(&mesh, &transport, &s.b));
        timings.solve = t.elapsed().as_secs_f64();
        (s, ind)
    } else {
        let on_demand = OnDemand::new(method.as_ref());
        let scaled;
        let transport: &dyn Transport = match &scale {
            Some(sc) => {
                scaled = RowScaled::new(&on_demand, sc)?;
                &scaled
            }
            None => &on_demand,
        };
        let t = Instant::now();
        let s = solve::solve(opts.solver, &system, transport, &opts.solve, progress)?;
        let ind = opts
            .indirect
            .then(|| indirect_irradiance(&mesh, transport, &s.b));
        timings.solve = t.elapsed().as_secs_f64();
        (s, ind)
    };
    let shadow_rays = occ.rays_cast.load(std::sync::atomic::Ordering::Relaxed);
    drop(method);
    Ok(Solved {
        mesh,
        solution,
        timings,
        shadow_rays,
        monte_carlo: None,
        hierarchy: None,
        method: opts.method.clone(),
        auto: opts.auto_solver,
        stored_matrix: store,
        indirect,
        areas,
    })
}

/// The Monte Carlo branch of [`solve_mesh`]: rays through the surface BVH, batches until the
/// budget is spent. Returns the solution and its solve time, the indirect irradiance, stats.
fn solve_monte_carlo(
    mesh: &Mesh,
    occ: &Occluders,
    exposed: &[f64],
    system: System,
    opts: &SolveOptions,
    progress: &dyn Progress,
) -> Result<((Solution, f64), Vec<DVec3>, McStats)> {
    let t = Instant::now();
    let p = &opts.monte_carlo;
    // Rays hit the surface BVH and find their element from the grid; a mesh without grids
    // gets a BVH over its element triangles instead.
    let rays = match RayTransport::new(mesh, &occ.vis, Some(exposed), p.sampler) {
        Some(r) => r,
        None => RayTransport::over_elements(mesh, &occ.vis, Some(exposed), p.sampler),
    };
    let emitters = Emitters::new(mesh);
    let mut solver: Box<dyn McRun + '_> = match opts.solver {
        SolverKind::McShooting => Box::new(McShooting::shooting(system, &rays, &emitters, p)?),
        _ => Box::new(McGathering::gathering(system, &rays, &emitters, p)?),
    };
    let mut history = Vec::new();
    let max = match p.rays {
        Some(_) => p.batches as u64,
        None => p.max_batches as u64,
    };
    progress.start(&format!("solve ({})", opts.solver), max);
    while !solver.finished() {
        solver.step()?;
        history.push(solver.residual());
        progress.inc(1);
    }
    progress.finish();
    let secs = t.elapsed().as_secs_f64();
    let stats = McStats {
        estimated_relative_error: solver.residual(),
        rays: solver.rays(),
        rays_per_second: if secs > 0.0 {
            solver.rays() as f64 / secs
        } else {
            0.0
        },
        batches: solver.iterations(),
        sampler: p.sampler.name(),
    };
    let solution = Solution {
        b: solver.radiosity().to_vec(),
        iterations: solver.iterations(),
        residual: solver.residual(),
        history,
        solver: opts.solver.to_string(),
        converged: solver.converged(),
    };
    Ok(((solution, secs), solver.indirect_irradiance(), stats))
}

/// A Monte Carlo solver seen through one interface.
trait McRun: Solver {
    fn finished(&self) -> bool;
    fn rays(&self) -> u64;
    fn indirect_irradiance(&self) -> Vec<DVec3>;
}

impl<E: solve::monte_carlo::Estimator> McRun for solve::monte_carlo::McSolver<'_, E> {
    fn finished(&self) -> bool {
        solve::monte_carlo::McSolver::finished(self)
    }
    fn rays(&self) -> u64 {
        solve::monte_carlo::McSolver::rays(self)
    }
    fn indirect_irradiance(&self) -> Vec<DVec3> {
        solve::monte_carlo::McSolver::indirect_irradiance(self)
    }
}

/// Every element's indirect irradiance: the irradiance the solution `b` carries,
/// `H_i = (b_i - E_i) / rho_i` (per channel; 0 where `rho_i` is 0), minus the part that comes
/// straight from emission, `sum_{j emitting} f_ij E_j`, clamped at 0. One column of `transport`
/// per emitting element (a strided read of a stored matrix; one row computed on demand
/// otherwise). For an unconverged solution it is the indirect light that solution carries.
pub fn indirect_irradiance(mesh: &Mesh, transport: &dyn Transport, b: &[DVec3]) -> Vec<DVec3> {
    let rho = mesh.rho();
    let e = mesh.emission();
    let n = mesh.len();
    let mut h: Vec<DVec3> = (0..n)
        .map(|i| {
            let r = b[i] - e[i];
            let div = |x: f64, p: f64| if p > 0.0 { x / p } else { 0.0 };
            DVec3::new(div(r.x, rho[i].x), div(r.y, rho[i].y), div(r.z, rho[i].z))
        })
        .collect();
    let mut col = vec![0.0f32; n];
    for (j, ej) in e.iter().enumerate() {
        if ej.max_element() <= 0.0 {
            continue;
        }
        transport.column(j, &mut col);
        for (hi, &f) in h.iter_mut().zip(&col) {
            *hi -= f as f64 * *ej;
        }
    }
    h.iter_mut().for_each(|x| *x = x.max(DVec3::ZERO));
    h
}

/// The closest-hit structure for rendering: a BVH over the element triangles (ids = elements).
pub fn element_visibility(mesh: &Mesh) -> Visibility {
    let (tris, ids) = mesh.triangles();
    Visibility::build(&tris, &ids)
}

/// Area-mean radiosity of one object.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ObjectRadiosity {
    /// Object name.
    pub name: String,
    /// Its area.
    pub area: f64,
    /// Area-mean radiosity, linear RGB.
    pub radiosity: [f64; 3],
}

/// Area-mean radiosity of every object.
pub fn object_radiosity(mesh: &Mesh, b: &[DVec3]) -> Vec<ObjectRadiosity> {
    object_means(mesh, &mesh.area, b)
}

/// `sum_i w_i b_i / sum_i A_i` per object: the area mean when `w` is the element areas, hidden
/// parts counted black when it is the exposed areas.
fn object_means(mesh: &Mesh, weight: &[f64], b: &[DVec3]) -> Vec<ObjectRadiosity> {
    let k = mesh.objects.len();
    let mut area = vec![0.0; k];
    let mut power = vec![DVec3::ZERO; k];
    for (e, be) in b.iter().enumerate() {
        let o = mesh.object(ElementId::from(e)).index();
        area[o] += mesh.area[e];
        power[o] += weight[e] * *be;
    }
    (0..k)
        .map(|o| ObjectRadiosity {
            name: mesh.objects[o].name.clone(),
            area: area[o],
            radiosity: if area[o] > 0.0 {
                (power[o] / area[o]).to_array()
            } else {
                [0.0; 3]
            },
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::progress::NoProgress;

    #[test]
    fn presets_parse_and_grow() {
        assert_eq!(Quality::from_name("high").unwrap(), Quality::High);
        let e = Quality::from_name("ultra").unwrap_err().to_string();
        assert!(e.contains("preview, default, high"));
        assert!(Quality::Preview.spp() < Quality::High.spp());
    }

    #[test]
    fn auto_takes_the_hierarchy_for_many_surfaces_and_monte_carlo_for_few() {
        assert_eq!(auto_choice(6_000, 50_000).0, SolverKind::GaussSeidel);
        assert_eq!(auto_choice(6_001, 50).0, SolverKind::McGathering);
        assert_eq!(
            auto_choice(6_001, AUTO_HIERARCHICAL_MIN_SURFACES).0,
            SolverKind::Hierarchical
        );
    }

    #[test]
    fn furnace_through_the_whole_pipeline() {
        // Closed box, uniform rho and emission: B = E / (1 - rho) everywhere.
        let scene = crate::testing::closed_box(DVec3::ONE, 0.5, 1.0);
        let mut opts = SolveOptions::for_quality(Quality::Preview);
        opts.mesh = MeshParams::MaxEdge(0.25);
        opts.solve.tolerance = 1e-9;
        let solved = solve_scene(&scene, &opts, &NoProgress).unwrap();
        let want = std::f64::consts::PI / 0.5;
        for b in &solved.solution.b {
            assert!((b.x - want).abs() < 1e-4 * want, "{b}");
        }
        let objs = object_radiosity(&solved.mesh, &solved.solution.b);
        assert_eq!(objs.len(), 6);
        assert!(objs
            .iter()
            .all(|o| (o.radiosity[1] - want).abs() < 1e-4 * want));
    }
}
