//! The transport operator sampled by rays: estimates of `F b` that never form a form factor.
//!
//! The seed's "sampling approaches": power is distributed "by generating a set of rays from the
//! radiating element ... spreading the power to be distributed equally between each element a
//! ray hits" ([`RayTransport::shoot`]); gathered intensity is "the average of the radiosities
//! discovered by each ray" ([`RayTransport::gather`]). Both rest on the same fact: a
//! cosine-distributed ray leaving element `i` from a uniform point lands on element `j` with
//! probability exactly `F_ij` (Neumann et al. 1995; Bekaert 1999, ch. 4; Dutre, Bekaert & Bala,
//! *Advanced Global Illumination*, ch. 6). A third estimator,
//! [`RayTransport::direct_irradiance`], gathers the light of the emitters by sampling points on
//! them (next-event estimation, with the exact point-to-polygon factor as a control variate),
//! where cosine rays would rarely find a small lamp.
//!
//! Rays:
//! - Origins uniform in `(u, v)` over the element ([`sampling::point_on_polygon`]: uniform in
//!   area for triangles and parallelograms; the bilinear quads of a mesh are parallelograms up
//!   to the curvature of their surface's grid). Directions cosine-distributed by Malley's method:
//!   a point of the unit disc (Shirley & Chiu's concentric map, which keeps stratification)
//!   lifted onto the hemisphere.
//! - Cast against a BVH over the *unmeshed* surfaces (ids = surfaces); the element hit is found
//!   from the surface's grid ([`Locator`]), so the BVH is as small as the scene's input, however
//!   fine the mesh. The sender's own surface is ignored (planar: it cannot be hit). A ray that
//!   hits the back of a face, or nothing, is absorbed (faces are one-sided; open scenes lose it),
//!   except on a two-sided surface, whose geometry is in the BVH once ([`Mesh::occluder`]):
//!   there the back is the front of the other side ([`Mesh::twin`]).
//! - Points from a [`Sampler`] sequence keyed by `(key, element)`: every estimate is a pure
//!   function of its key, whatever the thread count. Shooting adds what arrives in a fixed order
//!   (rays traced in parallel into a buffer, then summed block by block in ray order), so sums
//!   are bit-identical for any number of threads.
//!
//! Exposure (contact lines, [`crate::exposure`]): element `i` has exposed fraction `x_i`; rays
//! start anywhere on it and those from the hidden part end on the back of the covering solid.
//! Shooting scales what each ray carries by `1 / x_i`, gathering divides its mean by `x_i`, so
//! both estimate the transport of the exposed part (unbiased when `x_i` is exact).
//!
//! Cost: one closest-hit query and one grid lookup per ray, memory O(n) plus 4 bytes a ray of a
//! block ([`SHOOT_BLOCK`]).

use crate::form_factor::analytic;
use crate::geometry;
use crate::ids::{ElementId, SurfaceId};
use crate::mesh::{Locator, Mesh};
use crate::sampling::{self, mix64, Rng, Sampler, Sequence};
use crate::visibility::{Ray, Visibility};
use glam::DVec3;
use rayon::prelude::*;
use std::f64::consts::PI;
use std::sync::atomic::{AtomicU64, Ordering};

/// Rays shot per block: the hit buffer of a block is 4 bytes a ray.
pub const SHOOT_BLOCK: usize = 1 << 22;

/// Rays per parallel task.
const TASK_RAYS: u32 = 2048;

/// Rays made and traced at a time by one task ([`RayTransport::trace_run`]).
const TRACE_RUN: usize = 64;

/// No element: a miss or a back-face hit.
const NONE: u32 = u32::MAX;

/// Per element, its share of the gathering and direct-light samples: `sqrt(A_i / mean A)`
/// clamped to `[1/4, 64]`, then scaled to mean 1. The error measure weights elements by area,
/// and `sum_i A_i s^2 / k_i` at a fixed `sum_i k_i` is smallest for `k_i ~ sqrt(A_i)`; the
/// clamps keep small elements from going unsampled and a single huge one (a floor left whole
/// by a coarse mesh) from taking the budget. On a uniform mesh every share is 1.
pub fn sample_shares(area: &[f64]) -> Vec<f64> {
    let n = area.len();
    if n == 0 {
        return Vec::new();
    }
    let mean = area.iter().sum::<f64>() / n as f64;
    if mean.is_nan() || mean <= 0.0 {
        return vec![1.0; n];
    }
    let raw: Vec<f64> = area
        .iter()
        .map(|&a| (a / mean).sqrt().clamp(0.25, 64.0))
        .collect();
    let norm = n as f64 / raw.iter().sum::<f64>();
    raw.into_iter().map(|w| w * norm).collect()
}

/// Cosine-distributed direction about `n` (frame `t, s`) from a point of the unit square.
#[inline]
pub fn cosine_direction(n: DVec3, t: DVec3, s: DVec3, u: f64, v: f64) -> DVec3 {
    let (dx, dy) = concentric_disc(u, v);
    let z = (1.0 - dx * dx - dy * dy).max(0.0).sqrt();
    dx * t + dy * s + z * n
}

/// Shirley & Chiu (1997) concentric map of the unit square onto the unit disc.
#[inline]
fn concentric_disc(u: f64, v: f64) -> (f64, f64) {
    let a = 2.0 * u - 1.0;
    let b = 2.0 * v - 1.0;
    // Selects instead of branches: which case holds is a coin flip per ray.
    let big = a * a > b * b;
    let (r, num) = if big { (a, b) } else { (b, a) };
    if r == 0.0 {
        return (0.0, 0.0);
    }
    let (sin, cos) = sin_cos_octant((PI / 4.0) * (num / r));
    // In the second case the angle is pi/2 - x: cos and sin swap.
    let (c, s) = if big { (cos, sin) } else { (sin, cos) };
    (r * c, r * s)
}

/// `(sin x, cos x)` for `|x| <= pi / 4` by their Taylor polynomials to `x^11` and `x^12`
/// (truncation below `2e-9` relative there, far under the `f32` the rays are cast in). The
/// concentric map's angle always lies in one octant; measured: libm's `sin_cos` was 7% of an
/// `mc-shooting` run at 10,000 elements.
#[inline]
fn sin_cos_octant(x: f64) -> (f64, f64) {
    let x2 = x * x;
    let sin = x
        * (1.0
            + x2 * (-1.0 / 6.0
                + x2 * (1.0 / 120.0
                    + x2 * (-1.0 / 5040.0 + x2 * (1.0 / 362_880.0 - x2 / 39_916_800.0)))));
    let cos = 1.0
        + x2 * (-0.5
            + x2 * (1.0 / 24.0
                + x2 * (-1.0 / 720.0
                    + x2 * (1.0 / 40_320.0 + x2 * (-1.0 / 3_628_800.0 + x2 / 479_001_600.0)))));
    (sin, cos)
}

/// The emitters of a mesh as triangles, chosen in proportion to their emitted power.
#[derive(Clone, Debug, Default)]
pub struct Emitters {
    tris: Vec<EmitterTri>,
    /// Cumulative power (scalar), ending at `total`.
    cdf: Vec<f64>,
    total: f64,
}

#[derive(Clone, Copy, Debug)]
struct EmitterTri {
    v: [DVec3; 3],
    normal: DVec3,
    surface: SurfaceId,
    /// Emitted radiosity `E`.
    e: DVec3,
    /// Its mean over the channels (the density of the triangle's weight per unit area).
    e_mean: f64,
    area: f64,
    /// For the point-to-triangle factor (`None`: no normal, the factor is 0).
    frame: Option<analytic::PolygonFrame>,
}

impl Emitters {
    /// Every emitting surface of `mesh`, its quads split in two, weighted by area times the mean
    /// of `E` over the channels.
    pub fn new(mesh: &Mesh) -> Emitters {
        let mut out = Emitters::default();
        for (s, poly) in mesh.surface_polys.iter().enumerate() {
            let m = &mesh.materials[mesh.surface_material[s].index()];
            let e = m.emitted_radiosity();
            if e.max_element() <= 0.0 {
                continue;
            }
            let v = poly.vertices();
            let normal = geometry::normal(v);
            let fan: &[[usize; 3]] = if v.len() == 4 {
                &[[0, 1, 2], [0, 2, 3]]
            } else {
                &[[0, 1, 2]]
            };
            for f in fan {
                let tri = [v[f[0]], v[f[1]], v[f[2]]];
                let e_mean = e.element_sum() / 3.0;
                let area = geometry::area(&tri);
                let w = area * e_mean;
                let frame = analytic::PolygonFrame::new(&tri);
                if w > 0.0 {
                    out.total += w;
                    out.cdf.push(out.total);
                    out.tris.push(EmitterTri {
                        v: tri,
                        normal,
                        surface: SurfaceId(s as u32),
                        e,
                        e_mean,
                        area,
                        frame,
                    });
                }
            }
        }
        out
    }

    /// Whether nothing emits.
    pub fn is_empty(&self) -> bool {
        self.tris.is_empty()
    }
}

/// The shared part of the rays leaving one element.
struct Origin {
    v: [DVec3; 4],
    len: usize,
    n: DVec3,
    t: DVec3,
    s: DVec3,
    /// The id the closest-hit query ignores (surface, or element over element triangles).
    surface: u32,
    /// Offset of the origin along the normal.
    lift: f64,
}

/// What rays are cast against.
enum Target<'a> {
    /// A BVH over the unmeshed surfaces (ids = surfaces) and the grid lookup.
    Surfaces {
        vis: &'a Visibility,
        locator: Locator,
    },
    /// A BVH over the element triangles (ids = elements): for meshes without grids.
    Elements { vis: Visibility },
}

/// Estimators of the transport `F` by rays over one mesh ([`RayTransport::new`]).
pub struct RayTransport<'a> {
    mesh: &'a Mesh,
    /// Occlusion of the shadow rays (ids = surfaces).
    vis: &'a Visibility,
    target: Target<'a>,
    /// Per element: `1 / x_i` (exposed fraction), 1 when fully exposed.
    inv_exposed: Vec<f64>,
    /// Per element: its share of the gathering and direct-light samples, relative to the mean
    /// (mean 1; see [`sample_shares`]).
    share: Vec<f64>,
    surface_normal: Vec<DVec3>,
    sampler: Sampler,
    rays: AtomicU64,
}

impl<'a> RayTransport<'a> {
    /// Over `mesh` with `vis` built over [`Mesh::surface_triangles`] (ids = surfaces) and the
    /// elements' exposed fractions (`None`: all 1). `None` when a surface of the mesh has no
    /// grid to locate hits in.
    pub fn new(
        mesh: &'a Mesh,
        vis: &'a Visibility,
        exposed: Option<&[f64]>,
        sampler: Sampler,
    ) -> Option<Self> {
        let locator = Locator::new(mesh)?;
        Some(Self::with_target(
            mesh,
            vis,
            Target::Surfaces { vis, locator },
            exposed,
            sampler,
        ))
    }

    /// Like [`RayTransport::new`], but closest hits are found in a BVH over the element
    /// triangles, built here (for meshes without grids, and to compare the two ways). Rays
    /// leave `1e-6` element sizes off their element's plane (a coplanar neighbour is never
    /// hit at `t ~ 0`). Shadow rays still use `vis` (ids = surfaces).
    pub fn over_elements(
        mesh: &'a Mesh,
        vis: &'a Visibility,
        exposed: Option<&[f64]>,
        sampler: Sampler,
    ) -> Self {
        let (tris, ids) = mesh.triangles();
        let elements = Visibility::build(&tris, &ids);
        Self::with_target(
            mesh,
            vis,
            Target::Elements { vis: elements },
            exposed,
            sampler,
        )
    }

    fn with_target(
        mesh: &'a Mesh,
        vis: &'a Visibility,
        target: Target<'a>,
        exposed: Option<&[f64]>,
        sampler: Sampler,
    ) -> Self {
        let inv_exposed = match exposed {
            Some(x) => x
                .iter()
                .map(|&x| if x > 0.0 { 1.0 / x } else { 1.0 })
                .collect(),
            None => vec![1.0; mesh.len()],
        };
        let surface_normal = mesh
            .surface_polys
            .iter()
            .map(|p| geometry::normal(p.vertices()))
            .collect();
        RayTransport {
            mesh,
            vis,
            target,
            share: sample_shares(&mesh.area),
            inv_exposed,
            surface_normal,
            sampler,
            rays: AtomicU64::new(0),
        }
    }

    /// Whether closest hits use the element BVH ([`RayTransport::over_elements`]).
    pub fn over_element_triangles(&self) -> bool {
        matches!(self.target, Target::Elements { .. })
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        self.mesh.len()
    }

    /// Whether the mesh is empty.
    pub fn is_empty(&self) -> bool {
        self.mesh.is_empty()
    }

    /// Rays cast so far (all estimators).
    pub fn rays_cast(&self) -> u64 {
        self.rays.load(Ordering::Relaxed)
    }

    /// The sampler.
    pub fn sampler(&self) -> Sampler {
        self.sampler
    }

    /// What every ray leaving element `i` shares: its polygon, frame and surface.
    #[inline]
    fn origin(&self, i: usize) -> Origin {
        let poly = self.mesh.polygon(ElementId(i as u32));
        let n = self.mesh.normal[i];
        // Duff et al. 2017 (no square root; the handedness does not matter here).
        let (t, s) = n.any_orthonormal_pair();
        let (surface, lift) = match self.target {
            // The occluder id: the surface, or the shared id of a two-sided pair.
            Target::Surfaces { .. } => (self.mesh.occluder(ElementId(i as u32)), 0.0),
            Target::Elements { .. } => (i as u32, 1e-6 * self.mesh.area[i].sqrt()),
        };
        Origin {
            v: poly.v,
            len: poly.len,
            n,
            t,
            s,
            surface,
            lift,
        }
    }

    /// The elements that cosine rays from `o` land on (front side; [`NONE`] for none), for the
    /// points `first..first + count` of `seq`, handed to `hits` in order a run at a time. Rays
    /// are made and traced [`TRACE_RUN`] at a time (one call into the traversal for each run,
    /// and the caller's reads of the elements hit come together, where the memory system
    /// overlaps them).
    #[inline(always)]
    fn trace_run(
        &self,
        o: &Origin,
        seq: &Sequence,
        first: u32,
        count: u32,
        mut hits_of_run: impl FnMut(&[u32]),
    ) {
        let mut rays = [Ray {
            origin: glam::Vec3::ZERO,
            dir: glam::Vec3::ZERO,
            tmax: f32::MAX,
        }; TRACE_RUN];
        let mut dirs = [DVec3::ZERO; TRACE_RUN];
        let mut hits = [None; TRACE_RUN];
        let mut elements = [NONE; TRACE_RUN];
        let ignore = [o.surface; TRACE_RUN];
        let (vis, locator) = match &self.target {
            Target::Surfaces { vis, locator } => (*vis, Some(locator)),
            Target::Elements { vis } => (vis, None),
        };
        let mut r0 = 0;
        while r0 < count {
            let m = (count - r0).min(TRACE_RUN as u32) as usize;
            for (k, (ray, dir)) in rays[..m].iter_mut().zip(&mut dirs[..m]).enumerate() {
                let p = seq.point(first + r0 + k as u32);
                let x = sampling::point_on_polygon(&o.v[..o.len], p[0], p[1]) + o.lift * o.n;
                let d = cosine_direction(o.n, o.t, o.s, p[2], p[3]);
                *ray = Ray {
                    origin: x.as_vec3(),
                    dir: d.as_vec3(),
                    tmax: f32::MAX,
                };
                *dir = d;
            }
            vis.closest_hit_chunk(&rays[..m], &ignore[..m], &mut hits[..m]);
            for (((e, h), ray), &d) in elements[..m]
                .iter_mut()
                .zip(&hits[..m])
                .zip(&rays[..m])
                .zip(&dirs[..m])
            {
                *e = match (h, locator) {
                    (Some(h), Some(locator)) => 'e: {
                        let mut hs = SurfaceId(h.id);
                        if self.surface_normal[hs.index()].dot(d) >= 0.0 {
                            // The back of a face: the other side of a two-sided surface, or
                            // absorbed.
                            match self.mesh.twin(hs) {
                                Some(t) => hs = t,
                                None => break 'e NONE,
                            }
                        }
                        let x = ray.origin.as_dvec3() + ray.dir.as_dvec3() * h.t as f64;
                        locator.element(hs, x).0
                    }
                    (Some(h), None) if self.mesh.normal[h.id as usize].dot(d) < 0.0 => h.id,
                    _ => NONE,
                };
            }
            hits_of_run(&elements[..m]);
            r0 += m as u32;
        }
    }

    /// Shooting: element `j` casts `counts[j]` rays, each carrying `carry[j]` (power, per
    /// channel); returns the power that arrives at every element (before its reflectance).
    /// Sequence of element `j`: `sampler.sequence(mix64(key ^ j))`, points `0..counts[j]`.
    /// Bit-identical for any thread count.
    pub fn shoot(&self, counts: &[u32], carry: &[DVec3], key: u64) -> Vec<DVec3> {
        let n = self.len();
        assert_eq!(counts.len(), n, "shoot: counts has the wrong length");
        assert_eq!(carry.len(), n, "shoot: carry has the wrong length");
        let mut received = vec![DVec3::ZERO; n];
        // Tasks: runs of at most TASK_RAYS rays of one sender, in sender order.
        let mut tasks: Vec<(u32, u32, u32)> = Vec::new(); // (sender, first point, rays)
        for (j, &c) in counts.iter().enumerate() {
            let mut k = 0;
            while k < c {
                let m = (c - k).min(TASK_RAYS);
                tasks.push((j as u32, k, m));
                k += m;
            }
        }
        let mut hits = vec![NONE; SHOOT_BLOCK.min(counts.iter().map(|&c| c as usize).sum())];
        let mut t0 = 0;
        while t0 < tasks.len() {
            // One block: tasks t0..t1, at most SHOOT_BLOCK rays.
            let mut t1 = t0;
            let mut total = 0usize;
            let mut offsets = Vec::new();
            while t1 < tasks.len() && total + tasks[t1].2 as usize <= SHOOT_BLOCK {
                offsets.push(total);
                total += tasks[t1].2 as usize;
                t1 += 1;
            }
            let block = &tasks[t0..t1];
            let buf = &mut hits[..total];
            // Split the buffer into the tasks' slices.
            let mut slices: Vec<&mut [u32]> = Vec::with_capacity(block.len());
            let mut rest = buf;
            for &(_, _, m) in block {
                let (a, b) = rest.split_at_mut(m as usize);
                slices.push(a);
                rest = b;
            }
            slices
                .into_par_iter()
                .zip(block.par_iter())
                .for_each(|(out, &(j, k0, _))| {
                    let seq = self.sampler.sequence(mix64(key ^ j as u64));
                    let origin = self.origin(j as usize);
                    crate::simd::run(
                        #[inline(always)]
                        || {
                            let mut at = 0;
                            self.trace_run(&origin, &seq, k0, out.len() as u32, |run| {
                                out[at..at + run.len()].copy_from_slice(run);
                                at += run.len();
                            });
                        },
                    );
                });
            for (&(j, _, m), &off) in block.iter().zip(&offsets) {
                let c = carry[j as usize] * self.inv_exposed[j as usize];
                for &h in &hits[off..off + m as usize] {
                    if h != NONE {
                        received[h as usize] += c;
                    }
                }
            }
            self.rays.fetch_add(total as u64, Ordering::Relaxed);
            t0 = t1;
        }
        received
    }

    /// Gathering: element `i` casts about `k` times its share ([`sample_shares`]) cosine rays
    /// (`floor(k share + u)` for a uniform `u` of its own when `k` is fractional, so a fraction
    /// of a ray an element is possible) and averages
    /// `value` over the elements they land on (0 for absorbed rays), divided by its exposed
    /// fraction: an unbiased estimate of `(F value)_i`. Sequence of element `i`:
    /// `sampler.sequence(mix64(key ^ i))`.
    pub fn gather(&self, k: f64, value: &[DVec3], key: u64) -> Vec<DVec3> {
        let n = self.len();
        assert_eq!(value.len(), n, "gather: value has the wrong length");
        if k <= 0.0 {
            return vec![DVec3::ZERO; n];
        }
        let cast = AtomicU64::new(0);
        let out: Vec<DVec3> = (0..n)
            .into_par_iter()
            .with_min_len(64)
            .map(|i| {
                // A whole `k`: a whole number of rays (at least 1) and their plain mean. A
                // fractional `k`: `floor(k share + u)` rays weighted `1 / (k share)`.
                let (ki, kw) = if k.fract() == 0.0 {
                    let ki = ((k * self.share[i]).round() as u32).max(1);
                    (ki, ki as f64)
                } else {
                    let kw = k * self.share[i];
                    let u = Rng::new(mix64(key ^ i as u64 ^ 0x5bd1_e995)).next_f64();
                    ((kw + u).floor() as u32, kw)
                };
                if ki == 0 {
                    return DVec3::ZERO;
                }
                let seq = self.sampler.sequence(mix64(key ^ i as u64));
                let origin = self.origin(i);
                let sum = crate::simd::run(
                    #[inline(always)]
                    || {
                        let mut sum = DVec3::ZERO;
                        self.trace_run(&origin, &seq, 0, ki, |run| {
                            for &h in run {
                                if h != NONE {
                                    sum += value[h as usize];
                                }
                            }
                        });
                        sum
                    },
                );
                cast.fetch_add(ki as u64, Ordering::Relaxed);
                sum * (self.inv_exposed[i] / kw)
            })
            .collect();
        self.rays.fetch_add(cast.into_inner(), Ordering::Relaxed);
        out
    }

    /// Direct irradiance of every element, `H_i = (1 / a_i) int_{A_i} sum_l E_l F(x -> l) V dx`
    /// over its exposed part, by `k` samples an element: a point `x` on the element, an emitter
    /// triangle `l` chosen by power, its exact unoccluded point-to-polygon factor `F(x -> l)`
    /// (Lambert's formula, [`analytic::point_to_polygon`]) and one shadow ray to a uniform
    /// point `y` on it, which subtracts the kernel `cos_x cos_y / (pi r^2) area(l)` when
    /// blocked. The factor is a control variate: a lamp in full view costs no noise at all,
    /// however close (the plain area estimate is heavy-tailed next to a lamp's edge), and the
    /// estimate stays unbiased under partial occlusion. Sequence of element `i`:
    /// `sampler.sequence(mix64(key ^ i))`. Per-element means below 0 (rare, from the
    /// occlusion term) are clamped at 0.
    pub fn direct_irradiance(&self, emitters: &Emitters, k: u32, key: u64) -> Vec<DVec3> {
        let n = self.len();
        if emitters.is_empty() || k == 0 {
            return vec![DVec3::ZERO; n];
        }
        let cast = AtomicU64::new(0);
        let out: Vec<DVec3> = (0..n)
            .into_par_iter()
            .with_min_len(64)
            .map(|i| {
                let k = ((k as f64 * self.share[i]).round() as u32).max(1);
                cast.fetch_add(k as u64, Ordering::Relaxed);
                let seq = self.sampler.sequence(mix64(key ^ i as u64));
                let poly = self.mesh.polygon(ElementId(i as u32));
                let n_i = self.mesh.normal[i];
                let surface = self.mesh.occluder(ElementId(i as u32));
                let sum = crate::simd::run(
                    #[inline(always)]
                    || self.direct_samples(emitters, &seq, poly.vertices(), n_i, surface, k),
                );
                (sum * (self.inv_exposed[i] / k as f64)).max(DVec3::ZERO)
            })
            .collect();
        self.rays.fetch_add(cast.into_inner(), Ordering::Relaxed);
        out
    }

    /// The sum of `k` samples of [`RayTransport::direct_irradiance`] at points of polygon `poly`
    /// (normal `n_i`, occluder id `surface`).
    #[inline(always)]
    fn direct_samples(
        &self,
        emitters: &Emitters,
        seq: &Sequence,
        poly: &[DVec3],
        n_i: DVec3,
        surface: u32,
        k: u32,
    ) -> DVec3 {
        let mut sum = DVec3::ZERO;
        for r in 0..k {
            let p = seq.point(r);
            let x = sampling::point_on_polygon(poly, p[0], p[1]);
            // Dimension 2 picks the triangle and is reused, rescaled, for the point.
            let u = p[2] * emitters.total;
            let idx = emitters
                .cdf
                .partition_point(|&c| c <= u)
                .min(emitters.tris.len() - 1);
            let tri = &emitters.tris[idx];
            let f = match &tri.frame {
                Some(frame) => analytic::point_to_framed_polygon(x, n_i, &tri.v, frame),
                None => 0.0,
            };
            if f <= 0.0 {
                continue;
            }
            let lo = if idx == 0 { 0.0 } else { emitters.cdf[idx - 1] };
            let u2 = ((u - lo) / (emitters.cdf[idx] - lo)).clamp(0.0, 1.0 - f64::EPSILON);
            let y = sampling::point_on_polygon(&tri.v, u2, p[3]);
            let d = y - x;
            let r2 = d.length_squared();
            let (cos_x, cos_y) = (n_i.dot(d), -tri.normal.dot(d));
            let mut v = f;
            if r2 > 0.0
                && cos_x > 0.0
                && cos_y > 0.0
                && self.vis.occluded(
                    &Ray::segment(x, y),
                    [surface, self.mesh.surface_occluder(tri.surface)],
                )
            {
                v -= cos_x * cos_y / (r2 * r2) / PI * tri.area;
            }
            // The triangle was picked with probability area * mean(E) / total.
            sum += tri.e * (v * emitters.total / (tri.e_mean * tri.area));
        }
        sum
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::MeshParams;
    use crate::testing;

    /// The octant polynomials agree with libm, and the concentric map with its polar form.
    #[test]
    fn octant_sin_cos_matches_libm() {
        for k in 0..=2000 {
            let x = (k as f64 / 1000.0 - 1.0) * PI / 4.0;
            let (s, c) = sin_cos_octant(x);
            assert!(
                (s - x.sin()).abs() < 2e-9 && (c - x.cos()).abs() < 2e-9,
                "{x}"
            );
        }
        for k in 0..=64 {
            for l in 0..=64 {
                let (u, v) = (k as f64 / 64.0, l as f64 / 64.0);
                let (x, y) = concentric_disc(u, v);
                let (a, b) = (2.0 * u - 1.0, 2.0 * v - 1.0);
                let (r, phi) = if a * a > b * b {
                    (a, (PI / 4.0) * (b / a))
                } else if b != 0.0 {
                    (b, PI / 2.0 - (PI / 4.0) * (a / b))
                } else {
                    (0.0, 0.0)
                };
                assert!((x - r * phi.cos()).abs() < 2e-9 && (y - r * phi.sin()).abs() < 2e-9);
            }
        }
    }

    /// `trace_run` (rays made and traced a run at a time) against one ray at a time through
    /// `Visibility::closest_hit`, written out here: the same element for every ray, through
    /// both BVHs, over runs that end mid-way (150 rays: 64 + 64 + 22), a hit or two seen.
    #[test]
    fn traced_runs_match_rays_one_at_a_time() {
        let mesh = Mesh::subdivide(&testing::cornell_box(), MeshParams::Elements(300)).unwrap();
        let vis = surface_vis(&mesh);
        let over_surfaces = RayTransport::new(&mesh, &vis, None, Sampler::Sobol).unwrap();
        let over_elements = RayTransport::over_elements(&mesh, &vis, None, Sampler::Random);
        for rt in [&over_surfaces, &over_elements] {
            let mut landed = 0;
            for i in (0..mesh.len()).step_by(7) {
                let o = rt.origin(i);
                let seq = rt.sampler.sequence(mix64(11 ^ i as u64));
                let mut got = Vec::new();
                rt.trace_run(&o, &seq, 5, 150, |run| got.extend_from_slice(run));
                assert_eq!(got.len(), 150);
                for (r, &g) in got.iter().enumerate() {
                    let p = seq.point(5 + r as u32);
                    let x = sampling::point_on_polygon(&o.v[..o.len], p[0], p[1]) + o.lift * o.n;
                    let d = cosine_direction(o.n, o.t, o.s, p[2], p[3]);
                    let ray = Ray {
                        origin: x.as_vec3(),
                        dir: d.as_vec3(),
                        tmax: f32::MAX,
                    };
                    let want = match &rt.target {
                        Target::Surfaces { vis, locator } => match vis.closest_hit(&ray, o.surface)
                        {
                            Some(h) => {
                                let mut hs = SurfaceId(h.id);
                                let back = rt.surface_normal[hs.index()].dot(d) >= 0.0;
                                match (back, mesh.twin(hs)) {
                                    (false, _) => Some(hs),
                                    (true, Some(t)) => {
                                        hs = t;
                                        Some(hs)
                                    }
                                    (true, None) => None,
                                }
                                .map_or(NONE, |hs| {
                                    let y = ray.origin.as_dvec3() + ray.dir.as_dvec3() * h.t as f64;
                                    locator.element(hs, y).0
                                })
                            }
                            None => NONE,
                        },
                        Target::Elements { vis } => match vis.closest_hit(&ray, o.surface) {
                            Some(h) if mesh.normal[h.id as usize].dot(d) < 0.0 => h.id,
                            _ => NONE,
                        },
                    };
                    assert_eq!(g, want, "element {i}, ray {r}");
                    landed += (g != NONE) as usize;
                }
            }
            assert!(landed > 1000, "{landed}");
        }
    }

    fn surface_vis(mesh: &Mesh) -> Visibility {
        let (t, ids) = mesh.surface_triangles();
        Visibility::build(&t, &ids)
    }

    /// In a closed box every cosine ray lands on a front face: gathering a constant gives the
    /// constant (row sums 1), through either BVH.
    #[test]
    fn closed_box_rows_sum_to_one_either_way() {
        let scene = testing::closed_box(DVec3::new(1.0, 2.0, 1.5), 0.5, 0.0);
        let mesh = Mesh::subdivide(&scene, MeshParams::MaxEdge(0.3)).unwrap();
        let vis = surface_vis(&mesh);
        let ones = vec![DVec3::ONE; mesh.len()];
        let by_surface = RayTransport::new(&mesh, &vis, None, Sampler::Sobol).unwrap();
        let by_element = RayTransport::over_elements(&mesh, &vis, None, Sampler::Sobol);
        assert!(by_element.over_element_triangles());
        for rt in [&by_surface, &by_element] {
            let g = rt.gather(64.0, &ones, 1);
            for (i, v) in g.iter().enumerate() {
                assert_eq!(*v, DVec3::ONE, "element {i}");
            }
            // 64 rays an element on average (shares by area, rounded per element).
            let (cast, want) = (rt.rays_cast() as f64, 64.0 * mesh.len() as f64);
            assert!((cast - want).abs() <= mesh.len() as f64, "{cast} vs {want}");
        }
    }

    /// On the Cornell box (occluders, an open front) the two ways find the same elements:
    /// shooting from every element lands the same power per object to sampling noise.
    #[test]
    fn surface_and_element_bvh_agree_on_the_cornell_box() {
        let mesh = Mesh::subdivide(&testing::cornell_box(), MeshParams::Elements(400)).unwrap();
        let vis = surface_vis(&mesh);
        let a = RayTransport::new(&mesh, &vis, None, Sampler::Sobol).unwrap();
        let b = RayTransport::over_elements(&mesh, &vis, None, Sampler::Sobol);
        let counts = vec![256u32; mesh.len()];
        let carry = vec![DVec3::ONE; mesh.len()];
        let (ra, rb) = (a.shoot(&counts, &carry, 3), b.shoot(&counts, &carry, 3));
        let objects = mesh.elements_by_object();
        let total: f64 = counts.iter().map(|&c| c as f64).sum();
        for els in objects {
            let sa: f64 = els.iter().map(|e| ra[e.index()].x).sum();
            let sb: f64 = els.iter().map(|e| rb[e.index()].x).sum();
            // Same points, same directions: only rays grazing an edge may differ.
            assert!((sa - sb).abs() <= 1e-3 * total, "{sa} vs {sb}");
        }
    }
}
