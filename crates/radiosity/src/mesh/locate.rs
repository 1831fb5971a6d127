//! Point location: the element of a surface that holds a point of that surface, found from the
//! surface's [`Grid`] in O(1) (no search, no per-element structure).
//!
//! This is what lets ray casting run against a BVH over the *unmeshed* surfaces (a few
//! triangles per surface, whatever the mesh size) and still report elements: a closest hit
//! gives the surface and the hit point, and [`Locator::element`] maps the point to the element.
//!
//! - Quads (`Grid::Quad`): the grid is bilinear in the four corners,
//!   `p(u, v) = c0 + u e + v f + u v g` with `e = c1 - c0`, `f = c3 - c0`,
//!   `g = c0 - c1 + c2 - c3`. Crossing with the normal gives one quadratic in `v`,
//!   `k2 v^2 + k1 v + k0 = 0` (`k2 = n.(g x f)`, `k1 = n.(e x f) + n.(h x g)`,
//!   `k0 = n.(h x e)`, `h = p - c0`; the parts without `h` precomputed), then `u` by least
//!   squares from `h - v f = u (e + v g)`. A parallelogram (`g = 0`: every rectangle) is
//!   solved like a triangle, by its inverse Gram matrix. The cell is
//!   `(floor(u nu), floor(v nv))`, clamped to the grid.
//! - Triangles (`Grid::Tri`): `p = c0 + a (c1 - c0) + b (c2 - c0)` solved with the inverse Gram
//!   matrix (precomputed); cell `(floor(a n), floor(b n))`, the upright or the inverted triangle
//!   of the cell by `frac(a n) + frac(b n) > 1`.
//!
//! Points off the surface are projected onto its plane; points outside it map to the nearest
//! border cell. Cost: about 30 flops a point (15 for parallelograms and triangles). Memory: under
//! 200 bytes a surface.

use super::{Grid, Mesh};
use crate::ids::{ElementId, SurfaceId};
use glam::DVec3;

/// Per-surface data for [`Locator::element`].
#[derive(Clone, Copy, Debug)]
enum Cell {
    Quad {
        c0: DVec3,
        /// The bilinear map and its inverse's constant parts.
        bl: Bilinear,
        nu: u32,
        nv: u32,
    },
    /// A quad with `g = 0` (a parallelogram: every rectangle): `(u, v)` by the inverse Gram
    /// matrix, as for triangles (no quadratic, no division a point).
    Parallelogram {
        c0: DVec3,
        ru: DVec3,
        rv: DVec3,
        nu: u32,
        nv: u32,
    },
    Tri {
        c0: DVec3,
        /// Rows of the inverse Gram matrix applied to the edge vectors: `a = ra . h`,
        /// `b = rb . h`.
        ra: DVec3,
        rb: DVec3,
        n: u32,
    },
}

/// Maps points of a surface to its elements. Built once per mesh ([`Locator::new`]).
#[derive(Clone, Debug)]
pub struct Locator {
    cells: Vec<Cell>,
    first: Vec<u32>,
}

impl Locator {
    /// The locator of a mesh; `None` when a surface has no grid (a mesh built by other means).
    pub fn new(mesh: &Mesh) -> Option<Locator> {
        if mesh.surface_grid.len() != mesh.surface_polys.len() {
            return None;
        }
        let mut cells = Vec::with_capacity(mesh.surface_grid.len());
        let mut first = Vec::with_capacity(mesh.surface_grid.len());
        for (s, grid) in mesh.surface_grid.iter().enumerate() {
            let (idx, k) = grid.corners();
            let c = |m: usize| mesh.positions[idx[m] as usize];
            let cell = match *grid {
                Grid::Quad { nu, nv, .. } if k == 4 => {
                    let (c0, c1, c2, c3) = (c(0), c(1), c(2), c(3));
                    let n = crate::geometry::normal(&[c0, c1, c2, c3]);
                    let (e, f, g) = (c1 - c0, c3 - c0, c0 - c1 + c2 - c3);
                    let scale = e.length() + f.length();
                    if g.length() <= 1e-12 * scale {
                        if let Some((ru, rv)) = inverse_gram(e, f) {
                            cells.push(Cell::Parallelogram { c0, ru, rv, nu, nv });
                            first.push(mesh.surface_elements[s].start);
                            continue;
                        }
                    }
                    Cell::Quad {
                        c0,
                        bl: Bilinear::new(e, f, g, n),
                        nu,
                        nv,
                    }
                }
                Grid::Tri { n, .. } => {
                    let c0 = c(0);
                    let (ra, rb) = inverse_gram(c(1) - c0, c(2) - c0)?;
                    Cell::Tri { c0, ra, rb, n }
                }
                Grid::Quad { .. } => return None,
            };
            cells.push(cell);
            first.push(mesh.surface_elements[s].start);
        }
        Some(Locator { cells, first })
    }

    /// The element of `surface` that holds `p` (a point on the surface).
    #[inline(always)]
    pub fn element(&self, surface: SurfaceId, p: DVec3) -> ElementId {
        let s = surface.index();
        let local = match self.cells[s] {
            Cell::Quad { c0, bl, nu, nv } => {
                let (u, v) = bl.inverse(p - c0);
                let i = cell_index(u, nu);
                let j = cell_index(v, nv);
                Grid::quad_cell(nu as usize, i, j)
            }
            Cell::Parallelogram { c0, ru, rv, nu, nv } => {
                let h = p - c0;
                let i = cell_index(ru.dot(h), nu);
                let j = cell_index(rv.dot(h), nv);
                Grid::quad_cell(nu as usize, i, j)
            }
            Cell::Tri { c0, ra, rb, n } => {
                let h = p - c0;
                let a = ra.dot(h) * n as f64;
                let b = rb.dot(h) * n as f64;
                tri_local(a, b, n as usize)
            }
        };
        ElementId(self.first[s] + local as u32)
    }
}

/// The rows `(ra, rb)` with `a = ra . h`, `b = rb . h` for `h = a d1 + b d2` (the inverse Gram
/// matrix applied to the edges); `None` for degenerate edges.
fn inverse_gram(d1: DVec3, d2: DVec3) -> Option<(DVec3, DVec3)> {
    let (g11, g12, g22) = (d1.dot(d1), d1.dot(d2), d2.dot(d2));
    let det = g11 * g22 - g12 * g12;
    if !(det.is_finite() && det > 0.0) {
        return None;
    }
    let inv = 1.0 / det;
    Some(((g22 * d1 - g12 * d2) * inv, (g11 * d2 - g12 * d1) * inv))
}

/// `floor(t n)` clamped to `0..n`.
#[inline]
fn cell_index(t: f64, n: u32) -> usize {
    // Truncation is floor for x >= 0 (`floor` is a libm call on baseline x86_64); NaN and
    // negatives go to 0; clamped as a float, then converted through i64 (one instruction;
    // f64 -> usize takes a branch for values past 2^63).
    let x = t * n as f64;
    if x >= 0.0 {
        x.min((n - 1) as f64) as i64 as usize
    } else {
        0
    }
}

/// The cell of grid coordinates `(a, b)` (in units of cells) of an `n` triangle grid.
#[inline]
fn tri_local(a: f64, b: f64, n: usize) -> usize {
    let a = if a.is_finite() { a.max(0.0) } else { 0.0 };
    let b = if b.is_finite() { b.max(0.0) } else { 0.0 };
    // `a, b >= 0`: truncation is floor.
    let mut ib = (b as usize).min(n - 1);
    let mut ia = (a as usize).min(n - 1 - ib);
    let (fa, fb) = (a - ia as f64, b - ib as f64);
    let mut down = fa + fb > 1.0 && ia + ib + 1 < n;
    if ia + ib > n - 1 {
        // Outside the far edge: the nearest cell of the last diagonal.
        ib = ib.min(n - 1);
        ia = n - 1 - ib;
        down = false;
    }
    Grid::tri_cell(n, ia, ib, down)
}

/// The bilinear map `h(u, v) = u e + v f + u v g` of a planar quad (normal `n`) with what its
/// inverse needs precomputed: crossing `h = ...` with the normal gives
/// `k2 v^2 + k1 v + k0 = 0` with `k2 = n.(g x f)`, `k1 = n.(e x f) + h.(g x n)`,
/// `k0 = h.(e x n)` (triple products rotated so that only two dot products depend on `h`).
#[derive(Clone, Copy, Debug)]
struct Bilinear {
    e: DVec3,
    f: DVec3,
    g: DVec3,
    k2: f64,
    k1c: f64,
    gn: DVec3,
    en: DVec3,
}

impl Bilinear {
    fn new(e: DVec3, f: DVec3, g: DVec3, n: DVec3) -> Bilinear {
        Bilinear {
            e,
            f,
            g,
            k2: n.dot(g.cross(f)),
            k1c: n.dot(e.cross(f)),
            gn: g.cross(n),
            en: e.cross(n),
        }
    }

    /// `(u, v)` with `u e + v f + u v g = h`, for `h` in the quad's plane.
    #[inline]
    fn inverse(&self, h: DVec3) -> (f64, f64) {
        let Bilinear { e, f, g, k2, .. } = *self;
        let k1 = self.k1c + h.dot(self.gn);
        let k0 = h.dot(self.en);
        let v = if k2.abs() <= 1e-9 * k1.abs() {
            -k0 / k1
        } else {
            let w = (k1 * k1 - 4.0 * k0 * k2).max(0.0).sqrt();
            // Stable roots: q / k2 and k0 / q; the one nearer [0, 1].
            let q = -0.5 * (k1 + w.copysign(k1));
            let (r1, r2) = (q / k2, k0 / q);
            let dist = |t: f64| {
                if t.is_nan() {
                    f64::INFINITY
                } else {
                    (t - t.clamp(0.0, 1.0)).abs()
                }
            };
            if dist(r1) <= dist(r2) {
                r1
            } else {
                r2
            }
        };
        // h - v f = u (e + v g): u by least squares (no component pick, one division).
        let d = e + g * v;
        let u = (h - f * v).dot(d) / d.length_squared();
        (u, v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::MeshParams;
    use crate::sampling::{point_on_polygon, Rng};

    #[test]
    fn cell_index_clamps_out_of_range_values() {
        assert_eq!(cell_index(f64::NAN, 8), 0);
        assert_eq!(cell_index(-0.5, 8), 0);
        assert_eq!(cell_index(f64::NEG_INFINITY, 8), 0);
        assert_eq!(cell_index(f64::INFINITY, 8), 7);
        assert_eq!(cell_index(1e300, 8), 7);
        assert_eq!(cell_index(1.0, 8), 7);
        assert_eq!(cell_index(0.999, 8), 7);
        assert_eq!(cell_index(0.5, 8), 4);
        assert_eq!(cell_index(0.0, 8), 0);
    }

    /// Every random point of every element of a mesh with skewed quads and triangles maps back
    /// to that element.
    #[test]
    fn every_point_finds_its_element() {
        let mut scene = crate::testing::cornell_box();
        // A skewed (non-parallelogram) planar quad and a sliver triangle.
        let o = crate::ids::ObjectId(0);
        let m = crate::ids::MaterialId(0);
        scene.add_polygon(
            &[
                DVec3::new(0.0, 0.0, 0.0),
                DVec3::new(3.0, 0.0, 0.3),
                DVec3::new(2.5, 1.5, 0.25),
                DVec3::new(0.3, 1.0, 0.03),
            ],
            o,
            m,
            0,
        );
        scene.add_polygon(
            &[
                DVec3::new(0.0, 0.0, 5.0),
                DVec3::new(4.0, 0.1, 5.0),
                DVec3::new(0.5, 0.3, 5.0),
            ],
            o,
            m,
            0,
        );
        let skewed = scene.surfaces.len() - 2;
        assert_eq!(
            scene.surfaces[skewed].vertices.len(),
            4,
            "the skewed quad stays a quad"
        );
        for params in [MeshParams::Coarse, MeshParams::Elements(3000)] {
            let mesh = Mesh::subdivide(&scene, params).unwrap();
            let loc = Locator::new(&mesh).unwrap();
            // Both quad paths are exercised: the box's rectangles and the skewed quad.
            assert!(matches!(loc.cells[skewed], Cell::Quad { .. }));
            assert!(matches!(loc.cells[1], Cell::Parallelogram { .. }));
            let mut rng = Rng::new(3);
            for e in 0..mesh.len() {
                let id = ElementId::from(e);
                let poly = mesh.polygon(id);
                for _ in 0..4 {
                    // Stay off the element's border, where neighbours tie.
                    let u = 0.02 + 0.96 * rng.next_f64();
                    let w = 0.02 + 0.96 * rng.next_f64();
                    let p = point_on_polygon(poly.vertices(), u, w);
                    assert_eq!(loc.element(mesh.surface[e], p), id, "element {e}, {p}");
                }
            }
        }
    }
}
