//! Brute-force reference for [`super::Visibility`]: every query tests every triangle, with the
//! same watertight triangle test (`tri.rs`) as the BVH. Cost O(n) per query; for tests and for
//! tiny scenes only.

use super::tri::{intersect, pack, PreparedRay};
use super::{Hit, Ray, NO_ID};
use glam::{DVec3, DVec4};

/// Brute-force ray queries over a triangle list.
#[derive(Clone, Debug)]
pub struct BruteForce {
    tris: Vec<[f32; 9]>,
    tris64: Vec<[DVec3; 3]>,
    ids: Vec<u32>,
}

#[inline]
fn ignored(id: u32, ignore: [u32; 2]) -> bool {
    (id == ignore[0] || id == ignore[1]) && id != NO_ID
}

impl BruteForce {
    /// Stores the triangles with their ids (pairs beyond the shorter list are dropped).
    pub fn build(triangles: &[[DVec3; 3]], ids: &[u32]) -> Self {
        let n = triangles.len().min(ids.len());
        BruteForce {
            tris: triangles[..n].iter().map(pack).collect(),
            tris64: triangles[..n].to_vec(),
            ids: ids[..n].to_vec(),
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
        let r = PreparedRay::new(ray.origin, ray.dir, ray.tmax);
        self.tris.iter().zip(&self.ids).any(|(t, &id)| {
            !ignored(id, ignore)
                && t.iter().all(|c| c.is_finite())
                && intersect(&r, t, r.tmax).is_some()
        })
    }

    /// The nearest triangle whose id is not `ignore` (first in input order on ties).
    pub fn closest_hit(&self, ray: &Ray, ignore: u32) -> Option<Hit> {
        let r = PreparedRay::new(ray.origin, ray.dir, ray.tmax);
        let mut best: Option<Hit> = None;
        for (k, (t, &id)) in self.tris.iter().zip(&self.ids).enumerate() {
            if ignored(id, [ignore, ignore]) || !t.iter().all(|c| c.is_finite()) {
                continue;
            }
            if let Some((tt, u, v)) = intersect(&r, t, best.map_or(r.tmax, |b| b.t)) {
                best = Some(Hit {
                    id,
                    triangle: k as u32,
                    t: tt,
                    u,
                    v,
                });
            }
        }
        best
    }

    /// Triangle indices (input order) not ignored and not entirely outside one plane.
    pub fn collect_in_convex(&self, planes: &[DVec4], ignore: [u32; 2], out: &mut Vec<u32>) {
        for (k, (t, &id)) in self.tris64.iter().zip(&self.ids).enumerate() {
            let finite = self.tris[k].iter().all(|c| c.is_finite());
            if finite && !ignored(id, ignore) && !super::bvh::triangle_outside(t, planes) {
                out.push(k as u32);
            }
        }
    }
}
