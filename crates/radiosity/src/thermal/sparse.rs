//! Sparse element factors (CSR) for large scenes: the dense matrix is never formed.
//!
//! # Method
//!
//! 1. **Discovery by rays.** From every element, `rays` cosine-distributed rays (origins
//!    stratified over the element, directions from a per-element seeded generator) find the
//!    elements it sees: the closest front-facing hit of each ray, through a BVH over the element
//!    triangles ([`crate::visibility::Visibility`]). A pair is kept if either end found the
//!    other. An element j with factor F_ij is missed by both ends with probability about
//!    `exp(-rays (F_ij + F_ji))`: at the default 1,024 rays, 0.3% for a pair with F = 0.003
//!    either way. Rays find *surfaces* far more reliably than elements: every element pair of
//!    two (input) surfaces that some ray joined is a candidate too, when its unoccluded
//!    centroid-to-centroid factor reaches half of `min_factor` (and within `cutoff`). On a
//!    finely meshed surface most of a row sits in factors below `1 / rays`, which element rays
//!    alone miss; this finds them.
//! 2. **Exact kernel.** Each discovered pair gets the `exact` method's symmetric value
//!    `G = A_i F_ij = A_j F_ji` ([`crate::form_factor::exact`]): the closed-form contour
//!    integral (or its cubature where the pair is well separated) times the kernel-weighted
//!    visible fraction from shaft culling and `rays_per_side^2 x rays_per_side^2` stratified
//!    shadow rays (Wallace, Elmquist & Haines 1989) where the shaft holds occluders. So the
//!    factors are reciprocal to rounding and never above the unobstructed ones.
//! 3. **Cuts.** Pairs farther apart (centroids) than `cutoff` are not evaluated; a pair is
//!    dropped when both its factors are below `min_factor`. Rows that end above 1 (sampled
//!    visibility) are scaled down symmetrically, `G_ij <- G_ij min(1, 1/r_i, 1/r_j)`.
//!
//! Why this and not the alternatives (by count, for the 22,176-element urban block of
//! `bench/thermal`): all-pairs exact factors with a distance cut-off still evaluate up to
//! `n^2/2` = 246 M pairs, most of them back-facing or hidden, before any visibility; pure
//! ray-count rows (F_ij = hits / rays) cost only the rays but are noisy per pair (a factor of
//! 0.01 from 1,024 rays has a 31% standard deviation) and reciprocal only after averaging.
//! Rays are good at finding which pairs matter, the exact kernel at their values. The
//! benchmark's own figures (time, memory, pairs) are in BENCHMARKS.md.
//!
//! Parameters ([`SparseParams`]): `rays` (1,024 per element), `rays_per_side` (2: 16 shadow
//! rays for a partly hidden pair), `min_factor` (1e-6), `cutoff` (none), `seed` (0),
//! `occlusion` (true). Cost: `n rays` closest-hit queries, then one exact evaluation per
//! discovered pair; memory 16 bytes per stored factor plus 8 per discovered pair while they
//! are sorted. Limits: factors between surfaces that no ray joined can be missed (their energy then
//! counts as leaving to the environment; the statistics report the mean missed row sum as
//! `ray_row_sum - row_sum`); pairs whose visibility is sampled carry its noise.
//!
//! **Measured** (`tests/thermal.rs`, `sparse_factors_agree_with_dense_ones_...`): two 1 m
//! plates 1 m apart with a cube between them, 700 elements. Element discovery alone lost most
//! of the exchange (the top plate's net power -238 W sparse against -496 W with the dense
//! `exact` matrix); with the surface pairs the test asserts agreement within 1% of the
//! bottom plate's power. The cost is the element pairs of every surface pair seen (bounded by
//! `min_factor` and `cutoff`): for meshes of a few large surfaces, close to the dense count.
//!
//! The CSR is written in scipy's `.npz` layout ([`Csr::write_npz`]): `data` (f64), `indices`
//! and `indptr` (int32, or int64 past 2^31 entries), `shape` (int64), `format` (`b"csr"`):
//! `scipy.sparse.load_npz` reads it.

use super::{Dense, Factors};
use crate::error::{Error, Result};
use crate::form_factor::exact::{pair_g, ExactParams};
use crate::form_factor::shaft::{Occluders, PairCuller, Scratch};
use crate::geometry;
use crate::ids::ElementId;
use crate::mesh::Mesh;
use crate::progress::Progress;
use crate::sampling::{mix64, point_on_polygon, Rng};
use crate::visibility::Ray;
use rayon::prelude::*;
use std::io::Write;
use std::sync::atomic::{AtomicUsize, Ordering};

/// A square sparse factor matrix in compressed sparse rows, with the areas.
#[derive(Clone, Debug, PartialEq)]
pub struct Csr {
    /// Size.
    pub n: usize,
    /// Areas, m^2.
    pub area: Vec<f64>,
    /// Row `i` is `indptr[i]..indptr[i + 1]` of `indices` and `data`.
    pub indptr: Vec<usize>,
    /// Column of each entry, ascending within a row.
    pub indices: Vec<u32>,
    /// F_ij of each entry.
    pub data: Vec<f64>,
}

impl Csr {
    /// From a dense matrix (zeros left out).
    pub fn from_dense(d: &Dense) -> Csr {
        let mut indptr = vec![0];
        let (mut indices, mut data) = (Vec::new(), Vec::new());
        for i in 0..d.n {
            for (j, x) in d.row(i).iter().enumerate() {
                if *x != 0.0 {
                    indices.push(j as u32);
                    data.push(*x);
                }
            }
            indptr.push(indices.len());
        }
        Csr {
            n: d.n,
            area: d.area.clone(),
            indptr,
            indices,
            data,
        }
    }

    /// The dense matrix.
    pub fn to_dense(&self) -> Dense {
        let n = self.n;
        let mut data = vec![0.0; n * n];
        for i in 0..n {
            let (idx, val) = self.row(i);
            for (j, x) in idx.iter().zip(val) {
                data[i * n + *j as usize] = *x;
            }
        }
        Dense {
            n,
            area: self.area.clone(),
            data,
        }
    }

    /// From entries `(i, j, x)` in any order (duplicates summed): row `i`, column `j`.
    pub fn from_triplets(n: usize, area: Vec<f64>, mut t: Vec<(u32, u32, f64)>) -> Csr {
        t.par_sort_unstable_by_key(|&(i, j, _)| ((i as u64) << 32) | j as u64);
        let mut indptr = vec![0usize; n + 1];
        let mut indices: Vec<u32> = Vec::with_capacity(t.len());
        let mut data: Vec<f64> = Vec::with_capacity(t.len());
        let mut last: Option<(u32, u32)> = None;
        for (i, j, x) in t {
            if last == Some((i, j)) {
                if let Some(d) = data.last_mut() {
                    *d += x;
                }
                continue;
            }
            last = Some((i, j));
            indptr[i as usize + 1] += 1;
            indices.push(j);
            data.push(x);
        }
        for i in 0..n {
            indptr[i + 1] += indptr[i];
        }
        Csr {
            n,
            area,
            indptr,
            indices,
            data,
        }
    }

    /// From symmetric values `G_ab = A_a F_ab` of unordered pairs `(a, b, G)`, `a != b`: both
    /// `F_ab = G / A_a` and `F_ba = G / A_b` are stored.
    pub fn from_pairs(n: usize, area: Vec<f64>, pairs: &[(u32, u32, f64)]) -> Csr {
        let mut t = Vec::with_capacity(2 * pairs.len());
        for &(a, b, g) in pairs {
            t.push((a, b, g / area[a as usize]));
            t.push((b, a, g / area[b as usize]));
        }
        Csr::from_triplets(n, area, t)
    }

    /// Row `i`: columns and values.
    pub fn row(&self, i: usize) -> (&[u32], &[f64]) {
        let r = self.indptr[i]..self.indptr[i + 1];
        (&self.indices[r.clone()], &self.data[r])
    }

    /// The reciprocal average `G_ij = (A_i F_ij + A_j F_ji) / 2` on the union of both
    /// patterns, as a matrix of `G` (not `F`).
    pub fn symmetric_g(&self) -> Csr {
        let mut t = Vec::with_capacity(2 * self.data.len());
        for i in 0..self.n {
            let (idx, val) = self.row(i);
            for (j, x) in idx.iter().zip(val) {
                let g = 0.5 * self.area[i] * x;
                t.push((i as u32, *j, g));
                t.push((*j, i as u32, g));
            }
        }
        Csr::from_triplets(self.n, self.area.clone(), t)
    }

    /// Multiplies every entry `(i, j)` by `s(i, j)`.
    pub fn scale_pairs(&mut self, s: impl Fn(usize, usize) -> f64 + Sync) {
        let indptr = &self.indptr;
        let indices = &self.indices;
        let mut rows: Vec<&mut [f64]> = Vec::with_capacity(self.n);
        let mut rest = self.data.as_mut_slice();
        for i in 0..self.n {
            let (a, b) = rest.split_at_mut(indptr[i + 1] - indptr[i]);
            rows.push(a);
            rest = b;
        }
        rows.into_par_iter().enumerate().for_each(|(i, row)| {
            for (k, x) in row.iter_mut().enumerate() {
                *x *= s(i, indices[indptr[i] + k] as usize);
            }
        });
    }

    /// Bytes this matrix holds.
    pub fn bytes(&self) -> usize {
        self.indptr.len() * 8 + self.indices.len() * 4 + self.data.len() * 8 + self.area.len() * 8
    }

    /// Writes scipy's `.npz` layout for a CSR matrix (see the module header).
    pub fn write_npz(&self, w: &mut dyn Write) -> std::io::Result<()> {
        use crate::io::factors::write_npy_header;
        let mut data = Vec::with_capacity(128 + 8 * self.data.len());
        write_npy_header(&mut data, "<f8", &[self.data.len()])?;
        for x in &self.data {
            data.extend_from_slice(&x.to_le_bytes());
        }
        let mut indices = Vec::with_capacity(128 + 4 * self.indices.len());
        write_npy_header(&mut indices, "<i4", &[self.indices.len()])?;
        for j in &self.indices {
            indices.extend_from_slice(&(*j as i32).to_le_bytes());
        }
        let wide = self.data.len() > i32::MAX as usize;
        let mut indptr = Vec::with_capacity(128 + 8 * self.indptr.len());
        write_npy_header(
            &mut indptr,
            if wide { "<i8" } else { "<i4" },
            &[self.indptr.len()],
        )?;
        for p in &self.indptr {
            if wide {
                indptr.extend_from_slice(&(*p as i64).to_le_bytes());
            } else {
                indptr.extend_from_slice(&(*p as i32).to_le_bytes());
            }
        }
        let mut shape = Vec::new();
        write_npy_header(&mut shape, "<i8", &[2])?;
        shape.extend_from_slice(&(self.n as i64).to_le_bytes());
        shape.extend_from_slice(&(self.n as i64).to_le_bytes());
        let mut format = Vec::new();
        write_npy_header(&mut format, "|S3", &[])?;
        format.extend_from_slice(b"csr");
        crate::io::npz::write_zip(
            w,
            &[
                ("indices.npy", &indices),
                ("indptr.npy", &indptr),
                ("format.npy", &format),
                ("shape.npy", &shape),
                ("data.npy", &data),
            ],
        )
    }
}

impl Factors for Csr {
    fn len(&self) -> usize {
        self.n
    }
    fn area(&self, i: usize) -> f64 {
        self.area[i]
    }
    fn for_each(&self, i: usize, f: &mut dyn FnMut(usize, f64)) {
        let (idx, val) = self.row(i);
        for (j, x) in idx.iter().zip(val) {
            f(*j as usize, *x);
        }
    }
    fn get(&self, i: usize, j: usize) -> f64 {
        let (idx, val) = self.row(i);
        match idx.binary_search(&(j as u32)) {
            Ok(k) => val[k],
            Err(_) => 0.0,
        }
    }
    fn nnz(&self) -> usize {
        self.data.len()
    }
    fn row_sum(&self, i: usize) -> f64 {
        self.row(i).1.iter().sum()
    }
}

/// An element pair of two surfaces that see each other is evaluated when its unoccluded
/// centroid-to-centroid factor is at least this times `min_factor`: the small factors are those
/// of distant pairs, where the centroid kernel is within a few percent (near pairs, where it is
/// rough, have factors far above any sensible `min_factor`).
const EXPAND_MARGIN: f64 = 0.5;

/// Parameters of [`sparse_factors`] (see the module header).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SparseParams {
    /// Discovery rays per element.
    pub rays: usize,
    /// Stratified visibility points per element side for partly hidden pairs.
    pub rays_per_side: usize,
    /// Pairs with both factors below this are dropped.
    pub min_factor: f64,
    /// Pairs whose centroids are farther apart than this (m) are not evaluated.
    pub cutoff: Option<f64>,
    /// Seed of every sample.
    pub seed: u64,
    /// Whether to account for occlusion (false: discovery still uses rays).
    pub occlusion: bool,
}

impl Default for SparseParams {
    fn default() -> Self {
        SparseParams {
            rays: 1024,
            rays_per_side: 2,
            min_factor: 1e-6,
            cutoff: None,
            seed: 0,
            occlusion: true,
        }
    }
}

/// What [`sparse_factors`] did.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct SparseStats {
    /// Elements.
    pub elements: usize,
    /// Discovery rays cast.
    pub rays: u64,
    /// Distinct pairs evaluated: from the surface pairs the rays found, or found by the rays.
    pub pairs_found: usize,
    /// Of those, the element pairs of surface pairs.
    pub pairs_from_surfaces: usize,
    /// Pairs skipped by the distance cut-off.
    pub pairs_cut: usize,
    /// Pairs dropped by the minimum factor (or with a zero factor).
    pub pairs_dropped: usize,
    /// Pairs stored (each twice in the CSR).
    pub pairs_kept: usize,
    /// Rows scaled down to 1.
    pub rows_scaled: usize,
    /// Area-weighted mean fraction of rays that hit a front face (an unbiased row sum).
    pub ray_row_sum: f64,
    /// Area-weighted mean row sum of the stored factors.
    pub row_sum: f64,
    /// Bytes of the CSR.
    pub bytes: usize,
}

/// Sparse element factors of a mesh (see the module header); `occ` built from the same mesh.
pub fn sparse_factors(
    mesh: &Mesh,
    occ: &Occluders,
    params: &SparseParams,
    progress: &dyn Progress,
) -> Result<(Csr, SparseStats)> {
    let n = mesh.len();
    if params.rays == 0 || params.rays_per_side == 0 {
        return Err(Error::InvalidArgument(
            "sparse factors need at least 1 ray and 1 visibility point per side".into(),
        ));
    }
    if n >= u32::MAX as usize {
        return Err(Error::InvalidArgument(format!("{n} elements is too many")));
    }
    let vis = crate::pipeline::element_visibility(mesh);
    let reach = 4.0 * occ.scale.max(f64::MIN_POSITIVE);
    let lift = 1e-7 * occ.scale;
    // 1. Discovery.
    progress.start("thermal: discovery rays", n as u64);
    let found: Vec<(Vec<u32>, u32)> = (0..n)
        .into_par_iter()
        .map(|i| {
            let e = ElementId::from(i);
            let poly = mesh.polygon(e);
            let nrm = mesh.normal[i];
            let (u, v) = geometry::tangent_frame(nrm);
            let mut rng = Rng::new(mix64(i as u64 ^ mix64(params.seed ^ 0x7e41_7a1d)));
            let side = (params.rays as f64).sqrt().ceil() as usize;
            let mut hits = Vec::new();
            let mut front = 0u32;
            for r in 0..params.rays {
                let (a, b) = (r % side, (r / side) % side);
                let x = point_on_polygon(
                    poly.vertices(),
                    (a as f64 + rng.next_f64()) / side as f64,
                    (b as f64 + rng.next_f64()) / side as f64,
                );
                let phi = 2.0 * std::f64::consts::PI * rng.next_f64();
                let s2 = rng.next_f64();
                let (st, ct) = (s2.sqrt(), (1.0 - s2).max(0.0).sqrt());
                let d = ct * nrm + st * (phi.cos() * u + phi.sin() * v);
                let ray = Ray {
                    origin: (x + lift * nrm).as_vec3(),
                    dir: (d * reach).as_vec3(),
                    tmax: 1.0,
                };
                if let Some(h) = vis.closest_hit(&ray, i as u32) {
                    if mesh.normal[h.id as usize].dot(d) < 0.0 {
                        hits.push(h.id);
                        front += 1;
                    }
                }
            }
            hits.sort_unstable();
            hits.dedup();
            progress.inc(1);
            (hits, front)
        })
        .collect();
    progress.finish();
    let total_area: f64 = mesh.area.iter().sum();
    let ray_row_sum = (0..n)
        .map(|i| mesh.area[i] * found[i].1 as f64 / params.rays as f64)
        .sum::<f64>()
        / total_area;
    // Surface pairs some ray joined (see the module header).
    let mut surface_pairs: Vec<(u32, u32)> = found
        .iter()
        .enumerate()
        .flat_map(|(i, (hits, _))| {
            let si = mesh.surface[i].0;
            hits.iter().filter_map(move |&j| {
                let sj = mesh.surface[j as usize].0;
                (si != sj).then_some((si.min(sj), si.max(sj)))
            })
        })
        .collect();
    surface_pairs.par_sort_unstable();
    surface_pairs.dedup();
    let floor = EXPAND_MARGIN * params.min_factor;
    let cut2 = params.cutoff.map(|c| c * c);
    // Whether an element pair of two different surfaces is a candidate of the expansion: in
    // front of both, within the cut-off, and a centroid kernel that can reach `min_factor`.
    let candidate = |a: usize, b: usize| -> bool {
        let d = mesh.centroid[b] - mesh.centroid[a];
        let r2 = d.length_squared();
        if cut2.is_some_and(|c2| r2 > c2) {
            return false;
        }
        let c = mesh.normal[a].dot(d) * -mesh.normal[b].dot(d);
        c > 0.0 && c / (std::f64::consts::PI * r2 * r2) * mesh.area[a].max(mesh.area[b]) >= floor
    };
    // Ray-found pairs the expansion does not propose (same surface, or a centroid kernel
    // below the floor), evaluated as well.
    let mut extra: Vec<(u32, u32)> = found
        .iter()
        .enumerate()
        .flat_map(|(i, (hits, _))| {
            hits.iter()
                .map(move |&j| (i.min(j as usize) as u32, i.max(j as usize) as u32))
        })
        .filter(|&(a, b)| {
            let (a, b) = (a as usize, b as usize);
            mesh.surface[a] == mesh.surface[b] || !candidate(a, b)
        })
        .collect();
    drop(found);
    extra.par_sort_unstable();
    extra.dedup();
    // 2. Exact values, evaluated as the pairs are made (the candidate list is never stored:
    // on the urban block it is 38 M pairs), keeping those above `min_factor`.
    let exact = ExactParams {
        rays_per_side: params.rays_per_side,
        seed: params.seed,
        occlusion: params.occlusion,
    };
    let culler = if params.occlusion {
        PairCuller::new(occ, mesh)
    } else {
        None
    };
    let evaluated = AtomicUsize::new(0);
    let cut = AtomicUsize::new(0);
    let value = |a: u32, b: u32, s: &mut Scratch| -> Option<(u32, u32, f64)> {
        let (ia, ib) = (a as usize, b as usize);
        evaluated.fetch_add(1, Ordering::Relaxed);
        if let Some(c2) = cut2 {
            if mesh.centroid[ia].distance_squared(mesh.centroid[ib]) > c2 {
                cut.fetch_add(1, Ordering::Relaxed);
                return None;
            }
        }
        let g = pair_g(
            mesh,
            occ,
            culler.as_ref(),
            ElementId(a),
            ElementId(b),
            &exact,
            s,
        );
        let f = (g / mesh.area[ia]).max(g / mesh.area[ib]);
        (g > 0.0 && f >= params.min_factor).then_some((a, b, g))
    };
    progress.start("thermal: exact factors", surface_pairs.len() as u64 + 1);
    let mut kept: Vec<(u32, u32, f64)> = surface_pairs
        .par_iter()
        .flat_map_iter(|&(s, t)| {
            let (rs, rt) = (
                mesh.surface_elements[s as usize].clone(),
                mesh.surface_elements[t as usize].clone(),
            );
            let mut scratch = Scratch::default();
            let mut out = Vec::new();
            for a in rs {
                for b in rt.clone() {
                    if candidate(a as usize, b as usize) {
                        let (lo, hi) = (a.min(b), a.max(b));
                        out.extend(value(lo, hi, &mut scratch));
                    }
                }
            }
            progress.inc(1);
            out.into_iter()
        })
        .collect();
    let pairs_expanded = evaluated.load(Ordering::Relaxed);
    kept.par_extend(extra.par_chunks(4096).flat_map_iter(|chunk| {
        let mut scratch = Scratch::default();
        chunk
            .iter()
            .filter_map(|&(a, b)| value(a, b, &mut scratch))
            .collect::<Vec<_>>()
            .into_iter()
    }));
    progress.inc(1);
    progress.finish();
    crate::progress::check(progress)?;
    // Deterministic order whatever the threads did.
    kept.par_sort_unstable_by_key(|&(a, b, _)| ((a as u64) << 32) | b as u64);
    let pairs_found = evaluated.load(Ordering::Relaxed);
    let pairs_cut = cut.load(Ordering::Relaxed);
    let pairs_dropped = pairs_found - pairs_cut - kept.len();
    let pairs_kept = kept.len();
    let mut csr = Csr::from_pairs(n, mesh.area.clone(), &kept);
    drop(kept);
    // 3. Rows above 1.
    let r: Vec<f64> = (0..n).into_par_iter().map(|i| csr.row_sum(i)).collect();
    let rows_scaled = r.iter().filter(|s| **s > 1.0).count();
    if rows_scaled > 0 {
        csr.scale_pairs(|i, j| 1.0f64.min(1.0 / r[i]).min(1.0 / r[j]));
    }
    let row_sum = (0..n).map(|i| mesh.area[i] * csr.row_sum(i)).sum::<f64>() / total_area;
    let stats = SparseStats {
        elements: n,
        rays: n as u64 * params.rays as u64,
        pairs_found,
        pairs_from_surfaces: pairs_expanded,
        pairs_cut,
        pairs_dropped,
        pairs_kept,
        rows_scaled,
        ray_row_sum,
        row_sum,
        bytes: csr.bytes(),
    };
    Ok((csr, stats))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::form_factor::{self, MethodSettings};
    use crate::mesh::MeshParams;
    use crate::progress::NoProgress;
    use crate::testing;
    use glam::DVec3;

    #[test]
    fn sparse_factors_match_the_dense_exact_ones_in_a_closed_box() {
        let scene = testing::closed_box(DVec3::new(1.0, 1.5, 2.0), 0.5, 0.0);
        let mesh = Mesh::subdivide(&scene, MeshParams::Elements(150)).unwrap();
        let occ = Occluders::from_mesh(&mesh);
        let (csr, stats) =
            sparse_factors(&mesh, &occ, &SparseParams::default(), &NoProgress).unwrap();
        let method =
            form_factor::method_by_name("exact", &mesh, &occ, &MethodSettings::default()).unwrap();
        let dense = method.matrix(1 << 30, &NoProgress).unwrap();
        // Every non-zero dense factor was found and has the same value.
        let mut missed = 0.0f64;
        for i in 0..mesh.len() {
            for j in 0..mesh.len() {
                let d = dense.get(i, j) as f64;
                let s = csr.get(i, j);
                if s != 0.0 {
                    assert!((s - d).abs() <= 1e-6 * d.max(1e-3), "{i} {j}: {s} vs {d}");
                } else {
                    missed = missed.max(d);
                }
            }
        }
        // Both ends miss a pair with probability exp(-rays (F_ij + F_ji)): over the ~11,000
        // pairs here, factors up to about 0.005 can be missed (0.0042 was, at seed 0), never
        // 0.01 (probability 1e-9 per pair).
        assert!(missed < 0.01, "largest missed factor {missed}");
        assert!((stats.row_sum - 1.0).abs() < 0.01, "{stats:?}");
        assert!((stats.ray_row_sum - 1.0).abs() < 1e-4, "{stats:?}");
        let c = super::super::check(&csr, 1e-6);
        assert!(c.reciprocity < 1e-12);
        assert!(c.row_sum_max <= 1.0 + 1e-9);
    }

    #[test]
    fn npz_holds_scipy_csr_arrays() {
        let d = Dense {
            n: 3,
            area: vec![1.0; 3],
            data: vec![0.0, 0.5, 0.25, 0.5, 0.0, 0.0, 0.25, 0.0, 0.0],
        };
        let csr = Csr::from_dense(&d);
        assert_eq!(csr.indptr, vec![0, 2, 3, 4]);
        let mut buf = Vec::new();
        csr.write_npz(&mut buf).unwrap();
        let files = crate::io::npz::read_zip(&buf).unwrap();
        let names: Vec<&str> = files.iter().map(|(n, _)| n.as_str()).collect();
        for want in [
            "data.npy",
            "indices.npy",
            "indptr.npy",
            "shape.npy",
            "format.npy",
        ] {
            assert!(names.contains(&want), "{names:?}");
        }
        let get = |n: &str| &files.iter().find(|(f, _)| f == n).unwrap().1;
        let body = |b: &[u8]| {
            let h = u16::from_le_bytes([b[8], b[9]]) as usize;
            (
                String::from_utf8_lossy(&b[10..10 + h]).into_owned(),
                b[10 + h..].to_vec(),
            )
        };
        let (h, v) = body(get("indptr.npy"));
        assert!(h.contains("'<i4'") && h.contains("(4,)"), "{h}");
        let ptr: Vec<i32> = v
            .chunks(4)
            .map(|c| i32::from_le_bytes(c.try_into().unwrap()))
            .collect();
        assert_eq!(ptr, vec![0, 2, 3, 4]);
        let (h, v) = body(get("data.npy"));
        assert!(h.contains("'<f8'"), "{h}");
        assert_eq!(f64::from_le_bytes(v[8..16].try_into().unwrap()), 0.25);
        let (h, v) = body(get("format.npy"));
        assert!(h.contains("'|S3'") && h.contains("()"), "{h}");
        assert_eq!(v, b"csr");
        let (_, v) = body(get("shape.npy"));
        assert_eq!(i64::from_le_bytes(v[..8].try_into().unwrap()), 3);
    }
}
