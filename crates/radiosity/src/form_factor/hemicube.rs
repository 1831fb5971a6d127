//! Hemicube form factors (Cohen & Greenberg, "The hemi-cube: a radiosity solution for complex
//! environments", SIGGRAPH 1985).
//!
//! # Method
//!
//! For sender element i a half cube is set on its centroid, aligned with its normal: a top face
//! of `res x res` pixels and four half-height side faces of `res x res/2` pixels (the cube has
//! half-width 1; the top face is the plane z = 1, `x, y` in [-1, 1]). Every pixel carries its
//! *delta form factor*, the form factor from the centroid to the pixel evaluated at the pixel
//! centre: top `dA / (pi (x^2 + y^2 + 1)^2)`, side `z dA / (pi (y^2 + z^2 + 1)^2)`, with
//! `dA = (2 / res)^2`. Every other element is projected onto the five faces and rasterised with a
//! depth buffer that holds, per pixel, the nearest element id (an item buffer); `F_ij` is the sum
//! of the deltas of the pixels that j wins.
//!
//! The midpoint deltas do not sum to exactly 1: the raw sum is `1 + 2.1e-3` at res 16,
//! `1 + 1.3e-4` at 64 and `1 + 8.3e-6` at 256 (second order, `~0.54 / res^2`; see
//! [`Hemicube::raw_delta_sum`]). They are scaled by the inverse of the raw sum, so a hemicube
//! that sees only closed geometry gives a row that sums to 1 up to f32 rounding.
//!
//! Conventions: faces are one-sided for reflection but block from both sides. Elements whose
//! front does not face the centroid of i (the centroid is on or behind their plane) are still
//! rasterised, but the pixels they win are *blocked*: they count for no element. Elements in
//! the plane of i (its own surface, coplanar neighbours) subtend no solid angle and are skipped.
//!
//! # Rasteriser
//!
//! A CPU rasteriser of our own, not a GPU: the library must run where there is no GPU, the
//! coverage rule must be exact and documented, and each worker thread keeps its own buffer
//! (one `u64` per pixel: depth bits above, element id below, so a single integer `max` is
//! the depth test).
//!
//! Coverage rule: a pixel belongs to a polygon iff its centre is inside the polygon whose
//! projected vertices are snapped to the nearest 1/65536 pixel; a centre exactly on an edge belongs to
//! the polygon on the edge's right (+x) side, or below it (+y) for a horizontal edge (the
//! half-open rule of a scanline walk `y0 <= yc < y1`, `xl <= xc < xr`), so two polygons
//! that share an edge never both win a pixel and leave no gap. The test is exact: integer
//! edge functions (`i64`) on the snapped coordinates, stepped across the polygon's bounding
//! box of pixel centres. A corner that snapping leaves bent the wrong way (or doubled) is
//! dropped first, so a nearly straight corner cannot cut a wedge out of the polygon. Depth is
//! the plane depth `1/d` at the pixel centre (linear in the pixel indices, computed in `f64`,
//! stored as `f32`), not an interpolated z.
//!
//! Polygons are clipped in 3-D against each face's frustum planes (`|x| <= d`, `|y| <= d`,
//! and `y >= 0` on a side face, with `d` the depth along the face axis) plus a near plane
//! before the perspective divide, so polygons that cross the base plane or pass beside the
//! eye project correctly. Rows are independent, so [`FormFactorMethod::matrix`] runs them in
//! parallel (rayon); one hemicube allocates nothing (pixel buffer, vertex codes and surface
//! slots are thread local and reused).
//!
//! # Surfaces drawn whole ([`Raster::Surfaces`], the default on fine meshes)
//!
//! The mesher cuts every surface into a regular grid ([`crate::mesh::Grid`]), so there is no
//! need to draw its elements one by one: the surface is drawn as one polygon (clipped as
//! above), its pixels keep a surface slot instead of an element id, and when the row is read
//! each such pixel is given the element its centre ray meets. A quad's grid lines of constant
//! `u` are straight (the quad is planar), and the ray `r` meets line `u` when
//! `r . (A(u) x D(u)) = 0` with `A(u)`, `D(u)` the line's ends on two opposite edges: a
//! quadratic in `u` whose coefficients are linear in `r`, hence in the pixel column. Along a
//! run of pixels of one row the cell is walked: the pixel is in cell `i` when lines `i` and
//! `i + 1` lie on its two sides (signs of that quadratic, stepped by constant differences per
//! pixel), so a pixel costs a few additions unless it crosses a grid line; the run's first
//! pixel takes the root in closed form ([`strip`]). Triangle grids take the barycentric
//! coordinates of the hit (one division per pixel). Ties on a grid line are decided by the
//! sign test instead of the snapped-vertex rule, so rows differ from the element-by-element
//! ones only in pixels whose centres lie within rounding of an element edge (Cornell box,
//! 10k elements, res 128, 1,000 rows: 101 of 10 M entries differ, row L1 difference mean
//! 1.8e-6, worst 2.7e-4; `hemicube_rows ... --compare`). A surface is drawn whole only when
//! its elements are exactly those of its grid, vertex for vertex, and it is planar and
//! convex; the elements of any other surface are drawn one by one as below. Back-facing
//! surfaces need no lookup: their pixels are blocked. The back of a two-sided surface is not
//! drawn at all: its twin covers the same pixels facing the sender.
//!
//! # Elements one by one ([`Raster::Elements`])
//!
//! Every mesh vertex is transformed into the hemicube's frame once per hemicube (vertices
//! are shared by about four elements), classified by the face frusta that hold it, and
//! snapped on the first of them. An element whose vertices all lie in one face's closed
//! frustum (most of them) is rasterised on that face from those snapped vertices, with no
//! clipping (on any other face it could only reach the shared border line, which holds no
//! pixel centre). The others are clipped as above.
//!
//! # Culling
//!
//! Surfaces drawn whole are culled whole, from the codes of their corners: behind the base
//! plane of i (no corner above it), in its plane (its own surface and coplanar neighbours),
//! or outside every face frustum. For elements drawn one by one:
//! [`Culling::None`] (default): every element is tested, from the codes of its vertices
//! (behind the base plane: no vertex above it; in the plane of i: skipped). [`Culling::Bvh`]
//! walks a bounding-volume hierarchy over the element bounds (our own binary tree, median
//! split, leaves of up to 4 elements): for every node the 13 half-spaces that bound the five
//! face frusta are tested against its box; a node is skipped when it is entirely behind the
//! base plane of i or outside all five frusta. Since the vertex pass made the per-element
//! test cheap, the walk costs more than it saves on the Cornell box (10k elements, res 128:
//! 12.2 vs 10.8 M instructions per row, callgrind), hence the default. There is no occlusion
//! (hierarchical z) culling. Measurements are in `bench/HEMICUBE.md`.
//!
//! # Parameters
//!
//! [`HemicubeParams`]: `res` (even, 2..=4096, default 128), `jitter` (default `None`: every
//! hemicube has the same orientation about the normal; `Some(seed)` rotates the hemicube of
//! each element by a pseudo-random angle, see below), `culling` (default [`Culling::None`];
//! [`Culling::Bvh`] walks the tree), `raster` (default [`Raster::Auto`]: surfaces whole from
//! [`AUTO_ELEMENTS_PER_PIXEL`] `res^2` elements on, about 2,000 at res 128).
//!
//! # Cost
//!
//! Surfaces drawn whole, per row: a few dozen polygons clipped and filled (their bounding
//! boxes of pixel centres), and `3 res^2` pixel reads, with a few additions per pixel a
//! surface won to find its element: about 90 instructions per hemicube pixel whatever the
//! mesh. Elements one by one: about 60 per pixel plus ~750 per element. Polygons whose box is
//! at least 8 pixels wide are filled span by span (the exact ends of each row's run from the
//! edge functions), narrower ones pixel by pixel. Cornell box, M instructions per row
//! (callgrind as below, `hemicube_rows N RES STRIDE none surfaces|elements`):
//!
//! | elements | res | surfaces whole | one by one |
//! |---|---|---|---|
//! | 1,000 | 64 | 1.29 | 1.68 |
//! | 1,000 | 128 | 4.34 | 3.46 |
//! | 2,000 | 128 | 4.41 | 4.60 |
//! | 10,000 | 128 | 4.64 | 10.37 |
//! | 6,000 | 256 | 16.2 | 15.1 |
//! | 10,000 | 256 | 16.0 | 18.4 |
//!
//! hence [`Raster::Auto`] switches at [`AUTO_ELEMENTS_PER_PIXEL`] `res^2` elements. At 10k
//! elements, res 128: 35 polygons and 64k pixels tested per row, 0.34 vs 0.73 ms per row on
//! one core (`hemicube_rows 10000 128 10 none surfaces|elements`).
//!
//! Elements one by one, per row: one pass over the mesh vertices (transform, classify, snap), a few dozen
//! operations per element to cull it or gather its snapped vertices, a small setup per
//! polygon (bounding box, orientation, edge functions), a few integer operations per pixel
//! centre of its bounding box (each gets a masked depth write, no branch), and `3 res^2`
//! pixel reads to gather the row and clear the buffer. Cornell box, 10k elements, res 128:
//! about 10.5 M instructions per row (callgrind, one thread, `hemicube_rows 10000 128 100
//! none` minus the one-row run, over 99 rows; 10.8 M before the fixed four-slot setup of
//! branch hemi3, 19.4-20.4 M with the f64 scanline rasteriser and per-element transforms;
//! 0.75 vs 1.86 ms per row on one core), 19% of the polygons have no pixel centre in their
//! box and most of the others a box of 2 x 2 to 4 x 4. A column ([`FormFactorMethod::column`]) is the row scaled by
//! stored inverse areas. Memory: `3 res^2 x 8` bytes per worker thread (384 KiB at res 128)
//! plus 10 bytes per mesh vertex and ~180 bytes per surface drawn whole, and the mesh copy.
//!
//! # Errors (limits), measured
//!
//! - *Aliasing*: an element covers whole pixels, so a small or distant element gets a factor
//!   that is a multiple of the pixel deltas (even 0). Object-to-object factors converge with
//!   res (table below); single element-to-element factors of small elements do not converge
//!   until the element spans many pixels.
//! - *Proximity*: everything is seen from the centroid only, so a receiver close to the sender
//!   (closer than the sender's size) gets the point factor at the centroid, which can differ
//!   wildly from the area-averaged one. Mesh the sender finer near contact edges.
//! - *Visibility sampled at the centre*: occlusion is exact for the centroid and wrong for the
//!   rest of the element (a partly shadowed element is all lit or all dark).
//! - f32 depth: surfaces closer than ~1e-7 of their distance may z-fight.
//!
//! Relative error of object-to-object factors `F_12 = sum_i A_i sum_{j in 2} F_ij / A_1`
//! against closed forms, 20 x 20 sender elements (measured with `cargo test --release -p
//! radiosity --test hemicube -- --ignored convergence_table --nocapture`):
//!
//! | res | parallel | perpendicular | discs | occluded | parallel jitter | perp. jitter |
//! |-----|----------|---------------|-------|----------|-----------------|--------------|
//! | 8 | -1.815% | -1.636% | +0.135% | -3.226% | -1.065% | +0.457% |
//! | 16 | -0.163% | +0.041% | -0.056% | +0.143% | -0.273% | +0.003% |
//! | 32 | -0.467% | +0.117% | -0.004% | -1.009% | -0.039% | +0.016% |
//! | 64 | +0.024% | -0.006% | -0.002% | -0.041% | +0.031% | -0.021% |
//! | 128 | +0.149% | -0.037% | +0.011% | +0.296% | +0.040% | -0.005% |
//! | 256 | +0.037% | -0.009% | +0.007% | +0.065% | +0.037% | -0.009% |
//! | 512 | +0.009% | -0.002% | +0.009% | -0.017% | +0.037% | -0.008% |
//! | 1024 | +0.038% | -0.010% | +0.009% | +0.042% | +0.037% | -0.011% |
//!
//! (Release profile, with the snapped integer rasteriser, the same to the last digit with
//! surfaces drawn whole and with elements one by one; plates 20 x 20 sender elements, discs
//! equal-area 24-gons. Beyond res ~256 the rest is the midpoint rule over the sender,
//! ~0.01-0.04%, not the pixels. Jitter smooths the low-res zig-zag of the parallel case,
//! 8 -> 32: -1.8/-0.16/-0.47% become -1.1/-0.27/-0.04%. Against the earlier f64 scanline
//! rasteriser only res <= 32 and the perpendicular case moved, where pixel centres lie exactly
//! on projected edges of this axis-aligned geometry and the tie is now decided exactly.)
//!
//! # Remedy
//!
//! `jitter: Some(seed)` rotates each element's hemicube about its normal by an angle drawn
//! from a hash of the seed and the element index: the pixel grid no longer lines up with the
//! same scene edges from every element, so the aliasing error of the object-level sums
//! averages out instead of adding up (it turns a bias into noise).

use crate::error::{Error, Result};
use crate::form_factor::FormFactorMethod;
use crate::ids::ElementId;
use crate::mesh::{Grid, Mesh};
use glam::DVec3;
use std::cell::RefCell;
use std::f64::consts::PI;

/// How the hemicube skips elements that cannot be seen.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Culling {
    /// Test every element (base plane and frusta per element, from the per-vertex codes of
    /// one pass over the mesh vertices). The default: measured faster than [`Culling::Bvh`]
    /// on the Cornell box (see the module header).
    #[default]
    None,
    /// Walk a bounding-volume hierarchy, skipping whole subtrees behind the base plane or
    /// outside all five face frusta.
    Bvh,
}

/// What the rasteriser draws.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Raster {
    /// [`Raster::Surfaces`] when the mesh has at least [`AUTO_ELEMENTS_PER_PIXEL`] `res^2`
    /// elements, else [`Raster::Elements`]: the first costs about the same per row whatever
    /// the mesh (it works per pixel), the second grows with the element count (module header,
    /// "Cost"). The default.
    #[default]
    Auto,
    /// Every surface meshed as a grid ([`crate::mesh::Grid`]) is drawn as one polygon, and the
    /// pixels it wins are mapped to its elements at the end, from where the pixel's centre
    /// ray meets the surface (module header, "Surfaces"). Elements of other surfaces are
    /// drawn one by one. 2.2x fewer instructions per row on the Cornell box at 10k elements,
    /// res 128 (4.6 vs 10.4 M).
    Surfaces,
    /// Every element is drawn as its own polygon (with [`Culling`]).
    Elements,
}

/// [`Raster::Auto`] draws surfaces whole from this many elements per top-face pixel on: where
/// the two ways cost the same instructions per row on the Cornell box (module header, "Cost").
pub const AUTO_ELEMENTS_PER_PIXEL: f64 = 0.12;

/// Parameters of the hemicube.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct HemicubeParams {
    /// Pixels across the top face (even, 2..=4096). Side faces are `res x res/2`.
    pub res: usize,
    /// `Some(seed)`: rotate each element's hemicube about its normal by a pseudo-random angle
    /// (a remedy for aliasing). `None`: fixed orientation.
    pub jitter: Option<u64>,
    /// Culling strategy of the elements drawn one by one.
    pub culling: Culling,
    /// Surfaces whole, or every element on its own.
    pub raster: Raster,
}

impl Default for HemicubeParams {
    fn default() -> Self {
        HemicubeParams {
            res: 128,
            jitter: None,
            culling: Culling::None,
            raster: Raster::Auto,
        }
    }
}

/// Counters of one hemicube (for measuring culling).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RowStats {
    /// Tree nodes whose box was tested.
    pub nodes_visited: u64,
    /// Tree nodes skipped with their whole subtree.
    pub nodes_culled: u64,
    /// Elements whose vertices were transformed and tested.
    pub elements_tested: u64,
    /// Elements skipped because they lie on or behind the base plane (or in it).
    pub culled_behind: u64,
    /// Elements skipped because they touch no face frustum.
    pub culled_frustum: u64,
    /// (element or surface, face) pairs clipped and rasterised.
    pub polygons_rasterised: u64,
    /// Pixel depth tests: the pixels in the bounding boxes of the rasterised polygons (each
    /// gets a depth test, masked to nothing outside the polygon).
    pub pixels_tested: u64,
}

impl std::ops::AddAssign for RowStats {
    fn add_assign(&mut self, o: Self) {
        self.nodes_visited += o.nodes_visited;
        self.nodes_culled += o.nodes_culled;
        self.elements_tested += o.elements_tested;
        self.culled_behind += o.culled_behind;
        self.culled_frustum += o.culled_frustum;
        self.polygons_rasterised += o.polygons_rasterised;
        self.pixels_tested += o.pixels_tested;
    }
}

/// One element as the rasteriser stores it (in tree order).
#[derive(Clone, Copy, Debug)]
struct Elem {
    /// Indices into the hemicube's vertex array (the mesh's shared vertices).
    vi: [u32; 4],
    len: u32,
    id: u32,
    normal: DVec3,
    /// `normal . v[0]`.
    offset: f64,
}

impl Elem {
    fn vertices<'a>(&'a self, pos: &'a [DVec3]) -> impl Iterator<Item = DVec3> + 'a {
        self.vi[..self.len as usize]
            .iter()
            .map(move |&k| pos[k as usize])
    }
}

/// A surface drawn whole ([`Raster::Surfaces`]): its grid and the corners and plane of the
/// polygon the grid covers.
#[derive(Clone, Copy, Debug)]
struct SurfaceRec {
    /// The surface's first element and element count.
    first: u32,
    count: u32,
    grid: Grid,
    normal: DVec3,
    /// `normal . corner`.
    offset: f64,
}

impl SurfaceRec {
    /// Surface `s` of the mesh when it can be drawn whole: its elements are exactly those of
    /// its [`Grid`] (vertex for vertex), it is planar (to `plane_eps`), convex, and its
    /// elements face its way. `None` otherwise (its elements are then drawn one by one).
    fn new(mesh: &Mesh, s: usize, plane_eps: f64) -> Option<SurfaceRec> {
        let grid = *mesh.surface_grid.get(s)?;
        let range = mesh.surface_elements.get(s)?.clone();
        let (first, count) = (range.start, range.end.checked_sub(range.start)?);
        let (corners, len) = grid.corners();
        let nv = mesh.positions.len();
        if count == 0
            || count as usize != grid.elements()
            || range.end as usize > mesh.len()
            || corners[..len].iter().any(|&c| c as usize >= nv)
        {
            return None;
        }
        let expected = grid.element_vertices();
        if mesh.elements[first as usize..range.end as usize] != expected[..] {
            return None;
        }
        let p: Vec<DVec3> = corners[..len]
            .iter()
            .map(|&c| mesh.positions[c as usize])
            .collect();
        let normal = crate::geometry::normal(&p);
        if normal.length_squared() <= 0.5 || !normal.is_finite() {
            return None;
        }
        let offset = normal.dot(p[0]);
        if p.iter()
            .any(|q| (normal.dot(*q) - offset).abs() > plane_eps)
        {
            return None;
        }
        for k in 0..len {
            let (a, b, c) = (p[(k + len - 1) % len], p[k], p[(k + 1) % len]);
            if normal.dot((b - a).cross(c - b)) <= 0.0 {
                return None;
            }
        }
        if mesh.normal[range.start as usize..range.end as usize]
            .iter()
            .any(|n| n.dot(normal) < 1.0 - 1e-9)
        {
            return None;
        }
        Some(SurfaceRec {
            first,
            count,
            grid,
            normal,
            offset,
        })
    }
}

/// A front-facing surface drawn whole in the current hemicube: how a pixel's centre ray `r`
/// (local coordinates, from the centroid) finds its element.
///
/// Quad `L0 L1 L2 L3` (local corners): the grid line `u` runs from `A(u) = L0 + u (L1 - L0)`
/// to `D(u) = L3 + u (L2 - L3)`, and the ray meets the surface on it when
/// `r . (A(u) x D(u)) = 0`, a quadratic `alpha + beta u + gamma u^2` whose coefficients are
/// `r` dotted with `k[0..3]` (`gamma = 0` for a parallelogram); `v` likewise with `k[3..6]`.
/// Triangle `L0 L1 L2`, `e1 = L1 - L0`, `e2 = L2 - L0`: the barycentric coordinates of the
/// hit are `a = -(r . L0 x e2) / (r . e1 x e2)` and `b = (r . L0 x e1) / (r . e1 x e2)`.
///
/// Along a run of pixels of one row that the surface won, a quad's cells are walked: the
/// coefficients step linearly with the column, and the pixel is in cell `i` when the grid
/// lines `i / nu` and `(i + 1) / nu` lie on its two sides (the sign of the quadratic at those
/// `u`, `sigma` the sign it takes past the ray's own line); the cell moves only where the run
/// crosses a grid line. [`strip`] (a square root) gives the first pixel's cell.
#[derive(Clone, Copy, Debug)]
struct Slot {
    first: u32,
    grid: Grid,
    k: [DVec3; 6],
    /// Quads: the sign of `beta + gamma` over the surface, for u and v (unused for triangles).
    sigma: [f64; 2],
}

impl Slot {
    fn new(rec: &SurfaceRec, loc: &[DVec3; 4]) -> Slot {
        let [l0, l1, l2, l3] = *loc;
        let (k, sigma) = match rec.grid {
            Grid::Quad { .. } => {
                let k = [
                    l0.cross(l3),
                    l0.cross(l2 - l3) + (l1 - l0).cross(l3),
                    (l1 - l0).cross(l2 - l3),
                    l0.cross(l1),
                    l0.cross(l2 - l1) + (l3 - l0).cross(l1),
                    (l3 - l0).cross(l2 - l1),
                ];
                // The sign of f(1) - f(0) is the same at every point inside the surface (f(0)
                // and f(1) keep theirs: the point stays on one side of each edge); take it at
                // the centre.
                let centre = 0.25 * (l0 + l1 + l2 + l3);
                let sign = |x: f64| if x >= 0.0 { 1.0 } else { -1.0 };
                let sigma = [
                    sign((k[1] + k[2]).dot(centre)),
                    sign((k[4] + k[5]).dot(centre)),
                ];
                (k, sigma)
            }
            Grid::Tri { .. } => {
                let (e1, e2) = (l1 - l0, l2 - l0);
                let z = DVec3::ZERO;
                (
                    [l0.cross(e2), l0.cross(e1), e1.cross(e2), z, z, z],
                    [0.0; 2],
                )
            }
        };
        Slot {
            first: rec.first,
            grid: rec.grid,
            k,
            sigma,
        }
    }

    /// Adds the deltas of the pixels of `line` (with their deltas `dl`) that hold `id` from
    /// the start on to their elements, clears them, and returns how many there were; `ray` is
    /// the first pixel's centre ray, `dc` the step to the next column.
    #[inline]
    fn run(
        &self,
        ray: DVec3,
        dc: DVec3,
        id: u32,
        line: &mut [u64],
        dl: &[f32],
        out: &mut [f32],
    ) -> usize {
        let (nu, nv) = match self.grid {
            Grid::Quad { nu, nv, .. } => (nu, nv),
            Grid::Tri { n: cells, .. } => return self.tri_run(cells, ray, dc, id, line, dl, out),
        };
        let k = &self.k;
        let coef = |m: usize| [k[m].dot(ray), k[m + 1].dot(ray), k[m + 2].dot(ray)];
        let slope = |m: usize| [k[m].dot(dc), k[m + 1].dot(dc), k[m + 2].dot(dc)];
        let mut u = Axis::new(coef(0), slope(0), nu, self.sigma[0]);
        let mut v = Axis::new(coef(3), slope(3), nv, self.sigma[1]);
        let (first, nu) = (self.first as usize, nu as usize);
        let mut n = 0;
        for (key, &d) in line.iter_mut().zip(dl) {
            if *key as u32 != id {
                break;
            }
            *key = 0;
            out[first + Grid::quad_cell(nu, u.cell(), v.cell())] += d;
            u.step();
            v.step();
            n += 1;
        }
        n
    }

    /// [`Slot::run`] for a triangle grid of `cells` per edge: the barycentric cell per pixel.
    #[allow(clippy::too_many_arguments)]
    fn tri_run(
        &self,
        cells: u32,
        ray: DVec3,
        dc: DVec3,
        id: u32,
        line: &mut [u64],
        dl: &[f32],
        out: &mut [f32],
    ) -> usize {
        let (mut n, mut r) = (0, ray);
        for (key, &d) in line.iter_mut().zip(dl) {
            if *key as u32 != id {
                break;
            }
            *key = 0;
            out[self.tri_element(cells, r)] += d;
            r += dc;
            n += 1;
        }
        n
    }

    /// The element (mesh index) of this triangle grid (`n` per edge) that the ray `r` meets; clamped into the
    /// grid for rays that rounding put just outside the surface.
    #[inline]
    fn tri_element(&self, n: u32, r: DVec3) -> usize {
        let k = &self.k;
        let nn = n as i64;
        let s = n as f64 / k[2].dot(r);
        let a = -k[0].dot(r) * s;
        let b = k[1].dot(r) * s;
        // (`as` truncates and saturates, NaN to 0; the clamps do the rest.)
        let ib = (b as i64).clamp(0, nn - 1);
        let ia = (a as i64).clamp(0, nn - 1 - ib);
        let down = ia + ib + 1 < nn && (a - ia as f64) + (b - ib as f64) >= 1.0;
        self.first as usize + Grid::tri_cell(n as usize, ia as usize, ib as usize, down)
    }
}

/// The cell (of `cells` along a grid axis) whose strip holds the root in [0, 1] of
/// `alpha + beta u + gamma u^2`. That polynomial changes sign between the two outer grid
/// lines, so at the wanted root it turns to the sign of its value at 1 minus its value at 0,
/// `sigma = sign(beta + gamma)`: the root is `(-beta + sigma sqrt(disc)) / (2 gamma)`, written
/// `2 alpha / (-beta - sigma sqrt(disc))` (no cancellation when `gamma` is small, and exact
/// for `gamma = 0`).
#[inline]
fn strip(alpha: f64, beta: f64, gamma: f64, cells: u32) -> usize {
    let sigma = if beta + gamma >= 0.0 { 1.0 } else { -1.0 };
    let disc = (beta * beta - 4.0 * alpha * gamma).max(0.0);
    let u = 2.0 * alpha / (-beta - sigma * disc.sqrt());
    ((u * cells as f64) as i64).clamp(0, cells as i64 - 1) as usize
}

/// One grid axis of a quad along a run of pixels: the cell `i` the current pixel is in, and
/// `sigma f(u)` at the two grid lines around it (`f(u) = alpha + beta u + gamma u^2`, the
/// coefficients linear along the run, so these values step by constant slopes). The grid line
/// at `u` is behind the pixel (its cell is at or past the line) when `sigma f(u) <= 0`.
struct Axis {
    i: usize,
    cells: usize,
    inv: f64,
    sigma: f64,
    /// alpha, beta, gamma at the run's first pixel, and their steps per pixel.
    a: [f64; 3],
    da: [f64; 3],
    /// Pixels from the run's first to the current one.
    t: f64,
    /// `sigma f` at the line below cell i (-inf for the first cell) and above it (+inf for the
    /// last), with their steps per pixel.
    lo: f64,
    dlo: f64,
    hi: f64,
    dhi: f64,
}

impl Axis {
    #[inline]
    fn new(a: [f64; 3], da: [f64; 3], cells: u32, sigma: f64) -> Axis {
        let mut ax = Axis {
            i: strip(a[0], a[1], a[2], cells),
            cells: cells as usize,
            inv: 1.0 / cells as f64,
            sigma,
            a,
            da,
            t: 0.0,
            lo: 0.0,
            dlo: 0.0,
            hi: 0.0,
            dhi: 0.0,
        };
        ax.settle();
        ax
    }

    /// `sigma f` at grid line `k` for the current pixel, and its step per pixel.
    #[inline]
    fn line(&self, k: usize) -> (f64, f64) {
        let u = k as f64 * self.inv;
        let (a, da) = (&self.a, &self.da);
        let slope = da[0] + u * (da[1] + u * da[2]);
        (
            self.sigma * (a[0] + u * (a[1] + u * a[2]) + self.t * slope),
            self.sigma * slope,
        )
    }

    /// The current pixel's cell: while the line above is behind the pixel, one cell up (the
    /// line above becomes the one below, value and all, so a move down cannot follow); then
    /// likewise down.
    #[inline]
    fn cell(&mut self) -> usize {
        while self.hi <= 0.0 {
            self.i += 1;
            (self.lo, self.dlo) = (self.hi, self.dhi);
            (self.hi, self.dhi) = self.upper(self.i);
        }
        while self.lo > 0.0 {
            self.i -= 1;
            (self.hi, self.dhi) = (self.lo, self.dlo);
            (self.lo, self.dlo) = self.lower(self.i);
        }
        self.i
    }

    /// The line below cell `i` (-inf below the first).
    #[inline]
    fn lower(&self, i: usize) -> (f64, f64) {
        if i == 0 {
            (f64::NEG_INFINITY, 0.0)
        } else {
            self.line(i)
        }
    }

    /// The line above cell `i` (+inf above the last).
    #[inline]
    fn upper(&self, i: usize) -> (f64, f64) {
        if i + 1 >= self.cells {
            (f64::INFINITY, 0.0)
        } else {
            self.line(i + 1)
        }
    }

    /// Walks from the first guess to the cell whose two lines bracket the current pixel and
    /// sets `lo`, `hi`.
    fn settle(&mut self) {
        let mut i = self.i.min(self.cells - 1);
        while i + 1 < self.cells && self.line(i + 1).0 <= 0.0 {
            i += 1;
        }
        while i > 0 && self.line(i).0 > 0.0 {
            i -= 1;
        }
        self.i = i;
        (self.lo, self.dlo) = self.lower(i);
        (self.hi, self.dhi) = self.upper(i);
    }

    /// To the next pixel of the run.
    #[inline]
    fn step(&mut self) {
        self.t += 1.0;
        self.lo += self.dlo;
        self.hi += self.dhi;
    }
}

/// A tree node: a box (centre, half extent) and either a leaf range or a right child.
#[derive(Clone, Copy, Debug)]
struct Node {
    centre: DVec3,
    half: DVec3,
    /// Leaf: first element; inner: index of the right child (the left one follows the node).
    start: u32,
    /// Leaf: element count (> 0); inner: 0.
    count: u32,
}

const LEAF_SIZE: usize = 4;
/// Key bit: the pixel belongs to a back face (it blocks and counts for no element).
const BACK: u32 = 1 << 31;
/// Key bit: the rest of the key is a slot of [`Slot`]s (a surface drawn whole), not an element.
const SURF: u32 = 1 << 30;
const MAX_RES: usize = 4096;

/// Hemicube form factors over one mesh.
#[derive(Clone, Debug)]
pub struct Hemicube {
    params: HemicubeParams,
    n: usize,
    area: Vec<f64>,
    /// `1 / area` (0 for a degenerate element), for columns.
    inv_area: Vec<f64>,
    centroid: Vec<DVec3>,
    normal: Vec<DVec3>,
    elems: Vec<Elem>,
    /// The mesh's vertices (elements index them).
    positions: Vec<DVec3>,
    nodes: Vec<Node>,
    /// Whether surfaces are drawn whole (the resolved [`Raster`]).
    whole: bool,
    /// The surfaces that can be drawn whole.
    surfaces: Vec<SurfaceRec>,
    /// Elements (indices into `elems`) of the other surfaces, drawn one by one.
    loose: Vec<u32>,
    /// Normalised deltas: top `res^2`, then sides +x, -x, +y, -y, `res^2/2` each.
    delta: Vec<f32>,
    raw_sum: f64,
    /// Elements whose plane is closer than this to a centroid are treated as coplanar.
    plane_eps: f64,
    /// Per element: its surface is one side of a two-sided surface. Such an element is not
    /// drawn when it faces away: its twin covers the same pixels facing the sender (drawing
    /// both would make them fight for the pixels).
    two_sided: Vec<bool>,
}

/// The five faces: top, +x, -x, +y, -y (x, y = the tangent axes of the hemicube).
const FACES: usize = 5;

// Half-space bits in local coordinates (x, y, z): bit set = the vertex is outside.
const Z: u16 = 1; // z >= 0
const ZMX: u16 = 1 << 1; // z - x >= 0
const ZPX: u16 = 1 << 2; // z + x >= 0
const ZMY: u16 = 1 << 3; // z - y >= 0
const ZPY: u16 = 1 << 4; // z + y >= 0
const XMZ: u16 = 1 << 5; // x - z >= 0
const NXMZ: u16 = 1 << 6; // -x - z >= 0
const YMZ: u16 = 1 << 7; // y - z >= 0
const NYMZ: u16 = 1 << 8; // -y - z >= 0
const XMY: u16 = 1 << 9; // x - y >= 0
const YMX: u16 = 1 << 10; // y - x >= 0
const XPY: u16 = 1 << 11; // x + y >= 0
const NXPY: u16 = 1 << 12; // -x - y >= 0

/// The half-spaces that bound each face's frustum.
const FACE_PLANES: [u16; FACES] = [
    ZMX | ZPX | ZMY | ZPY,
    XMY | XPY | XMZ | Z,
    NXPY | YMX | NXMZ | Z,
    YMX | XPY | YMZ | Z,
    NXPY | XMY | NYMZ | Z,
];

#[inline]
fn outcode(x: f64, y: f64, z: f64) -> u16 {
    let mut c = 0u16;
    let mut set = |bit: u16, val: f64| {
        if val < 0.0 {
            c |= bit;
        }
    };
    set(Z, z);
    set(ZMX, z - x);
    set(ZPX, z + x);
    set(ZMY, z - y);
    set(ZPY, z + y);
    set(XMZ, x - z);
    set(NXMZ, -x - z);
    set(YMZ, y - z);
    set(NYMZ, -y - z);
    set(XMY, x - y);
    set(YMX, y - x);
    set(XPY, x + y);
    set(NXPY, -x - y);
    c
}

/// The face's (a, b, d) back to local (x, y, z): the inverse of [`to_face`].
#[inline]
fn from_face(f: usize, q: DVec3) -> DVec3 {
    match f {
        0 => q,
        1 => DVec3::new(q.z, q.x, q.y),
        2 => DVec3::new(-q.z, -q.x, q.y),
        3 => DVec3::new(q.x, q.z, q.y),
        _ => DVec3::new(-q.x, -q.z, q.y),
    }
}

/// Local (x, y, z) to the face's (a, b, d): screen axes a, b and depth d.
#[inline]
fn to_face(f: usize, p: DVec3) -> DVec3 {
    match f {
        0 => p,
        1 => DVec3::new(p.y, p.z, p.x),
        2 => DVec3::new(-p.y, p.z, -p.x),
        3 => DVec3::new(p.x, p.z, p.y),
        _ => DVec3::new(-p.x, p.z, -p.y),
    }
}

/// Scratch of one worker thread, reused from row to row.
#[derive(Default)]
struct Scratch {
    /// The item buffer: top face, then the four side faces.
    pixels: Vec<u64>,
    /// Per mesh vertex, for the current hemicube: [`VertexCode`] bits.
    code: Vec<u16>,
    /// Per mesh vertex: its snapped pixel coordinates on the face in bits 8-10 of its code.
    xy: Vec<[i32; 2]>,
    /// The front-facing surfaces drawn whole in the current hemicube.
    slots: Vec<Slot>,
}

// Bits of a vertex code: 0-4 the faces whose closed frustum holds the vertex (as in
// `inside_faces`), `UP` when it is above the base plane (z > 0), and in bits 8-10 the face
// its `xy` was snapped on (`NO_FACE`: none).
const UP: u16 = 1 << 5;
const FACE_SHIFT: u16 = 8;
const NO_FACE: u16 = 7;

thread_local! {
    static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
}

fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Hemicube {
    /// Prepares hemicubes over `mesh`: copies the elements into tree order, builds the tree
    /// and the delta table.
    ///
    /// Errors: `res` odd, below 2 or above 4096; a mesh of `2^30` elements or more.
    pub fn new(mesh: &Mesh, params: HemicubeParams) -> Result<Hemicube> {
        let res = params.res;
        if res < 2 || !res.is_multiple_of(2) || res > MAX_RES {
            return Err(Error::InvalidArgument(format!(
                "hemicube resolution must be even and in 2..={MAX_RES}, got {res}"
            )));
        }
        let n = mesh.len();
        if n >= SURF as usize {
            return Err(Error::TooLarge {
                what: format!("a hemicube item buffer over {n} elements"),
                needed_mib: 0.0,
                limit_mib: 0.0,
                hint: "the hemicube holds at most 2^30 - 1 element ids; use fewer elements".into(),
            });
        }
        let (delta, raw_sum) = delta_table(res);
        let mut elems: Vec<Elem> = (0..n)
            .map(|e| {
                let p = mesh.polygon(ElementId::from(e));
                let normal = mesh.normal[e];
                let mut vi = mesh.elements[e];
                if p.len == 3 {
                    vi[3] = vi[0];
                }
                Elem {
                    vi,
                    len: p.len as u32,
                    id: e as u32,
                    normal,
                    offset: normal.dot(p.v[0]),
                }
            })
            .collect();
        let mut nodes = Vec::with_capacity(2 * n / LEAF_SIZE + 2);
        if n > 0 {
            build(&mut elems, &mesh.positions, 0, n, &mut nodes);
        }
        let (lo, hi) = mesh.positions.iter().fold(
            (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        );
        let diag = if n > 0 { (hi - lo).length() } else { 1.0 };
        let plane_eps = 1e-9 * diag.max(f64::MIN_POSITIVE);
        let surfaces: Vec<SurfaceRec> = (0..mesh.surface_elements.len())
            .filter_map(|s| SurfaceRec::new(mesh, s, plane_eps))
            .collect();
        let mut whole = vec![false; n];
        for rec in &surfaces {
            let first = rec.first as usize;
            whole[first..first + rec.count as usize].fill(true);
        }
        let loose = (0..n as u32)
            .filter(|&e| !whole[elems[e as usize].id as usize])
            .collect();
        let two_sided = (0..n)
            .map(|e| mesh.twin(mesh.surface[e]).is_some())
            .collect();
        Ok(Hemicube {
            two_sided,
            params,
            n,
            area: mesh.area.clone(),
            inv_area: mesh
                .area
                .iter()
                .map(|&a| if a > 0.0 { 1.0 / a } else { 0.0 })
                .collect(),
            centroid: mesh.centroid.clone(),
            normal: mesh.normal.clone(),
            elems,
            positions: mesh.positions.clone(),
            nodes,
            whole: match params.raster {
                Raster::Surfaces => true,
                Raster::Elements => false,
                Raster::Auto => n as f64 >= AUTO_ELEMENTS_PER_PIXEL * (res * res) as f64,
            },
            surfaces,
            loose,
            delta,
            raw_sum,
            plane_eps,
        })
    }

    /// The parameters.
    pub fn params(&self) -> HemicubeParams {
        self.params
    }

    /// Sum of the midpoint deltas before normalisation (`1 + 0.54 / res^2`, measured).
    pub fn raw_delta_sum(&self) -> f64 {
        self.raw_sum
    }

    /// The normalised delta form factors: top face `res x res` (row-major), then the side
    /// faces +x, -x, +y, -y, `res/2` rows of `res` each. They sum to 1.
    pub fn deltas(&self) -> &[f32] {
        &self.delta
    }

    /// Row i as [`FormFactorMethod::row`], plus the culling counters of its hemicube.
    pub fn row_stats(&self, i: ElementId, out: &mut [f32]) -> RowStats {
        let mut stats = RowStats::default();
        out.iter_mut().for_each(|f| *f = 0.0);
        let ii = i.index();
        if ii >= self.n || out.len() < self.n {
            return stats;
        }
        let n_i = self.normal[ii];
        if n_i.length_squared() < 0.5 {
            return stats; // degenerate element: it sends nothing
        }
        let (mut u, mut v) = crate::geometry::tangent_frame(n_i);
        if let Some(seed) = self.params.jitter {
            let h = splitmix64(seed ^ splitmix64(ii as u64));
            let angle = (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64) * 2.0 * PI;
            let (s, c) = angle.sin_cos();
            (u, v) = (c * u + s * v, -s * u + c * v);
        }
        let frame = Frame {
            c: self.centroid[ii],
            u,
            v,
            n: n_i,
        };
        let res = self.params.res;
        SCRATCH.with(|cell| {
            let mut scratch = cell.borrow_mut();
            let Scratch {
                pixels,
                code,
                xy,
                slots,
            } = &mut *scratch;
            if pixels.len() != 3 * res * res {
                *pixels = vec![0u64; 3 * res * res];
            }
            slots.clear();
            let whole = self.whole;
            if !whole || !self.loose.is_empty() {
                self.project_vertices(&frame, code, xy);
            }
            let mut ctx = Ctx {
                fr: &frame,
                skip: ii,
                buf: &mut pixels[..],
                code,
                xy,
                stats: &mut stats,
            };
            if whole {
                for rec in &self.surfaces {
                    self.surface(&mut ctx, rec, slots);
                }
                for &e in &self.loose {
                    self.element(&mut ctx, e as usize, (1 << FACES) - 1);
                }
            } else {
                match self.params.culling {
                    Culling::Bvh => self.walk(&mut ctx),
                    Culling::None => {
                        for e in 0..self.elems.len() {
                            self.element(&mut ctx, e, (1 << FACES) - 1);
                        }
                    }
                }
            }
            if slots.is_empty() {
                for (key, &d) in pixels.iter_mut().zip(&self.delta) {
                    if *key != 0 {
                        let id = *key as u32;
                        if id & BACK == 0 {
                            out[id as usize] += d;
                        }
                        *key = 0;
                    }
                }
            } else {
                self.gather_surfaces(pixels, slots, out);
            }
        });
        stats
    }

    /// Reads the item buffer into the row and clears it, mapping the pixels of surfaces drawn
    /// whole to their elements (from the ray through the pixel centre, in local coordinates).
    fn gather_surfaces(&self, pixels: &mut [u64], slots: &[Slot], out: &mut [f32]) {
        let res = self.params.res;
        let step = 2.0 / res as f64;
        for f in 0..FACES {
            let (rows, oy, base) = face_layout(f, res);
            let dc = from_face(f, DVec3::new(step, 0.0, 0.0));
            let dr = from_face(f, DVec3::new(0.0, step, 0.0));
            let o = from_face(f, DVec3::new(0.5 * step - 1.0, (0.5 - oy) * step, 1.0));
            let face = &mut pixels[base..base + rows * res];
            let deltas = &self.delta[base..base + rows * res];
            for (r, (line, dl)) in face
                .chunks_exact_mut(res)
                .zip(deltas.chunks_exact(res))
                .enumerate()
            {
                let start = o + r as f64 * dr;
                let mut c = 0;
                while c < res {
                    let key = line[c];
                    if key == 0 {
                        c += 1;
                        continue;
                    }
                    let id = key as u32;
                    if id & SURF != 0 {
                        // A run of pixels won by one surface.
                        let ray = start + c as f64 * dc;
                        c += slots[(id & !SURF) as usize].run(
                            ray,
                            dc,
                            id,
                            &mut line[c..],
                            &dl[c..],
                            out,
                        );
                        continue;
                    }
                    line[c] = 0;
                    if id & BACK == 0 {
                        out[id as usize] += dl[c];
                    }
                    c += 1;
                }
            }
        }
    }

    /// Draws a surface whole (its grid elements are found per pixel when the row is read).
    fn surface(&self, ctx: &mut Ctx, rec: &SurfaceRec, slots: &mut Vec<Slot>) {
        let fr = ctx.fr;
        let count = rec.count as u64;
        ctx.stats.elements_tested += count;
        let h = rec.offset - rec.normal.dot(fr.c);
        let (corners, m) = rec.grid.corners();
        let mut loc = [DVec3::ZERO; 4];
        let (mut and_out, mut or_out, mut up) = (u16::MAX, 0u16, false);
        for k in 0..m {
            let p = local(fr, self.positions[corners[k] as usize]);
            let code = outcode(p.x, p.y, p.z);
            and_out &= code;
            or_out |= code;
            up |= p.z > 0.0;
            loc[k] = p;
        }
        // (The sender's own surface is in its plane; skipped by index too, in case rounding
        // puts the centroid farther than `plane_eps` from it in a scene far from the origin.)
        let own = (rec.first as usize..(rec.first + rec.count) as usize).contains(&ctx.skip);
        if !up || own || h.abs() <= self.plane_eps {
            ctx.stats.culled_behind += count;
            return;
        }
        let front = h < 0.0;
        if !front && self.two_sided[rec.first as usize] {
            ctx.stats.culled_behind += count;
            return;
        }
        let key = if front {
            SURF | slots.len() as u32
        } else {
            BACK
        };
        let nl = DVec3::new(
            fr.u.dot(rec.normal),
            fr.v.dot(rec.normal),
            fr.n.dot(rec.normal),
        );
        if !self.draw_clipped(
            ctx,
            &loc[..m],
            and_out,
            or_out,
            (1 << FACES) - 1,
            nl,
            h,
            key,
        ) {
            ctx.stats.culled_frustum += count;
        } else if front {
            slots.push(Slot::new(rec, &loc));
        }
    }

    /// Every mesh vertex in the hemicube's frame, once per hemicube: its code and, when some
    /// face frustum holds it, its snapped coordinates on the first such face.
    fn project_vertices(&self, fr: &Frame, code: &mut Vec<u16>, xy: &mut Vec<[i32; 2]>) {
        let nv = self.positions.len();
        code.resize(nv, 0);
        xy.resize(nv, [0, 0]);
        for ((q, c), s) in self
            .positions
            .iter()
            .zip(code.iter_mut())
            .zip(xy.iter_mut())
        {
            let p = local(fr, *q);
            let inside = inside_faces(p) as u16;
            let up = if p.z > 0.0 { UP } else { 0 };
            if inside != 0 {
                let f = inside.trailing_zeros() as usize;
                let (x, y) = self.snap(f, to_face(f, p));
                *s = [x as i32, y as i32];
                *c = inside | up | (f as u16) << FACE_SHIFT;
            } else {
                *c = up | NO_FACE << FACE_SHIFT;
            }
        }
    }

    /// Snapped pixel coordinates (pixel (c, r) covers [c, c+1) x [r, r+1), in units of
    /// 1/`SUB` pixel, to the nearest) of a point in face `f`'s coordinates, clamped a little outside the face so
    /// that rounding in the clipper cannot overflow anything.
    #[inline]
    fn snap(&self, f: usize, p: DVec3) -> (i64, i64) {
        let res = self.params.res;
        let half = (res / 2) as f64;
        let (rows, oy) = if f == 0 { (res, half) } else { (res / 2, 0.0) };
        let d = p.z.max(f64::MIN_POSITIVE);
        let inv = 1.0 / d;
        let x = ((p.x * inv + 1.0) * half).clamp(-1.0, res as f64 + 1.0);
        let y = (p.y * inv * half + oy).clamp(-1.0, rows as f64 + 1.0);
        // To the nearest step (truncating `v + 1/2`, which rounds for v >= -1/2; below that
        // it stays monotone, and no pixel centre is there).
        ((x * SUB_F + 0.5) as i64, (y * SUB_F + 0.5) as i64)
    }

    fn walk(&self, ctx: &mut Ctx) {
        if self.nodes.is_empty() {
            return;
        }
        let fr = ctx.fr;
        let dirs = [
            fr.n,
            fr.n - fr.u,
            fr.n + fr.u,
            fr.n - fr.v,
            fr.n + fr.v,
            fr.u - fr.v,
            fr.u + fr.v,
        ];
        let adirs = dirs.map(|d| d.abs());
        let mut stack = [0u32; 64];
        let mut top = 1usize;
        while top > 0 {
            top -= 1;
            let idx = stack[top] as usize;
            let node = self.nodes[idx];
            ctx.stats.nodes_visited += 1;
            let rel = node.centre - fr.c;
            let mut lo = [0.0; 7];
            let mut hi = [0.0; 7];
            for k in 0..7 {
                let m = dirs[k].dot(rel);
                let r = adirs[k].dot(node.half);
                lo[k] = m - r;
                hi[k] = m + r;
            }
            // A half-space `dir >= 0` excludes the box when hi < 0, `-dir >= 0` when lo > 0.
            let mut out = 0u16;
            let mut ex = |bit: u16, cond: bool| {
                if cond {
                    out |= bit;
                }
            };
            ex(Z, hi[0] <= 0.0);
            ex(ZMX, hi[1] < 0.0);
            ex(ZPX, hi[2] < 0.0);
            ex(ZMY, hi[3] < 0.0);
            ex(ZPY, hi[4] < 0.0);
            ex(XMZ, lo[1] > 0.0);
            ex(NXMZ, lo[2] > 0.0);
            ex(YMZ, lo[3] > 0.0);
            ex(NYMZ, lo[4] > 0.0);
            ex(XMY, hi[5] < 0.0);
            ex(YMX, lo[5] > 0.0);
            ex(XPY, hi[6] < 0.0);
            ex(NXPY, lo[6] > 0.0);
            let mut mask = 0u8;
            for f in 0..FACES {
                if out & FACE_PLANES[f] == 0 {
                    mask |= 1 << f;
                }
            }
            if out & Z != 0 || mask == 0 {
                ctx.stats.nodes_culled += 1;
                continue;
            }
            if node.count > 0 {
                let s = node.start as usize;
                for e in s..s + node.count as usize {
                    self.element(ctx, e, mask);
                }
            } else if top + 2 <= stack.len() {
                stack[top] = node.start;
                stack[top + 1] = idx as u32 + 1;
                top += 2;
            }
        }
    }

    /// Projects element `e` (tree order) onto the faces in `mask` of the hemicube.
    fn element(&self, ctx: &mut Ctx, e: usize, mask: u8) {
        let el = &self.elems[e];
        if el.id as usize == ctx.skip {
            return;
        }
        ctx.stats.elements_tested += 1;
        let len = el.len as usize;
        let vi = &el.vi[..len];
        let (mut all, mut any) = (u16::MAX, 0u16);
        for &k in vi {
            let c = ctx.code[k as usize];
            all &= c;
            any |= c;
        }
        let fr = ctx.fr;
        // Distance of the centroid from the element's plane: > 0 when it faces the centroid.
        let h = el.offset - el.normal.dot(fr.c);
        if any & UP == 0 || h.abs() <= self.plane_eps {
            ctx.stats.culled_behind += 1;
            return;
        }
        if h >= 0.0 && self.two_sided[el.id as usize] {
            ctx.stats.culled_behind += 1;
            return; // the back of a two-sided surface: its twin is drawn instead
        }
        let key_id = if h < 0.0 { el.id } else { el.id | BACK };
        let nl = DVec3::new(
            fr.u.dot(el.normal),
            fr.v.dot(el.normal),
            fr.n.dot(el.normal),
        );
        // Fast path (most elements): every vertex lies in the closed frustum of one face, so
        // the element needs no clipping and touches no other face (on any other face it could
        // only reach the shared border line, which holds no pixel centre).
        let one = all as u8 & mask & ((1 << FACES) - 1);
        if one != 0 {
            let f = one.trailing_zeros() as usize;
            ctx.stats.polygons_rasterised += 1;
            // All four slots (a triangle repeats its first vertex in the fourth).
            let mut px = [0i64; 4];
            let mut py = [0i64; 4];
            if (all >> FACE_SHIFT) & 7 == f as u16 && (any >> FACE_SHIFT) & 7 == f as u16 {
                // Every vertex was snapped on this face already.
                for k in 0..4 {
                    let [x, y] = ctx.xy[el.vi[k] as usize];
                    px[k] = x as i64;
                    py[k] = y as i64;
                }
            } else {
                for k in 0..4 {
                    let p = self.positions[el.vi[k] as usize];
                    (px[k], py[k]) = self.snap(f, to_face(f, local(fr, p)));
                }
            }
            let nf = to_face(f, nl);
            ctx.stats.pixels_tested += self.raster_small(f, px, py, len, nf, h, key_id, ctx.buf);
            return;
        }
        let mut loc = [DVec3::ZERO; 4];
        let mut and_out = u16::MAX;
        let mut or_out = 0u16;
        for (k, p) in el.vertices(&self.positions).enumerate() {
            let p = local(fr, p);
            let code = outcode(p.x, p.y, p.z);
            and_out &= code;
            or_out |= code;
            loc[k] = p;
        }
        if !self.draw_clipped(ctx, &loc[..len], and_out, or_out, mask, nl, h, key_id) {
            ctx.stats.culled_frustum += 1;
        }
    }

    /// Draws a polygon given in local coordinates (with the AND and OR of its vertices'
    /// [`outcode`]s) on every face in `mask` whose frustum it may touch, clipped where it
    /// crosses the frustum; `nl` (local normal) and `h` give its plane. Returns whether some
    /// face was tried.
    #[allow(clippy::too_many_arguments)]
    fn draw_clipped(
        &self,
        ctx: &mut Ctx,
        loc: &[DVec3],
        and_out: u16,
        or_out: u16,
        mask: u8,
        nl: DVec3,
        h: f64,
        key: u32,
    ) -> bool {
        let mut drawn = false;
        for f in 0..FACES {
            if mask & (1 << f) == 0 || and_out & FACE_PLANES[f] != 0 {
                continue;
            }
            drawn = true;
            ctx.stats.polygons_rasterised += 1;
            let mut poly = [DVec3::ZERO; 12];
            for (q, &p) in poly.iter_mut().zip(loc) {
                *q = to_face(f, p);
            }
            let mut m = loc.len();
            if or_out & FACE_PLANES[f] != 0 {
                m = clip_face(&mut poly, m, f != 0, 0.25 * h.abs());
                if m < 3 {
                    continue;
                }
            }
            let mut px = [0i64; 12];
            let mut py = [0i64; 12];
            for k in 0..m {
                (px[k], py[k]) = self.snap(f, poly[k]);
            }
            let nf = to_face(f, nl);
            ctx.stats.pixels_tested += self.raster(f, &mut px, &mut py, m, nf, h, key, ctx.buf);
        }
        drawn
    }

    /// [`Self::raster`] for a triangle or quadrilateral, with less setup: orientation and
    /// convexity from the edge vectors (a non-convex one goes to [`Self::raster`]). All four
    /// slots of `px`, `py` are set; a triangle (`m == 3`) repeats its first vertex in the last
    /// one (a zero edge, which changes neither the box nor the area).
    #[allow(clippy::too_many_arguments)]
    #[inline]
    fn raster_small(
        &self,
        f: usize,
        px: [i64; 4],
        py: [i64; 4],
        m: usize,
        nf: DVec3,
        h: f64,
        key: u32,
        buf: &mut [u64],
    ) -> u64 {
        let res = self.params.res;
        let (rows, oy, base) = face_layout(f, res);
        let Some((c0, c1, r0, r1)) = pixel_box(&px, &py, 4, res, rows) else {
            return 0;
        };
        let dx = [px[1] - px[0], px[2] - px[1], px[3] - px[2], px[0] - px[3]];
        let dy = [py[1] - py[0], py[2] - py[1], py[3] - py[2], py[0] - py[3]];
        let mut area2 = 0i64;
        for k in 0..4 {
            area2 += px[k] * dy[k] - py[k] * dx[k];
        }
        if area2 == 0 {
            return 0;
        }
        // A triangle of non-zero area is convex; a quadrilateral must turn the way of its
        // orientation at every corner, or it goes the careful way.
        if m == 4 {
            let mut bad = false;
            for k in 0..4 {
                let a = (k + 3) & 3;
                let turn = dx[a] * dy[k] - dy[a] * dx[k];
                bad |= if area2 > 0 { turn <= 0 } else { turn >= 0 };
            }
            if bad {
                let (mut qx, mut qy) = ([0i64; 12], [0i64; 12]);
                qx[..4].copy_from_slice(&px);
                qy[..4].copy_from_slice(&py);
                return self.raster(f, &mut qx, &mut qy, 4, nf, h, key, buf);
            }
        }
        // Counter-clockwise: taking every edge backwards negates its function, so a
        // clockwise polygon only needs its edge vectors negated (each still passes through
        // its start point).
        let sign = if area2 < 0 { -1 } else { 1 };
        let (cx0, cy0) = (c0 * SUB + SUB / 2, r0 * SUB + SUB / 2);
        let mut edges = [Edge::ALWAYS; 4];
        for k in 0..4 {
            edges[k] = Edge::new(sign * dx[k], sign * dy[k], px[k], py[k], cx0, cy0);
        }
        let span = RasterSpan::new((c0, c1, r0, r1), res, base, oy, nf, h, key);
        if m == 3 {
            fill(&first_edges::<4, 3>(&edges), &span, buf)
        } else {
            fill(&edges, &span, buf)
        }
    }

    /// Rasterises a polygon of `m` vertices, snapped to 1/2^16 pixel (see [`Self::snap`]),
    /// into face `f` of the buffer: integer edge functions over its bounding box; `nf` and
    /// `h` give the depth plane. Returns the number of pixels depth-tested.
    #[allow(clippy::too_many_arguments)]
    fn raster<const N: usize>(
        &self,
        f: usize,
        px: &mut [i64; N],
        py: &mut [i64; N],
        m: usize,
        nf: DVec3,
        h: f64,
        key: u32,
        buf: &mut [u64],
    ) -> u64 {
        let res = self.params.res;
        let (rows, oy, base) = face_layout(f, res);
        let Some((c0, c1, r0, r1)) = pixel_box(px, py, m, res, rows) else {
            return 0;
        };
        // Orientation: twice the signed area (exact); counter-clockwise (x right, y down as
        // rows go) from here on, so the interior is where every edge function is positive.
        let mut area2 = 0i64;
        for k in 0..m {
            let j = if k + 1 == m { 0 } else { k + 1 };
            area2 += px[k] * py[j] - px[j] * py[k];
        }
        if area2 == 0 {
            return 0;
        }
        if area2 < 0 {
            px[..m].reverse();
            py[..m].reverse();
        }
        // Snapping (and the clipper's intersections) can leave a nearly straight corner bent
        // the wrong way, or two vertices on one point; the half-plane of such a tiny edge
        // would cut a wedge out of the polygon. Drop those vertices until it is convex (this
        // only moves the border by the rounding).
        let m = convexify(px, py, m);
        if m < 3 {
            return 0;
        }
        let mut edges = [Edge::ALWAYS; N];
        let (cx0, cy0) = (c0 * SUB + SUB / 2, r0 * SUB + SUB / 2);
        for k in 0..m {
            let j = if k + 1 == m { 0 } else { k + 1 };
            let (dx, dy) = (px[j] - px[k], py[j] - py[k]);
            edges[k] = Edge::new(dx, dy, px[k], py[k], cx0, cy0);
        }
        let span = RasterSpan::new((c0, c1, r0, r1), res, base, oy, nf, h, key);
        // As few edges per pixel as the polygon has (padding costs as much as an edge).
        if m <= 4 {
            fill(&first_edges::<N, 4>(&edges), &span, buf)
        } else if m <= 8 {
            fill(&first_edges::<N, 8>(&edges), &span, buf)
        } else {
            fill(&edges, &span, buf)
        }
    }
}

/// Subpixel resolution of the snapped vertices: 2^16 steps per pixel. With `res <= 4096`
/// coordinates stay below 2^29 and edge functions below 2^60.
const SUB: i64 = 1 << 16;
const SUB_F: f64 = SUB as f64;

#[inline]
fn floor_div(a: i64, b: i64) -> i64 {
    a.div_euclid(b)
}

#[inline]
fn ceil_div(a: i64, b: i64) -> i64 {
    -(-a).div_euclid(b)
}

/// Removes the vertices of a counter-clockwise polygon (snapped coordinates) where it does not
/// turn left (collinear, repeated or reflex corners) until none is left; returns the count.
fn convexify<const N: usize>(px: &mut [i64; N], py: &mut [i64; N], mut m: usize) -> usize {
    let mut k = 0usize;
    let mut clean = 0usize; // corners checked in a row without a removal
    while m >= 3 && clean < m {
        let a = if k == 0 { m - 1 } else { k - 1 };
        let b = if k + 1 == m { 0 } else { k + 1 };
        let cross = (px[k] - px[a]) * (py[b] - py[k]) - (py[k] - py[a]) * (px[b] - px[k]);
        if cross > 0 {
            clean += 1;
            k = b;
        } else {
            px.copy_within(k + 1..m, k);
            py.copy_within(k + 1..m, k);
            m -= 1;
            clean = 0;
            if k >= m {
                k = 0;
            }
        }
    }
    m
}

/// Faces whose closed frustum holds the point (local x, y, z): the same tests as [`outcode`]
/// (`a - b >= 0` is `a >= b` in IEEE arithmetic), without branches.
#[inline]
fn inside_faces(p: DVec3) -> u8 {
    let (ax, ay) = (p.x.abs(), p.y.abs());
    let up = p.z >= 0.0;
    ((p.z >= ax) & (p.z >= ay)) as u8
        | (((p.x >= ay) & (p.x >= p.z) & up) as u8) << 1
        | (((-p.x >= ay) & (-p.x >= p.z) & up) as u8) << 2
        | (((p.y >= ax) & (p.y >= p.z) & up) as u8) << 3
        | (((-p.y >= ax) & (-p.y >= p.z) & up) as u8) << 4
}

/// One edge function over the pixel centres: `w` at the first centre of the box (minus 1 for
/// an exclusive edge, so that `w >= 0` is the test), and its steps per column and row.
#[derive(Clone, Copy, Debug)]
struct Edge {
    w: i64,
    step_x: i64,
    step_y: i64,
}

impl Edge {
    /// The edge through (x, y) along (dx, dy) of a counter-clockwise polygon, its function at
    /// the pixel centre (cx, cy), all in snapped units.
    #[inline]
    fn new(dx: i64, dy: i64, x: i64, y: i64, cx: i64, cy: i64) -> Edge {
        // Half-open rule: a centre exactly on an edge belongs to the polygon when the
        // interior lies to its right (+x, a left edge) or, for a horizontal edge, below it
        // (+y, the top edge): what a scanline walk with `y0 <= yc < y1` and `xl <= xc < xr`
        // gives, so neighbours that share an edge never both win a pixel.
        let inclusive = dy < 0 || (dy == 0 && dx > 0);
        let w = dx * (cy - y) - dy * (cx - x) - if inclusive { 0 } else { 1 };
        Edge {
            w,
            step_x: -dy * SUB,
            step_y: dx * SUB,
        }
    }

    /// Padding: an edge every pixel is inside of.
    const ALWAYS: Edge = Edge {
        w: 0,
        step_x: 0,
        step_y: 0,
    };
}

/// The box of pixel centres and the depth plane of one polygon.
struct RasterSpan {
    c0: usize,
    c1: usize,
    r0: usize,
    r1: usize,
    res: usize,
    base: usize,
    /// 1/d at the centre of pixel (c, r) of the face is `d0 + c dc + r dr`.
    dc: f64,
    dr: f64,
    d0: f64,
    key: u32,
}

impl RasterSpan {
    /// The box `(c0, c1, r0, r1)` of face pixels and the depth plane: 1/d at the centre of
    /// pixel (c, r), with s = (c + 1/2) step - 1 and t = (r + 1/2 - oy) step, is
    /// (nf.x s + nf.y t + nf.z) / h, linear in c and r.
    #[inline]
    fn new(
        (c0, c1, r0, r1): (i64, i64, i64, i64),
        res: usize,
        base: usize,
        oy: f64,
        nf: DVec3,
        h: f64,
        key: u32,
    ) -> RasterSpan {
        let step = 2.0 / res as f64;
        let inv_h = 1.0 / h;
        RasterSpan {
            c0: c0 as usize,
            c1: c1 as usize,
            r0: r0 as usize,
            r1: r1 as usize,
            res,
            base,
            dc: nf.x * inv_h * step,
            dr: nf.y * inv_h * step,
            d0: (nf.x * (0.5 * step - 1.0) + nf.y * (0.5 - oy) * step + nf.z) * inv_h,
            key,
        }
    }
}

/// Rows, row offset `oy` (in pixels, of the face's t = 0) and first buffer index of face `f`.
#[inline]
fn face_layout(f: usize, res: usize) -> (usize, f64, usize) {
    if f == 0 {
        (res, (res / 2) as f64, 0)
    } else {
        (res / 2, 0.0, res * res + (f - 1) * res * (res / 2))
    }
}

/// The pixels whose centres lie in the bounding box of the first `m` snapped vertices, as
/// `(c0, c1, r0, r1)` (half-open), or `None` when there are none.
#[inline]
fn pixel_box(
    px: &[i64],
    py: &[i64],
    m: usize,
    res: usize,
    rows: usize,
) -> Option<(i64, i64, i64, i64)> {
    let (mut xmin, mut xmax, mut ymin, mut ymax) = (i64::MAX, i64::MIN, i64::MAX, i64::MIN);
    for k in 0..m {
        xmin = xmin.min(px[k]);
        xmax = xmax.max(px[k]);
        ymin = ymin.min(py[k]);
        ymax = ymax.max(py[k]);
    }
    let c0 = ceil_div(xmin - SUB / 2, SUB).max(0);
    let c1 = (floor_div(xmax - SUB / 2, SUB) + 1).min(res as i64);
    let r0 = ceil_div(ymin - SUB / 2, SUB).max(0);
    let r1 = (floor_div(ymax - SUB / 2, SUB) + 1).min(rows as i64);
    (c0 < c1 && r0 < r1).then_some((c0, c1, r0, r1))
}

/// The first `M` of `N` edges (`M <= N`).
#[inline]
fn first_edges<const N: usize, const M: usize>(edges: &[Edge; N]) -> [Edge; M] {
    let mut out = [Edge::ALWAYS; M];
    out.copy_from_slice(&edges[..M]);
    out
}

/// Boxes at least this wide are filled span by span ([`fill_spans`]), narrower ones pixel by
/// pixel with masked writes (cheaper for the 2 x 2 to 4 x 4 boxes of most elements).
const SPAN_WIDTH: usize = 8;

/// Depth-tests every pixel of the box whose centre is inside all `edges` (a masked write for
/// every pixel of the box); returns the box's pixel count.
#[inline]
fn fill<const N: usize>(edges: &[Edge; N], s: &RasterSpan, buf: &mut [u64]) -> u64 {
    if s.c1 - s.c0 >= SPAN_WIDTH {
        fill_spans(edges, s, buf)
    } else {
        fill_pixels(edges, s, buf)
    }
}

/// [`fill`] pixel by pixel: every edge function at every pixel of the box, a masked write.
#[inline]
fn fill_pixels<const N: usize>(edges: &[Edge; N], s: &RasterSpan, buf: &mut [u64]) -> u64 {
    let width = s.c1 - s.c0;
    let mut wrow = edges.map(|e| e.w);
    let nrows = s.r1 - s.r0;
    // (Integer rows and columns convert to f64 exactly either way; through i64 it is one
    // instruction.)
    let first = s.d0 + s.c0 as i64 as f64 * s.dc;
    let start = s.base + s.r0 * s.res + s.c0;
    let boxed = &mut buf[start..start + (nrows - 1) * s.res + width];
    for (r, line) in (s.r0..s.r1).zip(boxed.chunks_mut(s.res)) {
        let mut w = wrow;
        let mut depth = first + r as i64 as f64 * s.dr;
        for slot in &mut line[..width] {
            let mut all = 0i64;
            for e in &w {
                all |= *e;
            }
            // Without branches (a polygon border would mispredict twice per row): the key,
            // or 0 outside, through the `max` depth test. 1/d at the pixel centre.
            let inside = !((all >> 63) as u64);
            let invd = (depth as f32).max(f32::MIN_POSITIVE);
            let k = (((invd.to_bits() as u64) << 32) | s.key as u64) & inside;
            *slot = (*slot).max(k);
            depth += s.dc;
            for (e, ed) in w.iter_mut().zip(edges) {
                *e += ed.step_x;
            }
        }
        for (e, ed) in wrow.iter_mut().zip(edges) {
            *e += ed.step_y;
        }
    }
    (nrows * width) as u64
}

/// [`fill`] for wide boxes: on each row the pixels inside a convex polygon are one run, whose
/// ends follow from each edge function (linear along the row) exactly: the first column where
/// it turns non-negative (rising edges) or the last where it still is (falling edges), from a
/// floating-point estimate corrected in integers. The same pixels as the per-pixel test.
#[inline(never)]
fn fill_spans<const N: usize>(edges: &[Edge; N], s: &RasterSpan, buf: &mut [u64]) -> u64 {
    let mut wrow = edges.map(|e| e.w);
    let width = (s.c1 - s.c0) as i64;
    let nrows = s.r1 - s.r0;
    let first = s.d0 + s.c0 as i64 as f64 * s.dc;
    let key = s.key as u64;
    for r in s.r0..s.r1 {
        let (mut lo, mut hi) = (0i64, width);
        for (w, e) in wrow.iter().zip(edges) {
            let (w, sx) = (*w, e.step_x);
            if sx > 0 {
                if w < 0 {
                    // Smallest x with w + x sx >= 0.
                    let mut x = ((-w) as f64 / sx as f64).ceil() as i64;
                    while w + x * sx < 0 {
                        x += 1;
                    }
                    while x > 0 && w + (x - 1) * sx >= 0 {
                        x -= 1;
                    }
                    lo = lo.max(x);
                }
            } else if sx < 0 {
                if w < 0 {
                    hi = 0;
                } else {
                    // Largest x with w + x sx >= 0, plus one.
                    let mut x = (w as f64 / -(sx as f64)).floor() as i64;
                    while w + x * sx < 0 {
                        x -= 1;
                    }
                    while w + (x + 1) * sx >= 0 {
                        x += 1;
                    }
                    hi = hi.min(x + 1);
                }
            } else if w < 0 {
                hi = 0;
            }
        }
        if lo < hi {
            let start = s.base + r * s.res + s.c0;
            let line = &mut buf[start + lo as usize..start + hi as usize];
            let mut depth = first + r as i64 as f64 * s.dr + lo as f64 * s.dc;
            for slot in line {
                let invd = (depth as f32).max(f32::MIN_POSITIVE);
                *slot = (*slot).max(((invd.to_bits() as u64) << 32) | key);
                depth += s.dc;
            }
        }
        for (w, e) in wrow.iter_mut().zip(edges) {
            *w += e.step_y;
        }
    }
    (nrows * width as usize) as u64
}

/// What the element loop of one hemicube works with.
struct Ctx<'a> {
    fr: &'a Frame,
    /// The sender (mesh index).
    skip: usize,
    buf: &'a mut [u64],
    code: &'a [u16],
    xy: &'a [[i32; 2]],
    stats: &'a mut RowStats,
}

/// A point in the hemicube's local coordinates (x, y along the tangents, z along the normal).
#[inline]
fn local(fr: &Frame, q: DVec3) -> DVec3 {
    let d = q - fr.c;
    DVec3::new(fr.u.dot(d), fr.v.dot(d), fr.n.dot(d))
}

/// The hemicube's frame: centroid and axes.
struct Frame {
    c: DVec3,
    u: DVec3,
    v: DVec3,
    n: DVec3,
}

/// Clips a polygon in face coordinates (a, b, d) against `|a| <= d`, `b <= d`, `b >= -d` (top)
/// or `b >= 0` (side), and `d >= near`. Returns the new vertex count.
fn clip_face(poly: &mut [DVec3; 12], mut m: usize, side: bool, near: f64) -> usize {
    let planes: [(DVec3, f64); 5] = [
        (DVec3::new(-1.0, 0.0, 1.0), 0.0),
        (DVec3::new(1.0, 0.0, 1.0), 0.0),
        (DVec3::new(0.0, -1.0, 1.0), 0.0),
        if side {
            (DVec3::new(0.0, 1.0, 0.0), 0.0)
        } else {
            (DVec3::new(0.0, 1.0, 1.0), 0.0)
        },
        (DVec3::Z, near),
    ];
    let mut tmp = [DVec3::ZERO; 12];
    for (pn, off) in planes {
        if m < 3 {
            return 0;
        }
        let mut out = 0usize;
        let mut all_in = true;
        for k in 0..m {
            if pn.dot(poly[k]) < off {
                all_in = false;
                break;
            }
        }
        if all_in {
            continue;
        }
        for k in 0..m {
            let a = poly[k];
            let b = poly[(k + 1) % m];
            let da = pn.dot(a) - off;
            let db = pn.dot(b) - off;
            if da >= 0.0 && out < 12 {
                tmp[out] = a;
                out += 1;
            }
            if (da >= 0.0) != (db >= 0.0) && out < 12 {
                let t = da / (da - db);
                tmp[out] = a + t * (b - a);
                out += 1;
            }
        }
        poly[..out].copy_from_slice(&tmp[..out]);
        m = out;
    }
    m
}

/// The midpoint delta form factors, normalised, and their raw sum.
fn delta_table(res: usize) -> (Vec<f32>, f64) {
    let half = res / 2;
    let px = 2.0 / res as f64;
    let da = px * px;
    let mut raw = Vec::with_capacity(3 * res * res);
    for r in 0..res {
        let y = (r as f64 + 0.5) * px - 1.0;
        for c in 0..res {
            let x = (c as f64 + 0.5) * px - 1.0;
            let q = x * x + y * y + 1.0;
            raw.push(da / (PI * q * q));
        }
    }
    for _ in 0..4 {
        for r in 0..half {
            let z = (r as f64 + 0.5) * px;
            for c in 0..res {
                let y = (c as f64 + 0.5) * px - 1.0;
                let q = y * y + z * z + 1.0;
                raw.push(z * da / (PI * q * q));
            }
        }
    }
    let sum: f64 = raw.iter().sum();
    (raw.iter().map(|d| (d / sum) as f32).collect(), sum)
}

/// Builds the tree over `elems[lo..hi]` in pre-order; returns the node index.
fn build(elems: &mut [Elem], pos: &[DVec3], lo: usize, hi: usize, nodes: &mut Vec<Node>) -> usize {
    let (mut bmin, mut bmax) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
    let (mut cmin, mut cmax) = (bmin, bmax);
    for el in &elems[lo..hi] {
        let mut c = DVec3::ZERO;
        for p in el.vertices(pos) {
            bmin = bmin.min(p);
            bmax = bmax.max(p);
            c += p;
        }
        c /= el.len as f64;
        cmin = cmin.min(c);
        cmax = cmax.max(c);
    }
    let idx = nodes.len();
    nodes.push(Node {
        centre: 0.5 * (bmin + bmax),
        half: 0.5 * (bmax - bmin),
        start: lo as u32,
        count: (hi - lo) as u32,
    });
    if hi - lo <= LEAF_SIZE {
        return idx;
    }
    let ext = cmax - cmin;
    let axis = if ext.x >= ext.y && ext.x >= ext.z {
        0
    } else if ext.y >= ext.z {
        1
    } else {
        2
    };
    let key = |el: &Elem| {
        let mut c = 0.0;
        for p in el.vertices(pos) {
            c += p[axis];
        }
        c / el.len as f64
    };
    let mid = (lo + hi) / 2;
    elems[lo..hi].select_nth_unstable_by(mid - lo, |a, b| key(a).total_cmp(&key(b)));
    build(elems, pos, lo, mid, nodes);
    let right = build(elems, pos, mid, hi, nodes);
    nodes[idx].start = right as u32;
    nodes[idx].count = 0;
    idx
}

impl FormFactorMethod for Hemicube {
    fn name(&self) -> &'static str {
        "hemicube"
    }

    fn len(&self) -> usize {
        self.n
    }

    fn area(&self, i: ElementId) -> f64 {
        self.area[i.index()]
    }

    fn row(&self, i: ElementId, out: &mut [f32]) {
        self.row_stats(i, out);
    }

    /// Row j and reciprocity, `F_ij = A_j F_ji / A_i`, with the inverse areas stored (a
    /// multiplication per entry, no division).
    fn column(&self, j: ElementId, out: &mut [f32]) {
        self.row_stats(j, out);
        let Some(&aj) = self.area.get(j.index()) else {
            return;
        };
        for (f, inv) in out.iter_mut().zip(&self.inv_area) {
            if *f != 0.0 {
                *f = (aj * *f as f64 * inv) as f32;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::MeshParams;
    use crate::scene::Material;
    use crate::testing;

    fn grey() -> Material {
        Material::default_grey()
    }

    #[test]
    fn deltas_sum_to_one_and_raw_sum_converges() {
        let mut last_gap = f64::INFINITY;
        for res in [2, 4, 16, 64, 256] {
            let (d, raw) = delta_table(res);
            eprintln!("res {res}: raw sum - 1 = {:e}", raw - 1.0);
            assert_eq!(d.len(), 3 * res * res);
            let sum: f64 = d.iter().map(|&x| x as f64).sum();
            assert!((sum - 1.0).abs() < 1e-6, "res {res}: {sum}");
            // The midpoint rule over-estimates the solid-angle integral, second order.
            let gap = raw - 1.0;
            assert!(gap > 0.0 && gap < last_gap / 3.0, "res {res}: gap {gap}");
            if res >= 16 {
                let c = gap * (res * res) as f64;
                assert!(c > 0.3 && c < 0.6, "res {res}: gap {gap}");
            }
            last_gap = gap;
        }
    }

    #[test]
    fn bad_resolution_is_an_error() {
        let mesh = Mesh::subdivide(
            &testing::closed_box(DVec3::ONE, 0.5, 0.0),
            MeshParams::Coarse,
        )
        .unwrap();
        for res in [0, 1, 7, 8192] {
            let p = HemicubeParams {
                res,
                ..Default::default()
            };
            assert!(Hemicube::new(&mesh, p).is_err(), "res {res}");
        }
    }

    #[test]
    fn closed_box_rows_sum_to_one() {
        let scene = testing::closed_box(DVec3::new(1.0, 2.0, 1.5), 0.5, 0.0);
        let mesh = Mesh::subdivide(&scene, MeshParams::MaxEdge(0.3)).unwrap();
        for jitter in [None, Some(7)] {
            let hc = Hemicube::new(
                &mesh,
                HemicubeParams {
                    res: 64,
                    jitter,
                    ..Default::default()
                },
            )
            .unwrap();
            let mut row = vec![0.0; mesh.len()];
            for i in 0..mesh.len() {
                hc.row(ElementId::from(i), &mut row);
                let s: f64 = row.iter().map(|&f| f as f64).sum();
                assert!((s - 1.0).abs() < 1e-5, "row {i}: {s}");
                // Nothing on its own face.
                let own = mesh.surface[i];
                for (j, f) in row.iter().enumerate() {
                    if mesh.surface[j] == own {
                        assert_eq!(*f, 0.0);
                    }
                }
            }
        }
    }

    /// Exact form factor from a point with normal `n` to a polygon (Lambert's contour formula).
    fn point_to_polygon(x: DVec3, n: DVec3, poly: &[DVec3]) -> f64 {
        let m = poly.len();
        let mut s = 0.0;
        for k in 0..m {
            let a = (poly[k] - x).normalize();
            let b = (poly[(k + 1) % m] - x).normalize();
            let g = a.cross(b);
            let len = g.length();
            if len > 0.0 {
                s += a.dot(b).clamp(-1.0, 1.0).acos() * n.dot(g / len);
            }
        }
        (s / (2.0 * PI)).abs()
    }

    #[test]
    fn point_factor_matches_lambert_formula() {
        // A small sender under a big tilted receiver: the row entry is the point factor.
        let plane = |x: f64, y: f64| DVec3::new(x, y, 1.0 + 0.2 * x + 0.3 * y);
        let tilt = [
            plane(-1.0, -0.7),
            plane(1.3, -0.9),
            plane(1.1, 1.2),
            plane(-0.8, 1.0),
        ];
        // Facing down (towards the sender): reverse the order.
        let recv: Vec<DVec3> = tilt.iter().rev().copied().collect();
        let scene = testing::scene_from_polygons(&[
            (
                "s",
                testing::rect_z(-0.01, 0.01, -0.01, 0.01, 0.0, true),
                grey(),
            ),
            ("r", recv.clone(), grey()),
        ]);
        let mesh = Mesh::subdivide(&scene, MeshParams::Coarse).unwrap();
        let want = point_to_polygon(mesh.centroid[0], DVec3::Z, &recv);
        for (res, tol) in [(64, 0.02), (256, 0.005), (1024, 0.0015)] {
            let hc = Hemicube::new(
                &mesh,
                HemicubeParams {
                    res,
                    ..Default::default()
                },
            )
            .unwrap();
            let mut row = vec![0.0; 2];
            hc.row(ElementId(0), &mut row);
            let rel = (row[1] as f64 - want).abs() / want;
            assert!(rel < tol, "res {res}: {} vs {want}: {rel}", row[1]);
        }
    }

    #[test]
    fn back_faces_block_but_receive_nothing() {
        // Sender at z = 0 facing up; a receiver at z = 2 facing down; between them at z = 1 a
        // blocker facing up (away from... its back faces the sender).
        let s = testing::rect_z(-0.01, 0.01, -0.01, 0.01, 0.0, true);
        let r = testing::rect_z(-1.0, 1.0, -1.0, 1.0, 2.0, false);
        let b_up = testing::rect_z(-0.5, 0.5, -0.5, 0.5, 1.0, true);
        let unblocked =
            testing::scene_from_polygons(&[("s", s.clone(), grey()), ("r", r.clone(), grey())]);
        let blocked = testing::scene_from_polygons(&[
            ("s", s.clone(), grey()),
            ("r", r.clone(), grey()),
            ("b", b_up, grey()),
        ]);
        let p = HemicubeParams {
            res: 256,
            ..Default::default()
        };
        let m0 = Mesh::subdivide(&unblocked, MeshParams::Coarse).unwrap();
        let m1 = Mesh::subdivide(&blocked, MeshParams::Coarse).unwrap();
        let mut row0 = vec![0.0; 2];
        let mut row1 = vec![0.0; 3];
        Hemicube::new(&m0, p).unwrap().row(ElementId(0), &mut row0);
        Hemicube::new(&m1, p).unwrap().row(ElementId(0), &mut row1);
        let c = m0.centroid[0];
        let f_r = point_to_polygon(c, DVec3::Z, &r);
        let f_b = point_to_polygon(
            c,
            DVec3::Z,
            &testing::rect_z(-0.5, 0.5, -0.5, 0.5, 1.0, true),
        );
        assert!((row0[1] as f64 - f_r).abs() < 0.003 * f_r);
        // The blocker's back faces the sender: it receives nothing and hides its shadow.
        assert_eq!(row1[2], 0.0);
        assert!(
            (row1[1] as f64 - (f_r - f_b)).abs() < 0.005 * f_r,
            "{row1:?}"
        );
    }

    #[test]
    fn culling_changes_nothing() {
        let scene = testing::cornell_box();
        let mesh = Mesh::subdivide(&scene, MeshParams::Elements(600)).unwrap();
        let mk = |culling| {
            Hemicube::new(
                &mesh,
                HemicubeParams {
                    res: 32,
                    jitter: Some(3),
                    culling,
                    raster: Raster::Elements,
                },
            )
            .unwrap()
        };
        let (a, b) = (mk(Culling::Bvh), mk(Culling::None));
        let (mut ra, mut rb) = (vec![0.0; mesh.len()], vec![0.0; mesh.len()]);
        let mut sa = RowStats::default();
        let mut sb = RowStats::default();
        for i in (0..mesh.len()).step_by(7) {
            sa += a.row_stats(ElementId::from(i), &mut ra);
            sb += b.row_stats(ElementId::from(i), &mut rb);
            assert_eq!(ra, rb, "row {i}");
        }
        eprintln!("{sa:?}\n{sb:?}");
        assert_eq!(sa.pixels_tested, sb.pixels_tested);
        assert!(sa.elements_tested < sb.elements_tested);
    }

    /// Rows of the Cornell box (trapezoids, non-parallelogram quads, triangle grids, back faces,
    /// occluders) drawn surface by surface against element by element.
    fn surfaces_vs_elements(mesh: &Mesh, res: usize, jitter: Option<u64>) -> (f64, f64) {
        let mk = |raster| {
            Hemicube::new(
                mesh,
                HemicubeParams {
                    res,
                    jitter,
                    culling: Culling::None,
                    raster,
                },
            )
            .unwrap()
        };
        let (s, e) = (mk(Raster::Surfaces), mk(Raster::Elements));
        let n = mesh.len();
        let (mut rs, mut re) = (vec![0.0; n], vec![0.0; n]);
        let (mut worst_l1, mut worst_sum) = (0.0f64, 0.0f64);
        for i in (0..n).step_by(5) {
            s.row(ElementId::from(i), &mut rs);
            e.row(ElementId::from(i), &mut re);
            let l1: f64 = rs.iter().zip(&re).map(|(a, b)| (a - b).abs() as f64).sum();
            let sum = |r: &[f32]| r.iter().map(|&x| x as f64).sum::<f64>();
            worst_l1 = worst_l1.max(l1);
            worst_sum = worst_sum.max((sum(&rs) - sum(&re)).abs());
        }
        (worst_l1, worst_sum)
    }

    #[test]
    fn surfaces_drawn_whole_give_the_element_rows() {
        let mesh = Mesh::subdivide(&testing::cornell_box(), MeshParams::Elements(700)).unwrap();
        let hc = Hemicube::new(&mesh, HemicubeParams::default()).unwrap();
        assert_eq!(hc.surfaces.len(), mesh.surface_elements.len());
        assert!(hc.loose.is_empty());
        for (res, jitter) in [(32, None), (64, Some(11))] {
            let (l1, sum) = surfaces_vs_elements(&mesh, res, jitter);
            eprintln!("res {res}: worst row L1 difference {l1:e}, row sum {sum:e}");
            // Only pixel centres within rounding of an element edge may change hands (the
            // two ways decide ties differently); a misplaced lookup would move whole deltas
            // of ~1/res^2 on most rows.
            assert!(l1 < 5e-4, "res {res}: {l1}");
            assert!(sum < 1e-4, "res {res}: {sum}");
        }
    }

    #[test]
    fn surfaces_without_a_grid_are_drawn_element_by_element() {
        let mut mesh = Mesh::subdivide(&testing::cornell_box(), MeshParams::Elements(300)).unwrap();
        // One surface loses its grid record, another one's elements no longer match it.
        mesh.surface_grid[0] = match mesh.surface_grid[1] {
            crate::mesh::Grid::Quad { base, nu, nv } => crate::mesh::Grid::Quad {
                base,
                nu: nv,
                nv: nu,
            },
            g => g,
        };
        mesh.surface_grid.truncate(mesh.surface_elements.len() - 1);
        let p = HemicubeParams {
            res: 32,
            ..Default::default()
        };
        let hc = Hemicube::new(&mesh, p).unwrap();
        let whole = mesh.surface_elements.len() - 2;
        assert_eq!(hc.surfaces.len(), whole);
        let e = Hemicube::new(
            &mesh,
            HemicubeParams {
                raster: Raster::Elements,
                ..p
            },
        )
        .unwrap();
        let last = mesh.surface_elements.last().unwrap().len() + mesh.surface_elements[0].len();
        assert_eq!(hc.loose.len(), last);
        let n = mesh.len();
        let (mut a, mut b) = (vec![0.0; n], vec![0.0; n]);
        for i in (0..n).step_by(3) {
            hc.row(ElementId::from(i), &mut a);
            e.row(ElementId::from(i), &mut b);
            let l1: f32 = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).sum();
            assert!(l1 < 2e-3, "row {i}: {l1}");
        }
    }

    #[test]
    fn span_fill_covers_the_pixels_of_the_pixel_fill() {
        // Random convex polygons (snapped triangles and quads, either orientation, edges
        // through pixel centres included): both fills must write the same keys.
        let res = 64;
        let mut h = 12345u64;
        let mut rnd = |m: i64| {
            h = splitmix64(h);
            (h % m as u64) as i64
        };
        for case in 0..400 {
            let m = 3 + (case % 2);
            // Vertices on a circle (convex) of random centre and radius, snapped; every 4th
            // case on the pixel-centre lattice so that centres fall exactly on edges.
            let (cx, cy, rad) = (
                rnd(res as i64 * SUB),
                rnd(res as i64 * SUB),
                SUB + rnd(30 * SUB),
            );
            let mut px = [0i64; 4];
            let mut py = [0i64; 4];
            let a0 = rnd(1000) as f64 / 1000.0;
            for k in 0..m {
                let a = (a0 + k as f64 / m as f64) * 2.0 * PI;
                px[k] = cx + (rad as f64 * a.cos()) as i64;
                py[k] = cy + (rad as f64 * a.sin()) as i64;
                if case % 4 == 0 {
                    px[k] = px[k] / SUB * SUB + SUB / 2;
                    py[k] = py[k] / SUB * SUB + SUB / 2;
                }
            }
            let Some((c0, c1, r0, r1)) = pixel_box(&px, &py, m, res, res) else {
                continue;
            };
            let mut area2 = 0i64;
            for k in 0..m {
                let j = (k + 1) % m;
                area2 += px[k] * py[j] - px[j] * py[k];
            }
            if area2 == 0 {
                continue;
            }
            let sign = area2.signum();
            let (x0, y0) = (c0 * SUB + SUB / 2, r0 * SUB + SUB / 2);
            let mut edges = [Edge::ALWAYS; 4];
            for k in 0..m {
                let j = (k + 1) % m;
                let (dx, dy) = (sign * (px[j] - px[k]), sign * (py[j] - py[k]));
                edges[k] = Edge::new(dx, dy, px[k], py[k], x0, y0);
            }
            let span = RasterSpan::new(
                (c0, c1, r0, r1),
                res,
                0,
                (res / 2) as f64,
                DVec3::new(0.1, -0.2, 1.0),
                -1.0,
                7,
            );
            let mut a = vec![0u64; res * res];
            let mut b = vec![0u64; res * res];
            fill_spans(&edges, &span, &mut a);
            fill_pixels(&edges, &span, &mut b);
            assert_eq!(a, b, "case {case}: {px:?} {py:?}");
            assert!(a.iter().any(|&k| k != 0) || (c1 - c0) * (r1 - r0) < 4);
        }
    }

    #[test]
    fn reciprocity_holds_on_average() {
        // Two facing plates, fine meshes: A_1 F_12 = A_2 F_21 at the object level.
        let scene = testing::scene_from_polygons(&[
            ("a", testing::rect_z(0.0, 1.0, 0.0, 1.0, 0.0, true), grey()),
            ("b", testing::rect_z(0.2, 1.7, 0.1, 0.9, 0.6, false), grey()),
        ]);
        let mesh = Mesh::subdivide(&scene, MeshParams::MaxEdge(0.1)).unwrap();
        let hc = Hemicube::new(&mesh, HemicubeParams::default()).unwrap();
        let m = hc.matrix(u128::MAX, &crate::progress::NoProgress).unwrap();
        let obj = |e: usize| mesh.object(ElementId::from(e)).index();
        let mut flux = [0.0f64; 2];
        for i in 0..mesh.len() {
            for j in 0..mesh.len() {
                if obj(i) != obj(j) {
                    flux[obj(i)] += mesh.area[i] * m.get(i, j) as f64;
                }
            }
        }
        assert!((flux[0] - flux[1]).abs() < 0.01 * flux[0], "{flux:?}");
    }
}
