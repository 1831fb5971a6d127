//! `exact`: analytic element-to-element form factors with ray-traced visibility.
//!
//! Method: the unoccluded factor of every pair comes from the closed-form double contour
//! integral (Stokes; see [`super::analytic`]), exact to near rounding. Where the scene can
//! occlude the pair (a surface that is not entirely outside the shaft between the two elements,
//! see [`super::shaft`]), the factor is multiplied by the kernel-weighted visible fraction of
//! `rays_per_side^2 x rays_per_side^2` shadow rays between jittered stratified points of the two
//! elements (Wallace, Elmquist & Haines 1989). Pairs with nothing in their shaft cast no ray.
//!
//! Each unordered pair is evaluated once, as G = A_i F_ij, so reciprocity A_i F_ij = A_j F_ji
//! holds to the rounding of the stored `f32`, and 0 <= F_ij <= unoccluded F_ij always.
//!
//! Parameters: `rays_per_side` (default 2: 16 rays for a pair that may be occluded), `seed`
//! (default 0), `occlusion` (default true; false gives the unoccluded factors, for convex
//! enclosures). Cost: O(n^2) pairs, each one analytic evaluation plus a shaft test, and rays
//! only for pairs that may be occluded. Limits: partial visibility is sampled, not refined (use
//! `adaptive` for that); a dense matrix needs 4 n^2 bytes.
//!
//! The shaft test runs on per-element masks built on first use ([`shaft::PairCuller`]; the
//! same candidates as the BVH query, so the same factors). Measured with callgrind on
//! `view-factors --elements 2000 --group-by element` (Cornell, one thread): 57.4 G instructions
//! before the masks and the cheaper hull, cubature and ray loops, 35.5 G after, with the same
//! matrix to the bit at 2,003 elements. At 9,995 elements, 2 threads, on a machine shared with
//! other builds (so CPU time is the fair figure): 87 s of CPU before, 55 s after (wall 74 s and
//! 44 s back to back at load 3; 30.1 s once at load 1.4); the factors differ by at most 2 f32
//! ulps (relative 2.1e-7, from the cubature order table and its rounding).
//! Time then goes to shadow rays (~30%), the hull planes (~20%), the cubature (~20%).

use super::shaft::{self, Occluders, PairCuller, Scratch};
use super::{analytic, FormFactorMatrix, FormFactorMethod};
use crate::error::Result;
use crate::ids::ElementId;
use crate::mesh::Mesh;
use crate::progress::Progress;
use crate::sampling::mix64;
use rayon::prelude::*;

/// Parameters of [`Exact`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExactParams {
    /// Stratified sample points per element side for visibility rays (n x n per element).
    pub rays_per_side: usize,
    /// Seed of the jittered samples.
    pub seed: u64,
    /// Whether to account for occlusion at all.
    pub occlusion: bool,
}

impl Default for ExactParams {
    fn default() -> Self {
        ExactParams {
            rays_per_side: 2,
            seed: 0,
            occlusion: true,
        }
    }
}

/// The `exact` form-factor method.
pub struct Exact<'a> {
    mesh: &'a Mesh,
    occ: &'a Occluders,
    params: ExactParams,
    /// Per-element shaft masks, built on first use (`None` inside: too many occluders).
    culler: std::sync::OnceLock<Option<PairCuller>>,
}

impl<'a> Exact<'a> {
    /// The method over a mesh and its occluders.
    pub fn new(mesh: &'a Mesh, occ: &'a Occluders, params: ExactParams) -> Self {
        Exact {
            mesh,
            occ,
            params,
            culler: Default::default(),
        }
    }

    /// G = A_i F_ij for one pair (symmetric: the pair is put in canonical order first).
    pub fn pair(&self, i: ElementId, j: ElementId, s: &mut Scratch) -> f64 {
        let (a, b) = if i <= j { (i, j) } else { (j, i) };
        pair_g(self.mesh, self.occ, self.culler(), a, b, &self.params, s)
    }

    fn culler(&self) -> Option<&PairCuller> {
        if !self.params.occlusion {
            return None;
        }
        self.culler
            .get_or_init(|| PairCuller::new(self.occ, self.mesh))
            .as_ref()
    }
}

/// The pair key for reproducible samples.
pub(crate) fn pair_key(a: ElementId, b: ElementId, seed: u64) -> u64 {
    mix64(((a.0 as u64) << 32 | b.0 as u64) ^ mix64(seed))
}

/// G = A_a F_ab with visibility, for a < b. `culler` (built for `mesh` and `occ`) gives the
/// same candidates as the BVH path, faster; `None` takes the BVH path.
pub(crate) fn pair_g(
    mesh: &Mesh,
    occ: &Occluders,
    culler: Option<&PairCuller>,
    a: ElementId,
    b: ElementId,
    params: &ExactParams,
    s: &mut Scratch,
) -> f64 {
    if a == b {
        return 0.0;
    }
    // Occluder ids: the surface, or both sides of a two-sided one.
    let (sa, sb) = (mesh.occluder(a), mesh.occluder(b));
    if sa == sb {
        return 0.0; // one planar surface (or its two sides)
    }
    let p = mesh.polygon(a);
    let q = mesh.polygon(b);
    let g = analytic::polygon_to_polygon(p.vertices(), q.vertices());
    if g <= 0.0 || !params.occlusion {
        return g.max(0.0);
    }
    let ignore = [sa, sb];
    let maybe = match culler {
        Some(c) => c.may_be_occluded(
            occ,
            a.index(),
            b.index(),
            ignore,
            p.vertices(),
            q.vertices(),
            s,
        ),
        None => shaft::may_be_occluded(occ, p.vertices(), q.vertices(), ignore, s),
    };
    if !maybe {
        return g;
    }
    let v = shaft::visible_fraction(
        occ,
        p.vertices(),
        q.vertices(),
        params.rays_per_side,
        pair_key(a, b, params.seed),
        s,
    );
    g * v
}

/// Fills a dense matrix from a symmetric pair function G(a, b), a < b: upper triangle in
/// parallel over rows, then the lower triangle by reciprocity.
pub(crate) fn symmetric_matrix<F>(
    mesh: &Mesh,
    limit_bytes: u128,
    progress: &dyn Progress,
    g: F,
) -> Result<FormFactorMatrix>
where
    F: Fn(ElementId, ElementId, &mut Scratch) -> f64 + Sync,
{
    let n = mesh.len();
    let mut m = FormFactorMatrix::zeros(n, limit_bytes)?;
    progress.start("form factors", n as u64);
    if n == 0 {
        return Ok(m);
    }
    let area = &mesh.area;
    m.data
        .par_chunks_mut(n)
        .enumerate()
        .for_each_init(Scratch::default, |s, (i, row)| {
            if progress.cancelled() {
                return;
            }
            let ai = area[i];
            for j in i + 1..n {
                let gij = g(ElementId::from(i), ElementId::from(j), s);
                row[j] = (gij / ai) as f32;
            }
            progress.inc(1);
        });
    // Lower triangle: F_ji = A_i F_ij / A_j, in blocks for locality.
    const B: usize = 64;
    let data = &mut m.data;
    for ib in (0..n).step_by(B) {
        for jb in (ib..n).step_by(B) {
            for i in ib..(ib + B).min(n) {
                for j in jb.max(i + 1)..(jb + B).min(n) {
                    let fij = data[i * n + j] as f64;
                    data[j * n + i] = (fij * area[i] / area[j]) as f32;
                }
            }
        }
    }
    progress.finish();
    crate::progress::check(progress)?;
    Ok(m)
}

/// Fills row `i` from a symmetric pair function G(a, b), a < b (the pair is put in canonical
/// order, and below the diagonal rounded as [`symmetric_matrix`] rounds it, so a row agrees with
/// the matrix to the bit): F_ij = G / A_i above the diagonal, F_ji A_j / A_i below it.
pub(crate) fn symmetric_row<F>(mesh: &Mesh, i: ElementId, out: &mut [f32], g: F)
where
    F: Fn(ElementId, ElementId, &mut Scratch) -> f64,
{
    let mut s = Scratch::default();
    let ai = mesh.area[i.index()];
    for (j, f) in out.iter_mut().enumerate() {
        let aj = mesh.area[j];
        let j = ElementId::from(j);
        *f = if i <= j {
            (g(i, j, &mut s) / ai) as f32
        } else {
            let fji = (g(j, i, &mut s) / aj) as f32;
            (fji as f64 * aj / ai) as f32
        };
    }
}

impl FormFactorMethod for Exact<'_> {
    fn name(&self) -> &'static str {
        "exact"
    }

    fn len(&self) -> usize {
        self.mesh.len()
    }

    fn area(&self, i: ElementId) -> f64 {
        self.mesh.area[i.index()]
    }

    fn row(&self, i: ElementId, out: &mut [f32]) {
        let culler = self.culler();
        symmetric_row(self.mesh, i, out, |a, b, s| {
            pair_g(self.mesh, self.occ, culler, a, b, &self.params, s)
        });
    }

    fn matrix(&self, limit_bytes: u128, progress: &dyn Progress) -> Result<FormFactorMatrix> {
        let culler = self.culler();
        symmetric_matrix(self.mesh, limit_bytes, progress, |a, b, s| {
            pair_g(self.mesh, self.occ, culler, a, b, &self.params, s)
        })
    }
}
