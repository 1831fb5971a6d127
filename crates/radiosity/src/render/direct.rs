//! Direct light per pixel: the rendering pass recomputes the light that arrives straight from the
//! emitters at every visible point, and takes only the indirect light from the element solution.
//!
//! Why: a constant (or Gouraud-interpolated) element radiosity cannot show a shadow edge that
//! runs through an element, so the image error of a mesh solution is dominated by the few
//! elements under penumbrae and at contact edges. Direct light varies fastest and is cheap to
//! evaluate exactly at a point; indirect light is smooth and is what the coarse solution is good
//! at. This split is the classic rendering pass of radiosity systems (Lightscape's ray-traced
//! direct illumination; Kok & Jansen 1991 "Source selection for the direct lighting computation
//! in global illumination"; the "final pass" of Wallace et al. 1989 computes radiosity at pixel
//! sample points from the element solution in the same spirit). The solution itself stays view
//! independent: this only changes how a picture of it is made.
//!
//! Method. The radiosity at a surface point `x` (element `e`, normal `n`) is
//!
//! ```text
//! B(x) = E_e + rho_e (H_direct(x) + H_indirect(x))
//! H_direct(x) = sum over emitting surfaces k:  E_k F(x -> k) V_k(x)
//! ```
//!
//! - `F(x -> k)`: the exact unoccluded point-to-polygon factor (Lambert's contour formula,
//!   [`analytic::point_to_polygon`]), so a fully lit point has no sampling noise at all.
//! - `V_k(x) = sum_s K_s v_s / sum_s K_s`: the kernel-weighted visible fraction of `m x m`
//!   jittered stratified points `y_s` on `k` (`K_s = cos_x cos_y / r^2` up to a constant, `v_s`
//!   one shadow ray through a BVH over the unmeshed surfaces, ignoring the two surfaces
//!   involved, which are planar and cannot occlude themselves). Exact where `k` is fully visible
//!   or fully hidden; a consistent ratio estimate in penumbrae. Adaptive: when the first `m^2`
//!   rays disagree, an independent, larger set replaces them, sized so that a pixel spends
//!   about 64 rays per emitter in a penumbra (64 per sample at 1 spp, 16 at 4 spp, none extra
//!   from 16 spp on); penumbrae get the rays.
//! - `H_indirect`: per element, the irradiance the solution carries minus its direct part,
//!   `H_ind_i = (B_i - E_i) / rho_i - sum_{j emitting} F_ij E_j`
//!   ([`crate::pipeline::indirect_irradiance`]), reconstructed at `x` like the radiosity is
//!   (Gouraud from area-weighted vertex values, or flat).
//!
//! Only the *emitted* part `E_k` of an emitter is direct; light the emitter reflects is in the
//! indirect term, as it is in the element solution.
//!
//! Many emitters (Kok & Jansen 1991 select sources per point; here by importance): with more
//! emitting surfaces than `picks` (`--light-picks`; default [`DEFAULT_LIGHT_PICKS`] = 8), a
//! pixel sample does not visit every one: it draws `picks` stratified picks from a light tree
//! ([`super::light_tree`]: power, distance and orientation bounds) and divides each emitter's
//! term above by its pick probability, `H_direct ~= (1/P) sum_j E_kj F(x -> kj) V_kj / p(kj)`.
//! Unbiased (every emitter that can light `x` has `p > 0`), the same answer in expectation as
//! visiting all; scenes with at most `picks` emitting surfaces (the Cornell box has one) still
//! visit every one, bit for bit as before. `picks = 0` always visits every one.
//!
//! Cost: per pixel sample, one point-to-polygon factor and `m^2` shadow rays (plus the
//! refinement in a penumbra) per emitting surface visited: at most `picks` of them, plus
//! `O(picks log n)` tree nodes. Memory: the vertex values of `H_indirect`, the emitters and a
//! tree of `2n` nodes.

use super::light_tree::{LightBounds, LightTree};
use crate::error::{Error, Result};
use crate::form_factor::analytic;
use crate::geometry;
use crate::ids::SurfaceId;
use crate::mesh::Mesh;
use crate::sampling::{self, Rng};
use crate::visibility::{Ray, Visibility};
use glam::DVec3;

/// Points per side of the penumbra refinement of [`DirectLight::direct_irradiance`].
const PENUMBRA_SIDE: usize = 8;

/// Shadow rays per pixel (and emitter) that penumbra refinement aims at: a pixel of `spp`
/// samples refines each to about `PENUMBRA_RAYS_PER_PIXEL / spp` rays ([`refine_side`]).
pub const PENUMBRA_RAYS_PER_PIXEL: usize = 64;

/// Points per side of the penumbra refinement for a pixel of `spp` samples: about
/// `PENUMBRA_RAYS_PER_PIXEL / spp` rays per sample; 0 (no refinement) when the pixel's first
/// rays already reach that many.
pub fn refine_side(spp: usize, per_side: usize) -> usize {
    let want = (PENUMBRA_RAYS_PER_PIXEL as f64 / spp.max(1) as f64)
        .sqrt()
        .ceil() as usize;
    if want > per_side {
        want
    } else {
        0
    }
}

/// One emitting surface.
#[derive(Clone, Debug)]
struct Emitter {
    /// Its corners (convex, planar, counter-clockwise).
    poly: Vec<DVec3>,
    /// Its normal.
    normal: DVec3,
    /// Emitted radiosity `E = pi L_e`.
    e: DVec3,
    /// Its surface id (ignored by its own shadow rays).
    surface: u32,
}

/// Emitting surfaces a pixel sample picks from the light tree by default (0: visit every one).
/// Scenes with at most this many emitting surfaces visit every one anyway. Measured on the
/// 120-light room (`bench/many_lights`, 128 x 96 at 16 spp): image means within 0.005% of
/// visiting every light, 16 x 16 tiles within 0.3%, render 31.8 s -> 15.7 s, 14x fewer shadow
/// rays. (It was 0 while a pick that hit a dead end ended the pixel's remaining picks: tiles
/// read up to 37% low.)
pub const DEFAULT_LIGHT_PICKS: usize = 8;

/// Everything the renderer needs to recompute direct light at pixel samples.
pub struct DirectLight {
    emitters: Vec<Emitter>,
    occluders: Visibility,
    /// Per element: indirect irradiance.
    indirect: Vec<DVec3>,
    /// Per mesh vertex: indirect irradiance (for smooth shading; border vertices extrapolated).
    indirect_vertex: Vec<DVec3>,
    /// Per element: reflectance and emitted radiosity.
    rho: Vec<DVec3>,
    emission: Vec<DVec3>,
    /// Points per emitter side (`m`).
    per_side: usize,
    /// The light tree over `emitters`.
    tree: LightTree,
    /// Picks per pixel sample (0: visit every emitter).
    picks: usize,
    /// Final-gather rays per pixel sample (0: indirect light from the elements).
    final_gather: usize,
}

impl DirectLight {
    /// Sets up the pass for `mesh` with per-element indirect irradiance `indirect` (see the
    /// module header) and `samples` shadow rays per emitter per pixel sample (rounded down to a
    /// square, at least 1).
    pub fn new(mesh: &Mesh, indirect: &[DVec3], samples: u32) -> Result<DirectLight> {
        if indirect.len() != mesh.len() {
            return Err(Error::InvalidArgument(format!(
                "indirect irradiance has {} values for {} elements",
                indirect.len(),
                mesh.len()
            )));
        }
        if samples == 0 {
            return Err(Error::InvalidArgument(
                "light samples must be at least 1".into(),
            ));
        }
        let emitters: Vec<Emitter> = mesh
            .surface_polys
            .iter()
            .enumerate()
            .filter_map(|(s, p)| {
                let m = &mesh.materials[mesh.surface_material[s].index()];
                let e = m.emitted_radiosity();
                let v = p.vertices();
                let normal = geometry::normal(v);
                (e.max_element() > 0.0 && normal != DVec3::ZERO).then(|| Emitter {
                    poly: v.to_vec(),
                    normal,
                    e,
                    surface: mesh.surface_occluder(SurfaceId(s as u32)),
                })
            })
            .collect();
        let bounds: Vec<LightBounds> = emitters
            .iter()
            .map(|em| LightBounds {
                lo: em
                    .poly
                    .iter()
                    .copied()
                    .fold(DVec3::splat(f64::INFINITY), DVec3::min),
                hi: em
                    .poly
                    .iter()
                    .copied()
                    .fold(DVec3::splat(f64::NEG_INFINITY), DVec3::max),
                power: geometry::area(&em.poly) * em.e.element_sum() / 3.0,
                normal: em.normal,
            })
            .collect();
        let (tris, ids) = mesh.surface_triangles();
        Ok(DirectLight {
            tree: LightTree::build(&bounds),
            picks: DEFAULT_LIGHT_PICKS,
            final_gather: 0,
            emitters,
            occluders: Visibility::build(&tris, &ids),
            indirect: indirect.to_vec(),
            indirect_vertex: super::vertex_values_extrapolated(mesh, indirect)?,
            rho: mesh.rho(),
            emission: mesh.emission(),
            per_side: ((samples as f64).sqrt().floor() as usize).max(1),
        })
    }

    /// Sets the emitting surfaces picked per pixel sample from the light tree (0: visit every
    /// one; scenes with at most `picks` emitting surfaces visit every one as well).
    pub fn with_picks(mut self, picks: usize) -> Self {
        self.picks = picks;
        self
    }

    /// Sets the final-gather rays per pixel sample (0: off; see [`super::gather`]).
    pub fn with_final_gather(mut self, rays: usize) -> Self {
        self.final_gather = rays;
        self
    }

    /// Light picks per pixel sample (0: every emitter).
    pub fn picks(&self) -> usize {
        self.picks
    }

    /// Final-gather rays per pixel sample.
    pub fn final_gather(&self) -> usize {
        self.final_gather
    }

    /// Reflectance of element `e`.
    pub(crate) fn rho(&self, e: usize) -> DVec3 {
        self.rho[e]
    }

    /// Emitted radiosity of element `e`.
    pub(crate) fn emission(&self, e: usize) -> DVec3 {
        self.emission[e]
    }

    /// Number of emitting surfaces.
    pub fn emitters(&self) -> usize {
        self.emitters.len()
    }

    /// Shadow-ray points per emitter side per pixel sample.
    pub fn per_side(&self) -> usize {
        self.per_side
    }

    /// Shadow rays per emitter per pixel sample.
    pub fn samples(&self) -> usize {
        self.per_side * self.per_side
    }

    /// Direct irradiance at point `x` (normal `n`, unit) of the surface whose occluder id
    /// ([`Mesh::occluder`]) is `surface`; `key` seeds the light samples. Returns the irradiance and the number of shadow rays cast.
    ///
    /// Adaptive: `m x m` stratified shadow rays first; when they disagree (the point is in a
    /// penumbra), a fresh, independent set of `PENUMBRA x` as many replaces them, so shadow
    /// edges get many rays and fully lit or fully hidden points cost `m^2`.
    pub fn direct_irradiance(&self, x: DVec3, n: DVec3, surface: u32, key: u64) -> (DVec3, u64) {
        self.direct_irradiance_with(x, n, surface, key, PENUMBRA_SIDE)
    }

    /// [`Self::direct_irradiance`], refining penumbrae to `refine x refine` points (0: no
    /// refinement, where a pixel takes so many samples that their mean is smooth anyway).
    pub fn direct_irradiance_with(
        &self,
        x: DVec3,
        n: DVec3,
        surface: u32,
        key: u64,
        refine: usize,
    ) -> (DVec3, u64) {
        let mut h = DVec3::ZERO;
        let mut rays = 0u64;
        let picks = self.picks;
        if picks == 0 || self.emitters.len() <= picks {
            for k in 0..self.emitters.len() {
                let (hk, r) = self.emitter_irradiance(k, x, n, surface, key, refine);
                h += hk;
                rays += r;
            }
        } else {
            // `picks` stratified picks from the light tree, each divided by its probability.
            let mut rng = Rng::new(sampling::mix64(key ^ 0x6a09_e667_f3bc_c909));
            for j in 0..picks {
                let u = (j as f64 + rng.next_f64()) / picks as f64;
                // A pick that ends where no emitter can shine adds 0 (the estimate stays
                // unbiased: every emitter that lights `x` keeps a probability > 0); the other
                // strata still count.
                let Some((k, p)) = self.tree.sample(x, n, u) else {
                    continue;
                };
                let pick_key = sampling::mix64(key ^ (j as u64 + 1).wrapping_mul(0x9e37_79b9));
                let (hk, r) = self.emitter_irradiance(k as usize, x, n, surface, pick_key, refine);
                h += hk / (p * picks as f64);
                rays += r;
            }
        }
        (h, rays)
    }

    /// Direct irradiance at `x` from emitter `k` alone (the exact unoccluded factor times the
    /// kernel-weighted visible fraction, see the module header), and the shadow rays cast.
    fn emitter_irradiance(
        &self,
        k: usize,
        x: DVec3,
        n: DVec3,
        surface: u32,
        key: u64,
        refine: usize,
    ) -> (DVec3, u64) {
        let em = &self.emitters[k];
        let mut rays = 0u64;
        if em.surface == surface {
            return (DVec3::ZERO, 0);
        }
        let f = analytic::point_to_polygon(x, n, &em.poly);
        if f <= 0.0 {
            return (DVec3::ZERO, 0);
        }
        let mut rng = Rng::new(sampling::mix64(key ^ (k as u64).wrapping_mul(0x2545_f491)));
        let mut side = self.per_side;
        let v = loop {
            let (mut seen, mut total, mut blocked) = (0.0, 0.0, 0usize);
            // `side x side` jittered strata, drawn in the order of
            // `sampling::stratified_points`, without storing them.
            let inv = 1.0 / side as f64;
            for cell in 0..side * side {
                let (a, b) = ((cell / side) as f64, (cell % side) as f64);
                let u = (a + rng.next_f64()) * inv;
                let w = (b + rng.next_f64()) * inv;
                let y = sampling::point_on_polygon(&em.poly, u, w);
                let d = y - x;
                let w = n.dot(d).max(0.0) * (-em.normal.dot(d)).max(0.0);
                if w <= 0.0 {
                    continue;
                }
                let r2 = d.length_squared();
                let kern = w / (r2 * r2);
                total += kern;
                rays += 1;
                if self
                    .occluders
                    .occluded(&Ray::segment(x, y), [surface, em.surface])
                {
                    blocked += 1;
                } else {
                    seen += kern;
                }
            }
            let mixed = blocked > 0 && seen > 0.0;
            if mixed && refine > self.per_side && side == self.per_side {
                side = refine;
                continue;
            }
            break if total > 0.0 { seen / total } else { 0.0 };
        };
        (em.e * (f * v), rays)
    }

    /// Radiosity at point `x` of element `e` seen from the front: emission plus reflected
    /// direct and indirect light. `smooth` interpolates the indirect part from the vertices;
    /// `refine` is the penumbra refinement's points per side (0: none).
    pub(crate) fn radiosity(
        &self,
        mesh: &Mesh,
        e: usize,
        x: DVec3,
        smooth: bool,
        key: u64,
        refine: usize,
    ) -> (DVec3, u64) {
        let rho = self.rho[e];
        if rho.max_element() <= 0.0 {
            return (self.emission[e], 0);
        }
        let (hd, rays) =
            self.direct_irradiance_with(x, mesh.normal[e], mesh.occluder(e.into()), key, refine);
        let hi = if smooth {
            super::interpolate(mesh, &self.indirect_vertex, e, x)
        } else {
            self.indirect[e]
        };
        (self.emission[e] + rho * (hd + hi.max(DVec3::ZERO)), rays)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::form_factor::analytic::point_to_polygon;
    use crate::ids::{MaterialId, ObjectId};
    use crate::scene::{Material, Object, Scene};
    use std::f64::consts::PI;

    /// A floor (z = 0, facing up), a square light above it (facing down) and, optionally, an
    /// opaque square blocker between them.
    fn scene(blocker: bool) -> Scene {
        let mut s = Scene::default();
        s.materials.push(Material {
            name: "grey".into(),
            rho: DVec3::splat(0.5),
            emission: DVec3::ZERO,
        });
        s.materials.push(Material {
            name: "light".into(),
            rho: DVec3::ZERO,
            emission: DVec3::new(1.0, 2.0, 3.0),
        });
        for name in ["floor", "light", "blocker"] {
            s.objects.push(Object { name: name.into() });
        }
        let q = |z: f64, h: f64, up: bool| {
            let mut v = vec![
                DVec3::new(-h, -h, z),
                DVec3::new(h, -h, z),
                DVec3::new(h, h, z),
                DVec3::new(-h, h, z),
            ];
            if !up {
                v.reverse();
            }
            v
        };
        s.add_polygon(&q(0.0, 4.0, true), ObjectId(0), MaterialId(0), 1);
        s.add_polygon(&q(2.0, 0.5, false), ObjectId(1), MaterialId(1), 2);
        if blocker {
            // Covers x < 0 only, halfway up: the point below the light's centre is in penumbra.
            let v = vec![
                DVec3::new(-3.0, -3.0, 1.0),
                DVec3::new(0.0, -3.0, 1.0),
                DVec3::new(0.0, 3.0, 1.0),
                DVec3::new(-3.0, 3.0, 1.0),
            ];
            s.add_polygon(&v, ObjectId(2), MaterialId(0), 3);
        }
        s
    }

    fn light_poly() -> Vec<DVec3> {
        vec![
            DVec3::new(-0.5, 0.5, 2.0),
            DVec3::new(0.5, 0.5, 2.0),
            DVec3::new(0.5, -0.5, 2.0),
            DVec3::new(-0.5, -0.5, 2.0),
        ]
    }

    #[test]
    fn unoccluded_direct_light_is_the_analytic_factor_exactly() {
        let s = scene(false);
        let mesh = Mesh::subdivide(&s, crate::mesh::MeshParams::Coarse).unwrap();
        let dl = DirectLight::new(&mesh, &vec![DVec3::ZERO; mesh.len()], 4).unwrap();
        assert_eq!(dl.emitters(), 1);
        for x in [
            DVec3::ZERO,
            DVec3::new(1.3, -0.7, 0.0),
            DVec3::new(3.9, 3.9, 0.0),
        ] {
            let (h, rays) = dl.direct_irradiance(x, DVec3::Z, 0, 7);
            let f = point_to_polygon(x, DVec3::Z, &light_poly());
            let e = DVec3::new(1.0, 2.0, 3.0) * PI;
            assert_eq!(rays, 4);
            assert!(
                (h - e * f).abs().max_element() <= 1e-12 * e.z,
                "{h} vs {}",
                e * f
            );
        }
    }

    #[test]
    fn penumbra_matches_an_independent_integration() {
        let s = scene(true);
        let mesh = Mesh::subdivide(&s, crate::mesh::MeshParams::Coarse).unwrap();
        let dl = DirectLight::new(&mesh, &vec![DVec3::ZERO; mesh.len()], 64).unwrap();
        // Under the light's centre the blocker (plane z = 1, x < 0) hides exactly the part of
        // the light with x < 0 (by symmetry of the projection through z = 1 from z = 0 to
        // z = 2, the shadow line x = 0 maps to x = 0). So the direct light is the factor to the
        // half x > 0: compare with the analytic factor of that half.
        let x = DVec3::ZERO;
        let half = vec![
            DVec3::new(0.0, 0.5, 2.0),
            DVec3::new(0.5, 0.5, 2.0),
            DVec3::new(0.5, -0.5, 2.0),
            DVec3::new(0.0, -0.5, 2.0),
        ];
        let want = point_to_polygon(x, DVec3::Z, &half) * PI * 3.0;
        let mut mean = 0.0;
        let trials = 64;
        for t in 0..trials {
            mean += dl.direct_irradiance(x, DVec3::Z, 0, t).0.z / trials as f64;
        }
        assert!(
            (mean - want).abs() <= 0.01 * want,
            "penumbra {mean} vs analytic half {want}"
        );
        // Deep in the umbra (far left, the blocker hides the whole light) it is exactly 0.
        let (h, _) = dl.direct_irradiance(DVec3::new(-1.5, 0.0, 0.0), DVec3::Z, 0, 1);
        assert_eq!(h, DVec3::ZERO);
    }

    #[test]
    fn pixel_radiosity_adds_emission_and_reflected_light() {
        let s = scene(false);
        let mesh = Mesh::subdivide(&s, crate::mesh::MeshParams::Coarse).unwrap();
        let ind = vec![DVec3::new(0.1, 0.2, 0.3); mesh.len()];
        let dl = DirectLight::new(&mesh, &ind, 1).unwrap();
        let floor = (0..mesh.len()).find(|&e| mesh.surface[e].0 == 0).unwrap();
        let light = (0..mesh.len()).find(|&e| mesh.surface[e].0 == 1).unwrap();
        let x = DVec3::new(0.2, 0.1, 0.0);
        let (b, _) = dl.radiosity(&mesh, floor, x, true, 3, PENUMBRA_SIDE);
        let (hd, _) = dl.direct_irradiance(x, DVec3::Z, 0, 3);
        let want = 0.5 * (hd + DVec3::new(0.1, 0.2, 0.3));
        assert!((b - want).abs().max_element() < 1e-12);
        // The light reflects nothing (rho = 0): it shows its emission only.
        let (b, rays) = dl.radiosity(
            &mesh,
            light,
            DVec3::new(0.0, 0.0, 2.0),
            true,
            3,
            PENUMBRA_SIDE,
        );
        assert_eq!(b, DVec3::new(1.0, 2.0, 3.0) * PI);
        assert_eq!(rays, 0);
    }

    /// A 10 x 10 floor (z = 0, facing up) under `count` small square lights at z = 3 (facing
    /// down, emitted radiance growing with the index), and optionally a two-sided blocker at
    /// z = 1.5 covering x < 3.
    fn many_lights(count: usize, blocker: bool) -> (Scene, Vec<Vec<DVec3>>) {
        let mut s = Scene::default();
        s.materials.push(Material {
            name: "grey".into(),
            rho: DVec3::splat(0.5),
            emission: DVec3::ZERO,
        });
        s.objects.push(Object {
            name: "floor".into(),
        });
        s.add_polygon(
            &crate::testing::rect_z(0.0, 10.0, 0.0, 10.0, 0.0, true),
            ObjectId(0),
            MaterialId(0),
            1,
        );
        let mut rng = Rng::new(17);
        let mut polys = Vec::new();
        for k in 0..count {
            s.materials.push(Material {
                name: format!("light{k}"),
                rho: DVec3::ZERO,
                emission: DVec3::new(1.0, 0.5, 0.25) * (1.0 + k as f64 / count as f64),
            });
            s.objects.push(Object {
                name: format!("light{k}"),
            });
            // Jittered on a 12 x 10 grid over [1, 9]^2, never overlapping (overlapping
            // coplanar lights shadow each other's sample points: the exhaustive pass is then
            // not the analytic sum).
            let (i, j) = ((k % 12) as f64, (k / 12) as f64);
            let cx = 1.0 + (i + 0.5) * 8.0 / 12.0 + 0.1 * (rng.next_f64() - 0.5);
            let cy = 1.0 + (j + 0.5) * 8.0 / 10.0 + 0.1 * (rng.next_f64() - 0.5);
            let p = crate::testing::rect_z(cx - 0.2, cx + 0.2, cy - 0.2, cy + 0.2, 3.0, false);
            s.add_polygon(&p, ObjectId(k as u32 + 1), MaterialId(k as u32 + 1), 2 + k);
            polys.push(p);
        }
        if blocker {
            s.objects.push(Object {
                name: "blocker".into(),
            });
            let o = ObjectId(count as u32 + 1);
            s.add_polygon(
                &crate::testing::rect_z(-1.0, 3.0, -1.0, 11.0, 1.5, false),
                o,
                MaterialId(0),
                3 + count,
            );
            s.add_polygon(
                &crate::testing::rect_z(-1.0, 3.0, -1.0, 11.0, 1.5, true),
                o,
                MaterialId(0),
                4 + count,
            );
        }
        (s, polys)
    }

    /// Mean and standard error of the mean of the red channel over `keys` keys.
    fn mean_se(dl: &DirectLight, x: DVec3, keys: u64) -> (f64, f64) {
        let (mut m, mut q) = (0.0, 0.0);
        for key in 0..keys {
            let h = dl.direct_irradiance(x, DVec3::Z, 0, key).0.x;
            m += h;
            q += h * h;
        }
        let m = m / keys as f64;
        let var = (q / keys as f64 - m * m).max(0.0);
        (m, (var / keys as f64).sqrt())
    }

    #[test]
    fn light_tree_picks_are_unbiased_against_the_analytic_sum_and_the_exhaustive_estimator() {
        let count = 120;
        for blocker in [false, true] {
            let (s, polys) = many_lights(count, blocker);
            let mesh = Mesh::subdivide(&s, crate::mesh::MeshParams::Coarse).unwrap();
            let zero = vec![DVec3::ZERO; mesh.len()];
            let all = DirectLight::new(&mesh, &zero, 4).unwrap().with_picks(0);
            let picked = DirectLight::new(&mesh, &zero, 4).unwrap().with_picks(4);
            assert_eq!(all.emitters(), count);
            for x in [DVec3::new(2.0, 3.0, 0.0), DVec3::new(7.5, 6.0, 0.0)] {
                let (ma, sa) = mean_se(&all, x, 400);
                let (mp, sp) = mean_se(&picked, x, 4000);
                let tol = 4.0 * (sa * sa + sp * sp).sqrt();
                assert!(
                    (ma - mp).abs() <= tol,
                    "{x} {blocker}: all {ma} picked {mp} +- {tol}"
                );
                if !blocker || x.x > 6.0 {
                    // Nothing between x and the lights (a segment from x = 7.5 to a light at
                    // x >= 1 crosses z = 1.5 at x >= 4.25, past the blocker): the exhaustive
                    // pass is the analytic sum exactly, and the picks agree with it in
                    // expectation.
                    let want: f64 = polys
                        .iter()
                        .enumerate()
                        .map(|(k, p)| {
                            PI * (1.0 + k as f64 / count as f64) * point_to_polygon(x, DVec3::Z, p)
                        })
                        .sum();
                    assert!(
                        // (sa: the rounding of the one-pass variance, ~1e-8 of ma, when every
                        // key gives the same value.)
                        sa <= 1e-6 * ma && (ma - want).abs() <= 1e-12 * want,
                        "{ma} vs {want} (sa {sa})"
                    );
                    assert!((mp - want).abs() <= 4.0 * sp, "{mp} vs {want} +- {sp}");
                    // A pick costs at most 4 shadow rays: 16 per sample instead of 480.
                    let (_, rays) = picked.direct_irradiance(x, DVec3::Z, 0, 1);
                    assert!(rays <= 16, "{rays}");
                }
            }
        }
    }

    #[test]
    fn few_emitters_are_visited_every_one() {
        // One light: picking and visiting give the same bits.
        let s = scene(true);
        let mesh = Mesh::subdivide(&s, crate::mesh::MeshParams::Coarse).unwrap();
        let zero = vec![DVec3::ZERO; mesh.len()];
        let a = DirectLight::new(&mesh, &zero, 4).unwrap();
        let b = DirectLight::new(&mesh, &zero, 4).unwrap().with_picks(0);
        assert_eq!(a.picks(), DEFAULT_LIGHT_PICKS);
        for key in 0..20 {
            let x = DVec3::new(-0.3, 0.1, 0.0);
            assert_eq!(
                a.direct_irradiance(x, DVec3::Z, 0, key),
                b.direct_irradiance(x, DVec3::Z, 0, key)
            );
        }
    }

    #[test]
    fn bad_inputs_are_errors() {
        let s = scene(false);
        let mesh = Mesh::subdivide(&s, crate::mesh::MeshParams::Coarse).unwrap();
        assert!(DirectLight::new(&mesh, &[], 4).is_err());
        assert!(DirectLight::new(&mesh, &vec![DVec3::ZERO; mesh.len()], 0).is_err());
    }
}
