//! Tests of the MGF reader.

use super::*;

/// The front sides only: the back side of a `sides 2` face (the default) is dropped, so the
/// geometry tests see each face once (`sides_2_faces_get_back_sides` tests the backs).
fn read(text: &str) -> Result<Scene> {
    parse(text, "t.mgf", &|_: &str, _: &str| None, Options::default()).map(fronts)
}

fn fronts(mut s: Scene) -> Scene {
    let backs: std::collections::HashSet<usize> = s.twins.iter().map(|&(_, b)| b.index()).collect();
    let mut k = 0;
    s.surfaces.retain(|_| {
        k += 1;
        !backs.contains(&(k - 1))
    });
    s.twins.clear();
    s
}

#[test]
fn sides_2_faces_get_back_sides() {
    let read =
        |text: &str| parse(text, "t.mgf", &|_: &str, _: &str| None, Options::default()).unwrap();
    let two = read(&format!("{SQUARE}f a b c d\n"));
    assert_eq!(two.surfaces.len(), 2);
    assert_eq!(
        two.twins,
        vec![(crate::ids::SurfaceId(0), crate::ids::SurfaceId(1))]
    );
    let (f, b) = (two.surfaces[0].normal(), two.surfaces[1].normal());
    assert!((f + b).length() < 1e-12, "{f} {b}");
    assert_eq!(two.surfaces[0].material, two.surfaces[1].material);
    assert!(two
        .warnings
        .iter()
        .any(|w| w.contains("1 back side(s) added")));
    let one = read(&format!("{SQUARE}m m =\n sides 1\nf a b c d\n"));
    assert_eq!(one.surfaces.len(), 1);
    assert!(one.twins.is_empty());
}

fn read_with(text: &str, files: &[(&str, &str)]) -> Result<Scene> {
    let files: Vec<(String, String)> = files
        .iter()
        .map(|(a, b)| (a.to_string(), b.to_string()))
        .collect();
    let resolve = move |name: &str, _from: &str| {
        files
            .iter()
            .find(|(n, _)| n == name)
            .map(|(n, t)| (n.clone(), t.clone()))
    };
    parse(text, "t.mgf", &resolve, Options::default()).map(fronts)
}

const SQUARE: &str = "v a =\n p 0 0 0\nv b =\n p 1 0 0\nv c =\n p 1 1 0\nv d =\n p 0 1 0\n";

#[test]
fn square_face_area_normal_and_grey_material() {
    let s = read(&format!("{SQUARE}m white =\n c\n rd 0.5\nf a b c d\n")).unwrap();
    assert_eq!(s.surfaces.len(), 1);
    assert!((s.total_area() - 1.0).abs() < 1e-12);
    assert!((s.surfaces[0].normal() - DVec3::Z).length() < 1e-12);
    let m = s.material(s.surfaces[0].material);
    // Neutral grey stays grey: rho = rd in every channel.
    assert!(
        (m.rho - DVec3::splat(0.5)).abs().max_element() < 1e-12,
        "{}",
        m.rho
    );
    assert_eq!(m.emission, DVec3::ZERO);
}

#[test]
fn colour_conversion_has_the_right_hue_and_luminance() {
    // A red: x = 0.64, y = 0.33 is the red primary itself.
    let s = read(&format!(
        "{SQUARE}c red =\n cxy 0.64 0.33\nm m =\n c red\n rd 0.2\nf a b c d\n"
    ))
    .unwrap();
    let rho = s.material(s.surfaces[0].material).rho;
    assert!(
        rho.x > 0.5 && rho.y.abs() < 1e-9 && rho.z.abs() < 1e-9,
        "{rho}"
    );
    // x = 0 is legal MGF (RenderPark's office2 uses `cxy 0 0.2`): a valid, finite rho.
    let s = read(&format!(
        "{SQUARE}c blue =\n cxy 0 0.2\nm m =\n c blue\n rd 0.3\nf a b c d\n"
    ))
    .unwrap();
    let rho = s.material(s.surfaces[0].material).rho;
    assert!(
        rho.is_finite() && rho.min_element() >= 0.0 && rho.max_element() < 1.0,
        "{rho}"
    );
    assert!(rho.z > rho.x, "{rho}");
    // Luminance of that RGB (Y row of rgb->xyz) equals rd.
    // ed: L_e = ed / pi for grey.
    let s = read(&format!("{SQUARE}m l =\n c\n ed 31.4159\nf a b c d\n")).unwrap();
    let e = s.material(s.surfaces[0].material).emission;
    assert!(
        (e - DVec3::splat(31.4159 / PI)).abs().max_element() < 1e-9,
        "{e}"
    );
    // An equal-energy spectrum is neutral grey.
    let s = read(&format!(
        "{SQUARE}m m =\n c\n cspec 380 780 1 1 1 1 1\n rd 0.4\nf a b c d\n"
    ))
    .unwrap();
    let rho = s.material(s.surfaces[0].material).rho;
    assert!(
        (rho - DVec3::splat(0.4)).abs().max_element() < 0.01,
        "{rho}"
    );
    // A 3000 K black body is reddish, 10000 K bluish.
    let warm = read(&format!(
        "{SQUARE}m m =\n c\n cct 3000\n rd 0.4\nf a b c d\n"
    ))
    .unwrap();
    let w = warm.material(warm.surfaces[0].material).rho;
    assert!(w.x > w.y && w.y > w.z, "{w}");
    let cold = read(&format!(
        "{SQUARE}m m =\n c\n cct 10000\n rd 0.4\nf a b c d\n"
    ))
    .unwrap();
    let c = cold.material(cold.surfaces[0].material).rho;
    assert!(c.z > c.x, "{c}");
}

#[test]
fn transforms_compose_in_argument_order_and_arrays_repeat() {
    // Translate then rotate 90 degrees about z: (0..1, 0..1) -> x in [-1, 0], y in [1, 2]...
    let s = read(&format!("{SQUARE}xf -t 1 0 0 -rz 90\nf a b c d\nxf\n")).unwrap();
    let b = s.bounds().unwrap();
    assert!(
        (b.min - DVec3::new(-1.0, 1.0, 0.0)).length() < 1e-12,
        "{:?}",
        b
    );
    assert!(
        (b.max - DVec3::new(0.0, 2.0, 0.0)).length() < 1e-12,
        "{:?}",
        b
    );
    // An array of 3 x 2 copies, then moved: 6 squares.
    let s = read(&format!(
        "{SQUARE}xf -a 3 -t 2 0 0 -a 2 -t 0 2 0 -i 1 -t 10 0 0\nf a b c d\nxf\n"
    ))
    .unwrap();
    assert_eq!(s.surfaces.len(), 6);
    let b = s.bounds().unwrap();
    assert!((b.min - DVec3::new(10.0, 0.0, 0.0)).length() < 1e-12);
    assert!((b.max - DVec3::new(15.0, 3.0, 0.0)).length() < 1e-12);
    // Nested: the inner transform is applied first.
    let s = read(&format!(
        "{SQUARE}xf -s 2\nxf -t 1 0 0\nf a b c d\nxf\nxf\n"
    ))
    .unwrap();
    let b = s.bounds().unwrap();
    assert!(
        (b.min - DVec3::new(2.0, 0.0, 0.0)).length() < 1e-12,
        "{:?}",
        b
    );
    // A mirror keeps the face's outside: the normal is mirrored with the geometry.
    let s = read(&format!("{SQUARE}xf -mz\nf a b c d\nxf\n")).unwrap();
    assert!((s.surfaces[0].normal() - DVec3::new(0.0, 0.0, -1.0)).length() < 1e-12);
}

#[test]
fn primitives_have_their_areas_and_face_out() {
    let vc = "v c =\n p 0 0 0\n n 0 0 1\nv top =\n p 0 0 2\n";
    let opts = Options {
        segments: 256,
        ..Options::default()
    };
    let go = |body: &str| {
        parse(
            &format!("{vc}{body}"),
            "t.mgf",
            &|_: &str, _: &str| None,
            opts,
        )
        .map(fronts)
        .unwrap()
    };
    let rel = |a: f64, b: f64| (a - b).abs() / b;
    let s = go("sph c 1\n");
    assert!(rel(s.total_area(), 4.0 * PI) < 2e-3, "{}", s.total_area());
    let out = |s: &Scene, centre: DVec3| {
        s.surfaces.iter().all(|f| {
            let c = crate::geometry::centroid(&f.vertices);
            f.normal().dot(c - centre) > 0.0
        })
    };
    assert!(out(&s, DVec3::ZERO));
    let s = go("sph c -1\n");
    assert!(!out(&s, DVec3::ZERO));
    let s = go("cyl c 1 top\n");
    assert!(rel(s.total_area(), 2.0 * PI * 2.0) < 1e-3);
    assert!(s.surfaces.iter().all(|f| {
        let c = crate::geometry::centroid(&f.vertices);
        f.normal().dot(DVec3::new(c.x, c.y, 0.0)) > 0.0
    }));
    let s = go("cone c 1 top 0\n");
    assert!(rel(s.total_area(), PI * 5f64.sqrt()) < 1e-3);
    let s = go("ring c 0.5 1\n");
    assert!(rel(s.total_area(), PI * 0.75) < 1e-3);
    assert!(s.surfaces.iter().all(|f| f.normal().z > 0.999));
    let s = go("ring c 0 1\n");
    assert!(rel(s.total_area(), PI) < 1e-3);
    let s = go("torus c 1 3\n");
    // Area 4 pi^2 R r with R = 2, r = 1.
    assert!(
        rel(s.total_area(), 4.0 * PI * PI * 2.0) < 1e-3,
        "{}",
        s.total_area()
    );
    // Unit cube prism: original face looks down -z (clockwise from above), extruded up.
    let cube = format!(
        "{vc}v c0 =\n p 0 0 0\nv c1 =\n p 0 1 0\nv c2 =\n p 1 1 0\nv c3 =\n p 1 0 0\nprism c0 c1 c2 c3 1\n"
    );
    let s = read(&cube).unwrap();
    assert_eq!(s.surfaces.len(), 6);
    assert!((s.total_area() - 6.0).abs() < 1e-12);
    assert!(out(&s, DVec3::splat(0.5)));
}

#[test]
fn seams_and_fh_make_holes() {
    let v = "v v1 =\n p 0 0 0\nv v2 =\n p 3 0 0\nv v3 =\n p 3 3 0\nv v4 =\n p 0 3 0\n\
             v v5 =\n p 1 2 0\nv v6 =\n p 2 2 0\nv v7 =\n p 2 1 0\nv v8 =\n p 1 1 0\n";
    // The spec's example: "f v1 v2 v3 v4 v5 v6 v7 v8 v5 v4" (hole clockwise).
    let s = read(&format!("{v}f v1 v2 v3 v4 v5 v6 v7 v8 v5 v4\n")).unwrap();
    assert!((s.total_area() - 8.0).abs() < 1e-12, "{}", s.total_area());
    assert!(s.surfaces.iter().all(|f| f.normal().z > 0.999));
    let s = read(&format!("{v}fh v1 v2 v3 v4 - v5 v6 v7 v8\n")).unwrap();
    assert!((s.total_area() - 8.0).abs() < 1e-12, "{}", s.total_area());
}

#[test]
fn objects_materials_and_includes() {
    let inc = "v a =\n p 0 0 0\nv b =\n p 1 0 0\nv c =\n p 0 1 0\nf a b c\n";
    let s = read_with(
        "m red =\n c\n  cxy 0.5 0.3\n rd 0.3\no room\n o lamp\n i tri.inc -t 0 0 5\n o\n i tri.inc\no\n",
        &[("tri.inc", inc)],
    )
    .unwrap();
    assert_eq!(s.surfaces.len(), 2);
    let names: Vec<&str> = s.objects.iter().map(|o| o.name.as_str()).collect();
    assert_eq!(names, ["room/lamp", "room"]);
    assert!((s.surfaces[0].vertices[0].z - 5.0).abs() < 1e-12);
    assert_eq!(s.materials.len(), 1);
    assert_eq!(s.materials[0].name, "red");
}

#[test]
fn errors_name_file_and_line() {
    let cases = [
        ("f a b c\n", 1, "undefined vertex"),
        ("v a =\n p 0 0 x\n", 2, "not a number"),
        ("xf -t 1 0 0\n", 1, "matching"),
        ("xf\n", 1, "without a matching begin"),
        ("o a\n", 0, "unbalanced 'o'"),
        ("m nosuch\n", 1, "undefined material"),
        ("c\ncxy 0.8 0.5\n", 2, "x + y <= 1"),
        ("c\ncxy 0.3 -0.1\n", 2, "y >= 0"),
        ("i missing.mgf\n", 1, "cannot read include"),
        ("v a =\n p 0 0 0\nsph a 0\n", 3, "zero radius"),
        ("xf -a 1000000 -a 1000000\nxf\n", 1, "too large"),
        ("xf -i 1e300\nxf\n", 1, "whole number"),
        ("# nothing\n", 0, "no faces"),
    ];
    for (text, line, what) in cases {
        match read(text) {
            Err(Error::Parse {
                file,
                line: l,
                message,
            }) => {
                assert_eq!(file, "t.mgf", "{text}");
                assert_eq!(l, line, "{text}: {message}");
                assert!(message.contains(what), "{text}: {message}");
            }
            other => panic!("{text}: {other:?}"),
        }
    }
    // Errors in an included file name that file.
    match read_with("i bad.inc\n", &[("bad.inc", "\n\nf x y z\n")]) {
        Err(Error::Parse { file, line, .. }) => {
            assert_eq!((file.as_str(), line), ("bad.inc", 3));
        }
        other => panic!("{other:?}"),
    }
    // An include cycle is an error, not a stack overflow.
    let r = read_with("i a.inc\n", &[("a.inc", "i a.inc\n")]);
    assert!(matches!(r, Err(Error::Parse { .. })), "{r:?}");
}

#[test]
fn ignored_parts_warn() {
    let s = read(&format!(
        "{SQUARE}m g =\n sides 1\n rs 0.1 0.02\n foo bar\nf a b c d\n"
    ))
    .unwrap();
    assert!(
        s.warnings.iter().any(|w| w.contains("'rs'")),
        "{:?}",
        s.warnings
    );
    assert!(
        s.warnings.iter().any(|w| w.contains("'foo'")),
        "{:?}",
        s.warnings
    );
    assert!(!s.warnings.iter().any(|w| w.contains("two-sided")));
}

#[test]
fn negative_cspec_samples_are_clipped_with_a_warning() {
    // A spectrum with a negative sample at its red end reads as the same spectrum with 0
    // there (RenderPark's reading), and says so.
    let scene = |v: &str| {
        read(&format!(
            "{SQUARE}m g =\n sides 1\n c\n  cspec 400 700 0.5 0.5 0.5 {v}\n rd 0.5\nf a b c d\n"
        ))
        .unwrap()
    };
    let clipped = scene("-0.01");
    let zero = scene("0");
    assert!(
        clipped
            .warnings
            .iter()
            .any(|w| w.contains("1 negative spectral value")),
        "{:?}",
        clipped.warnings
    );
    assert!(!zero.warnings.iter().any(|w| w.contains("negative")));
    assert_eq!(clipped.materials, zero.materials);
}

#[test]
fn a_chromaticity_without_luminance_reads_as_neutral_with_a_warning() {
    let scene = |c: &str| {
        read(&format!(
            "{SQUARE}c k =\n cxy {c}\nm m =\n c k\n rd 0.4\nf a b c d\n"
        ))
        .unwrap()
    };
    let zero = scene("0.4 0");
    let grey = scene("0.333333333333333333 0.333333333333333333");
    assert!(zero.warnings.iter().any(|w| w.contains("no luminance")));
    assert_eq!(zero.materials, grey.materials);
}
