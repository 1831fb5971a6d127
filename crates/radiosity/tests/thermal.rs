//! Thermal exchange against published answers: infinite parallel plates (closed form),
//! Incropera & DeWitt Example 13.5 (paint oven), the hemispherical furnace (converged by mesh
//! refinement), energy balance and insulated surfaces in a closed box, sparse vs dense factors.

use glam::DVec3;
use radiosity::form_factor::GroupedFactors;
use radiosity::progress::NoProgress;
use radiosity::scene::{Material, Scene};
use radiosity::testing::{self, scene_from_polygons};
use radiosity::thermal::{self, Conditions, Options, Report};
use radiosity::MeshParams;

fn bc(text: &str) -> Conditions {
    Conditions::parse(text, "bc.json").unwrap()
}

fn object<'a>(r: &'a Report, name: &str) -> &'a thermal::SurfaceResult {
    r.objects.iter().find(|o| o.name == name).unwrap()
}

#[test]
fn infinite_parallel_plates_match_the_closed_form() {
    // q = sigma (T1^4 - T2^4) / (1/eps1 + 1/eps2 - 1): 800 K / 0.2 against 500 K / 0.7 gives
    // 3,625.4 W/m^2 (sigma = 5.67e-8, as the textbook).
    let g = GroupedFactors {
        names: vec!["hot".into(), "cold".into()],
        areas: vec![1.0, 1.0],
        matrix: vec![vec![0.0, 1.0], vec![1.0, 0.0]],
    };
    let c = bc(
        r#"{"objects": {"hot": {"emissivity": 0.2, "temperature": 800},
                               "cold": {"emissivity": 0.7, "temperature": 500}},
                   "sigma": 5.67e-8}"#,
    );
    let r = thermal::from_factors(&g, &c, &Options::default()).unwrap();
    let q = object(&r, "hot").heat_flux;
    let exact = 5.67e-8 * (800f64.powi(4) - 500f64.powi(4)) / (1.0 / 0.2 + 1.0 / 0.7 - 1.0);
    assert!((q - exact).abs() < 1e-9 * exact, "{q} vs {exact}");
    assert!((q - 3625.4).abs() < 0.05, "{q}");
    assert!((object(&r, "cold").heat_flux + q).abs() < 1e-9 * q);
    assert_eq!(r.checks.row_sum_max, 1.0);
}

#[test]
fn incropera_example_13_5_paint_oven() {
    // Equilateral triangular duct, 1 m sides, F_ij = 0.5: heater 1200 K, eps 0.8; panels 500
    // K, eps 0.4; third side reradiating. Published: q' = 37 kW/m, T_R = 1102 K. The
    // reradiating side's emissivity does not matter: two very different ones give one answer.
    let g = GroupedFactors {
        names: vec!["heater".into(), "panel".into(), "side".into()],
        areas: vec![1.0; 3],
        matrix: vec![
            vec![0.0, 0.5, 0.5],
            vec![0.5, 0.0, 0.5],
            vec![0.5, 0.5, 0.0],
        ],
    };
    let mut sides = Vec::new();
    for eps_r in [0.9, 0.2] {
        let c = bc(&format!(
            r#"{{"objects": {{"heater": {{"emissivity": 0.8, "temperature": 1200.0}},
                 "panel":  {{"emissivity": 0.4, "temperature": 500.0}},
                 "side":   {{"emissivity": {eps_r}, "insulated": true}}}},
                 "sigma": 5.67e-8}}"#
        ));
        let r = thermal::from_factors(&g, &c, &Options::default()).unwrap();
        let q = object(&r, "heater").power;
        assert!((q / 1000.0 - 37.0).abs() < 0.5, "q' = {q} W/m");
        let side = object(&r, "side");
        assert!(
            (side.temperature - 1102.0).abs() < 0.5,
            "T_R = {}",
            side.temperature
        );
        assert!(side.heat_flux.abs() < 1e-9 * q);
        let total: f64 = r.objects.iter().map(|o| o.power).sum();
        assert!(total.abs() < 1e-9 * q, "energy balance {total}");
        sides.push(side.temperature);
    }
    assert!((sides[0] - sides[1]).abs() < 1e-9);
}

/// A hemisphere of radius `r` over its base disc: the dome cut into `n` longitudes x `n / 4`
/// latitudes (planar trapezoids, triangles at the pole), the base into `n` triangles, every
/// face turned towards the inside.
fn hemisphere(r: f64, n: usize) -> Scene {
    let black = Material {
        name: "m".into(),
        rho: DVec3::ZERO,
        emission: DVec3::ZERO,
    };
    let rings = n / 4;
    let p = |it: usize, ip: usize| {
        let th = std::f64::consts::FRAC_PI_2 * it as f64 / rings as f64;
        let ph = std::f64::consts::TAU * ip as f64 / n as f64;
        DVec3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos()) * r
    };
    let inward = |mut v: Vec<DVec3>, towards: DVec3| {
        let c = v.iter().copied().sum::<DVec3>() / v.len() as f64;
        if radiosity::geometry::normal(&v).dot(towards - c) < 0.0 {
            v.reverse();
        }
        v
    };
    let mut dome = Vec::new();
    for it in 0..rings {
        for ip in 0..n {
            let mut v = vec![p(it, ip), p(it + 1, ip), p(it + 1, ip + 1), p(it, ip + 1)];
            if it == 0 {
                v.remove(0); // the pole
            }
            dome.push(inward(v, DVec3::new(0.0, 0.0, 0.0)));
        }
    }
    let mut polys: Vec<(&str, Vec<DVec3>, Material)> = Vec::new();
    for v in dome {
        polys.push(("dome", v, black.clone()));
    }
    for ip in 0..n {
        let v = vec![DVec3::ZERO, p(rings, ip), p(rings, ip + 1)];
        polys.push(("base", inward(v, DVec3::new(0.0, 0.0, r)), black.clone()));
    }
    // One object per name.
    let mut scene = scene_from_polygons(&polys);
    let mut objects = Vec::new();
    let mut id = std::collections::HashMap::new();
    for s in &mut scene.surfaces {
        let name = scene.objects[s.object.index()].name.clone();
        let k = *id.entry(name.clone()).or_insert_with(|| {
            objects.push(radiosity::scene::Object { name });
            objects.len() - 1
        });
        s.object = radiosity::ObjectId(k as u32);
    }
    scene.objects = objects;
    scene
}

#[test]
fn hemispherical_furnace_converges_to_759_kw() {
    // D = 5 m: base 400 K, eps 0.7; dome 1000 K, black: 759.4 kW from dome to base.
    let c = bc(
        r#"{"objects": {"base": {"emissivity": 0.7, "temperature": 400},
                               "dome": {"emissivity": 1.0, "temperature": 1000}}}"#,
    );
    let mut opts = Options::default();
    opts.settings.exact.occlusion = false; // a convex enclosure
    let mut q = Vec::new();
    for n in [16, 32, 64] {
        let scene = hemisphere(2.5, n);
        let r = thermal::from_scene(&scene, None, &c, &opts, &NoProgress).unwrap();
        let dome = object(&r, "dome").power;
        let base = object(&r, "base").power;
        assert!(
            (dome + base).abs() < 1e-5 * dome,
            "energy balance {dome} {base}"
        );
        q.push(dome);
    }
    let want = 759.4e3;
    let err: Vec<f64> = q.iter().map(|x| (x - want).abs()).collect();
    assert!(err[2] < err[1] && err[1] < err[0], "not converging: {q:?}");
    assert!(err[2] / want < 2e-3, "{q:?}");
    // The error falls as h^2 (the polygonal base and dome): Richardson's extrapolation lands on
    // the published value to its rounding.
    let extrapolated = (4.0 * q[2] - q[1]) / 3.0;
    assert!(
        (extrapolated - want).abs() < 50.0,
        "{extrapolated} from {q:?}"
    );
}

#[test]
fn closed_box_balances_energy_and_insulated_walls_carry_no_flux() {
    let scene = testing::closed_box(DVec3::new(1.0, 1.0, 1.0), 0.5, 0.0);
    let c = bc(
        r#"{"objects": {"floor": {"emissivity": 0.8, "temperature": 1000},
                               "ceiling": {"emissivity": 0.5, "temperature": 300},
                               "default": {"emissivity": 0.6, "insulated": true}}}"#,
    );
    let mut opts = Options::default();
    opts.settings.exact.occlusion = false;
    let mut floor = Vec::new();
    let mut wall_t = Vec::new();
    for per_side in [3, 6, 12] {
        opts.mesh = MeshParams::Elements(6 * per_side * per_side);
        let r = thermal::from_scene(&scene, None, &c, &opts, &NoProgress).unwrap();
        let qf = object(&r, "floor").power;
        let total: f64 = r.objects.iter().map(|o| o.power).sum();
        assert!(total.abs() < 1e-5 * qf, "sum of Q = {total} of {qf}");
        for (e, el) in r.elements.iter().enumerate() {
            if !el.name.starts_with("floor") && !el.name.starts_with("ceiling") {
                assert!(
                    el.heat_flux.abs() < 1e-9 * qf,
                    "element {e}: q = {}",
                    el.heat_flux
                );
            }
        }
        // Insulated walls sit between the two temperatures, hotter near the floor.
        let x0: Vec<_> = r
            .elements
            .iter()
            .filter(|e| e.name.starts_with("x0"))
            .collect();
        let (lo, hi) = x0.iter().fold((f64::INFINITY, 0.0f64), |(l, h), e| {
            (l.min(e.temperature), h.max(e.temperature))
        });
        assert!(lo > 300.0 && hi < 1000.0 && hi - lo > 50.0, "{lo} {hi}");
        floor.push(qf);
        wall_t.push(object(&r, "x0").temperature);
    }
    // Mesh independence: the changes shrink with refinement and end below 0.5%.
    let d1 = (floor[1] - floor[0]).abs();
    let d2 = (floor[2] - floor[1]).abs();
    assert!(d2 < d1, "{floor:?}");
    assert!(d2 / floor[2] < 5e-3, "{floor:?}");
    assert!(
        (wall_t[2] - wall_t[1]).abs() < (wall_t[1] - wall_t[0]).abs(),
        "{wall_t:?}"
    );
}

/// Two 1 m plates 1 m apart with a small cube between them, open to the sides.
fn shaded_plates() -> Scene {
    let m = Material::default_grey();
    let mut polys = vec![
        (
            "bottom",
            testing::rect_z(0.0, 1.0, 0.0, 1.0, 0.0, true),
            m.clone(),
        ),
        (
            "top",
            testing::rect_z(0.0, 1.0, 0.0, 1.0, 1.0, false),
            m.clone(),
        ),
    ];
    let (a, b) = (0.35, 0.65);
    let p = DVec3::new;
    let cube = [
        testing::rect_z(a, b, a, b, b, true),
        testing::rect_z(a, b, a, b, a, false),
        vec![p(a, a, a), p(b, a, a), p(b, a, b), p(a, a, b)],
        vec![p(a, b, a), p(a, b, b), p(b, b, b), p(b, b, a)],
        vec![p(a, a, a), p(a, a, b), p(a, b, b), p(a, b, a)],
        vec![p(b, a, a), p(b, b, a), p(b, b, b), p(b, a, b)],
    ];
    let mut scene = {
        for f in cube {
            polys.push(("cube", f, m.clone()));
        }
        scene_from_polygons(&polys)
    };
    // Merge the cube's faces into one object.
    scene.objects.truncate(3);
    for s in &mut scene.surfaces {
        if s.object.index() > 2 {
            s.object = radiosity::ObjectId(2);
        }
    }
    scene
}

#[test]
fn sparse_factors_agree_with_dense_ones_on_an_occluded_open_scene() {
    let scene = shaded_plates();
    let c = bc(
        r#"{"objects": {"bottom": {"emissivity": 0.5, "temperature": 800},
                               "top": {"emissivity": 0.7, "temperature": 400},
                               "cube": {"emissivity": 0.9, "insulated": true}},
                   "environment": {"temperature": 300}}"#,
    );
    let mut opts = Options {
        mesh: MeshParams::Elements(700),
        ..Default::default()
    };
    opts.sparse = Some(false);
    let dense = thermal::from_scene(&scene, None, &c, &opts, &NoProgress).unwrap();
    opts.sparse = Some(true);
    let sparse = thermal::from_scene(&scene, None, &c, &opts, &NoProgress).unwrap();
    assert!(matches!(sparse.factors, thermal::Store::Sparse(_)));
    for name in ["bottom", "top", "cube"] {
        let (d, s) = (object(&dense, name), object(&sparse, name));
        assert!(
            (d.power - s.power).abs() < 0.01 * object(&dense, "bottom").power,
            "{name}: dense {} sparse {}",
            d.power,
            s.power
        );
        assert!((d.temperature - s.temperature).abs() < 2.0, "{name}");
    }
    for r in [&dense, &sparse] {
        let total: f64 =
            r.objects.iter().map(|o| o.power).sum::<f64>() + r.solution.environment_power;
        assert!(total.abs() < 1e-5 * object(r, "bottom").power, "{total}");
        assert!(r.checks.row_sum_max <= 1.0 + 1e-6);
    }
    // The stored sparse factors are reciprocal to rounding; the discovery lost little.
    assert!(sparse.checks.reciprocity < 1e-12);
    let st = sparse.sparse.as_ref().unwrap();
    assert!(st.ray_row_sum - st.row_sum < 0.01, "{st:?}");
}
