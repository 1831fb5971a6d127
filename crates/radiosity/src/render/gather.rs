//! Final gather: the first indirect bounce computed per pixel sample, later bounces read from the
//! element solution.
//!
//! Method ("stochastic ray tracing with final gathers" of RenderPark; Reichert 1992, "A two-pass
//! radiosity method driven by lights and viewer position"; Lischinski, Tampieri & Greenberg 1993
//! gather the same way from a coarse solution). At a visible point `x` (normal `n`) the
//! radiosity is `B(x) = E(x) + rho(x) (H_direct(x) + H_indirect(x))`; [`super::direct`] gives
//! `H_direct` from the emitters' emission. The rest of the irradiance is light *reflected*
//! by the surfaces `x` sees:
//!
//! ```text
//! H_indirect(x) = integral over the hemisphere of (B(y) - E(y)) / pi cos(theta) dw
//!              ~= (1/N) sum_k (B(y_k) - E(y_k))      (y_k hit by cosine-distributed rays)
//! ```
//!
//! with `B(y)` read from the solution where each ray hits (Gouraud-interpolated like the image,
//! or the element's constant value with flat shading). Emitters' own emission `E` is left out
//! there because the direct estimator counts it; what an emitter reflects is kept. So the error
//! of the element solution enters only after one more bounce, averaged over the hemisphere,
//! instead of showing directly as blotches and leaks at corners and contact edges.
//!
//! Sampling: the `N` rays of each of a pixel's `c` samples together form one jittered
//! Hammersley set of `G = c N` points over the unit square (point `i = s + j c` for ray `j` of
//! sample `s`: `u1 = (i + xi) / G`, `u2` the base-2 radical inverse of `i`, rotated by a
//! per-pixel offset), lifted to the cosine-weighted hemisphere by Malley's method (the unit
//! disc, `r = sqrt(u1)`, `phi = 2 pi u2`, projected up). A pixel's gather rays are therefore
//! stratified over the whole hemisphere however they are split between samples. Rays leave
//! from `x` moved `1e-4 (1 + max|x|)` along `n` and ignore the element they leave from.
//!
//! Parameters: `N` (`--final-gather`, default 0 = off); pixels resampled by the adaptive
//! antialiasing keep about the same gather rays per pixel (at least one per sample).
//! Cost: `N` closest-hit queries per pixel sample, against the element BVH of the image.
//! Limits: one-sided faces: a ray that meets the back of a face or leaves the scene gathers 0.

use super::interpolate;
use crate::geometry;
use crate::mesh::Mesh;
use crate::sampling::{self, Rng};
use crate::visibility::{Ray, Visibility};
use glam::DVec3;

/// Which gather rays a pixel sample casts: sample `index` of the pixel's `count`, `rays` each.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Stratum {
    /// Pixel index (seeds the per-pixel rotation).
    pub pixel: u64,
    /// Which of the pixel's samples this is.
    pub index: usize,
    /// How many samples the pixel's set has.
    pub count: usize,
    /// Gather rays per sample.
    pub rays: usize,
}

/// The base-2 radical inverse (van der Corput) of `i`.
#[inline]
fn radical_inverse2(i: u64) -> f64 {
    (i.reverse_bits() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// The solution where gather rays hit.
pub(crate) struct Gather<'a> {
    pub mesh: &'a Mesh,
    pub vis: &'a Visibility,
    /// Per element radiosity.
    pub b: &'a [DVec3],
    /// Per vertex radiosity (smooth shading), or `None` (flat).
    pub vertex_b: Option<&'a [DVec3]>,
    /// Per element emitted radiosity.
    pub emission: &'a [DVec3],
    pub seed: u64,
}

impl Gather<'_> {
    /// Reflected radiosity `B - E` the solution holds at the front of element `j` at `y`.
    fn reflected(&self, j: usize, y: DVec3) -> DVec3 {
        let b = match self.vertex_b {
            Some(vb) => interpolate(self.mesh, vb, j, y),
            None => self.b[j],
        };
        (b - self.emission[j]).max(DVec3::ZERO)
    }

    /// Indirect irradiance at `x` (unit normal `n`) of element `e` from the rays of `st`: the
    /// mean reflected radiosity they find (every sample of a pixel casts as many, so the
    /// pixel's mean over its samples is the estimate of the module header over all its rays).
    pub fn irradiance(&self, x: DVec3, n: DVec3, e: usize, st: Stratum) -> DVec3 {
        if st.rays == 0 {
            return DVec3::ZERO;
        }
        let g = (st.count * st.rays) as f64;
        let rot = Rng::new(sampling::mix64(
            self.seed ^ st.pixel.wrapping_mul(0x9e37_79b9_7f4a_7c15),
        ))
        .next_f64();
        let mut rng = Rng::new(sampling::mix64(
            self.seed
                ^ sampling::mix64(st.pixel)
                ^ (st.index as u64).wrapping_mul(0xd1b5_4a32_d192_ed03),
        ));
        let (t1, t2) = geometry::tangent_frame(n);
        let origin = x + n * (1e-4 * (1.0 + x.abs().max_element()));
        let mut sum = DVec3::ZERO;
        for j in 0..st.rays {
            let i = (st.index + j * st.count) as u64;
            let u1 = (i as f64 + rng.next_f64()) / g;
            let u2 = (radical_inverse2(i) + rot).fract();
            let r = u1.sqrt();
            let phi = 2.0 * std::f64::consts::PI * u2;
            let dir = t1 * (r * phi.cos()) + t2 * (r * phi.sin()) + n * (1.0 - u1).max(0.0).sqrt();
            let ray = Ray {
                origin: origin.as_vec3(),
                dir: dir.as_vec3(),
                tmax: f32::MAX,
            };
            let Some(hit) = self.vis.closest_hit(&ray, e as u32) else {
                continue;
            };
            let k = hit.id as usize;
            if k >= self.mesh.len() {
                continue;
            }
            let nk = self.mesh.normal[k];
            let cos = nk.dot(dir);
            if cos >= 0.0 {
                continue;
            }
            // The hit point in f64, on the element's plane.
            let p0 = self.mesh.positions[self.mesh.elements[k][0] as usize];
            let y = origin + (nk.dot(p0 - origin) / cos) * dir;
            sum += self.reflected(k, y);
        }
        sum / st.rays as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::form_factor::analytic::point_to_polygon;
    use crate::scene::Material;
    use crate::testing::{rect_z, scene_from_polygons};
    use crate::MeshParams;

    #[test]
    fn gathering_a_uniform_plate_gives_its_point_to_polygon_factor() {
        // A floor facing up and a plate above it facing down whose reflected radiosity is
        // uniform: the gathered irradiance at a floor point is (B - E) F(x -> plate).
        let grey = Material {
            name: "grey".into(),
            rho: DVec3::splat(0.5),
            emission: DVec3::ZERO,
        };
        let glow = Material {
            name: "glow".into(),
            rho: DVec3::splat(0.5),
            emission: DVec3::new(0.5, 0.0, 0.0),
        };
        let plate = rect_z(-1.0, 2.0, -1.5, 1.0, 1.5, false);
        let scene = scene_from_polygons(&[
            ("floor", rect_z(-4.0, 4.0, -4.0, 4.0, 0.0, true), grey),
            ("plate", plate.clone(), glow),
        ]);
        let mesh = Mesh::subdivide(&scene, MeshParams::MaxEdge(0.5)).unwrap();
        let (tris, ids) = mesh.triangles();
        let vis = Visibility::build(&tris, &ids);
        let emission = mesh.emission();
        // B = E + (0.2, 0.3, 0.4) on the plate (reflected part uniform), anything on the floor.
        let b: Vec<DVec3> = (0..mesh.len())
            .map(|e| emission[e] + DVec3::new(0.2, 0.3, 0.4) * f64::from(mesh.surface[e].0 == 1))
            .collect();
        let vb = super::super::vertex_values_extrapolated(&mesh, &b).unwrap();
        for vertex_b in [None, Some(vb.as_slice())] {
            let g = Gather {
                mesh: &mesh,
                vis: &vis,
                b: &b,
                vertex_b,
                emission: &emission,
                seed: 3,
            };
            for x in [DVec3::new(0.1, 0.2, 0.0), DVec3::new(2.5, -1.9, 0.0)] {
                // A floor element (it only names what the rays ignore; they go up).
                let e = (0..mesh.len()).find(|&e| mesh.surface[e].0 == 0).unwrap();
                let (count, rays) = (64, 64);
                let mut h = DVec3::ZERO;
                for index in 0..count {
                    let st = Stratum {
                        pixel: 11,
                        index,
                        count,
                        rays,
                    };
                    h += g.irradiance(x, DVec3::Z, e, st) / count as f64;
                }
                let want = DVec3::new(0.2, 0.3, 0.4) * point_to_polygon(x, DVec3::Z, &plate);
                assert!(
                    (h - want).abs().max_element() <= 0.01 * want.z,
                    "{x}: gathered {h}, want {want}"
                );
            }
        }
    }

    #[test]
    fn gathered_irradiance_averaged_over_an_element_is_the_solution_s_indirect_irradiance() {
        // Flat shading: the area mean over element i of the gathered irradiance is
        // sum_j F_ij (B_j - E_j) = (B_i - E_i) / rho_i - sum_j F_ij E_j, the indirect
        // irradiance the solution carries (pipeline::indirect_irradiance), up to the form
        // factors' own visibility sampling and the Monte Carlo noise of the gather.
        use crate::pipeline::{solve_scene, Quality, SolveOptions};
        let scene = crate::testing::cornell_box();
        let mut opts = SolveOptions::for_quality(Quality::Preview);
        opts.mesh = MeshParams::Elements(300);
        opts.exposure = false;
        opts.indirect = true;
        opts.solve.tolerance = 1e-8;
        let solved = solve_scene(&scene, &opts, &crate::progress::NoProgress).unwrap();
        let mesh = &solved.mesh;
        let ind = solved.indirect.as_ref().unwrap();
        let (tris, ids) = mesh.triangles();
        let vis = Visibility::build(&tris, &ids);
        let emission = mesh.emission();
        let g = Gather {
            mesh,
            vis: &vis,
            b: &solved.solution.b,
            vertex_b: None,
            emission: &emission,
            seed: 1,
        };
        // Elements of the ceiling (lit only indirectly) and the back wall.
        let mut checked = 0;
        for name in ["ceiling", "back_wall"] {
            let o = mesh.objects.iter().position(|o| o.name == name).unwrap();
            let els: Vec<usize> = (0..mesh.len())
                .filter(|&e| mesh.object(e.into()).index() == o)
                .collect();
            for &e in els.iter().step_by(els.len() / 3) {
                let poly = mesh.polygon(e.into());
                let n = mesh.normal[e];
                let mut rng = Rng::new(e as u64);
                let (points, rays) = (256, 64);
                let mut h = DVec3::ZERO;
                for k in 0..points {
                    let x =
                        sampling::point_on_polygon(poly.vertices(), rng.next_f64(), rng.next_f64());
                    let st = Stratum {
                        pixel: k as u64,
                        index: 0,
                        count: 1,
                        rays,
                    };
                    h += g.irradiance(x, n, e, st) / points as f64;
                }
                let want = ind[e];
                assert!(
                    (h - want).abs().max_element() <= 0.03 * want.max_element(),
                    "{name} element {e}: gathered {h}, solution {want}"
                );
                checked += 1;
            }
        }
        assert!(checked >= 6);
    }

    #[test]
    fn gather_points_are_a_stratified_set_over_the_pixel() {
        // The u1 coordinates of a pixel's rays fall one into each of G strata, however the rays
        // are split between samples.
        let g = 4 * 9;
        let mut seen = vec![false; g];
        for index in 0..4 {
            for j in 0..9 {
                let i = index + j * 4;
                assert!(!seen[i]);
                seen[i] = true;
            }
        }
        assert!(seen.iter().all(|&s| s));
        // The radical inverse is a permutation of the strata of each power of two.
        let mut r: Vec<u64> = (0..16)
            .map(|i| (radical_inverse2(i) * 16.0) as u64)
            .collect();
        r.sort_unstable();
        assert_eq!(r, (0..16).collect::<Vec<_>>());
    }
}
