//! `Scene` (load, from arrays, mesh, ray queries) and `Camera`.

use crate::arrays::{self, check_shape};
use crate::errors::{invalid, IntoPy};
use crate::mesh::PyMesh;
use crate::progress;
use glam::{DVec3, Vec3};
use numpy::{PyArray1, PyArrayDyn};
use pyo3::prelude::*;
use radiosity::scene::arrays::Arrays;
use radiosity::visibility::{self, Ray, NO_ID};
use radiosity::{Camera, Mesh, MeshParams, Scene, Visibility};
use rayon::prelude::*;
use std::sync::{Arc, OnceLock};

/// A pinhole camera: eye `origin`, a point `target` it looks at, `up`, horizontal field of
/// view `fov` in degrees.
#[pyclass(frozen, module = "radiosity._core", name = "Camera")]
#[derive(Clone)]
pub struct PyCamera {
    pub camera: Camera,
}

fn tuple(v: DVec3) -> (f64, f64, f64) {
    (v.x, v.y, v.z)
}

#[pymethods]
impl PyCamera {
    #[new]
    #[pyo3(signature = (origin, target, up = None, fov = 40.0))]
    fn new(
        py: Python<'_>,
        origin: &Bound<'_, PyAny>,
        target: &Bound<'_, PyAny>,
        up: Option<&Bound<'_, PyAny>>,
        fov: f64,
    ) -> PyResult<Self> {
        let up = match up {
            Some(u) => arrays::vec3(py, u, "up")?,
            None => DVec3::Y,
        };
        if !(fov > 0.0 && fov < 180.0) {
            return Err(invalid(
                py,
                format!("fov: must be in (0, 180) degrees, got {fov}"),
            ));
        }
        Ok(PyCamera {
            camera: Camera {
                origin: arrays::vec3(py, origin, "origin")?,
                target: arrays::vec3(py, target, "target")?,
                up,
                fov_deg: fov,
            },
        })
    }

    #[getter]
    fn origin(&self) -> (f64, f64, f64) {
        tuple(self.camera.origin)
    }
    #[getter]
    fn target(&self) -> (f64, f64, f64) {
        tuple(self.camera.target)
    }
    #[getter]
    fn up(&self) -> (f64, f64, f64) {
        tuple(self.camera.up)
    }
    #[getter]
    fn fov(&self) -> f64 {
        self.camera.fov_deg
    }

    fn __eq__(&self, other: &Self) -> bool {
        self.camera == other.camera
    }

    fn __repr__(&self) -> String {
        let c = &self.camera;
        format!(
            "Camera(origin={:?}, target={:?}, up={:?}, fov={})",
            tuple(c.origin),
            tuple(c.target),
            tuple(c.up),
            c.fov_deg
        )
    }
}

/// A scene: named objects of planar polygons with diffuse materials, and maybe a camera.
#[pyclass(frozen, module = "radiosity._core", name = "Scene")]
pub struct PyScene {
    pub scene: Arc<Scene>,
    /// The occlusion structure over the unmeshed surfaces, built on first use.
    occluders: OnceLock<Visibility>,
}

impl PyScene {
    pub fn new(scene: Scene) -> Self {
        PyScene {
            scene: Arc::new(scene),
            occluders: OnceLock::new(),
        }
    }

    fn occluders(&self) -> radiosity::Result<&Visibility> {
        if let Some(v) = self.occluders.get() {
            return Ok(v);
        }
        // The solver's occluders: the surfaces, not the elements (one element per surface).
        let coarse = Mesh::subdivide(&self.scene, MeshParams::Coarse)?;
        let (tris, ids) = coarse.surface_triangles();
        Ok(self
            .occluders
            .get_or_init(|| Visibility::build(&tris, &ids)))
    }
}

/// Mesh size from the keyword arguments (both: an error, as in the CLI).
pub fn mesh_params(
    py: Python<'_>,
    elements: Option<usize>,
    max_edge: Option<f64>,
) -> PyResult<Option<MeshParams>> {
    match (elements, max_edge) {
        (Some(_), Some(_)) => Err(invalid(
            py,
            "elements and max_edge: give one of them, not both".into(),
        )),
        (Some(n), None) => Ok(Some(MeshParams::Elements(n))),
        (None, Some(l)) => Ok(Some(MeshParams::MaxEdge(l))),
        (None, None) => Ok(None),
    }
}

/// Whether each numpy ray ((n, 3) origins and directions, tmax a number or (n,)) is blocked
/// in `vis`. The rays are made chunk by chunk inside the parallel trace (no array of rays is
/// built first: that pass cost about a tenth of a 1M-ray batch).
fn occluded_rays<'py>(
    py: Python<'py>,
    origins: &Bound<'py, PyAny>,
    directions: &Bound<'py, PyAny>,
    tmax: &Bound<'py, PyAny>,
    vis: &Visibility,
) -> PyResult<Bound<'py, PyArrayDyn<bool>>> {
    let o = arrays::floats(origins, "origins", true)?;
    let d = arrays::floats(directions, "directions", true)?;
    check_shape(py, "origins", &o.shape(), &[None, Some(3)])?;
    let n = o.shape()[0];
    check_shape(py, "directions", &d.shape(), &[Some(n), Some(3)])?;
    let (t, scalar_t) = if arrays::is_array(tmax) {
        let t = arrays::floats(tmax, "tmax", true)?;
        check_shape(py, "tmax", &t.shape(), &[Some(n)])?;
        (Some(t), 0.0)
    } else {
        let x = tmax.extract::<f64>()?;
        if x.is_nan() {
            return Err(invalid(py, "tmax: not a number".into()));
        }
        (None, x as f32)
    };
    let (ro, rd) = (o.readonly(), d.readonly());
    let rt = t.as_ref().map(|t| t.readonly());
    let (ov, dv) = (ro.view(), rd.view());
    let tv = rt.as_ref().map(|r| r.view());
    const C: usize = visibility::CHUNK;
    let ignore = [[NO_ID; 2]; C];
    let (out, bad) = arrays::fill_new_with::<bool, _, _>(py, &[n], |out| {
        out.par_chunks_mut(C)
            .enumerate()
            .filter_map(|(c, chunk)| {
                let blank = Ray {
                    origin: Vec3::ZERO,
                    dir: Vec3::ZERO,
                    tmax: 0.0,
                };
                let mut rays = [blank; C];
                let rays = &mut rays[..chunk.len()];
                for (k, r) in rays.iter_mut().enumerate() {
                    let i = c * C + k;
                    r.origin = Vec3::new(ov.f32(3 * i), ov.f32(3 * i + 1), ov.f32(3 * i + 2));
                    r.dir = Vec3::new(dv.f32(3 * i), dv.f32(3 * i + 1), dv.f32(3 * i + 2));
                    r.tmax = tv.map_or(scalar_t, |t| t.f32(i));
                    if !(r.origin.is_finite() && r.dir.is_finite() && !r.tmax.is_nan()) {
                        let name = if !r.origin.is_finite() {
                            "origins"
                        } else if !r.dir.is_finite() {
                            "directions"
                        } else {
                            "tmax"
                        };
                        return Some((i, name));
                    }
                }
                vis.occluded_chunk(rays, &ignore, chunk);
                None
            })
            .min()
    });
    if let Some((i, name)) = bad {
        return Err(invalid(py, format!("{name}[{i}]: not finite (as float32)")));
    }
    Ok(out)
}

#[pymethods]
impl PyScene {
    /// A built-in scene by name or a file (.obj, .vs3, .vtk).
    #[staticmethod]
    fn load(py: Python<'_>, name: String) -> PyResult<Self> {
        progress::run(py, None, |_| Scene::load(&name)).map(PyScene::new)
    }

    /// A scene from numpy arrays (see `radiosity.Scene.from_arrays`).
    #[staticmethod]
    #[pyo3(signature = (vertices, faces, rho = None, emission = None, objects = None, names = None))]
    fn from_arrays(
        py: Python<'_>,
        vertices: &Bound<'_, PyAny>,
        faces: &Bound<'_, PyAny>,
        rho: Option<&Bound<'_, PyAny>>,
        emission: Option<&Bound<'_, PyAny>>,
        objects: Option<&Bound<'_, PyAny>>,
        names: Option<Vec<String>>,
    ) -> PyResult<Self> {
        let v = arrays::points(py, vertices, "vertices")?;
        let (faces, width) = arrays::indices(py, faces, "faces")?;
        let m = faces.len() / width.max(1);
        let rho = match rho {
            Some(r) => arrays::per_row_rgb(py, r, "rho", m)?,
            None => vec![DVec3::splat(0.5); m],
        };
        let emission = match emission {
            Some(e) => arrays::per_row_rgb(py, e, "emission", m)?,
            None => vec![DVec3::ZERO; m],
        };
        let (objects, names) = match objects {
            None => (
                vec![0u32; m],
                names.unwrap_or_else(|| vec!["object".into()]),
            ),
            Some(o) => match o.extract::<Vec<String>>() {
                Ok(per_face) if !o.is_instance_of::<pyo3::types::PyString>() => {
                    if names.is_some() {
                        return Err(invalid(py, "names: objects already are names".into()));
                    }
                    let mut order: Vec<String> = Vec::new();
                    let mut index = std::collections::HashMap::new();
                    let ids = per_face
                        .into_iter()
                        .map(|n| {
                            *index.entry(n.clone()).or_insert_with(|| {
                                order.push(n);
                                order.len() as u32 - 1
                            })
                        })
                        .collect();
                    (ids, order)
                }
                _ => {
                    let (ids, shape) = arrays::f64_values(py, o, "objects")?;
                    check_shape(py, "objects", &shape, &[Some(m)])?;
                    if let Some(k) = ids.iter().position(|&x| x < 0.0 || x.fract() != 0.0) {
                        return Err(invalid(
                            py,
                            format!("objects[{k}]: not an object index, got {}", ids[k]),
                        ));
                    }
                    let ids: Vec<u32> = ids.iter().map(|&x| x as u32).collect();
                    let count = ids.iter().max().map_or(0, |&k| k as usize + 1);
                    let names =
                        names.unwrap_or_else(|| (0..count).map(|k| format!("object{k}")).collect());
                    (ids, names)
                }
            },
        };
        let a = Arrays {
            vertices: &v,
            faces: &faces,
            width,
            rho: &rho,
            emission: &emission,
            objects: &objects,
            object_names: &names,
        };
        radiosity::scene::arrays::from_arrays("arrays", &a)
            .py(py)
            .map(PyScene::new)
    }

    /// Where the scene came from (a path, a built-in name, "arrays").
    #[getter]
    fn source(&self) -> String {
        self.scene.source.clone()
    }

    /// Object names, in order.
    #[getter]
    fn objects(&self) -> Vec<String> {
        self.scene.objects.iter().map(|o| o.name.clone()).collect()
    }

    /// Number of planar surfaces.
    #[getter]
    fn surfaces(&self) -> usize {
        self.scene.surfaces.len()
    }

    /// Warnings found while loading.
    #[getter]
    fn warnings(&self) -> Vec<String> {
        self.scene.warnings.clone()
    }

    /// Total surface area.
    #[getter]
    fn total_area(&self) -> f64 {
        self.scene.total_area()
    }

    /// The scene's own camera, or None.
    #[getter]
    fn camera(&self) -> Option<PyCamera> {
        self.scene.camera.map(|camera| PyCamera { camera })
    }

    /// ((min x, y, z), (max x, y, z)), or None for an empty scene.
    #[getter]
    #[allow(clippy::type_complexity)]
    fn bounds(&self) -> Option<((f64, f64, f64), (f64, f64, f64))> {
        self.scene.bounds().map(|b| (tuple(b.min), tuple(b.max)))
    }

    /// The element mesh: about `elements` elements, or every edge at most `max_edge`, or one
    /// element per surface.
    #[pyo3(signature = (elements = None, max_edge = None))]
    fn mesh(
        &self,
        py: Python<'_>,
        elements: Option<usize>,
        max_edge: Option<f64>,
    ) -> PyResult<PyMesh> {
        let params = mesh_params(py, elements, max_edge)?.unwrap_or(MeshParams::Coarse);
        let scene = &self.scene;
        let mesh = progress::run(py, None, |_| Mesh::subdivide(scene, params))?;
        Ok(PyMesh::new(mesh, self.scene.clone()))
    }

    /// Whether each ray `origins[k] + t directions[k]`, `0 < t < tmax[k]`, hits a surface.
    #[pyo3(signature = (origins, directions, tmax = None))]
    fn occluded<'py>(
        &self,
        py: Python<'py>,
        origins: &Bound<'py, PyAny>,
        directions: &Bound<'py, PyAny>,
        tmax: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<bool>>> {
        let one = 1.0f64.into_pyobject(py)?.into_any();
        let vis = py.detach(|| self.occluders()).py(py)?;
        let out = occluded_rays(py, origins, directions, tmax.unwrap_or(&one), vis)?;
        Ok(out.cast_into::<PyArray1<bool>>()?)
    }

    fn __repr__(&self) -> String {
        format!(
            "Scene({:?}: {} objects, {} surfaces)",
            self.scene.source,
            self.scene.objects.len(),
            self.scene.surfaces.len()
        )
    }
}
