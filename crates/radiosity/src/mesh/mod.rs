//! Meshing: every surface is subdivided into elements, the unknowns of the radiosity system.
//!
//! Quads become an `nu x nv` grid of quads (bilinear in the quad's corners, so every element is
//! planar and convex); triangles become an `n x n` barycentric grid of `n^2` triangles (the
//! uniform generalisation of the 4-way split: `n = 2^k` is exactly `k` rounds of it). `n`, `nu`
//! and `nv` are the smallest counts that bring every element's longest edge to at most
//! `max_edge`; with a target element count instead, `max_edge` is found by bisection so that the
//! total comes as close to it as the grids allow.
//!
//! Elements of one surface share their vertices (for smooth shading); elements of different
//! surfaces never do, except those of a remeshed region (below). The store is flat arrays
//! (struct of arrays) so millions of elements fit.
//!
//! Triangle soups and n-gons (a 256-gon read as 254 fan triangles, slivers) are not gridded
//! triangle by triangle: [`remesh`] merges coplanar adjacent surfaces of one object and material
//! into planar regions and meshes each anew into well-shaped quads and triangles of at most
//! `max_edge`. Regions that simplify to a convex quad or a triangle get one grid; the elements
//! of the others are each a surface of their own (no [`Grid`]; they come after every gridded
//! surface, so [`Mesh::surface_grid`] covers a prefix of the surfaces) and share their
//! vertices across the region. Surfaces that grids serve well (quads, well-shaped triangles)
//! are meshed exactly as before. With a target element count, remeshed regions count by
//! [`remesh::estimate`] during the search for `max_edge`.
//!
//! Size guard: before anything is allocated, [`estimate`] counts the elements the parameters
//! give (exactly, from the grid counts) and their memory ([`BYTES_PER_ELEMENT`]); meshing
//! refuses with [`Error::TooLarge`] at once when that exceeds [`MESH_LIMIT_BYTES`] (4 GiB,
//! about 40 million elements; [`Mesh::subdivide_with_limit`] sets another limit).
//!
//! Two-sided surfaces ([`Scene::twins`]): both sides are meshed as surfaces of their own (the
//! back's grid is the front's transposed, [`Mesh::twin_element`] pairs their elements); the
//! occlusion triangles hold the geometry once, under [`Mesh::occluder`] ids.

pub mod polygon;
pub mod remesh;

use crate::error::{Error, Result};
use crate::geometry;
use crate::ids::{ElementId, MaterialId, ObjectId, SurfaceId};
use crate::scene::{Material, Object, Scene};
use glam::DVec3;
use std::ops::Range;

pub mod locate;
pub use locate::Locator;

/// Marks the unused fourth vertex of a triangular element.
pub const NO_VERTEX: u32 = u32::MAX;

/// How fine to mesh.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum MeshParams {
    /// One element per surface.
    #[default]
    Coarse,
    /// Every element's longest edge at most this (scene units).
    MaxEdge(f64),
    /// About this many elements in total.
    Elements(usize),
}

/// How a surface was subdivided: its elements form a grid, stored row by row, so a point of the
/// surface can be mapped to its element without a search (the hemicube does this per pixel).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Grid {
    /// A quad `c0 c1 c2 c3` cut into `nu x nv` quads, bilinear in the corners: vertex `(i, j)`
    /// (`u = i / nu` along `c0 -> c1`, `v = j / nv` along `c0 -> c3`) is
    /// `base + j (nu + 1) + i`, and element `j nu + i` of the surface spans
    /// `[i, i + 1] / nu x [j, j + 1] / nv`.
    Quad {
        /// Index of vertex `(0, 0)` in [`Mesh::positions`].
        base: u32,
        /// Columns (along `c0 -> c1`).
        nu: u32,
        /// Rows (along `c0 -> c3`).
        nv: u32,
    },
    /// A triangle `c0 c1 c2` cut into `n^2` triangles: vertex `(a, b)` (`a + b <= n`) lies at
    /// `c0 + a/n (c1 - c0) + b/n (c2 - c0)`; row `b` of cells holds, for `a` in `0..n - b`,
    /// the triangle `(a, b) (a+1, b) (a, b+1)` and (when `a + b + 1 < n`) the triangle
    /// `(a+1, b) (a+1, b+1) (a, b+1)`: surface element `2 b n - b^2 + 2 a` and the one after.
    Tri {
        /// Index of vertex `(0, 0)` in [`Mesh::positions`] (vertex `(a, b)` follows row by row).
        base: u32,
        /// Subdivisions per edge.
        n: u32,
    },
}

impl Grid {
    /// The corner vertices (indices into [`Mesh::positions`]): 4 for a quad, 3 for a triangle.
    pub fn corners(&self) -> ([u32; 4], usize) {
        match *self {
            Grid::Quad { base, nu, nv } => {
                let row = nu + 1;
                ([base, base + nu, base + nv * row + nu, base + nv * row], 4)
            }
            Grid::Tri { base, n } => {
                let last = base + (n + 1) * (n + 2) / 2 - 1;
                ([base, base + n, last, last], 3)
            }
        }
    }

    /// The vertex indices of its elements, in storage order (as [`Mesh::elements`] holds
    /// them; [`NO_VERTEX`] fourth for a triangle).
    pub fn element_vertices(&self) -> Vec<[u32; 4]> {
        let mut out = Vec::with_capacity(self.elements());
        match *self {
            Grid::Quad { base, nu, nv } => {
                let row = nu + 1;
                for j in 0..nv {
                    for i in 0..nu {
                        let a = base + j * row + i;
                        out.push([a, a + 1, a + row + 1, a + row]);
                    }
                }
            }
            Grid::Tri { base, n } => {
                // Row b of vertices starts after b (n + 1) - b (b - 1) / 2 vertices.
                let id = |a: u32, b: u32| base + b * (n + 1) - b * b.saturating_sub(1) / 2 + a;
                for b in 0..n {
                    for a in 0..(n - b) {
                        out.push([id(a, b), id(a + 1, b), id(a, b + 1), NO_VERTEX]);
                        if a + b + 1 < n {
                            out.push([id(a + 1, b), id(a + 1, b + 1), id(a, b + 1), NO_VERTEX]);
                        }
                    }
                }
            }
        }
        out
    }

    /// The element (index within the surface) of quad cell `(i, j)`: column `i` along
    /// `c0 -> c1`, row `j` along `c0 -> c3`, of a grid `nu` columns wide.
    #[inline]
    pub fn quad_cell(nu: usize, i: usize, j: usize) -> usize {
        j * nu + i
    }

    /// The element (index within the surface) of triangle cell `(a, b)` of an `n` grid: its
    /// upright triangle, or with `down` the one after it (which exists when `a + b + 1 < n`).
    #[inline]
    pub fn tri_cell(n: usize, a: usize, b: usize, down: bool) -> usize {
        2 * b * n - b * b + 2 * a + down as usize
    }

    /// Number of elements.
    pub fn elements(&self) -> usize {
        match *self {
            Grid::Quad { nu, nv, .. } => nu as usize * nv as usize,
            Grid::Tri { n, .. } => n as usize * n as usize,
        }
    }
}

/// A small polygon (an element): 3 or 4 vertices.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Poly {
    /// Vertices; only the first `len` are used.
    pub v: [DVec3; 4],
    /// 3 or 4.
    pub len: usize,
}

impl Poly {
    /// A polygon from a slice of 3 or 4 vertices.
    pub fn from_slice(s: &[DVec3]) -> Self {
        let mut v = [DVec3::ZERO; 4];
        v[..s.len()].copy_from_slice(s);
        Poly { v, len: s.len() }
    }
    /// The used vertices.
    pub fn vertices(&self) -> &[DVec3] {
        &self.v[..self.len]
    }
}

/// The element mesh of a scene.
#[derive(Clone, Debug, Default)]
pub struct Mesh {
    /// Vertex positions, shared by the elements of one surface.
    pub positions: Vec<DVec3>,
    /// Element vertex indices, counter-clockwise; `[3] == NO_VERTEX` for a triangle.
    pub elements: Vec<[u32; 4]>,
    /// Element areas (exact polygon areas).
    pub area: Vec<f64>,
    /// Element area centroids.
    pub centroid: Vec<DVec3>,
    /// Element unit normals (front side).
    pub normal: Vec<DVec3>,
    /// Element -> surface.
    pub surface: Vec<SurfaceId>,
    /// Surface -> its elements (contiguous).
    pub surface_elements: Vec<Range<u32>>,
    /// Surface -> object.
    pub surface_object: Vec<ObjectId>,
    /// Surface -> material.
    pub surface_material: Vec<MaterialId>,
    /// Surface corner polygons (the unmeshed surfaces).
    pub surface_polys: Vec<Poly>,
    /// Surface -> how it was subdivided, for the gridded surfaces, which come first (empty for
    /// a mesh built by other means; shorter than the surfaces when regions were remeshed).
    pub surface_grid: Vec<Grid>,
    /// Materials (copied from the scene).
    pub materials: Vec<Material>,
    /// Objects (copied from the scene).
    pub objects: Vec<Object>,
    /// Surface -> the other side of a two-sided surface ([`Scene::twins`]), or [`NO_TWIN`];
    /// empty when no surface has a twin.
    pub surface_twin: Vec<u32>,
}

/// Marks a surface without a twin in [`Mesh::surface_twin`].
pub const NO_TWIN: u32 = u32::MAX;

/// Memory of one element in the mesh arrays, bytes: 16 (vertex indices) + 8 (area) + 24
/// (centroid) + 24 (normal) + 4 (surface) + about one 24-byte vertex.
pub const BYTES_PER_ELEMENT: u64 = 100;

/// Default limit of the mesh arrays' memory, bytes (4 GiB).
pub const MESH_LIMIT_BYTES: u64 = 4 << 30;

/// What meshing a scene with given parameters would make, computed without meshing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    /// Elements (exact: the grid counts of every surface).
    pub elements: usize,
    /// The longest element edge the parameters give (infinite for [`MeshParams::Coarse`]).
    pub max_edge: f64,
    /// Memory of the mesh arrays, bytes (`elements * BYTES_PER_ELEMENT`).
    pub bytes: u64,
}

/// Counts the elements and memory `params` give on `scene` in O(surfaces) time, before
/// anything is allocated (the size guard of [`Mesh::subdivide`], and of callers that also
/// know what the solve will cost per element). Errors: no faces, a non-positive max edge or
/// a zero element count.
pub fn estimate(scene: &Scene, params: MeshParams) -> Result<Estimate> {
    if scene.surfaces.is_empty() {
        return Err(Error::parse(&scene.source, 0, "the scene has no faces"));
    }
    let max_edge = match params {
        MeshParams::Coarse => f64::INFINITY,
        MeshParams::MaxEdge(l) => {
            if !(l > 0.0 && l.is_finite()) {
                return Err(Error::InvalidArgument(format!(
                    "max edge must be a positive length, got {l}"
                )));
            }
            l
        }
        MeshParams::Elements(n) => {
            if n == 0 {
                return Err(Error::InvalidArgument(
                    "element count must be at least 1".into(),
                ));
            }
            edge_for_count(scene, n)
        }
    };
    let elements = element_count(scene, max_edge);
    Ok(Estimate {
        elements,
        max_edge,
        bytes: (elements as u64).saturating_mul(BYTES_PER_ELEMENT),
    })
}

impl Mesh {
    /// Meshes a scene; refuses at once (before allocating) when the mesh would need more than
    /// [`MESH_LIMIT_BYTES`].
    pub fn subdivide(scene: &Scene, params: MeshParams) -> Result<Mesh> {
        Self::subdivide_with_limit(scene, params, MESH_LIMIT_BYTES)
    }

    /// [`Mesh::subdivide`] with another memory limit for the mesh arrays, bytes.
    pub fn subdivide_with_limit(scene: &Scene, params: MeshParams, limit: u64) -> Result<Mesh> {
        let est = estimate(scene, params)?;
        if est.bytes > limit || est.elements >= NO_VERTEX as usize {
            return Err(Error::TooLarge {
                what: format!("a mesh of {} elements", est.elements),
                needed_mib: est.bytes as f64 / (1u64 << 20) as f64,
                limit_mib: limit as f64 / (1u64 << 20) as f64,
                hint: format!(
                    "ask for fewer elements (--elements or a larger --max-edge than {:.3e})",
                    est.max_edge
                ),
            });
        }
        let max_edge = est.max_edge;
        let mut mesh = Mesh {
            materials: scene.materials.clone(),
            objects: scene.objects.clone(),
            ..Default::default()
        };
        // Regions the grids would serve badly are remeshed (never a two-sided surface: its two
        // sides must keep matching grids).
        let twinned: std::collections::HashSet<usize> = scene
            .twins
            .iter()
            .flat_map(|&(a, b)| [a.index(), b.index()])
            .collect();
        let mut kept = vec![true; scene.surfaces.len()];
        let mut gridded: Vec<(ObjectId, MaterialId, Vec<DVec3>)> = Vec::new();
        let mut free: Vec<(ObjectId, MaterialId, remesh::RegionMesh)> = Vec::new();
        for region in remesh::regions(scene) {
            if region.surfaces.iter().any(|s| twinned.contains(s))
                || !remesh::should_remesh(scene, &region, max_edge)
            {
                continue;
            }
            let Some(rm) = remesh::mesh_region(&region, remesh::RemeshParams::new(max_edge)) else {
                continue;
            };
            for &s in &region.surfaces {
                kept[s] = false;
            }
            let first = &scene.surfaces[region.surfaces[0]];
            match rm.corners.clone() {
                Some(c) => gridded.push((first.object, first.material, c)),
                None => free.push((first.object, first.material, rm)),
            }
        }
        let polys = scene
            .surfaces
            .iter()
            .enumerate()
            .filter(|(s, _)| kept[*s])
            .map(|(_, surf)| (surf.object, surf.material, &surf.vertices[..]))
            .chain(gridded.iter().map(|(o, m, v)| (*o, *m, &v[..])));
        for (object, material, v) in polys {
            let s = mesh.surface_elements.len();
            let start = mesh.elements.len() as u32;
            if v.len() == 4 {
                let (nu, nv) = quad_counts(v, max_edge);
                mesh.push_quad_grid(v, nu, nv, SurfaceId(s as u32));
            } else {
                let n = tri_count(v, max_edge);
                mesh.push_tri_grid(v, n, SurfaceId(s as u32));
            }
            mesh.surface_elements
                .push(start..mesh.elements.len() as u32);
            mesh.surface_object.push(object);
            mesh.surface_material.push(material);
            mesh.surface_polys.push(Poly::from_slice(v));
        }
        // Remeshed regions: one surface per element, vertices shared across the region.
        for (object, material, rm) in free {
            let base = mesh.positions.len() as u32;
            mesh.positions.extend_from_slice(&rm.points);
            for e in &rm.elements {
                let s = SurfaceId(mesh.surface_elements.len() as u32);
                let mut idx = [NO_VERTEX; 4];
                for (k, &v) in e.iter().enumerate().take(4) {
                    idx[k] = base + v;
                }
                let start = mesh.elements.len() as u32;
                mesh.push_element(idx, s);
                mesh.surface_elements.push(start..start + 1);
                mesh.surface_object.push(object);
                mesh.surface_material.push(material);
                let p: Vec<DVec3> = e.iter().map(|&v| rm.points[v as usize]).collect();
                mesh.surface_polys.push(Poly::from_slice(&p));
            }
        }
        // Kept scene surfaces come first, in order: scene index -> mesh index.
        let mut index = vec![u32::MAX; scene.surfaces.len()];
        let mut k = 0u32;
        for (s, keep) in kept.iter().enumerate() {
            if *keep {
                index[s] = k;
                k += 1;
            }
        }
        let twins: Vec<(SurfaceId, SurfaceId)> = scene
            .twins
            .iter()
            .map(|&(a, b)| {
                let at =
                    |s: SurfaceId| SurfaceId(index.get(s.index()).copied().unwrap_or(u32::MAX));
                (at(a), at(b))
            })
            .collect();
        mesh.set_twins(&twins)?;
        Ok(mesh)
    }

    /// Records two-sided pairs `(front, back)` in [`Mesh::surface_twin`]; the back's grid must
    /// be the front's with its corners reversed (as [`Scene::add_back_sides`] makes them), so
    /// that [`Mesh::twin_element`] can pair their elements.
    pub fn set_twins(&mut self, twins: &[(SurfaceId, SurfaceId)]) -> Result<()> {
        if twins.is_empty() {
            return Ok(());
        }
        let n = self.surface_elements.len();
        self.surface_twin = vec![NO_TWIN; n];
        for &(a, b) in twins {
            let ok = a != b
                && a.index() < n
                && b.index() < n
                && self.surface_twin[a.index()] == NO_TWIN
                && self.surface_twin[b.index()] == NO_TWIN
                && self.surface_elements[a.index()].len() == self.surface_elements[b.index()].len();
            if !ok {
                return Err(Error::InvalidArgument(format!(
                    "surfaces {} and {} cannot be the two sides of one surface",
                    a.0, b.0
                )));
            }
            self.surface_twin[a.index()] = b.0;
            self.surface_twin[b.index()] = a.0;
        }
        Ok(())
    }

    /// The other side of a two-sided surface.
    #[inline]
    pub fn twin(&self, s: SurfaceId) -> Option<SurfaceId> {
        match self.surface_twin.get(s.index()) {
            Some(&t) if t != NO_TWIN => Some(SurfaceId(t)),
            _ => None,
        }
    }

    /// The id element `e` has in the occlusion structure ([`Mesh::surface_triangles`]): its
    /// surface, or for a two-sided surface the smaller of the two sides' ids (the geometry is
    /// there once). Rays leaving `e` ignore this id, so they never hit the element's own
    /// surface nor its other side.
    #[inline]
    pub fn occluder(&self, e: ElementId) -> u32 {
        self.surface_occluder(self.surface[e.index()])
    }

    /// The id surface `s` has in the occlusion structure (see [`Mesh::occluder`]).
    #[inline]
    pub fn surface_occluder(&self, s: SurfaceId) -> u32 {
        match self.twin(s) {
            Some(t) => s.0.min(t.0),
            None => s.0,
        }
    }

    /// The element on the other side of a two-sided surface covering the same polygon as `e`:
    /// the back's grid is the front's transposed (corners reversed, the first kept).
    pub fn twin_element(&self, e: ElementId) -> Option<ElementId> {
        let s = self.surface[e.index()];
        let t = self.twin(s)?;
        let k = e.index() - self.surface_elements[s.index()].start as usize;
        let start = self.surface_elements[t.index()].start as usize;
        let k = match (
            self.surface_grid.get(s.index())?,
            self.surface_grid.get(t.index())?,
        ) {
            (&Grid::Quad { nu, nv, .. }, &Grid::Quad { nu: tu, nv: tv, .. })
                if tu == nv && tv == nu =>
            {
                // Cell (i, j) of one is cell (j, i) of the other.
                let (nu, nv) = (nu as usize, nv as usize);
                let (i, j) = (k % nu, k / nu);
                Grid::quad_cell(nv, j, i)
            }
            (&Grid::Tri { n, .. }, &Grid::Tri { n: tn, .. }) if tn == n => {
                // Row b of cells holds 2 (n - b) - 1 of them; cell (a, b) is cell (b, a).
                let n = n as usize;
                let (mut b, mut first) = (0, 0);
                while k >= first + 2 * (n - b) - 1 {
                    first += 2 * (n - b) - 1;
                    b += 1;
                }
                let r = k - first;
                Grid::tri_cell(n, b, r / 2, r % 2 == 1)
            }
            _ => return None,
        };
        Some(ElementId::from(start + k))
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        self.elements.len()
    }

    /// Whether the mesh has no elements.
    pub fn is_empty(&self) -> bool {
        self.elements.is_empty()
    }

    /// The polygon of an element.
    #[inline]
    pub fn polygon(&self, e: ElementId) -> Poly {
        let idx = self.elements[e.index()];
        let len = if idx[3] == NO_VERTEX { 3 } else { 4 };
        let mut v = [DVec3::ZERO; 4];
        for k in 0..len {
            v[k] = self.positions[idx[k] as usize];
        }
        Poly { v, len }
    }

    /// The material of an element.
    #[inline]
    pub fn material(&self, e: ElementId) -> &Material {
        let s = self.surface[e.index()];
        &self.materials[self.surface_material[s.index()].index()]
    }

    /// The object of an element.
    #[inline]
    pub fn object(&self, e: ElementId) -> ObjectId {
        self.surface_object[self.surface[e.index()].index()]
    }

    /// Reflectance of every element.
    pub fn rho(&self) -> Vec<DVec3> {
        (0..self.len())
            .map(|e| self.material(ElementId::from(e)).rho)
            .collect()
    }

    /// Emitted radiosity E = pi * L_e of every element.
    pub fn emission(&self) -> Vec<DVec3> {
        (0..self.len())
            .map(|e| self.material(ElementId::from(e)).emitted_radiosity())
            .collect()
    }

    /// Total area.
    pub fn total_area(&self) -> f64 {
        self.area.iter().sum()
    }

    /// The triangles of the mesh (quads split along their 0-2 diagonal) with the element each
    /// belongs to: the input of a closest-hit ray-query structure.
    pub fn triangles(&self) -> (Vec<[DVec3; 3]>, Vec<u32>) {
        let mut tris = Vec::with_capacity(self.len() * 2);
        let mut ids = Vec::with_capacity(self.len() * 2);
        for (e, idx) in self.elements.iter().enumerate() {
            let p = |k: usize| self.positions[idx[k] as usize];
            tris.push([p(0), p(1), p(2)]);
            ids.push(e as u32);
            if idx[3] != NO_VERTEX {
                tris.push([p(0), p(2), p(3)]);
                ids.push(e as u32);
            }
        }
        (tris, ids)
    }

    /// The triangles of the unmeshed surfaces with the surface each belongs to: the input of
    /// an occlusion structure (far fewer triangles than the elements have). A two-sided
    /// surface is there once, under the smaller id of its two sides ([`Mesh::occluder`]).
    pub fn surface_triangles(&self) -> (Vec<[DVec3; 3]>, Vec<u32>) {
        let mut tris = Vec::with_capacity(self.surface_polys.len() * 2);
        let mut ids = Vec::with_capacity(self.surface_polys.len() * 2);
        for (s, p) in self.surface_polys.iter().enumerate() {
            if self
                .twin(SurfaceId(s as u32))
                .is_some_and(|t| t.index() < s)
            {
                continue;
            }
            tris.push([p.v[0], p.v[1], p.v[2]]);
            ids.push(s as u32);
            if p.len == 4 {
                tris.push([p.v[0], p.v[2], p.v[3]]);
                ids.push(s as u32);
            }
        }
        (tris, ids)
    }

    /// Elements grouped by object, in object order.
    pub fn elements_by_object(&self) -> Vec<Vec<ElementId>> {
        let mut groups = vec![Vec::new(); self.objects.len()];
        for e in 0..self.len() {
            let o = self.object(ElementId::from(e));
            groups[o.index()].push(ElementId::from(e));
        }
        groups
    }

    fn push_element(&mut self, idx: [u32; 4], surface: SurfaceId) {
        let len = if idx[3] == NO_VERTEX { 3 } else { 4 };
        let mut v = [DVec3::ZERO; 4];
        for k in 0..len {
            v[k] = self.positions[idx[k] as usize];
        }
        let poly = &v[..len];
        self.elements.push(idx);
        self.area.push(geometry::area(poly));
        self.centroid.push(geometry::centroid(poly));
        self.normal.push(geometry::normal(poly));
        self.surface.push(surface);
    }

    fn push_quad_grid(&mut self, c: &[DVec3], nu: usize, nv: usize, surface: SurfaceId) {
        let base = self.positions.len() as u32;
        for j in 0..=nv {
            let v = j as f64 / nv as f64;
            for i in 0..=nu {
                let u = i as f64 / nu as f64;
                let p = (1.0 - u) * (1.0 - v) * c[0]
                    + u * (1.0 - v) * c[1]
                    + u * v * c[2]
                    + (1.0 - u) * v * c[3];
                self.positions.push(p);
            }
        }
        let grid = Grid::Quad {
            base,
            nu: nu as u32,
            nv: nv as u32,
        };
        for idx in grid.element_vertices() {
            self.push_element(idx, surface);
        }
        self.surface_grid.push(grid);
    }

    fn push_tri_grid(&mut self, c: &[DVec3], n: usize, surface: SurfaceId) {
        let base = self.positions.len() as u32;
        // Vertex (a, b), a + b <= n, at c0 + a/n (c1 - c0) + b/n (c2 - c0), row by row.
        for b in 0..=n {
            for a in 0..=(n - b) {
                let p = c[0]
                    + (a as f64 / n as f64) * (c[1] - c[0])
                    + (b as f64 / n as f64) * (c[2] - c[0]);
                self.positions.push(p);
            }
        }
        let grid = Grid::Tri { base, n: n as u32 };
        for idx in grid.element_vertices() {
            self.push_element(idx, surface);
        }
        self.surface_grid.push(grid);
    }
}

fn divisions(len: f64, max_edge: f64) -> usize {
    if max_edge.is_infinite() {
        1
    } else {
        ((len / max_edge) * (1.0 - 1e-12)).ceil().max(1.0) as usize
    }
}

fn quad_counts(c: &[DVec3], max_edge: f64) -> (usize, usize) {
    let lu = c[0].distance(c[1]).max(c[3].distance(c[2]));
    let lv = c[1].distance(c[2]).max(c[0].distance(c[3]));
    (divisions(lu, max_edge), divisions(lv, max_edge))
}

fn tri_count(c: &[DVec3], max_edge: f64) -> usize {
    divisions(geometry::longest_edge(c), max_edge)
}

/// Number of elements a scene gets at a given maximum edge length, counting remeshed regions
/// by [`remesh::estimate`].
pub fn element_count(scene: &Scene, max_edge: f64) -> usize {
    let regions = remesh::regions(scene);
    count_with_regions(scene, &regions, max_edge)
}

fn count_with_regions(scene: &Scene, regions: &[remesh::Region], max_edge: f64) -> usize {
    regions
        .iter()
        .map(|r| {
            if remesh::should_remesh(scene, r, max_edge) {
                remesh::estimate(r, max_edge).round() as usize
            } else {
                element_count_of(r.surfaces.iter().map(|&s| &scene.surfaces[s]), max_edge)
            }
        })
        .fold(0, usize::saturating_add)
}

/// Number of elements the grids give these surfaces at a given maximum edge length.
pub fn element_count_of<'a>(
    surfaces: impl Iterator<Item = &'a crate::scene::Surface>,
    max_edge: f64,
) -> usize {
    surfaces
        .map(|s| {
            if s.vertices.len() == 4 {
                let (nu, nv) = quad_counts(&s.vertices, max_edge);
                nu.saturating_mul(nv)
            } else {
                let n = tri_count(&s.vertices, max_edge);
                n.saturating_mul(n)
            }
        })
        .fold(0, usize::saturating_add)
}

/// The maximum edge length whose element count comes closest to `target`.
fn edge_for_count(scene: &Scene, target: usize) -> f64 {
    let longest = scene
        .surfaces
        .iter()
        .map(|s| geometry::longest_edge(&s.vertices))
        .fold(0.0, f64::max);
    let regions = remesh::regions(scene);
    let element_count = |l: f64| count_with_regions(scene, &regions, l);
    if element_count(longest) >= target {
        return longest;
    }
    // count(L) is non-increasing in L: bisect on log L for the smallest L with count <= target.
    let (mut lo, mut hi) = (longest * 1e-6, longest);
    for _ in 0..60 {
        let mid = (lo * hi).sqrt();
        if element_count(mid) > target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let (clo, chi) = (element_count(lo), element_count(hi));
    if clo.abs_diff(target) < chi.abs_diff(target) {
        lo
    } else {
        hi
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing;

    #[test]
    fn areas_are_kept_exactly() {
        let scene = testing::cornell_box();
        for params in [
            MeshParams::Coarse,
            MeshParams::MaxEdge(50.0),
            MeshParams::Elements(3000),
        ] {
            let mesh = Mesh::subdivide(&scene, params).unwrap();
            let rel = (mesh.total_area() - scene.total_area()).abs() / scene.total_area();
            assert!(rel < 1e-12, "{params:?}: {rel}");
            for (s, range) in mesh.surface_elements.iter().enumerate() {
                let sum: f64 = range.clone().map(|e| mesh.area[e as usize]).sum();
                let want = scene.surfaces[s].area();
                assert!((sum - want).abs() <= 1e-9 * want);
                for e in range.clone() {
                    let n = mesh.normal[e as usize];
                    assert!(n.dot(scene.surfaces[s].normal()) > 1.0 - 1e-9);
                }
            }
        }
    }

    #[test]
    fn max_edge_is_respected() {
        let scene = testing::cornell_box();
        let mesh = Mesh::subdivide(&scene, MeshParams::MaxEdge(40.0)).unwrap();
        for e in 0..mesh.len() {
            let p = mesh.polygon(ElementId::from(e));
            assert!(geometry::longest_edge(p.vertices()) <= 40.0 * (1.0 + 1e-9));
        }
    }

    #[test]
    fn element_target_is_approached() {
        let scene = testing::cornell_box();
        for n in [500, 2000, 10_000] {
            let mesh = Mesh::subdivide(&scene, MeshParams::Elements(n)).unwrap();
            let rel = (mesh.len() as f64 - n as f64).abs() / n as f64;
            assert!(rel < 0.15, "asked {n}, got {}", mesh.len());
        }
    }

    #[test]
    fn triangle_grid_shares_vertices_and_tiles() {
        let mut scene = Scene::default();
        scene.materials.push(Material::default_grey());
        scene.objects.push(Object { name: "t".into() });
        scene.add_polygon(
            &[
                DVec3::ZERO,
                DVec3::new(4.0, 0.0, 0.0),
                DVec3::new(0.0, 3.0, 0.0),
            ],
            ObjectId(0),
            MaterialId(0),
            1,
        );
        let mesh = Mesh::subdivide(&scene, MeshParams::MaxEdge(1.0)).unwrap();
        assert_eq!(mesh.len(), 25);
        assert_eq!(mesh.positions.len(), 21);
        assert!((mesh.total_area() - 6.0).abs() < 1e-12);
        assert!(mesh.normal.iter().all(|n| (*n - DVec3::Z).length() < 1e-12));
    }

    #[test]
    fn grids_describe_the_elements() {
        let scene = testing::cornell_box();
        let mesh = Mesh::subdivide(&scene, MeshParams::Elements(2000)).unwrap();
        assert_eq!(mesh.surface_grid.len(), mesh.surface_elements.len());
        let mut tris = 0;
        for (s, grid) in mesh.surface_grid.iter().enumerate() {
            let range = mesh.surface_elements[s].clone();
            assert_eq!(grid.elements(), range.len());
            let expected = grid.element_vertices();
            assert_eq!(
                &mesh.elements[range.start as usize..range.end as usize],
                &expected[..]
            );
            // The grid's corners are the surface's corners, exactly.
            let (corners, len) = grid.corners();
            assert_eq!(len, mesh.surface_polys[s].len);
            for k in 0..len {
                assert_eq!(
                    mesh.positions[corners[k] as usize],
                    mesh.surface_polys[s].v[k]
                );
            }
            // Every cell names its element; the first vertex of each is the cell's corner.
            let c = &mesh.surface_polys[s].v;
            let mut k = 0;
            match *grid {
                Grid::Quad { nu, nv, .. } => {
                    for j in 0..nv as usize {
                        for i in 0..nu as usize {
                            assert_eq!(Grid::quad_cell(nu as usize, i, j), k);
                            k += 1;
                        }
                    }
                }
                Grid::Tri { n, .. } => {
                    tris += 1;
                    let n = n as usize;
                    for b in 0..n {
                        for a in 0..n - b {
                            assert_eq!(Grid::tri_cell(n, a, b, false), k);
                            let e = range.start as usize + k;
                            let p = mesh.positions[mesh.elements[e][0] as usize];
                            let want = c[0]
                                + (a as f64 / n as f64) * (c[1] - c[0])
                                + (b as f64 / n as f64) * (c[2] - c[0]);
                            assert!(p.distance(want) < 1e-9, "{p} vs {want}");
                            k += 1;
                            if a + b + 1 < n {
                                assert_eq!(Grid::tri_cell(n, a, b, true), k);
                                k += 1;
                            }
                        }
                    }
                }
            }
            assert_eq!(k, range.len());
        }
        assert!(tris > 0, "the Cornell red wall is two triangles");
    }

    #[test]
    fn size_guard_counts_exactly_and_refuses_before_meshing() {
        let scene = testing::cornell_box();
        for params in [MeshParams::MaxEdge(50.0), MeshParams::Elements(3000)] {
            let est = estimate(&scene, params).unwrap();
            let mesh = Mesh::subdivide(&scene, params).unwrap();
            assert_eq!(est.elements, mesh.len());
            assert_eq!(est.bytes, mesh.len() as u64 * BYTES_PER_ELEMENT);
        }
        for params in [MeshParams::Elements(100_000_000), MeshParams::MaxEdge(1e-9)] {
            match Mesh::subdivide(&scene, params) {
                Err(Error::TooLarge { what, .. }) => assert!(what.contains("elements"), "{what}"),
                other => panic!("{params:?}: expected TooLarge, got {other:?}"),
            }
        }
        // A lower limit refuses a mesh the default allows.
        let est = estimate(&scene, MeshParams::Elements(3000)).unwrap();
        assert!(
            Mesh::subdivide_with_limit(&scene, MeshParams::Elements(3000), est.bytes - 1).is_err()
        );
    }

    #[test]
    fn remeshed_regions_before_a_two_sided_surface_keep_its_twin() {
        let mut scene = Scene::default();
        scene.materials.push(Material::default_grey());
        scene.objects.push(Object { name: "t".into() });
        // A 64-gon disk first (read as a fan of slivers: remeshed, its surfaces replaced),
        // then a two-sided square: the pair must survive the renumbering.
        let disk: Vec<DVec3> = (0..64)
            .map(|k| {
                let a = k as f64 * std::f64::consts::TAU / 64.0;
                DVec3::new(a.cos(), a.sin(), 0.0)
            })
            .collect();
        let fan = scene.add_polygon(&disk, ObjectId(0), MaterialId(0), 1);
        assert!(fan > 2);
        let p = |x: f64, y: f64| DVec3::new(x, y, 1.0);
        let sq = scene.surfaces.len();
        scene.add_polygon(
            &[p(0., 0.), p(1., 0.), p(1., 1.), p(0., 1.)],
            ObjectId(0),
            MaterialId(0),
            2,
        );
        assert_eq!(scene.add_back_sides(sq..sq + 1), 1);
        let mesh = Mesh::subdivide(&scene, MeshParams::MaxEdge(0.25)).unwrap();
        assert!(
            mesh.surface_elements.len() != scene.surfaces.len(),
            "the disk was remeshed"
        );
        let twins: Vec<usize> = (0..mesh.surface_elements.len())
            .filter(|&s| mesh.twin(SurfaceId(s as u32)).is_some())
            .collect();
        assert_eq!(twins.len(), 2);
        for e in 0..mesh.len() {
            let e = ElementId::from(e);
            if let Some(t) = mesh.twin_element(e) {
                assert!(mesh.centroid[e.index()].distance(mesh.centroid[t.index()]) < 1e-12);
                assert!((mesh.normal[e.index()] + mesh.normal[t.index()]).length() < 1e-12);
            }
        }
    }

    #[test]
    fn twin_elements_cover_the_same_polygons() {
        let mut scene = Scene::default();
        scene.materials.push(Material::default_grey());
        scene.objects.push(Object { name: "t".into() });
        let p = |x: f64, y: f64| DVec3::new(x, y, 0.0);
        // A 3 x 1 rectangle (nu != nv) and a triangle.
        scene.add_polygon(
            &[p(0., 0.), p(3., 0.), p(3., 1.), p(0., 1.)],
            ObjectId(0),
            MaterialId(0),
            1,
        );
        scene.add_polygon(
            &[p(0., 2.), p(2., 2.), p(0.5, 4.)],
            ObjectId(0),
            MaterialId(0),
            2,
        );
        assert_eq!(scene.make_two_sided(), 2);
        let mesh = Mesh::subdivide(&scene, MeshParams::MaxEdge(0.3)).unwrap();
        assert_eq!(mesh.surface_elements.len(), 4);
        let mut paired = 0;
        for e in 0..mesh.len() {
            let e = ElementId::from(e);
            let t = mesh.twin_element(e).unwrap();
            assert_ne!(mesh.surface[e.index()], mesh.surface[t.index()]);
            assert_eq!(mesh.twin_element(t), Some(e));
            assert!(mesh.centroid[e.index()].distance(mesh.centroid[t.index()]) < 1e-12);
            assert!((mesh.area[e.index()] - mesh.area[t.index()]).abs() < 1e-12);
            assert!((mesh.normal[e.index()] + mesh.normal[t.index()]).length() < 1e-12);
            assert_eq!(mesh.occluder(e), mesh.occluder(t));
            paired += 1;
        }
        assert_eq!(paired, mesh.len());
        // The geometry is in the occlusion triangles once: 2 for the rectangle, 1 triangle.
        let (tris, ids) = mesh.surface_triangles();
        assert_eq!(tris.len(), 3);
        assert!(ids.iter().all(|&i| i < 2));
    }

    #[test]
    fn empty_scene_is_an_error() {
        let scene = Scene::default();
        assert!(Mesh::subdivide(&scene, MeshParams::Coarse).is_err());
    }
}
