//! glTF 2.0 reader (`.gltf` with `.bin` files or data URIs, and binary `.glb`), with the `gltf`
//! crate (which parses and validates the JSON and GLB containers and decodes buffers and
//! images); this file maps the document onto the scene model.
//!
//! What is read:
//! - The default scene (else the first): its node tree, each node's matrix or TRS transform
//!   applied to its children. glTF units are metres, so the scene is in metres. A node whose
//!   world transform mirrors (negative determinant) has its winding reversed, as the glTF spec
//!   says, so fronts stay fronts.
//! - Triangle primitives: `TRIANGLES`, `TRIANGLE_STRIP` and `TRIANGLE_FAN` (strips and fans
//!   converted with the spec's vertex order); `POINTS` and `LINES*` are skipped with one warning
//!   per mode. Indexed or not. Every node with a mesh is one object, named after the node, else
//!   its mesh, else `node<N>`.
//! - Materials: `rho = baseColorFactor.rgb x mean(baseColorTexture)` (the mean of the whole
//!   texture, decoded from sRGB to linear, per material; not per element), clamped to at most
//!   [`MAX_RHO`] per channel with a warning (glTF's default white, 1.0, would never converge);
//!   `L_e = emissiveFactor x KHR_materials_emissive_strength x mean(emissiveTexture)`.
//!   `metallicFactor`, transmission and alpha are ignored (diffuse only): one warning per
//!   material that sets them. `doubleSided` makes the material's surfaces two-sided
//!   ([`Scene::add_back_sides`]: each side has its own elements). Primitives without a material
//!   get the spec's default material (white, clamped).
//! - The first camera met in the node tree (perspective) becomes the scene camera: it looks
//!   down its node's -Z with +Y up; the horizontal field of view is
//!   `2 atan(aspectRatio tan(yfov / 2))` (aspect 1 with a warning when the file gives none).
//!   Orthographic cameras are skipped with a warning.
//! - `KHR_lights_punctual`: each point light becomes a small emitting cube (an object named
//!   `light:<node>`, black, side [`LIGHT_SIZE`] of the scene's diagonal) whose power equals the
//!   light's, `4 pi I` for intensity `I x color` taken as radiant intensity in the scene's
//!   radiance units (no lumen conversion: the values stay relative, like `Ke`); a spot light
//!   becomes a small square facing its direction carrying the power of its outer cone,
//!   `2 pi I (1 - cos outer)`, spread as a cosine lobe (the cone's edge is not reproduced: a
//!   warning says so). Directional lights have no place in a finite radiosity scene and are
//!   skipped with a warning.
//!
//! Errors name the file and, for JSON syntax, the line; structural problems name the glTF
//! object (`meshes[2].primitives[0]`, `nodes[5]`): bad JSON or GLB containers, validation
//! failures, buffers that cannot be read, accessors outside their buffers, indices out of
//! range, non-finite positions, node cycles. Limits: no skins, morph targets or animation
//! (the rest pose is used); textures are averaged, not mapped; `KHR_texture_transform` and
//! other extensions are ignored with a warning (`extensionsRequired` ones too).

use super::{Camera, Material, Object, Scene};
use crate::error::{Error, Result};
use crate::ids::{MaterialId, ObjectId};
use glam::{DMat4, DVec3, DVec4};
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

/// Largest reflectance per channel a glTF base colour gives (brighter ones are clamped).
pub const MAX_RHO: f64 = 0.99;

/// Side of the cube (or square) standing in for a punctual light, relative to the diagonal of
/// the scene's bounds.
pub const LIGHT_SIZE: f64 = 0.01;

/// Extensions this reader uses; any other in `extensionsUsed` is reported.
const KNOWN_EXTENSIONS: [&str; 3] = [
    "KHR_materials_emissive_strength",
    "KHR_lights_punctual",
    "KHR_materials_unlit",
];

/// Loads a `.gltf` or `.glb` file; external buffers and images resolve relative to its folder.
pub fn load(path: &Path) -> Result<Scene> {
    let bytes = super::read_file(path)?;
    let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
    parse(&bytes, &path.display().to_string(), Some(&base))
}

/// Parses glTF JSON or GLB bytes. `file` names it in messages; `base` is the folder external
/// URIs resolve against (`None`: only embedded data and data URIs may be used).
///
/// The `gltf` crate (1.4.1) panics on some malformed files (found by our fuzzer: a GLB length
/// below its header's, index accessors of float type, unchecked accessor indices and counts).
/// The cases found are checked here first, with messages; anything else it panics on is
/// caught and returned as an error naming the file.
pub fn parse(bytes: &[u8], file: &str, base: Option<&Path>) -> Result<Scene> {
    check_glb_header(bytes, file)?;
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        parse_checked(bytes, file, base)
    })) {
        Ok(r) => r,
        Err(payload) => {
            let msg = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown".into());
            Err(Error::parse(
                file,
                0,
                format!("glTF: malformed file (the glTF library failed: {msg})"),
            ))
        }
    }
}

/// A GLB container's header and first chunk header, checked before the `gltf` crate reads
/// them (it subtracts the header size from the stated length unchecked).
fn check_glb_header(bytes: &[u8], file: &str) -> Result<()> {
    if !bytes.starts_with(b"glTF") {
        return Ok(());
    }
    let word = |k: usize| {
        bytes
            .get(k..k + 4)
            .map(|w| u32::from_le_bytes([w[0], w[1], w[2], w[3]]) as usize)
    };
    let bad = |what: String| Err(Error::parse(file, 0, format!("GLB: {what}")));
    let (Some(length), Some(chunk)) = (word(8), word(12)) else {
        return bad(format!(
            "{} bytes is shorter than the 20-byte header",
            bytes.len()
        ));
    };
    if length < 20 || length > bytes.len() {
        return bad(format!(
            "the header's length {length} is not between 20 and the file's {} bytes",
            bytes.len()
        ));
    }
    if chunk > length - 20 {
        return bad(format!(
            "the first chunk's length {chunk} runs past the stated length {length}"
        ));
    }
    Ok(())
}

fn parse_checked(bytes: &[u8], file: &str, base: Option<&Path>) -> Result<Scene> {
    let err = |e: gltf::Error| match e {
        gltf::Error::Deserialize(j) => Error::parse(file, j.line(), format!("glTF JSON: {j}")),
        other => Error::parse(file, 0, format!("glTF: {other}")),
    };
    // Parsed without the crate's validation, which indexes a primitive's POSITION accessor
    // before checking it exists (gltf-json 1.4.1, `primitive_validate_hook`: a panic on a
    // bad index, found by our fuzzer); that index is checked here first, then the crate
    // validates the rest.
    let gltf::Gltf { document, blob } =
        gltf::Gltf::from_slice_without_validation(bytes).map_err(err)?;
    let json = document.into_json();
    for (a, acc) in json.accessors.iter().enumerate() {
        if acc.count.0 == 0 {
            return Err(Error::parse(
                file,
                0,
                format!("glTF: accessors[{a}] has count 0 (at least 1 is required)"),
            ));
        }
    }
    for (m, mesh) in json.meshes.iter().enumerate() {
        for (p, prim) in mesh.primitives.iter().enumerate() {
            if let Some(ix) = &prim.indices {
                use gltf::json::accessor::ComponentType as C;
                use gltf::json::validation::Checked;
                let ok = json.accessors.get(ix.value()).is_some_and(|acc| {
                    matches!(
                        acc.component_type,
                        Checked::Valid(gltf::json::accessor::GenericComponentType(
                            C::U8 | C::U16 | C::U32
                        ))
                    )
                });
                if !ok {
                    return Err(Error::parse(
                        file,
                        0,
                        format!(
                            "glTF: meshes[{m}].primitives[{p}].indices must be an accessor of \
                             unsigned integers"
                        ),
                    ));
                }
            }
            for (semantic, index) in &prim.attributes {
                if index.value() >= json.accessors.len() {
                    return Err(Error::parse(
                        file,
                        0,
                        format!(
                            "glTF: meshes[{m}].primitives[{p}].attributes[{semantic:?}] is \
                             accessor {}, but there are {} accessors",
                            index.value(),
                            json.accessors.len()
                        ),
                    ));
                }
            }
        }
    }
    let document = gltf::Document::from_json(json).map_err(err)?;
    let buffers = gltf::import_buffers(&document, base, blob).map_err(err)?;
    let mut reader = Reader {
        file,
        doc: &document,
        buffers: &buffers,
        base,
        images: None,
        scene: Scene {
            source: file.to_string(),
            ..Default::default()
        },
        materials: HashMap::new(),
        skipped_modes: BTreeMap::new(),
        lights: Vec::new(),
        two_sided: Vec::new(),
    };
    for ext in document.extensions_used() {
        if !KNOWN_EXTENSIONS.contains(&ext) {
            reader.scene.warnings.push(format!(
                "{file}: extension {ext} is not supported and ignored"
            ));
        }
    }
    let root = document
        .default_scene()
        .or_else(|| document.scenes().next())
        .ok_or_else(|| Error::parse(file, 0, "the glTF file has no scene"))?;
    // Depth-first over the node tree, each node once (a node met twice is a cycle or a node
    // with two parents, both invalid glTF).
    let mut seen = vec![false; document.nodes().len()];
    let mut stack: Vec<(gltf::Node, DMat4)> = root
        .nodes()
        .map(|n| (n, DMat4::IDENTITY))
        .collect::<Vec<_>>();
    stack.reverse();
    while let Some((node, parent)) = stack.pop() {
        let k = node.index();
        if std::mem::replace(&mut seen[k], true) {
            return Err(Error::parse(
                file,
                0,
                format!("nodes[{k}] is reached twice (a cycle, or two parents)"),
            ));
        }
        let local = DMat4::from_cols_array_2d(&node.transform().matrix().map(|c| c.map(f64::from)));
        let world = parent * local;
        if !world.is_finite() {
            return Err(Error::parse(
                file,
                0,
                format!("nodes[{k}]: transform is not finite"),
            ));
        }
        if let Some(mesh) = node.mesh() {
            reader.mesh(&node, &mesh, &world)?;
        }
        if let Some(camera) = node.camera() {
            reader.camera(&camera, &world, k);
        }
        if let Some(light) = node.light() {
            reader
                .lights
                .push((light.index(), world, node.name().map(str::to_string), k));
        }
        let children: Vec<_> = node.children().collect();
        for c in children.into_iter().rev() {
            stack.push((c, world));
        }
    }
    reader.add_lights()?;
    reader.finish()
}

struct Reader<'a> {
    file: &'a str,
    doc: &'a gltf::Document,
    buffers: &'a [gltf::buffer::Data],
    base: Option<&'a Path>,
    /// Decoded images, loaded on first use (a texture mean).
    images: Option<Vec<Option<gltf::image::Data>>>,
    scene: Scene,
    /// glTF material index (`None`: the default material) -> ours.
    materials: HashMap<Option<usize>, MaterialId>,
    /// Skipped primitive modes: name -> count.
    skipped_modes: BTreeMap<&'static str, usize>,
    /// Punctual lights met: (light index, world transform, node name, node index).
    lights: Vec<(usize, DMat4, Option<String>, usize)>,
    /// Surface ranges to make two-sided once all are read.
    two_sided: Vec<std::ops::Range<usize>>,
}

impl Reader<'_> {
    fn mesh(&mut self, node: &gltf::Node, mesh: &gltf::Mesh, world: &DMat4) -> Result<()> {
        let name = node
            .name()
            .or(mesh.name())
            .map(str::to_string)
            .unwrap_or_else(|| format!("node{}", node.index()));
        self.scene.objects.push(Object { name });
        let object = ObjectId((self.scene.objects.len() - 1) as u32);
        let flip = world.determinant() < 0.0;
        for prim in mesh.primitives() {
            let at = format!("meshes[{}].primitives[{}]", mesh.index(), prim.index());
            use gltf::mesh::Mode;
            let mode = prim.mode();
            let kind = match mode {
                Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan => mode,
                Mode::Points | Mode::Lines | Mode::LineLoop | Mode::LineStrip => {
                    let n = match mode {
                        Mode::Points => "POINTS",
                        Mode::Lines => "LINES",
                        Mode::LineLoop => "LINE_LOOP",
                        _ => "LINE_STRIP",
                    };
                    *self.skipped_modes.entry(n).or_insert(0) += 1;
                    continue;
                }
            };
            let positions = self.positions(&prim, &at, world)?;
            let indices = self.indices(&prim, &at, positions.len())?;
            let material = self.material(&prim.material())?;
            let two_sided = prim.material().double_sided();
            let start = self.scene.surfaces.len();
            let tri = |a: u32, b: u32, c: u32, scene: &mut Scene| {
                let (a, b, c) = (a as usize, b as usize, c as usize);
                let v = if flip {
                    [positions[a], positions[c], positions[b]]
                } else {
                    [positions[a], positions[b], positions[c]]
                };
                scene.add_polygon(&v, object, material, 0);
            };
            let n = indices.len();
            match kind {
                Mode::Triangles => {
                    for t in indices.chunks_exact(3) {
                        tri(t[0], t[1], t[2], &mut self.scene);
                    }
                }
                Mode::TriangleStrip => {
                    // p_i = {v_i, v_{i + (1 + i % 2)}, v_{i + (2 - i % 2)}}.
                    for i in 0..n.saturating_sub(2) {
                        let (b, c) = if i % 2 == 0 {
                            (i + 1, i + 2)
                        } else {
                            (i + 2, i + 1)
                        };
                        tri(indices[i], indices[b], indices[c], &mut self.scene);
                    }
                }
                _ => {
                    // Fan: p_i = {v_{i + 1}, v_{i + 2}, v_0}.
                    for i in 0..n.saturating_sub(2) {
                        tri(indices[i + 1], indices[i + 2], indices[0], &mut self.scene);
                    }
                }
            }
            if two_sided {
                self.two_sided.push(start..self.scene.surfaces.len());
            }
        }
        Ok(())
    }

    /// World-space positions of a primitive.
    fn positions(&self, prim: &gltf::Primitive, at: &str, world: &DMat4) -> Result<Vec<DVec3>> {
        let acc = prim
            .get(&gltf::Semantic::Positions)
            .ok_or_else(|| Error::parse(self.file, 0, format!("{at}: no POSITION attribute")))?;
        self.check_accessor(&acc, at)?;
        let reader = prim.reader(|b| self.buffers.get(b.index()).map(|d| &d[..]));
        let it = reader
            .read_positions()
            .ok_or_else(|| Error::parse(self.file, 0, format!("{at}: POSITION cannot be read")))?;
        let mut out = Vec::with_capacity(acc.count());
        for (k, p) in it.enumerate() {
            let q = world.transform_point3(DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64));
            if !q.is_finite() {
                return Err(Error::parse(
                    self.file,
                    0,
                    format!("{at}: POSITION {k} is not finite"),
                ));
            }
            out.push(q);
        }
        Ok(out)
    }

    /// The primitive's vertex indices (0, 1, 2, ... when it has none), checked against the
    /// vertex count.
    fn indices(&self, prim: &gltf::Primitive, at: &str, count: usize) -> Result<Vec<u32>> {
        let Some(acc) = prim.indices() else {
            return Ok((0..count as u32).collect());
        };
        self.check_accessor(&acc, at)?;
        let reader = prim.reader(|b| self.buffers.get(b.index()).map(|d| &d[..]));
        let idx: Vec<u32> = reader
            .read_indices()
            .ok_or_else(|| Error::parse(self.file, 0, format!("{at}: indices cannot be read")))?
            .into_u32()
            .collect();
        if let Some((k, &i)) = idx.iter().enumerate().find(|&(_, &i)| i as usize >= count) {
            return Err(Error::parse(
                self.file,
                0,
                format!("{at}: index {k} is {i}, but the primitive has {count} vertices"),
            ));
        }
        Ok(idx)
    }

    /// Refuses an accessor whose elements lie outside its buffer view or buffer (the `gltf`
    /// crate's readers would panic on those), or a sparse one (not supported).
    fn check_accessor(&self, acc: &gltf::Accessor, at: &str) -> Result<()> {
        let bad = |msg: String| {
            Error::parse(
                self.file,
                0,
                format!("{at}: accessors[{}] {msg}", acc.index()),
            )
        };
        if acc.sparse().is_some() {
            return Err(bad("is sparse (not supported)".into()));
        }
        let Some(view) = acc.view() else {
            return Err(bad("has no buffer view".into()));
        };
        let data = self
            .buffers
            .get(view.buffer().index())
            .ok_or_else(|| bad("refers to a missing buffer".into()))?;
        let size = acc.size();
        let stride = view.stride().unwrap_or(size).max(size);
        let count = acc.count();
        let need = if count == 0 {
            0
        } else {
            (count - 1)
                .checked_mul(stride)
                .and_then(|x| x.checked_add(size))
                .and_then(|x| x.checked_add(acc.offset()))
                .ok_or_else(|| bad("is too large".into()))?
        };
        let view_end = view.offset().checked_add(view.length());
        if need > view.length() || view_end.is_none_or(|e| e > data.len()) {
            return Err(bad(format!(
                "needs {need} bytes of buffer view {} ({} bytes at offset {} of a {}-byte buffer)",
                view.index(),
                view.length(),
                view.offset(),
                data.len()
            )));
        }
        Ok(())
    }

    fn material(&mut self, m: &gltf::Material) -> Result<MaterialId> {
        if let Some(&id) = self.materials.get(&m.index()) {
            return Ok(id);
        }
        let name = match (m.index(), m.name()) {
            (_, Some(n)) => n.to_string(),
            (Some(i), None) => format!("material{i}"),
            (None, None) => "default".to_string(),
        };
        let at = match m.index() {
            Some(i) => format!("materials[{i}] ({name})"),
            None => "the default material".to_string(),
        };
        let pbr = m.pbr_metallic_roughness();
        let f = pbr.base_color_factor();
        let mut rho = DVec3::new(f[0] as f64, f[1] as f64, f[2] as f64);
        if let Some(t) = pbr.base_color_texture() {
            rho *= self.texture_mean(t.texture().source().index(), &at);
        }
        let e = m.emissive_factor();
        let mut emission = DVec3::new(e[0] as f64, e[1] as f64, e[2] as f64)
            * m.emissive_strength().unwrap_or(1.0) as f64;
        if let Some(t) = m.emissive_texture() {
            emission *= self.texture_mean(t.texture().source().index(), &at);
        }
        if !(rho.is_finite() && emission.is_finite())
            || rho.min_element() < 0.0
            || emission.min_element() < 0.0
        {
            return Err(Error::parse(
                self.file,
                0,
                format!("{at}: base colour {rho} or emission {emission} is negative or not finite"),
            ));
        }
        if rho.max_element() > MAX_RHO {
            self.scene.warnings.push(format!(
                "{}: {at}: base colour {rho} clamped to {MAX_RHO} (a reflectance of 1 never converges)",
                self.file
            ));
            rho = rho.min(DVec3::splat(MAX_RHO));
        }
        if m.index().is_some() && pbr.metallic_factor() > 0.0 {
            self.scene.warnings.push(format!(
                "{}: {at}: metallicFactor {} ignored (treated as diffuse)",
                self.file,
                pbr.metallic_factor()
            ));
        }
        if m.alpha_mode() != gltf::material::AlphaMode::Opaque {
            self.scene.warnings.push(format!(
                "{}: {at}: alpha mode ignored (treated as opaque)",
                self.file
            ));
        }
        self.scene.materials.push(Material {
            name,
            rho,
            emission,
        });
        let id = MaterialId((self.scene.materials.len() - 1) as u32);
        self.materials.insert(m.index(), id);
        Ok(id)
    }

    /// The mean linear RGB of image `index` (sRGB decoded), or 1 with a warning if it cannot
    /// be read.
    fn texture_mean(&mut self, index: usize, at: &str) -> DVec3 {
        if self.images.is_none() {
            let images = self
                .doc
                .images()
                .map(|img| {
                    // The crate slices buffer views without checking them.
                    if let gltf::image::Source::View { view, .. } = img.source() {
                        let len = self
                            .buffers
                            .get(view.buffer().index())
                            .map_or(0, |d| d.len());
                        if view
                            .offset()
                            .checked_add(view.length())
                            .is_none_or(|e| e > len)
                        {
                            return None;
                        }
                    }
                    gltf::image::Data::from_source(img.source(), self.base, self.buffers).ok()
                })
                .collect();
            self.images = Some(images);
        }
        let mean = self
            .images
            .as_ref()
            .and_then(|v| v.get(index))
            .and_then(|d| d.as_ref())
            .and_then(image_mean);
        match mean {
            Some(m) => m,
            None => {
                self.scene.warnings.push(format!(
                    "{}: {at}: texture image {index} cannot be decoded; its factor is used alone",
                    self.file
                ));
                DVec3::ONE
            }
        }
    }

    fn camera(&mut self, camera: &gltf::Camera, world: &DMat4, node: usize) {
        if self.scene.camera.is_some() {
            return;
        }
        match camera.projection() {
            gltf::camera::Projection::Perspective(p) => {
                let aspect = match p.aspect_ratio() {
                    Some(a) if a > 0.0 && a.is_finite() => a as f64,
                    _ => {
                        self.scene.warnings.push(format!(
                            "{}: nodes[{node}]: camera without aspect ratio; 1 assumed",
                            self.file
                        ));
                        1.0
                    }
                };
                let yfov = p.yfov() as f64;
                let fov = 2.0 * (aspect * (yfov / 2.0).tan()).atan();
                let origin = world.transform_point3(DVec3::ZERO);
                let fwd = world.transform_vector3(-DVec3::Z);
                let up = world.transform_vector3(DVec3::Y);
                if fov.is_finite()
                    && fov > 0.0
                    && fwd.length() > 0.0
                    && up.cross(fwd).length() > 0.0
                {
                    self.scene.camera = Some(Camera {
                        origin,
                        target: origin + fwd.normalize(),
                        up: up.normalize(),
                        fov_deg: fov.to_degrees(),
                    });
                } else {
                    self.scene.warnings.push(format!(
                        "{}: nodes[{node}]: degenerate camera skipped",
                        self.file
                    ));
                }
            }
            gltf::camera::Projection::Orthographic(_) => self.scene.warnings.push(format!(
                "{}: nodes[{node}]: orthographic camera skipped (pinhole cameras only)",
                self.file
            )),
        }
    }

    /// Punctual lights as small emitters (see the module header).
    fn add_lights(&mut self) -> Result<()> {
        if self.lights.is_empty() {
            return Ok(());
        }
        let size = match self.scene.bounds() {
            Some(b) => LIGHT_SIZE * (b.max - b.min).length(),
            None => LIGHT_SIZE,
        }
        .max(1e-6);
        let Some(lights) = self.doc.lights() else {
            return Ok(());
        };
        let lights: Vec<_> = lights.collect();
        let mut spot_warned = false;
        for (index, world, name, node) in std::mem::take(&mut self.lights) {
            let Some(light) = lights.get(index) else {
                continue;
            };
            let c = light.color();
            let intensity =
                DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64) * light.intensity() as f64;
            if !intensity.is_finite() || intensity.min_element() < 0.0 {
                return Err(Error::parse(
                    self.file,
                    0,
                    format!("nodes[{node}]: light intensity {intensity} is negative or not finite"),
                ));
            }
            let name = format!("light:{}", name.unwrap_or_else(|| format!("node{node}")));
            let centre = world.transform_point3(DVec3::ZERO);
            use gltf::khr_lights_punctual::Kind;
            let kind = match light.kind() {
                Kind::Directional => {
                    self.scene.warnings.push(format!(
                        "{}: nodes[{node}]: directional light skipped (no place in a finite scene)",
                        self.file
                    ));
                    continue;
                }
                k => k,
            };
            let (faces, power) = match kind {
                Kind::Spot {
                    outer_cone_angle, ..
                } => {
                    if !spot_warned {
                        self.scene.warnings.push(format!(
                            "{}: spot lights become small squares with a cosine lobe: their \
                             cone edge is not reproduced",
                            self.file
                        ));
                        spot_warned = true;
                    }
                    let dir = world.transform_vector3(-DVec3::Z).normalize_or(-DVec3::Z);
                    let cos = (outer_cone_angle as f64)
                        .clamp(0.0, std::f64::consts::FRAC_PI_2)
                        .cos();
                    (
                        vec![square(centre, dir, size)],
                        2.0 * std::f64::consts::PI * (1.0 - cos) * intensity,
                    )
                }
                _ => (cube(centre, size), 4.0 * std::f64::consts::PI * intensity),
            };
            let area: f64 = faces.iter().map(|f| crate::geometry::area(f)).sum();
            // Power = pi L_e area.
            let emission = power / (std::f64::consts::PI * area);
            self.scene.objects.push(Object { name: name.clone() });
            let object = ObjectId((self.scene.objects.len() - 1) as u32);
            self.scene.materials.push(Material {
                name,
                rho: DVec3::ZERO,
                emission,
            });
            let material = MaterialId((self.scene.materials.len() - 1) as u32);
            for f in faces {
                self.scene.add_polygon(&f, object, material, 0);
            }
        }
        Ok(())
    }

    fn finish(mut self) -> Result<Scene> {
        for (mode, n) in &self.skipped_modes {
            self.scene.warnings.push(format!(
                "{}: {n} {mode} primitive(s) skipped (only triangles are surfaces)",
                self.file
            ));
        }
        for r in std::mem::take(&mut self.two_sided) {
            self.scene.add_back_sides(r);
        }
        if self.scene.surfaces.is_empty() {
            return Err(Error::parse(
                self.file,
                0,
                "the glTF scene has no triangles",
            ));
        }
        Ok(self.scene)
    }
}

/// Mean linear RGB of an image (8- or 16-bit channels, sRGB encoded as glTF colour textures
/// are); `None` for formats without three colour channels.
fn image_mean(img: &gltf::image::Data) -> Option<DVec3> {
    use gltf::image::Format;
    let (channels, wide) = match img.format {
        Format::R8G8B8 => (3, false),
        Format::R8G8B8A8 => (4, false),
        Format::R16G16B16 => (3, true),
        Format::R16G16B16A16 => (4, true),
        _ => return None,
    };
    let texel = channels * if wide { 2 } else { 1 };
    let n = img.pixels.len() / texel;
    if n == 0 {
        return None;
    }
    let lut: Vec<f64> = (0..256).map(|v| srgb_to_linear(v as f64 / 255.0)).collect();
    let mut sum = DVec4::ZERO;
    for px in img.pixels.chunks_exact(texel) {
        let c = |k: usize| {
            if wide {
                srgb_to_linear(u16::from_le_bytes([px[2 * k], px[2 * k + 1]]) as f64 / 65535.0)
            } else {
                lut[px[k] as usize]
            }
        };
        sum += DVec4::new(c(0), c(1), c(2), 0.0);
    }
    Some(sum.truncate() / n as f64)
}

/// The sRGB transfer function, inverted.
fn srgb_to_linear(c: f64) -> f64 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// An axis-aligned cube of side `s` centred on `c`, faces outwards (counter-clockwise seen from
/// outside).
fn cube(c: DVec3, s: f64) -> Vec<Vec<DVec3>> {
    let h = s / 2.0;
    let p = |x: f64, y: f64, z: f64| c + h * DVec3::new(x, y, z);
    vec![
        vec![
            p(1., -1., -1.),
            p(1., 1., -1.),
            p(1., 1., 1.),
            p(1., -1., 1.),
        ],
        vec![
            p(-1., -1., -1.),
            p(-1., -1., 1.),
            p(-1., 1., 1.),
            p(-1., 1., -1.),
        ],
        vec![
            p(-1., 1., -1.),
            p(-1., 1., 1.),
            p(1., 1., 1.),
            p(1., 1., -1.),
        ],
        vec![
            p(-1., -1., -1.),
            p(1., -1., -1.),
            p(1., -1., 1.),
            p(-1., -1., 1.),
        ],
        vec![
            p(-1., -1., 1.),
            p(1., -1., 1.),
            p(1., 1., 1.),
            p(-1., 1., 1.),
        ],
        vec![
            p(-1., -1., -1.),
            p(-1., 1., -1.),
            p(1., 1., -1.),
            p(1., -1., -1.),
        ],
    ]
}

/// A square of side `s` centred on `c` facing `n` (unit).
fn square(c: DVec3, n: DVec3, s: f64) -> Vec<DVec3> {
    let (u, v) = crate::geometry::tangent_frame(n);
    let h = s / 2.0;
    // (u, v, n) is right-handed, so u -> v runs counter-clockwise seen from the front.
    vec![
        c - h * u - h * v,
        c + h * u - h * v,
        c + h * u + h * v,
        c - h * u + h * v,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::gltf::{GltfBuilder, Prim};
    use serde_json::json;

    /// A unit square in z = 0 facing +z as two triangles (indexed).
    fn square_prim(material: Option<usize>) -> Prim {
        Prim {
            positions: vec![[0., 0., 0.], [1., 0., 0.], [1., 1., 0.], [0., 1., 0.]],
            indices: Some(vec![0, 1, 2, 0, 2, 3]),
            mode: 4,
            material,
        }
    }

    fn load(b: &GltfBuilder) -> Scene {
        parse(&b.glb(), "test.glb", None).unwrap()
    }

    fn object_area(s: &Scene, name: &str) -> f64 {
        let o = s.objects.iter().position(|o| o.name == name).unwrap();
        s.surfaces
            .iter()
            .filter(|x| x.object.index() == o)
            .map(|x| x.area())
            .sum()
    }

    #[test]
    fn node_transforms_compose_and_names_come_from_nodes_then_meshes() {
        let mut b = GltfBuilder::new();
        let named = b.mesh(Some("plate"), &[square_prim(None)]);
        let unnamed = b.mesh(None, &[square_prim(None)]);
        // child: scale 2 in x, then translate (0, 0, 3); parent: rotate 90 degrees about z,
        // then translate (10, 0, 0). World = parent * child.
        let c1 = b
            .node(json!({"mesh": named, "scale": [2.0, 1.0, 1.0], "translation": [0.0, 0.0, 3.0]}));
        let c2 = b.node(json!({"name": "second", "mesh": unnamed}));
        let c3 = b.node(json!({"mesh": unnamed}));
        let h = std::f32::consts::FRAC_1_SQRT_2;
        let p = b.node(json!({"name": "parent", "children": [c1, c2, c3],
            "rotation": [0.0, 0.0, h, h], "translation": [10.0, 0.0, 0.0]}));
        b.scene(&[p]);
        let s = load(&b);
        let names: Vec<&str> = s.objects.iter().map(|o| o.name.as_str()).collect();
        assert_eq!(names, ["plate", "second", "node2"]);
        assert!((object_area(&s, "plate") - 2.0).abs() < 1e-6);
        // Local (1, 0, 0) -> scaled (2, 0, 3) -> rotated (0, 2, 3) -> (10, 2, 3); local
        // (1, 1, 0) -> (2, 1, 3) -> (-1, 2, 3) -> (9, 2, 3).
        let first = &s.surfaces[0];
        let want = [
            DVec3::new(10., 0., 3.),
            DVec3::new(10., 2., 3.),
            DVec3::new(9., 2., 3.),
        ];
        for (v, w) in first.vertices.iter().zip(want) {
            assert!(v.distance(w) < 1e-6, "{v} vs {w}");
        }
        assert!((first.normal() - DVec3::Z).length() < 1e-6);
    }

    #[test]
    fn mirroring_keeps_the_front() {
        let mut b = GltfBuilder::new();
        let m = b.mesh(None, &[square_prim(None)]);
        let n = b.node(json!({"mesh": m, "scale": [-1.0, 1.0, 1.0]}));
        b.scene(&[n]);
        let s = load(&b);
        for surf in &s.surfaces {
            assert!(
                (surf.normal() - DVec3::Z).length() < 1e-9,
                "{}",
                surf.normal()
            );
        }
    }

    #[test]
    fn strips_and_fans_give_the_triangles_and_points_and_lines_are_skipped() {
        let q = [[0., 0., 0.], [1., 0., 0.], [0., 1., 0.], [1., 1., 0.]];
        let mut b = GltfBuilder::new();
        let strip = Prim {
            positions: q.to_vec(),
            mode: 5,
            ..Default::default()
        };
        let fan = Prim {
            positions: vec![[0., 0., 0.], [1., 0., 0.], [1., 1., 0.], [0., 1., 0.]],
            mode: 6,
            ..Default::default()
        };
        let pts = Prim {
            positions: q.to_vec(),
            mode: 0,
            ..Default::default()
        };
        let lines = Prim {
            positions: q.to_vec(),
            mode: 1,
            ..Default::default()
        };
        let m1 = b.mesh(Some("strip"), &[strip, pts]);
        let m2 = b.mesh(Some("fan"), &[fan, lines]);
        let n1 = b.node(json!({"mesh": m1}));
        let n2 = b.node(json!({"mesh": m2}));
        b.scene(&[n1, n2]);
        let s = load(&b);
        assert_eq!(s.surfaces.len(), 4);
        for surf in &s.surfaces {
            assert!((surf.normal() - DVec3::Z).length() < 1e-9);
            assert!((surf.area() - 0.5).abs() < 1e-9);
        }
        assert!((object_area(&s, "strip") - 1.0).abs() < 1e-9);
        assert!((object_area(&s, "fan") - 1.0).abs() < 1e-9);
        let w = s.warnings.join("\n");
        assert!(w.contains("1 POINTS") && w.contains("1 LINES"), "{w}");
    }

    #[test]
    fn materials_give_rho_and_emission_and_double_sided_gives_twins() {
        let mut b = GltfBuilder::new();
        let grey = b.material(json!({"name": "grey", "doubleSided": true,
            "pbrMetallicRoughness": {"baseColorFactor": [0.2, 0.4, 0.6, 1.0], "metallicFactor": 0.0}}));
        let lamp = b.material(json!({"name": "lamp", "emissiveFactor": [1.0, 0.5, 0.25],
            "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 8.0}},
            "pbrMetallicRoughness": {"baseColorFactor": [0.0, 0.0, 0.0, 1.0], "metallicFactor": 0.0}}));
        let m = b.mesh(
            None,
            &[
                square_prim(Some(grey)),
                square_prim(Some(lamp)),
                square_prim(None),
            ],
        );
        let n = b.node(json!({"name": "thing", "mesh": m}));
        b.scene(&[n]);
        b.json["extensionsUsed"] = json!(["KHR_materials_emissive_strength"]);
        let s = load(&b);
        let by = |name: &str| s.materials.iter().find(|m| m.name == name).unwrap();
        assert_eq!(
            by("grey").rho,
            DVec3::new(0.2f32 as f64, 0.4f32 as f64, 0.6f32 as f64)
        );
        assert_eq!(by("lamp").emission, DVec3::new(8.0, 4.0, 2.0));
        // The default material is white, clamped.
        assert_eq!(by("default").rho, DVec3::splat(MAX_RHO));
        assert!(s.warnings.iter().any(|w| w.contains("clamped")));
        // 2 grey triangles get back sides; the twins are reversed copies.
        assert_eq!(s.surfaces.len(), 8);
        assert_eq!(s.twins.len(), 2);
        for &(f, k) in &s.twins {
            let (f, k) = (&s.surfaces[f.index()], &s.surfaces[k.index()]);
            assert!((f.normal() + k.normal()).length() < 1e-12);
            assert_eq!(f.material, k.material);
            assert!((f.area() - k.area()).abs() < 1e-12);
        }
    }

    #[test]
    fn base_colour_texture_mean_multiplies_the_factor() {
        // A 2 x 1 PNG: one texel sRGB 255 (linear 1), one sRGB 0: mean 0.5 in every channel.
        let mut png = Vec::new();
        {
            let img = image::RgbImage::from_raw(2, 1, vec![255, 255, 255, 0, 0, 0]).unwrap();
            img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
                .unwrap();
        }
        let mut b = GltfBuilder::new();
        let view = b.view(&png);
        b.json["images"] = json!([{"bufferView": view, "mimeType": "image/png"}]);
        b.json["textures"] = json!([{"source": 0}]);
        let mat = b.material(
            json!({"pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.6, 0.4, 1.0],
            "baseColorTexture": {"index": 0}, "metallicFactor": 0.0}}),
        );
        let m = b.mesh(None, &[square_prim(Some(mat))]);
        let n = b.node(json!({"mesh": m}));
        b.scene(&[n]);
        let s = load(&b);
        let rho = s.materials[0].rho;
        let want = DVec3::new(0.8f32 as f64, 0.6f32 as f64, 0.4f32 as f64) * 0.5;
        assert!((rho - want).length() < 1e-9, "{rho} vs {want}");
    }

    #[test]
    fn first_camera_gives_the_horizontal_fov_and_pose() {
        let mut b = GltfBuilder::new();
        let m = b.mesh(None, &[square_prim(None)]);
        b.json["cameras"] = json!([{"type": "perspective",
            "perspective": {"yfov": 0.5, "aspectRatio": 2.0, "znear": 0.01}}]);
        let cam = b.node(json!({"camera": 0, "translation": [0.0, 0.0, 5.0]}));
        let n = b.node(json!({"mesh": m}));
        b.scene(&[n, cam]);
        let s = load(&b);
        let c = s.camera.unwrap();
        let want = 2.0 * (2.0 * (0.25f64).tan()).atan();
        assert!(
            (c.fov_deg - want.to_degrees()).abs() < 1e-5,
            "{}",
            c.fov_deg
        );
        assert!((c.origin - DVec3::new(0., 0., 5.)).length() < 1e-9);
        assert!(((c.target - c.origin).normalize() + DVec3::Z).length() < 1e-9);
        assert!((c.up - DVec3::Y).length() < 1e-9);
    }

    #[test]
    fn point_light_becomes_a_cube_of_the_same_power() {
        let mut b = GltfBuilder::new();
        let m = b.mesh(None, &[square_prim(None)]);
        b.json["extensions"] = json!({"KHR_lights_punctual": {"lights": [
            {"type": "point", "color": [1.0, 0.5, 1.0], "intensity": 3.0}]}});
        b.json["extensionsUsed"] = json!(["KHR_lights_punctual"]);
        let l = b.node(json!({"name": "bulb", "translation": [0.5, 0.5, 1.0],
            "extensions": {"KHR_lights_punctual": {"light": 0}}}));
        let n = b.node(json!({"mesh": m}));
        b.scene(&[n, l]);
        let s = load(&b);
        let o = s
            .objects
            .iter()
            .position(|o| o.name == "light:bulb")
            .unwrap();
        let faces: Vec<_> = s
            .surfaces
            .iter()
            .filter(|x| x.object.index() == o)
            .collect();
        assert_eq!(faces.len(), 6);
        let power: DVec3 = faces
            .iter()
            .map(|f| std::f64::consts::PI * s.material(f.material).emission * f.area())
            .sum();
        let want = 4.0 * std::f64::consts::PI * DVec3::new(3.0, 1.5, 3.0);
        assert!(
            (power - want).length() < 1e-9 * want.length(),
            "{power} vs {want}"
        );
        let c: DVec3 = faces.iter().flat_map(|f| f.vertices.iter()).sum::<DVec3>() / 24.0;
        assert!((c - DVec3::new(0.5, 0.5, 1.0)).length() < 1e-12);
    }

    #[test]
    fn data_uri_and_external_buffer_files_load() {
        let mut b = GltfBuilder::new();
        let m = b.mesh(Some("plate"), &[square_prim(None)]);
        let n = b.node(json!({"mesh": m}));
        b.scene(&[n]);
        let a = parse(b.gltf_data_uri().as_bytes(), "t.gltf", None).unwrap();
        assert!((a.total_area() - 1.0).abs() < 1e-9);
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("plate.bin"), &b.bin).unwrap();
        let p = dir.path().join("plate.gltf");
        std::fs::write(&p, b.gltf_external("plate.bin")).unwrap();
        let c = Scene::load(p.to_str().unwrap()).unwrap();
        assert_eq!(c.surfaces, a.surfaces);
        // Without a folder, an external file is an error naming the file.
        let e = parse(b.gltf_external("plate.bin").as_bytes(), "t.gltf", None).unwrap_err();
        assert!(e.to_string().starts_with("t.gltf:0: glTF"), "{e}");
    }

    #[test]
    fn bad_files_are_errors_naming_file_and_place() {
        let e = parse(
            b"{\n  \"asset\": {\"version\": \"2.0\"},\n  \"nodes\": [,]\n}",
            "bad.gltf",
            None,
        )
        .unwrap_err()
        .to_string();
        assert!(e.starts_with("bad.gltf:3: glTF JSON"), "{e}");
        // An index past the vertices.
        let mut b = GltfBuilder::new();
        let mut p = square_prim(None);
        p.indices = Some(vec![0, 1, 7]);
        let m = b.mesh(None, &[p]);
        let n = b.node(json!({"mesh": m}));
        b.scene(&[n]);
        let e = parse(&b.glb(), "i.glb", None).unwrap_err().to_string();
        assert!(
            e.contains("i.glb:0: meshes[0].primitives[0]: index 2 is 7"),
            "{e}"
        );
        // A node cycle.
        let mut b = GltfBuilder::new();
        let m = b.mesh(None, &[square_prim(None)]);
        b.node(json!({"mesh": m, "children": [1]}));
        b.node(json!({"children": [0]}));
        b.scene(&[0]);
        let e = parse(&b.glb(), "c.glb", None).unwrap_err().to_string();
        assert!(e.starts_with("c.glb:0:"), "{e}");
        // An accessor past its buffer.
        let mut b = GltfBuilder::new();
        let m = b.mesh(None, &[square_prim(None)]);
        let n = b.node(json!({"mesh": m}));
        b.scene(&[n]);
        b.json["accessors"][0]["count"] = json!(400);
        let e = parse(&b.glb(), "a.glb", None).unwrap_err().to_string();
        assert!(e.starts_with("a.glb:0: "), "{e}");
        // Truncated glb.
        let bytes = b.glb();
        let e = parse(&bytes[..bytes.len() / 2], "t.glb", None)
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("t.glb:0: GLB: the header's length"), "{e}");
        // No triangles.
        let mut b = GltfBuilder::new();
        b.scene(&[]);
        assert!(parse(&b.glb(), "e.glb", None).is_err());
        // Fuzzer findings in the gltf crate, now errors: a GLB length below its header's, a
        // float index accessor, a POSITION accessor that does not exist.
        let mut short = b.glb();
        short[8..12].copy_from_slice(&4u32.to_le_bytes());
        let e = parse(&short, "s.glb", None).unwrap_err().to_string();
        assert!(e.starts_with("s.glb:0: GLB: the header's length 4"), "{e}");
        let mut b = GltfBuilder::new();
        let mut p = square_prim(None);
        p.indices = Some(vec![0, 1, 2]);
        let m = b.mesh(None, &[p]);
        let n = b.node(json!({"mesh": m}));
        b.scene(&[n]);
        let ix = b.json["meshes"][0]["primitives"][0]["indices"]
            .as_u64()
            .unwrap() as usize;
        b.json["accessors"][ix]["componentType"] = json!(5126);
        let e = parse(&b.glb(), "f.glb", None).unwrap_err().to_string();
        assert!(
            e.contains("indices must be an accessor of unsigned integers"),
            "{e}"
        );
        let mut b = GltfBuilder::new();
        let m = b.mesh(None, &[square_prim(None)]);
        let n = b.node(json!({"mesh": m}));
        b.scene(&[n]);
        b.json["meshes"][0]["primitives"][0]["attributes"]["POSITION"] = json!(99);
        let e = parse(&b.glb(), "p.glb", None).unwrap_err().to_string();
        assert!(e.contains("is accessor 99, but there are"), "{e}");
    }
}
