//! A scene from flat arrays (numpy arrays in Python): vertex positions, polygons as rows of
//! vertex indices, and per-face reflectance, emission and object.
//!
//! - `faces` is `m x k` row-major (`k >= 3`); a row lists one polygon's vertices
//!   counter-clockwise seen from its front; negative entries at the end of a row pad shorter
//!   polygons (a triangle in a quad array ends with `-1`). Each polygon becomes planar convex
//!   surfaces as [`Scene::add_polygon`] makes them (convex planar quads stay quads; others are
//!   split); degenerate polygons are dropped with a warning naming the face.
//! - `rho` (diffuse reflectance, each channel in `[0, 1)`) and `emission` (emitted radiance
//!   L_e, `>= 0`) hold one value per face. Equal (rho, emission) pairs share one material,
//!   named `material0`, `material1`, ... in order of first use.
//! - `objects[f]` is face `f`'s index into `object_names`; objects keep the order of the names.
//!
//! Errors ([`Error::InvalidArgument`]) name the array and the row: a coordinate that is not
//! finite, an index out of range, a negative entry before a valid one, fewer than 3 vertices,
//! reflectance or emission out of range, arrays of the wrong length. Cost: O(vertices + faces).

use crate::error::{Error, Result};
use crate::ids::{MaterialId, ObjectId};
use crate::scene::{Material, Object, Scene};
use glam::DVec3;
use std::collections::HashMap;

/// The arrays of a scene (see the module docs).
#[derive(Clone, Copy, Debug)]
pub struct Arrays<'a> {
    /// Vertex positions.
    pub vertices: &'a [DVec3],
    /// `m * width` vertex indices, row-major; trailing negative entries pad a row.
    pub faces: &'a [i64],
    /// Entries per row of `faces` (`k`).
    pub width: usize,
    /// Reflectance per face.
    pub rho: &'a [DVec3],
    /// Emitted radiance L_e per face.
    pub emission: &'a [DVec3],
    /// Object index per face.
    pub objects: &'a [u32],
    /// Object names.
    pub object_names: &'a [String],
}

fn bad(message: String) -> Error {
    Error::InvalidArgument(message)
}

/// Builds the scene; `source` names it in messages.
pub fn from_arrays(source: &str, a: &Arrays) -> Result<Scene> {
    if a.width < 3 {
        return Err(bad(format!(
            "faces: rows need at least 3 vertex indices, got {}",
            a.width
        )));
    }
    if !a.faces.len().is_multiple_of(a.width) {
        return Err(bad(format!(
            "faces: {} indices are not rows of {}",
            a.faces.len(),
            a.width
        )));
    }
    let m = a.faces.len() / a.width;
    if m == 0 {
        return Err(bad("faces: no faces".into()));
    }
    for (name, len) in [
        ("rho", a.rho.len()),
        ("emission", a.emission.len()),
        ("objects", a.objects.len()),
    ] {
        if len != m {
            return Err(bad(format!("{name}: {len} rows for {m} faces")));
        }
    }
    if let Some(k) = a.vertices.iter().position(|v| !v.is_finite()) {
        return Err(bad(format!("vertices[{k}]: not finite")));
    }
    for (f, (rho, e)) in a.rho.iter().zip(a.emission).enumerate() {
        if !(rho.is_finite() && rho.min_element() >= 0.0 && rho.max_element() < 1.0) {
            return Err(bad(format!(
                "rho[{f}]: each channel must be in [0, 1), got ({}, {}, {})",
                rho.x, rho.y, rho.z
            )));
        }
        if !(e.is_finite() && e.min_element() >= 0.0) {
            return Err(bad(format!(
                "emission[{f}]: each channel must be finite and >= 0, got ({}, {}, {})",
                e.x, e.y, e.z
            )));
        }
    }
    let mut scene = Scene {
        source: source.into(),
        objects: a
            .object_names
            .iter()
            .map(|n| Object { name: n.clone() })
            .collect(),
        ..Scene::default()
    };
    let mut materials: HashMap<[u64; 6], MaterialId> = HashMap::new();
    let mut poly = Vec::with_capacity(a.width);
    for (f, row) in a.faces.chunks_exact(a.width).enumerate() {
        poly.clear();
        let mut ended = false;
        for (c, &i) in row.iter().enumerate() {
            if i < 0 {
                ended = true;
                continue;
            }
            if ended {
                return Err(bad(format!(
                    "faces[{f}, {c}]: a vertex index after a negative (padding) entry"
                )));
            }
            let v = usize::try_from(i)
                .ok()
                .and_then(|i| a.vertices.get(i))
                .ok_or_else(|| {
                    bad(format!(
                        "faces[{f}, {c}]: vertex index {i} out of range ({} vertices)",
                        a.vertices.len()
                    ))
                })?;
            poly.push(*v);
        }
        if poly.len() < 3 {
            return Err(bad(format!(
                "faces[{f}]: {} vertices, a polygon needs at least 3",
                poly.len()
            )));
        }
        let o = a.objects[f];
        if o as usize >= a.object_names.len() {
            return Err(bad(format!(
                "objects[{f}]: object {o} out of range ({} names)",
                a.object_names.len()
            )));
        }
        let (rho, e) = (a.rho[f], a.emission[f]);
        let key = [rho.x, rho.y, rho.z, e.x, e.y, e.z].map(f64::to_bits);
        let next = MaterialId::from(scene.materials.len());
        let mat = *materials.entry(key).or_insert(next);
        if mat == next {
            scene.materials.push(Material {
                name: format!("material{}", next.index()),
                rho,
                emission: e,
            });
        }
        if scene.add_polygon(&poly, ObjectId::from(o as usize), mat, f + 1) == 0 {
            scene
                .warnings
                .push(format!("faces[{f}]: degenerate polygon dropped"));
        }
    }
    if scene.surfaces.is_empty() {
        return Err(bad("faces: every polygon is degenerate".into()));
    }
    Ok(scene)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_square() -> Vec<DVec3> {
        vec![
            DVec3::ZERO,
            DVec3::X,
            DVec3::new(1.0, 1.0, 0.0),
            DVec3::Y,
            DVec3::new(0.0, 0.0, 1.0),
        ]
    }

    fn arrays<'a>(v: &'a [DVec3], f: &'a [i64], w: usize, n: &'a [String]) -> Arrays<'a> {
        let m = f.len() / w;
        Arrays {
            vertices: v,
            faces: f,
            width: w,
            rho: Box::leak(vec![DVec3::splat(0.5); m].into_boxed_slice()),
            emission: Box::leak(vec![DVec3::ZERO; m].into_boxed_slice()),
            objects: Box::leak(vec![0u32; m].into_boxed_slice()),
            object_names: n,
        }
    }

    #[test]
    fn quads_triangles_and_padding() {
        let v = unit_square();
        let names = vec!["a".to_string()];
        // A quad, and a triangle padded with -1.
        let f = [0, 1, 2, 3, 0, 1, 4, -1];
        let s = from_arrays("t", &arrays(&v, &f, 4, &names)).unwrap();
        assert_eq!(s.surfaces.len(), 2);
        assert_eq!(s.surfaces[0].vertices.len(), 4);
        assert_eq!(s.surfaces[1].vertices.len(), 3);
        assert!((s.total_area() - 1.5).abs() < 1e-15);
        assert_eq!(s.materials.len(), 1);
        assert!((s.surfaces[0].normal() - DVec3::Z).length() < 1e-15);
    }

    #[test]
    fn materials_are_shared_by_equal_values() {
        let v = unit_square();
        let names = vec!["a".to_string(), "b".to_string()];
        let f = [0, 1, 2, 0, 2, 3, 0, 1, 4];
        let rho = [DVec3::splat(0.5), DVec3::splat(0.5), DVec3::splat(0.2)];
        let e = [DVec3::ZERO, DVec3::ZERO, DVec3::ONE];
        let objects = [0, 1, 1];
        let a = Arrays {
            rho: &rho,
            emission: &e,
            objects: &objects,
            ..arrays(&v, &f, 3, &names)
        };
        let s = from_arrays("t", &a).unwrap();
        assert_eq!(s.materials.len(), 2);
        assert_eq!(s.surfaces[1].object, ObjectId::from(1));
        assert_eq!(s.materials[1].emission, DVec3::ONE);
    }

    #[test]
    fn bad_input_names_the_array_and_row() {
        let v = unit_square();
        let names = vec!["a".to_string()];
        let err = |a: Arrays| from_arrays("t", &a).unwrap_err().to_string();
        assert!(err(arrays(&v, &[0, 1, 9], 3, &names)).contains("faces[0, 2]: vertex index 9"));
        assert!(err(arrays(&v, &[0, -1, 2], 3, &names)).contains("faces[0, 2]"));
        assert!(err(arrays(&v, &[0, 1, -1], 3, &names)).contains("faces[0]: 2 vertices"));
        let mut nan = v.clone();
        nan[3].y = f64::NAN;
        assert!(err(arrays(&nan, &[0, 1, 2], 3, &names)).contains("vertices[3]"));
        let rho = [DVec3::new(0.5, 1.0, 0.5)];
        let a = Arrays {
            rho: &rho,
            ..arrays(&v, &[0, 1, 2], 3, &names)
        };
        assert!(err(a).contains("rho[0]"));
        let e = [DVec3::new(0.0, -1.0, 0.0)];
        let a = Arrays {
            emission: &e,
            ..arrays(&v, &[0, 1, 2], 3, &names)
        };
        assert!(err(a).contains("emission[0]"));
        let o = [3u32];
        let a = Arrays {
            objects: &o,
            ..arrays(&v, &[0, 1, 2], 3, &names)
        };
        assert!(err(a).contains("objects[0]: object 3"));
        assert!(err(arrays(&v, &[0, 1], 2, &names)).contains("at least 3"));
        // A degenerate polygon alone is an error; with others it is a warning.
        assert!(err(arrays(&v, &[0, 1, 1], 3, &names)).contains("degenerate"));
        let s = from_arrays("t", &arrays(&v, &[0, 1, 1, 0, 1, 2], 3, &names)).unwrap();
        assert_eq!(s.warnings, vec!["faces[0]: degenerate polygon dropped"]);
    }
}
