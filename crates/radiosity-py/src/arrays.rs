//! numpy in and out. Inputs of any float (or integer) dtype and any memory order are converted
//! once with `numpy.ascontiguousarray` (float32 input is kept as float32 where the core works in
//! f32: ray batches); a wrong shape or a value that is not finite raises `InvalidArgumentError`
//! (a `ValueError`) naming the argument and the row. Outputs are fresh arrays allocated by numpy
//! (they own their memory; nothing aliases the Rust objects).

use crate::errors::invalid;
use glam::DVec3;
use numpy::{Element, PyArray2, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;
use rayon::prelude::*;

/// A C-contiguous float array, f32 or f64.
pub enum Floats<'py> {
    /// float32 input, kept.
    F32(Bound<'py, PyArrayDyn<f32>>),
    /// Anything else, as float64.
    F64(Bound<'py, PyArrayDyn<f64>>),
}

/// Read access to [`Floats`].
pub enum Readonly<'py> {
    /// float32.
    F32(numpy::PyReadonlyArrayDyn<'py, f32>),
    /// float64.
    F64(numpy::PyReadonlyArrayDyn<'py, f64>),
}

/// The values of a contiguous float array, f32 or f64.
#[derive(Clone, Copy)]
pub enum View<'a> {
    /// float32.
    F32(&'a [f32]),
    /// float64.
    F64(&'a [f64]),
}

impl View<'_> {
    /// Value `k` as f32 (f64 rounded to nearest).
    #[inline]
    pub fn f32(&self, k: usize) -> f32 {
        match self {
            View::F32(s) => s[k],
            View::F64(s) => s[k] as f32,
        }
    }
}

impl Readonly<'_> {
    /// The values (the arrays are contiguous by construction).
    pub fn view(&self) -> View<'_> {
        match self {
            Readonly::F32(a) => View::F32(a.as_slice().expect("contiguous by construction")),
            Readonly::F64(a) => View::F64(a.as_slice().expect("contiguous by construction")),
        }
    }
}

impl<'py> Floats<'py> {
    /// Read access.
    pub fn readonly(&self) -> Readonly<'py> {
        match self {
            Floats::F32(a) => Readonly::F32(a.readonly()),
            Floats::F64(a) => Readonly::F64(a.readonly()),
        }
    }

    /// The shape.
    pub fn shape(&self) -> Vec<usize> {
        match self {
            Floats::F32(a) => a.shape().to_vec(),
            Floats::F64(a) => a.shape().to_vec(),
        }
    }
}

/// Whether `ob` is a numpy array of at least one dimension (else a scalar is expected).
pub fn is_array(ob: &Bound<'_, PyAny>) -> bool {
    ob.cast::<numpy::PyUntypedArray>()
        .is_ok_and(|a| a.ndim() > 0)
        || ob.extract::<f64>().is_err()
}

fn contiguous<'py>(ob: &Bound<'py, PyAny>, dtype: &str, name: &str) -> PyResult<Bound<'py, PyAny>> {
    let py = ob.py();
    let np = py.import("numpy")?;
    let dt = np.getattr(dtype)?;
    let kwargs = pyo3::types::PyDict::new(py);
    kwargs.set_item("dtype", dt)?;
    // `asarray(order="C")`, not `ascontiguousarray`: the latter makes a number a (1,) array.
    kwargs.set_item("order", "C")?;
    np.getattr("asarray")?
        .call((ob,), Some(&kwargs))
        .map_err(|e| invalid(py, format!("{name}: not an array of numbers ({e})")))
}

/// `ob` as a contiguous float array (f32 kept when `keep_f32`).
pub fn floats<'py>(ob: &Bound<'py, PyAny>, name: &str, keep_f32: bool) -> PyResult<Floats<'py>> {
    if keep_f32 {
        if let Ok(a) = ob.cast::<PyArrayDyn<f32>>() {
            if a.is_c_contiguous() {
                return Ok(Floats::F32(a.clone()));
            }
            let c = contiguous(ob, "float32", name)?;
            return Ok(Floats::F32(c.cast_into::<PyArrayDyn<f32>>()?));
        }
    }
    let c = contiguous(ob, "float64", name)?;
    Ok(Floats::F64(c.cast_into::<PyArrayDyn<f64>>()?))
}

/// Checks `shape` against `want` (`None`: any length), naming the argument.
pub fn check_shape(
    py: Python<'_>,
    name: &str,
    shape: &[usize],
    want: &[Option<usize>],
) -> PyResult<()> {
    let ok = shape.len() == want.len()
        && shape
            .iter()
            .zip(want)
            .all(|(s, w)| w.is_none_or(|w| *s == w));
    if ok {
        return Ok(());
    }
    let dims: Vec<String> = want
        .iter()
        .enumerate()
        .map(|(k, w)| w.map_or_else(|| ["n", "m", "k"][k.min(2)].to_string(), |w| w.to_string()))
        .collect();
    let want = if dims.len() == 1 {
        format!("({},)", dims[0])
    } else {
        format!("({})", dims.join(", "))
    };
    Err(invalid(
        py,
        format!("{name}: expected an array of shape {want}, got shape {shape:?}"),
    ))
}

/// The f64 values of a contiguous array (copied).
pub fn f64_values(
    py: Python<'_>,
    ob: &Bound<'_, PyAny>,
    name: &str,
) -> PyResult<(Vec<f64>, Vec<usize>)> {
    let Floats::F64(a) = floats(ob, name, false)? else {
        unreachable!("f32 is only kept when asked")
    };
    let shape = a.shape().to_vec();
    let ro = a.readonly();
    let v = ro
        .as_slice()
        .map_err(|e| invalid(py, format!("{name}: {e}")))?
        .to_vec();
    if let Some(k) = v.iter().position(|x| !x.is_finite()) {
        let row = if shape.len() > 1 {
            k / shape[1..].iter().product::<usize>().max(1)
        } else {
            k
        };
        return Err(invalid(py, format!("{name}[{row}]: not finite")));
    }
    Ok((v, shape))
}

/// An `(n, 3)` array as points, every value finite.
pub fn points(py: Python<'_>, ob: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<DVec3>> {
    let (v, shape) = f64_values(py, ob, name)?;
    check_shape(py, name, &shape, &[None, Some(3)])?;
    Ok(v.chunks_exact(3)
        .map(|c| DVec3::new(c[0], c[1], c[2]))
        .collect())
}

/// A 3-vector (any sequence of 3 numbers), finite.
pub fn vec3(py: Python<'_>, ob: &Bound<'_, PyAny>, name: &str) -> PyResult<DVec3> {
    let (v, shape) = f64_values(py, ob, name)?;
    check_shape(py, name, &shape, &[Some(3)])?;
    Ok(DVec3::new(v[0], v[1], v[2]))
}

/// A fresh `(n, 3)` float64 array of vectors.
pub fn out_vec3<'py>(py: Python<'py>, v: &[DVec3]) -> Bound<'py, PyArray2<f64>> {
    let flat: Vec<f64> = v.iter().flat_map(|x| x.to_array()).collect();
    out_2d(py, &flat, v.len(), 3)
}

/// A fresh `(rows, cols)` array holding `flat` (row-major).
pub fn out_2d<'py, T: Element + Copy + Send + Sync>(
    py: Python<'py>,
    flat: &[T],
    rows: usize,
    cols: usize,
) -> Bound<'py, PyArray2<T>> {
    let a = fill_new::<T, _>(py, &[rows, cols], |dst| dst.copy_from_slice(flat));
    a.cast_into::<PyArray2<T>>().expect("a 2-D array")
}

/// A fresh array of `shape` whose values `fill` writes, without the GIL (in parallel where
/// `fill` is).
pub fn fill_new<'py, T, F>(py: Python<'py>, shape: &[usize], fill: F) -> Bound<'py, PyArrayDyn<T>>
where
    T: Element + Send,
    F: FnOnce(&mut [T]) + Send,
{
    fill_new_with(py, shape, fill).0
}

/// [`fill_new`], returning what `fill` returns too.
pub fn fill_new_with<'py, T, R, F>(
    py: Python<'py>,
    shape: &[usize],
    fill: F,
) -> (Bound<'py, PyArrayDyn<T>>, R)
where
    T: Element + Send,
    R: Send,
    F: FnOnce(&mut [T]) -> R + Send,
{
    let a = PyArrayDyn::<T>::zeros(py, shape, false);
    let r = {
        // SAFETY: `a` was just created here and no other reference to its data exists; it is
        // C-contiguous, so the slice covers exactly its elements.
        #[allow(unsafe_code)]
        let out = unsafe { a.as_slice_mut() }.expect("a new array is contiguous");
        py.detach(|| fill(out))
    };
    (a, r)
}

/// Converts `src` into `dst` in parallel chunks (for large outputs).
pub fn par_convert<S: Copy + Sync, D: Send>(src: &[S], dst: &mut [D], f: impl Fn(S) -> D + Sync) {
    dst.par_chunks_mut(1 << 16)
        .zip(src.par_chunks(1 << 16))
        .for_each(|(d, s)| d.iter_mut().zip(s).for_each(|(d, &s)| *d = f(s)));
}

/// An (m, k) integer array (any integer or integral float dtype), row-major, and `k`.
pub fn indices(py: Python<'_>, ob: &Bound<'_, PyAny>, name: &str) -> PyResult<(Vec<i64>, usize)> {
    let np = py.import("numpy")?;
    let a = np.getattr("asarray")?.call1((ob,))?;
    let kind: String = a.getattr("dtype")?.getattr("kind")?.extract()?;
    if !matches!(kind.as_str(), "i" | "u") {
        return Err(invalid(
            py,
            format!("{name}: expected an integer array, got dtype kind '{kind}'"),
        ));
    }
    let c = np
        .getattr("ascontiguousarray")?
        .call1((a, "int64"))?
        .cast_into::<PyArrayDyn<i64>>()?;
    let shape = c.shape().to_vec();
    check_shape(py, name, &shape, &[None, None])?;
    let v = c
        .readonly()
        .as_slice()
        .map_err(|e| invalid(py, format!("{name}: {e}")))?
        .to_vec();
    Ok((v, shape[1]))
}

/// RGB per row: a number (grey, every row), (3,) (every row), (m,) (grey per row) or (m, 3).
pub fn per_row_rgb(
    py: Python<'_>,
    ob: &Bound<'_, PyAny>,
    name: &str,
    m: usize,
) -> PyResult<Vec<DVec3>> {
    let (v, shape) = f64_values(py, ob, name)?;
    Ok(match shape.as_slice() {
        [] => vec![DVec3::splat(v[0]); m],
        [3] => vec![DVec3::new(v[0], v[1], v[2]); m],
        [r] if *r == m => v.iter().map(|&g| DVec3::splat(g)).collect(),
        [r, 3] if *r == m => v.chunks_exact(3).map(|c| DVec3::new(c[0], c[1], c[2])).collect(),
        _ => {
            return Err(invalid(
                py,
                format!(
                    "{name}: expected a number or an array of shape (3,), ({m},) or ({m}, 3), got shape {shape:?}"
                ),
            ))
        }
    })
}
