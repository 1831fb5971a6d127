//! MGF scenes from disk (with includes): a furnace (closed box, every wall emitting and
//! reflecting alike: B = E / (1 - rho) everywhere, and E = ed for grey), and a hall of 14,400
//! polygons built by arrays and includes, whose area is known in closed form.

use radiosity::pipeline::{self, Quality, SolveOptions};
use radiosity::progress::NoProgress;
use radiosity::{MeshParams, Scene};

fn data(name: &str) -> String {
    format!("{}/tests/data/mgf/{name}", env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn furnace_from_an_include_gives_e_over_one_minus_rho() {
    let scene = Scene::load(&data("furnace.mgf")).unwrap();
    assert_eq!(scene.surfaces.len(), 6);
    assert!((scene.total_area() - 24.0).abs() < 1e-9);
    assert_eq!(scene.objects[0].name, "box");
    let m = &scene.materials[0];
    // ed = 10 lm/m^2 of grey: L_e = 10 / pi, E = pi L_e = 10.
    assert!(
        (m.emitted_radiosity() - glam::DVec3::splat(10.0))
            .abs()
            .max_element()
            < 1e-9
    );
    assert!((m.rho - glam::DVec3::splat(0.5)).abs().max_element() < 1e-12);
    let mut opts = SolveOptions::for_quality(Quality::Preview);
    opts.mesh = MeshParams::MaxEdge(0.5);
    let solved = pipeline::solve_scene(&scene, &opts, &NoProgress).unwrap();
    let want = 10.0 / (1.0 - 0.5);
    for b in &solved.solution.b {
        assert!((b.x - want).abs() / want < 0.01, "{b} vs {want}");
    }
}

#[test]
fn hall_of_arrays_and_includes_loads_with_its_area() {
    let scene = Scene::load(&data("hall.mgf")).unwrap();
    // Floor + light + 480 desks x (6 box faces + 24 cone pieces), each face two-sided (the
    // MGF default, `sides 2`): a back side for each, recorded as its twin.
    let fronts = 2 + 480 * 30;
    assert_eq!(scene.surfaces.len(), 2 * fronts);
    assert_eq!(scene.twins.len(), fronts);
    for &(f, b) in &scene.twins {
        let (nf, nb) = (
            scene.surfaces[f.index()].normal(),
            scene.surfaces[b.index()].normal(),
        );
        assert!((nf + nb).length() < 1e-9, "{nf} {nb}");
    }
    let names: Vec<&str> = scene.objects.iter().map(|o| o.name.as_str()).collect();
    assert_eq!(names, ["floor", "lights", "desks"]);
    // Box: 2 (1 x 0.6) + 2 (1 x 0.75) + 2 (0.6 x 0.75); cone of 24 pieces: 24 triangles of the
    // slant height over the 24-gon of radius 0.2.
    let box_area = 2.0 * 0.6 + 2.0 * 0.75 + 2.0 * 0.45;
    let n = 24.0;
    let half = std::f64::consts::PI / n;
    let side = 2.0 * 0.2 * half.sin();
    let apothem = 0.2 * half.cos();
    let slant = (apothem * apothem + 0.2f64 * 0.2).sqrt();
    let cone = n * 0.5 * side * slant;
    let want = 2.0 * (2.0 * 50.0 * 42.0 + 480.0 * (box_area + cone));
    let got = scene.total_area();
    assert!((got - want).abs() / want < 1e-9, "{got} vs {want}");
    // The lights are the floor lifted by 4.
    let b = scene.bounds().unwrap();
    assert!((b.max.z - 4.0).abs() < 1e-12);
}
