//! `view_factors`: the CLI's `view-factors`, with numpy out. Every branch is the CLI's core
//! call: `object_factors_refined` (a scene by object, no mesh given), `group_by_object`,
//! `FormFactorMethod::matrix` (dense), `form_factor::sparse::sparse_matrix` (sparse).

use crate::arrays;
use crate::errors::{invalid, IntoPy};
use crate::progress;
use crate::scene::mesh_params;
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use radiosity::form_factor::{self, sparse, GroupedFactors, Occluders};
use radiosity::options::{check_method, FactorRequest};
use radiosity::{Mesh, MeshParams};

fn grouped<'py>(
    py: Python<'py>,
    g: &GroupedFactors,
    elements: usize,
    note: Option<(bool, f64)>,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let k = g.names.len();
    let flat: Vec<f64> = g.matrix.iter().flatten().copied().collect();
    d.set_item("names", g.names.clone())?;
    d.set_item("areas", PyArray1::from_slice(py, &g.areas))?;
    d.set_item("matrix", arrays::out_2d(py, &flat, k, k))?;
    d.set_item("elements", elements)?;
    if let Some((converged, change)) = note {
        d.set_item("converged", converged)?;
        d.set_item("change", change)?;
    }
    Ok(d)
}

/// View factors (see `radiosity.view_factors`). Returns a dense (n, n) float64 array, a dict
/// with the CSR arrays (`sparse`), or a dict of object factors (`group_by="object"`).
#[pyfunction]
#[pyo3(signature = (target, method = "exact".to_string(), group_by = None, elements = None,
    max_edge = None, rays = 3, seed = 0, occlusion = true, hemicube_res = 128,
    hemicube_jitter = false, hemicube_raster = "auto".to_string(), tolerance = 1e-3,
    max_elements = 20_000, memory_limit_mib = 4096, sparse = false, min_factor = 0.0,
    progress = None))]
pub fn view_factors<'py>(
    py: Python<'py>,
    target: &Bound<'py, PyAny>,
    method: String,
    group_by: Option<String>,
    elements: Option<usize>,
    max_edge: Option<f64>,
    rays: usize,
    seed: u64,
    occlusion: bool,
    hemicube_res: usize,
    hemicube_jitter: bool,
    hemicube_raster: String,
    tolerance: f64,
    max_elements: usize,
    memory_limit_mib: u64,
    sparse: bool,
    min_factor: f64,
    progress: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    check_method(&method).py(py)?;
    let settings = FactorRequest {
        rays,
        seed,
        occlusion,
        hemicube_res,
        hemicube_jitter,
        hemicube_raster,
    }
    .settings()
    .py(py)?;
    let params = mesh_params(py, elements, max_edge)?;
    let (scene, given) = crate::mesh::scene_or_mesh(py, target, params.is_some())?;
    let by_object = match group_by.as_deref() {
        Some("object") => true,
        Some("element") => false,
        None => given.is_none(),
        Some(other) => {
            return Err(crate::errors::to_py(
                py,
                radiosity::Error::UnknownName {
                    kind: "grouping",
                    name: other.into(),
                    valid: "object, element".into(),
                },
            ))
        }
    };
    if by_object && sparse {
        return Err(invalid(
            py,
            "sparse: object factors are a small dense matrix".into(),
        ));
    }
    let limit = (memory_limit_mib as u128) << 20;
    if by_object && given.is_none() && params.is_none() {
        let r = progress::run(py, progress, |p| {
            form_factor::object_factors_refined(
                &scene,
                &method,
                &settings,
                tolerance,
                max_elements,
                p,
            )
        })?;
        return Ok(grouped(py, &r.factors, r.elements, Some((r.converged, r.change)))?.into_any());
    }
    enum Out {
        Grouped(GroupedFactors, usize),
        Dense(form_factor::FormFactorMatrix),
        Sparse(sparse::SparseFactors),
    }
    let out = progress::run(py, progress, |p| {
        let made;
        let mesh: &Mesh = match &given {
            Some(m) => m,
            None => {
                made = Mesh::subdivide(&scene, params.unwrap_or(MeshParams::Coarse))?;
                &made
            }
        };
        let occ = Occluders::from_mesh(mesh);
        let m = form_factor::method_by_name(&method, mesh, &occ, &settings)?;
        Ok(if by_object {
            let g = form_factor::group_by_object(m.as_ref(), mesh, p);
            radiosity::progress::check(p)?;
            Out::Grouped(g, mesh.len())
        } else if sparse {
            Out::Sparse(sparse::sparse_matrix(m.as_ref(), min_factor, p)?)
        } else {
            Out::Dense(m.matrix(limit, p)?)
        })
    })?;
    match out {
        Out::Grouped(g, n) => Ok(grouped(py, &g, n, None)?.into_any()),
        Out::Dense(m) => {
            let n = m.n;
            let a = arrays::fill_new::<f64, _>(py, &[n, n], |dst| {
                arrays::par_convert(&m.data, dst, |f| f as f64)
            });
            Ok(a.into_any())
        }
        Out::Sparse(s) => {
            let d = PyDict::new(py);
            let indptr: Vec<i64> = s.indptr.iter().map(|&x| x as i64).collect();
            let indices: Vec<i32> = s.indices.iter().map(|&x| x as i32).collect();
            let data = arrays::fill_new::<f64, _>(py, &[s.data.len()], |dst| {
                arrays::par_convert(&s.data, dst, |f| f as f64)
            });
            d.set_item("n", s.n)?;
            d.set_item("indptr", PyArray1::from_slice(py, &indptr))?;
            d.set_item("indices", PyArray1::from_slice(py, &indices))?;
            d.set_item("data", data)?;
            Ok(d.into_any())
        }
    }
}
