//! Pinhole camera: maps pixels to primary rays and points back to pixels.
//!
//! From a [`Camera`] (origin, target, up, horizontal field of view in degrees) and an image size:
//! `forward = normalize(target - origin)`, `right = normalize(forward x up)`,
//! `true_up = right x forward`. Film coordinates are continuous pixels: (0, 0) is the top-left
//! corner of the top-left pixel, (width, height) the bottom-right corner; the pixel (i, j) covers
//! [i, i+1) x [j, j+1). The horizontal field of view spans the width; the vertical one follows
//! from the aspect ratio (square pixels). This is Mitsuba 3's `perspective` sensor with
//! `fov_axis = x` and its `look_at` transform: with the Cornell camera (looking +z, up +y),
//! `right = -x`, so the red wall at x = 556 is on the left of the image.
//!
//! [`auto_camera`] frames a scene without a camera of its own: it looks along +z at the centre of
//! the bounds from in front of them (the -z side, as the Cornell camera does), far enough for the
//! whole front of the bounds to fit, up +y, 40 degrees horizontal field of view. Inside a closed
//! room it sees only the backs of the walls (black): give such scenes a camera.
//!
//! Cost: O(1) per ray. Limits: field of view in (0, 180) degrees; `up` must not be parallel to
//! the view direction.

use crate::error::{Error, Result};
use crate::scene::{Bounds, Camera};
use glam::DVec3;

/// A pinhole camera set up for one image size.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PinholeCamera {
    /// Eye position.
    pub origin: DVec3,
    /// Unit view direction.
    pub forward: DVec3,
    /// Unit direction of increasing pixel column.
    pub right: DVec3,
    /// Unit direction of decreasing pixel row.
    pub up: DVec3,
    /// tan(horizontal fov / 2).
    pub tan_half_x: f64,
    /// tan(vertical fov / 2) = tan_half_x * height / width.
    pub tan_half_y: f64,
    /// Image width, pixels.
    pub width: usize,
    /// Image height, pixels.
    pub height: usize,
}

impl PinholeCamera {
    /// Sets up `camera` for a `width` x `height` image.
    pub fn new(camera: &Camera, width: usize, height: usize) -> Result<PinholeCamera> {
        if width == 0 || height == 0 {
            return Err(Error::InvalidArgument(format!(
                "image size must be positive, got {width}x{height}"
            )));
        }
        if !(camera.fov_deg > 0.0 && camera.fov_deg < 180.0) {
            return Err(Error::InvalidArgument(format!(
                "camera field of view must be in (0, 180) degrees, got {}",
                camera.fov_deg
            )));
        }
        let view = camera.target - camera.origin;
        if !(view.is_finite() && camera.origin.is_finite()) || view.length() <= 0.0 {
            return Err(Error::InvalidArgument(
                "camera target must differ from its origin (and both be finite)".into(),
            ));
        }
        let forward = view.normalize();
        let side = forward.cross(camera.up);
        if !side.is_finite() || side.length() <= 1e-9 * camera.up.length() {
            return Err(Error::InvalidArgument(
                "camera up direction must not be zero or parallel to the view direction".into(),
            ));
        }
        let right = side.normalize();
        let up = right.cross(forward);
        let tan_half_x = (camera.fov_deg.to_radians() * 0.5).tan();
        Ok(PinholeCamera {
            origin: camera.origin,
            forward,
            right,
            up,
            tan_half_x,
            tan_half_y: tan_half_x * height as f64 / width as f64,
            width,
            height,
        })
    }

    /// Direction (not normalised, unit component along `forward`) through film point (x, y).
    #[inline]
    pub fn direction(&self, x: f64, y: f64) -> DVec3 {
        let sx = (2.0 * x / self.width as f64 - 1.0) * self.tan_half_x;
        let sy = (1.0 - 2.0 * y / self.height as f64) * self.tan_half_y;
        self.forward + sx * self.right + sy * self.up
    }

    /// Film point (x, y) where `p` projects; `None` when `p` is not in front of the camera. The
    /// point is inside the image when `0 <= x < width` and `0 <= y < height`.
    pub fn project(&self, p: DVec3) -> Option<(f64, f64)> {
        let d = p - self.origin;
        let z = d.dot(self.forward);
        if z <= 0.0 {
            return None;
        }
        let sx = d.dot(self.right) / z;
        let sy = d.dot(self.up) / z;
        Some((
            (sx / self.tan_half_x + 1.0) * 0.5 * self.width as f64,
            (1.0 - sy / self.tan_half_y) * 0.5 * self.height as f64,
        ))
    }
}

/// Field of view of [`auto_camera`], degrees (horizontal).
pub const AUTO_FOV_DEG: f64 = 40.0;

/// A camera that frames `bounds` for images of aspect ratio `aspect` = width / height: looks
/// along +z at the centre of the bounds, up +y, from in front of the -z face, at the distance
/// where that face fills the view (with a 5 % margin).
pub fn auto_camera(bounds: &Bounds, aspect: f64) -> Camera {
    let aspect = if aspect.is_finite() && aspect > 0.0 {
        aspect
    } else {
        1.0
    };
    let centre = 0.5 * (bounds.min + bounds.max);
    let half = 0.5 * (bounds.max - bounds.min);
    let tan_x = (AUTO_FOV_DEG.to_radians() * 0.5).tan();
    let tan_y = tan_x / aspect;
    let mut dist = (half.x / tan_x).max(half.y / tan_y) * 1.05;
    if !(dist > 0.0 && dist.is_finite()) {
        // Degenerate (a point or a line along z): back off by the diagonal, or one unit.
        dist = (2.0 * half.length()).max(1.0);
    }
    let origin = DVec3::new(centre.x, centre.y, bounds.min.z - dist);
    Camera {
        origin,
        target: centre,
        up: DVec3::Y,
        fov_deg: AUTO_FOV_DEG,
    }
}

/// A camera for a scene without one: [`auto_camera`] from outside, unless the scene is an
/// interior, where an outside view sees only the backs of its walls. Interior: from the
/// centre of the bounds, the rays up and down (along the vertical axis) both meet the front
/// of a face, or five of the six axis rays do. Then the camera stands inside, 5% of the
/// longest horizontal extent in from one end, at mid height, looking along that axis at the
/// centre. Vertical axis: z when the z extent is the smallest and under 0.8 of the others
/// (MGF and CAD scenes are z-up), else y. Cost: a BVH over the scene's triangles and six rays.
pub fn scene_camera(scene: &crate::scene::Scene, aspect: f64) -> Option<Camera> {
    let b = scene.bounds()?;
    let ext = b.max - b.min;
    let z_up = ext.z < 0.8 * ext.x.min(ext.y);
    let up = if z_up { DVec3::Z } else { DVec3::Y };
    let centre = 0.5 * (b.min + b.max);
    let mut tris = Vec::new();
    let mut ids = Vec::new();
    for (k, s) in scene.surfaces.iter().enumerate() {
        for i in 1..s.vertices.len().saturating_sub(1) {
            tris.push([s.vertices[0], s.vertices[i], s.vertices[i + 1]]);
            ids.push(k as u32);
        }
    }
    let vis = crate::visibility::Visibility::build(&tris, &ids);
    let reach = 2.0 * ext.length().max(f64::MIN_POSITIVE);
    let front = |d: DVec3| -> bool {
        let ray = crate::visibility::Ray {
            origin: centre.as_vec3(),
            dir: (d * reach).as_vec3(),
            tmax: 1.0,
        };
        vis.closest_hit(&ray, crate::visibility::NO_ID)
            .is_some_and(|h| scene.surfaces[h.id as usize].normal().dot(d) < 0.0)
    };
    let axes = [DVec3::X, DVec3::Y, DVec3::Z];
    let hits = axes
        .iter()
        .flat_map(|&a| [a, -a])
        .filter(|&d| front(d))
        .count();
    let interior = (front(up) && front(-up)) || hits >= 5;
    if !interior {
        let mut c = auto_camera(&b, aspect);
        if z_up {
            // From the -y side, a little above, z up.
            let dist = (c.origin - c.target).length();
            c.origin = centre - dist * DVec3::Y + 0.3 * dist * DVec3::Z;
            c.up = DVec3::Z;
        }
        return Some(c);
    }
    let horizontal: Vec<DVec3> = axes.into_iter().filter(|&a| a != up).collect();
    let along = if ext.dot(horizontal[0]) >= ext.dot(horizontal[1]) {
        horizontal[0]
    } else {
        horizontal[1]
    };
    let origin = centre - 0.45 * ext.dot(along) * along;
    Some(Camera {
        origin,
        target: centre,
        up,
        fov_deg: INTERIOR_FOV_DEG,
    })
}

/// Field of view of [`scene_camera`] inside an interior, degrees (horizontal).
pub const INTERIOR_FOV_DEG: f64 = 70.0;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::builtin::cornell_camera;

    #[test]
    fn scene_camera_stands_inside_interiors_and_outside_objects() {
        // A closed room (faces inward): inside.
        let room = crate::testing::closed_box(DVec3::new(4.0, 3.0, 5.0), 0.5, 1.0);
        let c = scene_camera(&room, 1.0).unwrap();
        let b = room.bounds().unwrap();
        assert!(
            (c.origin - b.min).min_element() > 0.0 && (b.max - c.origin).min_element() > 0.0,
            "{c:?}"
        );
        assert_eq!(c.target, 0.5 * (b.min + b.max));
        // The same box turned inside out (faces outward: an object): outside, as auto_camera.
        let mut object = room.clone();
        for s in &mut object.surfaces {
            s.vertices.reverse();
        }
        let c = scene_camera(&object, 1.0).unwrap();
        assert_eq!(c, auto_camera(&b, 1.0));
        // A flat hall, z up: floor facing up and ceiling facing down, no walls: inside,
        // looking along x (the longest), z up.
        let q = |z: f64, up: bool| {
            let v = vec![
                DVec3::new(0.0, 0.0, z),
                DVec3::new(50.0, 0.0, z),
                DVec3::new(50.0, 40.0, z),
                DVec3::new(0.0, 40.0, z),
            ];
            if up {
                v
            } else {
                v.into_iter().rev().collect()
            }
        };
        let m = crate::scene::Material::default_grey();
        let hall = crate::testing::scene_from_polygons(&[
            ("floor", q(0.0, true), m.clone()),
            ("ceiling", q(4.0, false), m),
        ]);
        let c = scene_camera(&hall, 1.0).unwrap();
        assert_eq!(c.up, DVec3::Z);
        assert!(
            (c.origin.z - 2.0).abs() < 1e-9 && c.origin.x > 0.0 && c.origin.x < 25.0,
            "{c:?}"
        );
        assert!(scene_camera(&crate::scene::Scene::default(), 1.0).is_none());
    }

    #[test]
    fn cornell_red_wall_is_left_and_axes_orthonormal() {
        let cam = PinholeCamera::new(&cornell_camera(), 64, 48).unwrap();
        assert!((cam.right - DVec3::NEG_X).length() < 1e-12);
        assert!((cam.up - DVec3::Y).length() < 1e-12);
        let (x, _) = cam.project(DVec3::new(556.0, 273.0, 279.0)).unwrap();
        assert!(x < 32.0, "red wall projects to column {x}");
        let (x, _) = cam.project(DVec3::new(0.0, 273.0, 279.0)).unwrap();
        assert!(x > 32.0);
        // The floor is at the bottom.
        let (_, y) = cam.project(DVec3::new(278.0, 0.0, 279.0)).unwrap();
        assert!(y > 24.0);
        assert!(cam.project(DVec3::new(278.0, 273.0, -900.0)).is_none());
    }

    #[test]
    fn project_inverts_direction() {
        let camera = Camera {
            origin: DVec3::new(1.0, 2.0, 3.0),
            target: DVec3::new(-2.0, 0.5, 7.0),
            up: DVec3::new(0.1, 1.0, 0.2),
            fov_deg: 65.0,
        };
        let cam = PinholeCamera::new(&camera, 100, 37).unwrap();
        for &(x, y) in &[(0.0, 0.0), (50.0, 18.5), (99.5, 3.25), (100.0, 37.0)] {
            let p = cam.origin + 4.2 * cam.direction(x, y);
            let (px, py) = cam.project(p).unwrap();
            assert!((px - x).abs() < 1e-9 && (py - y).abs() < 1e-9);
        }
        // The horizontal fov spans the width: the left and right edges are fov apart.
        let (l, r) = (cam.direction(0.0, 18.5), cam.direction(100.0, 18.5));
        assert!((l.angle_between(r).to_degrees() - 65.0).abs() < 1e-9);
    }

    #[test]
    fn degenerate_cameras_are_errors() {
        let mut c = cornell_camera();
        c.up = DVec3::Z;
        assert!(PinholeCamera::new(&c, 8, 8).is_err());
        let mut c = cornell_camera();
        c.target = c.origin;
        assert!(PinholeCamera::new(&c, 8, 8).is_err());
        let mut c = cornell_camera();
        c.fov_deg = 180.0;
        assert!(PinholeCamera::new(&c, 8, 8).is_err());
        assert!(PinholeCamera::new(&cornell_camera(), 0, 8).is_err());
    }

    #[test]
    fn auto_camera_frames_the_front_face() {
        let b = Bounds {
            min: DVec3::new(0.0, 0.0, 0.0),
            max: DVec3::new(556.0, 548.0, 559.0),
        };
        for aspect in [1.0, 2.0, 0.5] {
            let h = 64;
            let w = (64.0 * aspect) as usize;
            let cam = PinholeCamera::new(&auto_camera(&b, aspect), w, h).unwrap();
            for x in [0.0, 556.0] {
                for y in [0.0, 548.0] {
                    let (px, py) = cam.project(DVec3::new(x, y, 0.0)).unwrap();
                    assert!(px >= 0.0 && px <= w as f64 && py >= 0.0 && py <= h as f64);
                }
            }
            let (px, py) = cam.project(DVec3::new(278.0, 274.0, 300.0)).unwrap();
            assert!((px - w as f64 / 2.0).abs() < 1e-6 && (py - h as f64 / 2.0).abs() < 1e-6);
        }
    }
}
