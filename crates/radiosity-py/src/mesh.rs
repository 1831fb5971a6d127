//! `Mesh`: the element mesh of a scene, as numpy arrays (copies that own their memory).

use crate::arrays;
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;
use radiosity::mesh::NO_VERTEX;
use radiosity::{ElementId, Mesh, Scene};
use std::sync::Arc;

/// The element mesh: the unknowns of the radiosity system.
#[pyclass(frozen, module = "radiosity._core", name = "Mesh")]
pub struct PyMesh {
    pub mesh: Arc<Mesh>,
    /// The scene it was made from (its camera renders the solution).
    pub scene: Arc<Scene>,
}

impl PyMesh {
    pub fn new(mesh: Mesh, scene: Arc<Scene>) -> Self {
        PyMesh {
            mesh: Arc::new(mesh),
            scene,
        }
    }
}

#[pymethods]
impl PyMesh {
    fn __len__(&self) -> usize {
        self.mesh.len()
    }

    /// Element area centroids, (n, 3).
    #[getter]
    fn centroids<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        arrays::out_vec3(py, &self.mesh.centroid)
    }

    /// Element unit normals (front side), (n, 3).
    #[getter]
    fn normals<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        arrays::out_vec3(py, &self.mesh.normal)
    }

    /// Element areas, (n,).
    #[getter]
    fn areas<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.mesh.area)
    }

    /// Object index of every element, (n,) int64 (into `object_names`).
    #[getter]
    fn object_ids<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        let ids: Vec<i64> = (0..self.mesh.len())
            .map(|e| self.mesh.object(ElementId::from(e)).index() as i64)
            .collect();
        PyArray1::from_slice(py, &ids)
    }

    /// Surface index of every element, (n,) int64.
    #[getter]
    fn surface_ids<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        let ids: Vec<i64> = self.mesh.surface.iter().map(|s| s.index() as i64).collect();
        PyArray1::from_slice(py, &ids)
    }

    /// Object names.
    #[getter]
    fn object_names(&self) -> Vec<String> {
        self.mesh.objects.iter().map(|o| o.name.clone()).collect()
    }

    /// Vertex positions, (v, 3) (shared by the elements of one surface).
    #[getter]
    fn vertices<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        arrays::out_vec3(py, &self.mesh.positions)
    }

    /// Element vertex indices counter-clockwise, (n, 4) int64; -1 fourth for a triangle.
    #[getter]
    fn elements<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<i64>> {
        let flat: Vec<i64> = self
            .mesh
            .elements
            .iter()
            .flat_map(|e| e.map(|v| if v == NO_VERTEX { -1 } else { v as i64 }))
            .collect();
        arrays::out_2d(py, &flat, self.mesh.len(), 4)
    }

    /// Diffuse reflectance of every element, (n, 3).
    #[getter]
    fn rho<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        arrays::out_vec3(py, &self.mesh.rho())
    }

    /// Emitted radiosity E = pi L_e of every element, (n, 3).
    #[getter]
    fn emitted_radiosity<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        arrays::out_vec3(py, &self.mesh.emission())
    }

    fn __repr__(&self) -> String {
        format!(
            "Mesh({} elements, {} surfaces, {} objects)",
            self.mesh.len(),
            self.mesh.surface_elements.len(),
            self.mesh.objects.len()
        )
    }
}

/// A `Scene` or a `Mesh` argument (`target` of `solve` and `view_factors`): the scene, and the
/// mesh when one was given. `sized`: the caller also gave `elements`/`max_edge`, which a mesh
/// cannot take.
pub fn scene_or_mesh(
    py: Python<'_>,
    target: &Bound<'_, PyAny>,
    sized: bool,
) -> PyResult<(Arc<Scene>, Option<Arc<Mesh>>)> {
    if let Ok(m) = target.cast::<PyMesh>() {
        if sized {
            return Err(crate::errors::invalid(
                py,
                "elements/max_edge: the target is already a mesh".into(),
            ));
        }
        Ok((m.get().scene.clone(), Some(m.get().mesh.clone())))
    } else if let Ok(s) = target.cast::<crate::scene::PyScene>() {
        Ok((s.get().scene.clone(), None))
    } else {
        Err(crate::errors::invalid(
            py,
            format!(
                "target: expected a Scene or a Mesh, got {}",
                target.get_type().name()?
            ),
        ))
    }
}
