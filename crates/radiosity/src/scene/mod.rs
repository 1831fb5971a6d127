//! The scene model: named objects made of planar polygons (triangles and convex quads), each
//! with a diffuse material, plus an optional camera.
//!
//! Conventions: faces are one-sided, the front is the side from which the vertices run
//! counter-clockwise; every face blocks light from both sides; only the front emits and
//! reflects. Two-sided surfaces (glTF `doubleSided`, or any scene through
//! [`Scene::make_two_sided`]) are pairs of surfaces on the same geometry, the back a copy of the
//! front with its vertices reversed ([`Scene::twins`]): each side has its own elements and
//! unknowns, and the mesh keeps one copy of the geometry for occlusion, so a ray leaving one side
//! never hits its twin (see [`crate::mesh::Mesh::occluder`]). `rho` is the diffuse reflectance (linear RGB, each channel in [0, 1)); `emission` is
//! the emitted radiance L_e (linear RGB, >= 0); emitted radiosity is E = pi * L_e.
//!
//! Readers: [`obj`] (Wavefront OBJ + MTL), [`vs3`] (NIST View3D input), [`vtk`] (legacy VTK
//! polygons), [`gltf`] (glTF 2.0, `.gltf` and `.glb`), [`mgf`] (Materials and Geometry
//! Format) and [`builtin`] (scenes compiled into the binary); [`arrays`] builds a scene from
//! flat arrays (Python's numpy input).

pub mod arrays;
pub mod builtin;
pub mod gltf;
pub mod mgf;
pub mod obj;
pub mod vs3;
pub mod vtk;

use crate::error::{Error, Result};
use crate::geometry;
use crate::ids::{MaterialId, ObjectId, SurfaceId};
use glam::DVec3;
use std::f64::consts::PI;
use std::path::Path;

/// A diffuse material.
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    /// Material name (MTL `newmtl`).
    pub name: String,
    /// Diffuse reflectance, linear RGB, each channel in [0, 1).
    pub rho: DVec3,
    /// Emitted radiance L_e, linear RGB, >= 0.
    pub emission: DVec3,
}

impl Material {
    /// The grey material given to surfaces whose material is missing.
    pub fn default_grey() -> Self {
        Material {
            name: "default".into(),
            rho: DVec3::splat(0.5),
            emission: DVec3::ZERO,
        }
    }

    /// Emitted radiosity E = pi * L_e.
    pub fn emitted_radiosity(&self) -> DVec3 {
        PI * self.emission
    }
}

/// A named object (OBJ `o` or `g`).
#[derive(Clone, Debug, PartialEq)]
pub struct Object {
    /// The name, as in the file.
    pub name: String,
}

/// One planar, convex polygon of the scene: a triangle or a quad.
#[derive(Clone, Debug, PartialEq)]
pub struct Surface {
    /// Vertices, counter-clockwise seen from the front (3 or 4 of them).
    pub vertices: Vec<DVec3>,
    /// The object it belongs to.
    pub object: ObjectId,
    /// Its material.
    pub material: MaterialId,
    /// The line of the source file it comes from (0 if none).
    pub line: usize,
}

impl Surface {
    /// Area.
    pub fn area(&self) -> f64 {
        geometry::area(&self.vertices)
    }
    /// Unit normal (front side).
    pub fn normal(&self) -> DVec3 {
        geometry::normal(&self.vertices)
    }
}

/// A pinhole camera: origin, target, up and horizontal field of view.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// Eye position.
    pub origin: DVec3,
    /// A point the camera looks at.
    pub target: DVec3,
    /// Up direction.
    pub up: DVec3,
    /// Horizontal field of view, degrees.
    pub fov_deg: f64,
}

/// A scene ready to be meshed.
#[derive(Clone, Debug, Default)]
pub struct Scene {
    /// Where it came from (a path or a built-in name), used in messages.
    pub source: String,
    /// Objects in order of first appearance.
    pub objects: Vec<Object>,
    /// Materials; surfaces index them.
    pub materials: Vec<Material>,
    /// Planar convex polygons.
    pub surfaces: Vec<Surface>,
    /// The scene's own camera, if it has one.
    pub camera: Option<Camera>,
    /// Warnings found while loading (missing materials, dropped faces, ...).
    pub warnings: Vec<String>,
    /// Two-sided surfaces: `(front, back)` pairs, the back a copy of the front with its
    /// vertices reversed (see [`Scene::add_back_sides`]); every surface is in at most one pair.
    pub twins: Vec<(SurfaceId, SurfaceId)>,
}

/// Axis-aligned bounds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    /// Minimum corner.
    pub min: DVec3,
    /// Maximum corner.
    pub max: DVec3,
}

impl Scene {
    /// Loads a scene: `name` is a built-in scene name (see [`builtin::NAMES`]) or a path to a
    /// Wavefront OBJ (`.obj`), View3D (`.vs3`, see [`vs3`]), legacy VTK (`.vtk`), glTF 2.0
    /// (`.gltf`, `.glb`, see [`gltf`]) or MGF (`.mgf`, see [`mgf`]) file.
    pub fn load(name: &str) -> Result<Scene> {
        if let Some(scene) = builtin::load(name)? {
            return Ok(scene);
        }
        let path = Path::new(name);
        if path.is_file() {
            match path
                .extension()
                .and_then(|e| e.to_str())
                .map(|e| e.to_ascii_lowercase())
            {
                Some(ext) if ext == "obj" => obj::load(path),
                Some(ext) if ext == "vs3" => vs3::load(path).map(|v| v.scene),
                Some(ext) if ext == "vtk" => vtk::load(path),
                Some(ext) if ext == "gltf" || ext == "glb" => gltf::load(path),
                Some(ext) if ext == "mgf" => mgf::load(path),
                _ => Err(Error::parse(
                    name,
                    0,
                    "unsupported scene format (supported: .obj, .vs3, .vtk, .gltf, .glb, .mgf)",
                )),
            }
        } else {
            Err(Error::UnknownScene {
                name: name.to_string(),
                valid: builtin::NAMES.join(", "),
            })
        }
    }

    /// Total surface area.
    pub fn total_area(&self) -> f64 {
        self.surfaces.iter().map(Surface::area).sum()
    }

    /// Bounds of all vertices (`None` for an empty scene).
    pub fn bounds(&self) -> Option<Bounds> {
        let mut it = self.surfaces.iter().flat_map(|s| s.vertices.iter());
        let first = *it.next()?;
        let (min, max) = it.fold((first, first), |(lo, hi), p| (lo.min(*p), hi.max(*p)));
        Some(Bounds { min, max })
    }

    /// Material of a surface.
    pub fn material(&self, id: MaterialId) -> &Material {
        &self.materials[id.index()]
    }

    /// Adds a polygon (any number of vertices, counter-clockwise from the front) as one or more
    /// planar convex surfaces: a planar convex quad stays a quad; a non-planar or non-convex
    /// quad is split along the diagonal from its first vertex (always the same way); larger
    /// polygons are split into triangles by ear clipping. Returns how many surfaces were added
    /// (0 for a degenerate polygon).
    pub fn add_polygon(
        &mut self,
        vertices: &[DVec3],
        object: ObjectId,
        material: MaterialId,
        line: usize,
    ) -> usize {
        let before = self.surfaces.len();
        let push = |v: Vec<DVec3>, surfaces: &mut Vec<Surface>| {
            if geometry::area(&v) > area_epsilon(&v) {
                surfaces.push(Surface {
                    vertices: v,
                    object,
                    material,
                    line,
                });
            }
        };
        match vertices.len() {
            0..=2 => {}
            3 => push(vertices.to_vec(), &mut self.surfaces),
            4 => {
                let size = geometry::longest_edge(vertices);
                if geometry::planarity_error(vertices) <= 1e-7 * size
                    && geometry::is_convex(vertices)
                {
                    push(vertices.to_vec(), &mut self.surfaces);
                } else {
                    push(
                        vec![vertices[0], vertices[1], vertices[2]],
                        &mut self.surfaces,
                    );
                    push(
                        vec![vertices[0], vertices[2], vertices[3]],
                        &mut self.surfaces,
                    );
                }
            }
            _ => {
                for tri in geometry::triangulate(vertices) {
                    push(tri.to_vec(), &mut self.surfaces);
                }
            }
        }
        self.surfaces.len() - before
    }
}

/// The bytes of a scene file, or an I/O error naming it (every reader's `load`).
pub(crate) fn read_file(path: &std::path::Path) -> crate::Result<Vec<u8>> {
    std::fs::read(path).map_err(|source| crate::Error::Io {
        path: path.to_path_buf(),
        source,
    })
}

impl Scene {
    /// Makes the surfaces `range` two-sided: appends to [`Scene::surfaces`] a back side for each
    /// (the same polygon with its vertices reversed, same object, material and line) and
    /// records the pair in [`Scene::twins`]. Surfaces already in a pair are left alone.
    /// Returns how many back sides were added.
    pub fn add_back_sides(&mut self, range: std::ops::Range<usize>) -> usize {
        let paired: std::collections::HashSet<u32> =
            self.twins.iter().flat_map(|&(a, b)| [a.0, b.0]).collect();
        let mut added = 0;
        for s in range {
            if paired.contains(&(s as u32)) || s >= self.surfaces.len() {
                continue;
            }
            let front = &self.surfaces[s];
            // v0 stays first: (v0, v_{n-1}, ..., v1).
            let mut vertices = front.vertices.clone();
            vertices[1..].reverse();
            let back = Surface {
                vertices,
                ..front.clone()
            };
            self.surfaces.push(back);
            self.twins.push((
                SurfaceId(s as u32),
                SurfaceId((self.surfaces.len() - 1) as u32),
            ));
            added += 1;
        }
        added
    }

    /// Makes every surface two-sided (the opt-in for formats without a two-sided flag, such as
    /// OBJ): [`Scene::add_back_sides`] over all surfaces.
    pub fn make_two_sided(&mut self) -> usize {
        self.add_back_sides(0..self.surfaces.len())
    }
}

/// Area below which a polygon counts as degenerate: relative to its size squared.
fn area_epsilon(v: &[DVec3]) -> f64 {
    let s = geometry::longest_edge(v);
    1e-12 * s * s
}
