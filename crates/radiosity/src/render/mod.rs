//! Rendering a solved scene: primary rays from a pinhole camera, radiance B / pi of what they hit.
//!
//! Method: for each pixel, `spp` jittered samples (stratified on a `k x k` grid when `spp = k^2`,
//! independent uniform jitter otherwise) are traced by closest-hit queries against a
//! [`Visibility`] built over [`Mesh::triangles`] (triangle ids = element ids); the pixel is their
//! mean (box filter). A sample sees the radiance `L = B / pi` (linear RGB) of the element it hits;
//! `B` includes the emission, so emitters show their radiance `L_e` plus reflected light.
//! Faces are one-sided: a ray that meets the back of a face sees black, as does a ray that
//! leaves the scene.
//!
//! Shading ([`Shading`]):
//! - `Flat`: the element's own radiosity, constant over the element.
//! - `Smooth` (default; Gouraud 1971, "Continuous shading of curved surfaces"): vertex radiosity
//!   is the area-weighted mean of the elements sharing the vertex ([`vertex_radiosity`]; vertices
//!   are shared only within one surface, so creases and surface boundaries stay sharp), except
//!   on a surface's border, where it is extrapolated from a least-squares plane
//!   ([`vertex_values_extrapolated`]), then it
//!   is interpolated over the element at the hit point: barycentric on triangles, bilinear on
//!   quads (the hit point's (u, v) by inverting the bilinear map; exact for parallelograms).
//!   Linear radiosity fields are reproduced exactly away from surface borders.
//!
//! Light per pixel sample (optional, [`render_with`] with a [`DirectLight`]): direct light from
//! the emitters recomputed at every sample ([`direct`]; many emitters picked from a
//! [`light_tree`]), and the indirect light either read from the elements or gathered by `N`
//! cosine rays per sample ([`gather`], `DirectLight::with_final_gather`).
//!
//! Parameters ([`RenderParams`], defaults): 512 x 512, 4 samples per pixel, the Cornell camera,
//! smooth shading, seed 0. Sample positions depend only on (seed, pixel, sample), so an image is
//! the same for any number of threads.
//!
//! Cost: `width * height * spp` closest-hit queries, issued in parallel batches of about 64 Ki
//! rays (rayon), plus O(elements + vertices) for the vertex radiosity. Memory O(pixels + batch).

pub mod camera;
pub mod direct;
pub mod gather;
pub mod light_tree;

pub use camera::{auto_camera, PinholeCamera};
pub use direct::DirectLight;

use crate::error::{Error, Result};
use crate::ids::ElementId;
use crate::io::Image;
use crate::mesh::{Mesh, NO_VERTEX};
use crate::progress::Progress;
use crate::scene::Camera;
use crate::visibility::{Hit, Ray, Visibility, NO_ID};
use glam::{DVec2, DVec3};
use rayon::prelude::*;
use std::f64::consts::PI;

/// How radiosity is reconstructed over an element.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Shading {
    /// Gouraud interpolation of vertex radiosity.
    #[default]
    Smooth,
    /// Constant per element.
    Flat,
}

impl Shading {
    /// Valid names, for messages.
    pub const NAMES: &'static str = "smooth, flat";

    /// The shading by name (case-insensitive).
    pub fn from_name(name: &str) -> Result<Shading> {
        match name.to_ascii_lowercase().as_str() {
            "smooth" => Ok(Shading::Smooth),
            "flat" => Ok(Shading::Flat),
            _ => Err(Error::UnknownName {
                kind: "shading",
                name: name.into(),
                valid: Self::NAMES.into(),
            }),
        }
    }
}

/// What to render.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderParams {
    /// Image width, pixels (default 512).
    pub width: usize,
    /// Image height, pixels (default 512).
    pub height: usize,
    /// Samples per pixel (default 4, stratified 2 x 2).
    pub spp: u32,
    /// The camera (default: the Cornell camera).
    pub camera: Camera,
    /// Shading (default smooth).
    pub shading: Shading,
    /// Seed of the sample jitter (default 0).
    pub seed: u64,
    /// Samples for pixels whose first samples see more than one surface (silhouettes, the
    /// light's border): adaptive antialiasing, stratified when a square; 0 turns it off
    /// (default 64). Pixels inside one surface keep `spp` samples.
    pub edge_spp: u32,
}

impl Default for RenderParams {
    fn default() -> Self {
        RenderParams::new(crate::scene::builtin::cornell_camera())
    }
}

impl RenderParams {
    /// Defaults with the given camera.
    pub fn new(camera: Camera) -> Self {
        RenderParams {
            width: 512,
            height: 512,
            spp: 4,
            camera,
            shading: Shading::Smooth,
            seed: 0,
            edge_spp: 64,
        }
    }
}

/// Pixels on the border of an emitter (the largest contrast in most images) get this many times
/// `edge_spp` samples.
const LIGHT_BORDER_FACTOR: usize = 16;

/// Rays per parallel batch.
const BATCH_RAYS: usize = 1 << 16;

/// Renders the radiance `b / pi` seen through `params.camera`. `vis` must be built over
/// `mesh.triangles()` (ids = element ids); `b` holds one radiosity per element. Errors: `b` of
/// the wrong length, an empty image, zero samples, or a degenerate camera.
pub fn render(
    mesh: &Mesh,
    vis: &Visibility,
    b: &[DVec3],
    params: &RenderParams,
    progress: &dyn Progress,
) -> Result<Image> {
    Ok(render_with(mesh, vis, b, None, params, progress)?.0)
}

/// [`render`], with direct light recomputed at every pixel sample when `direct` is given (see
/// [`direct`]): the radiosity at a hit is then `E + rho (H_direct + H_indirect)` instead of the
/// interpolated `b`. Returns the image and the number of shadow rays cast.
pub fn render_with(
    mesh: &Mesh,
    vis: &Visibility,
    b: &[DVec3],
    direct: Option<&DirectLight>,
    params: &RenderParams,
    progress: &dyn Progress,
) -> Result<(Image, u64)> {
    check_len(mesh, b)?;
    if params.spp == 0 {
        return Err(Error::InvalidArgument(
            "samples per pixel must be at least 1".into(),
        ));
    }
    let cam = PinholeCamera::new(&params.camera, params.width, params.height)?;
    let (w, h, spp) = (params.width, params.height, params.spp as usize);
    if w.checked_mul(h).and_then(|n| n.checked_mul(spp)).is_none() {
        return Err(Error::InvalidArgument(format!(
            "{w}x{h} pixels at {spp} spp is too many rays"
        )));
    }
    let vertex_b = match params.shading {
        Shading::Smooth => Some(vertex_values_extrapolated(mesh, b)?),
        Shading::Flat => None,
    };
    // Penumbra refinement of the first pass (edge passes take enough samples without it).
    let refine = direct.map_or(0, |d| direct::refine_side(spp, d.per_side()));
    let emission = mesh.emission();
    let shader = Shader {
        mesh,
        b,
        vertex_b: vertex_b.as_deref(),
        direct,
        smooth: params.shading == Shading::Smooth,
        seed: params.seed,
        gather: gather::Gather {
            mesh,
            vis,
            b,
            vertex_b: vertex_b.as_deref(),
            emission: &emission,
            seed: params.seed,
        },
    };
    let gather_rays = direct.map_or(0, |d| d.final_gather());
    let strata = {
        let k = (spp as f64).sqrt().round() as usize;
        (k * k == spp).then_some(k)
    };
    let origin = cam.origin.as_vec3();
    let mut img = Image::new(w, h);
    let rows_per_batch = (BATCH_RAYS / (w * spp)).max(1);
    let mut rays: Vec<Ray> = Vec::new();
    let mut shadow_rays = 0u64;
    let mut dirs: Vec<DVec3> = Vec::new();
    let mut hits: Vec<Option<Hit>> = Vec::new();
    let mut ignore: Vec<u32> = Vec::new();
    // Per pixel: the smallest and largest surface id its samples saw (NO_ID for a miss), and
    // flags: 1 = a sample saw an emitter, 2 = one saw something else (or nothing).
    let mut sig = vec![(0u32, 0u32, 0u8); w * h];
    let emissive: Vec<bool> = emission.iter().map(|e| e.max_element() > 0.0).collect();
    progress.start("render", h as u64);
    for row0 in (0..h).step_by(rows_per_batch) {
        crate::progress::check(progress)?;
        let rows = rows_per_batch.min(h - row0);
        let n = rows * w * spp;
        dirs.clear();
        dirs.par_extend((0..n).into_par_iter().map(|k| {
            let s = k % spp;
            let pix = row0 * w + k / spp;
            let (px, py) = ((pix % w) as f64, (pix / w) as f64);
            let (j1, j2) = (
                unit(params.seed, pix as u64, s as u64, 0),
                unit(params.seed, pix as u64, s as u64, 1),
            );
            let (ox, oy) = match strata {
                Some(k) => (
                    ((s % k) as f64 + j1) / k as f64,
                    ((s / k) as f64 + j2) / k as f64,
                ),
                None => (j1, j2),
            };
            cam.direction(px + ox, py + oy).normalize()
        }));
        rays.clear();
        rays.extend(dirs.iter().map(|d| Ray {
            origin,
            dir: d.as_vec3(),
            tmax: f32::MAX,
        }));
        ignore.clear();
        ignore.resize(n, NO_ID);
        hits.clear();
        hits.resize(n, None);
        vis.closest_hit_batch(&rays, &ignore, &mut hits);
        let out = &mut img.data[row0 * w..(row0 + rows) * w];
        let sig_out = &mut sig[row0 * w..(row0 + rows) * w];
        shadow_rays += out
            .par_iter_mut()
            .zip(sig_out.par_iter_mut())
            .enumerate()
            .map(|(p, (px, sg))| {
                let mut sum = DVec3::ZERO;
                let mut cast = 0u64;
                let (mut lo, mut hi) = (u32::MAX, 0u32);
                let mut flags = 0u8;
                for s in p * spp..(p + 1) * spp {
                    flags |= match hits[s] {
                        Some(hit) if emissive[hit.id as usize] => 1,
                        _ => 2,
                    };
                    let surf = match hits[s] {
                        Some(hit) => {
                            let st = gather::Stratum {
                                pixel: (row0 * w + p) as u64,
                                index: s - p * spp,
                                count: spp,
                                rays: gather_rays,
                            };
                            let (b, r) = shader.radiosity(
                                cam.origin,
                                dirs[s],
                                hit.id,
                                (row0 * w * spp + s) as u64,
                                refine,
                                st,
                            );
                            sum += b;
                            cast += r;
                            // Both sides of a two-sided surface count as one.
                            mesh.occluder(ElementId(hit.id))
                        }
                        None => NO_ID,
                    };
                    lo = lo.min(surf);
                    hi = hi.max(surf);
                }
                *sg = (lo, hi, flags);
                *px = (sum / (spp as f64 * PI)).as_vec3().to_array();
                cast
            })
            .sum::<u64>();
        progress.inc(rows as u64);
    }
    // Adaptive antialiasing: a pixel whose samples, or whose neighbours' samples, saw more than
    // one surface (a silhouette, a shadow-free border such as the light's edge) is resampled
    // with `edge_spp` stratified samples (`LIGHT_BORDER_FACTOR` times that next to an
    // emitter's border, where the contrast is largest). Looking at the neighbours catches thin
    // features that all of the pixel's own first samples missed. Each pass runs only where it
    // takes more samples than the first pass did: with `spp` at or above `edge_spp`, light
    // borders still get their `LIGHT_BORDER_FACTOR x edge_spp` (skipping them too left a
    // 50x-bright lamp's border pixels at `spp` samples: 4.3% image error at 64 spp against
    // 1.8% at 16).
    let edge_spp = params.edge_spp as usize;
    let border_spp = edge_spp * LIGHT_BORDER_FACTOR;
    if border_spp > spp {
        shadow_rays += img
            .data
            .par_iter_mut()
            .enumerate()
            .map(|(pix, px)| {
                let (x, y) = (pix % w, pix / w);
                let (lo0, hi0, _) = sig[pix];
                let mut edge = lo0 != hi0;
                let mut seen = 0u8;
                for yy in y.saturating_sub(1)..(y + 2).min(h) {
                    for xx in x.saturating_sub(1)..(x + 2).min(w) {
                        let (lo, hi, f) = sig[yy * w + xx];
                        edge |= lo != lo0 || hi != hi0;
                        seen |= f;
                    }
                }
                if !edge {
                    return 0;
                }
                // `count` stratified samples numbered from `first`: their sum, and whether they saw
                // an emitter and something else (a light's border, where the contrast is largest).
                let sample = |count: usize, first: usize| {
                    let k = (count as f64).sqrt().round() as usize;
                    let strata = (k * k == count).then_some(k);
                    let mut sum = DVec3::ZERO;
                    let mut cast = 0u64;
                    let (mut lit, mut other) = (false, false);
                    for s in 0..count {
                        let (j1, j2) = (
                            unit(params.seed, pix as u64, (first + s) as u64, 0),
                            unit(params.seed, pix as u64, (first + s) as u64, 1),
                        );
                        let (ox, oy) = match strata {
                            Some(k) => (
                                ((s % k) as f64 + j1) / k as f64,
                                ((s / k) as f64 + j2) / k as f64,
                            ),
                            None => (j1, j2),
                        };
                        let d = cam.direction(x as f64 + ox, y as f64 + oy).normalize();
                        let ray = Ray {
                            origin,
                            dir: d.as_vec3(),
                            tmax: f32::MAX,
                        };
                        match vis.closest_hit(&ray, NO_ID) {
                            Some(hit) => {
                                let key = ((pix * (1 << 20) + first + s) as u64) | (1 << 63);
                                // About the pixel's first-pass gather budget, at least one
                                // ray per sample.
                                let st = gather::Stratum {
                                    pixel: (pix as u64) | (1 << 62),
                                    index: s,
                                    count,
                                    rays: if gather_rays == 0 {
                                        0
                                    } else {
                                        (gather_rays * spp).div_ceil(count)
                                    },
                                };
                                let (b, r) = shader.radiosity(cam.origin, d, hit.id, key, 0, st);
                                sum += b;
                                cast += r;
                                if emissive[hit.id as usize] {
                                    lit = true;
                                } else {
                                    other = true;
                                }
                            }
                            None => other = true,
                        }
                    }
                    (sum, lit && other, cast)
                };
                // Near a light's border (an emitter and something else in the neighbourhood, or in
                // the pixel's own edge samples) the pixel gets `LIGHT_BORDER_FACTOR` times more.
                let (mut sum, mut light_border, mut cast) = (DVec3::ZERO, seen == 3, 0);
                let mut count = 0;
                if !light_border && edge_spp > spp {
                    (sum, light_border, cast) = sample(edge_spp, spp);
                    count = edge_spp;
                }
                if light_border && border_spp > spp {
                    count = border_spp;
                    let (s2, _, c2) = sample(count, spp + edge_spp);
                    sum = s2;
                    cast += c2;
                }
                if count > 0 {
                    *px = (sum / (count as f64 * PI)).as_vec3().to_array();
                }
                cast
            })
            .sum::<u64>();
    }
    progress.finish();
    Ok((img, shadow_rays))
}

/// Radiosity at every mesh vertex: the area-weighted mean of the elements that share it (0 for
/// a vertex no element uses). Error if `b` does not hold one value per element.
pub fn vertex_radiosity(mesh: &Mesh, b: &[DVec3]) -> Result<Vec<DVec3>> {
    check_len(mesh, b)?;
    let mut sum = vec![DVec3::ZERO; mesh.positions.len()];
    let mut weight = vec![0.0f64; mesh.positions.len()];
    for (e, idx) in mesh.elements.iter().enumerate() {
        let a = mesh.area[e];
        for &v in idx.iter().filter(|&&v| v != NO_VERTEX) {
            sum[v as usize] += a * b[e];
            weight[v as usize] += a;
        }
    }
    Ok(sum
        .into_iter()
        .zip(weight)
        .map(|(s, w)| if w > 0.0 { s / w } else { DVec3::ZERO })
        .collect())
}

/// Per-element values at the mesh vertices, like [`vertex_radiosity`], but with the vertices on
/// a surface's border *extrapolated*: a border vertex gets the value at its position of the
/// area-weighted least-squares plane through the centroids of the elements around it (those
/// sharing the vertex and their neighbours), instead of the mean of the elements sharing it,
/// which sits half an element inward. Interior vertices keep the area-weighted mean (exact for
/// linear fields on regular grids, as the plane is), so linear fields are reproduced exactly up
/// to the border. Negative results (overshoot next to a sharp shadow) are clamped to 0.
///
/// Measured on the Cornell box against Mitsuba (128 x 128, direct light per pixel, 1,000
/// elements): image rel. RMSE 1.77% with the plain mean at border vertices, 1.50% with this
/// (the indirect light falls off toward corners and contact edges, which the mean smears).
pub fn vertex_values_extrapolated(mesh: &Mesh, b: &[DVec3]) -> Result<Vec<DVec3>> {
    let mut out = vertex_radiosity(mesh, b)?;
    let nv = mesh.positions.len();
    // Vertex -> elements (CSR).
    let mut count = vec![0u32; nv + 1];
    for idx in &mesh.elements {
        for &v in idx.iter().filter(|&&v| v != NO_VERTEX) {
            count[v as usize + 1] += 1;
        }
    }
    for k in 0..nv {
        count[k + 1] += count[k];
    }
    let mut fill = count.clone();
    let mut elems = vec![0u32; count[nv] as usize];
    for (e, idx) in mesh.elements.iter().enumerate() {
        for &v in idx.iter().filter(|&&v| v != NO_VERTEX) {
            elems[fill[v as usize] as usize] = e as u32;
            fill[v as usize] += 1;
        }
    }
    let around = |v: usize| &elems[count[v] as usize..count[v + 1] as usize];
    let mut ring: Vec<u32> = Vec::new();
    for (s, range) in mesh.surface_elements.iter().enumerate() {
        let poly = mesh.surface_polys[s];
        let pv = poly.vertices();
        let size = crate::geometry::longest_edge(pv);
        let n = mesh
            .normal
            .get(range.start as usize)
            .copied()
            .unwrap_or(DVec3::Z);
        let (t1, t2) = crate::geometry::tangent_frame(n);
        let on_border = |p: DVec3| {
            (0..pv.len()).any(|k| {
                let (a, c) = (pv[k], pv[(k + 1) % pv.len()]);
                let d = c - a;
                let t = ((p - a).dot(d) / d.length_squared()).clamp(0.0, 1.0);
                (a + t * d - p).length() <= 1e-9 * size
            })
        };
        let mut verts: Vec<u32> = Vec::new();
        for e in range.start..range.end {
            verts.extend(
                mesh.elements[e as usize]
                    .iter()
                    .filter(|&&v| v != NO_VERTEX),
            );
        }
        verts.sort_unstable();
        verts.dedup();
        for &v in &verts {
            let p = mesh.positions[v as usize];
            if !on_border(p) {
                continue;
            }
            ring.clear();
            for &e in around(v as usize) {
                for &w in mesh.elements[e as usize]
                    .iter()
                    .filter(|&&w| w != NO_VERTEX)
                {
                    ring.extend_from_slice(around(w as usize));
                }
            }
            ring.sort_unstable();
            ring.dedup();
            // Weighted least squares of b = c0 + c1 x + c2 y in the surface's tangent frame.
            let mut m = [[0.0f64; 3]; 3];
            let mut r = [DVec3::ZERO; 3];
            for &e in &ring {
                let e = e as usize;
                let d = mesh.centroid[e] - p;
                let f = [1.0, d.dot(t1), d.dot(t2)];
                let w = mesh.area[e];
                for i in 0..3 {
                    for j in 0..3 {
                        m[i][j] += w * f[i] * f[j];
                    }
                    r[i] += w * f[i] * b[e];
                }
            }
            if let Some(c0) = solve3_first(m, r) {
                out[v as usize] = c0.max(DVec3::ZERO);
            }
        }
    }
    Ok(out)
}

/// The first unknown of a 3 x 3 symmetric system (Cramer's rule), or `None` when it is
/// (nearly) singular.
fn solve3_first(m: [[f64; 3]; 3], r: [DVec3; 3]) -> Option<DVec3> {
    let det3 = |a: [[f64; 3]; 3]| {
        a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
            - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
            + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
    };
    let d = det3(m);
    let scale = m[0][0] * m[1][1] * m[2][2];
    if d.is_nan() || d.abs() <= 1e-9 * scale.abs() {
        return None;
    }
    let col = |k: usize| {
        let mut a = m;
        for (i, row) in a.iter_mut().enumerate() {
            row[0] = [r[i].x, r[i].y, r[i].z][k];
        }
        det3(a) / d
    };
    Some(DVec3::new(col(0), col(1), col(2)))
}

fn check_len(mesh: &Mesh, b: &[DVec3]) -> Result<()> {
    if b.len() != mesh.len() {
        return Err(Error::InvalidArgument(format!(
            "radiosity has {} values for {} elements",
            b.len(),
            mesh.len()
        )));
    }
    Ok(())
}

/// Radiosity lookup at ray hits.
struct Shader<'a> {
    mesh: &'a Mesh,
    b: &'a [DVec3],
    vertex_b: Option<&'a [DVec3]>,
    direct: Option<&'a DirectLight>,
    smooth: bool,
    seed: u64,
    gather: gather::Gather<'a>,
}

impl Shader<'_> {
    /// Radiosity seen along `dir` from `origin` on element `id`: black from behind. `key`
    /// identifies the sample (seeds the light samples of the direct pass). Also returns the
    /// shadow rays that pass cast.
    fn radiosity(
        &self,
        origin: DVec3,
        dir: DVec3,
        id: u32,
        key: u64,
        refine: usize,
        st: gather::Stratum,
    ) -> (DVec3, u64) {
        let mut e = id as usize;
        if e >= self.mesh.len() {
            return (DVec3::ZERO, 0);
        }
        let mut n = self.mesh.normal[e];
        let mut cos = n.dot(dir);
        if cos >= 0.0 {
            // The back of an element: black, unless its surface is two-sided, where the
            // element on the other side covers the same polygon.
            match self.mesh.twin_element(ElementId::from(e)) {
                Some(t) => {
                    e = t.index();
                    n = self.mesh.normal[e];
                    cos = n.dot(dir);
                    if cos >= 0.0 {
                        return (DVec3::ZERO, 0);
                    }
                }
                None => return (DVec3::ZERO, 0),
            }
        }
        let hit_point = || {
            let idx = self.mesh.elements[e];
            let p0 = self.mesh.positions[idx[0] as usize];
            // The hit point, in f64 on the element's plane.
            let t = n.dot(p0 - origin) / cos;
            origin + t * dir
        };
        if let Some(dl) = self.direct {
            let key = crate::sampling::mix64(self.seed ^ crate::sampling::mix64(key));
            if st.rays == 0 {
                return dl.radiosity(self.mesh, e, hit_point(), self.smooth, key, refine);
            }
            let rho = dl.rho(e);
            if rho.max_element() <= 0.0 {
                return (dl.emission(e), 0);
            }
            let x = hit_point();
            let (hd, rays) = dl.direct_irradiance_with(x, n, self.mesh.surface[e].0, key, refine);
            let hi = self.gather.irradiance(x, n, e, st);
            return (dl.emission(e) + rho * (hd + hi), rays);
        }
        let b = match self.vertex_b {
            None => self.b[e],
            Some(vb) => interpolate(self.mesh, vb, e, hit_point()),
        };
        (b, 0)
    }
}

/// Gouraud interpolation of vertex radiosity `vb` over element `e` at point `p` (on its plane).
pub(crate) fn interpolate(mesh: &Mesh, vb: &[DVec3], e: usize, p: DVec3) -> DVec3 {
    let idx = mesh.elements[e];
    let v = |k: usize| mesh.positions[idx[k] as usize];
    let bv = |k: usize| vb[idx[k] as usize];
    if idx[3] == NO_VERTEX {
        let w = barycentric(v(0), v(1), v(2), p);
        w[0] * bv(0) + w[1] * bv(1) + w[2] * bv(2)
    } else {
        let (u, t) = inverse_bilinear(v(0), v(1), v(2), v(3), mesh.normal[e], p);
        (1.0 - u) * (1.0 - t) * bv(0)
            + u * (1.0 - t) * bv(1)
            + u * t * bv(2)
            + (1.0 - u) * t * bv(3)
    }
}

/// Barycentric weights of `p` in triangle (a, b, c), clamped to the triangle.
fn barycentric(a: DVec3, b: DVec3, c: DVec3, p: DVec3) -> [f64; 3] {
    let (e0, e1, ep) = (b - a, c - a, p - a);
    let (d00, d01, d11) = (e0.dot(e0), e0.dot(e1), e1.dot(e1));
    let (d20, d21) = (ep.dot(e0), ep.dot(e1));
    let den = d00 * d11 - d01 * d01;
    if den.is_nan() || den <= 0.0 {
        return [1.0 / 3.0; 3];
    }
    let wb = (d11 * d20 - d01 * d21) / den;
    let wc = (d00 * d21 - d01 * d20) / den;
    let w = [1.0 - wb - wc, wb, wc].map(|x| x.max(0.0));
    let s = w[0] + w[1] + w[2];
    w.map(|x| x / s)
}

/// (u, v) in [0, 1]^2 with `p = (1-u)(1-v) a + u(1-v) b + u v c + (1-u) v d` for a planar quad
/// with normal `n` (after Quilez's 2D inverse bilinear map), clamped to the quad.
fn inverse_bilinear(a: DVec3, b: DVec3, c: DVec3, d: DVec3, n: DVec3, p: DVec3) -> (f64, f64) {
    // 2D frame in the quad's plane.
    let x = (b - a).normalize_or_zero();
    let y = n.cross(x);
    let to2 = |q: DVec3| DVec2::new(q.dot(x), q.dot(y));
    let e = to2(b - a);
    let f = to2(d - a);
    let g = to2(a - b + c - d);
    let h = to2(p - a);
    let cross = |u: DVec2, v: DVec2| u.x * v.y - u.y * v.x;
    let k2 = cross(g, f);
    let k1 = cross(e, f) + cross(h, g);
    let k0 = cross(h, e);
    let u_of = |v: f64| {
        let den = e + g * v;
        let dd = den.length_squared();
        if dd > 0.0 {
            (h - f * v).dot(den) / dd
        } else {
            0.5
        }
    };
    let scale = cross(e, f).abs();
    let (u, v) = if k2.abs() <= 1e-12 * scale {
        // Parallelogram (or trapezoid with e || f direction): linear in v.
        let v = if k1 != 0.0 { -k0 / k1 } else { 0.5 };
        (u_of(v), v)
    } else {
        let disc = (k1 * k1 - 4.0 * k0 * k2).max(0.0).sqrt();
        let cands = [(-k1 - disc) / (2.0 * k2), (-k1 + disc) / (2.0 * k2)];
        let score = |v: f64| {
            let u = u_of(v);
            let out = |t: f64| (t - 1.0).max(0.0) + (-t).max(0.0);
            (out(u) + out(v), u, v)
        };
        let (s0, u0, v0) = score(cands[0]);
        let (s1, u1, v1) = score(cands[1]);
        if s0 <= s1 {
            (u0, v0)
        } else {
            (u1, v1)
        }
    };
    let fix = |t: f64| {
        if t.is_finite() {
            t.clamp(0.0, 1.0)
        } else {
            0.5
        }
    };
    (fix(u), fix(v))
}

/// A uniform number in [0, 1) from (seed, pixel, sample, dimension): SplitMix64 finaliser.
#[inline]
fn unit(seed: u64, pixel: u64, sample: u64, dim: u64) -> f64 {
    let mut z = seed
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(pixel.wrapping_mul(0xBF58_476D_1CE4_E5B9))
        .wrapping_add(sample.wrapping_mul(0x94D0_49BB_1331_11EB))
        .wrapping_add(dim.wrapping_mul(0xD6E8_FEB8_6659_FD93));
    for _ in 0..2 {
        z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
    }
    (z >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ids::{MaterialId, ObjectId};
    use crate::scene::{Material, Object, Scene};
    use crate::MeshParams;

    fn plane_scene(poly: &[DVec3]) -> Scene {
        let mut scene = Scene::default();
        scene.materials.push(Material::default_grey());
        scene.objects.push(Object { name: "p".into() });
        scene.add_polygon(poly, ObjectId(0), MaterialId(0), 0);
        scene
    }

    /// A linear field.
    fn field(p: DVec3) -> DVec3 {
        DVec3::new(
            1.0 + 0.3 * p.x - 0.2 * p.y,
            2.0 + 0.1 * p.x,
            0.5 + 0.05 * p.y + 0.01 * p.z,
        )
    }

    /// Elements none of whose vertices is on the surface border (where vertex means are exact
    /// for a linear field on a uniform grid).
    fn interior(mesh: &Mesh, on_border: impl Fn(DVec3) -> bool) -> Vec<usize> {
        (0..mesh.len())
            .filter(|&e| {
                mesh.elements[e]
                    .iter()
                    .filter(|&&v| v != NO_VERTEX)
                    .all(|&v| !on_border(mesh.positions[v as usize]))
            })
            .collect()
    }

    #[test]
    fn smooth_shading_reproduces_linear_fields() {
        // A rectangle of quads and a triangle of triangles, both uniform grids.
        let rect = crate::testing::rect_z(0.0, 6.0, 0.0, 4.0, 0.0, true);
        let tri = [
            DVec3::ZERO,
            DVec3::new(6.0, 0.0, 0.0),
            DVec3::new(0.0, 6.0, 0.0),
        ];
        type Border = Box<dyn Fn(DVec3) -> bool>;
        let cases: [(Vec<DVec3>, Border); 2] = [
            (
                rect,
                Box::new(|p: DVec3| {
                    p.x < 1e-9 || p.y < 1e-9 || p.x > 6.0 - 1e-9 || p.y > 4.0 - 1e-9
                }),
            ),
            (
                tri.to_vec(),
                Box::new(|p: DVec3| p.x < 1e-9 || p.y < 1e-9 || p.x + p.y > 6.0 - 1e-9),
            ),
        ];
        for (poly, border) in cases {
            let mesh = Mesh::subdivide(&plane_scene(&poly), MeshParams::MaxEdge(1.0)).unwrap();
            let b: Vec<DVec3> = mesh.centroid.iter().map(|c| field(*c)).collect();
            let vb = vertex_radiosity(&mesh, &b).unwrap();
            let inner = interior(&mesh, &border);
            assert!(inner.len() >= 6, "{}", inner.len());
            let mut seed = 1u64;
            for &e in &inner {
                for k in 0..8 {
                    // A random point of the element.
                    let poly = mesh.polygon(crate::ElementId::from(e));
                    let (r1, r2) = (unit(seed, e as u64, k, 0), unit(seed, e as u64, k, 1));
                    seed += 1;
                    let p = if poly.len == 3 {
                        let (s, t) = if r1 + r2 > 1.0 {
                            (1.0 - r1, 1.0 - r2)
                        } else {
                            (r1, r2)
                        };
                        poly.v[0] + s * (poly.v[1] - poly.v[0]) + t * (poly.v[2] - poly.v[0])
                    } else {
                        (1.0 - r1) * (1.0 - r2) * poly.v[0]
                            + r1 * (1.0 - r2) * poly.v[1]
                            + r1 * r2 * poly.v[2]
                            + (1.0 - r1) * r2 * poly.v[3]
                    };
                    let got = interpolate(&mesh, &vb, e, p);
                    assert!((got - field(p)).length() < 1e-9, "{got} vs {}", field(p));
                }
            }
        }
    }

    #[test]
    fn extrapolated_vertices_reproduce_linear_fields_up_to_the_border() {
        let rect = crate::testing::rect_z(0.0, 6.0, 0.0, 4.0, 0.0, true);
        let tri = vec![
            DVec3::ZERO,
            DVec3::new(6.0, 0.0, 0.0),
            DVec3::new(0.0, 6.0, 0.0),
        ];
        // Positive everywhere (the extrapolation clamps at 0).
        let f = |p: DVec3| field(p) + DVec3::splat(2.0);
        for poly in [rect, tri] {
            let mesh = Mesh::subdivide(&plane_scene(&poly), MeshParams::MaxEdge(1.0)).unwrap();
            let b: Vec<DVec3> = mesh.centroid.iter().map(|c| f(*c)).collect();
            let plain = vertex_radiosity(&mesh, &b).unwrap();
            let vb = vertex_values_extrapolated(&mesh, &b).unwrap();
            let mut worst_plain = 0.0f64;
            for (v, p) in mesh.positions.iter().enumerate() {
                let want = f(*p);
                assert!(
                    (vb[v] - want).length() < 1e-9,
                    "vertex {p}: {} vs {want}",
                    vb[v]
                );
                worst_plain = worst_plain.max((plain[v] - want).length());
            }
            // The plain mean is off at the border (half an element inward), so this can fail.
            assert!(worst_plain > 0.01, "{worst_plain}");
        }
    }

    #[test]
    fn inverse_bilinear_on_a_trapezoid() {
        let (a, b, c, d) = (
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(4.0, 0.0, 0.0),
            DVec3::new(3.0, 2.0, 0.0),
            DVec3::new(0.5, 2.0, 0.0),
        );
        for &(u, v) in &[(0.0, 0.0), (1.0, 1.0), (0.3, 0.7), (0.9, 0.1), (0.5, 0.5)] {
            let p = (1.0 - u) * (1.0 - v) * a + u * (1.0 - v) * b + u * v * c + (1.0 - u) * v * d;
            let (gu, gv) = inverse_bilinear(a, b, c, d, DVec3::Z, p);
            assert!(
                (gu - u).abs() < 1e-9 && (gv - v).abs() < 1e-9,
                "{u},{v} -> {gu},{gv}"
            );
        }
    }

    #[test]
    fn vertex_radiosity_is_area_weighted() {
        // Two quads of a 3 x 1 rectangle split unevenly share an edge; the shared vertices get
        // the area-weighted mean.
        let scene = plane_scene(&crate::testing::rect_z(0.0, 2.0, 0.0, 1.0, 0.0, true));
        let mesh = Mesh::subdivide(&scene, MeshParams::MaxEdge(1.0)).unwrap();
        assert_eq!(mesh.len(), 2);
        let b = vec![DVec3::splat(1.0), DVec3::splat(3.0)];
        let vb = vertex_radiosity(&mesh, &b).unwrap();
        let shared: Vec<u32> = mesh.elements[0]
            .iter()
            .filter(|v| mesh.elements[1].contains(v))
            .copied()
            .collect();
        assert_eq!(shared.len(), 2);
        for v in shared {
            assert!((vb[v as usize] - DVec3::splat(2.0)).length() < 1e-12);
        }
        assert!(vertex_radiosity(&mesh, &b[..1]).is_err());
    }

    #[test]
    fn jitter_is_uniform_and_deterministic() {
        let n = 20000;
        let mean: f64 = (0..n).map(|k| unit(7, k, 0, 0)).sum::<f64>() / n as f64;
        assert!((mean - 0.5).abs() < 0.01, "{mean}");
        assert_eq!(unit(7, 3, 1, 0), unit(7, 3, 1, 0));
        assert_ne!(unit(7, 3, 1, 0), unit(8, 3, 1, 0));
        assert!((0..1000).all(|k| (0.0..1.0).contains(&unit(1, k, 2, 3))));
    }
}
