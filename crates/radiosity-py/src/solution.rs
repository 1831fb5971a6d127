//! `solve` and `Solution` (radiosity, per-object means, statistics, `render`, `export`): the
//! CLI's `solve`, `render` and `export`, through `pipeline::solve_scene` / `solve_mesh` and
//! `render::render_with`, with the options built by `options::SolveRequest` as the CLI's are.

use crate::arrays;
use crate::errors::{invalid, to_py, IntoPy};
use crate::mesh::PyMesh;
use crate::progress;
use crate::scene::{mesh_params, PyCamera};
use glam::DVec3;
use numpy::{PyArray1, PyArray2, PyArrayDyn};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use radiosity::io::{self, Display, Tonemap};
use radiosity::options::{camera_or_auto, SolveRequest};
use radiosity::pipeline::{self, Quality, Timings};
use radiosity::render::{self, RenderParams, Shading};
use radiosity::{Error, Mesh, Scene, Visibility};
use std::path::PathBuf;
use std::sync::{Arc, OnceLock};
use std::time::Instant;

/// Names of the `direct` choices of `render` (the CLI's `--direct`).
pub const DIRECT_NAMES: &[&str] = &["pixel", "mesh"];

/// A solved scene.
#[pyclass(frozen, module = "radiosity._core", name = "Solution")]
pub struct PySolution {
    mesh: Arc<Mesh>,
    scene: Arc<Scene>,
    solution: radiosity::solve::Solution,
    objects: Vec<pipeline::ObjectRadiosity>,
    areas: Vec<f64>,
    indirect: Option<Vec<DVec3>>,
    timings: Timings,
    shadow_rays: u64,
    stored_matrix: bool,
    monte_carlo: Option<pipeline::McStats>,
    hierarchy: Option<radiosity::solve::hierarchical::HierarchyStats>,
    auto: bool,
    total_s: f64,
    quality: Quality,
    seed: u64,
    /// The element BVH for rendering, built on first use.
    vis: OnceLock<Visibility>,
}

/// Solves (see `radiosity.solve`): a Scene is meshed by the quality preset (or `elements` /
/// `max_edge`); a Mesh is solved as it is.
#[pyfunction]
#[pyo3(signature = (target, solver = "auto".to_string(), form_factors = None,
    quality = "default".to_string(), elements = None, max_edge = None, tolerance = None,
    rays = None, sampler = "sobol".to_string(), max_iterations = 1000, overrelaxation = None,
    visibility_rays = None, hemicube_res = 128, hemicube_jitter = false,
    hemicube_raster = "auto".to_string(), seed = 0, indirect = true, progress = None))]
pub fn solve<'py>(
    py: Python<'py>,
    target: &Bound<'py, PyAny>,
    solver: String,
    form_factors: Option<String>,
    quality: String,
    elements: Option<usize>,
    max_edge: Option<f64>,
    tolerance: Option<f64>,
    rays: Option<u64>,
    sampler: String,
    max_iterations: usize,
    overrelaxation: Option<f64>,
    visibility_rays: Option<usize>,
    hemicube_res: usize,
    hemicube_jitter: bool,
    hemicube_raster: String,
    seed: u64,
    indirect: bool,
    progress: Option<&Bound<'py, PyAny>>,
) -> PyResult<PySolution> {
    let start = Instant::now();
    let request = SolveRequest {
        quality,
        solver,
        form_factors,
        mesh: mesh_params(py, elements, max_edge)?,
        tolerance,
        rays,
        sampler,
        max_iterations,
        overrelaxation,
        visibility_rays,
        hemicube_res,
        hemicube_jitter,
        hemicube_raster,
        seed,
    };
    let mut opts = request.options().py(py)?;
    opts.indirect = indirect;
    let q = request.quality().py(py)?;
    let (scene, mesh) = crate::mesh::scene_or_mesh(py, target, request.mesh.is_some())?;
    let solved = progress::run(py, progress, |p| match &mesh {
        Some(m) => pipeline::solve_mesh(Mesh::clone(m), &opts, p),
        None => pipeline::solve_scene(&scene, &opts, p),
    })?;
    let objects = solved.object_radiosity();
    Ok(PySolution {
        mesh: Arc::new(solved.mesh),
        scene,
        solution: solved.solution,
        objects,
        areas: solved.areas,
        indirect: solved.indirect,
        timings: solved.timings,
        shadow_rays: solved.shadow_rays,
        stored_matrix: solved.stored_matrix,
        monte_carlo: solved.monte_carlo,
        hierarchy: solved.hierarchy,
        auto: solved.auto,
        total_s: start.elapsed().as_secs_f64(),
        quality: q,
        seed,
        vis: OnceLock::new(),
    })
}

fn timings_dict<'py>(py: Python<'py>, t: &Timings) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in [
        ("load", t.load),
        ("mesh", t.mesh),
        ("bvh", t.bvh),
        ("form_factors", t.form_factors),
        ("solve", t.solve),
        ("render", t.render),
    ] {
        d.set_item(k, v)?;
    }
    Ok(d)
}

fn display(py: Python<'_>, exposure: Option<f64>, tonemap: &str) -> PyResult<Display> {
    if exposure.is_some_and(|e| !e.is_finite()) {
        return Err(invalid(py, "exposure: not finite".into()));
    }
    Ok(Display {
        exposure,
        tonemap: Tonemap::from_name(tonemap).py(py)?,
    })
}

pub(crate) fn display_for(
    py: Python<'_>,
    exposure: Option<f64>,
    tonemap: &str,
) -> PyResult<Display> {
    display(py, exposure, tonemap)
}

#[pymethods]
impl PySolution {
    /// Element radiosity, (n, 3) W/m^2 per channel.
    #[getter]
    fn b<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        arrays::out_vec3(py, &self.solution.b)
    }

    /// Area-mean radiosity per object, {name: (3,)}, hidden parts counted black (as
    /// `radiosity solve` writes it).
    #[getter]
    fn objects<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for o in &self.objects {
            d.set_item(&o.name, PyArray1::from_slice(py, &o.radiosity))?;
        }
        Ok(d)
    }

    /// Object areas, {name: area}.
    #[getter]
    fn object_areas<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for o in &self.objects {
            d.set_item(&o.name, o.area)?;
        }
        Ok(d)
    }

    /// The area each element's radiosity applies to (exposed area), (n,).
    #[getter]
    fn exposed_areas<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.areas)
    }

    /// Residual after every step.
    #[getter]
    fn history(&self) -> Vec<f64> {
        self.solution.history.clone()
    }

    /// Whether the tolerance was reached.
    #[getter]
    fn converged(&self) -> bool {
        self.solution.converged
    }

    /// Steps taken.
    #[getter]
    fn iterations(&self) -> usize {
        self.solution.iterations
    }

    /// The final residual.
    #[getter]
    fn residual(&self) -> f64 {
        self.solution.residual
    }

    /// The solver's name.
    #[getter]
    fn solver(&self) -> String {
        self.solution.solver.clone()
    }

    /// The element mesh.
    #[getter]
    fn mesh(&self) -> PyMesh {
        PyMesh {
            mesh: self.mesh.clone(),
            scene: self.scene.clone(),
        }
    }

    /// Phase timings and counts, with the keys of the CLI's `--stats` JSON.
    #[getter]
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("timings_s", timings_dict(py, &self.timings)?)?;
        d.set_item("total_s", self.total_s)?;
        d.set_item("elements", self.mesh.len())?;
        d.set_item("surfaces", self.mesh.surface_elements.len())?;
        d.set_item("shadow_rays", self.shadow_rays)?;
        d.set_item("stored_matrix", self.stored_matrix)?;
        d.set_item("solver", &self.solution.solver)?;
        d.set_item("iterations", self.solution.iterations)?;
        d.set_item("residual", self.solution.residual)?;
        d.set_item("converged", self.solution.converged)?;
        d.set_item("residual_history", self.solution.history.clone())?;
        d.set_item("auto_solver", self.auto)?;
        if let Some(mc) = &self.monte_carlo {
            d.set_item("estimated_relative_error", mc.estimated_relative_error)?;
            d.set_item("rays", mc.rays)?;
            d.set_item("rays_per_second", mc.rays_per_second)?;
            d.set_item("batches", mc.batches)?;
            d.set_item("sampler", mc.sampler)?;
        }
        if let Some(h) = &self.hierarchy {
            let x = PyDict::new(py);
            x.set_item("nodes", h.nodes)?;
            x.set_item("clusters", h.clusters)?;
            x.set_item("links", h.links)?;
            x.set_item("element_links", h.element_links)?;
            x.set_item("link_bytes", h.link_bytes)?;
            x.set_item("passes", h.passes)?;
            x.set_item("links_per_pass", h.links_per_pass.clone())?;
            x.set_item("sweeps", h.sweeps)?;
            x.set_item("epsilon", h.epsilon)?;
            x.set_item("link_limit_reached", h.link_limit_reached)?;
            x.set_item("max_factor_sum", h.max_factor_sum)?;
            x.set_item("scaled_elements", h.scaled_elements)?;
            x.set_item("sweeps_converged", h.sweeps_converged)?;
            d.set_item("hierarchy", x)?;
        }
        Ok(d)
    }

    /// Renders the solution: (height, width, 3) float32 linear radiance (see
    /// `radiosity.Solution.render`).
    #[pyo3(signature = (width = 512, height = 512, camera = None, spp = None, edge_spp = 64,
        shading = "smooth".to_string(), direct = "pixel".to_string(), light_samples = 4,
        seed = None, progress = None))]
    fn render<'py>(
        &self,
        py: Python<'py>,
        width: usize,
        height: usize,
        camera: Option<PyRef<'py, PyCamera>>,
        spp: Option<u32>,
        edge_spp: u32,
        shading: String,
        direct: String,
        light_samples: u32,
        seed: Option<u64>,
        progress: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
        let shading = Shading::from_name(&shading).py(py)?;
        let per_pixel = match direct.as_str() {
            "pixel" => true,
            "mesh" => false,
            _ => {
                return Err(to_py(
                    py,
                    Error::UnknownName {
                        kind: "direct light",
                        name: direct,
                        valid: DIRECT_NAMES.join(", "),
                    },
                ))
            }
        };
        if per_pixel && light_samples == 0 {
            return Err(invalid(py, "light_samples must be at least 1".into()));
        }
        if per_pixel && self.indirect.is_none() {
            return Err(invalid(
                py,
                "direct='pixel' needs the indirect irradiance: solve with indirect=True, or \
                 render with direct='mesh'"
                    .into(),
            ));
        }
        let aspect = width as f64 / height.max(1) as f64;
        let cam = match camera {
            Some(c) => c.camera,
            None => camera_or_auto(self.scene.camera, &self.scene, aspect).py(py)?,
        };
        let params = RenderParams {
            width,
            height,
            spp: spp.unwrap_or(self.quality.spp()),
            camera: cam,
            shading,
            seed: seed.unwrap_or(self.seed),
            edge_spp,
        };
        let (mesh, b, ind) = (&self.mesh, &self.solution.b, &self.indirect);
        let vis_cell = &self.vis;
        let image = progress::run(py, progress, |p| {
            let vis = vis_cell.get_or_init(|| pipeline::element_visibility(mesh));
            let light = match ind {
                Some(h) if per_pixel => Some(render::DirectLight::new(mesh, h, light_samples)?),
                _ => None,
            };
            render::render_with(mesh, vis, b, light.as_ref(), &params, p).map(|r| r.0)
        })?;
        let (w, h) = (image.width, image.height);
        let data = image.data;
        Ok(arrays::fill_new::<f32, _>(py, &[h, w, 3], move |dst| {
            for (d, s) in dst.chunks_exact_mut(3).zip(&data) {
                d.copy_from_slice(s);
            }
        }))
    }

    /// Writes the lit element mesh, atomically: `.ply` (per-vertex linear radiosity and display
    /// colours) or `.glb` (as `radiosity export`: `COLOR_0`, `KHR_materials_unlit`).
    #[pyo3(signature = (path, ascii = false, exposure = None, tonemap = "aces".to_string()))]
    fn export(
        &self,
        py: Python<'_>,
        path: PathBuf,
        ascii: bool,
        exposure: Option<f64>,
        tonemap: String,
    ) -> PyResult<()> {
        let glb = match path.extension().and_then(|e| e.to_str()) {
            Some("ply") => false,
            Some("glb") => true,
            _ => {
                return Err(invalid(
                    py,
                    format!(
                        "{}: unsupported mesh format (supported: .ply, .glb)",
                        path.display()
                    ),
                ))
            }
        };
        let display = display(py, exposure, &tonemap)?;
        let format = if ascii {
            io::PlyFormat::Ascii
        } else {
            io::PlyFormat::Binary
        };
        let (mesh, b) = (&self.mesh, &self.solution.b);
        progress::run(py, None, |_| {
            if glb {
                io::write_glb(&path, mesh, b, exposure)
            } else {
                io::write_ply(&path, mesh, b, format, &display)
            }
        })
    }

    fn __repr__(&self) -> String {
        format!(
            "Solution({} elements, {} {} steps, residual {:.1e}{})",
            self.mesh.len(),
            self.solution.solver,
            self.solution.iterations,
            self.solution.residual,
            if self.solution.converged {
                ""
            } else {
                ", not converged"
            }
        )
    }
}
