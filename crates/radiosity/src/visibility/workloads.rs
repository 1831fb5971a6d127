//! Reproducible ray workloads shared by the `rays` bench, the `ray_dump` example and the tests
//! (not part of the stable API).
//!
//! - [`icosphere`]: subdivided icosahedron on the unit sphere, `20 * 4^level` triangles
//!   (level 6: 81,920).
//! - [`random_rays`]: origins uniform in the cube `[-1.5, 1.5]^3` (inside and around the unit
//!   sphere), directions uniform on the sphere, `tmax` infinite.
//! - [`shadow_rays`]: segments between two random points on two random distinct elements of a
//!   mesh, with the two elements' ids and surfaces' ids to ignore.
//! - [`cosine_rays`]: what Monte Carlo radiosity casts, bundles of cosine rays per element.

use super::Ray;
use crate::mesh::Mesh;
use glam::{DVec3, Vec3};
use std::collections::HashMap;

/// SplitMix64 (Steele, Lea & Flood 2014): small, fast, reproducible.
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    /// A generator from a seed.
    pub fn new(seed: u64) -> Self {
        Rng(seed)
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)`.
    pub fn f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in `[0, n)` (`n > 0`).
    pub fn below(&mut self, n: usize) -> usize {
        (((self.next_u64() >> 32) * n as u64) >> 32) as usize
    }

    /// Uniform direction on the unit sphere.
    pub fn dir(&mut self) -> DVec3 {
        let z = 2.0 * self.f64() - 1.0;
        let phi = std::f64::consts::TAU * self.f64();
        let r = (1.0 - z * z).max(0.0).sqrt();
        DVec3::new(r * phi.cos(), r * phi.sin(), z)
    }
}

/// Subdivided icosahedron on the unit sphere: `20 * 4^level` triangles, counter-clockwise seen
/// from outside, vertices shared exactly between neighbours.
pub fn icosphere(level: u32) -> Vec<[DVec3; 3]> {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut verts: Vec<DVec3> = [
        (-1.0, t, 0.0),
        (1.0, t, 0.0),
        (-1.0, -t, 0.0),
        (1.0, -t, 0.0),
        (0.0, -1.0, t),
        (0.0, 1.0, t),
        (0.0, -1.0, -t),
        (0.0, 1.0, -t),
        (t, 0.0, -1.0),
        (t, 0.0, 1.0),
        (-t, 0.0, -1.0),
        (-t, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| DVec3::new(x, y, z).normalize())
    .collect();
    let mut faces: Vec<[usize; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..level {
        let mut mid: HashMap<(usize, usize), usize> = HashMap::new();
        let mut midpoint = |a: usize, b: usize, verts: &mut Vec<DVec3>| {
            *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                verts.push(((verts[a] + verts[b]) * 0.5).normalize());
                verts.len() - 1
            })
        };
        let mut next = Vec::with_capacity(faces.len() * 4);
        for [a, b, c] in faces {
            let ab = midpoint(a, b, &mut verts);
            let bc = midpoint(b, c, &mut verts);
            let ca = midpoint(c, a, &mut verts);
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        faces = next;
    }
    faces
        .iter()
        .map(|f| [verts[f[0]], verts[f[1]], verts[f[2]]])
        .collect()
}

/// `n` random rays for the icosphere case (see the module doc).
pub fn random_rays(n: usize, seed: u64) -> Vec<Ray> {
    let mut rng = Rng::new(seed);
    (0..n)
        .map(|_| {
            let o = DVec3::new(rng.f64(), rng.f64(), rng.f64()) * 3.0 - 1.5;
            Ray {
                origin: o.as_vec3(),
                dir: rng.dir().as_vec3(),
                tmax: f32::INFINITY,
            }
        })
        .collect()
}

/// A uniform random point on element `e` of `mesh` (triangle fan from vertex 0).
pub fn point_on_element(mesh: &Mesh, e: usize, rng: &mut Rng) -> DVec3 {
    let poly = mesh.polygon(crate::ElementId(e as u32));
    let v = &poly.v[..poly.len];
    let tri_area = |a: DVec3, b: DVec3, c: DVec3| (b - a).cross(c - a).length();
    let total: f64 = (1..v.len() - 1)
        .map(|k| tri_area(v[0], v[k], v[k + 1]))
        .sum();
    let mut pick = rng.f64() * total;
    let mut k = 1;
    while k + 2 < v.len() {
        let a = tri_area(v[0], v[k], v[k + 1]);
        if pick < a {
            break;
        }
        pick -= a;
        k += 1;
    }
    let (mut s, mut t) = (rng.f64(), rng.f64());
    if s + t > 1.0 {
        s = 1.0 - s;
        t = 1.0 - t;
    }
    v[0] + (v[k] - v[0]) * s + (v[k + 1] - v[0]) * t
}

/// Shadow rays between random points of random element pairs: the rays, the element-id
/// pairs, and the surface-id pairs to ignore.
pub fn shadow_rays(mesh: &Mesh, n: usize, seed: u64) -> (Vec<Ray>, Vec<[u32; 2]>, Vec<[u32; 2]>) {
    let mut rng = Rng::new(seed);
    let mut rays = Vec::with_capacity(n);
    let mut elems = Vec::with_capacity(n);
    let mut surfs = Vec::with_capacity(n);
    let m = mesh.len();
    while rays.len() < n && m > 1 {
        let a = rng.below(m);
        let b = rng.below(m);
        if a == b {
            continue;
        }
        let pa = point_on_element(mesh, a, &mut rng);
        let pb = point_on_element(mesh, b, &mut rng);
        rays.push(Ray::segment(pa, pb));
        elems.push([a as u32, b as u32]);
        surfs.push([mesh.surface[a].0, mesh.surface[b].0]);
    }
    (rays, elems, surfs)
}

/// The rays Monte Carlo radiosity casts: `per_element` cosine-distributed rays from uniform
/// points of every element in turn (consecutive rays leave the same element, as in
/// [`crate::transport::stochastic::RayTransport::gather`]), from scrambled Sobol points, each
/// ignoring its element's surface (ids = [`Mesh::occluder`]); unbounded. The rays and the ids
/// to ignore.
pub fn cosine_rays(mesh: &Mesh, per_element: u32, seed: u64) -> (Vec<Ray>, Vec<u32>) {
    use crate::sampling::{mix64, point_on_polygon, Sampler};
    use crate::transport::stochastic::cosine_direction;
    let mut rays = Vec::with_capacity(mesh.len() * per_element as usize);
    let mut ignore = Vec::with_capacity(rays.capacity());
    for e in 0..mesh.len() {
        let id = crate::ElementId(e as u32);
        let poly = mesh.polygon(id);
        let n = mesh.normal[e];
        let (t, s) = n.any_orthonormal_pair();
        let seq = Sampler::Sobol.sequence(mix64(seed ^ e as u64));
        for k in 0..per_element {
            let p = seq.point(k);
            let x = point_on_polygon(poly.vertices(), p[0], p[1]);
            let d = cosine_direction(n, t, s, p[2], p[3]);
            rays.push(Ray {
                origin: x.as_vec3(),
                dir: d.as_vec3(),
                tmax: f32::MAX,
            });
            ignore.push(mesh.occluder(id));
        }
    }
    (rays, ignore)
}

/// Flattens triangles to f32 (for dumping).
pub fn flat_f32(tris: &[[DVec3; 3]]) -> Vec<f32> {
    tris.iter()
        .flat_map(|t| t.iter().flat_map(|v| v.as_vec3().to_array()))
        .collect()
}

/// Ray origin, direction and tmax as f32 arrays (for dumping).
pub fn split_rays(rays: &[Ray]) -> (Vec<Vec3>, Vec<Vec3>, Vec<f32>) {
    (
        rays.iter().map(|r| r.origin).collect(),
        rays.iter().map(|r| r.dir).collect(),
        rays.iter().map(|r| r.tmax).collect(),
    )
}
