//! Core errors -> Python exceptions, in one table. The classes live in `radiosity/errors.py`
//! (so they can also derive from `ValueError`, `MemoryError`, `OSError`):
//!
//! | core [`Error`] | Python | attributes |
//! | --- | --- | --- |
//! | `Parse` | `SceneError` | `file`, `line` (0: not tied to a line) |
//! | `Io` | `SceneError` (also `OSError`: `SceneFileError`) | `file` |
//! | `UnknownScene` | `SceneError` (`UnknownSceneError`, also `ValueError`) | `name`, `valid` |
//! | `UnknownName` | `UnknownNameError` (also `ValueError`) | `kind`, `name`, `valid` |
//! | `InvalidArgument` | `InvalidArgumentError` (also `ValueError`) | |
//! | `TooLarge` | `TooLargeError` (also `MemoryError`) | |
//! | `Write` | `OutputError` (also `OSError`) | `path` |
//! | `Cancelled` | `KeyboardInterrupt` | |
//!
//! A Rust panic becomes `radiosity.Error` ("internal error ...").

use pyo3::exceptions::{PyKeyboardInterrupt, PyRuntimeError};
use pyo3::prelude::*;
use radiosity::Error;

/// The exception of `radiosity.errors` named `class`, with `message` and attributes.
fn raise(py: Python<'_>, class: &str, message: String, attrs: &[(&str, Py<PyAny>)]) -> PyErr {
    let build = || -> PyResult<PyErr> {
        let module = py.import("radiosity.errors")?;
        let exc = module.getattr(class)?.call1((message.clone(),))?;
        for (k, v) in attrs {
            exc.setattr(*k, v)?;
        }
        Ok(PyErr::from_value(exc))
    };
    // Without the pure-Python package (the extension imported alone) the message survives.
    build().unwrap_or_else(|_| PyRuntimeError::new_err(message))
}

fn obj<'py, T: IntoPyObject<'py>>(py: Python<'py>, v: T) -> Py<PyAny> {
    use pyo3::IntoPyObjectExt;
    v.into_py_any(py).unwrap_or_else(|_| py.None())
}

/// The Python exception for a core error.
pub fn to_py(py: Python<'_>, e: Error) -> PyErr {
    let msg = e.to_string();
    let list = |s: &str| -> Vec<String> { s.split(", ").map(String::from).collect() };
    match e {
        Error::Parse { file, line, .. } => raise(
            py,
            "SceneError",
            msg,
            &[("file", obj(py, file)), ("line", obj(py, line))],
        ),
        Error::Io { path, .. } => raise(
            py,
            "SceneFileError",
            msg,
            &[("file", obj(py, path.display().to_string()))],
        ),
        Error::UnknownScene { name, valid } => raise(
            py,
            "UnknownSceneError",
            msg,
            &[("name", obj(py, name)), ("valid", obj(py, list(&valid)))],
        ),
        Error::UnknownName { kind, name, valid } => raise(
            py,
            "UnknownNameError",
            msg,
            &[
                ("kind", obj(py, kind)),
                ("name", obj(py, name)),
                ("valid", obj(py, list(&valid))),
            ],
        ),
        Error::InvalidArgument(_) => raise(py, "InvalidArgumentError", msg, &[]),
        Error::TooLarge { .. } => raise(py, "TooLargeError", msg, &[]),
        Error::Write { path, .. } => raise(
            py,
            "OutputError",
            msg,
            &[("path", obj(py, path.display().to_string()))],
        ),
        Error::Cancelled => PyKeyboardInterrupt::new_err("cancelled"),
    }
}

/// `InvalidArgumentError(message)`: bad input found by the binding (shapes, NaN).
pub fn invalid(py: Python<'_>, message: String) -> PyErr {
    to_py(py, Error::InvalidArgument(message))
}

/// `radiosity.Error` for a Rust panic: a bug, reported instead of aborting the interpreter.
pub fn panic(py: Python<'_>, payload: Box<dyn std::any::Any + Send>) -> PyErr {
    let what = payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into());
    raise(
        py,
        "Error",
        format!("internal error (please report it): {what}"),
        &[],
    )
}

/// `Result` of the core -> `PyResult`.
pub trait IntoPy<T> {
    /// Maps the error with [`to_py`].
    fn py(self, py: Python<'_>) -> PyResult<T>;
}

impl<T> IntoPy<T> for radiosity::Result<T> {
    fn py(self, py: Python<'_>) -> PyResult<T> {
        self.map_err(|e| to_py(py, e))
    }
}
