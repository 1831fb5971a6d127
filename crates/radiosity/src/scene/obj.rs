//! Wavefront OBJ + MTL reader.
//!
//! Written by hand rather than with `tobj` because every error and warning must name the file
//! and line it comes from (tobj reports neither for bad indices or values) and unused statements
//! must be reported, not silently dropped.
//!
//! Reads `v`, `f` with any number of vertices in the `v`, `v/vt`, `v//vn` and `v/vt/vn` forms,
//! negative (relative) indices, `o` and `g` (object names, in order of first appearance),
//! `usemtl` and `mtllib`. `vt`, `vn`, `s`, `l` and `p` are accepted and unused. From MTL: `Kd`
//! is the diffuse reflectance rho, `Ke` the emitted radiance L_e.
//!
//! Errors (file:line): NaN or infinite coordinates, indices out of range, faces with fewer than
//! three vertices, rho outside [0, 1), negative emission, a scene with no faces. Warnings: a
//! missing MTL file or material (the surface gets rho = 0.5 grey), zero-area faces (dropped,
//! counted in one warning), statements this reader does not use (one warning per keyword).

use super::{Material, Object, Scene};
use crate::error::{Error, Result};
use crate::ids::{MaterialId, ObjectId};
use glam::DVec3;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

/// Resolves an `mtllib` name to (display name, contents), or `None` if it cannot be read.
pub type MtlResolver<'a> = dyn Fn(&str) -> Option<(String, String)> + 'a;

/// Loads an OBJ file from disk; `mtllib` names resolve relative to its folder.
pub fn load(path: &Path) -> Result<Scene> {
    let bytes = super::read_file(path)?;
    let text = String::from_utf8_lossy(&bytes);
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let resolve = |name: &str| {
        let p = dir.join(name);
        let bytes = std::fs::read(&p).ok()?;
        Some((
            p.display().to_string(),
            String::from_utf8_lossy(&bytes).into_owned(),
        ))
    };
    parse(&text, &path.display().to_string(), &resolve)
}

/// Parses OBJ text. `file` names it in messages; `resolve` reads `mtllib` files.
pub fn parse(text: &str, file: &str, resolve: &MtlResolver) -> Result<Scene> {
    let mut scene = Scene {
        source: file.to_string(),
        ..Default::default()
    };
    let mut positions: Vec<DVec3> = Vec::new();
    let mut object_ids: HashMap<String, ObjectId> = HashMap::new();
    let mut current_object: Option<ObjectId> = None;
    // Materials known from MTL files, by name.
    let mut library: HashMap<String, Material> = HashMap::new();
    let mut material_ids: HashMap<String, MaterialId> = HashMap::new();
    let mut current_material: Option<MaterialId> = None;
    let mut missing_materials: BTreeMap<String, usize> = BTreeMap::new();
    let mut unused: BTreeMap<String, usize> = BTreeMap::new();
    let mut dropped_faces = 0usize;
    let mut first_dropped_line = 0usize;
    let mut faces_without_material = 0usize;
    let mut face: Vec<DVec3> = Vec::new();

    let mut lines = text.lines().enumerate().peekable();
    while let Some((k, raw)) = lines.next() {
        let mut line_no = k + 1;
        let mut line = strip_comment(raw).trim().to_string();
        // Backslash continuation.
        while line.ends_with('\\') {
            line.pop();
            match lines.next() {
                Some((k2, more)) => {
                    line.push(' ');
                    line.push_str(strip_comment(more).trim());
                    line_no = line_no.min(k2 + 1);
                }
                None => break,
            }
        }
        let mut tokens = line.split_whitespace();
        let Some(keyword) = tokens.next() else {
            continue;
        };
        match keyword {
            "v" => {
                let mut xyz = [0.0f64; 3];
                for (c, slot) in xyz.iter_mut().enumerate() {
                    let tok = tokens.next().ok_or_else(|| {
                        Error::parse(file, line_no, "vertex needs three coordinates")
                    })?;
                    let value: f64 = tok.parse().map_err(|_| {
                        Error::parse(
                            file,
                            line_no,
                            format!("vertex coordinate '{tok}' is not a number"),
                        )
                    })?;
                    if !value.is_finite() {
                        return Err(Error::parse(
                            file,
                            line_no,
                            format!("vertex coordinate {} is {value}", ["x", "y", "z"][c]),
                        ));
                    }
                    *slot = value;
                }
                positions.push(DVec3::from_array(xyz));
            }
            "vt" | "vn" | "s" | "l" | "p" => {}
            "o" | "g" => {
                let name = tokens.collect::<Vec<_>>().join(" ");
                let name = if name.is_empty() {
                    "default".to_string()
                } else {
                    name
                };
                let id = *object_ids.entry(name.clone()).or_insert_with(|| {
                    scene.objects.push(Object { name });
                    ObjectId((scene.objects.len() - 1) as u32)
                });
                current_object = Some(id);
            }
            "mtllib" => {
                let names: Vec<&str> = tokens.collect();
                if names.is_empty() {
                    return Err(Error::parse(file, line_no, "mtllib needs a file name"));
                }
                // File names may contain spaces: try the whole rest first, then each token.
                let whole = names.join(" ");
                let candidates: Vec<String> = if names.len() > 1 {
                    std::iter::once(whole.clone())
                        .chain(names.iter().map(|s| s.to_string()))
                        .collect()
                } else {
                    vec![whole.clone()]
                };
                let mut found_any = false;
                for name in &candidates {
                    if let Some((display, mtl)) = resolve(name) {
                        parse_mtl(&mtl, &display, &mut library, &mut scene.warnings)?;
                        found_any = true;
                        if name == &whole {
                            break;
                        }
                    }
                }
                if !found_any {
                    scene.warnings.push(format!(
                        "{file}:{line_no}: material library '{whole}' not found; its materials \
                         get rho = 0.5 grey"
                    ));
                }
            }
            "usemtl" => {
                let name = tokens.collect::<Vec<_>>().join(" ");
                let id = match material_ids.get(&name) {
                    Some(id) => *id,
                    None => {
                        let mat = match library.get(&name) {
                            Some(m) => m.clone(),
                            None => {
                                missing_materials.entry(name.clone()).or_insert(line_no);
                                Material {
                                    name: name.clone(),
                                    ..Material::default_grey()
                                }
                            }
                        };
                        scene.materials.push(mat);
                        let id = MaterialId((scene.materials.len() - 1) as u32);
                        material_ids.insert(name, id);
                        id
                    }
                };
                current_material = Some(id);
            }
            "f" => {
                face.clear();
                let n = positions.len() as i64;
                for tok in tokens {
                    let vtok = tok.split('/').next().unwrap_or("");
                    let idx: i64 = vtok.parse().map_err(|_| {
                        Error::parse(
                            file,
                            line_no,
                            format!("face vertex '{tok}' is not an index"),
                        )
                    })?;
                    let resolved = if idx > 0 { idx - 1 } else { n + idx };
                    if idx == 0 || resolved < 0 || resolved >= n {
                        return Err(Error::parse(
                            file,
                            line_no,
                            format!(
                                "vertex index {idx} out of range (the file has {n} vertices so far)"
                            ),
                        ));
                    }
                    face.push(positions[resolved as usize]);
                }
                if face.len() < 3 {
                    return Err(Error::parse(
                        file,
                        line_no,
                        format!(
                            "a face needs at least 3 vertices, this one has {}",
                            face.len()
                        ),
                    ));
                }
                let object = *current_object.get_or_insert_with(|| {
                    let name = "default".to_string();
                    *object_ids.entry(name.clone()).or_insert_with(|| {
                        scene.objects.push(Object { name });
                        ObjectId((scene.objects.len() - 1) as u32)
                    })
                });
                let material = match current_material {
                    Some(m) => m,
                    None => {
                        faces_without_material += 1;
                        let id = *material_ids.entry(String::new()).or_insert_with(|| {
                            scene.materials.push(Material::default_grey());
                            MaterialId((scene.materials.len() - 1) as u32)
                        });
                        current_material = Some(id);
                        id
                    }
                };
                if scene.add_polygon(&face, object, material, line_no) == 0 {
                    dropped_faces += 1;
                    if first_dropped_line == 0 {
                        first_dropped_line = line_no;
                    }
                }
            }
            other => {
                unused.entry(other.to_string()).or_insert(line_no);
            }
        }
    }

    for (name, line) in &missing_materials {
        scene.warnings.push(format!(
            "{file}:{line}: material '{name}' not found in any material library; it gets rho = 0.5 grey"
        ));
    }
    if faces_without_material > 0 {
        scene.warnings.push(format!(
            "{file}: {faces_without_material} face(s) have no usemtl; they get rho = 0.5 grey"
        ));
    }
    if dropped_faces > 0 {
        scene.warnings.push(format!(
            "{file}:{first_dropped_line}: dropped {dropped_faces} zero-area face(s) (first at this line)"
        ));
    }
    for (kw, line) in &unused {
        scene.warnings.push(format!(
            "{file}:{line}: ignored unsupported statement '{kw}' (first at this line)"
        ));
    }
    if scene.surfaces.is_empty() {
        return Err(Error::parse(file, 0, "the scene has no faces"));
    }
    // Keep only objects that have faces, renumbered in order of first appearance.
    prune_empty_objects(&mut scene);
    Ok(scene)
}

fn prune_empty_objects(scene: &mut Scene) {
    let mut used = vec![false; scene.objects.len()];
    for s in &scene.surfaces {
        used[s.object.index()] = true;
    }
    if used.iter().all(|u| *u) {
        return;
    }
    let mut remap = vec![0u32; used.len()];
    let mut objects = Vec::new();
    for (k, o) in scene.objects.drain(..).enumerate() {
        if used[k] {
            remap[k] = objects.len() as u32;
            objects.push(o);
        }
    }
    scene.objects = objects;
    for s in &mut scene.surfaces {
        s.object = ObjectId(remap[s.object.index()]);
    }
}

fn strip_comment(line: &str) -> &str {
    match line.find('#') {
        Some(k) => &line[..k],
        None => line,
    }
}

/// Parses an MTL file into `library`.
fn parse_mtl(
    text: &str,
    file: &str,
    library: &mut HashMap<String, Material>,
    warnings: &mut Vec<String>,
) -> Result<()> {
    let mut current: Option<String> = None;
    let mut unused: BTreeMap<String, usize> = BTreeMap::new();
    for (k, raw) in text.lines().enumerate() {
        let line_no = k + 1;
        let line = strip_comment(raw).trim();
        let mut tokens = line.split_whitespace();
        let Some(keyword) = tokens.next() else {
            continue;
        };
        match keyword {
            "newmtl" => {
                let name = tokens.collect::<Vec<_>>().join(" ");
                library.insert(
                    name.clone(),
                    Material {
                        name: name.clone(),
                        ..Material::default_grey()
                    },
                );
                current = Some(name);
            }
            "Kd" | "Ke" => {
                let Some(name) = current.as_ref() else {
                    return Err(Error::parse(
                        file,
                        line_no,
                        format!("{keyword} before any newmtl"),
                    ));
                };
                let rgb = parse_rgb(tokens, file, line_no, keyword)?;
                let mat = library.get_mut(name).expect("current material exists");
                if keyword == "Kd" {
                    if rgb.min_element() < 0.0 || rgb.max_element() >= 1.0 {
                        return Err(Error::parse(
                            file,
                            line_no,
                            format!(
                                "reflectance Kd {} {} {} of material '{name}' must be in [0, 1) \
                                 in every channel (a value >= 1 creates energy)",
                                rgb.x, rgb.y, rgb.z
                            ),
                        ));
                    }
                    mat.rho = rgb;
                } else {
                    if rgb.min_element() < 0.0 {
                        return Err(Error::parse(
                            file,
                            line_no,
                            format!(
                                "emission Ke {} {} {} of material '{name}' is negative",
                                rgb.x, rgb.y, rgb.z
                            ),
                        ));
                    }
                    mat.emission = rgb;
                }
            }
            other => {
                unused.entry(other.to_string()).or_insert(line_no);
            }
        }
    }
    if !unused.is_empty() {
        let list: Vec<String> = unused.keys().cloned().collect();
        let first = unused.values().min().copied().unwrap_or(0);
        warnings.push(format!(
            "{file}:{first}: ignored MTL statements {} (radiosity uses only Kd and Ke)",
            list.join(", ")
        ));
    }
    Ok(())
}

fn parse_rgb<'a>(
    tokens: impl Iterator<Item = &'a str>,
    file: &str,
    line: usize,
    keyword: &str,
) -> Result<DVec3> {
    let values: Vec<&str> = tokens.collect();
    if values.first() == Some(&"spectral") || values.first() == Some(&"xyz") {
        return Err(Error::parse(
            file,
            line,
            format!("{keyword} {} is not supported; give r g b", values[0]),
        ));
    }
    let mut rgb = [0.0f64; 3];
    match values.len() {
        1 | 3 => {
            for (c, tok) in values.iter().enumerate() {
                let v: f64 = tok.parse().map_err(|_| {
                    Error::parse(
                        file,
                        line,
                        format!("{keyword} value '{tok}' is not a number"),
                    )
                })?;
                if !v.is_finite() {
                    return Err(Error::parse(file, line, format!("{keyword} value is {v}")));
                }
                rgb[c] = v;
            }
            if values.len() == 1 {
                rgb = [rgb[0]; 3];
            }
        }
        n => {
            return Err(Error::parse(
                file,
                line,
                format!("{keyword} needs 1 or 3 numbers, got {n}"),
            ))
        }
    }
    Ok(DVec3::from_array(rgb))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn no_mtl(_: &str) -> Option<(String, String)> {
        None
    }

    fn parse_err(text: &str) -> String {
        parse(text, "t.obj", &no_mtl).unwrap_err().to_string()
    }

    #[test]
    fn reads_polygons_negative_indices_and_slash_forms() {
        let text = "o a\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1/1/1 2//2 3/3 4\n\
                    g b\nv 0 0 1\nv 1 0 1\nv 0 1 1\nf -3 -2 -1\n";
        let s = parse(text, "t.obj", &no_mtl).unwrap();
        assert_eq!(s.objects.len(), 2);
        assert_eq!(s.surfaces.len(), 2);
        assert_eq!(s.surfaces[0].vertices.len(), 4);
        assert_eq!(s.surfaces[1].line, 11);
        assert!((s.total_area() - 1.5).abs() < 1e-12);
        // No usemtl: grey, with a warning.
        assert_eq!(s.materials[0].rho, DVec3::splat(0.5));
        assert!(s.warnings.iter().any(|w| w.contains("no usemtl")));
    }

    #[test]
    fn materials_from_library() {
        let obj = "mtllib m.mtl\nusemtl lamp\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n\
                   usemtl nothere\nf 1 2 3\n";
        let mtl = "newmtl lamp\nKd 0.1 0.2 0.3\nKe 5 6 7\nNs 10\n";
        let s = parse(obj, "t.obj", &|n| {
            (n == "m.mtl").then(|| ("m.mtl".into(), mtl.into()))
        })
        .unwrap();
        assert_eq!(s.materials[0].rho, DVec3::new(0.1, 0.2, 0.3));
        assert_eq!(s.materials[0].emission, DVec3::new(5.0, 6.0, 7.0));
        assert_eq!(s.materials[1].rho, DVec3::splat(0.5));
        assert!(s
            .warnings
            .iter()
            .any(|w| w.contains("'nothere'") && w.contains("t.obj:7")));
        assert!(s
            .warnings
            .iter()
            .any(|w| w.contains("m.mtl:4") && w.contains("Ns")));
    }

    #[test]
    fn missing_library_is_a_warning_naming_the_file() {
        let s = parse(
            "mtllib gone.mtl\nusemtl x\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
            "t.obj",
            &no_mtl,
        )
        .unwrap();
        assert!(s
            .warnings
            .iter()
            .any(|w| w.contains("t.obj:1") && w.contains("gone.mtl")));
    }

    #[test]
    fn errors_name_file_and_line() {
        assert!(parse_err("v 0 0 0\nv 1 nan 0\n").starts_with("t.obj:2:"));
        assert!(parse_err("v 0 0 0\nv 1 inf 0\n").contains("t.obj:2:"));
        assert!(parse_err("v 0 0 0\nv 1 0\n").contains("t.obj:2:"));
        assert!(parse_err("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n")
            .starts_with("t.obj:4: vertex index 4 out of range"));
        assert!(parse_err("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -4\n").contains("t.obj:4:"));
        assert!(parse_err("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 0\n").contains("t.obj:4:"));
        assert!(parse_err("v 0 0 0\nv 1 0 0\nf 1 2\n").contains("t.obj:3: a face needs at least 3"));
        assert!(parse_err("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n").contains("t.obj:4:"));
        assert!(parse_err("v 0 0 0\n").contains("no faces"));
        assert!(parse_err("").contains("no faces"));
    }

    #[test]
    fn bad_materials_are_errors_naming_the_mtl_line() {
        let obj = "mtllib m.mtl\nusemtl a\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
        for (mtl, want) in [
            ("newmtl a\nKd 1.0 0.5 0.5\n", "m.mtl:2:"),
            ("newmtl a\n\nKd -0.1 0.5 0.5\n", "m.mtl:3:"),
            ("newmtl a\nKe 1 -1 0\n", "m.mtl:2:"),
            ("Kd 0.5 0.5 0.5\n", "m.mtl:1:"),
            ("newmtl a\nKd 0.5 0.5\n", "m.mtl:2:"),
        ] {
            let err = parse(obj, "t.obj", &|n| {
                (n == "m.mtl").then(|| ("m.mtl".into(), mtl.into()))
            })
            .unwrap_err()
            .to_string();
            assert!(err.starts_with(want), "{mtl:?}: {err}");
        }
    }

    #[test]
    fn zero_area_faces_are_dropped_and_counted_once() {
        let text = "v 0 0 0\nv 1 0 0\nv 2 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 3\nf 1 2 4\n";
        let s = parse(text, "t.obj", &no_mtl).unwrap();
        assert_eq!(s.surfaces.len(), 1);
        let w: Vec<_> = s
            .warnings
            .iter()
            .filter(|w| w.contains("zero-area"))
            .collect();
        assert_eq!(w.len(), 1);
        assert!(w[0].contains("dropped 2") && w[0].contains("t.obj:5"));
    }

    #[test]
    fn non_planar_quad_splits_the_same_way() {
        let text = "v 0 0 0\nv 1 0 0\nv 1 1 0.2\nv 0 1 0\nf 1 2 3 4\n";
        let a = parse(text, "t.obj", &no_mtl).unwrap();
        let b = parse(text, "t.obj", &no_mtl).unwrap();
        assert_eq!(a.surfaces.len(), 2);
        assert_eq!(a.surfaces, b.surfaces);
        assert_eq!(a.surfaces[0].vertices[2], DVec3::new(1.0, 1.0, 0.2));
    }

    #[test]
    fn unknown_statements_are_reported() {
        let s = parse(
            "v 0 0 0\nv 1 0 0\nv 0 1 0\ncstype bezier\nf 1 2 3\n",
            "t.obj",
            &no_mtl,
        )
        .unwrap();
        assert!(s
            .warnings
            .iter()
            .any(|w| w.contains("t.obj:4") && w.contains("cstype")));
    }

    #[test]
    fn garbage_never_panics() {
        for text in [
            "f",
            "f 1",
            "v",
            "v 1 2",
            "usemtl",
            "o",
            "mtllib",
            "\u{0}\u{1}",
            "f //1 2 3",
            "v 1e400 0 0\nf 1 1 1",
        ] {
            let _ = parse(text, "t.obj", &no_mtl);
        }
    }
}
