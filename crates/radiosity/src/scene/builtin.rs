//! Scenes compiled into the binary, so the main job needs no file.
//!
//! - `cornell`: the original Cornell Box (Cornell PCG), millimetres, ceiling cut around the
//!   light, RGB materials of Cardenas & McGuire (see `data/README.md`), with its camera
//!   (origin 278,273,-800, target 278,273,0, up +y, horizontal fov 39.3077 degrees).

use super::{obj, Camera, Scene};
use crate::error::Result;
use glam::DVec3;

/// Names of the built-in scenes.
pub const NAMES: &[&str] = &["cornell"];

const CORNELL_OBJ: &str = include_str!("../../data/cornell_box.obj");
const CORNELL_MTL: &str = include_str!("../../data/cornell_box_pcg_rgb.mtl");

/// The camera of the Cornell box: a 35 mm lens on a 25 mm film.
pub fn cornell_camera() -> Camera {
    Camera {
        origin: DVec3::new(278.0, 273.0, -800.0),
        target: DVec3::new(278.0, 273.0, 0.0),
        up: DVec3::Y,
        fov_deg: 39.3077,
    }
}

/// The built-in Cornell box.
pub fn cornell() -> Scene {
    let mut scene = obj::parse(CORNELL_OBJ, "cornell", &|name| {
        (name == "cornell_box_pcg_rgb.mtl").then(|| (name.to_string(), CORNELL_MTL.to_string()))
    })
    .expect("the built-in Cornell box parses");
    scene.camera = Some(cornell_camera());
    scene
}

/// A built-in scene by name, `Ok(None)` if there is none of that name.
pub fn load(name: &str) -> Result<Option<Scene>> {
    Ok(match name {
        "cornell" => Some(cornell()),
        _ => None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cornell_has_its_objects_and_light() {
        let s = cornell();
        assert!(s.warnings.is_empty(), "{:?}", s.warnings);
        let names: Vec<&str> = s.objects.iter().map(|o| o.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "floor",
                "light",
                "ceiling",
                "back_wall",
                "right_wall_green",
                "left_wall_red",
                "short_block",
                "tall_block"
            ]
        );
        // The red wall is non-planar: two triangles; the ceiling is four quads.
        let light = s.surfaces.iter().filter(|f| f.object.0 == 1).count();
        assert_eq!(light, 1);
        let red = s.surfaces.iter().filter(|f| f.object.0 == 5).count();
        assert_eq!(red, 2);
        let emitters: Vec<_> = s
            .materials
            .iter()
            .filter(|m| m.emission.max_element() > 0.0)
            .collect();
        assert_eq!(emitters.len(), 1);
        assert_eq!(emitters[0].emission, DVec3::new(17.0, 12.0, 4.0));
        // The light faces down, the floor up.
        let light_n = s
            .surfaces
            .iter()
            .find(|f| f.object.0 == 1)
            .unwrap()
            .normal();
        assert!((light_n + DVec3::Y).length() < 1e-12);
        assert!((s.surfaces[0].normal() - DVec3::Y).length() < 1e-12);
    }
}
