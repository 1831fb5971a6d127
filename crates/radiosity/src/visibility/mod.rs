//! Ray queries against the scene's triangles: any-hit occlusion and closest hit, one at a time
//! or batched in parallel. Independent of the form-factor code so Monte Carlo methods and the
//! renderer can cast rays directly.
//!
//! Every triangle carries an id (the element or surface it belongs to); queries can ignore up to
//! two ids, which is how a ray leaving an element never hits the element it leaves from.
//!
//! PLACEHOLDER: brute force over all triangles; the BVH replaces it.

use glam::{DVec3, Vec3};
use rayon::prelude::*;

/// A ray with a parametric range `(0, tmax)`; `dir` need not be normalised.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    /// Origin.
    pub origin: Vec3,
    /// Direction.
    pub dir: Vec3,
    /// Largest parameter counted as a hit (exclusive).
    pub tmax: f32,
}

impl Ray {
    /// The segment from `a` to `b` (parameter 1 at `b`).
    pub fn segment(a: DVec3, b: DVec3) -> Ray {
        Ray {
            origin: a.as_vec3(),
            dir: (b - a).as_vec3(),
            tmax: 1.0,
        }
    }
}

/// A closest hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// The id of the triangle hit (element or surface).
    pub id: u32,
    /// Index of the triangle in the build input.
    pub triangle: u32,
    /// Ray parameter.
    pub t: f32,
    /// Barycentric coordinate of vertex 1.
    pub u: f32,
    /// Barycentric coordinate of vertex 2.
    pub v: f32,
}

/// An id no triangle has: ignore nothing.
pub const NO_ID: u32 = u32::MAX;

/// The ray-query structure.
#[derive(Clone, Debug)]
pub struct Visibility {
    tris: Vec<[Vec3; 3]>,
    ids: Vec<u32>,
}

impl Visibility {
    /// Builds over triangles, each with an id.
    pub fn build(triangles: &[[DVec3; 3]], ids: &[u32]) -> Self {
        assert_eq!(triangles.len(), ids.len());
        Visibility {
            tris: triangles
                .iter()
                .map(|t| [t[0].as_vec3(), t[1].as_vec3(), t[2].as_vec3()])
                .collect(),
            ids: ids.to_vec(),
        }
    }

    /// Number of triangles.
    pub fn len(&self) -> usize {
        self.tris.len()
    }

    /// Whether there are no triangles.
    pub fn is_empty(&self) -> bool {
        self.tris.is_empty()
    }

    /// Whether any triangle whose id is not in `ignore` is hit at a parameter in `(0, tmax)`.
    pub fn occluded(&self, ray: &Ray, ignore: [u32; 2]) -> bool {
        self.tris.iter().zip(&self.ids).any(|(t, &id)| {
            id != ignore[0]
                && id != ignore[1]
                && intersect(ray, t).is_some_and(|(tt, _, _)| tt > 0.0 && tt < ray.tmax)
        })
    }

    /// The nearest triangle whose id is not `ignore`, hit at a parameter in `(0, tmax)`.
    pub fn closest_hit(&self, ray: &Ray, ignore: u32) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        for (k, (t, &id)) in self.tris.iter().zip(&self.ids).enumerate() {
            if id == ignore {
                continue;
            }
            if let Some((tt, u, v)) = intersect(ray, t) {
                if tt > 0.0 && tt < best.map_or(ray.tmax, |b| b.t) {
                    best = Some(Hit {
                        id,
                        triangle: k as u32,
                        t: tt,
                        u,
                        v,
                    });
                }
            }
        }
        best
    }

    /// Whether any triangle whose id is not in `ignore` is not entirely outside one of the
    /// planes (a plane `(n, d)` keeps points with `n . x + d >= 0`). Conservative.
    pub fn any_in_convex(&self, planes: &[glam::DVec4], ignore: [u32; 2]) -> bool {
        let mut out = Vec::new();
        self.collect_in_convex(planes, ignore, &mut out);
        !out.is_empty()
    }

    /// Indices (build order) of the triangles [`Self::any_in_convex`] would report.
    pub fn collect_in_convex(&self, planes: &[glam::DVec4], ignore: [u32; 2], out: &mut Vec<u32>) {
        out.clear();
        for (k, (t, &id)) in self.tris.iter().zip(&self.ids).enumerate() {
            if id == ignore[0] || id == ignore[1] {
                continue;
            }
            let outside = planes.iter().any(|pl| {
                t.iter()
                    .all(|v| pl.truncate().dot(v.as_dvec3()) + pl.w < 0.0)
            });
            if !outside {
                out.push(k as u32);
            }
        }
    }

    /// [`Self::occluded`] for many rays in parallel.
    pub fn occluded_batch(&self, rays: &[Ray], ignore: &[[u32; 2]], out: &mut [bool]) {
        out.par_iter_mut()
            .zip(rays.par_iter().zip(ignore.par_iter()))
            .for_each(|(o, (r, ig))| *o = self.occluded(r, *ig));
    }

    /// [`Self::closest_hit`] for many rays in parallel.
    pub fn closest_hit_batch(&self, rays: &[Ray], ignore: &[u32], out: &mut [Option<Hit>]) {
        out.par_iter_mut()
            .zip(rays.par_iter().zip(ignore.par_iter()))
            .for_each(|(o, (r, ig))| *o = self.closest_hit(r, *ig));
    }
}

/// Möller-Trumbore (placeholder).
fn intersect(ray: &Ray, t: &[Vec3; 3]) -> Option<(f32, f32, f32)> {
    let e1 = t[1] - t[0];
    let e2 = t[2] - t[0];
    let p = ray.dir.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-20 {
        return None;
    }
    let inv = 1.0 / det;
    let s = ray.origin - t[0];
    let u = s.dot(p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = ray.dir.dot(q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    Some((e2.dot(q) * inv, u, v))
}
