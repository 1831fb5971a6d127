//! `adaptive`: analytic form factors with adaptively refined visibility.
//!
//! Method: as [`super::exact`] (closed-form unoccluded factor times a ray-traced visible
//! fraction), but where visibility is partial (some rays blocked, some not), or the pair may be
//! occluded and is close relative to its size, the larger of the two elements is split into four
//! and the pair's factor becomes the sum over the children, each child pair with its own exact
//! unoccluded factor and its own visibility estimate. Refinement stops where two successive
//! levels agree within `tolerance` (relative to the pair's unoccluded factor) or at `max_depth`
//! (in the spirit of Walton's View3D adaptive integration, NISTIR 6925, 2002, and of the
//! subdivision of Wallace, Elmquist & Haines 1989).
//!
//! Parameters: `tolerance` (default 1e-3), `max_depth` (default 4 levels, up to 4^4 = 256
//! sub-pairs), `rays_per_side` (default 2: 16 rays per sub-pair), `seed`. Cost: like `exact` for
//! pairs without partial visibility; up to 4^depth times more for shadow boundaries. Limits:
//! visibility of a sub-pair is still sampled; a dense matrix needs 4 n^2 bytes.

use super::exact::pair_key;
use super::shaft::{self, Occluders, Scratch};
use super::{analytic, FormFactorMatrix, FormFactorMethod};
use crate::error::Result;
use crate::geometry;
use crate::ids::ElementId;
use crate::mesh::{Mesh, Poly};
use crate::progress::Progress;
use crate::sampling::mix64;
use glam::DVec3;

/// Parameters of [`Adaptive`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdaptiveParams {
    /// Two refinement levels agreeing within this fraction of the unoccluded factor stop it.
    pub tolerance: f64,
    /// Deepest refinement level.
    pub max_depth: u32,
    /// Stratified points per element side for each visibility estimate.
    pub rays_per_side: usize,
    /// Seed of the jittered samples.
    pub seed: u64,
    /// Whether to account for occlusion at all.
    pub occlusion: bool,
}

impl Default for AdaptiveParams {
    fn default() -> Self {
        AdaptiveParams {
            tolerance: 1e-3,
            max_depth: 4,
            rays_per_side: 3,
            seed: 0,
            occlusion: true,
        }
    }
}

/// The `adaptive` form-factor method.
pub struct Adaptive<'a> {
    mesh: &'a Mesh,
    occ: &'a Occluders,
    params: AdaptiveParams,
}

impl<'a> Adaptive<'a> {
    /// The method over a mesh and its occluders.
    pub fn new(mesh: &'a Mesh, occ: &'a Occluders, params: AdaptiveParams) -> Self {
        Adaptive { mesh, occ, params }
    }

    /// G = A_i F_ij for one pair (symmetric).
    pub fn pair(&self, i: ElementId, j: ElementId, s: &mut Scratch) -> f64 {
        let (a, b) = if i <= j { (i, j) } else { (j, i) };
        self.pair_ordered(a, b, s)
    }

    fn pair_ordered(&self, a: ElementId, b: ElementId, s: &mut Scratch) -> f64 {
        if a == b {
            return 0.0;
        }
        // Occluder ids: the surface, or both sides of a two-sided one.
        let (sa, sb) = (self.mesh.occluder(a), self.mesh.occluder(b));
        if sa == sb {
            return 0.0;
        }
        let p = self.mesh.polygon(a);
        let q = self.mesh.polygon(b);
        let ignore = [sa, sb];
        refine(
            self.occ,
            &p,
            &q,
            ignore,
            &self.params,
            pair_key(a, b, self.params.seed),
            0,
            s,
        )
    }
}

/// One level's estimate: (unoccluded G, visible fraction, may be occluded).
fn estimate(
    occ: &Occluders,
    p: &Poly,
    q: &Poly,
    ignore: [u32; 2],
    params: &AdaptiveParams,
    key: u64,
    s: &mut Scratch,
) -> (f64, f64, bool) {
    let g = analytic::polygon_to_polygon(p.vertices(), q.vertices());
    if g <= 0.0 {
        return (0.0, 1.0, false);
    }
    if !params.occlusion || !shaft::may_be_occluded(occ, p.vertices(), q.vertices(), ignore, s) {
        return (g, 1.0, false);
    }
    let v = shaft::visible_fraction(
        occ,
        p.vertices(),
        q.vertices(),
        params.rays_per_side,
        key,
        s,
    );
    (g, v, true)
}

#[allow(clippy::too_many_arguments)]
fn refine(
    occ: &Occluders,
    p: &Poly,
    q: &Poly,
    ignore: [u32; 2],
    params: &AdaptiveParams,
    key: u64,
    depth: u32,
    s: &mut Scratch,
) -> f64 {
    let (g, v, maybe) = estimate(occ, p, q, ignore, params, key, s);
    if !maybe {
        return g;
    }
    refine_from(occ, p, q, ignore, params, key, depth, g, v, s)
}

#[allow(clippy::too_many_arguments)]
fn refine_from(
    occ: &Occluders,
    p: &Poly,
    q: &Poly,
    ignore: [u32; 2],
    params: &AdaptiveParams,
    key: u64,
    depth: u32,
    g: f64,
    v: f64,
    s: &mut Scratch,
) -> f64 {
    let level0 = g * v;
    if depth >= params.max_depth {
        return level0;
    }
    let partial = v > 0.0 && v < 1.0;
    let size = geometry::longest_edge(p.vertices()).max(geometry::longest_edge(q.vertices()));
    let dist = geometry::centroid(p.vertices()).distance(geometry::centroid(q.vertices()));
    let close = size > 0.5 * dist;
    if !partial && !close {
        return level0;
    }
    // Split the larger polygon.
    let split_p = geometry::area(p.vertices()) >= geometry::area(q.vertices());
    let children = split4(if split_p { p } else { q });
    let mut est = [(0.0, 1.0, false); 4];
    let mut level1 = 0.0;
    for (c, child) in children.iter().enumerate() {
        let ck = mix64(key ^ (c as u64 + 1).wrapping_mul(0x51_7cc1_b727_220a));
        let (a, b) = if split_p { (child, q) } else { (p, child) };
        est[c] = estimate(occ, a, b, ignore, params, ck, s);
        level1 += est[c].0 * est[c].1;
    }
    if (level1 - level0).abs() <= params.tolerance * g {
        return level1;
    }
    let mut total = 0.0;
    for (c, child) in children.iter().enumerate() {
        let ck = mix64(key ^ (c as u64 + 1).wrapping_mul(0x51_7cc1_b727_220a));
        let (a, b) = if split_p { (child, q) } else { (p, child) };
        let (gc, vc, maybe) = est[c];
        total += if maybe {
            refine_from(occ, a, b, ignore, params, ck, depth + 1, gc, vc, s)
        } else {
            gc
        };
    }
    total
}

/// Splits a triangle or quad into four of its kind.
pub fn split4(p: &Poly) -> [Poly; 4] {
    let v = &p.v;
    let mid = |a: DVec3, b: DVec3| 0.5 * (a + b);
    if p.len == 4 {
        let (m01, m12, m23, m30) = (
            mid(v[0], v[1]),
            mid(v[1], v[2]),
            mid(v[2], v[3]),
            mid(v[3], v[0]),
        );
        let c = 0.25 * (v[0] + v[1] + v[2] + v[3]);
        [
            Poly::from_slice(&[v[0], m01, c, m30]),
            Poly::from_slice(&[m01, v[1], m12, c]),
            Poly::from_slice(&[c, m12, v[2], m23]),
            Poly::from_slice(&[m30, c, m23, v[3]]),
        ]
    } else {
        let (m01, m12, m20) = (mid(v[0], v[1]), mid(v[1], v[2]), mid(v[2], v[0]));
        [
            Poly::from_slice(&[v[0], m01, m20]),
            Poly::from_slice(&[m01, v[1], m12]),
            Poly::from_slice(&[m20, m12, v[2]]),
            Poly::from_slice(&[m01, m12, m20]),
        ]
    }
}

impl FormFactorMethod for Adaptive<'_> {
    fn name(&self) -> &'static str {
        "adaptive"
    }

    fn len(&self) -> usize {
        self.mesh.len()
    }

    fn area(&self, i: ElementId) -> f64 {
        self.mesh.area[i.index()]
    }

    fn row(&self, i: ElementId, out: &mut [f32]) {
        super::exact::symmetric_row(self.mesh, i, out, |a, b, s| self.pair_ordered(a, b, s));
    }

    fn matrix(&self, limit_bytes: u128, progress: &dyn Progress) -> Result<FormFactorMatrix> {
        super::exact::symmetric_matrix(self.mesh, limit_bytes, progress, |a, b, s| {
            self.pair_ordered(a, b, s)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_keeps_area_and_orientation() {
        let q = Poly::from_slice(&[
            DVec3::ZERO,
            DVec3::new(2.0, 0.0, 0.0),
            DVec3::new(2.0, 1.0, 0.0),
            DVec3::new(0.0, 1.0, 0.0),
        ]);
        let t = Poly::from_slice(&[DVec3::ZERO, DVec3::X, DVec3::Y]);
        for p in [q, t] {
            let kids = split4(&p);
            let a: f64 = kids.iter().map(|k| geometry::area(k.vertices())).sum();
            assert!((a - geometry::area(p.vertices())).abs() < 1e-12);
            for k in &kids {
                assert!(geometry::normal(k.vertices()).dot(DVec3::Z) > 0.999);
            }
        }
    }
}
