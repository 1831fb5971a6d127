//! Canonical scenes for tests, benches and examples: the Cornell box, a closed furnace box,
//! analytic plate pairs.

pub mod gltf;

use crate::ids::{MaterialId, ObjectId};
use crate::scene::{Material, Object, Scene};
use glam::DVec3;

/// The built-in Cornell box (ceiling-hole variant, RGB materials).
pub fn cornell_box() -> Scene {
    crate::scene::builtin::cornell()
}

/// A scene from a list of named polygons, each with its own material.
pub fn scene_from_polygons(polys: &[(&str, Vec<DVec3>, Material)]) -> Scene {
    let mut scene = Scene {
        source: "test".into(),
        ..Default::default()
    };
    for (k, (name, verts, mat)) in polys.iter().enumerate() {
        scene.objects.push(Object {
            name: name.to_string(),
        });
        scene.materials.push(mat.clone());
        scene.add_polygon(verts, ObjectId(k as u32), MaterialId(k as u32), 0);
    }
    scene
}

/// An axis-aligned rectangle in the plane z = `z` spanning `[x0, x1] x [y0, y1]`, facing +z
/// (`up`) or -z.
pub fn rect_z(x0: f64, x1: f64, y0: f64, y1: f64, z: f64, up: bool) -> Vec<DVec3> {
    let mut v = vec![
        DVec3::new(x0, y0, z),
        DVec3::new(x1, y0, z),
        DVec3::new(x1, y1, z),
        DVec3::new(x0, y1, z),
    ];
    if !up {
        v.reverse();
    }
    v
}

/// A closed box `[0, sx] x [0, sy] x [0, sz]` with its six faces facing inwards, all of one
/// material: the furnace when `rho` and `emission` are uniform.
pub fn closed_box(size: DVec3, rho: f64, emission: f64) -> Scene {
    let m = Material {
        name: "furnace".into(),
        rho: DVec3::splat(rho),
        emission: DVec3::splat(emission),
    };
    let (x, y, z) = (size.x, size.y, size.z);
    let p = |a: f64, b: f64, c: f64| DVec3::new(a, b, c);
    let faces = [
        (
            "floor",
            vec![p(0., 0., 0.), p(0., 0., z), p(x, 0., z), p(x, 0., 0.)],
        ),
        (
            "ceiling",
            vec![p(0., y, 0.), p(x, y, 0.), p(x, y, z), p(0., y, z)],
        ),
        (
            "x0",
            vec![p(0., 0., 0.), p(0., y, 0.), p(0., y, z), p(0., 0., z)],
        ),
        (
            "x1",
            vec![p(x, 0., 0.), p(x, 0., z), p(x, y, z), p(x, y, 0.)],
        ),
        (
            "z0",
            vec![p(0., 0., 0.), p(x, 0., 0.), p(x, y, 0.), p(0., y, 0.)],
        ),
        (
            "z1",
            vec![p(0., 0., z), p(0., y, z), p(x, y, z), p(x, 0., z)],
        ),
    ];
    let polys: Vec<(&str, Vec<DVec3>, Material)> =
        faces.into_iter().map(|(n, v)| (n, v, m.clone())).collect();
    scene_from_polygons(&polys)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closed_box_faces_point_inwards() {
        let s = closed_box(DVec3::ONE, 0.5, 0.0);
        let c = DVec3::splat(0.5);
        for surf in &s.surfaces {
            let to_centre = c - surf.vertices[0];
            assert!(surf.normal().dot(to_centre) > 0.0);
        }
        assert!((s.total_area() - 6.0).abs() < 1e-12);
    }
}
