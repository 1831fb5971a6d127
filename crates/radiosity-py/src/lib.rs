//! `radiosity._core`: the Python extension module of the `radiosity` package (PyO3, abi3 for
//! CPython >= 3.9). It converts types and errors only; every computation is a call into the
//! core crate, the same calls the CLI makes (`pipeline::solve_scene` / `solve_mesh`,
//! `form_factor::*`, `render::render_with`, `io::*`, `Visibility`).
//!
//! - [`errors`]: core errors -> the exceptions of `radiosity.errors` (one table).
//! - [`progress`]: long calls run on a worker thread while the calling thread waits without the
//!   GIL, checks for Ctrl-C (raising `KeyboardInterrupt` after the core stops between batches)
//!   and calls the `progress(phase, done, total)` callback; a Rust panic becomes
//!   `radiosity.Error` instead of taking the interpreter down.
//! - [`arrays`]: numpy in (any float dtype and order, converted once; shape and NaN checked,
//!   naming the argument) and out (arrays that own their memory).
//! - [`scene`], [`mesh`], [`factors`], [`solution`], [`image`]: the Python classes and functions.
//!
//! The pure-Python layer (`python/radiosity/`) adds the public signatures' conveniences
//! (scipy sparse matrices, dataclasses, warnings) and the stubs (`_core.pyi`).

use pyo3::prelude::*;

mod arrays;
mod errors;
mod factors;
mod image;
mod mesh;
mod progress;
mod scene;
mod solution;

/// The table of names the core accepts, as Python lists.
fn names(m: &Bound<'_, PyModule>) -> PyResult<()> {
    use radiosity::{form_factor, io, options, pipeline, render, scene};
    let split = |s: &str| -> Vec<String> { s.split(", ").map(String::from).collect() };
    m.add("SOLVERS", options::solver_names())?;
    m.add("FORM_FACTORS", form_factor::METHOD_NAMES.to_vec())?;
    m.add("QUALITIES", split(pipeline::Quality::NAMES))?;
    m.add("TONEMAPS", split(io::Tonemap::NAMES))?;
    m.add("SHADINGS", split(render::Shading::NAMES))?;
    m.add("HEMICUBE_RASTERS", options::RASTER_NAMES.to_vec())?;
    m.add("DIRECT_LIGHT", solution::DIRECT_NAMES.to_vec())?;
    m.add("SCENES", scene::builtin::NAMES.to_vec())?;
    m.add("IMAGE_EXTENSIONS", split(io::image::IMAGE_EXTENSIONS))?;
    Ok(())
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    names(m)?;
    m.add_class::<scene::PyScene>()?;
    m.add_class::<scene::PyCamera>()?;
    m.add_class::<mesh::PyMesh>()?;
    m.add_class::<solution::PySolution>()?;
    m.add_function(wrap_pyfunction!(factors::view_factors, m)?)?;
    m.add_function(wrap_pyfunction!(solution::solve, m)?)?;
    m.add_function(wrap_pyfunction!(image::save_image, m)?)?;
    m.add_function(wrap_pyfunction!(image::read_image, m)?)?;
    Ok(())
}
