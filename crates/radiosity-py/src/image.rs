//! `save_image` and `read_image`: linear radiance images to and from `.png` (tone mapped),
//! `.exr`, `.hdr`, `.pfm`, through `io::Image`.

use crate::arrays::{self, check_shape};
use crate::errors::IntoPy;
use crate::progress;
use numpy::PyArrayDyn;
use pyo3::prelude::*;
use radiosity::io::Image;
use std::path::PathBuf;

/// Writes an (H, W, 3) linear radiance image; PNG is tone mapped with `exposure` (EV; None:
/// automatic) and `tonemap`. Written to a temporary file and renamed into place.
#[pyfunction]
#[pyo3(signature = (image, path, exposure = None, tonemap = "aces".to_string()))]
pub fn save_image(
    py: Python<'_>,
    image: &Bound<'_, PyAny>,
    path: PathBuf,
    exposure: Option<f64>,
    tonemap: String,
) -> PyResult<()> {
    let display = crate::solution::display_for(py, exposure, &tonemap)?;
    radiosity::io::ImageFormat::from_path(&path).py(py)?;
    let (v, shape) = arrays::f64_values(py, image, "image")?;
    check_shape(py, "image", &shape, &[None, None, Some(3)])?;
    let data: Vec<[f32; 3]> = v
        .chunks_exact(3)
        .map(|c| [c[0] as f32, c[1] as f32, c[2] as f32])
        .collect();
    let img = Image::from_data(shape[1], shape[0], data).py(py)?;
    progress::run(py, None, |_| img.write(&path, &display))
}

/// Reads an image written by `save_image` (or any `.exr`, `.hdr`, `.pfm`, `.png`) as (H, W, 3)
/// float32 linear radiance.
#[pyfunction]
pub fn read_image<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
    let img = progress::run(py, None, |_| Image::read(&path))?;
    let (w, h, data) = (img.width, img.height, img.data);
    Ok(arrays::fill_new::<f32, _>(py, &[h, w, 3], move |dst| {
        for (d, s) in dst.chunks_exact_mut(3).zip(&data) {
            d.copy_from_slice(s);
        }
    }))
}
