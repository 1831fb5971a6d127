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
//! Cost: per pixel sample, one point-to-polygon factor and `m^2` shadow rays (plus the
//! refinement in a penumbra) per emitting surface (not per emitter element): linear in the number of emitting surfaces, meant for
//! scenes with a few area lights. Memory: the vertex values of `H_indirect`.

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
        let emitters = mesh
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
        let (tris, ids) = mesh.surface_triangles();
        Ok(DirectLight {
            emitters,
            occluders: Visibility::build(&tris, &ids),
            indirect: indirect.to_vec(),
            indirect_vertex: super::vertex_values_extrapolated(mesh, indirect)?,
            rho: mesh.rho(),
            emission: mesh.emission(),
            per_side: ((samples as f64).sqrt().floor() as usize).max(1),
        })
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
        for (k, em) in self.emitters.iter().enumerate() {
            if em.surface == surface {
                continue;
            }
            let f = analytic::point_to_polygon(x, n, &em.poly);
            if f <= 0.0 {
                continue;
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
            h += em.e * (f * v);
        }
        (h, rays)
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

    #[test]
    fn bad_inputs_are_errors() {
        let s = scene(false);
        let mesh = Mesh::subdivide(&s, crate::mesh::MeshParams::Coarse).unwrap();
        assert!(DirectLight::new(&mesh, &[], 4).is_err());
        assert!(DirectLight::new(&mesh, &vec![DVec3::ZERO; mesh.len()], 0).is_err());
    }
}
