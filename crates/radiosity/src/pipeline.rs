//! The whole job in one call, as the CLI (and later Python) run it: mesh the scene, build the
//! ray-query structures, compute form factors, solve, with a timing for every phase.
//!
//! Quality presets set the mesh size, the visibility sampling, the solver tolerance and the
//! image samples together (obvhs-style presets over knobs); every knob can still be set.

use crate::error::{Error, Result};
use crate::form_factor::{self, MethodSettings, Occluders};
use crate::ids::ElementId;
use crate::mesh::{Mesh, MeshParams};
use crate::progress::Progress;
use crate::scene::Scene;
use crate::solve::{self, Solution, SolveParams, SolverKind, System};
use crate::transport::{DenseTransport, OnDemand};
use crate::visibility::Visibility;
use glam::DVec3;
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
    /// Store the form-factor matrix (`Some(false)`: compute rows and columns on demand, memory
    /// O(n)); `None`: store it unless the solver shoots with a method that gives rows cheaply.
    pub store_matrix: Option<bool>,
    /// Memory limit of a stored matrix, bytes.
    pub matrix_limit_bytes: u128,
}

impl SolveOptions {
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
            store_matrix: None,
            matrix_limit_bytes: form_factor::DEFAULT_MATRIX_LIMIT_BYTES,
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
    /// Building the ray-query structures.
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
    /// Whether the matrix was stored.
    pub stored_matrix: bool,
}

/// Meshes, computes form factors and solves.
pub fn solve_scene(scene: &Scene, opts: &SolveOptions, progress: &dyn Progress) -> Result<Solved> {
    let mut timings = Timings::default();
    let t = Instant::now();
    let mesh = Mesh::subdivide(scene, opts.mesh)?;
    timings.mesh = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let occ = Occluders::from_mesh(&mesh);
    timings.bvh = t.elapsed().as_secs_f64();

    let method = form_factor::method_by_name(&opts.method, &mesh, &occ, &opts.settings)?;
    let rho = mesh.rho();
    let emission = mesh.emission();
    let system = System::new(&mesh.area, &rho, &emission);
    let store = opts
        .store_matrix
        .unwrap_or(!(opts.solver == SolverKind::Southwell && opts.method == "hemicube"));
    let solution = if store {
        let t = Instant::now();
        let m = method.matrix(opts.matrix_limit_bytes, progress)?;
        timings.form_factors = t.elapsed().as_secs_f64();
        let transport = DenseTransport::new(m)?;
        let t = Instant::now();
        let s = solve::solve(opts.solver, &system, &transport, &opts.solve, progress)?;
        timings.solve = t.elapsed().as_secs_f64();
        s
    } else {
        let transport = OnDemand::new(method.as_ref());
        let t = Instant::now();
        let s = solve::solve(opts.solver, &system, &transport, &opts.solve, progress)?;
        timings.solve = t.elapsed().as_secs_f64();
        s
    };
    let shadow_rays = occ.rays_cast.load(std::sync::atomic::Ordering::Relaxed);
    drop(method);
    Ok(Solved {
        mesh,
        solution,
        timings,
        shadow_rays,
        stored_matrix: store,
    })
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
    let k = mesh.objects.len();
    let mut area = vec![0.0; k];
    let mut power = vec![DVec3::ZERO; k];
    for (e, be) in b.iter().enumerate() {
        let o = mesh.object(ElementId::from(e)).index();
        area[o] += mesh.area[e];
        power[o] += mesh.area[e] * *be;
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
