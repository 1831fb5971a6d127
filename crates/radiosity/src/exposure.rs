//! Exposed area of elements that other geometry partly covers (the floor under a block).
//!
//! Problem: a constant element that straddles a contact line (a floor element half under a box
//! that stands on it) has the area-mean radiosity of its lit half and its hidden half. Its
//! form factors are right (the rays from its hidden half are blocked, so `G_ij = A_i F_ij`
//! counts only its exposed part), but when the solver lets it reflect, it sends `G_ij b_i`
//! with the *mean* `b_i`, i.e. as if the hidden half shone too, into the box's interior where
//! the light is lost. Coarse meshes therefore lose energy along every contact line: measured on
//! the Cornell box against Mitsuba 3, every object read 0.5-1% low at 1,000 elements and
//! `short_block` 2.2% low, shrinking with the element size. Discontinuity meshing (Heckbert
//! 1992; Lischinski, Tampieri & Greenberg 1992) fixes this by putting element edges on the
//! contact lines; this module is the cheap remedy that needs no new mesh.
//!
//! Remedy: every element gets an *exposed fraction* `x_i` (the share of `k x k` stratified
//! points on it that are not enclosed, see below); the radiosity system then uses the exposed
//! area `a_i = x_i A_i` in place of `A_i`: `f'_ij = G_ij / a_i`, so that `b_i` is the radiosity
//! of the exposed part and what the element sends is `G_ij b_i` from that part only (energy is
//! conserved again: the rows of a closed scene sum to 1 over the exposed part). An object's
//! mean radiosity counts the hidden part as black: `sum_i a_i b_i / sum_i A_i`, which is what an
//! irradiance meter spread over the whole object measures. Fractions below `MIN_FRACTION` are
//! left at 1 (the element is treated as before, never amplified by a huge `A_i / a_i`).
//!
//! A point is *enclosed* when every one of `DIRECTIONS` rays over its front hemisphere (the
//! normal first, then rings at 45 and 15 degrees) first hits the back of a face: it sits inside
//! a closed solid. A point under a table is not enclosed (its grazing rays escape sideways), so
//! open geometry is left alone. Only area-integrated factors (`exact`, `adaptive`) carry the
//! blocked rays this relies on; a hemicube sees everything from the element's centroid and is
//! left unchanged.
//!
//! Cost: `k^2` points per element, one closest-hit ray for an exposed point (the normal ray
//! escapes or hits a front face), up to `DIRECTIONS` for an enclosed one; elements in parallel.

use crate::geometry;
use crate::mesh::Mesh;
use crate::sampling::{self, Rng};
use crate::visibility::{Ray, Visibility};
use glam::DVec3;
use rayon::prelude::*;

/// Rays per point.
pub const DIRECTIONS: usize = 13;

/// Fractions below this are treated as 1 (the element keeps its whole area).
pub const MIN_FRACTION: f64 = 0.05;

/// Points per element side.
pub const POINTS_PER_SIDE: usize = 4;

/// Per element, the exposed fraction of its area in `[0, 1]` (1 for elements nothing covers).
/// `occluders` is built over [`Mesh::surface_triangles`] (ids = surface ids).
pub fn exposed_fractions(mesh: &Mesh, occluders: &Visibility, seed: u64) -> Vec<f64> {
    let normals: Vec<DVec3> = mesh
        .surface_polys
        .iter()
        .enumerate()
        .map(|(s, p)| {
            // A two-sided surface has no back: rays meeting it never count as enclosed.
            if mesh.twin(crate::ids::SurfaceId(s as u32)).is_some() {
                DVec3::ZERO
            } else {
                geometry::normal(p.vertices())
            }
        })
        .collect();
    (0..mesh.len())
        .into_par_iter()
        .map(|e| {
            let poly = mesh.polygon(crate::ids::ElementId::from(e));
            let n = mesh.normal[e];
            let s = mesh.occluder(crate::ids::ElementId::from(e));
            let (u, v) = geometry::tangent_frame(n);
            let mut rng = Rng::new(sampling::mix64(seed ^ (e as u64)));
            let mut pts = Vec::with_capacity(POINTS_PER_SIDE * POINTS_PER_SIDE);
            sampling::stratified_points(poly.vertices(), POINTS_PER_SIDE, &mut rng, &mut pts);
            let exposed = pts
                .iter()
                .filter(|&&x| !enclosed(occluders, &normals, x, n, u, v, s))
                .count();
            exposed as f64 / pts.len() as f64
        })
        .collect()
}

/// The areas the radiosity system should use: `x_i A_i`, or `A_i` where `x_i < MIN_FRACTION`.
pub fn exposed_areas(area: &[f64], fraction: &[f64]) -> Vec<f64> {
    area.iter()
        .zip(fraction)
        .map(|(&a, &x)| if x >= MIN_FRACTION { a * x } else { a })
        .collect()
}

/// Whether every probe ray from `x` (on surface `s`, normal `n`, tangents `u`, `v`) first
/// meets the back of a face.
fn enclosed(
    vis: &Visibility,
    normals: &[DVec3],
    x: DVec3,
    n: DVec3,
    u: DVec3,
    v: DVec3,
    s: u32,
) -> bool {
    for k in 0..DIRECTIONS {
        let d = if k == 0 {
            n
        } else {
            let ring = (k - 1) / 6;
            let elev = if ring == 0 { 45f64 } else { 15f64 }.to_radians();
            let az = ((k - 1) % 6) as f64 * std::f64::consts::PI / 3.0 + ring as f64 * 0.5;
            let (sa, ca) = az.sin_cos();
            elev.sin() * n + elev.cos() * (ca * u + sa * v)
        };
        let ray = Ray {
            origin: x.as_vec3(),
            dir: d.as_vec3(),
            tmax: f32::MAX,
        };
        match vis.closest_hit(&ray, s) {
            Some(hit) if normals[hit.id as usize].dot(d) > 0.0 => {}
            _ => return false,
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::MeshParams;

    #[test]
    fn cornell_floor_under_the_blocks_is_hidden() {
        let scene = crate::testing::cornell_box();
        let mesh = Mesh::subdivide(&scene, MeshParams::Elements(2000)).unwrap();
        let (t, ids) = mesh.surface_triangles();
        let vis = Visibility::build(&t, &ids);
        let x = exposed_fractions(&mesh, &vis, 1);
        let area = |pred: &dyn Fn(usize) -> bool| -> f64 {
            (0..mesh.len())
                .filter(|&e| pred(e))
                .map(|e| mesh.area[e] * (1.0 - x[e]))
                .sum()
        };
        let floor = mesh.objects.iter().position(|o| o.name == "floor").unwrap();
        let on_floor = |e: usize| mesh.object(crate::ids::ElementId::from(e)).index() == floor;
        let hidden_floor = area(&on_floor);
        // The blocks are prisms with vertical sides: their footprints are their top faces.
        let footprints: f64 = mesh
            .surface_polys
            .iter()
            .enumerate()
            .filter(|(k, p)| {
                let o = &mesh.objects[mesh.surface_object[*k].index()].name;
                o.ends_with("_block") && geometry::normal(p.vertices()).y > 0.99
            })
            .map(|(_, p)| geometry::area(p.vertices()))
            .sum();
        assert!(footprints > 40_000.0, "{footprints}");
        assert!(
            (hidden_floor - footprints).abs() < 0.05 * footprints,
            "hidden floor area {hidden_floor} vs footprints {footprints}"
        );
        // Nothing else in the box is covered.
        let hidden_rest = area(&|e| !on_floor(e));
        assert!(
            hidden_rest == 0.0,
            "hidden area off the floor: {hidden_rest}"
        );
    }

    #[test]
    fn open_geometry_is_not_enclosed() {
        // A floor under a one-sided table top (no legs): grazing rays escape, nothing is hidden.
        let mut s = crate::scene::Scene::default();
        s.materials.push(crate::scene::Material::default_grey());
        s.objects.push(crate::scene::Object { name: "f".into() });
        let q = |z: f64, h: f64| {
            vec![
                DVec3::new(-h, -h, z),
                DVec3::new(h, -h, z),
                DVec3::new(h, h, z),
                DVec3::new(-h, h, z),
            ]
        };
        use crate::ids::{MaterialId, ObjectId};
        s.add_polygon(&q(0.0, 4.0), ObjectId(0), MaterialId(0), 1);
        s.add_polygon(&q(1.0, 1.0), ObjectId(0), MaterialId(0), 2);
        let mesh = Mesh::subdivide(&s, MeshParams::Elements(200)).unwrap();
        let (t, ids) = mesh.surface_triangles();
        let vis = Visibility::build(&t, &ids);
        let x = exposed_fractions(&mesh, &vis, 1);
        assert!(x.iter().all(|&f| f == 1.0));
    }
}
