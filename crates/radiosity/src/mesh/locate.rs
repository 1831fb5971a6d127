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
//!   `k0 = n.(h x e)`, `h = p - c0`), linear for a parallelogram; then `u` from one component.
//!   The cell is `(floor(u nu), floor(v nv))`, clamped to the grid.
//! - Triangles (`Grid::Tri`): `p = c0 + a (c1 - c0) + b (c2 - c0)` solved with the inverse Gram
//!   matrix (precomputed); cell `(floor(a n), floor(b n))`, the upright or the inverted triangle
//!   of the cell by `frac(a n) + frac(b n) > 1`.
//!
//! Points off the surface are projected onto its plane; points outside it map to the nearest
//! border cell. Cost: about 30 flops a point. Memory: 136 bytes a surface.

use super::{Grid, Mesh};
use crate::ids::{ElementId, SurfaceId};
use glam::DVec3;

/// Per-surface data for [`Locator::element`].
#[derive(Clone, Copy, Debug)]
enum Cell {
    Quad {
        c0: DVec3,
        e: DVec3,
        f: DVec3,
        g: DVec3,
        n: DVec3,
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
                    Cell::Quad {
                        c0,
                        e: c1 - c0,
                        f: c3 - c0,
                        g: c0 - c1 + c2 - c3,
                        n,
                        nu,
                        nv,
                    }
                }
                Grid::Tri { n, .. } => {
                    let (c0, d1, d2) = (c(0), c(1) - c(0), c(2) - c(0));
                    let (g11, g12, g22) = (d1.dot(d1), d1.dot(d2), d2.dot(d2));
                    let det = g11 * g22 - g12 * g12;
                    if !(det.is_finite() && det > 0.0) {
                        return None;
                    }
                    let inv = 1.0 / det;
                    Cell::Tri {
                        c0,
                        ra: (g22 * d1 - g12 * d2) * inv,
                        rb: (g11 * d2 - g12 * d1) * inv,
                        n,
                    }
                }
                Grid::Quad { .. } => return None,
            };
            cells.push(cell);
            first.push(mesh.surface_elements[s].start);
        }
        Some(Locator { cells, first })
    }

    /// The element of `surface` that holds `p` (a point on the surface).
    #[inline]
    pub fn element(&self, surface: SurfaceId, p: DVec3) -> ElementId {
        let s = surface.index();
        let local = match self.cells[s] {
            Cell::Quad {
                c0,
                e,
                f,
                g,
                n,
                nu,
                nv,
            } => {
                let (u, v) = inverse_bilinear(p - c0, e, f, g, n);
                let i = cell_index(u, nu);
                let j = cell_index(v, nv);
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

/// `floor(t n)` clamped to `0..n`.
#[inline]
fn cell_index(t: f64, n: u32) -> usize {
    let x = (t * n as f64).floor();
    if x.is_nan() || x < 0.0 {
        0
    } else {
        (x as usize).min(n as usize - 1)
    }
}

/// The cell of grid coordinates `(a, b)` (in units of cells) of an `n` triangle grid.
#[inline]
fn tri_local(a: f64, b: f64, n: usize) -> usize {
    let a = if a.is_finite() { a.max(0.0) } else { 0.0 };
    let b = if b.is_finite() { b.max(0.0) } else { 0.0 };
    let mut ib = (b.floor() as usize).min(n - 1);
    let mut ia = (a.floor() as usize).min(n - 1 - ib);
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

/// `(u, v)` with `c0 + u e + v f + u v g = c0 + h`, for `h` in the quad's plane (normal `n`).
#[inline]
fn inverse_bilinear(h: DVec3, e: DVec3, f: DVec3, g: DVec3, n: DVec3) -> (f64, f64) {
    let cross = |a: DVec3, b: DVec3| n.dot(a.cross(b));
    let k2 = cross(g, f);
    let k1 = cross(e, f) + cross(h, g);
    let k0 = cross(h, e);
    let v = if k2.abs() <= 1e-9 * k1.abs() {
        -k0 / k1
    } else {
        let w = (k1 * k1 - 4.0 * k0 * k2).max(0.0).sqrt();
        // Stable roots: q / k2 and k0 / q.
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
    // u from the component where e + g v is largest.
    let d = e + g * v;
    let r = h - f * v;
    let a = d.abs();
    let u = if a.x >= a.y && a.x >= a.z {
        r.x / d.x
    } else if a.y >= a.z {
        r.y / d.y
    } else {
        r.z / d.z
    };
    (u, v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::MeshParams;
    use crate::sampling::{point_on_polygon, Rng};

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
